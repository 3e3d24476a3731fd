//! `hrc eval`: the suite × controllers × xi, aggregated like the paper's Table 1
//! ([`crate::harness::eval`]).

use std::path::PathBuf;

use anyhow::Result;
use nodes::stages::controllers::Controller;
use sim_robot::scenario::Scenario;

use crate::harness::eval;

/// `hrc eval` arguments.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Folder of scenario files.
    #[arg(long, default_value = "sim_robot/scenarios")]
    pub suite: PathBuf,
    /// xi values for bspline-hmm (comma separated).
    #[arg(long, value_delimiter = ',', default_values_t = vec![1.0, 0.0, 0.5])]
    pub xi: Vec<f64>,
    /// Controllers (comma separated).
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = vec![Controller::BsplineHmm])]
    pub controller: Vec<Controller>,
    /// Seeds per scenario.
    #[arg(long, default_value_t = 1)]
    pub seeds: u64,
    /// Switch the ISO/TS 15066 monitor on.
    #[arg(long)]
    pub ssm: bool,
    /// Worker threads.
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// Evaluate and print the table.
pub fn run(a: Args) -> Result<()> {
    let scenarios = Scenario::load_suite(&a.suite)?;
    anyhow::ensure!(
        !scenarios.is_empty(),
        "no scenario files in {}",
        a.suite.display()
    );
    let configs = eval::expand(&a.controller, &a.xi, a.ssm)?;
    let mut rows = Vec::new();
    for cfg in configs {
        let row = eval::evaluate(&scenarios, cfg, a.seeds, a.threads)?;
        tracing::info!(
            controller = row.controller,
            xi = row.xi,
            speedup = row.speedup,
            "evaluated"
        );
        rows.push(row);
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
    } else {
        print!("{}", eval::table(&rows));
    }
    Ok(())
}
