//! The conformance kit, on the tool linked in and on the built library.

use serde_json::json;
use trex_sub_image::SubImageTool;

#[test]
fn the_kit_passes_in_process_and_on_the_built_library() {
    trex_conformance::assert_conformant::<SubImageTool>(
        "trex-sub-image",
        &json!({"padding_px": 16}),
    );
}
