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

/// Camera → perception (event driven).
pub const MARKERS: Topic<MarkerObservation> = Topic::new("camera/markers", true);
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
