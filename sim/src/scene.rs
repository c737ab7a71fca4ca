//! Scene files: TOML describing the table, the camera, the robot, the objects (rigid or on a
//! joint) and the task's success checks. Everything here is plain data; [`crate::World`]
//! turns it into physics and [`crate::render`] into pixels.
//!
//! ```toml
//! [task]
//! instruction = "put the red block on the green block"
//! plan = "../plans/stack-blocks.json"     # relative to this file
//!
//! [camera]                                # defaults: a D435i-like 640×480, fx = fy = 615
//! eye = [1.05, 0.0, 0.75]
//! target = [0.45, 0.0, 0.0]
//!
//! [[object]]
//! name = "red block"
//! color = [200, 30, 30]
//! position = [0.5, 0.1, 0.025]
//! rpy_deg = [0, 0, 20]
//! shape = "box"                           # one part; or [[object.part]] tables
//! size = [0.05, 0.05, 0.05]
//! random = { x = [-0.04, 0.04], yaw_deg = [-30, 30] }
//!
//! [[check]]
//! kind = "on_top"
//! object = "red block"
//! support = "green block"
//! ```

use crate::check::{Check, JointKind};
use crate::obj::ObjError;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::Deserialize;
use std::path::{Path, PathBuf};
use trex_geometry::SeededRng;
use trex_render::Camera;

/// A scene file that could not be read.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The file could not be read.
    #[error("{file}: cannot read: {source}")]
    Read {
        /// The scene file.
        file: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// Not TOML, or not a scene (unknown keys, wrong types).
    #[error("{file}: {}", .source.to_string().trim_end())]
    Syntax {
        /// The scene file.
        file: String,
        /// The TOML parser's error, with its line and column.
        #[source]
        source: toml::de::Error,
    },
    /// A value the scene cannot be built with, named by its field.
    #[error("{file}: {field}: {reason}")]
    Invalid {
        /// The scene file.
        file: String,
        /// The field at fault (`object[2].size`).
        field: String,
        /// What is wrong with its value.
        reason: String,
    },
    /// An object's `mesh` file could not be read or is not a mesh.
    #[error("{file}: {field}: {source}")]
    Mesh {
        /// The scene file.
        file: String,
        /// The `mesh` field that names the file.
        field: String,
        /// Why the mesh could not be had.
        #[source]
        source: ObjError,
    },
}

impl SceneError {
    /// True when the scene (or a mesh it names) is at fault; false when a file could not be
    /// read, a runtime failure.
    pub fn is_bad_input(&self) -> bool {
        match self {
            SceneError::Read { .. } => false,
            SceneError::Syntax { .. } | SceneError::Invalid { .. } => true,
            SceneError::Mesh { source, .. } => source.is_bad_input(),
        }
    }
}

/// A scene file as written, before validation (see [`Scene`] for the validated form).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    /// `[task]`: the instruction and the plan, if the scene is a task.
    #[serde(default)]
    pub task: Option<TaskSpec>,
    /// `[camera]`.
    #[serde(default)]
    pub camera: CameraSpec,
    /// `[table]`.
    #[serde(default)]
    pub table: TableSpec,
    /// `[robot]`.
    #[serde(default)]
    pub robot: RobotSpec,
    /// The `[[object]]` tables.
    #[serde(default, rename = "object")]
    pub objects: Vec<ObjectSpec>,
    /// The `[[check]]` tables: what success is.
    #[serde(default, rename = "check")]
    pub checks: Vec<Check>,
    /// The `[[goal]]` tables.
    #[serde(default, rename = "goal")]
    pub goals: Vec<GoalSpec>,
    /// The `[[disturbance]]` tables.
    #[serde(default, rename = "disturbance")]
    pub disturbances: Vec<crate::disturb::DisturbanceSpec>,
}

/// A hand-placed goal state: where an object would be if the task were done. The checks'
/// tests put the objects there and expect the checks to pass.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalSpec {
    /// The object, by name.
    pub object: String,
    /// Its position in the world, metres.
    pub position: [f64; 3],
    /// Its orientation: roll, pitch, yaw about the world axes, degrees.
    #[serde(default)]
    pub rpy_deg: [f64; 3],
}

