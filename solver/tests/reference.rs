//! The reference problems of the solver issue, each from random start configurations (seeded):
//! every stage solved, every trajectory passing the safety check again here, and every
//! waypoint pose equal to FK of its joints. Run optimised for the full 100 trials:
//! `cargo test --release -p trex-solver --test reference -- --nocapture`.

mod common;

use common::*;
use nalgebra::{Isometry3, Matrix4, Point3, Vector3};
use trex_robot::Robot;
use trex_solver::{
    BodyModel, CollisionWorld, PlanTrajectory, SafetyLimits, Shape, SolverOptions, StageStatus,
    check_trajectory, solve_plan,
};

fn fk_consistent(robot: &Robot, trajectory: &PlanTrajectory) {
    for stage in &trajectory.stages {
        for (i, w) in stage.waypoints.iter().enumerate() {
            let m: Matrix4<f64> = robot.fk(&w.joints).to_homogeneous();
            for r in 0..4 {
                for c in 0..4 {
                    assert!(
                        (w.pose[r][c] - m[(r, c)]).abs() < 1e-9,
                        "stage {} waypoint {i}: pose is not FK of its joints",
                        stage.name
                    );
                }
            }
        }
    }
}

/// Re-runs the safety check on every stage of a solved plan, against the full scene without
/// the objects the plan grasps (what the solver's own check saw, at most).
fn safe_again(
    robot: &Robot,
    world: &CollisionWorld,
    trajectory: &PlanTrajectory,
    grasped: &[(&str, Point3<f64>)],
) {
    let body = BodyModel::new(robot);
    let exclusions: Vec<_> = grasped
        .iter()
        .map(|(o, p)| trex_solver::Exclusion::around_points(o, &[*p], 0.06))
        .collect();
    let scene = world.view(&exclusions);
    let options = SolverOptions::default();
    let limits =
        SafetyLimits::for_options(robot, &options, trex_solver::plan::SAFETY_CONTACT_TOLERANCE)
            .expect("the default motion limits fit the UR5e");
    let mut previous = None;
    for stage in &trajectory.stages {
        // The held object is not re-modelled here: hand and arm against the rest of the scene.
        check_trajectory(
            robot,
            &body,
            &Isometry3::identity(),
            &scene,
            None,
            &stage.waypoints,
            previous,
            &limits,
        )
        .unwrap_or_else(|e| panic!("stage {}: {e}", stage.name));
        previous = stage.waypoints.last();
    }
}

/// Every trial of one reference problem: which were solved, which were not (and why), and the
/// stage timings. A trial that is not solved is recorded and the run goes on, so a failure
/// reports the rate over all trials and every failing start, not just the first one.
struct Tally {
    trials: usize,
    failures: Vec<String>,
    total: Vec<f64>,
    subgoal: Vec<f64>,
    path: Vec<f64>,
}

impl Tally {
    fn new() -> Tally {
        Tally {
            trials: 0,
            failures: vec![],
            total: vec![],
            subgoal: vec![],
            path: vec![],
        }
    }

    /// Records trial `label` (started from `q`); true if every stage was solved, so the
    /// caller goes on to check the trajectory.
    fn add(&mut self, label: usize, q: &[f64], t: &PlanTrajectory) -> bool {
        self.trials += 1;
        for s in &t.stages {
            self.total.push(s.report.solve_time_s);
            self.subgoal.push(s.report.subgoal_time_s);
            self.path.push(s.report.path_time_s);
        }
        if !t.complete {
            self.failures
                .push(format!("trial {label} from {q:?}: {}", describe(t)));
        }
        t.complete
    }

    fn solved(&self) -> usize {
        self.trials - self.failures.len()
    }

    fn print(&mut self, name: &str) {
        println!(
            "{name}: {}/{} solved; per stage median: solve {:.2} ms, subgoal {:.2} ms, path {:.2} ms",
            self.solved(),
            self.trials,
            1e3 * median(&mut self.total),
            1e3 * median(&mut self.subgoal),
            1e3 * median(&mut self.path)
        );
    }

