//! The path from the current joints to the subgoal: a Cartesian route through free control
//! points (none when the straight line is clear), IK along dense samples seeded by the previous
//! sample (joint-space continuity), path constraints and clearance at every sample, then a
//! clarabel smoothing pass that is kept only if it stays collision-free. Grasp stages end in a
//! straight approach along the gripper axis from a backed-off pre-grasp pose.

use std::time::Instant;

use nalgebra::{Isometry3, Point3, Translation3, Vector3};
use trex_constraints::Evaluator;

use crate::optimise::NelderMead;
use crate::pose::{densify, interpolate, pose_error};
use crate::problem::{SolveError, SolverOptions, StageProblem};
use crate::smoothing::smooth_joint_path;

/// ReKep's path weights (notes/solver-reference.md), plus the hard terms a feasible path needs.
const W_CONSTRAINT: f64 = 200.0;
const W_COLLISION: f64 = 0.5;
const W_LENGTH: f64 = 4.0;
const W_CLEARANCE: f64 = 200.0;
const IK_FAILURE: f64 = 20.0;
const JOINT_JUMP: f64 = 20.0;
/// How fast the clearance required near an end grows with the distance from it.
const END_SLOPE: f64 = 0.5;
/// Distances are compared with this much slack (numerical noise of the sphere queries).
const CLEARANCE_SLACK: f64 = 1e-6;
/// Detour seeds scored at least, when an early one is already feasible.
const SEEDS_AFTER_SUCCESS: usize = 4;
/// Largest joint step between samples of a joint-space route (rad).
const JOINT_SAMPLE: f64 = 0.05;

/// Whether [`solve_path`] found a path.
#[derive(Clone, Debug, PartialEq)]
pub enum PathStatus {
    /// A path that meets every requirement.
    Solved,
    /// No path met every requirement; the reason says which failed.
    Failed {
        /// What the best path tried fails on, in words.
        reason: String,
        /// True when it fails only on a path constraint (the stage is `unsatisfied`); false
        /// for IK, a joint jump, self-collision or clearance (`unreachable`).
        constraint: bool,
    },
}

/// The path [`solve_path`] found for one stage, or the best it tried, with what it measured.
#[derive(Clone, Debug)]
pub struct PathResult {
    /// Solved or why not.
    pub status: PathStatus,
    /// Joint values from the start (first) to the subgoal (last), about `sample_step` apart.
    pub joints: Vec<Vec<f64>>,
    /// Index in `joints` where the straight grasp approach starts (grasp stages).
    pub approach_start: Option<usize>,
    /// Worst cost of each path function along the path.
    pub path_costs: Vec<f64>,
    /// Smallest signed distance of hand, held object and arm to the scene along the path.
    pub min_distance: f64,
    /// Free control points used (0: the straight line was clear).
    pub control_points: usize,
    /// Whether the smoothing QP's result was kept (it passed the same checks).
    pub smoothed: bool,
    /// Cost-function evaluations spent.
    pub evaluations: usize,
    /// Wall-clock seconds spent.
    pub time_s: f64,
}

/// One traced route: its samples' joints and how it fares.
#[derive(Clone, Debug)]
struct Trace {
    joints: Vec<Vec<f64>>,
    cost: f64,
    feasible: bool,
    worst: Vec<f64>,
    min_distance: f64,
    reason: Option<(String, bool)>,
}

/// Scores routes between two fixed ends.
struct Tracer<'p, 'a> {
    problem: &'p StageProblem<'a>,
    options: &'p SolverOptions,
    start: Isometry3<f64>,
    end: Isometry3<f64>,
    /// Clearance at the two ends: samples near an end need only as much as the end has.
    start_clearance: f64,
    end_clearance: f64,
    /// The end's joints, when fixed (the subgoal's IK solution).
    end_q: Option<Vec<f64>>,
    costs: Vec<f64>,
    frames: Vec<Isometry3<f64>>,
    centres: Vec<Point3<f64>>,
    evaluations: usize,
}

