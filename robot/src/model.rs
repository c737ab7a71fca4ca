//! The robot model: a serial chain read from a URDF, its limits, collision shapes and forward
//! kinematics.

use std::collections::{HashMap, HashSet};
use std::path::Path;

use nalgebra::{Isometry3, Matrix6xX, Point3, Translation3, Unit, UnitQuaternion, Vector3};

use crate::error::RobotError;
use crate::ur::UrClosedForm;
use trex_geometry::{SeededRng, XorShift64};

/// A collision primitive in its own frame (see [`LinkCollision::origin`]).
#[derive(Debug, Clone, PartialEq)]
pub enum CollisionShape {
    /// A ball centred on the origin.
    Sphere {
        /// Metres.
        radius: f64,
    },
    /// A box centred on the origin, its edges along the local axes.
    Box {
        /// Half the edge lengths along x, y, z, metres.
        half_extents: Vector3<f64>,
    },
    /// Axis along local z, centred on the origin.
    Cylinder {
        /// Metres.
        radius: f64,
        /// Half the length along z, metres.
        half_length: f64,
    },
    /// Axis along local z; `half_length` is half the straight part (URDF 1.2 `<capsule>`).
    Capsule {
        /// Metres.
        radius: f64,
        /// Half the straight part's length along z, metres.
        half_length: f64,
    },
}

/// One collision primitive of one link, placed relative to a chain frame.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkCollision {
    /// The URDF link the shape belongs to.
    pub link: String,
    /// The frame of [`Robot::link_frames`] this shape rides on: 0 = base, i = after joint i.
    pub chain_index: usize,
    /// Shape frame in the chain frame.
    pub origin: Isometry3<f64>,
    /// The primitive, in the shape frame.
    pub shape: CollisionShape,
    /// The off-chain joint that moves this shape, frozen here at the position nearest 0 (a
    /// gripper finger at full opening): where the shape really is depends on a joint the
    /// chain does not know. `None` for shapes the chain alone places.
    pub frozen_joint: Option<String>,
    /// Set when that joint is a parallel gripper's finger: how the shape moves with the
    /// gripper's opening (see [`LinkCollision::origin_at_opening`]).
    pub finger: Option<FingerTravel>,
}

/// How a finger of a parallel-jaw gripper moves: along a prismatic joint whose 0 is fully
/// open and whose upper limit closes the finger onto the gripper's axis (the bundled URDF's
/// convention, and the usual one for a parallel gripper with mimicked fingers). Each finger
/// then travels half of what the opening closes: at opening `w` the joint is at
/// `upper − w / 2`.
#[derive(Debug, Clone, PartialEq)]
pub struct FingerTravel {
    /// The direction the finger closes in, in the shape's chain frame (unit).
    pub closing: Vector3<f64>,
    /// The joint's upper limit, metres: the travel from fully open to closed.
    pub upper: f64,
}

