//! The real-robot backend (`robot_bridge::franka`, franka-rs over the robot's network protocol)
//! against the fake Panda (`sim_robot::fci`) on loopback: connect and read, follow a planner
//! stream through the bridge stage, the watchdog's controlled stop, a reflex injected by the
//! robot, lost and late packets, a robot of another protocol version, a robot that never
//! answers. `cargo test -p sim_robot --features franka --test franka_backend`.
#![cfg(feature = "franka")]

use std::net::SocketAddr;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use nalgebra::Vector3;
use nodes::stages::bridge::{BridgeStage, Cycle};
use panda::PandaError;
use planner::{Planner, RobotInput};
use robot_bridge::franka::{FrankaBackend, FrankaConfig};
use robot_bridge::{Backend, BackendError, BridgeConfig, Mode, ObstacleIn, SetpointIn};
use sim_robot::PandaConfig;
use sim_robot::fci::{FakePanda, FakePandaConfig};

/// The fake's patience per cycle (lockstep): the robot's clock waits for the bridge's answer
/// this long, so that the machine's scheduling (2 cores, no real-time kernel, CI) cannot make
/// cycles late; lost and late packets are then the injected ones. `hrc node fake_panda` runs
/// on the robot's own clock.
const LOCKSTEP: Duration = Duration::from_millis(30);

/// The tests share the machine's two cores with 1 kHz loops: one at a time.
static SERIAL: Mutex<()> = Mutex::new(());

/// One test at a time, on this thread and the ones it starts (the fake's, franka's control
/// loop) at real-time priority where the machine allows it, as the bridge is deployed: without
/// it a busy machine delays cycles, and the robot's discontinuity checks stop the arm.
fn serial() -> std::sync::MutexGuard<'static, ()> {
    let guard = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let rt = msgs::rt::RtConfig {
        sched_fifo_priority: Some(20),
        ..Default::default()
    };
    for w in rt.apply() {
        eprintln!("{w}");
    }
    let _ = msgs::rt::set_timer_slack_ns(1);
    guard
}

fn loopback() -> SocketAddr {
    "127.0.0.1:0".parse().unwrap()
}

/// The built-in cell's planner and a fake Panda resting where its task starts.
fn cell() -> (Planner, FakePanda) {
    let cell = nodes::CellConfig::load(None).unwrap();
    let planner = nodes::planner::planner_for(&cell, None).unwrap();
    let arm = PandaConfig::at_task_start(&cell.task).unwrap();
    let mut cfg = FakePandaConfig::new(loopback(), arm);
    cfg.lockstep = Some(LOCKSTEP);
    let fake = FakePanda::start(cfg).unwrap();
    (planner, fake)
}

fn config(addr: SocketAddr) -> FrankaConfig {
    FrankaConfig {
        address: addr.to_string(),
        enforce_realtime: false,
        connect_timeout: Duration::from_secs(3),
        ..FrankaConfig::default()
    }
}

/// The planner's period in the pipeline (`[planner] period_s`).
const PLANNER_PERIOD_CYCLES: u64 = 5;

/// The bridge stage on the real backend at the robot's pace, fed by the planner (no hand)
/// every 5 ms as the planner process feeds it.
struct Rig {
    planner: Planner,
    backend: FrankaBackend,
    stage: BridgeStage,
    cycles: u64,
    setpoint: Option<SetpointIn>,
}

impl Rig {
    fn new(planner: Planner, fake: &FakePanda) -> Self {
        Self::at(planner, fake.addr())
    }

    fn at(planner: Planner, addr: SocketAddr) -> Self {
        let mut backend = FrankaBackend::connect(config(addr)).unwrap();
        let start = backend.read().unwrap();
        let stage = BridgeStage::new(BridgeConfig::default(), start).unwrap();
        Self {
            planner,
            backend,
            stage,
            cycles: 0,
            setpoint: None,
        }
    }

    /// The robot's clock (its cycle counter): the bridge and the planner run on it, as the
    /// bridge does with the real robot, so a stalled test thread is not a stale stream.
    fn now(&self) -> f64 {
        self.stage.measured().cycle as f64 * 1e-3
    }

