//! The one safety check every trajectory passes before any backend sees it: finite joint
//! values within the limits, poses that are FK of their joints, the TCP inside the workspace,
//! no scene or self collision at the waypoints and between them, joint speeds within limits.

use nalgebra::{Isometry3, Matrix4, Point3};
use trex_robot::Robot;

use crate::body::BodyModel;
use crate::collision::SceneView;
use crate::problem::Held;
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
    /// Largest joint step between waypoints (rad): more would leave the straight joint-space
    /// move between them unchecked.
    pub max_joint_step: f64,
    /// A waypoint pose may differ from FK of its joints by this much (each matrix entry).
    pub fk_tolerance: f64,
}

/// Where along a trajectory the safety check found a violation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Location {
    /// At waypoint `i` (counted in the checked waypoints).
    Waypoint(usize),
    /// At the joint-space midpoint of the move from waypoint `from` to waypoint `to`.
    Between { from: usize, to: usize },
}

impl std::fmt::Display for Location {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Location::Waypoint(i) => write!(f, "waypoint {i}"),
            Location::Between { from, to } => write!(f, "between waypoints {from} and {to}"),
        }
    }
}

/// The first violation the safety check found: where, and which rule it broke.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{at}: {violation}")]
pub struct SafetyError {
    pub at: Location,
    pub violation: Violation,
}

/// A rule of the safety check, broken.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum Violation {
    /// The waypoint has a different number of joint values than the robot has joints.
    #[error("{got} joint values for a {dof}-joint robot")]
    JointCount { got: usize, dof: usize },
    /// A joint value is NaN or infinite.
    #[error("joint {joint} is {value}")]
    NotFinite { joint: usize, value: f64 },
    /// A joint value is outside its limits (radians or metres).
    #[error("joint {joint} at {value:.4} rad is outside its limits [{lower:.4}, {upper:.4}]")]
    OutsideLimits {
        joint: usize,
        value: f64,
        lower: f64,
        upper: f64,
    },
    /// The waypoint's pose is not FK of its joints.
    #[error("pose[{row}][{column}] = {value} but FK of the joints gives {fk}")]
    NotFk {
        row: usize,
        column: usize,
        value: f64,
        fk: f64,
    },
    /// The TCP is outside the workspace box.
    #[error(
        "the TCP at [{:.3}, {:.3}, {:.3}] leaves the workspace [{:?}, {:?}]",
        .tcp[0], .tcp[1], .tcp[2], .min, .max
    )]
    Workspace {
        tcp: [f64; 3],
        min: [f64; 3],
        max: [f64; 3],
    },
    /// Two non-adjacent links are closer than the self margin.
    #[error("self collision between {links} (gap {gap:.4} m)")]
    SelfCollision {
        /// "link a and link b".
        links: String,
        gap: f64,
    },
    /// A link is closer to the scene than the scene margin.
    #[error("{link} is {distance:.4} m from the scene (at least {margin} m)")]
    Scene {
        link: String,
        distance: f64,
        margin: f64,
    },
    /// The held object is closer to the scene than the scene margin.
    #[error("the held {object} is {distance:.4} m from the scene (at least {margin} m)")]
    HeldObject {
        object: String,
        distance: f64,
        margin: f64,
    },
    /// A waypoint's time is before the previous one's (or NaN).
    #[error("time goes backwards ({time} s after {previous} s)")]
    TimeBackwards { time: f64, previous: f64 },
    /// A joint would have to move faster than its speed limit.
    #[error("joint {joint} moves at {speed:.3} rad/s (limit {limit:.3} rad/s)")]
    Speed {
        joint: usize,
        speed: f64,
        limit: f64,
    },
    /// A joint moves further between two waypoints than the check can vouch for.
    #[error("a joint moves {step:.3} rad from the previous waypoint (at most {max:.3})")]
    Step { step: f64, max: f64 },
}

impl Violation {
    fn at(self, at: Location) -> SafetyError {
        SafetyError {
            at,
            violation: self,
        }
    }
}

/// Checks `waypoints` (after `previous`, the last waypoint already accepted, if any); `Err`
/// carries the first violation, naming the waypoint.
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
) -> Result<(), SafetyError> {
    let mut frames = Vec::new();
    let mut centres = Vec::new();
    let mut last = previous;
    for (i, w) in waypoints.iter().enumerate() {
        let here = |v: Violation| v.at(Location::Waypoint(i));
        check_joint_values(robot, &w.joints).map_err(here)?;
        let tcp = world_from_base * robot.fk(&w.joints);
        check_pose_matches(&w.pose, &tcp, limits.fk_tolerance).map_err(here)?;
        check_workspace(&tcp, &limits.workspace).map_err(here)?;
        check_collision(
            robot,
            body,
            world_from_base,
            scene,
            held,
            &w.joints,
            limits,
            &mut frames,
            &mut centres,
        )
        .map_err(here)?;
        if let Some(prev) = last {
            check_speed(robot, prev, w).map_err(here)?;
            let step = max_step(&prev.joints, &w.joints);
            if step > limits.max_joint_step {
                return Err(here(Violation::Step {
                    step,
                    max: limits.max_joint_step,
                }));
            }
            // The move between waypoints is linear in joint space: check its middle too.
            let mid: Vec<f64> = prev
                .joints
                .iter()
                .zip(&w.joints)
                .map(|(a, b)| 0.5 * (a + b))
                .collect();
            check_collision(
                robot,
                body,
                world_from_base,
                scene,
                held,
                &mid,
                limits,
                &mut frames,
                &mut centres,
            )
            .map_err(|v| {
                v.at(Location::Between {
                    from: i.saturating_sub(1),
                    to: i,
                })
            })?;
        }
        last = Some(w);
    }
    Ok(())
}

