//! Robot backends behind one trait: read the measured state, write one cycle's command, report
//! and recover from errors. The real Panda is [`crate::franka`] (behind the `franka` feature);
//! the simulated one lives with the simulator (`sim_robot::backend::SimBackend`), and the
//! simulated cell's Panda over iceoryx2 with the bridge process (`nodes::bridge`).

use nalgebra::Isometry3;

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
    /// The robot's cycle counter is the bridge's clock: each cycle advances by the robot's
    /// time since the last state (a state the bridge missed is not a missed step of the
    /// motion, a late one not an extra step). A backend stepped once per command (the
    /// simulations) keeps the fixed 1 ms.
    fn paced_by_robot(&self) -> bool {
        false
    }
}
