//! Time parameterisation of a joint path under per-joint velocity, acceleration and jerk
//! limits: TOPP-RA-style reachability analysis gives near-time-optimal times at the path's
//! samples under the velocity and acceleration limits; a C² cubic spline in time through the
//! samples then blends through them (no stop anywhere but at the end), starts in the given
//! state and ends at rest; segments whose velocity, acceleration or jerk exceed a limit are
//! stretched until none does (iterative spline parameterisation). Every limit holds on the
//! whole continuous motion, not only at the samples: each segment is a cubic whose extremes
//! are computed exactly.
//!
//! The same entry point serves the offline plan (from rest) and a closed loop that re-times
//! from a moving state: [`time_path`] takes any start state `{q, qd, qdd}` within the limits.
//! The result, a [`TimedPath`], is sampled at any time with [`TimedPath::sample`]; its knots
//! (time, position, velocity, acceleration) are what `trajectory.json` carries, and the quintic
//! Hermite segments of [`trex_trajectory::motion`] through them reproduce the spline exactly.
//!
//! Deterministic: no randomness, no clocks; the same inputs give the same bits.
//!
//! Why not a crate: `ruckig` (0.19) builds Ruckig's C++ through `cxx` and computes
//! intermediate waypoints only through its cloud API; `rsruckig` (3.x, pure Rust, MIT) chains
//! state-to-state Ruckig calls through waypoints with a heuristic and a refinement search —
//! neither follows the planned joint path between waypoints, which the solver's collision and
//! path-constraint checks are about, and the refinement costs a full solve per probe. See
//! ARCHITECTURE.md, "Motion".

use trex_robot::Robot;
use trex_trajectory::motion::{Kinematic, Quintic};

/// UR5e joint acceleration limit used by default (rad/s², every joint): Universal Robots'
/// own MoveIt configuration (`ur_moveit_config/config/joint_limits.yaml`), "chosen
/// conservatively to work in most use cases". (URScript's `movej` default is 1.4 rad/s².)
pub const UR5E_ACCELERATION: f64 = 5.0;
/// Joint jerk limit used by default (rad/s³, every joint). Universal Robots publish none; this
/// is MoveIt's Ruckig smoothing default for joints without one: full acceleration is reached
/// in 50 ms.
pub const UR5E_JERK: f64 = 100.0;

/// The acceleration and jerk limits (the velocity limits come from the robot description).
/// One value applies to every joint; otherwise one value per joint.
#[derive(Clone, Debug, PartialEq)]
pub struct MotionConfig {
    /// Joint acceleration limits, rad/s² (m/s² for a prismatic joint).
    pub acceleration: Vec<f64>,
    /// Joint jerk limits, rad/s³ (m/s³).
    pub jerk: Vec<f64>,
}

impl Default for MotionConfig {
    fn default() -> Self {
        MotionConfig {
            acceleration: vec![UR5E_ACCELERATION],
            jerk: vec![UR5E_JERK],
        }
    }
}

/// Per-joint limits of a motion: what the timing plans within and the safety gate enforces.
#[derive(Clone, Debug, PartialEq)]
pub struct MotionLimits {
    /// rad/s per joint.
    pub velocity: Vec<f64>,
    /// rad/s² per joint.
    pub acceleration: Vec<f64>,
    /// rad/s³ per joint.
    pub jerk: Vec<f64>,
}

impl MotionLimits {
    /// The robot's URDF velocity limits with `config`'s acceleration and jerk limits.
    pub fn for_robot(robot: &Robot, config: &MotionConfig) -> Result<MotionLimits, TimingError> {
        let dof = robot.dof();
        let per_joint = |values: &[f64], what: &'static str| -> Result<Vec<f64>, TimingError> {
            let v = match values.len() {
                1 => vec![values[0]; dof],
                n if n == dof => values.to_vec(),
                n => {
                    return Err(TimingError::BadLimits(format!(
                        "{n} {what} limits for a {dof}-joint robot (give 1 or {dof})"
                    )));
                }
            };
            Ok(v)
        };
        let limits = MotionLimits {
            velocity: robot.max_joint_speed().to_vec(),
            acceleration: per_joint(&config.acceleration, "acceleration")?,
            jerk: per_joint(&config.jerk, "jerk")?,
        };
        limits.validate()?;
        Ok(limits)
    }

    /// The same limits with every velocity limit scaled by `fraction` (the global speed
    /// fraction, in (0, 1]).
    pub fn with_speed_fraction(&self, fraction: f64) -> MotionLimits {
        MotionLimits {
            velocity: self.velocity.iter().map(|v| v * fraction).collect(),
            ..self.clone()
        }
    }

    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.velocity.len()
    }

    fn validate(&self) -> Result<(), TimingError> {
        let n = self.velocity.len();
        if self.acceleration.len() != n || self.jerk.len() != n {
            return Err(TimingError::BadLimits(format!(
                "{n} velocity, {} acceleration and {} jerk limits",
                self.acceleration.len(),
                self.jerk.len()
            )));
        }
        for (what, values) in [
            ("velocity", &self.velocity),
            ("acceleration", &self.acceleration),
            ("jerk", &self.jerk),
        ] {
            if let Some((j, v)) = values
                .iter()
                .enumerate()
                .find(|(_, v)| !(v.is_finite() && **v > 0.0))
            {
                return Err(TimingError::BadLimits(format!(
                    "joint {j}'s {what} limit is {v} (must be positive and finite)"
                )));
            }
        }
        Ok(())
    }
}

/// Joint positions, velocities and accelerations at one moment.
#[derive(Clone, Debug, PartialEq)]
pub struct JointState {
    /// Positions, rad.
    pub q: Vec<f64>,
    /// Velocities, rad/s.
    pub qd: Vec<f64>,
    /// Accelerations, rad/s².
    pub qdd: Vec<f64>,
}

impl JointState {
    /// At rest at `q`.
    pub fn at_rest(q: &[f64]) -> JointState {
        JointState {
            q: q.to_vec(),
            qd: vec![0.0; q.len()],
            qdd: vec![0.0; q.len()],
        }
    }

    /// Whether every velocity and acceleration is zero.
    pub fn is_at_rest(&self) -> bool {
        self.qd.iter().chain(&self.qdd).all(|v| *v == 0.0)
    }
}

