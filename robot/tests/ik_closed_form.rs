//! Closed-form IK of the bundled UR5e: success rate on random reachable poses, accuracy of every
//! returned solution, nearest-to-seed choice, aliases, singular and unreachable targets.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use trex_robot::{IkError, Isometry3, Robot, SeededRng, Vector3, XorShift64};

fn errors(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    (
        (a.translation.vector - b.translation.vector).norm(),
        a.rotation.angle_to(&b.rotation),
    )
}

#[test]
fn closed_form_on_10000_random_reachable_poses() {
    let robot = Robot::ur5e();
    let mut rng = XorShift64::new(10);
    let trials = 10_000;
    let (mut successes, mut solutions, mut original_found) = (0usize, 0usize, 0usize);
    let mut worst = (0.0f64, 0.0f64);
    for _ in 0..trials {
        let q = robot.random_joints(&mut rng);
        let target = robot.fk(&q);
        let all = robot.ik_closed_form(&target);
        for s in &all {
            assert!(robot.within_limits(s), "{s:?} outside the limits");
            let (dp, dr) = errors(&robot.fk(s), &target);
            worst = (worst.0.max(dp), worst.1.max(dr));
            assert!(
                dp < 1e-6 && dr < 1e-6,
                "q = {q:?}: solution {s:?} is off by {dp} m, {dr} rad"
            );
        }
        solutions += all.len();
        // The configuration the pose came from is one of the branches (up to 2π per joint).
        if all.iter().any(|s| {
            s.iter()
                .zip(&q)
                .all(|(a, b)| ((a - b) / TAU - ((a - b) / TAU).round()).abs() < 1e-7)
        }) {
            original_found += 1;
        }
        let seed = robot.random_joints(&mut rng);
        if let Ok(sol) = robot.ik(&target, &seed) {
            assert!(sol.position_error < 1e-6 && sol.rotation_error < 1e-6);
            successes += 1;
        }
    }
    let rate = successes as f64 / trials as f64;
    println!(
        "closed-form IK: {successes}/{trials} = {:.2}% success, {:.2} solutions per pose, original \
         configuration among them {original_found}/{trials}, worst FK error {:.1e} m {:.1e} rad",
        100.0 * rate,
        solutions as f64 / trials as f64,
        worst.0,
        worst.1
    );
    assert!(rate >= 0.999, "success rate {rate}");
    assert_eq!(original_found, trials);
}

#[test]
fn ik_returns_the_solution_nearest_the_seed() {
    let robot = Robot::ur5e();
    let mut rng = XorShift64::new(11);
    for _ in 0..1000 {
        let q = robot.random_joints(&mut rng);
        let target = robot.fk(&q);
        // Seeding with the configuration itself gives it back, aliases and all.
        let sol = robot.ik(&target, &q).unwrap();
        let diff = sol
            .q
            .iter()
            .zip(&q)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(diff < 1e-7, "seed {q:?} → {:?}", sol.q);
        // From a nearby seed: nothing among the candidates is nearer than the choice.
        let seed: Vec<f64> = q.iter().map(|v| v + rng.uniform(-0.3, 0.3)).collect();
        let chosen = robot.ik(&target, &seed).unwrap().q;
        let d = |a: &[f64]| {
            a.iter()
                .zip(&seed)
                .map(|(x, y)| (x - y) * (x - y))
                .sum::<f64>()
        };
        for other in robot.ik_closed_form_near(&target, &seed) {
            assert!(d(&chosen) <= d(&other) + 1e-12);
        }
    }
}

#[test]
fn aliases_follow_the_seed_across_2pi() {
    let robot = Robot::ur5e();
    let q = vec![5.5, -1.0, 1.2, -4.0, -1.5, 6.0];
    let target = robot.fk(&q);
    // ik_closed_form reports each branch near zero: pan 5.5 appears as 5.5 − 2π.
    let near_zero = robot.ik_closed_form(&target);
    assert!(near_zero.iter().any(|s| (s[0] - (5.5 - TAU)).abs() < 1e-7));
    assert!(
        near_zero
            .iter()
            .all(|s| s.iter().all(|v| v.abs() <= PI + 1e-12))
    );
    // ik from a seed beside q picks the aliases beside it.
    let sol = robot
        .ik(&target, &[5.4, -1.0, 1.2, -4.1, -1.5, 5.9])
        .unwrap();
    assert!(
        sol.q.iter().zip(&q).all(|(a, b)| (a - b).abs() < 1e-7),
        "{:?}",
        sol.q
    );
}

