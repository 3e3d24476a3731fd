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
//! and starts a new loop from the current pose. Tested only to build here: it needs a robot.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;
use std::time::Duration;

use franka::{
    CartesianPose, ControllerMode, FrankaResult, RealtimeConfig, Robot, RobotMode, RobotState,
};
use nalgebra::{Isometry3, Matrix3, Matrix4, Rotation3, Translation3, UnitQuaternion};

use crate::backend::{Backend, BackendError, Measured};

/// Connection settings.
#[derive(Debug, Clone)]
pub struct FrankaConfig {
    /// Robot address (FCI).
    pub address: String,
    /// Require a real-time kernel (libfranka's default) or run anyway.
    pub enforce_realtime: bool,
    /// How long the callback waits for the bridge's command (µs).
    pub command_wait_us: u64,
    /// Cut-off of franka's own low-pass filter on the command (Hz).
    pub cutoff_hz: f64,
}

impl Default for FrankaConfig {
    fn default() -> Self {
        Self {
            address: "172.16.0.2".into(),
            enforce_realtime: true,
            command_wait_us: 600,
            cutoff_hz: franka::lowpass_filter::DEFAULT_CUTOFF_FREQUENCY,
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

/// The real Panda.
pub struct FrankaBackend {
    cfg: FrankaConfig,
    robot: Option<Robot>,
    thread: Option<JoinHandle<LoopResult>>,
    states: Option<Receiver<Measured>>,
    commands: Option<SyncSender<[f64; 16]>>,
    held: Arc<AtomicU64>,
    last: Option<Measured>,
}

impl FrankaBackend {
    /// Connect to the robot (no motion yet).
    pub fn connect(cfg: FrankaConfig) -> Result<Self, BackendError> {
        let rt = if cfg.enforce_realtime {
            RealtimeConfig::Enforce
        } else {
            RealtimeConfig::Ignore
        };
        let robot =
            Robot::new(&cfg.address, rt).map_err(|e| BackendError::Connection(e.to_string()))?;
        Ok(Self {
            cfg,
            robot: Some(robot),
            thread: None,
            states: None,
            commands: None,
            held: Arc::new(AtomicU64::new(0)),
            last: None,
        })
    }

    /// Cycles in which the bridge's command came late and the last one was repeated.
    pub fn held_cycles(&self) -> u64 {
        self.held.load(Ordering::Relaxed)
    }

    fn start_loop(&mut self) -> Result<(), BackendError> {
        let robot = self
            .robot
            .take()
            .ok_or_else(|| BackendError::Connection("control loop already running".into()))?;
        let (state_tx, state_rx) = sync_channel::<Measured>(1);
        let (cmd_tx, cmd_rx) = sync_channel::<[f64; 16]>(1);
        let wait = Duration::from_micros(self.cfg.command_wait_us);
        let cutoff = self.cfg.cutoff_hz;
        let held = Arc::clone(&self.held);
        let thread = std::thread::Builder::new()
            .name("franka-1khz".into())
            .spawn(move || {
                let mut last: Option<[f64; 16]> = None;
                let result = robot.control_cartesian_pose(
                    |state: &RobotState, _dt: franka::Duration| {
                        let hold = *last.get_or_insert(state.O_T_EE_c);
                        // Hand the state over; if the bridge has not taken the previous one, it
                        // is late and this one is dropped (it will read the next).
                        let _ = match state_tx.try_send(measured(state)) {
                            Err(TrySendError::Disconnected(_)) => {
                                return franka::motion_finished(CartesianPose::new(hold));
                            }
                            other => other,
                        };
                        let cmd = match cmd_rx.recv_timeout(wait) {
                            Ok(c) if c.iter().all(|v| v.is_finite()) => c,
                            Ok(_) | Err(RecvTimeoutError::Timeout) => {
                                held.fetch_add(1, Ordering::Relaxed);
                                hold
                            }
                            Err(RecvTimeoutError::Disconnected) => {
                                return franka::motion_finished(CartesianPose::new(hold));
                            }
                        };
                        last = Some(cmd);
                        CartesianPose::new(cmd)
                    },
                    ControllerMode::CartesianImpedance,
                    false,
                    cutoff,
                );
                (robot, result)
            })
            .map_err(|e| BackendError::Connection(e.to_string()))?;
        self.thread = Some(thread);
        self.states = Some(state_rx);
        self.commands = Some(cmd_tx);
        Ok(())
    }

    fn loop_error(&mut self) -> BackendError {
        self.states = None;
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
        match rx.recv_timeout(timeout) {
            Ok(m) => {
                self.last = Some(m);
                Ok(m)
            }
            Err(_) => Err(self.loop_error()),
        }
    }
}

impl Backend for FrankaBackend {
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
        if tx.try_send(*o_t_ee).is_err() && self.thread.as_ref().is_some_and(|t| t.is_finished()) {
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
