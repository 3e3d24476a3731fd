//! `hrc up`: start the processes of a launch file ([`crate::ops::launch_file`]), supervise
//! them ([`crate::ops::supervisor`]: restart policy per process, the recorder's segments),
//! forward SIGINT/SIGTERM, shut down in order, and summarise the run from its recording (the
//! metrics of `docs/design.md` §7, computed from ground truth exactly as `hrc sim` computes
//! them; a run on a cell, without the simulator, has no ground truth and so no metrics).
//!
//! The control PC's processes are given the cell (`--cell`, written into the run folder as
//! `cell.toml`); the simulated cell is given the scenario (`--scenario`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use serde::Serialize;

#[cfg(feature = "sim")]
use crate::harness::metrics::RunMetrics;
use crate::ops::launch_file::{DEMO_SCENARIO, LaunchFile, ProcessSpec};
use crate::ops::role::Role;
use crate::ops::supervisor::{Ended, Proc, Spawn, Supervisor};

pub use crate::ops::launch_file::DEFAULT_LAUNCH;

/// Above this steal share (percent) a run's timing figures say more about the hypervisor than
/// about the pipeline; the supervisor says so.
pub const STEAL_WARN_PCT: f64 = 5.0;

/// Options of a run.
#[derive(Debug, Clone)]
pub struct UpOptions {
    /// Stop after this long (s).
    pub duration_s: Option<f64>,
    /// Run folder (the recording, logs, the cell, the resolved scenario and the summary).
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
    /// The metrics (`docs/design.md` §7), of a simulated run.
    #[cfg(feature = "sim")]
    pub metrics: Option<RunMetrics>,
    /// Safe and done within the scenario's budget (a simulated run).
    pub passed: Option<bool>,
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
    /// Holes in the judged streams, the bridge's missed cycles, lost samples, and why the
    /// metrics cannot be trusted (`passed` is false then).
    pub integrity: crate::ops::recording::integrity::Integrity,
    /// Why the recording stopped before the run (a full disk); the metrics cover only what was
    /// written.
    pub recording_error: Option<String>,
    /// The live view: where, and whether it was served.
    pub live_view: Option<LiveView>,
}

/// The live view of a run.
#[derive(Debug, Clone, Serialize)]
pub struct LiveView {
    /// The address asked for.
    pub address: std::net::SocketAddr,
    /// Whether it was served (the address was free).
    pub served: bool,
    /// Why not.
    pub error: Option<String>,
}

/// Room kept free in the run folder for its summary (bytes): a full disk (the recording filled
/// it) still gets one.
const SUMMARY_RESERVE: usize = 256 << 10;

/// What the run works on: a simulated scenario (its cell inside) or a cell alone.
enum World {
    /// The simulated cell's scenario, its file and text, and when its hand leaves (s).
    #[cfg(feature = "sim")]
    Scenario(Box<sim_robot::scenario::Scenario>, PathBuf, String, f64),
    /// A cell without the simulator.
    Cell,
}

/// The launch file's world: its scenario (or the built-in demo, written into the run folder),
/// or its cell; the cell the control PC's processes run with; the text to keep in the run
/// folder and attach to the recording.
fn world(file: &LaunchFile, base: &Path, out_dir: &Path) -> Result<(World, nodes::CellConfig)> {
    if let Some(c) = &file.cell {
        let p = base.join(c);
        return Ok((World::Cell, nodes::CellConfig::load(Some(&p))?));
    }
    #[cfg(feature = "sim")]
    {
        // The scenario's relative paths (a replay CSV, its cell file) resolve against its own
        // folder; the built-in demo is written into the run folder.
        let (text, path) = match &file.scenario {
            Some(p) => {
                let p = base.join(p);
                (nodes::cell::read_config_text(&p)?, p)
            }
            None => (DEMO_SCENARIO.to_string(), out_dir.join("scenario.toml")),
        };
        let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        let sc = sim_robot::scenario::Scenario::parse_in(&text, &path.display().to_string(), &dir)
            .map_err(anyhow::Error::msg)?;
        let hand_left = sc
            .hand_trajectory(&dir)
            .map_err(anyhow::Error::msg)?
            .window()
            .map_or(0.0, |w| w.1);
        let cell = sc.cell.clone();
        Ok((World::Scenario(Box::new(sc), path, text, hand_left), cell))
    }
    #[cfg(not(feature = "sim"))]
    {
        let _ = (DEMO_SCENARIO, out_dir);
        bail!(
            "this hrc was built without the simulator (`sim` feature): give the launch file a \
             cell (`cell = \"…\"`) and no simulated processes"
        )
    }
}

