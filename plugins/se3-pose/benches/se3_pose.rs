//! `cargo bench -p trex-se3-pose`: median time of one call on the 640×480 workbench frame
//! (five objects), release build.

use std::path::PathBuf;
use trex_conformance::fixtures::Scene;
use trex_conformance::median_call_s;
use trex_plugin_api::Plugin;
use trex_se3_pose::Se3Pose;

const OBJECTS: [&str; 5] = [
    "red block",
    "green block",
    "blue block",
    "cyan bracket",
    "yellow hammer",
];
const CALLS: usize = 51;

/// The committed fixture models for the workbench's objects.
fn config() -> serde_json::Value {
    let models = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/models");
    let path = |file: &str| models.join(file).display().to_string();
    serde_json::json!({"models": {
        "red block": path("cube_5cm.ply"),
        "green block": path("cube_5cm.ply"),
        "blue block": path("cube_5cm.ply"),
        "cyan bracket": path("bracket.ply"),
        "yellow hammer": path("hammer.ply"),
    }})
}

fn main() {
    let frame = Scene::workbench().render();
    let tool = match Se3Pose::open(&config()) {
        Ok(t) => t,
        Err(e) => panic!("the bench config must open: {e}"),
    };
    let cases: [(&str, &[&str]); 4] = [
        ("1 object (cyan bracket)", &OBJECTS[3..4]),
        ("1 object (yellow hammer)", &OBJECTS[4..]),
        ("1 object (red block, symmetric)", &OBJECTS[..1]),
        ("5 objects", &OBJECTS[..]),
    ];
    for (label, objects) in cases {
        match median_call_s(&tool, &frame, objects, CALLS) {
            Ok(s) => println!(
                "SE3PoseEstimator, 640x480 workbench, {label}: median {:.3} ms over {CALLS} calls",
                1e3 * s
            ),
            Err(e) => panic!("SE3PoseEstimator, {label}: {e}"),
        }
    }
}
