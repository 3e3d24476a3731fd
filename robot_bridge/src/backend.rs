//! Robot backends behind one trait: read the measured state, write one cycle's command, report
//! and recover from errors. The simulated Panda here; the real one in [`crate::franka`] behind
//! the `franka` feature.

use nalgebra::Isometry3;
use sim_robot::{PandaConfig, SimPanda};

/// The measured state the bridge publishes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measured {
    /// Measured flange pose in the base frame.
    pub pose: Isometry3<f64>,
    /// Joint positions (rad).
    pub q: [f64; 7],
    /// Robot-side cycle counter.
    pub cycle: u64,
}

/// Why a backend failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BackendError {
    /// The robot aborted the motion (libfranka's error name).
    #[error("robot error: {0}")]
    Robot(String),
    /// A command with NaN or infinity was refused before it reached the robot.
    #[error("non-finite command refused")]
    NonFinite,
    /// The connection to the robot failed or closed.
    #[error("connection: {0}")]
    Connection(String),
}

/// A robot the bridge can drive at 1 kHz.
pub trait Backend {
    /// The current measured state.
    fn read(&mut self) -> Result<Measured, BackendError>;
    /// Send one cycle's command `O_T_EE_c` (column-major 4×4); returns the state measured after it.
    fn write(&mut self, o_t_ee: &[f64; 16]) -> Result<Measured, BackendError>;
    /// Clear an error so that a new motion can start.
    fn recover(&mut self) -> Result<(), BackendError>;
}

/// The simulated Panda as a backend.
#[derive(Debug, Clone)]
pub struct SimBackend {
    panda: SimPanda,
}

impl SimBackend {
    /// A simulated Panda with the given controller settings.
    pub fn new(cfg: PandaConfig) -> Self {
        Self {
            panda: SimPanda::new(cfg),
        }
    }

    /// The simulated robot (for ground truth and tests).
    pub fn panda(&self) -> &SimPanda {
        &self.panda
    }

    fn measured(&self) -> Measured {
        let s = self.panda.state();
        let mut q = [0.0; 7];
        q.copy_from_slice(s.q.as_slice());
        Measured {
            pose: s.o_t_ee,
            q,
            cycle: s.cycle,
        }
    }
}

impl Backend for SimBackend {
    fn read(&mut self) -> Result<Measured, BackendError> {
        match self.panda.state().last_error {
            Some(e) => Err(BackendError::Robot(e.name())),
            None => Ok(self.measured()),
        }
    }

    fn write(&mut self, o_t_ee: &[f64; 16]) -> Result<Measured, BackendError> {
        if o_t_ee.iter().any(|v| !v.is_finite()) {
            return Err(BackendError::NonFinite);
        }
        self.panda
            .step(Some((o_t_ee, None)))
            .map_err(|e| BackendError::Robot(e.name()))?;
        Ok(self.measured())
    }

    fn recover(&mut self) -> Result<(), BackendError> {
        self.panda.recover();
        Ok(())
    }
}
