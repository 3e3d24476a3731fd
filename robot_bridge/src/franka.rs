//! The real Panda through franka-rs 0.4 (`cargo build -p robot_bridge --features franka`).
//!
//! franka-rs drives the robot with libfranka's callback loop (`control_cartesian_pose`): the
//! robot calls us once per 1 ms cycle with its state and expects the next `O_T_EE_d`. The loop
//! runs on its own thread (franka-rs raises it to real-time priority); the bridge exchanges
//! samples with it through two bounded channels of depth 1:
//!
//! ```text
//!  robot ──state──▶ [callback] ──Measured──▶ bridge: Backend::write(cmd) returns it
//!  robot ◀──pose─── [callback] ◀──command──── bridge
//! ```
//!
//! The callback waits at most `command_wait` for the bridge's command; if none came (the bridge
//! overran) it repeats the last one, as libfranka does for a lost packet, and counts it. Every
//! command is checked finite before it is handed to franka-rs (it would refuse NaN anyway). On a
//! robot error the loop ends; [`FrankaBackend::recover`] runs franka's automatic error recovery
//! and starts a new loop from the current pose.
//!
//! The connection speaks FCI version 5, the Franka Emika Panda's (libfranka 0.9): a robot that
//! answers with another version is refused with both numbers named, and a robot that accepts
//! the connection but never answers is given up after `connect_timeout`. A state that comes
//! late (the robot's network stalled) leaves the bridge with the last one rather than ending
//! the motion; only the loop's own end (a reflex, a lost connection) is an error. Tested
//! against the fake Panda (`sim_robot::fci`) in `nodes/tests/franka_backend.rs`.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{RecvTimeoutError, SyncSender, sync_channel};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use franka::{
    CartesianPose, ControllerMode, FciVersion, FrankaError, FrankaResult, RealtimeConfig, Robot,
    RobotMode, RobotOptions, RobotState, VersionPolicy,
};
use nalgebra::{Isometry3, Matrix3, Matrix4, Rotation3, Translation3, UnitQuaternion};

use crate::backend::{Backend, BackendError, Measured};

/// Connection settings.
#[derive(Debug, Clone)]
pub struct FrankaConfig {
    /// Robot address (FCI), `host` or `host:port` (the robot's command port is 1337).
    pub address: String,
    /// Require a real-time kernel (libfranka's default) or run anyway.
    pub enforce_realtime: bool,
    /// How long the callback waits for the bridge's command (µs).
    pub command_wait_us: u64,
    /// Cut-off of franka's own low-pass filter on the command (Hz).
    pub cutoff_hz: f64,
    /// How long to wait for the robot to answer the connection (its handshake and first state).
    pub connect_timeout: Duration,
}

impl Default for FrankaConfig {
    fn default() -> Self {
        Self {
            address: "172.16.0.2".into(),
            enforce_realtime: true,
            command_wait_us: 600,
            cutoff_hz: franka::lowpass_filter::DEFAULT_CUTOFF_FREQUENCY,
            connect_timeout: Duration::from_secs(5),
        }
    }
}

fn measured(s: &RobotState) -> Measured {
    let m = Matrix4::from_column_slice(&s.O_T_EE);
    let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
    Measured {
        pose: Isometry3::from_parts(
            Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]),
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r)),
        ),
        q: s.q,
        cycle: (s.time.as_secs_f64() * 1000.0).round() as u64,
    }
}

type LoopResult = (Robot, FrankaResult<()>);

/// The newest state, from the control loop to the bridge: a new one replaces one the bridge
/// has not taken yet, so the bridge always works on the robot's latest state.
#[derive(Debug, Default)]
struct Mailbox {
    slot: Mutex<(Option<Measured>, bool)>,
    ready: Condvar,
}

impl Mailbox {
    /// Leave `m` for the bridge; false once the bridge has gone.
    fn put(&self, m: Measured) -> bool {
        let Ok(mut slot) = self.slot.lock() else {
            return false;
        };
        if slot.1 {
            return false;
        }
        slot.0 = Some(m);
        self.ready.notify_one();
        true
    }

