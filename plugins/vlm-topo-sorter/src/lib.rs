//! # VLMTaskTopoSorter
//!
//! The paper's topological sorter: "prompt the VLM to analyze the scene image and instruction,
//! infer each task-relevant object's topological extraction order based on occlusion and
//! stacking relationships, and return a prioritized list of object IDs" — most exposed first,
//! most occluded last: the order in which to handle a stack or a pile.
//!
//! The tool asks the host's VLM (the frame's image attached) for a strict JSON answer
//! `{"reasoning", "order": [...], "not_visible": [...]}` (a bare array is read as the order)
//! and validates it as a permutation of the objects asked for: every one exactly once, in the
//! order or as not visible, and nothing else (names match ignoring case and surrounding
//! space). A problem gets **one** repair request (`max_repairs`) with the answer and every
//! problem found. Every asked object's result is the whole order (an
//! [`Order`](trex_plugin_api::Representation::Order)), so a plan can read it through any of
//! them (`reps["red block"].order`).
//!
//! An object the VLM lists as not visible is `not found`, as is one it still leaves out after
//! the repair (also when it orders other objects instead); an answer that stays malformed
//! (not JSON, not names, a name twice) is an `internal` error naming the tool and the
//! problems. Without a VLM in the host the error says so (it contains "VLM").

use serde_json::{Value, json};
use trex_plugin_api::std_types::{RString, RVec};
use trex_plugin_api::{
    Extraction, Host, InputKind, Manifest, Plugin, PluginError, Representation, RepresentationKind,
    Request, export_plugin,
};
use trex_vision::config::{Config, object_key};
use trex_vision::segment::distinct_objects;
use trex_vision_script::vlm::{Dialogue, Problem, json_answer};

/// The registry name.
pub const NAME: &str = "VLMTaskTopoSorter";

const KEYS: &[&str] = &["max_repairs", "max_tokens"];
const DEFAULT_MAX_REPAIRS: u64 = 1;
const DEFAULT_MAX_TOKENS: u64 = 1000;

/// The tool, opened with its config: how many repairs it asks for and the token limit of
/// each completion.
#[derive(Debug)]
pub struct VlmTopoSorter {
    max_repairs: u32,
    max_tokens: u32,
}

/// A valid answer: the asked objects in order, and those the VLM cannot see.
#[derive(Clone, Debug, PartialEq)]
pub struct Sorted {
    /// The visible objects, most exposed first, spelled as the request names them.
    pub order: Vec<String>,
    /// The objects the VLM says it cannot see, spelled as the request names them.
    pub not_visible: Vec<String>,
}

impl Plugin for VlmTopoSorter {
    fn manifest() -> Manifest {
        Manifest::new(NAME, env!("CARGO_PKG_VERSION"))
            // The paper lists rgb_image and instruction; the object list is what is ordered.
            .inputs(&[
                InputKind::RgbImage,
                InputKind::Instruction,
                InputKind::ObjectList,
            ])
            .output(
                RepresentationKind::Order,
                "task_relevant_topo_order : an ordered list of object IDs sorted by their extraction priority (from most exposed to most occluded), the same list for each object in object_list",
            )
            .format(json!({"type": "array", "shape": ["object_id_1", "object_id_2", "..."]}))
            .summary(
                "Prompts the VLM with the scene image, the instruction and the objects to infer \
                 their stacking and occlusion relationships and return them ordered from most \
                 exposed to most occluded, as strict JSON; validates the order as a permutation \
                 of the objects (or declared not visible) and asks once more with the problems \
                 when it is not.",
            )
            // The paper's measurement: the VLM's latency is all of it (parsing and checking
            // take microseconds, `cargo bench -p trex-vlm-topo-sorter`).
            .prior_s(3.8)
    }

