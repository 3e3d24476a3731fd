//! A run's messages as Foxglove channels, without the transport: the recorder process feeds it
//! what it receives over shared memory, `hrc sim --mcap` what the lockstep stages produce, and
//! both get the same file (and the recorder the same live view).
//!
//! Channels: one JSON channel per topic (`/hrc/<topic>`, the [`records`](crate::ops::recording::schema),
//! each with its JSON schema generated from the record type, so Foxglove's plot panel offers the
//! fields: alpha, transition probabilities, stage stamps, latencies), `/viz/ee`
//! (`foxglove.PoseInFrame`), `/viz/scene` (`foxglove.SceneUpdate`), `/tf`
//! (`foxglove.FrameTransforms`, [`crate::ops::recording::scene`]) and `/log` (`foxglove.Log`: every
//! process's log lines).
//!
//! Time: a message's `log_time` is when it was taken (the recorder's receipt, the simulation's
//! tick) on the wall clock, ns since the Unix epoch, so recordings line up with the world and
//! with each other; `publish_time` is the publisher's own stage stamp on the same wall clock.
//! The pipeline's monotonic stage stamps stay in the records (`header.stamps_ns`), where the
//! latency tools read them: wall = monotonic + an offset fixed when the encoder starts.
//!
//! Sequence numbers are checked per topic: a jump is a gap (a lost sample), a step back is a
//! publisher restart.

use std::collections::BTreeMap;

use foxglove::Encode;
use foxglove::messages as fg;
use msgs::{Stage, topics};
use serde::Serialize;

use crate::ops::recording::scene::{FRAME, SceneModel, stamp};
use crate::ops::recording::schema::{
    CommandRec, MarkerRec, ObstacleRec, SetpointRec, StateRec, TruthRec,
};
use crate::ops::recording::sink::{ChannelSpec, Sinks};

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
    /// Account for sequence number `seq`; the samples missing before it.
    pub fn see(&mut self, seq: u64) -> u64 {
        self.count += 1;
        let mut lost = 0;
        match self.last {
            Some(l) if seq == l + 1 => {}
            Some(l) if seq > l + 1 => lost = seq - l - 1,
            Some(_) => self.restarts += 1,
            None => {}
        }
        self.gaps += lost;
        self.last = Some(seq);
        lost
    }
}

/// Channel indices.
pub mod ch {
    /// `/hrc/camera/markers`.
    pub const MARKERS: usize = 0;
    /// `/hrc/perception/obstacle`.
    pub const OBSTACLE: usize = 1;
    /// `/hrc/planner/setpoint`.
    pub const SETPOINT: usize = 2;
    /// `/hrc/robot/command`.
    pub const COMMAND: usize = 3;
    /// `/hrc/robot/feedback`.
    pub const FEEDBACK: usize = 4;
    /// `/hrc/robot/state`.
    pub const STATE: usize = 5;
    /// `/hrc/sim/ground_truth`.
    pub const TRUTH: usize = 6;
    /// `/viz/ee`.
    pub const EE: usize = 7;
    /// `/viz/scene`.
    pub const SCENE: usize = 8;
    /// `/tf`.
    pub const TF: usize = 9;
    /// `/log`.
    pub const LOG: usize = 10;
    /// `/joint_states`.
    pub const JOINT_STATES: usize = 11;
    /// `/robot_description`.
    pub const ROBOT_DESCRIPTION: usize = 12;
    /// `/camera/image` (only with camera frames).
    pub const IMAGE: usize = 13;
    /// `/camera/calibration` (only with camera frames).
    pub const CALIBRATION: usize = 14;
}

/// How a recording's channels are made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ChannelOptions {
    /// Camera frames are recorded (`/camera/image`, `/camera/calibration` advertised).
    pub camera: bool,
    /// The 1 kHz streams (command, feedback, state, ground truth) in protobuf
    /// ([`crate::ops::recording::compact`]) instead of JSON.
    pub compact: bool,
}

/// The 1 kHz channels: compact in protobuf, decimated in the live view.
pub const FAST: [usize; 4] = [ch::COMMAND, ch::FEEDBACK, ch::STATE, ch::TRUTH];

