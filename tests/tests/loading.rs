//! Libraries that are not trex plugins, and the child process protocol itself.

mod common;

use common::*;
use serde_json::json;
use std::path::Path;
use std::process::Command;
use trex_conformance::{PROCESS_CHECK, Status, check_library, child_command};

#[test]
fn wrong_abi_is_refused_as_incompatible() {
    let library = library("trex-test-wrong-abi");
    let report = run_command(child_command(CHILD, &library, &json!({})), &library);
    assert_failed(&report, "loads", "incompatible");
    assert_eq!(failed(&report), ["loads"], "{}", text(&report));
    assert!(
        report.checks[1..].iter().all(|c| c.status == Status::Skip),
        "{}",
        text(&report)
    );
    assert_eq!(report.tool, library.display().to_string());
}

#[test]
fn not_a_plugin_is_refused() {
    let library = library("trex-test-not-a-plugin");
    let report = run_command(child_command(CHILD, &library, &json!({})), &library);
    assert_failed(&report, "loads", "not a trex plugin");
    assert_eq!(failed(&report), ["loads"], "{}", text(&report));
}

#[test]
fn a_missing_library_is_named() {
    let missing = Path::new("/nonexistent/dir/libnothing_here.so");
    let report = check_library(missing, &json!({}));
    assert_failed(&report, "loads", "/nonexistent/dir/libnothing_here.so");
    let isolated = run_command(child_command(CHILD, missing, &json!({})), missing);
    assert_eq!(isolated, report);
}

#[test]
fn a_hung_child_is_killed_at_the_timeout() {
    let mut command = Command::new("sleep");
    command.arg("30");
    let started = std::time::Instant::now();
    let report = trex_conformance::run_isolated(
        command,
        "sleepy",
        Path::new("x.so"),
        std::time::Duration::from_millis(300),
    );
    assert!(started.elapsed() < std::time::Duration::from_secs(10));
    assert_failed(&report, "loads", "did not finish within 0.3 s");
    assert_eq!(report.tool, "sleepy");
}

#[test]
fn a_child_that_prints_no_report_is_a_failure() {
    let report = run_command(Command::new("true"), Path::new("x.so"));
    assert_failed(&report, PROCESS_CHECK, "without a report");
    let report = run_command(Command::new("/nonexistent/checker"), Path::new("x.so"));
    assert_failed(&report, PROCESS_CHECK, "cannot start the checker process");
}

#[test]
fn the_child_rejects_a_config_that_is_not_json() {
    let library = misbehaving();
    let mut command = Command::new(CHILD);
    command.arg(&library).arg("{not json");
    let report = run_command(command, &library);
    assert_failed(&report, PROCESS_CHECK, "exit status: 2");
    assert_failed(&report, PROCESS_CHECK, "config is not JSON");
}

#[test]
fn the_child_reports_usage_errors() {
    let output = Command::new(CHILD).output().expect("run the child binary");
    assert_eq!(output.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&output.stderr)
            .contains("usage: trex-conformance-child LIBRARY [CONFIG_JSON]")
    );
}

#[test]
fn the_child_exit_code_says_whether_the_tool_passed() {
    let library = misbehaving();
    let status = |config: serde_json::Value| {
        let mut command = child_command(CHILD, &library, &config);
        command
            .env_remove("TREX_MISBEHAVE_MANIFEST")
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null());
        command.status().expect("run the child").code()
    };
    assert_eq!(status(json!({})), Some(0));
    assert_eq!(status(json!({"fault": "nan"})), Some(1));
}