/// A child process of `hrc up`.
struct Running(Child);

impl Proc for Running {
    fn id(&self) -> u32 {
        self.0.id()
    }
    fn try_wait(&mut self) -> Result<Option<ExitStatus>> {
        Ok(self.0.try_wait()?)
    }
    fn stop(&mut self, name: &str, timeout: Duration) {
        let child = &mut self.0;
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
}

/// How `hrc up` starts its processes: `hrc node <name>` and `hrc record` with the run's prefix,
/// cell and scenario, each logging into the run folder.
struct Processes<'a> {
    exe: &'a Path,
    out_dir: &'a Path,
    prefix: String,
    cell: PathBuf,
    scenario: Option<PathBuf>,
    /// Perception is told to detect in frames (the scenario's camera renders), unless
    /// `camera0` runs for it.
    frames: bool,
    /// The launch file starts a `camera0` process.
    camera0: bool,
    recorder_args: Vec<String>,
}

impl Processes<'_> {
    fn spawn(&self, args: &[String], log: &Path) -> Result<Child> {
        let f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(log)
            .with_context(|| format!("opening {}", log.display()))?;
        use std::os::unix::process::CommandExt;
        Command::new(self.exe)
            .args(args)
            // Own process group: a terminal's Ctrl-C reaches only the supervisor, which
            // forwards SIGTERM in the shut-down order.
            .process_group(0)
            .stdin(Stdio::null())
            .stdout(f.try_clone()?)
            .stderr(f)
            .env("NO_COLOR", "1")
            // The child asks for SIGTERM when the supervisor dies
            // (`msgs::rt::terminate_with_parent`).
            .env(msgs::rt::SUPERVISOR_PID_ENV, std::process::id().to_string())
            .spawn()
            .with_context(|| format!("starting {} {}", self.exe.display(), args.join(" ")))
    }

    /// Recording segment `k`'s file: `run.mcap`, `run.2.mcap`, …
    fn segment(&self, k: usize) -> PathBuf {
        match k {
            1 => self.out_dir.join("run.mcap"),
            k => self.out_dir.join(format!("run.{k}.mcap")),
        }
    }

    /// `hrc node <name>`'s arguments for `spec`.
    fn node_args(&self, spec: &ProcessSpec) -> Vec<String> {
        let role = spec.role();
        let mut a = vec![
            "node".to_string(),
            spec.name.clone(),
            "--prefix".into(),
            self.prefix.clone(),
        ];
        match (&self.scenario, role.simulated()) {
            (Some(s), true) => a.extend(["--scenario".into(), s.display().to_string()]),
            _ => a.extend(["--cell".into(), self.cell.display().to_string()]),
        }
        if role == Role::Perception
            && self.frames
            && !self.camera0
            && !spec.args.iter().any(|x| x == "--input")
        {
            a.extend(["--input".into(), "frames".into()]);
        }
        if let Some(k) = Role::camera_index(&spec.name) {
            a[1] = Role::Camera.name().into();
            a.extend(["--camera".into(), k.to_string()]);
        }
        a.extend(spec.args.iter().cloned());
        a
    }
}

impl Spawn for Processes<'_> {
    type Child = Running;

    fn process(&mut self, spec: &ProcessSpec) -> Result<Running> {
        let log = self.out_dir.join(format!("{}.log", spec.name));
        Ok(Running(self.spawn(&self.node_args(spec), &log)?))
    }

    fn recorder(&mut self, segment: usize) -> Result<Running> {
        let mut args: Vec<String> = vec![
            "record".into(),
            "--prefix".into(),
            self.prefix.clone(),
            "--out".into(),
            self.segment(segment).display().to_string(),
        ];
        args.extend(self.recorder_args.iter().cloned());
        let c = Running(self.spawn(&args, &self.out_dir.join("recorder.log"))?);
        if segment == 1 {
            // Let the recorder subscribe before the first samples flow.
            std::thread::sleep(Duration::from_millis(500));
        }
        Ok(c)
    }

    fn recorder_exited(&mut self, segment: usize) {
        recover_segment(&self.segment(segment));
    }

    fn before_restart(&mut self) {
        msgs::ipc::cleanup_dead_nodes();
    }
}

