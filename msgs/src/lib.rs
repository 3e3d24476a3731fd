//! Message types and service names shared by every process of the pipeline (`docs/design.md` §2, §8).
//!
//! Every payload is a fixed-size `#[repr(C)]` struct deriving iceoryx2's `ZeroCopySend`, with
//! an explicit versioned `#[type_name("hrc::…/vN")]` so that the name does not depend on the
//! crate path. Every payload starts with a [`Header`]: a sequence number per publisher and the
//! `CLOCK_MONOTONIC` stamps (ns) of every stage the sample (or the sample it derives from)
//! passed. Per-stage latency is then a subtraction ([`Header::span`]).
//!
//! The derive macro emits an `unsafe impl`, so this crate cannot forbid `unsafe_code`; the only
//! hand-written `unsafe` is the `clock_gettime` call in [`clock`].

pub mod clock;
pub mod frames;
pub mod health;
pub mod ipc;
pub mod net;
pub mod rt;
pub mod topics;

use iceoryx2::prelude::ZeroCopySend;
use zerocopy::{FromBytes, Immutable, IntoBytes, KnownLayout};

/// Index of a stage in [`Header::stamps_ns`].
#[repr(usize)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// The camera exposed the frame (simulated cameras: the simulated exposure time).
    Capture = 0,
    /// The camera process published the observation.
    CameraOut = 1,
    /// Perception received it.
    PerceptionIn = 2,
    /// Perception published the estimate.
    PerceptionOut = 3,
    /// The planner received the estimate.
    PlannerIn = 4,
    /// The planner published the setpoint.
    PlannerOut = 5,
    /// The bridge cycle that used the setpoint started.
    BridgeIn = 6,
    /// The bridge wrote the command to the backend.
    BridgeOut = 7,
}

/// Number of stamps in a header.
pub const STAGES: usize = 8;

/// Names of the stages, by index (for tools).
pub const STAGE_NAMES: [&str; STAGES] = [
    "capture",
    "camera_out",
    "perception_in",
    "perception_out",
    "planner_in",
    "planner_out",
    "bridge_in",
    "bridge_out",
];

/// Common header: sequence number and per-stage monotonic stamps (0 = not passed).
#[repr(C)]
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Default,
    ZeroCopySend,
    IntoBytes,
    FromBytes,
    Immutable,
    KnownLayout,
)]
#[type_name("hrc::Header/v1")]
pub struct Header {
    /// Sequence number of this publisher, from 0, +1 per sample.
    pub seq: u64,
    /// Sequence number of the marker observation this sample derives from (`u64::MAX` if none).
    pub source_seq: u64,
    /// `CLOCK_MONOTONIC` stamps (ns), indexed by [`Stage`].
    pub stamps_ns: [u64; STAGES],
}

impl Header {
    /// A header with no stamps and no source.
    pub const fn new(seq: u64) -> Self {
        Self {
            seq,
            source_seq: u64::MAX,
            stamps_ns: [0; STAGES],
        }
    }
    /// Stamp `stage` with `ns`.
    pub fn stamp(&mut self, stage: Stage, ns: u64) {
        self.stamps_ns[stage as usize] = ns;
    }
    /// The stamp of `stage`, if set.
    pub fn at(&self, stage: Stage) -> Option<u64> {
        let v = self.stamps_ns[stage as usize];
        (v != 0).then_some(v)
    }
    /// Nanoseconds from stage `a` to stage `b`, when both are stamped and in order.
    pub fn span(&self, a: Stage, b: Stage) -> Option<u64> {
        let (x, y) = (self.at(a)?, self.at(b)?);
        y.checked_sub(x)
    }
    /// Copy the upstream stamps (and source) of `up` into `self`, keeping `self.seq`.
    pub fn inherit(&mut self, up: &Header) {
        self.source_seq = up.source_seq;
        for (d, s) in self.stamps_ns.iter_mut().zip(up.stamps_ns) {
            if *d == 0 {
                *d = s;
            }
        }
    }
}

