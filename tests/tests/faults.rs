//! The misbehaving plugin, one fault at a time, through the child process: each fault fails
//! the check it is about (and only the checks it must).

mod common;

use common::*;
use serde_json::json;
use trex_conformance::{CHECK_NAMES, Status, check_library, junit_xml};

#[test]
fn well_behaved_mode_passes_every_check() {
    let report = run_misbehaving(json!({}), None);
    let names: Vec<&str> = report.checks.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, CHECK_NAMES, "{}", text(&report));
    assert!(
        report.checks.iter().all(|c| c.status == Status::Pass),
        "{}",
        text(&report)
    );
    assert_eq!(report.tool, "MisbehavingPoints");
    let timing = report.timing.as_ref().expect("timed");
    assert_eq!(timing.calls, 5);
    assert!(
        timing.p50_s > 0.0 && timing.p50_s <= timing.p95_s,
        "{timing:?}"
    );
    // The library is built in this test's profile, and a debug build's times say they are.
    let timed = &report.check("timing").expect("timing checked").reason;
    assert_eq!(
        timed.contains("a debug build"),
        cfg!(debug_assertions),
        "{timed}"
    );
}

#[test]
fn in_process_gives_the_same_verdicts_as_the_child() {
    let library = misbehaving();
    // The manifest fault variable is read by the plugin in this process too.
    assert!(
        std::env::var_os("TREX_MISBEHAVE_MANIFEST").is_none(),
        "unset TREX_MISBEHAVE_MANIFEST to run the tests"
    );
    let here = check_library(&library, &json!({"fault": "nondeterministic"}));
    let there = run_fault("nondeterministic");
    let verdicts = |r: &trex_conformance::Report| {
        r.checks
            .iter()
            .map(|c| (c.name.clone(), c.status))
            .collect::<Vec<_>>()
    };
    assert_eq!(
        verdicts(&here),
        verdicts(&there),
        "{}\n{}",
        text(&here),
        text(&there)
    );
}

#[test]
fn panic_in_extract_is_an_internal_error_not_a_crash() {
    let report = run_fault("panic");
    assert_failed(&report, "output", "panicked");
    // The same panic answers the other requests that reach the plugin's code.
    assert_only_failed(&report, &["output", "absent object", "no depth"]);
}

#[test]
fn abort_is_reported_with_the_signal() {
    let report = run_fault("abort");
    assert_failed(&report, "output", "SIGABRT");
    assert_only_failed(&report, &["output"]);
    // What ran before the crash is kept; what did not run is skipped.
    assert_eq!(report.check("opens").map(|c| c.status), Some(Status::Pass));
    assert_eq!(report.check("timing").map(|c| c.status), Some(Status::Skip));
}

#[test]
fn segfault_is_reported_with_the_signal() {
    let report = run_fault("segfault");
    assert_failed(&report, "output", "SIGSEGV");
    assert_only_failed(&report, &["output"]);
}

#[test]
fn wrong_kind_fails_output() {
    let report = run_fault("wrong_kind");
    assert_failed(
        &report,
        "output",
        "is a pose answer but the tool declares points",
    );
    assert_failed(
        &report,
        "output",
        "does not match the manifest's output format",
    );
    assert_only_failed(&report, &["output"]);
}

#[test]
fn nan_points_fail_output_only() {
    let report = run_fault("nan");
    assert_failed(&report, "output", "non-finite");
    // NaN equals itself for the determinism check: one fault, one failure.
    assert_only_failed(&report, &["output"]);
}

#[test]
fn guessing_an_absent_object_fails() {
    let report = run_fault("guess");
    assert_failed(&report, "absent object", "answered with a guess");
    assert_failed(&report, "absent object", "purple unicorn");
    // It guesses without depth too.
    assert_only_failed(&report, &["absent object", "partial result", "no depth"]);
}

#[test]
fn a_not_found_that_names_no_object_fails_partial_result_only() {
    let report = run_fault("unnamed_not_found");
    assert_failed(&report, "partial result", "without naming 'purple unicorn'");
    // Alone, the absent object may be refused any way that says not found.
    assert_only_failed(&report, &["partial result"]);
}

