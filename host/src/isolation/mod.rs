//! Out-of-process plugins: a tool registered with `isolation = "process"` (or every tool,
//! with [`crate::registry::RegistryOptions::isolate_all`]) runs in a worker process of its
//! own, so that a plugin that aborts, segfaults or hangs fails its call instead of the host.
//!
//! * the host's side: [`WorkerCommand`] (what runs a worker), the worker's lifetime (killed
//!   and reaped on failure and on drop), and the isolated tool, which restarts a dead worker
//!   on its next call.
//! * [`serve`] — the worker's side: the loop a worker process runs.
//! * [`protocol`] — the control messages on the socket between them.
//! * [`shm`] — the memfd the frame's pixels reach the worker through (never the socket).
//! * [`wire`] — the manifest, answers and errors in a form that crosses a process boundary.
//!
//! The host never `dlopen`s an isolated library: the worker loads it, so even a crash in
//! `manifest()` costs only the worker.

pub(crate) mod process;
pub mod protocol;
pub mod shm;
pub mod wire;
mod worker;

pub use process::{WORKER_COMMAND, WorkerCommand, signal_name};
pub use worker::{PARENT_VAR, serve};
