//! Derivative-free minimisation for costs that are cheap (microseconds), low-dimensional and
//! only piecewise smooth (`max(0, c)` hinges, IK branch switches): Nelder–Mead with the
//! dimension-adaptive coefficients of Gao & Han (2012) and restarts from the best vertex;
//! Levenberg–Marquardt with finite differences for sums of squares; and a small
//! deterministic random generator for the global phase.

/// A minimiser's answer.
#[derive(Clone, Debug, PartialEq)]
pub struct Minimum {
    /// The best point found.
    pub x: Vec<f64>,
    /// The cost there.
    pub f: f64,
    /// Cost evaluations spent.
    pub evaluations: usize,
}

/// Nelder–Mead's options: budget, tolerances, restarts and an early-stop target.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NelderMead {
    /// Hard budget of cost evaluations, restarts included.
    pub max_evaluations: usize,
    /// Converged when the spread of the simplex's values is below this…
    pub f_tolerance: f64,
    /// …and its largest edge from the best vertex is below this (in the variables' units).
    pub x_tolerance: f64,
    /// Fresh simplices built about the best point after convergence: NM can stall on a
    /// collapsed simplex, and a restart costs only n+1 evaluations when it was a true minimum.
    pub restarts: usize,
    /// Stop as soon as a value at or below this is seen.
    pub target: f64,
}

impl Default for NelderMead {
    fn default() -> Self {
        NelderMead {
            max_evaluations: 1000,
            f_tolerance: 1e-9,
            x_tolerance: 1e-6,
            restarts: 2,
            target: f64::NEG_INFINITY,
        }
    }
}

impl NelderMead {
    /// Minimises `f` from `x0` with an initial simplex of axis steps `step` (one per variable).
    /// A cost that errs stops the search and the error is returned.
    pub fn minimise<E>(
        &self,
        f: &mut impl FnMut(&[f64]) -> Result<f64, E>,
        x0: &[f64],
        step: &[f64],
    ) -> Result<Minimum, E> {
        let n = x0.len();
        let mut evaluations = 0usize;
        let mut best = Minimum {
            x: x0.to_vec(),
            f: f(x0)?,
            evaluations: 0,
        };
        evaluations += 1;
        if n == 0 {
            best.evaluations = evaluations;
            return Ok(best);
        }
        let nf = n as f64;
        let (alpha, beta, gamma, delta) = if n >= 2 {
            (1.0, 1.0 + 2.0 / nf, 0.75 - 1.0 / (2.0 * nf), 1.0 - 1.0 / nf)
        } else {
            (1.0, 2.0, 0.5, 0.5)
        };
        let mut scale = 1.0;
        for _restart in 0..=self.restarts {
            if evaluations >= self.max_evaluations || best.f <= self.target {
                break;
            }
            let start_f = best.f;
            // Simplex: the best point and one step along each axis.
            let mut simplex: Vec<(Vec<f64>, f64)> = Vec::with_capacity(n + 1);
            simplex.push((best.x.clone(), best.f));
            for i in 0..n {
                if evaluations >= self.max_evaluations {
                    break;
                }
                let mut x = best.x.clone();
                x[i] += step[i] * scale;
                let fx = f(&x)?;
                evaluations += 1;
                simplex.push((x, fx));
            }
            if simplex.len() < n + 1 {
                break;
            }
            let mut centroid = vec![0.0; n];
            let mut trial = vec![0.0; n];
            loop {
                simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
                if simplex[0].1 <= self.target || evaluations >= self.max_evaluations {
                    break;
                }
                if self.converged(&simplex) {
                    break;
                }
                centroid.iter_mut().for_each(|c| *c = 0.0);
                for (x, _) in &simplex[..n] {
                    for (c, xi) in centroid.iter_mut().zip(x) {
                        *c += xi / nf;
                    }
                }
                let worst = simplex[n].1;
                let second_worst = simplex[n - 1].1;
                let bestf = simplex[0].1;
                let point = |t: f64, trial: &mut Vec<f64>, simplex: &[(Vec<f64>, f64)]| {
                    for i in 0..n {
                        trial[i] = centroid[i] + t * (simplex[n].0[i] - centroid[i]);
                    }
                };
                point(-alpha, &mut trial, &simplex);
                let fr = f(&trial)?;
                evaluations += 1;
                if fr < bestf {
                    let reflected = trial.clone();
                    point(-alpha * beta, &mut trial, &simplex);
                    let fe = f(&trial)?;
                    evaluations += 1;
                    simplex[n] = if fe < fr {
                        (trial.clone(), fe)
                    } else {
                        (reflected, fr)
                    };
                    continue;
                }
                if fr < second_worst {
                    simplex[n] = (trial.clone(), fr);
                    continue;
                }
                // Contract outside if the reflection helped a little, inside otherwise.
                let (t, reference) = if fr < worst {
                    (-alpha * gamma, fr)
                } else {
                    (gamma, worst)
                };
                point(t, &mut trial, &simplex);
                let fc = f(&trial)?;
                evaluations += 1;
                if fc < reference {
                    simplex[n] = (trial.clone(), fc);
                    continue;
                }
                // Shrink towards the best vertex.
                let (head, tail) = simplex.split_at_mut(1);
                for (x, fx) in tail.iter_mut() {
                    for (xi, bi) in x.iter_mut().zip(&head[0].0) {
                        *xi = bi + delta * (*xi - bi);
                    }
                    *fx = f(x)?;
                    evaluations += 1;
                }
            }
            simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
            if simplex[0].1 < best.f {
                best.x = simplex[0].0.clone();
                best.f = simplex[0].1;
            }
            // A restart that found nothing better means a true minimum: stop. Otherwise the
            // next simplex is smaller, matching how far the search has come.
            if best.f >= start_f - self.f_tolerance && _restart > 0 {
                break;
            }
            scale *= 0.25;
        }
        best.evaluations = evaluations;
        Ok(best)
    }

