//! Rigid transforms between their two forms: [`Isometry3<f64>`] in code, a row-major 4×4
//! matrix (`[f64; 16]`, or four rows of four numbers in JSON) at the plugin ABI and in files.
//!
//! A matrix read from outside is checked ([`check_rigid`]) before it becomes an isometry,
//! and its rotation is projected onto the nearest exact rotation, so that rounding in a file
//! cannot skew what is computed from it.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion};

/// How far `RᵀR` may be from the identity for a matrix to count as a rotation: generous
/// enough for a hand-written camera.json with four decimals, tight enough to refuse a scaled
/// or sheared matrix.
pub const ORTHONORMAL_TOLERANCE: f64 = 1e-3;

/// Why a row-major 4×4 matrix is not a rigid transform.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum RigidError {
    /// An entry is NaN or infinite.
    #[error("matrix has non-finite entries")]
    NonFinite,
    /// The last row is not exactly `[0, 0, 0, 1]`.
    #[error("matrix's last row is not [0, 0, 0, 1]")]
    LastRow,
    /// The upper-left 3×3 block is not orthonormal within [`ORTHONORMAL_TOLERANCE`].
    #[error("matrix's rotation is not orthonormal")]
    NotOrthonormal,
    /// The upper-left 3×3 block is orthonormal but mirrors (determinant −1).
    #[error("matrix's rotation is a reflection (determinant -1)")]
    Reflection,
}

/// Checks that the row-major 4×4 `m` is a rigid transform: finite, last row `[0, 0, 0, 1]`,
/// an orthonormal rotation block (within [`ORTHONORMAL_TOLERANCE`]) that is not a reflection.
pub fn check_rigid(m: &[f64; 16]) -> Result<(), RigidError> {
    if !m.iter().all(|v| v.is_finite()) {
        return Err(RigidError::NonFinite);
    }
    if (m[12], m[13], m[14], m[15]) != (0.0, 0.0, 0.0, 1.0) {
        return Err(RigidError::LastRow);
    }
    let r = rotation_block(m);
    let off_orthonormal = (r.transpose() * r - Matrix3::identity()).abs().max();
    if off_orthonormal > ORTHONORMAL_TOLERANCE {
        return Err(RigidError::NotOrthonormal);
    }
    if r.determinant() < 0.0 {
        return Err(RigidError::Reflection);
    }
    Ok(())
}

/// The checked row-major 4×4 `m` as an isometry, its rotation projected onto the nearest
/// exact rotation.
pub fn isometry_from_row_major(m: &[f64; 16]) -> Result<Isometry3<f64>, RigidError> {
    check_rigid(m)?;
    let rotation = Rotation3::from_matrix(&rotation_block(m));
    Ok(Isometry3::from_parts(
        Translation3::new(m[3], m[7], m[11]),
        UnitQuaternion::from_rotation_matrix(&rotation),
    ))
}

/// [`isometry_from_row_major`] for four rows of four numbers, the JSON form.
pub fn isometry_from_rows(rows: &[[f64; 4]; 4]) -> Result<Isometry3<f64>, RigidError> {
    isometry_from_row_major(rows.as_flattened().try_into().expect("4×4 is 16"))
}

/// The row-major 4×4 matrix of `pose`, the plugin ABI's form.
pub fn row_major(pose: &Isometry3<f64>) -> [f64; 16] {
    let m = pose.to_homogeneous();
    std::array::from_fn(|i| m[(i / 4, i % 4)])
}

/// The four rows of `pose`'s 4×4 matrix, the JSON files' form.
pub fn rows(pose: &Isometry3<f64>) -> [[f64; 4]; 4] {
    let m = pose.to_homogeneous();
    std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)]))
}

