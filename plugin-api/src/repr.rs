//! The spatial representations a plugin returns, all in the camera frame.

use crate::{ErrorKind, Intrinsics, PluginError};
use abi_stable::{
    StableAbi,
    std_types::{ROption, RString, RVec},
};
use serde_json::{Value, json};
use std::fmt;

/// A point in metres.
#[repr(C)]
#[derive(StableAbi, Clone, Copy, Debug, PartialEq)]
pub struct Point3 {
    /// Coordinate, metres.
    pub x: f64,
    /// Coordinate, metres.
    pub y: f64,
    /// Coordinate, metres.
    pub z: f64,
}

impl Point3 {
    /// The point `(x, y, z)`, metres.
    pub fn new(x: f64, y: f64, z: f64) -> Self {
        Point3 { x, y, z }
    }

    /// The coordinates as `[x, y, z]`.
    pub fn to_array(self) -> [f64; 3] {
        [self.x, self.y, self.z]
    }

    /// True if no coordinate is NaN or infinite.
    pub fn is_finite(self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.z.is_finite()
    }
}

/// A directed segment: a direction with a place, e.g. a hammer's handle-to-head axis.
#[repr(C)]
#[derive(StableAbi, Clone, Copy, Debug, PartialEq)]
pub struct Vector3 {
    /// Where the segment starts (e.g. the handle), metres.
    pub start: Point3,
    /// Where it ends (e.g. the head), metres; must differ from `start`.
    pub end: Point3,
}

/// A rigid transform `camera_from_object`, row-major 4×4.
#[repr(C)]
#[derive(StableAbi, Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Row-major: `matrix[4 * row + col]`; the last row is `[0, 0, 0, 1]`.
    pub matrix: [f64; 16],
}

impl Pose {
    /// The matrix as four rows.
    pub fn rows(&self) -> [[f64; 4]; 4] {
        let m = &self.matrix;
        [
            [m[0], m[1], m[2], m[3]],
            [m[4], m[5], m[6], m[7]],
            [m[8], m[9], m[10], m[11]],
            [m[12], m[13], m[14], m[15]],
        ]
    }
}

/// A crop of the RGB image around an object, with what is needed to use it as a frame.
#[repr(C)]
#[derive(StableAbi, Clone, Debug, PartialEq)]
pub struct SubImage {
    /// Top-left corner of the crop in the full image, pixels.
    pub offset: [u32; 2],
    /// Crop width, pixels.
    pub width: u32,
    /// Crop height, pixels.
    pub height: u32,
    /// Row-major RGB8, `width * height * 3` bytes.
    pub rgb: RVec<u8>,
    /// Intrinsics of the crop's pixels: the full image's, shifted by `offset` (and scaled, for
    /// a tool that resampled the crop: then `width`×`height` is the resampled size).
    pub intrinsics: Intrinsics,
}

#[repr(C)]
#[derive(StableAbi, Clone, Debug, PartialEq)]
/// One edge of a [`StateMachine`]: `trigger` moves the object from state `from` to state `to`.
pub struct Transition {
    /// The state the transition leaves; one of [`StateMachine::states`].
    pub from: RString,
    /// The state it enters; one of [`StateMachine::states`].
    pub to: RString,
    /// What causes it, in words (e.g. `pull the handle`).
    pub trigger: RString,
}

/// A finite state machine of one object: its discrete states, the one it is in now, and how
/// to move between them.
#[repr(C)]
#[derive(StableAbi, Clone, Debug, PartialEq)]
pub struct StateMachine {
    /// The object's possible states, by name.
    pub states: RVec<RString>,
    /// The state the object is in now; one of `states`.
    pub current: RString,
    /// The moves between states.
    pub transitions: RVec<Transition>,
}

/// The kinds of representation, by the names used in the registry, plans and JSON.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum RepresentationKind {
    /// [`Representation::Points`].
    Points,
    /// [`Representation::Vectors`].
    Vectors,
    /// [`Representation::Pose`].
    Pose,
    /// [`Representation::SubImage`].
    SubImage,
    /// [`Representation::StateMachine`].
    StateMachine,
    /// [`Representation::Order`].
    Order,
}

