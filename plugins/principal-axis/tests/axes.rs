//! Principal axes on rendered fixture frames with known ground truth: within 5° of the true
//! axis (the bar), signed by the configured rule.

use serde_json::{Value, json};
use trex_conformance::fixtures::{BoxObject, Frame, Scene, Vector3, compound, with_depth_noise};
use trex_plugin_api::std_types::RStr;
use trex_plugin_api::{
    ErrorKind, Extraction, Host, OfflineServices, Plugin, PluginError, Representation,
};
use trex_principal_axis::PrincipalAxis;

const TOLERANCE_DEG: f64 = 5.0;

fn run(tool: &PrincipalAxis, frame: &Frame, objects: &[&str]) -> Result<Extraction, PluginError> {
    let names: Vec<RStr<'_>> = objects.iter().map(|o| RStr::from(*o)).collect();
    let request = frame.request(&names, "");
    request.check_frame()?;
    let services = OfflineServices;
    let handle = services.handle();
    // Every object or a not found, as the tests expect; partial results: the kit.
    trex_conformance::all_found(tool.extract(&request, &Host::new(&handle)))
}

fn tool(config: Value) -> PrincipalAxis {
    PrincipalAxis::open(&config).expect("opens")
}

/// The unit direction of the object's vector, camera frame.
fn direction(result: &Extraction, object: &str) -> [f64; 3] {
    let Some(Representation::Vectors(v)) = result.get(object) else {
        panic!("{object}: expected vectors, got {:?}", result.get(object));
    };
    assert_eq!(v.len(), 1);
    let d = [
        v[0].end.x - v[0].start.x,
        v[0].end.y - v[0].start.y,
        v[0].end.z - v[0].start.z,
    ];
    let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    d.map(|c| c / n)
}

/// The angle in degrees between a camera-frame direction and a world-frame one.
fn angle_deg(scene: &Scene, camera_dir: [f64; 3], world_dir: impl Into<Vector3<f64>>) -> f64 {
    let truth = scene
        .camera
        .world_from_camera
        .inverse_transform_vector(&world_dir.into());
    let c: f64 = (0..3).map(|i| camera_dir[i] * truth[i]).sum();
    c.clamp(-1.0, 1.0).acos().to_degrees()
}

#[test]
fn bars_at_every_yaw_are_within_5_degrees() {
    let mut worst: f64 = 0.0;
    for k in 0..12 {
        let yaw = f64::from(k) * std::f64::consts::PI / 12.0;
        let bar = BoxObject::new(
            "red bar",
            [0.45, 0.0, 0.015],
            [0.20, 0.03, 0.03],
            yaw,
            [200, 30, 30],
        );
        let scene = Scene::on_table(vec![bar.clone()]);
        let frame = scene.render();
        let result = run(&tool(json!({})), &frame, &["red bar"]).expect("found");
        // A bar has no thicker end: compare as lines (either sign).
        let a = angle_deg(&scene, direction(&result, "red bar"), bar.axis(0));
        let err = a.min(180.0 - a);
        println!("bar yaw {:5.1}°: axis error {err:.2}°", yaw.to_degrees());
        worst = worst.max(err);
    }
    println!("worst bar axis error {worst:.2}°");
    assert!(worst < TOLERANCE_DEG, "{worst}°");
}

/// A hammer like the workbench's, turned by `yaw` about its own origin.
fn hammer_scene(yaw: f64) -> Scene {
    Scene::on_table(compound(
        "yellow hammer",
        [0.50, 0.0, 0.0125],
        yaw,
        [220, 190, 30],
        &[
            ([0.0, 0.0, 0.0], [0.18, 0.025, 0.025]),
            ([0.1075, 0.0, 0.005], [0.035, 0.08, 0.035]),
        ],
    ))
}

#[test]
fn the_hammer_points_to_its_head_within_5_degrees() {
    let mut worst: f64 = 0.0;
    for k in 0..8 {
        let yaw = f64::from(k) * std::f64::consts::PI / 4.0 + 0.2;
        let scene = hammer_scene(yaw);
        let frame = scene.render();
        let result = run(
            &tool(json!({"orient": "thicker_end"})),
            &frame,
            &["yellow hammer"],
        )
        .expect("found");
        let handle = scene.object("yellow hammer").expect("hammer");
        // The head is at the handle's +x end.
        let err = angle_deg(&scene, direction(&result, "yellow hammer"), handle.axis(0));
        println!(
            "hammer yaw {:5.1}°: handle-to-head error {err:.2}° (score {:.2})",
            yaw.to_degrees(),
            result.objects[0].score.into_option().unwrap_or(f64::NAN)
        );
        worst = worst.max(err);
    }
    println!("worst hammer error {worst:.2}°");
    assert!(worst < TOLERANCE_DEG, "{worst}°");
}