/// `/joint_states` is recorded every this many bridge states (100 Hz).
const JOINT_STATES_EVERY: u64 = 10;
/// `/robot_description` is repeated this often (ns), for viewers that join later.
const DESCRIPTION_NS: u64 = 5_000_000_000;

/// The pipeline topics with a JSON channel, in channel order: schema name and topic.
pub const TOPICS: [(&str, &str); 7] = [
    ("hrc.MarkerObservation", topics::MARKERS.name),
    ("hrc.ObstacleEstimate", topics::OBSTACLE.name),
    ("hrc.Setpoint", topics::SETPOINT.name),
    ("hrc.RobotCommand", topics::COMMAND.name),
    ("hrc.RobotFeedback", topics::FEEDBACK.name),
    ("hrc.RobotState", topics::STATE.name),
    ("hrc.GroundTruth", topics::GROUND_TRUTH.name),
];

/// A 1 kHz record: JSON, or the compact encoding.
trait Fast: Serialize {
    fn compact(&self) -> Vec<u8>;
}

impl Fast for CommandRec {
    fn compact(&self) -> Vec<u8> {
        prost::Message::encode_to_vec(&crate::ops::recording::compact::RobotCommand::from(self))
    }
}

impl Fast for StateRec {
    fn compact(&self) -> Vec<u8> {
        prost::Message::encode_to_vec(&crate::ops::recording::compact::RobotState::from(self))
    }
}

impl Fast for TruthRec {
    fn compact(&self) -> Vec<u8> {
        prost::Message::encode_to_vec(&crate::ops::recording::compact::GroundTruth::from(self))
    }
}

fn json_schema<T: schemars::JsonSchema>(title: &str) -> Vec<u8> {
    let mut s = schemars::schema_for!(T);
    s.insert("title".into(), title.into());
    serde_json::to_vec(&s).expect("a schema serialises")
}

fn protobuf(topic: &str, schema: Option<foxglove::Schema>) -> ChannelSpec {
    let s = schema.expect("foxglove's messages have schemas");
    ChannelSpec {
        topic: topic.into(),
        schema_name: s.name,
        schema_encoding: s.encoding,
        schema: s.data.into_owned(),
        encoding: "protobuf".into(),
    }
}

/// A joint state in the fields of ROS 2's `sensor_msgs/msg/JointState` (franka_description's
/// joint names; velocities by difference over the recorded interval; no efforts: the
/// backends measure none).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
pub struct JointStateRec {
    pub header: RosHeader,
    pub name: Vec<String>,
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
    pub effort: Vec<f64>,
}

/// ROS 2's `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
pub struct RosHeader {
    pub stamp: RosTime,
    pub frame_id: String,
}

/// ROS 2's `builtin_interfaces/msg/Time`.
#[derive(
    Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema,
)]
pub struct RosTime {
    pub sec: i32,
    pub nanosec: u32,
}

/// ROS 2's `std_msgs/msg/String` (the robot description's URDF).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
pub struct StringRec {
    pub data: String,
}

fn ros_time(wall_ns: u64) -> RosTime {
    RosTime {
        sec: (wall_ns / 1_000_000_000) as i32,
        nanosec: (wall_ns % 1_000_000_000) as u32,
    }
}

fn compact_spec(topic: &str, message: &str) -> ChannelSpec {
    ChannelSpec {
        topic: topic.into(),
        schema_name: format!("{}.{message}", crate::ops::recording::compact::PACKAGE),
        schema_encoding: "protobuf".into(),
        schema: crate::ops::recording::compact::descriptor_set(),
        encoding: "protobuf".into(),
    }
}

