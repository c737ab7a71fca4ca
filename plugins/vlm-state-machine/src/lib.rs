//! # VLMTaskStateMachineExtractor
//!
//! The paper's state-machine tool: "prompt the VLM to directly infer and output a state
//! machine model for each task relevant object mapping its discrete states (e.g. open/closed)
//! and allowed transitions based on the current scene image and the user instruction".
//!
//! The tool asks the host's VLM (the frame's image attached) for a strict JSON answer
//! `{"reasoning", "machines": [{"object", "states", "current", "transitions": [{"from", "to",
//! "trigger"}]}], "not_visible": [...]}` — a map `{"drawer": {"states", "current",
//! "transitions"}}` (transitions also as `[from, to, trigger]`) is read too — and validates it:
//! every asked object is described or listed as not visible (and not both, and once); each
//! machine has at least one state, no state twice, no empty names, a current state among its
//! states, and transitions between its states with a trigger. Names match ignoring case. A
//! problem gets **one** repair request (`max_repairs`) with the answer and every problem
//! found. Each object's machine becomes a
//! [`trex_plugin_api::StateMachine`] (camera-independent).
//!
//! An object the VLM lists as not visible is `not found`, as is one it still leaves out after
//! the repair; any other answer that is never valid is an `internal` error naming the tool
//! and the problems. Without a VLM in the host the error says so (it contains "VLM").

use serde_json::{Map, Value, json};
use trex_plugin_api::std_types::{RString, RVec};
use trex_plugin_api::{
    Extraction, Host, InputKind, Manifest, Plugin, PluginError, Representation, RepresentationKind,
    Request, StateMachine, Transition, export_plugin,
};
use trex_vision::config::{Config, object_key};
use trex_vision::segment::distinct_objects;
use trex_vision_script::vlm::{Dialogue, Problem, json_answer};

/// The registry name.
pub const NAME: &str = "VLMTaskStateMachineExtractor";

const KEYS: &[&str] = &["max_repairs", "max_tokens"];
const DEFAULT_MAX_REPAIRS: u64 = 1;
const DEFAULT_MAX_TOKENS: u64 = 2000;
/// More states than this in one machine is not a task model: a problem in the answer.
pub const MAX_STATES: usize = 32;
/// More transitions than this in one machine is not a task model: a problem in the answer.
pub const MAX_TRANSITIONS: usize = 256;

/// The tool, opened with its config: how many repairs it asks for and the token limit of
/// each completion.
#[derive(Debug)]
pub struct VlmStateMachine {
    max_repairs: u32,
    max_tokens: u32,
}

impl Plugin for VlmStateMachine {
    fn manifest() -> Manifest {
        Manifest::new(NAME, env!("CARGO_PKG_VERSION"))
            // The paper lists rgb_image and instruction; the object list names the objects
            // whose machines the result holds.
            .inputs(&[
                InputKind::RgbImage,
                InputKind::Instruction,
                InputKind::ObjectList,
            ])
            .output(
                RepresentationKind::StateMachine,
                "task_relevant_state_machine : a finite state machine describing the possible states and transitions of each task relevant object (e.g., {\"drawer\": [\"closed\",\"open\"]}), with the state it is in now",
            )
            .format(json!({
                "type": "dict",
                "shape": {
                    "object_id": ["state1", "state2", "..."],
                    "transitions": [{"from": "state", "to": "state", "trigger": "string"}, "..."]
                }
            }))
            .summary(
                "Prompts the VLM with the scene image, the instruction and the objects to infer \
                 each object's discrete states (e.g. open/closed), the state it is in now and \
                 the transitions between them with their triggers, as strict JSON; validates it \
                 (states known and unique, current among them, every object described or \
                 declared not visible) and asks once more with the problems when it is not.",
            )
            // The paper's measurement: the VLM's latency is all of it (parsing and checking
            // take microseconds, `cargo bench -p trex-vlm-state-machine`).
            .prior_s(4.5)
    }