/// One marker observation from a camera: position in the camera frame.
#[repr(C)]
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Default,
    ZeroCopySend,
    IntoBytes,
    FromBytes,
    Immutable,
    KnownLayout,
)]
#[type_name("hrc::MarkerObservation/v2")]
pub struct MarkerObservation {
    /// Header; `Stage::Capture` is the exposure time.
    pub header: Header,
    /// Marker position in the camera frame (m).
    pub position_cam: [f64; 3],
    /// Marker id.
    pub marker_id: u32,
    /// The camera that saw it (0: the cell's first; its index among the tracker's cameras).
    pub camera: u32,
}

/// Track status codes of [`ObstacleEstimate::status`].
pub mod track_status {
    /// No hand seen yet.
    pub const NO_TRACK: u32 = 0;
    /// Tracked and updated recently.
    pub const VALID: u32 = 1;
    /// Not seen for a while, predicted.
    pub const COASTING: u32 = 2;
    /// Not seen for too long.
    pub const LOST: u32 = 3;
}

/// Most predictions an estimate carries.
pub const MAX_PREDICTIONS: usize = 8;

/// Most capsules of the person an estimate carries.
pub const MAX_BODY_CAPSULES: usize = 12;

/// One capsule of the person (`docs/design.md` §11): the segment `a`–`b` with a radius, the
/// body part it encloses and its velocity.
#[repr(C)]
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Default,
    ZeroCopySend,
    IntoBytes,
    FromBytes,
    Immutable,
    KnownLayout,
)]
#[type_name("hrc::BodyCapsule/v1")]
pub struct BodyCapsule {
    /// One end (m, base frame).
    pub a: [f64; 3],
    /// The other end (m).
    pub b: [f64; 3],
    /// Velocity of its points (m/s).
    pub velocity: [f64; 3],
    /// Radius (m).
    pub radius: f64,
    /// Body part code (`body::Part`: 0 right hand, 1 right forearm, 2 right upper arm, 3 left
    /// hand, 4 left forearm, 5 left upper arm, 6 torso, 7 head).
    pub part: u32,
    /// Reserved (0).
    pub reserved: u32,
}

/// One body point's track in an estimate (`docs/design.md` §11): the marker worn there and its
/// filter's estimate, at the estimate's time and its horizons.
#[repr(C)]
#[derive(
    Debug, Clone, Copy, PartialEq, ZeroCopySend, IntoBytes, FromBytes, Immutable, KnownLayout,
)]
#[type_name("hrc::BodyPoint/v2")]
pub struct BodyPoint {
    /// Mean (m, base frame).
    pub mean: [f64; 3],
    /// Covariance, row-major (m²).
    pub cov: [f64; 9],
    /// Velocity (m/s).
    pub velocity: [f64; 3],
    /// Seconds since its marker's newest accepted observation (infinite without a track).
    pub age_s: f64,
    /// Predicted means at the estimate's horizons.
    pub pred_mean: [[f64; 3]; MAX_PREDICTIONS],
    /// Predicted covariances, row-major.
    pub pred_cov: [[f64; 9]; MAX_PREDICTIONS],
    /// One of [`track_status`].
    pub status: u32,
    /// The marker's id, or [`BodyPoint::NO_MARKER`].
    pub marker_id: u32,
    /// The cameras (bit k: camera k) whose frames of this marker were accepted within the
    /// tracker's `valid_age_s`.
    pub cameras: u32,
    /// Reserved (0).
    pub reserved: u32,
}

impl BodyPoint {
    /// `marker_id` of a point no marker is worn on.
    pub const NO_MARKER: u32 = u32::MAX;
}

impl Default for BodyPoint {
    /// No marker, no track.
    fn default() -> Self {
        Self {
            mean: [0.0; 3],
            cov: [0.0; 9],
            velocity: [0.0; 3],
            age_s: f64::INFINITY,
            pred_mean: [[0.0; 3]; MAX_PREDICTIONS],
            pred_cov: [[0.0; 9]; MAX_PREDICTIONS],
            status: track_status::NO_TRACK,
            marker_id: Self::NO_MARKER,
            cameras: 0,
            reserved: 0,
        }
    }
}

