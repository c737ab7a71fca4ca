//! # trex-conformance: the plugin conformance kit, and fixture frames
//!
//! The kit loads a trex plugin library and checks that it keeps the contract of
//! [`trex_plugin_api`]: it loads, its manifest is valid, its panic guard works, it opens with
//! its config, it answers the [fixture](fixtures) scene with well-formed representations of
//! the kind and format it declares, deterministically, answers the objects there are beside
//! one that is not (a partial result), and it refuses what it must refuse (no objects, an
//! absent object, an empty or inconsistent frame, a frame without depth) with the right
//! [`ErrorKind`](trex_plugin_api::ErrorKind) instead of a guess. It also
//! times the fixture request.
//!
//! The checks, in order: [`CHECK_NAMES`]. Each gives `PASS`, `FAIL` (with what was wrong) or
//! `SKIP` (with why it does not apply: no object input, or a VLM the kit's offline host cannot
//! offer and no scripted answers). "no depth" asks a tool that takes `depth_image` for the
//! fixture without depth readings, which it must refuse; a tool that does not take it must
//! answer that frame exactly as it answered the full one.
//!
//! ## From a plugin's own tests
//!
//! ```no_run
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! use std::time::Duration;
//! // After `cargo build`: the cdylib sits in target/<profile>/, next to the test's deps/.
//! let library = trex_conformance::built_library("my-tool")?;
//! let config = serde_json::json!({"min_depth_m": 0.2});
//!
//! // Simplest: in this process (an abort or a segfault in the tool ends the test).
//! let report = trex_conformance::check_library(&library, &config);
//! report.write_text(&mut std::io::stderr())?;
//! assert!(report.passed());
//!
//! // Isolated: in a child process, so that an abort, a segfault or a hang is a failed check.
//! // The child is any binary whose `main` calls `trex_conformance::child_main`, such as
//! // `trex-conformance-child LIBRARY [CONFIG_JSON]`, built with this crate.
//! let command = trex_conformance::child_command("trex-conformance-child", &library, &config);
//! let report = trex_conformance::run_isolated(command, "my-tool", &library, Duration::from_secs(60));
//! assert!(report.passed());
//!
//! // Isolated with no extra binary (a crate outside this workspace cannot build the child):
//! // the child is this test binary again, running only the named test — this one.
//! let report = trex_conformance::run_isolated_in_test(
//!     "my_tool_passes_isolated", &library, &config, Duration::from_secs(60));
//! assert!(report.passed());
//! # Ok(()) }
//! ```
//!
//! A plugin crate that is also an `rlib` can skip the library file and check its type
//! directly: [`check_plugin::<MyTool>`](check_plugin). For CI dashboards, [`junit_xml`]
//! turns reports into JUnit XML.
//!
//! ## The kit's options
//!
//! The config is the tool's registry `[config]` table as JSON. One key is the kit's own and is
//! removed before the tool sees the config (`trex-host check` fills it from the registry
//! file's `[conformance]` table): `trex_conformance = {objects = [...], instruction = "...",
//! vlm_answers = [...]}`.
//!
//! * `objects`, `instruction` replace those of the fixture request (needed for a
//!   `predefined_object_id` tool, whose ids the kit cannot guess).
//! * `vlm_answers` gives the kit a scripted VLM: the completions a tool asks for during a
//!   request are answered with these texts in turn — the first completion of every request
//!   gets the first answer, a repair request the second, and so on, cycling when they run
//!   out — so that every check runs on a VLM-based tool instead of being skipped, and the
//!   same request gets the same answers (the "deterministic" check). Write answers as the
//!   host hands them over: with a JSON schema in the request, the JSON alone. A completion
//!   request that is not valid JSON for
//!   [`CompletionRequest`](trex_plugin_api::CompletionRequest) is refused as bad input, as
//!   the host refuses it.

mod checks;
pub mod fixtures;
mod harness;
mod isolate;
mod junit;
mod locate;
mod report;

pub use checks::{
    ABSENT_OBJECT, CHECK_NAMES, OPTIONS_KEY, check_library, check_module, check_options,
    check_plugin,
};
pub use harness::{
    all_found, assert_conformant, assert_conformant_as_registered, bench_workbench, median_call_s,
    not_found_reason, registry_file_config,
};
pub use isolate::{
    CHECK_PREFIX, REPORT_PREFIX, TEST_CHILD_ENV, child_command, child_main, run_isolated,
    run_isolated_in_test,
};
pub use junit::junit_xml;
pub use locate::{LocateError, built_library, library_file_name};
pub use report::{CheckResult, PROCESS_CHECK, Report, Status, Timing};
