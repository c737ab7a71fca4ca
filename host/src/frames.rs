//! A frame from wherever the user names one (a frame directory, a bag), with the arm cut out
//! of its depth when the source says where the arm was: a bag's JointState at the frame's
//! stamp. Without it a real frame reaches perception and the solver with the arm in it, and
//! the solver would treat the arm as an obstacle.

use std::fmt;
use std::path::Path;
use trex_bag::{BagError, BagOptions, FrameJoints};
use trex_frame::{Frame, FrameLimits};
use trex_geometry::Isometry3;
use trex_robot::Robot;

/// How far a JointState's stamp may be from the depth image's and still say where the arm
/// was: an arm turning at 1 rad/s moves 0.01 rad in it, 8 mm at the UR5e's 0.8 m reach, within
/// the filter's 1 cm growth. ur_robot_driver publishes at 500 Hz, so a recording of it has one
/// within 1 ms.
pub const JOINT_TOLERANCE_S: f64 = 0.010;

/// A loaded frame and what the self filter did to it.
#[derive(Debug)]
pub struct Loaded {
    /// The frame, filtered if [`Loaded::filter`] says so.
    pub frame: Frame,
    /// What the self filter did.
    pub filter: SelfFilter,
}

/// What the self filter did to a loaded frame.
#[derive(Debug, Clone, PartialEq)]
pub enum SelfFilter {
    /// The source does not record the arm's joints (a frame directory, a bag without
    /// JointState): nothing was removed.
    NoJoints,
    /// The arm at the recorded joints was cut out of the depth.
    Filtered {
        /// The JointState topic.
        topic: String,
        /// Depth readings removed.
        removed: usize,
        /// The JointState's distance from the frame, seconds.
        gap_s: f64,
    },
    /// The source records joints but they could not be used; why.
    Skipped(String),
}

impl fmt::Display for SelfFilter {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SelfFilter::NoJoints => write!(f, "no joint states: the frame is not self-filtered"),
            SelfFilter::Filtered {
                topic,
                removed,
                gap_s,
            } => write!(
                f,
                "self filter: {removed} depth readings of the arm removed (joints from {topic}, {:.1} ms from the frame)",
                gap_s * 1e3
            ),
            SelfFilter::Skipped(why) => write!(f, "{why}: the frame is not self-filtered"),
        }
    }
}

/// Loads the frame `path` names ([`trex_bag::load_frame`]) and, if the source records the
/// arm's joints then, removes the depth of `robot` at them, the fingers taken fully open (a
/// bag does not say the gripper's opening). The robot's base must be the frame's world: a bag
/// whose `base_frame` is not the robot's base link (`--base-frame` the camera's, say) is not
/// filtered, since where the arm stands in that world is not known.
pub fn load(
    path: &Path,
    options: &BagOptions,
    limits: &FrameLimits,
    robot: &Robot,
) -> Result<Loaded, BagError> {
    let (mut frame, joints) = trex_bag::load_frame_and_joints(path, options, limits)?;
    let filter = match joints {
        None => SelfFilter::NoJoints,
        Some(_) if !is_base(&options.base_frame, robot.base_link()) => {
            SelfFilter::Skipped(format!(
                "the frame's world is tf frame {}, not the robot's base {}",
                options.base_frame,
                robot.base_link()
            ))
        }
        Some(joints) => match measured(&joints, robot) {
            Err(why) => SelfFilter::Skipped(why),
            Ok(q) => {
                let mask = trex_render::arm::self_filter(
                    &mut frame,
                    robot,
                    &Isometry3::identity(),
                    &q,
                    None,
                );
                SelfFilter::Filtered {
                    topic: joints.topic,
                    removed: mask.removed,
                    gap_s: joints.gap_s,
                }
            }
        },
    };
    Ok(Loaded { frame, filter })
}

/// Whether tf frame `frame` is the robot's base link `base`, a driver's `tf_prefix` allowed
/// (`ur_base_link`).
fn is_base(frame: &str, base: &str) -> bool {
    frame == base || trex_bag::is_prefixed(frame, base)
}

/// The robot's joints from a JointState near the frame, or why they cannot be had.
fn measured(joints: &FrameJoints, robot: &Robot) -> Result<Vec<f64>, String> {
    if joints.gap_s > JOINT_TOLERANCE_S {
        return Err(format!(
            "the JointState on {} nearest the frame is {:.0} ms from it (more than {:.0} ms)",
            joints.topic,
            joints.gap_s * 1e3,
            JOINT_TOLERANCE_S * 1e3
        ));
    }
    joints
        .sample
        .positions_of(robot.joint_names())
        .map_err(|missing| {
            format!(
                "the JointState on {} has no single {} (it has {})",
                joints.topic,
                missing.join(", "),
                joints.sample.names.join(", ")
            )
        })
}
