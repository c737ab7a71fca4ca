//! How a trajectory moves between its waypoints: one definition for every consumer (the
//! simulator's executor, the safety gate, a controller streaming the file).
//!
//! Each waypoint carries joint positions, velocities and accelerations at its time. Between two
//! consecutive waypoints every joint follows the unique quintic polynomial that matches both
//! ends' position, velocity and acceleration (quintic Hermite interpolation). A waypoint written
//! without velocities or accelerations (files from before they existed) is at rest: zero
//! velocity and acceleration. Position, velocity and acceleration are therefore continuous
//! along the whole trajectory; jerk is bounded on each segment and may jump at a waypoint.
//!
//! A cubic spline written at its knots is reproduced exactly (a cubic is a quintic whose two
//! top coefficients vanish), which is how the solver's timing writes its trajectories.

use crate::Waypoint;

/// One joint's state: position, velocity, acceleration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Kinematic {
    /// Position (rad).
    pub q: f64,
    /// Velocity (rad/s).
    pub qd: f64,
    /// Acceleration (rad/s²).
    pub qdd: f64,
}

/// One joint's motion over one segment: `q(τ) = Σ c[k] τ^k`, τ ∈ [0, duration].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quintic {
    /// Coefficients, lowest order first.
    pub c: [f64; 6],
    /// Length of the segment (s).
    pub duration: f64,
}

impl Quintic {
    /// The quintic from `a` at τ = 0 to `b` at τ = `duration` (> 0). A zero or negative
    /// duration gives the constant segment at `a` (nothing moves in no time).
    pub fn hermite(a: Kinematic, b: Kinematic, duration: f64) -> Quintic {
        let h = duration;
        // NaN durations too.
        if h.is_nan() || h <= 0.0 {
            return Quintic {
                c: [a.q, 0.0, 0.0, 0.0, 0.0, 0.0],
                duration: 0.0,
            };
        }
        let dq = b.q - a.q;
        let (h2, h3) = (h * h, h * h * h);
        Quintic {
            c: [
                a.q,
                a.qd,
                0.5 * a.qdd,
                (20.0 * dq - (8.0 * b.qd + 12.0 * a.qd) * h - (3.0 * a.qdd - b.qdd) * h2)
                    / (2.0 * h3),
                (-30.0 * dq + (14.0 * b.qd + 16.0 * a.qd) * h + (3.0 * a.qdd - 2.0 * b.qdd) * h2)
                    / (2.0 * h3 * h),
                (12.0 * dq - 6.0 * (b.qd + a.qd) * h - (a.qdd - b.qdd) * h2) / (2.0 * h3 * h2),
            ],
            duration: h,
        }
    }

    /// Coefficients of the `order`-th derivative (order ≤ 5), lowest order first.
    pub fn derivative(&self, order: usize) -> Vec<f64> {
        let mut c: Vec<f64> = self.c.to_vec();
        for _ in 0..order {
            c = c
                .iter()
                .enumerate()
                .skip(1)
                .map(|(k, v)| v * k as f64)
                .collect();
        }
        c
    }

    /// Position, velocity and acceleration at τ (clamped to the segment).
    pub fn at(&self, tau: f64) -> Kinematic {
        let t = tau.clamp(0.0, self.duration.max(0.0));
        let c = &self.c;
        let q = c[0] + t * (c[1] + t * (c[2] + t * (c[3] + t * (c[4] + t * c[5]))));
        let qd = c[1] + t * (2.0 * c[2] + t * (3.0 * c[3] + t * (4.0 * c[4] + t * 5.0 * c[5])));
        let qdd = 2.0 * c[2] + t * (6.0 * c[3] + t * (12.0 * c[4] + t * 20.0 * c[5]));
        Kinematic { q, qd, qdd }
    }

    /// Jerk at τ (clamped to the segment).
    pub fn jerk_at(&self, tau: f64) -> f64 {
        let t = tau.clamp(0.0, self.duration.max(0.0));
        6.0 * self.c[3] + t * (24.0 * self.c[4] + t * 60.0 * self.c[5])
    }