impl RepresentationKind {
    /// Every kind, in declaration order.
    pub const ALL: [RepresentationKind; 6] = [
        RepresentationKind::Points,
        RepresentationKind::Vectors,
        RepresentationKind::Pose,
        RepresentationKind::SubImage,
        RepresentationKind::StateMachine,
        RepresentationKind::Order,
    ];

    /// The kind's registry name, e.g. `sub_image`.
    pub fn as_str(self) -> &'static str {
        match self {
            RepresentationKind::Points => "points",
            RepresentationKind::Vectors => "vectors",
            RepresentationKind::Pose => "pose",
            RepresentationKind::SubImage => "sub_image",
            RepresentationKind::StateMachine => "state_machine",
            RepresentationKind::Order => "order",
        }
    }

    /// The kind named `name` (exact, as [`RepresentationKind::as_str`] spells it), or `None`.
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.as_str() == name)
    }
}

impl fmt::Display for RepresentationKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// One object's representation.
#[repr(u8)]
#[derive(StableAbi, Clone, Debug, PartialEq)]
pub enum Representation {
    /// Points on the object, camera frame, metres; at least one.
    Points(RVec<Point3>),
    /// Directed segments, camera frame, metres; at least one, none of zero length.
    Vectors(RVec<Vector3>),
    /// The object's pose `camera_from_object`; a rigid transform.
    Pose(Pose),
    /// A crop of the RGB image around the object.
    SubImage(SubImage),
    /// The object's discrete states and the one it is in.
    StateMachine(StateMachine),
    /// Object names in an order (e.g. the order to stack them); not empty.
    Order(RVec<RString>),
}

impl Representation {
    /// Which kind of representation this is.
    pub fn kind(&self) -> RepresentationKind {
        match self {
            Representation::Points(_) => RepresentationKind::Points,
            Representation::Vectors(_) => RepresentationKind::Vectors,
            Representation::Pose(_) => RepresentationKind::Pose,
            Representation::SubImage(_) => RepresentationKind::SubImage,
            Representation::StateMachine(_) => RepresentationKind::StateMachine,
            Representation::Order(_) => RepresentationKind::Order,
        }
    }

    /// The value in the shape of the paper's `output_format` templates, e.g.
    /// `[{"x": 0.1, "y": 0.2, "z": 0.3}]` for points. [`crate::format::matches`] checks it
    /// against a manifest's declared format.
    pub fn to_format_json(&self, object: &str) -> Value {
        let xyz = |p: &Point3| json!({"x": p.x, "y": p.y, "z": p.z});
        match self {
            Representation::Points(points) => points.iter().map(xyz).collect(),
            Representation::Vectors(vectors) => vectors
                .iter()
                .map(|v| json!({"start_point": xyz(&v.start), "end_point": xyz(&v.end)}))
                .collect(),
            Representation::Pose(pose) => json!(pose.rows()),
            Representation::SubImage(s) => {
                json!({"offset": s.offset, "size": [s.width, s.height], "channels": 3})
            }
            Representation::StateMachine(m) => {
                let transitions: Vec<Value> = m
                    .transitions
                    .iter()
                    .map(|t| json!({"from": t.from.as_str(), "to": t.to.as_str(), "trigger": t.trigger.as_str()}))
                    .collect();
                let states: Vec<&str> = m.states.iter().map(|s| s.as_str()).collect();
                json!({ object: states, "current": m.current.as_str(), "transitions": transitions })
            }
            Representation::Order(order) => order.iter().map(|s| Value::from(s.as_str())).collect(),
        }
    }

