//! `hrc plan`: the planner open loop on a task ([`crate::harness::plan`]).

use std::io::Write;
use std::path::PathBuf;

use anyhow::{Context, Result};

use crate::harness::plan::{self, PlanFile, PlanOptions, ScriptedObstacle};

/// `hrc plan` arguments.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Task file (TOML with [task], optional [planner] and [obstacle]).
    #[arg(long)]
    pub task: Option<PathBuf>,
    /// Output CSV; standard output when absent.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// A still obstacle at X,Y,Z (m), replacing the file's [obstacle].
    #[arg(long, value_name = "X,Y,Z", value_parser = super::parse_point)]
    pub obstacle: Option<[f64; 3]>,
    /// Blend knob xi in [0, 1], replacing the file's planner.xi.
    #[arg(long)]
    pub xi: Option<f64>,
    /// Planner period (s, or with a unit: 1ms).
    #[arg(long, default_value = "1ms", value_parser = super::parse_secs)]
    pub dt: f64,
    /// Give up after this long if the task is not done (s, or with a unit: 2m).
    #[arg(long, default_value = "120", value_parser = super::parse_secs)]
    pub max_duration: f64,
}

/// Run the planner and write the trajectory.
pub fn run(a: Args) -> Result<()> {
    let mut file = match &a.task {
        Some(p) => PlanFile::load(p)?,
        None => PlanFile::figure6(),
    };
    if let Some(p) = a.obstacle {
        file.obstacle = Some(ScriptedObstacle::still(p));
    }
    if let Some(x) = a.xi {
        file.planner.xi = x;
    }
    file.validate().context("invalid options")?;
    let opts = PlanOptions {
        dt: a.dt,
        max_duration_s: a.max_duration,
        ..PlanOptions::default()
    };
    let result = plan::run(&file, &opts)?;
    let csv = plan::to_csv(&result);
    match &a.out {
        Some(path) => crate::atomic_file::write(path, csv.as_bytes())
            .with_context(|| format!("cannot write {}", path.display()))?,
        None => std::io::stdout().lock().write_all(csv.as_bytes())?,
    }
    let s = plan::summarize(&result);
    tracing::info!(
        duration_s = s.duration_s,
        completed = s.completed,
        min_alpha = s.min_alpha,
        max_displacement_m = s.max_displacement_m,
        min_obstacle_distance_m = s.min_obstacle_distance_m,
        t_comp_us_p50 = s.t_comp_us_p50,
        t_comp_us_p99 = s.t_comp_us_p99,
        rows = result.rows.len(),
        "plan finished"
    );
    if let Some(path) = &a.out {
        tracing::info!("trajectory written to {}", path.display());
    }
    if !s.completed {
        tracing::warn!(
            "the task did not complete within {} s: the obstacle blocked it",
            a.max_duration
        );
    }
    Ok(())
}
