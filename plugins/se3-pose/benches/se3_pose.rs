//! `cargo bench -p trex-se3-pose`: median time of one call on the 640×480 workbench frame
//! (five objects), release build, with the committed fixture models. A plain timing loop.

use std::path::PathBuf;
use std::time::Instant;
use trex_conformance::fixtures::Scene;
use trex_plugin_api::std_types::RStr;
use trex_plugin_api::{Host, OfflineServices, Plugin};
use trex_se3_pose::Se3Pose;

const OBJECTS: [&str; 5] = [
    "red block",
    "green block",
    "blue block",
    "cyan bracket",
    "yellow hammer",
];
const CALLS: usize = 51;

fn main() {
    let models = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/models");
    let path = |file: &str| models.join(file).display().to_string();
    let config = serde_json::json!({"models": {
        "red block": path("cube_5cm.ply"),
        "green block": path("cube_5cm.ply"),
        "blue block": path("cube_5cm.ply"),
        "cyan bracket": path("bracket.ply"),
        "yellow hammer": path("hammer.ply"),
    }});
    let tool = match Se3Pose::open(&config) {
        Ok(t) => t,
        Err(e) => panic!("the bench config must open: {e}"),
    };
    let frame = Scene::workbench().render();
    let services = OfflineServices;
    let handle = services.handle();
    let host = Host::new(&handle);
    let cases: [(&str, &[&str]); 4] = [
        ("1 object (cyan bracket)", &OBJECTS[3..4]),
        ("1 object (yellow hammer)", &OBJECTS[4..]),
        ("1 object (red block, symmetric)", &OBJECTS[..1]),
        ("5 objects", &OBJECTS[..]),
    ];
    for (label, objects) in cases {
        let names: Vec<RStr<'_>> = objects.iter().map(|o| RStr::from(*o)).collect();
        let request = frame.request(&names, "");
        let mut times: Vec<f64> = (0..CALLS)
            .map(|_| {
                let start = Instant::now();
                let result = tool.extract(&request, &host);
                let elapsed = start.elapsed().as_secs_f64();
                assert!(result.is_ok(), "{result:?}");
                elapsed
            })
            .collect();
        times.sort_by(f64::total_cmp);
        println!(
            "SE3PoseEstimator, 640x480 workbench, {label}: median {:.3} ms over {CALLS} calls",
            1e3 * times[CALLS / 2]
        );
    }
}
