//! The lockstep engine `hrc sim` runs (`sim_robot::lockstep::Engine`: the stage objects called
//! directly) and the process path (`hrc node planner` and `hrc node robot_bridge`: the same
//! stages behind their messages, carried over iceoryx2) fed one input sequence give the same
//! outputs. The engine runs the built-in scenario with a tap that makes the streams fall silent
//! where the two used to disagree — a silent obstacle stream (the planner turns cautious, then
//! the bridge's watchdog stops the robot) and a stale setpoint stream (the bridge stops and
//! waits for the planner, which must not hold its phase on that account) — and keeps every
//! estimate it produced; the process path is fed those estimates, silenced the same way.

use msgs::clock::ns_to_s;
use msgs::ipc::Ipc;
use msgs::{Stage, topics};
use nalgebra::Vector3;
use nodes::planner::{PlannerNodeConfig, PlannerProcess, feedback_from_state, stage};
use nodes::robot_bridge::{obstacle_in, setpoint_in, state_msg};
use nodes::stages::bridge::BridgeStage;
use nodes::stages::planner::RobotFeedback;
use robot_bridge::{Backend, Mode, ObstacleIn};
use sim_robot::lockstep::{Engine, SimOptions, Tap, bridge_config, virtual_ns};
use sim_robot::scenario::load_scenario;
use sim_robot::{PandaConfig, SimBackend};

/// Obstacle estimates are withheld in this window (s): the planner is cautious after 0.1 s and
/// the bridge's obstacle watchdog (0.5 s) stops the robot.
const SILENT_OBSTACLE: (f64, f64) = (2.0, 2.7);
/// Setpoints do not reach the bridge in this window (s): its setpoint watchdog (50 ms) stops it.
const SILENT_SETPOINT: (f64, f64) = (4.0, 4.3);
const SECONDS: f64 = 7.0;

fn within(t: f64, w: (f64, f64)) -> bool {
    t >= w.0 && t < w.1
}

/// What both paths produce every planner period.
#[derive(Debug, Clone, Copy)]
struct Out {
    position: Vector3<f64>,
    velocity: Vector3<f64>,
    alpha: f64,
    cautious: bool,
    bridge_mode: Mode,
    ee: Vector3<f64>,
}

fn out(sp: &msgs::Setpoint, fb: Option<&RobotFeedback>, rest: Vector3<f64>) -> Out {
    Out {
        position: Vector3::from(sp.position),
        velocity: Vector3::from(sp.velocity),
        alpha: sp.alpha,
        cautious: sp.cautious != 0,
        bridge_mode: fb.map_or(Mode::StaleSetpoint, |f| f.mode),
        ee: fb.map_or(rest, |f| f.ee),
    }
}

/// The engine's tap: the faults, and what it saw.
#[derive(Default)]
struct Faults {
    /// Every estimate the engine made (virtual-clock stamp, message, delivered).
    estimates: Vec<(u64, msgs::ObstacleEstimate, bool)>,
    outs: Vec<Out>,
}

impl Tap for Faults {
    fn estimate(&mut self, t: f64, e: &msgs::ObstacleEstimate, now: u64) -> bool {
        let deliver = !within(t, SILENT_OBSTACLE);
        self.estimates.push((now, *e, deliver));
        deliver
    }
    fn setpoint(&mut self, t: f64, sp: &msgs::Setpoint, fb: &RobotFeedback, _now: u64) -> bool {
        self.outs.push(out(sp, Some(fb), fb.ee));
        !within(t, SILENT_SETPOINT)
    }
}

/// `hrc sim`'s engine on the built-in scenario, cut at `SECONDS`.
fn lockstep() -> Faults {
    let (mut sc, dir) = load_scenario(None).unwrap();
    sc.max_duration_s = SECONDS;
    let opts = SimOptions {
        trace_every: 0,
        ..SimOptions::default()
    };
    let mut faults = Faults::default();
    Engine::new(&sc, &dir, &opts)
        .unwrap()
        .run(&mut faults)
        .unwrap();
    faults
}

