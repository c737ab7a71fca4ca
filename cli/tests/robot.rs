//! `run --frame DIR --robot ur://…` against the loopback controller emulator (`trex_ur::emulator`,
//! on threads of this test process; the binary connects to its ports): a dry run moves
//! nothing, `--confirm` follows the solved trajectory, an arm away from the trajectory's start
//! is refused before anything moves, a protective stop on the way ends the run saying where;
//! and the closed loop (library API) drives the arm over RTDE as it drives the simulator's.

mod common;

use common::*;
use std::path::PathBuf;
use trex_ur::emulator::{Emulator, EmulatorConfig};

fn run(out: &std::path::Path, robot: &str, extra: &[&str]) -> std::process::Output {
    let frame = workspace().join("tests/fixtures/frames/blocks");
    let plan = workspace().join("host/tasks/plans/stack-blocks.json");
    let mut args = vec![
        "run".to_string(),
        "--frame".into(),
        frame.display().to_string(),
        "--plan".into(),
        plan.display().to_string(),
        "--robot".into(),
        robot.into(),
        "-o".into(),
        out.display().to_string(),
    ];
    args.extend(extra.iter().map(|s| s.to_string()));
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    trex_host(&registry(), &out.with_extension("history.json"), &args)
}

fn registry() -> PathBuf {
    workspace().join("registry.d")
}

fn url(emu: &Emulator) -> String {
    let a = emu.address();
    format!(
        "ur://127.0.0.1?rtde={}&script={}&gripper={}",
        a.rtde_port, a.script_port, a.gripper_port
    )
}

fn home() -> [f64; 6] {
    let home = trex_robot::Robot::ur5e().home();
    std::array::from_fn(|i| home[i])
}

/// The run failed as a run does (exit 1), not as bad input or a crash.
fn assert_exit_1(run: &std::process::Output) {
    assert_eq!(
        run.status.code(),
        Some(1),
        "{}\n{}",
        stdout(run),
        stderr(run)
    );
}

/// An emulated controller whose arm stands at the UR5e's home joints (where the planner
/// solves from).
fn at_home() -> Emulator {
    Emulator::start(EmulatorConfig {
        initial_q: home(),
        ..EmulatorConfig::default()
    })
    .unwrap()
}

#[test]
fn without_confirm_nothing_moves() {
    let tmp = tempfile::tempdir().unwrap();
    let emu = at_home();
    let out = tmp.path().join("out");
    let run = run(&out, &url(&emu), &["--max-speed", "3.2"]);
    assert!(run.status.success(), "{}\n{}", stdout(&run), stderr(&run));
    let text = stdout(&run);
    assert!(text.contains("def trex_servo():"), "{text}");
    assert!(text.contains("dry run: nothing moved"), "{text}");
    assert!(
        emu.commands().is_empty(),
        "a dry run connected to the robot"
    );
    assert!(emu.scripts().is_empty());
    assert_eq!(emu.joints(), home());
}

#[test]
fn with_confirm_the_arm_follows_the_trajectory() {
    let tmp = tempfile::tempdir().unwrap();
    let emu = at_home();
    let out = tmp.path().join("out");
    let run = run(&out, &url(&emu), &["--confirm", "--max-speed", "3.2"]);
    assert!(run.status.success(), "{}\n{}", stdout(&run), stderr(&run));
    assert!(
        stdout(&run).contains("followed every stage"),
        "{}",
        stdout(&run)
    );
    assert_eq!(emu.scripts().len(), 1);
    let last = last_waypoint(&out);
    let end = emu.joints();
    for (a, b) in end.iter().zip(&last) {
        assert!(
            (a - b).abs() < 1e-3,
            "the arm ended at {end:?}, the trajectory at {last:?}"
        );
    }
    assert!(
        emu.gripper_commands().iter().any(|l| l == "SET POS 255"),
        "the gripper never closed"
    );
    // The report says how it went on the robot.
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let robot = &report["robot"];
    assert_eq!(robot["completed"], true, "{robot}");
    assert!(robot["stopped"].is_null(), "{robot}");
    assert!(
        robot["events"]
            .as_array()
            .unwrap()
            .iter()
            .any(|e| e["what"] == "opened"),
        "{robot}"
    );
}

#[test]
fn an_arm_away_from_the_start_is_refused_before_moving() {
    let tmp = tempfile::tempdir().unwrap();
    let mut away = home();
    away[0] += 0.3;
    let emu = Emulator::start(EmulatorConfig {
        initial_q: away,
        ..EmulatorConfig::default()
    })
    .unwrap();
    let out = tmp.path().join("out");
    let run = run(&out, &url(&emu), &["--confirm", "--max-speed", "3.2"]);
    assert_exit_1(&run);
    assert!(
        stderr(&run).contains("move it to the start first"),
        "{}",
        stderr(&run)
    );
    assert_eq!(emu.joints(), away);
}

