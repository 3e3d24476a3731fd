//! Avoidance that works (`docs/design.md` §9): documented deviations from the paper, all
//! switched by [`AvoidanceConfig::enabled`] (the paper preset has them off, so the paper's
//! method alone stays measurable).
//!
//! 1. **Graded slowing across states** ([`graded_speed_scale`], replaces eq. (9)'s worst case
//!    over a window of states): each state's `a_{j,j+1}` bounds `alpha_hat` with a weight that
//!    grows continuously as the robot's progress approaches the state's Greville abscissa and
//!    fades once it has passed, so `alpha_hat` stays continuous when the HMM state changes.
//! 2. **A stop from a stopping-distance argument** ([`separation_scale`]): from the hand's
//!    current and predicted positions (the tracker's multistep predictions, inflated by their
//!    uncertainty) and the robot's commanded motion, the speed *towards the hand* is limited to
//!    the one from which the robot, reacting after `reaction_s` and braking at
//!    `brake_decel_mps2`, stops before the separation falls below `stop_distance_m`
//!    (the speed-and-separation rule, with the hand's predicted motion instead of a worst-case
//!    speed). Motion across the hand is not slowed; a full stop comes only when the hand is
//!    predicted inside the stop distance within the robot's stopping time.
//! 3. **Repulsion across the hand's motion** ([`repulsion_direction`], eq. (5)'s direction): a
//!    control point ahead of a moving hand is pushed across the hand's velocity, out of its
//!    way, instead of along it.
//! 4. **Evasion** ([`Evasion`]): when the hand's predicted path comes through where the robot
//!    is (within `trigger_m`), the commanded point steps out of it — across the hand's motion, to `clear_m` from its
//!    line, inside the workspace — as fast as its speed and acceleration bounds (within the
//!    bridge's) allow, also at `alpha = 0`; it returns to the path, critically damped, once the
//!    hand's path no longer comes through (the guard keeps the return off a hand that stopped
//!    nearby).
//! 5. **Guard** ([`guard`]): inside `guard_m` of the hand (estimate and near predictions) the
//!    command never closes in on it: the component of its motion towards the hand is removed.
//!    ISO/TS 15066 accepts a hand moving into a robot at rest, never the robot closing in.
//!
//! With `xi` the new reactions follow the paper's split: the stop rule and the guard's hold are
//! time scaling (blended by eq. 10b like `alpha_hat`), the evasion is deformation (scaled by
//! `min(1, 2 xi)` like eq. 10a's stiffening, none at `xi = 0`).

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::PlannerError;

/// Parameters of the avoidance deviations.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AvoidanceConfig {
    /// Switch for everything below (off: the paper's method alone).
    pub enabled: bool,
    /// A state's `a_{j,j+1}` weighs fully on `alpha_hat` once the robot is within this many
    /// state spacings before its Greville abscissa, and fades in linearly over one spacing
    /// before that.
    pub fade_in_states: f64,
    /// ...and fades out over this many spacings once the robot has passed it.
    pub fade_out_states: f64,
    /// The robot must be able to stop before the separation falls below this (m).
    pub stop_distance_m: f64,
    /// Deceleration assumed for the stop (m/s²; the bridge's, with a margin).
    pub brake_decel_mps2: f64,
    /// From the hand's motion to the robot's reaction: camera, perception, planner, bridge (s).
    pub reaction_s: f64,
    /// The hand is inflated by this many standard deviations of its (predicted) estimate.
    pub uncertainty_k: f64,
    /// ...of at most this deviation for its predictions (m: their spread is mostly the motion
    /// model's process noise, 13 cm at 0.3 s); the estimate itself keeps its whole uncertainty,
    /// so an unseen (coasting) hand is treated as the region it may be in.
    pub obstacle_radius_cap_m: f64,
    /// An unseen hand (its last measurement older than `unseen_grace_s`) may have moved at
    /// this speed since (m/s): its region grows at it.
    pub unseen_hand_speed_mps: f64,
    /// Age of the last measurement the camera's own latency and frame period account for (s).
    pub unseen_grace_s: f64,
    /// An unseen hand's region grows at `unseen_hand_speed_mps` up to this radius (m).
    pub unseen_reach_m: f64,
    /// Bend round a still hand that is off the path (deviation 4b).
    pub bypass: bool,
    /// ...at least this far from the path's line (m); nearer, the hand is on the path and the
    /// robot waits for it.
    pub bypass_min_m: f64,
    /// Eq. (5) and (8) see the hand's covariance scaled to at most this deviation (m).
    pub obstacle_sigma_cap_m: f64,
    /// A hand slower than this is not moving (m/s): no evasion, radial repulsion.
    pub min_hand_speed_mps: f64,
    /// Step out of the hand's predicted path.
    pub evade: bool,
    /// Evasion keeps the commanded point this far from the hand's predicted line (m).
    pub clear_m: f64,
    /// Share of the evasion's direction along the hand's motion (away from it), beside the
    /// across part (0: straight across).
    pub retreat_share: f64,
    /// How far ahead the hand's path is predicted for evasion (s).
    pub horizon_s: f64,
    /// Natural frequency of the return to the path (rad/s).
    pub return_omega: f64,
    /// Largest speed of the evasion's motion (m/s).
    pub max_speed_mps: f64,
    /// Largest acceleration of the evasion's motion (m/s²).
    pub max_accel_mps2: f64,
    /// Largest evasion offset from the path (m).
    pub max_offset_m: f64,
    /// Evasion starts when the hand's predicted line comes within this of the commanded point
    /// (m; below `clear_m`, so a reach that ends short of the robot does not move it), and ends
    /// once the line is beyond `clear_m` or the hand no longer comes closer.
    pub trigger_m: f64,
    /// Inside this separation the command never closes in on the hand (m).
    pub guard_m: f64,
    /// Deviation 5: the stopping-distance rule also for the whole arm (its capsules at the
    /// measured joints), so that a hand at the elbow slows the robot as one at the flange does.
    pub arm: bool,
    /// Radius of the hand's sphere for the whole-arm rule (m).
    pub hand_radius_m: f64,
    /// The arm must be able to stop before the gap between the hand's sphere and its capsules
    /// falls below this (m): the flange rule's `stop_distance_m` less the hand's and the
    /// flange capsule's radii, so both rules agree for a hand at the flange.
    pub arm_stop_gap_m: f64,
    /// An offset returns to the path only once the hand is this far from the command (m).
    pub hold_m: f64,
    /// The commanded point stays inside this box (m): the bridge's workspace.
    pub workspace_min: [f64; 3],
    /// Upper corner of the box (m).
    pub workspace_max: [f64; 3],
}

