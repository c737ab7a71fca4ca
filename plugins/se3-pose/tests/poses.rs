//! 6D poses on rendered fixture frames with known ground truth: within 1 cm and 5° for the
//! non-symmetric objects (the bar), a surface match for symmetric cubes, and `not
//! found` rather than a wrong pose.

use serde_json::{Value, json};
use std::path::Path;
use trex_conformance::fixtures::{
    Frame, Isometry3, PlyEncoding, Scene, compound, with_depth_noise, write_ply,
};
use trex_geometry::isometry_from_row_major;
use trex_plugin_api::std_types::RStr;
use trex_plugin_api::{
    ErrorKind, Extraction, Host, OfflineServices, Plugin, PluginError, Representation,
};
use trex_se3_pose::Se3Pose;

const TRANSLATION_TOLERANCE_M: f64 = 0.01;
const ROTATION_TOLERANCE_DEG: f64 = 5.0;

fn run(tool: &Se3Pose, frame: &Frame, objects: &[&str]) -> Result<Extraction, PluginError> {
    let names: Vec<RStr<'_>> = objects.iter().map(|o| RStr::from(*o)).collect();
    let request = frame.request(&names, "");
    request.check_frame()?;
    let services = OfflineServices;
    let handle = services.handle();
    // Every object or a not found, as the tests expect; partial results: the kit.
    trex_conformance::all_found(tool.extract(&request, &Host::new(&handle)))
}

/// Writes the model of `object` (sampled from the scene's own boxes, in its object frame)
/// to `dir/<file>` and returns the path as a string for the config.
fn model_file(
    scene: &Scene,
    object: &str,
    dir: &Path,
    file: &str,
    encoding: PlyEncoding,
) -> String {
    let samples = scene.model_surface(object, 0.002).expect("a scene object");
    let path = dir.join(file);
    write_ply(&path, &samples, encoding).expect("PLY written");
    path.display().to_string()
}

fn tool_for(scene: &Scene, dir: &Path, extra: Value) -> Se3Pose {
    let mut config = json!({"models": {
        "cyan bracket": model_file(scene, "cyan bracket", dir, "bracket.ply", PlyEncoding::BinaryLittleEndian),
        "yellow hammer": model_file(scene, "yellow hammer", dir, "hammer.ply", PlyEncoding::Ascii),
        "red block": model_file(scene, "red block", dir, "cube.ply", PlyEncoding::BinaryLittleEndian),
        "green block": {"path": dir.join("cube_mm.ply").display().to_string(), "scale": 0.001},
    }});
    // The same cube in millimetres, to exercise `scale`.
    let mm: Vec<_> = scene
        .model_surface("red block", 0.002)
        .expect("cube")
        .into_iter()
        .map(|mut s| {
            s.point = s.point.map(|v| v * 1000.0);
            s
        })
        .collect();
    write_ply(&dir.join("cube_mm.ply"), &mm, PlyEncoding::Ascii).expect("PLY written");
    if let (Some(c), Value::Object(extra)) = (config.as_object_mut(), extra) {
        c.extend(extra);
    }
    Se3Pose::open(&config).unwrap_or_else(|e| panic!("opens: {e}"))
}

fn pose(result: &Extraction, object: &str) -> Isometry3<f64> {
    match result.get(object) {
        Some(Representation::Pose(p)) => {
            isometry_from_row_major(&p.matrix).unwrap_or_else(|e| panic!("{object}: {e}"))
        }
        other => panic!("{object}: expected a pose, got {other:?}"),
    }
}

/// Translation (m) and rotation (degrees) between an estimated and a true pose.
fn errors(estimate: &Isometry3<f64>, truth: &Isometry3<f64>) -> (f64, f64) {
    let dt = (estimate.translation.vector - truth.translation.vector).norm();
    let angle = estimate.rotation.angle_to(&truth.rotation).to_degrees();
    (dt, angle)
}

fn check(scene: &Scene, frame: &Frame, tool: &Se3Pose, object: &str, label: &str) -> (f64, f64) {
    let result = run(tool, frame, &[object]).unwrap_or_else(|e| panic!("{label} {object}: {e}"));
    let truth = scene.truth_pose_in_camera(object).expect("known");
    let (dt, da) = errors(&pose(&result, object), &truth);
    println!(
        "{label}: {object:14} translation error {:5.2} mm, rotation error {da:5.2}°, score {:.3}",
        1e3 * dt,
        result.objects[0].score.into_option().unwrap_or(f64::NAN)
    );
    (dt, da)
}

