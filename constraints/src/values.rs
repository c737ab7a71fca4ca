//! The script-side values: vec3, pose, vector, object and reps, as Rhai custom types.
//!
//! Representations are converted to these once per `bind`/`set_reps`; each evaluation then
//! only clones reference-counted handles.

use std::collections::BTreeMap;
use std::fmt;
use std::sync::Arc;

use nalgebra::{Isometry3, Matrix3, Point3, Vector3};
use rhai::{Array, Dynamic, EvalAltResult, ImmutableString, Map, Position};

use crate::reps::{Rep, Reps};

/// A 3-vector (point or direction) in the world frame. Script type name `vec3`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Vec3(pub Vector3<f64>);

impl From<Point3<f64>> for Vec3 {
    fn from(p: Point3<f64>) -> Self {
        Vec3(p.coords)
    }
}

impl fmt::Display for Vec3 {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "vec3({}, {}, {})", self.0.x, self.0.y, self.0.z)
    }
}

/// A rigid pose: position and rotation. Script type name `pose`; the end effector `ee` and a
/// representation's `.pose` are both of this type.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct PoseVal {
    pub pos: Vector3<f64>,
    /// Columns are the unit axes x, y, z of the frame, in world coordinates.
    pub rot: Matrix3<f64>,
}

impl PoseVal {
    pub fn from_isometry(iso: &Isometry3<f64>) -> Self {
        PoseVal {
            pos: iso.translation.vector,
            rot: iso.rotation.to_rotation_matrix().into_inner(),
        }
    }

    pub fn axis(&self, i: usize) -> Vec3 {
        Vec3(self.rot.column(i).into_owned())
    }
}

impl fmt::Display for PoseVal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "pose(pos: {}, x: {}, y: {}, z: {})",
            Vec3(self.pos),
            self.axis(0),
            self.axis(1),
            self.axis(2)
        )
    }
}

/// A vector representation: from `start` to `end`. Script type name `vector`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct VectorVal {
    pub start: Vector3<f64>,
    pub end: Vector3<f64>,
}

impl fmt::Display for VectorVal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "vector(start: {}, end: {})",
            Vec3(self.start),
            Vec3(self.end)
        )
    }
}

/// A points representation's points by the names its tool gives them (`reps["box"].named`).
/// Script type name `named points`; `named["front_left"]` (or `named.front_left`) is a vec3,
/// and an unknown name is an error that lists the names there are.
#[derive(Debug, Clone)]
pub(crate) struct NamedPointsVal {
    object: ImmutableString,
    points: Arc<Vec<(String, Vec3)>>,
}

impl NamedPointsVal {
    /// The point named `name`, or an error naming the object and the names it has.
    pub fn get(&self, name: &str) -> Result<Vec3, Box<EvalAltResult>> {
        if let Some((_, point)) = self.points.iter().find(|(n, _)| n == name) {
            return Ok(*point);
        }
        let names: Vec<String> = self
            .points
            .iter()
            .map(|(n, _)| format!("\"{n}\""))
            .collect();
        Err(access_error(format!(
            "reps[\"{}\"].named has no point \"{name}\"; its points are {}",
            self.object,
            names.join(", ")
        )))
    }

    /// The names, in the tool's order.
    pub fn names(&self) -> Array {
        self.points
            .iter()
            .map(|(n, _)| Dynamic::from(n.clone()))
            .collect()
    }
}

impl fmt::Display for NamedPointsVal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let parts: Vec<String> = self
            .points
            .iter()
            .map(|(n, p)| format!("{n}: {p}"))
            .collect();
        write!(f, "#{{{}}}", parts.join(", "))
    }
}

/// One object of `reps`, with its fields already converted to script values.
/// Script type name `object`.
#[derive(Debug, Clone)]
pub(crate) struct ObjectVal(Arc<ObjectData>);

#[derive(Debug)]
struct ObjectData {
    /// What the fields were made from: `RepsVal::update` rebuilds only objects whose source
    /// changed.
    source: Rep,
    name: ImmutableString,
    kind: &'static str,
    /// Field name → value, for the fields this kind has (see [`Rep::fields`]).
    fields: BTreeMap<&'static str, Dynamic>,
    /// Why a listed field cannot be read (an empty points list has no `.point`).
    empty: BTreeMap<&'static str, String>,
}