/// What the scene is for: the instruction and the hand-written plan that solves it.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSpec {
    /// The instruction given to the planner.
    pub instruction: String,
    /// A plan file, relative to the scene file.
    #[serde(default)]
    pub plan: Option<PathBuf>,
    /// What the rigid-body version leaves out of the paper's task.
    #[serde(default)]
    pub simplifications: Option<String>,
}

/// `[camera]`: where the simulated RGB-D camera is and its pinhole intrinsics.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// The camera's position in the world, metres.
    #[serde(default = "default_eye")]
    pub eye: [f64; 3],
    /// The world point it looks at, metres.
    #[serde(default = "default_target")]
    pub target: [f64; 3],
    /// Image width, pixels (default 640).
    #[serde(default = "default_width")]
    pub width: u32,
    /// Image height, pixels (default 480).
    #[serde(default = "default_height")]
    pub height: u32,
    /// Horizontal focal length, pixels (default 615).
    #[serde(default = "default_focal")]
    pub fx: f64,
    /// Vertical focal length, pixels (default 615).
    #[serde(default = "default_focal")]
    pub fy: f64,
    /// Standard deviation of the depth noise, metres (0: a perfect sensor).
    #[serde(default)]
    pub depth_noise_m: f64,
}

fn default_eye() -> [f64; 3] {
    [1.05, 0.0, 0.75]
}
fn default_target() -> [f64; 3] {
    [0.45, 0.0, 0.0]
}
fn default_width() -> u32 {
    640
}
fn default_height() -> u32 {
    480
}
fn default_focal() -> f64 {
    615.0
}

impl CameraSpec {
    /// The camera this describes: at `eye` looking at `target`, the principal point in the
    /// middle of the image.
    pub fn camera(&self) -> Camera {
        Camera::look_at(
            self.eye,
            self.target,
            self.width,
            self.height,
            self.fx,
            self.fy,
        )
    }
}

impl Default for CameraSpec {
    fn default() -> Self {
        CameraSpec {
            eye: default_eye(),
            target: default_target(),
            width: default_width(),
            height: default_height(),
            fx: default_focal(),
            fy: default_focal(),
            depth_noise_m: 0.0,
        }
    }
}

/// `[table]`: the table top, a horizontal rectangle.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TableSpec {
    /// Height of the top in the world (robot base) frame.
    #[serde(default)]
    pub height: f64,
    /// Its extent along world x, `[min, max]` metres.
    #[serde(default = "default_table_x")]
    pub x: [f64; 2],
    /// Its extent along world y, `[min, max]` metres.
    #[serde(default = "default_table_y")]
    pub y: [f64; 2],
    /// RGB.
    #[serde(default = "default_table_color")]
    pub color: [u8; 3],
}

fn default_table_x() -> [f64; 2] {
    [-0.3, 1.1]
}
fn default_table_y() -> [f64; 2] {
    [-0.6, 0.6]
}
fn default_table_color() -> [u8; 3] {
    [150, 146, 140]
}

impl Default for TableSpec {
    fn default() -> Self {
        TableSpec {
            height: 0.0,
            x: default_table_x(),
            y: default_table_y(),
            color: default_table_color(),
        }
    }
}

/// `[robot]`: which robot, and where its joints start.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSpec {
    /// A URDF file relative to the scene file; the built-in UR5e when absent.
    #[serde(default)]
    pub urdf: Option<PathBuf>,
    /// Joint positions at the start, radians; the robot's home pose when absent.
    #[serde(default)]
    pub start: Option<Vec<f64>>,
}

