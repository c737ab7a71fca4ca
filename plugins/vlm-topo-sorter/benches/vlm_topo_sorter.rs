//! `cargo bench -p trex-vlm-topo-sorter`: median time of one call on the 640×480 block frame
//! with an in-process scripted VLM, release build: reading the answer and checking it is a permutation. The
//! scripted VLM answers at once, so a real VLM's latency (seconds, all of the tool's real
//! cost) is NOT included.

use std::time::Instant;
use trex_conformance::fixtures::Scene;
use trex_plugin_api::std_types::RStr;
use trex_plugin_api::{Host, Plugin};
use trex_vision_script::testing::ScriptedVlm;
use trex_vlm_topo_sorter::VlmTopoSorter;

const CALLS: usize = 1001;

fn main() {
    let frame = Scene::blocks().render();
    let tool = match VlmTopoSorter::open(&serde_json::json!({})) {
        Ok(t) => t,
        Err(e) => panic!("the bench config must open: {e}"),
    };
    let objects = ["red block", "green block"];
    let names: Vec<RStr<'_>> = objects.iter().map(|o| RStr::from(*o)).collect();
    let request = frame.request(&names, "put the red block on the green block");
    let answer = serde_json::json!({"reasoning": "r", "order": ["green block", "red block"],
        "not_visible": []});
    let vlm = ScriptedVlm::cycling([answer.to_string()]);
    let handle = vlm.handle();
    let host = Host::new(&handle);
    let mut times = Vec::with_capacity(CALLS);
    for _ in 0..CALLS {
        let start = Instant::now();
        if let Err(e) = tool.extract(&request, &host) {
            panic!("VLMTaskTopoSorter: {e}");
        }
        times.push(start.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    println!(
        "VLMTaskTopoSorter, 640x480 blocks, 2 objects: median {:.1} µs over {CALLS} \
         calls (parse + permutation check; scripted VLM, real VLM latency excluded)",
        1e6 * times[CALLS / 2]
    );
}
