//! The bundled frame `tests/fixtures/frames/blocks` (the README's demo input) is exactly what
//! the fixture renderer draws, so it cannot drift from the scene its truth file describes.
//! Regenerate with `TREX_REGENERATE_FIXTURES=1 cargo test -p trex-host --test bundled_frame`.

mod common;

use common::*;
use serde_json::json;
use std::fs;

#[test]
fn the_bundled_blocks_frame_is_the_rendered_scene() {
    let bundled = workspace().join("tests/fixtures/frames/blocks");
    let tmp = tempfile::tempdir().unwrap();
    let scene = blocks_frame(tmp.path());
    let truth: serde_json::Map<String, serde_json::Value> = scene
        .objects
        .iter()
        .map(|o| {
            (
                o.name.clone(),
                json!({
                    "top_face_center": scene.truth_top_center(&o.name).map(<[f64; 3]>::from),
                    "size": <[f64; 3]>::from(o.size),
                }),
            )
        })
        .collect();
    let truth = serde_json::to_string_pretty(
        &json!({"frame": "world (robot base, z up, metres)", "objects": truth}),
    )
    .unwrap()
        + "\n";
    if std::env::var_os("TREX_REGENERATE_FIXTURES").is_some() {
        fs::create_dir_all(&bundled).unwrap();
        for file in ["rgb.png", "depth.png", "camera.json"] {
            fs::copy(tmp.path().join(file), bundled.join(file)).unwrap();
        }
        fs::write(bundled.join("truth.json"), &truth).unwrap();
    }
    for file in ["rgb.png", "depth.png", "camera.json"] {
        let want = fs::read(tmp.path().join(file)).unwrap();
        let have = fs::read(bundled.join(file)).unwrap_or_default();
        assert!(
            want == have,
            "{file} differs from the renderer's output; regenerate (see the module docs)"
        );
    }
    assert_eq!(
        fs::read_to_string(bundled.join("truth.json")).unwrap_or_default(),
        truth
    );
}
