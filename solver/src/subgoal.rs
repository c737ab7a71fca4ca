//! The subgoal: the world TCP pose that satisfies the stage's subgoal constraints (and its
//! path constraints, which must hold at the end too), reachable by IK and collision-free,
//! preferring small motions. ReKep's cost with its weights; a global phase that scores
//! structured and random candidates, then Nelder–Mead from the best few distinct ones.

use std::time::Instant;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use trex_constraints::Evaluator;

use crate::optimise::{LevenbergMarquardt, NelderMead};
use crate::pose::{params_from_pose, pose_from_params, rotation_angle};
use crate::problem::{SolveError, SolverOptions, StageProblem, anchor_points};
use trex_geometry::{SeededRng, SplitMix64};

/// ReKep's weights (see notes/solver-reference.md).
const W_CONSTRAINT: f64 = 200.0;
const W_COLLISION: f64 = 0.8;
const W_MOTION: f64 = 1.0;
const W_MOTION_ROTATION: f64 = 1.5;
const W_REST: f64 = 0.2;
const REST_CLIP: f64 = 3.0;
const W_TOP_DOWN: f64 = 10.0;
/// Penetration is worse than merely being near: without this, a deep collision costs no
/// more than the margin of a few spheres.
const W_PENETRATION: f64 = 50.0;
/// Penetration is counted from this far out, so that the optimum of a pose pressed against
/// something sits just clear of it rather than exactly on the surface.
const CONTACT_BUFFER: f64 = 0.002;
/// No IK solution: a constant above any regulariser, plus a slope that leads back into reach.
const IK_FAILURE: f64 = 40.0;
/// Steeper than the constraint weight, so that the search stops at the edge of the reach
/// (and reports the residual there) instead of following a target out of it.
const W_OUT_OF_REACH: f64 = 400.0;
/// The arm's own margin: keeps the goal configuration clear of obstacles beside the hand.
const W_ARM_MARGIN: f64 = 2.0;
/// Weight of penetration in the local phase's feasibility residuals: as strong as a constraint.
const W_HARD: f64 = 200.0;

/// How [`solve_subgoal`]'s search ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SubgoalStatus {
    /// Every constraint holds at a pose with an IK solution, no penetration and the clearance
    /// required.
    Solved,
    /// No pose found meets the constraints, even ignoring reachability and collision.
    Unsatisfied,
    /// The constraints can be met, but not by a pose the robot reaches without collision.
    Unreachable,
}

/// The subgoal [`solve_subgoal`] found for one stage, or the best pose it tried.
#[derive(Clone, Debug)]
pub struct SubgoalResult {
    /// Solved or why not.
    pub status: SubgoalStatus,
    /// World TCP pose.
    pub pose: Isometry3<f64>,
    /// IK solution at `pose` (nearest the start joints), if any.
    pub q: Option<Vec<f64>>,
    /// Per function, subgoal functions first then path functions: the cost at `pose`.
    pub costs: Vec<f64>,
    /// Smallest signed distance of hand, held object and arm to the scene at `pose`.
    pub min_distance: f64,
    /// The optimiser's objective at `pose`.
    pub objective: f64,
    /// Cost-function evaluations spent.
    pub evaluations: usize,
    /// Wall-clock seconds spent.
    pub time_s: f64,
}

/// What one candidate pose scores, term by term.
#[derive(Clone, Debug)]
struct Score {
    total: f64,
    costs: Vec<f64>,
    q: Option<Vec<f64>>,
    min_distance: f64,
    /// The arm alone (without hand and held object).
    arm_distance: f64,
    /// Hand and held object to what they must keep clear of (`StageProblem::clear_of`).
    bystander_distance: f64,
    /// Smallest gap between links that may collide with each other.
    self_distance: f64,
}

/// The objective, with its buffers.
struct Objective<'p, 'a> {
    problem: &'p StageProblem<'a>,
    functions: Vec<String>,
    start_q: Vec<f64>,
    start_pose: Isometry3<f64>,
    home: Vec<f64>,
    margin: f64,
    /// The clearance the arm (not the hand, which must reach into contact) keeps at the goal:
    /// the path's, so that the path can end there.
    arm_clearance: f64,
    /// Constraints and small motion only: "could this be satisfied by any pose at all?"
    relaxed: bool,
    shoulder: Point3<f64>,
    reach: f64,
    wrist_offset: f64,
    costs: Vec<f64>,
    frames: Vec<Isometry3<f64>>,
    centres: Vec<Point3<f64>>,
    evaluations: usize,
}