impl Default for AvoidanceConfig {
    /// The shipped values (`docs/results.md` reports how they were chosen).
    fn default() -> Self {
        Self {
            enabled: true,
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
            bypass: true,
            bypass_min_m: 0.04,
            min_hand_speed_mps: 0.3,
            evade: true,
            clear_m: 0.22,
            retreat_share: 0.5,
            horizon_s: 0.45,
            return_omega: 5.0,
            max_speed_mps: 0.6,
            max_accel_mps2: 6.0,
            max_offset_m: 0.25,
            trigger_m: 0.18,
            guard_m: 0.14,
            arm: true,
            hand_radius_m: panda::arm::HAND_RADIUS_M,
            arm_stop_gap_m: 0.04,
            hold_m: 0.2,
            workspace_min: [0.30, -0.36, 0.18],
            workspace_max: [0.60, 0.36, 0.50],
        }
    }
}

impl AvoidanceConfig {
    /// Off: the paper's method alone.
    pub fn off() -> Self {
        Self {
            enabled: false,
            ..Self::default()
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
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(f, format!("must be a finite number >= 0, got {v}")));
            }
        }
        if self.horizon_s > 2.0 {
            return Err(bad(
                "horizon_s",
                format!("must be at most 2 s, got {}", self.horizon_s),
            ));
        }
        let ok = (0..3).all(|i| {
            self.workspace_min[i].is_finite()
                && self.workspace_max[i].is_finite()
                && self.workspace_min[i] < self.workspace_max[i]
        });
        if !ok {
            return Err(bad(
                "workspace_min",
                "must be finite and below workspace_max on every axis".into(),
            ));
        }
        Ok(())
    }

    /// How far from `x` along the unit `dir` before leaving the box shrunk by `margin` (0 when
    /// `x` is already outside it in that direction).
    fn room_along(&self, x: &Vector3<f64>, dir: &Vector3<f64>, margin: f64) -> f64 {
        let mut t = f64::INFINITY;
        for i in 0..3 {
            let (lo, hi) = (
                self.workspace_min[i] + margin,
                self.workspace_max[i] - margin,
            );
            if dir[i] > 1e-12 {
                t = t.min((hi - x[i]) / dir[i]);
            } else if dir[i] < -1e-12 {
                t = t.min((lo - x[i]) / dir[i]);
            }
        }
        t.max(0.0)
    }
}

/// The hand as the avoidance sees one obstacle point: where it is predicted, how uncertain,
/// how fast, and how far ahead.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandPoint {
    /// Predicted mean (m).
    pub mean: Vector3<f64>,
    /// Radius of its uncertainty (m): `uncertainty_k` standard deviations.
    pub radius: f64,
    /// Predicted velocity (m/s).
    pub velocity: Vector3<f64>,
    /// Horizon of the prediction (s; 0 for the estimate itself).
    pub horizon_s: f64,
}

impl HandPoint {
    /// From a mean, covariance, velocity and horizon, inflated by `k` standard deviations
    /// (the largest diagonal deviation: cheap, and the largest for an axis-aligned ellipsoid).
    pub fn new(
        mean: Vector3<f64>,
        cov: &Matrix3<f64>,
        velocity: Vector3<f64>,
        horizon_s: f64,
        k: f64,
    ) -> Self {
        let var = cov[(0, 0)].max(cov[(1, 1)]).max(cov[(2, 2)]).max(0.0);
        Self {
            mean,
            radius: k * var.sqrt(),
            velocity,
            horizon_s,
        }
    }
}

