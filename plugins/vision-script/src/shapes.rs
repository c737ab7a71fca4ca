//! The result shapes a script must return, and reading them per object.
//!
//! * points: `#{"red block": [[u, v], …], …}` (one `[u, v]` alone is one point);
//! * vectors: `#{"hammer": [[u0, v0], [u1, v1]], …}` (start, end), or an array of such pairs;
//! * `()` for an object the script finds is not visible;
//! * with one object asked for, its value alone (no map) is accepted too.
//!
//! Keys match object names exactly, else ignoring case and surrounding space.

use serde_json::Value;
use trex_vision::config::object_key;

/// A pixel `[u, v]` (sub-pixel allowed).
pub type Pixel = [f64; 2];

/// Most pixels one object may get: more is not a representation, it is a mask.
pub const MAX_PIXELS_PER_OBJECT: usize = 1000;

/// What the script says about one object.
#[derive(Clone, Debug, PartialEq)]
pub enum Located<T> {
    /// The script placed it: its pixels.
    Found(T),
    /// The script returned `()` for it.
    NotVisible,
}

/// Each asked object's entry, in the order asked.
pub type PerObject<T> = Vec<(String, Located<T>)>;

/// Why a result does not have the shape asked for. The text is written for the VLM.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ShapeError {
    /// The result, or an object's entry, is not of the shape asked for; the text says how.
    #[error("{0}")]
    Shape(String),
    /// The result map has no entry for some asked objects.
    #[error(
        "has no entry for {} (give () for an object that is not visible); its keys are: {}",
        quoted(missing),
        if keys.is_empty() { "none".to_string() } else { quoted(keys) }
    )]
    Missing {
        /// The asked objects without an entry.
        missing: Vec<String>,
        /// The keys the map does have.
        keys: Vec<String>,
    },
}

fn quoted(names: &[String]) -> String {
    names
        .iter()
        .map(|n| format!("\"{n}\""))
        .collect::<Vec<_>>()
        .join(", ")
}

fn kind_of(value: &Value) -> &'static str {
    match value {
        Value::Null => "() (nothing)",
        Value::Bool(_) => "a bool",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "a map",
    }
}

/// Each asked object's value in the result (`None` when it is `()`), in the order asked.
fn per_object<'a>(
    value: &'a Value,
    objects: &[String],
    example: &str,
) -> Result<Vec<(String, Option<&'a Value>)>, ShapeError> {
    let single = |v: &'a Value| {
        let v = (!v.is_null()).then_some(v);
        Ok(vec![(objects[0].clone(), v)])
    };
    match value {
        Value::Object(map) => {
            let mut out = Vec::with_capacity(objects.len());
            let mut missing = Vec::new();
            for object in objects {
                let entry = map.get(object).or_else(|| {
                    map.iter()
                        .find(|(k, _)| object_key(k) == object_key(object))
                        .map(|(_, v)| v)
                });
                match entry {
                    Some(v) => out.push((object.clone(), (!v.is_null()).then_some(v))),
                    None => missing.push(object.clone()),
                }
            }
            if missing.is_empty() {
                Ok(out)
            } else {
                Err(ShapeError::Missing {
                    missing,
                    keys: map.keys().cloned().collect(),
                })
            }
        }
        Value::Array(_) | Value::Null if objects.len() == 1 => single(value),
        other => Err(ShapeError::Shape(format!(
            "must be a map from each object's name to its {example}, like #{{\"{}\": …}}; \
             it is {}",
            objects.first().map(String::as_str).unwrap_or("object"),
            kind_of(other)
        ))),
    }
}

fn pixel(value: &Value, at: &str) -> Result<Pixel, ShapeError> {
    let bad = || {
        ShapeError::Shape(format!(
            "{at} must be a pixel [u, v] of two numbers, found {}",
            brief(value)
        ))
    };
    let Value::Array(items) = value else {
        return Err(bad());
    };
    match items.as_slice() {
        [u, v] => match (u.as_f64(), v.as_f64()) {
            (Some(u), Some(v)) if u.is_finite() && v.is_finite() => Ok([u, v]),
            _ => Err(bad()),
        },
        _ => Err(bad()),
    }
}

fn is_pixel(value: &Value) -> bool {
    matches!(value, Value::Array(items) if items.len() == 2 && items.iter().all(Value::is_number))
}

fn brief(value: &Value) -> String {
    let text = value.to_string();
    match text.char_indices().nth(80) {
        Some((cut, _)) => format!("{}…", &text[..cut]),
        None => text,
    }
}

/// Reads a points result: each object's pixels, or not visible.
pub fn points(value: &Value, objects: &[String]) -> Result<PerObject<Vec<Pixel>>, ShapeError> {
    per_object(value, objects, "array of pixels [[u, v], …]")?
        .into_iter()
        .map(|(object, v)| {
            let Some(v) = v else {
                return Ok((object, Located::NotVisible));
            };
            let at = format!("\"{object}\"");
            let pixels = if is_pixel(v) {
                vec![pixel(v, &at)?]
            } else {
                let Value::Array(items) = v else {
                    return Err(ShapeError::Shape(format!(
                        "{at} must be an array of pixels [[u, v], …] (or () if it is not \
                         visible), found {}",
                        brief(v)
                    )));
                };
                items
                    .iter()
                    .enumerate()
                    .map(|(i, p)| pixel(p, &format!("{at}[{i}]")))
                    .collect::<Result<Vec<_>, _>>()?
            };
            check_count(&at, pixels.len(), "points")?;
            Ok((object, Located::Found(pixels)))
        })
        .collect()
}

