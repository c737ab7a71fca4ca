//! Errors of model loading and of inverse kinematics.

use std::path::PathBuf;

/// Why a robot model could not be built. Every variant names the file, link or joint at fault.
#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    #[error("cannot read URDF file {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// `from_urdf_file` wraps every other error with the file it came from.
    #[error("URDF file {path}: {source}")]
    InFile {
        path: PathBuf,
        source: Box<RobotError>,
    },
    /// Malformed XML or a URDF element urdf-rs rejects (its message says which).
    #[error("invalid URDF: {source}")]
    Parse {
        #[source]
        source: urdf_rs::UrdfError,
    },
    #[error("link `{link}` is not in the URDF (it has: {available})")]
    UnknownLink { link: String, available: String },
    #[error("the URDF has two links named `{link}`")]
    DuplicateLink { link: String },
    #[error("the URDF has two joints named `{joint}`")]
    DuplicateJoint { joint: String },
    #[error("joint `{joint}` names {role} link `{link}`, which is not in the URDF")]
    DanglingJoint {
        joint: String,
        role: &'static str,
        link: String,
    },
    #[error("link `{link}` is the child of two joints, `{first}` and `{second}`")]
    TwoParents {
        link: String,
        first: String,
        second: String,
    },
    #[error("the joints form a cycle through link `{link}`")]
    Cycle { link: String },
    /// `tip` is not below `base`: `ancestors` lists where walking up from the tip led.
    #[error("no chain from `{base}` to `{tip}`: walking up from `{tip}` reaches {ancestors}")]
    BrokenChain {
        base: String,
        tip: String,
        ancestors: String,
    },
    #[error(
        "joint `{joint}` is {kind}; a serial chain takes revolute, continuous, prismatic and fixed joints only"
    )]
    UnsupportedJoint { joint: String, kind: String },
    #[error("joint `{joint}`: {problem}")]
    BadJoint { joint: String, problem: String },
    #[error("the chain from `{base}` to `{tip}` has no moving joints")]
    NoJoints { base: String, tip: String },
    #[error("home pose: {problem}")]
    BadHome { problem: String },
    #[error("UR closed form: {problem}")]
    ClosedForm { problem: String },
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
    Unreachable { reason: String },
    /// The numerical solver gave up; the target may still be reachable.
    #[error(
        "IK did not converge: best position error {best_position_error:.3e} m, rotation error {best_rotation_error:.3e} rad"
    )]
    NotConverged {
        best_position_error: f64,
        best_rotation_error: f64,
    },
    #[error("seed has {got} joint values, the robot has {expected} joints")]
    WrongSeedLength { expected: usize, got: usize },
}
