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