impl LinkCollision {
    /// The shape's frame in its chain frame with the gripper's pads `opening_m` apart
    /// (clamped to the finger's travel). A shape that is not on a finger, or no opening
    /// given, stays where [`LinkCollision::origin`] puts it (a finger fully open).
    pub fn origin_at_opening(&self, opening_m: Option<f64>) -> Isometry3<f64> {
        match (&self.finger, opening_m) {
            (Some(f), Some(w)) if w.is_finite() => {
                let q = (f.upper - w / 2.0).clamp(0.0, f.upper);
                Translation3::from(f.closing * q) * self.origin
            }
            _ => self.origin,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum JointKind {
    Revolute,
    Prismatic,
}

/// One moving joint of the chain.
#[derive(Debug, Clone)]
pub(crate) struct ChainJoint {
    /// From the previous chain frame to this joint's frame at q = 0, with any fixed joints in
    /// between folded in.
    pub origin: Isometry3<f64>,
    /// Unit axis in this joint's frame.
    pub axis: Unit<Vector3<f64>>,
    pub kind: JointKind,
}

impl ChainJoint {
    fn motion(&self, q: f64) -> Isometry3<f64> {
        match self.kind {
            JointKind::Revolute => Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&self.axis, q),
            ),
            JointKind::Prismatic => Isometry3::from_parts(
                Translation3::from(self.axis.into_inner() * q),
                UnitQuaternion::identity(),
            ),
        }
    }
}

/// A serial kinematic chain from a URDF: base link to tip link.
#[derive(Debug, Clone)]
pub struct Robot {
    name: String,
    base_link: String,
    tip_link: String,
    pub(crate) joints: Vec<ChainJoint>,
    /// From the last joint's frame to the tip link.
    pub(crate) tip: Isometry3<f64>,
    joint_names: Vec<String>,
    limits: Vec<(f64, f64)>,
    max_speed: Vec<f64>,
    home: Vec<f64>,
    collision: Vec<LinkCollision>,
    meshes_ignored: Vec<String>,
    pub(crate) closed_form: Option<UrClosedForm>,
}

impl Robot {
    /// Builds the chain `base_link` → `tip_link` of a URDF. Joints on the chain may be revolute,
    /// continuous, prismatic or fixed. Every link below `base_link` contributes its collision
    /// primitives; joints off the chain (gripper fingers, say) are frozen at the position nearest
    /// 0 within their limits. Mesh collision geometry is skipped (see
    /// [`Robot::mesh_collisions_ignored`]).
    pub fn from_urdf_str(xml: &str, base_link: &str, tip_link: &str) -> Result<Robot, RobotError> {
        let urdf = urdf_rs::read_from_string(xml).map_err(|source| RobotError::Parse { source })?;
        Robot::from_urdf(&urdf, base_link, tip_link)
    }

    /// [`Robot::from_urdf_str`] on a file; errors name the file.
    pub fn from_urdf_file(
        path: &Path,
        base_link: &str,
        tip_link: &str,
    ) -> Result<Robot, RobotError> {
        let xml = std::fs::read_to_string(path).map_err(|source| RobotError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Robot::from_urdf_str(&xml, base_link, tip_link).map_err(|e| RobotError::InFile {
            path: path.to_path_buf(),
            source: Box::new(e),
        })
    }

    fn from_urdf(
        urdf: &urdf_rs::Robot,
        base_link: &str,
        tip_link: &str,
    ) -> Result<Robot, RobotError> {
        let tree = Tree::new(urdf)?;
        tree.require_link(base_link)?;
        tree.require_link(tip_link)?;
        let path = tree.path(base_link, tip_link)?;

        let mut joints = Vec::new();
        let mut joint_names = Vec::new();
        let mut limits = Vec::new();
        let mut max_speed = Vec::new();
        let mut chain_index_of = HashMap::new();
        let mut pending = Isometry3::identity();
        for &j in &path {
            let joint = &urdf.joints[j];
            let origin = pose(&joint.origin);
            let kind = match joint.joint_type {
                urdf_rs::JointType::Fixed => {
                    pending *= origin;
                    continue;
                }
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                    JointKind::Revolute
                }
                urdf_rs::JointType::Prismatic => JointKind::Prismatic,
                ref other => {
                    return Err(RobotError::UnsupportedJoint {
                        joint: joint.name.clone(),
                        kind: format!("{other:?}").to_lowercase(),
                    });
                }
            };
            if joint.mimic.is_some() {
                return Err(bad_joint(
                    joint,
                    "mimic joints cannot be part of the chain (their motion is not free)",
                ));
            }
            joints.push(ChainJoint {
                origin: pending * origin,
                axis: joint_axis(joint)?,
                kind,
            });
            pending = Isometry3::identity();
            joint_names.push(joint.name.clone());
            limits.push(joint_limits(joint)?);
            max_speed.push(joint_speed(joint)?);
            chain_index_of.insert(j, joints.len());
        }
        if joints.is_empty() {
            return Err(RobotError::NoJoints {
                base: base_link.to_string(),
                tip: tip_link.to_string(),
            });
        }
        let (collision, meshes_ignored) = tree.collisions(base_link, &chain_index_of);
        let home = limits
            .iter()
            .map(|&(lo, hi)| 0.0f64.clamp(lo, hi))
            .collect();
        Ok(Robot {
            name: urdf.name.clone(),
            base_link: base_link.to_string(),
            tip_link: tip_link.to_string(),
            joints,
            tip: pending,
            joint_names,
            limits,
            max_speed,
            home,
            collision,
            meshes_ignored,
            closed_form: None,
        })
    }

