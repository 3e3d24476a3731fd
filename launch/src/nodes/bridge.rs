//! `hrc node robot_bridge`: the 1 kHz loop (DESIGN §5), ros2_control style: read the newest
//! setpoint and obstacle estimate, update the bridge (filter, limits, watchdog, separation
//! monitor), write the command to the backend, publish the measured state with the cycle's
//! timing. Paced by an absolute deadline: sleep (iceoryx2 `node.wait`, which also ends the loop
//! on SIGINT/SIGTERM) until `spin_us` before it, then spin.
//!
//! Backends: `sim` (the simulated cell's Panda over iceoryx2), `internal-sim` (a simulated
//! Panda inside this process, for replays without the cell), `franka` (the real robot, built
//! with `--features franka`).

use std::time::Duration;

use anyhow::{Result, bail};
use msgs::clock::{now_ns, ns_to_s};
use msgs::ipc::{Ipc, Pub, Sub};
use msgs::{
    Header, RobotCommand, RobotState, Stage, bridge_mode, command_flags, topics, track_status,
};
use nalgebra::Vector3;
use robot_bridge::{
    Backend, BackendError, Bridge, BridgeConfig, Limits, Measured, Mode, ObstacleIn, SetpointIn,
    SimBackend,
};
use serde::Deserialize;

use super::Common;

/// Which robot the bridge drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, clap::ValueEnum, Default)]
#[serde(rename_all = "kebab-case")]
pub enum BackendKind {
    /// The simulated cell's Panda, over iceoryx2.
    #[default]
    Sim,
    /// A simulated Panda inside the bridge process.
    InternalSim,
    /// The real Panda (franka-rs; needs `--features franka`).
    Franka,
}

/// `[robot_bridge]` process settings.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BridgeNodeConfig {
    /// Backend.
    pub backend: BackendKind,
    /// Robot address (franka backend).
    pub robot_ip: String,
    /// Spin this long before each deadline instead of sleeping (µs).
    pub spin_us: u64,
    /// How long to wait for the robot's first state at start-up (s).
    pub connect_timeout_s: f64,
    /// The bridge itself (filter, limits, watchdog, workspace, separation monitor).
    pub bridge: BridgeConfig,
    /// Real-time settings.
    pub rt: msgs::rt::RtConfig,
}

impl Default for BridgeNodeConfig {
    fn default() -> Self {
        Self {
            backend: BackendKind::Sim,
            robot_ip: "172.16.0.2".into(),
            spin_us: 200,
            connect_timeout_s: 10.0,
            bridge: BridgeConfig::default(),
            rt: Default::default(),
        }
    }
}

/// The simulated cell's Panda over iceoryx2: `write` publishes the command and returns the
/// newest state the cell reported (the previous cycle's, as a real robot's state is).
pub struct IpcBackend {
    commands: Pub<RobotCommand>,
    feedback: Sub<RobotState>,
    last: Option<RobotState>,
    seen_errors: u64,
    recover: bool,
    /// Header of the next command (the setpoint's stamps).
    pub header: Header,
    cycle: u64,
}

impl IpcBackend {
    /// Connect on `ipc`.
    pub fn new(ipc: &Ipc) -> Result<Self> {
        Ok(Self {
            commands: ipc.publisher(topics::COMMAND)?,
            feedback: ipc.subscriber(topics::FEEDBACK, 1, false)?,
            last: None,
            seen_errors: 0,
            recover: false,
            header: Header::new(0),
            cycle: 0,
        })
    }

    fn measured(s: &RobotState) -> Result<Measured, BackendError> {
        Ok(Measured {
            pose: sim_robot::from_matrix(&s.o_t_ee)
                .map_err(|e| BackendError::Connection(format!("bad state: {}", e.name())))?,
            q: s.q,
            cycle: s.cycle,
        })
    }

    fn poll(&mut self) -> Result<(), BackendError> {
        if let Some(s) = self
            .feedback
            .latest()
            .map_err(|e| BackendError::Connection(e.to_string()))?
        {
            self.last = Some(s);
        }
        Ok(())
    }
}

