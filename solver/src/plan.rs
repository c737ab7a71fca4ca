//! A whole plan: stage by stage, subgoal then path, waypoints timed within the speed limits,
//! each stage's trajectory gated by the safety check. The robot state (joints, the held
//! object) carries from one stage into the next; the first stage that is not solved ends the
//! plan, because nothing after it could be executed.

use std::collections::HashMap;
use std::time::Instant;

use nalgebra::Isometry3;
use trex_constraints::{Engine, Limits, Reps, StageScript};
use trex_plan::{ConstraintKind, Plan, Stage};
use trex_robot::Robot;

use crate::body::BodyModel;
use crate::collision::{CollisionWorld, Exclusion, SceneView};
use crate::contact::{Touching, contact_time, first_contact};
use crate::path::{PathResult, PathStatus, solve_path};
use crate::pose::to_rows;
use crate::problem::{Deadline, Held, SolveError, SolverOptions, StageProblem, exclusion_for};
use crate::safety::{GateScenes, SafetyLimits, check_trajectory_in};
use crate::subgoal::{SubgoalStatus, solve_subgoal};
use crate::timing::{JointState, MotionLimits, TimedPath, TimingOptions, time_path_with};
use crate::trajectory::{
    ConstraintCost, ConstraintRole, GripperCommand, IkStatus, PlanTrajectory, StageReport,
    StageStatus, StageTrajectory, Waypoint,
};

/// The safety check allows contact (a held object standing on the table at the start of its
/// stage has distance 0) up to rounding, never penetration beyond this (metres).
pub const SAFETY_CONTACT_TOLERANCE: f64 = 1e-4;

/// Solves every stage of `plan` from joints `start_q`. Bad inputs (joints of the wrong length
/// or outside the limits, a non-finite base pose) are errors; everything a stage can get wrong
/// (script errors, unsatisfiable or unreachable goals, unsafe trajectories) is reported in
/// that stage's status and report.
#[allow(clippy::too_many_arguments)]
pub fn solve_plan(
    robot: &Robot,
    world_from_base: &Isometry3<f64>,
    start_q: &[f64],
    plan: &Plan,
    reps: &Reps,
    world: &CollisionWorld,
    options: &SolverOptions,
) -> Result<PlanTrajectory, SolveError> {
    check_inputs(robot, world_from_base, start_q)?;
    let plan_start = Instant::now();
    let gate = SafetyLimits::for_options(robot, options, SAFETY_CONTACT_TOLERANCE)?;
    let motion = Motion {
        timing: gate.motion.with_speed_fraction(options.speed_fraction),
        gate,
    };
    let engine = Engine::new(Limits::default());
    let body = BodyModel::new(robot);
    let mut state = RobotState::new(start_q, reps);
    // The scene as the plan has changed it: a released object is where it was put.
    let mut moved_world: Option<CollisionWorld> = None;
    let mut views: HashMap<(bool, Vec<String>), SceneView> = HashMap::new();
    let mut stages = Vec::with_capacity(plan.stages.len());
    for stage in &plan.stages {
        let world_now = moved_world.as_ref().unwrap_or(world);
        let deadline = Deadline::for_stage(options, plan_start, Instant::now());
        let out = solve_stage(
            robot,
            &body,
            world_from_base,
            stage,
            &engine,
            world_now,
            &mut views,
            &mut state,
            options,
            deadline,
            &motion,
        );
        if let Some((object, delta)) = state.released.take() {
            moved_world = Some(world_now.moved_object(&object, &delta));
            views.clear();
        }
        let solved = out.status.is_solved();
        stages.push(out);
        if !solved {
            break;
        }
    }
    Ok(PlanTrajectory {
        instruction: plan.instruction.clone(),
        world_from_base: to_rows(world_from_base),
        complete: stages.len() == plan.stages.len() && stages.iter().all(|s| s.status.is_solved()),
        stages,
    })
}

fn check_inputs(
    robot: &Robot,
    world_from_base: &Isometry3<f64>,
    start_q: &[f64],
) -> Result<(), SolveError> {
    if !world_from_base
        .to_homogeneous()
        .iter()
        .all(|v| v.is_finite())
    {
        return Err(SolveError::BadBase);
    }
    if start_q.len() != robot.dof() {
        return Err(SolveError::BadStart(format!(
            "{} values for a {}-joint robot",
            start_q.len(),
            robot.dof()
        )));
    }
    if !robot.within_limits(start_q) {
        return Err(SolveError::BadStart(format!(
            "{start_q:?} is outside the joint limits"
        )));
    }
    Ok(())
}

