//! # trex-sim: the simulator behind `trex-host demo`, `run` and `bench`
//!
//! - [`scene`]: TOML scene files (table, camera, robot, objects on joints, success checks).
//! - [`render`]: a ray-cast RGB-D camera writing frames exactly like a real one's.
//! - [`world`]: rapier rigid bodies, joints, and a kinematic gripper that grasps only what is
//!   really between its pads.
//! - [`execute`]: follows a solved trajectory and records what happened.
//! - [`cell`]: the simulator as a robot cell (`trex-cell`): an arm that follows joint
//!   targets step by step and a camera that renders the world as it is now.
//! - [`check`]: the success checks on the recorded states.
//! - [`audit`]: a scene's self-test (`trex-host scene check`): in view, checks failing
//!   untouched and passing at the goal.
//! - [`disturb`]: `[[disturbance]]`s — objects moved or knocked out of the grip mid-run.

pub mod audit;
pub mod cell;
pub mod check;
pub mod disturb;
pub mod execute;
pub mod obj;
pub mod render;
pub mod scene;
pub mod world;

pub use cell::{Still, StillWatcher};
pub use check::{Check, Snapshot, Verdict};
pub use scene::{Scene, SceneError};
pub use world::World;
