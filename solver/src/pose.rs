//! Pose parametrisation and interpolation. Search variables are a position and a rotation
//! vector applied to a reference orientation (world-frame), so that the variables are
//! well-scaled and free of Euler-angle singularities near the reference.

use nalgebra::{Isometry3, Matrix4, Translation3, UnitQuaternion, Vector3};

/// The pose `(position, exp(rotvec) · reference)`.
pub fn pose_from_params(x: &[f64], reference: &UnitQuaternion<f64>) -> Isometry3<f64> {
    let rotation = UnitQuaternion::from_scaled_axis(Vector3::new(x[3], x[4], x[5])) * reference;
    Isometry3::from_parts(Translation3::new(x[0], x[1], x[2]), rotation)
}

/// Inverse of `pose_from_params`: the variables of `pose` about `reference`.
pub fn params_from_pose(pose: &Isometry3<f64>, reference: &UnitQuaternion<f64>) -> [f64; 6] {
    let r = (pose.rotation * reference.inverse()).scaled_axis();
    let t = pose.translation.vector;
    [t.x, t.y, t.z, r.x, r.y, r.z]
}

/// Linear in position, slerp in rotation; `t` in [0, 1].
pub fn interpolate(a: &Isometry3<f64>, b: &Isometry3<f64>, t: f64) -> Isometry3<f64> {
    let p = a.translation.vector.lerp(&b.translation.vector, t);
    let r = a
        .rotation
        .try_slerp(&b.rotation, t, 1e-9)
        .unwrap_or(if t < 0.5 { a.rotation } else { b.rotation });
    Isometry3::from_parts(Translation3::from(p), r)
}

/// Rotation angle between two orientations, radians in [0, π].
pub fn rotation_angle(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    a.angle_to(b)
}

/// How many equal steps `a → b` needs so that no step is longer than `max_step` metres or
/// turns more than `max_turn` radians.
pub fn steps_between(
    a: &Isometry3<f64>,
    b: &Isometry3<f64>,
    max_step: f64,
    max_turn: f64,
) -> usize {
    let d = (b.translation.vector - a.translation.vector).norm();
    let r = rotation_angle(&a.rotation, &b.rotation);
    // The small slack keeps an exact multiple from rounding up to one step more.
    (((d / max_step).max(r / max_turn) - 1e-9).ceil() as usize).max(1)
}

/// `a`, the intermediate poses and `b`, spaced by at most `max_step` / `max_turn`.
pub fn densify(
    a: &Isometry3<f64>,
    b: &Isometry3<f64>,
    max_step: f64,
    max_turn: f64,
) -> Vec<Isometry3<f64>> {
    let n = steps_between(a, b, max_step, max_turn);
    // The ends are the given poses exactly, not interpolated ones.
    let mut poses: Vec<Isometry3<f64>> = (0..=n)
        .map(|i| interpolate(a, b, i as f64 / n as f64))
        .collect();
    poses[0] = *a;
    poses[n] = *b;
    poses
}

/// A pose as the 4×4 row-major matrix of the JSON formats.
pub fn to_rows(pose: &Isometry3<f64>) -> [[f64; 4]; 4] {
    let m: Matrix4<f64> = pose.to_homogeneous();
    let mut rows = [[0.0; 4]; 4];
    for (i, row) in rows.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = m[(i, j)];
        }
    }
    rows
}

/// The translation and rotation differences between two poses (metres, radians).
pub fn pose_error(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    (
        (a.translation.vector - b.translation.vector).norm(),
        rotation_angle(&a.rotation, &b.rotation),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn params_round_trip() {
        let reference = UnitQuaternion::from_euler_angles(0.3, -0.2, 1.0);
        let x = [0.4, -0.1, 0.3, 0.2, -0.5, 0.1];
        let pose = pose_from_params(&x, &reference);
        let back = params_from_pose(&pose, &reference);
        for (a, b) in x.iter().zip(&back) {
            assert!((a - b).abs() < 1e-12);
        }
    }

    #[test]
    fn densify_respects_both_step_limits() {
        let a = Isometry3::identity();
        let b = Isometry3::from_parts(
            Translation3::new(0.1, 0.0, 0.0),
            UnitQuaternion::from_euler_angles(0.0, 0.0, 1.0),
        );
        let poses = densify(&a, &b, 0.02, 0.1);
        assert_eq!(poses.len(), 11);
        assert_eq!(poses[0], a);
        let (dp, dr) = pose_error(poses.last().unwrap(), &b);
        assert!(dp < 1e-12 && dr < 1e-9);
        for w in poses.windows(2) {
            let (dp, dr) = pose_error(&w[0], &w[1]);
            assert!(dp <= 0.02 + 1e-12 && dr <= 0.1 + 1e-9);
        }
    }

    #[test]
    fn rows_are_row_major() {
        let pose = Isometry3::translation(1.0, 2.0, 3.0);
        let rows = to_rows(&pose);
        assert_eq!(rows[0], [1.0, 0.0, 0.0, 1.0]);
        assert_eq!(rows[2][3], 3.0);
        assert_eq!(rows[3], [0.0, 0.0, 0.0, 1.0]);
    }
}