/// The limits a stage's motion is timed within and the gate enforces.
struct Motion {
    /// The gate's: URDF velocities, configured acceleration and jerk.
    gate: SafetyLimits,
    /// What the timing plans within: the gate's, velocities at the speed fraction.
    timing: MotionLimits,
}

/// Half the hand's width across its fingers (the palm, 12.5 cm): how far round a pushed
/// object's representation the hand may touch it.
const HAND_HALF_WIDTH: f64 = 0.0625;

/// What carries from one stage to the next: where the robot is, what it holds, what it knows.
/// [`solve_plan`] keeps one across the plan; a closed-loop executor keeps one across stages
/// and updates it from what it measures (the joints, the representations re-perceived).
#[derive(Clone, Debug)]
pub struct RobotState {
    /// Joint positions the next stage starts from.
    pub q: Vec<f64>,
    /// Seconds from the start of the plan the next stage starts at.
    pub time: f64,
    /// Representations as last known: a held object's as at its grasp.
    pub reps: Reps,
    /// The object in the hand.
    pub held: Option<Held>,
    /// The last waypoint executed (the safety check's continuity reference).
    pub last: Option<Waypoint>,
    /// Objects picked up and not yet put down: their observed points are stale.
    pub ever_grasped: Vec<String>,
    /// Set by a release: the object as observed (its exclusion) and the motion it made.
    pub released: Option<(Exclusion, Isometry3<f64>)>,
    /// A subgoal pose to start the next solve's search from (a re-solve of the same stage
    /// starts where the last solution was); [`StageSolver::solve`] uses it once.
    pub warm: Option<Isometry3<f64>>,
}

impl RobotState {
    /// At joints `q`, time 0, holding nothing, knowing `reps`.
    pub fn new(q: &[f64], reps: &Reps) -> RobotState {
        RobotState {
            q: q.to_vec(),
            time: 0.0,
            reps: reps.clone(),
            held: None,
            last: None,
            ever_grasped: Vec::new(),
            released: None,
            warm: None,
        }
    }
}

/// The scene views a plan's stages use, cached by what they leave out (building one is the
/// expensive part, milliseconds): keep one per collision world.
pub type ViewCache = HashMap<(bool, Vec<String>), SceneView>;

/// Solves stages one at a time, for an executor that re-perceives between them (or within
/// them): the pieces [`solve_plan`] sets up once, held together.
pub struct StageSolver<'a> {
    robot: &'a Robot,
    body: BodyModel,
    world_from_base: Isometry3<f64>,
    engine: Engine,
    options: SolverOptions,
    motion: Motion,
}

impl<'a> StageSolver<'a> {
    /// A solver for `robot` standing at `world_from_base`.
    pub fn new(
        robot: &'a Robot,
        world_from_base: &Isometry3<f64>,
        options: &SolverOptions,
    ) -> Result<StageSolver<'a>, SolveError> {
        check_inputs(robot, world_from_base, &robot.home())?;
        let gate = SafetyLimits::for_options(robot, options, SAFETY_CONTACT_TOLERANCE)?;
        Ok(StageSolver {
            robot,
            body: BodyModel::new(robot),
            world_from_base: *world_from_base,
            engine: Engine::new(Limits::default()),
            options: options.clone(),
            motion: Motion {
                timing: gate.motion.with_speed_fraction(options.speed_fraction),
                gate,
            },
        })
    }

    /// Solves `stage` from `state` in `world` (whose views `views` caches), and on success
    /// advances `state` past it: at the stage's last waypoint, holding what it grasped, a
    /// released object where the hand put it ([`RobotState::released`] says how it moved).
    pub fn solve(
        &self,
        stage: &Stage,
        world: &CollisionWorld,
        views: &mut ViewCache,
        state: &mut RobotState,
    ) -> StageTrajectory {
        // Each solve is a stage of its own: the executor that calls this bounds the run.
        let now = Instant::now();
        let out = solve_stage(
            self.robot,
            &self.body,
            &self.world_from_base,
            stage,
            &self.engine,
            world,
            views,
            state,
            &self.options,
            Deadline::for_stage(&self.options, now, now),
            &self.motion,
        );
        // A warm start is for one solve: the next stage searches afresh.
        state.warm = None;
        out
    }

    /// The options it solves with.
    pub fn options(&self) -> &SolverOptions {
        &self.options
    }
}