impl<'p, 'a> Tracer<'p, 'a> {
    fn new(
        problem: &'p StageProblem<'a>,
        options: &'p SolverOptions,
        start_q: &[f64],
        end: Isometry3<f64>,
        end_q: Option<&[f64]>,
    ) -> Self {
        let start = problem.tcp(start_q);
        let mut t = Tracer {
            problem,
            options,
            start,
            end,
            start_clearance: 0.0,
            end_clearance: 0.0,
            end_q: end_q.map(<[f64]>::to_vec),
            costs: Vec::new(),
            frames: Vec::new(),
            centres: Vec::new(),
            evaluations: 0,
        };
        t.start_clearance = t.clearance(&start, start_q);
        t.end_clearance = match end_q {
            Some(q) => t.clearance(&end, q),
            None => problem.hand_clearance(&end),
        };
        t
    }

    /// Smallest distance of hand, held object and arm at (pose, q).
    fn clearance(&mut self, pose: &Isometry3<f64>, q: &[f64]) -> f64 {
        self.clearances(pose, q).0
    }

    /// (scene clearance as `clearance`, smallest gap between links that may collide).
    fn clearances(&mut self, pose: &Isometry3<f64>, q: &[f64]) -> (f64, f64) {
        let p = self.problem;
        p.body.world_spheres(
            p.robot,
            &p.world_from_base,
            q,
            &mut self.frames,
            &mut self.centres,
        );
        let scene = p.hand_clearance(pose).min(p.body.arm_scene_distance(
            p.scene,
            &self.frames,
            &self.centres,
        ));
        (scene, p.body.self_distance(&self.centres).0)
    }

    /// The clearance a sample at `position` must keep: the full path clearance away from the
    /// ends; near an end, what that end has (even in contact, as a held object standing on the
    /// table is) plus half the way from it, so a path may leave or approach a contact but
    /// never go deeper than its ends.
    fn required(&self, position: &Vector3<f64>) -> f64 {
        let from_start = (position - self.start.translation.vector).norm();
        let from_end = (position - self.end.translation.vector).norm();
        self.options
            .path_clearance
            .min(self.start_clearance + END_SLOPE * from_start)
            .min(self.end_clearance + END_SLOPE * from_end)
            - CLEARANCE_SLACK
    }

    /// The route start → via… → end, positions linear, orientation slerped by arc length.
    fn route(&self, via: &[Point3<f64>]) -> Vec<Isometry3<f64>> {
        let mut knots: Vec<Vector3<f64>> = vec![self.start.translation.vector];
        knots.extend(via.iter().map(|p| p.coords));
        knots.push(self.end.translation.vector);
        let lengths: Vec<f64> = knots.windows(2).map(|w| (w[1] - w[0]).norm()).collect();
        let total: f64 = lengths.iter().sum::<f64>().max(1e-12);
        let mut poses = Vec::new();
        let mut done = 0.0;
        for (i, w) in knots.windows(2).enumerate() {
            let s0 = done / total;
            done += lengths[i];
            let s1 = done / total;
            let a = Isometry3::from_parts(
                Translation3::from(w[0]),
                interpolate(&self.start, &self.end, s0).rotation,
            );
            let b = Isometry3::from_parts(
                Translation3::from(w[1]),
                interpolate(&self.start, &self.end, s1).rotation,
            );
            let mut segment = densify(&a, &b, self.options.sample_step, self.options.sample_turn);
            if i > 0 {
                segment.remove(0);
            }
            poses.extend(segment);
        }
        if let Some(last) = poses.last_mut() {
            *last = self.end;
        }
        poses
    }

    /// IK along `poses`, each sample seeded by the previous one (joint-space continuity), to
    /// the end as well: the branch the route arrives on may differ from the subgoal's IK
    /// solution, and is as good a goal configuration if it passes the same checks. Returns the
    /// joints and how many samples had no solution (they repeat the previous joints).
    fn ik_chain(&self, poses: &[Isometry3<f64>], seed_q: &[f64]) -> (Vec<Vec<f64>>, usize) {
        let p = self.problem;
        let base_from_world = p.base_from_world();
        let mut joints: Vec<Vec<f64>> = Vec::with_capacity(poses.len());
        let mut failures = 0;
        for (i, pose) in poses.iter().enumerate() {
            let q = if i == 0 {
                seed_q.to_vec()
            } else {
                let prev = &joints[i - 1];
                match p.robot.ik(&(base_from_world * pose), prev) {
                    Ok(s) => s.q,
                    Err(_) => {
                        failures += 1;
                        prev.clone()
                    }
                }
            };
            joints.push(q);
        }
        (joints, failures)
    }

