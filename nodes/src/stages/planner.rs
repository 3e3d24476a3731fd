//! The planner stage, as `hrc sim` steps it in lockstep and the planner process runs it: from
//! the newest obstacle estimate (or none, when perception is silent) and the robot's feedback
//! to a setpoint, with one set of rules for both, so the two agree.
//!
//! * **What counts as the hand:** a valid or coasting track; a lost track for `lost_hold_s`
//!   (a hand that vanished near the robot is not "no hand").
//! * **A silent obstacle stream:** no estimate received for `stale_after_s` makes the stage
//!   *cautious*: it keeps the last hand it knew and holds the phase (alpha capped at 0) until
//!   estimates return.
//! * **The bridge's verdict** ([`speed_cap`]): tracking, the separation monitor's speed scale
//!   caps alpha; a stale obstacle stream, a protective stop or the shield's brake holds the phase (the robot stops,
//!   so the path must not run away from it); a stale *setpoint* stream does not — the bridge is
//!   waiting for this stage (start-up, or a restarted planner).

use anyhow::Result;
use nalgebra::Vector3;
use perception::{ObstacleEstimate, TrackStatus};
use planner::{BodySegment, ObstaclePoint, Planner, RobotInput};
use robot_bridge::{BridgeOutput, Mode};

use super::controllers::{self, Controller, Output};

/// What the planner stage hears from the robot side: the measured flange position and the
/// bridge's mode and speed scale of the same cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotFeedback {
    /// Measured flange position (m).
    pub ee: Vector3<f64>,
    /// Measured joint positions (rad).
    pub q: [f64; 7],
    /// The bridge's mode.
    pub mode: Mode,
    /// The bridge's speed scale (the separation monitor's, 1 without it).
    pub speed_scale: f64,
}

impl RobotFeedback {
    /// The feedback of a bridge cycle whose robot measured its flange at `ee` and its joints
    /// at `q`.
    pub fn from_bridge(out: &BridgeOutput, ee: Vector3<f64>, q: [f64; 7]) -> Self {
        Self {
            ee,
            q,
            mode: out.mode,
            speed_scale: out.speed_scale(),
        }
    }
}

/// The cap the bridge's verdict puts on alpha (see the module docs).
pub fn speed_cap(mode: Mode, speed_scale: f64) -> f64 {
    match mode {
        Mode::Tracking => speed_scale,
        Mode::StaleSetpoint => 1.0,
        Mode::StaleObstacle | Mode::ProtectiveStop | Mode::ShieldBrake => 0.0,
    }
}

/// Rules of the stage (both in seconds).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StageRules {
    /// No estimate received for this long: cautious.
    pub stale_after_s: f64,
    /// A lost track is still avoided for this long.
    pub lost_hold_s: f64,
}

impl Default for StageRules {
    fn default() -> Self {
        Self {
            stale_after_s: 0.1,
            lost_hold_s: 1.0,
        }
    }
}

/// The planner stage.
#[derive(Debug)]
pub struct PlannerStage {
    /// The controller.
    pub controller: Controller,
    /// The planner (its state also serves the baselines' nominal path).
    pub planner: Planner,
    rules: StageRules,
    baseline: controllers::State,
    obstacles: Vec<ObstaclePoint>,
    newest: Option<(ObstacleEstimate, f64)>,
    lost_since: Option<f64>,
    last_valid: Option<ObstacleEstimate>,
    cautious: bool,
}

fn finite(e: &ObstacleEstimate) -> bool {
    e.mean.iter().all(|v| v.is_finite()) && e.cov.iter().all(|v| v.is_finite())
}

/// The estimate, its predictions and the person's capsules as obstacle points at `now`: an estimate held from the
/// past (a lost track, a silent stream) has aged by the time since it was made.
fn points(est: &ObstacleEstimate, now: f64, out: &mut Vec<ObstaclePoint>) {
    let age_s = est.age_s + (now - est.time).max(0.0);
    out.clear();
    if matches!(est.status, TrackStatus::Lost | TrackStatus::NoTrack) {
        // The hand's marker lost (or never seen), other body points tracked: their capsules.
        push_body(est, now, out);
        return;
    }
    out.push(ObstaclePoint {
        mean: est.mean,
        cov: est.cov,
        velocity: est.velocity,
        horizon_s: 0.0,
        age_s,
        capsule: None,
    });
    for p in est.predictions() {
        out.push(ObstaclePoint {
            mean: p.mean,
            cov: p.cov,
            velocity: est.velocity,
            horizon_s: p.horizon_s,
            age_s,
            capsule: None,
        });
    }
    push_body(est, now, out);
}

/// The person's capsules, now (the avoidance rules' input; eq. 5 and 8 keep the hand), aged
/// and uncertain as the oldest point they are built from (the hand's marker alone: the hand).
fn push_body(est: &ObstacleEstimate, now: f64, out: &mut Vec<ObstaclePoint>) {
    let (age, cov) = est
        .points
        .iter()
        .filter(|p| p.tracked())
        .map(|p| (p.age_s, p.cov))
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .unwrap_or((est.age_s, est.cov));
    let age_s = age + (now - est.time).max(0.0);
    for c in est.body.capsules() {
        out.push(ObstaclePoint {
            mean: c.a,
            cov,
            velocity: c.velocity,
            horizon_s: 0.0,
            age_s,
            capsule: Some(BodySegment {
                end: c.b,
                radius: c.radius,
            }),
        });
    }
}

impl PlannerStage {
    /// A stage around `planner`.
    pub fn new(controller: Controller, planner: Planner, rules: StageRules) -> Self {
        let cap = planner.config().max_obstacle_points;
        Self {
            controller,
            planner,
            rules,
            baseline: controllers::State::default(),
            obstacles: Vec::with_capacity(cap),
            newest: None,
            lost_since: None,
            last_valid: None,
            cautious: false,
        }
    }

