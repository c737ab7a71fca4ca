//! `run --frame DIR --robot ur://HOST`: the solved trajectory on a real UR arm. Without
//! `--confirm` a dry run: the control program and the trajectory's summary are printed and
//! nothing moves. With it, the arm (which must stand at the trajectory's first waypoint) follows
//! the trajectory open loop (`trex_cell::move_to` per segment, as `trex_cell::follow` does, the
//! time the gripper or the host took delaying the rest), every joint target under `--max-speed`.
//! (The closed loop drives a `UrRobot` as it drives the simulator's arm — library API,
//! `trex_host::closed_loop` — but needs a live camera; a recorded frame would show a grasped
//! object still on the table, a slip at every tick.)

use crate::context::usage;
use anyhow::{Context as _, Result, bail};
use std::path::Path;
use std::process::ExitCode;
use trex_cell::{Happened, Robot as _};
use trex_trajectory::PlanTrajectory;
use trex_ur::gripper::RobotiqConfig;
use trex_ur::{GripperChoice, UrAddress, UrConfig, UrRobot};

/// The flags of a run on a real robot.
#[derive(clap::Args)]
pub struct RobotArgs {
    /// Execute on a real robot: `ur://HOST[?rtde=PORT&script=PORT&gripper=PORT]` (with
    /// --frame; a dry run unless --confirm).
    #[arg(long, value_name = "URL")]
    pub robot: Option<String>,
    /// Move the real robot. Without it --robot prints the control program and the trajectory
    /// and moves nothing.
    #[arg(long)]
    pub confirm: bool,
    /// The fastest any joint may move on the real robot, rad/s; a faster trajectory is refused
    /// before anything moves.
    #[arg(long, default_value_t = 1.0, value_parser = super::finite)]
    pub max_speed: f64,
    /// The gripper on the real robot's flange, driven over the Robotiq URCap's socket (the
    /// address's gripper port), or none (closing then holds nothing).
    #[arg(long, value_enum, default_value_t = GripperArg::Robotiq2f85)]
    pub gripper: GripperArg,
}

/// The grippers `--gripper` names.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum GripperArg {
    /// A Robotiq 2F-85 (85 mm stroke).
    #[value(name = "robotiq-2f85")]
    Robotiq2f85,
    /// A Robotiq 2F-140 (140 mm stroke).
    #[value(name = "robotiq-2f140")]
    Robotiq2f140,
    /// No gripper (nothing is connected to; a close holds nothing).
    None,
}

impl GripperArg {
    fn choice(self) -> GripperChoice {
        let robotiq = |stroke_m| {
            GripperChoice::Robotiq(RobotiqConfig {
                stroke_m,
                ..RobotiqConfig::default()
            })
        };
        match self {
            GripperArg::Robotiq2f85 => robotiq(0.085),
            GripperArg::Robotiq2f140 => robotiq(0.140),
            GripperArg::None => GripperChoice::None,
        }
    }
}

/// How far the arm may stand from the trajectory's start, radians per joint.
const START_TOLERANCE_RAD: f64 = 0.05;

/// Follows `out/trajectory.json` (just solved) on the robot `url` names.
pub fn execute(args: &RobotArgs, url: &str, out: &Path) -> Result<ExitCode> {
    let address = match UrAddress::parse(url) {
        Ok(a) => a,
        Err(e) => return usage(e.to_string()),
    };
    if args.max_speed <= 0.0 {
        return usage("--max-speed must be positive");
    }
    let path = out.join("trajectory.json");
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    let mut trajectory = PlanTrajectory::from_json(&text)
        .with_context(|| format!("cannot read {}", path.display()))?;
    let (duration, peak, joint) = summary(&trajectory);
    println!(
        "robot    {address}: {} stages, {} waypoints, {duration:.2} s, fastest joint {joint} at {peak:.3} rad/s",
        trajectory.stages.len(),
        trajectory
            .stages
            .iter()
            .map(|s| s.waypoints.len())
            .sum::<usize>()
    );
    if !trajectory.complete {
        println!("  the trajectory is not complete (a stage was not solved): nothing moves");
        return Ok(super::status(false));
    }
    if peak > args.max_speed {
        bail!(
            "the trajectory moves joint {joint} at {peak:.3} rad/s, faster than --max-speed {} rad/s: nothing moved",
            args.max_speed
        );
    }
    let period = 0.002;
    if !args.confirm {
        println!(
            "--- the control program sent to {}:{} ---",
            address.host, address.script_port
        );
        print!("{}", trex_ur::script::control_program(period));
        println!("---");
        println!("  dry run: nothing moved (add --confirm to move the robot)");
        return Ok(super::status(true));
    }
    let config = UrConfig {
        max_speed_rad_s: args.max_speed,
        gripper: args.gripper.choice(),
        ..UrConfig::default()
    };
    let mut robot = UrRobot::connect(&address, config)?;
    let now = robot.state();
    let Some(first) = trajectory.stages.iter().flat_map(|s| &s.waypoints).next() else {
        println!("  nothing to follow");
        return Ok(super::status(true));
    };
    let off = now
        .q
        .iter()
        .zip(&first.joints)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    if off > START_TOLERANCE_RAD {
        bail!(
            "the arm stands at {:?}, the trajectory starts at {:?} ({off:.3} rad away): move it to the start first; nothing moved",
            now.q,
            first.joints
        );
    }
    // The trajectory's clock onto the controller's, starting a moment from now.
    let shift = now.time_s + 0.2 - first.time;
    for w in trajectory.stages.iter_mut().flat_map(|s| &mut s.waypoints) {
        w.time += shift;
    }
    let followed = follow(&mut robot, &trajectory);
    println!(
        "  {}",
        if followed.stopped.is_none() {
            "followed every stage"
        } else {
            "stopped before the end"
        }
    );
    record(out, &address.to_string(), &followed)?;
    Ok(super::status(followed.stopped.is_none()))
}

