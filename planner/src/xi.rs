//! The blend knob `xi ∈ [0, 1]` — paper eq. (10a), (10b).
//!
//! * eq. (10a): for `xi < 0.5` every control point's `(m, b, k)` is divided by `2 xi`
//!   (stiffer as `xi → 0`), bounded by `max_stiffness_scale`; at `xi = 0` the points are rigid.
//!   For `xi ≥ 0.5` the defaults hold.
//! * eq. (10b): for `xi ≤ 0.5`, `alpha = alpha_hat`; for `xi > 0.5`,
//!   `alpha = (2 alpha_hat − 1)(1 − xi) + xi`, so that `xi = 1` gives `alpha ≡ 1`.
//!
//! `xi = 0`: time scaling only; `xi = 1`: path deformation only; `xi = 0.5`: both.

/// The one check of the knob's range: a finite number in `[0, 1]` (the error names `xi`).
pub fn check(xi: f64) -> Result<f64, crate::PlannerError> {
    if xi.is_finite() && (0.0..=1.0).contains(&xi) {
        Ok(xi)
    } else {
        Err(crate::PlannerError::Config {
            field: "xi".into(),
            reason: format!("must be a finite number in [0, 1], got {xi}"),
        })
    }
}

/// How much of the deformation `xi` leaves, `min(1, 2 xi)` (0 at `xi = 0`): eq. (10a)'s
/// stiffening as a fraction, the one definition of the `2 xi` split. The avoidance layer scales
/// its deformation-like rules (evasion, bypass, guards) by it.
pub fn deformation_share(xi: f64) -> f64 {
    if xi <= 0.0 { 0.0 } else { (2.0 * xi).min(1.0) }
}

/// Factor applied to `(m, b, k)` by eq. (10a), `1 / deformation_share` bounded by `max_scale`;
/// `None` means rigid (`xi = 0`).
pub fn stiffness_scale(xi: f64, max_scale: f64) -> Option<f64> {
    match deformation_share(xi) {
        0.0 => None,
        share => Some((1.0 / share).min(max_scale)),
    }
}

/// `alpha` from `alpha_hat` by eq. (10b), clamped to `[0, 1]`.
pub fn blend_alpha(alpha_hat: f64, xi: f64) -> f64 {
    let a = if xi <= 0.5 {
        alpha_hat
    } else {
        (2.0 * alpha_hat - 1.0) * (1.0 - xi) + xi
    };
    a.clamp(0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eq_10a() {
        assert_eq!(stiffness_scale(0.0, 100.0), None);
        assert_eq!(stiffness_scale(0.25, 100.0), Some(2.0));
        assert_eq!(stiffness_scale(0.001, 100.0), Some(100.0));
        assert_eq!(stiffness_scale(0.5, 100.0), Some(1.0));
        assert_eq!(stiffness_scale(0.9, 100.0), Some(1.0));
    }

    #[test]
    fn eq_10b() {
        for i in 0..=10 {
            let ah = i as f64 / 10.0;
            assert_eq!(blend_alpha(ah, 0.0), ah);
            assert_eq!(blend_alpha(ah, 0.5), ah);
            assert!((blend_alpha(ah, 1.0) - 1.0).abs() < 1e-15);
            // Continuous at xi = 0.5 and never below alpha_hat above it.
            assert!((blend_alpha(ah, 0.5 + 1e-12) - ah).abs() < 1e-9);
            assert!(blend_alpha(ah, 0.75) >= ah - 1e-15);
        }
    }
}
