//! # trex-sim: the simulator behind `trex-host demo`, `run` and `bench`
//!
//! - [`scene`]: TOML scene files (table, camera, robot, objects on joints, success checks).
//! - [`render`]: a ray-cast RGB-D camera writing frames exactly like a real one's.
//! - [`world`]: rapier rigid bodies, joints, and a kinematic gripper that grasps only what is
//!   really between its pads.
//! - [`execute`]: follows a solved trajectory and records what happened.
//! - [`check`]: the success checks on the recorded states.

pub mod check;
pub mod execute;
pub mod obj;
pub mod render;
pub mod scene;
pub mod world;

pub use check::{Check, Snapshot, Verdict};
pub use scene::{Scene, SceneError};
pub use world::World;