/// The last error line of a process's log (its cause, for the summary).
fn last_error_line(log: &Path) -> Option<String> {
    let text = nodes::cell::read_text(log, 64 << 20, "a log").ok()?;
    text.lines()
        .rev()
        .find(|l| l.contains("ERROR") || l.starts_with("error:"))
        .map(|l| l.trim().to_string())
}

/// A segment whose recorder died leaves `….mcap.part`: make it a readable `….mcap`.
fn recover_segment(seg: &Path) {
    let part = seg.with_extension("mcap.part");
    if seg.exists() || !part.exists() {
        return;
    }
    match crate::ops::recording::recovery::recover(&part, seg) {
        Ok(r) => {
            tracing::warn!(messages = r.messages, file = %seg.display(), "recording recovered");
            let _ = std::fs::remove_file(&part);
        }
        Err(e) => tracing::error!("cannot recover {}: {e:#}", part.display()),
    }
}

/// A run folder that already holds a recording belongs to an earlier run.
fn earlier_recording(out_dir: &Path) -> Option<PathBuf> {
    std::fs::read_dir(out_dir)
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
}

/// Run a launch file. `base` resolves the launch file's relative paths.
/// Returns the summary when the run was recorded.
pub fn run(file: &LaunchFile, base: &Path, opts: &UpOptions) -> Result<Option<Summary>> {
    // A process's relative `--config` is the launch file's neighbour, wherever `hrc up` runs.
    let mut resolved = file.clone();
    for p in &mut resolved.process {
        for i in 1..p.args.len() {
            if p.args[i - 1] == "--config" && Path::new(&p.args[i]).is_relative() {
                p.args[i] = base.join(&p.args[i]).display().to_string();
            }
        }
    }
    let file = &resolved;
    let prefix = opts.prefix.clone().unwrap_or_else(|| file.prefix.clone());
    // One run per prefix, and none while a process of an earlier one still lives (orphans of
    // a supervisor that died): refused before anything is started or written.
    let _supervisor = nodes::ownership::claim(&prefix, Role::Supervisor.name())?;
    for role in file
        .process
        .iter()
        .map(|p| p.name.as_str())
        .chain(file.record.then_some(Role::Recorder.name()))
    {
        nodes::ownership::ensure_free(&prefix, role)?;
    }
    let (world, cell) = world(file, base, &opts.out_dir)?;
    #[cfg(feature = "sim")]
    if let World::Scenario(sc, path, ..) = &world {
        // A rendered camera's frames need a detector: camera 0's is perception itself unless
        // a `camera0` process runs, every other one's a `cameraK` process.
        for (k, c) in sc.cameras().enumerate().skip(1) {
            let name = nodes::camera::process_name(k);
            if c.source == sim_robot::camera::CameraSource::Rendered
                && !file.process.iter().any(|p| p.name == name)
            {
                bail!(
                    "{}: {} renders frames, but the launch file starts no {name} process to \
                     detect in them (add [[process]] name = \"{name}\")",
                    path.display(),
                    sim_robot::scenario::camera_field(k)
                );
            }
        }
    }
    for (i, p) in file.process.iter().enumerate() {
        if let Some(k) = Role::camera_index(&p.name)
            && k >= cell.camera_count()
        {
            bail!(
                "process[{i}].name: {:?} is camera {k}, but the cell has {} camera(s) (camera 0 \
                 and [perception] cameras)",
                p.name,
                cell.camera_count()
            );
        }
    }
    if file.record
        && let Some(old) = earlier_recording(&opts.out_dir)
    {
        bail!(
            "{} already holds a recording ({}): give another --out",
            opts.out_dir.display(),
            old.display()
        );
    }
    std::fs::create_dir_all(&opts.out_dir)
        .with_context(|| format!("creating {}", opts.out_dir.display()))?;
    let cell_path = opts.out_dir.join("cell.toml");
    std::fs::write(&cell_path, toml::to_string(&cell)?)?;
    std::fs::write(opts.out_dir.join("launch.toml"), toml::to_string(file)?)?;
    let (scenario, frames) = match &world {
        #[cfg(feature = "sim")]
        World::Scenario(sc, path, text, _) => {
            std::fs::write(opts.out_dir.join("scenario.toml"), text)?;
            let frames = sc.sim_camera.source == sim_robot::camera::CameraSource::Rendered;
            (Some(path.clone()), frames)
        }
        World::Cell => (None, false),
    };
    let removed = msgs::ipc::cleanup_dead_nodes();
    if removed > 0 {
        tracing::info!(removed, "removed the resources of dead nodes");
    }
    // The supervisor's own node: it only catches SIGINT/SIGTERM (node.wait fails on them).
    let ipc = msgs::ipc::Ipc::new("supervisor", &prefix)?;
    crate::logfwd::start("supervisor", &prefix);
    let timeout = Duration::from_secs_f64(file.stop_timeout_s);
    let live = match opts.live {
        Some(l) => l,
        None => file.live_addr()?,
    };
    // The live view's address is checked here, where the operator reads: a taken port is said on
    // the terminal and in the summary, and the recorder is not asked to serve it.
    let live_view = live.map(|address| match std::net::TcpListener::bind(address) {
        Ok(l) => {
            drop(l);
            LiveView {
                address,
                served: true,
                error: None,
            }
        }
        Err(e) => {
            tracing::error!(
                "NO LIVE VIEW: ws://{address} cannot be served ({e}): another program (an \
                 earlier run, a replay) holds it; give --live ADDR or stop that program. The run \
                 goes on, recorded."
            );
            LiveView {
                address,
                served: false,
                error: Some(e.to_string()),
            }
        }
    });
    let live = live_view.as_ref().filter(|l| l.served).map(|l| l.address);
    let reserve = opts.out_dir.join(".summary-reserve");
    if file.record {
        std::fs::write(&reserve, vec![0u8; SUMMARY_RESERVE])
            .with_context(|| format!("writing {}", reserve.display()))?;
    }
    // The recorder, supervised: a recorder that dies has its file recovered (every finished
    // chunk, `crate::ops::recording::recovery`) and a new one records into the next segment, `run.2.mcap`,
    // `run.3.mcap`, …; the summary reads them all. The run's context travels with the
    // recording: the cell, the scenario, the launch file, every config a process is given.
    let mut recorder_args: Vec<String> = vec![
        "--cell".into(),
        cell_path.display().to_string(),
        "--scene-period".into(),
        file.scene_period_s.to_string(),
        "--camera-fps".into(),
        // Frames exist only with a rendered simulated camera, or a cell's real one: otherwise
        // the camera's channels are not advertised at all.
        match &world {
            #[cfg(feature = "sim")]
            World::Scenario(..) if !frames => "0".into(),
            _ => file.camera_fps.to_string(),
        },
        "--live-rate".into(),
        file.live_rate_hz.to_string(),
    ];
    if file.compact {
        recorder_args.push("--compact".into());
    }
    // A restarted recorder serves the view again (its predecessor's port is free).
    if let Some(a) = live {
        recorder_args.extend(["--live".into(), a.to_string()]);
    }
    let mut attach: Vec<PathBuf> = scenario.iter().cloned().collect();
    attach.extend([cell_path.clone(), opts.out_dir.join("launch.toml")]);
    for p in &file.process {
        for w in p.args.windows(2).filter(|w| w[0] == "--config") {
            attach.push(base.join(&w[1]));
        }
    }
    for f in &attach {
        recorder_args.extend(["--attach".into(), f.display().to_string()]);
    }
    let mcap = opts.out_dir.join("run.mcap");
    if file.record {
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
    }
    let spawn = Processes {
        exe: &opts.exe,
        out_dir: &opts.out_dir,
        prefix: prefix.clone(),
        cell: cell_path,
        scenario,
        frames,
        camera0: file.process.iter().any(|p| p.name == "camera0"),
        recorder_args,
    };
    let mut sup = Supervisor::new(spawn, &file.process, file.record);
    // Interrupted before anything was started: nothing to run or stop, but the run folder
    // exists and gets its summary saying so.
    let early = msgs::rt::termination_requested();
    if !early {
        sup.start()?;
    }
    let pids_file = opts.out_dir.join("pids");
    // The current process ids, for operators and tests (`name=pid` per line).
    // A full disk must not end a run that is safe without its files: said, not fatal.
    let write_pids = |pids: Vec<(String, u32)>| {
        let lines: Vec<String> = pids.iter().map(|(n, p)| format!("{n}={p}")).collect();
        if let Err(e) = crate::atomic_file::write(&pids_file, (lines.join("\n") + "\n").as_bytes())
        {
            tracing::warn!("cannot write {}: {e}", pids_file.display());
        }
    };
    if let Some(p) = sup.take_pids() {
        write_pids(p);
    }
    let start = Instant::now();
    let cpu_start = crate::ops::cpu::CpuTimes::now();
    let ended = loop {
        if early || !ipc.wait(Duration::from_millis(20)) {
            break sup.end(Ended::Signal);
        }
        if opts
            .duration_s
            .is_some_and(|d| start.elapsed().as_secs_f64() >= d)
        {
            break sup.end(Ended::Duration);
        }
        if let Some(e) = sup.poll(Instant::now())? {
            break e;
        }
        if let Some(p) = sup.take_pids() {
            write_pids(p);
        }
    };
    let ended_text = if early {
        "interrupted (SIGINT/SIGTERM) during the start-up, before any process was started".into()
    } else if sup.interrupted_start() {
        "interrupted (SIGINT/SIGTERM) during the start-up: what had started was shut down".into()
    } else {
        ended.describe()
    };
    tracing::info!(ended = ended_text, "shutting down");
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
    sup.shut_down(timeout);
    // The summary is computed from the recording; without one there is none.
    let removed = msgs::ipc::cleanup_dead_nodes();
    if removed > 0 {
        tracing::info!(removed, "removed the resources of dead nodes");
    }
    let summary = if file.record {
        let mut recording_error = sup.recording_failed().map(String::from);
        let mut rec = crate::ops::recording::reader::Recording::default();
        for k in 1..=sup.segments().max(1) {
            let seg = match k {
                1 => mcap.clone(),
                k => opts.out_dir.join(format!("run.{k}.mcap")),
            };
            match crate::ops::recording::reader::Recording::load_or_partial(&seg) {
                Ok((r, whole)) => {
                    if !whole {
                        tracing::warn!(
                            "{} could not be completed: the summary reads its unfinished part",
                            seg.display()
                        );
                    }
                    rec.append(r)
                }
                Err(e) => {
                    tracing::error!("{e:#}");
                    recording_error.get_or_insert_with(|| format!("{e:#}"));
                }
            }
        }
        if let Some(e) = &recording_error
            && let Some(why) = last_error_line(&opts.out_dir.join("recorder.log"))
        {
            recording_error = Some(format!("{e}: {why}"));
        }
        #[cfg(feature = "sim")]
        let (metrics, passed) = match &world {
            World::Scenario(sc, _, _, hand_left) => {
                let (m, p) = crate::harness::summary::from_recording(&rec, sc, *hand_left)?;
                (Some(m), Some(p))
            }
            World::Cell => (None, None),
        };
        #[cfg(not(feature = "sim"))]
        let passed = match world {
            World::Cell => None,
        };
        let simulated = passed.is_some();
        let integrity = crate::ops::recording::integrity::of(&rec, simulated);
        for why in &integrity.untrusted {
            tracing::error!("the run's metrics cannot be trusted: {why}");
        }
        if integrity.bridge_cycles_missed > 0 {
            tracing::warn!(
                missed = integrity.bridge_cycles_missed,
                "the bridge missed 1 kHz cycles"
            );
        }
        // Safe and done, judged on data without holes, fully recorded.
        let passed = passed.map(|p| p && integrity.trusted() && recording_error.is_none());
        let s = Summary {
            #[cfg(feature = "sim")]
            metrics,
            passed,
            restarts: sup.restarts(),
            sequence_gaps: rec.gaps(),
            messages: rec
                .channels
                .iter()
                .map(|c| (c.topic.clone(), c.count))
                .collect(),
            ended: ended_text,
            recording: Some(mcap.clone()),
            cpu,
            integrity,
            recording_error,
            live_view,
        };
        // The reserve makes room for the summary on a disk the recording filled.
        let _ = std::fs::remove_file(&reserve);
        let path = opts.out_dir.join("summary.json");
        if let Err(e) =
            crate::atomic_file::write(&path, serde_json::to_string_pretty(&s)?.as_bytes())
        {
            tracing::error!(
                "cannot write {} ({e:#}): the summary is on standard output only",
                path.display()
            );
        }
        Some(s)
    } else {
        None
    };
    if ended.failed() {
        bail!(
            "the run ended because a process failed: {}",
            ended.describe()
        );
    }
    Ok(summary)
}
