//! Numerical IK on any chain: the UR5e with its closed form switched off, a 7-joint arm and a
//! UR5e on a linear rail (prismatic + 6 revolute), all from random seeds.

use std::time::Instant;

use trex_robot::{IkError, IkOptions, Isometry3, Robot, UR5E_URDF, XorShift64};

/// A 7-revolute arm in the style of a KUKA iiwa (alternating z/y axes, joint limits like the
/// real one), with a fixed flange and a continuous last joint.
const SEVEN_JOINT_URDF: &str = r#"<?xml version="1.0"?>
<robot name="seven">
  <link name="base"/>
  <link name="l1"/><link name="l2"/><link name="l3"/><link name="l4"/>
  <link name="l5"/><link name="l6"/><link name="l7"/><link name="flange"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1575"/><axis xyz="0 0 1"/>
    <limit lower="-2.967" upper="2.967" effort="300" velocity="1.71"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.2025"/><axis xyz="0 1 0"/>
    <limit lower="-2.094" upper="2.094" effort="300" velocity="1.71"/></joint>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/>
    <origin xyz="0 0 0.2045"/><axis xyz="0 0 1"/>
    <limit lower="-2.967" upper="2.967" effort="300" velocity="1.74"/></joint>
  <joint name="j4" type="revolute"><parent link="l3"/><child link="l4"/>
    <origin xyz="0 0 0.2155"/><axis xyz="0 -1 0"/>
    <limit lower="-2.094" upper="2.094" effort="300" velocity="2.27"/></joint>
  <joint name="j5" type="revolute"><parent link="l4"/><child link="l5"/>
    <origin xyz="0 0 0.1845"/><axis xyz="0 0 1"/>
    <limit lower="-2.967" upper="2.967" effort="300" velocity="2.44"/></joint>
  <joint name="j6" type="revolute"><parent link="l5"/><child link="l6"/>
    <origin xyz="0 0 0.2155"/><axis xyz="0 1 0"/>
    <limit lower="-2.094" upper="2.094" effort="300" velocity="3.14"/></joint>
  <joint name="j7" type="continuous"><parent link="l6"/><child link="l7"/>
    <origin xyz="0 0 0.081"/><axis xyz="0 0 1"/>
    <limit effort="300" velocity="3.14"/></joint>
  <joint name="flange_joint" type="fixed"><parent link="l7"/><child link="flange"/>
    <origin xyz="0 0 0.045" rpy="0 0 0.3"/></joint>
</robot>
"#;

