//! The simulator's processes, on top of the control PC's (`nodes`): the simulated cell
//! (`hrc node sim_robot`: the operator, the camera and the simulated Panda answering the
//! bridge), its rendered camera's thread, the fake Panda on the robot's network protocol
//! (`hrc node fake_panda`, feature `fci`), and the simulated Panda inside the bridge process
//! (its `internal-sim` backend).

pub mod cell;
#[cfg(feature = "fci")]
pub mod fake_panda;
pub mod frames;

use std::path::PathBuf;

use anyhow::Result;
use nodes::cell::CellConfig;

/// Options of the simulator's processes.
#[derive(Debug, Clone, clap::Args)]
pub struct SimArgs {
    /// Service-name prefix (one per deployment or test).
    #[arg(long, default_value = msgs::topics::DEFAULT_PREFIX)]
    pub prefix: String,
    /// Scenario file (its cell and its simulated world); the built-in default scenario without
    /// it.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// This process's config file (TOML).
    #[arg(long)]
    pub config: Option<PathBuf>,
}

/// The bridge's `internal-sim` backend: a simulated Panda in the bridge process, resting where
/// the cell's task starts.
pub fn internal_sim(cell: &CellConfig) -> Result<Box<dyn robot_bridge::Backend>> {
    Ok(Box::new(crate::SimBackend::new(
        crate::PandaConfig::at_task_start(&cell.task)?,
    )))
}
