//! Forward kinematics of the bundled UR5e URDF against the published DH model, and the model's
//! other promises (limits, home, gripper frame, collision shapes, Jacobian).

use std::f64::consts::{FRAC_PI_2, PI};

use trex_robot::{
    CollisionShape, Isometry3, Point3, Robot, SeededRng, UR5E_URDF, Vector3, XorShift64, dh_fk_ur5e,
};

fn ur5e_to(tip: &str) -> Robot {
    Robot::from_urdf_str(UR5E_URDF, "base_link", tip).expect("bundled URDF loads")
}

fn errors(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    (
        (a.translation.vector - b.translation.vector).norm(),
        a.rotation.angle_to(&b.rotation),
    )
}

#[test]
fn urdf_fk_matches_the_dh_model_at_1000_random_joint_vectors() {
    let robot = ur5e_to("tool0");
    assert_eq!(robot.dof(), 6);
    let mut rng = XorShift64::new(1);
    let (mut worst_p, mut worst_r) = (0.0f64, 0.0f64);
    for _ in 0..1000 {
        let q = robot.random_joints(&mut rng);
        let q6: [f64; 6] = q.clone().try_into().unwrap();
        let (dp, dr) = errors(&robot.fk(&q), &dh_fk_ur5e(&q6));
        worst_p = worst_p.max(dp);
        worst_r = worst_r.max(dr);
    }
    println!("URDF vs DH over 1000 random q: worst {worst_p:.2e} m, {worst_r:.2e} rad");
    assert!(worst_p < 1e-4, "position differs by {worst_p} m");
    assert!(worst_r < 1e-6, "rotation differs by {worst_r} rad");
}

#[test]
fn tool0_is_wrist_3_link_and_the_dh_base_is_base() {
    // The two ROS-Industrial conventions dh_fk_ur5e relies on, checked on the URDF itself.
    let mut rng = XorShift64::new(2);
    let wrist3 = ur5e_to("wrist_3_link");
    let tool0 = ur5e_to("tool0");
    let q = wrist3.random_joints(&mut rng);
    let (dp, dr) = errors(&wrist3.fk(&q), &tool0.fk(&q));
    assert!(dp < 1e-12 && dr < 1e-9, "{dp} {dr}");

    // base_link_inertia is the DH base frame (base_link turned 180° about z).
    let base = Robot::from_urdf_str(UR5E_URDF, "base_link_inertia", "tool0").unwrap();
    let q6: [f64; 6] = q.clone().try_into().unwrap();
    let dh = trex_robot::dh_fk(&trex_robot::UrParams::UR5E, &q6);
    let (dp, dr) = errors(&base.fk(&q), &dh);
    assert!(dp < 1e-12 && dr < 1e-9, "{dp} {dr}");
}

#[test]
fn ur5e_limits_speeds_and_names() {
    let robot = Robot::ur5e();
    assert_eq!(
        robot.joint_names(),
        [
            "shoulder_pan_joint",
            "shoulder_lift_joint",
            "elbow_joint",
            "wrist_1_joint",
            "wrist_2_joint",
            "wrist_3_joint"
        ]
    );
    for (i, &(lo, hi)) in robot.joint_limits().iter().enumerate() {
        let bound = if i == 2 { PI } else { 2.0 * PI };
        assert!(
            (lo + bound).abs() < 1e-12 && (hi - bound).abs() < 1e-12,
            "joint {i}"
        );
    }
    assert!(
        robot
            .max_joint_speed()
            .iter()
            .all(|&v| (v - PI).abs() < 1e-12)
    );
    assert!(robot.has_closed_form());
    assert_eq!(robot.base_link(), "base_link");
    assert_eq!(robot.tip_link(), "tcp");
    assert!(robot.within_limits(&robot.home()));
    assert!(!robot.within_limits(&[0.0; 5]));
    assert!(!robot.within_limits(&[0.0, 0.0, 3.2, 0.0, 0.0, 0.0]));
    assert!(!robot.within_limits(&[f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0]));
}

