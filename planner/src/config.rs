//! Planner configuration: serde with `deny_unknown_fields`, the paper's defaults, validation
//! that names the offending field.
//!
//! | field | unit | default | meaning |
//! |---|---|---|---|
//! | `xi` | – | 0.5 | blend knob, eq. (10a)/(10b) |
//! | `gamma` | – | 10 | sigmoid shift, eq. (8): half speed at `D_M = gamma` |
//! | `slope` | – | 1 | sigmoid slope, eq. (8) |
//! | `lookahead_states` | states | 1 | extra states ahead of the robot's whose `a_{i,i+1}` bound `alpha` |
//! | `max_stiffness_scale` | – | 1000 | upper bound on the `1/(2 xi)` factor of eq. (10a) |
//! | `ends`, `interior` | kg, N s/m, N/m | 20/310/1200, 5/60/180 | control-point dynamics, eq. (6) |
//! | `repulsion` | N, –, –, m | chi 20, d_min 0.5, d_cut 6, hand 0.05 | eq. (5) |
//! | `gmm` | m | along 0.03, across 0.02 | components of eq. (7) |
//! | `state_source` | – | phase | robot's HMM state from its phase or by forward filtering |
//! | `filter_advance_prob` | – | 0.05 | progress probability per step of the forward filter |
//! | `alpha_stop_below` | – | 0.01 | `alpha_hat` below this is a full stop (`alpha_hat = 0`) |
//! | `alpha_fall_per_s`, `alpha_rise_per_s` | 1/s | 50, 2 | rate limits on `alpha` |
//! | `max_obstacle_points` | – | 32 | capacity for obstacle points per step (the hand's and its predictions, and the body's capsules) |
//!
//! The table lists the paper preset ([`PlannerConfig::paper`]). The shipped
//! [`PlannerConfig::default`] derives `gamma`, the GMM deviations, `chi` and the dynamics from
//! [`PhysicalParams::SHIPPED`] (half speed 32 cm and full stop 12 cm beside the path, 3 cm
//! deflection for a hand at 10 cm, return in 1.1 s). `hrc params` prints what any
//! configuration implies.

use serde::{Deserialize, Serialize};

use crate::PlannerError;
use crate::avoidance::AvoidanceConfig;
use crate::dynamics::MassSpringDamper;
use crate::gmm::GmmConfig;
use crate::physical::PhysicalParams;
use crate::repulsion::RepulsionConfig;
use crate::stats::spd_inverse;

/// Where the robot's HMM state comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum StateSource {
    /// The nearest Greville abscissa to the commanded phase.
    #[default]
    Phase,
    /// Forward filtering of the measured EE position in the HMM.
    Filter,
}

/// All planner parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerConfig {
    /// Blend knob `xi ∈ [0, 1]`.
    pub xi: f64,
    /// Sigmoid shift `gamma` of eq. (8).
    pub gamma: f64,
    /// Sigmoid slope of eq. (8) (the paper's is 1).
    pub slope: f64,
    /// Extra states ahead of the robot's state that bound `alpha`.
    pub lookahead_states: usize,
    /// Upper bound on the stiffening factor `1/(2 xi)` of eq. (10a).
    pub max_stiffness_scale: f64,
    /// Dynamics of the first and last control points.
    pub ends: MassSpringDamper,
    /// Dynamics of the interior control points.
    pub interior: MassSpringDamper,
    /// Repulsion, eq. (5).
    pub repulsion: RepulsionConfig,
    /// GMM components, eq. (7).
    pub gmm: GmmConfig,
    /// Source of the robot's HMM state.
    pub state_source: StateSource,
    /// Probability per step that the robot's motion model advances one state (filter only).
    pub filter_advance_prob: f64,
    /// `alpha_hat` below this becomes exactly 0: the sigmoid never reaches zero, and a robot
    /// creeping at 0.3 % speed towards a hand is not stopped.
    pub alpha_stop_below: f64,
    /// How fast `alpha` may fall (1/s). Large: stop quickly.
    pub alpha_fall_per_s: f64,
    /// How fast `alpha` may rise (1/s). Small: resume gently.
    pub alpha_rise_per_s: f64,
    /// How many obstacle points one step accepts.
    pub max_obstacle_points: usize,
    /// Physical description; when present it replaces `gamma`, the GMM deviations, `chi` and
    /// the dynamics (see [`crate::physical`]).
    pub physical: Option<PhysicalParams>,
    /// The avoidance deviations (`docs/design.md` §9); off in the paper preset.
    pub avoidance: AvoidanceConfig,
}