/// Every channel, in the order of [`ch`].
pub fn channels(opts: ChannelOptions) -> Vec<ChannelSpec> {
    let schemas = [
        json_schema::<MarkerRec>(TOPICS[0].0),
        json_schema::<ObstacleRec>(TOPICS[1].0),
        json_schema::<SetpointRec>(TOPICS[2].0),
        json_schema::<CommandRec>(TOPICS[3].0),
        json_schema::<StateRec>(TOPICS[4].0),
        json_schema::<StateRec>(TOPICS[5].0),
        json_schema::<TruthRec>(TOPICS[6].0),
    ];
    let mut out: Vec<ChannelSpec> = TOPICS
        .iter()
        .zip(schemas)
        .map(|((name, topic), schema)| ChannelSpec {
            topic: format!("/hrc/{topic}"),
            schema_name: (*name).into(),
            schema_encoding: "jsonschema".into(),
            schema,
            encoding: "json".into(),
        })
        .collect();
    out.push(protobuf("/viz/ee", fg::PoseInFrame::get_schema()));
    out.push(protobuf("/viz/scene", fg::SceneUpdate::get_schema()));
    out.push(protobuf("/tf", fg::FrameTransforms::get_schema()));
    out.push(protobuf("/log", fg::Log::get_schema()));
    out.push(ChannelSpec {
        topic: "/joint_states".into(),
        schema_name: "sensor_msgs/msg/JointState".into(),
        schema_encoding: "jsonschema".into(),
        schema: json_schema::<JointStateRec>("sensor_msgs/msg/JointState"),
        encoding: "json".into(),
    });
    out.push(ChannelSpec {
        topic: "/robot_description".into(),
        schema_name: "std_msgs/msg/String".into(),
        schema_encoding: "jsonschema".into(),
        schema: json_schema::<StringRec>("std_msgs/msg/String"),
        encoding: "json".into(),
    });
    if opts.compact {
        for (k, m) in [
            (ch::COMMAND, "RobotCommand"),
            (ch::FEEDBACK, "RobotState"),
            (ch::STATE, "RobotState"),
            (ch::TRUTH, "GroundTruth"),
        ] {
            out[k] = compact_spec(&out[k].topic.clone(), m);
        }
    }
    // A channel that never carries data is not advertised.
    if opts.camera {
        out.push(protobuf("/camera/image", fg::CompressedImage::get_schema()));
        out.push(protobuf(
            "/camera/calibration",
            fg::CameraCalibration::get_schema(),
        ));
    }
    out
}

/// Camera frames into a recording: at most one every `period_ns`, as PNG, each with the
/// camera's calibration.
#[derive(Debug, Clone)]
pub struct CameraFrames {
    /// Least time between two recorded frames (ns).
    pub period_ns: u64,
    /// The camera's intrinsics (the calibration written beside each frame).
    pub intrinsics: vision::Intrinsics,
    last: Option<u64>,
}

impl CameraFrames {
    /// At most `fps` frames a second of a camera with `intrinsics`.
    pub fn new(fps: f64, intrinsics: vision::Intrinsics) -> Self {
        Self {
            period_ns: (1e9 / fps.max(1e-3)) as u64,
            intrinsics,
            last: None,
        }
    }
}

/// An 8-bit grey image as PNG.
pub fn png_grey(width: u32, height: u32, pixels: &[u8]) -> Result<Vec<u8>, png::EncodingError> {
    let mut out = Vec::with_capacity(pixels.len() / 2);
    let mut e = png::Encoder::new(&mut out, width, height);
    e.set_color(png::ColorType::Grayscale);
    e.set_depth(png::BitDepth::Eight);
    e.set_compression(png::Compression::Fast);
    let mut w = e.write_header()?;
    w.write_image_data(pixels)?;
    w.finish()?;
    Ok(out)
}

/// The calibration message of `k` (plumb-bob distortion: OpenCV's k1, k2, p1, p2, k3).
pub fn calibration(t_ns: u64, k: &vision::Intrinsics) -> fg::CameraCalibration {
    fg::CameraCalibration {
        timestamp: stamp(t_ns),
        frame_id: crate::ops::recording::scene::CAMERA_FRAME.into(),
        width: k.width,
        height: k.height,
        distortion_model: "plumb_bob".into(),
        d: k.distortion.to_vec(),
        k: vec![k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0],
        r: vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: vec![
            k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0,
        ],
    }
}

