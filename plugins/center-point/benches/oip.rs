//! `TREX_MLSERVER=…/mlserver cargo bench -p trex-center-point --bench oip`: one
//! CenterPointExtractor call through the Open Inference Protocol against Seldon MLServer on
//! loopback (the colour-detector runtime), median of 21: the whole 640×480 frame, and a
//! 160×120 search region. Without TREX_MLSERVER it says so and measures nothing.

#[path = "../tests/support/mlserver.rs"]
mod mlserver;

use std::time::Instant;
use trex_center_point::CenterPoint;
use trex_conformance::fixtures::Scene;
use trex_plugin_api::std_types::RStr;
use trex_plugin_api::{Host, OfflineServices, Plugin, Roi};

const CALLS: usize = 21;

fn main() {
    let Some(executable) = std::env::var_os("TREX_MLSERVER") else {
        println!("oip: TREX_MLSERVER is not set (an mlserver executable); nothing measured");
        return;
    };
    let server = mlserver::MlServer::start(&executable);
    let config = serde_json::json!({"backend": "server", "protocol": "oip", "url": server.url,
                                    "model": mlserver::MODEL, "timeout_s": 30});
    let tool = CenterPoint::open(&config).unwrap_or_else(|e| panic!("the config opens: {e}"));
    let scene = Scene::blocks();
    let frame = scene.render();
    let names = [RStr::from("red block")];
    let (u, v) = scene
        .camera
        .project(&scene.truth_top_center("red block").expect("a red block"))
        .expect("in view");
    let crop = Roi {
        x: (u as u32).saturating_sub(80),
        y: (v as u32).saturating_sub(60),
        width: 160,
        height: 120,
    };
    for (label, roi) in [("640x480 frame", None), ("160x120 region", Some(crop))] {
        let mut request = frame.request(&names, "");
        request.roi = roi.into();
        let services = OfflineServices;
        let handle = services.handle();
        let host = Host::new(&handle);
        let mut seconds = Vec::with_capacity(CALLS);
        for _ in 0..=CALLS {
            let start = Instant::now();
            tool.extract(&request, &host)
                .unwrap_or_else(|e| panic!("MLServer answers: {e}"));
            seconds.push(start.elapsed().as_secs_f64());
        }
        seconds.remove(0); // the first call also reads the model's metadata
        seconds.sort_by(f64::total_cmp);
        println!(
            "oip: CenterPointExtractor via MLServer, {label}: median {:.1} ms per call ({CALLS} calls)",
            1e3 * seconds[CALLS / 2]
        );
    }
}
