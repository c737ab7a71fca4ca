//! What the kit reports: one result per check, plus timings.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// The name of the check a [`Report::crashed`] report fails when it is not known which check
/// the plugin process was running.
pub const PROCESS_CHECK: &str = "process";

/// A check's outcome; serialised in lower case (`"pass"`), displayed in upper case (`PASS`).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    /// The tool keeps this part of the contract.
    Pass,
    /// The tool breaks it; the reason says how. Any failure fails the report.
    Fail,
    /// The check does not apply to this tool, or could not run here (e.g. it needs a VLM).
    Skip,
}

impl fmt::Display for Status {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Status::Pass => "PASS",
            Status::Fail => "FAIL",
            Status::Skip => "SKIP",
        })
    }
}

/// The result of one check.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct CheckResult {
    /// The check's name: one of [`CHECK_NAMES`](crate::CHECK_NAMES), or
    /// [`PROCESS_CHECK`] when the checker process failed.
    pub name: String,
    /// Pass, fail or skip.
    pub status: Status,
    /// What was checked and, when it failed, exactly what was wrong.
    pub reason: String,
}

impl CheckResult {
    /// A result of check `name`.
    pub fn new(name: &str, status: Status, reason: impl Into<String>) -> Self {
        CheckResult {
            name: name.to_string(),
            status,
            reason: reason.into(),
        }
    }
}

/// Wall-clock time of the fixture request, measured by the kit over repeated calls (the
/// `timing` check).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct Timing {
    /// Calls timed.
    pub calls: usize,
    /// The median call, in seconds (nearest rank).
    pub p50_s: f64,
    /// The 95th-percentile call, in seconds (nearest rank).
    pub p95_s: f64,
}

/// The kit's verdict on one plugin library.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct Report {
    /// The manifest's name, or the library path if it did not load (or had no manifest).
    pub tool: String,
    /// The library file checked, as given.
    pub library: PathBuf,
    /// One result per check, in [`CHECK_NAMES`](crate::CHECK_NAMES) order, with a failed
    /// [`PROCESS_CHECK`] added when the checker process failed outside a check.
    pub checks: Vec<CheckResult>,
    /// The fixture request's timing; `None` when the `timing` check did not run or failed.
    pub timing: Option<Timing>,
}

impl Report {
    /// True when no check failed (skipped checks do not count against a tool).
    pub fn passed(&self) -> bool {
        !self.checks.iter().any(|c| c.status == Status::Fail)
    }

    /// The checks that failed.
    pub fn failures(&self) -> impl Iterator<Item = &CheckResult> {
        self.checks.iter().filter(|c| c.status == Status::Fail)
    }

    /// The result of the check named `name`.
    pub fn check(&self, name: &str) -> Option<&CheckResult> {
        self.checks.iter().find(|c| c.name == name)
    }

    /// One line per check (`PASS loads — …`), then the timings if there are any. Reasons
    /// that span lines (a crashed plugin's stderr) are folded onto one.
    ///
    /// # Errors
    /// The writer's error.
    pub fn write_text(&self, w: &mut impl Write) -> io::Result<()> {
        let verdict = if self.passed() { "passed" } else { "FAILED" };
        writeln!(w, "{} ({}): {verdict}", self.tool, self.library.display())?;
        for check in &self.checks {
            writeln!(
                w,
                "  {} {} — {}",
                check.status,
                check.name,
                one_line(&check.reason)
            )?;
        }
        if let Some(t) = &self.timing {
            writeln!(
                w,
                "  timing: {} calls, p50 {:.3} ms, p95 {:.3} ms",
                t.calls,
                t.p50_s * 1e3,
                t.p95_s * 1e3
            )?;
        }
        Ok(())
    }

    /// The report for a plugin whose checker process died, hung or printed no report, when it
    /// is not known which check it was running: one failed `process` check saying why.
    pub fn crashed(tool: &str, library: &Path, why: String) -> Report {
        Report {
            tool: tool.to_string(),
            library: library.to_path_buf(),
            checks: vec![CheckResult::new(PROCESS_CHECK, Status::Fail, why)],
            timing: None,
        }
    }
}

fn one_line(text: &str) -> String {
    text.lines()
        .map(str::trim_end)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join(" | ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_has_a_verdict_then_one_line_per_check_then_timing() {
        let report = Report {
            tool: "T".into(),
            library: "/x/libt.so".into(),
            checks: vec![
                CheckResult::new("loads", Status::Pass, "ok"),
                CheckResult::new("output", Status::Fail, "bad\nworse"),
                CheckResult::new("no depth", Status::Skip, "no depth input"),
            ],
            timing: Some(Timing {
                calls: 5,
                p50_s: 0.0012,
                p95_s: 0.002,
            }),
        };
        let mut out = Vec::new();
        report.write_text(&mut out).expect("write to a Vec");
        let text = String::from_utf8(out).expect("UTF-8");
        assert_eq!(
            text,
            "T (/x/libt.so): FAILED\n  PASS loads — ok\n  FAIL output — bad | worse\n  \
             SKIP no depth — no depth input\n  timing: 5 calls, p50 1.200 ms, p95 2.000 ms\n"
        );
        assert!(!report.passed());
    }

    #[test]
    fn json_round_trips_and_status_is_lowercase() {
        let report = Report::crashed("T", Path::new("/x/libt.so"), "killed by SIGSEGV".into());
        let json = serde_json::to_string(&report).expect("serialise");
        assert!(json.contains("\"status\":\"fail\""), "{json}");
        assert_eq!(
            serde_json::from_str::<Report>(&json).expect("deserialise"),
            report
        );
        assert!(!report.passed());
    }
}