impl<'p, 'a> Objective<'p, 'a> {
    fn new(problem: &'p StageProblem<'a>, start_q: &[f64], options: &SolverOptions) -> Self {
        let robot = problem.robot;
        let home = robot.home();
        let frames = robot.link_frames(&home);
        let dof = robot.dof();
        // Reach bound for the IK-failure slope: the wrist's distance from the second joint
        // can be at most the summed link lengths up to the wrist.
        let origin = |i: usize| Point3::from(frames[i.min(dof)].translation.vector);
        let shoulder = problem.world_from_base * origin(2);
        let reach = (2..dof.saturating_sub(1))
            .map(|i| (origin(i + 1) - origin(i)).norm())
            .sum::<f64>();
        let wrist_offset = (robot.fk(&home).translation.vector - origin(dof - 1).coords).norm();
        Objective {
            problem,
            functions: problem
                .subgoal_functions
                .iter()
                .chain(&problem.path_functions)
                .cloned()
                .collect(),
            start_q: start_q.to_vec(),
            start_pose: problem.tcp(start_q),
            home,
            margin: options.collision_margin,
            arm_clearance: options.path_clearance,
            relaxed: false,
            shoulder,
            reach,
            wrist_offset,
            costs: Vec::new(),
            frames: Vec::new(),
            centres: Vec::new(),
            evaluations: 0,
        }
    }

    /// Residuals whose squares vanish exactly on the feasible set: constraint violations,
    /// penetrations (counted from `CONTACT_BUFFER`), and no IK solution (with the slope back
    /// into reach).
    fn feasibility(
        &mut self,
        eval: &mut Evaluator<'_>,
        pose: &Isometry3<f64>,
        out: &mut Vec<f64>,
    ) -> Result<(), SolveError> {
        self.evaluations += 1;
        out.clear();
        let problem = self.problem;
        problem.update_reps(eval, pose);
        let mut costs = std::mem::take(&mut self.costs);
        problem.costs(eval, pose, &self.functions, &mut costs)?;
        out.extend(costs.iter().map(|c| W_CONSTRAINT * c.max(0.0)));
        self.costs = costs;
        problem.hand_distances(pose, |d| out.push(W_HARD * (CONTACT_BUFFER - d).max(0.0)));
        let bystanders = problem.hand_clearance_from_bystanders(pose);
        out.push(W_HARD * (self.arm_clearance + CONTACT_BUFFER - bystanders).max(0.0));
        let target = problem.base_from_world() * pose;
        match problem.robot.ik(&target, &self.start_q) {
            Ok(solution) => {
                problem.body.world_spheres(
                    problem.robot,
                    &problem.world_from_base,
                    &solution.q,
                    &mut self.frames,
                    &mut self.centres,
                );
                let arm =
                    problem
                        .body
                        .arm_scene_distance(problem.scene, &self.frames, &self.centres);
                out.push(W_HARD * (self.arm_clearance + CONTACT_BUFFER - arm).max(0.0));
                let own = problem.body.self_distance(&self.centres).0;
                out.push(W_HARD * (CONTACT_BUFFER - own).max(0.0));
                out.push(0.0);
            }
            Err(_) => {
                let wrist = pose * Point3::new(0.0, 0.0, -self.wrist_offset);
                let beyond = ((wrist - self.shoulder).norm() - self.reach).max(0.0);
                out.push(0.0);
                out.push(0.0);
                out.push(IK_FAILURE + W_OUT_OF_REACH * beyond);
            }
        }
        Ok(())
    }

    /// The scalar the optimisers minimise.
    fn value(
        &mut self,
        eval: &mut Evaluator<'_>,
        pose: &Isometry3<f64>,
    ) -> Result<f64, SolveError> {
        Ok(self.score(eval, pose, false)?.total)
    }

