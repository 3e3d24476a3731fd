//! A run's messages as Foxglove channels, without the transport: the recorder process feeds it
//! what it receives over shared memory, `hrc sim --mcap` what the lockstep stages produce, and
//! both get the same file (and the recorder the same live view).
//!
//! Channels: one JSON channel per topic (`/hrc/<topic>`, the [`records`](crate::ops::records),
//! each with its JSON schema generated from the record type, so Foxglove's plot panel offers the
//! fields: alpha, transition probabilities, stage stamps, latencies), `/viz/ee`
//! (`foxglove.PoseInFrame`), `/viz/scene` (`foxglove.SceneUpdate`), `/tf`
//! (`foxglove.FrameTransforms`, [`crate::ops::scene`]) and `/log` (`foxglove.Log`: every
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

use crate::ops::records::{CommandRec, MarkerRec, ObstacleRec, SetpointRec, StateRec, TruthRec};
use crate::ops::scene::{FRAME, SceneModel, stamp};
use crate::ops::sink::{ChannelSpec, Sinks};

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
}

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

/// Every channel, in the order of [`ch`].
pub fn channels() -> Vec<ChannelSpec> {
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
    out
}

/// Wall clock minus monotonic clock now (ns): what the recorder adds to a monotonic stamp.
pub fn wall_offset_now() -> i128 {
    let wall = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as i128);
    wall - msgs::clock::now_ns() as i128
}

/// The encoder: messages in, channels out to the sinks.
pub struct RunEncoder {
    sinks: Sinks,
    offset_ns: i128,
    stats: [TopicStats; TOPICS.len()],
    scene: Option<SceneModel>,
    scene_ns: u64,
    last_scene: Option<u64>,
    last_sp: Option<msgs::Setpoint>,
    last_est: Option<msgs::ObstacleEstimate>,
    last_hand: Option<[f64; 3]>,
    last_q: Option<[f64; 7]>,
    n_state: u64,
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
            scene,
            scene_ns: (scene_period_s * 1e9) as u64,
            last_scene: None,
            last_sp: None,
            last_est: None,
            last_hand: None,
            last_q: None,
            n_state: 0,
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
        self.stats[channel].see(h.seq);
        let published = publish.and_then(|s| h.at(s)).unwrap_or(at);
        if let Ok(data) = serde_json::to_vec(&rec) {
            self.sinks
                .send(channel, self.wall(at), self.wall(published), data);
        }
    }

    /// A camera observation taken at `at` (monotonic ns).
    pub fn marker(&mut self, m: &msgs::MarkerObservation, at: u64) {
        self.json(
            ch::MARKERS,
            &m.header,
            MarkerRec::from(m),
            at,
            Some(Stage::CameraOut),
        );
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
        if matches!(
            m.status,
            msgs::track_status::VALID | msgs::track_status::COASTING
        ) {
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
        self.json(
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
        self.json(ch::FEEDBACK, &m.header, StateRec::from(m), at, None);
    }

    /// The bridge's state; every tenth also as the flange pose.
    pub fn state(&mut self, m: &msgs::RobotState, at: u64) {
        self.last_q = Some(m.q);
        self.json(
            ch::STATE,
            &m.header,
            StateRec::from(m),
            at,
            Some(Stage::BridgeOut),
        );
        self.n_state += 1;
        if self.n_state.is_multiple_of(10)
            && let Ok(iso) = panda::from_matrix(&m.o_t_ee)
        {
            let p = self.wall(m.header.at(Stage::BridgeOut).unwrap_or(at));
            let msg = fg::PoseInFrame {
                timestamp: stamp(p),
                frame_id: FRAME.into(),
                pose: crate::ops::scene::pose(&iso.translation.vector, &iso.rotation),
            };
            let mut buf = Vec::with_capacity(128);
            if msg.encode(&mut buf).is_ok() {
                self.sinks.send(ch::EE, self.wall(at), p, buf);
            }
        }
    }

    /// The simulated cell's ground truth.
    pub fn truth(&mut self, m: &msgs::GroundTruth, at: u64) {
        self.last_hand = (m.hand_present != 0).then_some(m.hand);
        let mut rec = TruthRec::from(m);
        rec.gap_m = self.last_hand.and_then(|h| self.gap(h, Some(&m.q)));
        self.json(ch::TRUTH, &m.header, rec, at, Some(Stage::Capture));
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
        let mut buf = Vec::with_capacity(64 + l.text_len as usize);
        if msg.encode(&mut buf).is_ok() {
            let t = self.wall(l.mono_ns);
            self.sinks.send(ch::LOG, t, l.wall_ns, buf);
        }
    }

    /// Time passes (`now`, monotonic ns): the scene and the frame tree when a period is due.
    pub fn tick(&mut self, now: u64) {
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
            self.last_q.as_ref(),
        );
        let frames = sc.frames(t, self.last_q.as_ref(), self.last_est.as_ref());
        let mut buf = Vec::with_capacity(16 * 1024);
        if scene.encode(&mut buf).is_ok() {
            self.sinks.send(ch::SCENE, t, t, buf);
        }
        let mut buf = Vec::with_capacity(1024);
        if frames.encode(&mut buf).is_ok() {
            self.sinks.send(ch::TF, t, t, buf);
        }
    }

    /// The per-topic statistics so far, by topic name.
    pub fn stats(&self) -> BTreeMap<String, TopicStats> {
        TOPICS
            .iter()
            .zip(&self.stats)
            .map(|((_, t), s)| (t.to_string(), s.clone()))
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

    /// Every field of a record is in its channel's schema, with the JSON type it is written as.
    #[test]
    fn the_json_schemas_describe_the_records_field_by_field() {
        let chans = channels();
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