fn check_joint_values(robot: &Robot, q: &[f64]) -> Result<(), Violation> {
    if q.len() != robot.dof() {
        return Err(Violation::JointCount {
            got: q.len(),
            dof: robot.dof(),
        });
    }
    for (j, (&v, &(lo, hi))) in q.iter().zip(robot.joint_limits()).enumerate() {
        if !v.is_finite() {
            return Err(Violation::NotFinite { joint: j, value: v });
        }
        if v < lo || v > hi {
            return Err(Violation::OutsideLimits {
                joint: j,
                value: v,
                lower: lo,
                upper: hi,
            });
        }
    }
    Ok(())
}

fn check_pose_matches(
    pose: &[[f64; 4]; 4],
    tcp: &Isometry3<f64>,
    tolerance: f64,
) -> Result<(), Violation> {
    let m: Matrix4<f64> = tcp.to_homogeneous();
    for (r, row) in pose.iter().enumerate() {
        for (c, v) in row.iter().enumerate() {
            let off = (v - m[(r, c)]).abs();
            // NaN entries fail too.
            if off.is_nan() || off > tolerance {
                return Err(Violation::NotFk {
                    row: r,
                    column: c,
                    value: *v,
                    fk: m[(r, c)],
                });
            }
        }
    }
    Ok(())
}

fn check_workspace(
    tcp: &Isometry3<f64>,
    workspace: &([f64; 3], [f64; 3]),
) -> Result<(), Violation> {
    let p = tcp.translation.vector;
    let (lo, hi) = workspace;
    for a in 0..3 {
        if p[a] < lo[a] || p[a] > hi[a] {
            return Err(Violation::Workspace {
                tcp: [p.x, p.y, p.z],
                min: *lo,
                max: *hi,
            });
        }
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn check_collision(
    robot: &Robot,
    body: &BodyModel,
    world_from_base: &Isometry3<f64>,
    scene: &SceneView,
    held: Option<&Held>,
    q: &[f64],
    limits: &SafetyLimits,
    frames: &mut Vec<Isometry3<f64>>,
    centres: &mut Vec<Point3<f64>>,
) -> Result<(), Violation> {
    body.world_spheres(robot, world_from_base, q, frames, centres);
    let (gap, pair) = body.self_distance(centres);
    if gap < limits.self_margin {
        let names = pair
            .map(|(a, b)| format!("{} and {}", body.spheres[a].link, body.spheres[b].link))
            .unwrap_or_default();
        return Err(Violation::SelfCollision { links: names, gap });
    }
    for (s, c) in body.spheres.iter().zip(centres.iter()) {
        let d = if s.chain_index == 0 {
            scene.signed_distance_above_table(c)
        } else {
            scene.signed_distance(c)
        } - s.radius;
        if d < limits.scene_margin {
            return Err(Violation::Scene {
                link: s.link.clone(),
                distance: d,
                margin: limits.scene_margin,
            });
        }
    }
    if let Some(held) = held {
        let tcp = world_from_base * robot.fk(q);
        for (c, r) in &held.spheres {
            let d = scene.sphere_distance(&(tcp * c), *r);
            if d < limits.scene_margin {
                return Err(Violation::HeldObject {
                    object: held.object.clone(),
                    distance: d,
                    margin: limits.scene_margin,
                });
            }
        }
    }
    Ok(())
}

fn check_speed(robot: &Robot, a: &Waypoint, b: &Waypoint) -> Result<(), Violation> {
    let dt = b.time - a.time;
    if dt.is_nan() || dt < 0.0 {
        return Err(Violation::TimeBackwards {
            time: b.time,
            previous: a.time,
        });
    }
    for (j, ((x, y), vmax)) in a
        .joints
        .iter()
        .zip(&b.joints)
        .zip(robot.max_joint_speed())
        .enumerate()
    {
        let dq = (y - x).abs();
        // A tiny relative slack: times are rounded to the nanosecond-scale of f64 sums.
        if dq > vmax * dt * (1.0 + 1e-9) + 1e-12 {
            let speed = if dt > 0.0 { dq / dt } else { f64::INFINITY };
            return Err(Violation::Speed {
                joint: j,
                speed,
                limit: *vmax,
            });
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
        let e = check(&fast, &scene).unwrap_err();
        assert!(matches!(e.violation, Violation::Speed { .. }), "{e}");
        assert!(e.to_string().starts_with("waypoint 1: joint "), "{e}");
        assert!(e.to_string().contains("rad/s"), "{e}");

        let mut lying = good.clone();
        lying[1].pose[0][3] += 0.01;
        let e = check(&lying, &scene).unwrap_err();
        assert_eq!(e.at, Location::Waypoint(1));
        assert!(
            matches!(
                e.violation,
                Violation::NotFk {
                    row: 0,
                    column: 3,
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("FK"), "{e}");

        let mut out = good.clone();
        out[1] = waypoint(&robot, vec![0.0, -1.5, 1.5, -1.5, -1.5, 7.0], 1.0);
        let e = check(&out, &scene).unwrap_err();
        assert!(
            matches!(e.violation, Violation::OutsideLimits { joint: 5, .. }),
            "{e}"
        );
        assert!(e.to_string().contains("limits"), "{e}");

        let mut jump = good.clone();
        let mut far = home.clone();
        far[0] += 1.0;
        jump[1] = waypoint(&robot, far, 10.0);
        let e = check(&jump, &scene).unwrap_err();
        assert!(matches!(e.violation, Violation::Step { .. }), "{e}");
        assert!(e.to_string().contains("moves"), "{e}");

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
        let e = check(&good, &blocked).unwrap_err();
        assert!(matches!(e.violation, Violation::Scene { .. }), "{e}");
        assert!(e.to_string().contains("from the scene"), "{e}");
    }
}