#[test]
fn the_workbench_bracket_and_hammer_within_1cm_and_5deg() {
    let dir = tempfile::tempdir().expect("temp dir");
    let scene = Scene::workbench();
    let tool = tool_for(&scene, dir.path(), json!({}));
    let frames = [
        ("clean", scene.render()),
        ("20% holes", scene.render().with_depth_holes(0.2, 3)),
        ("2 mm noise", with_depth_noise(scene.render(), 0.002, 4)),
    ];
    for (label, frame) in frames {
        for object in ["cyan bracket", "yellow hammer"] {
            let (dt, da) = check(&scene, &frame, &tool, object, label);
            assert!(
                dt < TRANSLATION_TOLERANCE_M && da < ROTATION_TOLERANCE_DEG,
                "{label} {object}"
            );
        }
    }
}

#[test]
fn the_bracket_at_many_poses_within_1cm_and_5deg() {
    let dir = tempfile::tempdir().expect("temp dir");
    let reference = Scene::workbench();
    let tool = tool_for(&reference, dir.path(), json!({}));
    let (mut worst_t, mut worst_r) = (0.0f64, 0.0f64);
    for k in 0..12 {
        let yaw = f64::from(k) * std::f64::consts::TAU / 12.0 + 0.1;
        let (x, y) = (
            0.40 + 0.05 * f64::from(k % 3),
            -0.08 + 0.06 * f64::from(k % 4),
        );
        let scene = Scene::on_table(compound(
            "cyan bracket",
            [x, y, 0.015],
            yaw,
            [20, 180, 190],
            &[
                ([0.0, 0.0, 0.0], [0.12, 0.03, 0.03]),
                ([-0.045, 0.0525, 0.0], [0.03, 0.075, 0.03]),
            ],
        ));
        let label = format!("yaw {:5.1}° at ({x:.2}, {y:.2})", yaw.to_degrees());
        let (dt, da) = check(&scene, &scene.render(), &tool, "cyan bracket", &label);
        worst_t = worst_t.max(dt);
        worst_r = worst_r.max(da);
    }
    println!("bracket worst: {:.2} mm, {worst_r:.2}°", 1e3 * worst_t);
    assert!(worst_t < TRANSLATION_TOLERANCE_M && worst_r < ROTATION_TOLERANCE_DEG);
}

#[test]
fn symmetric_cubes_land_on_their_surfaces() {
    let dir = tempfile::tempdir().expect("temp dir");
    let scene = Scene::workbench();
    let tool = tool_for(&scene, dir.path(), json!({}));
    let frame = scene.render();
    let result = run(&tool, &frame, &["red block", "green block"]).expect("found");
    for object in ["red block", "green block"] {
        // ADD-S: the mean distance from the posed model to the true surface. A cube has 24
        // right answers; any of them puts the model on the cube.
        let estimate = pose(&result, object);
        let world_from_object = frame.world_from_camera * estimate;
        let samples = scene.model_surface(object, 0.005).expect("cube");
        let mean: f64 = samples
            .iter()
            .map(|s| {
                scene
                    .surface_distance(object, &(world_from_object * s.point))
                    .expect("known")
            })
            .sum::<f64>()
            / samples.len() as f64;
        println!(
            "{object}: mean model-to-surface distance {:.2} mm",
            1e3 * mean
        );
        assert!(mean < 0.003, "{object}: {mean}");
    }
}

#[test]
fn a_wrong_model_is_not_found_rather_than_a_wrong_pose() {
    let dir = tempfile::tempdir().expect("temp dir");
    let scene = Scene::workbench();
    let bracket = model_file(
        &scene,
        "cyan bracket",
        dir.path(),
        "bracket.ply",
        PlyEncoding::BinaryLittleEndian,
    );
    let hammer = model_file(
        &scene,
        "yellow hammer",
        dir.path(),
        "hammer.ply",
        PlyEncoding::BinaryLittleEndian,
    );
    // The red cube's points against the bracket's model, the bracket's against the hammer's.
    let tool = Se3Pose::open(&json!({"models": {"red block": bracket, "cyan bracket": hammer}}))
        .expect("opens");
    let frame = scene.render();
    for object in ["red block", "cyan bracket"] {
        let e = run(&tool, &frame, &[object]).expect_err("a wrong model");
        println!("{object} with a wrong model: {e}");
        assert_eq!(e.kind, ErrorKind::NotFound, "{e}");
        assert!(e.message.contains("fits poorly"), "{e}");
    }
}

