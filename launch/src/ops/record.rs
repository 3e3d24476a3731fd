//! `hrc record`: subscribes to every topic and writes an MCAP file that Foxglove opens, off the
//! real-time path (its own process; a writer thread behind a channel does the encoding and
//! compression).
//!
//! Channels: one JSON channel per topic (`/hrc/<topic>`, the `wire` records, which Foxglove
//! plots field by field: alpha, transition probabilities, stage stamps, latencies), plus the
//! 3D scene in the `foxglove` crate's protobuf schemas: `/viz/ee` (`foxglove.PoseInFrame`) and
//! `/viz/scene` (`foxglove.SceneUpdate`: nominal and deformed path as line strips, control
//! points as spheres, the obstacle ellipsoid with axes from the covariance's eigenvectors and
//! size 2·2·sqrt(λ), the true hand, and the arm's capsules (`panda::arm`) at the measured joints
//! as cylinders with spheres at their ends). `log_time` is when the recorder took the sample and
//! `publish_time` the publisher's own stamp, both on the pipeline's monotonic clock.
//!
//! Sequence numbers are checked per topic: a jump is a gap (a lost sample), a step back is a
//! publisher restart. Counts, gaps and restarts go into the file's `hrc.recording` metadata.
//! The file is written as `<out>.part` and renamed when complete.

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::Duration;

use anyhow::{Context, Result};
use foxglove::Encode;
use foxglove::messages as fg;
use msgs::clock::now_ns;
use msgs::ipc::{Ipc, MAX_BUFFER, Message, Sub};
use msgs::{Stage, topics, track_status};
use nalgebra::{Matrix3, SymmetricEigen, UnitQuaternion, Vector3};
use serde::Serialize;

use crate::ops::records::{CommandRec, MarkerRec, ObstacleRec, SetpointRec, StateRec, TruthRec};

/// Frame of every 3D message.
pub const FRAME: &str = "base";

/// Per-topic statistics of a recording.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, serde::Deserialize)]
pub struct TopicStats {
    /// Samples recorded.
    pub count: u64,
    /// Samples missing by sequence number.
    pub gaps: u64,
    /// Publisher restarts seen (sequence number went back).
    pub restarts: u64,
    #[serde(skip)]
    last: Option<u64>,
}

impl TopicStats {
    /// Account for sequence number `seq`.
    pub fn see(&mut self, seq: u64) {
        self.count += 1;
        match self.last {
            Some(l) if seq == l + 1 => {}
            Some(l) if seq > l + 1 => self.gaps += seq - l - 1,
            Some(_) => self.restarts += 1,
            None => {}
        }
        self.last = Some(seq);
    }
}

/// One encoded message on its way to the writer thread.
struct Item {
    channel: usize,
    log_time: u64,
    publish_time: u64,
    data: Vec<u8>,
}

/// The scene's fixed parts, from the scenario's task.
pub struct SceneModel {
    basis: planner::bspline::Basis,
    nominal: Vec<Vector3<f64>>,
    nominal_path: Vec<fg::Point3>,
    arm: panda::arm::ArmModel,
}

