//! Repulsive force on a displaced control point — paper eq. (5).
//!
//! `F_rep,i = chi_i / D_M(p^(i); mu_obs, Sigma_obs) · n̂`, where `n̂` is the unit vector from the
//! obstacle mean to the displaced control point `p^(i)` and `D_M` the Mahalanobis distance.
//!
//! Deviations, all documented in `docs/planner.md`:
//! * `Sigma_obs` is the perception covariance plus an isotropic *hand extent* `sigma_h² I`
//!   (the paper leaves `Sigma_obs` open; a perfect measurement must not make the hand a point).
//! * Guard: `D_M` is clamped below at `d_min`, so the force is bounded by `chi / d_min`.
//! * Cut-off: beyond `d_cut` the force is exactly zero, so the nominal path is recovered exactly
//!   when the hand is away (see [`crate::dynamics`]).
//! * When `p^(i)` coincides with the obstacle mean the direction is undefined; `+z` (up, away
//!   from a table) is used.
//! * With several obstacle points (the estimate and its predictions) each control point takes
//!   the worst one: the smallest `D_M`, i.e. the largest force.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::stats::mahalanobis_sq;

/// Parameters of the repulsion (eq. 5).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RepulsionConfig {
    /// Gain `chi` (N): the force at `D_M = 1`.
    pub chi: f64,
    /// Lower clamp on `D_M` (dimensionless); the force never exceeds `chi / d_min`.
    pub d_min: f64,
    /// Cut-off on `D_M` (dimensionless): beyond it the force is exactly zero.
    pub d_cut: f64,
    /// Isotropic standard deviation (m) added to the obstacle covariance: the hand's size.
    pub hand_sigma_m: f64,
}

impl Default for RepulsionConfig {
    fn default() -> Self {
        Self {
            chi: 20.0,
            d_min: 0.5,
            d_cut: 6.0,
            hand_sigma_m: 0.05,
        }
    }
}

/// One obstacle point prepared for the repulsion: mean and inverse effective covariance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RepulsionSource {
    /// Obstacle mean (m).
    pub mean: Vector3<f64>,
    /// `(Sigma_obs + sigma_h² I)^-1`.
    pub cov_inv: Matrix3<f64>,
    /// The hand's velocity (m/s): with `across_above` set, a point ahead of a hand moving
    /// faster than it is pushed across the motion ([`crate::avoidance::repulsion_direction`]).
    pub velocity: Vector3<f64>,
}

impl RepulsionConfig {
    /// Magnitude of the force at Mahalanobis distance `d` (with guard and cut-off).
    #[inline]
    pub fn magnitude(&self, d: f64) -> f64 {
        if d > self.d_cut {
            0.0
        } else {
            self.chi / d.max(self.d_min)
        }
    }

    /// Force on the displaced point `x` from the worst of `sources` (zero if there are none),
    /// pointing from the source to `x` (eq. 5), or across the source's motion when it moves
    /// faster than `across_above` (m/s; `None`: always radial, the paper's).
    pub fn force(
        &self,
        x: &Vector3<f64>,
        sources: &[RepulsionSource],
        across_above: Option<f64>,
    ) -> Vector3<f64> {
        let mut best: Option<(f64, &RepulsionSource)> = None;
        for src in sources {
            let d2 = mahalanobis_sq(x, &src.mean, &src.cov_inv);
            if best.is_none_or(|(bd2, _)| d2 < bd2) {
                best = Some((d2, src));
            }
        }
        let Some((d2, src)) = best else {
            return Vector3::zeros();
        };
        if d2 > self.d_cut * self.d_cut {
            return Vector3::zeros();
        }
        let mag = self.magnitude(d2.sqrt());
        if mag == 0.0 {
            return Vector3::zeros();
        }
        let dir = match across_above {
            Some(v) => crate::avoidance::repulsion_direction(x, &src.mean, &src.velocity, v),
            None => {
                let e = x - src.mean;
                let norm = e.norm();
                if norm > 1e-9 { e / norm } else { Vector3::z() }
            }
        };
        dir * mag
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn src(mean: Vector3<f64>, sigma: f64) -> RepulsionSource {
        RepulsionSource {
            mean,
            cov_inv: Matrix3::identity() / (sigma * sigma),
            velocity: Vector3::zeros(),
        }
    }

    #[test]
    fn points_away_with_chi_over_dm() {
        let r = RepulsionConfig::default();
        let f = r.force(
            &Vector3::new(0.1, 0.0, 0.0),
            &[src(Vector3::zeros(), 0.05)],
            None,
        );
        assert!((f - Vector3::new(r.chi / 2.0, 0.0, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn guard_and_cutoff() {
        let r = RepulsionConfig::default();
        assert_eq!(r.magnitude(0.0), r.chi / r.d_min);
        assert_eq!(r.magnitude(r.d_cut + 1e-9), 0.0);
        assert!(r.magnitude(r.d_cut) > 0.0);
        let f = r.force(&Vector3::zeros(), &[src(Vector3::zeros(), 0.05)], None);
        assert_eq!(f, Vector3::z() * (r.chi / r.d_min));
    }

    #[test]
    fn worst_source_wins() {
        let r = RepulsionConfig::default();
        let near = src(Vector3::new(0.0, -0.1, 0.0), 0.05);
        let far = src(Vector3::new(0.2, 0.0, 0.0), 0.05);
        let f = r.force(&Vector3::zeros(), &[far, near], None);
        assert!(f[1] > 0.0 && f[0].abs() < 1e-12);
        assert_eq!(r.force(&Vector3::zeros(), &[], None), Vector3::zeros());
    }
}
