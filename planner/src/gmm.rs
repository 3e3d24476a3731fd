//! Observation model: a Gaussian mixture along the (displaced) path — paper eq. (7).
//!
//! `P(r) = Σ_i W_i N(r; mu_i, Sigma_i)`. Component `i` belongs to control point `i`: its mean is
//! the point of the displaced curve at the Greville abscissa `ξ_i` (where `β_i` peaks), and its
//! covariance is expressed in the local frame of the curve there (tangent, normal, binormal):
//! by default `diag(sigma_along², sigma_across², sigma_across²)`, elongated along the tangent.
//! Weights are uniform. The components move with the control points, so the temporal modulation
//! follows the deformed path.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::bspline::{Basis, BasisAt, ORDER};
use crate::stats::{along_across_covariance, spd_inverse, spd_log_det};

const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// Shape of the GMM components.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GmmConfig {
    /// Standard deviation along the path tangent (m).
    pub sigma_along_m: f64,
    /// Standard deviation across the path (m).
    pub sigma_across_m: f64,
    /// Full covariance (m²) in the local (tangent, normal, binormal) frame; replaces the two
    /// deviations above when given. Must be symmetric positive definite.
    pub local_covariance: Option<[[f64; 3]; 3]>,
}

impl Default for GmmConfig {
    fn default() -> Self {
        Self {
            sigma_along_m: 0.03,
            sigma_across_m: 0.02,
            local_covariance: None,
        }
    }
}

impl GmmConfig {
    /// The covariance in the local frame.
    pub fn local(&self) -> Matrix3<f64> {
        match self.local_covariance {
            Some(m) => Matrix3::from_fn(|r, c| m[r][c]),
            None => Matrix3::from_diagonal(&Vector3::new(
                self.sigma_along_m.powi(2),
                self.sigma_across_m.powi(2),
                self.sigma_across_m.powi(2),
            )),
        }
    }
}

/// One component.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Component {
    /// Mean `mu_i` (m).
    pub mean: Vector3<f64>,
    /// Unit tangent of the path at the mean.
    pub tangent: Vector3<f64>,
    /// Covariance `Sigma_i` (m²) in the base frame.
    pub cov: Matrix3<f64>,
    /// `Sigma_i^-1`.
    pub cov_inv: Matrix3<f64>,
}

/// The mixture along the path.
#[derive(Debug, Clone)]
pub struct PathGmm {
    comps: Vec<Component>,
    greville: Vec<f64>,
    /// Basis functions at every Greville abscissa: constant, so evaluated once.
    basis_at: Vec<BasisAt>,
    /// `(sigma_along, sigma_across)` when the local covariance is diagonal of that form, which
    /// has the closed form of [`along_across_covariance`] (no frame needed).
    along_across: Option<(f64, f64)>,
    local: Matrix3<f64>,
    local_inv: Matrix3<f64>,
    log_norm: f64,
}

/// Right-handed frame whose first axis is `t` (unit): `[t, n, b]` as columns.
fn frame(t: &Vector3<f64>) -> Matrix3<f64> {
    let helper = if t.z.abs() < 0.9 {
        Vector3::z()
    } else {
        Vector3::x()
    };
    let n = helper.cross(t).normalize();
    let b = t.cross(&n);
    Matrix3::from_columns(&[*t, n, b])
}

impl PathGmm {
    /// Components for every control point of `basis`, placed on the curve of `ctrl`.
    /// `None` when the configured covariance is not symmetric positive definite.
    pub fn new(basis: &Basis, ctrl: &[Vector3<f64>], cfg: &GmmConfig) -> Option<Self> {
        let n = basis.len();
        let local = cfg.local();
        let local_inv = spd_inverse(&local)?;
        let log_norm = -0.5 * (spd_log_det(&local)? + 3.0 * LN_2PI);
        let mut gmm = Self {
            comps: vec![
                Component {
                    mean: Vector3::zeros(),
                    tangent: Vector3::x(),
                    cov: Matrix3::identity(),
                    cov_inv: Matrix3::identity(),
                };
                n
            ],
            greville: (0..n).map(|i| basis.greville(i)).collect(),
            basis_at: (0..n)
                .map(|i| basis.eval_basis(basis.greville(i)))
                .collect(),
            along_across: cfg
                .local_covariance
                .is_none()
                .then_some((cfg.sigma_along_m, cfg.sigma_across_m)),
            local,
            local_inv,
            log_norm,
        };
        gmm.update(ctrl);
        Some(gmm)
    }

