//! The trex host: loads extractor plugins from `registry.d`, runs them on RGB-D frames,
//! measures them, and converts their answers to the world frame.
//!
//! * [`frame`] — frame directories (`rgb.png`, `depth.png`, `camera.json`).
//! * [`registry`] — `registry.d/*.toml`, plugin loading, the history of execution times.
//! * [`world`] — representations in the world frame and their JSON.
//! * [`services`] — what the host offers a plugin during a call.

pub mod frame;
pub mod registry;
pub mod services;
pub mod world;

pub use frame::{Frame, FrameError};
pub use registry::{Registry, RegistryError, ToolResult};
