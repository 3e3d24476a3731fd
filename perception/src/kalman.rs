//! Linear Kalman filter for a 3-D point with a constant-velocity (CV, state `[p, v]`) or
//! constant-acceleration (CA, state `[p, v, a]`) model, continuous white-noise process noise
//! (acceleration for CV, jerk for CA; Bar-Shalom, *Estimation with Applications to Tracking and
//! Navigation*, §6.2–6.3), position measurements, and the Joseph-form update.
//!
//! State layout: `[px, py, pz, vx, vy, vz(, ax, ay, az)]`. One generic filter over the state
//! dimension `D` (6 or 9) on stack matrices.

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

/// Transition matrix `F(dt)` for `D = 6` (CV) or `D = 9` (CA).
pub fn transition<const D: usize>(dt: f64) -> SMatrix<f64, D, D> {
    let mut f = SMatrix::<f64, D, D>::identity();
    let blocks = D / 3;
    for r in 0..blocks {
        for c in (r + 1)..blocks {
            let k = c - r;
            let coef = dt.powi(k as i32) / factorial(k);
            for i in 0..3 {
                f[(3 * r + i, 3 * c + i)] = coef;
            }
        }
    }
    f
}

fn factorial(k: usize) -> f64 {
    (1..=k).product::<usize>() as f64
}

/// Process noise `Q(dt)` for continuous white noise of power spectral density `q` on the
/// highest derivative: CV `q [[dt³/3, dt²/2], [dt²/2, dt]] ⊗ I₃`, CA
/// `q [[dt⁵/20, dt⁴/8, dt³/6], [dt⁴/8, dt³/3, dt²/2], [dt³/6, dt²/2, dt]] ⊗ I₃`.
pub fn process_noise<const D: usize>(dt: f64, q: f64) -> SMatrix<f64, D, D> {
    let blocks = D / 3;
    let mut m = SMatrix::<f64, D, D>::zeros();
    // Entry (r, c) of the per-axis block: dt^(2n-1-r-c) / ((n-1-r)! (n-1-c)! (2n-1-r-c)), n = blocks.
    for r in 0..blocks {
        for c in 0..blocks {
            let (a, b) = (blocks - 1 - r, blocks - 1 - c);
            let p = a + b + 1;
            let v = q * dt.powi(p as i32) / (factorial(a) * factorial(b) * p as f64);
            for i in 0..3 {
                m[(3 * r + i, 3 * c + i)] = v;
            }
        }
    }
    m
}

/// Filter state: mean, covariance and the time they refer to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kf<const D: usize> {
    /// Mean.
    pub x: SVector<f64, D>,
    /// Covariance.
    pub p: SMatrix<f64, D, D>,
    /// Time of the estimate (s).
    pub t: f64,
}

/// Result of a measurement update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Innovation {
    /// Innovation `z − H x⁻`.
    pub nu: Vector3<f64>,
    /// Innovation covariance `S`.
    pub s: Matrix3<f64>,
    /// Normalised innovation squared `νᵀ S⁻¹ ν`.
    pub nis: f64,
}

impl<const D: usize> Kf<D> {
    /// A track started at `z` (covariance `r`) with zero velocity (and acceleration) of standard
    /// deviation `sigma_v` (`sigma_a`).
    pub fn init(t: f64, z: &Vector3<f64>, r: &Matrix3<f64>, sigma_v: f64, sigma_a: f64) -> Self {
        let mut x = SVector::<f64, D>::zeros();
        x.fixed_rows_mut::<3>(0).copy_from(z);
        let mut p = SMatrix::<f64, D, D>::zeros();
        p.fixed_view_mut::<3, 3>(0, 0).copy_from(r);
        for i in 3..6 {
            p[(i, i)] = sigma_v * sigma_v;
        }
        for i in 6..D {
            p[(i, i)] = sigma_a * sigma_a;
        }
        Self { x, p, t }
    }

