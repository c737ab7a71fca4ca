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
    target.join("debug/libdepth_extremes_tool.so")
}

/// The plugin built and registered in `dir/registry.d`; the registry and a history file.
fn registered(dir: &std::path::Path) -> (std::path::PathBuf, std::path::PathBuf) {
    let library = build_outside_plugin("external-plugin", &[]);
    let registry = dir.join("registry.d");
    register(
        &registry,
        "depth-extremes.toml",
        &library,
        "min_pixels = 40",
    );
    (registry, dir.join("h.json"))
}

/// `extract --json` of the plugin on `frame` for `objects` (comma-separated), with `extra` flags.
fn extract_json(
    registry: &std::path::Path,
    history: &std::path::Path,
    frame: &std::path::Path,
    objects: &str,
    extra: &[&str],
) -> std::process::Output {
    let frame = frame.to_str().unwrap();
    let mut args = vec![
        "extract",
        "--tool",
        "DepthExtremesExtractor",
        "--frame",
        frame,
    ];
    args.extend(["--objects", objects, "--json"]);
    args.extend_from_slice(extra);
    trex_host(registry, history, &args)
}

#[test]
fn an_outside_plugin_is_listed_and_passes_check() {
    let tmp = tempfile::tempdir().unwrap();
    let (registry, history) = registered(tmp.path());

    let out = trex_host(&registry, &history, &["tools", "--json"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stdout(&out).contains("\"DepthExtremesExtractor\""),
        "{}",
        stdout(&out)
    );

    let out = trex_host(&registry, &history, &["check", "DepthExtremesExtractor"]);
    println!("{}", stdout(&out));
    assert!(
        out.status.success(),
        "check failed:\n{}\n{}",
        stdout(&out),
        stderr(&out)
    );
    assert!(stdout(&out).contains("1 passed, 0 failed"));
}

/// The same plugin through `extract`: its points are named in the world-frame answer and
/// in the registry the planner sees, and an object it cannot find is missing while the
/// others are answered (exit 2: an object asked for is not in the scene).
#[test]
fn an_outside_plugin_names_its_points_and_gives_a_partial_result() {
    let tmp = tempfile::tempdir().unwrap();
    let (registry, history) = registered(tmp.path());
    // The blocks without the blue one: a colour the tool reads, not in the scene.
    let frame = tmp.path().join("frame");
    let mut scene = trex_conformance::fixtures::Scene::blocks();
    scene.objects.retain(|o| o.name != "blue block");
    scene.render().write_dir(&frame).expect("write frame");

    let out = trex_host(&registry, &history, &["tools", "--json"]);
    let tools: serde_json::Value = serde_json::from_str(&stdout(&out)).expect("json");
    let entry = tools["tool_registry"]
        .as_array()
        .and_then(|t| {
            t.iter()
                .find(|t| t["tool_name"] == "DepthExtremesExtractor")
        })
        .unwrap_or_else(|| panic!("{tools}"));
    assert_eq!(
        entry["point_names"],
        serde_json::json!(["nearest", "farthest"])
    );

    let extract = |objects: &str| extract_json(&registry, &history, &frame, objects, &[]);
    let both = extract("red block,green block");
    assert!(both.status.success(), "{}", stderr(&both));
    let both: serde_json::Value = serde_json::from_str(&stdout(&both)).expect("json");
    assert_eq!(
        both["objects"]["red block"]["names"],
        serde_json::json!(["nearest", "farthest"])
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
        stderr(&out).contains("DepthExtremesExtractor: not found (blue block)"),
        "{}",
        stderr(&out)
    );

    // A name twice is asked for once: still a plain not found.
    let out = extract("blue block,blue block");
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    let err = stderr(&out);
    assert!(
        err.contains("not found (blue block): 0 blue pixels with depth"),
        "{err}"
    );
    // Nothing there: one not found, with every object's reason.
    let mut scene = trex_conformance::fixtures::Scene::blocks();
    scene.objects.retain(|o| o.name == "red block");
    let only_red = tmp.path().join("only-red");
    scene.render().write_dir(&only_red).expect("write frame");
    let out = extract_json(
        &registry,
        &history,
        &only_red,
        "green block,blue block",
        &[],
    );
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    let err = stderr(&out);
    assert!(
        err.contains("not found (green block): 0 green pixels with depth (also not found: blue block: 0 blue pixels with depth)"),
        "{err}"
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
    register(
        &registry,
        "depth-extremes.toml",
        &library,
        "min_pixels = 40",
    );
    let history = tmp.path().join("h.json");

    let out = trex_host(&registry, &history, &["tools"]);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("depth-extremes.toml")
            && err.contains("panic = \"abort\"")
            && err.contains("isolation = \"process\""),
        "{err}"
    );
    assert!(!stdout(&out).contains("DepthExtremesExtractor"));

    let file = registry.join("depth-extremes.toml");
    let text = std::fs::read_to_string(&file).unwrap();
    std::fs::write(&file, format!("isolation = \"process\"\n{text}")).unwrap();
    let frame = workspace().join("tests/fixtures/frames/blocks");
    let out = extract_json(&registry, &history, &frame, "red block", &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stdout(&out).contains("red block"), "{}", stdout(&out));

    let out = trex_host(&registry, &history, &["check", "DepthExtremesExtractor"]);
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

/// Fine granularity on a min/max tool: the nearest and farthest surface points of each block,
/// found on its crop, are the ones found on the whole frame (every crop pixel's colour and
/// depth are one real pixel's: an edge pixel that looks like the block never carries the
/// table's depth, which would move the farthest point onto the table).
#[test]
fn a_min_max_tool_finds_the_same_extremes_on_a_crop() {
    let tmp = tempfile::tempdir().unwrap();
    let (registry, history) = registered(tmp.path());
    register(
        &registry,
        "sub-image.toml",
        &plugin("trex_sub_image"),
        "upsample = 4",
    );
    let frame = tmp.path().join("frame");
    blocks_frame(&frame);
    let extract = |granularity: &str| -> serde_json::Value {
        let objects = "red block,green block,blue block";
        let out = extract_json(
            &registry,
            &history,
            &frame,
            objects,
            &["--granularity", granularity],
        );
        assert!(out.status.success(), "{granularity}: {}", stderr(&out));
        serde_json::from_str(&stdout(&out)).expect("json")
    };
    let (coarse, fine) = (extract("coarse"), extract("fine"));
    assert_eq!(fine["granularity"], "fine");
    // The crops are enlarged (the case that could mix pixels): at least 2x the frame's fx.
    let camera: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(frame.join("camera.json")).unwrap()).unwrap();
    let full_fx = camera["fx"].as_f64().expect("fx");
    let crops = fine["crops"].as_array().expect("crops");
    assert_eq!(crops.len(), 3, "{fine}");
    for crop in crops {
        let fx = crop["intrinsics"]["fx"].as_f64().expect("fx");
        assert!(
            fx >= 2.0 * full_fx,
            "{crop} is not enlarged 2x (frame fx {full_fx})"
        );
    }
    let point = |result: &serde_json::Value, object: &str, i: usize| -> [f64; 3] {
        let p = &result["objects"][object]["points"][i];
        [0, 1, 2].map(|k| p[k].as_f64().unwrap_or_else(|| panic!("{result}")))
    };
    for object in ["red block", "green block", "blue block"] {
        for (i, name) in ["nearest", "farthest"].into_iter().enumerate() {
            let gap = distance(point(&coarse, object, i), point(&fine, object, i));
            println!("{object} {name}: fine is {:.2} mm from coarse", gap * 1e3);
            // The same real pixel, seen from within its footprint (~1.2 mm at 0.7 m).
            assert!(gap < 0.002, "{object} {name}: {gap} m\n{coarse}\n{fine}");
        }
    }
}
