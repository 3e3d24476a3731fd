//! The lockstep engine (`hrc sim`, `hrc eval`, `hrc tune`, the equivalence test): the simulated
//! cell, perception, planner, bridge and simulated Panda in one process under a virtual clock —
//! the same stage objects the processes use, stepped by direct calls, their messages built by
//! the same functions the processes build them with.
//!
//! One tick is 1 ms: (1) the true hand at `t`; the camera exposes the frames due and delivers
//! the observations whose latency has passed, into the tracker; (2) every `planner_period_s`
//! the tracker's estimate (with predictions) goes to the controller, which produces a setpoint;
//! (3) the bridge runs its 1 kHz cycle and the simulated Panda executes the command; (4) the
//! metrics see the true hand and the measured EE. Deterministic: no wall clock enters the loop
//! (only the planner's own compute-time measurement, which feeds nothing back).
//!
//! What the run shows the outside goes through a [`Tap`]: the messages the processes would
//! publish (a recording), and the deliveries a test may withhold (a silent stream).

use std::path::Path;

use anyhow::{Context, Result};
use nalgebra::Vector3;
use nodes::cell::CellConfig;
use nodes::stages::bridge::{BridgeStage, Cycle};
use nodes::stages::controllers::{Controller, Output};
use nodes::stages::planner::{PlannerStage, RobotFeedback, StageRules};
use perception::TrackStatus;
use planner::Planner;
use robot_bridge::{Backend, BridgeConfig, Mode, ObstacleIn, SetpointIn, SsmConfig};
use vision::DetectCounters;

use crate::camera::{CameraCounters, SimCamera};
use crate::judge::{Finish, SETTLE_S};
use crate::metrics::{HAND_RADIUS_M, MetricsBuilder, RunMetrics};
use crate::scenario::Scenario;
use crate::{PandaConfig, SimBackend};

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
    /// Switch the bridge's safety shield on, in this mode.
    pub shield: Option<robot_bridge::ShieldMode>,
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
            shield: None,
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
    /// The true body's gap to the arm (m), the body part and the robot capsule of it.
    pub body: Option<(f64, body::Part, usize)>,
    /// The perceived body's gap to the arm (m), if perception places one.
    pub est_body_gap: Option<f64>,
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

/// The metrics of a run in `cell` (`docs/design.md` §7) against `planner`'s nominal path, and
/// that path sampled (401 points).
pub fn metrics_for(planner: &Planner, cell: &CellConfig) -> (MetricsBuilder, Vec<Vector3<f64>>) {
    let basis = planner.basis();
    let ctrl = planner.nominal_control_points();
    let path: Vec<Vector3<f64>> = (0..=400)
        .map(|i| basis.eval(ctrl, i as f64 / 400.0).p)
        .collect();
    let m = MetricsBuilder::new(&path, basis.arc_length(ctrl), cell.nominal_task_time_s())
        .with_arm(cell.robot.arm());
    (m, path)
}

/// The true position of the marker on `point` (`Scenario::view_at`'s, as the camera sees it):
/// the scripted hand's for the right wrist while there is one, otherwise the person's point.
fn marker_truth(
    point: body::Point,
    hand: Option<Vector3<f64>>,
    person: Option<&body::Skeleton>,
) -> Option<Vector3<f64>> {
    match (point, person) {
        (body::Point::RightWrist, _) if hand.is_some() => hand,
        (point, Some(s)) => Some(s.at(point)),
        (_, None) => None,
    }
}

/// The virtual clock's stamp of scenario time `t` (ns; from 1 s, as a zero stamp means "not
/// passed").
pub fn virtual_ns(t: f64) -> u64 {
    1_000_000_000 + (t * 1e9).round() as u64
}

/// The bridge's settings of a run: the defaults with the monitor and the shield switched as
/// asked, in the cell (its tool and workspace box, `nodes::robot_bridge::bridge_config`).
pub fn bridge_config(
    cell: &CellConfig,
    ssm: bool,
    shield: Option<robot_bridge::ShieldMode>,
) -> BridgeConfig {
    let base = BridgeConfig {
        ssm: SsmConfig {
            enabled: ssm,
            ..SsmConfig::default()
        },
        shield: robot_bridge::ShieldConfig {
            enabled: shield.is_some(),
            mode: shield.unwrap_or_default(),
            ..robot_bridge::ShieldConfig::default()
        },
        ..BridgeConfig::default()
    };
    nodes::robot_bridge::bridge_config(&base, cell)
}

/// One bridge cycle as the tap sees it: the cycle and the messages the processes would publish
/// for it (command, state, ground truth), stamped on the virtual clock.
#[derive(Debug, Clone, Copy)]
pub struct CycleMsgs<'a> {
    /// The cycle.
    pub cycle: &'a Cycle,
    /// The command the bridge sent.
    pub command: msgs::RobotCommand,
    /// The bridge's published state.
    pub state: msgs::RobotState,
    /// The cell's ground truth.
    pub truth: msgs::GroundTruth,
}

