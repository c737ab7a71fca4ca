//! Running the checks in a child process, so that a plugin that aborts, segfaults or hangs is
//! a reported failure instead of the end of the caller.
//!
//! The child ([`child_main`]) prints one line per finished check, prefixed
//! [`CHECK_PREFIX`], and finally the whole report as one JSON line prefixed
//! [`REPORT_PREFIX`]. The parent ([`run_isolated`]) reads them; if the child dies first, the
//! check it had not finished is the one that killed it.

use crate::checks::{CHECK_NAMES, check_library_with};
use crate::report::{CheckResult, PROCESS_CHECK, Report, Status};
use serde::Serialize;
use std::collections::VecDeque;
use std::ffi::OsStr;
use std::io::{self, BufRead, BufReader, Read, Write};
use std::os::unix::process::ExitStatusExt;
use std::path::Path;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc;
use std::thread;
use std::time::{Duration, Instant};

/// Prefixes the child's final report line.
pub const REPORT_PREFIX: &str = "TREX-CONFORMANCE-REPORT ";
/// Prefixes each finished check's line.
pub const CHECK_PREFIX: &str = "TREX-CONFORMANCE-CHECK ";

/// How many of the child's last stderr lines a crash report quotes.
const STDERR_TAIL_LINES: usize = 12;
/// A stderr line longer than this is cut (a plugin may log whole images).
const STDERR_LINE_MAX: usize = 400;
/// How long to wait for the pipes to close after the child ended (a grandchild may hold them).
const PIPE_GRACE: Duration = Duration::from_secs(2);

/// What the child process runs: checks the library, printing progress and then the report
/// on stdout. Returns the exit code: 0 if every check passed or was skipped, 1 if one
/// failed, 2 if `config_json` is not JSON or stdout is gone.
pub fn child_main(library: &Path, config_json: &str) -> i32 {
    let config = if config_json.trim().is_empty() {
        serde_json::Value::Object(Default::default())
    } else {
        match serde_json::from_str(config_json) {
            Ok(config) => config,
            Err(e) => {
                eprintln!("trex-conformance: the config is not JSON: {e}");
                return 2;
            }
        }
    };
    let mut stdout_ok = true;
    let report = check_library_with(library, &config, &mut |check| {
        stdout_ok &= emit(CHECK_PREFIX, check).is_ok();
    });
    if emit(REPORT_PREFIX, &report).is_err() || !stdout_ok {
        eprintln!("trex-conformance: cannot write the report to stdout");
        return 2;
    }
    if report.passed() { 0 } else { 1 }
}

/// Writes one prefixed JSON line and flushes it, so the parent has it even if the next check
/// kills the process.
fn emit(prefix: &str, value: &impl Serialize) -> io::Result<()> {
    let json = serde_json::to_string(value).map_err(io::Error::other)?;
    let mut out = io::stdout().lock();
    // The leading newline ends any partial line the plugin printed without one.
    writeln!(out, "\n{prefix}{json}")?;
    out.flush()
}

/// The command that runs the kit's child binary (`trex-conformance-child`, or a host binary
/// whose subcommand calls [`child_main`] — then add that subcommand's arguments first).
pub fn child_command(
    program: impl AsRef<OsStr>,
    library: &Path,
    config: &serde_json::Value,
) -> Command {
    let mut command = Command::new(program);
    command.arg(library).arg(config.to_string());
    command
}

/// Set in the child [`run_isolated_in_test`] starts: there the call checks and exits.
pub const TEST_CHILD_ENV: &str = "TREX_CONFORMANCE_TEST_CHILD";