/// Why a path could not be timed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TimingError {
    /// The limits are malformed (wrong count, not positive).
    #[error("motion limits: {0}")]
    BadLimits(String),
    /// The path or the start state has the wrong number of joints, or a non-finite value.
    #[error("{0}")]
    BadInput(String),
    /// The start state is beyond a limit: no timing can start there.
    #[error("the start state's joint {joint} {what} is {value:.4} (limit {limit:.4})")]
    StartBeyondLimit {
        /// The joint.
        joint: usize,
        /// "velocity" or "acceleration".
        what: &'static str,
        /// Its value.
        value: f64,
        /// The limit.
        limit: f64,
    },
    /// The stretching did not reach the limits (only possible from a moving start).
    #[error("the timing did not converge within the limits after {0} iterations")]
    DidNotConverge(usize),
}

/// Extra requirements on a path's timing.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TimingOptions {
    /// Least duration of each path segment (path sample i to i + 1), seconds: e.g. a TCP
    /// speed cap, chord length over speed. Empty: none; otherwise one per segment.
    pub min_segment_s: Vec<f64>,
}

/// One knot of a timed path.
#[derive(Clone, Debug, PartialEq)]
pub struct Knot {
    /// Seconds from the start of the path.
    pub t: f64,
    /// The state there.
    pub state: JointState,
    /// The path sample this knot is (`None` for the two knots the spline adds next to its
    /// ends, whose positions it chooses to meet the end conditions).
    pub sample: Option<usize>,
}

/// A timed joint path: a C² piecewise-cubic motion through its knots.
#[derive(Clone, Debug, PartialEq)]
pub struct TimedPath {
    knots: Vec<Knot>,
}

impl TimedPath {
    /// The knots in time order: the first at t = 0 in the start state, the last at rest.
    pub fn knots(&self) -> &[Knot] {
        &self.knots
    }

    /// Seconds from the start to the end (rest).
    pub fn duration(&self) -> f64 {
        self.knots.last().map_or(0.0, |k| k.t)
    }

    /// When the motion passes path sample `i` (`None` if it is not a knot: a duplicate of
    /// its predecessor, dropped).
    pub fn time_of_sample(&self, i: usize) -> Option<f64> {
        self.knots.iter().find(|k| k.sample == Some(i)).map(|k| k.t)
    }

    /// The state at `t` seconds from the start; the start state before 0, at rest at the end
    /// after the duration.
    pub fn sample(&self, t: f64) -> JointState {
        let (Some(first), Some(last)) = (self.knots.first(), self.knots.last()) else {
            return JointState::at_rest(&[]);
        };
        if t <= first.t {
            return first.state.clone();
        }
        if t >= last.t {
            return last.state.clone();
        }
        let k = self.knots.partition_point(|k| k.t <= t);
        let (a, b) = (&self.knots[k - 1], &self.knots[k]);
        let h = b.t - a.t;
        let mut out = JointState::at_rest(&a.state.q);
        for j in 0..a.state.q.len() {
            let s = Quintic::hermite(kinematic(&a.state, j), kinematic(&b.state, j), h).at(t - a.t);
            out.q[j] = s.q;
            out.qd[j] = s.qd;
            out.qdd[j] = s.qdd;
        }
        out
    }

    /// The largest |velocity|, |acceleration| and |jerk| of each joint over the whole motion
    /// (exact per segment).
    pub fn peaks(&self) -> [Vec<f64>; 3] {
        let dof = self.knots.first().map_or(0, |k| k.state.q.len());
        let mut peaks: [Vec<f64>; 3] = [vec![0.0; dof], vec![0.0; dof], vec![0.0; dof]];
        for w in self.knots.windows(2) {
            for j in 0..dof {
                let s = Quintic::hermite(
                    kinematic(&w[0].state, j),
                    kinematic(&w[1].state, j),
                    w[1].t - w[0].t,
                );
                for (order, p) in peaks.iter_mut().enumerate() {
                    p[j] = p[j].max(s.max_abs(order + 1).0);
                }
            }
        }
        peaks
    }
}

fn kinematic(s: &JointState, j: usize) -> Kinematic {
    Kinematic {
        q: s.q[j],
        qd: s.qd[j],
        qdd: s.qdd[j],
    }
}

/// Times `path` (joint positions; the first equal to `start.q`) from `start` to rest at its
/// last point within `limits`. See the module documentation.
pub fn time_path(
    path: &[Vec<f64>],
    start: &JointState,
    limits: &MotionLimits,
) -> Result<TimedPath, TimingError> {
    time_path_with(path, start, limits, &TimingOptions::default())
}

/// [`time_path`] with extra requirements.
pub fn time_path_with(
    path: &[Vec<f64>],
    start: &JointState,
    limits: &MotionLimits,
    options: &TimingOptions,
) -> Result<TimedPath, TimingError> {
    limits.validate()?;
    check_input(path, start, limits, options)?;
    // Repeated samples carry no motion: drop them, keeping the segment's least duration.
    let mut points: Vec<&[f64]> = vec![&path[0]];
    let mut samples = vec![0usize];
    let mut min_h: Vec<f64> = Vec::new();
    for (i, q) in path.iter().enumerate().skip(1) {
        let least = options.min_segment_s.get(i - 1).copied().unwrap_or(0.0);
        if distance(q, points[points.len() - 1]) > 0.0 {
            points.push(q);
            samples.push(i);
            min_h.push(least);
        } else if let Some(last) = min_h.last_mut() {
            *last += least;
        }
    }
    if points.len() == 1 {
        if !start.is_at_rest() {
            return Err(TimingError::BadInput(
                "a moving start needs a path of at least two distinct points to stop on".into(),
            ));
        }
        return Ok(TimedPath {
            knots: vec![Knot {
                t: 0.0,
                state: start.clone(),
                sample: Some(0),
            }],
        });
    }
    let h = reachability_durations(&points, start, limits, &min_h);
    Spline::fit(&points, &samples, h, &min_h, start, limits)
}