    /// The newest state within `timeout` (`Ok(None)`: none came); `Err` once closed.
    fn take(&self, timeout: Duration) -> Result<Option<Measured>, ()> {
        let slot = self.slot.lock().map_err(|_| ())?;
        let (mut slot, _) = self
            .ready
            .wait_timeout_while(slot, timeout, |s| s.0.is_none() && !s.1)
            .map_err(|_| ())?;
        match slot.0.take() {
            Some(m) => Ok(Some(m)),
            None if slot.1 => Err(()),
            None => Ok(None),
        }
    }

    /// Either side is done: wake the other.
    fn close(&self) {
        if let Ok(mut slot) = self.slot.lock() {
            slot.1 = true;
        }
        self.ready.notify_all();
    }
}

/// The bridge's command and the robot cycle of the state it answers.
#[derive(Debug, Clone, Copy)]
struct Answer {
    pose: [f64; 16],
    cycle: u64,
}

/// Cycles a late bridge is bridged by extrapolation before the pose is held (a held pose at
/// speed is a discontinuity the robot stops on: the safe end of a bridge that stopped
/// answering).
pub const MAX_EXTRAPOLATED: u32 = 5;

/// The pose stream the control loop sends: the bridge's command when it came in time, else the
/// last ones carried on at their velocity and acceleration (translation; the orientation held)
/// for at most [`MAX_EXTRAPOLATED`] cycles, as the robot carries a lost command on — holding the
/// last pose at speed, or dropping the acceleration while the arm accelerates, would be a
/// discontinuity the robot stops on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stream {
    /// The last three poses sent, newest first.
    sent: [[f64; 16]; 3],
    extrapolated: u32,
}

impl Stream {
    /// A stream starting at rest at `pose` (column-major 4×4).
    pub fn new(pose: [f64; 16]) -> Self {
        Self {
            sent: [pose; 3],
            extrapolated: 0,
        }
    }

    /// The last pose sent.
    pub fn last(&self) -> [f64; 16] {
        self.sent[0]
    }

    /// The pose for this cycle: `fresh` when the bridge answered in time.
    pub fn next(&mut self, fresh: Option<[f64; 16]>) -> [f64; 16] {
        let [a, b, c] = self.sent;
        let pose = match fresh {
            Some(p) => {
                self.extrapolated = 0;
                p
            }
            None if self.extrapolated < MAX_EXTRAPOLATED => {
                self.extrapolated += 1;
                let mut p = a;
                for (i, x) in p.iter_mut().enumerate().skip(12).take(3) {
                    *x = 3.0 * a[i] - 3.0 * b[i] + c[i];
                }
                p
            }
            None => a,
        };
        self.sent = [pose, a, b];
        pose
    }
}

/// The real Panda.
pub struct FrankaBackend {
    cfg: FrankaConfig,
    robot: Option<Robot>,
    thread: Option<JoinHandle<LoopResult>>,
    states: Option<Arc<Mailbox>>,
    commands: Option<SyncSender<Answer>>,
    held: Arc<AtomicU64>,
    late: u64,
    last: Option<Measured>,
}

/// The FCI version this backend speaks (the Panda's).
pub const FCI_VERSION: u16 = 5;

/// The connection error in words a person at the robot can act on.
fn connect_error(address: &str, e: FrankaError) -> BackendError {
    BackendError::Connection(match e {
        FrankaError::IncompatibleVersion {
            server_version,
            library_version,
        } => format!(
            "the robot at {address} speaks FCI protocol version {server_version}; this bridge \
             speaks version {library_version} (the Franka Emika Panda's, libfranka 0.9). \
             Version 10 is a Franka Research 3, which this bridge does not drive; on a Panda, \
             use a system image with FCI version {library_version}"
        ),
        other => format!("robot at {address}: {other}"),
    })
}