    /// The reference problems claim every start solves: `expected` trials, none failed.
    fn assert_all_solved(&self, name: &str, expected: usize) {
        assert_eq!(self.trials, expected, "{name}: trials run");
        assert!(
            self.failures.is_empty(),
            "{name}: {}/{} solved; unsolved:\n{}",
            self.solved(),
            self.trials,
            self.failures.join("\n")
        );
    }
}

fn describe(t: &PlanTrajectory) -> String {
    t.stages
        .iter()
        .map(|s| {
            format!(
                "{}: {:?} {:?} {:?}",
                s.name, s.status, s.report.reason, s.report.costs
            )
        })
        .collect::<Vec<_>>()
        .join("; ")
}

#[test]
fn pick_and_place_with_points() {
    let robot = Robot::ur5e();
    let p = pick_and_place();
    let options = SolverOptions::default();
    let mut tally = Tally::new();
    for (i, q) in random_starts(&robot, &p.world, trials(), 1)
        .iter()
        .enumerate()
    {
        let t = solve_plan(
            &robot,
            &Isometry3::identity(),
            q,
            &p.plan,
            &p.reps,
            &p.world,
            &options,
        )
        .unwrap();
        if !tally.add(i, q, &t) {
            continue;
        }
        fk_consistent(&robot, &t);
        let red = Point3::new(0.45, -0.15, 0.025);
        safe_again(&robot, &p.world, &t, &[("red block", red)]);
        // Where the red block ends up: carried from the grasp pose to the release pose.
        let pose = |w: &trex_solver::Waypoint| robot.fk(&w.joints);
        let grasp = pose(t.stages[0].waypoints.last().unwrap());
        let release = pose(t.stages[1].waypoints.last().unwrap());
        let placed = release * grasp.inverse() * red;
        let wanted = Point3::new(0.40, 0.20, 0.025 + 0.05);
        assert!(
            (placed - wanted).norm() < 2e-3,
            "trial {i}: placed at {placed}"
        );
        // Grasp approach: the last waypoints close in along the gripper axis, top-down.
        assert!(
            (grasp.rotation * Vector3::z()).z < -0.9,
            "trial {i}: grasp not top-down"
        );
        assert_eq!(
            t.stages[0].waypoints.last().unwrap().gripper,
            trex_solver::GripperCommand::Close
        );
        assert_eq!(
            t.stages[1].waypoints.last().unwrap().gripper,
            trex_solver::GripperCommand::Open
        );
    }
    tally.print(p.name);
    tally.assert_all_solved(p.name, trials());
}

#[test]
fn offset_with_the_same_orientation_with_poses() {
    let robot = Robot::ur5e();
    let p = same_orientation();
    let options = SolverOptions::default();
    let mut tally = Tally::new();
    for (i, q) in random_starts(&robot, &p.world, trials(), 2)
        .iter()
        .enumerate()
    {
        let t = solve_plan(
            &robot,
            &Isometry3::identity(),
            q,
            &p.plan,
            &p.reps,
            &p.world,
            &options,
        )
        .unwrap();
        if !tally.add(i, q, &t) {
            continue;
        }
        fk_consistent(&robot, &t);
        safe_again(
            &robot,
            &p.world,
            &t,
            &[("box", Point3::new(0.50, -0.20, 0.025))],
        );
    }
    tally.print(p.name);
    tally.assert_all_solved(p.name, trials());
}

#[test]
fn tilt_a_cup_over_another_with_vectors() {
    let robot = Robot::ur5e();
    let p = tilt_cup();
    let options = SolverOptions::default();
    let mut tally = Tally::new();
    for (i, q) in random_starts(&robot, &p.world, trials(), 3)
        .iter()
        .enumerate()
    {
        let t = solve_plan(
            &robot,
            &Isometry3::identity(),
            q,
            &p.plan,
            &p.reps,
            &p.world,
            &options,
        )
        .unwrap();
        if !tally.add(i, q, &t) {
            continue;
        }
        fk_consistent(&robot, &t);
        safe_again(
            &robot,
            &p.world,
            &t,
            &[("cup", Point3::new(0.45, -0.20, 0.05))],
        );
    }
    tally.print(p.name);
    tally.assert_all_solved(p.name, trials());
}