/// The bundled UR5e mounted on a 1 m rail along x.
fn ur5e_on_rail() -> Robot {
    let rail = r#"<link name="rail"/>
  <joint name="rail_joint" type="prismatic"><parent link="rail"/><child link="base_link"/>
    <origin xyz="0 0 0.05"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="1" effort="1000" velocity="0.5"/></joint>
  <link name="base_link"/>"#;
    let xml = UR5E_URDF.replacen(r#"<link name="base_link"/>"#, rail, 1);
    Robot::from_urdf_str(&xml, "rail", "tcp").expect("rail URDF loads")
}

struct Stats {
    successes: usize,
    trials: usize,
    iterations: usize,
    seconds: f64,
}

/// IK of FK(random q) from a random seed (or `fixed_seed`), checking every answer.
fn run(robot: &Robot, trials: usize, rng_seed: u64, fixed_seed: Option<&[f64]>) -> Stats {
    let options = IkOptions::default();
    let mut rng = XorShift64::new(rng_seed);
    let mut stats = Stats {
        successes: 0,
        trials,
        iterations: 0,
        seconds: 0.0,
    };
    for _ in 0..trials {
        let target = robot.fk(&robot.random_joints(&mut rng));
        let seed = match fixed_seed {
            Some(s) => s.to_vec(),
            None => robot.random_joints(&mut rng),
        };
        let start = Instant::now();
        let result = robot.ik_numerical(&target, &seed, &options);
        stats.seconds += start.elapsed().as_secs_f64();
        if let Ok(sol) = result {
            assert!(
                robot.within_limits(&sol.q),
                "{:?} outside the limits",
                sol.q
            );
            let reached = robot.fk(&sol.q);
            let dp = (reached.translation.vector - target.translation.vector).norm();
            let dr = reached.rotation.angle_to(&target.rotation);
            assert!(dp <= options.position_tolerance && dr <= options.rotation_tolerance);
            assert!((dp - sol.position_error).abs() < 1e-12);
            stats.successes += 1;
            stats.iterations += sol.iterations;
        }
    }
    stats
}

fn report(name: &str, s: &Stats) -> f64 {
    let rate = s.successes as f64 / s.trials as f64;
    println!(
        "{name}: {}/{} = {:.2}% success, {:.1} iterations per solved pose, {:.0} µs mean \
         (this build's profile)",
        s.successes,
        s.trials,
        100.0 * rate,
        s.iterations as f64 / s.successes.max(1) as f64,
        1e6 * s.seconds / s.trials as f64
    );
    rate
}

#[test]
fn ur5e_numerical_from_random_seeds_10000_poses() {
    let robot = Robot::ur5e().without_closed_form();
    let rate = report(
        "UR5e numerical, random seeds",
        &run(&robot, 10_000, 20, None),
    );
    assert!(rate >= 0.99, "success rate {rate}");
}

#[test]
fn ur5e_numerical_from_home_10000_poses() {
    let robot = Robot::ur5e().without_closed_form();
    let home = robot.home();
    let rate = report(
        "UR5e numerical, from home",
        &run(&robot, 10_000, 21, Some(&home)),
    );
    assert!(rate >= 0.99, "success rate {rate}");
}

#[test]
fn seven_joint_arm_from_random_seeds() {
    let robot = Robot::from_urdf_str(SEVEN_JOINT_URDF, "base", "flange").unwrap();
    assert_eq!(robot.dof(), 7);
    assert_eq!(robot.joint_limits()[6], (f64::NEG_INFINITY, f64::INFINITY));
    let rate = report(
        "7-joint arm numerical, random seeds",
        &run(&robot, 10_000, 22, None),
    );
    assert!(rate >= 0.99, "success rate {rate}");
}

#[test]
fn ur5e_on_a_rail_from_random_seeds() {
    let robot = ur5e_on_rail();
    assert_eq!(robot.dof(), 7);
    assert_eq!(robot.joint_names()[0], "rail_joint");
    // Collision shapes after the rail ride on frame 1 and later.
    assert!(robot.collision().iter().all(|c| c.chain_index >= 1));
    let rate = report(
        "UR5e on a rail numerical, random seeds",
        &run(&robot, 2_000, 23, None),
    );
    assert!(rate >= 0.99, "success rate {rate}");
}

#[test]
fn ik_without_a_closed_form_goes_numerical() {
    let robot = Robot::ur5e().without_closed_form();
    assert!(!robot.has_closed_form());
    assert!(robot.ik_closed_form(&robot.fk(&robot.home())).is_empty());
    let q = vec![0.4, -1.2, 1.1, -1.0, -1.4, 0.3];
    let sol = robot.ik(&robot.fk(&q), &robot.home()).unwrap();
    assert!(sol.iterations > 0);
    assert!(sol.position_error <= 1e-5 && sol.rotation_error <= 1e-4);
}

#[test]
fn an_unreachable_target_is_not_converged_with_its_residual() {
    let robot = Robot::ur5e().without_closed_form();
    let target = Isometry3::translation(2.0, 0.0, 0.3);
    let options = IkOptions {
        restarts: 5,
        ..IkOptions::default()
    };
    match robot.ik_numerical(&target, &robot.home(), &options) {
        Err(IkError::NotConverged {
            best_position_error,
            ..
        }) => {
            // The arm reaches about 1.0 m (+ gripper) from the shoulder; 2 m is ~0.9 m beyond.
            assert!(
                best_position_error > 0.5 && best_position_error < 1.5,
                "{best_position_error}"
            );
        }
        other => panic!("expected NotConverged, got {other:?}"),
    }
}

#[test]
fn numerical_ik_is_deterministic_and_checks_its_inputs() {
    let robot = Robot::ur5e().without_closed_form();
    let mut rng = XorShift64::new(24);
    let target = robot.fk(&robot.random_joints(&mut rng));
    let seed = robot.random_joints(&mut rng);
    let options = IkOptions::default();
    let a = robot.ik_numerical(&target, &seed, &options);
    let b = robot.ik_numerical(&target, &seed, &options);
    assert_eq!(a, b);
    assert_eq!(
        robot
            .ik_numerical(&target, &[0.0; 7], &options)
            .unwrap_err(),
        IkError::WrongSeedLength {
            expected: 6,
            got: 7
        }
    );
    let nan = Isometry3::translation(0.3, f64::NAN, 0.3);
    assert!(matches!(
        robot.ik_numerical(&nan, &seed, &options),
        Err(IkError::Unreachable { .. })
    ));
    // A seed far outside the limits is brought in first, and the answer is within them. The
    // target is FK of joints within the limits, so with 40 restarts it must be reached.
    let wild = [100.0, -50.0, 9.0, 0.0, 0.0, 1e6];
    let sol = robot
        .ik_numerical(&target, &wild, &options)
        .unwrap_or_else(|e| panic!("a reachable target from a wild seed: {e}"));
    assert!(
        robot.within_limits(&sol.q),
        "{:?} outside the limits",
        sol.q
    );
    let reached = robot.fk(&sol.q);
    let position_error = (reached.translation.vector - target.translation.vector).norm();
    let rotation_error = reached.rotation.angle_to(&target.rotation);
    assert!(
        position_error <= options.position_tolerance
            && rotation_error <= options.rotation_tolerance,
        "FK of the answer is {position_error:.2e} m, {rotation_error:.2e} rad from the target"
    );
}