fn check_input(
    path: &[Vec<f64>],
    start: &JointState,
    limits: &MotionLimits,
    options: &TimingOptions,
) -> Result<(), TimingError> {
    let dof = limits.dof();
    let Some(first) = path.first() else {
        return Err(TimingError::BadInput("an empty path".into()));
    };
    if let Some((i, q)) = path
        .iter()
        .enumerate()
        .find(|(_, q)| q.len() != dof || q.iter().any(|v| !v.is_finite()))
    {
        return Err(TimingError::BadInput(format!(
            "path sample {i} is {q:?} (want {dof} finite joint values)"
        )));
    }
    if start.q.len() != dof || start.qd.len() != dof || start.qdd.len() != dof {
        return Err(TimingError::BadInput(format!(
            "the start state has {}/{}/{} values for {dof} joints",
            start.q.len(),
            start.qd.len(),
            start.qdd.len()
        )));
    }
    if distance(&start.q, first) > 1e-9 {
        return Err(TimingError::BadInput(
            "the path does not begin at the start state's positions".into(),
        ));
    }
    if !options.min_segment_s.is_empty() && options.min_segment_s.len() + 1 != path.len() {
        return Err(TimingError::BadInput(format!(
            "{} least durations for {} segments",
            options.min_segment_s.len(),
            path.len() - 1
        )));
    }
    if options
        .min_segment_s
        .iter()
        .any(|m| !(m.is_finite() && *m >= 0.0))
    {
        return Err(TimingError::BadInput(
            "least segment durations must be finite and not negative".into(),
        ));
    }
    for j in 0..dof {
        for (what, value, limit) in [
            ("velocity", start.qd[j], limits.velocity[j]),
            ("acceleration", start.qdd[j], limits.acceleration[j]),
        ] {
            if !value.is_finite() || value.abs() > limit * (1.0 + 1e-9) {
                return Err(TimingError::StartBeyondLimit {
                    joint: j,
                    what,
                    value,
                    limit,
                });
            }
        }
    }
    Ok(())
}

fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

/// A line `u ≥ α x + β` or `u ≤ α x + β` in the (x = ṡ², u = s̈) plane.
#[derive(Clone, Copy)]
struct Line {
    alpha: f64,
    beta: f64,
}

impl Line {
    fn at(&self, x: f64) -> f64 {
        self.alpha * x + self.beta
    }
}

/// The acceleration constraints at one path point, as bounds on u given x, and a direct bound
/// on x where a joint does not move along the path (its acceleration is then q''·x alone).
struct PointConstraints {
    lower: Vec<Line>,
    upper: Vec<Line>,
    x_max: f64,
}

impl PointConstraints {
    fn new(dq: &[f64], ddq: &[f64], limits: &MotionLimits, x_velocity: f64) -> Self {
        let mut c = PointConstraints {
            lower: Vec::with_capacity(dq.len() + 1),
            upper: Vec::with_capacity(dq.len() + 1),
            x_max: x_velocity,
        };
        for j in 0..dq.len() {
            let a = limits.acceleration[j];
            // −a ≤ q'' x + q' u ≤ a.
            if dq[j].abs() < 1e-12 {
                if ddq[j].abs() > 1e-12 {
                    c.x_max = c.x_max.min(a / ddq[j].abs());
                }
                continue;
            }
            let lo = Line {
                alpha: -ddq[j] / dq[j],
                beta: -a / dq[j],
            };
            let hi = Line {
                alpha: -ddq[j] / dq[j],
                beta: a / dq[j],
            };
            if dq[j] > 0.0 {
                c.lower.push(lo);
                c.upper.push(hi);
            } else {
                c.lower.push(hi);
                c.upper.push(lo);
            }
        }
        c
    }

    /// The largest x in [0, x_max] for which some u meets every bound and lands the next
    /// point in [0, next_max] (segment length `ds`): exactly, as the intersection over every
    /// (lower, upper) pair of the half-lines where lower ≤ upper.
    fn largest_controllable(&self, ds: f64, next_max: f64) -> f64 {
        let (lower, upper) = self.with_next(ds, next_max);
        let (mut lo, mut hi) = (0.0f64, self.x_max);
        for l in &lower {
            for u in &upper {
                // l.alpha x + l.beta ≤ u.alpha x + u.beta.
                let a = l.alpha - u.alpha;
                let b = u.beta - l.beta;
                if a > 1e-15 {
                    hi = hi.min(b / a);
                } else if a < -1e-15 {
                    lo = lo.max(b / a);
                } else if b < 0.0 {
                    hi = hi.min(0.0);
                }
            }
        }
        if hi < lo { 0.0 } else { hi.max(0.0) }
    }

    /// The largest u at x that lands the next point in [0, next_max].
    fn greediest(&self, x: f64, ds: f64, next_max: f64) -> f64 {
        let (lower, upper) = self.with_next(ds, next_max);
        let lo = lower
            .iter()
            .map(|l| l.at(x))
            .fold(f64::NEG_INFINITY, f64::max);
        let hi = upper.iter().map(|l| l.at(x)).fold(f64::INFINITY, f64::min);
        if hi >= lo {
            hi
        } else {
            // Rounding at the edge of the controllable set: stay within the next point's set.
            ((next_max - x) / (2.0 * ds)).max(-x / (2.0 * ds))
        }
    }

    fn with_next(&self, ds: f64, next_max: f64) -> (Vec<Line>, Vec<Line>) {
        let mut lower = self.lower.clone();
        let mut upper = self.upper.clone();
        // 0 ≤ x + 2 ds u ≤ next_max.
        lower.push(Line {
            alpha: -1.0 / (2.0 * ds),
            beta: 0.0,
        });
        upper.push(Line {
            alpha: -1.0 / (2.0 * ds),
            beta: next_max / (2.0 * ds),
        });
        (lower, upper)
    }
}

