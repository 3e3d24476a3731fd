//! `[planner.avoidance]`: the switch of every rule (A1–A10, [`super`]) and their parameters,
//! each with its unit.

use serde::{Deserialize, Serialize};

use crate::PlannerError;

/// Longest prediction horizon of the evasion's look at the hand's path (s): the tracker's
/// predictions reach 0.3 s, and a straight line beyond 2 s says nothing of a hand.
pub const MAX_HORIZON_S: f64 = 2.0;

/// Parameters of the avoidance rules.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AvoidanceConfig {
    /// Master switch for every rule below (off: the paper's method alone).
    pub enabled: bool,
    /// A1: graded slowing across the HMM states instead of eq. (9)'s worst case.
    pub graded: bool,
    /// A2: eq. (5) and (8) see the hand's covariance capped at `obstacle_sigma_cap_m`.
    pub cov_cap: bool,
    /// A3: the stopping-distance rule for the flange.
    pub stop_rule: bool,
    /// A4: a hand unseen for longer than `unseen_grace_s` is the region it may have reached.
    pub unseen_region: bool,
    /// A5: eq. (5)'s repulsion across a moving hand's motion instead of away from it.
    pub across: bool,
    /// A6: step out of the hand's predicted path. Off by default: with the person's body
    /// measured, stepping aside from the hand's path moved the arm into the person in 8 of 105
    /// runs of the default suite where holding still did not (`docs/design.md` §11).
    pub evade: bool,
    /// A7: bend round a still hand that is off the path.
    pub bypass: bool,
    /// A8: the command never closes in on the hand faster than it could stop before `guard_m`.
    pub guard: bool,
    /// A9: the stopping-distance rule also for the whole arm (its capsules at the measured
    /// joints), so that a hand at the elbow slows the robot as one at the flange does.
    pub arm: bool,
    /// A10: the guard for the whole arm's nearest point.
    pub arm_guard: bool,
    /// A1: a state's `a_{j,j+1}` weighs fully on `alpha_hat` once the robot is within this many
    /// state spacings before its Greville abscissa, and fades in linearly over one spacing
    /// before that (states).
    pub fade_in_states: f64,
    /// A1: ...and fades out over this many spacings once the robot has passed it (states).
    pub fade_out_states: f64,
    /// A3: the robot must be able to stop before the separation falls below this (m).
    pub stop_distance_m: f64,
    /// A3, A6, A8: deceleration assumed for a stop (m/s²; the bridge's, with a margin).
    pub brake_decel_mps2: f64,
    /// A3, A9: from the hand's motion to the robot's reaction: camera, perception, planner,
    /// bridge (s).
    pub reaction_s: f64,
    /// A3: the hand is inflated by this many standard deviations of its (predicted) estimate.
    pub uncertainty_k: f64,
    /// A3: ...of at most this deviation for its predictions (m: their spread is mostly the
    /// motion model's process noise, 13 cm at 0.3 s); the estimate itself keeps its whole
    /// uncertainty.
    pub obstacle_radius_cap_m: f64,
    /// A4: an unseen hand may have moved at this speed since it was last seen (m/s).
    pub unseen_hand_speed_mps: f64,
    /// A4: age of the last measurement the camera's own latency and frame period account for
    /// (s).
    pub unseen_grace_s: f64,
    /// A4: an unseen hand's region grows at `unseen_hand_speed_mps` up to this radius (m).
    pub unseen_reach_m: f64,
    /// A7: a still hand at least this far from the path's line is bypassed (m); nearer, the
    /// hand is on the path and the robot waits for it.
    pub bypass_min_m: f64,
    /// A2: eq. (5) and (8) see the hand's covariance scaled to at most this deviation (m).
    pub obstacle_sigma_cap_m: f64,
    /// A5, A6, A7: a hand slower than this is not moving (m/s): no evasion, radial repulsion.
    pub min_hand_speed_mps: f64,
    /// A6, A7: the commanded point keeps this far from the hand's predicted line (m).
    pub clear_m: f64,
    /// A6: share of the evasion's direction along the hand's motion (away from it), beside the
    /// across part (0: straight across).
    pub retreat_share: f64,
    /// A6: the evasion's step is planned with at least this share of its direction across the
    /// hand's motion (a step along it would have to be long to clear the line).
    pub min_across_share: f64,
    /// A6: the other side of the hand's line is chosen only when it leaves the command this
    /// much further from the line when the hand arrives (m).
    pub side_hysteresis_m: f64,
    /// A6: how far ahead the hand's path is predicted (s, at most [`MAX_HORIZON_S`]).
    pub horizon_s: f64,
    /// A6: the evasion's velocity reaches its desired value within about this time (s).
    pub evade_response_s: f64,
    /// A6, A7: the offset's return to the path, its natural frequency (rad/s).
    pub return_omega: f64,
    /// A6, A7: largest speed of the offset's motion (m/s).
    pub max_speed_mps: f64,
    /// A6, A7: largest acceleration of the offset's motion (m/s²).
    pub max_accel_mps2: f64,
    /// A6, A7: largest offset from the path (m).
    pub max_offset_m: f64,
    /// A6, A7: the offset keeps this far inside the workspace box (m).
    pub box_margin_m: f64,
    /// A6: evasion starts when the hand's predicted line comes within this of the commanded
    /// point (m; below `clear_m`, so a reach that ends short of the robot does not move it), and
    /// ends once the line is beyond `clear_m` or the hand no longer comes closer.
    pub trigger_m: f64,
    /// A8, A10: inside this separation the command never closes in on the hand (m).
    pub guard_m: f64,
    /// A8, A10: the guard looks at the estimate and the predictions up to this horizon (s).
    pub guard_horizon_s: f64,
    /// A9, A10: radius of the hand's sphere for the whole-arm rules (m).
    pub hand_radius_m: f64,
    /// A10: while the person's body (its capsules as the rules see them, with their
    /// uncertainty; not the hand's point alone) is within this gap of the arm, the command holds still (m; released 0.02 m further):
    /// a person touching the robot finds it at rest, not moving away or back.
    pub contact_hold_m: f64,
    /// A3, A9: after the stopping rules have halted the robot (their scale at 0) for a person
    /// still seen, they must allow motion for this long without a break before it moves again
    /// (s; 0: at once). A still person's estimate jitters by a few millimetres and centimetres
    /// per second, which otherwise restarts and halts the robot several times a second.
    pub restart_s: f64,
    /// A9: the arm must be able to stop before the gap between the hand's sphere and its
    /// capsules falls below this (m): the flange rule's `stop_distance_m` less the hand's and
    /// the flange capsule's radii, so both rules agree for a hand at the flange.
    pub arm_stop_gap_m: f64,
    /// A9: the arm's closest point brakes at the flange's deceleration times the ratio of its
    /// path speed to the flange's, that ratio bounded below by this (–)...
    pub arm_decel_ratio_min: f64,
    /// A9: ...and above by this (–).
    pub arm_decel_ratio_max: f64,
    /// A6, A7: an offset returns to the path only once the hand is this far from the command
    /// (m).
    pub hold_m: f64,
}