/// [`run_isolated`] from a plugin's own `#[test]`, with no extra binary: the child is the
/// running test binary again, asked to run only the test `test` (which must be the test that
/// makes this call, named exactly). In that child this call checks `library` with `config`,
/// prints the protocol and exits the process; in the parent it starts the child and returns
/// the report. A wrong test name leaves the child with nothing to run: the report then fails,
/// saying the child exited without a report.
pub fn run_isolated_in_test(
    test: &str,
    library: &Path,
    config: &serde_json::Value,
    timeout: Duration,
) -> Report {
    if std::env::var_os(TEST_CHILD_ENV).is_some() {
        std::process::exit(child_main(library, &config.to_string()));
    }
    let tool = library.file_stem().map_or_else(
        || library.display().to_string(),
        |s| s.to_string_lossy().into_owned(),
    );
    let exe = match std::env::current_exe() {
        Ok(exe) => exe,
        Err(e) => {
            return Report::crashed(&tool, library, format!("cannot find this test binary: {e}"));
        }
    };
    let mut command = Command::new(exe);
    // --nocapture: the protocol goes to the real stdout, which the parent reads.
    command
        // --include-ignored: the calling test may be #[ignore]d and run with --ignored.
        .args([
            test,
            "--exact",
            "--include-ignored",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(TEST_CHILD_ENV, "1");
    run_isolated(command, &tool, library, timeout)
}

/// Runs `command` (which must end up calling [`child_main`]) and returns the report it
/// prints. If the child dies by a signal, outlives `timeout` (it is then killed), or exits
/// without a report, the result is a failed report that says so, names the check that was
/// running, and quotes the last lines of the child's stderr.
pub fn run_isolated(mut command: Command, tool: &str, library: &Path, timeout: Duration) -> Report {
    command
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let mut child = match command.spawn() {
        Ok(child) => child,
        Err(e) => {
            let why = format!(
                "cannot start the checker process {:?}: {e}",
                command.get_program()
            );
            return Report::crashed(tool, library, why);
        }
    };
    let stdout = collect(child.stdout.take(), read_protocol);
    let stderr = collect(child.stderr.take(), read_tail);
    let ending = wait(&mut child, timeout);
    let protocol = stdout.recv_timeout(PIPE_GRACE).unwrap_or_default();
    let tail = stderr.recv_timeout(PIPE_GRACE).unwrap_or_default();
    interpret(ending, protocol, &tail, tool, library)
}

/// Reads a pipe on its own thread (so neither pipe can fill up and block the child).
fn collect<R, T>(pipe: Option<R>, read: fn(R) -> T) -> mpsc::Receiver<T>
where
    R: Read + Send + 'static,
    T: Send + 'static,
{
    let (tx, rx) = mpsc::channel();
    if let Some(pipe) = pipe {
        thread::spawn(move || {
            // The receiver may have given up waiting; nothing is lost by ignoring that.
            let _ = tx.send(read(pipe));
        });
    }
    rx
}

/// The protocol lines of the child's stdout; everything else there is the plugin's.
#[derive(Default)]
struct Protocol {
    checks: Vec<CheckResult>,
    report: Option<Report>,
    /// Lines that had a prefix but did not parse.
    garbled: usize,
}

fn read_protocol(pipe: impl Read) -> Protocol {
    let mut protocol = Protocol::default();
    for line in lines(pipe) {
        if let Some(json) = after(&line, REPORT_PREFIX) {
            match serde_json::from_str(json) {
                Ok(report) => protocol.report = Some(report),
                Err(_) => protocol.garbled += 1,
            }
        } else if let Some(json) = after(&line, CHECK_PREFIX) {
            match serde_json::from_str(json) {
                Ok(check) => protocol.checks.push(check),
                Err(_) => protocol.garbled += 1,
            }
        }
    }
    protocol
}

fn after<'a>(line: &'a str, prefix: &str) -> Option<&'a str> {
    line.find(prefix).map(|i| &line[i + prefix.len()..])
}

