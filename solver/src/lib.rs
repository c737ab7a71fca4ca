//! The shared solver (ARCHITECTURE.md, "Crates" and "Motion"): per stage of a CoG plan, the subgoal
//! end-effector pose that satisfies the stage's constraint functions while staying reachable
//! and collision-free, then a smooth, collision-free joint trajectory to it, timed within the
//! joint speed limits and gated by one safety check.
//!
//! Entry points: [`solve_plan`] for a whole plan; [`solve_subgoal`] and [`solve_path`] for
//! one stage (a [`StageProblem`]), as the benches use them.
//!
//! # How it works
//! - **Geometry** ([`collision`], [`body`]): the scene is analytic shapes, a point cloud behind
//!   a distance grid, and the table plane; everything that moves (arm links, gripper, a held
//!   object) is a cover of spheres, so every query is a point distance. The grasped object (in
//!   its grasp stage) and a held one are left out of the scene; a released one moves in it.
//!   Objects a stage touches with the bare hand (a push, a press) are left out only from
//!   where the hand comes into contact with them (`solver/src/contact.rs`).
//! - **Subgoal** ([`subgoal`]): ReKep's cost with its weights (200 · Σ max(0, c) over subgoal
//!   and path constraints, collision margin, small motion, rest pose, reachability, top-down
//!   for grasps). The global phase scores ~200 candidates (the start, poses at and above the
//!   objects the constraints name in top-down, start and level orientations, random poses
//!   about them); the local phase runs Levenberg–Marquardt (finite differences) from the
//!   best candidates on the *feasibility* residuals — constraint violations, penetration,
//!   missing IK — which lands on cone-shaped constraint costs in a few steps, so the answer is
//!   the feasible pose nearest the best-ranked candidate. Success: every constraint cost
//!   ≤ `constraint_tolerance` (1e-3), an IK solution, no penetration, the arm and the hand
//!   `path_clearance` away from everything the stage does not work with. Otherwise the stage
//!   is `unreachable` (the constraints alone can be met) or `unsatisfied`.
//! - **Path** ([`path`]): the straight Cartesian line with IK seeded sample by sample; if it
//!   fails, the straight joint-space line; then detours through one or two control points,
//!   Cartesian and joint-space, from structured seeds, refined by Nelder–Mead. Every sample
//!   is checked for IK continuity, scene clearance (full clearance away from the ends, no
//!   deeper than an end near it), self-collision and path constraints. Grasps end in a
//!   straight approach along the gripper axis. Then a clarabel QP smooths the joint path
//!   inside a trust region, kept only if it passes the same checks.
//! - **Output** ([`trajectory`] — the `trex-trajectory` crate — and [`safety`]): waypoints are FK of their joints, timed at a
//!   fraction of the joint speed limits; [`check_trajectory`] gates every stage.
//! - **Time**: constraint code is untrusted. Each cost call is bounded by the constraint
//!   engine (operations, sizes, a 50 ms wall-clock budget); a stage by
//!   [`SolverOptions::stage_time_limit`] and the plan by [`SolverOptions::plan_time_limit`],
//!   checked after every constraint evaluation ([`Deadline`]). A stage out of time fails with
//!   status `error` and a reason naming it and the function that was running.

pub mod body;
pub mod collision;
mod contact;
pub mod optimise;
pub mod path;
pub mod plan;
pub mod pose;
pub mod problem;
pub mod safety;
pub mod smoothing;
pub mod subgoal;
mod sweep;
pub mod timing;
/// The `trajectory.json` types, from [`trex_trajectory`] (kept at this path for callers).
pub use trex_trajectory as trajectory;

pub use body::BodyModel;
pub use collision::{CollisionWorld, Exclusion, SceneShape, SceneView, Shape, cloud_from_depth};
pub use path::{PathResult, PathStatus, solve_path};
pub use plan::{RobotState, SAFETY_CONTACT_TOLERANCE, StageSolver, ViewCache, solve_plan};
pub use problem::{
    Deadline, Held, SolveError, SolverOptions, StageProblem, TimeLimit, exclusion_for,
};
pub use safety::{
    GateScenes, SWEEP_TOLERANCE, SafetyLimits, check_trajectory, check_trajectory_in,
};
pub use subgoal::{SubgoalResult, SubgoalStatus, solve_subgoal};
pub use timing::{
    JointState, MotionConfig, MotionLimits, TimedPath, TimingError, TimingOptions, time_path,
    time_path_with,
};
pub use trajectory::{
    ConstraintCost, ConstraintRole, GripperCommand, IkStatus, PlanTrajectory, StageReport,
    StageStatus, StageTrajectory, Waypoint,
};