/// One object: a rigid body made of parts, free, fixed, or on a joint.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectSpec {
    /// The object's name: what instructions, plans and checks call it.
    pub name: String,
    /// RGB; a part with a colour of its own overrides it.
    #[serde(default = "default_object_color")]
    pub color: [u8; 3],
    /// Its position in the world, metres.
    pub position: [f64; 3],
    /// Its orientation: roll, pitch, yaw about the world axes, degrees.
    #[serde(default)]
    pub rpy_deg: [f64; 3],
    /// Kilograms (default 0.1).
    #[serde(default = "default_mass")]
    pub mass: f64,
    /// Does not move (a cabinet, a bin bolted down).
    #[serde(default)]
    pub fixed: bool,
    /// Friction coefficient of its surfaces.
    #[serde(default = "default_friction")]
    pub friction: f64,
    // A one-part object: the part's shape fields on the object itself. (Written out here and
    // in `PartSpec` rather than flattened: serde cannot deny unknown fields through a flatten,
    // and a misspelt field must be an error that names it.)
    /// `box`, `cylinder` (axis = local z), `sphere` or `mesh` (a Wavefront OBJ file).
    #[serde(default)]
    pub shape: Option<String>,
    /// A box's edge lengths, metres.
    #[serde(default)]
    pub size: Option<[f64; 3]>,
    /// A cylinder's or sphere's radius, metres.
    #[serde(default)]
    pub radius: Option<f64>,
    /// A cylinder's height, metres.
    #[serde(default)]
    pub height: Option<f64>,
    /// A mesh's OBJ file, relative to the scene file.
    #[serde(default)]
    pub mesh: Option<PathBuf>,
    /// A mesh's scale factor (default 1).
    #[serde(default)]
    pub scale: Option<f64>,
    /// The `[[object.part]]` tables of an object made of several parts.
    #[serde(default, rename = "part")]
    pub parts: Vec<PartSpec>,
    /// Per-trial randomisation of its pose.
    #[serde(default)]
    pub random: Random,
    /// The joint that holds it to its parent, if it is on one.
    #[serde(default)]
    pub joint: Option<JointSpec>,
}

fn default_object_color() -> [u8; 3] {
    [180, 180, 180]
}
fn default_mass() -> f64 {
    0.1
}
fn default_friction() -> f64 {
    0.8
}

/// The fields that describe one primitive (of a part or a one-part object).
struct ShapeFields<'a> {
    shape: Option<&'a str>,
    size: Option<[f64; 3]>,
    radius: Option<f64>,
    height: Option<f64>,
    mesh: Option<&'a Path>,
    scale: Option<f64>,
}

macro_rules! shape_fields {
    ($s:expr) => {
        ShapeFields {
            shape: $s.shape.as_deref(),
            size: $s.size,
            radius: $s.radius,
            height: $s.height,
            mesh: $s.mesh.as_deref(),
            scale: $s.scale,
        }
    };
}

/// One `[[object.part]]`: a primitive placed in its object's frame.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PartSpec {
    /// `box`, `cylinder` (axis = local z), `sphere` or `mesh` (a Wavefront OBJ file).
    #[serde(default)]
    pub shape: Option<String>,
    /// A box's edge lengths, metres.
    #[serde(default)]
    pub size: Option<[f64; 3]>,
    /// A cylinder's or sphere's radius, metres.
    #[serde(default)]
    pub radius: Option<f64>,
    /// A cylinder's height, metres.
    #[serde(default)]
    pub height: Option<f64>,
    /// A mesh's OBJ file, relative to the scene file.
    #[serde(default)]
    pub mesh: Option<PathBuf>,
    /// A mesh's scale factor (default 1).
    #[serde(default)]
    pub scale: Option<f64>,
    /// Position of the part in the object's frame.
    #[serde(default)]
    pub offset: [f64; 3],
    /// Its orientation in the object's frame: roll, pitch, yaw, degrees.
    #[serde(default)]
    pub rpy_deg: [f64; 3],
    /// The object's colour when absent.
    #[serde(default)]
    pub color: Option<[u8; 3]>,
}

/// Per-trial randomisation: uniform offsets added to the object's pose.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Random {
    /// The range `[lo, hi]` of the offset along world x, metres.
    #[serde(default)]
    pub x: Option<[f64; 2]>,
    /// The range of the offset along world y, metres.
    #[serde(default)]
    pub y: Option<[f64; 2]>,
    /// The range of the turn about world z, degrees.
    #[serde(default)]
    pub yaw_deg: Option<[f64; 2]>,
    /// One of these joint travels at the start (the joint's units), each equally likely: a
    /// drawer left shut or open. Only for an object on a joint; each within its limits.
    #[serde(default)]
    pub joint_start: Option<Vec<f64>>,
}