/// Deviation 1, eq. (9): `alpha_hat = min_j (1 − r_j (1 − a_j))` over the states in travel
/// order, `r_j ∈ [0, 1]` the relevance of state `j` at the robot's progress `u`: 1 within
/// `fade_in` spacings before its Greville abscissa `grev[j]`, fading in linearly over one more
/// spacing before that, and out over `fade_out` spacings after it. Continuous in `u` and in
/// every `a_j`.
pub fn graded_speed_scale(
    advance: &[f64],
    grev: &[f64],
    u: f64,
    fade_in: f64,
    fade_out: f64,
) -> f64 {
    let n = advance.len().min(grev.len());
    if n == 0 {
        return 1.0;
    }
    let spacing = 1.0 / (n.max(2) - 1) as f64;
    let mut alpha = 1.0f64;
    for j in 0..n {
        let ahead = grev[j] - u;
        let r = if ahead >= 0.0 {
            (fade_in + 1.0 - ahead / spacing).clamp(0.0, 1.0)
        } else {
            (1.0 + ahead / (fade_out * spacing)).clamp(0.0, 1.0)
        };
        alpha = alpha.min(1.0 - r * (1.0 - advance[j].clamp(0.0, 1.0)));
    }
    alpha
}

/// The speed from which a robot reacting after `t_r` and braking at `a` stops within `d`:
/// `sqrt((a t_r)² + 2 a d) − a t_r` (0 for `d ≤ 0`).
pub fn stopping_speed(d: f64, a: f64, t_r: f64) -> f64 {
    if d <= 0.0 {
        0.0
    } else {
        ((a * t_r).powi(2) + 2.0 * a * d).sqrt() - a * t_r
    }
}

/// Deviation 2: the largest `alpha` for which the robot, at `x` moving at `v_now` now and at
/// `alpha · v_path` along its path, can stop before any hand point comes within
/// `stop_distance_m`. For each point predicted no further ahead than the robot's stopping time
/// at full speed (`reaction_s + |v_path| / brake_decel_mps2`), and for the prediction
/// interpolated at that time, the robot's position is
/// extrapolated to the point's horizon and its speed towards the point is limited by
/// [`stopping_speed`] of the separation left beyond the stop distance: continuous in the
/// separation, and a full stop exactly when a point is predicted inside the stop distance
/// within the stopping time while the path leads towards it. Motion across or away from the
/// hand is not slowed.
pub fn separation_scale(
    hand: &[HandPoint],
    x: &Vector3<f64>,
    v_now: &Vector3<f64>,
    v_path: &Vector3<f64>,
    cfg: &AvoidanceConfig,
) -> f64 {
    let a = cfg.brake_decel_mps2;
    let t_stop = cfg.reaction_s + v_path.norm() / a;
    over_stopping_time(hand, t_stop, |p| {
        let e = p.mean - (x + v_now * p.horizon_s);
        let dist = e.norm();
        // A hand seen poorly may be anywhere in its region (radius inflated by its
        // uncertainty, an unseen hand's by its reach): the robot approaches the region's
        // nearest point; a robot inside it has no distance left to stop in.
        let toward = if dist <= p.radius {
            v_path.norm()
        } else {
            v_path.dot(&(e / dist))
        };
        if toward > 1e-9 {
            stopping_speed(dist - p.radius - cfg.stop_distance_m, a, cfg.reaction_s) / toward
        } else {
            1.0
        }
    })
}

/// The smallest of `limit` over the hand points predicted no further ahead than `t_stop`, and
/// over the prediction interpolated at exactly `t_stop` (so that a rule stays continuous as the
/// stopping time passes a prediction's horizon); in [0, 1].
fn over_stopping_time(hand: &[HandPoint], t_stop: f64, limit: impl Fn(&HandPoint) -> f64) -> f64 {
    let mut alpha = 1.0f64;
    let mut prev: Option<&HandPoint> = None;
    for p in hand {
        if p.horizon_s <= t_stop {
            alpha = alpha.min(limit(p));
        } else if let Some(q) = prev.filter(|q| q.horizon_s < t_stop) {
            let w = (t_stop - q.horizon_s) / (p.horizon_s - q.horizon_s);
            alpha = alpha.min(limit(&HandPoint {
                mean: q.mean.lerp(&p.mean, w),
                radius: q.radius + w * (p.radius - q.radius),
                velocity: q.velocity.lerp(&p.velocity, w),
                horizon_s: t_stop,
            }));
        }
        prev = Some(p);
    }
    alpha.clamp(0.0, 1.0)
}

/// The arm as the whole-arm rule sees it: its capsules at the measured joints, and the joint
/// rates of the flange's current velocity and of its path velocity at `alpha = 1` (the Panda's
/// Cartesian interface holds the orientation and the elbow, so these are the elbow-held rates).
#[derive(Debug, Clone, Copy)]
pub struct ArmMotion {
    /// The capsules.
    pub pose: panda::arm::ArmPose,
    /// Joint rates of the current flange velocity (rad/s).
    pub dq_now: panda::kinematics::Joints,
    /// Joint rates of the path velocity at `alpha = 1` (rad/s).
    pub dq_path: panda::kinematics::Joints,
}

