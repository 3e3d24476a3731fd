//! The controllers the planner stage can run (`docs/design.md` §5.2): the paper's method
//! and three baselines, all on the same path and timing (the planner with an external cap on
//! `alpha`, without obstacles, so without deformation), plus `none`.
//!
//! * `bspline-hmm`: the planner with the obstacle points (deformation and HMM slowing, `xi`).
//! * `ssm-stop`: ISO/TS 15066 speed and separation monitoring as a controller: the speed towards
//!   the hand limited to `sqrt((a T_r)² + 2 a d_free) − a T_r`, a protective stop inside `S_p`.
//! * `potential-field`: Khatib repulsion `eta (1/rho − 1/rho_0) / rho²` inside `rho_0` offsets
//!   the nominal point, against an attraction (stiffness) back to it; no slowing.
//! * `servo-scale`: MoveIt Servo style slow-down `exp(k (d − d_thr))`, a stop below `d_stop`.
//! * `none`: the nominal task, blind.

use anyhow::Result;
use nalgebra::Vector3;
use perception::{ObstacleEstimate, TrackStatus};
use planner::{ObstaclePoint, Planner, RobotInput, Setpoint};
use robot_bridge::SsmConfig;
use serde::{Deserialize, Serialize};

/// Which controller.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Hash,
    PartialOrd,
    Ord,
    Serialize,
    Deserialize,
    clap::ValueEnum,
)]
#[serde(rename_all = "kebab-case")]
pub enum Controller {
    /// The paper's B-spline + HMM planner.
    BsplineHmm,
    /// Speed and separation monitoring, stop only.
    SsmStop,
    /// Khatib potential field.
    PotentialField,
    /// MoveIt Servo style exponential slow-down.
    ServoScale,
    /// No reaction to the hand.
    None,
}

impl Controller {
    /// Name as on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Controller::BsplineHmm => "bspline-hmm",
            Controller::SsmStop => "ssm-stop",
            Controller::PotentialField => "potential-field",
            Controller::ServoScale => "servo-scale",
            Controller::None => "none",
        }
    }

    /// Every controller.
    pub const ALL: [Controller; 5] = [
        Controller::BsplineHmm,
        Controller::SsmStop,
        Controller::PotentialField,
        Controller::ServoScale,
        Controller::None,
    ];
}

/// Parameters of the baselines.
pub mod params {
    /// Potential field: influence distance `rho_0` (m).
    pub const PF_RHO0: f64 = 0.3;
    /// Potential field: gain `eta` (N m).
    pub const PF_ETA: f64 = 0.015;
    /// Potential field: attraction stiffness (N/m): offset = F / k.
    pub const PF_K_ATT: f64 = 100.0;
    /// Potential field: largest offset (m).
    pub const PF_MAX_OFFSET: f64 = 0.25;
    /// Potential field: time constant of the offset (s).
    pub const PF_TAU: f64 = 0.1;
    /// Servo scale: full speed beyond this distance (m).
    pub const SERVO_D_THR: f64 = 0.35;
    /// Servo scale: steepness (1/m).
    pub const SERVO_K: f64 = 12.0;
    /// Servo scale: stop below this distance (m).
    pub const SERVO_D_STOP: f64 = 0.10;
}

/// The controller's output for one planner period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Output {
    /// Commanded position (m).
    pub position: Vector3<f64>,
    /// Commanded velocity (m/s).
    pub velocity: Vector3<f64>,
    /// Speed scale applied.
    pub alpha: f64,
    /// The controller's own speed demand before rate limits (`alpha_hat` for the planner).
    pub alpha_hat: f64,
    /// HMM state (the planner's, also for the baselines).
    pub state: usize,
    /// Every pass done.
    pub done: bool,
    /// Compute time of the controller step (ns).
    pub compute_ns: u64,
}

impl From<&Setpoint> for Output {
    fn from(s: &Setpoint) -> Self {
        Self {
            position: s.position,
            velocity: s.velocity,
            alpha: s.alpha,
            alpha_hat: s.alpha_hat,
            state: s.state,
            done: s.done,
            compute_ns: s.compute_ns,
        }
    }
}

/// State a baseline keeps between steps.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct State {
    offset: Vector3<f64>,
}

/// One controller step. `bridge_cap` is the speed scale the bridge reports (its safety
/// monitor and watchdog); every controller's `alpha` is capped by it.
#[allow(clippy::too_many_arguments)]
pub fn step(
    controller: Controller,
    planner: &mut Planner,
    state: &mut State,
    obstacles: &[ObstaclePoint],
    hand: Option<&ObstacleEstimate>,
    robot: &RobotInput,
    dt: f64,
    bridge_cap: f64,
) -> Result<Output> {
    let ee = robot.ee_position.unwrap_or_else(|| planner.last().position);
    let t0 = std::time::Instant::now();
    let out = match controller {
        Controller::BsplineHmm => {
            Output::from(planner.step_capped(obstacles, robot, dt, bridge_cap)?)
        }
        Controller::None => Output::from(planner.step_capped(&[], robot, dt, bridge_cap)?),
        Controller::SsmStop => {
            // The monitor's rule on the whole arm at the measured joints (the flange without).
            let ssm = SsmConfig {
                enabled: true,
                ..SsmConfig::default()
            };
            // The monitor's person: the body, or the hand's sphere while it is tracked.
            let person = hand.and_then(|h| {
                let tracked = matches!(h.status, TrackStatus::Valid | TrackStatus::Coasting);
                ssm.person(&h.body, tracked.then_some(&h.mean))
            });
            let cap = person.map_or(1.0, |person| {
                ssm.evaluate_body_robot(
                    &person,
                    planner.arm_model(),
                    robot.joints.as_ref(),
                    None,
                    &ee,
                    &planner.last().velocity,
                )
                .speed_scale
            });
            let mut o = Output::from(planner.step_capped(&[], robot, dt, cap.min(bridge_cap))?);
            o.alpha_hat = cap;
            o
        }
        Controller::ServoScale => {
            use params::*;
            let cap = hand.map_or(1.0, |h| {
                let d = (h.mean - ee).norm();
                if d < SERVO_D_STOP {
                    0.0
                } else {
                    (SERVO_K * (d - SERVO_D_THR)).exp().min(1.0)
                }
            });
            let mut o = Output::from(planner.step_capped(&[], robot, dt, cap.min(bridge_cap))?);
            o.alpha_hat = cap;
            o
        }
        Controller::PotentialField => {
            use params::*;
            let mut o = Output::from(planner.step_capped(&[], robot, dt, bridge_cap)?);
            let x = o.position + state.offset;
            let force = hand.map_or(Vector3::zeros(), |h| {
                let e = x - h.mean;
                let rho = e.norm().max(1e-3);
                if rho >= PF_RHO0 {
                    Vector3::zeros()
                } else {
                    e / rho * (PF_ETA * (1.0 / rho - 1.0 / PF_RHO0) / (rho * rho))
                }
            });
            let target = force / PF_K_ATT;
            let target = if target.norm() > PF_MAX_OFFSET {
                target * (PF_MAX_OFFSET / target.norm())
            } else {
                target
            };
            let rate = (target - state.offset) / PF_TAU;
            state.offset += rate * dt;
            o.position += state.offset;
            o.velocity += rate;
            o
        }
    };
    Ok(Output {
        compute_ns: t0.elapsed().as_nanos() as u64,
        ..out
    })
}
