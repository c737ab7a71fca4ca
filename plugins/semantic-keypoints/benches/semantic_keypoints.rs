//! `cargo bench -p trex-sub-image`: median time of one call on the 640×480 workbench frame
//! (five objects), release build. A plain timing loop: no statistics crate needed for a
//! median.

use std::time::Instant;
use trex_conformance::fixtures::Scene;
use trex_plugin_api::std_types::RStr;
use trex_plugin_api::{Host, OfflineServices, Plugin};
use trex_semantic_keypoints::SemanticKeypoints;

const OBJECTS: [&str; 5] = [
    "red block",
    "green block",
    "blue block",
    "cyan bracket",
    "yellow hammer",
];
const CALLS: usize = 101;

fn main() {
    let frame = Scene::workbench().render();
    let tool = match SemanticKeypoints::open(&serde_json::json!({})) {
        Ok(t) => t,
        Err(e) => panic!("the default config must open: {e}"),
    };
    let services = OfflineServices;
    let handle = services.handle();
    let host = Host::new(&handle);
    for (label, objects) in [
        ("1 object (yellow hammer)", &OBJECTS[4..]),
        ("5 objects", &OBJECTS[..]),
    ] {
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
            "SemanticKeypointExtractor, 640x480 workbench, {label}: median {:.3} ms over {CALLS} calls",
            1e3 * times[CALLS / 2]
        );
    }
}
