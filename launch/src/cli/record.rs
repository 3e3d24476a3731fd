//! `hrc record`: every topic to an MCAP file ([`crate::ops::record`]).

use std::path::PathBuf;

use anyhow::Result;
use sim_robot::scenario::Scenario;

use crate::ops::record::{self, RecordOptions};

/// `hrc record` arguments.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Service prefix.
    #[arg(long, default_value = msgs::topics::DEFAULT_PREFIX)]
    pub prefix: String,
    /// Output file; runs/<timestamp>/run.mcap when absent.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Scenario whose task draws the nominal path in the 3D scene.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Period of the 3D scene updates (s).
    #[arg(long, default_value_t = 0.05)]
    pub scene_period: f64,
    /// Stop after this many seconds.
    #[arg(long)]
    pub duration: Option<f64>,
}

/// Record until SIGINT/SIGTERM or the duration.
pub fn run(a: Args) -> Result<()> {
    anyhow::ensure!(
        a.scene_period.is_finite() && a.scene_period > 0.0,
        "--scene-period must be positive"
    );
    let out = match a.out {
        Some(o) => o,
        None => record::default_out(&std::env::current_dir()?),
    };
    let scenario = a
        .scenario
        .map(|p| Scenario::load(&p).map_err(anyhow::Error::msg))
        .transpose()?;
    record::run(&RecordOptions {
        prefix: a.prefix,
        out,
        scenario,
        scene_period_s: a.scene_period,
        duration_s: a.duration,
    })?;
    Ok(())
}