/// The processes' wiring: every value as its message, through iceoryx2, on the engine's
/// virtual clock (the tracker's time base moved onto it, as a perception process stamps).
fn processes(estimates: &[(u64, msgs::ObstacleEstimate, bool)]) -> Vec<Out> {
    let (sc, _) = load_scenario(None).unwrap();
    let cfg = PlannerNodeConfig::default();
    let mut planner = PlannerProcess::new(stage(&cfg, &sc.cell).unwrap(), cfg.period_s);
    let mut robot = SimBackend::new(PandaConfig::at_task_start(&sc.cell.task).unwrap());
    let start = robot.read().unwrap();
    let mut bridge = BridgeStage::new(bridge_config(&sc.cell, false, None), start).unwrap();
    let prefix = format!("hrc_t_equiv_{}", std::process::id());
    let ipc = Ipc::new("equivalence", &prefix).unwrap();
    let mut est_pub = ipc.publisher(topics::OBSTACLE).unwrap();
    let est_planner = ipc.subscriber(topics::OBSTACLE, 16, false).unwrap();
    let est_bridge = ipc.subscriber(topics::OBSTACLE, 1, false).unwrap();
    let mut sp_pub = ipc.publisher(topics::SETPOINT).unwrap();
    let sp_sub = ipc.subscriber(topics::SETPOINT, 1, false).unwrap();
    let mut state_pub = ipc.publisher(topics::STATE).unwrap();
    let state_sub = ipc.subscriber(topics::STATE, 1, false).unwrap();
    let mut last_obstacle: Option<ObstacleIn> = None;
    let mut last_state: Option<msgs::RobotState> = None;
    let mut outs = Vec::new();
    let ticks_per_plan = 5;
    for k in 0..estimates.len() * ticks_per_plan {
        let t = k as f64 * 1e-3;
        let now = virtual_ns(t);
        if k % ticks_per_plan == 0 {
            let (stamp, mut e, deliver) = estimates[k / ticks_per_plan];
            assert_eq!(stamp, now, "the engine's planner period");
            if deliver {
                e.time_s += ns_to_s(virtual_ns(0.0));
                est_pub.send(e).unwrap();
            }
            while let Some(m) = est_planner.receive().unwrap() {
                planner.on_estimate(&m, now);
            }
            if let Some(s) = state_sub.latest().unwrap() {
                planner.on_state(&s);
                last_state = Some(s);
            }
            let mut msg = planner
                .wake(now)
                .unwrap()
                .expect("a step is due every period");
            msg.header.stamp(Stage::PlannerOut, now);
            let fb = last_state.as_ref().map(feedback_from_state);
            outs.push(out(
                &msg,
                fb.as_ref(),
                bridge.measured().pose.translation.vector,
            ));
            if !within(t, SILENT_SETPOINT) {
                sp_pub.send(msg).unwrap();
            }
        }
        let sp = sp_sub.latest().unwrap().map(|m| setpoint_in(&m));
        if let Some(m) = est_bridge.latest().unwrap() {
            last_obstacle = Some(obstacle_in(&m));
        }
        let c = bridge
            .cycle(
                ns_to_s(now),
                sp.as_ref(),
                last_obstacle.as_ref(),
                &mut robot,
            )
            .unwrap();
        let header = msgs::Header::new(0);
        state_pub
            .send(state_msg(&c, &bridge, header, now + 1_000_000, 0))
            .unwrap();
    }
    outs
}

#[test]
fn the_engine_and_the_process_paths_agree_through_stale_streams() {
    let engine = lockstep();
    assert!(
        engine.estimates.len() as f64 * 0.005 >= SECONDS - 0.01,
        "the engine ran {} planner periods",
        engine.estimates.len()
    );
    let procs = processes(&engine.estimates);
    assert_eq!(engine.outs.len(), procs.len());
    let mut seen = (false, false, false);
    for (i, (x, y)) in engine.outs.iter().zip(&procs).enumerate() {
        let t = i as f64 * 0.005;
        assert!(
            (x.position - y.position).amax() < 1e-9 && (x.velocity - y.velocity).amax() < 1e-9,
            "t = {t}: setpoints differ: {x:?} / {y:?}"
        );
        assert!(
            (x.alpha - y.alpha).abs() < 1e-9,
            "t = {t}: alpha {x:?} / {y:?}"
        );
        assert!((x.ee - y.ee).amax() < 1e-9, "t = {t}: robot {x:?} / {y:?}");
        assert_eq!(x.cautious, y.cautious, "t = {t}");
        assert_eq!(x.bridge_mode, y.bridge_mode, "t = {t}");
        seen.0 |= x.cautious;
        seen.1 |= x.bridge_mode == Mode::StaleObstacle;
        seen.2 |= x.bridge_mode == Mode::StaleSetpoint && t > 1.0;
    }
    assert!(
        seen.0 && seen.1 && seen.2,
        "the sequence must exercise cautious, a stale obstacle and a stale setpoint: {seen:?}"
    );
}