impl FrankaBackend {
    /// Connect to the robot (no motion yet). A robot that does not answer within
    /// `cfg.connect_timeout` is given up (its connection attempt ends when the process does).
    pub fn connect(cfg: FrankaConfig) -> Result<Self, BackendError> {
        let rt = if cfg.enforce_realtime {
            RealtimeConfig::Enforce
        } else {
            RealtimeConfig::Ignore
        };
        let options = RobotOptions::new(rt).with_version(VersionPolicy::Exact(FciVersion::V5));
        let (tx, rx) = sync_channel(1);
        let address = cfg.address.clone();
        std::thread::Builder::new()
            .name("franka-connect".into())
            .spawn(move || {
                let _ = tx.send(Robot::with_options(&address, options));
            })
            .map_err(|e| BackendError::Connection(e.to_string()))?;
        let robot = match rx.recv_timeout(cfg.connect_timeout) {
            Ok(r) => r.map_err(|e| connect_error(&cfg.address, e))?,
            Err(_) => {
                return Err(BackendError::Connection(format!(
                    "the robot at {} did not answer within {:.1} s (is FCI activated in Desk, \
                     and is this the robot's address?)",
                    cfg.address,
                    cfg.connect_timeout.as_secs_f64()
                )));
            }
        };
        Ok(Self {
            cfg,
            robot: Some(robot),
            thread: None,
            states: None,
            commands: None,
            held: Arc::new(AtomicU64::new(0)),
            late: 0,
            last: None,
        })
    }

    /// Cycles in which the bridge's command came late and the last one was repeated.
    pub fn held_cycles(&self) -> u64 {
        self.held.load(Ordering::Relaxed)
    }

    /// Cycles in which the robot's state came late and the bridge went on with the last one.
    pub fn late_states(&self) -> u64 {
        self.late
    }

    fn start_loop(&mut self) -> Result<(), BackendError> {
        let robot = self
            .robot
            .take()
            .ok_or_else(|| BackendError::Connection("control loop already running".into()))?;
        let mailbox = Arc::new(Mailbox::default());
        let state_tx = Arc::clone(&mailbox);
        let (cmd_tx, cmd_rx) = sync_channel::<Answer>(1);
        let wait = Duration::from_micros(self.cfg.command_wait_us);
        let cutoff = self.cfg.cutoff_hz;
        let held = Arc::clone(&self.held);
        let thread = std::thread::Builder::new()
            .name("franka-1khz".into())
            .spawn(move || {
                let mut stream: Option<Stream> = None;
                let result = robot.control_cartesian_pose(
                    |state: &RobotState, _dt: franka::Duration| {
                        let s = stream.get_or_insert_with(|| Stream::new(state.O_T_EE_c));
                        let m = measured(state);
                        // Hand the state over (replacing one the bridge has not taken).
                        if !state_tx.put(m) {
                            return franka::motion_finished(CartesianPose::new(s.last()));
                        }
                        let deadline = Instant::now() + wait;
                        let fresh = loop {
                            let left = deadline.saturating_duration_since(Instant::now());
                            match cmd_rx.recv_timeout(left) {
                                // An answer to an earlier state came late: that cycle went
                                // out extrapolated; wait for the answer to this one.
                                Ok(a) if a.cycle < m.cycle => {}
                                Ok(a) if a.pose.iter().all(|v| v.is_finite()) => {
                                    break Some(a.pose);
                                }
                                Ok(_) | Err(RecvTimeoutError::Timeout) => break None,
                                Err(RecvTimeoutError::Disconnected) => {
                                    return franka::motion_finished(CartesianPose::new(s.last()));
                                }
                            }
                        };
                        if fresh.is_none() {
                            held.fetch_add(1, Ordering::Relaxed);
                        }
                        CartesianPose::new(s.next(fresh))
                    },
                    ControllerMode::CartesianImpedance,
                    false,
                    cutoff,
                );
                state_tx.close();
                (robot, result)
            })
            .map_err(|e| BackendError::Connection(e.to_string()))?;
        self.thread = Some(thread);
        self.states = Some(mailbox);
        self.commands = Some(cmd_tx);
        Ok(())
    }

    fn loop_error(&mut self) -> BackendError {
        if let Some(m) = self.states.take() {
            m.close();
        }
        self.commands = None;
        match self.thread.take().map(JoinHandle::join) {
            Some(Ok((robot, result))) => {
                self.robot = Some(robot);
                match result {
                    Ok(()) => BackendError::Connection("motion finished".into()),
                    Err(e) => BackendError::Robot(e.to_string()),
                }
            }
            Some(Err(_)) => BackendError::Connection("control thread panicked".into()),
            None => BackendError::Connection("no control loop".into()),
        }
    }