#[allow(clippy::too_many_arguments)]
fn solve_stage(
    robot: &Robot,
    body: &BodyModel,
    world_from_base: &Isometry3<f64>,
    stage: &Stage,
    engine: &Engine,
    world: &CollisionWorld,
    views: &mut HashMap<(bool, Vec<String>), SceneView>,
    state: &mut RobotState,
    options: &SolverOptions,
    deadline: Deadline,
    motion: &Motion,
) -> StageTrajectory {
    let started = Instant::now();
    let mut out = StageTrajectory {
        name: stage.name.clone(),
        status: StageStatus::Error,
        waypoints: Vec::new(),
        report: StageReport::empty(),
    };
    if deadline.passed() {
        let late = SolveError::OutOfTime {
            stage: stage.name.clone(),
            limit: deadline.limit,
            function: None,
        };
        out.report.reason = Some(late.to_string());
        return out;
    }
    let script = match compile(engine, stage) {
        Ok(s) => s,
        Err(e) => {
            out.report.reason = Some(e.to_string());
            return out;
        }
    };
    let mut excluded: Vec<String> = state.ever_grasped.clone();
    excluded.extend(stage.grasp.iter().cloned());
    // A stage that neither grasps nor holds anything but names objects moves the bare hand
    // onto them — a push, a press, a lid swung shut: touching them is the point, so they leave
    // its collision scene as a grasped object does, as far round their representation as the
    // hand is wide (a point stands for an object the hand spans) — but only for the press:
    // until contact they are obstacles like anything else (`crate::contact`).
    let pushed: Vec<String> = if stage.grasp.is_none() && state.held.is_none() {
        stage
            .constraints
            .iter()
            .flat_map(|c| c.objects.iter().cloned())
            .collect()
    } else {
        Vec::new()
    };
    excluded.extend(pushed.iter().cloned());
    excluded.sort();
    excluded.dedup();
    let exclusions_for = |objects: &[String]| -> Vec<Exclusion> {
        objects
            .iter()
            .map(|o| {
                let reach = if pushed.contains(o) {
                    HAND_HALF_WIDTH
                } else {
                    0.0
                };
                exclusion_for(o, &state.reps, options.exclusion_radius + reach)
            })
            .collect()
    };
    // The approach scene of a touching stage: the touched objects are obstacles until
    // contact (`crate::contact`).
    let mut approach_excluded: Vec<String> = state.ever_grasped.clone();
    approach_excluded.extend(stage.grasp.iter().cloned());
    approach_excluded.sort();
    approach_excluded.dedup();
    if !pushed.is_empty() {
        views
            .entry((true, approach_excluded.clone()))
            .or_insert_with(|| {
                let exclusions: Vec<Exclusion> = approach_excluded
                    .iter()
                    .map(|o| exclusion_for(o, &state.reps, options.exclusion_radius))
                    .collect();
                world.view(&exclusions)
            });
    }
    let mut bystanders_excluded = excluded.clone();
    bystanders_excluded.extend(
        stage
            .constraints
            .iter()
            .flat_map(|c| c.objects.iter().cloned()),
    );
    bystanders_excluded.sort();
    bystanders_excluded.dedup();
    // Views are cached by what they leave out; pushed objects are left out wider.
    let scene_key: Vec<String> = excluded
        .iter()
        .map(|o| {
            if pushed.contains(o) {
                format!("pushed:{o}")
            } else {
                o.clone()
            }
        })
        .collect();
    views
        .entry((true, scene_key.clone()))
        .or_insert_with(|| world.view(&exclusions_for(&excluded)));
    views
        .entry((false, bystanders_excluded.clone()))
        .or_insert_with(|| world.view_without_table(&exclusions_for(&bystanders_excluded)));
    let (Some(scene), Some(clear_of)) = (
        views.get(&(true, scene_key)),
        views.get(&(false, bystanders_excluded)),
    ) else {
        out.report.reason = Some("internal: scene views missing".into());
        return out;
    };
    let touching = if pushed.is_empty() {
        None
    } else {
        let Some(approach) = views.get(&(true, approach_excluded)) else {
            out.report.reason = Some("internal: the approach scene is missing".into());
            return out;
        };
        Some(Touching {
            approach,
            along_path: stage.constraints.iter().any(|c| {
                c.kind == ConstraintKind::Path && c.objects.iter().any(|o| pushed.contains(o))
            }),
        })
    };
    let problem = StageProblem {
        name: stage.name.clone(),
        robot,
        body,
        world_from_base: *world_from_base,
        scene,
        clear_of,
        reps: &state.reps,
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
        held: state.held.clone(),
        deadline: Some(deadline),
    };
    let mut eval = script.bind(engine, &state.reps);
    let outcome = plan_stage(
        &problem,
        touching,
        &mut eval,
        state,
        options,
        &motion.timing,
    );
    out.report.solve_time_s = started.elapsed().as_secs_f64();
    match outcome {
        Err(e) => {
            out.report.reason = Some(e.to_string());
            out
        }
        Ok((mut planned, contact_from)) => {
            planned.report.solve_time_s = started.elapsed().as_secs_f64();
            let scenes = match (touching, contact_from) {
                (None, _) => GateScenes::one(scene),
                (Some(t), None) => GateScenes::one(t.approach),
                (Some(t), Some(from)) => GateScenes {
                    approach: t.approach,
                    contact: Some((from, scene)),
                },
            };
            if planned.status == StageStatus::Solved
                && let Err(reason) = check_trajectory_in(
                    robot,
                    body,
                    world_from_base,
                    scenes,
                    state.held.as_ref(),
                    &planned.waypoints,
                    state.last.as_ref(),
                    &motion.gate,
                )
            {
                planned.status = StageStatus::Unsafe;
                planned.report.reason = Some(format!("safety check: {reason}"));
            }
            drop(problem);
            if planned.status == StageStatus::Solved {
                advance(
                    state,
                    scene,
                    robot,
                    world_from_base,
                    &planned,
                    stage,
                    options,
                );
            }
            planned
        }
    }
}

