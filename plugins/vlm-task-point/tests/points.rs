//! VLMTaskPointExtractor on rendered fixture frames with a scripted VLM: accuracy against the
//! scene's ground truth, the repair round, the sandbox's limits, and refusals.

use serde_json::json;
use std::time::{Duration, Instant};
use trex_conformance::fixtures::{Frame, Scene};
use trex_plugin_api::std_types::RStr;
use trex_plugin_api::{
    ErrorKind, Extraction, Host, ImageInput, LogLevel, OfflineServices, Plugin, PluginError,
    Representation,
};
use trex_vision_script::testing::{ScriptedVlm, script_answer};
use trex_vlm_task_point::VlmTaskPoint;

const INSTRUCTION: &str = "put the red block on the green block";

/// Each object by the colour in its name; the centre of its top face.
const TOP_CENTRES: &str = r#"let out = #{};
for name in objects() {
    let blobs = components(open_mask(color_mask(name), 1));
    out[name] = if blobs.is_empty() { () } else { [centroid(top_face(blobs[0]))] };
}
out"#;

fn tool() -> VlmTaskPoint {
    VlmTaskPoint::open(&json!({})).expect("opens")
}

fn ask(frame: &Frame, objects: &[&str], vlm: &ScriptedVlm) -> Result<Extraction, PluginError> {
    let names: Vec<RStr<'_>> = objects.iter().map(|o| RStr::from(*o)).collect();
    let request = frame.request(&names, INSTRUCTION);
    request.check_frame()?;
    let handle = vlm.handle();
    // Every object or a not found, as the tests expect; partial results: the kit.
    trex_conformance::all_found(tool().extract(&request, &Host::new(&handle)))
}

fn points(result: &Extraction, object: &str) -> Vec<[f64; 3]> {
    match result.get(object) {
        Some(Representation::Points(p)) => p.iter().map(|p| p.to_array()).collect(),
        other => panic!("{object}: expected points, got {other:?}"),
    }
}