/// The person's estimate in the robot base frame (`docs/design.md` §4, §11): the tracked hand
/// with multistep predictions, every marked body point, and the person's capsules (measured,
/// or inferred around what is seen).
#[repr(C)]
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Default,
    ZeroCopySend,
    IntoBytes,
    FromBytes,
    Immutable,
    KnownLayout,
)]
#[type_name("hrc::ObstacleEstimate/v4")]
pub struct ObstacleEstimate {
    /// Header (inherits the observation's stamps when an observation caused it).
    pub header: Header,
    /// Estimate time (s, monotonic clock).
    pub time_s: f64,
    /// Seconds since the last accepted observation.
    pub age_s: f64,
    /// Mean (m).
    pub mean: [f64; 3],
    /// Covariance, row-major (m²).
    pub cov: [f64; 9],
    /// Velocity (m/s).
    pub velocity: [f64; 3],
    /// Prediction horizons (s).
    pub horizon_s: [f64; MAX_PREDICTIONS],
    /// Predicted means.
    pub pred_mean: [[f64; 3]; MAX_PREDICTIONS],
    /// Predicted covariances, row-major.
    pub pred_cov: [[f64; 9]; MAX_PREDICTIONS],
    /// Number of valid predictions.
    pub n_predictions: u32,
    /// One of [`track_status`].
    pub status: u32,
    /// Number of valid capsules in `capsules`.
    pub n_capsules: u32,
    /// The cameras (bit k: camera k) whose frames of the hand were accepted within the
    /// tracker's `valid_age_s`.
    pub cameras: u32,
    /// The person's capsules (count `n_capsules`; none when perception has no operator model
    /// or no track).
    pub capsules: [BodyCapsule; MAX_BODY_CAPSULES],
    /// The body points, indexed as `body::Point` (pelvis, neck, head, right shoulder, elbow,
    /// wrist, left shoulder, elbow, wrist); the predictions share `horizon_s` and
    /// `n_predictions`.
    pub points: [BodyPoint; BODY_POINTS],
}

impl ObstacleEstimate {
    /// Whether it places a hand: tracked, or coasting on its last observations (what the
    /// bridge guards against and the views draw).
    pub fn tracks_hand(&self) -> bool {
        matches!(self.status, track_status::VALID | track_status::COASTING)
    }

    /// Whether it places any of the person: the hand, or capsules of the body (built only
    /// from tracked points).
    pub fn tracks_person(&self) -> bool {
        self.tracks_hand() || self.n_capsules > 0
    }
}

/// Most control points a setpoint reports.
pub const MAX_CONTROL_POINTS: usize = 64;
/// Most HMM transition probabilities a setpoint reports.
pub const MAX_TRANSITIONS: usize = 64;

/// The planner's output: the Cartesian setpoint and its diagnostics (`docs/design.md` §3.5).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("hrc::Setpoint/v1")]
pub struct Setpoint {
    /// Header (inherits the estimate's stamps).
    pub header: Header,
    /// Position (m).
    pub position: [f64; 3],
    /// Velocity (m/s).
    pub velocity: [f64; 3],
    /// Acceleration (m/s²).
    pub acceleration: [f64; 3],
    /// Speed scale alpha.
    pub alpha: f64,
    /// The HMM's raw estimate alpha_hat.
    pub alpha_hat: f64,
    /// Path parameter s.
    pub s: f64,
    /// Progress along the pass (0..1).
    pub progress: f64,
    /// Transition probabilities of the states (count `n_states`).
    pub transitions: [f64; MAX_TRANSITIONS],
    /// Control-point displacements from nominal (m, count `n_control`).
    pub displacements: [[f64; 3]; MAX_CONTROL_POINTS],
    /// Planner step compute time (ns).
    pub compute_ns: u64,
    /// HMM state.
    pub state: u32,
    /// Number of HMM states.
    pub n_states: u32,
    /// Number of control points.
    pub n_control: u32,
    /// Pass number.
    pub pass: u32,
    /// 1 when every pass is done.
    pub done: u32,
    /// 1 when the planner runs cautious (obstacle stream stale).
    pub cautious: u32,
}

impl Default for Setpoint {
    fn default() -> Self {
        Self {
            header: Header::new(0),
            position: [0.0; 3],
            velocity: [0.0; 3],
            acceleration: [0.0; 3],
            alpha: 0.0,
            alpha_hat: 0.0,
            s: 0.0,
            progress: 0.0,
            transitions: [0.0; MAX_TRANSITIONS],
            displacements: [[0.0; 3]; MAX_CONTROL_POINTS],
            compute_ns: 0,
            state: 0,
            n_states: 0,
            n_control: 0,
            pass: 0,
            done: 0,
            cautious: 0,
        }
    }
}