impl Default for AvoidanceConfig {
    /// The shipped values (`docs/results.md` reports how they were chosen).
    fn default() -> Self {
        Self {
            enabled: true,
            graded: true,
            cov_cap: true,
            stop_rule: true,
            unseen_region: true,
            across: true,
            evade: false,
            bypass: true,
            guard: true,
            arm: true,
            arm_guard: true,
            fade_in_states: 1.0,
            fade_out_states: 0.5,
            stop_distance_m: 0.14,
            brake_decel_mps2: 2.0,
            reaction_s: 0.1,
            uncertainty_k: 1.0,
            obstacle_radius_cap_m: 0.015,
            obstacle_sigma_cap_m: 0.01,
            unseen_hand_speed_mps: 1.6,
            unseen_grace_s: 0.1,
            unseen_reach_m: 0.25,
            bypass_min_m: 0.04,
            min_hand_speed_mps: 0.3,
            clear_m: 0.22,
            retreat_share: 0.5,
            min_across_share: 0.3,
            side_hysteresis_m: 0.01,
            horizon_s: 0.45,
            evade_response_s: 0.02,
            return_omega: 5.0,
            max_speed_mps: 0.6,
            max_accel_mps2: 6.0,
            max_offset_m: 0.25,
            box_margin_m: 0.01,
            trigger_m: 0.18,
            guard_m: 0.14,
            guard_horizon_s: 0.1,
            contact_hold_m: 0.02,
            restart_s: 0.2,
            hand_radius_m: panda::arm::HAND_RADIUS_M,
            arm_stop_gap_m: 0.04,
            arm_decel_ratio_min: 0.05,
            arm_decel_ratio_max: 4.0,
            hold_m: 0.2,
        }
    }
}

