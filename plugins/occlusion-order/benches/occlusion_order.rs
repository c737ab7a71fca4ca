//! `cargo bench -p trex-occlusion-order`: median time of one call on the 640×480 workbench
//! frame, for one object and for all five (every pair's relations), release build.

use trex_conformance::bench_workbench;
use trex_occlusion_order::OcclusionOrder;
use trex_plugin_api::Plugin;

const CALLS: usize = 101;
/// Five objects within a third of a 30 frame/s camera's frame time.
const GOAL_MS: Option<f64> = Some(10.0);

fn main() {
    let tool = match OcclusionOrder::open(&serde_json::json!({})) {
        Ok(t) => t,
        Err(e) => panic!("the bench config must open: {e}"),
    };
    bench_workbench(
        "OcclusionOrderSorter",
        &tool,
        &["red block"],
        CALLS,
        GOAL_MS,
    );
}
