//! Inverse kinematics: the UR closed form when the robot has one, and damped least squares
//! (Levenberg–Marquardt) on the geometric Jacobian with random restarts for any chain.

use std::f64::consts::TAU;

use nalgebra::{DMatrix, DVector, Isometry3, Matrix6xX, Vector6};

use crate::error::IkError;
use crate::model::{JointKind, Robot};
use crate::ur::{pose_error, solve_dh};
use trex_geometry::XorShift64;

/// A joint vector reaching the target, with the residual it leaves.
#[derive(Debug, Clone, PartialEq)]
pub struct IkSolution {
    /// The joint values, one per moving joint (radians or metres).
    pub q: Vec<f64>,
    /// Damped least-squares steps taken over all restarts; 0 for the closed form.
    pub iterations: usize,
    /// Metres.
    pub position_error: f64,
    /// Radians.
    pub rotation_error: f64,
}

/// Budget and tolerances of [`Robot::ik_numerical`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkOptions {
    /// Steps per attempt (the first from the seed, then each restart).
    pub max_iterations: usize,
    /// Attempts from random joint vectors after the first from the seed.
    pub restarts: usize,
    /// Metres.
    pub position_tolerance: f64,
    /// Radians.
    pub rotation_tolerance: f64,
    /// Seed of the restart generator: the same inputs give the same answer.
    pub seed_rng: u64,
}

impl Default for IkOptions {
    fn default() -> IkOptions {
        IkOptions {
            max_iterations: 60,
            restarts: 40,
            position_tolerance: 1e-5,
            rotation_tolerance: 1e-4,
            seed_rng: 0x7265_782d_696b,
        }
    }
}

/// Closed-form solutions are kept only if FK reproduces the target this closely.
const CLOSED_FORM_POSITION_TOL: f64 = 1e-8;
const CLOSED_FORM_ROTATION_TOL: f64 = 1e-8;

impl Robot {
    /// Joint values reaching `target` (tip pose in the base frame). With a closed form: the
    /// solution nearest `seed` (Euclidean in joint space, over every branch and ±2π alias within
    /// the limits); an empty closed form is reported as [`IkError::Unreachable`]. Without one:
    /// [`Robot::ik_numerical`] from `seed` with default options.
    pub fn ik(&self, target: &Isometry3<f64>, seed: &[f64]) -> Result<IkSolution, IkError> {
        self.check_seed(seed)?;
        if self.closed_form.is_none() {
            return self.ik_numerical(target, seed, &IkOptions::default());
        }
        let q = self
            .ik_closed_form_near(target, seed)
            .into_iter()
            .next()
            .ok_or_else(|| IkError::Unreachable {
                reason: if is_finite(target) {
                    "the closed form has no solution within the joint limits".to_string()
                } else {
                    "the target pose has non-finite entries".to_string()
                },
            })?;
        let (position_error, rotation_error) = pose_error(&self.fk(&q), target);
        Ok(IkSolution {
            q,
            iterations: 0,
            position_error,
            rotation_error,
        })
    }

    /// Every closed-form solution within the limits, one per branch (up to 8 for the UR family),
    /// each joint at the alias nearest 0 — angles in (−π, π] when the limits allow. Sorted by
    /// distance from the zero vector. Empty if the target is out of reach or the robot has no
    /// closed form. For ±2π aliases relative to a current configuration use
    /// [`Robot::ik_closed_form_near`].
    pub fn ik_closed_form(&self, target: &Isometry3<f64>) -> Vec<Vec<f64>> {
        self.ik_closed_form_near(target, &vec![0.0; self.dof()])
    }

    /// Like [`Robot::ik_closed_form`], but each joint of each branch takes the ±2π alias nearest
    /// `reference` within the limits (the useful one of the up to 2⁵ aliases a ±2π arm has), and
    /// the list is sorted by distance from `reference`. At a wrist singularity the free wrist
    /// angle keeps `reference`'s value. A `reference` of the wrong length or with non-finite
    /// values is replaced by the home pose.
    pub fn ik_closed_form_near(&self, target: &Isometry3<f64>, reference: &[f64]) -> Vec<Vec<f64>> {
        let Some(cf) = &self.closed_form else {
            return Vec::new();
        };
        if !is_finite(target) {
            return Vec::new();
        }
        let reference = self.sanitized(reference);
        let t06 = cf.base.inverse() * target * cf.tool.inverse();
        let mut found: Vec<(f64, Vec<f64>)> = Vec::with_capacity(8);
        for branch in solve_dh(&cf.params, &t06, reference[5]) {
            let Some(q) = self.nearest_aliases(&branch, &reference) else {
                continue;
            };
            let Some(q) = self.verified(target, q) else {
                continue;
            };
            // Branches meet at singularities and then give the same joint vector twice.
            if found
                .iter()
                .any(|(_, other)| max_abs_diff(other, &q) < 1e-7)
            {
                continue;
            }
            found.push((distance_sq(&q, &reference), q));
        }
        found.sort_by(|a, b| a.0.total_cmp(&b.0));
        found.into_iter().map(|(_, q)| q).collect()
    }

