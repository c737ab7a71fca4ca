//! Uniform keypoints on rendered fixture frames with known ground truth: on the surface,
//! separated by the spacing, covering what is visible.

use serde_json::json;
use trex_conformance::fixtures::{self, Frame, Scene};
use trex_plugin_api::std_types::RStr;
use trex_plugin_api::{
    ErrorKind, Extraction, Host, OfflineServices, Plugin, PluginError, Point3, Representation,
};
use trex_uniform_keypoints::UniformKeypoints;

const OBJECTS: [&str; 5] = [
    "red block",
    "green block",
    "blue block",
    "cyan bracket",
    "yellow hammer",
];
const SPACING_M: f64 = 0.02;

fn run(
    tool: &UniformKeypoints,
    frame: &Frame,
    objects: &[&str],
) -> Result<Extraction, PluginError> {
    let names: Vec<RStr<'_>> = objects.iter().map(|o| RStr::from(*o)).collect();
    let request = frame.request(&names, "");
    request.check_frame()?;
    let services = OfflineServices;
    let handle = services.handle();
    // Every object or a not found, as the tests expect; partial results: the kit.
    trex_conformance::all_found(tool.extract(&request, &Host::new(&handle)))
}

fn points<'a>(result: &'a Extraction, object: &str) -> &'a [Point3] {
    match result.get(object) {
        Some(Representation::Points(p)) => p.as_slice(),
        other => panic!("{object}: expected points, got {other:?}"),
    }
}

fn world(frame: &Frame, p: &Point3) -> fixtures::Point3<f64> {
    frame.world_from_camera * fixtures::Point3::new(p.x, p.y, p.z)
}

fn dist(a: &fixtures::Point3<f64>, b: &fixtures::Point3<f64>) -> f64 {
    (a - b).norm()
}

/// Checks one frame's answer and returns (worst off-surface distance, worst coverage gap).
fn check(scene: &Scene, frame: &Frame, result: &Extraction, label: &str) -> (f64, f64) {
    let (mut off, mut gap) = (0.0f64, 0.0f64);
    for object in OBJECTS {
        let keypoints: Vec<fixtures::Point3<f64>> = points(result, object)
            .iter()
            .map(|p| world(frame, p))
            .collect();
        let worst_off = keypoints
            .iter()
            .map(|k| scene.surface_distance(object, k).expect("known"))
            .fold(0.0, f64::max);
        let mut closest = f64::INFINITY;
        for (i, a) in keypoints.iter().enumerate() {
            for b in &keypoints[..i] {
                closest = closest.min(dist(a, b));
            }
        }
        // Coverage: every pixel inside the object's silhouette is within reach of a
        // keypoint. "Inside": it and its four neighbours see this object's surface (above the
        // table, which touches the boxes' bottoms). The one-pixel rim is left out because the
        // tool erodes it (flying pixels on real sensors), and a face seen at a grazing angle
        // is all rim.
        let on = |u: u32, v: u32| {
            frame.world_point(u, v).is_some_and(|p| {
                p.z > 0.002 && scene.surface_distance(object, &p).expect("known") < 0.001
            })
        };
        let mut worst_gap = 0.0f64;
        for v in 1..frame.height - 1 {
            for u in 1..frame.width - 1 {
                let Some(p) = frame.world_point(u, v) else {
                    continue;
                };
                if on(u, v) && on(u - 1, v) && on(u + 1, v) && on(u, v - 1) && on(u, v + 1) {
                    let nearest = keypoints
                        .iter()
                        .map(|k| dist(k, &p))
                        .fold(f64::INFINITY, f64::min);
                    worst_gap = worst_gap.max(nearest);
                }
            }
        }
        println!(
            "{label}: {object:14} {:3} keypoints, worst {:.2} mm off the surface, closest pair {:.1} mm, coverage gap {:.1} mm",
            keypoints.len(),
            1e3 * worst_off,
            1e3 * closest,
            1e3 * worst_gap
        );
        assert!(closest >= SPACING_M - 1e-9, "{object}: {closest}");
        off = off.max(worst_off);
        gap = gap.max(worst_gap);
    }
    (off, gap)
}

#[test]
fn keypoints_lie_on_the_surfaces_spaced_and_covering() {
    let scene = Scene::workbench();
    let frame = scene.render();
    let tool =
        UniformKeypoints::open(&json!({"spacing_m": SPACING_M, "max_points_per_object": 200}))
            .expect("opens");
    let result = run(&tool, &frame, &OBJECTS).expect("all found");
    let (off, gap) = check(&scene, &frame, &result, "clean");
    // On the surface: depth is quantised to 1 mm.
    assert!(off < 0.001, "{off}");
    // Everything within the spacing of a keypoint, plus the eroded rim (1 px ≈ 1.3 mm here,
    // more where a face is seen obliquely).
    assert!(gap < SPACING_M + 0.003, "{gap}");
}

#[test]
fn depth_holes_leave_keypoints_on_the_surfaces() {
    let scene = Scene::workbench();
    let frame = scene.render().with_depth_holes(0.2, 5);
    let tool =
        UniformKeypoints::open(&json!({"spacing_m": SPACING_M, "max_points_per_object": 200}))
            .expect("opens");
    let result = run(&tool, &frame, &OBJECTS).expect("all found");
    let (off, _) = check(&scene, &frame, &result, "20% holes");
    assert!(off < 0.001, "{off}");
}

#[test]
fn the_budget_bounds_the_count() {
    let frame = Scene::workbench().render();
    let tool = UniformKeypoints::open(&json!({"spacing_m": 0.005, "max_points_per_object": 10}))
        .expect("opens");
    let result = run(&tool, &frame, &OBJECTS).expect("all found");
    for object in OBJECTS {
        let n = points(&result, object).len();
        assert!((1..=10).contains(&n), "{object}: {n}");
    }
}

#[test]
fn absent_objects_are_not_found() {
    let frame = Scene::workbench().render();
    let tool = UniformKeypoints::open(&json!({})).expect("opens");
    let e = run(&tool, &frame, &["red block", "white mug"]).expect_err("no white mug");
    assert_eq!(e.kind, ErrorKind::NotFound, "{e}");
    assert_eq!(e.object(), Some("white mug"));
}