    fn open(config: &Value) -> Result<Self, PluginError> {
        let config = Config::new(config, KEYS)?;
        Ok(VlmStateMachine {
            max_repairs: config.integer("max_repairs", DEFAULT_MAX_REPAIRS, 0, 5)? as u32,
            max_tokens: config.integer("max_tokens", DEFAULT_MAX_TOKENS, 100, 100_000)? as u32,
        })
    }

    fn extract(&self, request: &Request<'_>, host: &Host<'_>) -> Result<Extraction, PluginError> {
        let objects: Vec<String> = distinct_objects(request)
            .into_iter()
            .map(str::to_string)
            .collect();
        let instruction = request.instruction().unwrap_or_default();
        let dialogue = Dialogue {
            tool: NAME,
            system: SYSTEM.to_string(),
            schema: schema(),
            max_tokens: self.max_tokens,
            max_repairs: self.max_repairs,
        };
        let answered = dialogue.run(host, &prompt(instruction, &objects), |answer| {
            let value = json_answer(answer)?;
            machines(&value, &objects)
        })?;
        let mut result = Extraction::new();
        for (object, machine) in answered.value {
            match machine {
                Some(machine) => result.push(&object, Representation::StateMachine(machine), None),
                // Missing; the objects it sees are still answered.
                None => result.push_missing(
                    &object,
                    format!("{NAME}: the VLM does not see '{object}' in the image"),
                ),
            }
        }
        Ok(result)
    }
}

export_plugin!(VlmStateMachine);

const SYSTEM: &str = "You are the scene-understanding module of a robot arm. From one RGB image \
    of the scene, an instruction and a list of objects, you model each object as a finite state \
    machine: its discrete states that matter for the instruction, the state it is in now, and \
    the actions or events that move it from one state to another. Answer with JSON only, in the \
    form the schema gives.";

/// The user message.
pub fn prompt(instruction: &str, objects: &[String]) -> String {
    let names: Vec<String> = objects.iter().map(|o| format!("\"{o}\"")).collect();
    format!(
        "# Task\n\nInstruction: {instruction}\n\nObjects: {}\n\nFor each object give:\n\
         - `states`: its discrete states that matter for the instruction, as short lowercase \
         phrases (\"closed\", \"open\"; \"on the table\", \"in the gripper\"), at least one, \
         each once;\n\
         - `current`: the state it is in in the image, one of `states`;\n\
         - `transitions`: how it moves between its states, each {{\"from\": a state, \"to\": a \
         state, \"trigger\": the robot action or event that causes it}} (\"pull the handle\").\n\n\
         An object you cannot see in the image goes in `not_visible` instead. Use the object \
         names exactly as listed.\n\nAnswer like this:\n\n\
         {{\"reasoning\": \"one or two sentences on what you see\", \"machines\": [{{\"object\": \
         \"drawer\", \"states\": [\"closed\", \"open\"], \"current\": \"closed\", \
         \"transitions\": [{{\"from\": \"closed\", \"to\": \"open\", \"trigger\": \"pull the \
         handle\"}}, {{\"from\": \"open\", \"to\": \"closed\", \"trigger\": \"push it shut\"}}]}}], \
         \"not_visible\": []}}",
        names.join(", ")
    )
}

/// The strict schema of the answer.
pub fn schema() -> Value {
    let strings = json!({"type": "array", "items": {"type": "string"}});
    let transition = json!({
        "type": "object",
        "properties": {"from": {"type": "string"}, "to": {"type": "string"}, "trigger": {"type": "string"}},
        "required": ["from", "to", "trigger"],
        "additionalProperties": false
    });
    let machine = json!({
        "type": "object",
        "properties": {
            "object": {"type": "string"},
            "states": strings,
            "current": {"type": "string"},
            "transitions": {"type": "array", "items": transition}
        },
        "required": ["object", "states", "current", "transitions"],
        "additionalProperties": false
    });
    json!({
        "type": "object",
        "properties": {
            "reasoning": {"type": "string"},
            "machines": {"type": "array", "items": machine},
            "not_visible": strings
        },
        "required": ["reasoning", "machines", "not_visible"],
        "additionalProperties": false
    })
}