impl Default for PlannerConfig {
    /// The shipped defaults: the paper's configuration with `gamma`, the GMM deviations, `chi`
    /// and the dynamics derived from [`PhysicalParams::SHIPPED`] (chosen by `hrc tune` on half
    /// of the default suite, reported on the other half; `docs/results.md`).
    fn default() -> Self {
        let mut c = PhysicalParams::SHIPPED
            .apply(&Self::paper())
            .expect("the shipped physical preset is valid");
        c.avoidance = AvoidanceConfig::default();
        c
    }
}

impl PlannerConfig {
    /// The paper's values (N = 7 from the task, gamma = 10, xi = 0.5, the paper's dynamics) with
    /// our choices for what it leaves open (GMM deviations 3 cm / 2 cm, chi = 20 N).
    pub fn paper() -> Self {
        Self {
            xi: 0.5,
            gamma: 10.0,
            slope: 1.0,
            lookahead_states: 1,
            max_stiffness_scale: 1000.0,
            ends: MassSpringDamper::PAPER_ENDS,
            interior: MassSpringDamper::PAPER_INTERIOR,
            repulsion: RepulsionConfig::default(),
            gmm: GmmConfig::default(),
            state_source: StateSource::Phase,
            filter_advance_prob: 0.05,
            alpha_stop_below: 0.01,
            alpha_fall_per_s: 50.0,
            alpha_rise_per_s: 2.0,
            max_obstacle_points: 32,
            physical: None,
            avoidance: AvoidanceConfig::off(),
        }
    }
}

fn bad(field: &str, reason: impl Into<String>) -> PlannerError {
    PlannerError::Config {
        field: field.to_string(),
        reason: reason.into(),
    }
}

fn finite(field: &str, v: f64) -> Result<f64, PlannerError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(bad(field, format!("must be a finite number, got {v}")))
    }
}

fn positive(field: &str, v: f64) -> Result<f64, PlannerError> {
    if finite(field, v)? > 0.0 {
        Ok(v)
    } else {
        Err(bad(field, format!("must be > 0, got {v}")))
    }
}

fn check_msd(prefix: &str, p: &MassSpringDamper) -> Result<(), PlannerError> {
    positive(&format!("{prefix}.m"), p.m)?;
    positive(&format!("{prefix}.b"), p.b)?;
    positive(&format!("{prefix}.k"), p.k)?;
    Ok(())
}

impl PlannerConfig {
    /// The configuration in force: `physical` (if given) applied to the raw parameters.
    pub fn resolved(&self) -> Result<PlannerConfig, PlannerError> {
        match &self.physical {
            Some(p) => p.apply(self),
            None => Ok(self.clone()),
        }
    }