/// A joint from the object to its parent (another object, or the world).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointSpec {
    /// `prismatic` or `revolute`.
    #[serde(rename = "type")]
    pub kind: String,
    /// Another object's name; the world when absent. Parent and child do not collide.
    #[serde(default)]
    pub parent: Option<String>,
    /// In the object's frame.
    pub axis: [f64; 3],
    /// A point on the axis, in the object's frame (the hinge of a revolute joint).
    #[serde(default)]
    pub anchor: [f64; 3],
    /// Travel from the scene pose: metres (prismatic) or degrees (revolute).
    pub limits: [f64; 2],
    /// Where along its travel the joint starts (same units, within `limits`): a drawer left
    /// open, a lid ajar. The scene pose is travel 0 either way.
    #[serde(default)]
    pub start: f64,
    /// A spring back to the scene pose (a push button). rapier's acceleration-based motor:
    /// per unit of the body's mass, 1/s² (a cap sags g/stiffness under its own weight).
    #[serde(default)]
    pub stiffness: f64,
    /// Resistance to motion: the spring's damping, or without a spring a velocity motor
    /// towards rest whose gain and force bound are this value (acceleration-based, 1/s). It
    /// is weak friction: it slows a hinge but does not hold a lid against gravity.
    #[serde(default = "default_joint_damping")]
    pub damping: f64,
}

fn default_joint_damping() -> f64 {
    1.0
}

/// A primitive, validated.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// A box centred on the part's origin.
    Box {
        /// Half the edge lengths, metres.
        half_extents: Vector3<f64>,
    },
    /// A cylinder about the part's local z, centred on its origin.
    Cylinder {
        /// Metres.
        radius: f64,
        /// Half the height, metres.
        half_height: f64,
    },
    /// A ball centred on the part's origin.
    Sphere {
        /// Metres.
        radius: f64,
    },
    /// A triangle mesh (scaled), in the part's frame.
    Mesh {
        /// Vertex positions, metres.
        vertices: Vec<[f64; 3]>,
        /// Triangles as indices into `vertices`.
        triangles: Vec<[u32; 3]>,
    },
}

/// A validated part: shape, place in the object, colour.
#[derive(Debug, Clone)]
pub struct Part {
    /// The primitive.
    pub shape: Shape,
    /// The part's pose in its object's frame.
    pub local: Isometry3<f64>,
    /// RGB.
    pub color: [u8; 3],
}

/// A validated joint.
#[derive(Debug, Clone)]
pub struct Joint {
    /// Prismatic or revolute.
    pub kind: JointKind,
    /// The parent object's name; the world when `None`.
    pub parent: Option<String>,
    /// The joint axis, in the object's frame.
    pub axis: Vector3<f64>,
    /// A point on the axis, in the object's frame.
    pub anchor: Vector3<f64>,
    /// Metres or radians.
    pub limits: [f64; 2],
    /// Travel at the start, metres or radians.
    pub start: f64,
    /// The spring back to the scene pose (see [`JointSpec::stiffness`]).
    pub stiffness: f64,
    /// Resistance to motion (see [`JointSpec::damping`]).
    pub damping: f64,
}

/// A validated object.
#[derive(Debug, Clone)]
pub struct Object {
    /// The object's name.
    pub name: String,
    /// Its pose in the world, at travel 0 of its joint (if any).
    pub pose: Isometry3<f64>,
    /// Its parts, at least one.
    pub parts: Vec<Part>,
    /// Kilograms.
    pub mass: f64,
    /// Does not move.
    pub fixed: bool,
    /// Friction coefficient of its surfaces.
    pub friction: f64,
    /// Per-trial randomisation of its pose (applied by [`Scene::randomized`]).
    pub random: Random,
    /// The joint that holds it to its parent, if any.
    pub joint: Option<Joint>,
}

/// The most objects a scene may hold: ten times the largest bundled task, and far below where
/// simulation and rendering get slow (1000 objects took 21 s to `run`).
pub const MAX_OBJECTS: usize = 64;