/// Wall clock minus monotonic clock now (ns): what the recorder adds to a monotonic stamp.
pub fn wall_offset_now() -> i128 {
    msgs::clock::wall_ns() as i128 - msgs::clock::now_ns() as i128
}

/// The encoder: messages in, channels out to the sinks.
pub struct RunEncoder {
    sinks: Sinks,
    offset_ns: i128,
    stats: [TopicStats; TOPICS.len()],
    /// Cameras 1, 2, …'s marker topics.
    camera_stats: [TopicStats; msgs::topics::MAX_CAMERAS - 1],
    scene: Option<SceneModel>,
    scene_ns: u64,
    last_scene: Option<u64>,
    last_sp: Option<msgs::Setpoint>,
    last_est: Option<msgs::ObstacleEstimate>,
    last_hand: Option<[f64; 3]>,
    last_person: Option<body::Body>,
    last_q: Option<[f64; 7]>,
    n_state: u64,
    camera: Option<CameraFrames>,
    compact: bool,
    /// The live view gets one in this many samples of each 1 kHz channel.
    live_every: u64,
    fast_seen: [u64; TOPICS.len()],
    /// `/robot_description`'s message (the URDF, serialised once), and when it was last written.
    description: Option<(Vec<u8>, Option<u64>)>,
    /// The joints and time of the last `/joint_states`.
    last_joints: Option<([f64; 7], u64)>,
}

impl RunEncoder {
    /// Into `sinks`; `scene` draws the 3D view every `scene_period_s`; a monotonic time `t`
    /// is logged at `t + offset_ns` on the wall clock ([`wall_offset_now`]).
    pub fn new(
        sinks: Sinks,
        scene: Option<SceneModel>,
        scene_period_s: f64,
        offset_ns: i128,
    ) -> Self {
        Self {
            sinks,
            offset_ns,
            stats: Default::default(),
            camera_stats: Default::default(),
            scene,
            scene_ns: (scene_period_s * 1e9) as u64,
            last_scene: None,
            last_sp: None,
            last_est: None,
            last_hand: None,
            last_person: None,
            last_q: None,
            n_state: 0,
            camera: None,
            compact: false,
            live_every: 1,
            fast_seen: [0; TOPICS.len()],
            description: None,
            last_joints: None,
        }
    }

    /// Write the 1 kHz streams in protobuf ([`ChannelOptions::compact`]; the sinks' channels
    /// must have been made so).
    pub fn compact(mut self, yes: bool) -> Self {
        self.compact = yes;
        self
    }

    /// Send the live view at most `hz` samples a second of each 1 kHz channel (the file gets
    /// every one).
    pub fn live_rate(mut self, hz: f64) -> Self {
        self.live_every = (1000.0 / hz.clamp(1.0, 1000.0)).round().max(1.0) as u64;
        self
    }

    /// Write `urdf` on `/robot_description` (and again every few seconds).
    pub fn with_description(mut self, urdf: String) -> Self {
        self.description = serde_json::to_vec(&StringRec { data: urdf })
            .ok()
            .map(|m| (m, None));
        self
    }

    /// Whether the live view gets this sample of `channel`.
    fn live_takes(&mut self, channel: usize) -> bool {
        if !FAST.contains(&channel) {
            return true;
        }
        let n = self.fast_seen[channel];
        self.fast_seen[channel] += 1;
        n.is_multiple_of(self.live_every)
    }

    /// Record camera frames too (rate-limited).
    pub fn with_camera(mut self, camera: CameraFrames) -> Self {
        self.camera = Some(camera);
        self
    }

    /// Whether a camera frame taken at `now` would be recorded.
    pub fn wants_frame(&self, now: u64) -> bool {
        self.camera.as_ref().is_some_and(|c| {
            c.last
                .is_none_or(|l| now.saturating_sub(l) + c.period_ns / 20 >= c.period_ns)
        })
    }

