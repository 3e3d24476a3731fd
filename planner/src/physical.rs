//! Parameters a cell engineer can reason about (`docs/design.md` §3.3.1): distances and times from
//! which the paper's `gamma`, the GMM covariances, `chi` and the control-point dynamics are
//! derived, and the reverse — the distances and times any configuration implies.
//!
//! Speed (eq. 8). With an effective isotropic deviation `s` (component `sigma_across` and the
//! perception deviation `sigma_obs` together, `s² = sigma_across² + sigma_obs²`), a hand at `d`
//! from the component gives `D_M = d / s` and `alpha_hat = phi(d / s)`. Half speed is at
//! `D_M = gamma`, the full stop (`alpha_hat < alpha_stop_below = q`) at
//! `D_M = gamma − ln((1 − q)/q) / slope`. So from a half-speed distance `d_half` and a stop
//! distance `d_stop`: `s = (d_half − d_stop) slope / ln((1 − q)/q)`, `gamma = d_half / s`.
//!
//! Deformation (eq. 5, 6). A hand at `r` from a control point pushes it with
//! `chi / D_M = chi s_rep / r` (`s_rep² = hand_sigma² + sigma_obs²`); the static deflection of an
//! interior point is that over `k_interior`. So from a deflection `delta` at `r`:
//! `chi = delta r k_interior / s_rep`.
//!
//! Return (eq. 6). A critically damped point released from 10 cm is within 1 mm after
//! `T = 6.64 / omega` (`(1 + omega T) e^(−omega T) = 0.01`). So from a return time `T`:
//! `omega = 6.64 / T`, keeping the paper's masses: `k = m omega²`, `b = 2 m omega`; the end points
//! keep the paper's stiffness ratio to the interior ones.

use serde::{Deserialize, Serialize};

use crate::PlannerError;
use crate::config::PlannerConfig;
use crate::dynamics::MassSpringDamper;

/// `omega T` at which a critically damped point released from 10 cm is within 1 mm.
pub const SETTLE_OMEGA_T: f64 = 6.638_352;

/// The physical description of the planner's behaviour.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PhysicalParams {
    /// Hand-to-path distance (across the path) at which the robot is at half speed (m).
    pub half_speed_m: f64,
    /// Distance at which the robot must be stopped (m).
    pub stop_m: f64,
    /// Static deflection of an interior control point (m)...
    pub deflection_m: f64,
    /// ...for a hand this far from it (m).
    pub deflection_at_m: f64,
    /// Time for a released control point to return within 1 mm from 10 cm (s).
    pub return_time_s: f64,
    /// Perception deviation assumed when deriving (m): the tracker's steady state, ~1 cm.
    pub assumed_obstacle_sigma_m: f64,
    /// GMM deviation along the path over the one across it.
    pub along_over_across: f64,
}

impl PhysicalParams {
    /// The paper preset ([`PlannerConfig::paper`]) in physical terms.
    pub const PAPER: Self = Self {
        half_speed_m: 0.224,
        stop_m: 0.121,
        deflection_m: 0.057,
        deflection_at_m: 0.10,
        return_time_s: 1.1,
        assumed_obstacle_sigma_m: 0.01,
        along_over_across: 1.5,
    };

    /// The shipped defaults (`docs/results.md`): with the avoidance deviations in force
    /// (`docs/design.md` §9) the HMM is a gentle slow-down near the path (half speed 14 cm
    /// beside it, a stop at 3 cm) and the path bends hard (12 cm for a hand at 10 cm, the
    /// repulsion falling as `1/r`), while the stopping rule, the guard and the evasion keep the
    /// separation.
    pub const SHIPPED: Self = Self {
        half_speed_m: 0.14,
        stop_m: 0.03,
        deflection_m: 0.12,
        ..Self::PAPER
    };
}

impl Default for PhysicalParams {
    fn default() -> Self {
        Self::SHIPPED
    }
}

fn bad(field: &str, reason: &str) -> PlannerError {
    PlannerError::Config {
        field: format!("physical.{field}"),
        reason: reason.into(),
    }
}