    /// A Cartesian route through IK.
    fn trace(
        &mut self,
        eval: &mut Evaluator<'_>,
        poses: &[Isometry3<f64>],
        seed_q: &[f64],
    ) -> Result<Trace, SolveError> {
        let (joints, failures) = self.ik_chain(poses, seed_q);
        self.evaluate(eval, poses, joints, failures)
    }

    /// A joint-space route (poses by FK), e.g. after smoothing.
    fn trace_joints(
        &mut self,
        eval: &mut Evaluator<'_>,
        joints: Vec<Vec<f64>>,
    ) -> Result<Trace, SolveError> {
        let poses: Vec<Isometry3<f64>> = joints.iter().map(|q| self.problem.tcp(q)).collect();
        self.evaluate(eval, &poses, joints, 0)
    }

    /// Scores samples (pose, joints) for everything a path needs: continuity, clearance,
    /// path constraints, length.
    fn evaluate(
        &mut self,
        eval: &mut Evaluator<'_>,
        poses: &[Isometry3<f64>],
        joints: Vec<Vec<f64>>,
        ik_failures: usize,
    ) -> Result<Trace, SolveError> {
        self.evaluations += 1;
        let p = self.problem;
        let n_path = p.path_functions.len();
        let mut worst = vec![f64::NEG_INFINITY; n_path];
        let mut jumps = 0usize;
        let (mut constraint, mut collision, mut short) = (0.0, 0.0, 0.0);
        let mut self_overlap = 0.0;
        let mut min_distance = f64::INFINITY;
        let mut length = 0.0;
        for (i, (pose, q)) in poses.iter().zip(&joints).enumerate() {
            if i > 0 {
                let (dp, dr) = pose_error(pose, &poses[i - 1]);
                length += dp + dr;
                if max_step(q, &joints[i - 1]) > self.options.max_joint_step {
                    jumps += 1;
                }
            }
            let (d, own) = self.clearances(pose, q);
            self_overlap += (-own).max(0.0);
            min_distance = min_distance.min(d);
            collision += W_COLLISION * (self.options.collision_margin - d).max(0.0);
            short += (self.required(&pose.translation.vector) - d).max(0.0);
            if n_path > 0 {
                p.update_reps(eval, pose);
                let mut costs = std::mem::take(&mut self.costs);
                p.costs(eval, pose, &p.path_functions, &mut costs)?;
                for (w, c) in worst.iter_mut().zip(&costs) {
                    *w = w.max(*c);
                    constraint += W_CONSTRAINT * c.max(0.0);
                }
                self.costs = costs;
            }
        }
        let tol = self.options.constraint_tolerance;
        let reason = if ik_failures > 0 {
            Some((
                format!("{ik_failures} path samples have no IK solution"),
                false,
            ))
        } else if jumps > 0 {
            Some((
                format!("the joints jump between {jumps} neighbouring samples (IK branch change)"),
                false,
            ))
        } else if self_overlap > 0.0 {
            Some((
                "the arm collides with itself along the path".to_string(),
                false,
            ))
        } else if short > 0.0 {
            Some((
                format!(
                    "the path comes within {:.4} m of the scene (clearance {:.3} m required)",
                    min_distance, self.options.path_clearance
                ),
                false,
            ))
        } else if let Some((i, w)) = worst.iter().enumerate().find(|(_, w)| **w > tol) {
            Some((
                format!(
                    "path constraint {} reaches cost {w:.4} along the path",
                    p.path_functions[i]
                ),
                true,
            ))
        } else {
            None
        };
        let cost = constraint
            + collision
            + W_CLEARANCE * (short + self_overlap)
            + W_LENGTH * length
            + IK_FAILURE * ik_failures as f64
            + JOINT_JUMP * jumps as f64;
        Ok(Trace {
            joints,
            cost,
            feasible: reason.is_none(),
            worst: worst
                .into_iter()
                .map(|w| if w.is_finite() { w } else { 0.0 })
                .collect(),
            min_distance,
            reason,
        })
    }

