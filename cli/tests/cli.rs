//! `trex-host` end to end: the registry, extraction, history and error reporting, through the
//! real binary and real plugins.

mod common;

use common::*;
use serde_json::Value;
use std::fs;

const BLOCKS: [&str; 3] = ["red block", "green block", "blue block"];

#[test]
fn tools_json_is_the_papers_registry_format() {
    let tmp = tempfile::tempdir().unwrap();
    let out = trex_host(
        &workspace().join("registry.d"),
        &tmp.path().join("h.json"),
        &["tools", "--json"],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let json: Value = serde_json::from_str(&stdout(&out)).unwrap();
    let tools = json["tool_registry"]
        .as_array()
        .expect("tool_registry array");
    let center = tools
        .iter()
        .find(|t| t["tool_name"] == "CenterPointExtractor")
        .expect("CenterPointExtractor");
    let mut keys: Vec<&str> = center
        .as_object()
        .unwrap()
        .keys()
        .map(String::as_str)
        .collect();
    keys.sort();
    assert_eq!(
        keys,
        [
            "avg_historical_exec_time_s",
            "implementation_summary",
            "input",
            "output",
            "output_format",
            "tool_name"
        ]
    );
    assert_eq!(
        center["input"],
        serde_json::json!(["rgb_image", "depth_image", "object_list"])
    );
    assert_eq!(
        center["output_format"],
        serde_json::json!([{"x": "float", "y": "float", "z": "float"}, "..."])
    );
    assert!(
        center["avg_historical_exec_time_s"].as_f64().is_some(),
        "the prior is shown before any call"
    );
}

#[test]
fn extract_finds_the_blocks_and_history_keeps_the_measured_mean() {
    let tmp = tempfile::tempdir().unwrap();
    let frame = tmp.path().join("frame");
    let scene = blocks_frame(&frame);
    let registry = tmp.path().join("registry.d");
    register(
        &registry,
        "center-point.toml",
        &plugin("trex_center_point"),
        "backend = \"color\"",
    );
    let history = tmp.path().join("state/history.json");

    let mut elapsed = Vec::new();
    for _ in 0..3 {
        let out = trex_host(
            &registry,
            &history,
            &[
                "extract",
                "--tool",
                "CenterPointExtractor",
                "--frame",
                frame.to_str().unwrap(),
                "--objects",
                &BLOCKS.join(","),
                "--json",
            ],
        );
        assert!(out.status.success(), "{}", stderr(&out));
        let json: Value = serde_json::from_str(&stdout(&out)).unwrap();
        assert_eq!(json["tool"], "CenterPointExtractor");
        for name in BLOCKS {
            let p = &json["objects"][name]["points"][0];
            let p = [
                p[0].as_f64().unwrap(),
                p[1].as_f64().unwrap(),
                p[2].as_f64().unwrap(),
            ];
            let truth: [f64; 3] = scene.truth_top_center(name).unwrap().into();
            let error = distance(p, truth);
            println!(
                "{name}: world {p:?}, top-face centre {truth:?}, error {:.1} mm",
                error * 1e3
            );
            assert!(error < 0.02, "{name} is {error} m from its top-face centre");
        }
        elapsed.push(json["elapsed_s"].as_f64().unwrap());
    }
    // A new process sees the running mean of exactly those calls.
    let out = trex_host(&registry, &history, &["tools", "--json"]);
    let json: Value = serde_json::from_str(&stdout(&out)).unwrap();
    let avg = json["tool_registry"][0]["avg_historical_exec_time_s"]
        .as_f64()
        .unwrap();
    let mean = elapsed.iter().sum::<f64>() / 3.0;
    assert!(
        (avg - mean).abs() < 1e-9,
        "history mean {avg} != measured mean {mean}"
    );
}

#[test]
fn bad_registry_entries_are_reported_and_the_rest_still_works() {
    let tmp = tempfile::tempdir().unwrap();
    let registry = tmp.path().join("registry.d");
    let center = plugin("trex_center_point");
    register(&registry, "a-center-point.toml", &center, "");
    register(&registry, "b-duplicate.toml", &center, "");
    register(
        &registry,
        "c-foreign.toml",
        &plugin("trex_test_not_a_plugin"),
        "",
    );
    register(
        &registry,
        "d-wrong-abi.toml",
        &plugin("trex_test_wrong_abi"),
        "",
    );
    fs::write(
        registry.join("e-missing.toml"),
        "library = \"libtrex_not_built_yet.so\"\n",
    )
    .unwrap();
    fs::write(
        registry.join("f-syntax.toml"),
        "library = \"x.so\"\n\n[config\nk = 1\n",
    )
    .unwrap();
    fs::write(
        registry.join("g-unknown-key.toml"),
        "library = \"x.so\"\nlibary = \"y\"\n",
    )
    .unwrap();
    fs::write(
        registry.join("h-not-elf.toml"),
        "library = \"garbage.so\"\n",
    )
    .unwrap();
    fs::write(registry.join("garbage.so"), "this is not a shared library").unwrap();
    // Cut short, as when the host starts while cargo rewrites a plugin: this used to kill
    // every command with SIGBUS inside dlopen.
    let bytes = fs::read(&center).unwrap();
    let truncated = registry.join("libtruncated.so");
    fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    register(&registry, "i-truncated.toml", &truncated, "");
    // A FIFO used to block every command in dlopen's open.
    let fifo = registry.join("libfifo.so");
    assert!(
        std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success()
    );
    register(&registry, "j-fifo.toml", &fifo, "");
    // A typo in what `check` reads is refused at load, not only when `check` runs.
    fs::write(
        registry.join("m-conformance-typo.toml"),
        format!(
            "library = {:?}\n[conformance]\nobjectz = [\"red block\"]\n",
            center.display().to_string()
        ),
    )
    .unwrap();
    // A crate built without crate-type = ["cdylib"]: its .rlib where the .so would be.
    fs::write(registry.join("libtrex_rlib_only.rlib"), "!<arch>\n").unwrap();
    fs::write(
        registry.join("n-rlib-only.toml"),
        "library = \"libtrex_rlib_only.so\"\n",
    )
    .unwrap();
    // Skipped without a word before: a symlink loop and a dangling link.
    std::os::unix::fs::symlink(registry.join("k-loop.toml"), registry.join("k-loop.toml")).unwrap();
    std::os::unix::fs::symlink(
        tmp.path().join("gone.toml"),
        registry.join("l-dangling.toml"),
    )
    .unwrap();
    fs::write(registry.join("notes.txt"), "ignored: not a .toml").unwrap();

    let out = trex_host(&registry, &tmp.path().join("h.json"), &["tools", "--json"]);
    // What loaded is listed; the skipped files make it bad input.
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    let json: Value = serde_json::from_str(&stdout(&out)).unwrap();
    let names: Vec<&str> = json["tool_registry"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["tool_name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["CenterPointExtractor"]);
    let err = stderr(&out);
    println!("{err}");
    let expect = [
        ("b-duplicate.toml", "already registered by"),
        ("c-foreign.toml", "is not a trex plugin"),
        ("d-wrong-abi.toml", "incompatible"),
        (
            "e-missing.toml",
            "cargo build --release -p trex-not-built-yet",
        ),
        ("f-syntax.toml:3", ""),
        ("g-unknown-key.toml", "libary"),
        ("h-not-elf.toml", "cannot be opened as a shared library"),
        ("i-truncated.toml", "the library is truncated"),
        ("j-fifo.toml", "is not a regular file (a FIFO)"),
        ("k-loop.toml", "cannot read"),
        ("l-dangling.toml", "cannot read"),
        (
            "m-conformance-typo.toml",
            "[conformance].objectz is not a kit option",
        ),
        (
            "n-rlib-only.toml",
            "add `crate-type = [\"cdylib\", \"rlib\"]`",
        ),
    ];
    for (file, phrase) in expect {
        let line = err
            .lines()
            .find(|l| l.contains(file))
            .unwrap_or_else(|| panic!("no report for {file} in:\n{err}"));
        assert!(
            line.contains(phrase),
            "{file}: expected '{phrase}' in: {line}"
        );
    }

    // `check` lists every skipped file once, by its path, and counts them apart from the
    // plugins it checked.
    let out = trex_host(&registry, &tmp.path().join("h.json"), &["check"]);
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    let text = stdout(&out);
    for (file, _) in expect {
        let path = registry.join(file.split(':').next().unwrap());
        let mentions = text.matches(path.to_str().unwrap()).count();
        assert_eq!(mentions, 1, "{file} mentioned {mentions} times in:\n{text}");
        assert!(
            text.lines()
                .any(|l| l.starts_with(&format!("skipped {}", path.display()))),
            "{file}: no 'skipped' line in:\n{text}"
        );
    }
    assert!(
        text.contains(&format!(
            "1 passed, 0 failed, {} registry files skipped",
            expect.len()
        )),
        "{text}"
    );
}

#[test]
fn check_reports_a_crashing_plugin_and_still_checks_the_others() {
    let tmp = tempfile::tempdir().unwrap();
    let registry = tmp.path().join("registry.d");
    register(
        &registry,
        "a-abort.toml",
        &plugin("trex_test_misbehaving"),
        "fault = \"abort\"",
    );
    register(
        &registry,
        "b-center-point.toml",
        &plugin("trex_center_point"),
        "",
    );
    let junit = tmp.path().join("junit.xml");
    let out = trex_host(
        &registry,
        &tmp.path().join("h.json"),
        &["check", "--junit", junit.to_str().unwrap()],
    );
    let text = stdout(&out);
    println!("{text}\n{}", stderr(&out));
    assert_eq!(out.status.code(), Some(1), "a failed check exits 1");
    assert!(text.contains("SIGABRT"), "the abort is named:\n{text}");
    assert!(
        text.contains("PASS"),
        "CenterPointExtractor was still checked:\n{text}"
    );
    assert!(text.contains("1 passed, 1 failed"), "{text}");
    let xml = fs::read_to_string(&junit).unwrap();
    assert!(xml.contains("<failure"), "{xml}");
}

#[test]
fn a_corrupt_history_is_set_aside_and_reported() {
    let tmp = tempfile::tempdir().unwrap();
    let history = tmp.path().join("history.json");
    fs::write(&history, "{\"version\": 1, \"tools\": {\"X\": ").unwrap();
    let out = trex_host(&workspace().join("registry.d"), &history, &["tools"]);
    assert!(out.status.success());
    assert!(stderr(&out).contains("unreadable"), "{}", stderr(&out));
    let aside = fs::read_dir(tmp.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .find(|e| e.file_name().to_string_lossy().contains(".corrupt-"));
    assert!(aside.is_some(), "the corrupt file is kept");
}

#[test]
fn bad_frames_and_bad_requests_are_clear_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let registry = tmp.path().join("registry.d");
    register(
        &registry,
        "center-point.toml",
        &plugin("trex_center_point"),
        "",
    );
    let history = tmp.path().join("h.json");
    let good = tmp.path().join("good");
    blocks_frame(&good);

    let run = |frame: &std::path::Path, tool: &str, objects: &str| {
        trex_host(
            &registry,
            &history,
            &[
                "extract",
                "--tool",
                tool,
                "--frame",
                frame.to_str().unwrap(),
                "--objects",
                objects,
                "--json",
            ],
        )
    };
    let broken = |name: &str, change: &dyn Fn(&std::path::Path)| {
        let dir = tmp.path().join(name);
        blocks_frame(&dir);
        change(&dir);
        dir
    };
    let cases: Vec<(std::path::PathBuf, &str)> = vec![
        (
            broken("no-camera", &|d| {
                fs::remove_file(d.join("camera.json")).unwrap()
            }),
            "camera.json: missing",
        ),
        (
            broken("small-depth", &|d| {
                image::ImageBuffer::<image::Luma<u16>, _>::new(32, 24)
                    .save(d.join("depth.png"))
                    .unwrap()
            }),
            "depth.png: is 32x24 but rgb.png is 640x480",
        ),
        (
            broken("8-bit-depth", &|d| {
                image::GrayImage::new(640, 480)
                    .save(d.join("depth.png"))
                    .unwrap()
            }),
            "must be 16-bit single channel",
        ),
        (
            broken("skewed-pose", &|d| {
                let path = d.join("camera.json");
                let mut camera: Value =
                    serde_json::from_str(&fs::read_to_string(&path).unwrap()).unwrap();
                camera["world_from_camera"][0][1] = serde_json::json!(0.5);
                fs::write(&path, camera.to_string()).unwrap();
            }),
            "world_from_camera",
        ),
    ];
    for (dir, phrase) in cases {
        let out = run(&dir, "CenterPointExtractor", "red block");
        assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
        assert!(
            stderr(&out).contains(phrase),
            "expected '{phrase}' in: {}",
            stderr(&out)
        );
    }

    let out = run(&good, "NoSuchTool", "red block");
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains(
            "no tool named 'NoSuchTool' in the registry (registered: CenterPointExtractor)"
        ),
        "{}",
        stderr(&out)
    );

    let out = run(&good, "CenterPointExtractor", "purple block");
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("not found (purple block)"),
        "{}",
        stderr(&out)
    );
}

#[test]
fn a_plugin_that_panics_or_answers_garbage_is_an_error_naming_it() {
    let tmp = tempfile::tempdir().unwrap();
    let frame = tmp.path().join("frame");
    blocks_frame(&frame);
    for (fault, phrase) in [
        ("panic", "MisbehavingPoints: internal: plugin panicked"),
        (
            "nan",
            "MisbehavingPoints returned an unusable result: 'red block': a point has non-finite coordinates",
        ),
        (
            "wrong_kind",
            "MisbehavingPoints returned an unusable result: 'red block' is a pose answer but the tool declares points",
        ),
    ] {
        let registry = tmp.path().join(fault);
        register(
            &registry,
            "misbehaving.toml",
            &plugin("trex_test_misbehaving"),
            &format!("fault = {fault:?}"),
        );
        let out = trex_host(
            &registry,
            &tmp.path().join("h.json"),
            &[
                "extract",
                "--tool",
                "MisbehavingPoints",
                "--frame",
                frame.to_str().unwrap(),
                "--objects",
                "red block",
                "--json",
            ],
        );
        assert_eq!(out.status.code(), Some(1), "{fault}: {}", stderr(&out));
        assert!(
            stderr(&out).contains(phrase),
            "{fault}: expected '{phrase}' in: {}",
            stderr(&out)
        );
    }
}

#[test]
fn registry_paths_are_relative_to_the_registry_file_not_the_working_directory() {
    // registry.d/se3-pose.toml names its models `models/…`: from a working
    // directory elsewhere, the plugin still finds them beside the registry file.
    let tmp = tempfile::tempdir().unwrap();
    let frame = tmp.path().join("frame");
    let scene = blocks_frame(&frame);
    let run = |args: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_trex-host"))
            .current_dir(tmp.path())
            .arg("--plugins")
            .arg(workspace().join("registry.d"))
            .arg("--history")
            .arg(tmp.path().join("h.json"))
            .args(args)
            .output()
            .expect("run trex-host")
    };
    let out = run(&[
        "extract",
        "--tool",
        "SE3PoseEstimator",
        "--frame",
        frame.to_str().unwrap(),
        "--objects",
        "red block",
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let json: Value = serde_json::from_str(&stdout(&out)).unwrap();
    let pose = &json["objects"]["red block"]["pose"];
    let at = [0, 1, 2].map(|r| pose[r][3].as_f64().unwrap());
    let truth: [f64; 3] = scene.object("red block").unwrap().center.into();
    assert!(distance(at, truth) < 0.005, "{at:?} vs {truth:?}");

    let out = run(&["check", "SE3PoseEstimator"]);
    assert!(out.status.success(), "{}\n{}", stdout(&out), stderr(&out));
}

#[test]
fn a_frame_over_the_pixel_limit_and_an_overlong_object_name_are_refused_briefly() {
    let tmp = tempfile::tempdir().unwrap();
    let registry = tmp.path().join("registry.d");
    register(
        &registry,
        "center-point.toml",
        &plugin("trex_center_point"),
        "",
    );
    let history = tmp.path().join("h.json");
    let frame = tmp.path().join("frame");
    blocks_frame(&frame);
    let extract = |global: &[&str], objects: &str| {
        let mut args: Vec<&str> = global.to_vec();
        args.extend([
            "extract",
            "--tool",
            "CenterPointExtractor",
            "--frame",
            frame.to_str().unwrap(),
            "--objects",
            objects,
        ]);
        trex_host(&registry, &history, &args)
    };
    // 640×480 is 307 200 pixels.
    let out = extract(&["--max-frame-pixels", "300000"], "red block");
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    let err = stderr(&out);
    assert!(
        err.contains("rgb.png: is 640x480 (307200 pixels), more than the 300000"),
        "{err}"
    );
    let out = extract(&["--max-frame-pixels", "307200"], "red block");
    assert!(out.status.success(), "{}", stderr(&out));

    let long = "x".repeat(10_000);
    let out = extract(&[], &long);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    let err = stderr(&out);
    assert!(
        err.contains("--objects") && err.contains("10000 characters"),
        "{err:.400}"
    );
    assert!(err.len() < 400, "a {}-byte message", err.len());
}

#[test]
fn a_config_typo_names_the_registry_file_and_the_key_when_the_tool_opens() {
    let tmp = tempfile::tempdir().unwrap();
    let registry = tmp.path().join("registry.d");
    register(
        &registry,
        "center-point.toml",
        &plugin("trex_center_point"),
        "min_pixel = 3",
    );
    let frame = tmp.path().join("frame");
    blocks_frame(&frame);
    for isolation in [&[][..], &["--isolate-all"][..]] {
        let mut args = isolation.to_vec();
        args.extend([
            "extract",
            "--tool",
            "CenterPointExtractor",
            "--frame",
            frame.to_str().unwrap(),
            "--objects",
            "red block",
        ]);
        let out = trex_host(&registry, &tmp.path().join("h.json"), &args);
        assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
        let file = registry.join("center-point.toml");
        let expected = format!(
            "the tool refused to open with the [config] of {}: unknown config key 'min_pixel'",
            file.display()
        );
        assert!(
            stderr(&out).contains(&expected),
            "{isolation:?}: {}",
            stderr(&out)
        );
    }
}
