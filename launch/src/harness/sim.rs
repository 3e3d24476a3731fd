//! `hrc sim`: the simulated cell, perception, planner, bridge and simulated Panda in lockstep
//! under a virtual clock — the same stage objects the processes use, stepped by direct calls.
//!
//! One tick is 1 ms: (1) the true hand at `t`; the camera exposes the frames due and delivers
//! the observations whose latency has passed, into the tracker; (2) every `planner_period_s`
//! the tracker's estimate (with predictions) goes to the controller, which produces a setpoint;
//! (3) the bridge runs its 1 kHz cycle and the simulated Panda executes the command; (4) the
//! metrics see the true hand and the measured EE. Deterministic: no wall clock enters the loop
//! (only the planner's own compute-time measurement, which feeds nothing back).

use std::path::Path;

use anyhow::{Context, Result};
use nalgebra::Vector3;
use nodes::stages::bridge::BridgeStage;
use nodes::stages::controllers::{Controller, Output};
use nodes::stages::planner::{PlannerStage, RobotFeedback, StageRules};
use perception::{ObstacleEstimate, TrackStatus, Tracker};
use planner::Planner;
use robot_bridge::{Backend, BridgeConfig, Mode, ObstacleIn, SetpointIn, SsmConfig};
use sim_robot::camera::{CameraCounters, SimCamera};
use sim_robot::scenario::Scenario;
use sim_robot::{PandaConfig, SimBackend};
use vision::DetectCounters;

use super::metrics::{MetricsBuilder, RunMetrics};
use crate::ops::encode::RunEncoder;

/// Options of one run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimOptions {
    /// Controller.
    pub controller: Controller,
    /// Replace the scenario's `planner.xi`.
    pub xi: Option<f64>,
    /// Replace the scenario's seed.
    pub seed: Option<u64>,
    /// Switch the ISO/TS 15066 monitor in the bridge on.
    pub ssm: bool,
    /// Planner period (s).
    pub planner_period_s: f64,
    /// A lost track keeps the planner cautious (its last estimate is used) for this long (s).
    pub lost_hold_s: f64,
    /// Keep a trace row every this many ticks (0: no trace).
    pub trace_every: usize,
}

impl Default for SimOptions {
    fn default() -> Self {
        Self {
            controller: Controller::BsplineHmm,
            xi: None,
            seed: None,
            ssm: false,
            planner_period_s: 0.005,
            lost_hold_s: 1.0,
            trace_every: 10,
        }
    }
}

/// One row of the trace.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TraceRow {
    /// Time (s).
    pub t: f64,
    /// Measured EE (flange) position (m).
    pub ee: Vector3<f64>,
    /// Planner setpoint (m).
    pub setpoint: Vector3<f64>,
    /// True hand, if in the cell (m).
    pub hand: Option<Vector3<f64>>,
    /// Estimated hand, if tracked (m).
    pub hand_est: Option<Vector3<f64>>,
    /// Speed scale.
    pub alpha: f64,
    /// The HMM's speed demand (eq. 9).
    pub alpha_hat: f64,
    /// The stopping-distance rule's (§9).
    pub alpha_sep: f64,
    /// Its whole-arm part (§10).
    pub alpha_arm: f64,
    /// The command's offset from the deformed curve (evasion, guard; m).
    pub offset: Vector3<f64>,
    /// HMM state.
    pub state: usize,
    /// Bridge mode.
    pub mode: Mode,
    /// Measured joints (rad).
    pub q: [f64; 7],
    /// The true hand's gap to the arm (m) and the capsule nearest it, if a hand is in the cell.
    pub arm: Option<(f64, usize)>,
}

/// Result of a run.
#[derive(Debug, Clone)]
pub struct SimRun {
    /// The metrics (`docs/design.md` §7).
    pub metrics: RunMetrics,
    /// Whether the run counts as passed: safe, and done within the budget after the hand left.
    pub passed: bool,
    /// Trace rows.
    pub trace: Vec<TraceRow>,
    /// The nominal path, sampled (for plots).
    pub nominal_path: Vec<Vector3<f64>>,
    /// Simulated seconds.
    pub simulated_s: f64,
    /// Wall-clock seconds the run took (not part of the deterministic result).
    pub wall_s: f64,
    /// What the camera did with its frames.
    pub camera: CameraCounters,
    /// The detector's counters, when the camera renders.
    pub detector: Option<DetectCounters>,
}

/// The metrics of a run of `sc` (`docs/design.md` §7) against `planner`'s nominal path, and that path
/// sampled (401 points).
pub fn metrics_for(planner: &Planner, sc: &Scenario) -> (MetricsBuilder, Vec<Vector3<f64>>) {
    let basis = planner.basis();
    let ctrl = planner.nominal_control_points();
    let path: Vec<Vector3<f64>> = (0..=400)
        .map(|i| basis.eval(ctrl, i as f64 / 400.0).p)
        .collect();
    let m = MetricsBuilder::new(&path, basis.arc_length(ctrl), sc.nominal_task_time_s())
        .with_arm(sc.robot.arm());
    (m, path)
}