/// Durations of the path's segments from reachability analysis (TOPP-RA, Pham & Pham 2018) on
/// the samples: s the chord length in joint space, path derivatives by finite differences,
/// u = s̈ constant per segment; a backward pass computes the largest controllable ṡ² at each
/// sample (from which rest at the end is reachable), a forward pass goes as fast as that
/// allows. Velocity and acceleration limits only: jerk is the spline's business.
fn reachability_durations(
    points: &[&[f64]],
    start: &JointState,
    limits: &MotionLimits,
    min_h: &[f64],
) -> Vec<f64> {
    let n = points.len() - 1;
    let dof = limits.dof();
    let ds: Vec<f64> = points.windows(2).map(|w| distance(w[0], w[1])).collect();
    let diff = |i: usize| -> Vec<f64> {
        (0..dof)
            .map(|j| (points[i + 1][j] - points[i][j]) / ds[i])
            .collect()
    };
    let chords: Vec<Vec<f64>> = (0..n).map(diff).collect();
    let mut dq = Vec::with_capacity(n + 1);
    let mut ddq = Vec::with_capacity(n + 1);
    for i in 0..=n {
        let (d, dd): (Vec<f64>, Vec<f64>) = if i == 0 || i == n {
            let c = &chords[i.min(n - 1)];
            (c.clone(), vec![0.0; dof])
        } else {
            let span = ds[i - 1] + ds[i];
            (0..dof)
                .map(|j| {
                    (
                        (points[i + 1][j] - points[i - 1][j]) / span,
                        2.0 * (chords[i][j] - chords[i - 1][j]) / span,
                    )
                })
                .unzip()
        };
        dq.push(d);
        ddq.push(dd);
    }
    // The ends' curvature is their neighbour's (a one-sided difference has none).
    if n >= 2 {
        ddq[0] = ddq[1].clone();
        ddq[n] = ddq[n - 1].clone();
    }
    let x_velocity = |i: usize| -> f64 {
        let mut x = f64::INFINITY;
        for (d, v) in dq[i].iter().zip(&limits.velocity).take(dof) {
            if d.abs() > 1e-12 {
                x = x.min((v / d).powi(2));
            }
        }
        for seg in [i.checked_sub(1), (i < n).then_some(i)]
            .into_iter()
            .flatten()
        {
            if min_h[seg] > 0.0 {
                x = x.min((ds[seg] / min_h[seg]).powi(2));
            }
        }
        x
    };
    let constraints: Vec<PointConstraints> = (0..=n)
        .map(|i| PointConstraints::new(&dq[i], &ddq[i], limits, x_velocity(i)))
        .collect();
    // Backward: the largest controllable x at each point, rest at the end.
    let mut reach = vec![0.0; n + 1];
    for i in (0..n).rev() {
        reach[i] = constraints[i].largest_controllable(ds[i], reach[i + 1]);
    }
    // The start's speed along the path (its projection on the first chord).
    let along: f64 = (0..dof)
        .map(|j| start.qd[j] * chords[0][j])
        .sum::<f64>()
        .max(0.0);
    let mut x = vec![0.0; n + 1];
    x[0] = (along * along).min(reach[0]);
    for i in 0..n {
        let u = constraints[i].greediest(x[i], ds[i], reach[i + 1]);
        x[i + 1] = (x[i] + 2.0 * ds[i] * u).clamp(0.0, reach[i + 1]);
    }
    let h: Vec<f64> = (0..n)
        .map(|i| {
            let speed = x[i].sqrt() + x[i + 1].sqrt();
            // Rest to rest at the path acceleration the joints allow, no faster than the
            // speed either end allows: never slower than that, however slowly the ends pass.
            let a = (0..dof)
                .filter(|&j| chords[i][j].abs() > 1e-12)
                .map(|j| limits.acceleration[j] / chords[i][j].abs())
                .fold(f64::INFINITY, f64::min);
            let top = constraints[i].x_max.min(constraints[i + 1].x_max).sqrt();
            let rest_to_rest = rest_to_rest_s(ds[i], a, top);
            // Every segment is capped so; it matters where both ends pass almost at rest: u
            // constant over such a segment is almost no motion, and 2 ds / speed grows
            // without bound as the speeds go to 0 (a corner that must be passed at 1e-7
            // rad/s gave a 1.4e6 s segment, and the spline through it a knot at 8797 rad).
            // The spline's exact check stretches whatever the cap leaves too fast.
            let h = if speed > 1e-9 {
                (2.0 * ds[i] / speed).min(rest_to_rest)
            } else {
                rest_to_rest
            };
            h.max(min_h[i])
        })
        .collect();
    let width = (0..dof)
        .map(|j| limits.acceleration[j] / limits.jerk[j])
        .fold(0.0, f64::max);
    let s: Vec<f64> = std::iter::once(0.0)
        .chain(ds.iter().scan(0.0, |acc, d| {
            *acc += d;
            Some(*acc)
        }))
        .collect();
    let speeds: Vec<f64> = x.iter().map(|v| v.sqrt()).collect();
    filtered_durations(&s, &speeds, &h, width)
}

/// The least time to travel `ds` from rest to rest at acceleration `a` and speed `top` at
/// most (a triangle, or a trapezoid when `top` caps it).
fn rest_to_rest_s(ds: f64, a: f64, top: f64) -> f64 {
    let triangle = 2.0 * (ds / a).sqrt();
    if top.is_finite() && top > 0.0 && top * top < ds * a {
        ds / top + top / a
    } else {
        triangle
    }
}