/// One rule of the avoidance layer (`docs/planner.md`, "Avoidance").
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rule {
    /// A1: graded slowing across states (replaces eq. 9's worst case).
    Graded,
    /// A2: the capped covariance of eq. (5) and (8).
    CovCap,
    /// A3: the flange's stopping-distance rule.
    StopRule,
    /// A4: an unseen hand as its reachable region.
    UnseenRegion,
    /// A5: repulsion across a moving hand (eq. 5's direction).
    Across,
    /// A6: evasion out of the hand's predicted path.
    Evade,
    /// A7: bypass of a still hand beside the path.
    Bypass,
    /// A8: the flange's guard.
    Guard,
    /// A9: the whole arm's stopping-distance rule.
    Arm,
    /// A10: the whole arm's guard.
    ArmGuard,
}

impl AvoidanceConfig {
    /// Off: the paper's method alone.
    pub fn off() -> Self {
        Self {
            enabled: false,
            ..Self::default()
        }
    }

    /// Whether `rule` is in force: the master switch and its own.
    #[inline]
    pub fn on(&self, rule: Rule) -> bool {
        self.enabled
            && match rule {
                Rule::Graded => self.graded,
                Rule::CovCap => self.cov_cap,
                Rule::StopRule => self.stop_rule,
                Rule::UnseenRegion => self.unseen_region,
                Rule::Across => self.across,
                Rule::Evade => self.evade,
                Rule::Bypass => self.bypass,
                Rule::Guard => self.guard,
                Rule::Arm => self.arm,
                Rule::ArmGuard => self.arm_guard,
            }
    }

    /// Check every field; the error names it (`avoidance.<field>`).
    pub fn validate(&self) -> Result<(), PlannerError> {
        let bad = |f: &str, r: String| PlannerError::Config {
            field: format!("avoidance.{f}"),
            reason: r,
        };
        for (f, v) in [
            ("fade_in_states", self.fade_in_states),
            ("fade_out_states", self.fade_out_states),
            ("stop_distance_m", self.stop_distance_m),
            ("unseen_reach_m", self.unseen_reach_m),
            ("bypass_min_m", self.bypass_min_m),
            ("brake_decel_mps2", self.brake_decel_mps2),
            ("clear_m", self.clear_m),
            ("horizon_s", self.horizon_s),
            ("evade_response_s", self.evade_response_s),
            ("return_omega", self.return_omega),
            ("max_speed_mps", self.max_speed_mps),
            ("max_accel_mps2", self.max_accel_mps2),
            ("max_offset_m", self.max_offset_m),
            ("trigger_m", self.trigger_m),
            ("guard_m", self.guard_m),
            ("hold_m", self.hold_m),
            ("obstacle_radius_cap_m", self.obstacle_radius_cap_m),
            ("obstacle_sigma_cap_m", self.obstacle_sigma_cap_m),
            ("hand_radius_m", self.hand_radius_m),
            ("min_across_share", self.min_across_share),
            ("arm_decel_ratio_min", self.arm_decel_ratio_min),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(f, format!("must be a finite number > 0, got {v}")));
            }
        }
        for (f, v) in [
            ("reaction_s", self.reaction_s),
            ("unseen_hand_speed_mps", self.unseen_hand_speed_mps),
            ("unseen_grace_s", self.unseen_grace_s),
            ("uncertainty_k", self.uncertainty_k),
            ("retreat_share", self.retreat_share),
            ("min_hand_speed_mps", self.min_hand_speed_mps),
            ("arm_stop_gap_m", self.arm_stop_gap_m),
            ("side_hysteresis_m", self.side_hysteresis_m),
            ("box_margin_m", self.box_margin_m),
            ("guard_horizon_s", self.guard_horizon_s),
            ("contact_hold_m", self.contact_hold_m),
            ("restart_s", self.restart_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(f, format!("must be a finite number >= 0, got {v}")));
            }
        }
        if self.restart_s > 10.0 {
            return Err(bad(
                "restart_s",
                format!("must be at most 10 s, got {}", self.restart_s),
            ));
        }
        if self.horizon_s > MAX_HORIZON_S {
            return Err(bad(
                "horizon_s",
                format!("must be at most {MAX_HORIZON_S} s, got {}", self.horizon_s),
            ));
        }
        if self.min_across_share > 1.0 {
            return Err(bad(
                "min_across_share",
                format!("must be at most 1, got {}", self.min_across_share),
            ));
        }
        if !(self.arm_decel_ratio_max.is_finite()
            && self.arm_decel_ratio_max >= self.arm_decel_ratio_min)
        {
            return Err(bad(
                "arm_decel_ratio_max",
                format!(
                    "must be a finite number >= arm_decel_ratio_min, got {}",
                    self.arm_decel_ratio_max
                ),
            ));
        }
        Ok(())
    }
}