    fn score(
        &mut self,
        eval: &mut Evaluator<'_>,
        pose: &Isometry3<f64>,
        keep: bool,
    ) -> Result<Score, SolveError> {
        self.evaluations += 1;
        let problem = self.problem;
        problem.update_reps(eval, pose);
        let mut costs = std::mem::take(&mut self.costs);
        problem.costs(eval, pose, &self.functions, &mut costs)?;
        let mut total = W_CONSTRAINT * costs.iter().map(|c| c.max(0.0)).sum::<f64>();
        let (dp, dr) = (
            (pose.translation.vector - self.start_pose.translation.vector).norm(),
            rotation_angle(&pose.rotation, &self.start_pose.rotation),
        );
        if !self.relaxed {
            total += W_MOTION * (dp + W_MOTION_ROTATION * dr);
        }
        let mut min_distance = f64::INFINITY;
        let mut arm_distance = f64::INFINITY;
        let mut bystander_distance = f64::INFINITY;
        let mut self_distance = f64::INFINITY;
        let mut q_kept = None;
        if !self.relaxed {
            let margin = self.margin;
            let mut collision = 0.0;
            problem.hand_distances(pose, |d| {
                min_distance = min_distance.min(d);
                collision += W_COLLISION * (margin - d).max(0.0)
                    + W_PENETRATION * (CONTACT_BUFFER - d).max(0.0);
            });
            total += collision;
            bystander_distance = problem.hand_clearance_from_bystanders(pose);
            total +=
                W_PENETRATION * (self.arm_clearance + CONTACT_BUFFER - bystander_distance).max(0.0);
            if problem.grasp.is_some() {
                let approach = pose.rotation * Vector3::z();
                total += W_TOP_DOWN * (1.0 + approach.z);
            }
            let target = problem.base_from_world() * pose;
            match problem.robot.ik(&target, &self.start_q) {
                Ok(solution) => {
                    let rest: f64 = solution
                        .q
                        .iter()
                        .zip(&self.home)
                        .map(|(a, b)| (a - b).powi(2))
                        .sum::<f64>()
                        .sqrt();
                    total += W_REST * rest.min(REST_CLIP);
                    // The arm (the hand is counted above) at this configuration.
                    problem.body.world_spheres(
                        problem.robot,
                        &problem.world_from_base,
                        &solution.q,
                        &mut self.frames,
                        &mut self.centres,
                    );
                    let arm =
                        problem
                            .body
                            .arm_scene_distance(problem.scene, &self.frames, &self.centres);
                    min_distance = min_distance.min(arm);
                    arm_distance = arm;
                    self_distance = problem.body.self_distance(&self.centres).0;
                    total += W_PENETRATION * (CONTACT_BUFFER - self_distance).max(0.0);
                    total += W_ARM_MARGIN * (self.margin - arm).max(0.0)
                        + W_PENETRATION * (self.arm_clearance + CONTACT_BUFFER - arm).max(0.0);
                    if keep {
                        q_kept = Some(solution.q);
                    }
                }
                Err(_) => {
                    let wrist = pose * Point3::new(0.0, 0.0, -self.wrist_offset);
                    let beyond = ((wrist - self.shoulder).norm() - self.reach).max(0.0);
                    total += IK_FAILURE + W_OUT_OF_REACH * beyond + W_REST * REST_CLIP;
                }
            }
        }
        let score = Score {
            total,
            costs: if keep { costs.clone() } else { Vec::new() },
            q: q_kept,
            min_distance,
            arm_distance,
            bystander_distance,
            self_distance,
        };
        self.costs = costs;
        Ok(score)
    }
}

