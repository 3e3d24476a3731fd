//! `hrc`: the user-facing command of the human–robot cooperation pipeline.

use std::io::Write;
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use launch::plan::{self, PlanFile, PlanOptions, ScriptedObstacle};

#[derive(Parser)]
#[command(
    name = "hrc",
    version,
    about = "Safe human-robot cooperation: B-spline + HMM planner for a Franka Panda"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the planner open loop on a task and write the commanded trajectory as CSV
    /// (t, x, y, z, alpha, state, ...). Default task: the paper's Figure 6.
    Plan {
        /// Task file (TOML with [task], optional [planner] and [obstacle]).
        #[arg(long)]
        task: Option<PathBuf>,
        /// Output CSV; standard output when absent.
        #[arg(long)]
        out: Option<PathBuf>,
        /// A still obstacle at X,Y,Z (m), replacing the file's [obstacle].
        #[arg(long, value_name = "X,Y,Z", value_parser = parse_point)]
        obstacle: Option<[f64; 3]>,
        /// Blend knob xi in [0, 1], replacing the file's planner.xi.
        #[arg(long)]
        xi: Option<f64>,
        /// Planner period (s).
        #[arg(long, default_value_t = 1e-3)]
        dt: f64,
        /// Give up after this long if the task is not done (s).
        #[arg(long, default_value_t = 120.0)]
        max_duration: f64,
    },
}

fn parse_point(s: &str) -> Result<[f64; 3], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>().map_err(|e| format!("`{p}`: {e}")))
        .collect::<Result<_, _>>()?;
    match v[..] {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok([x, y, z]),
        _ => Err(format!("expected three finite numbers X,Y,Z, got `{s}`")),
    }
}

fn main() -> std::process::ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    match run(Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Plan {
            task,
            out,
            obstacle,
            xi,
            dt,
            max_duration,
        } => {
            let mut file = match &task {
                Some(p) => PlanFile::load(p)?,
                None => PlanFile::figure6(),
            };
            if let Some(p) = obstacle {
                file.obstacle = Some(ScriptedObstacle::still(p));
            }
            if let Some(x) = xi {
                file.planner.xi = x;
            }
            file.validate().context("invalid options")?;
            let opts = PlanOptions {
                dt,
                max_duration_s: max_duration,
                ..PlanOptions::default()
            };
            let result = plan::run(&file, &opts)?;
            let csv = plan::to_csv(&result);
            match &out {
                Some(path) => launch::atomic_file::write(path, csv.as_bytes())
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
            if let Some(path) = &out {
                tracing::info!("trajectory written to {}", path.display());
            }
            if !s.completed {
                tracing::warn!(
                    "the task did not complete within {max_duration} s: the obstacle blocked it"
                );
            }
            Ok(())
        }
    }
}
