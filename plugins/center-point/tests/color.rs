//! The colour backend on rendered fixture frames with known ground truth.

use serde_json::json;
use std::time::Instant;
use trex_center_point::CenterPoint;
use trex_conformance::fixtures::{Frame, Scene};
use trex_conformance::not_found_reason;
use trex_plugin_api::std_types::RStr;
use trex_plugin_api::{
    ErrorKind, Extraction, Host, OfflineServices, Plugin, PluginError, Point3, Representation, Roi,
};

const BLOCKS: [&str; 3] = ["red block", "green block", "blue block"];

/// The accuracy the task asks for: within 2 cm of each block's top-face centre.
const TOLERANCE_M: f64 = 0.02;

fn run(
    tool: &CenterPoint,
    frame: &Frame,
    objects: &[&str],
    roi: Option<Roi>,
) -> Result<Extraction, PluginError> {
    let names: Vec<RStr<'_>> = objects.iter().map(|o| RStr::from(*o)).collect();
    let mut request = frame.request(&names, "");
    request.roi = roi.into();
    request.check_frame()?;
    let services = OfflineServices;
    let handle = services.handle();
    tool.extract(&request, &Host::new(&handle))
}

fn color_tool() -> CenterPoint {
    CenterPoint::open(&json!({"backend": "color"})).expect("the default config opens")
}

fn the_point(result: &Extraction, object: &str) -> Point3 {
    match result.get(object) {
        Some(Representation::Points(points)) if points.len() == 1 => points[0],
        other => panic!("{object}: expected one point, got {other:?}"),
    }
}

/// A camera-frame answer in the world frame.
fn to_world(frame: &Frame, p: Point3) -> trex_geometry::Point3<f64> {
    frame.world_from_camera * trex_geometry::Point3::new(p.x, p.y, p.z)
}

/// Each block's error to its top-face centre, metres, printed.
fn errors(scene: &Scene, frame: &Frame, result: &Extraction, label: &str) -> Vec<f64> {
    BLOCKS
        .iter()
        .map(|block| {
            let world = to_world(frame, the_point(result, block));
            let truth = scene.truth_top_center(block).expect("a block of the scene");
            let d = world - truth;
            let err = d.norm();
            println!(
                "{label}: {block:12} error {:5.1} mm (dx {:+5.1}, dy {:+5.1}, dz {:+5.1} mm)",
                1e3 * err,
                1e3 * d[0],
                1e3 * d[1],
                1e3 * d[2]
            );
            err
        })
        .collect()
}

#[test]
fn block_centres_are_within_2cm_of_the_top_faces() {
    let scene = Scene::blocks();
    let frame = scene.render();
    let result = run(&color_tool(), &frame, &BLOCKS, None).expect("all three blocks found");
    assert_eq!(
        result.problems(trex_plugin_api::RepresentationKind::Points, &BLOCKS),
        Vec::<String>::new()
    );
    for err in errors(&scene, &frame, &result, "clean") {
        assert!(err < TOLERANCE_M, "{err} m");
    }
}

#[test]
fn twenty_percent_depth_holes_do_not_move_the_centres() {
    let scene = Scene::blocks();
    let frame = scene.render().with_depth_holes(0.2, 7);
    let result = run(&color_tool(), &frame, &BLOCKS, None).expect("all three blocks found");
    for err in errors(&scene, &frame, &result, "20% holes") {
        assert!(err < TOLERANCE_M, "{err} m");
    }
}

#[test]
fn a_region_of_interest_limits_the_search() {
    let scene = Scene::blocks();
    let frame = scene.render();
    let tool = color_tool();
    // A region around the red block only: the red block is found, the blue one is not.
    let (u, v) = scene
        .camera
        .project(&scene.truth_top_center("red block").expect("red"))
        .expect("in view");
    let roi = Roi {
        x: (u - 60.0) as u32,
        y: (v - 60.0) as u32,
        width: 120,
        height: 120,
    };
    let inside = run(&tool, &frame, &["red block"], Some(roi)).expect("red inside the region");
    let full = run(&tool, &frame, &["red block"], None).expect("red");
    assert_eq!(
        the_point(&inside, "red block"),
        the_point(&full, "red block")
    );
    let outside = run(&tool, &frame, &["blue block"], Some(roi));
    let why = not_found_reason(&outside, "blue block");
    assert!(why.contains("search region"), "{why}");
}

