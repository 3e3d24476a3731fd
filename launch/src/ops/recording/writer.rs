//! `hrc record`: subscribes to every topic and writes an MCAP file that Foxglove opens, off the
//! real-time path (its own process), and serves the same channels live to Foxglove over
//! WebSocket when asked (`--live 127.0.0.1:8765`). The channels, their schemas and their times
//! are [`crate::ops::recording::encode`]'s; the file and the server [`crate::ops::recording::sink`]'s.
//!
//! Counts, gaps and restarts per topic go into the file's `hrc.recording` metadata; the files
//! given (the cell, the scenario, the launch file, the processes' configs) are attached to it.

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::Result;
use msgs::clock::now_ns;
use msgs::ipc::{Ipc, MAX_BUFFER, Message, Sub};
use msgs::topics;

use crate::ops::recording::encode::{
    CameraFrames, ChannelOptions, RunEncoder, TopicStats, channels, wall_offset_now,
};
use crate::ops::recording::scene::SceneModel;
use crate::ops::recording::sink::{Attachment, LiveSink, McapSink, Sinks};

/// Foxglove's usual WebSocket address: where the live view listens by default.
pub const DEFAULT_LIVE: &str = "127.0.0.1:8765";

/// What to record.
#[derive(Debug, Clone)]
pub struct RecordOptions {
    /// Service prefix.
    pub prefix: String,
    /// Output file.
    pub out: PathBuf,
    /// The cell, for the scene's nominal path, robot and camera (none: no path in the scene).
    pub cell: Option<nodes::CellConfig>,
    /// Period of the scene updates (s).
    pub scene_period_s: f64,
    /// Stop after this long (s); until SIGINT/SIGTERM without it.
    pub duration_s: Option<f64>,
    /// Serve the channels live on this address too.
    pub live: Option<SocketAddr>,
    /// Files to attach to the recording.
    pub attach: Vec<PathBuf>,
    /// Record camera frames (`camera/frames`, when the camera path is on) at most this often
    /// (per second; 0: none), as PNG with the camera's calibration (the cell's intrinsics).
    pub camera_fps: f64,
    /// The 1 kHz streams in protobuf (`compact`) instead of JSON.
    pub compact: bool,
    /// The live view's rate of each 1 kHz stream (per second; the file gets them all).
    pub live_rate_hz: f64,
}

/// The live view's rate of each 1 kHz stream unless told otherwise (per second): a viewer
/// plots 50 Hz as smoothly, at a twentieth of the bytes.
pub const LIVE_RATE_HZ: f64 = 50.0;

struct Subs {
    /// Every camera's detections (camera 0's first), into one channel: each says its camera.
    markers: Vec<Sub<msgs::MarkerObservation>>,
    obstacle: Sub<msgs::ObstacleEstimate>,
    setpoint: Sub<msgs::Setpoint>,
    command: Sub<msgs::RobotCommand>,
    feedback: Sub<msgs::RobotState>,
    state: Sub<msgs::RobotState>,
    truth: Sub<msgs::GroundTruth>,
    log: Sub<msgs::LogLine>,
    frames: Option<msgs::frames::FrameSub>,
    pixels: Vec<u8>,
    skipped: u64,
}

impl Subs {
    fn new(ipc: &Ipc, frames: bool, cameras: usize) -> Result<Self> {
        Ok(Self {
            markers: (0..cameras)
                .filter_map(topics::markers)
                .map(|t| ipc.subscriber(t, MAX_BUFFER, false))
                .collect::<Result<_, _>>()?,
            obstacle: ipc.subscriber(topics::OBSTACLE, MAX_BUFFER, false)?,
            setpoint: ipc.subscriber(topics::SETPOINT, MAX_BUFFER, false)?,
            command: ipc.subscriber(topics::COMMAND, MAX_BUFFER, false)?,
            feedback: ipc.subscriber(topics::FEEDBACK, MAX_BUFFER, false)?,
            state: ipc.subscriber(topics::STATE, MAX_BUFFER, false)?,
            truth: ipc.subscriber(topics::GROUND_TRUTH, MAX_BUFFER, false)?,
            log: ipc.subscriber(topics::LOG, MAX_BUFFER, false)?,
            frames: frames
                .then(|| msgs::frames::FrameSub::new(ipc))
                .transpose()?,
            pixels: Vec::with_capacity(msgs::frames::MAX_FRAME_BYTES),
            skipped: 0,
        })
    }

