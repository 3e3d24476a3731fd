//! `hrc up`: start the processes of a launch file, supervise them (restart policy per process),
//! forward SIGINT/SIGTERM, shut down in order, and summarise the run from its recording (the
//! metrics of `docs/design.md` §7, computed from ground truth exactly as `hrc sim` computes them).
//!
//! Shut-down order: planner first (the bridge's watchdog then stops the robot on its own),
//! then perception, the simulated cell, the bridge, and the recorder last so that it records
//! everything. Each gets SIGTERM and `stop_timeout_s` before SIGKILL.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use sim_robot::scenario::Scenario;

use crate::harness::metrics::RunMetrics;
use crate::harness::summary;
use crate::ops::recording::Recording;

/// The built-in default launch file: the simulated cell on the demo scenario, recorded.
pub const DEFAULT_LAUNCH: &str = include_str!("../../launch/default.toml");
/// The built-in demo scenario of the default launch file.
pub const DEMO_SCENARIO: &str = include_str!("../../scenarios/demo.toml");

/// When a process is restarted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Restart {
    /// Never: its exit ends the run.
    Never,
    /// After a non-zero exit or a signal.
    OnFailure,
    /// After any exit.
    Always,
}

/// The processes `hrc up` knows.
pub const KINDS: [&str; 4] = ["sim_robot", "perception", "planner", "robot_bridge"];

/// One process of a launch file.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ProcessSpec {
    /// One of [`KINDS`].
    pub name: String,
    /// Extra arguments after `hrc node <name> --prefix P --scenario S`.
    #[serde(default)]
    pub args: Vec<String>,
    /// Restart policy.
    #[serde(default = "default_restart")]
    pub restart: Restart,
    /// Most restarts before the run is given up.
    #[serde(default = "default_max_restarts")]
    pub max_restarts: u32,
    /// Wait this long before a restart (s), like systemd's `RestartSec`.
    #[serde(default = "default_restart_delay")]
    pub restart_delay_s: f64,
    /// A clean exit (status 0) of this process ends the run (the simulated cell's, when the
    /// scenario is finished).
    #[serde(default)]
    pub ends_run: bool,
}

fn default_restart() -> Restart {
    Restart::OnFailure
}
fn default_max_restarts() -> u32 {
    5
}
fn default_restart_delay() -> f64 {
    1.0
}

/// A launch file.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct LaunchFile {
    /// Service prefix.
    #[serde(default = "default_prefix")]
    pub prefix: String,
    /// Scenario file (relative to the launch file); the built-in demo scenario when absent.
    pub scenario: Option<PathBuf>,
    /// Record to `run.mcap` in the run folder.
    #[serde(default = "yes")]
    pub record: bool,
    /// Scene update period of the recording (s).
    #[serde(default = "default_scene_period")]
    pub scene_period_s: f64,
    /// Serve the recorded channels live to Foxglove over WebSocket on this address
    /// (`ws://127.0.0.1:8765` by default; `""` for no live view).
    #[serde(default = "default_live")]
    pub live: String,
    /// Camera frames into the recording, at most this many a second, when the camera path is
    /// on (a rendered or real camera); 0 for none.
    #[serde(default = "default_camera_fps")]
    pub camera_fps: f64,
    /// SIGTERM → SIGKILL grace (s).
    #[serde(default = "default_stop_timeout")]
    pub stop_timeout_s: f64,
    /// The processes, in start order.
    pub process: Vec<ProcessSpec>,
}

fn default_prefix() -> String {
    msgs::topics::DEFAULT_PREFIX.into()
}
fn yes() -> bool {
    true
}
fn default_camera_fps() -> f64 {
    2.0
}
fn default_live() -> String {
    crate::ops::record::DEFAULT_LIVE.into()
}
fn default_scene_period() -> f64 {
    crate::ops::scene::SCENE_PERIOD_S
}
fn default_stop_timeout() -> f64 {
    3.0
}