/// What a run shows the outside: the messages the processes would publish (each at its
/// virtual-clock stamp `now`), and the deliveries between stages, which a tap may withhold to
/// make a stream fall silent. Every method defaults to "nothing to record, deliver".
pub trait Tap {
    /// Whether the tap wants the per-cycle messages ([`Tap::cycle`]); building them costs a
    /// little every 1 ms.
    fn records(&self) -> bool {
        false
    }
    /// A camera observation delivered to perception.
    fn marker(&mut self, _m: &msgs::MarkerObservation, _now: u64) {}
    /// Perception's estimate at scenario time `t`; false keeps it from the planner and the
    /// bridge.
    fn estimate(&mut self, _t: f64, _e: &msgs::ObstacleEstimate, _now: u64) -> bool {
        true
    }
    /// The planner's setpoint at `t`, computed from the robot's feedback `fb`; false keeps it
    /// from the bridge.
    fn setpoint(&mut self, _t: f64, _sp: &msgs::Setpoint, _fb: &RobotFeedback, _now: u64) -> bool {
        true
    }
    /// One bridge cycle's messages (only when [`Tap::records`]).
    fn cycle(&mut self, _c: &CycleMsgs<'_>, _now: u64) {}
}

/// A tap that records nothing and delivers everything.
#[derive(Debug, Default, Clone, Copy)]
pub struct NoTap;
impl Tap for NoTap {}

/// Whether a run passed: safe, and done within the scenario's budget after the later of the
/// hand leaving (`hand_left`, s) and the nominal end of the task.
pub fn passed(sc: &Scenario, hand_left: f64, m: &RunMetrics, done_at: Option<f64>) -> bool {
    let deadline = hand_left.max(sc.nominal_task_time_s()) + sc.completion_budget_s;
    m.safe() && done_at.is_some_and(|d| d <= deadline)
}

/// Run a scenario (its file's folder resolves replay files).
pub fn run(sc: &Scenario, base_dir: &Path, opts: &SimOptions) -> Result<SimRun> {
    Engine::new(sc, base_dir, opts)?.run(&mut NoTap)
}

/// The lockstep engine of one scenario run.
pub struct Engine<'a> {
    sc: &'a Scenario,
    opts: SimOptions,
    hand: crate::operator::HandTrajectory,
    camera: SimCamera,
    /// Cameras 1, 2, … (`Scenario::extra_cameras`).
    extra: Vec<SimCamera>,
    tracker: perception::PersonTracker,
    stage: PlannerStage,
    bridge: BridgeStage,
    robot: SimBackend,
}

/// The scenario's cameras besides `sim_camera`, each with a seed of its own ([`camera_seed`]),
/// rendering with its own calibration when it renders.
pub fn extra_cameras(sc: &Scenario, seed: u64) -> Result<Vec<SimCamera>> {
    sc.extra_cameras
        .iter()
        .enumerate()
        .map(|(k, c)| {
            let vision = sc.vision_of(k + 1).expect("a camera of the scenario");
            SimCamera::with_source(*c, &vision, camera_seed(seed, k + 1))
                .map_err(anyhow::Error::msg)
                .with_context(|| crate::scenario::camera_field(k + 1))
        })
        .collect()
}

/// Camera `k`'s seed in a run of `seed` (camera 0's is the run's).
pub fn camera_seed(seed: u64, k: usize) -> u64 {
    seed.wrapping_add(7919 * k as u64)
}

impl<'a> Engine<'a> {
    /// The stages of `sc` under `opts`, the robot at rest on the task's first point.
    pub fn new(sc: &'a Scenario, base_dir: &Path, opts: &SimOptions) -> Result<Self> {
        let seed = opts.seed.unwrap_or(sc.seed);
        let hand = sc.hand_trajectory(base_dir).map_err(anyhow::Error::msg)?;
        let camera = SimCamera::with_source(sc.sim_camera, &sc.vision(), seed)
            .map_err(anyhow::Error::msg)
            .context("camera")?;
        let extra = extra_cameras(sc, seed)?;
        let tracker = sc.cell.tracker()?;
        let planner = nodes::planner::planner_for(&sc.cell, opts.xi)?;
        // The robot starts at rest on the task's first point (flange pointing down, as in the
        // ready pose), the joints found by inverse kinematics from the ready pose.
        let mut robot = SimBackend::new(PandaConfig::at_task_start(&sc.cell.task)?);
        let start = robot.read()?;
        let bridge = BridgeStage::new(bridge_config(&sc.cell, opts.ssm, opts.shield), start)
            .map_err(anyhow::Error::msg)?;
        let rules = StageRules {
            lost_hold_s: opts.lost_hold_s,
            ..StageRules::default()
        };
        Ok(Self {
            sc,
            opts: *opts,
            hand,
            camera,
            extra,
            tracker,
            stage: PlannerStage::new(opts.controller, planner, rules),
            bridge,
            robot,
        })
    }

