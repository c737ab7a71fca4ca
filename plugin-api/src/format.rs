//! The registry's `output_format` templates and the values they describe.
//!
//! A template is the paper's notation, read as a small schema:
//! * `"float"`, `"int"`, `"number"`, `"string"`, `"bool"`: a value of that type; any other
//!   string (`"state1"`, `"object_id_1"`) is a placeholder for a string.
//! * `[T, "..."]`: an array of any length whose elements all match `T`; `[A, B]`: exactly two
//!   elements matching `A` and `B`.
//! * `{"type": T, "shape": S}`: a typed declaration. Numeric `T` with a shape like `[4, 4]` is a
//!   nested array of those dimensions (names like `"H"` match any size); `"array"` matches `S`
//!   as an array template; `"dict"` and image types match any object.
//! * any other object: every key must be present with a matching value (extra keys allowed).

use crate::{Point3, Pose, Representation, RepresentationKind, StateMachine, SubImage, Vector3};
use abi_stable::std_types::{RString, RVec};
use serde_json::Value;

/// `Ok` if `value` has the shape `template` describes, else where and why not.
pub fn matches(template: &Value, value: &Value) -> Result<(), String> {
    matches_at(template, value, "$")
}

fn matches_at(template: &Value, value: &Value, at: &str) -> Result<(), String> {
    match template {
        Value::String(t) => leaf(t, value, at),
        Value::Array(items) => array(items, value, at),
        Value::Object(map) => match map.get("type").and_then(Value::as_str) {
            Some(ty) => declared(ty, map.get("shape"), value, at),
            None => {
                let Value::Object(obj) = value else {
                    return Err(format!(
                        "{at}: expected an object, found {}",
                        type_name(value)
                    ));
                };
                for (key, t) in map {
                    let v = obj
                        .get(key)
                        .ok_or_else(|| format!("{at}: missing key '{key}'"))?;
                    matches_at(t, v, &format!("{at}.{key}"))?;
                }
                Ok(())
            }
        },
        other => Err(format!("{at}: template {other} is not a type")),
    }
}

fn leaf(t: &str, value: &Value, at: &str) -> Result<(), String> {
    let ok = match t {
        "float" | "number" | "double" => value.is_number(),
        "int" | "integer" => value.is_i64() || value.is_u64(),
        "bool" | "boolean" => value.is_boolean(),
        _ => value.is_string(),
    };
    ok.then_some(())
        .ok_or_else(|| format!("{at}: expected {t}, found {}", type_name(value)))
}

fn array(items: &[Value], value: &Value, at: &str) -> Result<(), String> {
    let Value::Array(values) = value else {
        return Err(format!(
            "{at}: expected an array, found {}",
            type_name(value)
        ));
    };
    let repeated = items.last().and_then(Value::as_str) == Some("...");
    if repeated {
        let Some(element) = items.first().filter(|_| items.len() >= 2) else {
            return Err(format!("{at}: template [\"...\"] names no element type"));
        };
        for (i, v) in values.iter().enumerate() {
            matches_at(element, v, &format!("{at}[{i}]"))?;
        }
        return Ok(());
    }
    if items.len() != values.len() {
        return Err(format!(
            "{at}: expected {} elements, found {}",
            items.len(),
            values.len()
        ));
    }
    for (i, (t, v)) in items.iter().zip(values).enumerate() {
        matches_at(t, v, &format!("{at}[{i}]"))?;
    }
    Ok(())
}

fn declared(ty: &str, shape: Option<&Value>, value: &Value, at: &str) -> Result<(), String> {
    match ty {
        "array" | "list" => match shape {
            Some(Value::Array(items)) => array(items, value, at),
            _ => value
                .is_array()
                .then_some(())
                .ok_or_else(|| format!("{at}: expected an array, found {}", type_name(value))),
        },
        "float" | "number" | "double" | "int" | "integer" => match shape {
            Some(Value::Array(dims)) => dims_match(ty, dims, value, at),
            _ => leaf(ty, value, at),
        },
        // Dicts and images have free-form keys in the paper's notation: only the kind of value
        // is checked.
        _ => value.is_object().then_some(()).ok_or_else(|| {
            format!(
                "{at}: expected {ty} (an object), found {}",
                type_name(value)
            )
        }),
    }
}

fn dims_match(ty: &str, dims: &[Value], value: &Value, at: &str) -> Result<(), String> {
    let Some((first, rest)) = dims.split_first() else {
        return leaf(ty, value, at);
    };
    let Value::Array(values) = value else {
        return Err(format!(
            "{at}: expected an array, found {}",
            type_name(value)
        ));
    };
    if let Some(n) = first.as_u64()
        && values.len() as u64 != n
    {
        return Err(format!(
            "{at}: expected {n} elements, found {}",
            values.len()
        ));
    }
    for (i, v) in values.iter().enumerate() {
        dims_match(ty, rest, v, &format!("{at}[{i}]"))?;
    }
    Ok(())
}