    /// Move the components onto the curve of `ctrl` (the displaced control points).
    pub fn update(&mut self, ctrl: &[Vector3<f64>]) {
        let mut last_t = Vector3::x();
        for (c, b) in self.comps.iter_mut().zip(&self.basis_at) {
            let (mut p, mut dp) = (Vector3::zeros(), Vector3::zeros());
            for r in 0..ORDER {
                let q = &ctrl[b.first + r];
                p += q * b.values[0][r];
                dp += q * b.values[1][r];
            }
            let norm = dp.norm();
            let t = if norm > 1e-9 { dp / norm } else { last_t };
            last_t = t;
            c.mean = p;
            c.tangent = t;
            match self.along_across {
                Some((a, x)) => {
                    c.cov = along_across_covariance(&t, a, x);
                    c.cov_inv = along_across_covariance(&t, 1.0 / a, 1.0 / x);
                }
                None => {
                    let r = frame(&t);
                    c.cov = r * self.local * r.transpose();
                    c.cov_inv = r * self.local_inv * r.transpose();
                }
            }
        }
    }

    /// The components, in control-point order.
    pub fn components(&self) -> &[Component] {
        &self.comps
    }

    /// Greville abscissae `ξ_i` of the components.
    pub fn greville(&self) -> &[f64] {
        &self.greville
    }

    /// `ln N(r; mu_i, Sigma_i)` for component `i`.
    pub fn log_density(&self, i: usize, r: &Vector3<f64>) -> f64 {
        let c = &self.comps[i];
        let e = r - c.mean;
        self.log_norm - 0.5 * e.dot(&(c.cov_inv * e))
    }

    /// Mixture density `P(r)` with uniform weights (eq. 7).
    pub fn density(&self, r: &Vector3<f64>) -> f64 {
        let w = 1.0 / self.comps.len() as f64;
        (0..self.comps.len())
            .map(|i| w * self.log_density(i, r).exp())
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(n: usize) -> (Basis, Vec<Vector3<f64>>) {
        let b = Basis::clamped_uniform(n).unwrap();
        let ctrl = (0..n)
            .map(|i| Vector3::new(i as f64 * 0.1, 0.0, 0.3))
            .collect();
        (b, ctrl)
    }

    #[test]
    fn components_lie_on_the_curve_at_greville_points() {
        let (b, ctrl) = line(7);
        let g = PathGmm::new(&b, &ctrl, &GmmConfig::default()).unwrap();
        for (i, c) in g.components().iter().enumerate() {
            let on = b.eval(&ctrl, b.greville(i)).p;
            assert!((c.mean - on).norm() < 1e-15);
            assert!((c.tangent - Vector3::x()).norm() < 1e-12);
            // Along the tangent: sigma_along²; across: sigma_across².
            assert!((c.cov[(0, 0)] - 0.03f64.powi(2)).abs() < 1e-15);
            assert!((c.cov[(1, 1)] - 0.02f64.powi(2)).abs() < 1e-15);
        }
    }

    #[test]
    fn closed_form_and_frame_covariances_agree() {
        let b = Basis::clamped_uniform(6).unwrap();
        let ctrl: Vec<_> = (0..6)
            .map(|i| Vector3::new(0.1 * i as f64, 0.05 * (i as f64).sin(), 0.02 * i as f64))
            .collect();
        let fast = PathGmm::new(&b, &ctrl, &GmmConfig::default()).unwrap();
        let full = GmmConfig {
            local_covariance: Some([[9e-4, 0.0, 0.0], [0.0, 4e-4, 0.0], [0.0, 0.0, 4e-4]]),
            ..GmmConfig::default()
        };
        let slow = PathGmm::new(&b, &ctrl, &full).unwrap();
        for (f, s) in fast.components().iter().zip(slow.components()) {
            assert!((f.cov - s.cov).amax() < 1e-15);
            assert!((f.cov_inv - s.cov_inv).amax() < 1e-9);
            assert!((f.cov * f.cov_inv - Matrix3::identity()).amax() < 1e-12);
        }
    }

    #[test]
    fn density_integrates_to_one() {
        let (b, ctrl) = line(5);
        let cfg = GmmConfig {
            sigma_along_m: 0.05,
            sigma_across_m: 0.05,
            local_covariance: None,
        };
        let g = PathGmm::new(&b, &ctrl, &cfg).unwrap();
        // Midpoint rule on a box covering every component by > 6 sigma.
        let (h, mut sum) = (0.02, 0.0);
        for ix in -20..=40 {
            for iy in -20..=20 {
                for iz in -20..=20 {
                    let r = Vector3::new(ix as f64 * h, iy as f64 * h, 0.3 + iz as f64 * h);
                    sum += g.density(&r) * h * h * h;
                }
            }
        }
        assert!((sum - 1.0).abs() < 1e-3, "{sum}");
    }
}
