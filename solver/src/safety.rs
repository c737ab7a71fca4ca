//! The one safety check every trajectory passes before any backend sees it, whatever produced
//! it: finite joint values within the limits, poses that are FK of their joints, the TCP inside
//! the workspace; the motion between waypoints — the quintic Hermite segments of
//! [`trex_trajectory::motion`], what the executor follows — within the joint position,
//! velocity, acceleration and jerk limits everywhere (exact per segment), starting and ending
//! at rest; and no scene or self collision anywhere along it, proven continuously (see
//! `solver/src/sweep.rs`): at every waypoint within the margins, between waypoints within the
//! margins less [`SafetyLimits::sweep_tolerance`].

use nalgebra::{Isometry3, Matrix4};
use trex_robot::Robot;
use trex_trajectory::motion::{Quintic, segment};

use crate::body::BodyModel;
use crate::collision::SceneView;
use crate::problem::{Held, SolverOptions};
use crate::sweep::{Mover, Probe, Required};
use crate::timing::{MotionLimits, TimingError};
use crate::trajectory::Waypoint;

/// What the check allows.
#[derive(Clone, Debug, PartialEq)]
pub struct SafetyLimits {
    /// TCP box in the world frame (min, max corners).
    pub workspace: ([f64; 3], [f64; 3]),
    /// Smallest signed distance to the scene allowed (0: touching, never inside).
    pub scene_margin: f64,
    /// Smallest gap between non-adjacent links allowed.
    pub self_margin: f64,
    /// Largest joint step between waypoints (rad): more is an IK branch flip, not a motion.
    pub max_joint_step: f64,
    /// A waypoint pose may differ from FK of its joints by this much (each matrix entry).
    pub fk_tolerance: f64,
    /// Joint velocity, acceleration and jerk limits the whole motion keeps.
    pub motion: MotionLimits,
    /// Between waypoints the clearances are proven to within this (metres) of the margins.
    pub sweep_tolerance: f64,
}

/// The sweep between waypoints is proven to within this of the margins (metres).
pub const SWEEP_TOLERANCE: f64 = 5e-4;

/// Limits are met within this relative slack (the timing's own rounding).
const LIMIT_SLACK: f64 = 1e-6;

impl SafetyLimits {
    /// The solver's gate: the robot's URDF velocity limits (not the fraction the timing plans
    /// at) and `options`' acceleration and jerk limits, contact up to `contact_tolerance`
    /// (penetration never), no self contact.
    pub fn for_options(
        robot: &Robot,
        options: &SolverOptions,
        contact_tolerance: f64,
    ) -> Result<SafetyLimits, TimingError> {
        Ok(SafetyLimits {
            workspace: options.workspace,
            scene_margin: -contact_tolerance,
            self_margin: 0.0,
            max_joint_step: options.max_joint_step,
            fk_tolerance: 1e-9,
            motion: MotionLimits::for_robot(robot, &options.motion)?,
            sweep_tolerance: SWEEP_TOLERANCE,
        })
    }
}

/// The scene a stage's motion is checked against: `approach` until `contact` says otherwise —
/// from that time on (a push or press: the part of the stage where the constraints make
/// contact) the scene without the pushed objects.
#[derive(Clone, Copy)]
pub struct GateScenes<'a> {
    /// The scene before contact (and throughout, without `contact`).
    pub approach: &'a SceneView,
    /// From this time (seconds from the plan's start) on, this scene.
    pub contact: Option<(f64, &'a SceneView)>,
}

impl<'a> GateScenes<'a> {
    /// One scene throughout.
    pub fn one(scene: &'a SceneView) -> GateScenes<'a> {
        GateScenes {
            approach: scene,
            contact: None,
        }
    }

    /// The scene a motion ending at `time` is checked in.
    fn at(&self, time: f64) -> &'a SceneView {
        match self.contact {
            Some((from, scene)) if time > from => scene,
            _ => self.approach,
        }
    }
}

/// Checks `waypoints` (after `previous`, the last waypoint already accepted, if any) in one
/// scene; `Err` carries the first violation, naming the waypoint (and for the motion's limits
/// the joint, the time and the value).
#[allow(clippy::too_many_arguments)]
pub fn check_trajectory(
    robot: &Robot,
    body: &BodyModel,
    world_from_base: &Isometry3<f64>,
    scene: &SceneView,
    held: Option<&Held>,
    waypoints: &[Waypoint],
    previous: Option<&Waypoint>,
    limits: &SafetyLimits,
) -> Result<(), String> {
    check_trajectory_in(
        robot,
        body,
        world_from_base,
        GateScenes::one(scene),
        held,
        waypoints,
        previous,
        limits,
    )
}