/// The stage's script, with every function its constraints name.
fn compile(engine: &Engine, stage: &Stage) -> Result<StageScript, SolveError> {
    let script = engine.compile(&stage.name, &stage.code)?;
    for c in &stage.constraints {
        if !script.has_function(&c.function) {
            return Err(SolveError::UndefinedFunction {
                stage: stage.name.clone(),
                constraint: c.text.clone(),
                function: c.function.clone(),
                available: script.functions(),
            });
        }
    }
    Ok(script)
}

/// The stage's subgoal, path and timed waypoints (before the safety check), and for a
/// touching stage when contact begins (plan clock; none: it never touches).
fn plan_stage(
    problem: &StageProblem<'_>,
    touching: Option<Touching<'_>>,
    eval: &mut trex_constraints::Evaluator<'_>,
    state: &RobotState,
    options: &SolverOptions,
    limits: &MotionLimits,
) -> Result<(StageTrajectory, Option<f64>), SolveError> {
    let mut out = StageTrajectory {
        name: problem.name.clone(),
        status: StageStatus::Solved,
        waypoints: Vec::new(),
        report: StageReport::empty(),
    };
    let roles = problem.all_functions();
    let sub = solve_subgoal(problem, eval, &state.q, state.warm.as_ref(), options)?;
    out.report.subgoal_time_s = sub.time_s;
    out.report.evaluations = sub.evaluations;
    out.report.costs = costs_report(&roles, &sub.costs, &[], options);
    out.report.min_collision_distance = finite(sub.min_distance);
    out.report.ik = if sub.q.is_some() {
        IkStatus::Ok
    } else {
        IkStatus::NoSolution
    };
    let goal_q = match (&sub.status, &sub.q) {
        (SubgoalStatus::Solved, Some(q)) => q.clone(),
        (status, _) => {
            out.status = match status {
                SubgoalStatus::Unsatisfied => StageStatus::Unsatisfied,
                _ => StageStatus::Unreachable,
            };
            out.report.reason = Some(subgoal_reason(&sub, &roles, options));
            return Ok((out, None));
        }
    };
    let (path, contact) = plan_path(
        problem, touching, eval, &state.q, &sub.pose, &goal_q, options,
    )?;
    out.report.path_time_s = path.time_s;
    out.report.evaluations += path.evaluations;
    out.report.costs = costs_report(&roles, &sub.costs, &path.path_costs, options);
    out.report.min_collision_distance = finite(sub.min_distance.min(path.min_distance));
    if let PathStatus::Failed { reason, constraint } = &path.status {
        out.status = if *constraint {
            StageStatus::Unsatisfied
        } else {
            StageStatus::Unreachable
        };
        out.report.reason = Some(format!("no path: {reason}"));
        return Ok((out, None));
    }
    let timing = Instant::now();
    let timed = timed_waypoints(problem, &path.joints, state.time, options, limits);
    out.report.timing_time_s = timing.elapsed().as_secs_f64();
    let mut contact_from = None;
    match timed {
        Ok((waypoints, timed)) => {
            out.waypoints = waypoints;
            contact_from = contact.map(|c| contact_time(&timed, c, state.time));
        }
        Err(e) => {
            out.status = StageStatus::Error;
            out.report.reason = Some(format!("timing: {e}"));
        }
    }
    Ok((out, contact_from))
}

