//! `cargo bench -p trex-semantic-keypoints`: median time of one call on the 640×480 workbench frame, for
//! single objects and for all five, release build.

use trex_conformance::bench_workbench;
use trex_plugin_api::Plugin;
use trex_semantic_keypoints::SemanticKeypoints;

const CALLS: usize = 101;
/// The goal for five objects.
const GOAL_MS: Option<f64> = Some(50.0);

fn main() {
    let tool = match SemanticKeypoints::open(&serde_json::json!({})) {
        Ok(t) => t,
        Err(e) => panic!("the bench config must open: {e}"),
    };
    bench_workbench(
        "SemanticKeypointExtractor",
        &tool,
        &["yellow hammer"],
        CALLS,
        GOAL_MS,
    );
}
