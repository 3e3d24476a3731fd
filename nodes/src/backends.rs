//! The robots the bridge process drives, behind [`robot_bridge::Backend`]: the simulated cell's
//! Panda over iceoryx2 ([`IpcBackend`], the default of `hrc up`), a simulated Panda inside the
//! bridge process (`internal-sim`, for replays without the cell: the simulator's, handed to
//! [`crate::robot_bridge::run`] by a binary built with it), and the real Panda through
//! franka-rs (`franka`, built with `--features franka`).

use anyhow::Result;
use msgs::ipc::{Ipc, Pub, Sub};
use msgs::{Header, RobotCommand, RobotState, command_flags, topics};
use robot_bridge::{Backend, BackendError, Measured};
use serde::Deserialize;

/// Which robot the bridge drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, clap::ValueEnum, Default)]
#[serde(rename_all = "kebab-case")]
pub enum BackendKind {
    /// The simulated cell's Panda, over iceoryx2.
    #[default]
    Sim,
    /// A simulated Panda inside the bridge process (needs the simulator: `hrc` with its `sim`
    /// feature).
    InternalSim,
    /// The real Panda (franka-rs; needs `--features franka`).
    Franka,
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
            pose: panda::from_matrix(&s.o_t_ee)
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

/// One of the backends.
pub enum AnyBackend {
    /// The simulated cell's Panda over iceoryx2.
    Ipc(Box<IpcBackend>),
    /// A backend the binary provides (the simulator's Panda in this process).
    Provided(Box<dyn Backend>),
    /// The real Panda.
    #[cfg(feature = "franka")]
    Franka(Box<robot_bridge::franka::FrankaBackend>),
}

impl AnyBackend {
    /// The backend behind the trait.
    pub fn get(&mut self) -> &mut dyn Backend {
        match self {
            AnyBackend::Ipc(b) => b.as_mut(),
            AnyBackend::Provided(b) => b.as_mut(),
            #[cfg(feature = "franka")]
            AnyBackend::Franka(b) => b.as_mut(),
        }
    }
}
