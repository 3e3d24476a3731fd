//! `hrc eval`: the suite × controllers × xi, aggregated like the paper's Table 1
//! ([`crate::harness::eval`]).

use std::path::PathBuf;

use anyhow::{Context, Result};
use nodes::stages::controllers::Controller;
use sim_robot::scenario::Scenario;

use crate::harness::eval;

/// `hrc eval` arguments.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Folder of scenario files [default: the repository's sim_robot/scenarios, found from
    /// the working folder, then from this executable's place, then from the source it was built
    /// from].
    #[arg(long)]
    pub suite: Option<PathBuf>,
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
    /// The bridge's safety shield, each value a configuration of every controller (comma
    /// separated): `off`, `ssm` (the default, as `hrc sim` and the launch files), `pfl`.
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = vec![super::ShieldArg::Ssm])]
    pub shield: Vec<super::ShieldArg>,
    /// Worker threads.
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Use only these scenarios: "odd" or "even" file positions (the tune/report split).
    #[arg(long)]
    pub split: Option<String>,
    /// Also print every scenario's figures (after the summary table).
    #[arg(long)]
    pub per_scenario: bool,
    /// Replace a planner parameter in every scenario (repeatable), by the names `hrc tune`
    /// takes, e.g. `--set avoidance.enabled=0` for the paper's method alone.
    #[arg(long = "set", value_name = "NAME=VALUE", value_parser = crate::harness::tune::parse_assignment)]
    pub sets: Vec<(String, f64)>,
    /// Add a camera to every scenario (repeatable): a TOML file with `[sim]` and `[model]`
    /// (`hrc sim --add-camera`), e.g. `launch/config/overhead_camera.toml`.
    #[arg(long = "add-camera", value_name = "FILE")]
    pub add_cameras: Vec<PathBuf>,
}

/// Evaluate and print the table.
pub fn run(a: Args) -> Result<()> {
    let suite = super::suite(a.suite.as_deref())?;
    let mut scenarios = super::split(Scenario::load_suite(&suite)?, a.split.as_deref())?;
    for (path, sc) in scenarios.iter_mut() {
        crate::harness::tune::apply(&mut sc.cell.planner, &a.sets)
            .with_context(|| path.display().to_string())?;
        super::add_cameras(sc, &a.add_cameras).with_context(|| path.display().to_string())?;
    }
    anyhow::ensure!(
        !scenarios.is_empty(),
        "no scenario files in {}",
        suite.display()
    );
    let shields: Vec<_> = a.shield.iter().map(|s| s.mode()).collect();
    let configs = eval::expand(&a.controller, &a.xi, a.ssm, &shields)?;
    let mut rows = Vec::new();
    let mut scenario_rows = Vec::new();
    for cfg in configs {
        let runs = eval::evaluate_runs(&scenarios, cfg, a.seeds, a.threads)?;
        let row = eval::aggregate(cfg, &runs);
        if a.per_scenario {
            scenario_rows.extend(eval::per_scenario(&scenarios, cfg, a.seeds, &runs));
        }
        tracing::info!(
            controller = row.controller,
            xi = row.xi,
            speedup = row.speedup,
            "evaluated"
        );
        rows.push(row);
    }
    if a.json && a.per_scenario {
        let v = serde_json::json!({ "rows": rows, "scenarios": scenario_rows });
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else if a.json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
    } else {
        print!("{}", eval::table(&rows));
        if a.per_scenario {
            println!();
            print!("{}", eval::scenario_table(&scenario_rows));
        }
    }
    Ok(())
}
