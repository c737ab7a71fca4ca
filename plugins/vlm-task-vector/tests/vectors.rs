//! VLMTaskVectorExtractor on rendered fixture frames with a scripted VLM: accuracy against the
//! scenes' ground truth, the repair round, the sandbox's limits, and refusals.

use serde_json::json;
use std::time::{Duration, Instant};
use trex_conformance::fixtures::{BoxObject, Frame, Point3, Scene};
use trex_plugin_api::std_types::RStr;
use trex_plugin_api::{
    ErrorKind, Extraction, Host, ImageInput, OfflineServices, Plugin, PluginError, Representation,
    RepresentationKind, Vector3,
};
use trex_vision_script::testing::{ScriptedVlm, script_answer};
use trex_vlm_task_vector::VlmTaskVector;

const INSTRUCTION: &str = "put the red block on the green block";

fn tool() -> VlmTaskVector {
    VlmTaskVector::open(&json!({})).expect("opens")
}

fn ask(frame: &Frame, objects: &[&str], vlm: &ScriptedVlm) -> Result<Extraction, PluginError> {
    let names: Vec<RStr<'_>> = objects.iter().map(|o| RStr::from(*o)).collect();
    let request = frame.request(&names, INSTRUCTION);
    request.check_frame()?;
    let handle = vlm.handle();
    // Every object or a not found, as the tests expect; partial results: the kit.
    trex_conformance::all_found(tool().extract(&request, &Host::new(&handle)))
}

fn vectors(result: &Extraction, object: &str) -> Vec<Vector3> {
    match result.get(object) {
        Some(Representation::Vectors(v)) => v.to_vec(),
        other => panic!("{object}: expected vectors, got {other:?}"),
    }
}

fn camera(scene: &Scene, world: Point3<f64>) -> [f64; 3] {
    let p = scene
        .camera
        .world_from_camera
        .inverse_transform_point(&world);
    [p.x, p.y, p.z]
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt()
}

#[test]
fn a_vector_from_the_red_blocks_top_to_the_green_blocks_is_within_2_cm_at_both_ends() {
    let scene = Scene::blocks();
    let frame = scene.render();
    let script = r#"let red = largest(components(color_mask("red")));
let green = largest(components(color_mask("green")));
#{"red block": [centroid(top_face(red)), centroid(top_face(green))]}"#;
    let vlm = ScriptedVlm::new([script_answer(script)]);
    let result = ask(&frame, &["red block"], &vlm).expect("answered");
    assert_eq!(
        result.problems(RepresentationKind::Vectors, &["red block"]),
        Vec::<String>::new()
    );
    let v = vectors(&result, "red block");
    assert_eq!(v.len(), 1);
    let start = camera(&scene, scene.truth_top_center("red block").expect("red"));
    let end = camera(
        &scene,
        scene.truth_top_center("green block").expect("green"),
    );
    let (es, ee) = (
        distance(v[0].start.to_array(), start),
        distance(v[0].end.to_array(), end),
    );
    println!(
        "red→green: start {:.1} mm, end {:.1} mm from the truth",
        es * 1e3,
        ee * 1e3
    );
    assert!(es < 0.02 && ee < 0.02, "{es} {ee}");
    let r = &vlm.requests()[0];
    assert_eq!(r.image, ImageInput::Frame);
    assert!(r.prompt.contains("[[u0, v0], [u1, v1]]"), "{}", r.prompt);
}

#[test]
fn a_bars_top_face_axis_is_within_5_degrees_of_the_bar() {
    let mut worst: f64 = 0.0;
    for k in 0..6 {
        let yaw = f64::from(k) * std::f64::consts::PI / 6.0 + 0.1;
        let bar = BoxObject::new(
            "red bar",
            [0.45, 0.0, 0.015],
            [0.20, 0.03, 0.03],
            yaw,
            [200, 30, 30],
        );
        let scene = Scene::on_table(vec![bar.clone()]);
        let frame = scene.render();
        let vlm = ScriptedVlm::new([script_answer(
            r#"#{"red bar": principal_axis(top_face(largest(components(color_mask("red")))))}"#,
        )]);
        let result = ask(&frame, &["red bar"], &vlm).expect("answered");
        let v = vectors(&result, "red bar")[0];
        let d = [
            v.end.x - v.start.x,
            v.end.y - v.start.y,
            v.end.z - v.start.z,
        ];
        let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let truth = scene
            .camera
            .world_from_camera
            .inverse_transform_vector(&bar.axis(0));
        let c: f64 = (0..3).map(|i| d[i] / n * truth[i]).sum();
        let angle = c.abs().min(1.0).acos().to_degrees();
        println!(
            "bar yaw {:5.1}°: axis {angle:.2}° off, {:.0} mm long",
            yaw.to_degrees(),
            n * 1e3
        );
        assert!(n > 0.12, "spans most of the 20 cm bar: {n}");
        worst = worst.max(angle);
    }
    assert!(worst < 5.0, "{worst}°");
}