/// [`check_trajectory`] with the scene changing at contact.
#[allow(clippy::too_many_arguments)]
pub fn check_trajectory_in(
    robot: &Robot,
    body: &BodyModel,
    world_from_base: &Isometry3<f64>,
    scenes: GateScenes<'_>,
    held: Option<&Held>,
    waypoints: &[Waypoint],
    previous: Option<&Waypoint>,
    limits: &SafetyLimits,
) -> Result<(), String> {
    let dof = robot.dof();
    if limits.motion.dof() != dof {
        return Err(format!(
            "motion limits for {} joints, the robot has {dof}",
            limits.motion.dof()
        ));
    }
    let mut mover = Mover::new(robot, body, world_from_base, held);
    let mut last: Option<(&Waypoint, Probe)> = None;
    if let Some(p) = previous {
        check_joint_values(robot, &p.joints).map_err(|e| format!("previous waypoint: {e}"))?;
        let probe = mover.probe(scenes.at(p.time), &p.joints);
        last = Some((p, probe));
    }
    for (i, w) in waypoints.iter().enumerate() {
        let at = |e: String| format!("waypoint {i} (t = {:.3} s): {e}", w.time);
        check_joint_values(robot, &w.joints).map_err(at)?;
        check_rates(w, &limits.motion).map_err(at)?;
        let tcp = world_from_base * robot.fk(&w.joints);
        check_pose_matches(&w.pose, &tcp, limits.fk_tolerance).map_err(at)?;
        check_workspace(&tcp, &limits.workspace).map_err(at)?;
        let scene = scenes.at(w.time);
        let probe = mover.probe(scene, &w.joints);
        check_clearance(&mover, &probe, limits).map_err(at)?;
        match &last {
            None => {
                if !at_rest(w) {
                    return Err(at("the motion does not start at rest".into()));
                }
            }
            Some((prev, prev_probe)) => {
                let between = |e: String| {
                    format!(
                        "between waypoints {} and {i} (t = {:.3}–{:.3} s): {e}",
                        i as isize - 1,
                        prev.time,
                        w.time
                    )
                };
                let step = max_step(&prev.joints, &w.joints);
                if step > limits.max_joint_step {
                    return Err(at(format!(
                        "a joint moves {step:.3} rad from the previous waypoint (at most {:.3})",
                        limits.max_joint_step
                    )));
                }
                let segments = check_segment(robot, prev, w, &limits.motion).map_err(between)?;
                if let Some(segments) = segments {
                    // Re-probe the previous waypoint in this segment's scene if it changed.
                    let start = if std::ptr::eq(scenes.at(prev.time), scene) {
                        prev_probe.clone()
                    } else {
                        mover.probe(scene, &prev.joints)
                    };
                    check_sweep(&mut mover, scene, prev, &start, &probe, &segments, limits)
                        .map_err(between)?;
                }
            }
        }
        last = Some((w, probe));
    }
    if let Some(w) = waypoints.last()
        && !at_rest(w)
    {
        return Err(format!(
            "waypoint {} (t = {:.3} s): the motion does not end at rest",
            waypoints.len() - 1,
            w.time
        ));
    }
    Ok(())
}

fn at_rest(w: &Waypoint) -> bool {
    w.velocity.iter().chain(&w.acceleration).all(|v| *v == 0.0)
}

/// The waypoint's own velocities and accelerations: one per joint (or none), finite, within
/// the limits.
fn check_rates(w: &Waypoint, limits: &MotionLimits) -> Result<(), String> {
    for (what, values, bounds, unit) in [
        ("velocity", &w.velocity, &limits.velocity, "rad/s"),
        (
            "acceleration",
            &w.acceleration,
            &limits.acceleration,
            "rad/s²",
        ),
    ] {
        if !values.is_empty() && values.len() != w.joints.len() {
            return Err(format!(
                "{} {what} values for {} joints",
                values.len(),
                w.joints.len()
            ));
        }
        for (j, (v, limit)) in values.iter().zip(bounds).enumerate() {
            if !v.is_finite() || v.abs() > limit * (1.0 + LIMIT_SLACK) {
                return Err(format!(
                    "joint {j}'s {what} is {v:.4} {unit} (limit {limit:.4} {unit})"
                ));
            }
        }
    }
    Ok(())
}