#[test]
fn home_points_the_gripper_down_with_the_tcp_below_tool0() {
    let robot = Robot::ur5e();
    let home = robot.home();
    assert_eq!(
        home,
        vec![0.0, -FRAC_PI_2, FRAC_PI_2, -FRAC_PI_2, -FRAC_PI_2, 0.0]
    );
    let tcp = robot.fk(&home);
    let approach = tcp.rotation * Vector3::z();
    assert!(
        (approach - -Vector3::z()).norm() < 1e-9,
        "approach {approach:?}"
    );
    // Gripper: tcp is 0.135 m out along tool0's z.
    let tool0 = ur5e_to("tool0").fk(&home);
    let offset = tool0.inverse() * tcp;
    assert!((offset.translation.vector - Vector3::new(0.0, 0.0, 0.135)).norm() < 1e-12);
    assert!(offset.rotation.angle() < 1e-12);
    println!("home TCP at {:?}", tcp.translation.vector);
    assert!(tcp.translation.z > 0.2 && tcp.translation.z < 0.8);
}

#[test]
fn collision_shapes_cover_every_link_and_ride_on_the_right_frames() {
    let robot = Robot::ur5e();
    let on = |link: &str| -> Vec<usize> {
        robot
            .collision()
            .iter()
            .filter(|c| c.link == link)
            .map(|c| c.chain_index)
            .collect()
    };
    assert_eq!(on("base_link_inertia"), [0]);
    assert_eq!(on("shoulder_link"), [1]);
    assert_eq!(on("upper_arm_link"), [2, 2]);
    assert_eq!(on("forearm_link"), [3, 3]);
    assert_eq!(on("wrist_1_link"), [4]);
    assert_eq!(on("wrist_2_link"), [5]);
    assert_eq!(on("wrist_3_link"), [6]);
    assert_eq!(on("gripper_base_link"), [6, 6]);
    assert_eq!(on("gripper_left_finger"), [6]);
    assert_eq!(on("gripper_right_finger"), [6]);
    assert!(robot.mesh_collisions_ignored().is_empty());

    // The fingers (frozen open) straddle the TCP: 0.0485 m either side along its y axis,
    // 0.01 m behind it.
    let q = robot.home();
    let frames = robot.link_frames(&q);
    assert_eq!(frames.len(), 7);
    let tcp = robot.fk(&q);
    for c in robot
        .collision()
        .iter()
        .filter(|c| c.link.contains("finger"))
    {
        let centre = (frames[c.chain_index] * c.origin).translation.vector;
        let local = tcp.inverse_transform_point(&centre.into());
        assert!((local.y.abs() - 0.0485).abs() < 1e-9, "{local:?}");
        assert!(
            (local.z + 0.01).abs() < 1e-9 && local.x.abs() < 1e-9,
            "{local:?}"
        );
        let CollisionShape::Box { half_extents } = c.shape else {
            panic!("finger is a box")
        };
        // Inner faces 0.0425 m from the axis: the 0.085 m opening.
        assert!((local.y.abs() - half_extents.y - 0.0425).abs() < 1e-9);
    }
    // At a measured opening the fingers close symmetrically: their inner faces that far
    // apart, the centres still 0.01 m behind the TCP; no opening given is fully open.
    for opening in [0.0, 0.02, 0.085] {
        let mut faces = Vec::new();
        for c in robot.collision().iter().filter(|c| c.finger.is_some()) {
            let centre = (frames[c.chain_index] * c.origin_at_opening(Some(opening)))
                .translation
                .vector;
            let local = tcp.inverse_transform_point(&centre.into());
            let CollisionShape::Box { half_extents } = c.shape else {
                panic!("finger is a box")
            };
            faces.push(local.y.abs() - half_extents.y);
            assert!((local.z + 0.01).abs() < 1e-9, "{local:?}");
            assert_eq!(c.origin_at_opening(None), c.origin);
        }
        assert_eq!(faces.len(), 2, "two fingers at opening {opening}");
        for face in faces {
            assert!(
                (face - opening / 2.0).abs() < 1e-9,
                "face {face} at {opening}"
            );
        }
    }
    // The palm is not a finger: it stays put.
    assert!(
        robot
            .collision()
            .iter()
            .filter(|c| c.link == "gripper_base_link")
            .all(|c| c.finger.is_none() && c.origin_at_opening(Some(0.0)) == c.origin)
    );
    // The upper-arm tube spans shoulder to elbow.
    let tube = robot
        .collision()
        .iter()
        .find(|c| {
            c.link == "upper_arm_link"
                && matches!(c.shape, CollisionShape::Cylinder { radius, .. } if radius < 0.06)
        })
        .unwrap();
    let CollisionShape::Cylinder { half_length, .. } = tube.shape else {
        unreachable!()
    };
    assert!((half_length - 0.2125).abs() < 1e-12);
}