    /// Everything waiting, into the encoder.
    /// Record what has arrived; how many of the robot's and the cell's samples (command,
    /// state, ground truth) that was.
    fn drain(&mut self, enc: &mut RunEncoder) -> Result<usize> {
        fn each<T: Message>(sub: &Sub<T>, mut f: impl FnMut(&T, u64)) -> Result<usize> {
            let mut n = 0;
            while let Some(m) = sub.receive()? {
                f(&m, now_ns());
                n += 1;
            }
            Ok(n)
        }
        for markers in &self.markers {
            each(markers, |m, t| enc.marker(m, t))?;
        }
        each(&self.obstacle, |m, t| enc.obstacle(m, t))?;
        each(&self.setpoint, |m, t| enc.setpoint(m, t))?;
        let mut robot = each(&self.command, |m, t| enc.command(m, t))?;
        each(&self.feedback, |m, t| enc.feedback(m, t))?;
        robot += each(&self.state, |m, t| enc.state(m, t))?;
        robot += each(&self.truth, |m, t| enc.truth(m, t))?;
        each(&self.log, |m, _| enc.log(m))?;
        // A frame only when one is due: the newest, copied out of shared memory.
        if let Some(f) = &self.frames
            && enc.wants_frame(now_ns())
            && let Some(h) = f.latest(&mut self.pixels, &mut self.skipped)?
        {
            enc.frame(&h, &self.pixels, now_ns());
        }
        Ok(robot)
    }
}

/// Where a recorder started on `out` writes: `out` itself, or the first of `<stem>.2.mcap`,
/// `<stem>.3.mcap`, … when `out` (or its `.part`) already exists, so that a restarted recorder
/// (systemd's `Restart=`, a second start by hand) never overwrites an earlier recording.
pub fn free_name(out: &Path) -> PathBuf {
    let taken = |p: &Path| p.exists() || p.with_extension("mcap.part").exists();
    if !taken(out) {
        return out.to_path_buf();
    }
    let stem = out
        .file_stem()
        .map_or_else(|| "run".into(), |s| s.to_string_lossy().into_owned());
    (2u32..)
        .map(|k| out.with_file_name(format!("{stem}.{k}.mcap")))
        .find(|p| !taken(p))
        .expect("some free name")
}

/// The live view on `addr`, or none (with a warning) when it cannot listen there: the
/// recording matters more than the view.
pub fn serve_live(
    addr: SocketAddr,
    chans: &[crate::ops::recording::sink::ChannelSpec],
    name: &str,
) -> Option<LiveSink> {
    match LiveSink::serve(addr, chans, name) {
        Ok(l) => {
            tracing::info!(
                "live view on ws://{}: in Foxglove, Open connection → Foxglove WebSocket",
                l.addr()
            );
            Some(l)
        }
        Err(e) => {
            tracing::warn!("no live view: {e:#}");
            None
        }
    }
}

/// The recorder's exit status when its file stopped growing (a full disk): `hrc up` does not
/// restart it, tells the operator at once and summarises the run from what was written.
pub const EXIT_RECORDING_FAILED: u8 = 75;

/// The file could not be written on.
#[derive(Debug)]
pub struct RecordingFailed(pub String);

impl std::fmt::Display for RecordingFailed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "the recording stopped: {}", self.0)
    }
}

impl std::error::Error for RecordingFailed {}

