//! VLMTaskStateMachineExtractor with a scripted VLM on the block fixture: valid machines,
//! validation with one repair, and refusals.

use serde_json::{Value, json};
use trex_conformance::fixtures::Scene;
use trex_plugin_api::std_types::RStr;
use trex_plugin_api::{
    ErrorKind, Extraction, Host, ImageInput, OfflineServices, Plugin, PluginError, Representation,
    RepresentationKind, StateMachine, format,
};
use trex_vision_script::testing::ScriptedVlm;
use trex_vlm_state_machine::VlmStateMachine;

const INSTRUCTION: &str = "open the drawer and put the red block in it";

fn ask(objects: &[&str], vlm: &ScriptedVlm) -> Result<Extraction, PluginError> {
    let frame = Scene::blocks().render();
    let names: Vec<RStr<'_>> = objects.iter().map(|o| RStr::from(*o)).collect();
    let request = frame.request(&names, INSTRUCTION);
    let handle = vlm.handle();
    // Every object or a not found, as the tests expect; partial results: the kit.
    trex_conformance::all_found(
        VlmStateMachine::open(&json!({}))
            .expect("opens")
            .extract(&request, &Host::new(&handle)),
    )
}

fn drawer() -> Value {
    json!({"object": "drawer", "states": ["closed", "open"], "current": "closed",
           "transitions": [{"from": "closed", "to": "open", "trigger": "pull the handle"},
                           {"from": "open", "to": "closed", "trigger": "push it shut"}]})
}

fn block() -> Value {
    json!({"object": "red block", "states": ["on the table", "in the gripper", "in the drawer"],
           "current": "on the table",
           "transitions": [["on the table", "in the gripper", "grasp it"],
                           ["in the gripper", "in the drawer", "release it over the open drawer"]]})
}

fn answer(machines: Vec<Value>, not_visible: &[&str]) -> String {
    json!({"reasoning": "scripted", "machines": machines, "not_visible": not_visible}).to_string()
}

fn machine<'a>(result: &'a Extraction, object: &str) -> &'a StateMachine {
    match result.get(object) {
        Some(Representation::StateMachine(m)) => m,
        other => panic!("{object}: expected a state machine, got {other:?}"),
    }
}

#[test]
fn each_object_gets_its_machine_in_the_manifests_format() {
    let vlm = ScriptedVlm::new([answer(vec![block(), drawer()], &[])]);
    let objects = ["drawer", "red block"];
    let result = ask(&objects, &vlm).expect("valid");
    assert_eq!(
        result.problems(RepresentationKind::StateMachine, &objects),
        Vec::<String>::new()
    );
    let d = machine(&result, "drawer");
    assert_eq!(d.current.as_str(), "closed");
    assert_eq!(
        d.states.iter().map(|s| s.as_str()).collect::<Vec<_>>(),
        ["closed", "open"]
    );
    assert_eq!(d.transitions[0].trigger.as_str(), "pull the handle");
    assert_eq!(machine(&result, "red block").transitions.len(), 2);
    let template = VlmStateMachine::manifest()
        .format_json()
        .expect("JSON format");
    for o in result.objects.iter() {
        let value = o.representation.to_format_json(&o.object);
        assert_eq!(format::matches(&template, &value), Ok(()), "{value}");
    }
    let requests = vlm.requests();
    assert_eq!(requests.len(), 1);
    assert_eq!(requests[0].image, ImageInput::Frame);
    assert!(requests[0].prompt.contains(INSTRUCTION));
    assert!(requests[0].prompt.contains("\"drawer\", \"red block\""));
    let schema = requests[0].json_schema.as_ref().expect("schema");
    assert_eq!(
        schema["required"],
        json!(["reasoning", "machines", "not_visible"])
    );
}

#[test]
fn bad_json_is_repaired() {
    let vlm = ScriptedVlm::new([
        "The drawer is closed.".to_string(),
        answer(vec![drawer()], &[]),
    ]);
    let result = ask(&["drawer"], &vlm).expect("repaired");
    assert_eq!(machine(&result, "drawer").current.as_str(), "closed");
    let repair = &vlm.requests()[1].prompt;
    assert!(
        repair.contains("not JSON") && repair.contains("The drawer is closed."),
        "{repair}"
    );
}

#[test]
fn an_unknown_state_is_repaired_with_the_problem() {
    let mut wrong = drawer();
    wrong["current"] = json!("half open");
    wrong["transitions"][0]["to"] = json!("opened");
    let vlm = ScriptedVlm::new([answer(vec![wrong], &[]), answer(vec![drawer()], &[])]);
    let result = ask(&["drawer"], &vlm).expect("repaired");
    assert_eq!(machine(&result, "drawer").states.len(), 2);
    let repair = &vlm.requests()[1].prompt;
    assert!(
        repair.contains(
            "current state \"half open\" is not one of its states (\"closed\", \"open\")"
        ),
        "{repair}"
    );
    assert!(
        repair.contains("transition 0 (closed -> opened)"),
        "{repair}"
    );
}

#[test]
fn a_missing_object_is_asked_for_again_then_not_found() {
    let vlm = ScriptedVlm::new([
        answer(vec![drawer()], &[]),
        answer(vec![drawer(), block()], &[]),
    ]);
    ask(&["drawer", "red block"], &vlm).expect("repaired");
    assert!(
        vlm.requests()[1]
            .prompt
            .contains("no state machine for \"red block\"")
    );
    let vlm = ScriptedVlm::new([answer(vec![drawer()], &[]), answer(vec![drawer()], &[])]);
    let e = ask(&["drawer", "red block"], &vlm).expect_err("still missing");
    assert_eq!(
        (e.kind, e.object()),
        (ErrorKind::NotFound, Some("red block")),
        "{e}"
    );
    assert!(e.message.contains("after 1 repair"), "{e}");
}

#[test]
fn an_object_the_vlm_cannot_see_is_not_found_without_a_repair() {
    let vlm = ScriptedVlm::new([answer(vec![drawer()], &["purple unicorn"])]);
    let e = ask(&["drawer", "purple unicorn"], &vlm).expect_err("not visible");
    assert_eq!(
        (e.kind, e.object()),
        (ErrorKind::NotFound, Some("purple unicorn")),
        "{e}"
    );
    assert_eq!(vlm.requests().len(), 1);
}

#[test]
fn answers_never_valid_are_an_internal_error_naming_the_tool() {
    let empty = json!({"object": "drawer", "states": [], "current": "closed", "transitions": []});
    let vlm = ScriptedVlm::new([answer(vec![empty.clone()], &[]), answer(vec![empty], &[])]);
    let e = ask(&["drawer"], &vlm).expect_err("invalid");
    assert_eq!(e.kind, ErrorKind::Internal);
    assert!(
        e.message
            .starts_with("VLMTaskStateMachineExtractor: the VLM's answer:"),
        "{e}"
    );
    assert!(e.message.contains("has no states"), "{e}");
    let vlm = ScriptedVlm::new(["[]", "null"]);
    let e = ask(&["drawer"], &vlm).expect_err("not an object");
    assert_eq!(e.kind, ErrorKind::Internal, "{e}");
}

#[test]
fn without_a_vlm_the_error_says_so() {
    let frame = Scene::blocks().render();
    let names = [RStr::from("drawer")];
    let request = frame.request(&names, INSTRUCTION);
    let services = OfflineServices;
    let handle = services.handle();
    let e = VlmStateMachine::open(&json!({}))
        .expect("opens")
        .extract(&request, &Host::new(&handle))
        .expect_err("no VLM");
    assert!(e.message.contains("VLM"), "{e}");
}
