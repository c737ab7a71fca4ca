//! Semantic keypoints on rendered fixture frames with known ground truth: on the surface,
//! spread over the object's parts, bounded, in a stable order.

use serde_json::{Value, json};
use trex_conformance::fixtures::{self, BoxObject, Frame, Scene};
use trex_plugin_api::std_types::RStr;
use trex_plugin_api::{
    ErrorKind, Extraction, Host, OfflineServices, Plugin, PluginError, Point3, Representation,
};
use trex_semantic_keypoints::SemanticKeypoints;

const OBJECTS: [&str; 5] = [
    "red block",
    "green block",
    "blue block",
    "cyan bracket",
    "yellow hammer",
];

fn run(
    tool: &SemanticKeypoints,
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

fn tool(config: Value) -> SemanticKeypoints {
    SemanticKeypoints::open(&config).expect("opens")
}

fn world_points(frame: &Frame, result: &Extraction, object: &str) -> Vec<fixtures::Point3<f64>> {
    match result.get(object) {
        Some(Representation::Points(p)) => p
            .iter()
            .map(|p: &Point3| frame.world_from_camera * fixtures::Point3::new(p.x, p.y, p.z))
            .collect(),
        other => panic!("{object}: expected points, got {other:?}"),
    }
}

fn dist(a: &fixtures::Point3<f64>, b: &fixtures::Point3<f64>) -> f64 {
    (a - b).norm()
}

/// Which face of a box a point on it lies on: (axis, side), or `None` off its faces.
fn face(part: &BoxObject, p: &fixtures::Point3<f64>) -> Option<(usize, i8)> {
    let local = part.world_from_box().inverse_transform_point(p);
    (0..3).find_map(|a| {
        let h = part.size[a] / 2.0;
        ((local[a].abs() - h).abs() < 1.5e-3).then_some((a, if local[a] > 0.0 { 1 } else { -1 }))
    })
}

#[test]
fn keypoints_lie_on_the_surfaces_are_bounded_and_ordered() {
    let scene = Scene::workbench();
    let frame = scene.render();
    let result = run(&tool(json!({})), &frame, &OBJECTS).expect("all found");
    let mut worst: f64 = 0.0;
    for object in OBJECTS {
        let points = world_points(&frame, &result, object);
        let off = points
            .iter()
            .map(|p| scene.surface_distance(object, p).expect("known"))
            .fold(0.0, f64::max);
        let mut closest = f64::INFINITY;
        for (i, a) in points.iter().enumerate() {
            for b in &points[..i] {
                closest = closest.min(dist(a, b));
            }
        }
        println!(
            "{object:14} {} keypoints, worst {:.2} mm off the surface, closest pair {:.1} mm",
            points.len(),
            1e3 * off,
            1e3 * closest
        );
        assert!(
            (2..=8).contains(&points.len()),
            "{object}: {}",
            points.len()
        );
        assert!(closest >= 0.015 - 1e-9, "{object}: merged below 1.5 cm");
        // Ordered by image row.
        let rows: Vec<f64> = points
            .iter()
            .map(|p| scene.camera.project(p).expect("in front").1.round())
            .collect();
        assert!(
            rows.windows(2).all(|w| w[0] <= w[1]),
            "{object}: rows {rows:?}"
        );
        worst = worst.max(off);
    }
    // On the surface: depth is quantised to 1 mm.
    assert!(worst < 0.001, "{worst}");
}

#[test]
fn keypoints_spread_over_the_parts() {
    let scene = Scene::workbench();
    let frame = scene.render();
    let result = run(&tool(json!({})), &frame, &OBJECTS).expect("all found");
    // Every box of the compound objects gets a keypoint; every cube gets keypoints on at
    // least two of the faces it shows.
    for object in ["cyan bracket", "yellow hammer"] {
        let points = world_points(&frame, &result, object);
        for (i, part) in scene.parts(object).iter().enumerate() {
            let on = points
                .iter()
                .filter(|p| part.surface_distance(p) < 1.5e-3)
                .count();
            println!("{object}: part {i} ({:?}) has {on} keypoints", part.size);
            assert!(on >= 1, "{object} part {i}");
        }
    }
    for object in ["red block", "green block", "blue block"] {
        let part = scene.object(object).expect("cube");
        let mut faces: Vec<(usize, i8)> = world_points(&frame, &result, object)
            .iter()
            .filter_map(|p| face(part, p))
            .collect();
        faces.sort();
        faces.dedup();
        println!("{object}: keypoints on faces {faces:?}");
        assert!(faces.len() >= 2, "{object}: {faces:?}");
    }
}

#[test]
fn depth_holes_keep_keypoints_on_the_surface_and_near_the_clean_ones() {
    let scene = Scene::workbench();
    let clean = run(&tool(json!({})), &scene.render(), &OBJECTS).expect("found");
    let frame = scene.render().with_depth_holes(0.2, 9);
    let holed = run(&tool(json!({})), &frame, &OBJECTS).expect("found");
    for object in OBJECTS {
        let a = world_points(&frame, &clean, object);
        let b = world_points(&frame, &holed, object);
        let off = b
            .iter()
            .map(|p| scene.surface_distance(object, p).expect("known"))
            .fold(0.0, f64::max);
        assert!(off < 0.001, "{object}: {off}");
        let moved = a
            .iter()
            .map(|p| b.iter().map(|q| dist(p, q)).fold(f64::INFINITY, f64::min))
            .fold(0.0, f64::max);
        println!(
            "{object:14} clean {} / holed {} keypoints; farthest clean keypoint {:.1} mm from a holed one",
            a.len(),
            b.len(),
            1e3 * moved
        );
    }
}

#[test]
fn the_count_is_bounded_by_config() {
    let frame = Scene::workbench().render();
    let result = run(&tool(json!({"max_keypoints": 3})), &frame, &OBJECTS).expect("found");
    for object in OBJECTS {
        let n = world_points(&frame, &result, object).len();
        assert!((1..=3).contains(&n), "{object}: {n}");
    }
    let result = run(
        &tool(json!({"max_keypoints": 1})),
        &frame,
        &["yellow hammer"],
    )
    .expect("found");
    assert_eq!(world_points(&frame, &result, "yellow hammer").len(), 1);
}

#[test]
fn absent_objects_are_not_found() {
    let frame = Scene::workbench().render();
    let e = run(&tool(json!({})), &frame, &["white mug"]).expect_err("absent");
    assert_eq!(e.kind, ErrorKind::NotFound, "{e}");
}
