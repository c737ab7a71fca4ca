//! `trajectory.json` (ARCHITECTURE.md, "Trajectory"): per stage the waypoints — world pose
//! (4×4 row-major), gripper command, joint positions, time from the start of the plan — and
//! the solver's report. Poses are FK of the joint positions (× the base pose), always.
//!
//! Plain data in its own crate: the solver writes it, the simulator follows it and the host
//! stores it, and none of them needs the others to read it. How the robot moves between
//! waypoints (quintic Hermite segments through each waypoint's position, velocity and
//! acceleration) is defined once, in [`motion`].

use serde::{Deserialize, Serialize};

pub mod motion;

/// What the gripper does at a waypoint.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum GripperCommand {
    /// Open the gripper (release).
    Open,
    /// Close the gripper (grasp).
    Close,
    /// Keep whatever the gripper is doing.
    Hold,
}

/// One timed point of a stage's trajectory.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct Waypoint {
    /// World pose of the TCP, 4×4 row-major.
    pub pose: [[f64; 4]; 4],
    /// What the gripper does on reaching this waypoint.
    pub gripper: GripperCommand,
    /// Joint positions, radians.
    pub joints: Vec<f64>,
    /// Joint velocities at this waypoint, rad/s. Empty (or absent in the JSON, as in files
    /// written before it existed): at rest.
    #[serde(default)]
    pub velocity: Vec<f64>,
    /// Joint accelerations at this waypoint, rad/s². Empty or absent: zero.
    #[serde(default)]
    pub acceleration: Vec<f64>,
    /// Seconds from the start of the plan.
    pub time: f64,
}

/// The outcome of one stage.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum StageStatus {
    /// Every constraint holds, the subgoal is reachable, the path is collision-free and the
    /// trajectory passed the safety check.
    Solved,
    /// Some constraint could not be satisfied (residuals in the report).
    Unsatisfied,
    /// The constraints can be met, but not by a pose the robot reaches without collision.
    Unreachable,
    /// A trajectory was found but the safety check refused it (reason in the report).
    Unsafe,
    /// The stage's script failed to compile or failed at run time (message in the report).
    Error,
}

impl StageStatus {
    /// Whether the stage is [`StageStatus::Solved`].
    pub fn is_solved(self) -> bool {
        self == StageStatus::Solved
    }
}

/// When a constraint function must hold.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ConstraintRole {
    /// At the stage's end pose.
    Subgoal,
    /// At every waypoint of the stage's path.
    Path,
}

/// The final cost of one constraint function: at the subgoal for subgoal constraints, the
/// worst along the path for path constraints.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct ConstraintCost {
    /// The constraint function's name in the stage's code (`fn` in the JSON).
    #[serde(rename = "fn")]
    pub function: String,
    /// Subgoal or path constraint (`type` in the JSON).
    #[serde(rename = "type")]
    pub role: ConstraintRole,
    /// The cost, `f64::MAX` where it was not finite.
    pub cost: f64,
    /// Whether the cost is within the solver's constraint tolerance.
    pub satisfied: bool,
}

/// Whether the stage's poses have inverse-kinematics solutions.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum IkStatus {
    /// Every waypoint has an IK solution within the joint limits.
    Ok,
    /// The subgoal pose has no IK solution within the joint limits.
    NoSolution,
    /// Not reached (the stage failed earlier).
    NotRun,
}

/// What the solver measured on one stage.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct StageReport {
    /// The final cost of every constraint function of the stage, subgoal ones first.
    pub costs: Vec<ConstraintCost>,
    /// Smallest signed distance between the moving geometry (gripper, held object, arm) and
    /// the scene over the trajectory, metres; `null` when the scene is empty.
    pub min_collision_distance: Option<f64>,
    /// Whether inverse kinematics succeeded.
    pub ik: IkStatus,
    /// Wall-clock seconds spent on the subgoal search.
    pub subgoal_time_s: f64,
    /// Wall-clock seconds spent on the path.
    pub path_time_s: f64,
    /// Wall-clock seconds spent timing the path within the joint velocity, acceleration and
    /// jerk limits (absent in files written before it existed: 0).
    #[serde(default)]
    pub timing_time_s: f64,
    /// Wall-clock seconds spent on the whole stage.
    pub solve_time_s: f64,
    /// Cost-function evaluations, subgoal and path together.
    pub evaluations: usize,
    /// Why the stage is not solved (unsafe reason, script error, …).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub reason: Option<String>,
}

impl StageReport {
    /// A report of nothing: no costs, IK not run, zero times, no reason.
    pub fn empty() -> StageReport {
        StageReport {
            costs: Vec::new(),
            min_collision_distance: None,
            ik: IkStatus::NotRun,
            subgoal_time_s: 0.0,
            path_time_s: 0.0,
            timing_time_s: 0.0,
            solve_time_s: 0.0,
            evaluations: 0,
            reason: None,
        }
    }
}

/// One stage of the plan: its outcome, its waypoints (empty unless solved) and its report.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct StageTrajectory {
    /// The stage's name in the plan.
    pub name: String,
    /// How the stage ended.
    pub status: StageStatus,
    /// The timed trajectory, in order.
    pub waypoints: Vec<Waypoint>,
    /// What the solver measured.
    pub report: StageReport,
}

/// The whole `trajectory.json`: the plan's stages in order.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct PlanTrajectory {
    /// The task instruction of the plan.
    pub instruction: String,
    /// The robot base in the world, 4×4 row-major (identity when world = base).
    pub world_from_base: [[f64; 4]; 4],
    /// True when every stage is solved. Stages after the first failed one are not attempted.
    pub complete: bool,
    /// The stages attempted, in plan order.
    pub stages: Vec<StageTrajectory>,
}

impl PlanTrajectory {
    /// The `trajectory.json` text.
    pub fn to_json(&self) -> String {
        // Plain data with finite numbers (non-finite ones are replaced before this point):
        // serialisation cannot fail.
        serde_json::to_string_pretty(self).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
    }

    /// Reads a `trajectory.json` text.
    pub fn from_json(text: &str) -> Result<PlanTrajectory, serde_json::Error> {
        serde_json::from_str(text)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_round_trip_with_the_documented_names() {
        let plan = PlanTrajectory {
            instruction: "lift".into(),
            world_from_base: [
                [1.0, 0.0, 0.0, 0.0],
                [0.0, 1.0, 0.0, 0.0],
                [0.0, 0.0, 1.0, 0.0],
                [0.0, 0.0, 0.0, 1.0],
            ],
            complete: true,
            stages: vec![StageTrajectory {
                name: "grasp".into(),
                status: StageStatus::Solved,
                waypoints: vec![Waypoint {
                    pose: [[0.0; 4]; 4],
                    gripper: GripperCommand::Close,
                    joints: vec![0.0; 6],
                    velocity: vec![0.0; 6],
                    acceleration: vec![0.0; 6],
                    time: 1.5,
                }],
                report: StageReport {
                    costs: vec![ConstraintCost {
                        function: "at_block".into(),
                        role: ConstraintRole::Subgoal,
                        cost: 0.0,
                        satisfied: true,
                    }],
                    ..StageReport::empty()
                },
            }],
        };
        let text = plan.to_json();
        assert!(text.contains("\"status\": \"solved\""), "{text}");
        assert!(text.contains("\"gripper\": \"close\""), "{text}");
        assert!(text.contains("\"fn\": \"at_block\""), "{text}");
        assert!(text.contains("\"type\": \"subgoal\""), "{text}");
        assert_eq!(PlanTrajectory::from_json(&text).unwrap(), plan);
    }
}