/// Deviation 5: [`separation_scale`] for the whole arm. For each hand point the arm's closest
/// point (a capsule's surface, `panda::arm`) and its velocities now and along the path give the
/// same stopping-distance limit on `alpha`, on the gap between the hand's sphere (radius
/// `hand_radius_m` plus the point's uncertainty) and the arm, kept above `arm_stop_gap_m`. The
/// point slows with the flange (`alpha` scales every joint rate), so it brakes at the flange's
/// deceleration times the ratio of its path speed to the flange's.
pub fn arm_separation_scale(
    hand: &[HandPoint],
    arm: &ArmMotion,
    v_path: &Vector3<f64>,
    cfg: &AvoidanceConfig,
) -> f64 {
    let a = cfg.brake_decel_mps2;
    let t_stop = cfg.reaction_s + v_path.norm() / a;
    let flange_speed = v_path.norm().max(1e-6);
    over_stopping_time(hand, t_stop, |p| {
        let c = arm.pose.closest(&p.mean, cfg.hand_radius_m);
        let v_path_c = arm
            .pose
            .point_velocity(c.link, &c.surface_point, &arm.dq_path);
        let v_now_c = arm
            .pose
            .point_velocity(c.link, &c.surface_point, &arm.dq_now);
        let gap = c.gap - p.radius - v_now_c.dot(&c.normal) * p.horizon_s;
        let toward = if gap <= 0.0 {
            v_path_c.norm()
        } else {
            v_path_c.dot(&c.normal)
        };
        if toward > 1e-9 {
            let decel = a * (v_path_c.norm() / flange_speed).clamp(0.05, 4.0);
            stopping_speed(gap - cfg.arm_stop_gap_m, decel, cfg.reaction_s) / toward
        } else {
            1.0
        }
    })
}

/// Deviation 3, eq. (5)'s direction: from the hand to the point `x`, but for a point ahead of
/// a hand moving faster than `min_speed`, across the hand's velocity (the side `x` is on; up,
/// or horizontal for a vertical motion, when `x` is on the hand's line).
pub fn repulsion_direction(
    x: &Vector3<f64>,
    hand: &Vector3<f64>,
    velocity: &Vector3<f64>,
    min_speed: f64,
) -> Vector3<f64> {
    let e = x - hand;
    let speed = velocity.norm();
    if speed > min_speed && e.dot(velocity) > 0.0 {
        let v = velocity / speed;
        return across(&(e - v * e.dot(&v)), &v);
    }
    let n = e.norm();
    if n > 1e-9 { e / n } else { Vector3::z() }
}

/// Unit vector along `n` (already perpendicular to the unit `v`), or a default perpendicular
/// to `v` when `n` is too short: up, or horizontal for a vertical `v`.
fn across(n: &Vector3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
    let l = n.norm();
    if l > 1e-3 {
        return n / l;
    }
    let up = Vector3::z() - v * v.z;
    if up.norm() > 0.3 {
        up.normalize()
    } else {
        v.cross(&Vector3::x()).normalize()
    }
}

/// Deviation 4: the commanded point's offset from the path, stepping out of the hand's
/// predicted path and back.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Evasion {
    /// Offset added to the path point (m).
    pub offset: Vector3<f64>,
    /// Its velocity (m/s).
    pub velocity: Vector3<f64>,
    /// Its acceleration (m/s²).
    pub acceleration: Vector3<f64>,
    /// Where it is going (m).
    pub target: Vector3<f64>,
    /// Evading: the hand's predicted line comes through where the robot is.
    pub evading: bool,
    /// The direction chosen when the threat was first seen (kept while evading, so a noisy
    /// velocity estimate cannot make the robot dither between sides).
    pub direction: Vector3<f64>,
}

impl Default for Evasion {
    fn default() -> Self {
        Self {
            offset: Vector3::zeros(),
            velocity: Vector3::zeros(),
            acceleration: Vector3::zeros(),
            target: Vector3::zeros(),
            evading: false,
            direction: Vector3::zeros(),
        }
    }
}

/// How far a point at rest can travel in `t` accelerating at `a` up to the speed `v`.
fn reach_in(t: f64, a: f64, v: f64) -> f64 {
    let t_v = v / a;
    if t <= t_v {
        0.5 * a * t * t
    } else {
        0.5 * v * t_v + v * (t - t_v)
    }
}

/// Where the hand's predicted straight path `mean + velocity τ`, `τ ∈ [0, horizon]`, comes
/// closest to `x`: the point and its `τ`; `None` when the hand is not coming closer.
fn closest_approach(x: &Vector3<f64>, h: &HandPoint, horizon: f64) -> Option<(Vector3<f64>, f64)> {
    let v2 = h.velocity.norm_squared();
    if v2 < 1e-12 {
        return None;
    }
    let tau = ((x - h.mean).dot(&h.velocity) / v2).min(horizon);
    if tau <= 0.0 {
        return None;
    }
    Some((h.mean + h.velocity * tau, tau))
}

