//! `hrc node planner`: obstacle estimates and robot state in, setpoints out (`docs/design.md`
//! §3). Wakes on every estimate (iceoryx2 event), so a new hand position reaches the bridge
//! within one hop, and otherwise every `period_s` (the lockstep simulation's planner period).
//! The stage's rules ([`crate::stages::planner`]) decide what a silent obstacle stream and the
//! bridge's verdict mean; [`PlannerProcess`] is the stage behind its messages, and [`run`] the
//! iceoryx2 wiring around it.

use std::time::Duration;

use anyhow::{Context, Result};
use iceoryx2::prelude::*;
use msgs::clock::{now_ns, ns_to_s};
use msgs::ipc::{Ipc, Svc};
use msgs::{Header, Stage, topics};
use nalgebra::Vector3;
use planner::{Planner, PlannerConfig};
use serde::Deserialize;

use crate::cell::CellConfig;
use crate::common::Common;
use crate::stages::controllers::{Controller, Output};
use crate::stages::planner::{PlannerStage, RobotFeedback, StageRules};
use crate::wire;

/// `[planner]` process settings.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerNodeConfig {
    /// Controller (`bspline-hmm` is the paper's method; the others are baselines).
    pub controller: Controller,
    /// Replace the cell's xi (checked with the rest of the planner configuration).
    pub xi: Option<f64>,
    /// Step at least this often (s).
    pub period_s: f64,
    /// Obstacle stream silent this long → cautious (s).
    pub stale_after_s: f64,
    /// A lost track is still avoided for this long (s).
    pub lost_hold_s: f64,
    /// Real-time settings.
    pub rt: msgs::rt::RtConfig,
}

impl Default for PlannerNodeConfig {
    fn default() -> Self {
        let rules = StageRules::default();
        Self {
            controller: Controller::BsplineHmm,
            xi: None,
            period_s: 0.005,
            stale_after_s: rules.stale_after_s,
            lost_hold_s: rules.lost_hold_s,
            rt: Default::default(),
        }
    }
}

impl PlannerNodeConfig {
    /// Check the process's own fields (the planner's are checked by [`PlannerConfig`]).
    pub fn validate(&self) -> Result<()> {
        let pos = |v: f64, max: f64| v.is_finite() && v > 0.0 && v <= max;
        anyhow::ensure!(pos(self.period_s, 0.1), "period_s must be in (0, 0.1] s");
        anyhow::ensure!(
            pos(self.stale_after_s, 5.0),
            "stale_after_s must be in (0, 5] s"
        );
        anyhow::ensure!(
            self.lost_hold_s.is_finite() && self.lost_hold_s >= 0.0,
            "lost_hold_s must be ≥ 0"
        );
        Ok(())
    }

    /// The stage's rules from these settings.
    pub fn rules(&self) -> StageRules {
        StageRules {
            stale_after_s: self.stale_after_s,
            lost_hold_s: self.lost_hold_s,
        }
    }
}

/// The planner configuration in force: the cell's, with the process's `xi` override,
/// validated in one place ([`PlannerConfig::validate`]).
pub fn planner_config(base: &PlannerConfig, xi: Option<f64>) -> Result<PlannerConfig> {
    let mut cfg = base.clone();
    if let Some(x) = xi {
        cfg.xi = x;
    }
    cfg.validate().context("planner settings")?;
    Ok(cfg)
}

fn fill(msg: &mut msgs::Setpoint, p: &Planner) {
    let sp = p.last();
    msg.acceleration = sp.acceleration.into();
    msg.s = sp.s;
    msg.progress = sp.progress;
    msg.pass = sp.pass;
    let n = sp.transitions.len().min(msgs::MAX_TRANSITIONS);
    msg.transitions[..n].copy_from_slice(&sp.transitions[..n]);
    msg.n_states = n as u32;
    let n = sp.displacements.len().min(msgs::MAX_CONTROL_POINTS);
    for (d, s) in msg.displacements[..n].iter_mut().zip(&sp.displacements) {
        *d = (*s).into();
    }
    msg.n_control = n as u32;
}

/// The stage's output `o` as the setpoint payload (no stamps yet): the command, the speed
/// scale and the HMM's state, the transition probabilities and the control points'
/// displacements. The process and `hrc sim --mcap` build it here.
pub fn setpoint_msg(o: &Output, stage: &PlannerStage) -> msgs::Setpoint {
    let mut msg = msgs::Setpoint {
        header: Header::new(0),
        position: o.position.into(),
        velocity: o.velocity.into(),
        alpha: o.alpha,
        alpha_hat: o.alpha_hat,
        state: o.state as u32,
        done: o.done as u32,
        compute_ns: o.compute_ns,
        cautious: stage.cautious() as u32,
        ..Default::default()
    };
    fill(&mut msg, &stage.planner);
    msg
}

/// The robot's feedback as the bridge process publishes it.
pub fn feedback_from_state(s: &msgs::RobotState) -> RobotFeedback {
    RobotFeedback {
        ee: Vector3::new(s.o_t_ee[12], s.o_t_ee[13], s.o_t_ee[14]),
        q: s.q,
        mode: wire::mode_from_code(s.mode),
        speed_scale: s.speed_scale,
    }
}