    /// A new estimate, received at `received` (s).
    pub fn estimate(&mut self, est: &ObstacleEstimate, received: f64) {
        self.newest = Some((*est, received));
    }

    /// True while the obstacle stream is silent (set by the last [`Self::step`]).
    pub fn cautious(&self) -> bool {
        self.cautious
    }

    /// One step at `now` (s) over `dt` (s) with the robot's feedback (`None` before the first).
    pub fn step(&mut self, now: f64, robot: Option<&RobotFeedback>, dt: f64) -> Result<Output> {
        let fresh = self
            .newest
            .filter(|(_, rx)| now - rx <= self.rules.stale_after_s)
            .map(|(e, _)| e);
        self.cautious = fresh.is_none();
        let mut bridge_cap = robot.map_or(1.0, |r| speed_cap(r.mode, r.speed_scale));
        let usable = match fresh {
            None => {
                bridge_cap = 0.0;
                self.last_valid
            }
            Some(e) => match e.status {
                TrackStatus::Valid | TrackStatus::Coasting => {
                    self.lost_since = None;
                    self.last_valid = Some(e);
                    Some(e)
                }
                // The hand lost (or not seen yet), the rest of the person tracked: the body as
                // it is seen.
                TrackStatus::Lost | TrackStatus::NoTrack if !e.body.is_empty() => {
                    self.lost_since = None;
                    Some(e)
                }
                TrackStatus::Lost => {
                    let since = *self.lost_since.get_or_insert(now);
                    if now - since < self.rules.lost_hold_s {
                        self.last_valid
                    } else {
                        None
                    }
                }
                TrackStatus::NoTrack => None,
            },
        };
        let usable = usable.filter(finite);
        match &usable {
            Some(e) => points(e, now, &mut self.obstacles),
            None => self.obstacles.clear(),
        }
        controllers::step(
            self.controller,
            &mut self.planner,
            &mut self.baseline,
            &self.obstacles,
            usable.as_ref(),
            &RobotInput {
                ee_position: robot.map(|r| r.ee),
                joints: robot.map(|r| r.q),
            },
            dt,
            bridge_cap,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bridge_verdict_caps_alpha_by_one_rule() {
        assert_eq!(speed_cap(Mode::Tracking, 0.4), 0.4);
        assert_eq!(speed_cap(Mode::StaleSetpoint, 0.4), 1.0);
        assert_eq!(speed_cap(Mode::StaleObstacle, 1.0), 0.0);
        assert_eq!(speed_cap(Mode::ProtectiveStop, 1.0), 0.0);
    }

    #[test]
    fn a_body_tracked_without_its_hand_is_still_avoided() {
        let cell = crate::CellConfig::load(None).unwrap();
        let planner = crate::planner::planner_for(&cell, None).unwrap();
        let mut stage = PlannerStage::new(Controller::BsplineHmm, planner, StageRules::default());
        // The hand's marker long lost; an elbow and the neck tracked (their capsules).
        let mut e = crate::wire::estimate_from_msg(&msgs::ObstacleEstimate::default());
        e.status = TrackStatus::Lost;
        e.age_s = 3.0;
        e.mean = nalgebra::Vector3::new(0.5, 0.0, 0.3);
        let k = body::Point::RightElbow as usize;
        e.points[k].status = TrackStatus::Valid;
        e.points[k].age_s = 0.01;
        let mut seen = [None; body::POINTS];
        seen[k] = Some(body::infer::Seen {
            p: nalgebra::Vector3::new(0.7, 0.1, 0.3),
            v: nalgebra::Vector3::zeros(),
        });
        e.body = body::infer::Operator::default().assemble(&seen, true, 0.0);
        assert!(!e.body.is_empty());
        for t in [0.0, 2.0] {
            e.time = t;
            stage.estimate(&e, t);
            stage.step(t, None, 0.005).unwrap();
            // Long after any lost-track hold: the body's capsules alone, aged as the elbow.
            assert_eq!(stage.obstacles.len(), e.body.len());
            assert!(stage.obstacles.iter().all(|p| p.capsule.is_some()));
            assert!(
                stage
                    .obstacles
                    .iter()
                    .all(|p| (p.age_s - 0.01).abs() < 1e-12)
            );
        }
        // The hand tracked afresh, the elbow coasting on old frames: the capsules are as old
        // as the elbow, never as fresh as the hand.
        e.status = TrackStatus::Valid;
        e.age_s = 0.02;
        let w = body::Point::RightWrist as usize;
        e.points[w].status = TrackStatus::Valid;
        e.points[w].age_s = 0.02;
        e.points[k].status = TrackStatus::Coasting;
        e.points[k].age_s = 0.3;
        e.time = 2.2;
        stage.estimate(&e, 2.2);
        stage.step(2.2, None, 0.005).unwrap();
        let caps: Vec<_> = stage
            .obstacles
            .iter()
            .filter(|p| p.capsule.is_some())
            .collect();
        assert_eq!(caps.len(), e.body.len());
        assert!(caps.iter().all(|p| (p.age_s - 0.3).abs() < 1e-12));
        assert!(
            stage
                .obstacles
                .iter()
                .any(|p| p.capsule.is_none() && p.age_s == 0.02)
        );
        e.points[w] = perception::PointTrack::NONE;
        e.status = TrackStatus::Lost;
        e.age_s = 3.0;
        // Nothing tracked at all: nothing avoided once the hold is over.
        e.body = body::Body::EMPTY;
        for t in [2.5, 4.0] {
            e.time = t;
            stage.estimate(&e, t);
            stage.step(t, None, 0.005).unwrap();
        }
        assert!(stage.obstacles.is_empty());
    }
}