#[test]
fn the_workbench_hammer_with_depth_holes_and_noise() {
    let scene = Scene::workbench();
    let frames = [
        ("20% depth holes", scene.render().with_depth_holes(0.2, 11)),
        (
            "2 mm depth noise",
            with_depth_noise(scene.render(), 0.002, 12),
        ),
    ];
    for (label, frame) in frames {
        let result =
            run(&tool(json!({})), &frame, &["yellow hammer", "cyan bracket"]).expect("found");
        let handle = scene.object("yellow hammer").expect("hammer");
        let err = angle_deg(&scene, direction(&result, "yellow hammer"), handle.axis(0));
        println!("workbench hammer, {label}: {err:.2}°");
        assert!(err < TOLERANCE_DEG, "{label}: {err}°");
    }
}

#[test]
fn an_upright_box_points_up() {
    let bottle = BoxObject::new(
        "blue bottle",
        [0.45, 0.05, 0.08],
        [0.04, 0.04, 0.16],
        0.3,
        [40, 60, 200],
    );
    let scene = Scene::on_table(vec![bottle]);
    let frame = scene.render();
    for (rule, want) in [("up", [0.0, 0.0, 1.0]), ("down", [0.0, 0.0, -1.0])] {
        let result = run(&tool(json!({"orient": rule})), &frame, &["blue bottle"]).expect("found");
        let err = angle_deg(&scene, direction(&result, "blue bottle"), want);
        println!("upright box, orient = {rule}: {err:.2}°");
        assert!(err < TOLERANCE_DEG, "{rule}: {err}°");
    }
}

#[test]
fn away_from_the_camera() {
    // A bar along world x, which the camera (at +x, looking along -x) sees end-on-ish.
    let bar = BoxObject::new(
        "green bar",
        [0.45, 0.05, 0.015],
        [0.20, 0.03, 0.03],
        0.0,
        [30, 170, 60],
    );
    let scene = Scene::on_table(vec![bar]);
    let frame = scene.render();
    let result = run(
        &tool(json!({"orient": "away_from_camera"})),
        &frame,
        &["green bar"],
    )
    .expect("found");
    let err = angle_deg(&scene, direction(&result, "green bar"), [-1.0, 0.0, 0.0]);
    println!("bar along world x, away from the camera: {err:.2}°");
    assert!(err < TOLERANCE_DEG, "{err}°");
    let result = run(
        &tool(json!({"orient": "towards_camera"})),
        &frame,
        &["green bar"],
    )
    .expect("found");
    assert!(angle_deg(&scene, direction(&result, "green bar"), [1.0, 0.0, 0.0]) < TOLERANCE_DEG);
}

#[test]
fn cubes_have_a_low_score_and_a_strict_threshold_refuses_them() {
    let frame = Scene::blocks().render();
    let result = run(
        &tool(json!({})),
        &frame,
        &["red block", "green block", "blue block"],
    )
    .expect("found");
    for o in result.objects.iter() {
        let score = o.score.into_option().unwrap_or(f64::NAN);
        println!("{}: score {score:.2}", o.object);
        assert!(score < 0.2, "a cube has no long axis: {score}");
    }
    let e = run(
        &tool(json!({"min_elongation": 0.3})),
        &frame,
        &["red block"],
    )
    .expect_err("no axis");
    assert_eq!(e.kind, ErrorKind::NotFound, "{e}");
    assert!(e.message.contains("elongation"), "{e}");
}

#[test]
fn absent_objects_and_missing_depth_are_refused() {
    let frame = Scene::workbench().render();
    let e = run(&tool(json!({})), &frame, &["purple hammer"]).expect_err("absent");
    assert_eq!(e.kind, ErrorKind::NotFound, "{e}");
    let e = run(&tool(json!({})), &frame, &["hammer"]).expect_err("no colour");
    assert_eq!(e.kind, ErrorKind::BadInput, "{e}");
    let e = run(&tool(json!({})), &frame.empty_depth(), &["yellow hammer"]).expect_err("no depth");
    assert_eq!(e.kind, ErrorKind::NotFound, "{e}");
}
