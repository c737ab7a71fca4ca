//! The conformance kit, on the tool linked in and on the built library.

use serde_json::json;
use trex_semantic_keypoints::SemanticKeypoints;

#[test]
fn the_kit_passes_in_process_and_on_the_built_library() {
    trex_conformance::assert_conformant::<SemanticKeypoints>(
        "trex-semantic-keypoints",
        &json!({"max_keypoints": 6}),
    );
}
