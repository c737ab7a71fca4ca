//! The shared solver (DESIGN.md "Action sequence"): per stage of a CoG plan, the subgoal
//! end-effector pose that satisfies the stage's constraint functions while staying reachable
//! and collision-free, then a smooth, collision-free joint trajectory to it, timed within the
//! joint speed limits and gated by one safety check.
//!
//! Entry points: [`solve_plan`] for a whole plan; [`solve_subgoal`] and [`solve_path`] for
//! one stage (a [`StageProblem`]), as the benches use them.

pub mod body;
pub mod collision;
pub mod optimise;
pub mod path;
pub mod plan;
pub mod pose;
pub mod problem;
pub mod safety;
pub mod smoothing;
pub mod subgoal;
pub mod trajectory;

pub use body::BodyModel;
pub use collision::{CollisionWorld, Exclusion, SceneShape, SceneView, Shape, cloud_from_depth};
pub use path::{PathResult, PathStatus, solve_path};
pub use plan::solve_plan;
pub use problem::{Held, SolveError, SolverOptions, StageProblem, exclusion_for};
pub use safety::{SafetyLimits, check_trajectory};
pub use subgoal::{SubgoalResult, SubgoalStatus, solve_subgoal};
pub use trajectory::{
    ConstraintCost, ConstraintRole, GripperCommand, IkStatus, PlanTrajectory, StageReport,
    StageStatus, StageTrajectory, Waypoint,
};
