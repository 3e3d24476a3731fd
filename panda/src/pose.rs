//! libfranka's pose layout: a 4×4 homogeneous matrix in column-major order (`O_T_EE`,
//! `O_T_EE_c`), and the checks the robot applies to a commanded one.

use nalgebra::{Isometry3, Matrix3, Matrix4, Rotation3, Translation3, UnitQuaternion};

use crate::errors::PandaError;

/// A 4×4 column-major homogeneous matrix (libfranka's layout) from a pose.
pub fn to_matrix(pose: &Isometry3<f64>) -> [f64; 16] {
    let m: Matrix4<f64> = pose.to_homogeneous();
    let mut out = [0.0; 16];
    out.copy_from_slice(m.as_slice());
    out
}

/// A pose from a 4×4 column-major homogeneous matrix, refusing non-finite entries and frames
/// that are not rigid (libfranka's checks).
pub fn from_matrix(m: &[f64; 16]) -> Result<Isometry3<f64>, PandaError> {
    if m.iter().any(|v| !v.is_finite()) {
        return Err(PandaError::NonFiniteCommand);
    }
    let mat = Matrix4::from_column_slice(m);
    let r: Matrix3<f64> = mat.fixed_view::<3, 3>(0, 0).into_owned();
    let last_row_ok =
        (mat[(3, 0)].abs() + mat[(3, 1)].abs() + mat[(3, 2)].abs() + (mat[(3, 3)] - 1.0).abs())
            < 1e-9;
    let ortho = (r.transpose() * r - Matrix3::identity()).amax() < 1e-6
        && (r.determinant() - 1.0).abs() < 1e-6;
    if !(last_row_ok && ortho) {
        return Err(PandaError::InvalidFrame);
    }
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    Ok(Isometry3::from_parts(
        Translation3::new(mat[(0, 3)], mat[(1, 3)], mat[(2, 3)]),
        rot,
    ))
}
