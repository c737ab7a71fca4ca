//! Executes a solved trajectory in the [`World`]: the robot follows the trajectory's motion
//! (the quintic Hermite segments through the waypoints' positions, velocities and
//! accelerations, [`trex_trajectory::motion`]) sampled at every physics step on the
//! trajectory's clock, the gripper body follows the TCP, and a waypoint's gripper command
//! runs when the clock reaches it. Afterwards the world settles. Deterministic: the steps'
//! times are a function of the trajectory alone.

use crate::check::Snapshot;
use crate::world::{DT, GraspOutcome, World};
use nalgebra::Isometry3;
use serde::Serialize;
use trex_robot::Robot;
use trex_trajectory::{GripperCommand, PlanTrajectory, Waypoint, motion};

/// How [`execute`] runs a trajectory: settling and recording.
#[derive(Debug, Clone)]
pub struct ExecOptions {
    /// Longest time to wait for released objects to come to rest, seconds.
    pub settle_s: f64,
    /// A snapshot every this many physics steps (the `ever` checks look at them).
    pub record_every: usize,
}

impl Default for ExecOptions {
    fn default() -> Self {
        ExecOptions {
            settle_s: 2.0,
            record_every: 12,
        }
    }
}

/// Something that happened during the run.
#[derive(Debug, Clone, Serialize)]
pub struct Event {
    /// Simulated seconds since the start of the run.
    pub time: f64,
    /// The stage it happened in.
    pub stage: String,
    /// What, in words ("grasped red block").
    pub what: String,
}

/// What [`execute`] recorded.
#[derive(Debug, Clone)]
pub struct Execution {
    /// The recorded moments, the final (settled) state last: what checks judge.
    pub trace: Vec<Snapshot>,
    /// What happened, in order.
    pub events: Vec<Event>,
    /// Simulated seconds, the settling included.
    pub sim_time_s: f64,
    /// Every stage was solved and executed.
    pub completed: bool,
    /// The joint positions at the end.
    pub final_joints: Vec<f64>,
}

/// Runs the solved stages of `trajectory` from `start`; stops at the first stage the solver
/// did not solve (its waypoints, if any, are not safe to follow).
pub fn execute(
    world: &mut World,
    robot: &Robot,
    world_from_base: &Isometry3<f64>,
    start: &[f64],
    trajectory: &PlanTrajectory,
    options: &ExecOptions,
) -> Execution {
    let mut run = Run {
        world,
        robot,
        world_from_base,
        options,
        trace: Vec::new(),
        events: Vec::new(),
        q: start.to_vec(),
        stage: String::new(),
        clock: 0.0,
        steps: 0,
    };
    run.record();
    let mut completed = true;
    for stage in &trajectory.stages {
        if !stage.status.is_solved() {
            run.event(
                &stage.name,
                format!("not executed: the solver said {:?}", stage.status),
            );
            completed = false;
            break;
        }
        run.stage = stage.name.clone();
        for (i, waypoint) in stage.waypoints.iter().enumerate() {
            run.follow(&stage.waypoints[..=i], waypoint.time);
            match waypoint.gripper {
                GripperCommand::Close => {
                    let what = match run.world.close_gripper() {
                        GraspOutcome::Grasped { object, width } => {
                            format!("grasped {object} ({:.1} mm wide)", width * 1e3)
                        }
                        GraspOutcome::Nothing => "closed on nothing".to_string(),
                        GraspOutcome::TooWide { object, width } => {
                            format!("{object} is too wide to grasp here ({:.1} mm)", width * 1e3)
                        }
                    };
                    run.event(&stage.name, what);
                }
                GripperCommand::Open => {
                    if let Some(object) = run.world.open_gripper() {
                        run.event(&stage.name, format!("released {object}"));
                    }
                }
                GripperCommand::Hold => {}
            }
        }
    }
    run.settle();
    let final_joints = run.q.clone();
    Execution {
        sim_time_s: run.world.time(),
        trace: run.trace,
        events: run.events,
        completed,
        final_joints,
    }
}

struct Run<'a> {
    world: &'a mut World,
    robot: &'a Robot,
    world_from_base: &'a Isometry3<f64>,
    options: &'a ExecOptions,
    trace: Vec<Snapshot>,
    events: Vec<Event>,
    q: Vec<f64>,
    /// The stage being executed.
    stage: String,
    /// The trajectory's clock: where the robot is on it.
    clock: f64,
    steps: usize,
}

impl Run<'_> {
    fn tcp(&self, q: &[f64]) -> Isometry3<f64> {
        self.world_from_base * self.robot.fk(q)
    }

    fn event(&mut self, stage: &str, what: String) {
        self.events.push(Event {
            time: self.world.time(),
            stage: stage.to_string(),
            what,
        });
    }

    fn step(&mut self, q: &[f64]) {
        let tcp = self.tcp(q);
        if let Some(object) = self.world.step(&tcp) {
            let stage = self.stage.clone();
            self.event(&stage, format!("{object} slipped out of the grip"));
        }
        self.steps += 1;
        if self.steps.is_multiple_of(self.options.record_every.max(1)) {
            self.record();
        }
    }

    fn record(&mut self) {
        self.trace.push(self.world.snapshot());
    }

    /// Follows the motion along `waypoints` (the last is the target) until the clock reaches
    /// `time`, one physics step at a time, and ends exactly at the target's joints. A target
    /// at or before the clock still takes one step (as a jump would).
    fn follow(&mut self, waypoints: &[Waypoint], time: f64) {
        let Some(target) = waypoints.last() else {
            return;
        };
        let from = self.clock;
        let duration = (time - from).max(DT);
        let steps = (duration / DT).ceil() as usize;
        for k in 1..steps {
            let t = from + duration * k as f64 / steps as f64;
            let q = motion::sample(waypoints, t).map_or_else(|| target.joints.clone(), |s| s.0);
            self.step(&q);
        }
        self.step(&target.joints);
        self.q = target.joints.clone();
        self.clock = time.max(from + DT);
    }

    /// Holds the robot still until the objects rest (at least a quarter second).
    fn settle(&mut self) {
        let q = self.q.clone();
        let steps = (self.options.settle_s / DT).ceil() as usize;
        let min_steps = (0.25 / DT) as usize;
        for k in 0..steps {
            self.step(&q);
            if k >= min_steps && self.world.settled() {
                break;
            }
        }
        self.record();
    }
}