/// Flags of [`RobotCommand::flags`].
pub mod command_flags {
    /// Clear a robot error before executing (after a reflex).
    pub const RECOVER: u32 = 1;
}

/// One 1 kHz command from the bridge to a robot (the simulated cell's Panda).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("hrc::RobotCommand/v1")]
pub struct RobotCommand {
    /// Header (inherits the setpoint's stamps).
    pub header: Header,
    /// `O_T_EE_c`, column-major 4×4.
    pub o_t_ee: [f64; 16],
    /// Bridge cycle counter.
    pub cycle: u64,
    /// [`command_flags`].
    pub flags: u32,
    /// Reserved (0).
    pub reserved: u32,
}

/// Bridge modes of [`RobotState::mode`].
pub mod bridge_mode {
    /// Following the planner.
    pub const TRACKING: u32 = 0;
    /// Setpoints stale: controlled stop.
    pub const STALE_SETPOINT: u32 = 1;
    /// Obstacle stream stale: controlled stop.
    pub const STALE_OBSTACLE: u32 = 2;
    /// Inside the protective separation: controlled stop.
    pub const PROTECTIVE_STOP: u32 = 3;
    /// The safety shield refused the command: on its last verified braking trajectory.
    pub const SHIELD_BRAKE: u32 = 4;
}

/// The measured robot state: from a robot to the bridge (feedback) and from the bridge to
/// everyone (with the bridge's cycle timing).
#[repr(C)]
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Default,
    ZeroCopySend,
    IntoBytes,
    FromBytes,
    Immutable,
    KnownLayout,
)]
#[type_name("hrc::RobotState/v1")]
pub struct RobotState {
    /// Header (the bridge's state inherits the command's stamps).
    pub header: Header,
    /// Measured flange pose, column-major 4×4.
    pub o_t_ee: [f64; 16],
    /// Joint positions (rad).
    pub q: [f64; 7],
    /// Commanded Cartesian velocity (m/s) of this cycle.
    pub command_velocity: [f64; 3],
    /// Commanded Cartesian acceleration (m/s²) of this cycle.
    pub command_acceleration: [f64; 3],
    /// When this cycle should have started (ns, monotonic).
    pub deadline_ns: u64,
    /// Robot-side cycle counter.
    pub cycle: u64,
    /// Robot errors so far (reflexes), and cycles whose command broke a Panda limit.
    pub robot_errors: u64,
    /// Bridge cycles whose work overran the period.
    pub overruns: u64,
    /// The bridge's speed scale (its separation monitor; 1 without it).
    pub speed_scale: f64,
    /// One of [`bridge_mode`].
    pub mode: u32,
    /// 1 while the robot is in an error state.
    pub error: u32,
}

/// Body points of the simulated person in [`GroundTruth::body`].
pub const BODY_POINTS: usize = 9;

/// Ground truth of the simulated cell (simulation only).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("hrc::GroundTruth/v3")]
pub struct GroundTruth {
    /// Header.
    pub header: Header,
    /// Scenario time (s) since the cell started the scenario.
    pub scenario_time_s: f64,
    /// True hand (marker) position in the base frame (m).
    pub hand: [f64; 3],
    /// Simulated flange position (m).
    pub ee: [f64; 3],
    /// Simulated joint positions (rad): where the whole arm is.
    pub q: [f64; 7],
    /// 1 when a hand is in the cell.
    pub hand_present: u32,
    /// 1 once the scenario's hand motion has ended.
    pub hand_done: u32,
    /// 1 once every pass is done and the robot settled on the goal.
    pub finished: u32,
    /// 1 when `body` holds the person (with the hand).
    pub body_present: u32,
    /// The simulated person's body points (m; `body::Point` order: pelvis, neck, head, right
    /// shoulder, elbow, wrist, left shoulder, elbow, wrist).
    pub body: [[f64; 3]; BODY_POINTS],
    /// The person's hands' length, wrist to fingertips (m).
    pub hand_length_m: f64,
}

/// Bytes of a log line's text ([`LogLine::text`]); longer lines are cut at a character boundary.
pub const LOG_TEXT: usize = 480;
/// Bytes of a log line's process name and of its source ([`LogLine::process`], [`LogLine::target`]).
pub const LOG_NAME: usize = 48;