#[test]
fn a_refused_robot_connection_is_a_clear_error() {
    let tmp = tempfile::tempdir().unwrap();
    let port = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        l.local_addr().unwrap().port()
    };
    let out = tmp.path().join("out");
    let robot = format!("ur://127.0.0.1?rtde={port}");
    let run = run(&out, &robot, &["--confirm", "--max-speed", "3.2"]);
    assert_eq!(run.status.code(), Some(1));
    assert!(
        stderr(&run).contains(&format!("127.0.0.1:{port}")),
        "{}",
        stderr(&run)
    );
}

#[test]
fn a_protective_stop_mid_run_ends_it_saying_when_and_in_which_stage() {
    let tmp = tempfile::tempdir().unwrap();
    let emu = at_home();
    let out = tmp.path().join("out");
    let moving = std::sync::atomic::AtomicBool::new(true);
    let run = std::thread::scope(|s| {
        // The stop comes once the arm is on its way: 0.05 rad from home on some joint.
        s.spawn(|| {
            while moving.load(std::sync::atomic::Ordering::Relaxed) {
                let q = emu.joints();
                if q.iter().zip(home()).any(|(a, b)| (a - b).abs() > 0.05) {
                    emu.inject(trex_ur::emulator::Fault::ProtectiveStop);
                    return;
                }
                std::thread::sleep(std::time::Duration::from_millis(2));
            }
        });
        let run = run(&out, &url(&emu), &["--confirm", "--max-speed", "3.2"]);
        moving.store(false, std::sync::atomic::Ordering::Relaxed);
        run
    });
    assert_exit_1(&run);
    let text = stdout(&run);
    assert!(text.contains("stopped before the end"), "{text}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let robot = &report["robot"];
    assert_eq!(robot["completed"], false, "{robot}");
    let stopped = &robot["stopped"];
    let what = stopped["what"].as_str().unwrap();
    assert!(what.contains("protective stop at t="), "{stopped}");
    // The stop came on the first move, from home to the first grasp: the first stage.
    let stage = stopped["stage"].as_str().unwrap();
    let trajectory = trajectory(&out);
    assert_eq!(stage, trajectory.stages[0].name, "{stopped}");
    // The console says the same, with the stage.
    assert!(text.contains(&format!("{stage}: {what}")), "{text}");
    // The arm halted: it is not at the trajectory's end.
    let last = last_waypoint(&out);
    let end = emu.joints();
    assert!(
        end.iter().zip(&last).any(|(a, b)| (a - b).abs() > 1e-2),
        "the arm went on to the end after the stop: {end:?}"
    );
}

fn trajectory(out: &std::path::Path) -> trex_trajectory::PlanTrajectory {
    serde_json::from_str(&std::fs::read_to_string(out.join("trajectory.json")).unwrap()).unwrap()
}

/// The joints the solved trajectory ends at.
fn last_waypoint(out: &std::path::Path) -> Vec<f64> {
    let trajectory = trajectory(out);
    let last = trajectory
        .stages
        .iter()
        .flat_map(|s| &s.waypoints)
        .next_back();
    last.unwrap().joints.clone()
}

#[test]
fn with_no_gripper_nothing_talks_to_the_gripper_port() {
    let tmp = tempfile::tempdir().unwrap();
    let emu = at_home();
    let out = tmp.path().join("out");
    let run = run(
        &out,
        &url(&emu),
        &["--confirm", "--max-speed", "3.2", "--gripper", "none"],
    );
    assert!(run.status.success(), "{}\n{}", stdout(&run), stderr(&run));
    assert!(
        emu.gripper_commands().is_empty(),
        "{:?}",
        emu.gripper_commands()
    );
    // A close holds nothing, and says so.
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert!(
        report["robot"]["events"]
            .as_array()
            .unwrap()
            .iter()
            .any(|e| e["what"] == "closed on nothing"),
        "{report}"
    );
}

/// A camera that takes `pause` over every `every`-th frame (a slow tool, a VLM, a busy host):
/// the host sends no target meanwhile, mid-motion.
struct Slow {
    still: trex_cell::Still,
    every: usize,
    pause: std::time::Duration,
    looks: usize,
    /// When each look began and ended.
    times: Vec<(std::time::Instant, std::time::Instant)>,
}

impl trex_cell::Camera for Slow {
    fn observe(&mut self) -> Result<(trex_frame::Frame, f64), trex_cell::CameraError> {
        let began = std::time::Instant::now();
        self.looks += 1;
        if self.looks.is_multiple_of(self.every) {
            std::thread::sleep(self.pause);
        }
        self.times.push((began, std::time::Instant::now()));
        self.still.observe()
    }
}

/// The closed loop drives a UR arm as it drives the simulator's: it perceives at the stage's
/// start and every camera period, solves on the host's wall clock while the controller's
/// keeps ticking, streams the stage one target per period within --max-speed, and verifies
/// the grasp on the gripper's report. Every fifth look takes 250 ms, mid-motion, more than
/// twice the control program's watchdog: the keep-alive holds the arm meanwhile, and the
/// segment after the pause is played late rather than caught up (catching up 250 ms would be
/// a step far over --max-speed, refused). The camera is a still frame, so the plan is the
/// grasp alone: nothing is carried.
#[test]
fn the_closed_loop_drives_the_arm_over_rtde_through_pauses_longer_than_the_watchdog() {
    use trex_cell::Robot as _;
    use trex_host::closed_loop::{ClosedLoop, LoopOptions};
    let tmp = tempfile::tempdir().unwrap();
    let emu = Emulator::start(EmulatorConfig {
        initial_q: home(),
        object_width_m: Some(0.04),
        ..EmulatorConfig::default()
    })
    .unwrap();
    let registry =
        trex_host::Registry::load(&[registry()], &tmp.path().join("history.json")).unwrap();
    let mut plan = trex_host::tasks::load("stack-blocks")
        .unwrap()
        .plan()
        .unwrap();
    plan.stages.truncate(1);
    assert_eq!(plan.stages[0].grasp.as_deref(), Some("red block"));
    let frame = trex_frame::Frame::load(&workspace().join("tests/fixtures/frames/blocks")).unwrap();
    let model = trex_robot::Robot::ur5e();
    let config = trex_ur::UrConfig {
        max_speed_rad_s: 3.2,
        ..trex_ur::UrConfig::default()
    };
    let mut robot = trex_ur::UrRobot::connect(&emu.address(), config).unwrap();
    let executor = ClosedLoop::new(
        &registry,
        &model,
        &trex_solver::SolverOptions::default(),
        LoopOptions::default(),
    )
    .unwrap();
    let mut camera = Slow {
        still: trex_cell::Still::new(frame),
        every: 5,
        pause: std::time::Duration::from_millis(250),
        looks: 0,
        times: Vec::new(),
    };
    let outcome = executor.run(&plan, &mut robot, &mut camera);
    let events: Vec<&str> = outcome.events.iter().map(|e| e.what.as_str()).collect();
    assert!(
        outcome.completed,
        "{:?}\n{events:#?}",
        outcome.failure.as_ref().map(|f| &f.reason)
    );
    // A slow look leaves no looks owed: outside the pauses at most one per camera period of
    // the robot's clock, and one more right after each pause (a backlog once made a look at
    // every servo step: 1301 looks, 260 of them pauses, in 72 s).
    let pauses = camera.looks / camera.every;
    let unpaused_s = robot.state().time_s - pauses as f64 * camera.pause.as_secs_f64();
    let periods = unpaused_s / LoopOptions::default().camera_period_s;
    assert!(
        ((camera.looks - pauses) as f64) <= periods + 2.0,
        "{} looks, {pauses} of them pauses, in {periods:.0} camera periods besides",
        camera.looks
    );
    // Nor is a look made at once after a slow one (the clock ran on meanwhile): the next
    // comes a camera period after it, less the controller's jitter.
    let period = LoopOptions::default().camera_period_s;
    for (i, pair) in camera.times.windows(2).enumerate() {
        if (i + 1).is_multiple_of(camera.every) {
            let gap = pair[1].0.duration_since(pair[0].1).as_secs_f64();
            assert!(
                gap >= 0.8 * period,
                "look {} came {:.1} ms after the slow look {} ended",
                i + 2,
                gap * 1e3,
                i + 1
            );
        }
    }
    assert!(
        camera.looks >= 2 * camera.every,
        "{} looks: paused only {} times",
        camera.looks,
        camera.looks / camera.every
    );
    assert!(!emu.watchdog_fired(), "the watchdog stopped the arm");
    assert!(
        events.iter().any(|e| e.contains("holding something")),
        "{events:#?}"
    );
    assert!(emu.gripper_commands().iter().any(|l| l == "SET POS 255"));
    // The arm stands where the executed stage ends.
    let trajectory = outcome.trajectory.unwrap();
    let last = &trajectory
        .stages
        .last()
        .unwrap()
        .waypoints
        .last()
        .unwrap()
        .joints;
    let end = emu.joints();
    for (a, b) in end.iter().zip(last) {
        assert!(
            (a - b).abs() < 1e-3,
            "the arm ended at {end:?}, the stage at {last:?}"
        );
    }
}