/// Record until a signal (or the duration) and return the per-topic statistics.
pub fn run(opts: &RecordOptions) -> Result<BTreeMap<String, TopicStats>> {
    let _role = nodes::ownership::claim(&opts.prefix, "recorder")?;
    nodes::common::follow_supervisor()?;
    crate::logfwd::start("recorder", &opts.prefix);
    let attachments = opts
        .attach
        .iter()
        .map(|p| Attachment::read(p))
        .collect::<Result<Vec<_>>>()?;
    let ipc = Ipc::new("recorder", &opts.prefix)?;
    let cameras = opts
        .cell
        .as_ref()
        .map_or(1, nodes::CellConfig::camera_count);
    let mut subs = Subs::new(&ipc, opts.camera_fps > 0.0, cameras)?;
    let out = free_name(&opts.out);
    if out != opts.out {
        tracing::warn!(
            "{} exists: recording into {} (a recording is never overwritten)",
            opts.out.display(),
            out.display()
        );
    }
    let chans = channels(ChannelOptions {
        camera: opts.camera_fps > 0.0,
        compact: opts.compact,
    });
    let sinks = Sinks {
        mcap: Some(McapSink::create(&out, &chans)?),
        live: opts
            .live
            .and_then(|a| serve_live(a, &chans, &format!("hrc {}", opts.prefix))),
    };
    let scene = opts
        .cell
        .as_ref()
        .map(|c| SceneModel::new(c, opts.scene_period_s))
        .transpose()?;
    let created = wall_offset_now();
    let mut enc = RunEncoder::new(sinks, scene, opts.scene_period_s, created)
        .compact(opts.compact)
        .live_rate(opts.live_rate_hz)
        .with_description(panda::urdf::generate(
            &opts
                .cell
                .as_ref()
                .map_or_else(Default::default, |c| c.robot.arm()),
        ));
    if opts.camera_fps > 0.0 {
        let intrinsics = opts
            .cell
            .as_ref()
            .map_or_else(vision::Intrinsics::default, |c| c.camera.intrinsics);
        enc = enc.with_camera(CameraFrames::new(opts.camera_fps, intrinsics));
    }
    let start = now_ns();
    msgs::health::ready("recording");
    let mut running = true;
    while running {
        running = ipc.wait(Duration::from_millis(2))
            && opts
                .duration_s
                .is_none_or(|d| msgs::clock::ns_to_s(now_ns() - start) < d);
        subs.drain(&mut enc)?;
        enc.tick(now_ns());
        if let Some(e) = enc.file_failure() {
            // The file cannot grow (a full disk): what it holds stays readable up to its last
            // whole chunk (`…mcap.part`); the supervisor is told by the exit status.
            return Err(RecordingFailed(e).into());
        }
    }
    if msgs::rt::termination_seen() {
        // Signalled together with the others (the supervisor died, or systemd stops the
        // target): the bridge brings the robot to rest and the cell simulates it for up to a
        // few seconds more. Keep recording until the robot's and the cell's streams have been
        // quiet for 100 ms (at most 3 s), so the recording ends with the robot at rest.
        let until = now_ns() + 3_000_000_000;
        let mut heard = now_ns();
        while now_ns() < until && now_ns() - heard < 100_000_000 {
            if subs.drain(&mut enc)? > 0 {
                heard = now_ns();
            }
            enc.tick(now_ns());
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    let stats = enc.stats();
    let meta = enc.metadata(&opts.prefix);
    let t = enc.wall(now_ns());
    let sinks = enc.into_sinks();
    let written =
        sinks
            .mcap
            .expect("a file")
            .finish(&[("hrc.recording".into(), meta)], &attachments, t)?;
    tracing::info!(out = %written.display(), stats = ?stats, "recording written");
    Ok(stats)
}

/// Where `hrc up` and `hrc record` put a recording by default: `runs/<timestamp>/run.mcap`.
pub fn default_out(base: &Path) -> PathBuf {
    let secs = msgs::clock::wall_ns() / 1_000_000_000;
    base.join(format!("runs/{}", timestamp(secs)))
        .join("run.mcap")
}

/// `YYYYmmdd-HHMMSS` (UTC) of Unix seconds.
pub fn timestamp(secs: u64) -> String {
    let days = secs / 86_400;
    let rem = secs % 86_400;
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_recorder_never_overwrites_a_recording() {
        let d = std::env::temp_dir().join(format!("hrc_free_name_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        let out = d.join("run.mcap");
        assert_eq!(free_name(&out), out);
        std::fs::write(&out, b"x").unwrap();
        assert_eq!(free_name(&out), d.join("run.2.mcap"));
        // A cut-off segment (its .part) is taken too.
        std::fs::write(d.join("run.2.mcap.part"), b"x").unwrap();
        assert_eq!(free_name(&out), d.join("run.3.mcap"));
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn timestamps_are_civil_dates() {
        assert_eq!(timestamp(0), "19700101-000000");
        assert_eq!(timestamp(1_797_292_799), "20261214-235959");
    }
}