    /// The smallest and largest value of the `order`-th derivative over the segment (0: the
    /// position), exactly like [`Quintic::max_abs`].
    pub fn range(&self, order: usize) -> (f64, f64) {
        let p = self.derivative(order);
        let end = self.duration.max(0.0);
        let mut candidates = vec![0.0, end];
        candidates.extend(roots_in(&derivative_of(&p), 0.0, end));
        candidates
            .iter()
            .map(|t| eval(&p, *t))
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(v), hi.max(v))
            })
    }

    /// The largest |value| of the `order`-th derivative over the segment (1: velocity,
    /// 2: acceleration, 3: jerk) and the τ where it is reached. Exact up to root-finding
    /// precision: the extremes of a polynomial on an interval are at its ends or at roots of
    /// its derivative, found on the derivative's monotone pieces.
    pub fn max_abs(&self, order: usize) -> (f64, f64) {
        let p = self.derivative(order);
        let dp = derivative_of(&p);
        let mut best = (eval(&p, 0.0).abs(), 0.0);
        let mut consider = |t: f64| {
            let v = eval(&p, t).abs();
            if v > best.0 {
                best = (v, t);
            }
        };
        consider(self.duration.max(0.0));
        for t in roots_in(&dp, 0.0, self.duration.max(0.0)) {
            consider(t);
        }
        best
    }
}

fn eval(p: &[f64], t: f64) -> f64 {
    p.iter().rev().fold(0.0, |acc, c| acc * t + c)
}

fn derivative_of(p: &[f64]) -> Vec<f64> {
    p.iter()
        .enumerate()
        .skip(1)
        .map(|(k, v)| v * k as f64)
        .collect()
}

/// Real roots of the polynomial `p` (lowest order first) in [lo, hi]: the interval is cut at
/// the roots of p' (recursively), p is monotone on each piece, and a sign change on a piece
/// is bisected to machine precision.
fn roots_in(p: &[f64], lo: f64, hi: f64) -> Vec<f64> {
    let degree = p.iter().rposition(|c| *c != 0.0);
    let Some(degree) = degree else {
        return Vec::new();
    };
    if degree == 0 || lo.is_nan() || hi.is_nan() || hi <= lo {
        return Vec::new();
    }
    let p = &p[..=degree];
    let mut cuts = vec![lo];
    cuts.extend(roots_in(&derivative_of(p), lo, hi));
    cuts.push(hi);
    let mut roots = Vec::new();
    for w in cuts.windows(2) {
        let (mut a, mut b) = (w[0], w[1]);
        let (fa, fb) = (eval(p, a), eval(p, b));
        if fa == 0.0 {
            roots.push(a);
            continue;
        }
        if fa.signum() == fb.signum() {
            continue;
        }
        for _ in 0..100 {
            let m = 0.5 * (a + b);
            if m <= a || m >= b {
                break;
            }
            if eval(p, m).signum() == fa.signum() {
                a = m;
            } else {
                b = m;
            }
        }
        roots.push(0.5 * (a + b));
    }
    roots
}

/// The state of joint `j` at a waypoint (at rest where velocities or accelerations are not
/// given).
pub fn joint_state(w: &Waypoint, j: usize) -> Kinematic {
    Kinematic {
        q: w.joints.get(j).copied().unwrap_or(0.0),
        qd: w.velocity.get(j).copied().unwrap_or(0.0),
        qdd: w.acceleration.get(j).copied().unwrap_or(0.0),
    }
}

/// The segment of every joint from waypoint `a` to waypoint `b` (`b.time − a.time` long).
pub fn segment(a: &Waypoint, b: &Waypoint) -> Vec<Quintic> {
    let h = b.time - a.time;
    (0..a.joints.len().min(b.joints.len()))
        .map(|j| Quintic::hermite(joint_state(a, j), joint_state(b, j), h))
        .collect()
}

/// Joint positions, velocities and accelerations at time `t` (seconds from the start of the
/// plan) along `waypoints` (in time order): held at the first before it and at the last after
/// it. `None` when there are no waypoints.
pub fn sample(waypoints: &[Waypoint], t: f64) -> Option<(Vec<f64>, Vec<f64>, Vec<f64>)> {
    let first = waypoints.first()?;
    let last = waypoints.last()?;
    let rest = |w: &Waypoint| {
        let n = w.joints.len();
        (w.joints.clone(), vec![0.0; n], vec![0.0; n])
    };
    if t <= first.time {
        return Some(if t < first.time {
            rest(first)
        } else {
            at_waypoint(first)
        });
    }
    if t >= last.time {
        return Some(if t > last.time {
            rest(last)
        } else {
            at_waypoint(last)
        });
    }
    // The segment [a, b] with a.time ≤ t < b.time.
    let k = waypoints.partition_point(|w| w.time <= t);
    let (a, b) = (&waypoints[k - 1], &waypoints[k]);
    let states: Vec<Kinematic> = segment(a, b).iter().map(|s| s.at(t - a.time)).collect();
    Some((
        states.iter().map(|s| s.q).collect(),
        states.iter().map(|s| s.qd).collect(),
        states.iter().map(|s| s.qdd).collect(),
    ))
}

