//! Joint-space smoothing as one convex QP (clarabel): minimise the squared second differences
//! of the joint waypoints (acceleration for evenly timed samples), ends fixed, inside the joint
//! limits and inside a box trust region about the collision-free path it starts from. The
//! caller re-checks collision and path constraints on the result and shrinks the trust region
//! when they fail, so the QP never needs the scene.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSettingsBuilderError, DefaultSolver, IPSolver, NonnegativeConeT,
    SolverError, SolverStatus,
};

/// Why the smoothing QP gave no path; the caller keeps the unsmoothed one.
#[derive(Debug, thiserror::Error)]
pub enum SmoothingError {
    /// The waypoints and the joint limits disagree on the number of joints.
    #[error("waypoints have {got} joints, the limits {expected}")]
    Dimension {
        /// Joints in the limits.
        expected: usize,
        /// Joints in the waypoints.
        got: usize,
    },
    /// clarabel refused its settings.
    #[error("the smoothing QP did not solve: {0}")]
    Settings(#[source] DefaultSettingsBuilderError),
    /// clarabel refused the problem data.
    #[error("the smoothing QP did not solve: {0}")]
    Setup(#[source] SolverError),
    /// clarabel ran and stopped without a solution (infeasible, out of iterations, …).
    #[error("the smoothing QP did not solve: {0:?}")]
    Status(SolverStatus),
}

/// Weight of the pull towards the input path: keeps the QP strictly convex and the result on
/// the side of obstacles the input chose.
const PROXIMITY_WEIGHT: f64 = 1e-3;

/// Returns the smoothed waypoints (same count; first and last unchanged).
pub fn smooth_joint_path(
    path: &[Vec<f64>],
    limits: &[(f64, f64)],
    trust_radius: f64,
) -> Result<Vec<Vec<f64>>, SmoothingError> {
    let dof = limits.len();
    if let Some(bad) = path.iter().find(|q| q.len() != dof) {
        return Err(SmoothingError::Dimension {
            expected: dof,
            got: bad.len(),
        });
    }
    if path.len() < 3 {
        return Ok(path.to_vec());
    }
    let m = path.len() - 2; // free waypoints per joint
    let n = m * dof;
    let var = |k: usize, j: usize| j * m + (k - 1); // k in 1..=m, joint-major blocks

    // Cost ½xᵀPx + qᵀx with P = 2(DᵀD + εI), q = 2(Dᵀc − ε·ref): D maps the free waypoints
    // to the second differences at waypoints 1..=m, c carries the fixed ends.
    let mut rows = Vec::new();
    let mut cols = Vec::new();
    let mut vals = Vec::new();
    let mut q = vec![0.0; n];
    let dtd = |a: usize, b: usize| -> f64 {
        // Entry (a, b) of DᵀD, rows of D indexed 1..=m, D[k][k] = −2, D[k][k±1] = 1.
        let d = |k: usize, i: usize| -> f64 {
            if k == i {
                -2.0
            } else if k + 1 == i || i + 1 == k {
                1.0
            } else {
                0.0
            }
        };
        let lo = a.min(b).saturating_sub(1).max(1);
        let hi = (a.max(b) + 1).min(m);
        (lo..=hi).map(|k| d(k, a) * d(k, b)).sum()
    };
    for j in 0..dof {
        for a in 1..=m {
            for b in a..=(a + 2).min(m) {
                let mut v = 2.0 * dtd(a, b);
                if a == b {
                    v += 2.0 * PROXIMITY_WEIGHT;
                }
                if v != 0.0 {
                    rows.push(var(a, j));
                    cols.push(var(b, j));
                    vals.push(v);
                }
            }
        }
        let first = path[0][j];
        let last = path[m + 1][j];
        // c: the fixed end enters the second difference at waypoint 1 (y0) and at m (y_{m+1}).
        let mut c = vec![0.0; m + 1];
        c[1] += first;
        c[m] += last;
        for i in 1..=m {
            let dtc: f64 = (i.saturating_sub(1).max(1)..=(i + 1).min(m))
                .map(|k| {
                    let dki = if k == i { -2.0 } else { 1.0 };
                    dki * c[k]
                })
                .sum();
            q[var(i, j)] = 2.0 * dtc - 2.0 * PROXIMITY_WEIGHT * path[i][j];
        }
    }
    let p = CscMatrix::new_from_triplets(n, n, rows, cols, vals);

    // lower ≤ x ≤ upper as [I; −I] x ≤ [upper; −lower].
    let mut a_rows = Vec::with_capacity(2 * n);
    let mut a_cols = Vec::with_capacity(2 * n);
    let mut a_vals = Vec::with_capacity(2 * n);
    let mut b = vec![0.0; 2 * n];
    for (j, &limit) in limits.iter().enumerate() {
        for (k, q) in path.iter().enumerate().skip(1).take(m) {
            let v = var(k, j);
            let (lower, upper) = bounds(q[j], limit, trust_radius);
            a_rows.extend([v, n + v]);
            a_cols.extend([v, v]);
            a_vals.extend([1.0, -1.0]);
            b[v] = upper;
            b[n + v] = -lower;
        }
    }
    let a = CscMatrix::new_from_triplets(2 * n, n, a_rows, a_cols, a_vals);
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(100)
        .build()
        .map_err(SmoothingError::Settings)?;
    let cones = [NonnegativeConeT(2 * n)];
    let mut solver =
        DefaultSolver::new(&p, &q, &a, &b, &cones, settings).map_err(SmoothingError::Setup)?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {}
        other => return Err(SmoothingError::Status(other)),
    }
    let x = &solver.solution.x;
    let mut out = path.to_vec();
    for (j, &limit) in limits.iter().enumerate() {
        for (k, q) in out.iter_mut().enumerate().skip(1).take(m) {
            // Interior-point answers sit a hair inside or outside their bounds: clamp.
            let (lower, upper) = bounds(path[k][j], limit, trust_radius);
            q[j] = x[var(k, j)].clamp(lower, upper);
        }
    }
    Ok(out)
}

/// The box a free waypoint value `r` may move in: the trust region within the joint limits
/// (and never excluding `r` itself, should the input sit outside the limits).
fn bounds(r: f64, (lo, hi): (f64, f64), trust_radius: f64) -> (f64, f64) {
    (
        lo.max(r - trust_radius).min(r),
        hi.min(r + trust_radius).max(r),
    )
}

/// Σ‖q(k+1) − 2q(k) + q(k−1)‖² over the interior waypoints.
pub fn roughness(path: &[Vec<f64>]) -> f64 {
    path.windows(3)
        .map(|w| {
            w[0].iter()
                .zip(&w[1])
                .zip(&w[2])
                .map(|((a, b), c)| (c - 2.0 * b + a).powi(2))
                .sum::<f64>()
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn zigzag(n: usize) -> Vec<Vec<f64>> {
        (0..n)
            .map(|k| {
                let t = k as f64 / (n - 1) as f64;
                let wiggle = if k % 2 == 1 { 0.05 } else { -0.05 };
                let wiggle = if k == 0 || k == n - 1 { 0.0 } else { wiggle };
                vec![t + wiggle, 2.0 * t - wiggle]
            })
            .collect()
    }

    #[test]
    fn smooths_a_zigzag_and_keeps_the_ends() {
        let path = zigzag(20);
        let limits = [(-3.0, 3.0), (-3.0, 3.0)];
        let out = smooth_joint_path(&path, &limits, 0.1).unwrap();
        assert_eq!(out[0], path[0]);
        assert_eq!(out[19], path[19]);
        assert!(
            roughness(&out) < 0.01 * roughness(&path),
            "{}",
            roughness(&out)
        );
        for (a, b) in out.iter().zip(&path) {
            for (x, y) in a.iter().zip(b) {
                assert!((x - y).abs() <= 0.1 + 1e-12);
            }
        }
    }

    #[test]
    fn respects_trust_region_and_joint_limits() {
        let path = zigzag(12);
        let limits = [(-3.0, 0.5), (-3.0, 3.0)];
        let out = smooth_joint_path(&path, &limits, 0.02).unwrap();
        for (a, b) in out.iter().zip(&path) {
            assert!(a[0] <= 0.5 + 1e-12 || a[0] <= b[0] + 1e-12);
            for (x, y) in a.iter().zip(b) {
                assert!((x - y).abs() <= 0.02 + 1e-12);
            }
        }
    }

    #[test]
    fn a_straight_line_stays_put() {
        let path: Vec<Vec<f64>> = (0..10).map(|k| vec![k as f64 * 0.1; 6]).collect();
        let out = smooth_joint_path(&path, &[(-7.0, 7.0); 6], 0.5).unwrap();
        for (a, b) in out.iter().zip(&path) {
            for (x, y) in a.iter().zip(b) {
                assert!((x - y).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn wrong_dimension_is_an_error() {
        let err = smooth_joint_path(&[vec![0.0; 5]], &[(-1.0, 1.0); 6], 0.1).unwrap_err();
        assert!(
            matches!(
                err,
                SmoothingError::Dimension {
                    expected: 6,
                    got: 5
                }
            ),
            "{err:?}"
        );
    }
}