impl Evasion {
    /// The offset's new target for the robot's path point `c` with the offset now in force,
    /// from the hand's estimate `hand` (`None`: no hand); `strength ∈ [0, 1]` scales the
    /// clearance (`min(1, 2 xi)`). Evasion starts when the hand's predicted straight path comes
    /// within `trigger_m` of the commanded point and lasts while it comes within `clear_m`;
    /// then the target is back on the path (the guard keeps the return from closing in on a
    /// hand that stopped nearby).
    pub fn retarget(
        &mut self,
        c: &Vector3<f64>,
        tangent: &Vector3<f64>,
        hand: Option<&HandPoint>,
        strength: f64,
        cfg: &AvoidanceConfig,
    ) {
        let was = std::mem::take(&mut self.evading);
        let x = c + self.offset;
        // Not evading: back to the path, but not while the hand is still near the command (a
        // return would lead towards a hand whose estimate is off by a few centimetres).
        let hold = hand.is_some_and(|h| (h.mean - x).norm() - h.radius < cfg.hold_m);
        self.target = if hold && strength > 0.0 {
            self.offset
        } else {
            Vector3::zeros()
        };
        let Some(h) = hand.filter(|_| strength > 0.0) else {
            return;
        };
        if h.velocity.norm() <= cfg.min_hand_speed_mps {
            if cfg.bypass {
                self.bypass(c, tangent, h, strength, cfg);
            }
            return;
        }
        let Some((q, tau)) = closest_approach(&x, h, cfg.horizon_s) else {
            return;
        };
        let d = (x - q).norm();
        let clear = cfg.clear_m * strength + h.radius;
        let trigger = cfg.trigger_m.min(cfg.clear_m) * strength + h.radius;
        if d >= if was { clear } else { trigger } {
            return;
        }
        let v = h.velocity.normalize();
        // Across the hand's motion, with a share along it (away from where the hand comes
        // from; never towards the hand), off its line by `clear` measured across it. The side:
        // the one that is furthest from the hand's line when the hand gets there, given how far
        // the robot can travel by then and the room the box leaves (the robot's own side,
        // unless the box blocks it: the other side means crossing the line first). Once chosen,
        // the side is kept while the threat lasts (a noisy velocity must not make the robot
        // dither), turned only to stay across the hand's current motion.
        let travel = reach_in(tau, cfg.max_accel_mps2, cfg.max_speed_mps);
        let plan = |n: Vector3<f64>| {
            let mut dir = (n + v * cfg.retreat_share).normalize();
            let from_hand = x - h.mean;
            if dir.dot(&from_hand) < 0.0 && from_hand.norm() > 1e-9 {
                dir = n; // the retreat would lead past the hand: across only
            }
            let side = (x - q).dot(&n);
            let across = dir.dot(&n).max(0.3);
            let step = (clear - side).max(0.0) / across;
            let room = cfg.room_along(&x, &dir, 0.01);
            let goal = x + dir * step.min(room);
            // Distance from the line when the hand gets there.
            let by_then = (side + travel.min(step.min(room)) * across).abs();
            (goal, by_then)
        };
        let n = if was {
            across(&(self.direction - v * self.direction.dot(&v)), &v)
        } else {
            let n = across(&(x - q), &v);
            let (_, own) = plan(n);
            let (_, other) = plan(-n);
            if other > own + 0.01 { -n } else { n }
        };
        let (goal, _) = plan(n);
        let mut t = goal - c;
        if t.norm() > cfg.max_offset_m {
            t *= cfg.max_offset_m / t.norm();
        }
        self.target = t;
        self.direction = n;
        self.evading = true;
    }

    /// Deviation 4b: a still hand seen well (uncertainty radius below `bypass_min_m`) beside the
    /// path (that radius at least `bypass_min_m` from the line through `c` along the path's
    /// `tangent`) is passed at `clear_m · strength` plus its
    /// radius: the target offset moves the path point straight away from the hand, across the
    /// path, by what that clearance needs at the point's distance along the path from the hand
    /// (`sqrt(clear² − along²) − across`, 0 once the point is `clear` along the path from it),
    /// within the box. A hand on the path is not bypassed: the robot waits for it.
    fn bypass(
        &mut self,
        c: &Vector3<f64>,
        tangent: &Vector3<f64>,
        h: &HandPoint,
        strength: f64,
        cfg: &AvoidanceConfig,
    ) {
        let t = tangent.norm();
        if t < 1e-9 {
            return;
        }
        let t = tangent / t;
        let e = c - h.mean;
        let along = e.dot(&t);
        let perp = e - t * along;
        let across = perp.norm();
        let clear = cfg.clear_m * strength + h.radius;
        // Only a hand seen well (an unseen hand's region is not where it is, only where it may
        // be), and the whole of its uncertainty off the path.
        if h.radius >= cfg.bypass_min_m
            || across - h.radius < cfg.bypass_min_m
            || along.abs() >= clear
        {
            return;
        }
        let n = perp / across;
        let step = ((clear * clear - along * along).sqrt() - across).max(0.0);
        let step = step.min(cfg.room_along(c, &n, 0.01)).min(cfg.max_offset_m);
        // Never less than the offset in force along n (the return waits for the hold).
        if step > self.target.dot(&n) {
            self.target = n * step;
            self.direction = n;
            self.evading = true;
        }
    }