    /// Per joint, the angle + 2πk within the limits nearest `reference`; None if some joint has
    /// no alias within its limits.
    fn nearest_aliases(&self, angles: &[f64; 6], reference: &[f64]) -> Option<Vec<f64>> {
        angles
            .iter()
            .zip(reference)
            .zip(self.joint_limits())
            .map(|((&a, &r), &(lo, hi))| {
                // The alias nearest r, then its neighbours in case that one is outside.
                let k = ((r - a) / TAU).round();
                [k, k - 1.0, k + 1.0]
                    .into_iter()
                    .map(|k| a + k * TAU)
                    .filter(|&v| lo <= v && v <= hi)
                    .min_by(|x, y| (x - r).abs().total_cmp(&(y - r).abs()))
            })
            .collect()
    }

    /// `q` if FK reproduces `target`: a last guard against rounding at singular branches.
    fn verified(&self, target: &Isometry3<f64>, q: Vec<f64>) -> Option<Vec<f64>> {
        let (dp, dr) = pose_error(&self.fk(&q), target);
        (dp <= CLOSED_FORM_POSITION_TOL && dr <= CLOSED_FORM_ROTATION_TOL).then_some(q)
    }

    /// Levenberg–Marquardt on the geometric Jacobian from `seed` (clamped into the limits), then
    /// from random joint vectors (`options.restarts` times, deterministic in
    /// `options.seed_rng`) whenever an attempt stalls or runs out of steps. Joint limits are
    /// respected by wrapping full-turn revolute joints and clamping. Works for any chain; a
    /// chain with fewer than 6 joints converges only where the target is within its reach.
    pub fn ik_numerical(
        &self,
        target: &Isometry3<f64>,
        seed: &[f64],
        options: &IkOptions,
    ) -> Result<IkSolution, IkError> {
        self.check_seed(seed)?;
        if !is_finite(target) {
            return Err(IkError::Unreachable {
                reason: "the target pose has non-finite entries".to_string(),
            });
        }
        let mut solver = Lm::new(self, target, options);
        let mut q = self.sanitized(seed);
        self.bring_into_limits(&mut q);
        let mut rng = XorShift64::new(options.seed_rng);
        let mut best = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
        for attempt in 0..=options.restarts {
            if attempt > 0 {
                q = self.random_joints(&mut rng);
            }
            let outcome = solver.attempt(&mut q);
            if outcome.converged {
                return Ok(IkSolution {
                    q,
                    iterations: solver.iterations,
                    position_error: outcome.position_error,
                    rotation_error: outcome.rotation_error,
                });
            }
            if outcome.cost < best.0 {
                best = (outcome.cost, outcome.position_error, outcome.rotation_error);
            }
        }
        Err(IkError::NotConverged {
            best_position_error: best.1,
            best_rotation_error: best.2,
        })
    }

    fn check_seed(&self, seed: &[f64]) -> Result<(), IkError> {
        if seed.len() != self.dof() {
            return Err(IkError::WrongSeedLength {
                expected: self.dof(),
                got: seed.len(),
            });
        }
        Ok(())
    }

    /// `q` with wrong-length input or non-finite values replaced from the home pose.
    fn sanitized(&self, q: &[f64]) -> Vec<f64> {
        let home = self.home();
        if q.len() != home.len() {
            return home;
        }
        q.iter()
            .zip(home)
            .map(|(&v, h)| if v.is_finite() { v } else { h })
            .collect()
    }

    /// Brings `q` into the limits: revolute joints whose range spans a full turn are wrapped
    /// (the same configuration, so no artificial wall), anything still outside is clamped.
    fn bring_into_limits(&self, q: &mut [f64]) {
        for (i, v) in q.iter_mut().enumerate() {
            let (lo, hi) = self.joint_limits()[i];
            if self.joint_kind(i) == JointKind::Revolute && hi - lo >= TAU {
                if *v > hi {
                    *v -= ((*v - hi) / TAU).ceil() * TAU;
                } else if *v < lo {
                    *v += ((lo - *v) / TAU).ceil() * TAU;
                }
            }
            *v = v.clamp(lo, hi);
        }
    }
}