    fn open(config: &Value) -> Result<Self, PluginError> {
        let config = Config::new(config, KEYS)?;
        Ok(VlmTopoSorter {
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
        let sorted = dialogue
            .run(host, &prompt(instruction, &objects), |answer| {
                sort(&json_answer(answer)?, &objects)
            })?
            .value;
        let order: RVec<RString> = sorted
            .order
            .iter()
            .map(|o| RString::from(o.as_str()))
            .collect();
        // The objects it does not see are missing, and left out of the order of the others.
        let mut result = Extraction::new();
        for object in &sorted.order {
            result.push(object, Representation::Order(order.clone()), None);
        }
        for hidden in &sorted.not_visible {
            result.push_missing(
                hidden,
                format!("{NAME}: the VLM does not see '{hidden}' in the image"),
            );
        }
        Ok(result)
    }
}

export_plugin!(VlmTopoSorter);

const SYSTEM: &str = "You are the scene-understanding module of a robot arm. From one RGB image \
    of the scene, an instruction and a list of objects, you work out which objects rest on, \
    lean on, cover or hide which, and order the objects for handling: the most exposed first \
    (nothing on or in front of it: safe to take now), the most occluded last (under, behind or \
    inside others). Answer with JSON only, in the form the schema gives.";

/// The user message.
pub fn prompt(instruction: &str, objects: &[String]) -> String {
    let names: Vec<String> = objects.iter().map(|o| format!("\"{o}\"")).collect();
    format!(
        "# Task\n\nInstruction: {instruction}\n\nObjects: {}\n\nOrder these objects by \
         extraction priority, from the most exposed to the most occluded, judging stacking and \
         occlusion from the image. `order` holds every object you can see, each exactly once, \
         with its name exactly as listed; an object you cannot see in the image goes in \
         `not_visible` instead. Answer like this:\n\n\
         {{\"reasoning\": \"one or two sentences: what rests on or hides what\", \"order\": \
         [\"top plate\", \"middle plate\", \"bottom plate\"], \"not_visible\": []}}",
        names.join(", ")
    )
}

/// The strict schema of the answer.
pub fn schema() -> Value {
    let strings = json!({"type": "array", "items": {"type": "string"}});
    json!({
        "type": "object",
        "properties": {
            "reasoning": {"type": "string"},
            "order": strings,
            "not_visible": strings
        },
        "required": ["reasoning", "order", "not_visible"],
        "additionalProperties": false
    })
}

/// The answer checked as a permutation of `objects` (names as asked), or every problem.
pub fn sort(value: &Value, objects: &[String]) -> Result<Sorted, Problem> {
    let (order, hidden) = match value {
        Value::Array(_) => (Some(value), None),
        Value::Object(map) => (map.get("order"), map.get("not_visible")),
        other => {
            return Err(Problem::internal(format!(
                "the answer must be a JSON object with \"order\" and \"not_visible\", found {}",
                clip(&other.to_string())
            )));
        }
    };
    // Problems with the answer's form (types, repeats); names it does not know or leaves out
    // are counted apart.
    let mut problems = Vec::new();
    let mut names = |v: Option<&Value>, field: &str, required: bool| -> Vec<String> {
        match v {
            None | Some(Value::Null) if !required => Vec::new(),
            Some(Value::Array(items)) => items
                .iter()
                .filter_map(|item| match item.as_str() {
                    Some(s) => Some(s.to_string()),
                    None => {
                        problems.push(format!("\"{field}\" must hold object names, found {item}"));
                        None
                    }
                })
                .collect(),
            _ => {
                problems.push(format!("\"{field}\" must be an array of object names"));
                Vec::new()
            }
        }
    };
    let order = names(order, "order", true);
    let hidden = names(hidden, "not_visible", false);
    let canonical = |name: &str| objects.iter().find(|o| object_key(o) == object_key(name));
    let mut seen: Vec<&String> = Vec::new();
    let mut sorted = Sorted {
        order: Vec::new(),
        not_visible: Vec::new(),
    };
    let mut unknown = Vec::new();
    for (name, visible) in order
        .iter()
        .map(|n| (n, true))
        .chain(hidden.iter().map(|n| (n, false)))
    {
        match canonical(name) {
            None => unknown.push(format!("\"{name}\"")),
            Some(object) if seen.contains(&object) => {
                problems.push(format!("\"{object}\" appears more than once"))
            }
            Some(object) => {
                seen.push(object);
                if visible {
                    sorted.order.push(object.clone());
                } else {
                    sorted.not_visible.push(object.clone());
                }
            }
        }
    }
    let form_is_fine = problems.is_empty();
    if !unknown.is_empty() {
        problems.push(format!(
            "{} {} not among the objects listed",
            unknown.join(", "),
            if unknown.len() == 1 { "is" } else { "are" }
        ));
    }
    let missing: Vec<&String> = objects.iter().filter(|o| !seen.contains(o)).collect();
    if !missing.is_empty() {
        let quoted: Vec<String> = missing.iter().map(|m| format!("\"{m}\"")).collect();
        problems.push(format!(
            "the order leaves out {} (give every object listed exactly once, in order or in \
             not_visible)",
            quoted.join(", ")
        ));
    }
    if problems.is_empty() {
        return Ok(sorted);
    }
    let message = problems.join("; ");
    // A well-formed order of other objects than those asked (ones it sees instead) cannot
    // place the missing ones: not found. A malformed answer is a bad answer.
    Err(match missing.first() {
        Some(first) if form_is_fine => Problem::not_found(first, message),
        _ => Problem::internal(message),
    })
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

    fn names(n: &[&str]) -> Vec<String> {
        n.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn the_manifest_is_valid() {
        assert_eq!(VlmTopoSorter::manifest().problems(), Vec::<String>::new());
    }

    #[test]
    fn config_errors_name_the_key() {
        for (config, key) in [
            (json!({"max_repairs": "one"}), "'max_repairs'"),
            (json!({"order": []}), "'order'"),
        ] {
            let e = VlmTopoSorter::open(&config).expect_err("refused");
            assert_eq!(e.kind, ErrorKind::BadInput);
            assert!(e.message.contains(key), "{e} should name {key}");
        }
    }

    #[test]
    fn a_permutation_is_accepted_with_the_names_as_asked() {
        let objects = names(&["Top Plate", "bottom plate", "cup"]);
        let got = sort(
            &json!({"order": ["top plate", " Bottom Plate"], "not_visible": ["CUP"]}),
            &objects,
        )
        .expect("valid");
        assert_eq!(got.order, names(&["Top Plate", "bottom plate"]));
        assert_eq!(got.not_visible, names(&["cup"]));
        let bare = sort(&json!(["cup", "bottom plate", "top plate"]), &objects).expect("valid");
        assert_eq!(bare.order[0], "cup");
    }

    #[test]
    fn non_permutations_say_what_is_wrong() {
        let objects = names(&["a", "b", "c"]);
        let e = sort(
            &json!({"order": ["a", "a", "d"], "not_visible": []}),
            &objects,
        )
        .unwrap_err();
        assert_eq!(e.kind, ErrorKind::Internal, "a repeat is malformed");
        for says in [
            "\"a\" appears more than once",
            "\"d\" is not among",
            "leaves out \"b\", \"c\"",
        ] {
            assert!(e.message.contains(says), "{} should say {says}", e.message);
        }
        let e = sort(&json!({"order": ["a", "b"], "not_visible": []}), &objects).unwrap_err();
        assert_eq!(
            (e.kind, e.object.as_deref()),
            (ErrorKind::NotFound, Some("c"))
        );
        // Other objects instead of the one asked: it is not placed.
        let e = sort(
            &json!({"order": ["a", "x"], "not_visible": ["b"]}),
            &objects,
        )
        .unwrap_err();
        assert_eq!(
            (e.kind, e.object.as_deref()),
            (ErrorKind::NotFound, Some("c"))
        );
        assert!(e.message.contains("\"x\" is not among"), "{}", e.message);
        assert!(sort(&json!({"order": "a, b, c"}), &objects).is_err());
        assert!(sort(&json!({"order": [1, 2, 3]}), &objects).is_err());
        assert!(sort(&json!("a b c"), &objects).is_err());
        let e = sort(
            &json!({"order": ["a", "b"], "not_visible": ["b", "c"]}),
            &objects,
        )
        .unwrap_err();
        assert!(
            e.message.contains("\"b\" appears more than once"),
            "{}",
            e.message
        );
    }
}
