//! A robot cell as the executor sees it: an arm with a gripper that follows joint targets
//! streamed at its controller's rate ([`Robot`]), and a camera that gives the newest frame
//! ([`Camera`]). The simulator implements both over one physics world; a real cell has a robot
//! back-end (a UR arm over RTDE) and a camera source (a live driver, a ROS 2 bag) of its own.
//!
//! The executor owns the loop: it asks the camera, re-perceives, re-solves, and streams one
//! target per [`Robot::period_s`] with [`Robot::servo`]. Time is the robot's: the simulator's
//! clock advances one physics step per target, a real controller's by the wall clock.

use trex_frame::Frame;
use trex_trajectory::Waypoint;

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
    /// The opening between the gripper's pads, metres, if the back-end knows: the self
    /// filter places the fingers there (a closed hand's fingers are not an object).
    pub gripper_opening_m: Option<f64>,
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

/// One frame, given at every look: a camera on a scene in which nothing but the arm moves,
/// taken before the run (time 0). Enough for stages that reach, push nothing and carry
/// nothing; a carried object would stay where this frame shows it, a slip at every look.
pub struct Still {
    frame: Frame,
}

impl Still {
    /// Gives `frame` at every look.
    pub fn new(frame: Frame) -> Still {
        Still { frame }
    }
}

impl Camera for Still {
    fn observe(&mut self) -> Result<(Frame, f64), CameraError> {
        Ok((self.frame.clone(), 0.0))
    }
}

/// Something that happened while following a trajectory, on the robot's clock.
#[derive(Debug, Clone, PartialEq)]
pub struct Happened {
    /// When.
    pub time_s: f64,
    /// The stage it happened in.
    pub stage: String,
    /// What.
    pub what: String,
}

/// What following a trajectory came to.
#[derive(Debug, Clone, Default)]
pub struct Followed {
    /// Gripper outcomes, the back-end's notices, where it stopped.
    pub events: Vec<Happened>,
    /// Every stage was solved and followed to its end.
    pub completed: bool,
}

/// Moves along the trajectory's segment from waypoint `from` to waypoint `to` as the file
/// defines it ([`trex_trajectory::motion`]: every joint on the quintic that meets both ends'
/// position, velocity and acceleration), one target per period on the robot's clock from now,
/// arriving at `to.time` (one period at least). `each` is told after every period (the closed
/// loop observes from it); when it returns `true` the move stops there and this returns
/// `Ok(false)`.
///
/// A segment begun after `from.time` is played late, arriving as much after `to.time`:
/// time the trajectory's clock did not plan for (the host perceiving or solving, a gripper
/// closing on a real arm, the last period of the segment before overrunning its end) delays
/// the rest instead of being caught up. Catching up would take steps faster than the
/// trajectory, up to twice its speed at every waypoint, and far faster after a long pause
/// (refused by a real arm's speed check).
pub fn move_to(
    robot: &mut dyn Robot,
    from: &Waypoint,
    to: &Waypoint,
    notices: &mut Vec<Notice>,
    each: &mut dyn FnMut(&mut dyn Robot) -> bool,
) -> Result<bool, RobotError> {
    let now = robot.state().time_s;
    let period = robot.period_s();
    let late = (now - from.time).max(0.0);
    let (start, end) = (from.time + late, to.time + late);
    let segment = trex_trajectory::motion::segment(from, to);
    // Less a hair, so that rounding in `end - now` does not add a step that repeats `to`.
    let steps = ((end - now) / period - 1e-9).ceil().max(1.0) as usize;
    for k in 1..=steps {
        let t = (now + k as f64 * period).min(end);
        let q: Vec<f64> = if k == steps {
            to.joints.clone()
        } else {
            segment.iter().map(|s| s.at(t - start).q).collect()
        };
        notices.extend(robot.servo(&q)?);
        if each(robot) {
            return Ok(false);
        }
    }
    Ok(true)
}

/// A waypoint at rest where the robot is now: where a motion starts when nothing came before
/// it. Its pose and gripper are `like`'s (only joints, rates and time shape the motion).
pub fn at_rest_here(robot: &dyn Robot, like: &Waypoint) -> Waypoint {
    let now = robot.state();
    Waypoint {
        joints: now.q,
        velocity: Vec::new(),
        acceleration: Vec::new(),
        time: now.time_s,
        ..like.clone()
    }
}

/// Follows a solved trajectory open loop: the waypoints' joints on their clock, the gripper
/// commands where they are; stops before the first stage the solver did not solve (its
/// waypoints are not safe to follow). The robot should be at the first waypoint.
pub fn follow(robot: &mut dyn Robot, trajectory: &trex_trajectory::PlanTrajectory) -> Followed {
    let mut out = Followed {
        completed: true,
        ..Followed::default()
    };
    let note = |out: &mut Followed, stage: &str, time_s: f64, what: String| {
        out.events.push(Happened {
            time_s,
            stage: stage.to_string(),
            what,
        })
    };
    let mut previous: Option<Waypoint> = None;
    for stage in &trajectory.stages {
        let name = stage.name.as_str();
        for n in robot.stage_started(name) {
            note(&mut out, name, n.time_s, n.what);
        }
        if !stage.status.is_solved() {
            let time = robot.state().time_s;
            note(
                &mut out,
                name,
                time,
                format!("not executed: the solver said {:?}", stage.status),
            );
            out.completed = false;
            return out;
        }
        for waypoint in &stage.waypoints {
            let mut notices = Vec::new();
            let from = previous
                .take()
                .unwrap_or_else(|| at_rest_here(robot, waypoint));
            let moved = move_to(robot, &from, waypoint, &mut notices, &mut |_| false);
            previous = Some(waypoint.clone());
            for n in notices {
                note(&mut out, name, n.time_s, n.what);
            }
            let time = robot.state().time_s;
            let what = match moved.and_then(|_| gripper(robot, waypoint.gripper)) {
                Ok(what) => what,
                Err(e) => {
                    robot.stop();
                    note(&mut out, name, time, e.to_string());
                    out.completed = false;
                    return out;
                }
            };
            if let Some(what) = what {
                note(&mut out, name, time, what);
            }
        }
    }
    out
}

/// Carries out a gripper command; what happened, in words, if anything did.
fn gripper(
    robot: &mut dyn Robot,
    command: trex_trajectory::GripperCommand,
) -> Result<Option<String>, RobotError> {
    use trex_trajectory::GripperCommand;
    Ok(match command {
        GripperCommand::Close => Some(robot.close_gripper()?.to_string()),
        GripperCommand::Open => robot.open_gripper()?.map(|o| format!("released {o}")),
        GripperCommand::Hold => None,
    })
}

impl std::fmt::Display for Grip {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Grip::Holding {
                object: Some(o),
                width_m,
            } => write!(f, "grasped {o} ({:.1} mm wide)", width_m * 1e3),
            Grip::Holding {
                object: None,
                width_m,
            } => write!(f, "holding something {:.1} mm wide", width_m * 1e3),
            Grip::Empty => f.write_str("closed on nothing"),
            Grip::Refused { object, width_m } => write!(
                f,
                "{} is too wide to grasp here ({:.1} mm)",
                object.as_deref().unwrap_or("the object"),
                width_m * 1e3
            ),
        }
    }
}