/// The longest object name, in characters: the same limit plans have (`trex_plan`'s
/// `MAX_NAME_CHARS`), so that every scene object can be named in a plan.
pub const MAX_NAME_CHARS: usize = 200;

/// A scene, validated and with its files resolved.
#[derive(Debug, Clone)]
pub struct Scene {
    /// The file it came from.
    pub file: PathBuf,
    /// The scene's name: the file stem.
    pub name: String,
    /// The instruction and plan, if the scene is a task.
    pub task: Option<TaskSpec>,
    /// The camera.
    pub camera: CameraSpec,
    /// The table.
    pub table: TableSpec,
    /// The robot.
    pub robot: RobotSpec,
    /// The objects, in the file's order.
    pub objects: Vec<Object>,
    /// What success is.
    pub checks: Vec<Check>,
    /// Goal poses by object (see [`GoalSpec`]).
    pub goals: Vec<(String, Isometry3<f64>)>,
    /// What may happen to the scene while the robot works (see [`crate::disturb`]).
    pub disturbances: Vec<crate::disturb::Disturbance>,
}

impl Scene {
    /// Reads and validates the scene file `file`.
    pub fn load(file: &Path) -> Result<Scene, SceneError> {
        let text = std::fs::read_to_string(file).map_err(|source| SceneError::Read {
            file: file.display().to_string(),
            source,
        })?;
        Scene::parse(file, &text)
    }

    /// Parses `text` as the scene file `file` (relative paths resolve against its directory).
    pub fn parse(file: &Path, text: &str) -> Result<Scene, SceneError> {
        let name = file.display().to_string();
        let spec: SceneFile = toml::from_str(text).map_err(|source| SceneError::Syntax {
            file: name.clone(),
            source,
        })?;
        let dir = file.parent().unwrap_or(Path::new("."));
        let invalid = |field: String, problem: Problem| match problem {
            Problem::Invalid(reason) => SceneError::Invalid {
                file: name.clone(),
                field,
                reason,
            },
            Problem::Mesh(source) => SceneError::Mesh {
                file: name.clone(),
                field,
                source,
            },
        };
        if spec.objects.len() > MAX_OBJECTS {
            return Err(invalid(
                "object".into(),
                format!(
                    "{} objects; a scene holds at most {MAX_OBJECTS} (simulating and rendering \
                     grow with every object: 1000 took 21 s)",
                    spec.objects.len()
                )
                .into(),
            ));
        }
        let mut objects = Vec::with_capacity(spec.objects.len());
        for (i, o) in spec.objects.iter().enumerate() {
            let chars = o.name.chars().count();
            if chars > MAX_NAME_CHARS {
                let start: String = o.name.chars().take(40).collect();
                return Err(invalid(
                    format!("object[{i}].name"),
                    format!(
                        "'{start}…' has {chars} characters; names have at most {MAX_NAME_CHARS}, \
                         as in plans"
                    )
                    .into(),
                ));
            }
            let field = format!("object[{i}] ('{}')", o.name);
            if objects.iter().any(|x: &Object| x.name == o.name) {
                return Err(invalid(field, "the name is used twice".into()));
            }
            objects.push(object(o, dir).map_err(|(f, r)| invalid(format!("{field}.{f}"), r))?);
        }
        for (i, o) in objects.iter().enumerate() {
            if let Some(parent) = o.joint.as_ref().and_then(|j| j.parent.as_ref())
                && !objects.iter().any(|x| &x.name == parent)
            {
                return Err(invalid(
                    format!("object[{i}] ('{}').joint.parent", o.name),
                    format!("no object is called '{parent}'").into(),
                ));
            }
        }
        for (i, c) in spec.checks.iter().enumerate() {
            for object in c.objects() {
                if !objects.iter().any(|o| o.name == object) {
                    return Err(invalid(
                        format!("check[{i}]"),
                        format!("no object is called '{object}'").into(),
                    ));
                }
            }
        }
        let mut goals = Vec::new();
        for (i, g) in spec.goals.iter().enumerate() {
            if !objects.iter().any(|o| o.name == g.object) {
                return Err(invalid(
                    format!("goal[{i}].object"),
                    format!("no object is called '{}'", g.object).into(),
                ));
            }
            goals.push((g.object.clone(), pose(g.position, g.rpy_deg)));
        }
        let c = &spec.camera;
        let camera_numbers = [
            c.eye.as_slice(),
            c.target.as_slice(),
            &[c.fx, c.fy, c.depth_noise_m],
        ]
        .concat();
        if camera_numbers.iter().any(|v| !v.is_finite())
            || (Vector3::from(c.eye) - Vector3::from(c.target)).norm() < 1e-6
        {
            return Err(invalid(
                "camera".into(),
                "eye, target, fx, fy and depth_noise_m must be finite, and eye away from target"
                    .into(),
            ));
        }
        if c.width == 0 || c.height == 0 || c.fx <= 0.0 || c.fy <= 0.0 {
            return Err(invalid(
                "camera".into(),
                "width, height, fx and fy must be positive".into(),
            ));
        }
        let movable: Vec<&str> = objects
            .iter()
            .filter(|o| disturbable(o, &spec.checks))
            .map(|o| o.name.as_str())
            .collect();
        let mut disturbances = Vec::with_capacity(spec.disturbances.len());
        for (i, d) in spec.disturbances.iter().enumerate() {
            let checked = d.check(&movable).map_err(|(field, reason)| {
                invalid(format!("disturbance[{i}].{field}"), reason.into())
            })?;
            disturbances.push(checked);
        }
        let mut task = spec.task;
        if let Some(plan) = task.as_mut().and_then(|t| t.plan.as_mut()) {
            *plan = dir.join(&*plan);
        }
        let mut robot = spec.robot;
        if let Some(urdf) = robot.urdf.as_mut() {
            *urdf = dir.join(&*urdf);
        }
        Ok(Scene {
            file: file.to_path_buf(),
            name: file
                .file_stem()
                .map_or_else(|| name.clone(), |s| s.to_string_lossy().into_owned()),
            task,
            camera: spec.camera,
            table: spec.table,
            robot,
            objects,
            checks: spec.checks,
            goals,
            disturbances,
        })
    }

