//! Gaussian helpers: Mahalanobis distance (used by eq. 5 and eq. 8), symmetric positive-definite
//! inversion and the 3-D normal density of the GMM (eq. 7). All on fixed-size nalgebra types.

use nalgebra::{Matrix3, Vector3};

/// Inverse of a symmetric positive-definite 3×3 matrix by Cholesky; `None` when the matrix is
/// not positive definite or not finite.
pub fn spd_inverse(m: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    if !m.iter().all(|v| v.is_finite()) {
        return None;
    }
    let sym = (m + m.transpose()) * 0.5;
    if (sym - m).abs().max() > 1e-9 * (1.0 + m.abs().max()) {
        return None;
    }
    let chol = sym.cholesky()?;
    let inv = chol.inverse();
    inv.iter().all(|v| v.is_finite()).then_some(inv)
}

/// `ln det` of a symmetric positive-definite matrix (for the normal density); `None` if not SPD.
pub fn spd_log_det(m: &Matrix3<f64>) -> Option<f64> {
    let chol = m.cholesky()?;
    let l = chol.l_dirty();
    Some(2.0 * (l[(0, 0)].ln() + l[(1, 1)].ln() + l[(2, 2)].ln()))
}

/// `D_M(x; mu, Sigma) = sqrt((x - mu)^T Sigma^-1 (x - mu))`, given `Sigma^-1`.
#[inline]
pub fn mahalanobis(x: &Vector3<f64>, mu: &Vector3<f64>, sigma_inv: &Matrix3<f64>) -> f64 {
    mahalanobis_sq(x, mu, sigma_inv).sqrt()
}

/// `D_M²`, given `Sigma^-1` (compare squared distances, take one square root at the end).
#[inline]
pub fn mahalanobis_sq(x: &Vector3<f64>, mu: &Vector3<f64>, sigma_inv: &Matrix3<f64>) -> f64 {
    let e = x - mu;
    e.dot(&(sigma_inv * e)).max(0.0)
}

/// Squared Mahalanobis distance `eᵀ M⁻¹ e` for a symmetric positive-definite `M`, by an
/// unrolled `L D Lᵀ` factorisation (no inverse, no square root): the inner loop of eq. (8).
/// Returns `0` for a degenerate `M` (never the case for a sum of SPD matrices).
#[inline]
pub fn mahalanobis_sq_spd(e: &Vector3<f64>, m: &Matrix3<f64>) -> f64 {
    let d1 = m[(0, 0)];
    let l10 = m[(1, 0)] / d1;
    let l20 = m[(2, 0)] / d1;
    let d2 = m[(1, 1)] - l10 * l10 * d1;
    let l21 = (m[(2, 1)] - l20 * l10 * d1) / d2;
    let d3 = m[(2, 2)] - l20 * l20 * d1 - l21 * l21 * d2;
    let z0 = e[0];
    let z1 = e[1] - l10 * z0;
    let z2 = e[2] - l20 * z0 - l21 * z1;
    let q = z0 * z0 / d1 + z1 * z1 / d2 + z2 * z2 / d3;
    if q.is_finite() { q.max(0.0) } else { 0.0 }
}

/// True when `m` is symmetric positive semi-definite (within `1e-12` m²): the `L D Lᵀ`
/// pivots of `m + 1e-12 I` are all positive. Cheap enough for every obstacle of every step.
pub fn is_spd_semi(m: &Matrix3<f64>) -> bool {
    let tol = 1e-12;
    if (m - m.transpose()).amax() > tol * (1.0 + m.amax()) {
        return false;
    }
    let m = m + Matrix3::identity() * tol;
    let d1 = m[(0, 0)];
    if d1.is_nan() || d1 <= 0.0 {
        return false;
    }
    let l10 = m[(1, 0)] / d1;
    let l20 = m[(2, 0)] / d1;
    let d2 = m[(1, 1)] - l10 * l10 * d1;
    if d2.is_nan() || d2 <= 0.0 {
        return false;
    }
    let l21 = (m[(2, 1)] - l20 * l10 * d1) / d2;
    let d3 = m[(2, 2)] - l20 * l20 * d1 - l21 * l21 * d2;
    d3 > 0.0
}

/// Covariance elongated along a unit direction `t`: `sigma_across² I + (sigma_along² -
/// sigma_across²) t tᵀ`. Standard deviation `sigma_along` along `t`, `sigma_across` across it.
#[inline]
pub fn along_across_covariance(
    t: &Vector3<f64>,
    sigma_along: f64,
    sigma_across: f64,
) -> Matrix3<f64> {
    let (a2, c2) = (sigma_along * sigma_along, sigma_across * sigma_across);
    Matrix3::identity() * c2 + (t * t.transpose()) * (a2 - c2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_of_spd_is_inverse() {
        let m = Matrix3::new(4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0);
        let inv = spd_inverse(&m).unwrap();
        assert!((m * inv - Matrix3::identity()).abs().max() < 1e-12);
    }

    #[test]
    fn non_spd_is_refused() {
        let indefinite = Matrix3::new(1.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        assert!(spd_inverse(&indefinite).is_none());
        let asym = Matrix3::new(1.0, 0.5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        assert!(spd_inverse(&asym).is_none());
        let mut nan = Matrix3::identity();
        nan[(1, 1)] = f64::NAN;
        assert!(spd_inverse(&nan).is_none());
    }

    #[test]
    fn semi_definite_check() {
        assert!(is_spd_semi(&Matrix3::zeros()));
        assert!(is_spd_semi(&Matrix3::from_diagonal(&Vector3::new(
            1e-4, 0.0, 1e-4
        ))));
        assert!(!is_spd_semi(&Matrix3::from_diagonal(&Vector3::new(
            1e-4, -1e-6, 1e-4
        ))));
        let indefinite = Matrix3::new(1.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        assert!(!is_spd_semi(&indefinite));
    }

    #[test]
    fn mahalanobis_of_isotropic_is_scaled_euclid() {
        let inv = spd_inverse(&(Matrix3::identity() * 0.04)).unwrap();
        let d = mahalanobis(&Vector3::new(0.3, 0.4, 0.0), &Vector3::zeros(), &inv);
        assert!((d - 2.5).abs() < 1e-12);
    }

    #[test]
    fn ldl_mahalanobis_matches_inverse() {
        let m = Matrix3::new(4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0) * 1e-3;
        let e = Vector3::new(0.03, -0.07, 0.11);
        let inv = spd_inverse(&m).unwrap();
        let want = e.dot(&(inv * e));
        assert!((mahalanobis_sq_spd(&e, &m) - want).abs() < 1e-12 * want);
    }

    #[test]
    fn elongated_covariance_has_the_stated_deviations() {
        let t = Vector3::new(1.0, 1.0, 0.0).normalize();
        let c = along_across_covariance(&t, 0.1, 0.02);
        assert!(((t.transpose() * c * t)[0] - 0.01).abs() < 1e-15);
        let n = Vector3::new(1.0, -1.0, 0.0).normalize();
        assert!(((n.transpose() * c * n)[0] - 0.0004).abs() < 1e-15);
    }
}
