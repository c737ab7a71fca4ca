//! The conformance kit, on the tool linked in and on the built library.

use serde_json::json;
use std::path::PathBuf;
use trex_semantic_keypoints::SemanticKeypoints;

/// The crate's cdylib as `cargo test` built it: in `target/<profile>/deps/` next to the test
/// binary (only `cargo build` copies it up to `target/<profile>/`).
fn library_path() -> PathBuf {
    let exe = std::env::current_exe().expect("the test binary's path");
    let deps = exe.parent().expect("target/<profile>/deps");
    let file = trex_conformance::library_file_name("trex-semantic-keypoints");
    [Some(deps), deps.parent()]
        .into_iter()
        .flatten()
        .map(|dir| dir.join(&file))
        .find(|p| p.exists())
        .unwrap_or_else(|| deps.join(&file))
}

#[test]
fn the_kit_passes_in_process() {
    let report = trex_conformance::check_plugin::<SemanticKeypoints>(&json!({}));
    report.write_text(&mut std::io::stdout()).expect("stdout");
    assert!(report.passed());
}

#[test]
fn the_kit_passes_on_the_built_library() {
    let report = trex_conformance::check_library(&library_path(), &json!({"max_keypoints": 6}));
    report.write_text(&mut std::io::stdout()).expect("stdout");
    assert!(report.passed());
}