#[test]
fn several_vectors_per_object_and_the_prompts_example() {
    let frame = Scene::blocks().render();
    let script = r#"let b = largest(components(color_mask("blue")));
#{"blue block": [principal_axis(top_face(b)), [centroid(b), extreme_point(top_face(b), "top")]]}"#;
    let vlm = ScriptedVlm::new([script_answer(script)]);
    let result = ask(&frame, &["blue block"], &vlm).expect("answered");
    assert_eq!(vectors(&result, "blue block").len(), 2);
    let doc = <trex_vlm_task_vector::Vectors as trex_vision_script::tool::ScriptKind>::RESULT_DOC;
    let example = doc
        .split("```rhai\n")
        .nth(1)
        .and_then(|rest| rest.split("```").next())
        .expect("an example");
    let vlm = ScriptedVlm::new([script_answer(example)]);
    let e = ask(&frame, &["hammer", "red block"], &vlm).expect_err("no hammer in the blocks");
    assert_eq!(
        (e.kind, e.object()),
        (ErrorKind::NotFound, Some("hammer")),
        "{e}"
    );
    assert_eq!(
        vlm.requests().len(),
        1,
        "the example runs and has the right shape"
    );
}

#[test]
fn wrong_shapes_are_repaired_with_the_error() {
    let frame = Scene::blocks().render();
    let good =
        r#"#{"red block": principal_axis(top_face(largest(components(color_mask("red")))))}"#;
    for (wrong, says) in [
        (
            r#"#{"red block": centroid(largest(components(color_mask("red"))))}"#,
            "must be a vector",
        ),
        (r#"#{"red block": [[300, 200], [300, 200]]}"#, "zero length"),
        (
            r#"let c = 1;\n#{"red block": [[1, 2], [3, 4], [5, 6]]}"#,
            "two pixels",
        ),
        ("#{\"red block\": \"up\"}", "must be a vector"),
    ] {
        let wrong = wrong.replace("\\n", "\n");
        let vlm = ScriptedVlm::new([script_answer(&wrong), script_answer(good)]);
        let result = ask(&frame, &["red block"], &vlm).expect("repaired");
        assert_eq!(vectors(&result, "red block").len(), 1);
        let repair = &vlm.requests()[1].prompt;
        assert!(repair.contains(says), "{wrong}: {repair}");
        assert!(repair.contains(&wrong), "the script is quoted");
    }
}

#[test]
fn endless_loops_and_file_access_end_in_errors() {
    let frame = Scene::blocks().render();
    let endless = script_answer("loop {\n}");
    let vlm = ScriptedVlm::new([endless.clone(), endless]);
    let start = Instant::now();
    let e = ask(&frame, &["red block"], &vlm).expect_err("stopped");
    assert!(start.elapsed() < Duration::from_secs(10));
    assert_eq!(e.kind, ErrorKind::Internal);
    assert!(e.message.contains("limit on operations"), "{e}");
    let vlm = ScriptedVlm::new([
        script_answer("read_file(\"/etc/shadow\")"),
        script_answer("let f = open(\"/etc/passwd\");\nf"),
    ]);
    let e = ask(&frame, &["red block"], &vlm).expect_err("rejected");
    assert!(
        e.message.contains("unknown function `open`") && e.message.contains("(line 1)"),
        "{e}"
    );
    assert!(
        vlm.requests()[1]
            .prompt
            .contains("unknown function `read_file`")
    );
}

#[test]
fn absent_objects_no_depth_and_no_vlm_are_refused() {
    let frame = Scene::blocks().render();
    let generic = r#"let out = #{};
for name in objects() {
    let blobs = components(open_mask(color_mask(name), 1));
    out[name] = if blobs.is_empty() { () } else { principal_axis(top_face(blobs[0])) };
}
out"#;
    let vlm = ScriptedVlm::new([script_answer(generic)]);
    let e = ask(&frame, &["purple unicorn"], &vlm).expect_err("absent");
    assert_eq!(
        (e.kind, e.object()),
        (ErrorKind::NotFound, Some("purple unicorn")),
        "{e}"
    );
    let vlm = ScriptedVlm::new([script_answer(generic)]);
    let e = ask(&frame.clone().empty_depth(), &["red block"], &vlm).expect_err("no depth");
    assert_eq!(e.kind, ErrorKind::BadInput, "{e}");
    assert!(vlm.requests().is_empty());
    let names = [RStr::from("red block")];
    let request = frame.request(&names, INSTRUCTION);
    let services = OfflineServices;
    let handle = services.handle();
    let e = tool()
        .extract(&request, &Host::new(&handle))
        .expect_err("no VLM");
    assert!(e.message.contains("VLM"), "{e}");
}
