//! ISO/TS 15066 speed and separation monitoring, an independent layer between the planner and
//! the backend (`docs/design.md` §5.2). It can only slow or stop the robot.
//!
//! Protective separation `S_p = S_h + S_r + S_s + C + Z_d + Z_r` with `S_h = v_h (T_r + T_s)`,
//! `S_r = v_r T_r`, `S_s = v_r T_s / 2` (a linear stop from `v_r` over `T_s`), `v_r` the robot's
//! speed towards the hand, `v_h = 2.0 m/s` within 0.5 m and 1.6 m/s beyond. Inside `S_p`: a
//! protective stop. Outside it the speed towards the hand is limited to
//! `v_allowed = sqrt((a T_r)² + 2 a d_free) − a T_r`, `d_free = d − S_h − C − Z_d − Z_r`: the speed
//! from which the robot, braking at `a` after `T_r`, stops within the free distance.
//!
//! The separation is the whole arm's ([`SsmConfig::evaluate_arm`], `docs/design.md` §10): the
//! gap between the hand's sphere (`hand_radius_m`) and the arm's capsules, and `v_r` the speed of
//! the arm's closest point towards the hand, as ISO/TS 15066 defines the separation for the
//! whole robot. [`SsmConfig::evaluate`] is the same rule for a point robot.
//!
//! The Panda's stopping time is not published: `stopping_time_s` is an explicit parameter
//! (default 0.3 s: stopping the task's 0.28 m/s at the bridge's 1 m/s² takes 0.28 s).

use body::{Body, MAX_CAPSULES};
use nalgebra::Vector3;
use panda::arm::{ArmPoint, ArmPose};
use panda::kinematics::Joints;
use serde::{Deserialize, Serialize};

/// The arm's closest point to each capsule of a body (`None` past its last capsule).
pub type Contacts = [Option<ArmPoint>; MAX_CAPSULES];

/// The arm's closest point to each capsule of `body`: found once per bridge cycle for the
/// monitor and the guard. Allocation free.
pub fn arm_contacts(body: &Body, arm: &ArmPose) -> Contacts {
    let mut out = [None; MAX_CAPSULES];
    for (slot, c) in out.iter_mut().zip(body.capsules()) {
        *slot = Some(arm.closest_capsule(c).arm);
    }
    out
}

/// Parameters of the monitor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SsmConfig {
    /// Switch: off measures the planner alone (the paper's method), on adds the monitor.
    pub enabled: bool,
    /// Reaction time `T_r` of the whole chain: camera, perception, bridge (s).
    pub reaction_time_s: f64,
    /// Robot stopping time `T_s` (s; not published for the Panda).
    pub stopping_time_s: f64,
    /// Braking deceleration `a` used for the allowed speed (m/s²).
    pub braking_decel: f64,
    /// Intrusion distance `C` (m).
    pub intrusion_m: f64,
    /// Sensor position uncertainty `Z_d` (m).
    pub sensor_uncertainty_m: f64,
    /// Robot position uncertainty `Z_r` (m).
    pub robot_uncertainty_m: f64,
    /// Hand speed within 0.5 m (m/s).
    pub hand_speed_near: f64,
    /// Hand speed beyond 0.5 m (m/s).
    pub hand_speed_far: f64,
    /// Radius of the hand's sphere for the whole-arm separation (m).
    pub hand_radius_m: f64,
}

impl Default for SsmConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            reaction_time_s: 0.1,
            stopping_time_s: 0.3,
            braking_decel: 1.0,
            intrusion_m: 0.05,
            sensor_uncertainty_m: 0.02,
            robot_uncertainty_m: 0.005,
            hand_speed_near: 2.0,
            hand_speed_far: 1.6,
            hand_radius_m: panda::arm::HAND_RADIUS_M,
        }
    }
}

/// Verdict of one evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SsmVerdict {
    /// Hand-to-EE distance (m).
    pub separation: f64,
    /// Protective separation `S_p` (m).
    pub protective_separation: f64,
    /// Factor on the robot's speed limit, in [0, 1].
    pub speed_scale: f64,
    /// Inside `S_p`.
    pub protective_stop: bool,
}

