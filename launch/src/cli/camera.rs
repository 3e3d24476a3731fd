//! `hrc camera render|detect`: recorded camera-frame directories ([`crate::ops::camera`]).

use std::io::Write;
use std::path::PathBuf;

use anyhow::Result;

use crate::ops::camera;

/// Camera-path tools.
#[derive(Debug, clap::Subcommand)]
pub enum CameraCmd {
    /// Render the frames the scenario's camera sees (its cell's `[camera]`, its `[sim_camera]`
    /// images) into a new directory: PNG frames, timestamps.csv, and truth.csv (the marker's
    /// true camera-frame position).
    #[cfg(feature = "sim")]
    Render {
        /// Scenario file (the built-in hand-above-EE scenario without it).
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Camera time to render from t = 0 (s, or with a unit: 500ms); `--seconds` is its
        /// old name.
        #[arg(long = "duration", alias = "seconds", default_value = "5", value_parser = super::parse_secs)]
        seconds: f64,
        /// New directory to write.
        #[arg(long)]
        out: PathBuf,
    },
    /// Detect the marker in every frame of a directory; prints one CSV row per frame, then a
    /// JSON summary (counters, and the position error when a truth.csv is beside the frames)
    /// on standard error (with `--json`: the summary alone, on standard output).
    Detect {
        /// Directory of PNG/PGM frames.
        dir: PathBuf,
        /// Perception process config (its [camera] table: the recorded frames' rate).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Cell file whose [camera] table holds the calibration and the marker (the built-in
        /// bench cell without it).
        #[arg(long, conflicts_with = "scenario")]
        cell: Option<PathBuf>,
        /// Or a scenario: its cell's [camera].
        #[cfg(feature = "sim")]
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Print the summary as JSON on standard output instead of the CSV rows.
        #[arg(long)]
        json: bool,
    },
}

/// Run the tool.
pub fn run(what: CameraCmd) -> Result<()> {
    match what {
        #[cfg(feature = "sim")]
        CameraCmd::Render {
            scenario,
            seconds,
            out,
        } => {
            let (sc, dir) = sim_robot::scenario::load_scenario(scenario.as_deref())?;
            let n = camera::render(&sc, &dir, &out, seconds)?;
            tracing::info!(frames = n, "frames written to {}", out.display());
        }
        CameraCmd::Detect {
            dir,
            config,
            cell,
            #[cfg(feature = "sim")]
            scenario,
            json,
        } => {
            #[cfg(feature = "sim")]
            let cell = match scenario {
                Some(s) => sim_robot::scenario::load_scenario(Some(&s))?.0.cell,
                None => nodes::CellConfig::load(cell.as_deref())?,
            };
            #[cfg(not(feature = "sim"))]
            let cell = nodes::CellConfig::load(cell.as_deref())?;
            let cfg: nodes::perception::PerceptionNodeConfig =
                nodes::load_config(config.as_deref())?;
            if json {
                let r = camera::detect(&dir, &cfg.camera, &cell.camera, &mut std::io::sink())?;
                println!("{}", serde_json::to_string_pretty(&r)?);
            } else {
                let stdout = std::io::stdout();
                let mut rows = std::io::BufWriter::new(stdout.lock());
                let r = camera::detect(&dir, &cfg.camera, &cell.camera, &mut rows)?;
                rows.flush()?;
                eprintln!("{}", serde_json::to_string_pretty(&r)?);
            }
        }
    }
    Ok(())
}
