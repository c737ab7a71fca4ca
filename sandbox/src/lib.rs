//! # trex-sandbox: the locked-down Rhai engine trex runs model-written code in
//!
//! Two languages in trex are Rhai written by a VLM: the constraint scripts (trex-constraints)
//! and the vision scripts (trex-vision-script). Both run in the sandbox this crate builds:
//!
//! * [`engine`]: a raw Rhai engine (no file, network, process, clock or module access exists
//!   in it, and the workspace builds Rhai without module support, so `import` does not even
//!   compile), the standard packages the two languages need flattened into one module, `eval`
//!   and `curry` disabled, undefined variables a compile error, `print`/`debug` dropped until
//!   [`set_logger`] routes them to the caller;
//! * [`Limits`]: operations, call levels, expression depth, string/array/map sizes, variables
//!   and an optional wall-clock budget per call; [`LimitKind::of`] tells which one stopped a
//!   script, and [`Failure`] finds the innermost error of a failed call and its line;
//! * [`calls`]: the compile-time check that every call names a function that exists with
//!   that many arguments (Rhai itself finds out only when the call runs, if it runs);
//! * [`json`]: the JSON object in a model's answer (whole, fenced or wrapped in prose).
//!
//! Each user keeps its own wording: the errors here are typed, and their `Display` texts are
//! the parts both languages share.
//!
//! ```
//! use trex_sandbox::{LimitKind, Limits, Failure};
//!
//! let limits = Limits {
//!     max_operations: 10_000,
//!     max_call_levels: 32,
//!     max_expr_depth: 64,
//!     max_string_size: 10_000,
//!     max_array_size: 1_000,
//!     max_map_size: 1_000,
//!     max_variables: 100,
//!     time_budget: None,
//! };
//! let engine = trex_sandbox::engine(&limits);
//! assert_eq!(engine.eval::<i64>("40 + 2").unwrap(), 42);
//! let err = engine.eval::<()>("loop { }").unwrap_err();
//! let failure = Failure::of(*err);
//! assert_eq!(failure.limit(), Some(LimitKind::Operations));
//! assert_eq!(limits.value(LimitKind::Operations), 10_000);
//! ```

pub mod calls;
mod engine;
mod failure;
pub mod json;
mod limits;

pub use engine::{Output, engine, set_logger, standard_module};
pub use failure::Failure;
pub use limits::{LimitKind, Limits, TIME_CHECK_EVERY};