/// Each asked object's machine (`None`: not visible), in the order asked, or every problem
/// with the answer.
pub fn machines(
    value: &Value,
    objects: &[String],
) -> Result<Vec<(String, Option<StateMachine>)>, Problem> {
    let mut problems = Vec::new();
    let mut described: Vec<(String, &Value)> = Vec::new();
    let mut not_visible: Vec<String> = Vec::new();
    match value {
        Value::Object(map) if map.contains_key("machines") => {
            match map.get("machines") {
                Some(Value::Array(items)) => {
                    for (i, item) in items.iter().enumerate() {
                        match item.get("object").and_then(Value::as_str) {
                            Some(name) => described.push((name.to_string(), item)),
                            None => problems.push(format!(
                                "machines[{i}] has no \"object\" string naming its object"
                            )),
                        }
                    }
                }
                _ => problems.push("\"machines\" must be an array".to_string()),
            }
            read_not_visible(map, &mut not_visible, &mut problems);
        }
        // The map form: {"drawer": {...}, "lamp": null}.
        Value::Object(map) => {
            for (name, item) in map {
                match (name.as_str(), item) {
                    ("reasoning", _) => {}
                    ("not_visible", _) => read_not_visible(map, &mut not_visible, &mut problems),
                    (_, Value::Null) => not_visible.push(name.clone()),
                    _ => described.push((name.clone(), item)),
                }
            }
        }
        other => {
            return Err(Problem::internal(format!(
                "the answer must be a JSON object with \"machines\" and \"not_visible\", found {}",
                clip(&other.to_string())
            )));
        }
    }
    let mut out = Vec::with_capacity(objects.len());
    let mut missing = Vec::new();
    for object in objects {
        let key = object_key(object);
        let entries: Vec<&Value> = described
            .iter()
            .filter(|(n, _)| object_key(n) == key)
            .map(|(_, v)| *v)
            .collect();
        let hidden = not_visible.iter().any(|n| object_key(n) == key);
        match (entries.as_slice(), hidden) {
            ([], false) => missing.push(object.clone()),
            ([], true) => out.push((object.clone(), None)),
            (_, true) => problems.push(format!(
                "\"{object}\" is both described and listed as not visible"
            )),
            ([_, _, ..], false) => {
                problems.push(format!("\"{object}\" is described {} times", entries.len()))
            }
            ([entry], false) => match machine(entry, object) {
                Ok(m) => out.push((object.clone(), Some(m))),
                Err(mut p) => problems.append(&mut p),
            },
        }
    }
    if !missing.is_empty() {
        let names: Vec<String> = missing.iter().map(|m| format!("\"{m}\"")).collect();
        problems.push(format!(
            "no state machine for {} (describe every object listed, or list it in not_visible)",
            names.join(", ")
        ));
    }
    if problems.is_empty() {
        return Ok(out);
    }
    let message = problems.join("; ");
    // Only leaving objects out is "could not place them"; anything else is a bad answer.
    Err(match missing.first() {
        Some(first) if problems.len() == 1 => Problem::not_found(first, message),
        _ => Problem::internal(message),
    })
}

fn read_not_visible(map: &Map<String, Value>, out: &mut Vec<String>, problems: &mut Vec<String>) {
    match map.get("not_visible") {
        None | Some(Value::Null) => {}
        Some(Value::Array(items)) => {
            for item in items {
                match item.as_str() {
                    Some(s) => out.push(s.to_string()),
                    None => problems.push(format!(
                        "\"not_visible\" must hold object names, found {item}"
                    )),
                }
            }
        }
        Some(other) => problems.push(format!(
            "\"not_visible\" must be an array of object names, found {}",
            clip(&other.to_string())
        )),
    }
}