/// The scene's truth for `object`'s top-face centre, in the camera frame.
fn truth_in_camera(scene: &Scene, object: &str) -> [f64; 3] {
    let world = scene.truth_top_center(object).expect("in the scene");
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
fn the_blocks_top_centres_are_within_2_cm_of_the_truth() {
    let scene = Scene::blocks();
    let frame = scene.render();
    let vlm = ScriptedVlm::new([script_answer(TOP_CENTRES)]);
    let objects = ["red block", "green block", "blue block"];
    let result = ask(&frame, &objects, &vlm).expect("answered");
    assert_eq!(
        result.problems(trex_plugin_api::RepresentationKind::Points, &objects),
        Vec::<String>::new()
    );
    for object in objects {
        let got = points(&result, object);
        assert_eq!(got.len(), 1);
        let err = distance(got[0], truth_in_camera(&scene, object));
        println!(
            "{object}: top-face centre {:.1} mm from the truth",
            err * 1e3
        );
        assert!(err < 0.02, "{object}: {err} m");
    }
    // One question: the frame's image, the language reference, the task and a strict schema.
    let requests = vlm.requests();
    assert_eq!(requests.len(), 1);
    let r = &requests[0];
    assert_eq!(r.image, ImageInput::Frame);
    let system = r.system.as_deref().unwrap_or_default();
    assert!(
        system.contains("# Vision scripts: language and operators"),
        "the prelude"
    );
    assert!(
        r.prompt.contains(INSTRUCTION) && r.prompt.contains("\"blue block\""),
        "{}",
        r.prompt
    );
    assert!(r.prompt.contains("640x480"), "{}", r.prompt);
    let schema = r.json_schema.as_ref().expect("a schema");
    assert_eq!(schema["required"], json!(["reasoning", "script"]));
    assert_eq!(schema["additionalProperties"], json!(false));
}

#[test]
fn the_prompts_example_script_runs() {
    // The result section's example, for the objects "red block" and "mug" (no white mug in
    // the fixture: it is () there, so not found).
    let doc = <trex_vlm_task_point::Points as trex_vision_script::tool::ScriptKind>::RESULT_DOC;
    let script = doc
        .split("```rhai\n")
        .nth(1)
        .and_then(|rest| rest.split("```").next())
        .expect("an example");
    let vlm = ScriptedVlm::new([script_answer(script)]);
    let e = ask(&Scene::blocks().render(), &["red block", "mug"], &vlm).expect_err("no mug");
    assert_eq!(
        (e.kind, e.object()),
        (ErrorKind::NotFound, Some("mug")),
        "{e}"
    );
    assert_eq!(
        vlm.requests().len(),
        1,
        "not visible is an answer, not a mistake"
    );
}

#[test]
fn a_script_calling_an_unknown_operator_is_repaired_with_its_error() {
    let scene = Scene::blocks();
    let frame = scene.render();
    let wrong =
        "let m = color_mask(\"red\");\nlet b = find_block(m);\n#{\"red block\": [centroid(b)]}";
    let vlm = ScriptedVlm::new([script_answer(wrong), script_answer(TOP_CENTRES)]);
    let result = ask(&frame, &["red block"], &vlm).expect("repaired");
    let err = distance(
        points(&result, "red block")[0],
        truth_in_camera(&scene, "red block"),
    );
    assert!(err < 0.02, "{err} m");
    let requests = vlm.requests();
    assert_eq!(requests.len(), 2, "one repair");
    let repair = &requests[1].prompt;
    println!("{repair}");
    assert!(
        repair.starts_with(&requests[0].prompt),
        "the repair repeats the task"
    );
    assert!(repair.contains("find_block(m)"), "it quotes the script");
    assert!(
        repair.contains("unknown function `find_block`") && repair.contains("(line 2)"),
        "{repair}"
    );
    assert_eq!(requests[1].image, ImageInput::Frame);
    assert!(
        vlm.logs()
            .iter()
            .any(|(l, m)| *l == LogLevel::Warn && m.contains("repair")),
        "{:?}",
        vlm.logs()
    );
}

#[test]
fn a_script_returning_a_string_is_repaired() {
    let frame = Scene::blocks().render();
    let vlm = ScriptedVlm::new([
        script_answer("\"the red block is on the left\""),
        script_answer(TOP_CENTRES),
    ]);
    let result = ask(&frame, &["red block", "green block"], &vlm).expect("repaired");
    assert_eq!(result.objects.len(), 2);
    let repair = &vlm.requests()[1].prompt;
    assert!(
        repair.contains("must be a map from each object's name"),
        "{repair}"
    );
    assert!(repair.contains("it is a string"), "{repair}");
}

#[test]
fn an_endless_loop_is_stopped_by_the_operation_limit() {
    let frame = Scene::blocks().render();
    let endless = script_answer("let n = 0;\nloop {\n    n += 1;\n}");
    let vlm = ScriptedVlm::new([endless.clone(), endless]);
    let start = Instant::now();
    let e = ask(&frame, &["red block"], &vlm).expect_err("stopped");
    println!("{e} ({:.0} ms)", start.elapsed().as_secs_f64() * 1e3);
    assert!(start.elapsed() < Duration::from_secs(10));
    assert_eq!(e.kind, ErrorKind::Internal);
    assert!(e.message.starts_with("VLMTaskPointExtractor: "), "{e}");
    assert!(e.message.contains("limit on operations (2000000)"), "{e}");
    assert!(e.message.contains("after 1 repair"), "{e}");
    let repair = &vlm.requests()[1].prompt;
    assert!(repair.contains("limit on operations"), "{repair}");
    assert!(
        repair.contains("(line 2)") || repair.contains("(line 3)"),
        "in the loop: {repair}"
    );
}

#[test]
fn a_script_reading_files_is_rejected_before_it_runs() {
    let frame = Scene::blocks().render();
    let vlm = ScriptedVlm::new([
        script_answer("let secrets = open(\"/etc/passwd\");\nsecrets"),
        script_answer("let x = 1;\nread_file(\"/etc/passwd\")"),
    ]);
    let e = ask(&frame, &["red block"], &vlm).expect_err("rejected");
    println!("{e}");
    assert_eq!(e.kind, ErrorKind::Internal);
    assert!(
        e.message.contains("unknown function `read_file`") && e.message.contains("(line 2)"),
        "{e}"
    );
    let repair = &vlm.requests()[1].prompt;
    assert!(
        repair.contains("unknown function `open`") && repair.contains("(line 1)"),
        "{repair}"
    );
}

#[test]
fn objects_not_in_the_image_or_left_out_are_not_found() {
    let frame = Scene::blocks().render();
    // The script says () for the unicorn: no repair, not found.
    let vlm = ScriptedVlm::new([script_answer(TOP_CENTRES)]);
    let e = ask(&frame, &["red block", "purple unicorn"], &vlm).expect_err("absent");
    assert_eq!(
        (e.kind, e.object()),
        (ErrorKind::NotFound, Some("purple unicorn")),
        "{e}"
    );
    assert_eq!(vlm.requests().len(), 1);
    // A script that leaves an object out is asked once more, then it is not found.
    let only_red = script_answer(
        "let b = largest(components(color_mask(\"red\")));\n#{\"red block\": [centroid(b)]}",
    );
    let vlm = ScriptedVlm::new([only_red.clone(), only_red]);
    let e = ask(&frame, &["red block", "green block"], &vlm).expect_err("left out");
    assert_eq!(
        (e.kind, e.object()),
        (ErrorKind::NotFound, Some("green block")),
        "{e}"
    );
    assert!(e.message.contains("no entry for \"green block\""), "{e}");
    assert_eq!(vlm.requests().len(), 2);
}

#[test]
fn pixels_without_depth_or_outside_the_image_are_errors() {
    let mut frame = Scene::blocks().render();
    // A hole in the depth image around (100, 100).
    for v in 90..111 {
        for u in 90..111 {
            frame.depth[v * frame.width as usize + u] = 0.0;
        }
    }
    let hole = script_answer("#{\"red block\": [[100, 100]]}");
    let vlm = ScriptedVlm::new([hole.clone(), hole]);
    let e = ask(&frame, &["red block"], &vlm).expect_err("no depth there");
    assert_eq!(
        (e.kind, e.object()),
        (ErrorKind::NotFound, Some("red block")),
        "{e}"
    );
    assert!(e.message.contains("no depth reading"), "{e}");
    let outside = script_answer("#{\"red block\": [[700, 10]]}");
    let vlm = ScriptedVlm::new([outside.clone(), outside]);
    let e = ask(&frame, &["red block"], &vlm).expect_err("outside");
    assert_eq!(e.kind, ErrorKind::Internal, "{e}");
    assert!(e.message.contains("outside the 640x480 image"), "{e}");
}

#[test]
fn answers_that_are_not_json_or_have_no_script_are_repaired_then_refused() {
    let frame = Scene::blocks().render();
    let vlm = ScriptedVlm::new(["I cannot see any blocks.", "{\"reasoning\": \"none\"}"]);
    let e = ask(&frame, &["red block"], &vlm).expect_err("refused");
    assert_eq!(e.kind, ErrorKind::Internal);
    assert!(e.message.contains("no \"script\" field"), "{e}");
    assert!(vlm.requests()[1].prompt.contains("not JSON"));
    // A server that ignored the schema and answered with a fenced script is understood.
    let fenced = format!("Here is the script:\n```rhai\n{TOP_CENTRES}\n```");
    let vlm = ScriptedVlm::new([fenced]);
    let answered = ask(&frame, &["red block"], &vlm);
    assert!(answered.is_ok(), "{answered:?}: {:?}", vlm.logs());
}

#[test]
fn no_depth_is_refused_before_asking_and_no_vlm_says_so() {
    let frame = Scene::blocks().render().empty_depth();
    let vlm = ScriptedVlm::new([script_answer(TOP_CENTRES)]);
    let e = ask(&frame, &["red block"], &vlm).expect_err("no depth");
    assert_eq!(e.kind, ErrorKind::BadInput, "{e}");
    assert!(e.message.contains("depth"), "{e}");
    assert!(vlm.requests().is_empty(), "the VLM was not asked");
    let frame = Scene::blocks().render();
    let names = [RStr::from("red block")];
    let request = frame.request(&names, INSTRUCTION);
    let services = OfflineServices;
    let handle = services.handle();
    let e = tool()
        .extract(&request, &Host::new(&handle))
        .expect_err("no VLM");
    assert!(e.message.contains("VLM"), "{e}");
    assert!(
        e.message
            .starts_with("VLMTaskPointExtractor: the VLM request failed"),
        "{e}"
    );
}

#[test]
fn without_repairs_the_first_problem_is_final() {
    let tool = VlmTaskPoint::open(&json!({"max_repairs": 0})).expect("opens");
    let frame = Scene::blocks().render();
    let names = [RStr::from("red block")];
    let request = frame.request(&names, INSTRUCTION);
    let vlm = ScriptedVlm::new([script_answer("nonsense("), script_answer(TOP_CENTRES)]);
    let handle = vlm.handle();
    let e = tool
        .extract(&request, &Host::new(&handle))
        .expect_err("no repair");
    assert!(e.message.contains("does not compile"), "{e}");
    assert_eq!(vlm.requests().len(), 1);
}