    /// Advance the offset towards its target over `dt`. Evading, it goes as fast as its speed
    /// and acceleration bounds allow (accelerating at `max_accel_mps2`, braking on the curve
    /// `sqrt(2 a d)` with the gentler `brake_decel_mps2`, which the arm can follow anywhere in
    /// its workspace); returning, it is a critically damped system at `return_omega`, bounded
    /// the same way. The resulting velocity of `c + offset` (`v_c`: the curve's) is kept within
    /// the box's braking envelope.
    pub fn advance(
        &mut self,
        c: &Vector3<f64>,
        v_c: &Vector3<f64>,
        dt: f64,
        cfg: &AvoidanceConfig,
    ) {
        let e = self.target - self.offset;
        let (a_max, brake) = (
            cfg.max_accel_mps2,
            cfg.brake_decel_mps2.min(cfg.max_accel_mps2),
        );
        let mut a = if self.evading {
            let d = e.norm();
            let v_des = if d > 1e-9 {
                e * (cfg.max_speed_mps.min((2.0 * brake * d).sqrt()) / d)
            } else {
                Vector3::zeros()
            };
            (v_des - self.velocity) / dt.max(0.02)
        } else {
            let w = cfg.return_omega;
            e * (w * w) - self.velocity * (2.0 * w)
        };
        if a.norm() > a_max {
            a *= a_max / a.norm();
        }
        let mut v = self.velocity + a * dt;
        if v.norm() > cfg.max_speed_mps {
            v *= cfg.max_speed_mps / v.norm();
        }
        let mut total = v_c + v;
        box_envelope(&(c + self.offset), &mut total, cfg, brake);
        let v = total - v_c;
        self.offset += (self.velocity + v) * (0.5 * dt);
        self.acceleration = (v - self.velocity) / dt;
        self.velocity = v;
    }
}

/// Deviation 5: the command's velocity `v` at `x` never closes in on a hand point (inflated
/// by its uncertainty) faster than the speed from which it can stop, braking at `decel`,
/// before `guard_m` from it: inside `guard_m` it never closes in at all. The excess of the
/// velocity towards each point is removed (the motion across is kept, so the command slides
/// round a hand near its path). Returns the velocity removed.
pub fn guard<'a>(
    hand: impl IntoIterator<Item = &'a HandPoint>,
    x: &Vector3<f64>,
    v: &mut Vector3<f64>,
    guard_m: f64,
    decel: f64,
) -> Vector3<f64> {
    let start = *v;
    for h in hand {
        let e = h.mean - x;
        let dist = e.norm();
        if dist < 1e-9 {
            continue;
        }
        let u = e / dist;
        let allowed = stopping_speed(dist - h.radius - guard_m, decel, 0.0);
        let toward = v.dot(&u);
        if toward > allowed {
            *v -= u * (toward - allowed);
        }
    }
    start - *v
}

/// [`guard`] for the whole arm: for each hand point the arm's closest point (`pose`) approaches
/// it at `G · v` for a flange velocity `v` (`G` through the elbow-held rate map `m`); that
/// approach is limited to the speed from which the point, braking at `decel · |G|`, stops before
/// the gap falls below `gap_m`. Returns the velocity removed.
pub fn arm_guard<'a>(
    hand: impl IntoIterator<Item = &'a HandPoint>,
    pose: &panda::arm::ArmPose,
    m: &nalgebra::Matrix6x3<f64>,
    v: &mut Vector3<f64>,
    gap_m: f64,
    cfg: &AvoidanceConfig,
) -> Vector3<f64> {
    let start = *v;
    for h in hand {
        let c = pose.closest(&h.mean, cfg.hand_radius_m);
        let g = Vector3::from_fn(|k, _| {
            let rates = panda::kinematics::elbow_held_rates(m, &Vector3::ith(k, 1.0));
            pose.point_velocity(c.link, &c.surface_point, &rates)
                .dot(&c.normal)
        });
        let gn = g.norm();
        if gn < 1e-9 {
            continue;
        }
        let allowed = stopping_speed(c.gap - h.radius - gap_m, cfg.brake_decel_mps2 * gn, 0.0);
        let toward = g.dot(v);
        if toward > allowed {
            *v -= g * ((toward - allowed) / (gn * gn));
        }
    }
    start - *v
}

