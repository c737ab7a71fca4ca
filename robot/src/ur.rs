//! The Universal Robots family: the published DH model and its closed-form inverse kinematics
//! (after Hawkins, "Analytic Inverse Kinematics for the Universal Robots UR-5/UR-10 Arms", 2013;
//! the derivation below is redone for this DH table and checked by the tests).
//!
//! DH convention (standard): A_i = Rz(θ_i) Tz(d_i) Tx(a_i) Rx(α_i) with
//! a = [0, a2, a3, 0, 0, 0], d = [d1, 0, 0, d4, d5, d6], α = [π/2, 0, 0, π/2, −π/2, 0].
//!
//! The URDF's chain differs from the DH model only by constant transforms: `base` (URDF base
//! link → DH frame 0; a 180° turn about z in the ROS-Industrial convention) and `tool` (DH
//! frame 6 → the URDF tip, e.g. the gripper's TCP). [`Robot::with_ur_closed_form`](crate::Robot::with_ur_closed_form)
//! (in `closed_form`) measures both from the URDF and verifies the match before it enables
//! the closed form.
//!
//! This module is the DH model alone: it knows nothing of [`Robot`](crate::Robot), so the
//! model can hold a [`UrClosedForm`] without the two modules depending on each other.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// The six non-zero DH lengths of a UR arm, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UrParams {
    /// The shoulder's height above the base (along z₀).
    pub d1: f64,
    /// Upper arm length (negative in UR's published table).
    pub a2: f64,
    /// Forearm length (negative in UR's published table).
    pub a3: f64,
    /// The wrist 1 offset (along z₃).
    pub d4: f64,
    /// Wrist 1 to wrist 2 (along z₄).
    pub d5: f64,
    /// Wrist 2 to the flange (along z₅).
    pub d6: f64,
}

impl UrParams {
    /// Universal Robots' published UR5e parameters.
    pub const UR5E: UrParams = UrParams {
        d1: 0.1625,
        a2: -0.425,
        a3: -0.3922,
        d4: 0.1333,
        d5: 0.0997,
        d6: 0.0996,
    };
}

/// The closed form bound to one robot: parameters plus the constant URDF ↔ DH transforms.
#[derive(Debug, Clone)]
pub(crate) struct UrClosedForm {
    pub params: UrParams,
    /// URDF base link → DH frame 0.
    pub base: Isometry3<f64>,
    /// DH frame 6 → URDF tip.
    pub tool: Isometry3<f64>,
}

/// One DH link transform, Rz(θ) Tz(d) Tx(a) Rx(α).
fn dh_link(theta: f64, d: f64, a: f64, alpha: f64) -> Isometry3<f64> {
    let (s, c) = theta.sin_cos();
    Isometry3::from_parts(
        Translation3::new(a * c, a * s, d),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), alpha),
    )
}

/// DH frame 0 → DH frame 6.
pub fn dh_fk(p: &UrParams, q: &[f64; 6]) -> Isometry3<f64> {
    dh_link(q[0], p.d1, 0.0, FRAC_PI_2)
        * dh_link(q[1], 0.0, p.a2, 0.0)
        * dh_link(q[2], 0.0, p.a3, 0.0)
        * dh_link(q[3], p.d4, 0.0, FRAC_PI_2)
        * dh_link(q[4], p.d5, 0.0, -FRAC_PI_2)
        * dh_link(q[5], p.d6, 0.0, 0.0)
}

/// The published UR5e DH model expressed as the ROS `base_link` → `tool0` transform, the
/// reference the URDF is tested against.
///
/// Convention difference, handled here: ROS-Industrial's `base_link` is the DH base frame
/// turned 180° about z (x points backwards from the controller's base frame), so this returns
/// Rz(π) · A1 ⋯ A6. `tool0` coincides with DH frame 6 (z out of the flange, same x and y), so
/// nothing is appended at the tool end.
pub fn dh_fk_ur5e(q: &[f64; 6]) -> Isometry3<f64> {
    ros_base_from_dh_base() * dh_fk(&UrParams::UR5E, q)
}

fn ros_base_from_dh_base() -> Isometry3<f64> {
    Isometry3::rotation(Vector3::z() * PI)
}

/// Wraps to (−π, π].
pub(crate) fn wrap(a: f64) -> f64 {
    let w = a.rem_euclid(TAU);
    if w > PI { w - TAU } else { w }
}

/// How far outside [−1, 1] a cosine may fall from rounding and still be clamped; beyond, the
/// branch does not exist.
const COS_SLACK: f64 = 1e-9;

fn acos_clamped(c: f64) -> Option<f64> {
    (c.abs() <= 1.0 + COS_SLACK).then(|| c.clamp(-1.0, 1.0).acos())
}

