//! Representations in the world frame: what extraction produces and constraint scripts read.
//!
//! The JSON shapes are ARCHITECTURE.md's "Representations JSON": one tool result
//! `{"tool": …, "objects": {name: {"kind": …}}}`, a bare `{"objects": …}` or `{name: {…}}` map,
//! a map of tool results, or an array of tool results merged by object.

use std::collections::BTreeMap;
use trex_plan::shorten;

use nalgebra::{Isometry3, Matrix3, Matrix4, Point3, Rotation3, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value, json};

/// A transition of a state machine representation (e.g. a drawer: closed → open by "pull handle").
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Transition {
    /// The state it leaves.
    pub from: String,
    /// The state it reaches.
    pub to: String,
    /// What causes it, in words ("pull handle").
    pub trigger: String,
}

/// One object's representation, in the world frame (metres, radians).
#[derive(Debug, Clone, PartialEq)]
pub enum Rep {
    /// Points on the object (a centre, keypoints), metres; scripts read `.point` (the first),
    /// `.points`, and `.named`, the points by the names the tool gives them.
    Points {
        /// The points, in the tool's order.
        points: Vec<Point3<f64>>,
        /// One name per point (a tool's `point_names`), or empty when the points are unnamed.
        names: Vec<String>,
    },
    /// Each vector as (start, end).
    Vectors(Vec<(Point3<f64>, Point3<f64>)>),
    /// The object's pose in the world; scripts read `.pose`.
    Pose(Isometry3<f64>),
    /// The object's discrete states (a drawer: closed, open) and the one it is in.
    StateMachine {
        /// Every state, by name.
        states: Vec<String>,
        /// The state it is in now (script `.state`).
        current: String,
        /// How it goes from one state to another.
        transitions: Vec<Transition>,
    },
    /// An order of object names (a stack top to bottom, what to take first); script `.order`.
    Order(Vec<String>),
}

/// Kind strings as they appear in JSON (`"kind"`) and in CoG's validation.
pub const KINDS: [&str; 5] = ["points", "vectors", "pose", "state_machine", "order"];

impl Rep {
    /// Unnamed points.
    pub fn points(points: Vec<Point3<f64>>) -> Rep {
        Rep::Points {
            points,
            names: Vec::new(),
        }
    }

    /// The kind string of this representation, as in JSON.
    pub fn kind(&self) -> &'static str {
        match self {
            Rep::Points { .. } => "points",
            Rep::Vectors(_) => "vectors",
            Rep::Pose(_) => "pose",
            Rep::StateMachine { .. } => "state_machine",
            Rep::Order(_) => "order",
        }
    }

    /// The fields a script can read on `reps["name"]` for an object of this kind.
    pub fn fields(&self) -> &'static [&'static str] {
        // A kind this crate produced is always known.
        Rep::fields_of_kind(self.kind()).unwrap_or(&[])
    }

    /// The fields a script can read for a kind string (`None` for an unknown kind).
    /// Every kind also has `.name` and `.kind`.
    pub fn fields_of_kind(kind: &str) -> Option<&'static [&'static str]> {
        Some(match kind {
            "points" => &["point", "points", "named"],
            "vectors" => &["vector", "vectors"],
            "pose" => &["pose"],
            "state_machine" => &["state", "states", "transitions"],
            "order" => &["order"],
            _ => return None,
        })
    }

    /// Applies a world-frame rigid motion: every point p becomes `delta * p`, a pose P becomes
    /// `delta * P`. States and orders have no geometry and stay as they are.
    pub fn transform(&mut self, delta: &Isometry3<f64>) {
        match self {
            Rep::Points { points, .. } => points.iter_mut().for_each(|p| *p = delta * *p),
            Rep::Vectors(vectors) => vectors.iter_mut().for_each(|(s, e)| {
                *s = delta * *s;
                *e = delta * *e;
            }),
            Rep::Pose(pose) => *pose = delta * *pose,
            Rep::StateMachine { .. } | Rep::Order(_) => {}
        }
    }

    fn to_json(&self) -> Value {
        match self {
            Rep::Points { points, names } => {
                let points: Vec<[f64; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
                if names.is_empty() {
                    json!({"kind": "points", "points": points})
                } else {
                    json!({"kind": "points", "points": points, "names": names})
                }
            }
            Rep::Vectors(vectors) => {
                let vectors: Vec<Value> = vectors
                    .iter()
                    .map(|(s, e)| json!({"start": [s.x, s.y, s.z], "end": [e.x, e.y, e.z]}))
                    .collect();
                json!({"kind": "vectors", "vectors": vectors})
            }
            Rep::Pose(pose) => {
                let m = pose.to_homogeneous();
                let rows: Vec<[f64; 4]> = (0..4)
                    .map(|r| [m[(r, 0)], m[(r, 1)], m[(r, 2)], m[(r, 3)]])
                    .collect();
                json!({"kind": "pose", "pose": rows})
            }
            Rep::StateMachine {
                states,
                current,
                transitions,
            } => json!({"kind": "state_machine", "states": states, "current": current,
                        "transitions": transitions}),
            Rep::Order(order) => json!({"kind": "order", "order": order}),
        }
    }
}