impl Backend for IpcBackend {
    fn read(&mut self) -> Result<Measured, BackendError> {
        self.poll()?;
        match &self.last {
            Some(s) if s.error != 0 => Err(BackendError::Robot("simulated Panda in error".into())),
            Some(s) => Self::measured(s),
            None => Err(BackendError::Connection(
                "no state from the simulated cell yet".into(),
            )),
        }
    }

    fn write(&mut self, o_t_ee: &[f64; 16]) -> Result<Measured, BackendError> {
        if o_t_ee.iter().any(|v| !v.is_finite()) {
            return Err(BackendError::NonFinite);
        }
        self.cycle += 1;
        let cmd = RobotCommand {
            header: self.header,
            o_t_ee: *o_t_ee,
            cycle: self.cycle,
            flags: if std::mem::take(&mut self.recover) {
                command_flags::RECOVER
            } else {
                0
            },
            reserved: 0,
        };
        self.commands
            .send(cmd)
            .map_err(|e| BackendError::Connection(e.to_string()))?;
        self.poll()?;
        let s = self
            .last
            .ok_or_else(|| BackendError::Connection("no state from the simulated cell".into()))?;
        if s.robot_errors > self.seen_errors {
            self.seen_errors = s.robot_errors;
            return Err(BackendError::Robot("simulated Panda reflex".into()));
        }
        Self::measured(&s)
    }

    fn recover(&mut self) -> Result<(), BackendError> {
        self.recover = true;
        Ok(())
    }
}

enum AnyBackend {
    Ipc(Box<IpcBackend>),
    Sim(Box<SimBackend>),
    #[cfg(feature = "franka")]
    Franka(Box<robot_bridge::franka::FrankaBackend>),
}

impl AnyBackend {
    fn get(&mut self) -> &mut dyn Backend {
        match self {
            AnyBackend::Ipc(b) => b.as_mut(),
            AnyBackend::Sim(b) => b.as_mut(),
            #[cfg(feature = "franka")]
            AnyBackend::Franka(b) => b.as_mut(),
        }
    }
}

fn mode_code(m: Mode) -> u32 {
    match m {
        Mode::Tracking => bridge_mode::TRACKING,
        Mode::StaleSetpoint => bridge_mode::STALE_SETPOINT,
        Mode::StaleObstacle => bridge_mode::STALE_OBSTACLE,
        Mode::ProtectiveStop => bridge_mode::PROTECTIVE_STOP,
    }
}