/// Whether a run passed: safe, and done within the scenario's budget after the later of the
/// hand leaving (`hand_left`, s) and the nominal end of the task.
pub fn passed(sc: &Scenario, hand_left: f64, m: &RunMetrics, done_at: Option<f64>) -> bool {
    let deadline = hand_left.max(sc.nominal_task_time_s()) + sc.completion_budget_s;
    m.safe() && done_at.is_some_and(|d| d <= deadline)
}

/// Run a scenario (its file's folder resolves replay files).
pub fn run(sc: &Scenario, base_dir: &Path, opts: &SimOptions) -> Result<SimRun> {
    run_recorded(sc, base_dir, opts, None)
}

/// The virtual clock's stamp of scenario time `t` (ns; from 1 s, as a zero stamp means "not
/// passed").
pub fn virtual_ns(t: f64) -> u64 {
    1_000_000_000 + (t * 1e9).round() as u64
}

/// The lockstep run's messages as the processes would publish them, into a recording.
struct Taps<'a> {
    enc: &'a mut RunEncoder,
    seq: [u64; 6],
}

impl Taps<'_> {
    fn header(&mut self, i: usize) -> msgs::Header {
        self.seq[i] += 1;
        msgs::Header::new(self.seq[i] - 1)
    }
}

/// Run a scenario and record every stage's messages into `enc` (the recorder's channels, on the
/// virtual clock: [`virtual_ns`]).
pub fn run_recorded(
    sc: &Scenario,
    base_dir: &Path,
    opts: &SimOptions,
    enc: Option<&mut RunEncoder>,
) -> Result<SimRun> {
    let mut taps = enc.map(|enc| Taps { enc, seq: [0; 6] });
    let wall = std::time::Instant::now();
    let dt = 1e-3;
    let seed = opts.seed.unwrap_or(sc.seed);
    let hand = sc.hand_trajectory(base_dir).map_err(anyhow::Error::msg)?;
    let mut camera = SimCamera::with_source(sc.camera, &sc.vision, seed)
        .map_err(anyhow::Error::msg)
        .context("camera")?;
    let mut tracker = Tracker::new(sc.perception.clone())?;
    let planner = nodes::planner::planner_for(sc, opts.xi)?;
    // The robot starts at rest on the task's first point (flange pointing down, as in the ready
    // pose), the joints found by inverse kinematics from the ready pose.
    let first = planner.last().position;
    let mut robot = SimBackend::new(PandaConfig::resting_at(&first)?);
    let start = robot.read()?;
    let bridge_cfg = BridgeConfig {
        ssm: SsmConfig {
            enabled: opts.ssm,
            ..SsmConfig::default()
        },
        tool: sc.robot.tool(),
        ..BridgeConfig::default()
    };
    let mut bridge = BridgeStage::new(bridge_cfg, start).map_err(anyhow::Error::msg)?;
    let ticks_per_plan = ((opts.planner_period_s / dt).round() as usize).max(1);
    let plan_dt = ticks_per_plan as f64 * dt;
    let (mut metrics, nominal_path) = metrics_for(&planner, sc);
    let mut trace = Vec::new();
    let max_ticks = (sc.max_duration_s / dt).round() as usize;
    let mut done_at: Option<f64> = None;
    let mut ee = start.pose.translation.vector;
    let mut q = start.q;
    let mut setpoint = Output::from(planner.last());
    let rules = StageRules {
        lost_hold_s: opts.lost_hold_s,
        ..StageRules::default()
    };
    let mut stage = PlannerStage::new(opts.controller, planner, rules);
    let mut last_est: Option<ObstacleEstimate> = None;
    let mut ticks = 0;
    for k in 0..max_ticks {
        ticks = k + 1;
        let t = k as f64 * dt;
        let hand_now = hand.at(t);
        let now = virtual_ns(t);
        while let Some(d) = camera.poll(t, |tc| hand.at(tc)) {
            let _ = tracker.observe(&d.obs, t); // refused input is counted by the tracker
            if let Some(tp) = &mut taps {
                let seq = tp.header(0).seq;
                let capture = virtual_ns(d.obs.capture_time);
                let m = nodes::sim_cell::marker_msg(&d.obs.position_cam, capture, now, seq);
                tp.enc.marker(&m, now);
            }
        }
        let mut new_setpoint = None;
        if k % ticks_per_plan == 0 {
            let est = tracker.estimate(t)?;
            stage.estimate(&est, t);
            // The bridge's verdict goes back to the planner with the robot state: when the
            // monitor slows or stops the robot, the phase slows with it (it never speeds up).
            let feedback = RobotFeedback::from_bridge(bridge.bridge().last(), ee, q);
            setpoint = stage.step(t, Some(&feedback), plan_dt)?;
            metrics.planner_step(&setpoint);
            // Done when the planner has finished every pass and the robot is on the goal.
            if setpoint.done && done_at.is_none() && (ee - setpoint.position).norm() < 5e-3 {
                done_at = Some(t);
            }
            new_setpoint = Some(SetpointIn {
                stamp: t,
                position: setpoint.position,
                velocity: setpoint.velocity,
            });
            if let Some(tp) = &mut taps {
                let mut m = nodes::wire::estimate_to_msg(&est);
                m.header = tp.header(1);
                m.header.stamp(msgs::Stage::PerceptionOut, now);
                tp.enc.obstacle(&m, now);
                let mut m = nodes::planner::setpoint_msg(&setpoint, &stage);
                m.header = tp.header(2);
                m.header.stamp(msgs::Stage::PlannerIn, now);
                m.header.stamp(msgs::Stage::PlannerOut, now);
                tp.enc.setpoint(&m, now);
            }
            last_est = Some(est);
        }
        let obstacle_msg = last_est.map(|e| ObstacleIn {
            stamp: e.time,
            hand: matches!(e.status, TrackStatus::Valid | TrackStatus::Coasting).then_some(e.mean),
        });
        let c = bridge.cycle(t, new_setpoint.as_ref(), obstacle_msg.as_ref(), &mut robot)?;
        if c.limit_violation {
            metrics.limit_violation();
            tracing::warn!(t, motion = ?c.out.motion, "the command broke the Panda's Cartesian limits");
        }
        if let Some(e) = &c.robot_error {
            metrics.limit_violation();
            tracing::warn!(t, "the simulated Panda refused the command: {e}");
        }
        ee = c.measured.pose.translation.vector;
        q = c.measured.q;
        if let Some(tp) = &mut taps {
            let mut header = tp.header(3);
            header.stamp(msgs::Stage::BridgeIn, now);
            header.stamp(msgs::Stage::BridgeOut, now);
            let cmd = msgs::RobotCommand {
                header,
                o_t_ee: c.out.o_t_ee,
                cycle: k as u64 + 1,
                flags: 0,
                reserved: 0,
            };
            tp.enc.command(&cmd, now);
            let mut h = tp.header(4);
            h.stamp(msgs::Stage::BridgeOut, now);
            // A lockstep cycle starts on its deadline.
            let st = nodes::robot_bridge::state_msg(&c, &bridge, h, now, 0);
            tp.enc.state(&st, now);
            let mut truth = nodes::sim_cell::truth_msg(
                now,
                t,
                hand_now,
                &ee,
                &q,
                hand.window().is_none_or(|w| t > w.1),
                done_at.is_some_and(|d| t - d > 0.5),
            );
            truth.header.seq = tp.header(5).seq;
            tp.enc.truth(&truth, now);
            tp.enc.tick(now);
        }
        metrics.tick(t, &ee, Some(&c.measured.q), hand_now.as_ref());
        if opts.trace_every > 0 && k % opts.trace_every == 0 {
            trace.push(TraceRow {
                t,
                ee,
                setpoint: setpoint.position,
                hand: hand_now,
                hand_est: last_est
                    .filter(|e| e.status != TrackStatus::NoTrack)
                    .map(|e| e.mean),
                alpha: setpoint.alpha,
                alpha_hat: stage.planner.last().alpha_hat,
                alpha_sep: stage.planner.last().alpha_sep,
                alpha_arm: stage.planner.last().alpha_arm,
                offset: stage.planner.last().offset,
                state: setpoint.state,
                mode: c.out.mode,
                q: c.measured.q,
                arm: hand_now.map(|h| {
                    let a = sc
                        .robot
                        .arm()
                        .place(&panda::kinematics::Joints::from_row_slice(&c.measured.q));
                    let p = a.closest(&h, super::metrics::HAND_RADIUS_M);
                    (p.gap, p.link)
                }),
            });
        }
        // Done: every pass finished and the robot has settled on the goal.
        if done_at.is_some_and(|d| t - d > 0.5) {
            break;
        }
    }
    let simulated_s = ticks as f64 * dt;
    let hand_left = hand.window().map_or(0.0, |w| w.1);
    let metrics = metrics.finish(done_at, simulated_s);
    let passed = passed(sc, hand_left, &metrics, done_at);
    Ok(SimRun {
        metrics,
        passed,
        trace,
        nominal_path,
        simulated_s,
        wall_s: wall.elapsed().as_secs_f64(),
        camera: *camera.counters(),
        detector: camera.rendered().map(|r| *r.counters()),
    })
}
