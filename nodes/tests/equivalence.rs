//! The lockstep path (`hrc sim`: stage objects called directly) and the process path (`hrc
//! node planner` and `hrc node robot_bridge`: the same stages behind their messages, carried
//! over iceoryx2) fed one input sequence give the same outputs. The sequence covers the cases
//! where the two used to disagree: a silent obstacle stream (the planner turns cautious, then
//! the bridge's watchdog stops the robot) and a stale setpoint stream (the bridge stops and waits
//! for the planner, which must not hold its phase on that account).

use msgs::clock::ns_to_s;
use msgs::ipc::Ipc;
use msgs::{Stage, topics};
use nalgebra::Vector3;
use nodes::planner::{PlannerNodeConfig, PlannerProcess, stage};
use nodes::robot_bridge::{obstacle_in, setpoint_in, state_msg};
use nodes::stages::bridge::BridgeStage;
use nodes::stages::planner::RobotFeedback;
use nodes::wire::estimate_to_msg;
use perception::{ObstacleEstimate, TrackStatus, Tracker};
use robot_bridge::{Backend, BridgeConfig, Mode, ObstacleIn, SetpointIn};
use sim_robot::camera::SimCamera;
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

/// The hand's estimates of the built-in scenario (a hand resting above the path), by tick.
fn estimates() -> Vec<Option<ObstacleEstimate>> {
    let (sc, dir) = nodes::load_scenario(None).unwrap();
    let hand = sc.hand_trajectory(&dir).unwrap();
    let mut camera = SimCamera::new(sc.camera, sc.seed);
    let mut tracker = Tracker::new(sc.perception.clone()).unwrap();
    (0..(SECONDS * 1000.0) as usize)
        .map(|k| {
            let t = k as f64 * 1e-3;
            while let Some(d) = camera.poll(t, |tc| hand.at(tc)) {
                let _ = tracker.observe(&d.obs, t);
            }
            (k % 5 == 0).then(|| tracker.estimate(t).unwrap())
        })
        .collect()
}

fn robot_and_bridge() -> (SimBackend, BridgeStage, PlannerNodeConfig) {
    let (sc, _) = nodes::load_scenario(None).unwrap();
    let cfg = PlannerNodeConfig::default();
    let first = stage(&cfg, &sc).unwrap().planner.last().position;
    let mut robot = SimBackend::new(PandaConfig::resting_at(&first).unwrap());
    let start = robot.read().unwrap();
    let bridge = BridgeStage::new(BridgeConfig::default(), start).unwrap();
    (robot, bridge, cfg)
}

/// `hrc sim`'s wiring: direct calls, times in seconds.
fn lockstep(est: &[Option<ObstacleEstimate>]) -> Vec<Out> {
    let (sc, _) = nodes::load_scenario(None).unwrap();
    let (mut robot, mut bridge, cfg) = robot_and_bridge();
    let mut planner = stage(&cfg, &sc).unwrap();
    let mut ee = bridge.measured().pose.translation.vector;
    let mut q = bridge.measured().q;
    let mut last_obstacle: Option<ObstacleIn> = None;
    let mut out = Vec::new();
    // From tick 1: a zero stamp means "not stamped" on the wire.
    for (k, e) in est.iter().enumerate().skip(1) {
        let t = k as f64 * 1e-3;
        let mut sp = None;
        if let Some(e) = e {
            if !within(t, SILENT_OBSTACLE) {
                planner.estimate(e, t);
                last_obstacle = Some(ObstacleIn {
                    stamp: e.time,
                    hand: matches!(e.status, TrackStatus::Valid | TrackStatus::Coasting)
                        .then_some(e.mean),
                });
            }
            let fb = RobotFeedback::from_bridge(bridge.bridge().last(), ee, q);
            let o = planner.step(t, Some(&fb), 0.005).unwrap();
            out.push(Out {
                position: o.position,
                velocity: o.velocity,
                alpha: o.alpha,
                cautious: planner.cautious(),
                bridge_mode: fb.mode,
                ee,
            });
            sp = (!within(t, SILENT_SETPOINT)).then_some(SetpointIn {
                stamp: t,
                position: o.position,
                velocity: o.velocity,
            });
        }
        let c = bridge
            .cycle(t, sp.as_ref(), last_obstacle.as_ref(), &mut robot)
            .unwrap();
        ee = c.measured.pose.translation.vector;
        q = c.measured.q;
    }
    out
}

/// The processes' wiring: every value as its message, through iceoryx2, times in nanoseconds.
fn processes(est: &[Option<ObstacleEstimate>]) -> Vec<Out> {
    let (sc, _) = nodes::load_scenario(None).unwrap();
    let (mut robot, mut bridge, cfg) = robot_and_bridge();
    let mut planner = PlannerProcess::new(stage(&cfg, &sc).unwrap(), 0.005);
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
    let mut out = Vec::new();
    // From tick 1: a zero stamp means "not stamped" on the wire.
    for (k, e) in est.iter().enumerate().skip(1) {
        let now = k as u64 * 1_000_000;
        let t = ns_to_s(now);
        if let Some(e) = e {
            if !within(t, SILENT_OBSTACLE) {
                est_pub.send(estimate_to_msg(e)).unwrap();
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
            let fb = last_state.as_ref().map(nodes::planner::feedback_from_state);
            out.push(Out {
                position: Vector3::from(msg.position),
                velocity: Vector3::from(msg.velocity),
                alpha: msg.alpha,
                cautious: msg.cautious != 0,
                bridge_mode: fb.map_or(Mode::StaleSetpoint, |f| f.mode),
                ee: fb.map_or(bridge.measured().pose.translation.vector, |f| f.ee),
            });
            if !within(t, SILENT_SETPOINT) {
                sp_pub.send(msg).unwrap();
            }
        }
        let sp = sp_sub.latest().unwrap().map(|m| setpoint_in(&m));
        if let Some(m) = est_bridge.latest().unwrap() {
            last_obstacle = Some(obstacle_in(&m));
        }
        let c = bridge
            .cycle(t, sp.as_ref(), last_obstacle.as_ref(), &mut robot)
            .unwrap();
        let header = msgs::Header::new(0);
        state_pub
            .send(state_msg(&c, &bridge, header, now + 1_000_000, 0))
            .unwrap();
    }
    out
}

#[test]
fn the_lockstep_and_the_process_paths_agree_through_stale_streams() {
    let est = estimates();
    let a = lockstep(&est);
    let b = processes(&est);
    assert_eq!(a.len(), b.len());
    let mut seen = (false, false, false);
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        let t = (i + 1) as f64 * 0.005;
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