impl PhysicalParams {
    /// Check the fields.
    pub fn validate(&self) -> Result<(), PlannerError> {
        let pos = |v: f64| v.is_finite() && v > 0.0;
        for (f, v) in [
            ("half_speed_m", self.half_speed_m),
            ("stop_m", self.stop_m),
            ("deflection_m", self.deflection_m),
            ("deflection_at_m", self.deflection_at_m),
            ("return_time_s", self.return_time_s),
            ("along_over_across", self.along_over_across),
        ] {
            if !pos(v) {
                return Err(bad(f, "must be > 0"));
            }
        }
        if !(self.assumed_obstacle_sigma_m.is_finite() && self.assumed_obstacle_sigma_m >= 0.0) {
            return Err(bad("assumed_obstacle_sigma_m", "must be >= 0"));
        }
        if self.stop_m >= self.half_speed_m {
            return Err(bad("stop_m", "must be below half_speed_m"));
        }
        Ok(())
    }

    /// `cfg` with `gamma`, the GMM deviations, `chi` and the dynamics derived from `self`
    /// (its slope, stop threshold, hand extent and masses are kept).
    pub fn apply(&self, cfg: &PlannerConfig) -> Result<PlannerConfig, PlannerError> {
        self.validate()?;
        let mut out = cfg.clone();
        let q = cfg.alpha_stop_below.clamp(1e-6, 0.5);
        let l = ((1.0 - q) / q).ln() / cfg.slope;
        let s = (self.half_speed_m - self.stop_m) / l;
        let so = self.assumed_obstacle_sigma_m;
        if s <= so {
            return Err(bad(
                "stop_m",
                &format!("half_speed_m − stop_m is too small for a perception deviation of {so} m"),
            ));
        }
        out.gamma = self.half_speed_m / s;
        let across = (s * s - so * so).sqrt();
        out.gmm.sigma_across_m = across;
        out.gmm.sigma_along_m = across * self.along_over_across;
        out.gmm.local_covariance = None;
        let omega = SETTLE_OMEGA_T / self.return_time_s;
        let m_int = cfg.interior.m;
        out.interior = MassSpringDamper {
            m: m_int,
            k: m_int * omega * omega,
            b: 2.0 * m_int * omega,
        };
        // Ends keep the paper's stiffness ratio to the interior (and their own mass).
        let p_int = MassSpringDamper::PAPER_INTERIOR;
        let p_end = MassSpringDamper::PAPER_ENDS;
        let k_end = out.interior.k * p_end.k / p_int.k;
        let m_end = cfg.ends.m;
        out.ends = MassSpringDamper {
            m: m_end,
            k: k_end,
            b: 2.0 * (m_end * k_end).sqrt(),
        };
        let s_rep = (cfg.repulsion.hand_sigma_m.powi(2) + so * so)
            .sqrt()
            .max(1e-6);
        out.repulsion.chi = self.deflection_m * self.deflection_at_m * out.interior.k / s_rep;
        out.physical = None;
        out.validate()?;
        Ok(out)
    }
}

/// What a configuration means in metres and seconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Implied {
    /// Effective deviation across the path (m).
    pub sigma_across_eff_m: f64,
    /// Effective deviation along the path (m).
    pub sigma_along_eff_m: f64,
    /// Half speed for a hand beside the path (m).
    pub half_speed_across_m: f64,
    /// Half speed for a hand ahead on the path (m).
    pub half_speed_along_m: f64,
    /// Full stop, beside the path (m).
    pub stop_across_m: f64,
    /// Full stop, ahead on the path (m).
    pub stop_along_m: f64,
    /// Static deflection of an interior point for a hand at 10, 20 and 30 cm (m).
    pub deflection_interior_m: [f64; 3],
    /// Same for an end point (m).
    pub deflection_end_m: [f64; 3],
    /// Beyond this distance the repulsion is zero (m).
    pub repulsion_cutoff_m: f64,
    /// Largest force (N).
    pub max_force_n: f64,
    /// Return within 1 mm from 10 cm, interior point (s).
    pub settle_interior_s: f64,
    /// Same for an end point (s).
    pub settle_end_s: f64,
}