fn rotation_block(m: &[f64; 16]) -> Matrix3<f64> {
    Matrix3::new(m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10])
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point3, Vector3};

    /// 90° about z, then a shift: exact in a matrix, and a rotation far from the identity.
    const SHIFT_AND_TURN: [f64; 16] = [
        0.0, -1.0, 0.0, 1.0, 1.0, 0.0, 0.0, 2.0, 0.0, 0.0, 1.0, 3.0, 0.0, 0.0, 0.0, 1.0,
    ];

    fn some_pose() -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(0.3, -0.2, 0.8),
            UnitQuaternion::from_euler_angles(0.3, -1.1, 2.5),
        )
    }

    #[test]
    fn a_matrix_becomes_the_isometry_it_describes() {
        let iso = isometry_from_row_major(&SHIFT_AND_TURN).expect("rigid");
        let p = iso * Point3::new(1.0, 0.0, 0.0);
        assert!((p - Point3::new(1.0, 3.0, 3.0)).norm() < 1e-15, "{p}");
        let rows_form = [
            [0.0, -1.0, 0.0, 1.0],
            [1.0, 0.0, 0.0, 2.0],
            [0.0, 0.0, 1.0, 3.0],
            [0.0, 0.0, 0.0, 1.0],
        ];
        assert_eq!(isometry_from_rows(&rows_form), Ok(iso));
    }

    #[test]
    fn isometry_to_matrix_and_back_is_the_same_pose() {
        let pose = some_pose();
        let m = row_major(&pose);
        assert_eq!(m[12..], [0.0, 0.0, 0.0, 1.0]);
        assert_eq!(rows(&pose).as_flattened(), m);
        let back = isometry_from_row_major(&m).expect("rigid");
        let off = (back.to_homogeneous() - pose.to_homogeneous()).abs().max();
        assert!(off < 1e-15, "{off}");
    }

    #[test]
    fn a_slightly_skewed_rotation_is_projected_onto_the_nearest_rotation() {
        let mut m = row_major(&some_pose());
        m[0] += 5e-4;
        let iso = isometry_from_row_major(&m).expect("within tolerance");
        let r = iso.rotation.to_rotation_matrix().into_inner();
        let exact = (r.transpose() * r - Matrix3::identity()).abs().max();
        assert!(exact < 1e-14, "{exact}");
        assert!((r[(0, 0)] - m[0]).abs() < 5e-4);
        assert_eq!(iso.translation.vector, Vector3::new(0.3, -0.2, 0.8));
    }

    #[test]
    fn non_rigid_matrices_are_refused_saying_why() {
        let mut nan = SHIFT_AND_TURN;
        nan[5] = f64::NAN;
        let mut last_row = SHIFT_AND_TURN;
        last_row[14] = 0.1;
        let mut scaled = SHIFT_AND_TURN;
        scaled[1] = -1.1;
        let mut mirrored = SHIFT_AND_TURN;
        mirrored[10] = -1.0;
        for (m, want, text) in [
            (nan, RigidError::NonFinite, "matrix has non-finite entries"),
            (
                last_row,
                RigidError::LastRow,
                "matrix's last row is not [0, 0, 0, 1]",
            ),
            (
                scaled,
                RigidError::NotOrthonormal,
                "matrix's rotation is not orthonormal",
            ),
            (
                mirrored,
                RigidError::Reflection,
                "matrix's rotation is a reflection (determinant -1)",
            ),
        ] {
            assert_eq!(isometry_from_row_major(&m), Err(want));
            assert_eq!(want.to_string(), text);
        }
    }

    /// The ABI keeps its own check of plugins' poses (it cannot depend on nalgebra); the two
    /// must agree on what is rigid and why not.
    #[test]
    fn the_check_agrees_with_the_abi_check() {
        let mut cases = vec![
            SHIFT_AND_TURN,
            row_major(&some_pose()),
            trex_plugin_api::IDENTITY,
        ];
        for (i, delta) in [
            (0, 2e-3),
            (0, 5e-4),
            (14, 1e-9),
            (3, f64::INFINITY),
            (10, -2.0),
        ] {
            let mut m = row_major(&some_pose());
            m[i] += delta;
            cases.push(m);
        }
        for m in cases {
            let ours = check_rigid(&m).err().map(|e| e.to_string());
            let abi =
                trex_plugin_api::rigid_transform_problem(&m).map(|p| p.replace("pose", "matrix"));
            assert_eq!(ours, abi, "{m:?}");
        }
    }
}
