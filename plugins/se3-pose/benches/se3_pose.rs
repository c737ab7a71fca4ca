//! `cargo bench -p trex-se3-pose`: median time of one call on the 640×480 workbench frame, for
//! single objects and for all five, release build.

use trex_conformance::bench_workbench;
use trex_conformance::fixtures::workbench_models;
use trex_plugin_api::Plugin;
use trex_se3_pose::Se3Pose;

const CALLS: usize = 51;
/// The goal for five objects.
const GOAL_MS: Option<f64> = Some(50.0);

fn main() {
    // The committed fixture models of the workbench objects (registry.d/models/).
    let tool = match Se3Pose::open(&workbench_models()) {
        Ok(t) => t,
        Err(e) => panic!("the bench config must open: {e}"),
    };
    bench_workbench(
        "SE3PoseEstimator",
        &tool,
        &["cyan bracket", "yellow hammer", "red block"],
        CALLS,
        GOAL_MS,
    );
}