    /// A camera frame (grey, `width × height`), taken at `at`: recorded as PNG with the
    /// calibration when one is due.
    pub fn frame(&mut self, h: &msgs::frames::FrameHeader, pixels: &[u8], at: u64) {
        if !self.wants_frame(at) || pixels.len() != (h.width * h.height) as usize {
            return;
        }
        let Some(cam) = self.camera.as_mut() else {
            return;
        };
        cam.last = Some(at);
        let intrinsics = cam.intrinsics;
        let exposed = self.wall(h.header.at(Stage::Capture).unwrap_or(at));
        let Ok(data) = png_grey(h.width, h.height, pixels) else {
            return;
        };
        let img = fg::CompressedImage {
            timestamp: stamp(exposed),
            frame_id: crate::ops::recording::scene::CAMERA_FRAME.into(),
            data: data.into(),
            format: "png".into(),
        };
        let t = self.wall(at);
        self.proto(ch::IMAGE, t, exposed, &img);
        self.proto(
            ch::CALIBRATION,
            t,
            exposed,
            &calibration(exposed, &intrinsics),
        );
    }

    /// A protobuf message on `channel` (log and publish times on the wall clock).
    fn proto(&self, channel: usize, log_time: u64, publish_time: u64, msg: &impl Encode) {
        let mut buf = Vec::with_capacity(msg.encoded_len().unwrap_or(256));
        if msg.encode(&mut buf).is_ok() {
            self.sinks.send(channel, log_time, publish_time, buf);
        }
    }

    /// The wall-clock time of the monotonic stamp `mono`.
    pub fn wall(&self, mono: u64) -> u64 {
        (mono as i128 + self.offset_ns).max(0) as u64
    }

    fn json<R: Serialize>(
        &mut self,
        channel: usize,
        h: &msgs::Header,
        rec: R,
        at: u64,
        publish: Option<Stage>,
    ) {
        self.see(channel, h);
        if let Ok(data) = serde_json::to_vec(&rec) {
            self.emit(channel, h, at, publish, data);
        }
    }

    /// A 1 kHz record: compact or JSON, decimated for the live view.
    fn fast<R: Fast>(
        &mut self,
        channel: usize,
        h: &msgs::Header,
        rec: R,
        at: u64,
        publish: Option<Stage>,
    ) {
        if !self.compact {
            return self.json(channel, h, rec, at, publish);
        }
        self.see(channel, h);
        self.emit(channel, h, at, publish, rec.compact());
    }

    fn emit(
        &mut self,
        channel: usize,
        h: &msgs::Header,
        at: u64,
        publish: Option<Stage>,
        data: Vec<u8>,
    ) {
        let published = publish.and_then(|s| h.at(s)).unwrap_or(at);
        let live = self.live_takes(channel);
        self.sinks
            .send_to(channel, self.wall(at), self.wall(published), data, live);
    }

    /// Count `h`'s sample of `channel`; lost samples are said at once.
    fn see(&mut self, channel: usize, h: &msgs::Header) {
        let lost = self.stats[channel].see(h.seq);
        if lost > 0 {
            // Said at once: the recording (and a summary computed from it) has a hole here.
            tracing::warn!(
                topic = TOPICS[channel].1,
                lost,
                "samples lost: the recorder fell behind (a stall; its buffer holds 1 s)"
            );
        }
    }

    /// A camera observation taken at `at` (monotonic ns). Every camera's go into one channel
    /// (each says its camera); each camera's sequence is counted on its own (its own topic and
    /// publisher): cameras 1, 2, … as `camera/<k>/markers`.
    pub fn marker(&mut self, m: &msgs::MarkerObservation, at: u64) {
        let k = m.camera as usize;
        if k == 0 {
            self.see(ch::MARKERS, &m.header);
        } else if k < msgs::topics::MAX_CAMERAS {
            let lost = self.camera_stats[k - 1].see(m.header.seq);
            if lost > 0 {
                tracing::warn!(camera = k, lost, "samples lost: the recorder fell behind");
            }
        }
        if let Ok(data) = serde_json::to_vec(&MarkerRec::from(m)) {
            self.emit(ch::MARKERS, &m.header, at, Some(Stage::CameraOut), data);
        }
    }

