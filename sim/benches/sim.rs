//! `cargo bench -p trex-sim`: the camera (640×480, each bundled scene: the objects alone, and
//! with the arm and hand at the scene's start joints as every observed frame has them), the
//! robot self filter on that frame, and the physics step. Medians over repeated runs, one
//! process, so the figures compare with each other.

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
        "{:<24} {:>8} {:>14} {:>16} {:>16} {:>18}",
        "scene", "parts", "render (ms)", "with arm (ms)", "self filter (ms)", "physics step (µs)"
    );
    let robot = trex_robot::Robot::ur5e();
    let base = nalgebra::Isometry3::identity();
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
        let q = scene.robot.start.clone().unwrap_or_else(|| robot.home());
        let mut seen = world.drawables(true);
        seen.extend(trex_sim::render::arm(&robot, &base, &q));
        let mut frame = render(&camera, &scene.table, &seen, None);
        let arm_ms = median(
            (0..7)
                .map(|_| {
                    let t = Instant::now();
                    frame = std::hint::black_box(render(&camera, &scene.table, &seen, None));
                    t.elapsed().as_secs_f64() * 1e3
                })
                .collect(),
        );
        let filter_ms = median(
            (0..7)
                .map(|_| {
                    let mut f = frame.clone();
                    let t = Instant::now();
                    std::hint::black_box(trex_render::arm::self_filter(
                        &mut f, &robot, &base, &q, None,
                    ));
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
            "{:<24} {:>8} {:>14.1} {:>16.1} {:>16.2} {:>18.1}",
            scene.name,
            parts.len(),
            render_ms,
            arm_ms,
            filter_ms,
            step_us
        );
    }
}
