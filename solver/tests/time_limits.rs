//! Constraint code is written by a VLM: however slow it is, a solve ends in bounded time with
//! the stage that ran out failed (status `error`, a reason naming the stage and the function)
//! and the plan reported up to it — never a hang, never a panic.

mod common;

use std::time::{Duration, Instant};

use common::*;
use nalgebra::Isometry3;
use trex_constraints::Reps;
use trex_plan::Plan;
use trex_robot::Robot;
use trex_solver::{CollisionWorld, PlanTrajectory, SolverOptions, StageStatus, solve_plan};

/// Generous for a debug build on a loaded 2-core machine.
const SLACK: Duration = Duration::from_secs(3);

/// A plan whose first stage grasps the red block with `fn at_red` plus `code`'s `fn slow`,
/// and whose second places it; over `pick_and_place()`'s scene.
fn plan_with(slow_code: &str) -> (Plan, Reps, CollisionWorld) {
    let p = pick_and_place();
    let mut plan = p.plan;
    let first = &mut plan.stages[0];
    first.code = format!("{}\n{slow_code}", first.code);
    let mut slow = first.constraints[0].clone();
    slow.function = "slow".into();
    slow.text = "a constraint that takes its time".into();
    first.constraints.push(slow);
    (plan, p.reps, p.world)
}

fn solve(
    plan: &Plan,
    reps: &Reps,
    world: &CollisionWorld,
    options: &SolverOptions,
) -> (PlanTrajectory, Duration) {
    let robot = Robot::ur5e();
    let started = Instant::now();
    let t = solve_plan(
        &robot,
        &Isometry3::identity(),
        &robot.home(),
        plan,
        reps,
        world,
        options,
    )
    .expect("the inputs are good");
    (t, started.elapsed())
}

/// The plan ended at its first stage, failed with a reason containing every one of `words`.
fn assert_first_stage_failed(t: &PlanTrajectory, words: &[&str]) {
    assert!(!t.complete);
    assert_eq!(t.stages.len(), 1, "the plan ends at the failed stage");
    let stage = &t.stages[0];
    assert_eq!(stage.status, StageStatus::Error);
    let reason = stage.report.reason.clone().unwrap_or_default();
    for word in words {
        assert!(reason.contains(word), "{word:?} not in {reason:?}");
    }
    // What the host writes reads back.
    assert_eq!(PlanTrajectory::from_json(&t.to_json()).expect("JSON"), *t);
}

/// A cost call of ~80 000 cheap operations: a few milliseconds, inside both the operation
/// limit and the per-call time budget, hundreds of times a stage (the plan takes ~1.4 s).
const SLOW: &str = "fn slow(ee, reps) { let s = 0; for i in 0..20000 { s += i; } 0.0 }";

#[test]
fn a_stage_of_slow_calls_fails_at_the_stage_time_limit_naming_the_function() {
    let (plan, reps, world) = plan_with(SLOW);
    let options = SolverOptions {
        stage_time_limit: Duration::from_millis(200),
        ..SolverOptions::default()
    };
    let (t, took) = solve(&plan, &reps, &world, &options);
    println!("{took:?}: {:?}", t.stages[0].report.reason);
    assert_first_stage_failed(
        &t,
        &[
            "stage \"grasp red block\"",
            "the stage's time limit (0.2 s) ran out while evaluating function slow",
        ],
    );
    assert!(took < Duration::from_millis(200) + SLACK, "took {took:?}");
    assert!(t.stages[0].report.solve_time_s >= 0.2);
}

#[test]
fn the_plan_time_limit_ends_the_plan_where_it_runs_out() {
    let (plan, reps, world) = plan_with(SLOW);
    let options = SolverOptions {
        plan_time_limit: Duration::from_millis(200),
        ..SolverOptions::default()
    };
    let (t, took) = solve(&plan, &reps, &world, &options);
    assert_first_stage_failed(
        &t,
        &[
            "stage \"grasp red block\"",
            "the plan's time limit (0.2 s) ran out while evaluating function slow",
        ],
    );
    assert!(took < Duration::from_millis(200) + SLACK, "took {took:?}");

    // A limit already spent fails the first stage before it starts.
    let good = pick_and_place();
    let options = SolverOptions {
        plan_time_limit: Duration::ZERO,
        ..SolverOptions::default()
    };
    let (t, _) = solve(&good.plan, &good.reps, &good.world, &options);
    assert_first_stage_failed(
        &t,
        &[
            "stage \"grasp red block\": the plan's time limit (0 s) ran out before the stage started",
        ],
    );
}

#[test]
fn the_default_limits_let_legitimate_plans_solve() {
    let options = SolverOptions::default();
    assert_eq!(options.stage_time_limit, Duration::from_secs(10));
    assert_eq!(options.plan_time_limit, Duration::from_secs(60));
    let good = pick_and_place();
    let (t, _) = solve(&good.plan, &good.reps, &good.world, &options);
    assert!(
        t.complete,
        "{:?}",
        t.stages
            .iter()
            .map(|s| &s.report.reason)
            .collect::<Vec<_>>()
    );
}

/// The fault report's scripts, written into a stage's code, through the default options:
/// each took a solve from seconds to over a minute.
#[test]
fn the_fault_reports_scripts_fail_their_stage_in_moments() {
    let cases = [
        // 7.7 s of solve for 2000 (47 s for 5000): `curry` no longer compiles.
        (
            "fn slow(ee, reps) { let f = |x| x; for i in 0..2000 { f = f.curry(i); } 0.0 }",
            vec!["stage \"grasp red block\"", "curry"],
        ),
        // 57 s of solve: arrays hold 1000 elements now.
        (
            "fn slow(ee, reps) { let a = []; a.pad(9999, 1.5); for i in 0..2000 { a.sort(); a.reverse(); } 0.0 }",
            vec!["stage \"grasp red block\", function slow", "array size"],
        ),
        // The same within the array limit, each operation a search of 1000 elements: ~10 s a
        // call before the operation limit; the time budget stops it.
        (
            "fn slow(ee, reps) { let a = []; a.pad(1000, 1.5); for i in 0..100000 { a.contains(2.0); } 0.0 }",
            vec![
                "stage \"grasp red block\", function slow",
                "limit on time (50 ms)",
            ],
        ),
    ];
    for (code, words) in cases {
        let (plan, reps, world) = plan_with(code);
        let (t, took) = solve(&plan, &reps, &world, &SolverOptions::default());
        println!("{took:?}: {:?}", t.stages[0].report.reason);
        assert_first_stage_failed(&t, &words);
        assert!(took < SLACK, "{code}: took {took:?}");
    }
}
