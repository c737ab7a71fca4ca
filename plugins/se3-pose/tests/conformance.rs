//! The conformance kit, on the tool linked in and on the built library, with the committed
//! fixture models (`tests/fixtures/models/`) for the kit's blocks.

use serde_json::{Value, json};
use std::path::PathBuf;
use trex_se3_pose::Se3Pose;

fn library_path() -> PathBuf {
    let exe = std::env::current_exe().expect("the test binary's path");
    let deps = exe.parent().expect("target/<profile>/deps");
    let file = trex_conformance::library_file_name("trex-se3-pose");
    [Some(deps), deps.parent()]
        .into_iter()
        .flatten()
        .map(|dir| dir.join(&file))
        .find(|p| p.exists())
        .unwrap_or_else(|| deps.join(&file))
}

fn config() -> Value {
    let cube =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/models/cube_5cm.ply");
    let cube = cube.display().to_string();
    json!({"models": {"red block": cube, "green block": cube}})
}

#[test]
fn the_kit_passes_in_process() {
    let report = trex_conformance::check_plugin::<Se3Pose>(&config());
    report.write_text(&mut std::io::stdout()).expect("stdout");
    assert!(report.passed());
}

#[test]
fn the_kit_passes_on_the_built_library() {
    let report = trex_conformance::check_library(&library_path(), &config());
    report.write_text(&mut std::io::stdout()).expect("stdout");
    assert!(report.passed());
}
