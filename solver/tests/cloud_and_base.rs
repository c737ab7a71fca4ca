//! The same pick-and-place against a point cloud (as a depth frame gives) instead of shapes,
//! with the robot base away from the world origin.

mod common;

use common::*;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use trex_robot::Robot;
use trex_solver::{CollisionWorld, GripperCommand, SolverOptions, solve_plan};

/// Points on the visible surfaces of a 5 cm block (top and sides) every 5 mm.
fn block_surface(centre: Point3<f64>) -> Vec<Point3<f64>> {
    let h = 0.025;
    let mut points = Vec::new();
    let steps = 11;
    for i in 0..steps {
        for j in 0..steps {
            let u = -h + 2.0 * h * i as f64 / (steps - 1) as f64;
            let v = -h + 2.0 * h * j as f64 / (steps - 1) as f64;
            points.push(centre + Vector3::new(u, v, h));
            points.push(centre + Vector3::new(u, h, v));
            points.push(centre + Vector3::new(u, -h, v));
            points.push(centre + Vector3::new(h, u, v));
            points.push(centre + Vector3::new(-h, u, v));
        }
    }
    points
}

#[test]
fn pick_and_place_against_a_cloud_with_the_base_moved() {
    let robot = Robot::ur5e();
    let p = pick_and_place();
    let red = Point3::new(0.45, -0.15, 0.025);
    let green = Point3::new(0.40, 0.20, 0.025);
    let mut cloud = block_surface(red);
    cloud.extend(block_surface(green));
    let world = CollisionWorld::empty().with_table(0.0).with_cloud(cloud);
    // The base sits 10 cm behind and turned 0.2 rad: world and base frames differ.
    let world_from_base = Isometry3::from_parts(
        Translation3::new(-0.1, 0.02, 0.0),
        UnitQuaternion::from_euler_angles(0.0, 0.0, 0.2),
    );
    let options = SolverOptions::default();
    let starts = random_starts(&robot, &CollisionWorld::empty().with_table(0.0), 5, 21);
    for (i, q) in starts.iter().enumerate() {
        let t = solve_plan(
            &robot,
            &world_from_base,
            q,
            &p.plan,
            &p.reps,
            &world,
            &options,
        )
        .unwrap();
        assert!(
            t.complete,
            "trial {i}: {:?}",
            t.stages
                .iter()
                .map(|s| (&s.status, &s.report.reason))
                .collect::<Vec<_>>()
        );
        // Poses are world poses: FK in the base frame, then the base pose.
        for s in &t.stages {
            for w in &s.waypoints {
                let m = (world_from_base * robot.fk(&w.joints)).to_homogeneous();
                for r in 0..4 {
                    for c in 0..4 {
                        assert!((w.pose[r][c] - m[(r, c)]).abs() < 1e-9);
                    }
                }
            }
        }
        let pose = |w: &trex_solver::Waypoint| world_from_base * robot.fk(&w.joints);
        let grasp = pose(t.stages[0].waypoints.last().unwrap());
        let release = pose(t.stages[1].waypoints.last().unwrap());
        let placed = release * grasp.inverse() * red;
        assert!(
            (placed - (green + Vector3::new(0.0, 0.0, 0.05))).norm() < 2e-3,
            "{placed}"
        );
        assert_eq!(
            t.stages[1].waypoints.last().unwrap().gripper,
            GripperCommand::Open
        );
        // The green block's points are not excluded: the place keeps clear of them.
        assert!(
            t.stages[1]
                .report
                .min_collision_distance
                .is_some_and(|d| d >= 0.0)
        );
    }
}