/// How following a trajectory on the robot went.
struct Followed {
    /// What the robot and gripper reported on the way, in order.
    events: Vec<Happened>,
    /// Why the robot stopped before the end (a protective stop, a dropped connection), if
    /// it did.
    stopped: Option<Happened>,
}

/// Adds what happened on the robot to `out/report.json` as `"robot"`, so the report of a
/// run that was stopped says where and why, not only the console.
fn record(out: &Path, address: &str, followed: &Followed) -> Result<()> {
    let path = out.join("report.json");
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    let mut report: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("cannot read {}", path.display()))?;
    let event =
        |e: &Happened| serde_json::json!({"time_s": e.time_s, "stage": e.stage, "what": e.what});
    report["robot"] = serde_json::json!({
        "address": address,
        "completed": followed.stopped.is_none(),
        "events": followed.events.iter().map(event).collect::<Vec<_>>(),
        "stopped": followed.stopped.as_ref().map(event),
    });
    let text = serde_json::to_string_pretty(&report).context("cannot encode report.json")?;
    super::write_atomically(&path, text.as_bytes())
}

/// `trex_cell::follow` on the real arm, printing what happens as it happens. Time the
/// trajectory's clock did not count (the gripper closing or opening, the host scheduled late)
/// delays the rest of the trajectory: `trex_cell::move_to` plays a segment begun late, late.
fn follow(robot: &mut UrRobot, trajectory: &PlanTrajectory) -> Followed {
    use trex_trajectory::GripperCommand;
    let mut followed = Followed {
        events: Vec::new(),
        stopped: None,
    };
    let mut previous: Option<trex_trajectory::Waypoint> = None;
    for stage in &trajectory.stages {
        for w in &stage.waypoints {
            let from = previous
                .take()
                .unwrap_or_else(|| trex_cell::at_rest_here(robot, w));
            let mut notices = Vec::new();
            let moved = trex_cell::move_to(robot, &from, w, &mut notices, &mut |_| false);
            for n in notices {
                followed.events.push(told(n.time_s, &stage.name, n.what));
            }
            let before = robot.state().time_s;
            let gripped = moved.and_then(|_| match w.gripper {
                GripperCommand::Close => robot.close_gripper().map(|g| Some(g.to_string())),
                GripperCommand::Open => robot.open_gripper().map(|_| Some("opened".to_string())),
                GripperCommand::Hold => Ok(None),
            });
            match gripped {
                Ok(Some(what)) => followed.events.push(told(before, &stage.name, what)),
                Ok(None) => {}
                Err(e) => {
                    robot.stop();
                    followed.stopped = Some(told(before, &stage.name, e.to_string()));
                    return followed;
                }
            }
            previous = Some(w.clone());
        }
    }
    followed
}

/// An event on the robot, printed as it is recorded.
fn told(time_s: f64, stage: &str, what: String) -> Happened {
    println!("  {time_s:>8.3} s  {stage}: {what}");
    Happened {
        time_s,
        stage: stage.to_string(),
        what,
    }
}

/// The trajectory's duration, its fastest joint speed along the quintic segments, and the
/// joint (1-based).
fn summary(trajectory: &PlanTrajectory) -> (f64, f64, usize) {
    let waypoints: Vec<_> = trajectory
        .stages
        .iter()
        .flat_map(|s| &s.waypoints)
        .collect();
    let mut peak = (0.0, 1);
    for pair in waypoints.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        let span = b.time - a.time;
        let segment = trex_trajectory::motion::segment(a, b);
        let steps = ((span / 0.002).ceil() as usize).clamp(1, 100_000);
        for k in 0..=steps {
            let t = span * k as f64 / steps as f64;
            for (j, s) in segment.iter().enumerate() {
                let v = s.at(t).qd.abs();
                if v > peak.0 {
                    peak = (v, j + 1);
                }
            }
        }
        // A step between waypoints with no time between them is a jump.
        if span <= 0.0 {
            let jump = a
                .joints
                .iter()
                .zip(&b.joints)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max);
            if jump > 1e-9 {
                peak = (f64::INFINITY, 1);
            }
        }
    }
    let duration = match (waypoints.first(), waypoints.last()) {
        (Some(a), Some(b)) => b.time - a.time,
        _ => 0.0,
    };
    (duration, peak.0, peak.1)
}