    /// The gap of a hand at `p` to the arm at `q` (m), when the scene knows the arm.
    fn gap(&self, p: [f64; 3], q: Option<&[f64; 7]>) -> Option<f64> {
        let (sc, q) = (self.scene.as_ref()?, q?);
        sc.gap(&p, q)
    }

    /// A hand estimate.
    pub fn obstacle(&mut self, m: &msgs::ObstacleEstimate, at: u64) {
        self.last_est = Some(*m);
        let mut rec = ObstacleRec::from(m);
        if m.tracks_hand() {
            rec.gap_m = self.gap(m.mean, self.last_q.as_ref());
        }
        self.json(ch::OBSTACLE, &m.header, rec, at, Some(Stage::PerceptionOut));
    }

    /// A setpoint.
    pub fn setpoint(&mut self, m: &msgs::Setpoint, at: u64) {
        self.last_sp = Some(*m);
        self.json(
            ch::SETPOINT,
            &m.header,
            SetpointRec::from(m),
            at,
            Some(Stage::PlannerOut),
        );
    }

    /// A command to the robot.
    pub fn command(&mut self, m: &msgs::RobotCommand, at: u64) {
        self.fast(
            ch::COMMAND,
            &m.header,
            CommandRec::from(m),
            at,
            Some(Stage::BridgeOut),
        );
    }

    /// The robot's answer. It carries the stamps of the command it answers (not of its own
    /// publishing), so its publish time is when it was taken.
    pub fn feedback(&mut self, m: &msgs::RobotState, at: u64) {
        self.fast(ch::FEEDBACK, &m.header, StateRec::from(m), at, None);
    }

    /// The bridge's state; every tenth also as the flange pose.
    pub fn state(&mut self, m: &msgs::RobotState, at: u64) {
        self.last_q = Some(m.q);
        self.fast(
            ch::STATE,
            &m.header,
            StateRec::from(m),
            at,
            Some(Stage::BridgeOut),
        );
        self.joint_state(m, at);
        self.n_state += 1;
        if self.n_state.is_multiple_of(10)
            && let Ok(iso) = panda::from_matrix(&m.o_t_ee)
        {
            let p = self.wall(m.header.at(Stage::BridgeOut).unwrap_or(at));
            let msg = fg::PoseInFrame {
                timestamp: stamp(p),
                frame_id: FRAME.into(),
                pose: crate::ops::recording::scene::pose(&iso.translation.vector, &iso.rotation),
            };
            self.proto(ch::EE, self.wall(at), p, &msg);
        }
    }

    /// Every tenth bridge state as `/joint_states` (names, positions, velocities by difference).
    fn joint_state(&mut self, m: &msgs::RobotState, at: u64) {
        if !self.n_state.is_multiple_of(JOINT_STATES_EVERY) {
            return;
        }
        let t = m.header.at(Stage::BridgeOut).unwrap_or(at);
        let velocity = match self.last_joints {
            Some((q0, t0)) if t > t0 => {
                let dt = (t - t0) as f64 * 1e-9;
                (0..7).map(|k| (m.q[k] - q0[k]) / dt).collect()
            }
            _ => vec![0.0; 7],
        };
        self.last_joints = Some((m.q, t));
        let wall = self.wall(t);
        let rec = JointStateRec {
            header: RosHeader {
                stamp: ros_time(wall),
                frame_id: String::new(),
            },
            name: panda::urdf::JOINTS.iter().map(|s| s.to_string()).collect(),
            position: m.q.to_vec(),
            velocity,
            effort: Vec::new(),
        };
        if let Ok(data) = serde_json::to_vec(&rec) {
            self.sinks
                .send_to(ch::JOINT_STATES, self.wall(at), wall, data, true);
        }
    }

    /// The simulated cell's ground truth.
    pub fn truth(&mut self, m: &msgs::GroundTruth, at: u64) {
        self.last_hand = (m.hand_present != 0).then_some(m.hand);
        let mut rec = TruthRec::from(m);
        self.last_person = rec.person();
        rec.gap_m = self.last_hand.and_then(|h| self.gap(h, Some(&m.q)));
        self.fast(ch::TRUTH, &m.header, rec, at, Some(Stage::Capture));
    }

