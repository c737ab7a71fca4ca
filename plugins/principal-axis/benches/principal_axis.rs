//! `cargo bench -p trex-principal-axis`: median time of one call on the 640×480 workbench frame, for
//! single objects and for all five, release build.

use trex_conformance::bench_workbench;
use trex_plugin_api::Plugin;
use trex_principal_axis::PrincipalAxis;

const CALLS: usize = 101;
/// The issue sets no goal for principal axes.
const GOAL_MS: Option<f64> = None;

fn main() {
    let tool = match PrincipalAxis::open(&serde_json::json!({})) {
        Ok(t) => t,
        Err(e) => panic!("the bench config must open: {e}"),
    };
    bench_workbench(
        "PrincipalAxisExtractor",
        &tool,
        &["yellow hammer"],
        CALLS,
        GOAL_MS,
    );
}