    fn converged(&self, simplex: &[(Vec<f64>, f64)]) -> bool {
        let n = simplex.len() - 1;
        let spread = simplex[n].1 - simplex[0].1;
        // A NaN spread (infinite values on the simplex) counts as not converged.
        if spread.is_nan() || (spread.is_finite() && spread.abs() > self.f_tolerance) {
            return false;
        }
        let size = simplex[1..]
            .iter()
            .map(|(x, _)| {
                x.iter()
                    .zip(&simplex[0].0)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max)
            })
            .fold(0.0, f64::max);
        size <= self.x_tolerance
    }
}

/// Levenberg–Marquardt on a residual vector with forward-difference Jacobians: the local
/// phase for costs that are sums of squares. Constraint costs of the usual kinds (distances,
/// angles) are cones, on which a Gauss–Newton step lands exactly, so a handful of iterations
/// (each n + 1 evaluations) reaches what Nelder–Mead approaches in hundreds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LevenbergMarquardt {
    /// Hard budget of residual evaluations (each Jacobian costs n of them).
    pub max_evaluations: usize,
    /// Stop when an accepted step changes no variable by more than this.
    pub x_tolerance: f64,
    /// Stop when an accepted step lowers the cost by less than this fraction.
    pub f_tolerance: f64,
    /// Forward-difference step per variable.
    pub difference_step: f64,
}

impl Default for LevenbergMarquardt {
    fn default() -> Self {
        LevenbergMarquardt {
            max_evaluations: 400,
            x_tolerance: 1e-9,
            f_tolerance: 1e-10,
            difference_step: 1e-7,
        }
    }
}