    /// Problems that make this value garbage whatever the tool: non-finite numbers, an empty
    /// point list, a pose that is not a rigid transform, an inconsistent sub-image or state
    /// machine.
    pub fn problems(&self) -> Vec<String> {
        let mut problems = Vec::new();
        match self {
            Representation::Points(points) => {
                if points.is_empty() {
                    problems.push("no points".to_string());
                }
                if points.iter().any(|p| !p.is_finite()) {
                    problems.push("a point has non-finite coordinates".to_string());
                }
            }
            Representation::Vectors(vectors) => {
                if vectors.is_empty() {
                    problems.push("no vectors".to_string());
                }
                for v in vectors.iter() {
                    if !v.start.is_finite() || !v.end.is_finite() {
                        problems.push("a vector has non-finite coordinates".to_string());
                    } else if v.start == v.end {
                        problems.push("a vector has zero length".to_string());
                    }
                }
            }
            Representation::Pose(pose) => problems.extend(rigid_transform_problem(&pose.matrix)),
            Representation::SubImage(s) => {
                if s.width == 0 || s.height == 0 {
                    problems.push("empty sub-image".to_string());
                }
                if s.rgb.len() != 3 * s.width as usize * s.height as usize {
                    problems.push(format!(
                        "sub-image has {} bytes, {}x{} RGB8 needs {}",
                        s.rgb.len(),
                        s.width,
                        s.height,
                        3 * s.width as usize * s.height as usize
                    ));
                }
            }
            Representation::StateMachine(m) => {
                let known = |s: &RString| m.states.iter().any(|x| x == s);
                if m.states.is_empty() {
                    problems.push("state machine has no states".to_string());
                }
                if !known(&m.current) {
                    problems.push(format!(
                        "current state '{}' is not one of the states",
                        m.current
                    ));
                }
                for t in m.transitions.iter() {
                    if !known(&t.from) || !known(&t.to) {
                        problems.push(format!(
                            "transition {} -> {} names an unknown state",
                            t.from, t.to
                        ));
                    }
                }
            }
            Representation::Order(order) => {
                if order.is_empty() {
                    problems.push("empty order".to_string());
                }
            }
        }
        problems
    }
}

/// Why a row-major 4×4 is not a rigid transform, if it is not (tolerance 1e-3).
pub fn rigid_transform_problem(m: &[f64; 16]) -> Option<String> {
    if !m.iter().all(|v| v.is_finite()) {
        return Some("pose has non-finite entries".to_string());
    }
    if (m[12], m[13], m[14], m[15]) != (0.0, 0.0, 0.0, 1.0) {
        return Some("pose's last row is not [0, 0, 0, 1]".to_string());
    }
    for i in 0..3 {
        for j in 0..3 {
            let dot: f64 = (0..3).map(|k| m[4 * k + i] * m[4 * k + j]).sum();
            let want = if i == j { 1.0 } else { 0.0 };
            if (dot - want).abs() > 1e-3 {
                return Some("pose's rotation is not orthonormal".to_string());
            }
        }
    }
    let det = m[0] * (m[5] * m[10] - m[6] * m[9]) - m[1] * (m[4] * m[10] - m[6] * m[8])
        + m[2] * (m[4] * m[9] - m[5] * m[8]);
    (det < 0.0).then(|| "pose's rotation is a reflection (determinant -1)".to_string())
}

/// One object's result.
#[repr(C)]
#[derive(StableAbi, Clone, Debug, PartialEq)]
pub struct ObjectRepresentation {
    /// The object's name, as asked for (or as the tool names it).
    pub object: RString,
    /// The object's representation; its kind is the tool's declared output kind.
    pub representation: Representation,
    /// How much the tool trusts this result, in [0, 1], if it can say (e.g. an ICP fitness).
    pub score: ROption<f64>,
}

/// An object asked for that the tool did not find, and why.
#[repr(C)]
#[derive(StableAbi, Clone, Debug, PartialEq)]
pub struct MissingObject {
    /// The object's name, as asked for.
    pub object: RString,
    /// Why it was not found, in words (e.g. `no red pixels`).
    pub reason: RString,
}

/// What a plugin returns: one representation per object found, and each object asked for but
/// not found with the reason (a partial result: one object missing does not fail the others).
/// Every object asked for is in exactly one of the two lists. A call that finds none of them
/// may answer with every object missing or with a `not found` error; the host treats both
/// alike.
#[repr(C)]
#[derive(StableAbi, Clone, Debug, PartialEq, Default)]
pub struct Extraction {
    /// One entry per object found, each name at most once.
    pub objects: RVec<ObjectRepresentation>,
    /// The objects asked for and not found.
    pub missing: RVec<MissingObject>,
}

impl Extraction {
    /// An empty extraction.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds `object`'s representation (builder style).
    pub fn with(mut self, object: &str, representation: Representation) -> Self {
        self.push(object, representation, None);
        self
    }

