//! A3 and A9: the stopping-distance rule, for the flange and for the whole arm's closest
//! point. From the hand's current and predicted positions (the tracker's multistep
//! predictions, inflated by their uncertainty: [`HandPoint`]) and the robot's commanded
//! motion, the speed *towards the hand* is limited to the one from which the robot, reacting
//! after `reaction_s` and braking at `brake_decel_mps2`, stops before the separation falls
//! below `stop_distance_m` (the speed-and-separation rule, with the hand's predicted motion
//! instead of a worst-case speed). Motion across the hand is not slowed; a full stop comes only
//! when the hand is predicted inside the stop distance within the robot's stopping time.

use nalgebra::{Matrix3, Vector3};

use super::AvoidanceConfig;

/// The person as the avoidance sees one obstacle point: where it is predicted, how uncertain,
/// how fast, and how far ahead — the hand's point, or a capsule of the body from `mean` to
/// `end` (`docs/design.md` §11).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandPoint {
    /// Predicted mean (m); a capsule's first end.
    pub mean: Vector3<f64>,
    /// A capsule's other end (`mean` for the hand's point).
    pub end: Vector3<f64>,
    /// Radius of its uncertainty (m): `uncertainty_k` standard deviations; a capsule's also
    /// holds how much wider the part is than the hand's sphere (`hand_radius_m`).
    pub radius: f64,
    /// Predicted velocity (m/s).
    pub velocity: Vector3<f64>,
    /// Horizon of the prediction (s; 0 for the estimate itself).
    pub horizon_s: f64,
    /// A capsule of the body: its own motion is taken into the gap over the stopping time
    /// (the hand's point has predictions instead).
    pub capsule: bool,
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
            end: mean,
            radius: k * var.sqrt(),
            velocity,
            horizon_s,
            capsule: false,
        }
    }

    /// The point of its segment nearest to `x`.
    #[inline]
    pub fn nearest(&self, x: &Vector3<f64>) -> Vector3<f64> {
        if self.capsule {
            panda::arm::closest_on_segment(x, &self.mean, &self.end).1
        } else {
            self.mean
        }
    }

    /// As a capsule of radius `r` (m) for the arm's distance.
    #[inline]
    pub fn as_capsule(&self, r: f64) -> body::Capsule {
        body::Capsule::new(body::Part::RightHand, self.mean, self.end, r)
    }

    /// How far a capsule's own motion closes in on direction `n` (unit, from the robot towards
    /// it) within `t` (m, ≥ 0; 0 for the hand's point, whose motion is in its predictions).
    #[inline]
    pub fn closing(&self, n: &Vector3<f64>, t: f64) -> f64 {
        if self.capsule {
            (-self.velocity.dot(n)).max(0.0) * t
        } else {
            0.0
        }
    }
}

/// A3: the largest `alpha` for which the robot, at `x` moving at `v_now` now and at
/// `alpha · v_path` along its path, can stop before any hand point comes within
/// `stop_distance_m`. For each point predicted no further ahead than the robot's stopping time
/// at full speed (`reaction_s + |v_path| / brake_decel_mps2`), and for the prediction
/// interpolated at that time, the robot's position is
/// extrapolated to the point's horizon and its speed towards the point is limited by
/// [`panda::stopping_speed`] of the separation left beyond the stop distance: continuous in the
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
    over_stopping_time(hand, t_stop, |_, p| {
        let xp = x + v_now * p.horizon_s;
        let e = p.nearest(&xp) - xp;
        let dist = e.norm();
        let dist = if dist > 1e-9 {
            dist - p.closing(&(e / dist), t_stop)
        } else {
            dist
        };
        // A hand seen poorly may be anywhere in its region (radius inflated by its
        // uncertainty, an unseen hand's by its reach): the robot approaches the region's
        // nearest point; a robot inside it has no distance left to stop in.
        let toward = if dist <= p.radius {
            v_path.norm()
        } else {
            v_path.dot(&(e / dist))
        };
        if toward > 1e-9 {
            panda::stopping_speed(dist - p.radius - cfg.stop_distance_m, a, cfg.reaction_s) / toward
        } else {
            1.0
        }
    })
}

/// The smallest of `limit` over the hand points predicted no further ahead than `t_stop`, and
/// over the prediction interpolated at exactly `t_stop` (so that a rule stays continuous as the
/// stopping time passes a prediction's horizon); in [0, 1].
fn over_stopping_time(
    hand: &[HandPoint],
    t_stop: f64,
    limit: impl Fn(Option<usize>, &HandPoint) -> f64,
) -> f64 {
    let mut alpha = 1.0f64;
    let mut prev: Option<&HandPoint> = None;
    for (i, p) in hand.iter().enumerate() {
        if p.horizon_s <= t_stop {
            alpha = alpha.min(limit(Some(i), p));
        } else if let Some(q) = prev.filter(|q| q.horizon_s < t_stop) {
            let w = (t_stop - q.horizon_s) / (p.horizon_s - q.horizon_s);
            alpha = alpha.min(limit(
                None,
                &HandPoint {
                    mean: q.mean.lerp(&p.mean, w),
                    end: q.end.lerp(&p.end, w),
                    radius: q.radius + w * (p.radius - q.radius),
                    velocity: q.velocity.lerp(&p.velocity, w),
                    horizon_s: t_stop,
                    capsule: p.capsule,
                },
            ));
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

/// A9: [`separation_scale`] for the whole arm. For each hand point the arm's closest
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
    arm_separation_scale_by(hand, arm, v_path, cfg, |_, p| {
        arm.pose
            .closest_capsule(&p.as_capsule(cfg.hand_radius_m))
            .arm
    })
}

/// [`arm_separation_scale`] with the arm's closest point to hand point `i` given by `contact`
/// (`None`: a prediction interpolated at the stopping time), so that a step finds each point's
/// closest capsule pair once for every rule.
pub fn arm_separation_scale_by(
    hand: &[HandPoint],
    arm: &ArmMotion,
    v_path: &Vector3<f64>,
    cfg: &AvoidanceConfig,
    contact: impl Fn(Option<usize>, &HandPoint) -> panda::arm::ArmPoint,
) -> f64 {
    let a = cfg.brake_decel_mps2;
    let t_stop = cfg.reaction_s + v_path.norm() / a;
    let flange_speed = v_path.norm().max(1e-6);
    over_stopping_time(hand, t_stop, |i, p| {
        let c = contact(i, p);
        let v_path_c = arm
            .pose
            .point_velocity(c.link, &c.surface_point, &arm.dq_path);
        let v_now_c = arm
            .pose
            .point_velocity(c.link, &c.surface_point, &arm.dq_now);
        let gap =
            c.gap - p.radius - v_now_c.dot(&c.normal) * p.horizon_s - p.closing(&c.normal, t_stop);
        let toward = if gap <= 0.0 {
            v_path_c.norm()
        } else {
            v_path_c.dot(&c.normal)
        };
        if toward > 1e-9 {
            let ratio = (v_path_c.norm() / flange_speed)
                .clamp(cfg.arm_decel_ratio_min, cfg.arm_decel_ratio_max);
            let decel = a * ratio;
            panda::stopping_speed(gap - cfg.arm_stop_gap_m, decel, cfg.reaction_s) / toward
        } else {
            1.0
        }
    })
}
