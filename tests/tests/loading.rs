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
    assert_only_failed(&report, &["loads"]);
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
    assert_only_failed(&report, &["loads"]);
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

/// A library cut short (a copy interrupted, cargo rewriting it while a host starts) used to
/// kill the loading process with SIGBUS inside `dlopen`; now it is an error naming the file.
#[test]
fn a_truncated_library_is_refused_without_crashing() {
    let library = misbehaving();
    let bytes = std::fs::read(&library).expect("the built plugin");
    let dir = tempfile::tempdir().unwrap();
    for percent in [1, 5, 10, 25, 50, 75, 90, 99] {
        let cut = dir.path().join(format!("libcut_{percent}.so"));
        std::fs::write(&cut, &bytes[..bytes.len() * percent / 100]).unwrap();
        let error = trex_plugin_api::load(&cut)
            .err()
            .expect("a truncated library is refused");
        let text = error.to_string();
        assert!(
            text.contains(&cut.display().to_string()) && text.contains("truncated"),
            "{percent} %: {text}"
        );
    }
    let whole = dir.path().join("libwhole.so");
    std::fs::write(&whole, &bytes).unwrap();
    trex_plugin_api::load(&whole).expect("the same bytes, whole, load");
}

/// `dlopen` on a FIFO blocks in `open` forever; anything but a regular file is refused by name.
#[test]
fn a_fifo_or_directory_is_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("libfifo.so");
    let made = Command::new("mkfifo").arg(&fifo).status().expect("mkfifo");
    assert!(made.success());
    let error = trex_plugin_api::load(&fifo)
        .err()
        .expect("a FIFO is refused")
        .to_string();
    assert!(
        error.contains("libfifo.so") && error.contains("a FIFO"),
        "{error}"
    );
    let error = trex_plugin_api::load(dir.path())
        .err()
        .expect("a directory is refused")
        .to_string();
    assert!(error.contains("a directory"), "{error}");
}

#[test]
fn an_rlib_or_text_file_gets_a_hint() {
    let dir = tempfile::tempdir().unwrap();
    let rlib = dir.path().join("libtool.rlib");
    std::fs::write(
        &rlib,
        b"!<arch>\n/               0           0     0     0       8",
    )
    .unwrap();
    let error = trex_plugin_api::load(&rlib)
        .err()
        .expect("an archive is refused")
        .to_string();
    assert!(
        error.contains("not an ELF file") && error.contains("cdylib"),
        "{error}"
    );
}