    /// Replaces the home pose; it must have one value per joint, within the limits.
    pub fn with_home(mut self, home: Vec<f64>) -> Result<Robot, RobotError> {
        if home.len() != self.dof() {
            return Err(RobotError::BadHome {
                problem: format!("{} values for {} joints", home.len(), self.dof()),
            });
        }
        if !self.within_limits(&home) {
            return Err(RobotError::BadHome {
                problem: format!("{home:?} is outside the joint limits {:?}", self.limits),
            });
        }
        self.home = home;
        Ok(self)
    }

    /// The robot's name in the URDF.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The URDF link the chain starts at: the frame FK and IK poses are in.
    pub fn base_link(&self) -> &str {
        &self.base_link
    }

    /// The URDF link the chain ends at (the TCP): the frame FK gives the pose of.
    pub fn tip_link(&self) -> &str {
        &self.tip_link
    }

    /// Number of moving joints on the chain.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// The moving joints' URDF names, base to tip.
    pub fn joint_names(&self) -> &[String] {
        &self.joint_names
    }

    /// (lower, upper) per joint, radians or metres. Continuous joints are (-inf, inf).
    pub fn joint_limits(&self) -> &[(f64, f64)] {
        &self.limits
    }

    /// The URDF velocity limit per joint: rad/s for revolute joints, m/s for prismatic ones.
    pub fn max_joint_speed(&self) -> &[f64] {
        &self.max_speed
    }

    /// A ready pose within the limits: the URDF's own "all zeros" clamped into the limits,
    /// unless replaced (the bundled UR5e uses [0, -π/2, π/2, -π/2, -π/2, 0]: tool pointing down).
    pub fn home(&self) -> Vec<f64> {
        self.home.clone()
    }

    /// The collision primitives of every link below the base, each riding on a chain frame.
    pub fn collision(&self) -> &[LinkCollision] {
        &self.collision
    }

    /// Links whose mesh collision geometry was skipped (only primitives are supported).
    pub fn mesh_collisions_ignored(&self) -> &[String] {
        &self.meshes_ignored
    }

    /// True if `q` has one finite value per joint, each within its limits.
    pub fn within_limits(&self, q: &[f64]) -> bool {
        q.len() == self.dof()
            && q.iter()
                .zip(&self.limits)
                .all(|(&v, &(lo, hi))| v.is_finite() && lo <= v && v <= hi)
    }

    /// Uniformly random joint values within the limits. An unbounded side is replaced by one
    /// turn (revolute: wider repeats the same configurations) or 2 m (prismatic) of range.
    pub fn random_joints(&self, rng: &mut XorShift64) -> Vec<f64> {
        (0..self.dof())
            .map(|i| {
                let (lo, hi) = self.sampling_range(i);
                rng.uniform(lo, hi)
            })
            .collect()
    }

    fn sampling_range(&self, i: usize) -> (f64, f64) {
        let (lo, hi) = self.limits[i];
        let span = match self.joints[i].kind {
            JointKind::Revolute => std::f64::consts::PI,
            JointKind::Prismatic => 1.0,
        };
        match (lo.is_finite(), hi.is_finite()) {
            (true, true) => (lo, hi),
            (true, false) => (lo, lo + 2.0 * span),
            (false, true) => (hi - 2.0 * span, hi),
            (false, false) => (-span, span),
        }
    }