/// Run the bridge until a termination signal arrives.
pub fn run(common: &Common, backend: Option<BackendKind>) -> Result<()> {
    let mut cfg: BridgeNodeConfig = common.config()?;
    if let Some(b) = backend {
        cfg.backend = b;
    }
    cfg.bridge.validate().map_err(anyhow::Error::msg)?;
    anyhow::ensure!(
        cfg.spin_us < 1000,
        "spin_us must be below the 1000 µs period"
    );
    super::apply_rt(&cfg.rt)?;
    if let Err(e) = msgs::rt::set_timer_slack_ns(1) {
        tracing::warn!("timer slack not set: {e}");
    }
    let ipc = Ipc::new("robot_bridge", &common.prefix)?;
    let mut backend = match cfg.backend {
        BackendKind::Sim => AnyBackend::Ipc(Box::new(IpcBackend::new(&ipc)?)),
        BackendKind::InternalSim => {
            let (sc, _) = common.scenario()?;
            let first = planner::Planner::new(sc.planner.clone(), sc.task.clone())?
                .last()
                .position;
            AnyBackend::Sim(Box::new(SimBackend::new(crate::sim::start_config(&first)?)))
        }
        #[cfg(feature = "franka")]
        BackendKind::Franka => AnyBackend::Franka(Box::new(
            robot_bridge::franka::FrankaBackend::connect(robot_bridge::franka::FrankaConfig {
                address: cfg.robot_ip.clone(),
                ..Default::default()
            })?,
        )),
        #[cfg(not(feature = "franka"))]
        BackendKind::Franka => bail!("this hrc was built without the `franka` feature"),
    };
    let setpoints = ipc.subscriber(topics::SETPOINT, 1, false)?;
    let obstacles = ipc.subscriber(topics::OBSTACLE, 1, false)?;
    let mut state_out = ipc.publisher(topics::STATE)?;
    // The robot's state first: the bridge starts where the robot is.
    let t_wait = now_ns();
    let start = loop {
        match backend.get().read() {
            Ok(m) => break m,
            Err(e) if ns_to_s(now_ns() - t_wait) > cfg.connect_timeout_s => {
                bail!("no robot state after {} s: {e}", cfg.connect_timeout_s)
            }
            Err(_) => {
                if !ipc.wait(Duration::from_millis(5)) {
                    return Ok(());
                }
            }
        }
    };
    let mut bridge = Bridge::new(cfg.bridge, &start.pose).map_err(anyhow::Error::msg)?;
    tracing::info!(backend = ?cfg.backend, "bridge up at 1 kHz");
    const PERIOD: u64 = 1_000_000;
    let mut deadline = now_ns() + PERIOD;
    let mut sp_header = Header::new(0);
    let mut last_obstacle: Option<ObstacleIn> = None;
    let mut meas = start;
    let mut errors = 0u64;
    let mut overruns = 0u64;
    let mut last_cmd = bridge.last().motion;
    let spin = cfg.spin_us * 1000;
    loop {
        let now = now_ns();
        if deadline > now + spin && !ipc.wait(Duration::from_nanos(deadline - now - spin)) {
            break;
        }
        while now_ns() < deadline {
            std::hint::spin_loop();
        }
        let t_start = now_ns();
        // read
        let mut sp_in = None;
        if let Some(sp) = setpoints.latest()? {
            sp_header = sp.header;
            sp_in = Some(SetpointIn {
                stamp: sp.header.at(Stage::PlannerOut).map_or(f64::NAN, ns_to_s),
                position: Vector3::from(sp.position),
                velocity: Vector3::from(sp.velocity),
            });
        }
        if let Some(e) = obstacles.latest()? {
            last_obstacle = Some(ObstacleIn {
                stamp: e.time_s,
                hand: matches!(e.status, track_status::VALID | track_status::COASTING)
                    .then(|| Vector3::from(e.mean)),
            });
        }
        // update
        let out = *bridge.cycle(
            ns_to_s(t_start),
            sp_in.as_ref(),
            last_obstacle.as_ref(),
            1e-3,
        );
        let m = out.motion;
        if Limits::PANDA.broken_by(&last_cmd, &m, 1e-3) {
            errors += 1;
        }
        last_cmd = m;
        // write
        let mut header = Header::new(0);
        header.inherit(&sp_header);
        header.stamp(Stage::BridgeIn, t_start);
        if let AnyBackend::Ipc(b) = &mut backend {
            b.header = header;
            b.header.stamp(Stage::BridgeOut, now_ns());
        }
        match backend.get().write(&out.o_t_ee) {
            Ok(x) => meas = x,
            Err(e) => {
                errors += 1;
                tracing::warn!("backend: {e}; recovering");
                backend.get().recover()?;
                bridge = Bridge::new(*bridge.config(), &meas.pose).map_err(anyhow::Error::msg)?;
                last_cmd = bridge.last().motion;
            }
        }
        header.stamp(Stage::BridgeOut, now_ns());
        let o_t_ee = sim_robot::to_matrix(&meas.pose);
        let end = now_ns();
        if end > deadline + PERIOD {
            overruns += 1;
        }
        state_out.send(RobotState {
            header,
            o_t_ee,
            q: meas.q,
            command_velocity: m.v.into(),
            command_acceleration: m.a.into(),
            deadline_ns: deadline,
            cycle: meas.cycle,
            robot_errors: errors,
            overruns,
            speed_scale: out.ssm.map_or(1.0, |v| v.speed_scale),
            mode: mode_code(out.mode),
            error: 0,
        })?;
        deadline += PERIOD;
        if end > deadline {
            // Missed whole periods: start again from now rather than bursting to catch up.
            deadline = end + PERIOD;
        }
    }
    tracing::info!(counters = ?bridge.counters(), overruns, errors, "bridge stopped");
    Ok(())
}