    /// One bridge cycle; the planner's setpoint unless `silent` (its stream has stopped).
    fn cycle(&mut self, silent: bool) -> Cycle {
        let now = self.now();
        let m = *self.stage.measured();
        if silent {
            self.setpoint = None;
        } else if self.cycles.is_multiple_of(PLANNER_PERIOD_CYCLES) || self.setpoint.is_none() {
            let robot = RobotInput {
                ee_position: Some(m.pose.translation.vector),
                joints: Some(m.q),
            };
            let dt = PLANNER_PERIOD_CYCLES as f64 * 1e-3;
            let s = self.planner.step(&[], &robot, dt).unwrap();
            self.setpoint = Some(SetpointIn {
                stamp: now,
                position: s.position,
                velocity: s.velocity,
            });
        }
        let sp = self.setpoint;
        let obstacle = ObstacleIn {
            stamp: now,
            hand: None,
            body: body::Body::EMPTY,
            age_s: 0.0,
        };
        self.cycles += 1;
        self.stage
            .cycle(now, sp.as_ref(), Some(&obstacle), &mut self.backend)
            .unwrap()
    }

    fn run(&mut self, seconds: f64, silent: bool, mut each: impl FnMut(&Cycle)) {
        let end = self.now() + seconds;
        while self.now() < end {
            let c = self.cycle(silent);
            each(&c);
        }
    }
}