/// One object's machine, checked; or its problems, each naming the object.
fn machine(value: &Value, object: &str) -> Result<StateMachine, Vec<String>> {
    let mut problems = Vec::new();
    let at = |what: &str| format!("\"{object}\": {what}");
    let Value::Object(m) = value else {
        return Err(vec![at(&format!(
            "must be an object with states, current and transitions, found {}",
            clip(&value.to_string())
        ))]);
    };
    let mut states: Vec<String> = Vec::new();
    match m.get("states") {
        Some(Value::Array(items)) => {
            for item in items {
                match item.as_str().map(str::trim) {
                    Some("") => problems.push(at("a state name is empty")),
                    Some(s) if states.iter().any(|x| x.eq_ignore_ascii_case(s)) => {
                        problems.push(at(&format!("state \"{s}\" is listed twice")))
                    }
                    Some(s) => states.push(s.to_string()),
                    None => problems.push(at(&format!("states must be strings, found {item}"))),
                }
            }
            if items.is_empty() {
                problems.push(at("has no states"));
            }
            if states.len() > MAX_STATES {
                problems.push(at(&format!(
                    "has {} states, more than {MAX_STATES}",
                    states.len()
                )));
            }
        }
        _ => problems.push(at("\"states\" must be an array of state names")),
    }
    let known = |name: &str| {
        states
            .iter()
            .find(|s| s.eq_ignore_ascii_case(name.trim()))
            .cloned()
    };
    let list = || {
        let quoted: Vec<String> = states.iter().map(|s| format!("\"{s}\"")).collect();
        quoted.join(", ")
    };
    let current = match m.get("current").and_then(Value::as_str) {
        Some(c) => match known(c) {
            Some(s) => s,
            None => {
                problems.push(at(&format!(
                    "current state \"{c}\" is not one of its states ({})",
                    list()
                )));
                String::new()
            }
        },
        None => {
            problems.push(at("\"current\" must be the name of its current state"));
            String::new()
        }
    };
    let mut transitions = Vec::new();
    match m.get("transitions") {
        None | Some(Value::Null) => {}
        Some(Value::Array(items)) => {
            if items.len() > MAX_TRANSITIONS {
                problems.push(at(&format!(
                    "has {} transitions, more than {MAX_TRANSITIONS}",
                    items.len()
                )));
            }
            for (i, t) in items.iter().enumerate() {
                let (from, to, trigger) = match t {
                    Value::Object(t) => (t.get("from"), t.get("to"), t.get("trigger")),
                    Value::Array(t) if t.len() == 3 => (t.first(), t.get(1), t.get(2)),
                    _ => (None, None, None),
                };
                match (text(from), text(to), text(trigger)) {
                    (Some(f), Some(t), Some(trigger)) if !trigger.is_empty() => {
                        match (known(f), known(t)) {
                            (Some(f), Some(t)) => transitions.push(Transition {
                                from: RString::from(f),
                                to: RString::from(t),
                                trigger: RString::from(trigger),
                            }),
                            _ => problems.push(at(&format!(
                                "transition {i} ({f} -> {t}) names a state that is not one of \
                                 its states ({})",
                                list()
                            ))),
                        }
                    }
                    _ => problems.push(at(&format!(
                        "transition {i} must be {{\"from\": state, \"to\": state, \"trigger\": \
                         non-empty text}}, found {}",
                        clip(&t.to_string())
                    ))),
                }
            }
        }
        Some(other) => problems.push(at(&format!(
            "\"transitions\" must be an array, found {}",
            clip(&other.to_string())
        ))),
    }
    if !problems.is_empty() {
        return Err(problems);
    }
    Ok(StateMachine {
        states: states.into_iter().map(RString::from).collect::<RVec<_>>(),
        current: RString::from(current),
        transitions: transitions.into(),
    })
}

fn text(v: Option<&Value>) -> Option<&str> {
    v.and_then(Value::as_str).map(str::trim)
}

