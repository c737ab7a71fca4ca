//! `trex-host new-plugin`: a crate of every kind that builds, passes its own conformance test
//! (in process and isolated) and `check` through its registry file, as written.

mod common;

use common::*;
use std::path::Path;
use std::process::Command;

const KINDS: [&str; 6] = [
    "points",
    "vectors",
    "pose",
    "sub_image",
    "state_machine",
    "order",
];

/// Runs cargo in `dir`, asserting it succeeds; returns what it wrote to stderr (warnings are
/// replayed there even when nothing is rebuilt).
fn cargo(dir: &Path, target: &Path, args: &[&str]) -> String {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .args(args)
        .current_dir(dir)
        .env("CARGO_TARGET_DIR", target)
        .output()
        .expect("run cargo");
    let text = stderr(&out);
    assert!(
        out.status.success(),
        "cargo {args:?} failed in {}: {text}",
        dir.display()
    );
    text
}

#[test]
fn a_new_plugin_of_every_kind_builds_and_passes_check_as_written() {
    let tmp = tempfile::tempdir().unwrap();
    // One target dir for the six crates (built one after another): the dependencies once.
    // Not the workspace's own: the outer cargo holds its lock while this test runs.
    let target = workspace().join("target/scaffold");
    for kind in KINDS {
        let name = format!("my-{}", kind.replace('_', "-"));
        let out = Command::new(env!("CARGO_BIN_EXE_trex-host"))
            .args(["new-plugin", &name, "--kind", kind, "--dir"])
            .arg(tmp.path())
            .output()
            .expect("run trex-host");
        assert!(out.status.success(), "{}", stderr(&out));
        let dir = tmp.path().join(&name);
        std::fs::copy(workspace().join("Cargo.lock"), dir.join("Cargo.lock")).unwrap();

        cargo(&dir, &target, &["fmt", "--check"]);
        // --offline with the workspace's lock: the same dependency versions, already fetched.
        // Its own test: the kit in process, and in a child that is the test binary itself.
        cargo(&dir, &target, &["test", "--quiet", "--offline"]);
        let built = cargo(&dir, &target, &["build", "--quiet", "--offline"]);
        assert!(!built.contains("warning"), "{kind}: {built}");

        let tool = trex_scaffold::camel_case(&name);
        let out = Command::new(env!("CARGO_BIN_EXE_trex-host"))
            .arg("--plugins")
            .arg(dir.join("registry.d"))
            .arg("--history")
            .arg(tmp.path().join("history.json"))
            .args(["check", &tool])
            .env("CARGO_TARGET_DIR", &target)
            .output()
            .expect("run trex-host");
        let text = stdout(&out);
        assert!(out.status.success(), "{kind}: {text}{}", stderr(&out));
        assert!(text.contains("1 passed, 0 failed"), "{kind}: {text}");
        assert!(text.contains(&format!("output {kind}")), "{kind}: {text}");
    }
}

#[test]
fn a_new_plugin_is_never_written_over_anything() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("mine");
    std::fs::create_dir(&dir).unwrap();
    std::fs::write(dir.join("notes.txt"), "keep me").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_trex-host"))
        .args(["new-plugin", "mine", "--kind", "points", "--dir"])
        .arg(tmp.path())
        .output()
        .expect("run trex-host");
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("not an empty directory"),
        "{}",
        stderr(&out)
    );
    assert_eq!(
        std::fs::read_to_string(dir.join("notes.txt")).unwrap(),
        "keep me"
    );
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
}