/// Solves the subgoal of `problem` from joints `start_q`, optionally warm-started at a
/// previous answer (`warm`, a world TCP pose).
pub fn solve_subgoal(
    problem: &StageProblem<'_>,
    eval: &mut Evaluator<'_>,
    start_q: &[f64],
    warm: Option<&Isometry3<f64>>,
    options: &SolverOptions,
) -> Result<SubgoalResult, SolveError> {
    let started = Instant::now();
    let mut objective = Objective::new(problem, start_q, options);
    let mut rng = SplitMix64::new(options.seed ^ hash(&problem.name));
    let budget = options.subgoal_evaluations.max(10);

    // Global phase: score the candidates, keep the best distinct few.
    let candidates = candidates(problem, &objective.start_pose, warm, options, &mut rng);
    let mut scored = Vec::with_capacity(candidates.len());
    for pose in candidates {
        if objective.evaluations >= budget / 3 {
            break;
        }
        let f = objective.value(eval, &pose)?;
        scored.push((f, pose));
    }
    scored.sort_by(|a, b| a.0.total_cmp(&b.0));
    let starts = distinct(&scored, options.local_starts.max(1));

    // Local phase: from each start, Levenberg–Marquardt onto the feasible set (constraints
    // met, no penetration, reachable) — the shortest move from a good start, so the
    // regularisers that ranked the starts keep their say. The best success wins.
    let mut best: Option<(bool, f64, Isometry3<f64>)> = None;
    let per_start = (budget - objective.evaluations.min(budget)) / starts.len().max(1);
    for start in starts {
        let reference = start.rotation;
        let x0 = params_from_pose(&start, &reference);
        let lm = LevenbergMarquardt {
            max_evaluations: per_start.max(20),
            ..Default::default()
        };
        let mut r = |x: &[f64], out: &mut Vec<f64>| {
            objective.feasibility(eval, &pose_from_params(x, &reference), out)
        };
        let m = lm.minimise(&mut r, &x0)?;
        let pose = pose_from_params(&m.x, &reference);
        let score = objective.score(eval, &pose, true)?;
        let success = is_success(&score, options);
        let better = match &best {
            None => true,
            Some((was_success, f, _)) => {
                (success && !was_success) || (success == *was_success && score.total < *f)
            }
        };
        if better {
            best = Some((success, score.total, pose));
        }
        // The starts are in order of the full objective: the first feasible one is kept.
        if success {
            break;
        }
    }
    let pose = best.map(|(_, _, p)| p).unwrap_or(objective.start_pose);
    let score = objective.score(eval, &pose, true)?;
    let status = if is_success(&score, options) {
        SubgoalStatus::Solved
    } else if score.q.is_none() || score.min_distance < 0.0 || constraints_met(&score, options) {
        SubgoalStatus::Unreachable
    } else if relaxed_satisfiable(&mut objective, eval, &pose, options)? {
        // Some pose meets the constraints, just not one the robot reaches without collision.
        SubgoalStatus::Unreachable
    } else {
        SubgoalStatus::Unsatisfied
    };
    // Leave the evaluator's reps as they are at the answer.
    problem.update_reps(eval, &pose);
    Ok(SubgoalResult {
        status,
        pose,
        q: score.q,
        costs: score.costs,
        min_distance: score.min_distance,
        objective: score.total,
        evaluations: objective.evaluations,
        time_s: started.elapsed().as_secs_f64(),
    })
}

fn constraints_met(score: &Score, options: &SolverOptions) -> bool {
    score
        .costs
        .iter()
        .all(|&c| c <= options.constraint_tolerance)
}

fn is_success(score: &Score, options: &SolverOptions) -> bool {
    constraints_met(score, options)
        && score.q.is_some()
        && score.min_distance >= 0.0
        && score.arm_distance >= options.path_clearance
        && score.bystander_distance >= options.path_clearance
        && score.self_distance >= 0.0
}

/// Minimises the constraints alone from `from`: can any pose at all satisfy them?
fn relaxed_satisfiable(
    objective: &mut Objective<'_, '_>,
    eval: &mut Evaluator<'_>,
    from: &Isometry3<f64>,
    options: &SolverOptions,
) -> Result<bool, SolveError> {
    objective.relaxed = true;
    let reference = from.rotation;
    let nm = NelderMead {
        max_evaluations: 1500,
        // Feasibility is the whole question: stop at the first pose that meets everything.
        target: W_CONSTRAINT * options.constraint_tolerance * 0.5,
        ..Default::default()
    };
    let mut f = |x: &[f64]| objective.value(eval, &pose_from_params(x, &reference));
    let m = nm.minimise(
        &mut f,
        &params_from_pose(from, &reference),
        &[0.2, 0.2, 0.2, 0.5, 0.5, 0.5],
    );
    let result = match m {
        Ok(m) => {
            let s = objective.score(eval, &pose_from_params(&m.x, &reference), true);
            s.map(|s| constraints_met(&s, options))
        }
        Err(e) => Err(e),
    };
    objective.relaxed = false;
    result
}

