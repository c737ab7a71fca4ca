//! Helpers shared by the kit's own tests.

#![allow(dead_code)] // each test binary uses its own subset

use std::path::PathBuf;
use std::process::Command;
use std::time::Duration;
use trex_conformance::{Report, Status, built_library, child_command, run_isolated};

/// Generous: tests run in parallel on a small machine, in debug builds.
pub const TIMEOUT: Duration = Duration::from_secs(120);

pub const CHILD: &str = env!("CARGO_BIN_EXE_trex-conformance-child");

/// A test plugin library built by `cargo build --workspace`.
pub fn library(package: &str) -> PathBuf {
    built_library(package).unwrap_or_else(|e| panic!("{e}"))
}

pub fn misbehaving() -> PathBuf {
    library("trex-test-misbehaving")
}

/// The misbehaving plugin checked in a child process, with `config` and (if given) a
/// manifest fault.
pub fn run_misbehaving(config: serde_json::Value, manifest_fault: Option<&str>) -> Report {
    let library = misbehaving();
    let mut command = child_command(CHILD, &library, &config);
    if let Some(fault) = manifest_fault {
        command.env("TREX_MISBEHAVE_MANIFEST", fault);
    } else {
        // A developer's shell must not leak a fault into the well-behaved runs.
        command.env_remove("TREX_MISBEHAVE_MANIFEST");
    }
    run_isolated(command, "misbehaving", &library, TIMEOUT)
}

pub fn run_fault(fault: &str) -> Report {
    run_misbehaving(serde_json::json!({ "fault": fault }), None)
}

pub fn run_command(command: Command, library: &std::path::Path) -> Report {
    run_isolated(command, "test", library, TIMEOUT)
}

pub fn text(report: &Report) -> String {
    let mut out = Vec::new();
    report
        .write_text(&mut out)
        .expect("writing to a Vec cannot fail");
    String::from_utf8_lossy(&out).into_owned()
}

/// The names of the failed checks, in order.
pub fn failed(report: &Report) -> Vec<&str> {
    report.failures().map(|c| c.name.as_str()).collect()
}

/// Asserts that exactly the checks `names` failed, in this order: one fault, no collateral.
#[track_caller]
pub fn assert_only_failed(report: &Report, names: &[&str]) {
    assert_eq!(failed(report), names, "{}", text(report));
}

/// Asserts that check `name` failed with a reason containing `needle` (case-insensitive).
pub fn assert_failed(report: &Report, name: &str, needle: &str) {
    let check = report
        .check(name)
        .unwrap_or_else(|| panic!("no check '{name}' in\n{}", text(report)));
    assert_eq!(
        check.status,
        Status::Fail,
        "'{name}' should fail:\n{}",
        text(report)
    );
    assert!(
        check.reason.to_lowercase().contains(&needle.to_lowercase()),
        "'{name}' should mention '{needle}':\n{}",
        text(report)
    );
    assert!(!report.passed());
}