impl SsmConfig {
    /// Check the parameters; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        let checks = [
            ("ssm.reaction_time_s", self.reaction_time_s),
            ("ssm.stopping_time_s", self.stopping_time_s),
            ("ssm.intrusion_m", self.intrusion_m),
            ("ssm.sensor_uncertainty_m", self.sensor_uncertainty_m),
            ("ssm.robot_uncertainty_m", self.robot_uncertainty_m),
            ("ssm.hand_radius_m", self.hand_radius_m),
        ];
        if let Some((f, _)) = checks.iter().find(|(_, v)| !(v.is_finite() && *v >= 0.0)) {
            return Err(format!("{f} must be >= 0"));
        }
        for (f, v) in [
            ("ssm.braking_decel", self.braking_decel),
            ("ssm.hand_speed_near", self.hand_speed_near),
            ("ssm.hand_speed_far", self.hand_speed_far),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{f} must be > 0"));
            }
        }
        Ok(())
    }

    /// Evaluate for a hand at `hand` and a point robot at `p` moving at `v`.
    pub fn evaluate(&self, hand: &Vector3<f64>, p: &Vector3<f64>, v: &Vector3<f64>) -> SsmVerdict {
        self.evaluate_sphere(hand, p, v, 0.0)
    }

    /// Evaluate for a hand (its sphere) and a robot that is a sphere of `radius` at `p` moving at
    /// `v`: the whole arm's rule when only the flange is known (`radius` its capsule's).
    pub fn evaluate_sphere(
        &self,
        hand: &Vector3<f64>,
        p: &Vector3<f64>,
        v: &Vector3<f64>,
        radius: f64,
    ) -> SsmVerdict {
        let e = hand - p;
        let d = e.norm();
        let towards = if d > 1e-9 {
            v.dot(&(e / d)).max(0.0)
        } else {
            v.norm()
        };
        let bodies = if radius > 0.0 {
            radius + self.hand_radius_m
        } else {
            0.0
        };
        self.verdict((d - bodies).max(0.0), towards)
    }

    /// Evaluate for a hand at `hand` and the whole arm: the gap between the hand's sphere and
    /// the arm's capsules, and the speed of the arm's closest point towards the hand (from the
    /// joint rates `dq`; without them the flange's velocity `v_flange` stands for it).
    pub fn evaluate_arm(
        &self,
        hand: &Vector3<f64>,
        arm: &ArmPose,
        dq: Option<&Joints>,
        v_flange: &Vector3<f64>,
    ) -> SsmVerdict {
        self.evaluate_body_arm(&self.hand_body(hand), arm, dq, v_flange)
    }

    /// The hand's sphere as a body.
    pub fn hand_body(&self, hand: &Vector3<f64>) -> Body {
        Body::sphere(body::Part::RightHand, *hand, self.hand_radius_m)
    }

    /// The person the monitor, the guard and the stop-only baseline see: `body` where it
    /// holds capsules and every number is finite (around a tracked hand, or from other tracked
    /// points while the hand's marker is lost), the hand's sphere at a finite `hand` otherwise,
    /// nobody without either.
    pub fn person(&self, body: &Body, hand: Option<&Vector3<f64>>) -> Option<Body> {
        if !body.is_empty() && body.capsules().iter().all(|c| c.is_finite()) {
            Some(*body)
        } else {
            hand.filter(|h| h.iter().all(|v| v.is_finite()))
                .map(|h| self.hand_body(h))
        }
    }

    /// Evaluate for a person's `body` and the whole arm (`docs/design.md` §11): for every
    /// capsule the gap to the arm's capsules and the speed of the arm's closest point towards
    /// it; the most restrictive verdict.
    pub fn evaluate_body_arm(
        &self,
        body: &Body,
        arm: &ArmPose,
        dq: Option<&Joints>,
        v_flange: &Vector3<f64>,
    ) -> SsmVerdict {
        self.evaluate_contacts(&arm_contacts(body, arm), arm, dq, v_flange)
    }

    /// [`Self::evaluate_body_arm`] from the arm's closest point to each capsule, found once
    /// ([`arm_contacts`]).
    pub fn evaluate_contacts(
        &self,
        contacts: &Contacts,
        arm: &ArmPose,
        dq: Option<&Joints>,
        v_flange: &Vector3<f64>,
    ) -> SsmVerdict {
        self.worst(contacts.iter().flatten(), |k| {
            let v = dq.map_or(*v_flange, |dq| {
                arm.point_velocity(k.link, &k.surface_point, dq)
            });
            let towards = if k.gap > 0.0 {
                v.dot(&k.normal).max(0.0)
            } else {
                v.norm()
            };
            self.verdict(k.gap.max(0.0), towards)
        })
    }

    /// The most restrictive of `each` over `items` (free without one).
    fn worst<T>(
        &self,
        items: impl IntoIterator<Item = T>,
        each: impl Fn(T) -> SsmVerdict,
    ) -> SsmVerdict {
        let mut out: Option<SsmVerdict> = None;
        for c in items {
            let v = each(c);
            let worse = out.is_none_or(|o| {
                (v.speed_scale, v.separation - v.protective_separation)
                    < (o.speed_scale, o.separation - o.protective_separation)
            });
            if worse {
                out = Some(v);
            }
        }
        out.unwrap_or(SsmVerdict {
            separation: f64::INFINITY,
            protective_separation: 0.0,
            speed_scale: 1.0,
            protective_stop: false,
        })
    }

    /// Evaluate for a hand at `hand` and the robot (`model`, with its tool): the whole arm at
    /// joints `q` (the closest point's speed from the joint rates `dq`, or from the flange's velocity `v` through the
    /// elbow-held rates at `q`), or without joints the flange at `p` moving at `v` with its
    /// capsule and the hand's sphere taken off the distance.
    pub fn evaluate_robot(
        &self,
        hand: &Vector3<f64>,
        model: &panda::arm::ArmModel,
        q: Option<&[f64; 7]>,
        dq: Option<&Joints>,
        p: &Vector3<f64>,
        v: &Vector3<f64>,
    ) -> SsmVerdict {
        self.evaluate_body_robot(&self.hand_body(hand), model, q, dq, p, v)
    }

    /// [`Self::evaluate_robot`] for a person's `body`.
    pub fn evaluate_body_robot(
        &self,
        body: &Body,
        model: &panda::arm::ArmModel,
        q: Option<&[f64; 7]>,
        dq: Option<&Joints>,
        p: &Vector3<f64>,
        v: &Vector3<f64>,
    ) -> SsmVerdict {
        match q.filter(|q| q.iter().all(|x| x.is_finite())) {
            Some(q) => {
                let q = Joints::from_row_slice(q);
                let rates = dq.copied().or_else(|| {
                    let (j, _) = panda::kinematics::jacobian(&q);
                    panda::kinematics::elbow_held_map(&j)
                        .map(|m| panda::kinematics::elbow_held_rates(&m, v))
                });
                self.evaluate_body_arm(body, &model.place(&q), rates.as_ref(), v)
            }
            None => self.worst(body.capsules(), |c| {
                let (_, x) = body::geometry::closest_on_segment(p, &c.a, &c.b);
                let e = x - p;
                let d = e.norm();
                let towards = if d > 1e-9 {
                    v.dot(&(e / d)).max(0.0)
                } else {
                    v.norm()
                };
                self.verdict((d - c.radius - model.flange_radius()).max(0.0), towards)
            }),
        }
    }

    /// The rule for a separation `d` (m) and the robot's speed towards the hand (m/s, ≥ 0).
    fn verdict(&self, d: f64, towards: f64) -> SsmVerdict {
        let v_h = if d <= 0.5 {
            self.hand_speed_near
        } else {
            self.hand_speed_far
        };
        let (tr, ts) = (self.reaction_time_s, self.stopping_time_s);
        let fixed = v_h * (tr + ts)
            + self.intrusion_m
            + self.sensor_uncertainty_m
            + self.robot_uncertainty_m;
        let s_p = fixed + towards * tr + towards * ts / 2.0;
        let free = d - fixed;
        let allowed = panda::stopping_speed(free, self.braking_decel, tr);
        let speed_scale = if towards > 1e-9 {
            (allowed / towards).min(1.0)
        } else {
            1.0
        };
        SsmVerdict {
            separation: d,
            protective_separation: s_p,
            speed_scale: if d < s_p { 0.0 } else { speed_scale },
            protective_stop: d < s_p,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_whole_arm_is_seen_where_the_flange_is_far() {
        let c = SsmConfig::default();
        let q = Joints::from_row_slice(&panda::Q_HOME);
        let arm = panda::arm::ArmModel::default().place(&q);
        let flange = arm.segments[4].1;
        // A hand 0.25 m beside the elbow, 0.5 m or more from the flange.
        let hand = arm.segments[2].0 + Vector3::new(0.0, 0.25, 0.0);
        assert!((hand - flange).norm() > 0.5);
        // Joint 1 turning the arm's nearest point towards the hand.
        let mut dq = Joints::zeros();
        dq[0] = 0.5;
        let near = arm.closest(&hand, c.hand_radius_m);
        if arm
            .point_velocity(near.link, &near.surface_point, &dq)
            .dot(&near.normal)
            < 0.0
        {
            dq = -dq;
        }
        let v_flange = arm.point_velocity(4, &flange, &dq);
        let point = c.evaluate(&hand, &flange, &v_flange);
        let whole = c.evaluate_arm(&hand, &arm, Some(&dq), &v_flange);
        assert!(
            (whole.separation - (0.25 - 0.08 - 0.04)).abs() < 1e-9,
            "{whole:?}"
        );
        assert!(point.separation > 0.5, "{point:?}");
        assert!(whole.protective_stop);
        assert!(whole.protective_separation > point.protective_separation);
        // Turning away: the closest point recedes, no approach speed in S_p.
        let away = c.evaluate_arm(&hand, &arm, Some(&(-dq)), &(-v_flange));
        assert!(
            away.protective_separation < whole.protective_separation,
            "{away:?} {whole:?}"
        );
    }

    #[test]
    fn the_person_is_the_body_else_a_tracked_hand_else_nobody() {
        let c = SsmConfig::default();
        let hand = Vector3::new(0.5, 0.0, 0.3);
        let torso = Body::sphere(body::Part::Torso, Vector3::new(0.9, 0.0, 0.3), 0.15);
        assert_eq!(
            c.person(&torso, None),
            Some(torso),
            "the body without its hand"
        );
        assert_eq!(c.person(&torso, Some(&hand)), Some(torso));
        assert_eq!(
            c.person(&Body::EMPTY, Some(&hand)),
            Some(c.hand_body(&hand))
        );
        assert_eq!(c.person(&Body::EMPTY, None), None);
        let mut bad = torso;
        bad.capsules_mut()[0].radius = f64::NAN;
        assert_eq!(c.person(&bad, Some(&hand)), Some(c.hand_body(&hand)));
        assert_eq!(
            c.person(&bad, Some(&Vector3::new(f64::NAN, 0.0, 0.0))),
            None
        );
    }

    #[test]
    fn the_person_is_the_nearest_of_their_capsules() {
        let c = SsmConfig::default();
        let q = Joints::from_row_slice(&panda::Q_HOME);
        let arm = panda::arm::ArmModel::default().place(&q);
        let v = Vector3::new(0.0, 0.2, 0.0);
        // The hand 1.2 m away; the forearm behind it crosses 0.10 m from the robot's forearm.
        let hand = Vector3::new(1.4, 0.0, 0.4);
        let mid = arm.segment_point(2, 0.5) + Vector3::new(0.0, 0.10 + 0.08 + 0.045, 0.0);
        let mut person = c.hand_body(&hand);
        person.push(body::Capsule::new(
            body::Part::RightForearm,
            mid + Vector3::new(0.15, 0.0, 0.0),
            mid - Vector3::new(0.15, 0.0, 0.0),
            0.045,
        ));
        let hand_only = c.evaluate_body_arm(&c.hand_body(&hand), &arm, None, &v);
        let whole = c.evaluate_body_arm(&person, &arm, None, &v);
        assert!(!hand_only.protective_stop && hand_only.speed_scale == 1.0);
        assert!((whole.separation - 0.10).abs() < 1e-9, "{whole:?}");
        assert!(whole.protective_stop, "{whole:?}");
        // No capsule: free.
        let none = c.evaluate_body_arm(&Body::EMPTY, &arm, None, &v);
        assert!(none.speed_scale == 1.0 && !none.protective_stop);
        // Without joints the flange's sphere against the capsules.
        let model = panda::arm::ArmModel::default();
        let flange = arm.segments[4].1;
        let near = c.hand_body(&(flange + Vector3::new(0.0, 0.0, -0.2)));
        let v = c.evaluate_body_robot(&near, &model, None, None, &flange, &Vector3::zeros());
        assert!((v.separation - (0.2 - 0.04 - model.flange_radius())).abs() < 1e-9);
    }

    #[test]
    fn far_hand_is_free_near_hand_stops() {
        let c = SsmConfig::default();
        let v = Vector3::new(0.3, 0.0, 0.0);
        let far = c.evaluate(&Vector3::new(2.0, 0.0, 0.0), &Vector3::zeros(), &v);
        assert_eq!(far.speed_scale, 1.0);
        assert!(!far.protective_stop);
        let near = c.evaluate(&Vector3::new(0.3, 0.0, 0.0), &Vector3::zeros(), &v);
        assert!(near.protective_stop && near.speed_scale == 0.0);
        // At rest with the hand 0.8 m away: S_p = 1.6 (0.4) + 0.075 = 0.715 m.
        let rest = c.evaluate(
            &Vector3::new(0.8, 0.0, 0.0),
            &Vector3::zeros(),
            &Vector3::zeros(),
        );
        assert!((rest.protective_separation - 0.715).abs() < 1e-12 && !rest.protective_stop);
    }

    #[test]
    fn moving_away_is_never_limited_and_the_scale_only_falls_as_the_hand_nears() {
        let c = SsmConfig::default();
        let away = c.evaluate(
            &Vector3::new(-1.0, 0.0, 0.0),
            &Vector3::zeros(),
            &Vector3::new(0.5, 0.0, 0.0),
        );
        assert_eq!(away.speed_scale, 1.0);
        let mut last = 1.0;
        for i in 0..100 {
            let d = 1.5 - i as f64 * 0.01;
            let s = c
                .evaluate(
                    &Vector3::new(d, 0.0, 0.0),
                    &Vector3::zeros(),
                    &Vector3::new(0.5, 0.0, 0.0),
                )
                .speed_scale;
            assert!(s <= last + 1e-12 && (0.0..=1.0).contains(&s));
            last = s;
        }
    }
}