/// A reflex of the robot's own timing checks: consecutive commands that did not fit its limits
/// because cycles were missed (this machine has no real-time kernel). A restart accelerates the
/// arm at the bridge's limit to catch up with the planner, where one missed cycle is one.
fn timing_reflex(e: &BackendError) -> bool {
    let BackendError::Robot(t) = e else {
        return false;
    };
    let rate = t
        .split("control_command_success_rate: ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|r| r.parse::<f64>().ok());
    t.contains("discontinuity") && rate.is_some_and(|r| r < 1.0)
}

/// Robot errors after a restart: only timing reflexes, each recovered.
fn after_restart(errors: &[BackendError], fake: &FakePanda, expected_recoveries: u64) {
    for e in errors {
        assert!(timing_reflex(e), "{e:?}");
    }
    if !errors.is_empty() {
        eprintln!(
            "{} timing reflexes after the restart: {errors:?}",
            errors.len()
        );
    }
    let snap = fake.snapshot();
    assert_eq!(
        snap.recoveries,
        expected_recoveries + errors.len() as u64,
        "{snap:?}"
    );
    assert!(snap.moving && snap.error.is_none(), "{snap:?}");
}

fn position(fake: &FakePanda) -> Vector3<f64> {
    fake.snapshot().pose.unwrap().translation.vector
}

#[test]
fn connects_and_reads_the_robots_state() {
    let _s = serial();
    let (_, fake) = cell();
    let mut backend = FrankaBackend::connect(config(fake.addr())).unwrap();
    let m = backend.read().unwrap();
    let snap = fake.snapshot();
    assert_eq!(snap.connections, 1);
    assert!((m.pose.translation.vector - position(&fake)).norm() < 1e-9);
    for (a, b) in m.q.iter().zip(snap.q) {
        assert!((a - b).abs() < 1e-12, "{a} vs {b}");
    }
    assert!(m.cycle > 0, "the state carries the robot's clock");
}

#[test]
fn follows_a_planner_stream_and_stops_when_it_ends() {
    let _s = serial();
    let (planner, fake) = cell();
    let start = position(&fake);
    let mut rig = Rig::new(planner, &fake);
    let mut lag = 0.0f64;
    let mut prev_cmd: Option<Vector3<f64>> = None;
    let mut travelled = 0.0;
    let mut last = start;
    let mut errs = Vec::new();
    let mut k = 0;
    rig.run(3.0, false, |c| {
        errs.extend(c.robot_error.clone());
        // (The first cycle starts the motion at the robot's pose, before any setpoint.)
        k += 1;
        assert!(
            k == 1 || c.out.mode == Mode::Tracking,
            "{k}: {:?}",
            c.out.mode
        );
        let p = c.measured.pose.translation.vector;
        // The measured pose follows the command of one cycle before, through franka's
        // 100 Hz low-pass filter.
        if let Some(cmd) = prev_cmd {
            lag = lag.max((p - cmd).norm());
        }
        prev_cmd = Some(Vector3::new(
            c.out.o_t_ee[12],
            c.out.o_t_ee[13],
            c.out.o_t_ee[14],
        ));
        travelled += (p - last).norm();
        last = p;
    });
    let snap = fake.snapshot();
    eprintln!(
        "{} cycles, {} held, {} late, {snap:?}",
        rig.cycles,
        rig.backend.held_cycles(),
        rig.backend.late_states()
    );
    assert!(errs.is_empty(), "{errs:?}");
    assert!(travelled > 0.3, "the arm moved {travelled:.3} m in 3 s");
    assert!(lag < 3e-3, "measured pose {lag:.4} m from the command");
    assert_eq!(snap.motions, 1, "one motion: {snap:?}");
    assert!(snap.reflexes.is_empty(), "{:?}", snap.reflexes);
    assert!(
        snap.commands as f64 > 0.95 * (snap.commands + snap.missed) as f64,
        "{} fresh commands, {} missed",
        snap.commands,
        snap.missed
    );
    // The stream stops: the watchdog brings the arm to rest on the robot's side too.
    let mut stale = false;
    rig.run(1.0, true, |c| {
        assert!(c.robot_error.is_none(), "{:?}", c.robot_error);
        stale |= c.out.mode == Mode::StaleSetpoint;
    });
    assert!(stale, "the watchdog took over");
    let snap = fake.snapshot();
    let speed = snap.dq.iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!(speed < 1e-3, "joints still moving at {speed} rad/s");
    assert!(snap.reflexes.is_empty(), "{:?}", snap.reflexes);
    let here = position(&fake);
    assert!((rig.stage.measured().pose.translation.vector - here).norm() < 1e-6);
    // The bridge goes away: its motion ends cleanly at rest.
    drop(rig);
    let snap = fake.snapshot();
    assert!(!snap.moving && snap.error.is_none(), "{snap:?}");
}

#[test]
fn a_reflex_of_the_robot_is_reported_by_name_and_recovered() {
    let _s = serial();
    let (planner, fake) = cell();
    let mut rig = Rig::new(planner, &fake);
    rig.run(0.5, false, |c| assert!(c.robot_error.is_none()));
    fake.inject_reflex(PandaError::JointVelocityLimits);
    let mut errors = Vec::new();
    rig.run(1.5, false, |c| errors.extend(c.robot_error.clone()));
    assert!(!errors.is_empty(), "the reflex reached the bridge");
    match &errors[0] {
        BackendError::Robot(text) => assert!(
            text.contains("cartesian_motion_generator_joint_velocity_limits_violation"),
            "{text}"
        ),
        other => panic!("{other:?}"),
    }
    after_restart(&errors[1..], &fake, 1);
    let snap = fake.snapshot();
    assert_eq!(
        snap.motions,
        snap.recoveries + 1,
        "a new motion after each recovery: {snap:?}"
    );
    assert_eq!(
        snap.reflexes[0],
        "cartesian_motion_generator_joint_velocity_limits_violation"
    );
    assert_eq!(rig.stage.robot_errors(), errors.len() as u64);
}

#[test]
fn lost_and_late_packets_within_the_robots_tolerance_do_not_stop_it() {
    let _s = serial();
    let (planner, fake) = cell();
    let mut rig = Rig::new(planner, &fake);
    rig.run(0.3, false, |_| {});
    // One command in fifty lost (a 98 % success rate), for a second.
    fake.drop_every(50);
    rig.run(1.0, false, |c| {
        assert!(c.robot_error.is_none(), "{:?}", c.robot_error)
    });
    fake.drop_every(0);
    // Two states in a row late (the robot carries the motion on; a longer gap on a curve is
    // already a discontinuity the robot stops on).
    let late_before = rig.backend.late_states();
    fake.stall(2);
    rig.run(0.3, false, |c| {
        assert!(c.robot_error.is_none(), "{:?}", c.robot_error)
    });
    let snap = fake.snapshot();
    assert!(snap.dropped >= 10, "{snap:?}");
    assert!(snap.missed >= snap.dropped / 2, "{snap:?}");
    assert_eq!(snap.stalled, 2);
    let _ = late_before;
    assert!(snap.reflexes.is_empty(), "{:?}", snap.reflexes);
    assert_eq!(snap.motions, 1);
}

#[test]
fn a_lost_command_stream_is_the_robots_communication_reflex_and_is_recovered() {
    let _s = serial();
    let (planner, fake) = cell();
    let mut rig = Rig::new(planner, &fake);
    rig.run(0.3, false, |_| {});
    fake.drop_every(1);
    let mut errors = Vec::new();
    let deadline = rig.now() + 2.0;
    while errors.is_empty() && rig.now() < deadline {
        errors.extend(rig.cycle(false).robot_error);
    }
    fake.drop_every(0);
    assert!(
        matches!(&errors[..], [BackendError::Robot(t)] if t.contains("communication_constraints_violation")),
        "{errors:?}"
    );
    let mut errors = Vec::new();
    rig.run(0.5, false, |c| errors.extend(c.robot_error.clone()));
    after_restart(&errors, &fake, 1);
    let snap = fake.snapshot();
    assert_eq!(snap.reflexes[0], "communication_constraints_violation");
    assert_eq!(snap.motions, 2 + errors.len() as u64, "{snap:?}");
}

#[test]
fn a_robot_of_another_protocol_version_is_refused_naming_both() {
    let _s = serial();
    let arm = PandaConfig::default();
    let mut cfg = FakePandaConfig::new(loopback(), arm);
    cfg.version = 10;
    let fake = FakePanda::start(cfg).unwrap();
    let err = FrankaBackend::connect(config(fake.addr())).err().unwrap();
    let text = err.to_string();
    assert!(
        text.contains("version 10") && text.contains("version 5"),
        "{text}"
    );
    assert_eq!(fake.snapshot().refused_versions, [5]);
}

#[test]
fn a_robot_that_never_answers_is_given_up_after_the_timeout() {
    let _s = serial();
    let fake = FakePanda::start(FakePandaConfig::new(loopback(), PandaConfig::default())).unwrap();
    fake.set_answering(false);
    let t = Instant::now();
    let err = FrankaBackend::connect(FrankaConfig {
        connect_timeout: Duration::from_millis(500),
        ..config(fake.addr())
    })
    .err()
    .unwrap();
    assert!(t.elapsed() >= Duration::from_millis(500));
    let text = err.to_string();
    assert!(text.contains("did not answer within 0.5 s"), "{text}");
    // Nothing listening at all: refused, named.
    let closed = {
        let l = std::net::TcpListener::bind(loopback()).unwrap();
        l.local_addr().unwrap()
    };
    let err = FrankaBackend::connect(config(closed)).err().unwrap();
    assert!(err.to_string().contains(&closed.to_string()), "{err}");
}

/// Set by the takeover test for the bridge process it starts (and kills).
const CHILD_ADDR: &str = "HRC_TEST_FAKE_PANDA_ADDR";

/// Not a test of its own (ignored, so it never reports a pass): the bridge process of the
/// takeover test below, this test binary started again with `--ignored` and `CHILD_ADDR` set,
/// following the planner until it is killed.
#[test]
#[ignore = "the takeover test's child process"]
fn takeover_helper_bridge_process() {
    let Some(addr) = std::env::var_os(CHILD_ADDR) else {
        return;
    };
    let addr: SocketAddr = addr.to_str().unwrap().parse().unwrap();
    let cell = nodes::CellConfig::load(None).unwrap();
    let mut rig = Rig::at(nodes::planner::planner_for(&cell, None).unwrap(), addr);
    rig.run(60.0, false, |_| {});
}

#[test]
fn a_bridge_killed_mid_motion_leaves_the_robot_stopped_and_the_next_one_takes_over() {
    let _s = serial();
    let (planner, fake) = cell();
    let mut child = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "takeover_helper_bridge_process",
            "--ignored",
            "--nocapture",
        ])
        .env(CHILD_ADDR, fake.addr().to_string())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let t = Instant::now();
    while fake.snapshot().commands < 800 && t.elapsed() < Duration::from_secs(30) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let before = fake.snapshot();
    assert!(before.moving && before.commands >= 800, "{before:?}");
    let speed = before.dq.iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!(speed > 0.01, "killed while moving ({speed} rad/s)");
    child.kill().unwrap(); // SIGKILL: no controlled stop, no goodbye
    child.wait().unwrap();
    let t = Instant::now();
    while fake.snapshot().error.is_none() && t.elapsed() < Duration::from_secs(2) {
        std::thread::sleep(Duration::from_millis(5));
    }
    let stopped = fake.snapshot();
    assert_eq!(
        stopped.error.as_deref(),
        Some("communication_constraints_violation"),
        "{stopped:?}"
    );
    assert!(
        stopped.dq.iter().all(|v| *v == 0.0),
        "the arm stopped: {:?}",
        stopped.dq
    );
    // The next bridge finds the robot in its reflex, recovers it and goes on from where it
    // stands.
    let mut rig = Rig::new(planner, &fake);
    let start = rig.stage.measured().pose.translation.vector;
    assert!((start - position(&fake)).norm() < 1e-9);
    let mut errors = Vec::new();
    rig.run(1.0, false, |c| errors.extend(c.robot_error.clone()));
    after_restart(&errors, &fake, 1);
    assert_eq!(fake.snapshot().motions, 2 + errors.len() as u64);
}
