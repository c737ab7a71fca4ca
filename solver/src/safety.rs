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
) -> Result<(), String> {
    let mut frames = Vec::new();
    let mut centres = Vec::new();
    let mut last = previous;
    for (i, w) in waypoints.iter().enumerate() {
        check_joint_values(robot, &w.joints).map_err(|e| format!("waypoint {i}: {e}"))?;
        let tcp = world_from_base * robot.fk(&w.joints);
        check_pose_matches(&w.pose, &tcp, limits.fk_tolerance)
            .map_err(|e| format!("waypoint {i}: {e}"))?;
        check_workspace(&tcp, &limits.workspace).map_err(|e| format!("waypoint {i}: {e}"))?;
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
        .map_err(|e| format!("waypoint {i}: {e}"))?;
        if let Some(prev) = last {
            check_speed(robot, prev, w).map_err(|e| format!("waypoint {i}: {e}"))?;
            let step = max_step(&prev.joints, &w.joints);
            if step > limits.max_joint_step {
                return Err(format!(
                    "waypoint {i}: a joint moves {step:.3} rad from the previous waypoint (at most {:.3})",
                    limits.max_joint_step
                ));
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
            .map_err(|e| format!("between waypoints {} and {i}: {e}", i.saturating_sub(1)))?;
        }
        last = Some(w);
    }
    Ok(())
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
) -> Result<(), String> {
    body.world_spheres(robot, world_from_base, q, frames, centres);
    let (gap, pair) = body.self_distance(centres);
    if gap < limits.self_margin {
        let names = pair
            .map(|(a, b)| format!("{} and {}", body.spheres[a].link, body.spheres[b].link))
            .unwrap_or_default();
        return Err(format!("self collision between {names} (gap {gap:.4} m)"));
    }
    for (s, c) in body.spheres.iter().zip(centres.iter()) {
        let d = if s.chain_index == 0 {
            scene.signed_distance_above_table(c)
        } else {
            scene.signed_distance(c)
        } - s.radius;
        if d < limits.scene_margin {
            return Err(format!(
                "{} is {d:.4} m from the scene (at least {} m)",
                s.link, limits.scene_margin
            ));
        }
    }
    if let Some(held) = held {
        let tcp = world_from_base * robot.fk(q);
        for (c, r) in &held.spheres {
            let d = scene.sphere_distance(&(tcp * c), *r);
            if d < limits.scene_margin {
                return Err(format!(
                    "the held {} is {d:.4} m from the scene (at least {} m)",
                    held.object, limits.scene_margin
                ));
            }
        }
    }
    Ok(())
}

fn check_speed(robot: &Robot, a: &Waypoint, b: &Waypoint) -> Result<(), String> {
    let dt = b.time - a.time;
    if dt.is_nan() || dt < 0.0 {
        return Err(format!(
            "time goes backwards ({} s after {} s)",
            b.time, a.time
        ));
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
            return Err(format!(
                "joint {j} moves at {speed:.3} rad/s (limit {vmax:.3} rad/s)"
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
}