impl ObjectVal {
    fn new(name: &str, rep: &Rep) -> ObjectVal {
        let mut fields = BTreeMap::new();
        let mut empty = BTreeMap::new();
        match rep {
            Rep::Points { points, names } => {
                let array: Array = points
                    .iter()
                    .map(|p| Dynamic::from(Vec3::from(*p)))
                    .collect();
                if names.is_empty() {
                    empty.insert(
                        "named",
                        "its tool does not name its points (no point_names in its manifest)"
                            .to_owned(),
                    );
                } else {
                    let named = NamedPointsVal {
                        object: name.into(),
                        points: Arc::new(
                            names
                                .iter()
                                .cloned()
                                .zip(points.iter().map(|p| Vec3::from(*p)))
                                .collect(),
                        ),
                    };
                    fields.insert("named", Dynamic::from(named));
                }
                match array.first() {
                    Some(first) => {
                        fields.insert("point", first.clone());
                    }
                    None => {
                        empty.insert("point", "its points list is empty".to_owned());
                    }
                }
                fields.insert("points", Dynamic::from_array(array));
            }
            Rep::Vectors(vectors) => {
                let array: Array = vectors
                    .iter()
                    .map(|(s, e)| {
                        Dynamic::from(VectorVal {
                            start: s.coords,
                            end: e.coords,
                        })
                    })
                    .collect();
                match array.first() {
                    Some(first) => {
                        fields.insert("vector", first.clone());
                    }
                    None => {
                        empty.insert("vector", "its vectors list is empty".to_owned());
                    }
                }
                fields.insert("vectors", Dynamic::from_array(array));
            }
            Rep::Pose(pose) => {
                fields.insert("pose", Dynamic::from(PoseVal::from_isometry(pose)));
            }
            Rep::StateMachine {
                states,
                current,
                transitions,
            } => {
                fields.insert("state", Dynamic::from(current.clone()));
                let states: Array = states.iter().map(|s| Dynamic::from(s.clone())).collect();
                fields.insert("states", Dynamic::from_array(states));
                let transitions: Array = transitions
                    .iter()
                    .map(|t| {
                        let mut map = Map::new();
                        map.insert("from".into(), Dynamic::from(t.from.clone()));
                        map.insert("to".into(), Dynamic::from(t.to.clone()));
                        map.insert("trigger".into(), Dynamic::from(t.trigger.clone()));
                        Dynamic::from_map(map)
                    })
                    .collect();
                fields.insert("transitions", Dynamic::from_array(transitions));
            }
            Rep::Order(order) => {
                let order: Array = order.iter().map(|s| Dynamic::from(s.clone())).collect();
                fields.insert("order", Dynamic::from_array(order));
            }
        }
        ObjectVal(Arc::new(ObjectData {
            source: rep.clone(),
            name: name.into(),
            kind: rep.kind(),
            fields,
            empty,
        }))
    }

    pub fn name(&self) -> ImmutableString {
        self.0.name.clone()
    }

    pub fn kind(&self) -> &'static str {
        self.0.kind
    }

    /// `object.field`, or an error naming the object, its kind and the fields it does have.
    pub fn field(&self, field: &str) -> Result<Dynamic, Box<EvalAltResult>> {
        if let Some(value) = self.0.fields.get(field) {
            return Ok(value.clone());
        }
        let data = &self.0;
        let message = match data.empty.get(field) {
            Some(why) => format!("reps[\"{}\"] has no .{field}: {why}", data.name),
            None => {
                let has: Vec<String> = Rep::fields_of_kind(data.kind)
                    .unwrap_or(&[])
                    .iter()
                    .map(|f| format!(".{f}"))
                    .collect();
                format!(
                    "reps[\"{}\"] is a {} representation: it has {}, not .{field}",
                    data.name,
                    data.kind,
                    has.join(" and ")
                )
            }
        };
        Err(access_error(message))
    }
}

impl fmt::Display for ObjectVal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "object(\"{}\", {})", self.0.name, self.0.kind)
    }
}

