//! Out-of-process plugins (`isolation = "process"`) with real worker processes and real
//! plugin libraries: a plugin that aborts, segfaults or hangs during a call fails that call
//! with an `internal` error naming the signal (or the timeout), the host goes on, and the next
//! call starts a new worker; a crash in `manifest()` only skips its registry file; an isolated
//! tool answers exactly what it answers in process.
//!
//! Needs the plugins built in the same profile:
//! `cargo build -p trex-center-point -p trex-test-misbehaving`.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use trex_conformance::fixtures::Scene;
use trex_host::isolation::WorkerCommand;
use trex_host::registry::{Isolation, RegistryOptions};
use trex_host::{Frame, Registry, RegistryError, ToolResult};
use trex_plugin_api::ErrorKind;

const BLOCKS: [&str; 3] = ["red block", "green block", "blue block"];

fn plugin(lib_name: &str) -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let profile = exe.parent().and_then(Path::parent).unwrap();
    let path = profile.join(format!("lib{lib_name}.so"));
    assert!(
        path.is_file(),
        "{} is missing: run `cargo build -p trex-center-point -p trex-test-misbehaving` first",
        path.display()
    );
    path
}

/// This crate's worker executable.
fn worker() -> WorkerCommand {
    WorkerCommand::new(env!("CARGO_BIN_EXE_trex-plugin-worker"))
}

fn isolated() -> RegistryOptions {
    RegistryOptions::default().worker(worker())
}

/// Writes a registry file: the library, extra top-level `keys`, and `[config]`.
fn register(dir: &Path, file: &str, library: &Path, keys: &str, config: &str) {
    let text = format!(
        "library = {:?}\n{keys}\n[config]\n{config}\n",
        library.display().to_string()
    );
    std::fs::write(dir.join(file), text).unwrap();
}

/// A registry of the misbehaving plugin with `fault` and CenterPointExtractor, both isolated.
fn faulty_registry(dir: &Path, fault: &str, keys: &str) -> Registry {
    register(
        dir,
        "misbehaving.toml",
        &plugin("trex_test_misbehaving"),
        &format!("isolation = \"process\"\n{keys}"),
        &format!("fault = {fault:?}"),
    );
    register(
        dir,
        "center-point.toml",
        &plugin("trex_center_point"),
        "isolation = \"process\"",
        "backend = \"color\"",
    );
    let registry = Registry::load_with(&[dir], &dir.join("history.json"), isolated()).unwrap();
    assert!(registry.problems.is_empty(), "{:?}", registry.problems);
    registry
}

/// The error of a call that must have failed as the plugin's fault; its text.
fn internal_error(result: Result<ToolResult, RegistryError>) -> String {
    let error = match result {
        Err(error) => error,
        Ok(_) => panic!("the call succeeded"),
    };
    match &error {
        RegistryError::Plugin { error: plugin, .. } => {
            assert_eq!(plugin.kind, ErrorKind::Internal, "{error}")
        }
        other => panic!("not a plugin error: {other}"),
    }
    error.to_string()
}

/// Children of this process that have died and not been reaped.
fn zombie_children() -> Vec<String> {
    let me = std::process::id().to_string();
    let mut zombies = Vec::new();
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
            continue;
        };
        // After the command's closing parenthesis: the state, then the parent's pid.
        let Some((_, rest)) = stat.rsplit_once(')') else {
            continue;
        };
        let fields: Vec<&str> = rest.split_whitespace().collect();
        if fields.first() == Some(&"Z") && fields.get(1) == Some(&me.as_str()) {
            zombies.push(stat);
        }
    }
    zombies
}