fn at_waypoint(w: &Waypoint) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let n = w.joints.len();
    let states: Vec<Kinematic> = (0..n).map(|j| joint_state(w, j)).collect();
    (
        states.iter().map(|s| s.q).collect(),
        states.iter().map(|s| s.qd).collect(),
        states.iter().map(|s| s.qdd).collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn k(q: f64, qd: f64, qdd: f64) -> Kinematic {
        Kinematic { q, qd, qdd }
    }

    #[test]
    fn the_quintic_meets_both_ends() {
        let (a, b) = (k(0.3, -1.0, 2.0), k(-0.4, 0.5, -3.0));
        let s = Quintic::hermite(a, b, 0.7);
        let (sa, sb) = (s.at(0.0), s.at(0.7));
        for (x, y) in [(sa.q, a.q), (sa.qd, a.qd), (sa.qdd, a.qdd)] {
            assert!((x - y).abs() < 1e-12);
        }
        for (x, y) in [(sb.q, b.q), (sb.qd, b.qd), (sb.qdd, b.qdd)] {
            assert!((x - y).abs() < 1e-9, "{x} vs {y}");
        }
    }

    #[test]
    fn a_cubic_is_reproduced_exactly() {
        // q = 1 + 2t − t² + 0.5t³ on [0, 0.4].
        let cubic = |t: f64| {
            k(
                1.0 + 2.0 * t - t * t + 0.5 * t * t * t,
                2.0 - 2.0 * t + 1.5 * t * t,
                -2.0 + 3.0 * t,
            )
        };
        let s = Quintic::hermite(cubic(0.0), cubic(0.4), 0.4);
        assert!(s.c[4].abs() < 1e-9 && s.c[5].abs() < 1e-9, "{:?}", s.c);
        for i in 0..=10 {
            let t = 0.04 * i as f64;
            assert!((s.at(t).q - cubic(t).q).abs() < 1e-12);
        }
        // Constant jerk 3.
        let (jerk, _) = s.max_abs(3);
        assert!((jerk - 3.0).abs() < 1e-9, "{jerk}");
    }

    #[test]
    fn extremes_are_found_inside_the_segment() {
        // Rest to rest over 1 rad in 1 s: the peak speed is 15/8 rad/s at the middle.
        let s = Quintic::hermite(k(0.0, 0.0, 0.0), k(1.0, 0.0, 0.0), 1.0);
        let (v, at) = s.max_abs(1);
        assert!(
            (v - 1.875).abs() < 1e-9 && (at - 0.5).abs() < 1e-6,
            "{v} at {at}"
        );
        // Peak acceleration 10/√3 at t = ½ ± √3/6.
        let (a, _) = s.max_abs(2);
        assert!((a - 10.0 / 3f64.sqrt()).abs() < 1e-9, "{a}");
        // Jerk 60 at the ends.
        assert!((s.max_abs(3).0 - 60.0).abs() < 1e-9);
        // Overshooting: from 0 at speed 3 back to 0 at rest, it peaks above both ends.
        let over = Quintic::hermite(k(0.0, 3.0, 0.0), k(0.0, 0.0, 0.0), 1.0);
        let (lo, hi) = over.range(0);
        assert!(lo.abs() < 1e-9 && hi > 0.3, "{lo} {hi}");
    }

    fn waypoint(q: f64, qd: f64, time: f64) -> Waypoint {
        Waypoint {
            pose: [[0.0; 4]; 4],
            gripper: crate::GripperCommand::Hold,
            joints: vec![q],
            velocity: vec![qd],
            acceleration: vec![0.0],
            time,
        }
    }

    #[test]
    fn sampling_follows_the_segments_and_rests_outside() {
        let w = [
            waypoint(0.0, 0.0, 1.0),
            waypoint(0.5, 1.0, 2.0),
            waypoint(1.0, 0.0, 3.0),
        ];
        assert_eq!(sample(&w, 0.0).unwrap().0, vec![0.0]);
        let (q, qd, _) = sample(&w, 2.0).unwrap();
        assert_eq!((q[0], qd[0]), (0.5, 1.0));
        let (q, _, _) = sample(&w, 1.5).unwrap();
        assert!(q[0] > 0.0 && q[0] < 0.5);
        let (q, qd, _) = sample(&w, 9.0).unwrap();
        assert_eq!((q[0], qd[0]), (1.0, 0.0));
        assert!(sample(&[], 1.0).is_none());
        // No velocities written: at rest at each waypoint.
        let mut old = w.clone();
        for x in &mut old {
            x.velocity.clear();
            x.acceleration.clear();
        }
        assert_eq!(sample(&old, 2.0).unwrap().1, vec![0.0]);
    }
}
