//! An installation works from anywhere: `scripts/install.sh` puts the host, the plugins and
//! the registry under a prefix, and `PREFIX/bin/trex-host demo` run from an unrelated
//! directory, with no registry, cargo target or config around, finds everything it needs.

mod common;

use common::*;
use std::path::Path;
use std::process::Command;

fn installed_host(prefix: &Path, cwd: &Path, home: &Path, args: &[&str]) -> std::process::Output {
    Command::new(prefix.join("bin/trex-host"))
        .args(args)
        .current_dir(cwd)
        .env_remove("TREX_PLUGIN_PATH")
        .env_remove("CARGO_TARGET_DIR")
        .env_remove("TREX_VLM_URL")
        .env("HOME", home)
        .env("XDG_CONFIG_HOME", home.join(".config"))
        .env("XDG_STATE_HOME", home.join(".local/state"))
        .output()
        .expect("the installed trex-host runs")
}

#[test]
fn an_installed_host_runs_the_demo_from_any_directory() {
    let tmp = tempfile::tempdir().unwrap();
    let (prefix, cwd, home) = (
        tmp.path().join("prefix"),
        tmp.path().join("elsewhere"),
        tmp.path().join("home"),
    );
    std::fs::create_dir_all(&cwd).unwrap();
    let profile = profile_dir();
    let install = Command::new("bash")
        .arg(workspace().join("scripts/install.sh"))
        .arg("--profile")
        .arg(profile.file_name().unwrap())
        .arg(&prefix)
        .env("CARGO_TARGET_DIR", profile.parent().unwrap())
        .output()
        .unwrap();
    assert!(install.status.success(), "{}", stderr(&install));

    let tools = installed_host(&prefix, &cwd, &home, &["tools", "--json"]);
    assert!(tools.status.success(), "{}", stderr(&tools));
    assert!(!stderr(&tools).contains("skipped"), "{}", stderr(&tools));
    let listed = installed_host(&prefix, &cwd, &home, &["tools"]);
    let listed = stdout(&listed);
    let libraries: Vec<&str> = listed
        .lines()
        .filter_map(|l| l.trim().strip_prefix("library  "))
        .collect();
    assert!(libraries.len() >= 10, "{listed}");
    for library in &libraries {
        assert!(
            Path::new(library).starts_with(prefix.join("lib/trex")),
            "{library} is not the installed plugin"
        );
    }

    let demo = installed_host(&prefix, &cwd, &home, &["demo"]);
    assert!(
        demo.status.success(),
        "{}\n{}",
        stdout(&demo),
        stderr(&demo)
    );
    assert!(stdout(&demo).contains("SUCCESS"), "{}", stdout(&demo));
    assert!(cwd.join("trex-out/report.json").is_file());
    assert!(
        home.join(".local/state/trex").is_dir(),
        "the history goes to $XDG_STATE_HOME"
    );
}

#[test]
fn without_any_registry_the_host_says_where_it_looked() {
    let tmp = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_trex-host"))
        .arg("tools")
        .current_dir(tmp.path())
        .env_remove("TREX_PLUGIN_PATH")
        .env("HOME", tmp.path())
        .env("XDG_CONFIG_HOME", tmp.path().join(".config"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    let err = stderr(&out);
    assert!(
        err.contains("no registry directory")
            && err.contains("registry.d does not exist")
            && err.contains("--plugins"),
        "{err}"
    );
}

#[test]
fn the_plugin_path_variable_names_the_registry_directories() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    register(
        &a,
        "center-point.toml",
        &plugin("trex_center_point"),
        "backend = \"color\"",
    );
    register(&b, "sub-image.toml", &plugin("trex_sub_image"), "");
    let path = std::env::join_paths([&a, &tmp.path().join("missing"), &b]).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_trex-host"))
        .args(["--history", "h.json", "tools", "--json"])
        .current_dir(tmp.path())
        .env("TREX_PLUGIN_PATH", path)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let json: serde_json::Value = serde_json::from_str(&stdout(&out)).unwrap();
    let names: Vec<&str> = json["tool_registry"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|t| t["tool_name"].as_str())
        .collect();
    assert_eq!(names, ["CenterPointExtractor", "LocalSubImageExtractor"]);
}
