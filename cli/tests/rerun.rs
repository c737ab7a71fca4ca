//! `--rerun FILE.rrd`: a demo's recording read back with the Rerun SDK's own decoder holds
//! the frame, the cloud, every representation, the plan, the arm along the run and the
//! events; a host built without the `rerun` feature refuses the flag before any work.

mod common;

use common::*;

#[cfg(feature = "rerun")]
#[test]
fn a_demo_recording_holds_what_the_robot_saw_planned_and_did() {
    let tmp = tempfile::tempdir().unwrap();
    let rrd = tmp.path().join("run.rrd");
    let out = trex_host(
        &workspace().join("registry.d"),
        &tmp.path().join("h.json"),
        &[
            "demo",
            "stack-blocks",
            "--no-anim",
            "--rerun",
            rrd.to_str().unwrap(),
            "-o",
            tmp.path().join("out").to_str().unwrap(),
        ],
    );
    assert!(out.status.success(), "{}\n{}", stdout(&out), stderr(&out));
    let rows = trex_host::recording::entities(&rrd).expect("the recording reads back");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(tmp.path().join("out/report.json")).unwrap())
            .unwrap();
    for entity in [
        "world",
        "world/camera",
        "world/camera/rgb",
        "world/camera/depth",
        "world/cloud",
        "world/reps/red block",
        "world/reps/green block",
        "world/plan/tcp_path",
        "world/film",
        "stage",
        "events",
        "report",
    ] {
        assert!(
            rows.contains_key(entity),
            "no {entity} in {:?}",
            rows.keys()
        );
    }
    let stages = report["stages"].as_array().unwrap();
    let waypoints = rows
        .keys()
        .filter(|e| e.starts_with("world/plan/") && e.ends_with("/waypoints"))
        .count();
    assert_eq!(waypoints, stages.len(), "{:?}", rows.keys());
    // The arm moves along the run: one pose of every link per still, 10 a second.
    let sim_s = report["times"]["execution_sim_s"].as_f64().unwrap();
    let links = rows
        .keys()
        .filter(|e| e.starts_with("world/robot/"))
        .count();
    assert!(links >= 10, "{links} robot shapes");
    let poses = rows["world/robot/00"];
    assert!(
        (poses as f64) >= 9.0 * sim_s && (poses as f64) <= 11.0 * sim_s + 2.0,
        "{poses} poses over {sim_s} s"
    );
    assert_eq!(rows["world/film"], poses);
    assert_eq!(rows["events"], report["events"].as_array().unwrap().len());
    // Made as the run went, not at its end: perception and events were written before the
    // last of the film, and the report after it.
    let order = trex_host::recording::chunks(&rrd).unwrap();
    let first = |what: &str| order.iter().position(|(e, _)| e.starts_with(what));
    let last_still = order.iter().rposition(|(e, _)| e == "world/film").unwrap();
    for what in ["world/reps/", "events"] {
        assert!(
            first(what).is_some_and(|i| i < last_still),
            "{what} only after the last still: {order:?}"
        );
    }
    assert!(first("report").is_some_and(|i| i > last_still), "{order:?}");

    // The official tooling (`pip install rerun-sdk`, the viewer's own CLI) reads the same file:
    // it verifies, and lists the same entities.
    let Some(rerun) = std::env::var_os("TREX_RERUN_CLI") else {
        eprintln!(
            "TREX_RERUN_CLI is not set: not checking the recording with the official rerun CLI \
             (.ci/run installs rerun-sdk into a venv and sets it)"
        );
        return;
    };
    let official = |args: &[&str]| {
        let out = std::process::Command::new(&rerun)
            .args(args)
            .arg(&rrd)
            .output()
            .expect("run the rerun CLI");
        assert!(out.status.success(), "rerun {args:?}: {}", stderr(&out));
        format!("{}{}", stdout(&out), stderr(&out))
    };
    // verify exits 0 for a file it cannot read at all, saying "0 files verified".
    let verified = official(&["rrd", "verify"]);
    assert!(
        verified.contains("1 file verified without error"),
        "{verified}"
    );
    // `Chunk(…) with N rows (…) - /world/reps/red\ block - data columns: […]`
    let listed: std::collections::BTreeSet<String> = official(&["rrd", "print"])
        .lines()
        .filter_map(|line| {
            let (_, rest) = line.split_once(" - /")?;
            let (path, _) = rest.split_once(" - ")?;
            Some(path.replace("\\ ", " "))
        })
        // `__properties`: the recording's properties, which the SDK writes by itself.
        .filter(|path| !path.starts_with("__"))
        .collect();
    let ours: std::collections::BTreeSet<String> = rows.keys().cloned().collect();
    assert_eq!(
        listed, ours,
        "the official CLI and the SDK's decoder disagree"
    );
}

