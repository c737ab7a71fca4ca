//! `cargo bench -p trex-solver`: median subgoal and path solve times per stage of each
//! reference problem (from seeded random starts), with one constraint call and IK for scale.
//! A plain timing harness: no statistics beyond the median and the 90th percentile.

#[path = "../tests/common/mod.rs"]
mod common;

use std::time::Instant;

use common::*;
use nalgebra::{Isometry3, Point3, Vector3};
use trex_constraints::{Engine, Limits};
use trex_plan::ConstraintKind;
use trex_robot::{IkOptions, Robot, XorShift64};
use trex_solver::{
    BodyModel, CollisionWorld, Held, Shape, SolverOptions, StageProblem, exclusion_for, solve_path,
    solve_plan, solve_subgoal,
};

const STARTS: usize = 50;

fn percentile(values: &mut [f64], p: f64) -> f64 {
    values.sort_by(|a, b| a.total_cmp(b));
    values[((values.len() - 1) as f64 * p).round() as usize]
}

fn report(name: &str, unit: &str, scale: f64, values: &mut [f64]) {
    let median = percentile(values, 0.5) * scale;
    let p90 = percentile(values, 0.9) * scale;
    println!(
        "{name:<58} median {median:>9.3} {unit}   p90 {p90:>9.3} {unit}   (n = {})",
        values.len()
    );
}

/// Times `solve_subgoal` and `solve_path` for every stage of `problem`, each stage starting
/// from the state a full solve of the earlier stages leaves (found untimed with `solve_plan`).
fn bench_problem(robot: &Robot, problem: &Problem, starts: &[Vec<f64>], worlds: &[CollisionWorld]) {
    let engine = Engine::new(Limits::default());
    let body = BodyModel::new(robot);
    let options = SolverOptions::default();
    let base = Isometry3::identity();
    for (s, stage) in problem.plan.stages.iter().enumerate() {
        let script = engine
            .compile(&stage.name, &stage.code)
            .expect("reference code compiles");
        let (mut subgoal, mut path, mut evaluations) = (Vec::new(), Vec::new(), Vec::new());
        for (q0, world) in starts.iter().zip(worlds) {
            // The state at the start of stage s.
            let (start_q, held) = if s == 0 {
                (q0.clone(), None)
            } else {
                let t = solve_plan(
                    robot,
                    &base,
                    q0,
                    &problem.plan,
                    &problem.reps,
                    world,
                    &options,
                )
                .expect("valid inputs");
                let Some(last) = t.stages.get(s - 1).and_then(|st| st.waypoints.last()) else {
                    continue;
                };
                let grasp_pose = robot.fk(&last.joints);
                let grasped = problem.plan.stages[s - 1].grasp.clone();
                (last.joints.clone(), grasped.map(|o| (o, grasp_pose)))
            };
            let mut excluded: Vec<String> = problem.plan.stages[..=s]
                .iter()
                .filter_map(|st| st.grasp.clone())
                .collect();
            excluded.sort();
            let exclusions: Vec<_> = excluded
                .iter()
                .map(|o| exclusion_for(o, &problem.reps, options.exclusion_radius))
                .collect();
            let scene = world.view(&exclusions);
            let mut bystanders = excluded.clone();
            bystanders.extend(
                stage
                    .constraints
                    .iter()
                    .flat_map(|c| c.objects.iter().cloned()),
            );
            let clear: Vec<_> = bystanders
                .iter()
                .map(|o| exclusion_for(o, &problem.reps, options.exclusion_radius))
                .collect();
            let clear_of = world.view_without_table(&clear);
            let held = held.map(|(o, pose)| {
                Held::new(&o, pose, &problem.reps, options.held_object_radius, &scene)
            });
            let stage_problem = StageProblem {
                name: stage.name.clone(),
                robot,
                body: &body,
                world_from_base: base,
                scene: &scene,
                clear_of: &clear_of,
                reps: &problem.reps,
                subgoal_functions: stage
                    .functions(ConstraintKind::Subgoal)
                    .map(str::to_string)
                    .collect(),
                path_functions: stage
                    .functions(ConstraintKind::Path)
                    .map(str::to_string)
                    .collect(),
                objects: stage
                    .constraints
                    .iter()
                    .flat_map(|c| c.objects.iter().cloned())
                    .collect(),
                grasp: stage.grasp.clone(),
                release: stage.release,
                held,
                deadline: None,
            };
            let mut eval = script.bind(&engine, &problem.reps);
            let t0 = Instant::now();
            let sub = solve_subgoal(&stage_problem, &mut eval, &start_q, None, &options)
                .expect("no script errors");
            subgoal.push(t0.elapsed().as_secs_f64());
            evaluations.push(sub.evaluations as f64);
            let Some(goal_q) = sub.q.clone() else {
                continue;
            };
            let t1 = Instant::now();
            let _ = solve_path(
                &stage_problem,
                &mut eval,
                &start_q,
                &sub.pose,
                &goal_q,
                &options,
            )
            .expect("no script errors");
            path.push(t1.elapsed().as_secs_f64());
        }
        report(
            &format!("{} / {}: subgoal", problem.name, stage.name),
            "ms",
            1e3,
            &mut subgoal,
        );
        report(
            &format!("{} / {}: subgoal evaluations", problem.name, stage.name),
            "   ",
            1.0,
            &mut evaluations,
        );
        if !path.is_empty() {
            report(
                &format!("{} / {}: path", problem.name, stage.name),
                "ms",
                1e3,
                &mut path,
            );
        }
    }
}