    /// Whether a disturbance may move the object named `name`: a free object (not fixed, on
    /// no joint) that no `unmoved` check guards.
    pub fn disturbable(&self, name: &str) -> bool {
        self.object(name)
            .is_some_and(|o| disturbable(o, &self.checks))
    }

    /// The object named `name`, if there is one.
    pub fn object(&self, name: &str) -> Option<&Object> {
        self.objects.iter().find(|o| o.name == name)
    }

    /// The scene with every object's `random` offsets drawn from `rng`. Objects on a joint
    /// move with their parent: a parent's offset carries over to its children.
    pub fn randomized(&self, rng: &mut impl SeededRng) -> Scene {
        let mut scene = self.clone();
        let mut moves: Vec<(String, Isometry3<f64>)> = Vec::new();
        for o in &mut scene.objects {
            let r = &o.random;
            let dx = r.x.map_or(0.0, |[a, b]| rng.uniform(a, b));
            let dy = r.y.map_or(0.0, |[a, b]| rng.uniform(a, b));
            let yaw = r
                .yaw_deg
                .map_or(0.0, |[a, b]| rng.uniform(a, b))
                .to_radians();
            let parent_move = o
                .joint
                .as_ref()
                .and_then(|j| j.parent.as_ref())
                .and_then(|p| moves.iter().find(|(n, _)| n == p))
                .map(|(_, m)| *m);
            let m = match parent_move {
                Some(m) => m,
                None => {
                    // Yaw about the object's own vertical axis, then shift.
                    let centre = o.pose.translation.vector;
                    Translation3::from(centre + Vector3::new(dx, dy, 0.0))
                        * UnitQuaternion::from_euler_angles(0.0, 0.0, yaw)
                        * Translation3::from(-centre)
                }
            };
            o.pose = m * o.pose;
            moves.push((o.name.clone(), m));
            // Drawn last, and only when asked for: other scenes' streams stay as they were.
            if let (Some(starts), Some(joint)) = (&o.random.joint_start, o.joint.as_mut())
                && let Some(&pick) =
                    starts.get((rng.next_u64() % starts.len().max(1) as u64) as usize)
            {
                joint.start = match joint.kind {
                    JointKind::Prismatic => pick,
                    JointKind::Revolute => pick.to_radians(),
                };
            }
        }
        scene
    }
}