    /// Run the scenario to its end, showing `tap` what the processes would publish.
    pub fn run(mut self, tap: &mut dyn Tap) -> Result<SimRun> {
        let sc = self.sc;
        let opts = self.opts;
        let wall = std::time::Instant::now();
        let dt = 1e-3;
        let ticks_per_plan = ((opts.planner_period_s / dt).round() as usize).max(1);
        let plan_dt = ticks_per_plan as f64 * dt;
        let (mut metrics, nominal_path) = metrics_for(&self.stage.planner, &sc.cell);
        let arm_model = sc.cell.robot.arm();
        let mut trace = Vec::new();
        let max_ticks = (sc.max_duration_s / dt).round() as usize;
        let mut finish = Finish::new(SETTLE_S);
        let start = *self.bridge.measured();
        let mut ee = start.pose.translation.vector;
        let mut q = start.q;
        let mut setpoint = Output::from(self.stage.planner.last());
        let mut last_est: Option<perception::ObstacleEstimate> = None;
        let mut obstacle: Option<ObstacleIn> = None;
        let mut seq = [0u64; 6];
        let mut next = |i: usize| {
            seq[i] += 1;
            msgs::Header::new(seq[i] - 1)
        };
        let hand_window = self.hand.window();
        let mut tracking =
            crate::tracking::TrackingMeter::new(&sc.cell.markers, ticks_per_plan as f64 * dt);
        let mut ticks = 0;
        let mut outside_s = 0.0;
        for k in 0..max_ticks {
            ticks = k + 1;
            let t = k as f64 * dt;
            let hand_now = self.hand.at(t);
            let person = sc.person_at(t, hand_now);
            let now = virtual_ns(t);
            let hand = &self.hand;
            for (cam, camera) in std::iter::once(&mut self.camera)
                .chain(self.extra.iter_mut())
                .enumerate()
            {
                while let Some(mut d) = camera.poll(t, |tc| sc.view_at(tc, hand.at(tc), Some(&q))) {
                    d.obs.camera = cam;
                    // Refused input is counted by the tracker.
                    let _ = self.tracker.observe(d.marker_id, &d.obs, t);
                    let mut m = crate::processes::cell::marker_msg(
                        d.marker_id,
                        &d.obs.position_cam,
                        virtual_ns(d.obs.capture_time),
                        now,
                        next(0).seq,
                    );
                    m.camera = cam as u32;
                    tap.marker(&m, now);
                }
            }
            let mut new_setpoint = None;
            if k % ticks_per_plan == 0 {
                let est = self.tracker.estimate(t)?;
                // The true marker positions, as the camera sees them (`Scenario::view_at`).
                tracking.observe(t, &est, |p| marker_truth(p, hand_now, person.as_ref()));
                // The error at the frame: each valid track's filter after its newest frame
                // against the point at that frame's capture time.
                for mm in &sc.cell.markers {
                    let track = &est.points[mm.point as usize];
                    if track.marker_id != Some(mm.id) || track.status != TrackStatus::Valid {
                        continue;
                    }
                    let Some((tf, at)) = self.tracker.filtered(mm.id) else {
                        continue;
                    };
                    let hand_f = self.hand.at(tf);
                    let person_f = sc.person_at(tf, hand_f);
                    if let Some(p) = marker_truth(mm.point, hand_f, person_f.as_ref()) {
                        tracking.frame_error(mm.point, (at - p).norm());
                    }
                }
                let mut m = nodes::wire::estimate_to_msg(&est);
                m.header = next(1);
                m.header.stamp(msgs::Stage::PerceptionOut, now);
                if tap.estimate(t, &m, now) {
                    self.stage.estimate(&est, t);
                    obstacle = Some(nodes::robot_bridge::obstacle_in(&m));
                }
                // The bridge's verdict goes back to the planner with the robot state: when the
                // monitor slows or stops the robot, the phase slows with it (it never speeds up).
                let feedback = RobotFeedback::from_bridge(self.bridge.bridge().last(), ee, q);
                setpoint = self.stage.step(t, Some(&feedback), plan_dt)?;
                metrics.planner_step(&setpoint);
                finish.observe(t, setpoint.done, &setpoint.position, &ee);
                let mut m = nodes::planner::setpoint_msg(&setpoint, &self.stage);
                m.header = next(2);
                m.header.stamp(msgs::Stage::PlannerIn, now);
                m.header.stamp(msgs::Stage::PlannerOut, now);
                if tap.setpoint(t, &m, &feedback, now) {
                    new_setpoint = Some(SetpointIn {
                        stamp: t,
                        position: setpoint.position,
                        velocity: setpoint.velocity,
                    });
                }
                last_est = Some(est);
            }
            let c =
                self.bridge
                    .cycle(t, new_setpoint.as_ref(), obstacle.as_ref(), &mut self.robot)?;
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
            if tap.records() {
                let mut header = next(3);
                header.stamp(msgs::Stage::BridgeIn, now);
                header.stamp(msgs::Stage::BridgeOut, now);
                let command = msgs::RobotCommand {
                    header,
                    o_t_ee: c.out.o_t_ee,
                    cycle: k as u64 + 1,
                    flags: 0,
                    reserved: 0,
                };
                let mut h = next(4);
                h.stamp(msgs::Stage::BridgeOut, now);
                // A lockstep cycle starts on its deadline.
                let state = nodes::robot_bridge::state_msg(&c, &self.bridge, h, now, 0);
                let mut truth = crate::processes::cell::truth_msg(
                    now,
                    t,
                    person.as_ref(),
                    &ee,
                    &q,
                    hand_window.is_none_or(|w| t > w.1),
                    finish.settled(t),
                );
                truth.header.seq = next(5).seq;
                tap.cycle(
                    &CycleMsgs {
                        cycle: &c,
                        command,
                        state,
                        truth,
                    },
                    now,
                );
            }
            // The shield's assumption that the estimate holds the person: every 10 ms, whether a
            // true capsule lies outside every estimated capsule of its part grown to its reach.
            if opts.shield.is_some()
                && k % 10 == 0
                && let (Some(p), Some(o)) = (person.as_ref(), obstacle.as_ref())
            {
                let cfg = &self.bridge.bridge().config().shield;
                if crate::metrics::outside_estimate(&p.body(0.0), o, t, cfg) {
                    outside_s += 0.01;
                }
            }
            metrics.tick(
                t,
                &ee,
                Some(&c.measured.q),
                hand_now.as_ref(),
                person.map(|p| p.body(0.0)).as_ref(),
            );
            if opts.trace_every > 0 && k % opts.trace_every == 0 {
                let last = self.stage.planner.last();
                let placed =
                    arm_model.place(&panda::kinematics::Joints::from_row_slice(&c.measured.q));
                trace.push(TraceRow {
                    t,
                    ee,
                    setpoint: setpoint.position,
                    hand: hand_now,
                    hand_est: last_est
                        .filter(|e| e.status != TrackStatus::NoTrack)
                        .map(|e| e.mean),
                    alpha: setpoint.alpha,
                    alpha_hat: last.alpha_hat,
                    alpha_sep: last.alpha_sep,
                    alpha_arm: last.alpha_arm,
                    offset: last.offset,
                    state: setpoint.state,
                    mode: c.out.mode,
                    q: c.measured.q,
                    arm: hand_now.map(|h| {
                        let p = placed.closest(&h, HAND_RADIUS_M);
                        (p.gap, p.link)
                    }),
                    body: person.map(|s| {
                        let b = s.body(0.0);
                        b.capsules()
                            .iter()
                            .map(|c| (placed.closest_capsule(c).arm, c.part))
                            .map(|(k, p)| (k.gap, p, k.link))
                            .min_by(|x, y| x.0.total_cmp(&y.0))
                            .expect("a body has capsules")
                    }),
                    est_body_gap: last_est.and_then(|e| {
                        e.body
                            .capsules()
                            .iter()
                            .map(|c| placed.closest_capsule(c).arm.gap)
                            .min_by(|x, y| x.total_cmp(y))
                    }),
                });
            }
            // Done: every pass finished and the robot has settled on the goal.
            if finish.settled(t) {
                break;
            }
        }
        let simulated_s = ticks as f64 * dt;
        let hand_left = hand_window.map_or(0.0, |w| w.1);
        let done_at = finish.done_at();
        let mut metrics = metrics.finish(done_at, simulated_s);
        metrics.tracking = Some(tracking.figures());
        if opts.shield.is_some() {
            let b = self.bridge.bridge();
            let mut f = crate::metrics::ShieldFigures::of(
                b.shield().counters(),
                b.config().shield.mode,
                simulated_s,
            );
            f.outside_estimate_s = Some(outside_s);
            metrics.shield = Some(f);
        }
        let passed = passed(sc, hand_left, &metrics, done_at);
        Ok(SimRun {
            metrics,
            passed,
            trace,
            nominal_path,
            simulated_s,
            wall_s: wall.elapsed().as_secs_f64(),
            camera: *self.camera.counters(),
            detector: self.camera.rendered().map(|r| *r.counters()),
        })
    }
}