/// An error in representation JSON. Each names the object and the field at fault.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RepsError {
    /// The document as a whole has the wrong shape.
    #[error("representations: {}", shorten(.0))]
    Shape(String),
    /// An object's entry is wrong as a whole (not a JSON object, unknown kind, …).
    #[error("object \"{}\": {}", shorten(object), shorten(message))]
    Object {
        /// The object's name.
        object: String,
        /// What is wrong.
        message: String,
    },
    /// One field of an object's entry is missing or malformed.
    #[error(
        "object \"{}\", field \"{}\": {}",
        shorten(object),
        shorten(field),
        shorten(message)
    )]
    Field {
        /// The object's name.
        object: String,
        /// The field (`points`, `pose`, …).
        field: String,
        /// What is wrong.
        message: String,
    },
    /// An error inside one element of an array of tool results.
    #[error("tool result {index}{}: {source}", tool.as_ref().map(|t| format!(" ({})", shorten(t))).unwrap_or_default())]
    InResult {
        /// The element's index in the array.
        index: usize,
        /// The element's `tool`, when it names one.
        tool: Option<String>,
        /// The error inside it.
        source: Box<RepsError>,
    },
}

/// Representations of all objects of a scene, by object name, in the world frame.
///
/// The second field is the element a policy's `repeat(names)` binds while its block of stages
/// runs (script `reps.item`; [`Reps::with_item`]): not a representation, so neither
/// [`Reps::to_json`] nor [`Reps::from_json`] carries it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Reps(pub BTreeMap<String, Rep>, Option<String>);

impl Reps {
    /// Reads any of the accepted shapes (see the module docs). When two tool results report
    /// the same object, the later one wins: it is the newer extraction. Objects of kind
    /// `sub_image` are skipped: they are image crops for a finer tool, not geometry a
    /// constraint can read.
    pub fn from_json(value: &Value) -> Result<Reps, RepsError> {
        let mut reps = Reps::default();
        match value {
            Value::Array(results) => {
                for (index, result) in results.iter().enumerate() {
                    let tool = result
                        .get("tool")
                        .and_then(Value::as_str)
                        .map(str::to_owned);
                    let parsed = match result {
                        Value::Object(map) => parse_document(map),
                        other => Err(RepsError::Shape(format!(
                            "expected a tool result object, found {}",
                            type_name(other)
                        ))),
                    };
                    let parsed = parsed.map_err(|source| RepsError::InResult {
                        index,
                        tool,
                        source: Box::new(source),
                    })?;
                    reps.0.extend(parsed.0);
                }
            }
            Value::Object(map) => reps = parse_document(map)?,
            other => {
                return Err(RepsError::Shape(format!(
                    "expected a tool result {{\"objects\": …}}, a map of objects or an array of \
                     tool results, found {}",
                    type_name(other)
                )));
            }
        }
        Ok(reps)
    }

    /// `{"objects": {name: {"kind": …, …}}}`, which [`Reps::from_json`] reads back.
    pub fn to_json(&self) -> Value {
        let objects: Map<String, Value> = self
            .0
            .iter()
            .map(|(name, rep)| (name.clone(), rep.to_json()))
            .collect();
        json!({ "objects": objects })
    }

