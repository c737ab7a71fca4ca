//! The conformance kit, on the tool linked in and on the built library, with the committed
//! fixture models (`registry.d/models/`) for the kit's blocks.

use serde_json::{Value, json};
use std::path::PathBuf;
use trex_se3_pose::Se3Pose;

fn config() -> Value {
    let cube =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../registry.d/models/cube_5cm.ply");
    let cube = cube.display().to_string();
    json!({"models": {"red block": cube, "green block": cube}})
}

#[test]
fn the_kit_passes_in_process_and_on_the_built_library() {
    trex_conformance::assert_conformant::<Se3Pose>("trex-se3-pose", &config());
}
