//! Errors of model loading and of inverse kinematics.

use std::path::PathBuf;

/// Why a robot model could not be built. Every variant names the file, link or joint at fault.
#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    /// The URDF file could not be read.
    #[error("cannot read URDF file {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// `from_urdf_file` wraps every other error with the file it came from.
    #[error("URDF file {path}: {source}")]
    InFile {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        source: Box<RobotError>,
    },
    /// Malformed XML or a URDF element urdf-rs rejects (its message says which).
    #[error("invalid URDF: {source}")]
    Parse {
        /// urdf-rs's error.
        #[source]
        source: urdf_rs::UrdfError,
    },
    /// A link asked for (the chain's base or tip) is not in the URDF.
    #[error("link `{link}` is not in the URDF (it has: {available})")]
    UnknownLink {
        /// The link asked for.
        link: String,
        /// The URDF's links, comma-separated.
        available: String,
    },
    /// Two links share a name.
    #[error("the URDF has two links named `{link}`")]
    DuplicateLink {
        /// The name.
        link: String,
    },
    /// Two joints share a name.
    #[error("the URDF has two joints named `{joint}`")]
    DuplicateJoint {
        /// The name.
        joint: String,
    },
    /// A joint's parent or child link is not in the URDF.
    #[error("joint `{joint}` names {role} link `{link}`, which is not in the URDF")]
    DanglingJoint {
        /// The joint.
        joint: String,
        /// Which end: `parent` or `child`.
        role: &'static str,
        /// The missing link.
        link: String,
    },
    /// A link is the child of two joints: the URDF is not a tree.
    #[error("link `{link}` is the child of two joints, `{first}` and `{second}`")]
    TwoParents {
        /// The link.
        link: String,
        /// The first joint naming it as child.
        first: String,
        /// The second.
        second: String,
    },
    /// Following parents from a link comes back to it.
    #[error("the joints form a cycle through link `{link}`")]
    Cycle {
        /// A link on the cycle.
        link: String,
    },
    /// `tip` is not below `base`: `ancestors` lists where walking up from the tip led.
    #[error("no chain from `{base}` to `{tip}`: walking up from `{tip}` reaches {ancestors}")]
    BrokenChain {
        /// The chain's base link.
        base: String,
        /// The chain's tip link.
        tip: String,
        /// The links above the tip, in order.
        ancestors: String,
    },
    /// A joint on the chain is of a type a serial chain does not take (floating, planar).
    #[error(
        "joint `{joint}` is {kind}; a serial chain takes revolute, continuous, prismatic and fixed joints only"
    )]
    UnsupportedJoint {
        /// The joint.
        joint: String,
        /// Its URDF type.
        kind: String,
    },
    /// A joint on the chain is unusable: no axis direction, no position range, no positive
    /// velocity limit, or a mimic joint.
    #[error("joint `{joint}`: {problem}")]
    BadJoint {
        /// The joint.
        joint: String,
        /// What is wrong with it.
        problem: String,
    },
    /// Every joint between base and tip is fixed.
    #[error("the chain from `{base}` to `{tip}` has no moving joints")]
    NoJoints {
        /// The chain's base link.
        base: String,
        /// The chain's tip link.
        tip: String,
    },
    /// A home joint vector of the wrong length or outside the joint limits.
    #[error("home pose: {problem}")]
    BadHome {
        /// What is wrong with it.
        problem: String,
    },
    /// The chain cannot take the UR closed form: not six revolute joints, or not the DH model
    /// it was given.
    #[error("UR closed form: {problem}")]
    ClosedForm {
        /// Why not.
        problem: String,
    },
}

impl RobotError {
    /// True when the URDF (or the chain, home pose or parameters asked of it) is at fault;
    /// false when the file could not be read, a runtime failure.
    pub fn is_bad_input(&self) -> bool {
        match self {
            RobotError::Io { .. } => false,
            RobotError::InFile { source, .. } => source.is_bad_input(),
            _ => true,
        }
    }
}

/// Why inverse kinematics returned no joint vector.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IkError {
    /// Definitive: the closed form has no solution within the joint limits (or the target is
    /// not a finite pose).
    #[error("target unreachable: {reason}")]
    Unreachable {
        /// Why (no branch within the limits, a non-finite target).
        reason: String,
    },
    /// The numerical solver gave up; the target may still be reachable.
    #[error(
        "IK did not converge: best position error {best_position_error:.3e} m, rotation error {best_rotation_error:.3e} rad"
    )]
    NotConverged {
        /// The position error of the best attempt (lowest cost), metres.
        best_position_error: f64,
        /// The rotation error of that attempt, radians.
        best_rotation_error: f64,
    },
    /// The seed's length is not the robot's number of joints.
    #[error("seed has {got} joint values, the robot has {expected} joints")]
    WrongSeedLength {
        /// The robot's number of joints.
        expected: usize,
        /// The seed's length.
        got: usize,
    },
}