#[test]
fn singular_configurations_are_solved() {
    let robot = Robot::ur5e();
    let cases: [[f64; 6]; 5] = [
        [0.3, -1.0, 1.5, -0.5, 0.0, 0.7], // wrist singular: θ5 = 0
        [0.3, -1.0, 1.5, -0.5, PI, 0.7],  // wrist singular: θ5 = π
        [0.3, -1.0, 0.0, -0.5, 1.0, 0.7], // elbow stretched
        [0.0, -FRAC_PI_2, 0.0, -FRAC_PI_2, 0.0, 0.0], // straight up, wrist singular too
        [1.0, -0.2, 2.9, 0.4, -1.2, 2.0], // folded elbow
    ];
    for q in cases {
        let target = robot.fk(&q);
        let sols = robot.ik_closed_form(&target);
        assert!(!sols.is_empty(), "no solution at {q:?}");
        for s in &sols {
            let (dp, dr) = errors(&robot.fk(s), &target);
            assert!(dp < 1e-6 && dr < 1e-6, "{q:?} → {s:?}: {dp} m {dr} rad");
        }
        // At the wrist singularity the free wrist angle keeps the seed's value.
        let sol = robot.ik(&target, &q).unwrap();
        assert!(
            sol.position_error < 1e-7 && sol.rotation_error < 1e-7,
            "{q:?}"
        );
    }
}

#[test]
fn a_target_2m_away_is_unreachable() {
    let robot = Robot::ur5e();
    let target = Isometry3::translation(2.0, 0.0, 0.3);
    assert!(robot.ik_closed_form(&target).is_empty());
    match robot.ik(&target, &robot.home()) {
        Err(IkError::Unreachable { reason }) => assert!(reason.contains("no solution"), "{reason}"),
        other => panic!("expected Unreachable, got {other:?}"),
    }
    // Inside the dead zone around the base axis (wrist centre nearer than d4): also unreachable.
    let down = Isometry3::from_parts(
        Vector3::new(0.0, 0.0, 0.5).into(),
        trex_robot::UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI),
    );
    assert!(matches!(
        robot.ik(&down, &robot.home()),
        Err(IkError::Unreachable { .. })
    ));
}

#[test]
fn bad_inputs_are_errors_not_panics() {
    let robot = Robot::ur5e();
    let target = robot.fk(&robot.home());
    assert_eq!(
        robot.ik(&target, &[0.0; 4]).unwrap_err(),
        IkError::WrongSeedLength {
            expected: 6,
            got: 4
        }
    );
    let nan = Isometry3::translation(f64::NAN, 0.0, 0.0);
    assert!(matches!(
        robot.ik(&nan, &robot.home()),
        Err(IkError::Unreachable { .. })
    ));
    // A non-finite seed value falls back to home's.
    let sol = robot
        .ik(&target, &[f64::NAN, -1.5, 1.5, -1.5, -1.5, 0.0])
        .unwrap();
    assert!(sol.position_error < 1e-9);
}

#[test]
fn closed_form_needs_a_matching_chain() {
    let to_tool0 = Robot::from_urdf_str(trex_robot::UR5E_URDF, "base_link", "tool0").unwrap();
    // Any tip rigidly after wrist 3 works: the tool offset is measured from the URDF.
    let r = to_tool0
        .with_ur_closed_form(trex_robot::UrParams::UR5E)
        .unwrap();
    let q = [0.1, -1.2, 1.3, -0.4, 0.5, 0.6];
    assert!(r.ik(&r.fk(&q), &q).unwrap().position_error < 1e-9);
    // Wrong parameters are caught by the verification.
    let wrong = trex_robot::UrParams {
        a2: -0.6127,
        ..trex_robot::UrParams::UR5E
    };
    let err = Robot::ur5e().with_ur_closed_form(wrong).unwrap_err();
    assert!(err.to_string().contains("does not match"), "{err}");
    // A 5-joint chain has no UR closed form.
    let five = Robot::from_urdf_str(trex_robot::UR5E_URDF, "base_link", "wrist_2_link").unwrap();
    assert!(
        five.with_ur_closed_form(trex_robot::UrParams::UR5E)
            .is_err()
    );
}