impl Implied {
    /// The distances and times `cfg` implies for a hand known to `obstacle_sigma_m`.
    pub fn of(cfg: &PlannerConfig, obstacle_sigma_m: f64) -> Result<Self, PlannerError> {
        let cfg = cfg.resolved()?;
        let so2 = obstacle_sigma_m * obstacle_sigma_m;
        let local = cfg.gmm.local();
        let across = (local[(1, 1)] + so2).sqrt();
        let along = (local[(0, 0)] + so2).sqrt();
        let q = cfg.alpha_stop_below.clamp(1e-6, 0.5);
        let d_stop = (cfg.gamma - ((1.0 - q) / q).ln() / cfg.slope).max(0.0);
        let s_rep = (cfg.repulsion.hand_sigma_m.powi(2) + so2).sqrt();
        let r = &cfg.repulsion;
        let defl = |k: f64| [0.1, 0.2, 0.3].map(|d| r.magnitude(d / s_rep) / k);
        Ok(Self {
            sigma_across_eff_m: across,
            sigma_along_eff_m: along,
            half_speed_across_m: cfg.gamma * across,
            half_speed_along_m: cfg.gamma * along,
            stop_across_m: d_stop * across,
            stop_along_m: d_stop * along,
            deflection_interior_m: defl(cfg.interior.k),
            deflection_end_m: defl(cfg.ends.k),
            repulsion_cutoff_m: r.d_cut * s_rep,
            max_force_n: r.chi / r.d_min,
            settle_interior_s: cfg.interior.settling_time(0.1, 1e-3),
            settle_end_s: cfg.ends.settling_time(0.1, 1e-3),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derived_parameters_imply_the_requested_distances() {
        let p = PhysicalParams {
            half_speed_m: 0.3,
            stop_m: 0.15,
            deflection_m: 0.04,
            deflection_at_m: 0.2,
            return_time_s: 0.8,
            ..PhysicalParams::default()
        };
        let cfg = p.apply(&PlannerConfig::default()).unwrap();
        let imp = Implied::of(&cfg, p.assumed_obstacle_sigma_m).unwrap();
        assert!((imp.half_speed_across_m - 0.3).abs() < 1e-9, "{imp:?}");
        assert!((imp.stop_across_m - 0.15).abs() < 1e-9);
        assert!((imp.deflection_interior_m[1] - 0.04).abs() < 1e-9);
        assert!(
            (imp.settle_interior_s - 0.8).abs() < 2e-3,
            "{}",
            imp.settle_interior_s
        );
        assert!((cfg.interior.damping_ratio() - 1.0).abs() < 1e-12);
        // And the phi of the derived config really is 0.5 and 0.01 there.
        let s = imp.sigma_across_eff_m;
        assert!((crate::hmm::phi(0.3 / s, cfg.gamma, cfg.slope) - 0.5).abs() < 1e-12);
        assert!(
            (crate::hmm::phi(0.15 / s, cfg.gamma, cfg.slope) - cfg.alpha_stop_below).abs() < 1e-12
        );
    }

    #[test]
    fn the_paper_preset_reads_back() {
        // gamma = 10 with ~2.2 cm across: half speed ~22 cm, stop ~12 cm (`docs/design.md` §3.3.1).
        let imp = Implied::of(&PlannerConfig::paper(), 0.01).unwrap();
        assert!((imp.half_speed_across_m - 0.2236).abs() < 1e-3, "{imp:?}");
        assert!((imp.stop_across_m - 0.1209).abs() < 1e-3);
        assert!((imp.settle_interior_s - 1.107).abs() < 2e-3);
    }

    #[test]
    fn bad_physical_parameters_name_the_field() {
        let p = PhysicalParams {
            stop_m: 0.3,
            ..PhysicalParams::default()
        };
        match p.apply(&PlannerConfig::default()) {
            Err(PlannerError::Config { field, .. }) => assert_eq!(field, "physical.stop_m"),
            other => panic!("{other:?}"),
        }
    }
}