fn main() {
    let robot = Robot::ur5e();
    println!("trex-solver bench: {STARTS} seeded random starts per problem\n");

    for problem in [pick_and_place(), same_orientation(), tilt_cup()] {
        let starts = random_starts(&robot, &problem.world, STARTS, 11);
        let worlds = vec![problem.world.clone(); starts.len()];
        bench_problem(&robot, &problem, &starts, &worlds);
    }
    {
        let problem = reach_past_obstacle();
        let target = Point3::from(Vector3::from(REACH_TARGET));
        let (mut starts, mut worlds) = (Vec::new(), Vec::new());
        for q in random_starts(&robot, &problem.world, 20 * STARTS, 12) {
            if starts.len() == STARTS {
                break;
            }
            let start = Point3::from(robot.fk(&q).translation.vector);
            if (start - target).norm() < 0.4 {
                continue;
            }
            let obstacle = obstacle_for(&start);
            let box_scene = CollisionWorld::empty()
                .with_shape(
                    None,
                    obstacle,
                    Shape::Box {
                        half_extents: OBSTACLE_HALF,
                    },
                )
                .view(&[]);
            let body = BodyModel::new(&robot);
            let (mut frames, mut centres) = (Vec::new(), Vec::new());
            body.world_spheres(
                &robot,
                &Isometry3::identity(),
                &q,
                &mut frames,
                &mut centres,
            );
            if !body
                .spheres
                .iter()
                .zip(&centres)
                .all(|(s, c)| box_scene.sphere_distance(c, s.ball.radius) > 0.03)
            {
                continue;
            }
            worlds.push(problem.world.clone().with_shape(
                Some("obstacle"),
                obstacle,
                Shape::Box {
                    half_extents: OBSTACLE_HALF,
                },
            ));
            starts.push(q);
        }
        bench_problem(&robot, &problem, &starts, &worlds);
    }
    {
        let problem = unreachable_target();
        let starts = random_starts(&robot, &problem.world, STARTS, 13);
        let worlds = vec![problem.world.clone(); starts.len()];
        bench_problem(&robot, &problem, &starts, &worlds);
    }

    // For scale: one constraint call, closed-form and numerical IK.
    let engine = Engine::new(Limits::default());
    let p = pick_and_place();
    let script = engine
        .compile(&p.plan.stages[1].name, &p.plan.stages[1].code)
        .expect("compiles");
    let mut eval = script.bind(&engine, &p.reps);
    let ee = Isometry3::translation(0.4, 0.2, 0.1);
    let mut calls = Vec::new();
    for _ in 0..200 {
        let t = Instant::now();
        for _ in 0..100 {
            let _ = std::hint::black_box(eval.cost("above_green", &ee));
        }
        calls.push(t.elapsed().as_secs_f64() / 100.0);
    }
    println!();
    report("one constraint call (above_green)", "µs", 1e6, &mut calls);
    let mut rng = XorShift64::new(7);
    let targets: Vec<(Isometry3<f64>, Vec<f64>)> = (0..2000)
        .map(|_| {
            let q = robot.random_joints(&mut rng);
            (robot.fk(&q), q)
        })
        .collect();
    let home = robot.home();
    let mut closed = Vec::new();
    let mut closed_ok = 0;
    for (target, _) in &targets {
        let t = Instant::now();
        let found = std::hint::black_box(robot.ik(target, &home));
        closed.push(t.elapsed().as_secs_f64());
        closed_ok += usize::from(found.is_ok());
    }
    let label = format!(
        "IK, closed form, nearest branch ({closed_ok}/{} found)",
        targets.len()
    );
    report(&label, "µs", 1e6, &mut closed);
    let numerical_robot = Robot::ur5e().without_closed_form();
    let mut numerical = Vec::new();
    let mut numerical_ok = 0;
    for (target, _) in targets.iter().take(500) {
        let t = Instant::now();
        let found = std::hint::black_box(numerical_robot.ik_numerical(
            target,
            &home,
            &IkOptions::default(),
        ));
        numerical.push(t.elapsed().as_secs_f64());
        numerical_ok += usize::from(found.is_ok());
    }
    let label = format!("IK, numerical from home ({numerical_ok}/500 found)");
    report(&label, "µs", 1e6, &mut numerical);
}
