//! `trex-host solve` end to end: the bundled stacking plan on representations extracted by
//! the real CenterPointExtractor from a rendered frame, with that frame's depth as the
//! collision world.

mod common;

use common::*;
use serde_json::Value;
use std::fs;
use trex_robot::Robot;

#[test]
fn the_stacking_plan_solves_on_extracted_points_and_waypoints_match_fk() {
    let tmp = tempfile::tempdir().unwrap();
    let frame = tmp.path().join("frame");
    blocks_frame(&frame);
    let registry = tmp.path().join("registry.d");
    register(
        &registry,
        "center-point.toml",
        &plugin("trex_center_point"),
        "",
    );
    let history = tmp.path().join("h.json");
    let frame_arg = frame.to_str().unwrap();

    let out = trex_host(
        &registry,
        &history,
        &[
            "extract",
            "--tool",
            "CenterPointExtractor",
            "--frame",
            frame_arg,
            "--objects",
            "red block,green block",
            "--json",
        ],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let reps = tmp.path().join("reps.json");
    fs::write(&reps, stdout(&out)).unwrap();

    let plan = workspace().join("host/tasks/plans/stack-blocks.json");
    let trajectory = tmp.path().join("out/trajectory.json");
    let out = trex_host(
        &registry,
        &history,
        &[
            "solve",
            "--plan",
            plan.to_str().unwrap(),
            "--reps",
            reps.to_str().unwrap(),
            "--frame",
            frame_arg,
            "-o",
            trajectory.to_str().unwrap(),
        ],
    );
    println!("{}\n{}", stdout(&out), stderr(&out));
    assert!(out.status.success(), "every stage solves");

    let json: Value = serde_json::from_str(&fs::read_to_string(&trajectory).unwrap()).unwrap();
    assert_eq!(json["complete"], true);
    let robot = Robot::ur5e();
    let stages = json["stages"].as_array().unwrap();
    assert_eq!(stages.len(), 2);
    let mut last_time = -1.0;
    for stage in stages {
        assert_eq!(stage["status"], "solved", "{}", stage["name"]);
        for waypoint in stage["waypoints"].as_array().unwrap() {
            let q: Vec<f64> = serde_json::from_value(waypoint["joints"].clone()).unwrap();
            let pose: [[f64; 4]; 4] = serde_json::from_value(waypoint["pose"].clone()).unwrap();
            let fk = robot.fk(&q).to_homogeneous();
            for r in 0..4 {
                for c in 0..4 {
                    assert!(
                        (fk[(r, c)] - pose[r][c]).abs() < 1e-9,
                        "waypoint pose is not FK of its joints"
                    );
                }
            }
            let t = waypoint["time"].as_f64().unwrap();
            assert!(t >= last_time, "time runs forward");
            last_time = t;
        }
    }
    // The grasp stage ends closed at the red block; the place stage ends open above green.
    let last = |i: usize| {
        stages[i]["waypoints"]
            .as_array()
            .unwrap()
            .last()
            .unwrap()
            .clone()
    };
    assert_eq!(last(0)["gripper"], "close");
    assert_eq!(last(1)["gripper"], "open");
}

#[test]
fn solve_refuses_bad_inputs_with_the_file_named() {
    let tmp = tempfile::tempdir().unwrap();
    let registry = tmp.path().join("registry.d");
    fs::create_dir_all(&registry).unwrap();
    let history = tmp.path().join("h.json");
    let plan = workspace().join("host/tasks/plans/stack-blocks.json");
    let reps = tmp.path().join("reps.json");
    fs::write(
        &reps,
        "{\"objects\": {\"red block\": {\"kind\": \"points\", \"points\": [[0.4, 0.0]]}}}",
    )
    .unwrap();
    let out = trex_host(
        &registry,
        &history,
        &[
            "solve",
            "--plan",
            plan.to_str().unwrap(),
            "--reps",
            reps.to_str().unwrap(),
            "-o",
            tmp.path().join("t.json").to_str().unwrap(),
        ],
    );
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("reps.json: not representations"),
        "{}",
        stderr(&out)
    );
    assert!(
        !tmp.path().join("t.json").exists(),
        "nothing is written on bad input"
    );
}

/// `--table-height nan` used to remove the table from the collision scene silently (exit 0,
/// every stage "solved"); numeric flags take finite numbers only.
#[test]
fn non_finite_numbers_are_refused_in_numeric_flags() {
    let tmp = tempfile::tempdir().unwrap();
    let plan = workspace().join("host/tasks/plans/stack-blocks.json");
    let run = |flag: &str, value: &str| {
        trex_host(
            &tmp.path().join("registry.d"),
            &tmp.path().join("h.json"),
            &[
                "solve",
                "--plan",
                plan.to_str().unwrap(),
                "--reps",
                "reps.json",
                flag,
                value,
                "-o",
                tmp.path().join("t.json").to_str().unwrap(),
            ],
        )
    };
    for (flag, value) in [
        ("--table-height", "nan"),
        ("--table-height", "inf"),
        ("--start", "0,0,nan,0,0,0"),
        ("--start", "-inf,0,0,0,0,0"),
    ] {
        let out = run(flag, value);
        assert_eq!(
            out.status.code(),
            Some(2),
            "{flag} {value}: {}",
            stderr(&out)
        );
        assert!(
            stderr(&out).contains("is not a finite number") && stderr(&out).contains(flag),
            "{flag} {value}: {}",
            stderr(&out)
        );
    }
}