/// The path parameter's motion as reachability analysis gives it — s(t) through the samples
/// with ṡ = √x there, one cubic per segment — averaged over a sliding window of `width`
/// seconds (a FIR filter, Biagiotti & Melchiorri): a velocity profile whose acceleration is
/// bounded by ā becomes one whose jerk is bounded by ā / width, at the cost of `width`
/// seconds, and the rest-to-rest optimum under acceleration becomes the one under jerk. The
/// segments' durations are the times the filtered motion takes between the samples. (The
/// per-joint limits along a curved path are checked exactly afterwards.)
fn filtered_durations(s: &[f64], speeds: &[f64], h: &[f64], width: f64) -> Vec<f64> {
    // No filter (or a NaN width).
    if width.is_nan() || width <= 0.0 {
        return h.to_vec();
    }
    let n = h.len();
    let mut t = vec![0.0; n + 1];
    for i in 0..n {
        t[i + 1] = t[i] + h[i];
    }
    // Per segment, the cubic s(τ) and the integral of s from the segment's start.
    let cubics: Vec<[f64; 4]> = (0..n)
        .map(|i| {
            let (d, hh) = (s[i + 1] - s[i], h[i]);
            let (v0, v1) = (speeds[i], speeds[i + 1]);
            [
                s[i],
                v0,
                (3.0 * d - (2.0 * v0 + v1) * hh) / (hh * hh),
                (-2.0 * d + (v0 + v1) * hh) / (hh * hh * hh),
            ]
        })
        .collect();
    let integral = |c: &[f64; 4], tau: f64| {
        tau * (c[0] + tau * (c[1] / 2.0 + tau * (c[2] / 3.0 + tau * c[3] / 4.0)))
    };
    let mut area = vec![0.0; n + 1];
    for i in 0..n {
        area[i + 1] = area[i] + integral(&cubics[i], h[i]);
    }
    let (total, end) = (t[n], s[n]);
    let v0 = speeds[0];
    // ∫₀ᵗ s, with s = v0·t before the start (the start's motion continued backwards) and s
    // at the end after it.
    let big_s = |time: f64| -> f64 {
        if time <= 0.0 {
            return v0 * time * time / 2.0;
        }
        if time >= total {
            return area[n] + end * (time - total);
        }
        let k = t.partition_point(|x| *x <= time) - 1;
        area[k] + integral(&cubics[k], time - t[k])
    };
    let filtered = |time: f64| (big_s(time) - big_s(time - width)) / width;
    // When the filtered motion passes each sample (it is non-decreasing: an average of a
    // non-decreasing s).
    let mut when = vec![0.0; n + 1];
    let mut lo = if v0 > 0.0 { -width } else { 0.0 };
    for i in 0..=n {
        let mut a = lo;
        let mut b = total + width;
        for _ in 0..60 {
            let m = 0.5 * (a + b);
            if filtered(m) < s[i] {
                a = m;
            } else {
                b = m;
            }
        }
        when[i] = if i == n { total + width } else { b };
        lo = when[i];
    }
    when.windows(2)
        .zip(h)
        .map(|(w, hh)| (w[1] - w[0]).max(1e-6 * hh))
        .collect()
}

/// Most stretching rounds before every segment is scaled alike instead.
const MAX_ROUNDS: usize = 400;
/// Stretching overshoots what a violation asks for by this factor, so that it ends.
const STRETCH_MARGIN: f64 = 1.002;
/// How many segments on each side of a violation share its stretching (tapering linearly).
const SPREAD: usize = 8;

/// The stretch each segment gets: the largest of every needed stretch `f[m]` tapered by its
/// distance, `f[m]^(1 − |k − m| / (width + 1))` (at least 1).
fn spread(f: &[f64], width: usize) -> Vec<f64> {
    let n = f.len();
    let mut out = vec![1.0f64; n];
    for (m, &fm) in f.iter().enumerate() {
        if fm <= 1.0 {
            continue;
        }
        let lo = m.saturating_sub(width);
        let hi = (m + width).min(n - 1);
        for (k, o) in out.iter_mut().enumerate().take(hi + 1).skip(lo) {
            let w = 1.0 - k.abs_diff(m) as f64 / (width + 1) as f64;
            *o = o.max(fm.powf(w));
        }
    }
    out
}

/// A limit counts as met within this relative slack (rounding).
const LIMIT_SLACK: f64 = 1e-9;

/// The cubic spline in time through the points, with two free knots next to the ends.
struct Spline<'a> {
    /// Knot positions per joint: `pos[j][k]`.
    pos: Vec<Vec<f64>>,
    /// Segment durations.
    h: Vec<f64>,
    /// Least segment durations.
    min_h: Vec<f64>,
    /// Knot accelerations per joint.
    acc: Vec<Vec<f64>>,
    /// Which path sample each knot is.
    samples: Vec<Option<usize>>,
    start: &'a JointState,
    limits: &'a MotionLimits,
}

impl<'a> Spline<'a> {
    /// Fits the spline on the segment durations `h` of the points, then stretches it into the
    /// limits.
    fn fit(
        points: &[&[f64]],
        samples: &[usize],
        h: Vec<f64>,
        min_h: &[f64],
        start: &'a JointState,
        limits: &'a MotionLimits,
    ) -> Result<TimedPath, TimingError> {
        let dof = limits.dof();
        let n = points.len() - 1;
        // Knots: the points with one free knot in the first segment and one in the last (both
        // in the one segment, at its thirds, when there is only one).
        let mut knot_points: Vec<Option<usize>> = Vec::new();
        let mut kh = Vec::new();
        let mut kmin = Vec::new();
        if n == 1 {
            knot_points.extend([Some(0), None, None, Some(1)]);
            kh.extend([h[0] / 3.0; 3]);
            kmin.extend([min_h[0] / 3.0; 3]);
        } else {
            for i in 0..=n {
                knot_points.push(Some(i));
                if i == n {
                    break;
                }
                if i == 0 || i == n - 1 {
                    knot_points.push(None);
                    kh.extend([h[i] / 2.0; 2]);
                    kmin.extend([min_h[i] / 2.0; 2]);
                } else {
                    kh.push(h[i]);
                    kmin.push(min_h[i]);
                }
            }
        }
        let pos: Vec<Vec<f64>> = (0..dof)
            .map(|j| {
                knot_points
                    .iter()
                    .map(|p| p.map_or(0.0, |i| points[i][j]))
                    .collect()
            })
            .collect();
        let mut spline = Spline {
            pos,
            h: kh,
            min_h: kmin,
            acc: vec![Vec::new(); dof],
            samples: knot_points.iter().map(|p| p.map(|i| samples[i])).collect(),
            start,
            limits,
        };
        let rest_start = start.is_at_rest();
        let mut rounds = 0;
        loop {
            spline.solve();
            let stretch = spline.stretch_factors();
            if stretch.iter().all(|f| *f <= 1.0) {
                return Ok(spline.timed());
            }
            rounds += 1;
            if rounds >= MAX_ROUNDS {
                // From rest, scaling every duration alike scales velocity, acceleration and
                // jerk by 1/k, 1/k², 1/k³ exactly: one scaling ends it.
                let k = stretch.iter().fold(1.0f64, |a, b| a.max(*b)) * STRETCH_MARGIN;
                for h in &mut spline.h {
                    *h *= k;
                }
                if rest_start || rounds >= 2 * MAX_ROUNDS {
                    spline.solve();
                    if spline.stretch_factors().iter().all(|f| *f <= 1.0) {
                        return Ok(spline.timed());
                    }
                    if rounds >= 2 * MAX_ROUNDS {
                        return Err(TimingError::DidNotConverge(rounds));
                    }
                }
                continue;
            }
            // A lone stretched segment among dense ones makes the spline ring (its neighbours'
            // velocities jump): stretch a neighbourhood smoothly, tapering off.
            let smooth = spread(&stretch, SPREAD);
            for (h, (f, m)) in spline.h.iter_mut().zip(smooth.iter().zip(&spline.min_h)) {
                if *f > 1.0 {
                    *h *= f * STRETCH_MARGIN;
                }
                *h = h.max(*m);
            }
        }
    }