/// The stage's path and, for a touching stage, the sample where contact begins: planned with
/// the touched objects as obstacles unless the stage works them along its path or that
/// finds no path, then without them (see [`crate::contact`]).
fn plan_path(
    problem: &StageProblem<'_>,
    touching: Option<Touching<'_>>,
    eval: &mut trex_constraints::Evaluator<'_>,
    start_q: &[f64],
    goal: &Isometry3<f64>,
    goal_q: &[f64],
    options: &SolverOptions,
) -> Result<(PathResult, Option<usize>), SolveError> {
    let Some(touching) = touching else {
        return Ok((
            solve_path(problem, eval, start_q, goal, goal_q, options)?,
            None,
        ));
    };
    let contact = |path: &PathResult| {
        first_contact(
            problem,
            touching.approach,
            &path.joints,
            options.path_clearance,
        )
    };
    let mut spent = (0, 0.0);
    if !touching.along_path {
        let approach = problem.in_scene(touching.approach);
        let path = solve_path(&approach, eval, start_q, goal, goal_q, options)?;
        if path.status == PathStatus::Solved {
            let at = contact(&path);
            return Ok((path, at));
        }
        spent = (path.evaluations, path.time_s);
    }
    let mut path = solve_path(problem, eval, start_q, goal, goal_q, options)?;
    path.evaluations += spent.0;
    path.time_s += spent.1;
    let at = contact(&path);
    Ok((path, at))
}

fn subgoal_reason(
    sub: &crate::subgoal::SubgoalResult,
    roles: &[(String, ConstraintRole)],
    options: &SolverOptions,
) -> String {
    let unmet: Vec<String> = roles
        .iter()
        .zip(&sub.costs)
        .filter(|(_, c)| **c > options.constraint_tolerance)
        .map(|((f, _), c)| format!("{f} = {c:.4}"))
        .collect();
    let mut parts = Vec::new();
    if !unmet.is_empty() {
        parts.push(format!("constraints not met: {}", unmet.join(", ")));
    }
    if sub.q.is_none() {
        parts.push("the best pose has no IK solution within the joint limits".to_string());
    }
    if sub.min_distance < 0.0 {
        parts.push(format!(
            "the best pose collides ({:.4} m)",
            sub.min_distance
        ));
    }
    if parts.is_empty() {
        parts
            .push("the constraints can be met, but not at a reachable, collision-free pose".into());
    }
    format!("subgoal: {}", parts.join("; "))
}

fn costs_report(
    roles: &[(String, ConstraintRole)],
    at_subgoal: &[f64],
    along_path: &[f64],
    options: &SolverOptions,
) -> Vec<ConstraintCost> {
    let n_sub = roles
        .iter()
        .filter(|(_, r)| *r == ConstraintRole::Subgoal)
        .count();
    roles
        .iter()
        .enumerate()
        .map(|(i, (f, role))| {
            let mut cost = at_subgoal.get(i).copied().unwrap_or(0.0);
            if *role == ConstraintRole::Path
                && let Some(c) = along_path.get(i - n_sub)
            {
                cost = cost.max(*c);
            }
            let cost = if cost.is_finite() { cost } else { f64::MAX };
            ConstraintCost {
                function: f.clone(),
                role: *role,
                cost,
                satisfied: cost <= options.constraint_tolerance,
            }
        })
        .collect()
}

fn finite(d: f64) -> Option<f64> {
    d.is_finite().then_some(d)
}

