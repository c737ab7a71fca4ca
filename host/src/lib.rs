//! The trex host as a library: everything `trex-host` does, for a program of your own (a ROS
//! node, a cell controller) to embed without shelling out to the command line.
//!
//! * [`registry`] — `registry.d/*.toml`, plugin loading, the history of execution times,
//!   coarse and fine (crop-first) extraction; [`registry::discover`] finds the registry the
//!   way the command line does.
//! * [`isolation`] — tools run in worker processes (`isolation = "process"`), so that a
//!   plugin that crashes or hangs fails its call, not the host.
//! * [`planner`] — a plan in hand, or the Chain of Grounding with a VLM; plans validated
//!   against the live registry.
//! * [`pipeline`] — observe → perceive → plan → solve → execute → judge, on a simulated scene
//!   or a real frame; [`tasks`] are the bundled scenes and plans, [`bench`](mod@bench) their trials.
//! * [`solve`] — plan + representations (+ frame) → `trajectory.json` via `trex-solver`.
//! * [`crop`], [`world`], [`overlay`], [`services`] — crops as frames, world-frame results,
//!   the picture of what was perceived, what the host offers a plugin during a call.
//! * [`error`] — whether an error is the caller's input or the run's failure.
//!
//! State is explicit: the VLM is handed to the registry ([`Registry::with_vlm`]) and
//! measured times are written when you say so ([`Registry::save_history`]).
//!
//! ```no_run
//! use trex_host::{Registry, pipeline::Pipeline, registry::{discover, history}, tasks};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let dirs = discover::registry_dirs(None)?;
//! let registry = Registry::load(&dirs, &history::default_path())?;
//! let task = tasks::load("stack-blocks")?;
//! let plan = task.plan()?;
//! let report = Pipeline::new(&registry, None)?.run_scene(&task.scene, Some(7), &plan, None)?;
//! registry.save_history()?;
//! println!("{}", trex_host::pipeline::summary(&report));
//! # Ok(()) }
//! ```
//!
//! The architecture and every file contract are in the repository's ARCHITECTURE.md.

pub mod bench;
pub mod closed_loop;
pub mod crop;
pub mod error;
pub mod film;
pub mod frames;
pub mod fsutil;
pub mod isolation;
pub mod overlay;
pub mod pipeline;
pub mod planner;
#[cfg(feature = "rerun")]
pub mod recording;
pub mod registry;
pub mod services;
pub mod solve;
pub mod tasks;
pub mod world;

pub use error::ErrorKind;
pub use registry::{Granularity, Registry, RegistryError, ToolResult};
pub use trex_frame::{Frame, FrameError};
pub use trex_plan::Plan;