/// `--rerun-connect URL`: the same recording goes to a running viewer. A URL that is not a
/// viewer's is refused before any work; a viewer that is not there fails the command after the
/// run, whose products (and `--rerun` file) are written; and the official CLI listening with
/// `rerun --save` receives what the file holds.
#[cfg(feature = "rerun")]
#[test]
fn a_demo_sends_its_recording_to_a_listening_viewer() {
    let tmp = tempfile::tempdir().unwrap();
    let demo = |out: &str, extra: &[&str]| {
        let out_dir = tmp.path().join(out);
        let mut args = vec![
            "demo",
            "stack-blocks",
            "--no-anim",
            "-o",
            out_dir.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        trex_host(
            &workspace().join("registry.d"),
            &tmp.path().join("h.json"),
            &args,
        )
    };
    let bad = demo("bad", &["--rerun-connect", "http://127.0.0.1:9876"]);
    assert_eq!(bad.status.code(), Some(2), "{}", stderr(&bad));
    assert!(
        stderr(&bad).contains("rerun+http://127.0.0.1:9876/proxy"),
        "{}",
        stderr(&bad)
    );
    assert!(!tmp.path().join("bad").exists());

    // A free port with nobody listening.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .unwrap()
        .port();
    let url = format!("rerun+http://127.0.0.1:{port}/proxy");
    let file = tmp.path().join("file.rrd");
    // A viewer that is not there fails the run before it starts, writing nothing.
    let nobody = demo(
        "nobody",
        &["--rerun", file.to_str().unwrap(), "--rerun-connect", &url],
    );
    assert_eq!(nobody.status.code(), Some(1), "{}", stderr(&nobody));
    assert!(
        stderr(&nobody).contains(&format!("the viewer at {url}")),
        "{}",
        stderr(&nobody)
    );
    assert!(!tmp.path().join("nobody/report.json").exists());
    assert!(!file.exists());

    let Some(rerun) = std::env::var_os("TREX_RERUN_CLI") else {
        eprintln!("TREX_RERUN_CLI is not set: not sending the recording to the official rerun CLI");
        return;
    };
    let live = tmp.path().join("live.rrd");
    let mut viewer = std::process::Command::new(&rerun)
        .args([
            "--save",
            live.to_str().unwrap(),
            "--bind",
            "127.0.0.1",
            "--port",
        ])
        .arg(port.to_string())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("start rerun --save");
    let started = std::time::Instant::now();
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(
            started.elapsed().as_secs() < 60,
            "rerun --save never listened"
        );
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    let sent = demo(
        "sent",
        &["--rerun", file.to_str().unwrap(), "--rerun-connect", &url],
    );
    assert!(sent.status.success(), "{}", stderr(&sent));
    let written = trex_host::recording::entities(&file).expect("the file was written");
    // The viewer writes what it receives as it comes and has no end of its own: wait (a
    // bounded time) for the last of it to reach the file.
    let waited = std::time::Instant::now();
    let received = loop {
        let received = trex_host::recording::entities(&live);
        if received.as_ref().is_ok_and(|r| *r == written) || waited.elapsed().as_secs() >= 10 {
            break received;
        }
        std::thread::sleep(std::time::Duration::from_millis(200));
    };
    let _ = viewer.kill();
    let _ = viewer.wait();
    let received = received.expect("rerun --save wrote an .rrd");
    assert_eq!(
        received, written,
        "the viewer got other entities or rows than the file"
    );
}

/// The recording is made as the run goes: a still, a representation or an event reaches the
/// sink when the run makes it (a connected viewer watches the arm move and sees what the
/// robot perceives during the run), the report only when the run is finished.
#[cfg(feature = "rerun")]
#[test]
fn what_the_run_makes_reaches_the_recording_as_it_is_made_and_the_report_at_the_end() {
    use trex_host::closed_loop::LoopWatcher;
    use trex_host::pipeline::{Event, RecordingSink};
    use trex_host::recording::{End, Live, entities};
    let tmp = tempfile::tempdir().unwrap();
    let rrd = tmp.path().join("live.rrd");
    let task = trex_host::tasks::load("stack-blocks").unwrap();
    let frame = trex_host::pipeline::render_scene(&task.scene, None).unwrap();
    let robot = trex_robot::Robot::ur5e();
    let mut live = Live::open(&[RecordingSink::File(rrd.clone())], &frame).unwrap();
    let mut watch = live.still_watcher(&robot);
    let camera = trex_sim::render::Camera::look_at([1.0, 0.0, 1.0], [0.0; 3], 32, 24, 30.0, 30.0);
    for (i, stage) in ["reach", "reach", "lift"].into_iter().enumerate() {
        watch(&trex_sim::Still {
            time_s: i as f64 * 0.1,
            stage: stage.to_string(),
            q: robot.home(),
            camera,
            rgb: vec![128; 32 * 24 * 3],
        });
    }
    let seen = serde_json::json!({
        "tool": "CenterPointExtractor",
        "objects": {"red block": {"kind": "points", "points": [{"x": 0.5, "y": 0.0, "z": 0.1}]}}
    });
    live.result(0.15, &seen);
    live.event(&Event {
        time: 0.2,
        stage: "lift".into(),
        what: "lifted".into(),
    });
    live.flush().expect("flushed");
    let so_far = entities(&rrd).expect("what was flushed reads back");
    assert_eq!(so_far.get("world/film"), Some(&3), "{so_far:?}");
    assert_eq!(so_far.get("world/robot/00"), Some(&3), "{so_far:?}");
    assert_eq!(
        so_far.get("stage"),
        Some(&2),
        "a line when the stage changes"
    );
    assert_eq!(so_far.get("world/reps/red block"), Some(&1), "{so_far:?}");
    assert_eq!(so_far.get("events"), Some(&1), "{so_far:?}");
    assert!(so_far.contains_key("world/camera/rgb"), "{so_far:?}");
    assert!(
        !so_far.contains_key("report"),
        "the run's end before it ended: {so_far:?}"
    );
    let end = End {
        trajectory: None,
        tcp_path: &[],
        report_json: "{}",
    };
    live.finish(&end).expect("finished");
    let all = entities(&rrd).expect("the finished recording reads back");
    assert_eq!(all.get("report"), Some(&1), "{all:?}");
    assert_eq!(all.get("events"), Some(&1), "logged once: {all:?}");
    assert_eq!(all.get("world/film"), Some(&3), "{all:?}");
}

#[cfg(not(feature = "rerun"))]
#[test]
fn without_the_feature_rerun_is_refused_before_any_work() {
    let tmp = tempfile::tempdir().unwrap();
    let rrd = tmp.path().join("run.rrd");
    let out_dir = tmp.path().join("out");
    let out = trex_host(
        &workspace().join("registry.d"),
        &tmp.path().join("h.json"),
        &[
            "demo",
            "--rerun",
            rrd.to_str().unwrap(),
            "-o",
            out_dir.to_str().unwrap(),
        ],
    );
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("built without the `rerun` feature"),
        "{}",
        stderr(&out)
    );
    assert!(!rrd.exists() && !out_dir.exists());
}