    /// Check every field; the error names the first one that is wrong.
    pub fn validate(&self) -> Result<(), PlannerError> {
        if let Some(p) = &self.physical {
            p.validate()?;
        }
        crate::xi::check(self.xi)?;
        positive("gamma", self.gamma)?; // the Mahalanobis distance of half speed, eq. (8)
        positive("slope", self.slope)?;
        if finite("max_stiffness_scale", self.max_stiffness_scale)? < 1.0 {
            return Err(bad("max_stiffness_scale", "must be >= 1"));
        }
        check_msd("ends", &self.ends)?;
        check_msd("interior", &self.interior)?;
        let r = &self.repulsion;
        if finite("repulsion.chi", r.chi)? < 0.0 {
            return Err(bad("repulsion.chi", "must be >= 0"));
        }
        positive("repulsion.d_min", r.d_min)?;
        if positive("repulsion.d_cut", r.d_cut)? < r.d_min {
            return Err(bad("repulsion.d_cut", "must be >= repulsion.d_min"));
        }
        if finite("repulsion.hand_sigma_m", r.hand_sigma_m)? < 0.0 {
            return Err(bad("repulsion.hand_sigma_m", "must be >= 0"));
        }
        match &self.gmm.local_covariance {
            Some(m) => {
                if m.iter().flatten().any(|v| !v.is_finite()) {
                    return Err(bad("gmm.local_covariance", "must hold finite numbers"));
                }
                let mat = nalgebra::Matrix3::from_fn(|r, c| m[r][c]);
                if spd_inverse(&mat).is_none() {
                    return Err(bad(
                        "gmm.local_covariance",
                        "must be symmetric positive definite",
                    ));
                }
            }
            None => {
                positive("gmm.sigma_along_m", self.gmm.sigma_along_m)?;
                positive("gmm.sigma_across_m", self.gmm.sigma_across_m)?;
            }
        }
        let p = finite("filter_advance_prob", self.filter_advance_prob)?;
        if !(0.0..=1.0).contains(&p) {
            return Err(bad("filter_advance_prob", "must be in [0, 1]"));
        }
        let stop = finite("alpha_stop_below", self.alpha_stop_below)?;
        if !(0.0..1.0).contains(&stop) {
            return Err(bad("alpha_stop_below", "must be in [0, 1)"));
        }
        positive("alpha_fall_per_s", self.alpha_fall_per_s)?;
        positive("alpha_rise_per_s", self.alpha_rise_per_s)?;
        if self.max_obstacle_points == 0 {
            return Err(bad("max_obstacle_points", "must be >= 1"));
        }
        self.avoidance.validate()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field_of(c: &PlannerConfig) -> String {
        match c.validate() {
            Err(PlannerError::Config { field, .. }) => field,
            other => panic!("expected a config error, got {other:?}"),
        }
    }

    #[test]
    fn the_paper_preset_and_the_shipped_defaults_are_valid() {
        let c = PlannerConfig::paper();
        c.validate().unwrap();
        assert_eq!((c.xi, c.gamma), (0.5, 10.0));
        assert_eq!(c.ends, MassSpringDamper::PAPER_ENDS);
        assert_eq!(c.interior, MassSpringDamper::PAPER_INTERIOR);
        let d = PlannerConfig::default();
        d.validate().unwrap();
        assert_eq!(d.xi, 0.5);
        assert!(d.physical.is_none(), "raw values in force, derived once");
    }

    #[test]
    fn each_bad_field_is_named() {
        let d = PlannerConfig::default;
        assert_eq!(field_of(&PlannerConfig { xi: 1.5, ..d() }), "xi");
        assert_eq!(
            field_of(&PlannerConfig {
                xi: f64::NAN,
                ..d()
            }),
            "xi"
        );
        assert_eq!(
            field_of(&PlannerConfig {
                gamma: f64::INFINITY,
                ..d()
            }),
            "gamma"
        );
        let mut c = d();
        c.interior.k = 0.0;
        assert_eq!(field_of(&c), "interior.k");
        let mut c = d();
        c.ends.m = -1.0;
        assert_eq!(field_of(&c), "ends.m");
        let mut c = d();
        c.gmm.local_covariance = Some([[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
        assert_eq!(field_of(&c), "gmm.local_covariance");
        let mut c = d();
        c.repulsion.d_cut = 0.1;
        assert_eq!(field_of(&c), "repulsion.d_cut");
    }

    #[test]
    fn unknown_fields_are_refused() {
        let e = toml::from_str::<PlannerConfig>("xi = 0.3\ngama = 10.0\n").unwrap_err();
        assert!(e.to_string().contains("gama"), "{e}");
        let c: PlannerConfig =
            toml::from_str("xi = 0.3\n[interior]\nm = 5\nb = 60\nk = 180\n").unwrap();
        assert_eq!(c.xi, 0.3);
    }
}