fn clip(text: &str) -> String {
    match text.char_indices().nth(120) {
        Some((cut, _)) => format!("{}…", &text[..cut]),
        None => text.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use trex_plugin_api::ErrorKind;

    #[test]
    fn the_manifest_is_valid() {
        assert_eq!(VlmStateMachine::manifest().problems(), Vec::<String>::new());
    }

    #[test]
    fn config_errors_name_the_key() {
        for (config, key) in [
            (json!({"max_repairs": 6}), "'max_repairs'"),
            (json!({"max_tokens": 10}), "'max_tokens'"),
            (json!({"states": 2}), "'states'"),
        ] {
            let e = VlmStateMachine::open(&config).expect_err("refused");
            assert_eq!(e.kind, ErrorKind::BadInput);
            assert!(e.message.contains(key), "{e} should name {key}");
        }
    }

    #[test]
    fn the_schema_is_strict_everywhere() {
        fn walk(v: &Value, at: &str) {
            if v.get("type") == Some(&json!("object")) {
                let props: Vec<&String> =
                    v["properties"].as_object().expect("props").keys().collect();
                let required: Vec<&str> = v["required"]
                    .as_array()
                    .expect("required")
                    .iter()
                    .filter_map(Value::as_str)
                    .collect();
                assert_eq!(props.len(), required.len(), "{at}");
                assert_eq!(v["additionalProperties"], json!(false), "{at}");
                for (k, p) in v["properties"].as_object().expect("props") {
                    walk(p, &format!("{at}.{k}"));
                }
            }
            if let Some(items) = v.get("items") {
                walk(items, &format!("{at}[]"));
            }
        }
        walk(&schema(), "$");
    }

    fn names(n: &[&str]) -> Vec<String> {
        n.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn both_forms_are_read_and_names_match_ignoring_case() {
        let objects = names(&["Drawer", "lamp"]);
        let array = json!({"reasoning": "r", "machines": [{"object": "drawer", "states": ["Closed", "open"],
            "current": "closed", "transitions": [{"from": "closed", "to": "OPEN", "trigger": "pull"}]}],
            "not_visible": ["Lamp"]});
        let got = machines(&array, &objects).expect("valid");
        let m = got[0].1.as_ref().expect("the drawer");
        assert_eq!(m.current.as_str(), "Closed", "canonical spelling");
        assert_eq!(m.transitions[0].to.as_str(), "open");
        assert!(got[1].1.is_none(), "the lamp is not visible");
        let map = json!({"drawer": {"states": ["closed", "open"], "current": "open",
            "transitions": [["open", "closed", "push"]]}, "lamp": null});
        let got = machines(&map, &objects).expect("valid");
        assert_eq!(got[0].1.as_ref().map(|m| m.transitions.len()), Some(1));
    }

    #[test]
    fn every_problem_is_named() {
        let objects = names(&["drawer", "cup"]);
        let bad = json!({"machines": [{"object": "drawer", "states": ["closed", "closed", ""],
            "current": "ajar", "transitions": [{"from": "closed", "to": "gone", "trigger": "x"},
            {"from": "closed", "to": "closed", "trigger": ""}]}], "not_visible": []});
        let e = machines(&bad, &objects).unwrap_err();
        assert_eq!(e.kind, ErrorKind::Internal);
        for says in [
            "listed twice",
            "empty",
            "\"ajar\" is not one of",
            "gone",
            "transition 1",
            "no state machine for \"cup\"",
        ] {
            assert!(e.message.contains(says), "{} should say {says}", e.message);
        }
        let only_missing = json!({"machines": [{"object": "drawer", "states": ["closed"],
            "current": "closed", "transitions": []}], "not_visible": []});
        let e = machines(&only_missing, &objects).unwrap_err();
        assert_eq!(
            (e.kind, e.object.as_deref()),
            (ErrorKind::NotFound, Some("cup"))
        );
        let e = machines(&json!({"machines": [], "not_visible": []}), &names(&["a"])).unwrap_err();
        assert!(e.message.contains("\"a\""), "{}", e.message);
        let twice = json!({"machines": [{"object": "a", "states": ["x"], "current": "x", "transitions": []}],
            "not_visible": ["a"]});
        assert!(
            machines(&twice, &names(&["a"]))
                .unwrap_err()
                .message
                .contains("both")
        );
        assert!(machines(&json!([1]), &names(&["a"])).is_err());
        let e = machines(
            &json!({"a": {"states": [], "current": "x"}}),
            &names(&["a"]),
        )
        .unwrap_err();
        assert!(e.message.contains("no states"), "{}", e.message);
    }
}
