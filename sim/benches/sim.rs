//! `cargo bench -p trex-sim`: the camera (640×480, each bundled scene) and the physics step.
//! Medians over repeated runs, one process, so the figures compare with each other.

use std::path::Path;
use std::time::Instant;
use trex_sim::render::render;
use trex_sim::{Scene, World};

fn median(mut xs: Vec<f64>) -> f64 {
    trex_geometry::median(&mut xs).expect("timed at least once")
}

fn main() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../host/tasks/scenes");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .expect("scenes")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    let far = nalgebra::Isometry3::translation(0.0, 0.0, 1.5);
    println!(
        "{:<24} {:>8} {:>14} {:>16}",
        "scene", "parts", "render (ms)", "physics step (µs)"
    );
    for file in files {
        let scene = Scene::load(&file).unwrap_or_else(|e| panic!("{e}"));
        let mut world = World::new(&scene, &far);
        let camera = scene.camera.camera();
        let parts = world.drawables(false);
        let render_ms = median(
            (0..7)
                .map(|_| {
                    let t = Instant::now();
                    std::hint::black_box(render(&camera, &scene.table, &parts, None));
                    t.elapsed().as_secs_f64() * 1e3
                })
                .collect(),
        );
        let step_us = median(
            (0..5)
                .map(|_| {
                    let t = Instant::now();
                    for _ in 0..240 {
                        world.step(&far);
                    }
                    t.elapsed().as_secs_f64() * 1e6 / 240.0
                })
                .collect(),
        );
        println!(
            "{:<24} {:>8} {:>14.1} {:>16.1}",
            scene.name,
            parts.len(),
            render_ms,
            step_us
        );
    }
}