/// The joint path timed within `limits` from rest to rest (blending through every sample) and
/// the TCP no faster than `max_tcp_speed` between samples: its knots as waypoints from
/// `start_time` on; grasp stages end with a close, release stages with an open, once the
/// robot has stopped.
fn timed_waypoints(
    problem: &StageProblem<'_>,
    joints: &[Vec<f64>],
    start_time: f64,
    options: &SolverOptions,
    limits: &MotionLimits,
) -> Result<(Vec<Waypoint>, TimedPath), crate::timing::TimingError> {
    let tcps: Vec<Isometry3<f64>> = joints.iter().map(|q| problem.tcp(q)).collect();
    let min_segment_s = tcps
        .windows(2)
        .map(|w| (w[1].translation.vector - w[0].translation.vector).norm() / options.max_tcp_speed)
        .collect();
    let start = joints
        .first()
        .map(|q| JointState::at_rest(q))
        .unwrap_or_else(|| JointState::at_rest(&[]));
    let timed = time_path_with(joints, &start, limits, &TimingOptions { min_segment_s })?;
    let mut out: Vec<Waypoint> = timed
        .knots()
        .iter()
        .map(|k| Waypoint {
            pose: to_rows(&problem.tcp(&k.state.q)),
            gripper: GripperCommand::Hold,
            joints: k.state.q.clone(),
            velocity: k.state.qd.clone(),
            acceleration: k.state.qdd.clone(),
            time: start_time + k.t,
        })
        .collect();
    let action = if problem.grasp.is_some() {
        Some(GripperCommand::Close)
    } else if problem.release {
        Some(GripperCommand::Open)
    } else {
        None
    };
    if let (Some(action), Some(last)) = (action, out.last().cloned()) {
        out.push(Waypoint {
            gripper: action,
            time: last.time + options.gripper_time,
            ..last
        });
    }
    Ok((out, timed))
}

/// After a solved stage: the robot is at its last waypoint, holding what it grasped, and a
/// released object is where the hand put it.
fn advance(
    state: &mut RobotState,
    scene: &SceneView,
    robot: &Robot,
    world_from_base: &Isometry3<f64>,
    planned: &StageTrajectory,
    stage: &Stage,
    options: &SolverOptions,
) {
    let Some(last) = planned.waypoints.last() else {
        return;
    };
    state.q = last.joints.clone();
    state.time = last.time;
    state.last = Some(last.clone());
    let ee = world_from_base * robot.fk(&state.q);
    if stage.release
        && let Some(held) = state.held.take()
    {
        let delta = held.delta(&ee);
        let observed = exclusion_for(&held.object, &state.reps, options.exclusion_radius);
        state.reps = state.reps.moved_with(&held.object, &delta);
        state.ever_grasped.retain(|o| *o != held.object);
        state.released = Some((observed, delta));
    }
    if let Some(object) = &stage.grasp {
        state.held = Some(Held::new(
            object,
            ee,
            &state.reps,
            options.held_object_radius,
            scene,
        ));
        if !state.ever_grasped.contains(object) {
            state.ever_grasped.push(object.clone());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use trex_constraints::ConstraintError;

    fn stage(code: &str) -> Stage {
        let text = format!(
            r#"{{"instruction": "x", "stages": [{{"name": "lift",
                "constraints": [{{"text": "above the table", "objects": [], "type": "subgoal", "fn": "above"}}],
                "code": {code:?}}}]}}"#
        );
        Plan::from_json_str("test", &text).unwrap().stages.remove(0)
    }

    #[test]
    fn a_constraint_naming_an_undefined_function_is_refused_by_name() {
        let engine = Engine::new(Limits::default());
        let Err(e) = compile(&engine, &stage("fn below(ee, reps) { 0.0 }")) else {
            panic!("compiled a stage whose constraint has no function");
        };
        assert!(
            matches!(&e, SolveError::UndefinedFunction { function, .. } if function == "above"),
            "{e:?}"
        );
        assert_eq!(
            e.to_string(),
            "stage \"lift\": constraint \"above the table\" names function above, which the code does not define (it has: below)"
        );
    }

    #[test]
    fn a_script_that_does_not_compile_keeps_the_engine_error() {
        let engine = Engine::new(Limits::default());
        let Err(e) = compile(&engine, &stage("fn above(ee, reps) { distance(")) else {
            panic!("compiled broken code");
        };
        assert!(
            matches!(&e, SolveError::Constraint(ConstraintError::Compile { stage, .. }) if stage == "lift"),
            "{e:?}"
        );
    }
}