/// A pose from a position and roll-pitch-yaw in degrees (fixed axes x, y, z).
pub fn pose(position: [f64; 3], rpy_deg: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(position[0], position[1], position[2]),
        UnitQuaternion::from_euler_angles(
            rpy_deg[0].to_radians(),
            rpy_deg[1].to_radians(),
            rpy_deg[2].to_radians(),
        ),
    )
}

/// A field (relative to the object or part being read) and what is wrong with it.
type FieldError = (String, Problem);

/// What is wrong with a field: most are a sentence; a mesh file's error is kept whole.
enum Problem {
    Invalid(String),
    Mesh(ObjError),
}

impl From<String> for Problem {
    fn from(reason: String) -> Problem {
        Problem::Invalid(reason)
    }
}

impl From<&str> for Problem {
    fn from(reason: &str) -> Problem {
        Problem::Invalid(reason.to_string())
    }
}

fn finite(values: &[f64], field: &str) -> Result<(), FieldError> {
    match values.iter().find(|v| !v.is_finite()) {
        Some(v) => Err((
            field.into(),
            format!("must be a finite number, not {v}").into(),
        )),
        None => Ok(()),
    }
}

fn object(o: &ObjectSpec, dir: &Path) -> Result<Object, FieldError> {
    finite(&o.position, "position")?;
    finite(&o.rpy_deg, "rpy_deg")?;
    for (i, p) in o.parts.iter().enumerate() {
        finite(&p.offset, &format!("part[{i}].offset"))?;
        finite(&p.rpy_deg, &format!("part[{i}].rpy_deg"))?;
    }
    let mut parts = Vec::new();
    if o.shape.is_some() {
        parts.push(Part {
            shape: shape(&shape_fields!(o), dir)?,
            local: Isometry3::identity(),
            color: o.color,
        });
    }
    for (i, p) in o.parts.iter().enumerate() {
        parts.push(Part {
            shape: shape(&shape_fields!(p), dir).map_err(|(f, r)| (format!("part[{i}].{f}"), r))?,
            local: pose(p.offset, p.rpy_deg),
            color: p.color.unwrap_or(o.color),
        });
    }
    if parts.is_empty() {
        return Err((
            "shape".into(),
            "an object needs a `shape` or at least one [[object.part]]".into(),
        ));
    }
    if !(o.mass > 0.0 && o.mass.is_finite()) {
        return Err((
            "mass".into(),
            format!("must be positive, not {}", o.mass).into(),
        ));
    }
    let joint = o.joint.as_ref().map(joint).transpose()?;
    if joint.is_some() && o.fixed {
        return Err(("joint".into(), "a fixed object cannot be on a joint".into()));
    }
    if let Some(starts) = &o.random.joint_start {
        let Some(spec) = &o.joint else {
            return Err((
                "random.joint_start".into(),
                "the object is not on a joint".into(),
            ));
        };
        if starts.is_empty() {
            return Err(("random.joint_start".into(), "lists no travel".into()));
        }
        for start in starts {
            if !(start.is_finite() && spec.limits[0] <= *start && *start <= spec.limits[1]) {
                return Err((
                    "random.joint_start".into(),
                    format!("{start} is outside the joint's limits {:?}", spec.limits).into(),
                ));
            }
        }
    }
    Ok(Object {
        name: o.name.clone(),
        pose: pose(o.position, o.rpy_deg),
        parts,
        mass: o.mass,
        fixed: o.fixed,
        friction: o.friction,
        random: o.random.clone(),
        joint,
    })
}