    /// A process's log line.
    pub fn log(&mut self, l: &msgs::LogLine) {
        let level = match l.level {
            msgs::log_level::DEBUG => fg::log::Level::Debug,
            msgs::log_level::WARNING => fg::log::Level::Warning,
            msgs::log_level::ERROR => fg::log::Level::Error,
            _ => fg::log::Level::Info,
        };
        let msg = fg::Log {
            timestamp: stamp(l.wall_ns),
            level: level as i32,
            message: l.text().into(),
            name: l.process().into(),
            file: l.target().into(),
            line: 0,
        };
        self.proto(ch::LOG, self.wall(l.mono_ns), l.wall_ns, &msg);
    }

    /// Time passes (`now`, monotonic ns): the scene and the frame tree when a period is due.
    pub fn tick(&mut self, now: u64) {
        let t = self.wall(now);
        if let Some((msg, last)) = &mut self.description
            && last.is_none_or(|l| now.saturating_sub(l) >= DESCRIPTION_NS)
        {
            *last = Some(now);
            self.sinks
                .send_to(ch::ROBOT_DESCRIPTION, t, t, msg.clone(), true);
        }
        let Some(sc) = &self.scene else { return };
        if self
            .last_scene
            .is_some_and(|l| now.saturating_sub(l) < self.scene_ns)
        {
            return;
        }
        self.last_scene = Some(now);
        let t = self.wall(now);
        let scene = sc.scene(
            t,
            self.last_sp.as_ref(),
            self.last_est.as_ref(),
            self.last_hand,
            self.last_person.as_ref(),
            self.last_q.as_ref(),
        );
        let frames = sc.frames(t, self.last_q.as_ref(), self.last_est.as_ref());
        self.proto(ch::SCENE, t, t, &scene);
        self.proto(ch::TF, t, t, &frames);
    }

    /// The per-topic statistics so far, by topic name (cameras 1, 2, … by their own topics,
    /// when they published).
    pub fn stats(&self) -> BTreeMap<String, TopicStats> {
        let cameras = msgs::topics::CAMERA_MARKERS[1..]
            .iter()
            .zip(&self.camera_stats)
            .filter(|(_, s)| s.count > 0)
            .map(|(t, s)| (t.name, s));
        TOPICS
            .iter()
            .map(|(_, t)| *t)
            .zip(&self.stats)
            .chain(cameras)
            .map(|(t, s)| (t.to_string(), s.clone()))
            .collect()
    }

    /// The `hrc.recording` metadata: counts, gaps and restarts per topic.
    pub fn metadata(&self, prefix: &str) -> BTreeMap<String, String> {
        let mut meta = BTreeMap::new();
        meta.insert("prefix".to_string(), prefix.to_string());
        for (topic, s) in self.stats() {
            meta.insert(format!("{topic}.count"), s.count.to_string());
            meta.insert(format!("{topic}.gaps"), s.gaps.to_string());
            meta.insert(format!("{topic}.restarts"), s.restarts.to_string());
        }
        meta.insert(
            "time".into(),
            "log_time: wall clock (ns since the Unix epoch); header.stamps_ns: CLOCK_MONOTONIC"
                .into(),
        );
        meta.insert("wall_minus_monotonic_ns".into(), self.offset_ns.to_string());
        meta
    }

    /// The sinks back (to finish the file).
    /// The write error that stopped the file, once there is one.
    pub fn file_failure(&self) -> Option<String> {
        self.sinks.mcap.as_ref()?.failure()
    }

    /// The sinks, given back.
    pub fn into_sinks(self) -> Sinks {
        self.sinks
    }

