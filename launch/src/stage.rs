//! The planner stage as both the lockstep simulation (`hrc sim`) and the planner process run
//! it: from the newest obstacle estimate (or none, when perception is silent) and the robot
//! state to a setpoint, with the same rules in both, so the two agree.
//!
//! What the controller may treat as the hand: a valid or coasting track; a lost track for
//! `lost_hold_s` (a hand that vanished near the robot is not "no hand"). With no estimate at all
//! (the perception process is gone) the stage is *cautious*: it keeps the last hand it knew and
//! holds the phase (alpha capped at 0) until estimates return.

use anyhow::Result;
use nalgebra::Vector3;
use perception::{ObstacleEstimate, TrackStatus};
use planner::{ObstaclePoint, Planner, RobotInput};

use crate::baselines::{self, Controller, Output};

/// The planner stage.
#[derive(Debug)]
pub struct PlannerStage {
    /// The controller.
    pub controller: Controller,
    /// The planner (its state also serves the baselines' nominal path).
    pub planner: Planner,
    baseline: baselines::State,
    obstacles: Vec<ObstaclePoint>,
    lost_since: Option<f64>,
    last_valid: Option<ObstacleEstimate>,
    lost_hold_s: f64,
}

fn finite(e: &ObstacleEstimate) -> bool {
    e.mean.iter().all(|v| v.is_finite()) && e.cov.iter().all(|v| v.is_finite())
}

fn points(est: &ObstacleEstimate, out: &mut Vec<ObstaclePoint>) {
    out.clear();
    out.push(ObstaclePoint {
        mean: est.mean,
        cov: est.cov,
    });
    for p in est.predictions() {
        out.push(ObstaclePoint {
            mean: p.mean,
            cov: p.cov,
        });
    }
}

impl PlannerStage {
    /// A stage around `planner`.
    pub fn new(controller: Controller, planner: Planner, lost_hold_s: f64) -> Self {
        Self {
            controller,
            planner,
            baseline: baselines::State::default(),
            obstacles: Vec::with_capacity(16),
            lost_since: None,
            last_valid: None,
            lost_hold_s,
        }
    }

    /// One step at `now` (s) over `dt` (s). `est` is the newest estimate, `None` when the
    /// obstacle stream is silent; `ee` the measured flange position; `bridge_cap` the speed
    /// scale the bridge reports.
    pub fn step(
        &mut self,
        now: f64,
        est: Option<&ObstacleEstimate>,
        ee: Option<Vector3<f64>>,
        dt: f64,
        mut bridge_cap: f64,
    ) -> Result<Output> {
        let usable = match est {
            None => {
                bridge_cap = 0.0;
                self.last_valid
            }
            Some(e) => match e.status {
                TrackStatus::Valid | TrackStatus::Coasting => {
                    self.lost_since = None;
                    self.last_valid = Some(*e);
                    Some(*e)
                }
                TrackStatus::Lost => {
                    let since = *self.lost_since.get_or_insert(now);
                    if now - since < self.lost_hold_s {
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
            Some(e) => points(e, &mut self.obstacles),
            None => self.obstacles.clear(),
        }
        baselines::step(
            self.controller,
            &mut self.planner,
            &mut self.baseline,
            &self.obstacles,
            usable.as_ref(),
            &RobotInput { ee_position: ee },
            dt,
            bridge_cap,
        )
    }
}