/// All objects, by name, and the element of a policy's repeat, if one is bound. Script type
/// name `reps`; read with `reps["name"]` and `reps.item`.
#[derive(Debug, Clone, Default)]
pub(crate) struct RepsVal(Arc<BTreeMap<String, ObjectVal>>, Option<ImmutableString>);

impl RepsVal {
    pub fn new(reps: &Reps) -> RepsVal {
        RepsVal(
            Arc::new(
                reps.0
                    .iter()
                    .map(|(name, rep)| (name.clone(), ObjectVal::new(name, rep)))
                    .collect(),
            ),
            reps.item().map(ImmutableString::from),
        )
    }

    /// Makes these the script values of `reps`, rebuilding only the objects that changed: the
    /// solver updates after every move of a grasped object, and usually one object moved.
    pub fn update(&mut self, reps: &Reps) {
        self.1 = reps.item().map(ImmutableString::from);
        let objects = Arc::make_mut(&mut self.0);
        if !objects.keys().eq(reps.0.keys()) {
            *self = RepsVal::new(reps);
            return;
        }
        for (object, (name, rep)) in objects.values_mut().zip(&reps.0) {
            if object.0.source != *rep {
                *object = ObjectVal::new(name, rep);
            }
        }
    }

    /// `reps["name"]`, or an error that lists what the objects are.
    pub fn object(&self, name: &str) -> Result<ObjectVal, Box<EvalAltResult>> {
        if let Some(object) = self.0.get(name) {
            return Ok(object.clone());
        }
        let have: Vec<String> = self
            .0
            .values()
            .map(|o| format!("\"{}\" ({})", o.name(), o.kind()))
            .collect();
        let have = if have.is_empty() {
            "there are no objects".to_owned()
        } else {
            format!("it has {}", have.join(", "))
        };
        Err(access_error(format!(
            "reps has no object \"{name}\"; {have}"
        )))
    }

    /// `reps.item`: the element of the policy's repeat the stage runs for, or an error saying
    /// that no repeat binds one here.
    pub fn item(&self) -> Result<ImmutableString, Box<EvalAltResult>> {
        self.1.clone().ok_or_else(|| {
            access_error(
                "reps.item is not set: it names the current element only in the stages of a \
                 block repeated by a policy's repeat(names), and this stage is not running in one",
            )
        })
    }

    pub fn contains(&self, name: &str) -> bool {
        self.0.contains_key(name)
    }

    pub fn names(&self) -> Array {
        self.0.keys().map(|k| Dynamic::from(k.clone())).collect()
    }
}

impl fmt::Display for RepsVal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let names: Vec<String> = self
            .0
            .values()
            .map(|o| format!("\"{}\": {}", o.name(), o.kind()))
            .collect();
        write!(f, "reps{{{}}}", names.join(", "))
    }
}

/// A script run-time error whose position the engine fills in at the call site.
pub(crate) fn runtime_error(message: impl Into<String>) -> Box<EvalAltResult> {
    Box::new(EvalAltResult::ErrorRuntime(
        Dynamic::from(message.into()),
        Position::NONE,
    ))
}

/// The tag (an i16, Rhai's smallest tag type) on the message of an [`access_error`]: it tells a read of something the
/// representations do not have from a failure that depends on their values, without
/// matching words (plan validation reports the first kind from a trial on placeholders).
pub(crate) const ACCESS_ERROR_TAG: i16 = 0x7265;

/// A [`runtime_error`] for reading what the representations do not have: an object that is
/// not there, a field its kind lacks, `reps.item` outside a repeated block.
pub(crate) fn access_error(message: impl Into<String>) -> Box<EvalAltResult> {
    let mut message = Dynamic::from(message.into());
    message.set_tag(ACCESS_ERROR_TAG.into());
    Box::new(EvalAltResult::ErrorRuntime(message, Position::NONE))
}

/// Whether `err` (the innermost error of a failed call) is an [`access_error`].
pub(crate) fn is_access_error(err: &EvalAltResult) -> bool {
    matches!(err, EvalAltResult::ErrorRuntime(value, _) if i64::from(value.tag()) == i64::from(ACCESS_ERROR_TAG))
}