/// The planner stage behind its messages: what the process does on a wake-up, without the
/// transport (so a test can drive it with the lockstep simulation's inputs).
#[derive(Debug)]
pub struct PlannerProcess {
    /// The stage.
    pub stage: PlannerStage,
    period_ns: u64,
    newest: Option<(msgs::Header, u64)>,
    fresh: bool,
    robot: Option<RobotFeedback>,
    last_step: Option<u64>,
}

impl PlannerProcess {
    /// A process around `stage` that steps at least every `period_s`.
    pub fn new(stage: PlannerStage, period_s: f64) -> Self {
        Self {
            stage,
            period_ns: (period_s * 1e9) as u64,
            newest: None,
            fresh: false,
            robot: None,
            last_step: None,
        }
    }

    /// An estimate received at `rx_ns`.
    pub fn on_estimate(&mut self, e: &msgs::ObstacleEstimate, rx_ns: u64) {
        self.stage
            .estimate(&wire::estimate_from_msg(e), ns_to_s(rx_ns));
        self.newest = Some((e.header, rx_ns));
        self.fresh = true;
    }

    /// The bridge's newest state.
    pub fn on_state(&mut self, s: &msgs::RobotState) {
        self.robot = Some(feedback_from_state(s));
    }

    /// A wake-up at `now_ns`: the setpoint to publish when a step is due (a new estimate, or
    /// a period since the last step), stamped up to `PlannerIn`.
    pub fn wake(&mut self, now_ns: u64) -> Result<Option<msgs::Setpoint>> {
        let due = self
            .last_step
            .is_none_or(|l| now_ns.saturating_sub(l) + self.period_ns / 10 >= self.period_ns);
        if !(self.fresh || due) {
            return Ok(None);
        }
        let dt = self.last_step.map_or(ns_to_s(self.period_ns), |l| {
            ns_to_s(now_ns - l).clamp(1e-4, 0.05)
        });
        self.last_step = Some(now_ns);
        let o = self.stage.step(ns_to_s(now_ns), self.robot.as_ref(), dt)?;
        let mut msg = setpoint_msg(&o, &self.stage);
        match (&self.newest, std::mem::take(&mut self.fresh)) {
            (Some((h, rx)), true) => {
                msg.header.inherit(h);
                msg.header.stamp(Stage::PlannerIn, *rx);
            }
            _ => msg.header.stamp(Stage::PlannerIn, now_ns),
        }
        Ok(Some(msg))
    }
}

/// The planner of a cell: its task and planner settings (`xi` replaced when given), its
/// robot's arm model with the tool and its workspace box. The lockstep simulation and the
/// process both build it here.
pub fn planner_for(cell: &CellConfig, xi: Option<f64>) -> Result<Planner> {
    let mut planner = Planner::new(planner_config(&cell.planner, xi)?, cell.task.clone())?;
    planner.set_arm_model(cell.robot.arm());
    planner.set_workspace(cell.workspace);
    Ok(planner)
}

/// The planner stage of a cell.
pub fn stage(cfg: &PlannerNodeConfig, cell: &CellConfig) -> Result<PlannerStage> {
    Ok(PlannerStage::new(
        cfg.controller,
        planner_for(cell, cfg.xi)?,
        cfg.rules(),
    ))
}

/// Run the planner until a termination signal arrives.
pub fn run(common: &Common) -> Result<()> {
    let cfg: PlannerNodeConfig = common.config()?;
    cfg.validate()?;
    crate::common::apply_rt(&cfg.rt)?;
    let cell = common.cell()?;
    let mut process = PlannerProcess::new(stage(&cfg, &cell)?, cfg.period_s);
    let ipc = Ipc::new("planner", &common.prefix)?;
    let obstacles = ipc.subscriber(topics::OBSTACLE, 16, true)?;
    let states = ipc.subscriber(topics::STATE, 1, false)?;
    let mut out = ipc.publisher(topics::SETPOINT)?;
    let waitset = WaitSetBuilder::new().create::<Svc>().context("WaitSet")?;
    let on_obstacle = waitset
        .attach_notification(obstacles.listener().context("obstacle listener")?)
        .context("attaching the obstacle listener")?;
    let _tick = waitset
        .attach_interval(Duration::from_secs_f64(cfg.period_s / 5.0))
        .context("attaching the interval")?;
    let mut was_cautious = false;
    tracing::info!(controller = ?cfg.controller, "planner up");
    msgs::health::ready("planner up");
    let step = |woke_on_obstacle: bool| -> Result<bool> {
        if woke_on_obstacle {
            obstacles.clear_events();
        }
        while let Some(e) = obstacles.receive()? {
            process.on_estimate(&e, now_ns());
        }
        if let Some(s) = states.latest()? {
            process.on_state(&s);
        }
        let Some(mut msg) = process.wake(now_ns())? else {
            return Ok(true);
        };
        match (process.stage.cautious(), was_cautious) {
            (true, false) => tracing::warn!("obstacle stream silent: cautious (holding the phase)"),
            (false, true) => tracing::info!("obstacle stream back"),
            _ => {}
        }
        was_cautious = process.stage.cautious();
        msg.header.stamp(Stage::PlannerOut, now_ns());
        out.send(msg)?;
        Ok(true)
    };
    let r = crate::common::drive(&waitset, &on_obstacle, step)?;
    tracing::info!(?r, "planner stopped");
    Ok(())
}