fn type_name(value: &Value) -> &'static str {
    match value {
        Value::Null => "null",
        Value::Bool(_) => "a bool",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

/// `Ok` if `template` describes values of `kind`, else why not: a representative value of the
/// kind, with as many elements as the template fixes when it is a fixed-length list (eight
/// corners, two keypoints), must match it.
pub fn describes(template: &Value, kind: RepresentationKind) -> Result<(), String> {
    matches(template, &sample_of_length(kind, fixed_length(template)))
}

/// How many elements a fixed-length list template has (`[A, B, C]`, or a typed `array` of
/// one); `None` for a repeated list (`[T, "..."]`) or anything else.
pub fn fixed_length(template: &Value) -> Option<usize> {
    let items = match template {
        Value::Array(items) => items,
        Value::Object(map) => match (map.get("type").and_then(Value::as_str), map.get("shape")) {
            (Some("array" | "list"), Some(Value::Array(items))) => items,
            _ => return None,
        },
        _ => return None,
    };
    let repeated = items.last().and_then(Value::as_str) == Some("...");
    // An empty list fixes nothing an answer could match (answers are never empty).
    (!repeated && !items.is_empty()).then_some(items.len())
}

/// A representative value of `kind`, in template shape: a manifest's format must describe it
/// (lists have two elements; see [`describes`] for fixed-length templates).
pub fn sample(kind: RepresentationKind) -> Value {
    sample_of_length(kind, None)
}

/// [`sample`] with `length` elements for the list kinds (points, vectors, orders).
fn sample_of_length(kind: RepresentationKind, length: Option<usize>) -> Value {
    let n = length.unwrap_or(2);
    let p = Point3::new(0.1, 0.2, 0.3);
    let identity = [
        1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
    ];
    let names = |n: &[&str]| n.iter().map(|s| RString::from(*s)).collect::<RVec<_>>();
    let representation = match kind {
        RepresentationKind::Points => Representation::Points(vec![p; n].into()),
        RepresentationKind::Vectors => Representation::Vectors(
            vec![
                Vector3 {
                    start: p,
                    end: Point3::new(0.2, 0.2, 0.3),
                };
                n
            ]
            .into(),
        ),
        RepresentationKind::Pose => Representation::Pose(Pose { matrix: identity }),
        RepresentationKind::SubImage => Representation::SubImage(SubImage {
            offset: [0, 0],
            width: 1,
            height: 1,
            rgb: vec![0, 0, 0].into(),
            intrinsics: crate::Intrinsics {
                fx: 1.0,
                fy: 1.0,
                cx: 0.0,
                cy: 0.0,
            },
        }),
        RepresentationKind::StateMachine => Representation::StateMachine(StateMachine {
            states: names(&["closed", "open"]),
            current: "closed".into(),
            transitions: RVec::new(),
        }),
        RepresentationKind::Order => Representation::Order(
            (0..n)
                .map(|i| RString::from(format!("object_{i}")))
                .collect(),
        ),
    };
    representation.to_format_json("object")
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn paper_templates_describe_their_kinds() {
        let cases = [
            (
                json!([{"x": "float", "y": "float", "z": "float"}, "..."]),
                RepresentationKind::Points,
            ),
            (
                json!({"type": "float", "shape": [4, 4]}),
                RepresentationKind::Pose,
            ),
            (
                json!({"type": "RGB_image", "shape": ["H", "W", 3]}),
                RepresentationKind::SubImage,
            ),
            (
                json!([{"start_point": {"x": "float", "y": "float", "z": "float"},
                        "end_point": {"x": "float", "y": "float", "z": "float"}}, "..."]),
                RepresentationKind::Vectors,
            ),
            (
                json!({"type": "dict", "shape": {"object_id": ["state1", "state2", "..."],
                       "transitions": [{"from": "state", "to": "state", "trigger": "string"}, "..."]}}),
                RepresentationKind::StateMachine,
            ),
            (
                json!({"type": "array", "shape": ["object_id_1", "object_id_2", "..."]}),
                RepresentationKind::Order,
            ),
        ];
        for (template, kind) in cases {
            assert_eq!(matches(&template, &sample(kind)), Ok(()), "{kind}");
        }
    }

    #[test]
    fn fixed_length_templates_are_judged_on_their_own_terms() {
        let xyz = json!({"x": "float", "y": "float", "z": "float"});
        let corners = Value::Array(vec![xyz.clone(); 8]);
        assert_eq!(fixed_length(&corners), Some(8));
        assert_eq!(describes(&corners, RepresentationKind::Points), Ok(()));
        let two = json!([xyz, {"x": "float", "y": "float", "z": "float"}]);
        assert_eq!(describes(&two, RepresentationKind::Points), Ok(()));
        let typed = json!({"type": "array", "shape": ["first", "second", "third"]});
        assert_eq!(describes(&typed, RepresentationKind::Order), Ok(()));
        // An answer of another length is the tool's fault, and says so.
        let seven = Value::Array(vec![json!({"x": 0.0, "y": 0.0, "z": 0.0}); 7]);
        assert_eq!(
            matches(&corners, &seven),
            Err("$: expected 8 elements, found 7".to_string())
        );
        // Repeated lists and non-list kinds are as before.
        let repeated = json!([xyz, "..."]);
        assert_eq!(fixed_length(&repeated), None);
        assert_eq!(describes(&repeated, RepresentationKind::Points), Ok(()));
        assert!(describes(&corners, RepresentationKind::Pose).is_err());
        for kind in [RepresentationKind::Points, RepresentationKind::Order] {
            assert!(describes(&json!([]), kind).is_err(), "{kind}");
        }
    }

    #[test]
    fn mismatches_say_where() {
        let points = json!([{"x": "float", "y": "float", "z": "float"}, "..."]);
        let err = matches(&points, &json!([{"x": 1.0, "y": 2.0}])).unwrap_err();
        assert_eq!(err, "$[0]: missing key 'z'");
        let pose = json!({"type": "float", "shape": [4, 4]});
        assert!(matches(&pose, &sample(RepresentationKind::Points)).is_err());
        assert!(matches(&points, &sample(RepresentationKind::Pose)).is_err());
    }
}