    fn knots(&self) -> usize {
        self.h.len() + 1
    }

    /// Knot accelerations and the two free knots' positions for the current durations: C²
    /// through the knots, the start state's velocity and acceleration at the first knot, rest
    /// at the last. The interior conditions are tridiagonal in the accelerations and linear
    /// in the free positions: three solves with one factorisation, then a 2×2 system per
    /// joint.
    fn solve(&mut self) {
        let m = self.knots(); // knots 0..m-1, free knots 1 and m-2
        let last = m - 1;
        let h = &self.h;
        // Tridiagonal system for a_1 … a_{m-2}: h_{k-1} a_{k-1} + 2(h_{k-1}+h_k) a_k + h_k a_{k+1}.
        let unknowns = m - 2;
        let sub: Vec<f64> = (1..=unknowns).map(|k| h[k - 1]).collect();
        let diag: Vec<f64> = (1..=unknowns).map(|k| 2.0 * (h[k - 1] + h[k])).collect();
        let sup: Vec<f64> = (1..=unknowns).map(|k| h[k]).collect();
        let factor = Tridiagonal::factor(&sub, &diag, &sup);
        // Right-hand-side parts from a unit position at the free knots.
        let mut r1 = vec![0.0; unknowns];
        let mut r2 = vec![0.0; unknowns];
        r1[0] += -6.0 * (1.0 / h[0] + 1.0 / h[1]);
        if unknowns >= 2 {
            r1[1] += 6.0 / h[1];
        }
        let e = last - 1; // the end's free knot
        r2[e - 1] += -6.0 * (1.0 / h[e] + 1.0 / h[e - 1]);
        if e >= 2 {
            r2[e - 2] += 6.0 / h[e - 1];
        }
        let a1 = factor.solve(&r1);
        let a2 = factor.solve(&r2);
        for j in 0..self.pos.len() {
            let p = &mut self.pos[j];
            p[1] = 0.0;
            p[e] = 0.0;
            let a_first = self.start.qdd[j];
            let a_last = 0.0;
            let mut r0: Vec<f64> = (1..=unknowns)
                .map(|k| 6.0 * ((p[k + 1] - p[k]) / h[k] - (p[k] - p[k - 1]) / h[k - 1]))
                .collect();
            r0[0] -= h[0] * a_first;
            r0[unknowns - 1] -= h[last - 1] * a_last;
            let a0 = factor.solve(&r0);
            // Start: v0 = (P1 − P0)/h0 − h0 (2 a_0 + a_1)/6, with a_1 = a0₁ + P1 a1₁ + Pe a2₁.
            // End: 0 = (P_m − P_e)/h_e + h_e (a_e + 2 a_m)/6, with a_e from the same sums.
            let (h0, he) = (h[0], h[last - 1]);
            let v0 = self.start.qd[j];
            let m11 = 1.0 / h0 - h0 * a1[0] / 6.0;
            let m12 = -h0 * a2[0] / 6.0;
            let b1 = v0 + p[0] / h0 + h0 * a_first / 3.0 + h0 * a0[0] / 6.0;
            let m21 = he * a1[unknowns - 1] / 6.0;
            let m22 = -1.0 / he + he * a2[unknowns - 1] / 6.0;
            let b2 = -p[last] / he - he * a_last / 3.0 - he * a0[unknowns - 1] / 6.0;
            let det = m11 * m22 - m12 * m21;
            let (x1, x2) = if det.abs() > 1e-300 {
                ((b1 * m22 - m12 * b2) / det, (m11 * b2 - m21 * b1) / det)
            } else {
                (p[0], p[last])
            };
            p[1] = x1;
            p[e] = x2;
            let mut acc = Vec::with_capacity(m);
            acc.push(a_first);
            for k in 0..unknowns {
                acc.push(a0[k] + x1 * a1[k] + x2 * a2[k]);
            }
            acc.push(a_last);
            self.acc[j] = acc;
        }
    }

    /// Velocity of joint j at knot k.
    fn velocity(&self, j: usize, k: usize) -> f64 {
        let (p, a, h) = (&self.pos[j], &self.acc[j], &self.h);
        if k == h.len() {
            return 0.0;
        }
        (p[k + 1] - p[k]) / h[k] - h[k] * (2.0 * a[k] + a[k + 1]) / 6.0
    }

    /// Per segment, by how much its duration must grow for its velocity, acceleration and
    /// jerk to meet the limits (≤ 1: it meets them).
    fn stretch_factors(&self) -> Vec<f64> {
        let l = self.limits;
        (0..self.h.len())
            .map(|k| {
                let h = self.h[k];
                let mut f = 0.0f64;
                for j in 0..self.pos.len() {
                    let (a0, a1) = (self.acc[j][k], self.acc[j][k + 1]);
                    let v0 = self.velocity(j, k);
                    let jerk = (a1 - a0) / h;
                    let mut v = v0.abs().max(self.velocity(j, k + 1).abs());
                    if jerk != 0.0 {
                        let tau = -a0 / jerk;
                        if tau > 0.0 && tau < h {
                            v = v.max((v0 + a0 * tau + 0.5 * jerk * tau * tau).abs());
                        }
                    }
                    let ratio = |value: f64, limit: f64| value / (limit * (1.0 + LIMIT_SLACK));
                    f = f
                        .max(ratio(v, l.velocity[j]))
                        .max(ratio(a0.abs().max(a1.abs()), l.acceleration[j]).sqrt())
                        .max(ratio(jerk.abs(), l.jerk[j]).cbrt());
                }
                f
            })
            .collect()
    }

