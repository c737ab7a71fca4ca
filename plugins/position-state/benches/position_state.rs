//! `cargo bench -p trex-position-state`: median time of one call on the 640×480 workbench
//! frame, for one object and for all five (each a height state), release build.

use serde_json::json;
use trex_conformance::bench_workbench;
use trex_conformance::fixtures::WORKBENCH_OBJECTS;
use trex_plugin_api::Plugin;
use trex_position_state::PositionState;

const CALLS: usize = 101;
/// Five objects within a third of a 30 frame/s camera's frame time.
const GOAL_MS: Option<f64> = Some(10.0);

fn main() {
    let height = json!({
        "states": ["on the table", "above the table"],
        "reference": [0.0, 0.0, 0.0],
        "axis": [0.0, 0.0, 1.0],
        "thresholds": [0.06]
    });
    let objects: serde_json::Map<String, serde_json::Value> = WORKBENCH_OBJECTS
        .iter()
        .map(|o| (o.to_string(), height.clone()))
        .collect();
    let tool = match PositionState::open(&json!({"objects": objects})) {
        Ok(t) => t,
        Err(e) => panic!("the bench config must open: {e}"),
    };
    bench_workbench(
        "PositionStateEstimator",
        &tool,
        &["red block"],
        CALLS,
        GOAL_MS,
    );
}