/// Candidate poses for the global phase: the start, the warm start, poses at and above the
/// objects the constraints name (current and top-down orientations), then random poses about
/// them.
fn candidates(
    problem: &StageProblem<'_>,
    start: &Isometry3<f64>,
    warm: Option<&Isometry3<f64>>,
    options: &SolverOptions,
    rng: &mut SplitMix64,
) -> Vec<Isometry3<f64>> {
    let mut out = vec![*start];
    out.extend(warm.copied());
    let yaw = {
        let x = start.rotation * Vector3::x();
        x.y.atan2(x.x)
    };
    let top_down = |yaw: f64| {
        // z down, x along the yaw direction.
        UnitQuaternion::from_euler_angles(0.0, 0.0, yaw)
            * UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0)
    };
    // The start's orientation, top-down at four yaws, and level approaches pointing away
    // from the base along and across the way to the objects.
    let mut orientations = vec![start.rotation];
    for k in 0..4 {
        orientations.push(top_down(yaw + k as f64 * std::f64::consts::FRAC_PI_2));
    }
    let level = |heading: f64| {
        // z (approach) horizontal along `heading`, y horizontal, x down.
        let z = Vector3::new(heading.cos(), heading.sin(), 0.0);
        let y = Vector3::z().cross(&z);
        let x = y.cross(&z);
        UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_basis_unchecked(&[x, y, z]))
    };
    if let Some(w) = warm {
        orientations.push(w.rotation);
    }
    let mut anchors: Vec<Point3<f64>> = Vec::new();
    for object in problem.objects.iter().chain(problem.grasp.iter()) {
        if problem.held.as_ref().is_some_and(|h| &h.object == object) {
            continue;
        }
        if let Some(rep) = problem.reps.get(object) {
            anchors.extend(anchor_points(rep).into_iter().take(8));
        }
    }
    for a in &anchors {
        let heading = a.y.atan2(a.x);
        let mut at_anchor = orientations.clone();
        for k in 0..4 {
            at_anchor.push(level(heading + k as f64 * std::f64::consts::FRAC_PI_2));
        }
        for dz in [0.0, 0.05, 0.1, 0.2] {
            for r in &at_anchor {
                out.push(Isometry3::from_parts(
                    Translation3::from(a.coords + Vector3::new(0.0, 0.0, dz)),
                    *r,
                ));
            }
        }
    }
    // Random poses within the box spanned by the anchors and the start, padded, inside the
    // workspace.
    let (wmin, wmax) = options.workspace;
    let mut lo = start.translation.vector;
    let mut hi = lo;
    for a in &anchors {
        lo = lo.inf(&a.coords);
        hi = hi.sup(&a.coords);
    }
    let pad = Vector3::repeat(0.25);
    let lo = (lo - pad).sup(&Vector3::from(wmin));
    let hi = (hi + pad).inf(&Vector3::from(wmax));
    let wanted = options.global_samples.max(out.len());
    while out.len() < wanted {
        let p = Vector3::new(
            rng.uniform(lo.x, hi.x),
            rng.uniform(lo.y, hi.y),
            rng.uniform(lo.z, hi.z),
        );
        let base = orientations[(rng.next_u64() % orientations.len() as u64) as usize];
        let spin = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 0.6;
        out.push(Isometry3::from_parts(
            Translation3::from(p),
            UnitQuaternion::from_scaled_axis(spin) * base,
        ));
    }
    out
}

/// Up to `n` poses from a sorted list, each at least 3 cm or 0.3 rad from those kept.
fn distinct(scored: &[(f64, Isometry3<f64>)], n: usize) -> Vec<Isometry3<f64>> {
    let mut kept: Vec<Isometry3<f64>> = Vec::new();
    for (_, pose) in scored {
        if kept.len() >= n {
            break;
        }
        let far = kept.iter().all(|k| {
            (k.translation.vector - pose.translation.vector).norm() > 0.03
                || rotation_angle(&k.rotation, &pose.rotation) > 0.3
        });
        if far {
            kept.push(*pose);
        }
    }
    kept
}

/// FNV-1a: a stage's name salts the seed so stages do not share random candidates.
pub(crate) fn hash(text: &str) -> u64 {
    text.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    })
}