impl LevenbergMarquardt {
    /// Minimises ‖r(x)‖² from `x0`; `residuals` fills its output vector (same length every
    /// call). The answer's `f` is ‖r‖² at `x`.
    pub fn minimise<E>(
        &self,
        residuals: &mut impl FnMut(&[f64], &mut Vec<f64>) -> Result<(), E>,
        x0: &[f64],
    ) -> Result<Minimum, E> {
        use nalgebra::{DMatrix, DVector};
        let n = x0.len();
        let mut x = x0.to_vec();
        let mut r = Vec::new();
        residuals(&x, &mut r)?;
        let mut evaluations = 1;
        let mut cost: f64 = r.iter().map(|v| v * v).sum();
        let m = r.len();
        let mut lambda = 1e-6;
        let mut trial = vec![0.0; n];
        let mut r_trial = Vec::with_capacity(m);
        let mut jac = DMatrix::<f64>::zeros(m, n);
        'outer: while evaluations + n < self.max_evaluations && cost.is_finite() {
            for j in 0..n {
                trial.copy_from_slice(&x);
                let h = self.difference_step * x[j].abs().max(1.0);
                trial[j] += h;
                residuals(&trial, &mut r_trial)?;
                evaluations += 1;
                for i in 0..m {
                    jac[(i, j)] = (r_trial[i] - r[i]) / h;
                }
            }
            let rv = DVector::from_column_slice(&r);
            let g = jac.tr_mul(&rv);
            let a = jac.tr_mul(&jac);
            // Levenberg's damping λ·s·I (s the largest curvature), not Marquardt's λ·diag(A):
            // with it a step onto a cone's tangent plane is the shortest one, which for a
            // cone (a distance or angle constraint) lands on its apex.
            let scale = (0..n).map(|k| a[(k, k)]).fold(1e-12, f64::max);
            loop {
                if evaluations >= self.max_evaluations {
                    break 'outer;
                }
                let mut damped = a.clone();
                for k in 0..n {
                    damped[(k, k)] += lambda * scale;
                }
                let Some(step) = damped.cholesky().map(|c| c.solve(&(-&g))) else {
                    lambda *= 10.0;
                    if lambda > 1e12 {
                        break 'outer;
                    }
                    continue;
                };
                for k in 0..n {
                    trial[k] = x[k] + step[k];
                }
                residuals(&trial, &mut r_trial)?;
                evaluations += 1;
                let new_cost: f64 = r_trial.iter().map(|v| v * v).sum();
                if new_cost < cost {
                    let gain = (cost - new_cost) / cost.max(1e-300);
                    let largest = step.iter().fold(0.0f64, |acc, v| acc.max(v.abs()));
                    x.copy_from_slice(&trial);
                    std::mem::swap(&mut r, &mut r_trial);
                    cost = new_cost;
                    lambda = (lambda / 3.0).max(1e-9);
                    if largest < self.x_tolerance || gain < self.f_tolerance {
                        break 'outer;
                    }
                    break;
                }
                lambda *= 4.0;
                if lambda > 1e12 {
                    break 'outer;
                }
            }
        }
        Ok(Minimum {
            x,
            f: cost,
            evaluations,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::convert::Infallible;

    fn rosenbrock(x: &[f64]) -> Result<f64, Infallible> {
        Ok(x.windows(2)
            .map(|w| 100.0 * (w[1] - w[0] * w[0]).powi(2) + (1.0 - w[0]).powi(2))
            .sum())
    }

    #[test]
    fn finds_the_rosenbrock_minimum_in_four_dimensions() {
        let nm = NelderMead {
            max_evaluations: 5000,
            ..Default::default()
        };
        let m = nm
            .minimise(&mut rosenbrock, &[-1.2, 1.0, -1.2, 1.0], &[0.5; 4])
            .unwrap();
        assert!(m.f < 1e-8, "{m:?}");
        assert!(m.evaluations <= 5000);
    }

    #[test]
    fn handles_kinks_like_constraint_hinges() {
        // 200·|x − p| + a small pull elsewhere: the minimum sits exactly on the kink at p.
        let p = [0.3, -0.2, 0.5];
        let mut f = |x: &[f64]| -> Result<f64, Infallible> {
            let d: f64 = x
                .iter()
                .zip(&p)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                .sqrt();
            Ok(200.0 * d + x.iter().map(|v| v * v).sum::<f64>())
        };
        let m = NelderMead::default()
            .minimise(&mut f, &[0.0; 3], &[0.1; 3])
            .unwrap();
        let d: f64 =
            m.x.iter()
                .zip(&p)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                .sqrt();
        assert!(d < 1e-5, "{m:?}");
    }

    #[test]
    fn levenberg_marquardt_lands_on_cones_and_valleys() {
        // A cone (a distance constraint) plus a small quadratic pull: the minimum is within
        // (pull/weight)² of the cone's tip.
        let p = [0.3, -0.2, 0.5, 0.1, 0.0, -0.4];
        let mut r = |x: &[f64], out: &mut Vec<f64>| -> Result<(), Infallible> {
            out.clear();
            let d = x
                .iter()
                .zip(&p)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                .sqrt();
            out.push(200.0 * d);
            out.extend(x.iter().map(|v| v * 1.0));
            Ok(())
        };
        let m = LevenbergMarquardt::default()
            .minimise(&mut r, &[0.0; 6])
            .unwrap();
        let d =
            m.x.iter()
                .zip(&p)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                .sqrt();
        assert!(d < 1e-4, "{m:?}");
        assert!(m.evaluations < 150, "{m:?}");
        let mut rosen = |x: &[f64], out: &mut Vec<f64>| -> Result<(), Infallible> {
            out.clear();
            out.push(10.0 * (x[1] - x[0] * x[0]));
            out.push(1.0 - x[0]);
            Ok(())
        };
        let m = LevenbergMarquardt::default()
            .minimise(&mut rosen, &[-1.2, 1.0])
            .unwrap();
        assert!(
            (m.x[0] - 1.0).abs() < 1e-6 && (m.x[1] - 1.0).abs() < 1e-6,
            "{m:?}"
        );
    }

    #[test]
    fn errors_stop_the_search() {
        let mut calls = 0;
        let mut f = |_: &[f64]| -> Result<f64, &'static str> {
            calls += 1;
            if calls > 3 { Err("boom") } else { Ok(1.0) }
        };
        assert_eq!(
            NelderMead::default().minimise(&mut f, &[0.0, 0.0], &[1.0, 1.0]),
            Err("boom")
        );
        assert_eq!(calls, 4);
    }
}
