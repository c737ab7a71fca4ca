//! VLMTaskTopoSorter with a scripted VLM on the block fixture: the order for every object,
//! permutation checks with one repair, and refusals.

use serde_json::json;
use trex_conformance::fixtures::Scene;
use trex_plugin_api::std_types::RStr;
use trex_plugin_api::{
    ErrorKind, Extraction, Host, ImageInput, OfflineServices, Plugin, PluginError, Representation,
    RepresentationKind, format,
};
use trex_vision_script::testing::ScriptedVlm;
use trex_vlm_topo_sorter::VlmTopoSorter;

const INSTRUCTION: &str = "unstack the blocks";

fn ask(objects: &[&str], vlm: &ScriptedVlm) -> Result<Extraction, PluginError> {
    let frame = Scene::blocks().render();
    let names: Vec<RStr<'_>> = objects.iter().map(|o| RStr::from(*o)).collect();
    let request = frame.request(&names, INSTRUCTION);
    let handle = vlm.handle();
    // Every object or a not found, as the tests expect; partial results: the kit.
    trex_conformance::all_found(
        VlmTopoSorter::open(&json!({}))
            .expect("opens")
            .extract(&request, &Host::new(&handle)),
    )
}

fn answer(order: &[&str], not_visible: &[&str]) -> String {
    json!({"reasoning": "scripted", "order": order, "not_visible": not_visible}).to_string()
}

fn order(result: &Extraction, object: &str) -> Vec<String> {
    match result.get(object) {
        Some(Representation::Order(o)) => o.iter().map(|s| s.to_string()).collect(),
        other => panic!("{object}: expected an order, got {other:?}"),
    }
}

const BLOCKS: [&str; 3] = ["red block", "green block", "blue block"];

#[test]
fn every_object_carries_the_whole_order_in_the_manifests_format() {
    let vlm = ScriptedVlm::new([answer(&["Blue Block", "red block", "green block"], &[])]);
    let result = ask(&BLOCKS, &vlm).expect("valid");
    assert_eq!(
        result.problems(RepresentationKind::Order, &BLOCKS),
        Vec::<String>::new()
    );
    let want = ["blue block", "red block", "green block"];
    for object in BLOCKS {
        assert_eq!(order(&result, object), want, "{object}");
    }
    let template = VlmTopoSorter::manifest()
        .format_json()
        .expect("JSON format");
    let value = result.objects[0].representation.to_format_json("red block");
    assert_eq!(format::matches(&template, &value), Ok(()), "{value}");
    let requests = vlm.requests();
    assert_eq!(requests.len(), 1);
    assert_eq!(requests[0].image, ImageInput::Frame);
    assert!(requests[0].prompt.contains(INSTRUCTION));
    assert!(
        requests[0]
            .prompt
            .contains("\"red block\", \"green block\", \"blue block\"")
    );
}

#[test]
fn a_non_permutation_is_repaired_with_the_problems() {
    let vlm = ScriptedVlm::new([
        answer(&["red block", "red block", "yellow block"], &[]),
        answer(&["green block", "blue block", "red block"], &[]),
    ]);
    let result = ask(&BLOCKS, &vlm).expect("repaired");
    assert_eq!(order(&result, "blue block")[0], "green block");
    let repair = &vlm.requests()[1].prompt;
    assert!(
        repair.contains("\"red block\" appears more than once"),
        "{repair}"
    );
    assert!(
        repair.contains("\"yellow block\" is not among the objects listed"),
        "{repair}"
    );
    assert!(
        repair.contains("leaves out \"green block\", \"blue block\""),
        "{repair}"
    );
}

#[test]
fn bad_json_is_repaired_and_a_bare_array_is_read() {
    let vlm = ScriptedVlm::new([
        "first the blue one, then the others".to_string(),
        json!(["red block", "blue block"]).to_string(),
    ]);
    let result = ask(&["blue block", "red block"], &vlm).expect("repaired");
    assert_eq!(order(&result, "red block"), ["red block", "blue block"]);
    assert!(vlm.requests()[1].prompt.contains("not JSON"));
}

#[test]
fn left_out_or_invisible_objects_are_not_found() {
    let vlm = ScriptedVlm::new([answer(&["red block"], &[]), answer(&["red block"], &[])]);
    let e = ask(&["red block", "green block"], &vlm).expect_err("left out");
    assert_eq!(
        (e.kind, e.object()),
        (ErrorKind::NotFound, Some("green block")),
        "{e}"
    );
    assert!(e.message.contains("after 1 repair"), "{e}");
    let vlm = ScriptedVlm::new([answer(&["red block"], &["purple unicorn"])]);
    let e = ask(&["red block", "purple unicorn"], &vlm).expect_err("not visible");
    assert_eq!(
        (e.kind, e.object()),
        (ErrorKind::NotFound, Some("purple unicorn")),
        "{e}"
    );
    assert_eq!(
        vlm.requests().len(),
        1,
        "no repair for an honest 'not visible'"
    );
}

#[test]
fn answers_never_valid_are_an_internal_error_naming_the_tool() {
    let vlm = ScriptedVlm::new([
        answer(&["red block", "red block"], &[]),
        json!({"reasoning": "r", "order": [1], "not_visible": []}).to_string(),
    ]);
    let e = ask(&["red block"], &vlm).expect_err("invalid");
    assert_eq!(e.kind, ErrorKind::Internal);
    assert!(
        e.message
            .starts_with("VLMTaskTopoSorter: the VLM's answer:"),
        "{e}"
    );
    assert!(e.message.contains("must hold object names"), "{e}");
    assert!(
        vlm.requests()[1]
            .prompt
            .contains("\"red block\" appears more than once")
    );
    // An order of other objects than the one asked does not place it.
    let vlm = ScriptedVlm::new([answer(&["a", "b"], &[]), answer(&["c"], &[])]);
    let e = ask(&["red block"], &vlm).expect_err("other objects");
    assert_eq!(
        (e.kind, e.object()),
        (ErrorKind::NotFound, Some("red block")),
        "{e}"
    );
    assert!(e.message.contains("\"c\" is not among"), "{e}");
    let frame = Scene::blocks().render();
    let names = [RStr::from("red block")];
    let request = frame.request(&names, INSTRUCTION);
    let services = OfflineServices;
    let handle = services.handle();
    let e = VlmTopoSorter::open(&json!({}))
        .expect("opens")
        .extract(&request, &Host::new(&handle))
        .expect_err("no VLM");
    assert!(e.message.contains("VLM"), "{e}");
}