#[test]
fn an_absent_object_is_missing_and_the_others_are_answered() {
    let frame = Scene::blocks().render();
    let answer = run(&color_tool(), &frame, &["red block", "yellow block"], None);
    let why = not_found_reason(&answer, "yellow block");
    assert_eq!(why, "no yellow pixels in the search region");
    let alone = run(&color_tool(), &frame, &["red block"], None).expect("red");
    let answer = answer.expect("a partial result");
    assert_eq!(
        the_point(&answer, "red block"),
        the_point(&alone, "red block")
    );
}

#[test]
fn an_object_without_a_colour_is_bad_input() {
    let frame = Scene::blocks().render();
    let e = run(&color_tool(), &frame, &["red block", "mug"], None).expect_err("mug has no colour");
    assert_eq!(e.kind, ErrorKind::BadInput, "{e}");
    assert!(
        e.message.contains("cannot tell what 'mug' looks like"),
        "{e}"
    );
    assert!(e.message.contains("colors.\"mug\""), "{e}");
}

#[test]
fn a_configured_range_names_an_object_without_a_colour_word() {
    let scene = Scene::blocks();
    let frame = scene.render();
    let tool = CenterPoint::open(
        &json!({"colors": {"mug": {"h_min": 200, "h_max": 255, "s_min": 0.3, "v_min": 0.12}}}),
    )
    .expect("opens");
    let mug = run(&tool, &frame, &["mug"], None).expect("the blue block, configured as 'mug'");
    let blue = run(&color_tool(), &frame, &["blue block"], None).expect("blue");
    assert_eq!(the_point(&mug, "mug"), the_point(&blue, "blue block"));
}

#[test]
fn no_depth_is_not_found() {
    let frame = Scene::blocks().render().empty_depth();
    let why = not_found_reason(
        &run(&color_tool(), &frame, &["red block"], None),
        "red block",
    );
    assert!(why.contains("depth"), "{why}");
}

#[test]
fn too_small_regions_are_not_found() {
    let frame = Scene::blocks().render();
    let tool = CenterPoint::open(&json!({"min_area_px": 100000})).expect("opens");
    let why = not_found_reason(&run(&tool, &frame, &["red block"], None), "red block");
    assert!(why.contains("min_area_px"), "{why}");
}

#[test]
fn answers_are_deterministic_and_repeated_names_answered_once() {
    let frame = Scene::blocks().render().with_depth_holes(0.2, 3);
    let tool = color_tool();
    let first = run(&tool, &frame, &BLOCKS, None).expect("found");
    for _ in 0..3 {
        assert_eq!(run(&tool, &frame, &BLOCKS, None).expect("found"), first);
    }
    let twice = run(&tool, &frame, &["red block", "red block"], None).expect("found");
    assert_eq!(twice.objects.len(), 1);
}

#[test]
fn timing_on_640x480() {
    // Debug builds are ~10x slower; the 10 ms goal is for release (`cargo test --release`).
    let frame = Scene::blocks().render();
    let tool = color_tool();
    let mut times: Vec<f64> = (0..21)
        .map(|_| {
            let start = Instant::now();
            run(&tool, &frame, &BLOCKS, None).expect("found");
            start.elapsed().as_secs_f64()
        })
        .collect();
    let median = trex_geometry::median(&mut times).expect("21 calls timed");
    println!(
        "median {:.2} ms per call (3 objects, 640x480)",
        1e3 * median
    );
    if !cfg!(debug_assertions) {
        assert!(median < 0.010, "median {median} s");
    }
}
