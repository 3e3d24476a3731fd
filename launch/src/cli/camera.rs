//! `hrc camera render|detect|render-board|calibrate-extrinsics`: recorded camera-frame
//! directories ([`crate::ops::camera`]) and a second camera's calibration
//! ([`crate::ops::calibrate`]).

use std::io::Write;
use std::path::PathBuf;

use anyhow::{Context, Result};

use crate::ops::{calibrate, camera};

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
    /// Render a tag board seen by the scenario's camera 0 and camera K at random poses both
    /// see: OUT/camera0 and OUT/cameraK (frames, timestamps.csv) and OUT/truth.json (camera
    /// K's true pose), for trying `calibrate-extrinsics` on known ground truth.
    #[cfg(feature = "sim")]
    RenderBoard {
        /// Scenario with two or more cameras (its `[[extra_cameras]]`).
        #[arg(long)]
        scenario: PathBuf,
        /// The camera to calibrate against camera 0.
        #[arg(long, default_value_t = 1)]
        camera: usize,
        /// The board (TOML: family, rows, cols, tag_size_m, spacing_m, first_id).
        #[arg(long)]
        board: PathBuf,
        /// Board poses.
        #[arg(long, default_value_t = 20)]
        views: usize,
        /// New directory to write.
        #[arg(long)]
        out: PathBuf,
    },
    /// Camera K's pose from frames of a tag board that camera 0 and camera K took together:
    /// the two directories' frames paired by capture stamp, the board's pose in each, one joint
    /// adjustment; prints the residuals and camera K's extrinsics for the cell's `[perception]
    /// cameras` (JSON with `--json`). A non-zero exit when too few views show the board to both.
    CalibrateExtrinsics {
        /// Camera 0's frames.
        dir0: PathBuf,
        /// Camera K's frames.
        dir_k: PathBuf,
        /// The board (TOML: family, rows, cols, tag_size_m, spacing_m, first_id).
        #[arg(long)]
        board: PathBuf,
        /// The camera calibrated (its intrinsics: the cell's `[[cameras]]`).
        #[arg(long, default_value_t = 1)]
        camera: usize,
        /// Camera 0's pose and every camera's intrinsics.
        #[command(flatten)]
        cell: CellChoice,
        /// Largest difference of two paired frames' stamps (s, or with a unit: 5ms); the board
        /// stands still meanwhile.
        #[arg(long, default_value = "5ms", value_parser = super::parse_secs)]
        max_skew: f64,
        /// Check against a `truth.json` of `render-board` (the errors join the report).
        #[arg(long)]
        truth: Option<PathBuf>,
        /// The report as JSON on standard output.
        #[arg(long)]
        json: bool,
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
        /// The cell whose [camera] table holds the calibration and the marker.
        #[command(flatten)]
        cell: CellChoice,
        /// Print the summary as JSON on standard output instead of the CSV rows.
        #[arg(long)]
        json: bool,
    },
}

/// Which cell: `--cell FILE` (the built-in bench cell without it) or, in builds with the
/// simulator, `--scenario FILE` (its cell).
#[derive(Debug, clap::Args)]
pub struct CellChoice {
    /// Cell file (the built-in bench cell without it).
    #[arg(long)]
    cell: Option<PathBuf>,
    /// Or a scenario file: its cell.
    #[cfg(feature = "sim")]
    #[arg(long, conflicts_with = "cell")]
    scenario: Option<PathBuf>,
}

impl CellChoice {
    fn load(&self) -> Result<nodes::CellConfig> {
        #[cfg(feature = "sim")]
        if let Some(s) = &self.scenario {
            return Ok(sim_robot::scenario::load_scenario(Some(s))?.0.cell);
        }
        nodes::CellConfig::load(self.cell.as_deref())
    }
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
        #[cfg(feature = "sim")]
        CameraCmd::RenderBoard {
            scenario,
            camera,
            board,
            views,
            out,
        } => {
            let (sc, _) = sim_robot::scenario::load_scenario(Some(&scenario))?;
            let board = calibrate::load_board(&board)?;
            let n = calibrate::render_board(&sc, camera, &board, views, &out)?;
            tracing::info!(views = n, "board frames written to {}", out.display());
        }
        CameraCmd::CalibrateExtrinsics {
            dir0,
            dir_k,
            board,
            camera,
            cell,
            max_skew,
            truth,
            json,
        } => {
            let cell = cell.load()?;
            let board = calibrate::load_board(&board)?;
            let r =
                calibrate::calibrate_extrinsics(&cell, camera, &board, &dir0, &dir_k, max_skew)?;
            let mut v = serde_json::to_value(&r)?;
            if let Some(t) = truth {
                let text = nodes::cell::read_config_text(&t)?;
                let t: calibrate::BoardTruth =
                    serde_json::from_str(&text).with_context(|| format!("in {}", t.display()))?;
                let (want, got) = (t.in_camera0.isometry(), r.in_camera0.isometry());
                v["truth"] = serde_json::json!({
                    "translation_error_m": (want.translation.vector - got.translation.vector).norm(),
                    "rotation_error_deg": want.rotation.angle_to(&got.rotation).to_degrees(),
                });
            }
            if json {
                println!("{}", serde_json::to_string_pretty(&v)?);
            } else {
                let c = &r.calibration;
                println!(
                    "camera {camera} against camera 0: {} views of {} frame pairs\n\
                     reprojection: camera 0 {:.3} px RMS ({:.3} max), camera {camera} {:.3} px \
                     RMS ({:.3} max)\n\
                     single views about the result: {:.1} mm RMS ({:.1} max), {:.3}° RMS \
                     ({:.3} max)",
                    c.views,
                    r.pairs,
                    c.rms_px_a,
                    c.max_px_a,
                    c.rms_px_b,
                    c.max_px_b,
                    c.spread_rms_m * 1e3,
                    c.spread_max_m * 1e3,
                    c.spread_rms_deg,
                    c.spread_max_deg
                );
                if let Some(t) = v.get("truth") {
                    println!(
                        "against the truth: {:.2} mm, {:.3}°",
                        t["translation_error_m"].as_f64().unwrap_or(f64::NAN) * 1e3,
                        t["rotation_error_deg"].as_f64().unwrap_or(f64::NAN)
                    );
                }
                let e = &r.extrinsics;
                println!(
                    "# camera {camera}'s entry of the cell's [perception] cameras (its \
                     measurement_sigma_m as before):\nextrinsics = {{ translation_m = {:?}, \
                     rpy_rad = {:?} }}",
                    e.translation_m, e.rpy_rad
                );
            }
        }
        CameraCmd::Detect {
            dir,
            config,
            cell,
            json,
        } => {
            let cell = cell.load()?;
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