#[test]
fn reach_past_a_box_with_a_centimetre_of_clearance() {
    let robot = Robot::ur5e();
    let p = reach_past_obstacle();
    let options = SolverOptions::default();
    let body = BodyModel::new(&robot);
    let target = Point3::from(Vector3::from(REACH_TARGET));
    let mut tally = Tally::new();
    // Starts far enough from the target that the box fits between, clear of it.
    let candidates = random_starts(&robot, &p.world, 10 * trials(), 4);
    let mut used = 0;
    for q in &candidates {
        if used == trials() {
            break;
        }
        let start = Point3::from(robot.fk(q).translation.vector);
        if (start - target).norm() < 0.4 {
            continue;
        }
        let obstacle = obstacle_for(&start);
        let world = p.world.clone().with_shape(
            Some("obstacle"),
            obstacle,
            Shape::Box {
                half_extents: OBSTACLE_HALF,
            },
        );
        let box_only = CollisionWorld::empty().with_shape(
            None,
            obstacle,
            Shape::Box {
                half_extents: OBSTACLE_HALF,
            },
        );
        let box_scene = box_only.view(&[]);
        let (mut frames, mut centres) = (Vec::new(), Vec::new());
        body.world_spheres(&robot, &Isometry3::identity(), q, &mut frames, &mut centres);
        let clear_at_start = body
            .spheres
            .iter()
            .zip(&centres)
            .all(|(s, c)| box_scene.sphere_distance(c, s.ball.radius) > 0.03);
        if !clear_at_start {
            continue;
        }
        used += 1;
        let t = solve_plan(
            &robot,
            &Isometry3::identity(),
            q,
            &p.plan,
            &p.reps,
            &world,
            &options,
        )
        .unwrap();
        if !tally.add(used, q, &t) {
            continue;
        }
        fk_consistent(&robot, &t);
        safe_again(&robot, &world, &t, &[]);
        // The box is cleared by at least 1 cm at every waypoint by the robot's cover, each
        // sphere measured as the solver measures it (a box's on its parts where near).
        let mut closest = f64::INFINITY;
        let mut worst = (0, String::new());
        for (k, w) in t.stages[0].waypoints.iter().enumerate() {
            body.world_spheres(
                &robot,
                &Isometry3::identity(),
                &w.joints,
                &mut frames,
                &mut centres,
            );
            for (i, s) in body.spheres.iter().enumerate() {
                let d = body.sphere_scene_distance(&box_scene, &frames, &centres, i);
                if d < closest {
                    closest = d;
                    worst = (k, s.link.clone());
                }
            }
        }
        assert!(
            closest >= 0.01 - 1e-9,
            "trial {used}: the path comes within {closest} m of the box (waypoint {} of {}, {}): {:?}",
            worst.0,
            t.stages[0].waypoints.len(),
            worst.1,
            t.stages[0].report
        );
    }
    assert_eq!(used, trials(), "not enough suitable starts");
    tally.print(p.name);
    tally.assert_all_solved(p.name, trials());
}

#[test]
fn a_target_two_metres_away_is_unreachable() {
    let robot = Robot::ur5e();
    let p = unreachable_target();
    let options = SolverOptions::default();
    let mut times = vec![];
    let n = trials();
    let mut unreachable = 0;
    for q in random_starts(&robot, &p.world, n, 5) {
        let t = solve_plan(
            &robot,
            &Isometry3::identity(),
            &q,
            &p.plan,
            &p.reps,
            &p.world,
            &options,
        )
        .unwrap();
        let stage = &t.stages[0];
        times.push(stage.report.solve_time_s);
        assert_eq!(stage.status, StageStatus::Unreachable, "{}", describe(&t));
        assert!(!t.complete);
        assert!(stage.waypoints.is_empty());
        // The residual is reported: the TCP stays about a metre short.
        assert!(stage.report.costs[0].cost > 0.5 && !stage.report.costs[0].satisfied);
        unreachable += 1;
    }
    println!(
        "{}: {unreachable}/{n} reported unreachable; median {:.2} ms",
        p.name,
        1e3 * median(&mut times)
    );
}