#[test]
fn leaving_a_missing_object_out_without_a_word_fails() {
    let report = run_fault("drop_missing");
    assert_failed(&report, "absent object", "answered with nothing");
    assert_failed(
        &report,
        "partial result",
        "'purple unicorn' was asked for but is neither answered nor reported missing",
    );
    assert_only_failed(&report, &["absent object", "partial result", "no depth"]);
}

#[test]
fn reporting_an_object_missing_twice_fails() {
    let report = run_fault("missing_twice");
    assert_failed(
        &report,
        "absent object",
        "every object was reported missing, but 'purple unicorn' is reported missing twice",
    );
    assert_failed(&report, "partial result", "is reported missing twice");
    assert_only_failed(&report, &["absent object", "partial result", "no depth"]);
}

#[test]
fn nondeterminism_fails_deterministic() {
    let report = run_fault("nondeterministic");
    assert_failed(&report, "deterministic", "different answers");
    assert_only_failed(&report, &["deterministic"]);
}

#[test]
fn panic_in_open_fails_opens_and_skips_the_rest() {
    let report = run_fault("panic_open");
    assert_failed(&report, "opens", "panicked");
    assert_only_failed(&report, &["opens"]);
    assert_eq!(report.check("output").map(|c| c.status), Some(Status::Skip));
}

#[test]
fn manifest_faults_fail_manifest() {
    let cases = [
        ("unknown_input", "unknown input kind 'lidar'"),
        ("bad_format", "output format is not JSON"),
        ("empty_summary", "implementation summary is empty"),
        ("panic", "panicked"),
    ];
    for (fault, needle) in cases {
        let report = run_misbehaving(json!({}), Some(fault));
        assert_failed(&report, "manifest", needle);
        assert_eq!(failed(&report), ["manifest"], "{fault}:\n{}", text(&report));
    }
}

#[test]
fn junit_lists_every_check_and_marks_the_failures() {
    let reports = [
        run_misbehaving(json!({}), None),
        run_fault("wrong_kind"),
        run_fault("segfault"),
    ];
    let xml = junit_xml(&reports);
    assert_eq!(xml.matches("<testsuite ").count(), 3, "{xml}");
    assert_eq!(
        xml.matches("<testcase ").count(),
        3 * CHECK_NAMES.len(),
        "{xml}"
    );
    assert!(xml.contains("<failure message=\"the block fixture with objects [red block, green block]: &apos;red block&apos; is a pose"), "{xml}");
    assert!(xml.contains("SIGSEGV"), "{xml}");
    assert!(
        xml.contains(
            "<skipped message=\"not run: the checker process ended during &apos;output&apos;\"/>"
        ),
        "{xml}"
    );
    assert!(xml.contains("failures=\"2\""), "two failures in all: {xml}");
}

/// The isolation a crate outside the workspace can use: this test binary is the child.
#[test]
fn an_abort_is_a_failed_check_when_the_test_binary_is_its_own_child() {
    let report = trex_conformance::run_isolated_in_test(
        "an_abort_is_a_failed_check_when_the_test_binary_is_its_own_child",
        &misbehaving(),
        &json!({"fault": "abort"}),
        TIMEOUT,
    );
    assert_failed(&report, "output", "SIGABRT");
    assert_only_failed(&report, &["output"]);
}

#[test]
fn a_well_behaved_plugin_passes_when_the_test_binary_is_its_own_child() {
    let report = trex_conformance::run_isolated_in_test(
        "a_well_behaved_plugin_passes_when_the_test_binary_is_its_own_child",
        &misbehaving(),
        &json!({}),
        TIMEOUT,
    );
    assert!(report.passed(), "{}", text(&report));
    assert_eq!(report.checks.len(), CHECK_NAMES.len(), "{}", text(&report));
}

#[test]
fn a_test_name_that_runs_nothing_fails_instead_of_passing() {
    let report =
        trex_conformance::run_isolated_in_test("no_such_test", &misbehaving(), &json!({}), TIMEOUT);
    assert!(!report.passed(), "{}", text(&report));
    assert!(
        text(&report).contains("without a report"),
        "{}",
        text(&report)
    );
}