fn joint(j: &JointSpec) -> Result<Joint, FieldError> {
    let kind = match j.kind.as_str() {
        "prismatic" => JointKind::Prismatic,
        "revolute" => JointKind::Revolute,
        other => {
            return Err((
                "joint.type".into(),
                format!("'{other}' is not a joint type (prismatic, revolute)").into(),
            ));
        }
    };
    finite(&j.axis, "joint.axis")?;
    finite(&j.anchor, "joint.anchor")?;
    finite(&j.limits, "joint.limits")?;
    finite(&[j.start], "joint.start")?;
    finite(&[j.stiffness, j.damping], "joint.stiffness/damping")?;
    let axis = Vector3::from(j.axis);
    if axis.norm() < 1e-9 {
        return Err(("joint.axis".into(), "must not be zero".into()));
    }
    if j.limits[0] > j.limits[1] {
        return Err(("joint.limits".into(), "lower above upper".into()));
    }
    if j.start < j.limits[0] || j.start > j.limits[1] {
        return Err((
            "joint.start".into(),
            format!("{} is outside the limits {:?}", j.start, j.limits).into(),
        ));
    }
    let to_si = |x: f64| match kind {
        JointKind::Prismatic => x,
        JointKind::Revolute => x.to_radians(),
    };
    Ok(Joint {
        kind,
        parent: j.parent.clone(),
        axis: axis.normalize(),
        anchor: Vector3::from(j.anchor),
        limits: [to_si(j.limits[0]), to_si(j.limits[1])],
        start: to_si(j.start),
        stiffness: j.stiffness,
        damping: j.damping,
    })
}

fn positive(value: Option<f64>, field: &str, shape: &str) -> Result<f64, FieldError> {
    match value {
        Some(v) if v > 0.0 && v.is_finite() => Ok(v),
        Some(v) => Err((field.into(), format!("must be positive, not {v}").into())),
        None => Err((field.into(), format!("a {shape} needs `{field}`").into())),
    }
}

fn shape(s: &ShapeFields<'_>, dir: &Path) -> Result<Shape, FieldError> {
    let kind = s.shape.unwrap_or("");
    match kind {
        "box" => {
            let size = s
                .size
                .ok_or_else(|| ("size".to_string(), "a box needs `size`".into()))?;
            if size.iter().any(|&x| !(x > 0.0 && x.is_finite())) {
                return Err((
                    "size".into(),
                    format!("must be positive, not {size:?}").into(),
                ));
            }
            Ok(Shape::Box {
                half_extents: Vector3::from(size) / 2.0,
            })
        }
        "cylinder" => Ok(Shape::Cylinder {
            radius: positive(s.radius, "radius", kind)?,
            half_height: positive(s.height, "height", kind)? / 2.0,
        }),
        "sphere" => Ok(Shape::Sphere {
            radius: positive(s.radius, "radius", kind)?,
        }),
        "mesh" => {
            let file = s
                .mesh
                .ok_or_else(|| ("mesh".to_string(), "a mesh needs `mesh`".into()))?;
            let scale = s.scale.unwrap_or(1.0);
            let (vertices, triangles) = crate::obj::read(&dir.join(file), scale)
                .map_err(|e| ("mesh".to_string(), Problem::Mesh(e)))?;
            // The physics needs a volume (the convex hull) and the camera the triangles: a
            // mesh without either is refused here, not replaced by something else later.
            let points: Vec<nalgebra::Point3<f64>> = vertices
                .iter()
                .map(|v| nalgebra::Point3::from(*v))
                .collect();
            let volume = rapier3d_f64::prelude::ColliderBuilder::convex_hull(&points)
                .map_or(0.0, |hull| hull.shape.mass_properties(1.0).mass());
            if volume < 1e-9
                || rapier3d_f64::parry::shape::SharedShape::trimesh(points, triangles.clone())
                    .is_err()
            {
                return Err((
                    "mesh".into(),
                    format!("{}: the mesh is flat or degenerate", file.display()).into(),
                ));
            }
            Ok(Shape::Mesh {
                vertices,
                triangles,
            })
        }
        "" => Err(("shape".into(), "missing".into())),
        other => Err((
            "shape".into(),
            format!("'{other}' is not a shape (box, cylinder, sphere, mesh)").into(),
        )),
    }
}

/// A free object that no check guards: moving a guarded one would fail the task whatever the
/// robot did.
fn disturbable(object: &Object, checks: &[Check]) -> bool {
    !object.fixed
        && object.joint.is_none()
        && !checks.iter().any(|c| c.guards() == Some(&object.name))
}
