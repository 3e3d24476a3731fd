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
    /// The bridge's safety shield: a verified braking check every cycle (on by default, as in
    /// the launch files' bridge).
    #[arg(long, value_enum, default_value_t = super::ShieldArg::Ssm)]
    pub shield: super::ShieldArg,
    /// Where camera observations come from, replacing the scenario's `sim_camera.source`:
    /// `markers` (noise model) or `rendered` (rendered frames through the AprilTag detector).
    #[arg(long, value_enum)]
    pub camera: Option<CameraArg>,
    /// Add a camera to the scenario (repeatable): a TOML file with `[sim]` (the simulated
    /// camera, an `[[extra_cameras]]` entry) and `[model]` (the tracker's, a `[perception]
    /// cameras` entry), e.g. `launch/config/overhead_camera.toml`.
    #[arg(long = "add-camera", value_name = "FILE")]
    pub add_cameras: Vec<PathBuf>,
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
    /// Record the run into this MCAP file, in the recorder's format (the same channels,
    /// schemas and 3D view; times on the virtual clock, starting now on the wall clock).
    #[arg(long, value_name = "FILE.mcap")]
    pub mcap: Option<PathBuf>,
    /// With --mcap: the 1 kHz streams in protobuf (about a fifth of JSON's bytes).
    #[arg(long, requires = "mcap")]
    pub compact: bool,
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
    let (mut sc, dir) = sim_robot::scenario::load_scenario(a.scenario.as_deref())?;
    if let Some(c) = a.camera {
        sc.sim_camera.source = c.into();
    }
    crate::harness::tune::apply(&mut sc.cell.planner, &a.sets)?;
    super::add_cameras(&mut sc, &a.add_cameras)?;
    let opts = sim::SimOptions {
        controller: a.controller,
        xi: a.xi,
        seed: a.seed,
        ssm: a.ssm,
        shield: a.shield.mode(),
        // No trace without --out: memory stays flat however long the run.
        trace_every: if a.out.is_some() { 10 } else { 0 },
        ..sim::SimOptions::default()
    };
    let wall = std::time::Instant::now();
    let run = match &a.mcap {
        None => sim::run(&sc, &dir, &opts)?,
        Some(file) => {
            let scenario_text = match &a.scenario {
                Some(p) => nodes::cell::read_config_text(p)?.into_bytes(),
                None => toml::to_string(&sc)?.into_bytes(),
            };
            record(&sc, &dir, &opts, file, scenario_text, &a)?
        }
    };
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

/// The run, recorded into `file`.
fn record(
    sc: &sim_robot::scenario::Scenario,
    dir: &std::path::Path,
    opts: &sim::SimOptions,
    file: &std::path::Path,
    scenario_text: Vec<u8>,
    a: &Args,
) -> Result<sim::SimRun> {
    use crate::ops::recording::encode::{ChannelOptions, RunEncoder, channels, wall_offset_now};
    use crate::ops::recording::sink::{Attachment, McapSink, Sinks};
    let scene_period_s = crate::ops::recording::scene::SCENE_PERIOD_S;
    let sinks = Sinks {
        mcap: Some(McapSink::create(
            file,
            &channels(ChannelOptions {
                camera: false,
                compact: a.compact,
            }),
        )?),
        live: None,
    };
    let scene = crate::ops::recording::scene::SceneModel::new(&sc.cell, scene_period_s)?;
    // Scenario time 0 is now on the wall clock.
    let offset = wall_offset_now() + msgs::clock::now_ns() as i128 - sim::virtual_ns(0.0) as i128;
    let mut enc = RunEncoder::new(sinks, Some(scene), scene_period_s, offset)
        .compact(a.compact)
        .with_description(panda::urdf::generate(&sc.cell.robot.arm()));
    let run = sim::run_recorded(sc, dir, opts, &mut enc)?;
    let mut meta = std::collections::BTreeMap::new();
    meta.insert("scenario".to_string(), sc.name.clone());
    meta.insert("controller".to_string(), a.controller.name().to_string());
    meta.insert("seed".to_string(), opts.seed.unwrap_or(sc.seed).to_string());
    meta.insert("passed".to_string(), run.passed.to_string());
    meta.insert("metrics".to_string(), serde_json::to_string(&run.metrics)?);
    let recording = enc.metadata("sim");
    let end = enc.wall(sim::virtual_ns(run.simulated_s));
    let attachment = Attachment {
        name: "scenario.toml".into(),
        media_type: "application/toml".into(),
        data: scenario_text,
    };
    enc.into_sinks().mcap.expect("a file").finish(
        &[
            ("hrc.recording".into(), recording),
            ("hrc.sim".into(), meta),
        ],
        &[attachment],
        end,
    )?;
    tracing::info!("recorded into {}", file.display());
    Ok(run)
}