    fn timed(&self) -> TimedPath {
        let mut t = 0.0;
        let dof = self.pos.len();
        let knots = (0..self.knots())
            .map(|k| {
                if k > 0 {
                    t += self.h[k - 1];
                }
                let state = if k == 0 {
                    self.start.clone()
                } else {
                    JointState {
                        q: (0..dof).map(|j| self.pos[j][k]).collect(),
                        qd: (0..dof).map(|j| self.velocity(j, k)).collect(),
                        qdd: (0..dof).map(|j| self.acc[j][k]).collect(),
                    }
                };
                Knot {
                    t,
                    state,
                    sample: self.samples[k],
                }
            })
            .collect();
        TimedPath { knots }
    }
}

/// A factored tridiagonal matrix (Thomas algorithm; the spline's matrix is diagonally
/// dominant, so no pivoting is needed).
struct Tridiagonal {
    sub: Vec<f64>,
    /// Modified super-diagonal and pivots.
    c: Vec<f64>,
    d: Vec<f64>,
}

impl Tridiagonal {
    fn factor(sub: &[f64], diag: &[f64], sup: &[f64]) -> Tridiagonal {
        let n = diag.len();
        let mut c = vec![0.0; n];
        let mut d = vec![0.0; n];
        d[0] = diag[0];
        for i in 1..n {
            c[i - 1] = sup[i - 1] / d[i - 1];
            d[i] = diag[i] - sub[i] * c[i - 1];
        }
        Tridiagonal {
            sub: sub.to_vec(),
            c,
            d,
        }
    }