/// The velocity `v` at `x` limited, axis by axis, to what can still stop inside the box
/// braking at `decel`.
pub fn box_envelope(x: &Vector3<f64>, v: &mut Vector3<f64>, cfg: &AvoidanceConfig, decel: f64) {
    for i in 0..3 {
        let (lo, hi) = (cfg.workspace_min[i], cfg.workspace_max[i]);
        if v[i] > 0.0 {
            v[i] = v[i].min(stopping_speed(hi - x[i], decel, 0.0));
        } else {
            v[i] = v[i].max(-stopping_speed(x[i] - lo, decel, 0.0));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn still(mean: Vector3<f64>) -> HandPoint {
        HandPoint {
            mean,
            radius: 0.0,
            velocity: Vector3::zeros(),
            horizon_s: 0.0,
        }
    }

    #[test]
    fn graded_scale_is_continuous_in_the_progress() {
        let grev = [0.0, 1.0 / 6.0, 1.0 / 3.0, 0.5, 2.0 / 3.0, 5.0 / 6.0, 1.0];
        let a = [1.0, 1.0, 1.0, 0.1, 1.0, 1.0, 1.0];
        let mut prev = graded_speed_scale(&a, &grev, 0.0, 1.0, 0.5);
        assert_eq!(prev, 1.0, "far before the state: no effect");
        let mut min = 1.0f64;
        for i in 1..=1000 {
            let u = i as f64 / 1000.0;
            let s = graded_speed_scale(&a, &grev, u, 1.0, 0.5);
            assert!((s - prev).abs() < 0.02, "jump at u = {u}: {prev} → {s}");
            prev = s;
            min = min.min(s);
        }
        assert!(
            (min - 0.1).abs() < 1e-12,
            "the state's own value at its abscissa"
        );
        assert_eq!(prev, 1.0, "passed long ago: no effect");
    }

    #[test]
    fn stopping_speed_is_the_ssm_formula() {
        let (a, t) = (2.0, 0.1);
        let v = stopping_speed(0.05, a, t);
        // Reacting for t then braking at a covers exactly d.
        assert!((v * t + v * v / (2.0 * a) - 0.05).abs() < 1e-12);
        assert_eq!(stopping_speed(-0.01, a, t), 0.0);
    }

    #[test]
    fn separation_scale_slows_only_motion_towards_the_hand() {
        let cfg = AvoidanceConfig::default();
        let x = Vector3::zeros();
        let v_path = Vector3::new(0.3, 0.0, 0.0);
        let ahead = [still(Vector3::new(0.17, 0.0, 0.0))];
        let beside = [still(Vector3::new(0.0, 0.15, 0.0))];
        let s_ahead = separation_scale(&ahead, &x, &v_path, &v_path, &cfg);
        assert!(s_ahead < 0.95 && s_ahead > 0.5, "{s_ahead}");
        // Moving across a hand 15 cm away: not slowed.
        assert_eq!(separation_scale(&beside, &x, &v_path, &v_path, &cfg), 1.0);
        // A hand inside the stop distance ahead: a full stop.
        let close = [still(Vector3::new(0.1, 0.0, 0.0))];
        assert_eq!(separation_scale(&close, &x, &v_path, &v_path, &cfg), 0.0);
        // ...but not when the path leads away from it.
        let behind = [still(Vector3::new(-0.1, 0.0, 0.0))];
        assert_eq!(separation_scale(&behind, &x, &v_path, &v_path, &cfg), 1.0);
        // Closer is slower.
        let nearer = [still(Vector3::new(0.15, 0.0, 0.0))];
        assert!(separation_scale(&nearer, &x, &v_path, &v_path, &cfg) < s_ahead);
    }

    #[test]
    fn repulsion_across_a_moving_hand() {
        let hand = Vector3::zeros();
        let v = Vector3::new(1.3, 0.0, 0.0);
        // A point straight ahead of the hand: pushed up, not along the hand's motion.
        let d = repulsion_direction(&Vector3::new(0.2, 0.0, 0.0), &hand, &v, 0.3);
        assert!(d.dot(&v).abs() < 1e-12 && (d - Vector3::z()).norm() < 1e-12);
        // Slightly to the side: pushed to that side.
        let d = repulsion_direction(&Vector3::new(0.2, 0.05, 0.0), &hand, &v, 0.3);
        assert!((d - Vector3::y()).norm() < 1e-12, "{d}");
        // A still hand pushes radially.
        let d = repulsion_direction(&Vector3::new(0.2, 0.0, 0.0), &hand, &Vector3::zeros(), 0.3);
        assert!((d - Vector3::x()).norm() < 1e-12);
    }

    #[test]
    fn evasion_steps_out_of_the_hands_path_and_comes_back() {
        let cfg = AvoidanceConfig::default();
        let c = Vector3::new(0.5, 0.0, 0.3);
        let mut e = Evasion::default();
        // A hand 0.4 m away coming straight at the robot at 1.5 m/s.
        let mut hand = HandPoint {
            mean: c + Vector3::new(0.0, 0.4, 0.0),
            radius: 0.01,
            velocity: Vector3::new(0.0, -1.5, 0.0),
            horizon_s: 0.0,
        };
        let dt = 0.005;
        let mut t = 0.0;
        let mut min_gap = f64::INFINITY;
        while t < 0.4 {
            e.retarget(&c, &Vector3::zeros(), Some(&hand), 1.0, &cfg);
            e.advance(&c, &Vector3::zeros(), dt, &cfg);
            hand.mean += hand.velocity * dt;
            t += dt;
            let robot = c + e.offset;
            min_gap = min_gap.min((robot - hand.mean).norm());
            assert!(e.velocity.norm() <= cfg.max_speed_mps + 1e-12);
            assert!(e.acceleration.norm() <= cfg.max_accel_mps2 + 1e-9);
        }
        // Across the hand's motion (up: the robot was on its line) and back along it, away
        // from the hand, clear of its path.
        assert!(
            e.offset.z > 0.15 && e.offset.y < 0.0 && e.offset.x.abs() < 1e-9,
            "{:?}",
            e.offset
        );
        assert!(min_gap > 0.12, "closest {min_gap}");
        // The hand stops where the robot was: the evasion ends but the offset holds while the
        // hand is near. It leaves: back on the path.
        hand.velocity = Vector3::zeros();
        e.retarget(&c, &Vector3::zeros(), Some(&hand), 1.0, &cfg);
        assert!(!e.evading && e.target == e.offset);
        for _ in 0..600 {
            e.retarget(&c, &Vector3::zeros(), None, 1.0, &cfg);
            e.advance(&c, &Vector3::zeros(), dt, &cfg);
        }
        assert!(e.offset.norm() < 1e-3, "{:?}", e.offset);
    }

    /// The ready pose moving its flange at 0.8 m/s along +y, and a hand `d` from the forearm's
    /// midpoint on the side that point moves to.
    fn arm_case(
        d: f64,
    ) -> (
        ArmMotion,
        Vector3<f64>,
        Vector3<f64>,
        nalgebra::Matrix6x3<f64>,
        HandPoint,
    ) {
        let q = panda::kinematics::Joints::from_row_slice(&panda::Q_HOME);
        let (j, flange) = panda::kinematics::jacobian(&q);
        let m = panda::kinematics::elbow_held_map(&j).unwrap();
        let pose = panda::arm::ArmModel::default().place(&q);
        let v_path = Vector3::new(0.0, 0.8, 0.0);
        let dq = panda::kinematics::elbow_held_rates(&m, &v_path);
        let p = pose.segment_point(2, 0.5);
        let vp = pose.point_velocity(2, &p, &dq);
        let hand = still(p + vp.normalize() * d);
        let arm = ArmMotion {
            pose,
            dq_now: dq,
            dq_path: dq,
        };
        (arm, flange.translation.vector, v_path, m, hand)
    }

    #[test]
    fn the_arm_rule_sees_a_hand_at_the_forearm_that_the_flange_rule_does_not() {
        let cfg = AvoidanceConfig::default();
        // The hand's sphere 0.05 m from the forearm's capsule, 1 cm beyond the stop gap.
        let (arm, x, v_path, _, hand) = arm_case(0.17);
        assert!((hand.mean - x).norm() > 0.3, "the flange is far");
        assert_eq!(separation_scale(&[hand], &x, &v_path, &v_path, &cfg), 1.0);
        let s = arm_separation_scale(&[hand], &arm, &v_path, &cfg);
        assert!(s > 0.0 && s < 1.0, "slowed: {s}");
        // Nearer, the gap (0.13 − 0.08 − 0.04) is inside the stop gap: a stop.
        let (arm, _, _, _, near) = arm_case(0.13);
        assert_eq!(arm_separation_scale(&[near], &arm, &v_path, &cfg), 0.0);
        // Moving the other way the forearm leaves the hand: not slowed.
        let back = ArmMotion {
            dq_now: -arm.dq_now,
            dq_path: -arm.dq_path,
            ..arm
        };
        assert_eq!(arm_separation_scale(&[near], &back, &(-v_path), &cfg), 1.0);
    }

    #[test]
    fn the_arm_guard_brakes_only_what_brings_the_arm_closer() {
        let cfg = AvoidanceConfig::default();
        let (arm, _, v_path, m, hand) = arm_case(0.13);
        let mut v = v_path;
        let removed = arm_guard([&hand], &arm.pose, &m, &mut v, 0.04, &cfg);
        assert!(removed.norm() > 0.0);
        // What is left no longer moves the forearm's nearest point towards the hand.
        let c = arm.pose.closest(&hand.mean, cfg.hand_radius_m);
        let rates = panda::kinematics::elbow_held_rates(&m, &v);
        let toward = arm
            .pose
            .point_velocity(c.link, &c.surface_point, &rates)
            .dot(&c.normal);
        assert!(toward <= 1e-9, "{toward}");
        let mut away = -v_path;
        assert_eq!(
            arm_guard([&hand], &arm.pose, &m, &mut away, 0.04, &cfg),
            Vector3::zeros()
        );
        assert_eq!(away, -v_path);
    }

    #[test]
    fn the_guard_brakes_the_approach_and_keeps_the_slide() {
        let hand = [still(Vector3::new(0.1, 0.0, 0.0))];
        let x = Vector3::zeros();
        // Inside the guard distance: no approach at all, the motion across is kept.
        let mut v = Vector3::new(2.0, 2.0, 0.0);
        guard(&hand, &x, &mut v, 0.17, 2.5);
        assert!((v - Vector3::new(0.0, 2.0, 0.0)).norm() < 1e-12);
        // Moving away is untouched.
        let mut away = Vector3::new(-1.0, 0.0, 0.0);
        assert_eq!(guard(&hand, &x, &mut away, 0.17, 2.5), Vector3::zeros());
        // Further out, the approach is limited to the speed that stops at the guard distance.
        let far = [still(Vector3::new(0.3, 0.0, 0.0))];
        let mut v2 = Vector3::x();
        guard(&far, &x, &mut v2, 0.17, 2.5);
        assert!((v2.x - stopping_speed(0.13, 2.5, 0.0)).abs() < 1e-12);
        // Integrated towards a still hand, the command stops at the guard distance.
        let mut p = Vector3::zeros();
        let mut vel = Vector3::new(0.5, 0.0, 0.0);
        for _ in 0..2000 {
            let mut v = vel;
            guard(&far, &p, &mut v, 0.17, 2.5);
            p += v * 0.001;
            vel = Vector3::new(0.5, 0.0, 0.0);
        }
        assert!((0.3 - p.x - 0.17).abs() < 0.005, "{}", p.x);
    }
}
