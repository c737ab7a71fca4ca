//! A robot cell as the executor sees it: an arm with a gripper that follows joint targets
//! streamed at its controller's rate ([`Robot`]), and a camera that gives the newest frame
//! ([`Camera`]). The simulator implements both over one physics world; a real cell has a robot
//! back-end (a UR arm over RTDE) and a camera source (a live driver, a ROS 2 bag) of its own.
//!
//! The executor owns the loop: it asks the camera, re-perceives, re-solves, and streams one
//! target per [`Robot::period_s`] with [`Robot::servo`]. Time is the robot's: the simulator's
//! clock advances one physics step per target, a real controller's by the wall clock.

use trex_frame::Frame;

/// What the gripper found when it closed.
#[derive(Debug, Clone, PartialEq)]
pub enum Grip {
    /// Something is held between the pads, this wide (metres); `object` when the back-end
    /// knows which (the simulator does; a real gripper only knows that it stalled on one).
    Holding {
        /// The held object's name, if known.
        object: Option<String>,
        /// The opening at which the fingers stopped.
        width_m: f64,
    },
    /// The fingers closed on nothing.
    Empty,
    /// Something was between the pads but could not be held (too wide for the opening).
    Refused {
        /// What it was, if known.
        object: Option<String>,
        /// How wide it was.
        width_m: f64,
    },
}

/// The robot's state as its controller reports it.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotState {
    /// Joint positions, radians.
    pub q: Vec<f64>,
    /// The robot's clock, seconds since the cell was set up.
    pub time_s: f64,
    /// What the gripper holds, if the back-end knows.
    pub held: Option<String>,
}

/// Why a robot stopped or refused.
#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    /// The controller stopped the arm (protective or emergency stop, a fault).
    #[error("the robot stopped: {0}")]
    Stopped(String),
    /// The connection to the controller was lost.
    #[error("lost the connection to the robot: {0}")]
    Disconnected(String),
    /// A target the back-end refuses (wrong length, outside the limits, a jump).
    #[error("target refused: {0}")]
    Refused(String),
}

/// Something that happened to the robot, the back-end's own words (a slip seen by the
/// simulator, a speed-scaling change seen by a controller).
#[derive(Debug, Clone, PartialEq)]
pub struct Notice {
    /// When, on the robot's clock.
    pub time_s: f64,
    /// What.
    pub what: String,
}

/// An arm with a gripper, driven by joint targets.
pub trait Robot {
    /// The controller's period: one target is streamed per period.
    fn period_s(&self) -> f64;

    /// The state now.
    fn state(&self) -> RobotState;

    /// Sends the target for the end of the next period and returns when it has elapsed
    /// (the simulator steps its physics; a real controller's clock ticks), with anything the
    /// back-end noticed meanwhile.
    fn servo(&mut self, q: &[f64]) -> Result<Vec<Notice>, RobotError>;

    /// Closes the gripper and reports what it holds; returns when it has closed.
    fn close_gripper(&mut self) -> Result<Grip, RobotError>;

    /// Opens the gripper; returns what it let go of, if the back-end knows.
    fn open_gripper(&mut self) -> Result<Option<String>, RobotError>;

    /// Stops the arm where it is (as fast as its limits allow).
    fn stop(&mut self);

    /// The executor is starting stage `name`. A hook for a simulated cell's scripted
    /// disturbances ("when the carrying stage starts, move the target"); a real robot has
    /// nothing to do.
    fn stage_started(&mut self, _name: &str) -> Vec<Notice> {
        Vec::new()
    }
}

/// Why no frame could be had.
#[derive(Debug, thiserror::Error)]
pub enum CameraError {
    /// A recorded source has no more frames.
    #[error("no more frames")]
    Exhausted,
    /// The frame could not be read or made.
    #[error("{0}")]
    Frame(#[from] trex_frame::FrameError),
    /// The source failed otherwise (a driver, a connection).
    #[error("{0}")]
    Source(String),
}

/// Where frames come from: a simulated camera, a replayed recording, a live driver.
pub trait Camera {
    /// The newest frame, and the time it was taken on the robot's clock.
    fn observe(&mut self) -> Result<(Frame, f64), CameraError>;
}

/// A fixed list of frames replayed in order (a frame directory, or several): for tests and
/// for running the loop on a recording. Each frame is given once; then [`CameraError::Exhausted`].
pub struct Replay {
    frames: std::collections::VecDeque<(Frame, f64)>,
}

impl Replay {
    /// Replays `frames` with their times.
    pub fn new(frames: impl IntoIterator<Item = (Frame, f64)>) -> Replay {
        Replay {
            frames: frames.into_iter().collect(),
        }
    }

    /// Frame directories, one second apart (a recording with no clock of its own).
    pub fn from_dirs(dirs: &[std::path::PathBuf]) -> Result<Replay, trex_frame::FrameError> {
        let frames = dirs
            .iter()
            .enumerate()
            .map(|(i, d)| Frame::load(d).map(|f| (f, i as f64)))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Replay::new(frames))
    }
}

impl Camera for Replay {
    fn observe(&mut self) -> Result<(Frame, f64), CameraError> {
        self.frames.pop_front().ok_or(CameraError::Exhausted)
    }
}