/// The motion from `a` to `b` per joint, checked against the position, velocity,
/// acceleration and jerk limits; `None` when no time passes (then nothing may change).
fn check_segment(
    robot: &Robot,
    a: &Waypoint,
    b: &Waypoint,
    limits: &MotionLimits,
) -> Result<Option<Vec<Quintic>>, String> {
    let dt = b.time - a.time;
    if dt.is_nan() || dt < 0.0 {
        return Err(format!(
            "time goes backwards ({} s after {} s)",
            b.time, a.time
        ));
    }
    if dt == 0.0 {
        let same = |x: &[f64], y: &[f64], tolerance: f64| {
            (0..a.joints.len()).all(|j| {
                let (u, v) = (x.get(j).unwrap_or(&0.0), y.get(j).unwrap_or(&0.0));
                (u - v).abs() <= tolerance
            })
        };
        if same(&a.joints, &b.joints, 1e-12)
            && same(&a.velocity, &b.velocity, 1e-9)
            && same(&a.acceleration, &b.acceleration, 1e-9)
        {
            return Ok(None);
        }
        return Err(format!(
            "the joints jump at t = {:.3} s (two different states at one time)",
            a.time
        ));
    }
    let segments = segment(a, b);
    let names = ["moves at", "accelerates at", "has a jerk of"];
    let units = ["rad/s", "rad/s²", "rad/s³"];
    for (j, s) in segments.iter().enumerate() {
        let bounds = [limits.velocity[j], limits.acceleration[j], limits.jerk[j]];
        for order in 0..3 {
            let (value, tau) = s.max_abs(order + 1);
            if value > bounds[order] * (1.0 + LIMIT_SLACK) {
                return Err(format!(
                    "joint {j} {} {value:.3} {} at t = {:.3} s (limit {:.3} {})",
                    names[order],
                    units[order],
                    a.time + tau,
                    bounds[order],
                    units[order]
                ));
            }
        }
        let (lo, hi) = robot.joint_limits()[j];
        let (low, high) = s.range(0);
        if low < lo || high > hi {
            return Err(format!(
                "joint {j} reaches {:.4} rad between {:.3} and {:.3} s, outside its limits [{lo:.4}, {hi:.4}]",
                if low < lo { low } else { high },
                a.time,
                b.time
            ));
        }
    }
    Ok(Some(segments))
}

/// The sweep from `a` to `b` (probes `start`, `end`) proven clear: each joint travels at most
/// its largest speed times the duration.
#[allow(clippy::too_many_arguments)]
fn check_sweep(
    mover: &mut Mover<'_>,
    scene: &SceneView,
    a: &Waypoint,
    start: &Probe,
    end: &Probe,
    segments: &[Quintic],
    limits: &SafetyLimits,
) -> Result<(), String> {
    let dt = segments.first().map_or(0.0, |s| s.duration);
    let travel: Vec<f64> = segments.iter().map(|s| s.max_abs(1).0 * dt).collect();
    let required = |_: &Probe| Required {
        scene: limits.scene_margin,
        own: limits.self_margin,
    };
    let at = |lambda: f64| -> Vec<f64> { segments.iter().map(|s| s.at(lambda * dt).q).collect() };
    mover
        .prove(
            scene,
            start,
            end,
            &travel,
            limits.sweep_tolerance,
            &required,
            &at,
        )
        .map(|_| ())
        .map_err(|breach| {
            let t = a.time + breach.at * dt;
            match clearance_problem(mover, &breach.probe, limits) {
                Some(e) => format!("at t = {t:.3} s {e}"),
                None => format!("at t = {t:.3} s the sweep comes too close"),
            }
        })
}