fn p3(v: &Vector3<f64>) -> fg::Point3 {
    fg::Point3 {
        x: v.x,
        y: v.y,
        z: v.z,
    }
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Option<fg::Color> {
    Some(fg::Color { r, g, b, a })
}

fn pose(p: &Vector3<f64>, q: &UnitQuaternion<f64>) -> Option<fg::Pose> {
    Some(fg::Pose {
        position: Some(fg::Vector3 {
            x: p.x,
            y: p.y,
            z: p.z,
        }),
        orientation: Some(fg::Quaternion {
            x: q.i,
            y: q.j,
            z: q.k,
            w: q.w,
        }),
    })
}

fn stamp(ns: u64) -> Option<fg::Timestamp> {
    Some(fg::Timestamp::new(
        (ns / 1_000_000_000) as u32,
        (ns % 1_000_000_000) as u32,
    ))
}

fn line(points: Vec<fg::Point3>, c: Option<fg::Color>, thickness: f64) -> fg::LinePrimitive {
    fg::LinePrimitive {
        r#type: fg::line_primitive::Type::LineStrip as i32,
        pose: pose(&Vector3::zeros(), &UnitQuaternion::identity()),
        thickness,
        scale_invariant: false,
        points,
        color: c,
        ..Default::default()
    }
}

fn sphere(
    p: &Vector3<f64>,
    q: &UnitQuaternion<f64>,
    size: Vector3<f64>,
    c: Option<fg::Color>,
) -> fg::SpherePrimitive {
    fg::SpherePrimitive {
        pose: pose(p, q),
        size: Some(fg::Vector3 {
            x: size.x,
            y: size.y,
            z: size.z,
        }),
        color: c,
    }
}

/// The ellipsoid of a covariance: orientation from the eigenvectors, diameters 2·k·sqrt(λ).
pub fn ellipsoid(cov: &Matrix3<f64>, k: f64) -> (UnitQuaternion<f64>, Vector3<f64>) {
    let e = SymmetricEigen::new(*cov);
    let mut r = e.eigenvectors;
    if r.determinant() < 0.0 {
        r.column_mut(2).neg_mut();
    }
    let q = UnitQuaternion::from_matrix(&r);
    let size = e.eigenvalues.map(|l| 2.0 * k * l.max(0.0).sqrt());
    (q, size)
}

impl SceneModel {
    /// From a scenario's task and planner settings.
    pub fn new(sc: &sim_robot::scenario::Scenario) -> Result<Self> {
        let p = planner::Planner::new(sc.planner.clone(), sc.task.clone())?;
        let basis = p.basis().clone();
        let nominal = p.nominal_control_points().to_vec();
        let nominal_path = (0..=200)
            .map(|i| p3(&basis.eval(&nominal, i as f64 / 200.0).p))
            .collect();
        Ok(Self {
            basis,
            nominal,
            nominal_path,
            arm: sc.robot.arm(),
        })
    }

    /// The scene for the newest setpoint, estimate, ground truth and measured joints.
    pub fn scene(
        &self,
        t_ns: u64,
        sp: Option<&msgs::Setpoint>,
        est: Option<&msgs::ObstacleEstimate>,
        hand: Option<[f64; 3]>,
        q: Option<&[f64; 7]>,
    ) -> fg::SceneUpdate {
        let ts = stamp(t_ns);
        let entity = |id: &str| fg::SceneEntity {
            timestamp: ts,
            frame_id: FRAME.into(),
            id: id.into(),
            ..Default::default()
        };
        let mut path = entity("path");
        path.lines.push(line(
            self.nominal_path.clone(),
            color(0.6, 0.6, 0.6, 1.0),
            0.003,
        ));
        let mut entities = vec![path];
        if let Some(sp) = sp {
            let n = (sp.n_control as usize).min(self.nominal.len());
            let ctrl: Vec<Vector3<f64>> = self
                .nominal
                .iter()
                .enumerate()
                .map(|(i, c)| {
                    if i < n {
                        c + Vector3::from(sp.displacements[i])
                    } else {
                        *c
                    }
                })
                .collect();
            let pts = (0..=200)
                .map(|i| p3(&self.basis.eval(&ctrl, i as f64 / 200.0).p))
                .collect();
            entities[0]
                .lines
                .push(line(pts, color(0.1, 0.5, 1.0, 1.0), 0.006));
            let mut cps = entity("control_points");
            for c in &ctrl {
                cps.spheres.push(sphere(
                    c,
                    &UnitQuaternion::identity(),
                    Vector3::repeat(0.015),
                    color(1.0, 0.6, 0.0, 1.0),
                ));
            }
            let mut spe = entity("setpoint");
            spe.spheres.push(sphere(
                &Vector3::from(sp.position),
                &UnitQuaternion::identity(),
                Vector3::repeat(0.02),
                color(0.0, 0.8, 0.2, 1.0),
            ));
            entities.push(cps);
            entities.push(spe);
        }
        let mut deletions = Vec::new();
        match est.filter(|e| matches!(e.status, track_status::VALID | track_status::COASTING)) {
            Some(e) => {
                let cov = Matrix3::from_row_slice(&e.cov);
                let (q, size) = ellipsoid(&cov, 2.0);
                let mut h = entity("obstacle");
                h.spheres.push(sphere(
                    &Vector3::from(e.mean),
                    &q,
                    size,
                    color(1.0, 0.1, 0.1, 0.4),
                ));
                entities.push(h);
            }
            None => deletions.push(fg::SceneEntityDeletion {
                timestamp: None,
                r#type: fg::scene_entity_deletion::Type::MatchingId as i32,
                id: "obstacle".into(),
            }),
        }
        if let Some(h) = hand {
            let mut e = entity("true_hand");
            e.spheres.push(sphere(
                &Vector3::from(h),
                &UnitQuaternion::identity(),
                Vector3::repeat(0.03),
                color(0.8, 0.0, 0.8, 0.8),
            ));
            entities.push(e);
        }
        if let Some(q) = q.filter(|q| q.iter().all(|v| v.is_finite())) {
            let mut arm = entity("arm");
            let placed = self
                .arm
                .place(&panda::kinematics::Joints::from_row_slice(q));
            for (k, (a, b)) in placed.segments.iter().enumerate() {
                capsule(
                    &mut arm,
                    a,
                    b,
                    placed.radius[k],
                    color(0.85, 0.85, 0.9, 0.5),
                );
            }
            entities.push(arm);
        }
        fg::SceneUpdate {
            deletions,
            entities,
        }
    }
}

/// A capsule from `a` to `b` of radius `r`: a cylinder along the segment and a sphere at
/// each end.
fn capsule(
    e: &mut fg::SceneEntity,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    r: f64,
    c: Option<fg::Color>,
) {
    let d = b - a;
    let len = d.norm();
    if len > 1e-9 {
        let q = UnitQuaternion::rotation_between(&Vector3::z(), &d).unwrap_or_else(|| {
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
        });
        e.cylinders.push(fg::CylinderPrimitive {
            pose: pose(&(a + d * 0.5), &q),
            size: Some(fg::Vector3 {
                x: 2.0 * r,
                y: 2.0 * r,
                z: len,
            }),
            bottom_scale: 1.0,
            top_scale: 1.0,
            color: c,
        });
    }
    for p in [a, b] {
        e.spheres.push(sphere(
            p,
            &UnitQuaternion::identity(),
            Vector3::repeat(2.0 * r),
            c,
        ));
    }
}

/// What to record.
#[derive(Debug, Clone)]
pub struct RecordOptions {
    /// Service prefix.
    pub prefix: String,
    /// Output file.
    pub out: PathBuf,
    /// Scenario for the scene's nominal path (none: no path in the scene).
    pub scenario: Option<sim_robot::scenario::Scenario>,
    /// Period of the scene updates (s).
    pub scene_period_s: f64,
    /// Stop after this long (s); until SIGINT/SIGTERM without it.
    pub duration_s: Option<f64>,
}

/// The channels, in order: the seven topics, then `/viz/ee`, `/viz/scene`.
const N_TOPICS: usize = 7;

fn json_schema(name: &str) -> Vec<u8> {
    format!(r#"{{"title":"{name}","type":"object"}}"#).into_bytes()
}

struct Subs {
    markers: Sub<msgs::MarkerObservation>,
    obstacle: Sub<msgs::ObstacleEstimate>,
    setpoint: Sub<msgs::Setpoint>,
    command: Sub<msgs::RobotCommand>,
    feedback: Sub<msgs::RobotState>,
    state: Sub<msgs::RobotState>,
    truth: Sub<msgs::GroundTruth>,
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

/// Record until a signal (or the duration) and return the per-topic statistics.
pub fn run(opts: &RecordOptions) -> Result<BTreeMap<String, TopicStats>> {
    let _role = nodes::ownership::claim(&opts.prefix, "recorder")?;
    nodes::common::follow_supervisor()?;
    let ipc = Ipc::new("recorder", &opts.prefix)?;
    let subs = Subs {
        markers: ipc.subscriber(topics::MARKERS, MAX_BUFFER, false)?,
        obstacle: ipc.subscriber(topics::OBSTACLE, MAX_BUFFER, false)?,
        setpoint: ipc.subscriber(topics::SETPOINT, MAX_BUFFER, false)?,
        command: ipc.subscriber(topics::COMMAND, MAX_BUFFER, false)?,
        feedback: ipc.subscriber(topics::FEEDBACK, MAX_BUFFER, false)?,
        state: ipc.subscriber(topics::STATE, MAX_BUFFER, false)?,
        truth: ipc.subscriber(topics::GROUND_TRUTH, MAX_BUFFER, false)?,
    };
    let out = free_name(&opts.out);
    if out != opts.out {
        tracing::warn!(
            "{} exists: recording into {} (a recording is never overwritten)",
            opts.out.display(),
            out.display()
        );
    }
    let part = out.with_extension("mcap.part");
    if let Some(d) = out.parent() {
        std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
    }
    let file =
        std::fs::File::create(&part).with_context(|| format!("creating {}", part.display()))?;
    let mut writer = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Lz4))
        .profile("")
        .library(concat!("hrc ", env!("CARGO_PKG_VERSION")))
        .create(BufWriter::new(file))?;
    let mut channels = Vec::new();
    let none = BTreeMap::new();
    let names = [
        ("hrc.MarkerObservation", topics::MARKERS.name),
        ("hrc.ObstacleEstimate", topics::OBSTACLE.name),
        ("hrc.Setpoint", topics::SETPOINT.name),
        ("hrc.RobotCommand", topics::COMMAND.name),
        ("hrc.RobotFeedback", topics::FEEDBACK.name),
        ("hrc.RobotState", topics::STATE.name),
        ("hrc.GroundTruth", topics::GROUND_TRUTH.name),
    ];
    for (schema, topic) in names {
        let sid = writer.add_schema(schema, "jsonschema", &json_schema(schema))?;
        channels.push(writer.add_channel(sid, &format!("/hrc/{topic}"), "json", &none)?);
    }
    let add_fg = |w: &mut mcap::Writer<_>, schema: foxglove::Schema, topic: &str| -> Result<u16> {
        let sid = w.add_schema(&schema.name, &schema.encoding, &schema.data)?;
        Ok(w.add_channel(sid, topic, "protobuf", &none)?)
    };
    channels.push(add_fg(
        &mut writer,
        fg::PoseInFrame::get_schema().context("schema")?,
        "/viz/ee",
    )?);
    channels.push(add_fg(
        &mut writer,
        fg::SceneUpdate::get_schema().context("schema")?,
        "/viz/scene",
    )?);
    let (tx, rx) = mpsc::channel::<Item>();
    let writer_thread =
        std::thread::spawn(move || -> Result<mcap::Writer<BufWriter<std::fs::File>>> {
            let mut seq = vec![0u32; channels.len()];
            // A finished chunk at least once a second: a recorder killed mid-run loses at most
            // the last second (`hrc record --recover`).
            let mut flushed = now_ns();
            for item in rx {
                let Item {
                    channel,
                    log_time,
                    publish_time,
                    data,
                } = item;
                seq[channel] = seq[channel].wrapping_add(1);
                writer.write_to_known_channel(
                    &mcap::records::MessageHeader {
                        channel_id: channels[channel],
                        sequence: seq[channel],
                        log_time,
                        publish_time,
                    },
                    &data,
                )?;
                if now_ns().saturating_sub(flushed) > 1_000_000_000 {
                    writer.flush()?;
                    flushed = now_ns();
                }
            }
            Ok(writer)
        });
    let mut stats: Vec<TopicStats> = vec![TopicStats::default(); N_TOPICS];
    let scene = opts.scenario.as_ref().map(SceneModel::new).transpose()?;
    let mut last_sp: Option<msgs::Setpoint> = None;
    let mut last_est: Option<msgs::ObstacleEstimate> = None;
    let mut last_hand: Option<[f64; 3]> = None;
    let mut last_q: Option<[f64; 7]> = None;
    let mut last_scene = 0u64;
    let mut n_state = 0u64;
    let start = now_ns();
    let scene_ns = (opts.scene_period_s * 1e9) as u64;
    let send = |channel: usize, log_time: u64, publish_time: u64, data: Vec<u8>| {
        let _ = tx.send(Item {
            channel,
            log_time,
            publish_time,
            data,
        });
    };
    fn drain<T: Message, R: Serialize>(
        sub: &Sub<T>,
        stats: &mut TopicStats,
        rec: impl Fn(&T) -> R,
        publish: Stage,
        mut each: impl FnMut(&T, u64, u64, Vec<u8>),
    ) -> Result<()> {
        while let Some(m) = sub.receive()? {
            let log = now_ns();
            stats.see(m.header().seq);
            let publish_time = m.header().at(publish).unwrap_or(log);
            each(&m, log, publish_time, serde_json::to_vec(&rec(&m))?);
        }
        Ok(())
    }
    msgs::health::ready("recording");
    let mut running = true;
    while running {
        running = ipc.wait(Duration::from_millis(2))
            && opts
                .duration_s
                .is_none_or(|d| msgs::clock::ns_to_s(now_ns() - start) < d);
        drain(
            &subs.markers,
            &mut stats[0],
            |m| MarkerRec::from(m),
            Stage::CameraOut,
            |_, l, p, d| send(0, l, p, d),
        )?;
        drain(
            &subs.obstacle,
            &mut stats[1],
            |m| ObstacleRec::from(m),
            Stage::PerceptionOut,
            |m, l, p, d| {
                last_est = Some(*m);
                send(1, l, p, d)
            },
        )?;
        drain(
            &subs.setpoint,
            &mut stats[2],
            |m| SetpointRec::from(m),
            Stage::PlannerOut,
            |m, l, p, d| {
                last_sp = Some(*m);
                send(2, l, p, d)
            },
        )?;
        drain(
            &subs.command,
            &mut stats[3],
            |m| CommandRec::from(m),
            Stage::BridgeOut,
            |_, l, p, d| send(3, l, p, d),
        )?;
        drain(
            &subs.feedback,
            &mut stats[4],
            |m| StateRec::from(m),
            Stage::BridgeOut,
            |_, l, p, d| send(4, l, p, d),
        )?;
        drain(
            &subs.state,
            &mut stats[5],
            |m| StateRec::from(m),
            Stage::BridgeOut,
            |m, l, p, d| {
                last_q = Some(m.q);
                send(5, l, p, d);
                n_state += 1;
                if n_state.is_multiple_of(10) {
                    let msg = fg::PoseInFrame {
                        timestamp: stamp(p),
                        frame_id: FRAME.into(),
                        pose: wire_pose(m),
                    };
                    let mut buf = Vec::with_capacity(128);
                    if msg.encode(&mut buf).is_ok() {
                        send(N_TOPICS, l, p, buf);
                    }
                }
            },
        )?;
        drain(
            &subs.truth,
            &mut stats[6],
            |m| TruthRec::from(m),
            Stage::Capture,
            |m, l, p, d| {
                last_hand = (m.hand_present != 0).then_some(m.hand);
                send(6, l, p, d)
            },
        )?;
        let now = now_ns();
        if let Some(sc) = &scene
            && now - last_scene >= scene_ns
        {
            last_scene = now;
            let msg = sc.scene(
                now,
                last_sp.as_ref(),
                last_est.as_ref(),
                last_hand,
                last_q.as_ref(),
            );
            let mut buf = Vec::with_capacity(16 * 1024);
            if msg.encode(&mut buf).is_ok() {
                send(N_TOPICS + 1, now, now, buf);
            }
        }
    }
    drop(tx);
    let mut writer = writer_thread
        .join()
        .map_err(|_| anyhow::anyhow!("the MCAP writer thread panicked"))??;
    let mut meta = BTreeMap::new();
    meta.insert("prefix".to_string(), opts.prefix.clone());
    let mut by_topic = BTreeMap::new();
    for ((_, topic), s) in names.iter().zip(&stats) {
        meta.insert(format!("{topic}.count"), s.count.to_string());
        meta.insert(format!("{topic}.gaps"), s.gaps.to_string());
        meta.insert(format!("{topic}.restarts"), s.restarts.to_string());
        by_topic.insert(topic.to_string(), s.clone());
    }
    writer.write_metadata(&mcap::records::Metadata {
        name: "hrc.recording".into(),
        metadata: meta,
    })?;
    writer.finish()?;
    drop(writer);
    std::fs::rename(&part, &out)
        .with_context(|| format!("renaming {} to {}", part.display(), out.display()))?;
    tracing::info!(out = %out.display(), stats = ?by_topic, "recording written");
    Ok(by_topic)
}

fn wire_pose(m: &msgs::RobotState) -> Option<fg::Pose> {
    let iso = panda::from_matrix(&m.o_t_ee).ok()?;
    pose(&iso.translation.vector, &iso.rotation)
}

/// Where `hrc up` and `hrc record` put a recording by default: `runs/<timestamp>/run.mcap`.
pub fn default_out(base: &Path) -> PathBuf {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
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
    fn gaps_and_restarts_are_told_apart() {
        let mut s = TopicStats::default();
        for q in [5, 6, 7, 9, 10, 0, 1, 2] {
            s.see(q);
        }
        assert_eq!((s.count, s.gaps, s.restarts), (8, 1, 1));
    }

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
    fn the_arm_is_drawn_as_its_capsules() {
        let (sc, _) = nodes::load_scenario(None).unwrap();
        let model = SceneModel::new(&sc).unwrap();
        let none = model.scene(1, None, None, None, None);
        assert!(none.entities.iter().all(|e| e.id != "arm"));
        let q = panda::Q_HOME;
        let up = model.scene(1, None, None, None, Some(&q));
        let arm = up.entities.iter().find(|e| e.id == "arm").unwrap();
        let placed =
            panda::arm::ArmModel::default().place(&panda::kinematics::Joints::from_row_slice(&q));
        // Five capsules with length (the tool has none by default), a sphere at every end.
        assert_eq!((arm.cylinders.len(), arm.spheres.len()), (5, 12));
        for (c, (a, b)) in arm.cylinders.iter().zip(&placed.segments) {
            let size = c.size.as_ref().unwrap();
            assert!((size.z - (b - a).norm()).abs() < 1e-12);
            let o = c.pose.as_ref().unwrap().orientation.as_ref().unwrap();
            let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(o.w, o.x, o.y, o.z));
            // The cylinder's axis (its z) lies along the segment.
            assert!(((q * Vector3::z()) - (b - a).normalize()).norm() < 1e-9);
        }
        assert!(
            (arm.spheres[0].size.as_ref().unwrap().x - 0.2).abs() < 1e-12,
            "base r 0.10"
        );
    }

    #[test]
    fn ellipsoid_axes_follow_the_covariance() {
        let c = Matrix3::from_diagonal(&Vector3::new(0.04, 0.01, 0.0025));
        let (q, size) = ellipsoid(&c, 2.0);
        let mut s: Vec<f64> = size.iter().copied().collect();
        s.sort_by(f64::total_cmp);
        assert!(
            (s[0] - 0.2).abs() < 1e-12 && (s[1] - 0.4).abs() < 1e-12 && (s[2] - 0.8).abs() < 1e-12
        );
        // The largest axis maps onto x.
        let i = size.imax();
        let axis = q * Vector3::ith(i, 1.0);
        assert!(axis.x.abs() > 1.0 - 1e-9, "{axis:?}");
    }

    #[test]
    fn timestamps_are_civil_dates() {
        assert_eq!(timestamp(0), "19700101-000000");
        assert_eq!(timestamp(1_797_292_799), "20261214-235959");
    }
}