    fn next_state(&mut self, timeout: Duration) -> Result<Measured, BackendError> {
        let rx = self
            .states
            .as_ref()
            .ok_or_else(|| BackendError::Connection("no control loop".into()))?;
        match rx.take(timeout) {
            Ok(Some(m)) => {
                self.last = Some(m);
                Ok(m)
            }
            // Late, the loop still running: go on with the last state.
            Ok(None) if self.thread.as_ref().is_some_and(|t| !t.is_finished()) => {
                self.late += 1;
                self.last
                    .ok_or_else(|| BackendError::Connection("no state from the robot yet".into()))
            }
            Ok(None) | Err(()) => Err(self.loop_error()),
        }
    }
}

impl Drop for FrankaBackend {
    /// End a running motion (the loop sees its channels close and finishes at the last
    /// command) before the connection closes.
    fn drop(&mut self) {
        if let Some(m) = self.states.take() {
            m.close();
        }
        self.commands = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Backend for FrankaBackend {
    fn paced_by_robot(&self) -> bool {
        true
    }

    fn read(&mut self) -> Result<Measured, BackendError> {
        if self.thread.is_none()
            && let Some(robot) = &self.robot
        {
            let mut s = robot
                .read_once()
                .map_err(|e| BackendError::Connection(e.to_string()))?;
            // A bridge that takes over after another one died finds the robot stopped in a
            // reflex (`communication_constraints_violation`): clear it, the robot at rest where
            // it stopped, and start from there.
            if s.robot_mode == RobotMode::Reflex {
                robot
                    .automatic_error_recovery()
                    .map_err(|e| BackendError::Connection(e.to_string()))?;
                s = robot
                    .read_once()
                    .map_err(|e| BackendError::Connection(e.to_string()))?;
            }
            return Ok(measured(&s));
        }
        match self.last {
            Some(m) => Ok(m),
            None => self.next_state(Duration::from_millis(100)),
        }
    }

    fn write(&mut self, o_t_ee: &[f64; 16]) -> Result<Measured, BackendError> {
        if o_t_ee.iter().any(|v| !v.is_finite()) {
            return Err(BackendError::NonFinite);
        }
        if self.thread.is_none() {
            self.start_loop()?;
            // The first state of the motion, before the first command.
            self.next_state(Duration::from_millis(100))?;
        }
        let tx = self
            .commands
            .as_ref()
            .ok_or_else(|| BackendError::Connection("no control loop".into()))?;
        let answer = Answer {
            pose: *o_t_ee,
            cycle: self.last.map_or(0, |m| m.cycle),
        };
        if tx.try_send(answer).is_err() && self.thread.as_ref().is_some_and(|t| t.is_finished()) {
            return Err(self.loop_error());
        }
        self.next_state(Duration::from_millis(5))
    }

    fn recover(&mut self) -> Result<(), BackendError> {
        if self.thread.is_some() {
            let _ = self.loop_error();
        }
        let robot = self
            .robot
            .as_ref()
            .ok_or_else(|| BackendError::Connection("no robot".into()))?;
        robot
            .automatic_error_recovery()
            .map_err(|e| BackendError::Connection(e.to_string()))?;
        self.last = None;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(x: f64) -> [f64; 16] {
        let mut m = [0.0; 16];
        for i in [0, 5, 10, 15] {
            m[i] = 1.0;
        }
        m[12] = x;
        m
    }

    #[test]
    fn a_late_command_is_carried_on_at_its_velocity_and_acceleration_then_held() {
        // x = t² / 2 (1 m/s² from rest), one pose per millisecond.
        let x = |k: f64| 0.5 * (k * 1e-3) * (k * 1e-3);
        let mut s = Stream::new(at(0.0));
        for k in 1..=3 {
            assert_eq!(s.next(Some(at(x(f64::from(k))))), at(x(f64::from(k))));
        }
        // Late: the motion goes on accelerating, not a stop or a jerk in one cycle.
        for k in 1..=MAX_EXTRAPOLATED {
            let p = s.next(None);
            let want = x(f64::from(3 + k));
            assert!((p[12] - want).abs() < 1e-15, "{k}: {} vs {want}", p[12]);
        }
        // The bridge stays silent: held, the robot's own checks stop it.
        let held = s.last();
        assert_eq!(s.next(None), held);
        assert_eq!(s.next(None), held);
        // It answers again: its pose, and extrapolation is possible again.
        assert_eq!(s.next(Some(at(1e-3))), at(1e-3));
        let p = s.next(None);
        assert!((p[12] - (3.0 * 1e-3 - 3.0 * held[12] + held[12])).abs() < 1e-15);
    }
}
