//! `hrc`: the user-facing command of the human–robot cooperation pipeline.

use std::io::Write;
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use launch::baselines::Controller;
use launch::plan::{self, PlanFile, PlanOptions, ScriptedObstacle};
use launch::sim::SimOptions;
use sim_robot::scenario::Scenario;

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
    /// Start the pipeline's processes from a launch file (built-in default: the simulated
    /// cell on the demo scenario), supervise them, record the run to
    /// runs/<timestamp>/run.mcap and print its summary (the run's metrics) as JSON.
    Up {
        /// Launch file (TOML); the built-in default when absent.
        launch: Option<PathBuf>,
        /// Stop after this many seconds (otherwise: when the simulated cell finishes, or on
        /// SIGINT/SIGTERM).
        #[arg(long)]
        duration: Option<f64>,
        /// Run folder (recording, logs, summary); runs/<timestamp>/ when absent.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Service prefix, replacing the launch file's.
        #[arg(long)]
        prefix: Option<String>,
    },
    /// Record every topic to an MCAP file until SIGINT/SIGTERM (started by `hrc up`).
    Record {
        /// Service prefix.
        #[arg(long, default_value = msgs::topics::DEFAULT_PREFIX)]
        prefix: String,
        /// Output file; runs/<timestamp>/run.mcap when absent.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Scenario whose task draws the nominal path in the 3D scene.
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Period of the 3D scene updates (s).
        #[arg(long, default_value_t = 0.05)]
        scene_period: f64,
        /// Stop after this many seconds.
        #[arg(long)]
        duration: Option<f64>,
    },
    /// Per-stage and end-to-end latency, the bridge's period error and message rates of a
    /// recording.
    Profile {
        /// The recording.
        file: PathBuf,
        /// Print JSON instead of tables.
        #[arg(long)]
        json: bool,
    },
    /// Republish the recorded camera observations (or perception estimates) of a recording
    /// with fresh stamps, to drive perception, planner and bridge without the simulated cell.
    Replay {
        /// The recording.
        file: PathBuf,
        /// What to republish.
        #[arg(long, value_enum, default_value_t = launch::replay::What::Markers)]
        topic: launch::replay::What,
        /// Service prefix.
        #[arg(long, default_value = msgs::topics::DEFAULT_PREFIX)]
        prefix: String,
        /// Playback speed (1 = as recorded).
        #[arg(long, default_value_t = 1.0)]
        speed: f64,
        /// Wait this long for the readers before starting (s).
        #[arg(long, default_value_t = 1.0)]
        wait: f64,
    },
    /// Run one process of the pipeline.
    Node {
        #[command(subcommand)]
        which: NodeKind,
    },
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
    /// Run the simulated cell, perception, planner, bridge and simulated Panda in one process
    /// under a virtual clock, and print the metrics. Default: the hand-above-EE scenario.
    Sim {
        /// Scenario file.
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Blend knob xi, replacing the scenario's.
        #[arg(long)]
        xi: Option<f64>,
        /// Controller.
        #[arg(long, value_enum, default_value_t = Controller::BsplineHmm)]
        controller: Controller,
        /// Seed, replacing the scenario's.
        #[arg(long)]
        seed: Option<u64>,
        /// Switch the ISO/TS 15066 monitor in the bridge on.
        #[arg(long)]
        ssm: bool,
        /// Where camera observations come from, replacing the scenario's `camera.source`:
        /// `markers` (noise model) or `rendered` (rendered frames through the AprilTag detector).
        #[arg(long, value_enum)]
        camera: Option<CameraArg>,
        /// Print one JSON object with the metrics on standard output.
        #[arg(long)]
        json: bool,
        /// Write trace.csv and Figure 9 style plots (SVG) into this folder.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Camera-path tools: render a scenario's camera frames to a directory, or run the AprilTag
    /// detector and pose solver over a directory of frames.
    Camera {
        #[command(subcommand)]
        what: CameraCmd,
    },
    /// Run every scenario of a folder for each controller and xi, and print the aggregated table.
    Eval {
        /// Folder of scenario files.
        #[arg(long, default_value = "sim_robot/scenarios")]
        suite: PathBuf,
        /// xi values for bspline-hmm (comma separated).
        #[arg(long, value_delimiter = ',', default_values_t = vec![1.0, 0.0, 0.5])]
        xi: Vec<f64>,
        /// Controllers (comma separated).
        #[arg(long, value_enum, value_delimiter = ',', default_values_t = vec![Controller::BsplineHmm])]
        controller: Vec<Controller>,
        /// Seeds per scenario.
        #[arg(long, default_value_t = 1)]
        seeds: u64,
        /// Switch the ISO/TS 15066 monitor on.
        #[arg(long)]
        ssm: bool,
        /// Worker threads.
        #[arg(long, default_value_t = 2)]
        threads: usize,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Print the distances and times a planner configuration implies (half-speed and stop
    /// distances, deflection at 10/20/30 cm, settling time). The file may be a scenario, a task
    /// file (its [planner] table is used) or a bare planner configuration; without one, the
    /// defaults.
    Params {
        /// Configuration file.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Perception deviation to assume for the hand (m).
        #[arg(long, default_value_t = 0.01)]
        obstacle_sigma: f64,
    },
    /// Sweep a parameter grid (or a seeded random search) over a scenario suite and mark the
    /// Pareto front of safety (rho) against productivity (task-time overhead).
    Tune {
        /// Folder of scenario files.
        #[arg(long, default_value = "sim_robot/scenarios")]
        suite: PathBuf,
        /// Grid file (TOML with [grid] and/or [random]).
        #[arg(long)]
        grid: PathBuf,
        /// Seeds per scenario.
        #[arg(long, default_value_t = 1)]
        seeds: u64,
        /// Use only these scenarios: "odd" or "even" file positions (a tune/report split).
        #[arg(long)]
        split: Option<String>,
        /// Worker threads.
        #[arg(long, default_value_t = 2)]
        threads: usize,
        /// Write table.md, points.json and pareto.svg into this folder.
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

/// The pipeline's processes, each started as `hrc node <name>` (by `hrc up`, a shell script or
/// a systemd unit).
#[derive(Subcommand)]
enum CameraCmd {
    /// Render the frames the scenario's camera sees (rendered camera, `[vision]` settings) into
    /// a new directory: PNG frames, timestamps.csv, and truth.csv (the marker's true
    /// camera-frame position).
    Render {
        /// Scenario file (the built-in hand-above-EE scenario without it).
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Seconds of camera time from t = 0.
        #[arg(long, default_value_t = 5.0)]
        seconds: f64,
        /// New directory to write.
        #[arg(long)]
        out: PathBuf,
    },
    /// Detect the marker in every frame of a directory; prints one CSV row per frame, then a
    /// JSON summary (counters, and the position error when a truth.csv is beside the frames)
    /// on standard error.
    Detect {
        /// Directory of PNG/PGM frames.
        dir: PathBuf,
        /// Perception process config whose [camera] table holds the calibration and marker.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Scenario whose [vision] table gives the defaults.
        #[arg(long)]
        scenario: Option<PathBuf>,
    },
}

/// `hrc sim --camera`.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum CameraArg {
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

#[derive(Subcommand)]
enum NodeKind {
    /// The simulated cell: operator, camera, and the simulated Panda answering the bridge.
    #[command(name = "sim_robot")]
    SimRobot {
        #[command(flatten)]
        common: launch::nodes::Common,
    },
    /// Marker observations to obstacle estimates.
    Perception {
        #[command(flatten)]
        common: launch::nodes::Common,
    },
    /// Obstacle estimates and robot state to setpoints.
    Planner {
        #[command(flatten)]
        common: launch::nodes::Common,
    },
    /// The 1 kHz robot bridge.
    #[command(name = "robot_bridge")]
    RobotBridge {
        #[command(flatten)]
        common: launch::nodes::Common,
        /// Backend, replacing the config file's.
        #[arg(long, value_enum)]
        backend: Option<launch::nodes::bridge::BackendKind>,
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
        Command::Up {
            launch: file,
            duration,
            out,
            prefix,
        } => {
            let (lf, base) = match &file {
                Some(p) => (
                    launch::up::LaunchFile::parse(
                        &std::fs::read_to_string(p)
                            .with_context(|| format!("reading {}", p.display()))?,
                        &p.display().to_string(),
                    )?,
                    p.parent().map(PathBuf::from).unwrap_or_default(),
                ),
                None => (
                    launch::up::LaunchFile::parse(
                        launch::up::DEFAULT_LAUNCH,
                        "built-in launch file",
                    )?,
                    PathBuf::from("."),
                ),
            };
            if let Some(d) = duration {
                anyhow::ensure!(
                    d.is_finite() && d > 0.0,
                    "--duration must be positive, got {d}"
                );
            }
            let out_dir = match out {
                Some(o) => o,
                None => launch::record::default_out(&std::env::current_dir()?)
                    .parent()
                    .map(PathBuf::from)
                    .context("run folder")?,
            };
            let summary = launch::up::run(
                &lf,
                &base,
                &launch::up::UpOptions {
                    duration_s: duration,
                    out_dir: out_dir.clone(),
                    prefix,
                    exe: std::env::current_exe()?,
                },
            )?;
            match summary {
                Some(summary) => {
                    println!("{}", serde_json::to_string_pretty(&summary)?);
                    tracing::info!(
                        passed = summary.passed,
                        gaps = summary.sequence_gaps,
                        "run summary written to {}",
                        out_dir.join("summary.json").display()
                    );
                }
                None => tracing::info!("not recorded (record = false): no summary"),
            }
            Ok(())
        }
        Command::Record {
            prefix,
            out,
            scenario,
            scene_period,
            duration,
        } => {
            anyhow::ensure!(
                scene_period.is_finite() && scene_period > 0.0,
                "--scene-period must be positive"
            );
            let out = match out {
                Some(o) => o,
                None => launch::record::default_out(&std::env::current_dir()?),
            };
            let scenario = scenario
                .map(|p| Scenario::load(&p).map_err(anyhow::Error::msg))
                .transpose()?;
            launch::record::run(&launch::record::RecordOptions {
                prefix,
                out,
                scenario,
                scene_period_s: scene_period,
                duration_s: duration,
            })?;
            Ok(())
        }
        Command::Profile { file, json } => {
            let rec = launch::recording::Recording::load(&file)?;
            let p = launch::profile::profile(&rec);
            if json {
                println!("{}", serde_json::to_string_pretty(&p)?);
            } else {
                print!("{}", launch::profile::table(&p));
            }
            Ok(())
        }
        Command::Replay {
            file,
            topic,
            prefix,
            speed,
            wait,
        } => launch::replay::run(&file, topic, &prefix, speed, wait),
        Command::Node { which } => match which {
            NodeKind::SimRobot { common } => launch::nodes::sim_cell::run(&common),
            NodeKind::Perception { common } => launch::nodes::perception::run(&common),
            NodeKind::Planner { common } => launch::nodes::planner::run(&common),
            NodeKind::RobotBridge { common, backend } => {
                launch::nodes::bridge::run(&common, backend)
            }
        },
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
        Command::Sim {
            scenario,
            xi,
            controller,
            seed,
            ssm,
            camera,
            json,
            out,
        } => {
            let (mut sc, dir) = launch::nodes::load_scenario(scenario.as_deref())?;
            if let Some(x) = xi
                && !(0.0..=1.0).contains(&x)
            {
                anyhow::bail!("--xi must be in [0, 1], got {x}");
            }
            if let Some(c) = camera {
                sc.camera.source = c.into();
            }
            let opts = SimOptions {
                controller,
                xi,
                seed,
                ssm,
                trace_every: if out.is_some() { 10 } else { 1000 },
                ..SimOptions::default()
            };
            let wall = std::time::Instant::now();
            let run = launch::sim::run(&sc, &dir, &opts)?;
            let wall_s = wall.elapsed().as_secs_f64();
            if let Some(d) = &out {
                launch::report::write(&run, d)?;
                tracing::info!("trace and plots written to {}", d.display());
            }
            tracing::info!(
                scenario = sc.name,
                controller = controller.name(),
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
            if json {
                println!("{}", serde_json::to_string(&run.metrics)?);
            } else {
                println!("{}", serde_json::to_string_pretty(&run.metrics)?);
                println!("passed: {}", run.passed);
            }
            Ok(())
        }
        Command::Camera { what } => {
            let load = |p: &Option<PathBuf>| launch::nodes::load_scenario(p.as_deref());
            match what {
                CameraCmd::Render {
                    scenario,
                    seconds,
                    out,
                } => {
                    let (sc, dir) = load(&scenario)?;
                    let n = launch::camera_cli::render(&sc, &dir, &out, seconds)?;
                    tracing::info!(frames = n, "frames written to {}", out.display());
                }
                CameraCmd::Detect {
                    dir,
                    config,
                    scenario,
                } => {
                    let (sc, _) = load(&scenario)?;
                    let cam = match &config {
                        Some(p) => {
                            let text = std::fs::read_to_string(p)
                                .with_context(|| format!("reading {}", p.display()))?;
                            let c: launch::nodes::perception::PerceptionNodeConfig =
                                toml::from_str(&text)
                                    .with_context(|| format!("in {}", p.display()))?;
                            c.camera
                        }
                        None => Default::default(),
                    };
                    let stdout = std::io::stdout();
                    let mut rows = std::io::BufWriter::new(stdout.lock());
                    let r = launch::camera_cli::detect(&dir, &cam, &sc.vision, &mut rows)?;
                    rows.flush()?;
                    eprintln!("{}", serde_json::to_string_pretty(&r)?);
                }
            }
            Ok(())
        }
        Command::Eval {
            suite,
            xi,
            controller,
            seeds,
            ssm,
            threads,
            json,
        } => {
            let scenarios = Scenario::load_suite(&suite)?;
            anyhow::ensure!(
                !scenarios.is_empty(),
                "no scenario files in {}",
                suite.display()
            );
            if let Some(x) = xi.iter().find(|x| !(0.0..=1.0).contains(*x)) {
                anyhow::bail!("--xi values must be in [0, 1], got {x}");
            }
            let mut configs = Vec::new();
            for c in &controller {
                if *c == Controller::BsplineHmm {
                    configs.extend(xi.iter().map(|&x| launch::eval::Config {
                        controller: *c,
                        xi: Some(x),
                        ssm,
                    }));
                } else {
                    configs.push(launch::eval::Config {
                        controller: *c,
                        xi: None,
                        ssm,
                    });
                }
            }
            let mut rows = Vec::new();
            for cfg in configs {
                let row = launch::eval::evaluate(&scenarios, cfg, seeds, threads)?;
                tracing::info!(
                    controller = row.controller,
                    xi = row.xi,
                    speedup = row.speedup,
                    "evaluated"
                );
                rows.push(row);
            }
            if json {
                println!("{}", serde_json::to_string_pretty(&rows)?);
            } else {
                print!("{}", launch::eval::table(&rows));
            }
            Ok(())
        }
        Command::Params {
            config,
            obstacle_sigma,
        } => {
            let cfg = match &config {
                None => planner::PlannerConfig::default(),
                Some(p) => {
                    let text = std::fs::read_to_string(p)
                        .with_context(|| format!("cannot read {}", p.display()))?;
                    let value: toml::Table = toml::from_str(&text)
                        .with_context(|| format!("{} is malformed", p.display()))?;
                    let table = match value.get("planner") {
                        Some(toml::Value::Table(t)) => t.clone(),
                        Some(_) => anyhow::bail!("{}: `planner` must be a table", p.display()),
                        None if value.contains_key("task") || value.contains_key("hand") => {
                            toml::Table::new()
                        }
                        None => value,
                    };
                    let cfg: planner::PlannerConfig = table
                        .try_into()
                        .with_context(|| format!("{}: [planner] is malformed", p.display()))?;
                    cfg.validate()
                        .with_context(|| format!("{}: [planner] is invalid", p.display()))?;
                    cfg
                }
            };
            anyhow::ensure!(
                obstacle_sigma.is_finite() && obstacle_sigma >= 0.0,
                "--obstacle-sigma must be >= 0"
            );
            let r = cfg.resolved()?;
            let imp = planner::physical::Implied::of(&cfg, obstacle_sigma)?;
            println!(
                "raw parameters in force{}:",
                if cfg.physical.is_some() {
                    " (derived from [planner.physical])"
                } else {
                    ""
                }
            );
            println!(
                "  gamma {:.3}, slope {}, stop below alpha_hat {}",
                r.gamma, r.slope, r.alpha_stop_below
            );
            println!(
                "  GMM sigma along {:.4} m, across {:.4} m",
                r.gmm.sigma_along_m, r.gmm.sigma_across_m
            );
            println!(
                "  chi {:.3} N, d_min {}, d_cut {}, hand sigma {} m",
                r.repulsion.chi, r.repulsion.d_min, r.repulsion.d_cut, r.repulsion.hand_sigma_m
            );
            println!(
                "  interior m {:.2} b {:.2} k {:.2}; ends m {:.2} b {:.2} k {:.2}",
                r.interior.m, r.interior.b, r.interior.k, r.ends.m, r.ends.b, r.ends.k
            );
            println!("what they mean (hand known to {obstacle_sigma} m):");
            println!(
                "  half speed: {:.3} m beside the path, {:.3} m ahead along it",
                imp.half_speed_across_m, imp.half_speed_along_m
            );
            println!(
                "  full stop:  {:.3} m beside the path, {:.3} m ahead along it",
                imp.stop_across_m, imp.stop_along_m
            );
            let d = |a: [f64; 3]| format!("{:.3} / {:.3} / {:.3} m", a[0], a[1], a[2]);
            println!(
                "  deflection for a hand at 10 / 20 / 30 cm: interior {}, ends {}",
                d(imp.deflection_interior_m),
                d(imp.deflection_end_m)
            );
            println!(
                "  repulsion zero beyond {:.3} m; largest force {:.1} N",
                imp.repulsion_cutoff_m, imp.max_force_n
            );
            println!(
                "  return within 1 mm from 10 cm: interior {:.3} s, ends {:.3} s",
                imp.settle_interior_s, imp.settle_end_s
            );
            Ok(())
        }
        Command::Tune {
            suite,
            grid,
            seeds,
            split,
            threads,
            out,
        } => {
            let text = std::fs::read_to_string(&grid)
                .with_context(|| format!("cannot read {}", grid.display()))?;
            let points = launch::tune::load_points(&text, &grid.display().to_string())?;
            let mut scenarios = Scenario::load_suite(&suite)?;
            match split.as_deref() {
                None => {}
                Some(s @ ("odd" | "even")) => {
                    let keep = if s == "odd" { 0 } else { 1 };
                    scenarios = scenarios
                        .into_iter()
                        .enumerate()
                        .filter(|(i, _)| i % 2 == keep)
                        .map(|(_, x)| x)
                        .collect();
                }
                Some(other) => anyhow::bail!("--split must be odd or even, got {other}"),
            }
            anyhow::ensure!(
                !scenarios.is_empty(),
                "no scenario files in {}",
                suite.display()
            );
            let wall = std::time::Instant::now();
            let ev = launch::tune::sweep(&scenarios, &points, seeds, threads)?;
            let wall_s = wall.elapsed().as_secs_f64();
            let simulated: f64 = ev.iter().map(|e| e.row.simulated_s).sum();
            let busy = simulated
                / ev.iter()
                    .map(|e| e.row.simulated_s / e.row.speedup)
                    .sum::<f64>();
            tracing::info!(
                per_scenario_real_time_factor = busy,
                cores_busy = simulated / wall_s / busy,
                points = ev.len(),
                wall_s,
                throughput = simulated / wall_s,
                per_core_real_time_factor = simulated / wall_s / threads as f64,
                "sweep finished (throughput: scenario-seconds simulated per wall second)"
            );
            let table = launch::tune::table(&ev);
            print!("{table}");
            if let Some(dir) = &out {
                std::fs::create_dir_all(dir)?;
                launch::atomic_file::write(&dir.join("table.md"), table.as_bytes())?;
                launch::atomic_file::write(
                    &dir.join("points.json"),
                    serde_json::to_string_pretty(&ev)?.as_bytes(),
                )?;
                launch::atomic_file::write(
                    &dir.join("pareto.svg"),
                    launch::tune::plot(&ev).as_bytes(),
                )?;
                tracing::info!("table, points and plot written to {}", dir.display());
            }
            Ok(())
        }
    }
}
