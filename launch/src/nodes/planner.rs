//! `hrc node planner`: obstacle estimates and robot state in, setpoints out (DESIGN §3). Wakes
//! on every estimate (iceoryx2 event), so a new hand position reaches the bridge within one
//! hop, and otherwise every `period_s` (the lockstep simulation's planner period). Without
//! estimates for `stale_after_s` the stage turns cautious: it holds the phase (the robot stops
//! on its path) until perception is back.

use std::time::Duration;

use anyhow::{Context, Result};
use iceoryx2::prelude::*;
use msgs::clock::{now_ns, ns_to_s};
use msgs::ipc::{Ipc, Svc};
use msgs::{Header, Stage, bridge_mode, topics};
use nalgebra::Vector3;
use planner::Planner;
use serde::Deserialize;

use super::Common;
use crate::baselines::Controller;
use crate::stage::PlannerStage;
use crate::wire;

/// `[planner]` process settings.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerNodeConfig {
    /// Controller (`bspline-hmm` is the paper's method; the others are baselines).
    pub controller: Controller,
    /// Replace the scenario's xi.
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
        Self {
            controller: Controller::BsplineHmm,
            xi: None,
            period_s: 0.005,
            stale_after_s: 0.1,
            lost_hold_s: 1.0,
            rt: Default::default(),
        }
    }
}

impl PlannerNodeConfig {
    fn validate(&self) -> Result<()> {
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
        if let Some(xi) = self.xi {
            anyhow::ensure!((0.0..=1.0).contains(&xi), "xi must be in [0, 1], got {xi}");
        }
        Ok(())
    }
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

/// Run the planner until a termination signal arrives.
pub fn run(common: &Common) -> Result<()> {
    let cfg: PlannerNodeConfig = common.config()?;
    cfg.validate()?;
    super::apply_rt(&cfg.rt)?;
    let (sc, _) = common.scenario()?;
    let mut pcfg = sc.planner.clone();
    if let Some(xi) = cfg.xi {
        pcfg.xi = xi;
    }
    pcfg.validate().context("planner settings")?;
    let planner = Planner::new(pcfg, sc.task.clone())?;
    let mut stage = PlannerStage::new(cfg.controller, planner, cfg.lost_hold_s);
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
    let period_ns = (cfg.period_s * 1e9) as u64;
    let mut last_est: Option<(msgs::ObstacleEstimate, u64)> = None;
    let mut last_step: Option<u64> = None;
    let mut ee: Option<Vector3<f64>> = None;
    let mut cap = 1.0;
    let mut cautious_since: Option<u64> = None;
    tracing::info!(controller = ?cfg.controller, "planner up");
    let step = |woke_on_obstacle: bool| -> Result<bool> {
        if woke_on_obstacle {
            obstacles.clear_events();
        }
        let mut fresh = false;
        while let Some(e) = obstacles.receive()? {
            last_est = Some((e, now_ns()));
            fresh = true;
        }
        if let Some(s) = states.latest()? {
            ee = Some(Vector3::new(s.o_t_ee[12], s.o_t_ee[13], s.o_t_ee[14]));
            cap = match s.mode {
                bridge_mode::TRACKING => s.speed_scale,
                // The bridge waits for us (start-up, or a restarted planner).
                bridge_mode::STALE_SETPOINT => 1.0,
                _ => 0.0,
            };
        }
        let now = now_ns();
        let due = last_step.is_none_or(|l| now.saturating_sub(l) + period_ns / 10 >= period_ns);
        if !(fresh || due) {
            return Ok(true);
        }
        let dt = last_step.map_or(cfg.period_s, |l| ns_to_s(now - l).clamp(1e-4, 0.05));
        last_step = Some(now);
        let stale = last_est
            .as_ref()
            .is_none_or(|(_, rx)| ns_to_s(now.saturating_sub(*rx)) > cfg.stale_after_s);
        let est = if stale {
            None
        } else {
            last_est.as_ref().map(|(e, _)| wire::estimate_from_msg(e))
        };
        match (stale, cautious_since) {
            (true, None) => {
                cautious_since = Some(now);
                tracing::warn!("obstacle stream silent: cautious (holding the phase)");
            }
            (false, Some(_)) => {
                cautious_since = None;
                tracing::info!("obstacle stream back");
            }
            _ => {}
        }
        let o = stage.step(ns_to_s(now), est.as_ref(), ee, dt, cap)?;
        let mut msg = msgs::Setpoint {
            header: Header::new(0),
            position: o.position.into(),
            velocity: o.velocity.into(),
            alpha: o.alpha,
            alpha_hat: o.alpha_hat,
            state: o.state as u32,
            done: o.done as u32,
            compute_ns: o.compute_ns,
            cautious: stale as u32,
            ..Default::default()
        };
        fill(&mut msg, &stage.planner);
        if let (Some((e, rx)), true) = (&last_est, fresh) {
            msg.header.inherit(&e.header);
            msg.header.stamp(Stage::PlannerIn, *rx);
        } else {
            msg.header.stamp(Stage::PlannerIn, now);
        }
        msg.header.stamp(Stage::PlannerOut, now_ns());
        out.send(msg)?;
        Ok(true)
    };
    let r = super::drive(&waitset, &on_obstacle, step)?;
    tracing::info!(?r, "planner stopped");
    Ok(())
}
