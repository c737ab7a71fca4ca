//! The conformance kit, on the tool linked in and on the built library.

use serde_json::json;
use trex_uniform_keypoints::UniformKeypoints;

#[test]
fn the_kit_passes_in_process_and_on_the_built_library() {
    trex_conformance::assert_conformant::<UniformKeypoints>(
        "trex-uniform-keypoints",
        &json!({"spacing_m": 0.02}),
    );
}