fn is_finite(t: &Isometry3<f64>) -> bool {
    t.translation.vector.iter().all(|v| v.is_finite())
        && t.rotation.coords.iter().all(|v| v.is_finite())
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

fn distance_sq(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// Metres per radian when rotation and position errors are added: a 1 rad error counts like a
/// 0.2 m one, about the gripper's reach from the wrist, so neither dominates the descent.
const ROTATION_WEIGHT: f64 = 0.2;
/// Damping floor (Sugihara's λ̄), in units of the weighted squared error: keeps the step
/// bounded at singularities once the error itself is tiny.
const DAMPING_FLOOR: f64 = 1e-9;
/// An attempt is abandoned after this many consecutive steps that each cut the error by less
/// than `STALL_RATIO`: a local minimum or a joint-limit trap, where restarting is cheaper.
const STALL_STEPS: usize = 6;
const STALL_RATIO: f64 = 0.95;

struct Outcome {
    converged: bool,
    /// Weighted squared error, to rank failed attempts.
    cost: f64,
    position_error: f64,
    rotation_error: f64,
}

/// The state of one numerical solve, with buffers reused across attempts.
struct Lm<'a> {
    robot: &'a Robot,
    target: &'a Isometry3<f64>,
    options: &'a IkOptions,
    frames: Vec<Isometry3<f64>>,
    trial_frames: Vec<Isometry3<f64>>,
    jac: Matrix6xX<f64>,
    trial: Vec<f64>,
    iterations: usize,
}

/// Weighted error of the tip pose: [Δp; w Δθ] with Δθ the rotation vector of target · tipᵀ,
/// both in the base frame.
fn weighted_error(tip: &Isometry3<f64>, target: &Isometry3<f64>) -> (Vector6<f64>, f64, f64) {
    let dp = target.translation.vector - tip.translation.vector;
    let dr = (target.rotation * tip.rotation.inverse()).scaled_axis();
    let e = Vector6::new(
        dp.x,
        dp.y,
        dp.z,
        dr.x * ROTATION_WEIGHT,
        dr.y * ROTATION_WEIGHT,
        dr.z * ROTATION_WEIGHT,
    );
    (e, dp.norm(), dr.norm())
}

impl<'a> Lm<'a> {
    fn new(robot: &'a Robot, target: &'a Isometry3<f64>, options: &'a IkOptions) -> Lm<'a> {
        let n = robot.dof();
        Lm {
            robot,
            target,
            options,
            frames: Vec::with_capacity(n + 1),
            trial_frames: Vec::with_capacity(n + 1),
            jac: Matrix6xX::zeros(n),
            trial: vec![0.0; n],
            iterations: 0,
        }
    }

    /// One attempt from `q`, left at the best point reached.
    fn attempt(&mut self, q: &mut [f64]) -> Outcome {
        let robot = self.robot;
        let n = robot.dof();
        robot.link_frames_into(q, &mut self.frames);
        let (mut e, mut dp, mut dr) =
            weighted_error(&robot.tip_from_frames(&self.frames), self.target);
        let mut cost = e.norm_squared();
        let mut damping_scale = 1.0;
        let mut slow_steps = 0;
        for _ in 0..self.options.max_iterations {
            if dp <= self.options.position_tolerance && dr <= self.options.rotation_tolerance {
                break;
            }
            self.iterations += 1;
            let tip = robot.tip_from_frames(&self.frames);
            robot.jacobian_from_frames(&self.frames, &tip, ROTATION_WEIGHT, &mut self.jac);
            // Sugihara's damping λ = E + λ̄ (E = |e|²) makes the step Gauss–Newton near the
            // solution and gradient-like far from it; `damping_scale` grows on rejected steps.
            let lambda = damping_scale * cost + DAMPING_FLOOR;
            let Some(step) = lm_step(&self.jac, &e, lambda) else {
                break;
            };
            for i in 0..n {
                self.trial[i] = q[i] + step[i];
            }
            robot.bring_into_limits(&mut self.trial);
            robot.link_frames_into(&self.trial, &mut self.trial_frames);
            let (te, tdp, tdr) =
                weighted_error(&robot.tip_from_frames(&self.trial_frames), self.target);
            let trial_cost = te.norm_squared();
            if trial_cost < cost {
                slow_steps = if trial_cost > STALL_RATIO * cost {
                    slow_steps + 1
                } else {
                    0
                };
                q.copy_from_slice(&self.trial);
                std::mem::swap(&mut self.frames, &mut self.trial_frames);
                (e, dp, dr, cost) = (te, tdp, tdr, trial_cost);
                damping_scale = (damping_scale * 0.5).max(1e-3);
            } else {
                slow_steps += 1;
                damping_scale *= 8.0;
            }
            if slow_steps >= STALL_STEPS {
                break;
            }
        }
        Outcome {
            converged: dp <= self.options.position_tolerance
                && dr <= self.options.rotation_tolerance,
            cost,
            position_error: dp,
            rotation_error: dr,
        }
    }
}

/// Solves (JᵀJ + λI) Δq = Jᵀe; None if the system is not positive definite (non-finite input).
fn lm_step(jac: &Matrix6xX<f64>, e: &Vector6<f64>, lambda: f64) -> Option<DVector<f64>> {
    let mut normal: DMatrix<f64> = jac.tr_mul(jac);
    for i in 0..normal.nrows() {
        normal[(i, i)] += lambda;
    }
    let rhs = jac.tr_mul(e);
    normal.cholesky().map(|c| c.solve(&rhs))
}
