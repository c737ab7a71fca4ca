//! The trex host: loads extractor plugins from `registry.d`, runs them on RGB-D frames,
//! measures them, and converts their answers to the world frame.
//!
//! * [`registry`] — `registry.d/*.toml`, plugin loading, the history of execution times,
//!   coarse and fine (crop-first) extraction.
//! * [`crop`] — crops as frames, and results on a crop mapped back to the full frame.
//! * [`world`] — representations in the world frame and their JSON.
//! * [`services`] — what the host offers a plugin during a call.
//! * [`pipeline`] — perceive → solve → execute → check, for `demo`, `run` and `bench`
//!   (the simulator is `trex-sim`); [`overlay`] draws what was perceived.
//! * [`solve`] — plan + representations (+ frame) → `trajectory.json` via `trex-solver`.
//!
//! Frames (`rgb.png`, `depth.png`, `camera.json`) are the `trex-frame` crate's.

pub mod crop;
pub mod fsutil;
pub mod overlay;
pub mod pipeline;
pub mod registry;
pub mod services;
pub mod solve;
pub mod world;

pub use registry::{Granularity, Registry, RegistryError, ToolResult};
pub use trex_frame::{Frame, FrameError};