    /// The live view's address, when serving.
    pub fn live_addr(&self) -> Option<std::net::SocketAddr> {
        self.sinks.live.as_ref().map(|l| l.addr())
    }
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
    fn camera_frames_are_rate_limited_png_with_their_calibration() {
        let k = vision::Intrinsics::default();
        let mut enc =
            RunEncoder::new(Sinks::default(), None, 0.05, 0).with_camera(CameraFrames::new(2.0, k));
        assert!(enc.wants_frame(1_000));
        let h = msgs::frames::FrameHeader {
            width: 4,
            height: 2,
            ..Default::default()
        };
        enc.frame(&h, &[0, 10, 20, 30, 40, 50, 60, 70], 1_000_000_000);
        assert!(!enc.wants_frame(1_200_000_000), "0.2 s later: not yet");
        assert!(enc.wants_frame(1_500_000_000), "0.5 s later at 2 a second");
        // A frame whose pixels do not match its size is not recorded (and not counted).
        enc.frame(&h, &[0; 3], 1_500_000_000);
        assert!(enc.wants_frame(1_500_000_000));
        let png = png_grey(4, 2, &[0, 10, 20, 30, 40, 50, 60, 70]).unwrap();
        let mut r = png::Decoder::new(std::io::Cursor::new(png))
            .read_info()
            .unwrap();
        let mut buf = vec![0; r.output_buffer_size().unwrap()];
        r.next_frame(&mut buf).unwrap();
        assert_eq!(buf, [0, 10, 20, 30, 40, 50, 60, 70]);
        let c = calibration(5, &k);
        assert_eq!((c.k[0], c.k[4], c.k[2], c.k[5]), (k.fx, k.fy, k.cx, k.cy));
        assert_eq!((c.p[0], c.p[3], c.p[10]), (k.fx, 0.0, 1.0));
    }

    #[test]
    fn the_options_shape_the_channels_and_the_live_view_is_decimated() {
        let plain = channels(ChannelOptions::default());
        assert!(plain.iter().all(|c| !c.topic.starts_with("/camera/")));
        assert_eq!(plain.len(), ch::IMAGE);
        let cam = channels(ChannelOptions {
            camera: true,
            compact: false,
        });
        assert_eq!(cam[ch::IMAGE].topic, "/camera/image");
        assert_eq!(cam[ch::CALIBRATION].topic, "/camera/calibration");
        let compact = channels(ChannelOptions {
            camera: false,
            compact: true,
        });
        for k in FAST {
            assert_eq!(compact[k].encoding, "protobuf", "{}", compact[k].topic);
            assert_eq!(compact[k].topic, plain[k].topic);
        }
        assert_eq!(compact[ch::STATE].schema_name, "hrc.compact.RobotState");
        assert_eq!(compact[ch::SETPOINT].encoding, "json");
        // 1 kHz at a 50 Hz live rate: one in twenty to the viewer, every one to the file.
        let mut enc = RunEncoder::new(Sinks::default(), None, 0.05, 0).live_rate(50.0);
        let live = (0..1000).filter(|_| enc.live_takes(ch::STATE)).count();
        assert_eq!(live, 50);
        assert!((0..10).all(|_| enc.live_takes(ch::SETPOINT)));
    }

    /// Every field of a record is in its channel's schema, with the JSON type it is written as.
    #[test]
    fn the_json_schemas_describe_the_records_field_by_field() {
        let chans = channels(ChannelOptions::default());
        let schema: serde_json::Value =
            serde_json::from_slice(&chans[ch::SETPOINT].schema).unwrap();
        assert_eq!(schema["title"], "hrc.Setpoint");
        let props = &schema["properties"];
        for (k, ty) in [
            ("alpha", "number"),
            ("alpha_hat", "number"),
            ("state", "integer"),
            ("done", "boolean"),
            ("transitions", "array"),
        ] {
            assert_eq!(props[k]["type"], ty, "{k}: {props:#}");
        }
        assert!(props["header"].is_object());
        // Every topic's schema names every key its records have.
        let sp = msgs::Setpoint::default();
        let rec = serde_json::to_value(SetpointRec::from(&sp)).unwrap();
        for k in rec.as_object().unwrap().keys() {
            assert!(props.get(k).is_some(), "{k} not in the schema");
        }
        for c in &chans[..TOPICS.len()] {
            let s: serde_json::Value = serde_json::from_slice(&c.schema).unwrap();
            assert!(
                s["properties"].as_object().is_some_and(|p| p.len() > 2),
                "{}",
                c.topic
            );
        }
    }
}