    /// How fast a point fixed to chain frame `chain_index` (see [`Robot::link_frames`]) at
    /// `local` in that frame can move per unit of each joint's motion, in any configuration:
    /// element j bounds |∂p/∂q_j|. For a revolute joint that is the point's largest possible
    /// distance from the joint's axis — the lengths of the links between them plus `local`'s
    /// distance from its frame's origin (triangle inequality along the chain, each link
    /// rigid) — in metres per radian; for a prismatic joint 1. Joints past the frame do not
    /// move the point (0). Summed against each joint's travel, the bounds bound the point's
    /// travel along any joint-space motion, which is what a continuous collision check needs.
    ///
    /// # Panics
    /// If `chain_index > self.dof()`.
    pub fn point_motion_bounds(&self, chain_index: usize, local: &Point3<f64>) -> Vec<f64> {
        assert!(
            chain_index <= self.dof(),
            "chain index {chain_index} past the tip"
        );
        // reach[m]: the longest the way from frame m's origin to the point can be.
        let mut bounds = vec![0.0; self.dof()];
        let mut reach = local.coords.norm();
        for m in (0..chain_index).rev() {
            let joint = &self.joints[m];
            bounds[m] = match joint.kind {
                JointKind::Revolute => reach,
                JointKind::Prismatic => 1.0,
            };
            // From frame m to frame m + 1: the joint's fixed offset, plus its slide.
            let slide = match joint.kind {
                JointKind::Revolute => 0.0,
                JointKind::Prismatic => {
                    let (lo, hi) = self.limits[m];
                    lo.abs().max(hi.abs())
                }
            };
            reach += joint.origin.translation.vector.norm() + slide;
        }
        bounds
    }

    /// Pose of the tip link in the base link frame.
    ///
    /// # Panics
    /// If `q.len() != self.dof()` (a programming error, like a slice index out of bounds).
    pub fn fk(&self, q: &[f64]) -> Isometry3<f64> {
        self.assert_len(q);
        let mut t = Isometry3::identity();
        for (joint, &v) in self.joints.iter().zip(q) {
            t = t * joint.origin * joint.motion(v);
        }
        t * self.tip
    }

    /// The frames the collision shapes ride on: element 0 is the base (identity), element i the
    /// frame of the child link of joint i. Length `dof() + 1`. Panics like [`Robot::fk`].
    pub fn link_frames(&self, q: &[f64]) -> Vec<Isometry3<f64>> {
        let mut frames = Vec::with_capacity(self.dof() + 1);
        self.link_frames_into(q, &mut frames);
        frames
    }

    /// [`Robot::link_frames`] into a reused buffer (cleared first), for hot loops.
    pub fn link_frames_into(&self, q: &[f64], frames: &mut Vec<Isometry3<f64>>) {
        self.assert_len(q);
        frames.clear();
        let mut t = Isometry3::identity();
        frames.push(t);
        for (joint, &v) in self.joints.iter().zip(q) {
            t = t * joint.origin * joint.motion(v);
            frames.push(t);
        }
    }

    /// The tip pose given the frames from [`Robot::link_frames_into`].
    pub(crate) fn tip_from_frames(&self, frames: &[Isometry3<f64>]) -> Isometry3<f64> {
        frames[self.dof()] * self.tip
    }

    /// Geometric Jacobian of the tip at `q`, in the base frame: rows 0–2 the tip's linear
    /// velocity, rows 3–5 its angular velocity, one column per joint. Panics like [`Robot::fk`].
    pub fn jacobian(&self, q: &[f64]) -> Matrix6xX<f64> {
        let frames = self.link_frames(q);
        let mut jac = Matrix6xX::zeros(self.dof());
        self.jacobian_from_frames(&frames, &self.tip_from_frames(&frames), 1.0, &mut jac);
        jac
    }

