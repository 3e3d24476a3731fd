//! `hrc sim`: the stages in lockstep on one scenario ([`crate::harness::sim`]).

use std::path::PathBuf;

use anyhow::Result;
use nodes::stages::controllers::Controller;

use crate::harness::{report, sim};

/// `hrc sim --camera`.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum CameraArg {
    /// The noise model.
    Markers,
    /// Rendered frames through the AprilTag detector.
    Rendered,
}

impl From<CameraArg> for sim_robot::camera::CameraSource {
    fn from(c: CameraArg) -> Self {
        match c {
            CameraArg::Markers => Self::Markers,
            CameraArg::Rendered => Self::Rendered,
        }
    }
}

/// `hrc sim` arguments.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scenario file.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Blend knob xi, replacing the scenario's.
    #[arg(long)]
    pub xi: Option<f64>,
    /// Controller.
    #[arg(long, value_enum, default_value_t = Controller::BsplineHmm)]
    pub controller: Controller,
    /// Seed, replacing the scenario's.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Switch the ISO/TS 15066 monitor in the bridge on.
    #[arg(long)]
    pub ssm: bool,
    /// Where camera observations come from, replacing the scenario's `camera.source`:
    /// `markers` (noise model) or `rendered` (rendered frames through the AprilTag detector).
    #[arg(long, value_enum)]
    pub camera: Option<CameraArg>,
    /// Print one JSON object with the metrics and `passed` on standard output.
    #[arg(long)]
    pub json: bool,
    /// Exit non-zero when the run did not pass (unsafe, or not done within the scenario's
    /// budget), after printing its figures: for scripts and CI.
    #[arg(long)]
    pub strict: bool,
    /// Write trace.csv and Figure 9 style plots (SVG) into this folder.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Replace a planner parameter (repeatable), by the names `hrc tune` takes, e.g.
    /// `--set avoidance.clear_m=0.2`.
    #[arg(long = "set", value_name = "NAME=VALUE", value_parser = crate::harness::tune::parse_assignment)]
    pub sets: Vec<(String, f64)>,
}

/// What `hrc sim` prints: the run's metrics and whether it passed.
#[derive(serde::Serialize)]
struct SimJson<'a> {
    #[serde(flatten)]
    metrics: &'a crate::harness::metrics::RunMetrics,
    passed: bool,
}

/// Run the scenario and print its metrics.
pub fn run(a: Args) -> Result<()> {
    let (mut sc, dir) = nodes::load_scenario(a.scenario.as_deref())?;
    if let Some(c) = a.camera {
        sc.camera.source = c.into();
    }
    crate::harness::tune::apply(&mut sc.planner, &a.sets)?;
    let opts = sim::SimOptions {
        controller: a.controller,
        xi: a.xi,
        seed: a.seed,
        ssm: a.ssm,
        // No trace without --out: memory stays flat however long the run.
        trace_every: if a.out.is_some() { 10 } else { 0 },
        ..sim::SimOptions::default()
    };
    let wall = std::time::Instant::now();
    let run = sim::run(&sc, &dir, &opts)?;
    let wall_s = wall.elapsed().as_secs_f64();
    if let Some(d) = &a.out {
        report::write(&run, d)?;
        tracing::info!("trace and plots written to {}", d.display());
    }
    tracing::info!(
        scenario = sc.name,
        controller = a.controller.name(),
        simulated_s = run.simulated_s,
        wall_s,
        real_time_factor = run.simulated_s / wall_s,
        passed = run.passed,
        "simulation finished"
    );
    tracing::info!(camera = ?run.camera, "camera");
    if let Some(d) = &run.detector {
        tracing::info!(detector = ?d, "rendered frames");
    }
    let out = SimJson {
        metrics: &run.metrics,
        passed: run.passed,
    };
    if a.json {
        println!("{}", serde_json::to_string(&out)?);
    } else {
        println!("{}", serde_json::to_string_pretty(&out)?);
    }
    anyhow::ensure!(
        run.passed || !a.strict,
        "{}: the run did not pass (--strict)",
        sc.name
    );
    Ok(())
}