    fn solve(&self, rhs: &[f64]) -> Vec<f64> {
        let n = self.d.len();
        let mut y = vec![0.0; n];
        y[0] = rhs[0] / self.d[0];
        for i in 1..n {
            y[i] = (rhs[i] - self.sub[i] * y[i - 1]) / self.d[i];
        }
        for i in (0..n - 1).rev() {
            y[i] -= self.c[i] * y[i + 1];
        }
        y
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> MotionLimits {
        MotionLimits {
            velocity: vec![1.5; 2],
            acceleration: vec![5.0; 2],
            jerk: vec![100.0; 2],
        }
    }

    fn within(path: &TimedPath, l: &MotionLimits) {
        let [v, a, j] = path.peaks();
        for k in 0..l.dof() {
            assert!(v[k] <= l.velocity[k] * (1.0 + 1e-6), "velocity {v:?}");
            assert!(
                a[k] <= l.acceleration[k] * (1.0 + 1e-6),
                "acceleration {a:?}"
            );
            assert!(j[k] <= l.jerk[k] * (1.0 + 1e-6), "jerk {j:?}");
        }
    }

    fn line(from: [f64; 2], to: [f64; 2], n: usize) -> Vec<Vec<f64>> {
        (0..=n)
            .map(|i| {
                let t = i as f64 / n as f64;
                vec![
                    from[0] + (to[0] - from[0]) * t,
                    from[1] + (to[1] - from[1]) * t,
                ]
            })
            .collect()
    }

    #[test]
    fn a_straight_move_is_near_the_jerk_limited_optimum() {
        // 2 rad on one joint: the jerk-limited optimum (v 1.5, a 5, j 100) is
        // 2/1.5 + 1.5/5 + 5/100 = 1.683 s.
        let l = limits();
        let path = line([0.0, 0.0], [2.0, 0.0], 100);
        let timed = time_path(&path, &JointState::at_rest(&path[0]), &l).unwrap();
        within(&timed, &l);
        let d = timed.duration();
        assert!((1.683 - 1e-3..1.683 * 1.15).contains(&d), "{d}");
        // Starts and ends at rest, passes every sample.
        let end = timed.sample(d + 1.0);
        assert!(end.qd.iter().chain(&end.qdd).all(|v| *v == 0.0));
        assert!((end.q[0] - 2.0).abs() < 1e-12);
        for (i, sample) in path.iter().enumerate() {
            let t = timed.time_of_sample(i).unwrap();
            assert!((timed.sample(t).q[0] - sample[0]).abs() < 1e-9);
        }
        // The motion stays on the line (the second joint never moves).
        for k in 0..200 {
            assert!(timed.sample(d * k as f64 / 200.0).q[1].abs() < 1e-12);
        }
    }

    #[test]
    fn it_blends_through_corners_without_stopping() {
        let l = limits();
        let rest = JointState::at_rest(&[0.0, 0.0]);
        let one = time_path(&line([0.0, 0.0], [1.0, 0.0], 20), &rest, &l)
            .unwrap()
            .duration();
        // A right angle in joint space: the motion passes the corner moving, within the limits.
        // A 30° turn: faster than stopping there too.
        for (turn, end, faster) in [(90.0, [1.0, 1.0], false), (30.0, [1.866, 0.5], true)] {
            let mut path = line([0.0, 0.0], [1.0, 0.0], 20);
            path.extend(line([1.0, 0.0], end, 20).into_iter().skip(1));
            let timed = time_path(&path, &rest, &l).unwrap();
            within(&timed, &l);
            let at = timed.sample(timed.time_of_sample(20).unwrap());
            let speed = (at.qd[0].powi(2) + at.qd[1].powi(2)).sqrt();
            assert!(speed > 0.1, "{turn}°: stops at the corner ({speed})");
            if faster {
                assert!(
                    timed.duration() < 2.0 * one,
                    "{turn}°: {} vs {}",
                    timed.duration(),
                    2.0 * one
                );
            }
        }
    }

    #[test]
    fn it_retimes_from_a_moving_state() {
        let l = limits();
        let path = line([0.0, 0.0], [1.0, 0.5], 30);
        let start = JointState {
            q: vec![0.0, 0.0],
            qd: vec![0.8, 0.4],
            qdd: vec![2.0, -1.0],
        };
        let timed = time_path(&path, &start, &l).unwrap();
        within(&timed, &l);
        let s = timed.sample(0.0);
        assert_eq!(s, start);
        // Continuous from the start: just after it, the state is near the start state.
        let s = timed.sample(1e-4);
        assert!(
            (s.qd[0] - 0.8).abs() < 1e-2 && (s.qdd[0] - 2.0).abs() < 0.05,
            "{s:?}"
        );
        let end = timed.sample(timed.duration());
        assert!((end.q[0] - 1.0).abs() < 1e-12 && end.qd.iter().all(|v| *v == 0.0));
        // A start beyond a limit is refused, naming the joint.
        let fast = JointState {
            qd: vec![2.0, 0.0],
            ..start.clone()
        };
        assert!(matches!(
            time_path(&path, &fast, &l),
            Err(TimingError::StartBeyondLimit {
                joint: 0,
                what: "velocity",
                ..
            })
        ));
    }

    #[test]
    fn least_durations_short_paths_and_repeats() {
        let l = limits();
        let path = vec![vec![0.0, 0.0], vec![0.0, 0.0], vec![0.1, 0.0]];
        let options = TimingOptions {
            min_segment_s: vec![0.0, 2.0],
        };
        let timed = time_path_with(&path, &JointState::at_rest(&path[0]), &l, &options).unwrap();
        within(&timed, &l);
        assert!(timed.duration() >= 2.0, "{}", timed.duration());
        assert_eq!(timed.time_of_sample(1), None);
        let still = time_path(&[vec![0.3, 0.1]], &JointState::at_rest(&[0.3, 0.1]), &l).unwrap();
        assert_eq!(still.duration(), 0.0);
        assert!(time_path(&[], &JointState::at_rest(&[0.0, 0.0]), &l).is_err());
        assert!(time_path(&[vec![1.0, 0.0]], &JointState::at_rest(&[0.0, 0.0]), &l).is_err());
    }

    /// A path the solver planned (close-laptop, seed 6264): the forward pass must all but stop
    /// at the corner before the last sample (ṡ ≈ 7e-8 there), and the last segment, timed as
    /// 2 ds / speed, took 1.4e6 s; the spline through it put a knot at 8797 rad.
    #[test]
    // The recorded path starts at the UR home, whose joints print as π/2 in full.
    #[allow(clippy::approx_constant)]
    fn a_segment_passed_almost_at_rest_takes_no_longer_than_rest_to_rest() {
        let path: Vec<Vec<f64>> = [
            [
                0.0,
                -1.5707963267948966,
                1.5707963267948966,
                -1.5707963267948966,
                -1.5707963267948966,
                0.0,
            ],
            [
                0.018475895996377743,
                -1.6008670130563953,
                1.6169213547379269,
                -1.5884451206993315,
                -1.5707963268065204,
                0.11639331650913816,
            ],
            [
                0.027491457002730268,
                -1.6311688611058053,
                1.6635287446972875,
                -1.6059781171461753,
                -1.570796326817447,
                0.2227561011137535,
            ],
            [
                0.01758365266438709,
                -1.6619310182956968,
                1.7110993803399768,
                -1.6232784451966291,
                -1.570796326826998,
                0.3090548356692545,
            ],
            [
                -0.002766074637431028,
                -1.6931158954368737,
                1.7593481127140884,
                -1.64022640746938,
                -1.5707963268345508,
                0.38431967620627794,
            ],
            [
                -0.025081465404637217,
                -1.724682606075801,
                1.8079897107016756,
                -1.6567021489410818,
                -1.5707963268395597,
                0.4575495708164916,
            ],
            [
                -0.04931246678427998,
                -1.756588064592305,
                1.8567417672661357,
                -1.6725876021777202,
                -1.5707963268415805,
                0.5288511553168352,
            ],
            [
                -0.07541408221460075,
                -1.7887874679089362,
                1.9053260352709425,
                -1.6877678831536977,
                -1.5707963268402856,
                0.5983267115489896,
            ],
            [
                -0.10334501116446697,
                -1.8212343036575631,
                1.953468327019852,
                -1.702132395818301,
                -1.5707963268354732,
                0.6660756179099406,
            ],
            [
                -0.1330661818569021,
                -1.8538800017156525,
                2.000897393461714,
                -1.7155761759847432,
                -1.5707963268270808,
                0.7321961159555344,
            ],
            [
                -0.1645390627266186,
                -1.8866733407472753,
                2.04734326515238,
                -1.7280026118047889,
                -1.5707963268151823,
                0.7967872258769028,
            ],
            [
                -0.1977238943641539,
                -1.9195597105144702,
                2.0925353289909387,
                -1.7393303027949356,
                -1.5707963267999878,
                0.8599505972791686,
            ],
            [
                -0.2325780136689697,
                -1.9524802879544592,
                2.1362004266915773,
                -1.7495164747383745,
                -1.5707963267818335,
                0.9217921670039253,
            ],
            [
                -0.26905439618448923,
                -1.9853708915445099,
                2.178061230420537,
                -1.7591544047925365,
                -1.5707963267611702,
                0.9825243049343984,
            ],
            [
                -0.2981674934652284,
                -2.0086600386724087,
                2.209050349237057,
                -1.7761866292794832,
                -1.570796326738544,
                1.0480237812776927,
            ],
            [
                -0.30226067161170894,
                -1.980784856694196,
                2.217701666410897,
                -1.808560175222182,
                -1.570796326714574,
                1.1241711225519135,
            ],
            [
                -0.29384589819238727,
                -1.9373781227817348,
                2.2151852796798788,
                -1.848603483886416,
                -1.5707963266899236,
                1.2056422320991524,
            ],
        ]
        .iter()
        .map(|p| p.to_vec())
        .collect();
        let l = MotionLimits::for_robot(&Robot::ur5e(), &MotionConfig::default()).unwrap();
        let timed = time_path(&path, &JointState::at_rest(&path[0]), &l).unwrap();
        within(&timed, &l);
        assert!(timed.duration() < 3.0, "{} s", timed.duration());
        // Every knot, the free ones too, stays between the path's own extremes (and a little).
        for j in 0..6 {
            let (lo, hi) = path
                .iter()
                .map(|q| q[j])
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                    (a.min(v), b.max(v))
                });
            for k in timed.knots() {
                let q = k.state.q[j];
                assert!(
                    q > lo - 0.05 && q < hi + 0.05,
                    "joint {j} at {q} outside [{lo}, {hi}]"
                );
            }
        }
    }

    #[test]
    fn deterministic() {
        let l = limits();
        let path: Vec<Vec<f64>> = (0..60)
            .map(|i| {
                let t = i as f64 * 0.05;
                vec![t.sin(), (2.0 * t).cos() - 1.0]
            })
            .collect();
        let a = time_path(&path, &JointState::at_rest(&path[0]), &l).unwrap();
        let b = time_path(&path, &JointState::at_rest(&path[0]), &l).unwrap();
        assert_eq!(a, b);
        within(&a, &l);
    }
}
