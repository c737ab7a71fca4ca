//! The shared solver (DESIGN.md "Action sequence"): per stage of a CoG plan, the subgoal
//! end-effector pose that satisfies the stage's constraint functions while staying reachable
//! and collision-free, then a smooth, collision-free joint trajectory to it.

pub mod collision;
pub mod optimise;
pub mod pose;
pub mod smoothing;
pub mod trajectory;