/// The last lines of the child's stderr, each cut to a sane length.
fn read_tail(pipe: impl Read) -> Vec<String> {
    let mut tail = VecDeque::with_capacity(STDERR_TAIL_LINES);
    for line in lines(pipe) {
        let line = line.trim_end();
        if line.is_empty() {
            continue;
        }
        if tail.len() == STDERR_TAIL_LINES {
            tail.pop_front();
        }
        let cut = line
            .char_indices()
            .nth(STDERR_LINE_MAX)
            .map_or(line.len(), |(i, _)| i);
        tail.push_back(line[..cut].to_string());
    }
    tail.into()
}

/// Lines of a pipe, lossily decoded: a plugin may print anything.
fn lines(pipe: impl Read) -> impl Iterator<Item = String> {
    let mut reader = BufReader::new(pipe);
    std::iter::from_fn(move || {
        let mut buf = Vec::new();
        match reader.read_until(b'\n', &mut buf) {
            Ok(0) | Err(_) => None,
            Ok(_) => Some(String::from_utf8_lossy(&buf).into_owned()),
        }
    })
}

/// How the child ended.
enum Ending {
    Exited(ExitStatus),
    TimedOut(Duration),
    /// Waiting for it failed; it has been killed.
    Lost(io::Error),
}

fn wait(child: &mut Child, timeout: Duration) -> Ending {
    let start = Instant::now();
    loop {
        match child.try_wait() {
            Ok(Some(status)) => return Ending::Exited(status),
            Ok(None) if start.elapsed() >= timeout => {
                kill(child);
                return Ending::TimedOut(timeout);
            }
            Ok(None) => thread::sleep(Duration::from_millis(10)),
            Err(e) => {
                kill(child);
                return Ending::Lost(e);
            }
        }
    }
}

fn kill(child: &mut Child) {
    // Either may fail only because the child is already gone, which is what we want.
    let _ = child.kill();
    let _ = child.wait();
}

fn interpret(
    ending: Ending,
    protocol: Protocol,
    tail: &[String],
    tool: &str,
    library: &Path,
) -> Report {
    let with_stderr = |why: String| match tail.is_empty() {
        true => why,
        false => format!("{why}; last lines of its stderr:\n{}", tail.join("\n")),
    };
    match (ending, protocol.report) {
        (Ending::Exited(status), Some(mut report)) => {
            // A report followed by a crash (say, in a destructor at exit) is still a bug.
            if let Some(signal) = status.signal() {
                let why = format!(
                    "printed its report, then was killed by {}",
                    signal_name(signal)
                );
                report.checks.push(CheckResult::new(
                    PROCESS_CHECK,
                    Status::Fail,
                    with_stderr(why),
                ));
            }
            report
        }
        (Ending::Exited(status), None) => {
            let why = match status.signal() {
                Some(signal) => format!(
                    "the plugin process was killed by {}{}",
                    signal_name(signal),
                    if status.core_dumped() {
                        " (core dumped)"
                    } else {
                        ""
                    }
                ),
                None => format!("the checker process exited with {status} without a report"),
            };
            let why = if protocol.garbled > 0 {
                format!(
                    "{why} (and printed {} garbled report lines)",
                    protocol.garbled
                )
            } else {
                why
            };
            crashed_during(
                tool,
                library,
                protocol.checks,
                status.signal().is_some(),
                with_stderr(why),
            )
        }
        (Ending::TimedOut(limit), _) => {
            let why = format!(
                "the plugin process did not finish within {:.1} s and was killed",
                limit.as_secs_f64()
            );
            crashed_during(tool, library, protocol.checks, true, with_stderr(why))
        }
        (Ending::Lost(e), _) => Report::crashed(
            tool,
            library,
            with_stderr(format!("cannot wait for the checker process: {e}")),
        ),
    }
}