    /// A copy with one object rigidly moved by the world-frame motion `delta` (a grasped object
    /// moving with the hand: `delta = ee_now * ee_at_grasp⁻¹`). An unknown object moves nothing.
    pub fn moved_with(&self, object: &str, delta: &Isometry3<f64>) -> Reps {
        let mut moved = self.clone();
        moved.move_with(object, delta);
        moved
    }

    /// In place: moves one object rigidly by `delta`; false if there is no such object.
    pub fn move_with(&mut self, object: &str, delta: &Isometry3<f64>) -> bool {
        match self.0.get_mut(object) {
            Some(rep) => {
                rep.transform(delta);
                true
            }
            None => false,
        }
    }

    /// Object name → kind string (`points`, `vectors`, `pose`, `state_machine`, `order`).
    pub fn kinds(&self) -> BTreeMap<String, &'static str> {
        self.0
            .iter()
            .map(|(name, rep)| (name.clone(), rep.kind()))
            .collect()
    }

    /// These representations with `item` as the element of a policy's repeat that the stage
    /// runs for: constraint code (and a policy) reads it as `reps.item`, an object name.
    pub fn with_item(mut self, item: impl Into<String>) -> Reps {
        self.1 = Some(item.into());
        self
    }

    /// Sets (`Some`) or clears (`None`) the element `reps.item` reads.
    pub fn set_item(&mut self, item: Option<String>) {
        self.1 = item;
    }

    /// The element of a policy's repeat these representations are bound to, if any.
    pub fn item(&self) -> Option<&str> {
        self.1.as_deref()
    }

    /// The representation of `object`, if there is one.
    pub fn get(&self, object: &str) -> Option<&Rep> {
        self.0.get(object)
    }

    /// Sets the representation of `object`, returning the one it replaces.
    pub fn insert(&mut self, object: impl Into<String>, rep: Rep) -> Option<Rep> {
        self.0.insert(object.into(), rep)
    }
}

/// One JSON object: a tool result (`"objects"` key), a map of objects, or a map of tool results.
fn parse_document(map: &Map<String, Value>) -> Result<Reps, RepsError> {
    if let Some(objects) = map.get("objects") {
        return match objects {
            Value::Object(objects) => parse_objects(objects),
            other => Err(RepsError::Shape(format!(
                "\"objects\" must be a map of object name → representation, found {}",
                type_name(other)
            ))),
        };
    }
    let mut reps = Reps::default();
    for (index, (key, value)) in map.iter().enumerate() {
        if let Value::Object(result) = value
            && result.contains_key("objects")
        {
            // A map of tool results, keyed by tool (or anything else).
            let parsed = parse_document(result).map_err(|source| RepsError::InResult {
                index,
                tool: Some(key.clone()),
                source: Box::new(source),
            })?;
            reps.0.extend(parsed.0);
        } else if let Some(rep) = parse_object(key, value)? {
            reps.0.insert(key.clone(), rep);
        }
    }
    Ok(reps)
}

fn parse_objects(objects: &Map<String, Value>) -> Result<Reps, RepsError> {
    let mut reps = Reps::default();
    for (name, value) in objects {
        if let Some(rep) = parse_object(name, value)? {
            reps.0.insert(name.clone(), rep);
        }
    }
    Ok(reps)
}

/// One object's entry; `None` for kinds that carry no geometry for constraints (`sub_image`).
fn parse_object(name: &str, value: &Value) -> Result<Option<Rep>, RepsError> {
    let object_error = |message: String| RepsError::Object {
        object: name.to_owned(),
        message,
    };
    let Value::Object(entry) = value else {
        return Err(object_error(format!(
            "expected a representation {{\"kind\": …}}, found {}",
            type_name(value)
        )));
    };
    let fields = Fields {
        object: name,
        entry,
    };
    let kind = match entry.get("kind") {
        Some(Value::String(kind)) => kind.as_str(),
        Some(other) => {
            return Err(fields.error(
                "kind",
                format!("expected a string, found {}", type_name(other)),
            ));
        }
        None => {
            return Err(object_error(format!(
                "has no \"kind\" (one of {}, sub_image)",
                KINDS.join(", ")
            )));
        }
    };
    let rep = match kind {
        "points" => fields.named_points()?,
        "vectors" => Rep::Vectors(fields.vectors("vectors")?),
        "pose" => Rep::Pose(fields.pose("pose")?),
        "state_machine" => fields.state_machine()?,
        "order" => Rep::Order(fields.strings("order")?),
        "sub_image" => return Ok(None),
        other => {
            return Err(fields.error(
                "kind",
                format!(
                    "unknown kind \"{other}\" (expected one of {}, sub_image)",
                    KINDS.join(", ")
                ),
            ));
        }
    };
    Ok(Some(rep))
}

