//! `cargo bench -p trex-sub-image`: median time of one call on the 640×480 workbench frame,
//! for single objects and for all five, release build: plain crops (the defaults) and the
//! enlarged crops `registry.d/sub-image.toml` asks for (fine granularity's).

use trex_conformance::bench_workbench;
use trex_plugin_api::Plugin;
use trex_sub_image::SubImageTool;

const CALLS: usize = 101;
/// The goal for five objects.
const GOAL_MS: Option<f64> = Some(5.0);

fn main() {
    let configs = [
        ("LocalSubImageExtractor", serde_json::json!({})),
        (
            "LocalSubImageExtractor (registry.d: upsample 4, max 256 px)",
            serde_json::json!({
                "padding_px": 16, "padding_fraction": 0.1, "min_size_px": 48,
                "min_area_px": 20, "upsample": 4, "max_upsampled_px": 256,
            }),
        ),
    ];
    for (name, config) in configs {
        let tool = match SubImageTool::open(&config) {
            Ok(t) => t,
            Err(e) => panic!("the bench config must open: {e}"),
        };
        bench_workbench(name, &tool, &["red block", "yellow hammer"], CALLS, GOAL_MS);
    }
}
