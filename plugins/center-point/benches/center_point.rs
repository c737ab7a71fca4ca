//! `cargo bench -p trex-center-point`: median time of one call on the 640×480 workbench frame, for
//! single objects and for all five, release build.

use trex_center_point::CenterPoint;
use trex_conformance::bench_workbench;
use trex_plugin_api::Plugin;

const CALLS: usize = 101;
/// The goal for five objects.
const GOAL_MS: Option<f64> = Some(10.0);

fn main() {
    let tool = match CenterPoint::open(&serde_json::json!({"backend": "color"})) {
        Ok(t) => t,
        Err(e) => panic!("the bench config must open: {e}"),
    };
    bench_workbench(
        "CenterPointExtractor",
        &tool,
        &["red block"],
        CALLS,
        GOAL_MS,
    );
}