/// A vector representation's (start, end).
type StartEnd = (Point3<f64>, Point3<f64>);

/// Field readers for one object's entry; their errors name the object and the field path.
struct Fields<'a> {
    object: &'a str,
    entry: &'a Map<String, Value>,
}

impl Fields<'_> {
    fn error(&self, field: impl Into<String>, message: impl Into<String>) -> RepsError {
        RepsError::Field {
            object: self.object.to_owned(),
            field: field.into(),
            message: message.into(),
        }
    }

    fn required(&self, field: &str) -> Result<&Value, RepsError> {
        self.entry
            .get(field)
            .ok_or_else(|| self.error(field, "missing"))
    }

    fn array<'v>(&self, path: &str, value: &'v Value) -> Result<&'v Vec<Value>, RepsError> {
        value.as_array().ok_or_else(|| {
            self.error(
                path,
                format!("expected an array, found {}", type_name(value)),
            )
        })
    }

    fn number(&self, path: &str, value: &Value) -> Result<f64, RepsError> {
        match value.as_f64() {
            Some(x) if x.is_finite() => Ok(x),
            _ => Err(self.error(
                path,
                format!("expected a number, found {}", type_name(value)),
            )),
        }
    }

    fn point(&self, path: &str, value: &Value) -> Result<Point3<f64>, RepsError> {
        let items = self.array(path, value)?;
        if items.len() != 3 {
            return Err(self.error(
                path,
                format!("expected [x, y, z], found {} numbers", items.len()),
            ));
        }
        let mut xyz = [0.0; 3];
        for (i, item) in items.iter().enumerate() {
            xyz[i] = self.number(&format!("{path}[{i}]"), item)?;
        }
        Ok(Point3::from(xyz))
    }

    fn points(&self, field: &str) -> Result<Vec<Point3<f64>>, RepsError> {
        let items = self.array(field, self.required(field)?)?;
        items
            .iter()
            .enumerate()
            .map(|(i, item)| self.point(&format!("{field}[{i}]"), item))
            .collect()
    }

    /// `points`, and `names` when the entry has them: one distinct name per point.
    fn named_points(&self) -> Result<Rep, RepsError> {
        let points = self.points("points")?;
        let names = match self.entry.get("names") {
            None => Vec::new(),
            Some(_) => self.strings("names")?,
        };
        if !names.is_empty() && names.len() != points.len() {
            return Err(self.error(
                "names",
                format!("{} names for {} points", names.len(), points.len()),
            ));
        }
        if let Some((i, name)) = names
            .iter()
            .enumerate()
            .find(|(i, n)| names[..*i].contains(n))
        {
            return Err(self.error(format!("names[{i}]"), format!("\"{name}\" is named twice")));
        }
        Ok(Rep::Points { points, names })
    }

    fn vectors(&self, field: &str) -> Result<Vec<StartEnd>, RepsError> {
        let items = self.array(field, self.required(field)?)?;
        let mut vectors = Vec::with_capacity(items.len());
        for (i, item) in items.iter().enumerate() {
            let path = format!("{field}[{i}]");
            let end_point = |end: &str| {
                let value = item
                    .get(end)
                    .ok_or_else(|| self.error(format!("{path}.{end}"), "missing"))?;
                self.point(&format!("{path}.{end}"), value)
            };
            if !item.is_object() {
                return Err(self.error(
                    &path,
                    format!(
                        "expected {{\"start\": [x, y, z], \"end\": [x, y, z]}}, found {}",
                        type_name(item)
                    ),
                ));
            }
            vectors.push((end_point("start")?, end_point("end")?));
        }
        Ok(vectors)
    }

    /// A 4×4 row-major rigid transform; the rotation part must be orthonormal and proper.
    fn pose(&self, field: &str) -> Result<Isometry3<f64>, RepsError> {
        let rows = self.array(field, self.required(field)?)?;
        if rows.len() != 4 {
            return Err(self.error(
                field,
                format!("expected 4 rows of 4 numbers, found {} rows", rows.len()),
            ));
        }
        let mut m = Matrix4::<f64>::zeros();
        for (r, row) in rows.iter().enumerate() {
            let path = format!("{field}[{r}]");
            let row = self.array(&path, row)?;
            if row.len() != 4 {
                return Err(self.error(&path, format!("expected 4 numbers, found {}", row.len())));
            }
            for (c, x) in row.iter().enumerate() {
                m[(r, c)] = self.number(&format!("{path}[{c}]"), x)?;
            }
        }
        const TOLERANCE: f64 = 1e-3;
        let bottom = m.fixed_view::<1, 4>(3, 0);
        if (bottom - nalgebra::RowVector4::new(0.0, 0.0, 0.0, 1.0))
            .abs()
            .max()
            > TOLERANCE
        {
            return Err(self.error(
                format!("{field}[3]"),
                format!("the last row of a rigid transform is [0, 0, 0, 1], found {bottom}"),
            ));
        }
        let rotation: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
        let off_orthonormal = (rotation.transpose() * rotation - Matrix3::identity())
            .abs()
            .max();
        if off_orthonormal > TOLERANCE || rotation.determinant() <= 0.0 {
            return Err(self.error(
                field,
                format!(
                    "the upper-left 3×3 block is not a rotation (|RᵀR − I| = {off_orthonormal:.3}, \
                     det = {:.3})",
                    rotation.determinant()
                ),
            ));
        }
        // Snap small numerical drift onto SO(3) so that downstream maths stays exact.
        let rotation = Rotation3::from_matrix(&rotation);
        let translation = Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]);
        Ok(Isometry3::from_parts(
            translation,
            UnitQuaternion::from_rotation_matrix(&rotation),
        ))
    }

    fn string(&self, path: &str, value: &Value) -> Result<String, RepsError> {
        value.as_str().map(str::to_owned).ok_or_else(|| {
            self.error(
                path,
                format!("expected a string, found {}", type_name(value)),
            )
        })
    }

    fn strings(&self, field: &str) -> Result<Vec<String>, RepsError> {
        let items = self.array(field, self.required(field)?)?;
        items
            .iter()
            .enumerate()
            .map(|(i, item)| self.string(&format!("{field}[{i}]"), item))
            .collect()
    }

    fn state_machine(&self) -> Result<Rep, RepsError> {
        let states = self.strings("states")?;
        let current = self.string("current", self.required("current")?)?;
        if !states.contains(&current) {
            return Err(self.error(
                "current",
                format!("\"{current}\" is not one of the states {states:?}"),
            ));
        }
        let transitions = match self.entry.get("transitions") {
            None => Vec::new(),
            Some(value) => {
                let items = self.array("transitions", value)?;
                let mut transitions = Vec::with_capacity(items.len());
                for (i, item) in items.iter().enumerate() {
                    let path = format!("transitions[{i}]");
                    let part = |key: &str| {
                        let value = item
                            .get(key)
                            .ok_or_else(|| self.error(format!("{path}.{key}"), "missing"))?;
                        self.string(&format!("{path}.{key}"), value)
                    };
                    let transition = Transition {
                        from: part("from")?,
                        to: part("to")?,
                        trigger: part("trigger")?,
                    };
                    for (key, state) in [("from", &transition.from), ("to", &transition.to)] {
                        if !states.contains(state) {
                            return Err(self.error(
                                format!("{path}.{key}"),
                                format!("\"{state}\" is not one of the states {states:?}"),
                            ));
                        }
                    }
                    transitions.push(transition);
                }
                transitions
            }
        };
        Ok(Rep::StateMachine {
            states,
            current,
            transitions,
        })
    }
}

fn type_name(value: &Value) -> &'static str {
    match value {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}