    /// A track started from two positions `z0` at `t0` and `z1` at `t1 > t0`: position `z1`,
    /// velocity `(z1 − z0) / dt` with covariance `[[R, R/dt], [R/dt, 2R/dt²]]` (two-point
    /// initialisation; Bar-Shalom §5.5), zero acceleration of deviation `sigma_a`.
    pub fn init_two_point(
        t0: f64,
        z0: &Vector3<f64>,
        t1: f64,
        z1: &Vector3<f64>,
        r: &Matrix3<f64>,
        sigma_a: f64,
    ) -> Self {
        let dt = t1 - t0;
        let mut kf = Self::init(t1, z1, r, 0.0, sigma_a);
        kf.x.fixed_rows_mut::<3>(3).copy_from(&((z1 - z0) / dt));
        kf.p.fixed_view_mut::<3, 3>(0, 3).copy_from(&(r / dt));
        kf.p.fixed_view_mut::<3, 3>(3, 0).copy_from(&(r / dt));
        kf.p.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&(r * (2.0 / (dt * dt))));
        kf
    }

    /// Predict to time `t` (no-op for `t ≤ self.t`).
    pub fn predict_to(&mut self, t: f64, q: f64) {
        let dt = t - self.t;
        if dt <= 0.0 {
            return;
        }
        let f = transition::<D>(dt);
        self.x = f * self.x;
        self.p = f * self.p * f.transpose() + process_noise::<D>(dt, q);
        self.t = t;
    }

    /// Innovation of a position measurement at the current time.
    pub fn innovation(&self, z: &Vector3<f64>, r: &Matrix3<f64>) -> Option<Innovation> {
        let nu = z - self.x.fixed_rows::<3>(0);
        let s = self.p.fixed_view::<3, 3>(0, 0) + r;
        let s_inv = s.try_inverse()?;
        Some(Innovation {
            nu,
            s,
            nis: nu.dot(&(s_inv * nu)),
        })
    }

    /// Joseph-form update `P = (I − K H) P (I − K H)ᵀ + K R Kᵀ` with `H = [I₃ 0]`.
    pub fn update(&mut self, z: &Vector3<f64>, r: &Matrix3<f64>) -> Option<Innovation> {
        let inn = self.innovation(z, r)?;
        let s_inv = inn.s.try_inverse()?;
        let pht: SMatrix<f64, D, 3> = self.p.fixed_view::<D, 3>(0, 0).into_owned();
        let k: SMatrix<f64, D, 3> = pht * s_inv;
        self.x += k * inn.nu;
        let mut ikh = SMatrix::<f64, D, D>::identity();
        let mut kh = SMatrix::<f64, D, D>::zeros();
        kh.fixed_view_mut::<D, 3>(0, 0).copy_from(&k);
        ikh -= kh;
        self.p = ikh * self.p * ikh.transpose() + k * r * k.transpose();
        self.p = (self.p + self.p.transpose()) * 0.5;
        Some(inn)
    }

    /// Position mean and covariance predicted `h ≥ 0` seconds ahead of the estimate, without
    /// changing it: only the position rows of `F(h)` are formed.
    pub fn predict_position(&self, h: f64, q: f64) -> (Vector3<f64>, Matrix3<f64>) {
        let f = transition::<D>(h);
        let hf: SMatrix<f64, 3, D> = f.fixed_rows::<3>(0).into_owned();
        let qh = process_noise::<D>(h, q);
        let mean = hf * self.x;
        let cov = hf * self.p * hf.transpose() + qh.fixed_view::<3, 3>(0, 0);
        (mean, cov)
    }

    /// Velocity predicted `h ≥ 0` seconds ahead of the estimate (constant velocity: the
    /// estimate's; constant acceleration: plus `a h`), without changing it.
    pub fn predict_velocity(&self, h: f64) -> Vector3<f64> {
        let f = transition::<D>(h);
        let fv: SMatrix<f64, 3, D> = f.fixed_rows::<3>(3).into_owned();
        fv * self.x
    }

    /// Position.
    pub fn position(&self) -> Vector3<f64> {
        self.x.fixed_rows::<3>(0).into_owned()
    }

    /// Velocity.
    pub fn velocity(&self) -> Vector3<f64> {
        self.x.fixed_rows::<3>(3).into_owned()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transition_and_noise_blocks() {
        let f = transition::<9>(0.1);
        assert_eq!(f[(0, 3)], 0.1);
        assert!((f[(0, 6)] - 0.005).abs() < 1e-15);
        assert_eq!(f[(3, 6)], 0.1);
        let q = process_noise::<6>(0.1, 2.0);
        assert!((q[(0, 0)] - 2.0 * 1e-3 / 3.0).abs() < 1e-15);
        assert!((q[(0, 3)] - 2.0 * 0.01 / 2.0).abs() < 1e-15);
        assert!((q[(3, 3)] - 0.2).abs() < 1e-15);
        let q = process_noise::<9>(0.1, 1.0);
        assert!((q[(0, 0)] - 1e-5 / 20.0).abs() < 1e-18);
        assert!((q[(0, 6)] - 1e-3 / 6.0).abs() < 1e-15);
        assert!((q[(6, 6)] - 0.1).abs() < 1e-15);
    }

    #[test]
    fn predict_position_equals_full_prediction() {
        let mut kf = Kf::<9>::init(
            0.0,
            &Vector3::new(0.1, 0.2, 0.3),
            &(Matrix3::identity() * 1e-4),
            1.0,
            5.0,
        );
        kf.x[4] = 0.7;
        kf.x[7] = -2.0;
        let (m, c) = kf.predict_position(0.2, 50.0);
        let v = kf.predict_velocity(0.2);
        kf.predict_to(0.2, 50.0);
        assert!((m - kf.position()).amax() < 1e-15);
        assert!((v - kf.velocity()).amax() < 1e-15);
        assert!((v.y - (0.7 - 2.0 * 0.2)).abs() < 1e-12, "{v}");
        assert!((c - kf.p.fixed_view::<3, 3>(0, 0)).amax() < 1e-15);
    }
}