/// The report of a child that died: the checks it finished, a failure for the one it was
/// running, and the rest skipped. `died_in_check` is false when the process may have failed
/// for a reason of its own (a plain exit without a report before any check finished, e.g. a
/// usage error), and then no check is blamed.
fn crashed_during(
    tool: &str,
    library: &Path,
    finished: Vec<CheckResult>,
    died_in_check: bool,
    why: String,
) -> Report {
    let running = CHECK_NAMES
        .iter()
        .find(|name| !finished.iter().any(|c| c.name == **name));
    let Some(&running) = running.filter(|_| died_in_check || !finished.is_empty()) else {
        let mut report = Report::crashed(tool, library, why);
        report.checks.splice(0..0, finished);
        return report;
    };
    let hint = match running {
        "panic guard" => " (a plugin built with panic = \"abort\" dies here)",
        _ => "",
    };
    let mut checks = finished;
    checks.push(CheckResult::new(
        running,
        Status::Fail,
        format!("{why}{hint}"),
    ));
    let unrun: Vec<&str> = CHECK_NAMES
        .into_iter()
        .filter(|n| !checks.iter().any(|c| c.name == *n))
        .collect();
    for name in unrun {
        checks.push(CheckResult::new(
            name,
            Status::Skip,
            format!("not run: the checker process ended during '{running}'"),
        ));
    }
    Report {
        tool: tool.to_string(),
        library: library.to_path_buf(),
        checks,
        timing: None,
    }
}

/// A signal's name and what it usually means.
fn signal_name(signal: i32) -> String {
    let name = match signal {
        1 => "SIGHUP",
        2 => "SIGINT",
        3 => "SIGQUIT",
        4 => "SIGILL (illegal instruction)",
        5 => "SIGTRAP (trap)",
        6 => "SIGABRT (abort)",
        7 => "SIGBUS (bus error)",
        8 => "SIGFPE (arithmetic exception)",
        9 => "SIGKILL",
        11 => "SIGSEGV (segmentation fault)",
        13 => "SIGPIPE",
        15 => "SIGTERM",
        other => return format!("signal {other}"),
    };
    format!("signal {signal}, {name}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn protocol_lines_are_found_after_plugin_output() {
        let check =
            serde_json::to_string(&CheckResult::new("loads", Status::Pass, "ok")).expect("json");
        let text = format!("plugin says hi{CHECK_PREFIX}{check}\nnoise\n{CHECK_PREFIX}{{broken\n");
        let protocol = read_protocol(text.as_bytes());
        assert_eq!(protocol.checks.len(), 1);
        assert_eq!(protocol.garbled, 1);
        assert!(protocol.report.is_none());
    }

    #[test]
    fn the_unfinished_check_is_blamed() {
        let finished = vec![
            CheckResult::new("loads", Status::Pass, "ok"),
            CheckResult::new("manifest", Status::Pass, "ok"),
        ];
        let report = crashed_during(
            "T",
            Path::new("/x.so"),
            finished,
            true,
            "killed by signal 6, SIGABRT".into(),
        );
        assert_eq!(report.checks.len(), CHECK_NAMES.len());
        let blamed = report.check("panic guard").expect("panic guard");
        assert_eq!(blamed.status, Status::Fail);
        assert!(
            blamed.reason.contains("SIGABRT") && blamed.reason.contains("panic = \"abort\""),
            "{}",
            blamed.reason
        );
        assert_eq!(report.check("timing").map(|c| c.status), Some(Status::Skip));
    }

    #[test]
    fn a_plain_exit_before_any_check_blames_no_check() {
        let report = crashed_during(
            "T",
            Path::new("/x.so"),
            Vec::new(),
            false,
            "exited with 2".into(),
        );
        assert_eq!(report.checks.len(), 1);
        assert_eq!(report.checks[0].name, PROCESS_CHECK);
    }

    #[test]
    fn stderr_tail_keeps_the_last_lines() {
        let text: String = (0..30).map(|i| format!("line {i}\n")).collect();
        let tail = read_tail(text.as_bytes());
        assert_eq!(tail.len(), STDERR_TAIL_LINES);
        assert_eq!(tail.last().map(String::as_str), Some("line 29"));
    }
}