fn assert_no_zombies() {
    // Another test's worker may be between its death and its reaping for a moment, so one
    // look without a zombie within 3 s passes; a leaked worker stays a zombie and fails. The
    // verdict is on the look that ended the wait: a second look could catch another test's
    // worker in its moment (a full run once failed so, 1 s after the test began).
    let until = Instant::now() + Duration::from_secs(3);
    loop {
        let zombies = zombie_children();
        if zombies.is_empty() {
            return;
        }
        assert!(Instant::now() < until, "unreaped workers: {zombies:?}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_crash_during_a_call_is_an_internal_error_naming_the_signal_and_the_host_goes_on() {
    let frame = Scene::blocks().render();
    for (fault, signal) in [("abort", "SIGABRT"), ("segfault", "SIGSEGV")] {
        let dir = tempfile::tempdir().unwrap();
        let registry = faulty_registry(dir.path(), fault, "");
        assert_eq!(
            registry.get("MisbehavingPoints").unwrap().isolation,
            Isolation::Process
        );
        let crash =
            internal_error(registry.extract("MisbehavingPoints", &frame, &["red block"], ""));
        assert!(
            crash.starts_with("MisbehavingPoints: ") && crash.contains(signal),
            "{fault}: {crash}"
        );
        assert!(crash.contains("worker process"), "{crash}");

        // Another isolated tool is unaffected.
        let good = registry
            .extract("CenterPointExtractor", &frame, &["red block"], "")
            .unwrap_or_else(|e| panic!("after the {fault}: {e}"));
        assert!(good.camera.get("red block").is_some());

        // The crashed tool's next call runs in a new worker (which crashes the same way).
        let again =
            internal_error(registry.extract("MisbehavingPoints", &frame, &["red block"], ""));
        assert!(again.contains(signal), "{fault}, restarted: {again}");
        // Failed calls do not count as the tool's cost.
        let misbehaving = registry.get("MisbehavingPoints").unwrap();
        assert_eq!(registry.measured_calls(misbehaving), 0);
    }
    assert_no_zombies();
}

#[test]
fn a_hanging_call_is_killed_at_its_timeout() {
    let frame = Scene::blocks().render();
    let dir = tempfile::tempdir().unwrap();
    let registry = faulty_registry(dir.path(), "hang", "call_timeout_s = 1");
    let start = Instant::now();
    let hung = internal_error(registry.extract("MisbehavingPoints", &frame, &["red block"], ""));
    let waited = start.elapsed();
    assert!(
        hung.contains("within 1 s") && hung.contains("call_timeout_s"),
        "{hung}"
    );
    assert!(
        waited >= Duration::from_secs(1) && waited < Duration::from_secs(10),
        "{waited:?}"
    );
    registry
        .extract("CenterPointExtractor", &frame, &["red block"], "")
        .expect("the other tool still works");
    assert_no_zombies();
}

#[test]
fn a_crash_in_manifest_skips_only_its_registry_file() {
    let dir = tempfile::tempdir().unwrap();
    register(
        dir.path(),
        "misbehaving.toml",
        &plugin("trex_test_misbehaving"),
        "isolation = \"process\"",
        "",
    );
    register(
        dir.path(),
        "center-point.toml",
        &plugin("trex_center_point"),
        "isolation = \"process\"",
        "backend = \"color\"",
    );
    // The misbehaving plugin reads its manifest fault from the environment; only the
    // workers see it.
    let options =
        RegistryOptions::default().worker(worker().env("TREX_MISBEHAVE_MANIFEST", "segfault"));
    let registry =
        Registry::load_with(&[dir.path()], &dir.path().join("history.json"), options).unwrap();
    assert_eq!(registry.problems.len(), 1, "{:?}", registry.problems);
    let problem = registry.problems[0].to_string();
    let file = dir.path().join("misbehaving.toml").display().to_string();
    assert!(
        problem.starts_with(&file) && problem.contains("SIGSEGV") && problem.contains("manifest"),
        "{problem}"
    );
    let names: Vec<&str> = registry.tools.iter().map(|t| t.name()).collect();
    assert_eq!(names, ["CenterPointExtractor"]);
    assert_no_zombies();
}

/// One call of CenterPointExtractor on `objects`, in a registry isolated or not.
fn center_points(
    frame: &Frame,
    objects: &[&str],
    options: RegistryOptions,
    keys: &str,
) -> ToolResult {
    let dir = tempfile::tempdir().unwrap();
    register(
        dir.path(),
        "center-point.toml",
        &plugin("trex_center_point"),
        keys,
        "backend = \"color\"",
    );
    let registry =
        Registry::load_with(&[dir.path()], &dir.path().join("history.json"), options).unwrap();
    assert!(registry.problems.is_empty(), "{:?}", registry.problems);
    registry
        .extract("CenterPointExtractor", frame, objects, "")
        .unwrap()
}

#[test]
fn an_isolated_tool_answers_exactly_what_it_answers_in_process() {
    let frame = Scene::blocks().render();
    // The blocks, and a partial result: one block not in the scene.
    for objects in [&BLOCKS[..], &["red block", "purple block", "blue block"]] {
        let in_process = center_points(&frame, objects, RegistryOptions::default(), "");
        let by_file = center_points(&frame, objects, isolated(), "isolation = \"process\"");
        let forced = center_points(&frame, objects, isolated().isolate_all(true), "");
        for answer in [&by_file, &forced] {
            assert_eq!(answer.camera, in_process.camera);
        }
        let missing: Vec<&str> = in_process
            .camera
            .missing
            .iter()
            .map(|m| m.object.as_str())
            .collect();
        let expected: &[&str] = if objects.contains(&"purple block") {
            &["purple block"]
        } else {
            &[]
        };
        assert_eq!(missing, expected);
    }
}

#[test]
fn garbage_and_the_plugins_own_errors_cross_the_boundary_as_in_process() {
    let frame = Scene::blocks().render();
    let dir = tempfile::tempdir().unwrap();
    let registry = faulty_registry(dir.path(), "nan", "");
    match registry.extract("MisbehavingPoints", &frame, &["red block"], "") {
        Err(RegistryError::Garbage { problems, .. }) => assert!(
            problems.iter().any(|p| p.contains("non-finite")),
            "{problems:?}"
        ),
        Err(other) => panic!("not garbage: {other}"),
        Ok(_) => panic!("a NaN answer was accepted"),
    }
    // A `not found` stays one, object and all.
    let missing = registry
        .extract("CenterPointExtractor", &frame, &["purple block"], "")
        .err()
        .expect("no purple block");
    let RegistryError::Plugin { error, .. } = &missing else {
        panic!("{missing}")
    };
    assert_eq!(error.kind, ErrorKind::NotFound, "{missing}");
    assert_eq!(error.object(), Some("purple block"));
    // A partial result crosses whole: the blocks there are answered, the other is missing.
    let partial = registry
        .extract(
            "CenterPointExtractor",
            &frame,
            &["red block", "purple block"],
            "",
        )
        .expect("a partial result");
    assert!(partial.camera.get("red block").is_some());
    assert_eq!(
        partial.world.missing,
        [(
            "purple block".to_string(),
            "no purple pixels in the search region".to_string()
        )]
    );

    // A panic is caught by the plugin's guard inside the worker, which lives on.
    let dir = tempfile::tempdir().unwrap();
    let registry = faulty_registry(dir.path(), "panic", "");
    for _ in 0..2 {
        let panicked =
            internal_error(registry.extract("MisbehavingPoints", &frame, &["red block"], ""));
        assert!(panicked.contains("fault 'panic'"), "{panicked}");
        assert!(!panicked.contains("worker process"), "{panicked}");
    }
}