    /// Fills `jac` (6 × dof) from the chain frames; the angular rows are multiplied by
    /// `angular_weight` (the numerical IK weighs rotation against position this way).
    pub(crate) fn jacobian_from_frames(
        &self,
        frames: &[Isometry3<f64>],
        tip: &Isometry3<f64>,
        angular_weight: f64,
        jac: &mut Matrix6xX<f64>,
    ) {
        let p_tip = tip.translation.vector;
        for (i, joint) in self.joints.iter().enumerate() {
            // Frame i+1 is joint i's frame after its motion, which leaves the axis unchanged.
            let frame = &frames[i + 1];
            let axis = frame.rotation * joint.axis.into_inner();
            let (linear, angular) = match joint.kind {
                JointKind::Revolute => (axis.cross(&(p_tip - frame.translation.vector)), axis),
                JointKind::Prismatic => (axis, Vector3::zeros()),
            };
            let mut col = jac.column_mut(i);
            col.fixed_rows_mut::<3>(0).copy_from(&linear);
            col.fixed_rows_mut::<3>(3)
                .copy_from(&(angular * angular_weight));
        }
    }

    fn assert_len(&self, q: &[f64]) {
        assert_eq!(
            q.len(),
            self.dof(),
            "robot `{}` has {} joints, got {} joint values",
            self.name,
            self.dof(),
            q.len()
        );
    }

    pub(crate) fn joint_kind(&self, i: usize) -> JointKind {
        self.joints[i].kind
    }
}

fn pose(p: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = p.xyz.0;
    let [roll, pitch, yaw] = p.rpy.0;
    // URDF rpy is extrinsic x-y-z: R = Rz(yaw) Ry(pitch) Rx(roll), which is nalgebra's order.
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
    )
}

fn bad_joint(joint: &urdf_rs::Joint, problem: &str) -> RobotError {
    RobotError::BadJoint {
        joint: joint.name.clone(),
        problem: problem.to_string(),
    }
}

fn joint_axis(joint: &urdf_rs::Joint) -> Result<Unit<Vector3<f64>>, RobotError> {
    let [x, y, z] = joint.axis.xyz.0;
    Unit::try_new(Vector3::new(x, y, z), 1e-9)
        .filter(|a| a.iter().all(|v| v.is_finite()))
        .ok_or_else(|| bad_joint(joint, &format!("axis [{x} {y} {z}] has no direction")))
}

fn joint_limits(joint: &urdf_rs::Joint) -> Result<(f64, f64), RobotError> {
    if joint.joint_type == urdf_rs::JointType::Continuous {
        return Ok((f64::NEG_INFINITY, f64::INFINITY));
    }
    let (lo, hi) = (joint.limit.lower, joint.limit.upper);
    // urdf-rs reads a missing <limit> as [0, 0]: a joint that cannot move is almost certainly
    // a URDF mistake, so say so rather than build a locked chain.
    if lo.is_nan() || hi.is_nan() || lo >= hi {
        return Err(bad_joint(
            joint,
            &format!("position limits [{lo}, {hi}] leave no range (is <limit> missing?)"),
        ));
    }
    Ok((lo, hi))
}

fn joint_speed(joint: &urdf_rs::Joint) -> Result<f64, RobotError> {
    let v = joint.limit.velocity;
    if v.is_nan() || v <= 0.0 {
        return Err(bad_joint(
            joint,
            &format!("velocity limit {v} must be positive (is <limit velocity> missing?)"),
        ));
    }
    Ok(v)
}

/// The link/joint graph of a URDF, checked to be a forest.
struct Tree<'a> {
    urdf: &'a urdf_rs::Robot,
    links: HashMap<&'a str, usize>,
    parent_joint: HashMap<&'a str, usize>,
    child_joints: HashMap<&'a str, Vec<usize>>,
}