    /// Joint-space polyline start → via… → end, split so that no joint moves more than
    /// `JOINT_SAMPLE` and the TCP no more than the sample step between samples.
    fn joint_route(&self, start_q: &[f64], via: &[Vec<f64>], end_q: &[f64]) -> Vec<Vec<f64>> {
        let mut knots: Vec<&[f64]> = vec![start_q];
        knots.extend(via.iter().map(|q| q.as_slice()));
        knots.push(end_q);
        let mut out = vec![start_q.to_vec()];
        for w in knots.windows(2) {
            let tcp_step = pose_error(&self.problem.tcp(w[0]), &self.problem.tcp(w[1])).0;
            let n = ((max_step(w[0], w[1]) / JOINT_SAMPLE)
                .max(tcp_step / self.options.sample_step)
                .ceil() as usize)
                .max(1);
            for k in 1..=n {
                let t = k as f64 / n as f64;
                out.push(
                    w[0].iter()
                        .zip(w[1])
                        .map(|(a, b)| a + (b - a) * t)
                        .collect(),
                );
            }
        }
        out
    }
}

fn max_step(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// Plans the path of `problem` from `start_q` to the subgoal `goal` (world TCP pose, with
/// `goal_q` its IK solution).
pub fn solve_path(
    problem: &StageProblem<'_>,
    eval: &mut Evaluator<'_>,
    start_q: &[f64],
    goal: &Isometry3<f64>,
    goal_q: &[f64],
    options: &SolverOptions,
) -> Result<PathResult, SolveError> {
    let started = Instant::now();
    let d = options.approach_distance;
    // The last bit of the way is a straight line: a grasp comes in along the gripper axis,
    // a release comes down onto its place (world z). The free part ends where it starts.
    let approach_from = if problem.grasp.is_some() {
        Some(goal * Translation3::new(0.0, 0.0, -d))
    } else if problem.release && problem.held.is_some() {
        Some(Translation3::new(0.0, 0.0, d) * goal)
    } else {
        None
    };
    let free_end = approach_from.unwrap_or(*goal);
    // The free part ends at fixed joints: the subgoal's, or the approach start's nearest them
    // (so the approach stays on the subgoal's IK branch).
    let end_q = match approach_from {
        Some(from) => problem
            .robot
            .ik(&(problem.base_from_world() * from), goal_q)
            .ok()
            .map(|s| s.q),
        None => Some(goal_q.to_vec()),
    };
    // A held object first leaves its support straight up (world z), so that it is not
    // dragged across it; if that is blocked, the free route starts where the robot is.
    let mut depart = Vec::new();
    if problem.held.is_some() {
        let here = problem.world_from_base * problem.robot.fk(start_q);
        let lifted = Translation3::new(0.0, 0.0, d) * here;
        let mut lift = Tracer::new(problem, options, start_q, lifted, None);
        let poses = densify(
            &here,
            &lifted,
            options.sample_step * 0.5,
            options.sample_turn,
        );
        let t = lift.trace(eval, &poses, start_q)?;
        if t.reason.is_none() && t.joints.len() > 1 {
            depart = t.joints;
        }
    }
    let start_q = depart.last().map_or(start_q, |q| q.as_slice());
    let mut tracer = Tracer::new(problem, options, start_q, free_end, end_q.as_deref());
    let (free, control_points) = search_free_route(&mut tracer, eval, start_q, options)?;
    let mut evaluations = tracer.evaluations;
    if let Some((reason, constraint)) = free.reason.clone() {
        return Ok(failed(
            reason,
            constraint,
            free,
            control_points,
            evaluations,
            started,
        ));
    }

    // Smooth the free part; keep the smoothing only if it keeps every requirement.
    let mut joints = free.joints.clone();
    let mut smoothed = false;
    let mut trust = options.smoothing_trust;
    for _ in 0..3 {
        let Ok(candidate) = smooth_joint_path(&joints, problem.robot.joint_limits(), trust) else {
            break;
        };
        let check = tracer.trace_joints(eval, candidate.clone())?;
        evaluations += 1;
        if check.feasible {
            joints = candidate;
            smoothed = true;
            break;
        }
        trust *= 0.5;
    }
    let mut final_trace = tracer.trace_joints(eval, joints.clone())?;

    // The approach: the straight line into the subgoal.
    let mut approach_start = None;
    if let Some(from) = approach_from {
        let mut approach = Tracer::new(
            problem,
            options,
            joints.last().map_or(start_q, |q| q),
            *goal,
            Some(goal_q),
        );
        let poses = densify(&from, goal, options.sample_step * 0.5, options.sample_turn);
        let seed = joints.last().cloned().unwrap_or_else(|| start_q.to_vec());
        let t = approach.trace(eval, &poses, &seed)?;
        evaluations += approach.evaluations;
        if let Some((reason, constraint)) = t.reason.clone() {
            let reason = format!("the straight approach fails: {reason}");
            return Ok(failed(
                reason,
                constraint,
                t,
                control_points,
                evaluations,
                started,
            ));
        }
        approach_start = Some(joints.len() - 1);
        final_trace.min_distance = final_trace.min_distance.min(t.min_distance);
        for (w, a) in final_trace.worst.iter_mut().zip(&t.worst) {
            *w = w.max(*a);
        }
        joints.extend(t.joints.into_iter().skip(1));
    }
    if !depart.is_empty() {
        approach_start = approach_start.map(|i| i + depart.len() - 1);
        depart.extend(joints.into_iter().skip(1));
        joints = depart;
    }
    Ok(PathResult {
        status: PathStatus::Solved,
        joints,
        approach_start,
        path_costs: final_trace.worst,
        min_distance: final_trace.min_distance,
        control_points,
        smoothed,
        evaluations,
        time_s: started.elapsed().as_secs_f64(),
    })
}

fn failed(
    reason: String,
    constraint: bool,
    trace: Trace,
    control_points: usize,
    evaluations: usize,
    started: Instant,
) -> PathResult {
    PathResult {
        status: PathStatus::Failed { reason, constraint },
        joints: trace.joints,
        approach_start: None,
        path_costs: trace.worst,
        min_distance: trace.min_distance,
        control_points,
        smoothed: false,
        evaluations,
        time_s: started.elapsed().as_secs_f64(),
    }
}

/// The straight line if it is feasible; otherwise the straight line in joint space, then
/// detours through one or two control points — Cartesian (IK along the way) and joint-space
/// (IK at the control points only) — scored from structured seeds over and beside the line,
/// then Nelder–Mead on the best Cartesian one, keeping the cheapest feasible route seen.
/// Returns the best trace and its control count.
fn search_free_route(
    tracer: &mut Tracer<'_, '_>,
    eval: &mut Evaluator<'_>,
    start_q: &[f64],
    options: &SolverOptions,
) -> Result<(Trace, usize), SolveError> {
    let straight = tracer.route(&[]);
    let line = tracer.trace(eval, &straight, start_q)?;
    if line.feasible {
        return Ok((line, 0));
    }
    let end_q = tracer.end_q.clone();
    if let Some(end_q) = &end_q {
        let joints = tracer.joint_route(start_q, &[], end_q);
        let t = tracer.trace_joints(eval, joints)?;
        if t.feasible {
            return Ok((t, 0));
        }
    }
    let seeds = detour_seeds(&tracer.start, &tracer.end);
    let mut best_feasible: Option<(Trace, usize)> = None;
    let mut best_any: (Trace, usize) = (line, 0);
    let keep = |t: Trace,
                k: usize,
                best_feasible: &mut Option<(Trace, usize)>,
                best_any: &mut (Trace, usize)| {
        if t.feasible {
            if best_feasible.as_ref().is_none_or(|(b, _)| t.cost < b.cost) {
                *best_feasible = Some((t, k));
            }
        } else if t.cost < best_any.0.cost {
            *best_any = (t, k);
        }
    };
    let mut scored: Vec<(f64, Vec<Point3<f64>>)> = Vec::new();
    for (tried, via) in seeds.iter().enumerate() {
        // The seeds run from low, short detours to high and wide ones: once one works, a few
        // more give the length term a choice, and the rest would only be longer.
        if best_feasible.is_some() && tried >= SEEDS_AFTER_SUCCESS {
            break;
        }
        let poses = tracer.route(via);
        let t = tracer.trace(eval, &poses, start_q)?;
        scored.push((t.cost, via.clone()));
        keep(t, via.len(), &mut best_feasible, &mut best_any);
        // The same detour in joint space: IK at the control points, near the joint line.
        if let Some(t) = joint_detour(tracer, eval, start_q, end_q.as_deref(), via)? {
            keep(t, via.len(), &mut best_feasible, &mut best_any);
        }
    }
    if best_feasible.is_none() {
        scored.sort_by(|x, y| x.0.total_cmp(&y.0));
        // Refine the best Cartesian seeds until one yields a feasible route.
        for (_, via) in scored.into_iter().take(2) {
            if tracer.evaluations >= options.path_evaluations {
                break;
            }
            let k = via.len();
            let x0: Vec<f64> = via.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
            let nm = NelderMead {
                max_evaluations: (options.path_evaluations - tracer.evaluations).min(60 * k + 40),
                f_tolerance: 1e-4,
                x_tolerance: 2e-3,
                restarts: 0,
                target: f64::NEG_INFINITY,
            };
            let mut f = |x: &[f64]| -> Result<f64, SolveError> {
                let via: Vec<Point3<f64>> =
                    x.chunks(3).map(|c| Point3::new(c[0], c[1], c[2])).collect();
                let poses = tracer.route(&via);
                let t = tracer.trace(eval, &poses, start_q)?;
                let mut cost = t.cost;
                keep(t, k, &mut best_feasible, &mut best_any);
                if let Some(t) = joint_detour(tracer, eval, start_q, end_q.as_deref(), &via)? {
                    cost = cost.min(t.cost);
                    keep(t, k, &mut best_feasible, &mut best_any);
                }
                Ok(cost)
            };
            nm.minimise(&mut f, &x0, &vec![0.05; 3 * k])?;
            if best_feasible.is_some() {
                break;
            }
        }
    }
    Ok(best_feasible.unwrap_or(best_any))
}

/// A joint-space route through IK solutions at the Cartesian control points `via` (each
/// nearest the joint line at its place), if they all have one.
fn joint_detour(
    tracer: &mut Tracer<'_, '_>,
    eval: &mut Evaluator<'_>,
    start_q: &[f64],
    end_q: Option<&[f64]>,
    via: &[Point3<f64>],
) -> Result<Option<Trace>, SolveError> {
    let Some(end_q) = end_q else {
        return Ok(None);
    };
    let base_from_world = tracer.problem.base_from_world();
    let n = via.len() + 1;
    let via_q: Option<Vec<Vec<f64>>> = via
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let t = (i + 1) as f64 / n as f64;
            let near: Vec<f64> = start_q
                .iter()
                .zip(end_q)
                .map(|(a, b)| a + (b - a) * t)
                .collect();
            let pose = Isometry3::from_parts(
                Translation3::from(p.coords),
                interpolate(&tracer.start, &tracer.end, t).rotation,
            );
            tracer
                .problem
                .robot
                .ik(&(base_from_world * pose), &near)
                .ok()
                .map(|s| s.q)
        })
        .collect();
    let Some(via_q) = via_q else {
        return Ok(None);
    };
    let joints = tracer.joint_route(start_q, &via_q, end_q);
    tracer.trace_joints(eval, joints).map(Some)
}