    /// Adds `object`'s representation with an optional `score` in [0, 1].
    pub fn push(&mut self, object: &str, representation: Representation, score: Option<f64>) {
        self.objects.push(ObjectRepresentation {
            object: RString::from(object),
            representation,
            score: score.into(),
        });
    }

    /// Records that `object` was asked for and not found, and why.
    pub fn push_missing(&mut self, object: &str, reason: impl Into<String>) {
        self.missing.push(MissingObject {
            object: RString::from(object),
            reason: RString::from(reason.into()),
        });
    }

    /// A call's answer built object by object: `each` gives an object's representation and
    /// score, or an error. A `not found` error becomes the object's entry in
    /// [`Extraction::missing`] and the other objects are still answered; any other error ends
    /// the call with that error.
    pub fn per_object<'a, F>(
        objects: impl IntoIterator<Item = &'a str>,
        mut each: F,
    ) -> Result<Extraction, PluginError>
    where
        F: FnMut(&'a str) -> Result<(Representation, Option<f64>), PluginError>,
    {
        let mut extraction = Extraction::new();
        for object in objects {
            match each(object) {
                Ok((representation, score)) => extraction.push(object, representation, score),
                Err(e) if e.kind == ErrorKind::NotFound => {
                    extraction.push_missing(object, e.message.as_str())
                }
                Err(e) => return Err(e.for_object(object)),
            }
        }
        Ok(extraction)
    }

    /// Why `object` was not found, if the extraction reports it missing.
    pub fn missing_reason(&self, object: &str) -> Option<&str> {
        self.missing
            .iter()
            .find(|m| m.object == object)
            .map(|m| m.reason.as_str())
    }

    /// The representation of `object`, if the extraction has one.
    pub fn get(&self, object: &str) -> Option<&Representation> {
        self.objects
            .iter()
            .find(|o| o.object == object)
            .map(|o| &o.representation)
    }

    /// Everything wrong with this result for a tool that declared `kind` and was asked for
    /// `asked` (empty: the tool names its own objects). The host runs this on every result.
    pub fn problems(&self, kind: RepresentationKind, asked: &[&str]) -> Vec<String> {
        let mut problems = Vec::new();
        if self.objects.is_empty() && self.missing.is_empty() {
            problems.push("the result holds no objects".to_string());
        }
        for (i, m) in self.missing.iter().enumerate() {
            let name = m.object.as_str();
            if self.missing.iter().take(i).any(|n| n.object == m.object) {
                problems.push(format!("'{name}' is reported missing twice"));
            }
            if self.objects.iter().any(|o| o.object == m.object) {
                problems.push(format!("'{name}' is both answered and reported missing"));
            }
            if asked.is_empty() {
                problems.push(format!(
                    "'{name}' is reported missing, but the tool names its own objects"
                ));
            } else if !asked.contains(&name) {
                problems.push(format!(
                    "'{name}' is reported missing but was not asked for (asked: {})",
                    asked.join(", ")
                ));
            }
            if m.reason.trim().is_empty() {
                problems.push(format!("'{name}' is reported missing without a reason"));
            }
        }
        for (i, o) in self.objects.iter().enumerate() {
            let name = o.object.as_str();
            if self.objects.iter().take(i).any(|p| p.object == o.object) {
                problems.push(format!("'{name}' appears twice"));
            }
            if !asked.is_empty() && !asked.contains(&name) {
                problems.push(format!(
                    "'{name}' was not asked for (asked: {})",
                    asked.join(", ")
                ));
            }
            if o.representation.kind() != kind {
                problems.push(format!(
                    "'{name}' is a {} answer but the tool declares {kind}",
                    o.representation.kind()
                ));
            }
            if let ROption::RSome(score) = o.score
                && !(0.0..=1.0).contains(&score)
            {
                problems.push(format!("'{name}' has score {score}, outside [0, 1]"));
            }
            problems.extend(
                o.representation
                    .problems()
                    .into_iter()
                    .map(|p| format!("'{name}': {p}")),
            );
        }
        for object in asked {
            let answered = self.objects.iter().any(|o| o.object == *object);
            if !answered && self.missing_reason(object).is_none() {
                problems.push(format!("'{object}' was asked for but is neither answered nor reported missing (a tool that cannot find it must say why, in Extraction::missing or a not found error)"));
            }
        }
        problems
    }
}