#[test]
fn unknown_ids_and_absent_objects_are_refused() {
    let dir = tempfile::tempdir().expect("temp dir");
    let scene = Scene::workbench();
    let tool = tool_for(&scene, dir.path(), json!({}));
    let frame = Scene::blocks().render();
    let e = run(&tool, &frame, &["blue block"]).expect_err("no model for it");
    assert_eq!(e.kind, ErrorKind::BadInput, "{e}");
    assert!(e.message.contains("no model for 'blue block'"), "{e}");
    let e = run(&tool, &frame, &["cyan bracket"]).expect_err("not in the blocks scene");
    assert_eq!(e.kind, ErrorKind::NotFound, "{e}");
}

/// The bundled plush toy (host/tasks/scenes/plush-toys-upright.toml) lying on its right side:
/// body, head and a 2 cm snout, the only part that tells its front from its back. Parts are
/// (centre, size) in the lying toy's frame (x its facing, y from head to feet, z up).
const LYING_TOY: [([f64; 3], [f64; 3]); 3] = [
    ([0.0, 0.02, 0.0], [0.05, 0.065, 0.07]),
    ([0.0, -0.0325, 0.0], [0.035, 0.04, 0.045]),
    ([0.0275, -0.0275, 0.0], [0.02, 0.02, 0.025]),
];

/// Headings at which the toy may be refused (seen nearly end-on from the fixture's camera).
const REFUSED_HEADINGS: usize = 1;

/// A toy that is almost symmetric front to back is fitted facing its own way at every
/// heading: a pose turned half a turn about a near-symmetry axis explains nearly every point
/// and must still lose to the right one.
#[test]
fn the_plush_toy_faces_its_own_way_at_every_heading() {
    let dir = tempfile::tempdir().expect("temp dir");
    let toy = |yaw: f64| {
        Scene::on_table(compound(
            "pink bear",
            [0.45, 0.0, 0.035],
            yaw,
            [230, 80, 170],
            &LYING_TOY,
        ))
    };
    let model = model_file(
        &toy(0.0),
        "pink bear",
        dir.path(),
        "toy.ply",
        PlyEncoding::Ascii,
    );
    let tool = Se3Pose::open(&json!({"models": {"pink bear": model}})).expect("opens");
    let (mut flipped, mut refused) = (Vec::new(), 0);
    for k in 0..16 {
        let yaw = f64::from(k) * std::f64::consts::TAU / 16.0 + 0.05;
        let scene = toy(yaw);
        let label = format!("yaw {:5.1}°", yaw.to_degrees());
        match run(&tool, &scene.render(), &["pink bear"]) {
            Ok(result) => {
                let truth = scene.truth_pose_in_camera("pink bear").expect("known");
                let (dt, da) = errors(&pose(&result, "pink bear"), &truth);
                println!(
                    "{label}: {:5.2} mm, {da:6.2}°, score {:.3}",
                    1e3 * dt,
                    result.objects[0].score.into_option().unwrap_or(f64::NAN)
                );
                if dt >= TRANSLATION_TOLERANCE_M || da >= ROTATION_TOLERANCE_DEG {
                    flipped.push(format!("{label}: {:.1} mm, {da:.1}°", 1e3 * dt));
                }
            }
            // Seen end-on, the fit may be refused: a refusal is not a wrong pose.
            Err(e) if e.kind == ErrorKind::NotFound => {
                println!("{label}: not found: {e}");
                refused += 1;
            }
            Err(e) => panic!("{label}: {e}"),
        }
    }
    assert!(flipped.is_empty(), "wrong poses: {flipped:?}");
    assert!(
        refused <= REFUSED_HEADINGS,
        "{refused} of 16 headings refused"
    );
}
