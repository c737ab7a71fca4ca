//! `cargo bench -p trex-principal-axis`: median time of one call on the 640×480 workbench frame
//! (five objects), release build.

use trex_conformance::fixtures::Scene;
use trex_conformance::median_call_s;
use trex_plugin_api::Plugin;
use trex_principal_axis::PrincipalAxis;

const OBJECTS: [&str; 5] = [
    "red block",
    "green block",
    "blue block",
    "cyan bracket",
    "yellow hammer",
];
const CALLS: usize = 101;

fn main() {
    let frame = Scene::workbench().render();
    let tool = match PrincipalAxis::open(&serde_json::json!({})) {
        Ok(t) => t,
        Err(e) => panic!("the bench config must open: {e}"),
    };
    let cases: [(&str, &[&str]); 2] = [
        ("1 object (yellow hammer)", &OBJECTS[4..]),
        ("5 objects", &OBJECTS[..]),
    ];
    for (label, objects) in cases {
        match median_call_s(&tool, &frame, objects, CALLS) {
            Ok(s) => println!(
                "PrincipalAxisExtractor, 640x480 workbench, {label}: median {:.3} ms over {CALLS} calls",
                1e3 * s
            ),
            Err(e) => panic!("PrincipalAxisExtractor, {label}: {e}"),
        }
    }
}
