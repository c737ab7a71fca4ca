//! A plugin crate written outside the workspace, against plugin-api alone, dropped into a
//! registry directory: it must show up in `tools` and pass `check`.

mod common;

use common::*;
use std::process::Command;

#[test]
fn an_outside_plugin_is_listed_and_passes_check() {
    let crate_dir = workspace().join("tests/external-plugin");
    // Its own target dir: this test runs while the outer cargo holds the workspace's.
    let target = workspace().join("target/external-plugin");
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let build = Command::new(cargo)
        .args(["build", "--quiet", "--manifest-path"])
        .arg(crate_dir.join("Cargo.toml"))
        .arg("--target-dir")
        .arg(&target)
        .status()
        .expect("run cargo");
    assert!(build.success(), "building the external plugin failed");
    let library = target.join("debug/libnearest_point_tool.so");

    let tmp = tempfile::tempdir().unwrap();
    let registry = tmp.path().join("registry.d");
    register(&registry, "nearest-point.toml", &library, "min_pixels = 40");
    let history = tmp.path().join("h.json");

    let out = trex_host(&registry, &history, &["tools", "--json"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stdout(&out).contains("\"NearestPointExtractor\""),
        "{}",
        stdout(&out)
    );

    let out = trex_host(&registry, &history, &["check", "NearestPointExtractor"]);
    println!("{}", stdout(&out));
    assert!(
        out.status.success(),
        "check failed:\n{}\n{}",
        stdout(&out),
        stderr(&out)
    );
    assert!(stdout(&out).contains("1 passed, 0 failed"));
}