/// Every solution of the DH model for a frame-6 pose `t06`, angles in (−π, π], duplicates
/// (from singular branches meeting) not removed. `q6_hint` is used for θ6 when the wrist is
/// singular (sin θ5 ≈ 0), where θ6 is free and joints 2–4 absorb it.
pub(crate) fn solve_dh(p: &UrParams, t06: &Isometry3<f64>, q6_hint: f64) -> Vec<[f64; 6]> {
    let mut out = Vec::with_capacity(8);
    let r = t06.rotation.to_rotation_matrix();
    let (x6, y6, z6) = (
        r.matrix().column(0).into_owned(),
        r.matrix().column(1).into_owned(),
        r.matrix().column(2).into_owned(),
    );
    let p6 = t06.translation.vector;

    // θ1: joints 2–4 rotate about n = (s1, −c1, 0). The wrist centre p5 = p6 − d6 z6 lies at
    // exactly d4 along n from the base axis: p5 · n = d4.
    let p5 = p6 - z6 * p.d6;
    let rho = p5.x.hypot(p5.y);
    if rho < 1e-12 {
        return out;
    }
    let Some(shoulder) = acos_clamped(p.d4 / rho) else {
        return out; // wrist centre within d4 of the base axis: out of reach
    };
    let phi = p5.y.atan2(p5.x);
    for th1 in [phi + shoulder + FRAC_PI_2, phi - shoulder + FRAC_PI_2] {
        let (s1, c1) = th1.sin_cos();
        // θ5 and θ6: z5 · n = cos θ5 and, in frame 6, n = (s5 c6, −s5 s6, c5). Reading both
        // sine and cosine off the rotation keeps full precision near the wrist singularity,
        // where acos of the (equivalent) position test p6 · n = d4 + d6 c5 would turn 1e-16 of
        // rounding into 1e-8 of θ5 and a meaningless θ6.
        let c5 = z6.x * s1 - z6.y * c1;
        let nx = x6.x * s1 - x6.y * c1;
        let ny = y6.x * s1 - y6.y * c1;
        let s5_abs = nx.hypot(ny);
        for s5 in [s5_abs, -s5_abs] {
            let th5 = s5.atan2(c5);
            // At the singularity (joints 4 and 6 parallel) θ6 is free: keep the hint.
            let th6 = if s5_abs < 1e-10 {
                q6_hint
            } else {
                (-ny / s5).atan2(nx / s5)
            };
            // Joints 2–4 are a planar 3R arm in frame 1: solve it from T14.
            let t14 = dh_link(th1, p.d1, 0.0, FRAC_PI_2).inverse()
                * t06
                * (dh_link(th5, p.d5, 0.0, -FRAC_PI_2) * dh_link(th6, p.d6, 0.0, 0.0)).inverse();
            let (px, py) = (t14.translation.vector.x, t14.translation.vector.y);
            let c3 = (px * px + py * py - p.a2 * p.a2 - p.a3 * p.a3) / (2.0 * p.a2 * p.a3);
            let Some(elbow) = acos_clamped(c3) else {
                continue;
            };
            let x4 = t14.rotation * Vector3::x();
            let th234 = x4.y.atan2(x4.x);
            for th3 in [elbow, -elbow] {
                let (s3, c3) = th3.sin_cos();
                let th2 = py.atan2(px) - (p.a3 * s3).atan2(p.a2 + p.a3 * c3);
                let th4 = th234 - th2 - th3;
                out.push([th1, th2, th3, th4, th5, th6].map(wrap));
            }
        }
    }
    out
}

/// (position error m, rotation error rad) between two poses.
pub(crate) fn pose_error(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    (
        (a.translation.vector - b.translation.vector).norm(),
        a.rotation.angle_to(&b.rotation),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use trex_geometry::{SeededRng, XorShift64};

    #[test]
    fn wrap_range() {
        for a in [-10.0, -PI, -3.0, 0.0, 3.0, PI, 7.0, 100.0] {
            let w = wrap(a);
            assert!(w > -PI && w <= PI, "{a} → {w}");
            assert!(((a - w) / TAU - ((a - w) / TAU).round()).abs() < 1e-12);
        }
    }

    #[test]
    fn dh_solutions_reproduce_the_pose() {
        let p = UrParams::UR5E;
        let mut rng = XorShift64::new(3);
        for _ in 0..1000 {
            let q: [f64; 6] = std::array::from_fn(|_| rng.uniform(-PI, PI));
            let t = dh_fk(&p, &q);
            // Up to 8: a flipped shoulder can put the wrist beyond the elbow's reach.
            let sols = solve_dh(&p, &t, 0.0);
            assert!(sols.len() <= 8, "q = {q:?}");
            let mut found_original = false;
            for s in &sols {
                let (dp, dr) = pose_error(&dh_fk(&p, s), &t);
                assert!(
                    dp < 1e-9 && dr < 1e-9,
                    "q = {q:?}, solution {s:?}: {dp} m {dr} rad"
                );
                found_original |= s.iter().zip(&q).all(|(a, b)| wrap(a - b).abs() < 1e-6);
            }
            assert!(found_original, "q = {q:?} not among {sols:?}");
        }
    }
}