/// Control points for detours: over the line (one point, two points, or straight up from both
/// ends) and beside it, at a few heights and offsets.
fn detour_seeds(start: &Isometry3<f64>, end: &Isometry3<f64>) -> Vec<Vec<Point3<f64>>> {
    let a = start.translation.vector;
    let b = end.translation.vector;
    let along = b - a;
    let side = {
        let s = Vector3::z().cross(&along);
        if s.norm() > 1e-6 {
            s.normalize()
        } else {
            Vector3::x()
        }
    };
    let up = Vector3::z();
    let at = |t: f64| a + along * t;
    let mut seeds: Vec<Vec<Point3<f64>>> = Vec::new();
    for h in [0.1, 0.2, 0.3, 0.45] {
        seeds.push(vec![Point3::from(at(0.5) + up * h)]);
        seeds.push(vec![
            Point3::from(at(0.25) + up * h),
            Point3::from(at(0.75) + up * h),
        ]);
        seeds.push(vec![Point3::from(a + up * h), Point3::from(b + up * h)]);
    }
    for s in [0.15, 0.3, 0.45] {
        for sign in [1.0, -1.0] {
            seeds.push(vec![Point3::from(at(0.5) + side * s * sign)]);
            seeds.push(vec![Point3::from(at(0.5) + side * s * sign + up * 0.15)]);
        }
    }
    seeds
}