impl LaunchFile {
    /// Parse and validate (errors name the field).
    pub fn parse(text: &str, name: &str) -> Result<Self> {
        let f: Self = toml::from_str(text).with_context(|| format!("in {name}"))?;
        if f.prefix.is_empty() || f.prefix.contains(char::is_whitespace) {
            bail!("{name}: prefix must be non-empty without whitespace");
        }
        if !(f.scene_period_s.is_finite() && f.scene_period_s > 0.0) {
            bail!("{name}: scene_period_s must be positive");
        }
        if !(f.camera_fps.is_finite() && (0.0..=60.0).contains(&f.camera_fps)) {
            bail!("{name}: camera_fps must be in [0, 60]");
        }
        if !(f.stop_timeout_s.is_finite() && f.stop_timeout_s > 0.0) {
            bail!("{name}: stop_timeout_s must be positive");
        }
        if f.process.is_empty() {
            bail!("{name}: process: no processes");
        }
        f.live_addr().with_context(|| format!("{name}: live"))?;
        for (i, p) in f.process.iter().enumerate() {
            if !KINDS.contains(&p.name.as_str()) {
                bail!(
                    "{name}: process[{i}].name: unknown process {:?} (one of {KINDS:?})",
                    p.name
                );
            }
            if !(p.restart_delay_s.is_finite() && (0.0..=60.0).contains(&p.restart_delay_s)) {
                bail!("{name}: process[{i}].restart_delay_s must be in [0, 60] s");
            }
            if f.process[..i].iter().any(|q| q.name == p.name) {
                bail!("{name}: process[{i}].name: {:?} appears twice", p.name);
            }
        }
        Ok(f)
    }

    /// The live view's address, none when switched off.
    pub fn live_addr(&self) -> Result<Option<std::net::SocketAddr>> {
        if self.live.is_empty() {
            return Ok(None);
        }
        Ok(Some(self.live.parse().map_err(|e| {
            anyhow::anyhow!(
                "{:?} is not an address such as 127.0.0.1:8765: {e}",
                self.live
            )
        })?))
    }
}

/// Above this steal share (percent) a run's timing figures say more about the hypervisor than
/// about the pipeline; the supervisor says so.
pub const STEAL_WARN_PCT: f64 = 5.0;

/// Options of a run.
#[derive(Debug, Clone)]
pub struct UpOptions {
    /// Stop after this long (s).
    pub duration_s: Option<f64>,
    /// Run folder (the recording, logs, the resolved scenario and the summary).
    pub out_dir: PathBuf,
    /// Replace the launch file's prefix.
    pub prefix: Option<String>,
    /// The `hrc` executable to start the processes with.
    pub exe: PathBuf,
    /// Replace the launch file's live-view address (`Some(None)`: no live view).
    pub live: Option<Option<std::net::SocketAddr>>,
}

/// The summary of a run.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// The metrics (`docs/design.md` §7).
    pub metrics: RunMetrics,
    /// Safe and done within the scenario's budget.
    pub passed: bool,
    /// Restarts by process.
    pub restarts: BTreeMap<String, u32>,
    /// Sequence gaps over all topics (the recorder's count).
    pub sequence_gaps: u64,
    /// Messages by channel.
    pub messages: BTreeMap<String, u64>,
    /// Why the run ended.
    pub ended: String,
    /// The recording.
    pub recording: Option<PathBuf>,
    /// The machine's CPU time over the run (steal: the hypervisor's share), where readable.
    pub cpu: Option<crate::ops::cpu::CpuShare>,
}

struct Running {
    spec: ProcessSpec,
    child: Option<Child>,
    restarts: u32,
    restart_at: Option<Instant>,
}

fn spawn(exe: &Path, args: &[String], log: &Path) -> Result<Child> {
    let f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(log)
        .with_context(|| format!("opening {}", log.display()))?;
    use std::os::unix::process::CommandExt;
    Command::new(exe)
        .args(args)
        // Own process group: a terminal's Ctrl-C reaches only the supervisor, which forwards
        // SIGTERM in the shut-down order.
        .process_group(0)
        .stdin(Stdio::null())
        .stdout(f.try_clone()?)
        .stderr(f)
        .env("NO_COLOR", "1")
        // The child asks for SIGTERM when the supervisor dies (`msgs::rt::terminate_with_parent`).
        .env(msgs::rt::SUPERVISOR_PID_ENV, std::process::id().to_string())
        .spawn()
        .with_context(|| format!("starting {} {}", exe.display(), args.join(" ")))
}

/// Restarts of a recorder that dies before the run is over.
const MAX_RECORDER_RESTARTS: usize = 3;