fn check_clearance(mover: &Mover<'_>, probe: &Probe, limits: &SafetyLimits) -> Result<(), String> {
    match clearance_problem(mover, probe, limits) {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

fn clearance_problem(mover: &Mover<'_>, probe: &Probe, limits: &SafetyLimits) -> Option<String> {
    let (gap, pair) = probe.min_self();
    if gap < limits.self_margin {
        return Some(format!(
            "self collision between {} (gap {gap:.4} m)",
            mover.pair_name(pair)
        ));
    }
    let (d, sphere) = probe.min_scene();
    if d < limits.scene_margin {
        return Some(format!(
            "{} is {d:.4} m from the scene (at least {} m)",
            mover.sphere_name(sphere),
            limits.scene_margin
        ));
    }
    None
}

fn check_joint_values(robot: &Robot, q: &[f64]) -> Result<(), String> {
    if q.len() != robot.dof() {
        return Err(format!(
            "{} joint values for a {}-joint robot",
            q.len(),
            robot.dof()
        ));
    }
    for (j, (&v, &(lo, hi))) in q.iter().zip(robot.joint_limits()).enumerate() {
        if !v.is_finite() {
            return Err(format!("joint {j} is {v}"));
        }
        if v < lo || v > hi {
            return Err(format!(
                "joint {j} at {v:.4} rad is outside its limits [{lo:.4}, {hi:.4}]"
            ));
        }
    }
    Ok(())
}

fn check_pose_matches(
    pose: &[[f64; 4]; 4],
    tcp: &Isometry3<f64>,
    tolerance: f64,
) -> Result<(), String> {
    let m: Matrix4<f64> = tcp.to_homogeneous();
    for (r, row) in pose.iter().enumerate() {
        for (c, v) in row.iter().enumerate() {
            let off = (v - m[(r, c)]).abs();
            // NaN entries fail too.
            if off.is_nan() || off > tolerance {
                return Err(format!(
                    "pose[{r}][{c}] = {v} but FK of the joints gives {}",
                    m[(r, c)]
                ));
            }
        }
    }
    Ok(())
}

fn check_workspace(tcp: &Isometry3<f64>, workspace: &([f64; 3], [f64; 3])) -> Result<(), String> {
    let p = tcp.translation.vector;
    let (lo, hi) = workspace;
    for a in 0..3 {
        if p[a] < lo[a] || p[a] > hi[a] {
            return Err(format!(
                "the TCP at [{:.3}, {:.3}, {:.3}] leaves the workspace [{:?}, {:?}]",
                p.x, p.y, p.z, lo, hi
            ));
        }
    }
    Ok(())
}

fn max_step(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::collision::{CollisionWorld, Shape};
    use crate::pose::to_rows;
    use crate::trajectory::GripperCommand;

    fn waypoint(robot: &Robot, q: Vec<f64>, time: f64) -> Waypoint {
        Waypoint {
            pose: to_rows(&robot.fk(&q)),
            gripper: GripperCommand::Hold,
            joints: q,
            velocity: Vec::new(),
            acceleration: Vec::new(),
            time,
        }
    }

    fn limits() -> SafetyLimits {
        SafetyLimits {
            workspace: ([-1.2, -1.2, -0.05], [1.2, 1.2, 1.3]),
            scene_margin: 0.0,
            self_margin: 0.0,
            max_joint_step: 0.35,
            fk_tolerance: 1e-9,
            motion: MotionLimits::for_robot(&Robot::ur5e(), &Default::default()).unwrap(),
            sweep_tolerance: SWEEP_TOLERANCE,
        }
    }

    #[test]
    fn accepts_a_slow_clear_motion_and_refuses_each_violation() {
        let robot = Robot::ur5e();
        let body = BodyModel::new(&robot);
        let world = CollisionWorld::empty().with_table(0.0);
        let scene = world.view(&[]);
        let base = Isometry3::identity();
        let home = robot.home();
        let mut moved = home.clone();
        moved[0] += 0.2;
        let good = vec![
            waypoint(&robot, home.clone(), 0.0),
            waypoint(&robot, moved.clone(), 1.0),
        ];
        let check = |w: &[Waypoint], scene: &SceneView| {
            check_trajectory(&robot, &body, &base, scene, None, w, None, &limits())
        };
        assert_eq!(check(&good, &scene), Ok(()));

        let mut fast = good.clone();
        fast[1].time = 0.01;
        assert!(check(&fast, &scene).unwrap_err().contains("rad/s"));

        let mut lying = good.clone();
        lying[1].pose[0][3] += 0.01;
        assert!(check(&lying, &scene).unwrap_err().contains("FK"));

        let mut out = good.clone();
        out[1] = waypoint(&robot, vec![0.0, -1.5, 1.5, -1.5, -1.5, 7.0], 1.0);
        assert!(check(&out, &scene).unwrap_err().contains("limits"));

        let mut jump = good.clone();
        let mut far = home.clone();
        far[0] += 1.0;
        jump[1] = waypoint(&robot, far, 10.0);
        assert!(check(&jump, &scene).unwrap_err().contains("moves"));

        // A box where the hand is.
        let tcp = robot.fk(&moved);
        let blocked = CollisionWorld::empty()
            .with_shape(
                None,
                tcp,
                Shape::Box {
                    half_extents: [0.05; 3],
                },
            )
            .view(&[]);
        assert!(
            check(&good, &blocked)
                .unwrap_err()
                .contains("from the scene")
        );
    }

    /// The motion's limits hold between waypoints, not only at them; a refusal names the
    /// joint, the time and the value.
    #[test]
    fn refuses_motions_a_real_arm_cannot_follow() {
        let robot = Robot::ur5e();
        let body = BodyModel::new(&robot);
        let scene = CollisionWorld::empty().with_table(0.0).view(&[]);
        let base = Isometry3::identity();
        let home = robot.home();
        let to = |dq: f64| {
            let mut q = home.clone();
            q[0] += dq;
            q
        };
        let check = |w: &[Waypoint]| {
            check_trajectory(&robot, &body, &base, &scene, None, w, None, &limits())
        };
        // Rest to rest, 0.2 rad in 0.3 s: peak acceleration 10/√3 · 0.2 / 0.09 = 12.8 rad/s².
        let hasty = [
            waypoint(&robot, home.clone(), 0.0),
            waypoint(&robot, to(0.2), 0.3),
        ];
        let e = check(&hasty).unwrap_err();
        assert!(e.contains("joint 0 accelerates at 12.830 rad/s²"), "{e}");
        assert!(e.contains("t = 0.") && e.contains("limit 5.000"), "{e}");
        // 0.02 rad in 0.2 s: gentle, but the jerk is 60 · 0.02 / 0.008 = 150 rad/s³.
        let jerky = [
            waypoint(&robot, home.clone(), 0.0),
            waypoint(&robot, to(0.02), 0.2),
        ];
        let e = check(&jerky).unwrap_err();
        assert!(
            e.contains("joint 0 has a jerk of 150.000 rad/s³ at t = 0.000 s"),
            "{e}"
        );
        // Starting or ending in motion.
        let mut moving = [
            waypoint(&robot, home.clone(), 0.0),
            waypoint(&robot, to(0.2), 2.0),
        ];
        moving[0].velocity = vec![0.1, 0.0, 0.0, 0.0, 0.0, 0.0];
        assert!(check(&moving).unwrap_err().contains("start at rest"));
        moving[0].velocity.clear();
        moving[1].velocity = vec![0.1, 0.0, 0.0, 0.0, 0.0, 0.0];
        assert!(check(&moving).unwrap_err().contains("end at rest"));
        // A waypoint's own velocity beyond the limit.
        moving[1].velocity = vec![0.0, 4.0, 0.0, 0.0, 0.0, 0.0];
        let e = check(&moving).unwrap_err();
        assert!(e.contains("joint 1's velocity is 4.0000 rad/s"), "{e}");
    }

    /// A thin obstacle between two waypoints that are clear, with their midpoint clear too
    /// (the check of old looked there and nowhere else): the sweep is refused.
    #[test]
    fn the_sweep_between_waypoints_is_checked() {
        let robot = Robot::ur5e();
        let body = BodyModel::new(&robot);
        let base = Isometry3::identity();
        let (mut a, mut b) = (robot.home(), robot.home());
        a[0] = -0.6;
        b[0] = 0.6;
        let mid = |t: f64| -> Vec<f64> { a.iter().zip(&b).map(|(x, y)| x + (y - x) * t).collect() };
        let flange = robot.link_frames(&mid(0.3))[robot.dof()];
        let scene = CollisionWorld::empty()
            .with_shape(
                None,
                flange.translation.into(),
                Shape::Sphere { radius: 0.004 },
            )
            .view(&[]);
        let w = [
            waypoint(&robot, a.clone(), 0.0),
            waypoint(&robot, b.clone(), 4.0),
        ];
        let mut frames = Vec::new();
        let mut centres = Vec::new();
        for q in [&a, &b, &mid(0.5)] {
            body.world_spheres(&robot, &base, q, &mut frames, &mut centres);
            let clear = body
                .spheres
                .iter()
                .zip(&centres)
                .all(|(s, c)| scene.signed_distance(c) > s.ball.radius);
            assert!(clear);
        }
        // One long segment: its ends and middle alone would say it is clear.
        let long = SafetyLimits {
            max_joint_step: 2.0,
            ..limits()
        };
        let e = check_trajectory(&robot, &body, &base, &scene, None, &w, None, &long).unwrap_err();
        assert!(e.starts_with("between waypoints 0 and 1"), "{e}");
        assert!(e.contains("from the scene"), "{e}");
    }
}
