//! A plugin crate written outside the workspace, against plugin-api alone, dropped into a
//! registry directory: it must show up in `tools` and pass `check`.

mod common;

use common::*;
use std::process::Command;

/// Builds tests/external-plugin into `target/<target_dir>` with extra cargo arguments and
/// returns the library.
fn build_outside_plugin(target_dir: &str, extra: &[&str]) -> std::path::PathBuf {
    let crate_dir = workspace().join("tests/external-plugin");
    // Its own target dir: this test runs while the outer cargo holds the workspace's.
    let target = workspace().join("target").join(target_dir);
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let build = Command::new(cargo)
        .args(["build", "--quiet", "--manifest-path"])
        .arg(crate_dir.join("Cargo.toml"))
        .arg("--target-dir")
        .arg(&target)
        .args(extra)
        .status()
        .expect("run cargo");
    assert!(build.success(), "building the external plugin failed");
    target.join("debug/libnearest_point_tool.so")
}

#[test]
fn an_outside_plugin_is_listed_and_passes_check() {
    let library = build_outside_plugin("external-plugin", &[]);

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

/// The same plugin through `extract`: its named point is named in the world-frame answer and
/// in the registry the planner sees, and an object it cannot find is missing while the
/// others are answered (exit 2: an object asked for is not in the scene).
#[test]
fn an_outside_plugin_names_its_point_and_gives_a_partial_result() {
    let library = build_outside_plugin("external-plugin", &[]);
    let tmp = tempfile::tempdir().unwrap();
    let registry = tmp.path().join("registry.d");
    register(&registry, "nearest-point.toml", &library, "min_pixels = 40");
    let history = tmp.path().join("h.json");
    // The blocks without the blue one: a colour the tool reads, not in the scene.
    let frame = tmp.path().join("frame");
    let mut scene = trex_conformance::fixtures::Scene::blocks();
    scene.objects.retain(|o| o.name != "blue block");
    scene.render().write_dir(&frame).expect("write frame");

    let out = trex_host(&registry, &history, &["tools", "--json"]);
    let tools: serde_json::Value = serde_json::from_str(&stdout(&out)).expect("json");
    let entry = tools["tool_registry"]
        .as_array()
        .and_then(|t| t.iter().find(|t| t["tool_name"] == "NearestPointExtractor"))
        .unwrap_or_else(|| panic!("{tools}"));
    assert_eq!(entry["point_names"], serde_json::json!(["nearest"]));

    let extract = |objects: &str| {
        trex_host(
            &registry,
            &history,
            &[
                "extract",
                "--tool",
                "NearestPointExtractor",
                "--frame",
                frame.to_str().unwrap(),
                "--objects",
                objects,
                "--json",
            ],
        )
    };
    let both = extract("red block,green block");
    assert!(both.status.success(), "{}", stderr(&both));
    let both: serde_json::Value = serde_json::from_str(&stdout(&both)).expect("json");
    assert_eq!(
        both["objects"]["red block"]["names"],
        serde_json::json!(["nearest"])
    );

    let out = extract("red block,blue block,green block");
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    let partial: serde_json::Value = serde_json::from_str(&stdout(&out)).expect("json");
    for found in ["red block", "green block"] {
        assert_eq!(
            partial["objects"][found]["points"], both["objects"][found]["points"],
            "{found}: {partial}"
        );
    }
    assert!(partial["objects"].get("blue block").is_none(), "{partial}");
    let why = partial["missing"]["blue block"]
        .as_str()
        .unwrap_or_default();
    assert!(why.contains("blue pixels with depth"), "{partial}");
    assert!(
        stderr(&out).contains("NearestPointExtractor: not found (blue block)"),
        "{}",
        stderr(&out)
    );
}

/// The same plugin with `panic = "abort"` in its profile: loaded into the host, any panic in it
/// would kill the host, so the host refuses it at load and says what to do; in a worker process
/// of its own it is usable; the kit fails its panic guard without probing (which would abort).
#[test]
fn an_abort_build_is_refused_in_process_and_runs_isolated() {
    let library = build_outside_plugin(
        "external-plugin-abort",
        &["--config", "profile.dev.panic=\"abort\""],
    );
    let tmp = tempfile::tempdir().unwrap();
    let registry = tmp.path().join("registry.d");
    register(&registry, "nearest-point.toml", &library, "min_pixels = 40");
    let history = tmp.path().join("h.json");

    let out = trex_host(&registry, &history, &["tools"]);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("nearest-point.toml")
            && err.contains("panic = \"abort\"")
            && err.contains("isolation = \"process\""),
        "{err}"
    );
    assert!(!stdout(&out).contains("NearestPointExtractor"));

    let file = registry.join("nearest-point.toml");
    let text = std::fs::read_to_string(&file).unwrap();
    std::fs::write(&file, format!("isolation = \"process\"\n{text}")).unwrap();
    let frame = workspace().join("tests/fixtures/frames/blocks");
    let out = trex_host(
        &registry,
        &history,
        &[
            "extract",
            "--tool",
            "NearestPointExtractor",
            "--frame",
            frame.to_str().unwrap(),
            "--objects",
            "red block",
            "--json",
        ],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stdout(&out).contains("red block"), "{}", stdout(&out));

    let out = trex_host(&registry, &history, &["check", "NearestPointExtractor"]);
    let text = stdout(&out);
    assert_eq!(out.status.code(), Some(1), "{text}{}", stderr(&out));
    let guard = text
        .lines()
        .find(|l| l.contains("panic guard"))
        .unwrap_or_else(|| panic!("no panic guard line:\n{text}"));
    assert!(
        guard.contains("FAIL") && guard.contains("panic = \"abort\""),
        "{text}"
    );
    // Failed from the recorded strategy, not by probing (which would have killed the checker:
    // SIGABRT, and every later check not run).
    assert!(!text.contains("SIGABRT"), "{text}");
    for check in ["opens", "output", "timing"] {
        // "  PASS opens — …": the status, then the check's name.
        let status = text.lines().find_map(|l| {
            let mut words = l.split_whitespace();
            let status = words.next()?;
            (words.next() == Some(check)).then_some(status)
        });
        assert_eq!(status, Some("PASS"), "{check}: {text}");
    }
}