/// A segment whose recorder died leaves `….mcap.part`: make it a readable `….mcap`.
fn recover_segment(seg: &Path) {
    let part = seg.with_extension("mcap.part");
    if seg.exists() || !part.exists() {
        return;
    }
    match crate::ops::recover::recover(&part, seg) {
        Ok(r) => {
            tracing::warn!(messages = r.messages, file = %seg.display(), "recording recovered");
            let _ = std::fs::remove_file(&part);
        }
        Err(e) => tracing::error!("cannot recover {}: {e:#}", part.display()),
    }
}

fn stop(child: &mut Child, name: &str, timeout: Duration) {
    if let Ok(Some(_)) = child.try_wait() {
        return;
    }
    let _ = msgs::rt::send_signal(child.id(), msgs::rt::SIGTERM);
    let t = Instant::now();
    while t.elapsed() < timeout {
        if let Ok(Some(_)) = child.try_wait() {
            return;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    tracing::warn!(name, "did not stop within {timeout:?}: SIGKILL");
    let _ = child.kill();
    let _ = child.wait();
}

/// Run a launch file. `base` resolves the launch file's relative paths.
/// Returns the summary when the run was recorded.
pub fn run(file: &LaunchFile, base: &Path, opts: &UpOptions) -> Result<Option<Summary>> {
    let prefix = opts.prefix.clone().unwrap_or_else(|| file.prefix.clone());
    // One run per prefix, and none while a process of an earlier one still lives (orphans of
    // a supervisor that died): refused before anything is started or written.
    let _supervisor = nodes::ownership::claim(&prefix, "supervisor")
        .context("another `hrc up` owns this prefix")?;
    for role in file
        .process
        .iter()
        .map(|p| p.name.as_str())
        .chain(file.record.then_some("recorder"))
    {
        nodes::ownership::ensure_free(&prefix, role)?;
    }
    // The scenario every process uses: the launch file's (its relative paths, such as a
    // replay CSV, resolve against its own folder), or the built-in demo written into the run
    // folder. Either way a copy stays in the run folder.
    let (scenario_text, sc_path) = match &file.scenario {
        Some(p) => {
            let p = base.join(p);
            (
                std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?,
                p,
            )
        }
        None => (
            DEMO_SCENARIO.to_string(),
            opts.out_dir.join("scenario.toml"),
        ),
    };
    let sc = Scenario::parse(&scenario_text, &sc_path.display().to_string())
        .map_err(anyhow::Error::msg)?;
    let sc_dir = sc_path.parent().map(Path::to_path_buf).unwrap_or_default();
    let hand_left = sc
        .hand_trajectory(&sc_dir)
        .map_err(anyhow::Error::msg)?
        .window()
        .map_or(0.0, |w| w.1);
    // A run folder that already holds a recording belongs to an earlier run: refused before
    // anything is written (its summary would mix the two).
    if file.record
        && let Some(old) = std::fs::read_dir(&opts.out_dir)
            .into_iter()
            .flatten()
            .flatten()
            .map(|e| e.path())
            .find(|p| {
                let n = p
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default();
                n.starts_with("run.") && (n.ends_with(".mcap") || n.ends_with(".mcap.part"))
            })
    {
        bail!(
            "{} already holds a recording ({}): give another --out",
            opts.out_dir.display(),
            old.display()
        );
    }
    std::fs::create_dir_all(&opts.out_dir)
        .with_context(|| format!("creating {}", opts.out_dir.display()))?;
    std::fs::write(opts.out_dir.join("scenario.toml"), &scenario_text)?;
    std::fs::write(opts.out_dir.join("launch.toml"), toml::to_string(file)?)?;
    let removed = msgs::ipc::cleanup_dead_nodes();
    if removed > 0 {
        tracing::info!(removed, "removed the resources of dead nodes");
    }
    // The supervisor's own node: it only catches SIGINT/SIGTERM (node.wait fails on them).
    let ipc = msgs::ipc::Ipc::new("supervisor", &prefix)?;
    crate::logfwd::start("supervisor", &prefix);
    let mcap = opts.out_dir.join("run.mcap");
    let timeout = Duration::from_secs_f64(file.stop_timeout_s);
    // The recorder, supervised: a recorder that dies has its file recovered (every finished
    // chunk, `crate::ops::recover`) and a new one records into the next segment, `run.2.mcap`,
    // `run.3.mcap`, …; the summary reads them all.
    let segment = |k: usize| match k {
        1 => mcap.clone(),
        k => opts.out_dir.join(format!("run.{k}.mcap")),
    };
    let live = match opts.live {
        Some(l) => l,
        None => file.live_addr()?,
    };
    // The run's context travels with the recording: scenario, launch file, every config a
    // process is given.
    let mut attach = vec![
        sc_path.display().to_string(),
        opts.out_dir.join("launch.toml").display().to_string(),
    ];
    for p in &file.process {
        for w in p.args.windows(2).filter(|w| w[0] == "--config") {
            attach.push(base.join(&w[1]).display().to_string());
        }
    }
    let spawn_recorder = |k: usize| -> Result<Child> {
        let mut args: Vec<String> = vec![
            "record".into(),
            "--prefix".into(),
            prefix.clone(),
            "--out".into(),
            segment(k).display().to_string(),
            "--scenario".into(),
            sc_path.display().to_string(),
            "--scene-period".into(),
            file.scene_period_s.to_string(),
            "--camera-fps".into(),
            file.camera_fps.to_string(),
        ];
        // A restarted recorder serves the view again (its predecessor's port is free).
        if let Some(a) = live {
            args.extend(["--live".into(), a.to_string()]);
        }
        for f in &attach {
            args.extend(["--attach".into(), f.clone()]);
        }
        spawn(&opts.exe, &args, &opts.out_dir.join("recorder.log"))
    };
    let mut segments = 0usize;
    let mut recorder = if file.record {
        segments = 1;
        tracing::info!(
            "recording to {}: open it in Foxglove (Open local file), or `hrc replay {}`",
            mcap.display(),
            mcap.display()
        );
        if let Some(a) = live {
            tracing::info!(
                "live view: in Foxglove, Open connection → Foxglove WebSocket → ws://{a}"
            );
        }
        let c = spawn_recorder(1)?;
        // Let the recorder subscribe before the first samples flow.
        std::thread::sleep(Duration::from_millis(500));
        Some(c)
    } else {
        None
    };
    let node_args = |spec: &ProcessSpec| -> Vec<String> {
        let mut a = vec![
            "node".to_string(),
            spec.name.clone(),
            "--prefix".into(),
            prefix.clone(),
            "--scenario".into(),
            sc_path.display().to_string(),
        ];
        a.extend(spec.args.iter().cloned());
        a
    };
    let mut procs: Vec<Running> = Vec::new();
    for spec in &file.process {
        let child = spawn(
            &opts.exe,
            &node_args(spec),
            &opts.out_dir.join(format!("{}.log", spec.name)),
        )?;
        tracing::info!(name = spec.name, pid = child.id(), "started");
        procs.push(Running {
            spec: spec.clone(),
            child: Some(child),
            restarts: 0,
            restart_at: None,
        });
    }
    // The current process ids, for operators and tests (`name=pid` per line).
    let write_pids = |procs: &[Running], recorder: Option<&Child>| -> Result<()> {
        let pids: Vec<String> = procs
            .iter()
            .map(|p| format!("{}={}", p.spec.name, p.child.as_ref().map_or(0, Child::id)))
            .chain(recorder.map(|c| format!("recorder={}", c.id())))
            .collect();
        crate::atomic_file::write(
            &opts.out_dir.join("pids"),
            (pids.join("\n") + "\n").as_bytes(),
        )?;
        Ok(())
    };
    write_pids(&procs, recorder.as_ref())?;
    let start = Instant::now();
    let cpu_start = crate::ops::cpu::CpuTimes::now();
    let ended: String;
    let mut failed = false;
    'supervise: loop {
        if !ipc.wait(Duration::from_millis(20)) {
            ended = "signal".into();
            break;
        }
        if opts
            .duration_s
            .is_some_and(|d| start.elapsed().as_secs_f64() >= d)
        {
            ended = "duration".into();
            break;
        }
        let mut pids_changed = false;
        if let Some(c) = recorder.as_mut()
            && let Some(status) = c.try_wait()?
        {
            tracing::error!(%status, segment = segments, "the recorder exited");
            recover_segment(&segment(segments));
            if segments > MAX_RECORDER_RESTARTS {
                ended = format!("recorder exited ({status})");
                failed = true;
                recorder = None;
                break 'supervise;
            }
            msgs::ipc::cleanup_dead_nodes();
            segments += 1;
            let c = spawn_recorder(segments)?;
            tracing::warn!(pid = c.id(), segment = segments, "recorder restarted");
            recorder = Some(c);
            pids_changed = true;
        }
        for p in procs.iter_mut() {
            if let Some(at) = p.restart_at
                && Instant::now() >= at
            {
                p.restart_at = None;
                msgs::ipc::cleanup_dead_nodes();
                let c = spawn(
                    &opts.exe,
                    &node_args(&p.spec),
                    &opts.out_dir.join(format!("{}.log", p.spec.name)),
                )?;
                tracing::info!(name = p.spec.name, pid = c.id(), "restarted");
                p.child = Some(c);
                pids_changed = true;
            }
            let Some(child) = p.child.as_mut() else {
                continue;
            };
            let Some(status) = child.try_wait()? else {
                continue;
            };
            p.child = None;
            if status.success() && p.spec.ends_run {
                tracing::info!(name = p.spec.name, "finished: ending the run");
                ended = format!("{} finished", p.spec.name);
                break 'supervise;
            }
            let restart = match p.spec.restart {
                Restart::Never => false,
                Restart::OnFailure => !status.success(),
                Restart::Always => true,
            };
            if !restart || p.restarts >= p.spec.max_restarts {
                tracing::error!(name = p.spec.name, %status, restarts = p.restarts, "exited; not restarting");
                ended = format!("{} exited ({status})", p.spec.name);
                failed = !status.success();
                break 'supervise;
            }
            tracing::warn!(
                name = p.spec.name,
                %status,
                "exited; restarting in {} s",
                p.spec.restart_delay_s
            );
            p.restarts += 1;
            p.restart_at = Some(Instant::now() + Duration::from_secs_f64(p.spec.restart_delay_s));
        }
        if pids_changed {
            write_pids(&procs, recorder.as_ref())?;
        }
    }
    tracing::info!(ended, "shutting down");
    let cpu = cpu_start
        .zip(crate::ops::cpu::CpuTimes::now())
        .and_then(|(a, b)| b.share_since(&a));
    match cpu {
        Some(c) if c.steal_pct > STEAL_WARN_PCT => tracing::warn!(
            busy_pct = c.busy_pct,
            steal_pct = c.steal_pct,
            "the hypervisor took over {STEAL_WARN_PCT} % of the CPU time: this run's latency \
             tails are the machine's"
        ),
        Some(c) => tracing::info!(busy_pct = c.busy_pct, steal_pct = c.steal_pct, "machine"),
        None => {}
    }
    let order = ["planner", "perception", "sim_robot", "robot_bridge"];
    for name in order {
        for p in procs.iter_mut().filter(|p| p.spec.name == name) {
            if let Some(c) = p.child.as_mut() {
                stop(c, name, timeout);
            }
        }
    }
    if let Some(c) = recorder.as_mut() {
        stop(c, "recorder", timeout + Duration::from_secs(5));
        recover_segment(&segment(segments));
    }
    let mut restarts: BTreeMap<String, u32> = procs
        .iter()
        .map(|p| (p.spec.name.clone(), p.restarts))
        .collect();
    if segments > 1 {
        restarts.insert("recorder".into(), (segments - 1) as u32);
    }
    // The summary is computed from the recording; without one there is none.
    let summary = if file.record {
        let mut rec = Recording::load(&mcap)?;
        for k in 2..=segments {
            rec.append(Recording::load(&segment(k))?);
        }
        let (metrics, passed) = summary::from_recording(&rec, &sc, hand_left)?;
        let s = Summary {
            metrics,
            passed,
            restarts,
            sequence_gaps: rec.gaps(),
            messages: rec
                .channels
                .iter()
                .map(|c| (c.topic.clone(), c.count))
                .collect(),
            ended: ended.clone(),
            recording: Some(mcap.clone()),
            cpu,
        };
        std::fs::write(
            opts.out_dir.join("summary.json"),
            serde_json::to_string_pretty(&s)?,
        )?;
        Some(s)
    } else {
        None
    };
    if failed {
        bail!("the run ended because a process failed: {ended}");
    }
    Ok(summary)
}
