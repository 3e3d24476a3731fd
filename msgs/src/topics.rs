//! The topics of the pipeline. A service's name is `<prefix>/<topic>`; its wake-up event (for
//! topics whose readers are event driven) is `<prefix>/<topic>/event`. One prefix per deployment
//! or test keeps them apart.

use std::marker::PhantomData;

use crate::{
    GroundTruth, LogLine, MarkerObservation, ObstacleEstimate, RobotCommand, RobotState, Setpoint,
};

/// A topic: its name, its payload type, and whether publishing wakes the readers.
#[derive(Debug)]
pub struct Topic<T> {
    /// Name under the prefix.
    pub name: &'static str,
    /// Whether every sample is followed by an event notification (event-driven readers).
    pub notify: bool,
    /// Most publishers at once ([`crate::ipc::MAX_PUBLISHERS`] unless said otherwise).
    pub max_publishers: usize,
    _t: PhantomData<fn() -> T>,
}

impl<T> Clone for Topic<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for Topic<T> {}

impl<T> Topic<T> {
    /// A topic named `name` (under the prefix); `notify` wakes event-driven readers.
    pub const fn new(name: &'static str, notify: bool) -> Self {
        Self {
            name,
            notify,
            max_publishers: crate::ipc::MAX_PUBLISHERS,
            _t: PhantomData,
        }
    }
    /// The same topic with room for `n` publishers at once.
    pub const fn with_publishers(mut self, n: usize) -> Self {
        self.max_publishers = n;
        self
    }
    /// The service name under `prefix`.
    pub fn service(&self, prefix: &str) -> String {
        format!("{prefix}/{}", self.name)
    }
}

/// Most cameras of a cell (camera 0 and up to seven more).
pub const MAX_CAMERAS: usize = 8;

/// Camera k → perception (event driven): each camera publishes on its own topic,
/// `camera/markers` for camera 0 (the cell's `[camera]`), `camera/<k>/markers` for the others.
pub const CAMERA_MARKERS: [Topic<MarkerObservation>; MAX_CAMERAS] = [
    Topic::new("camera/markers", true),
    Topic::new("camera/1/markers", true),
    Topic::new("camera/2/markers", true),
    Topic::new("camera/3/markers", true),
    Topic::new("camera/4/markers", true),
    Topic::new("camera/5/markers", true),
    Topic::new("camera/6/markers", true),
    Topic::new("camera/7/markers", true),
];
/// Camera 0 → perception (event driven).
pub const MARKERS: Topic<MarkerObservation> = CAMERA_MARKERS[0];

/// Camera `k`'s marker topic (`None` beyond [`MAX_CAMERAS`]).
pub fn markers(k: usize) -> Option<Topic<MarkerObservation>> {
    CAMERA_MARKERS.get(k).copied()
}
/// Perception → planner, bridge (event driven).
pub const OBSTACLE: Topic<ObstacleEstimate> = Topic::new("perception/obstacle", true);
/// Planner → bridge (the bridge reads it in its 1 kHz loop).
pub const SETPOINT: Topic<Setpoint> = Topic::new("planner/setpoint", false);
/// Bridge → robot (the simulated cell wakes on it).
pub const COMMAND: Topic<RobotCommand> = Topic::new("robot/command", true);
/// Robot → bridge: the state measured after a command.
pub const FEEDBACK: Topic<RobotState> = Topic::new("robot/feedback", false);
/// Bridge → everyone: the measured state and the bridge's cycle timing.
pub const STATE: Topic<RobotState> = Topic::new("robot/state", false);
/// Simulated cell → recorder: ground truth.
pub const GROUND_TRUTH: Topic<GroundTruth> = Topic::new("sim/ground_truth", false);

/// Every process → recorder: log lines (the recorder writes them as `foxglove.Log`).
/// Every process publishes (with a restarted one's successor and the tools): room for 16.
pub const LOG: Topic<LogLine> = Topic::new("log", false).with_publishers(16);

/// Every data topic's name (for tools that check a recording; the log is not among them).
pub const ALL: [&str; 7] = [
    MARKERS.name,
    OBSTACLE.name,
    SETPOINT.name,
    COMMAND.name,
    FEEDBACK.name,
    STATE.name,
    GROUND_TRUTH.name,
];

/// The default prefix of a deployment.
pub const DEFAULT_PREFIX: &str = "hrc";
