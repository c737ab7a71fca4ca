//! `cargo bench -p trex-vlm-task-vector`: median time of one call on the 640×480 block frame
//! with an in-process scripted VLM, release build. What is measured is the tool's own work —
//! copying the frame, compiling and running the vision script, back-projecting both ends of its vectors;
//! the scripted VLM answers at once, so a real VLM's latency (seconds) is NOT included.

use std::time::Instant;
use trex_conformance::fixtures::Scene;
use trex_plugin_api::std_types::RStr;
use trex_plugin_api::{Host, Plugin};
use trex_vision_script::testing::{ScriptedVlm, script_answer};
use trex_vlm_task_vector::VlmTaskVector;

const CALLS: usize = 101;

const SCRIPT: &str = r#"let out = #{};
for name in objects() {
    let blobs = components(open_mask(color_mask(name), 1));
    out[name] = if blobs.is_empty() { () } else { principal_axis(top_face(blobs[0])) };
}
out"#;

fn main() {
    let frame = Scene::blocks().render();
    let tool = match VlmTaskVector::open(&serde_json::json!({})) {
        Ok(t) => t,
        Err(e) => panic!("the bench config must open: {e}"),
    };
    let cases: [(&str, &[&str]); 2] = [
        ("1 object", &["red block"]),
        ("3 objects", &["red block", "green block", "blue block"]),
    ];
    for (label, objects) in cases {
        let names: Vec<RStr<'_>> = objects.iter().map(|o| RStr::from(*o)).collect();
        let request = frame.request(&names, "put the red block on the green block");
        let vlm = ScriptedVlm::cycling([script_answer(SCRIPT)]);
        let handle = vlm.handle();
        let host = Host::new(&handle);
        let mut times = Vec::with_capacity(CALLS);
        for _ in 0..CALLS {
            let start = Instant::now();
            if let Err(e) = tool.extract(&request, &host) {
                panic!("VLMTaskVectorExtractor, {label}: {e}");
            }
            times.push(start.elapsed().as_secs_f64());
        }
        times.sort_by(f64::total_cmp);
        println!(
            "VLMTaskVectorExtractor, 640x480 blocks, {label}: median {:.3} ms over {CALLS} calls \
             (script + back-projection; scripted VLM, real VLM latency excluded)",
            1e3 * times[CALLS / 2]
        );
    }
}