#[test]
fn an_endless_script_fails_cleanly_and_the_next_plan_solves() {
    let robot = Robot::ur5e();
    let bad = endless_loop();
    let good = pick_and_place();
    let options = SolverOptions::default();
    let q = robot.home();
    let started = std::time::Instant::now();
    let t = solve_plan(
        &robot,
        &Isometry3::identity(),
        &q,
        &bad.plan,
        &bad.reps,
        &bad.world,
        &options,
    )
    .unwrap();
    let elapsed = started.elapsed().as_secs_f64();
    let stage = &t.stages[0];
    assert_eq!(stage.status, StageStatus::Error);
    let reason = stage.report.reason.clone().unwrap_or_default();
    assert!(
        reason.contains("spin forever") && reason.contains("spin") && reason.contains("limit"),
        "{reason}"
    );
    println!("{}: failed in {:.1} ms: {reason}", bad.name, 1e3 * elapsed);
    let t = solve_plan(
        &robot,
        &Isometry3::identity(),
        &q,
        &good.plan,
        &good.reps,
        &good.world,
        &options,
    )
    .unwrap();
    assert!(t.complete, "{}", describe(&t));
}

#[test]
fn compile_errors_name_the_stage_and_later_plans_still_solve() {
    let robot = Robot::ur5e();
    let mut p = pick_and_place();
    p.plan.stages[1].code = "fn above_green(ee, reps) { distance(".into();
    let options = SolverOptions::default();
    let t = solve_plan(
        &robot,
        &Isometry3::identity(),
        &robot.home(),
        &p.plan,
        &p.reps,
        &p.world,
        &options,
    )
    .unwrap();
    assert_eq!(t.stages[0].status, StageStatus::Solved);
    assert_eq!(t.stages[1].status, StageStatus::Error);
    let reason = t.stages[1].report.reason.clone().unwrap();
    assert!(reason.contains("place on green block"), "{reason}");
    let good = pick_and_place();
    let t = solve_plan(
        &robot,
        &Isometry3::identity(),
        &robot.home(),
        &good.plan,
        &good.reps,
        &good.world,
        &options,
    )
    .unwrap();
    assert!(t.complete);
    // And the JSON is what the host writes.
    let text = t.to_json();
    assert_eq!(PlanTrajectory::from_json(&text).unwrap(), t);
}

#[test]
fn a_placed_object_is_an_obstacle_where_it_was_put() {
    let robot = Robot::ur5e();
    let mut p = pick_and_place();
    // Third stage: put the (empty) hand where the red block now is: impossible without
    // going through it, so unreachable — it would be "solved" if the scene still had the
    // block at its old place.
    let mut touch = p.plan.stages[0].clone();
    touch.name = "touch placed red block".into();
    touch.grasp = None;
    // Naming the block would make this a push (the hand may move what it pushes); the
    // functions still read it, so only the placed block's obstacle is in the way.
    for c in &mut touch.constraints {
        c.objects.clear();
    }
    p.plan.stages.push(touch);
    let options = SolverOptions::default();
    let t = solve_plan(
        &robot,
        &Isometry3::identity(),
        &robot.home(),
        &p.plan,
        &p.reps,
        &p.world,
        &options,
    )
    .unwrap();
    assert_eq!(t.stages[0].status, StageStatus::Solved);
    assert_eq!(t.stages[1].status, StageStatus::Solved);
    assert_eq!(
        t.stages[2].status,
        StageStatus::Unreachable,
        "{}",
        describe(&t)
    );
}