#[test]
fn link_frames_end_where_fk_starts() {
    let robot = Robot::ur5e();
    let tool0 = ur5e_to("tool0");
    let mut rng = XorShift64::new(4);
    for _ in 0..100 {
        let q = robot.random_joints(&mut rng);
        let frames = robot.link_frames(&q);
        assert!(frames[0].translation.vector.norm() == 0.0 && frames[0].rotation.angle() == 0.0);
        let (dp, dr) = errors(&frames[6], &tool0.fk(&q));
        assert!(dp < 1e-12 && dr < 1e-9);
    }
}

#[test]
fn jacobian_matches_finite_differences() {
    let robot = Robot::ur5e();
    let mut rng = XorShift64::new(5);
    for _ in 0..50 {
        let q = robot.random_joints(&mut rng);
        let jac = robot.jacobian(&q);
        let t0 = robot.fk(&q);
        let h = 1e-6;
        for j in 0..6 {
            let mut qh = q.clone();
            qh[j] += h;
            let t1 = robot.fk(&qh);
            let v = (t1.translation.vector - t0.translation.vector) / h;
            let w = (t1.rotation * t0.rotation.inverse()).scaled_axis() / h;
            let col = jac.column(j);
            assert!(
                (col.fixed_rows::<3>(0) - v).norm() < 1e-5,
                "joint {j} linear"
            );
            assert!(
                (col.fixed_rows::<3>(3) - w).norm() < 1e-5,
                "joint {j} angular"
            );
        }
    }
}

#[test]
#[should_panic(expected = "has 6 joints, got 5 joint values")]
fn fk_with_the_wrong_length_panics_with_a_clear_message() {
    Robot::ur5e().fk(&[0.0; 5]);
}

#[test]
fn home_can_be_replaced_but_only_within_limits() {
    let robot = ur5e_to("tcp");
    assert_eq!(robot.home(), vec![0.0; 6]);
    assert!(robot.clone().with_home(vec![0.0; 5]).is_err());
    let err = robot
        .clone()
        .with_home(vec![0.0, 0.0, 4.0, 0.0, 0.0, 0.0])
        .unwrap_err();
    assert!(
        err.to_string().contains("outside the joint limits"),
        "{err}"
    );
    assert_eq!(robot.with_home(vec![0.1; 6]).unwrap().home(), vec![0.1; 6]);
}

#[test]
fn robot_is_clone_send_sync() {
    fn shareable<T: Clone + Send + Sync + 'static>() {}
    shareable::<Robot>();
    let robot = Robot::ur5e();
    let q = robot.home();
    let here = robot.fk(&q);
    let there = std::thread::spawn(move || robot.fk(&q)).join().unwrap();
    assert_eq!(here, there);
}

/// The point-motion bounds hold: along random joint moves, every point of every collision
/// frame travels at most Σ_j bound_j · |Δq_j|, and the bounds are not wildly loose (the
/// tool flange's bound for the base joint is within its reach from the base axis).
#[test]
fn point_motion_bounds_bound_how_far_points_move() {
    let robot = Robot::ur5e();
    let mut rng = XorShift64::new(11);
    let local = Point3::new(0.03, -0.02, 0.05);
    for _ in 0..300 {
        let q = robot.random_joints(&mut rng);
        let dq: Vec<f64> = (0..robot.dof()).map(|_| rng.uniform(-0.05, 0.05)).collect();
        let q2: Vec<f64> = q.iter().zip(&dq).map(|(a, d)| a + d).collect();
        let (f1, f2) = (robot.link_frames(&q), robot.link_frames(&q2));
        for k in 0..=robot.dof() {
            let bounds = robot.point_motion_bounds(k, &local);
            let allowed: f64 = bounds.iter().zip(&dq).map(|(b, d)| b * d.abs()).sum();
            let moved = (f2[k] * local - f1[k] * local).norm();
            assert!(
                moved <= allowed * (1.0 + 1e-9) + 1e-12,
                "frame {k}: {moved} > {allowed}"
            );
            assert!(bounds[k..].iter().all(|b| *b == 0.0));
        }
    }
    let tip = robot.point_motion_bounds(robot.dof(), &Point3::origin());
    assert!(tip[0] > 0.5 && tip[0] < 1.5, "{tip:?}");
}