fn check_count(at: &str, n: usize, what: &str) -> Result<(), ShapeError> {
    if n == 0 {
        return Err(ShapeError::Shape(format!(
            "{at} has no {what}; give () for an object that is not visible"
        )));
    }
    if n > MAX_PIXELS_PER_OBJECT {
        return Err(ShapeError::Shape(format!(
            "{at} has {n} {what}, more than {MAX_PIXELS_PER_OBJECT}: give the few that matter"
        )));
    }
    Ok(())
}

fn vector(value: &Value, at: &str) -> Result<[Pixel; 2], ShapeError> {
    let Value::Array(items) = value else {
        return Err(ShapeError::Shape(format!(
            "{at} must be a vector [[u0, v0], [u1, v1]] (start, end), found {}",
            brief(value)
        )));
    };
    let [start, end] = items.as_slice() else {
        return Err(ShapeError::Shape(format!(
            "{at} must be a vector of two pixels [[u0, v0], [u1, v1]] (start, end), found {} \
             elements",
            items.len()
        )));
    };
    let (start, end) = (
        pixel(start, &format!("{at}[0]"))?,
        pixel(end, &format!("{at}[1]"))?,
    );
    if start == end {
        return Err(ShapeError::Shape(format!(
            "{at} has zero length: its start and end are both {start:?}"
        )));
    }
    Ok([start, end])
}

/// Reads a vectors result: each object's (start, end) pixel pairs, or not visible.
pub fn vectors(
    value: &Value,
    objects: &[String],
) -> Result<PerObject<Vec<[Pixel; 2]>>, ShapeError> {
    per_object(value, objects, "vector [[u0, v0], [u1, v1]]")?
        .into_iter()
        .map(|(object, v)| {
            let Some(v) = v else {
                return Ok((object, Located::NotVisible));
            };
            let at = format!("\"{object}\"");
            let single = matches!(v, Value::Array(items) if items.first().is_some_and(is_pixel));
            let vectors = if single {
                vec![vector(v, &at)?]
            } else {
                let Value::Array(items) = v else {
                    return Err(ShapeError::Shape(format!(
                        "{at} must be a vector [[u0, v0], [u1, v1]] or an array of them (or () \
                         if it is not visible), found {}",
                        brief(v)
                    )));
                };
                items
                    .iter()
                    .enumerate()
                    .map(|(i, x)| vector(x, &format!("{at}[{i}]")))
                    .collect::<Result<Vec<_>, _>>()?
            };
            check_count(&at, vectors.len(), "vectors")?;
            Ok((object, Located::Found(vectors)))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn names(n: &[&str]) -> Vec<String> {
        n.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn points_by_object_with_shortcuts() {
        let got = points(
            &json!({"Red Block ": [10, 20], "green block": [[1, 2], [3.5, 4]], "blue": null}),
            &names(&["red block", "green block", "blue"]),
        )
        .expect("valid");
        assert_eq!(got[0].1, Located::Found(vec![[10.0, 20.0]]));
        assert_eq!(got[1].1, Located::Found(vec![[1.0, 2.0], [3.5, 4.0]]));
        assert_eq!(got[2].1, Located::NotVisible);
        let one = points(&json!([[5, 6]]), &names(&["mug"])).expect("an array for one object");
        assert_eq!(one[0].1, Located::Found(vec![[5.0, 6.0]]));
    }

    #[test]
    fn bad_points_say_what_and_where() {
        let objects = names(&["red block", "green block"]);
        let e = points(&json!({"red block": [[1, 2]]}), &objects).unwrap_err();
        assert!(
            matches!(&e, ShapeError::Missing { missing, .. } if missing == &names(&["green block"]))
        );
        assert!(e.to_string().contains("\"red block\""), "{e}");
        let e = points(&json!("here"), &objects).unwrap_err().to_string();
        assert!(e.contains("a string") && e.contains("map"), "{e}");
        let e = points(
            &json!({"red block": [[1, "x"]], "green block": []}),
            &objects,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("\"red block\"[0]"), "{e}");
        let e = points(&json!({"red block": [1, 2], "green block": []}), &objects)
            .unwrap_err()
            .to_string();
        assert!(e.contains("no points"), "{e}");
    }

    #[test]
    fn vectors_one_or_many() {
        let objects = names(&["hammer", "saw"]);
        let got = vectors(
            &json!({"hammer": [[0, 0], [10, 0]], "saw": [[[0, 0], [0, 5]], [[1, 1], [2, 2]]]}),
            &objects,
        )
        .expect("valid");
        assert_eq!(got[0].1, Located::Found(vec![[[0.0, 0.0], [10.0, 0.0]]]));
        let Located::Found(saw) = &got[1].1 else {
            panic!("found")
        };
        assert_eq!(saw.len(), 2);
        let e = vectors(&json!({"hammer": [[1, 1], [1, 1]], "saw": null}), &objects)
            .unwrap_err()
            .to_string();
        assert!(e.contains("zero length"), "{e}");
        let e = vectors(&json!({"hammer": [[1, 1]], "saw": null}), &objects)
            .unwrap_err()
            .to_string();
        assert!(e.contains("two pixels"), "{e}");
    }
}