impl<'a> Tree<'a> {
    fn new(urdf: &'a urdf_rs::Robot) -> Result<Tree<'a>, RobotError> {
        let mut links = HashMap::new();
        for (i, link) in urdf.links.iter().enumerate() {
            if links.insert(link.name.as_str(), i).is_some() {
                return Err(RobotError::DuplicateLink {
                    link: link.name.clone(),
                });
            }
        }
        let mut joint_names = HashSet::new();
        let mut parent_joint: HashMap<&str, usize> = HashMap::new();
        let mut child_joints: HashMap<&str, Vec<usize>> = HashMap::new();
        for (j, joint) in urdf.joints.iter().enumerate() {
            if !joint_names.insert(joint.name.as_str()) {
                return Err(RobotError::DuplicateJoint {
                    joint: joint.name.clone(),
                });
            }
            for (role, link) in [("parent", &joint.parent.link), ("child", &joint.child.link)] {
                if !links.contains_key(link.as_str()) {
                    return Err(RobotError::DanglingJoint {
                        joint: joint.name.clone(),
                        role,
                        link: link.clone(),
                    });
                }
            }
            if let Some(&first) = parent_joint.get(joint.child.link.as_str()) {
                return Err(RobotError::TwoParents {
                    link: joint.child.link.clone(),
                    first: urdf.joints[first].name.clone(),
                    second: joint.name.clone(),
                });
            }
            parent_joint.insert(joint.child.link.as_str(), j);
            child_joints
                .entry(joint.parent.link.as_str())
                .or_default()
                .push(j);
        }
        let tree = Tree {
            urdf,
            links,
            parent_joint,
            child_joints,
        };
        tree.check_acyclic()?;
        Ok(tree)
    }

    /// With at most one parent per link, a cycle is a walk up that never reaches a root.
    fn check_acyclic(&self) -> Result<(), RobotError> {
        let limit = self.urdf.joints.len();
        for link in &self.urdf.links {
            let mut at = link.name.as_str();
            for _ in 0..=limit {
                match self.parent_joint.get(at) {
                    Some(&j) => at = self.urdf.joints[j].parent.link.as_str(),
                    None => break,
                }
            }
            if self.parent_joint.contains_key(at) {
                return Err(RobotError::Cycle {
                    link: link.name.clone(),
                });
            }
        }
        Ok(())
    }

    fn require_link(&self, link: &str) -> Result<(), RobotError> {
        if self.links.contains_key(link) {
            return Ok(());
        }
        let mut names: Vec<&str> = self.urdf.links.iter().map(|l| l.name.as_str()).collect();
        names.truncate(20);
        Err(RobotError::UnknownLink {
            link: link.to_string(),
            available: names.join(", "),
        })
    }

    /// Joint indices from `base` down to `tip`.
    fn path(&self, base: &str, tip: &str) -> Result<Vec<usize>, RobotError> {
        let mut path = Vec::new();
        let mut visited = vec![tip];
        let mut link = tip;
        while link != base {
            let Some(&j) = self.parent_joint.get(link) else {
                return Err(RobotError::BrokenChain {
                    base: base.to_string(),
                    tip: tip.to_string(),
                    ancestors: format!("{} (a root)", visited.join(" ← ")),
                });
            };
            path.push(j);
            link = self.urdf.joints[j].parent.link.as_str();
            visited.push(link);
        }
        path.reverse();
        Ok(path)
    }

    /// Collision primitives of every link below `base`, and the links with meshes skipped.
    fn collisions(
        &self,
        base: &str,
        chain_index_of: &HashMap<usize, usize>,
    ) -> (Vec<LinkCollision>, Vec<String>) {
        let mut out = Vec::new();
        let mut meshes = Vec::new();
        // (link, chain index, link frame in that chain frame, the frozen joint above it, and
        // how it moves if it is a finger), depth-first; `new` checked that the links form a
        // tree, so this terminates.
        let mut stack: Vec<Frozen> = vec![(base, 0usize, Isometry3::identity(), None, None)];
        while let Some((link, ci, frame, frozen_joint, finger)) = stack.pop() {
            let urdf_link = &self.urdf.links[self.links[link]];
            for c in &urdf_link.collision {
                match shape(&c.geometry) {
                    Some(s) => out.push(LinkCollision {
                        link: link.to_string(),
                        chain_index: ci,
                        origin: frame * pose(&c.origin),
                        shape: s,
                        frozen_joint: frozen_joint.map(str::to_string),
                        finger: finger.clone(),
                    }),
                    None => meshes.push(link.to_string()),
                }
            }
            for &j in self.child_joints.get(link).into_iter().flatten().rev() {
                let joint = &self.urdf.joints[j];
                let child = joint.child.link.as_str();
                match chain_index_of.get(&j) {
                    Some(&k) => stack.push((child, k, Isometry3::identity(), None, None)),
                    None => {
                        let at_joint = frame * pose(&joint.origin);
                        let moves = !matches!(joint.joint_type, urdf_rs::JointType::Fixed);
                        let (above, finger) = if moves {
                            (Some(joint.name.as_str()), finger_travel(joint, &at_joint))
                        } else {
                            (frozen_joint, finger.clone())
                        };
                        stack.push((child, ci, at_joint * frozen(joint), above, finger));
                    }
                }
            }
        }
        meshes.dedup();
        (out, meshes)
    }
}

/// A link below `base` waiting to be visited by `Robot::collisions`: the link, its chain
/// index, its frame in that chain frame, the moving joint above it, and its finger travel.
type Frozen<'a> = (
    &'a str,
    usize,
    Isometry3<f64>,
    Option<&'a str>,
    Option<FingerTravel>,
);