/// Log levels of [`LogLine::level`] (foxglove.Log's numbering).
pub mod log_level {
    /// Debug and trace.
    pub const DEBUG: u8 = 1;
    /// Info.
    pub const INFO: u8 = 2;
    /// Warning.
    pub const WARNING: u8 = 3;
    /// Error.
    pub const ERROR: u8 = 4;
}

/// One line of a process's log, for the recorder (which writes it as `foxglove.Log`).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("hrc::LogLine/v1")]
pub struct LogLine {
    /// Header (`seq` per process; no stage stamps).
    pub header: Header,
    /// When it was logged: wall clock, ns since the Unix epoch.
    pub wall_ns: u64,
    /// When it was logged: `CLOCK_MONOTONIC` (ns), the stage stamps' clock.
    pub mono_ns: u64,
    /// One of [`log_level`].
    pub level: u8,
    /// Valid bytes of `process`, `target`, `text`.
    pub process_len: u8,
    /// Valid bytes of `target`.
    pub target_len: u8,
    /// Reserved (0).
    pub reserved: u8,
    /// Valid bytes of `text`.
    pub text_len: u32,
    /// The process that logged it (`planner`, `robot_bridge`, …), UTF-8.
    pub process: [u8; LOG_NAME],
    /// Where in the code (the tracing target, e.g. `nodes::planner`), UTF-8.
    pub target: [u8; LOG_NAME],
    /// The message and its fields, UTF-8.
    pub text: [u8; LOG_TEXT],
}

impl Default for LogLine {
    fn default() -> Self {
        Self {
            header: Header::new(0),
            wall_ns: 0,
            mono_ns: 0,
            level: log_level::INFO,
            process_len: 0,
            target_len: 0,
            reserved: 0,
            text_len: 0,
            process: [0; LOG_NAME],
            target: [0; LOG_NAME],
            text: [0; LOG_TEXT],
        }
    }
}

/// Copy as much of `s` as fits into `buf` without splitting a character; the bytes copied.
fn put_str(buf: &mut [u8], s: &str) -> usize {
    let mut n = s.len().min(buf.len());
    while !s.is_char_boundary(n) {
        n -= 1;
    }
    buf[..n].copy_from_slice(&s.as_bytes()[..n]);
    n
}

fn get_str(buf: &[u8], n: usize) -> &str {
    let b = &buf[..n.min(buf.len())];
    std::str::from_utf8(b).unwrap_or_else(|e| {
        // Only a corrupted sample: keep the valid prefix.
        std::str::from_utf8(&b[..e.valid_up_to()]).unwrap_or_default()
    })
}

impl LogLine {
    /// A line of `process` from `target` at `level` (cut to the buffers' sizes).
    pub fn new(process: &str, target: &str, level: u8, text: &str) -> Self {
        let mut l = Self {
            level,
            ..Self::default()
        };
        l.process_len = put_str(&mut l.process, process) as u8;
        l.target_len = put_str(&mut l.target, target) as u8;
        l.text_len = put_str(&mut l.text, text) as u32;
        l
    }
    /// The process name.
    pub fn process(&self) -> &str {
        get_str(&self.process, self.process_len as usize)
    }
    /// The source.
    pub fn target(&self) -> &str {
        get_str(&self.target, self.target_len as usize)
    }
    /// The text.
    pub fn text(&self) -> &str {
        get_str(&self.text, self.text_len as usize)
    }
}

#[cfg(test)]
mod log_tests {
    use super::*;

    #[test]
    fn a_log_line_keeps_its_text_and_cuts_long_text_at_a_character() {
        let l = LogLine::new("planner", "nodes::planner", log_level::WARNING, "stale ✓");
        assert_eq!(
            (l.process(), l.target(), l.text()),
            ("planner", "nodes::planner", "stale ✓")
        );
        let long = "é".repeat(LOG_TEXT); // 2 bytes each
        let l = LogLine::new("p", "t", log_level::INFO, &long);
        assert_eq!(l.text().len(), LOG_TEXT);
        let odd = format!("x{long}");
        let l = LogLine::new("p", "t", log_level::INFO, &odd);
        assert_eq!(l.text().len(), LOG_TEXT - 1, "never half a character");
        assert!(l.text().starts_with("xé"));
    }
}