/// How an off-chain joint whose frame sits at `at_joint` (in its chain frame) moves a
/// finger, if it is a parallel gripper's finger joint as [`FingerTravel`] means it:
/// prismatic, from 0 to a positive upper limit, and moving towards the gripper's axis as it
/// grows — its origin lies off its parent's z axis on the side the travel leaves (a
/// gripper whose 0 is closed, such as Franka's, is left frozen).
fn finger_travel(joint: &urdf_rs::Joint, at_joint: &Isometry3<f64>) -> Option<FingerTravel> {
    let (lo, hi) = (joint.limit.lower, joint.limit.upper);
    let finger = joint.joint_type == urdf_rs::JointType::Prismatic && lo == 0.0 && hi > 0.0;
    let axis = joint_axis(joint).ok()?;
    let origin = pose(&joint.origin);
    let off_axis = Vector3::new(origin.translation.x, origin.translation.y, 0.0);
    let closes = off_axis.dot(&(origin.rotation * axis.into_inner())) < 0.0;
    (finger && closes && hi.is_finite()).then(|| FingerTravel {
        closing: at_joint.rotation * axis.into_inner(),
        upper: hi,
    })
}

/// The motion of a joint that is not on the chain: frozen at the position nearest 0.
fn frozen(joint: &urdf_rs::Joint) -> Isometry3<f64> {
    let kind = match joint.joint_type {
        urdf_rs::JointType::Revolute => JointKind::Revolute,
        urdf_rs::JointType::Prismatic => JointKind::Prismatic,
        // Continuous joints have no limit to clamp into: 0 it is; others do not move here.
        _ => return Isometry3::identity(),
    };
    let (lo, hi) = (joint.limit.lower, joint.limit.upper);
    let q = if lo <= hi { 0.0f64.clamp(lo, hi) } else { 0.0 };
    match joint_axis(joint) {
        Ok(axis) => ChainJoint {
            origin: Isometry3::identity(),
            axis,
            kind,
        }
        .motion(q),
        Err(_) => Isometry3::identity(),
    }
}

fn shape(g: &urdf_rs::Geometry) -> Option<CollisionShape> {
    Some(match *g {
        urdf_rs::Geometry::Sphere { radius } => CollisionShape::Sphere { radius },
        urdf_rs::Geometry::Box { size } => CollisionShape::Box {
            half_extents: Vector3::new(size[0], size[1], size[2]) / 2.0,
        },
        urdf_rs::Geometry::Cylinder { radius, length } => CollisionShape::Cylinder {
            radius,
            half_length: length / 2.0,
        },
        urdf_rs::Geometry::Capsule { radius, length } => CollisionShape::Capsule {
            radius,
            half_length: length / 2.0,
        },
        urdf_rs::Geometry::Mesh { .. } => return None,
    })
}
