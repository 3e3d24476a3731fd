//! The hand tracker: marker observations in the camera frame → robot base frame → Kalman filter
//! (CV or CA) with an innovation gate → obstacle estimate `N(mu, Sigma)` at the query time plus
//! multistep predictions at configured horizons (`docs/design.md` §4).
//!
//! * Timestamps are **capture** times. The estimate at a query time `now` is the filter
//!   predicted from its last capture time to `now` (this compensates the camera latency), and
//!   each prediction is `h` seconds further.
//! * A late frame (captured before the newest processed one) is handled exactly: the filter is
//!   rewound to the snapshot before it, and it and the later frames are applied again in
//!   capture order. A frame older than the history is refused as stale.
//! * Outliers are gated: NIS `νᵀ S⁻¹ ν` above `gate_chi2` is rejected and counted. After
//!   `reinit_after_rejections` rejections in a row the track restarts from the two newest
//!   frames (two-point initialisation: position and velocity), because the hand moved faster
//!   than the model expected or while it was occluded.
//! * Dropouts: the filter keeps predicting with growing covariance. Status is `valid` while the
//!   newest accepted frame is at most `valid_age_s` old, `coasting` until `coast_s`, then
//!   `lost`. A lost track still carries its last estimate: consumers must stay cautious.
//! * Non-finite observations, capture times after `now`, and a `now` that goes backwards are
//!   refused and counted; nothing propagates.

use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::kalman::{Innovation, Kf};

/// Most prediction horizons.
pub const MAX_HORIZONS: usize = 8;

/// Motion model of the hand.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum MotionModel {
    /// Constant velocity, white-noise acceleration.
    #[default]
    ConstantVelocity,
    /// Constant acceleration, white-noise jerk.
    ConstantAcceleration,
}

impl MotionModel {
    /// Default process noise PSD, chosen by the 200 ms prediction error on minimum-jerk reaching
    /// motions (`perception/tests/tracker.rs`): 2 m²/s³ of acceleration for CV, 30 m²/s⁵ of jerk
    /// for CA.
    pub fn default_process_psd(self) -> f64 {
        match self {
            MotionModel::ConstantVelocity => 2.0,
            MotionModel::ConstantAcceleration => 30.0,
        }
    }
}

/// Camera pose in the robot base frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Extrinsics {
    /// Camera origin in the base frame (m).
    pub translation_m: [f64; 3],
    /// Camera orientation in the base frame, as roll, pitch, yaw (rad, extrinsic x-y-z).
    pub rpy_rad: [f64; 3],
}

impl Extrinsics {
    /// The transform base ← camera.
    pub fn isometry(&self) -> Isometry3<f64> {
        let [x, y, z] = self.translation_m;
        let [r, p, yaw] = self.rpy_rad;
        Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_euler_angles(r, p, yaw),
        )
    }
}

impl Default for Extrinsics {
    /// A camera on the operator's working side (their right, +y at the default station), 1.6 m
    /// to the side of the robot's base and 1.2 m up, 0.9 m along x, looking across and down at
    /// (0.55, 0, 0.25) m: neither the person's trunk nor the robot's base stands between it and
    /// the right hand in most of the bench, where a camera behind the operator (looking at
    /// the robot over their shoulder) loses the hand behind their head and trunk
    /// (`docs/results.md`). Optical axis (z) along (−0.35, −1.6, −0.95)/|·|, image x along
    /// the base x axis (tilted).
    fn default() -> Self {
        Self {
            translation_m: [0.9, 1.6, 1.2],
            rpy_rad: [2.099008222013866, 0.09451461383143107, -0.16034440221444415],
        }
    }
}

/// Tracker parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackerConfig {
    /// Motion model.
    pub model: MotionModel,
    /// Process noise PSD: acceleration (m²/s³) for CV, jerk (m²/s⁵) for CA; absent: the
    /// model's default ([`MotionModel::default_process_psd`]).
    pub process_psd: Option<f64>,
    /// Measurement standard deviation along the camera's x, y, z (depth) axes (m).
    pub measurement_sigma_m: [f64; 3],
    /// NIS gate (chi-square, 3 dof; 16.27 is the 99.9 % point).
    pub gate_chi2: f64,
    /// Rejections in a row that restart the track.
    pub reinit_after_rejections: u32,
    /// Velocity standard deviation of a new track (m/s).
    pub init_velocity_sigma: f64,
    /// Acceleration standard deviation of a new track (m/s², CA only).
    pub init_acceleration_sigma: f64,
    /// Prediction horizons beyond the query time (s), at most 8.
    pub horizons_s: Vec<f64>,
    /// Age up to which the track is valid (s).
    pub valid_age_s: f64,
    /// Age after which the track is lost (s).
    pub coast_s: f64,
    /// Frames kept to re-apply after a late one.
    pub history: usize,
    /// Camera pose in the base frame (camera 0's).
    pub extrinsics: Extrinsics,
    /// The cameras besides camera 0 (cameras 1, 2, …; at most [`MAX_CAMERAS`] in all), each
    /// with its own pose and measurement noise; an observation names its camera.
    pub cameras: Vec<CameraModel>,
}

/// Most cameras a tracker fuses.
pub const MAX_CAMERAS: usize = 8;

/// A camera as the tracker sees it: its pose and its measurement noise.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraModel {
    /// Camera pose in the base frame.
    pub extrinsics: Extrinsics,
    /// Measurement standard deviation along the camera's x, y, z (depth) axes (m).
    pub measurement_sigma_m: [f64; 3],
}

impl CameraModel {
    /// Its pose and its measurement covariance in the base frame (the camera-frame noise
    /// rotated: depth noise lies along the camera's line of sight).
    fn view(&self) -> (Isometry3<f64>, Matrix3<f64>) {
        let to_base = self.extrinsics.isometry();
        let rot = to_base.rotation.to_rotation_matrix();
        let [sx, sy, sz] = self.measurement_sigma_m;
        let r_cam = Matrix3::from_diagonal(&Vector3::new(sx * sx, sy * sy, sz * sz));
        (to_base, rot.matrix() * r_cam * rot.matrix().transpose())
    }
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            model: MotionModel::ConstantVelocity,
            process_psd: None,
            measurement_sigma_m: [0.003, 0.003, 0.006],
            gate_chi2: 16.27,
            reinit_after_rejections: 3,
            init_velocity_sigma: 1.0,
            init_acceleration_sigma: 5.0,
            horizons_s: vec![0.05, 0.1, 0.2, 0.3],
            valid_age_s: 0.15,
            coast_s: 0.5,
            history: 16,
            extrinsics: Extrinsics::default(),
            cameras: Vec::new(),
        }
    }
}

/// Bad tracker configuration.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid tracker field `{field}`: {reason}")]
pub struct ConfigError {
    /// Field name.
    pub field: &'static str,
    /// What is wrong.
    pub reason: String,
}

impl TrackerConfig {
    /// The process noise PSD in force.
    pub fn q(&self) -> f64 {
        self.process_psd.unwrap_or(self.model.default_process_psd())
    }

    /// Check every field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |field, reason: &str| {
            Err(ConfigError {
                field,
                reason: reason.into(),
            })
        };
        let pos = |v: f64| v.is_finite() && v > 0.0;
        if !pos(self.q()) {
            return bad("process_psd", "must be > 0");
        }
        if !self.measurement_sigma_m.iter().all(|&v| pos(v)) {
            return bad("measurement_sigma_m", "must be three numbers > 0");
        }
        if !pos(self.gate_chi2) {
            return bad("gate_chi2", "must be > 0");
        }
        if self.reinit_after_rejections == 0 {
            return bad("reinit_after_rejections", "must be >= 1");
        }
        if !pos(self.init_velocity_sigma) || !pos(self.init_acceleration_sigma) {
            return bad("init_velocity_sigma", "initial deviations must be > 0");
        }
        if self.horizons_s.len() > MAX_HORIZONS {
            return bad("horizons_s", "at most 8 horizons");
        }
        if !self.horizons_s.iter().all(|&h| h.is_finite() && h >= 0.0) {
            return bad("horizons_s", "horizons must be finite and >= 0");
        }
        if !pos(self.valid_age_s) {
            return bad("valid_age_s", "must be > 0");
        }
        if !(self.coast_s.is_finite() && self.coast_s >= self.valid_age_s) {
            return bad("coast_s", "must be >= valid_age_s");
        }
        if self.history == 0 {
            return bad("history", "must be >= 1");
        }
        let finite = |e: &Extrinsics| {
            e.translation_m
                .iter()
                .chain(&e.rpy_rad)
                .all(|v| v.is_finite())
        };
        if !finite(&self.extrinsics) {
            return bad("extrinsics", "must be finite");
        }
        if self.cameras.len() + 1 > MAX_CAMERAS {
            return bad("cameras", "at most 7 cameras besides camera 0");
        }
        for (k, c) in self.cameras.iter().enumerate() {
            if !finite(&c.extrinsics) {
                return Err(ConfigError {
                    field: "cameras",
                    reason: format!("cameras[{k}].extrinsics must be finite"),
                });
            }
            if !c.measurement_sigma_m.iter().all(|&v| pos(v)) {
                return Err(ConfigError {
                    field: "cameras",
                    reason: format!("cameras[{k}].measurement_sigma_m must be three numbers > 0"),
                });
            }
        }
        Ok(())
    }

    /// Every camera, camera 0 first.
    pub fn camera_models(&self) -> impl Iterator<Item = CameraModel> + '_ {
        std::iter::once(CameraModel {
            extrinsics: self.extrinsics,
            measurement_sigma_m: self.measurement_sigma_m,
        })
        .chain(self.cameras.iter().copied())
    }
}

/// A marker observation in the camera frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerObservation {
    /// When the frame was exposed (s, the pipeline's monotonic clock; every camera's).
    pub capture_time: f64,
    /// Marker position in the camera frame (m).
    pub position_cam: Vector3<f64>,
    /// The camera that saw it (0: the configuration's `extrinsics`; k: `cameras[k - 1]`).
    pub camera: usize,
}

/// Track status.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TrackStatus {
    /// No hand seen yet.
    NoTrack,
    /// Recently updated.
    Valid,
    /// No frame for a while; predicting with growing covariance.
    Coasting,
    /// No frame for longer than the coast time.
    Lost,
}

/// A predicted obstacle position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prediction {
    /// Horizon beyond the estimate's time (s).
    pub horizon_s: f64,
    /// Mean (m, base frame).
    pub mean: Vector3<f64>,
    /// Covariance (m²).
    pub cov: Matrix3<f64>,
}

impl Prediction {
    /// An unused slot.
    pub const NONE: Self = Self {
        horizon_s: 0.0,
        mean: Vector3::new(0.0, 0.0, 0.0),
        cov: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };
}

/// The obstacle estimate handed to the planner.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObstacleEstimate {
    /// Track status.
    pub status: TrackStatus,
    /// Time the estimate refers to (s).
    pub time: f64,
    /// Time since the capture of the newest accepted frame (s); infinite without a track.
    pub age_s: f64,
    /// Mean (m, base frame).
    pub mean: Vector3<f64>,
    /// Covariance (m²).
    pub cov: Matrix3<f64>,
    /// Velocity estimate (m/s).
    pub velocity: Vector3<f64>,
    /// Predictions; the first `n_predictions` are valid.
    pub predictions: [Prediction; MAX_HORIZONS],
    /// Number of predictions.
    pub n_predictions: usize,
    /// The person's capsules (empty without an operator model or a track; `docs/design.md`
    /// §11; set by [`crate::PersonTracker`]).
    pub body: body::Body,
    /// Every body point's track, indexed by [`body::Point`] (no marker: `marker_id` `None`,
    /// no track; set by [`crate::PersonTracker`]).
    pub points: [PointTrack; body::POINTS],
    /// The cameras (bit k: camera k) whose frames of this track were accepted within
    /// `valid_age_s`.
    pub cameras: u8,
}

/// One body point's track in an estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointTrack {
    /// The marker worn there (`None`: no marker on this point).
    pub marker_id: Option<u32>,
    /// Track status.
    pub status: TrackStatus,
    /// Time since the newest accepted frame of this marker (s); infinite without a track.
    pub age_s: f64,
    /// Mean (m, base frame).
    pub mean: Vector3<f64>,
    /// Covariance (m²).
    pub cov: Matrix3<f64>,
    /// Velocity (m/s).
    pub velocity: Vector3<f64>,
    /// Predictions (the estimate's horizons); the first `n_predictions` are valid.
    pub predictions: [Prediction; MAX_HORIZONS],
    /// Number of predictions.
    pub n_predictions: usize,
    /// The cameras (bit k: camera k) that saw it within `valid_age_s`.
    pub cameras: u8,
}

impl PointTrack {
    /// No marker, no track.
    pub const NONE: Self = Self {
        marker_id: None,
        status: TrackStatus::NoTrack,
        age_s: f64::INFINITY,
        mean: Vector3::new(0.0, 0.0, 0.0),
        cov: Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        velocity: Vector3::new(0.0, 0.0, 0.0),
        predictions: [Prediction::NONE; MAX_HORIZONS],
        n_predictions: 0,
        cameras: 0,
    };

    /// The track of a single filter's estimate (no marker id).
    pub fn of(e: &ObstacleEstimate) -> Self {
        Self {
            marker_id: None,
            status: e.status,
            age_s: e.age_s,
            mean: e.mean,
            cov: e.cov,
            velocity: e.velocity,
            predictions: e.predictions,
            n_predictions: e.n_predictions,
            cameras: e.cameras,
        }
    }

    /// Whether it places the point: tracked, or coasting on its last frames.
    pub fn tracked(&self) -> bool {
        matches!(self.status, TrackStatus::Valid | TrackStatus::Coasting)
    }
}

impl ObstacleEstimate {
    /// The valid predictions.
    pub fn predictions(&self) -> &[Prediction] {
        &self.predictions[..self.n_predictions]
    }
}

/// What happened to an observation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outcome {
    /// Started a new track.
    Initialised,
    /// Accepted by the gate.
    Accepted(Innovation),
    /// Rejected by the gate (an outlier).
    Outlier(Innovation),
    /// Arrived late and was applied in capture order.
    LateApplied,
}

/// Refused input.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum InputError {
    /// NaN or infinity in the observation.
    #[error("observation is not finite")]
    NonFinite,
    /// Capture time after the query time.
    #[error("capture time {capture} is after now = {now}")]
    FromTheFuture {
        /// Capture time.
        capture: f64,
        /// Query time.
        now: f64,
    },
    /// Captured before everything still in the history.
    #[error("capture time {capture} is older than the history")]
    Stale {
        /// Capture time.
        capture: f64,
    },
    /// A camera the configuration does not have.
    #[error("camera {camera} is not configured")]
    UnknownCamera {
        /// Its index.
        camera: usize,
    },
    /// A marker the cell's map does not have.
    #[error("marker {id} is not in the cell's [[markers]]")]
    UnknownMarker {
        /// Its id.
        id: u32,
    },
    /// The query clock went backwards.
    #[error("now = {now} is before the previous query time {previous}")]
    ClockBackwards {
        /// This query time.
        now: f64,
        /// The last one.
        previous: f64,
    },
}

/// Counters of what the tracker did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counters {
    /// Frames accepted (including the ones starting a track and late ones).
    pub accepted: u64,
    /// Frames rejected by the gate.
    pub outliers: u64,
    /// Track restarts.
    pub initialised: u64,
    /// Late frames applied in order.
    pub late: u64,
    /// Refused: not finite.
    pub non_finite: u64,
    /// Refused: from the future.
    pub future: u64,
    /// Refused: older than the history.
    pub stale: u64,
    /// Refused: clock went backwards.
    pub clock_backwards: u64,
    /// Refused: a marker id the cell's map does not have.
    pub unknown_marker: u64,
    /// Refused: a camera the configuration does not have.
    pub unknown_camera: u64,
}

// Inline on purpose: a box would put a heap allocation on every track restart and rewind.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
enum Filter {
    Cv(Kf<6>),
    Ca(Kf<9>),
}

macro_rules! each {
    ($f:expr, $k:ident => $e:expr) => {
        match $f {
            Filter::Cv($k) => $e,
            Filter::Ca($k) => $e,
        }
    };
}

impl Filter {
    fn t(&self) -> f64 {
        each!(self, k => k.t)
    }
}

#[derive(Debug, Clone, Copy)]
struct Entry {
    t: f64,
    z: Vector3<f64>,
    /// Its camera's measurement covariance (base frame), for a replay.
    r: Matrix3<f64>,
    before: Filter,
}

/// The tracker.
#[derive(Debug, Clone)]
pub struct Tracker {
    cfg: TrackerConfig,
    /// Every camera's pose and base-frame measurement covariance, camera 0 first.
    views: [(Isometry3<f64>, Matrix3<f64>); MAX_CAMERAS],
    n_views: usize,
    /// The newest accepted capture time of each camera.
    last_by_camera: [f64; MAX_CAMERAS],
    filter: Option<Filter>,
    history: Vec<Entry>,
    last_accepted: f64,
    rejections: u32,
    last_rejected: Option<(f64, Vector3<f64>)>,
    last_now: f64,
    counters: Counters,
}

impl Tracker {
    /// A tracker with no track.
    pub fn new(cfg: TrackerConfig) -> Result<Self, ConfigError> {
        cfg.validate()?;
        let mut views = [(Isometry3::identity(), Matrix3::identity()); MAX_CAMERAS];
        let mut n_views = 0;
        for (slot, c) in views.iter_mut().zip(cfg.camera_models()) {
            *slot = c.view();
            n_views += 1;
        }
        Ok(Self {
            history: Vec::with_capacity(cfg.history),
            views,
            n_views,
            last_by_camera: [f64::NEG_INFINITY; MAX_CAMERAS],
            filter: None,
            last_accepted: f64::NEG_INFINITY,
            rejections: 0,
            last_rejected: None,
            last_now: f64::NEG_INFINITY,
            counters: Counters::default(),
            cfg,
        })
    }

    /// Configuration.
    pub fn config(&self) -> &TrackerConfig {
        &self.cfg
    }

    /// Counters.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// Camera 0's measurement covariance in the base frame.
    pub fn measurement_covariance(&self) -> &Matrix3<f64> {
        &self.views[0].1
    }

    /// Camera 0's camera-frame point to the base frame.
    pub fn to_base(&self, p_cam: &Vector3<f64>) -> Vector3<f64> {
        self.views[0].0.transform_point(&(*p_cam).into()).coords
    }

    fn check_now(&mut self, now: f64) -> Result<(), InputError> {
        if !now.is_finite() {
            self.counters.non_finite += 1;
            return Err(InputError::NonFinite);
        }
        if now < self.last_now {
            self.counters.clock_backwards += 1;
            return Err(InputError::ClockBackwards {
                now,
                previous: self.last_now,
            });
        }
        self.last_now = now;
        Ok(())
    }

    /// Start a track at `z` (measured with covariance `r`); from two frames when `previous` is
    /// given (and earlier).
    fn start(
        &mut self,
        t: f64,
        z: &Vector3<f64>,
        r: &Matrix3<f64>,
        previous: Option<(f64, Vector3<f64>)>,
    ) {
        let c = &self.cfg;
        self.filter =
            Some(match (c.model, previous.filter(|(t0, _)| *t0 < t)) {
                (MotionModel::ConstantVelocity, None) => {
                    Filter::Cv(Kf::init(t, z, r, c.init_velocity_sigma, 0.0))
                }
                (MotionModel::ConstantVelocity, Some((t0, z0))) => {
                    Filter::Cv(Kf::init_two_point(t0, &z0, t, z, r, 0.0))
                }
                (MotionModel::ConstantAcceleration, None) => Filter::Ca(Kf::init(
                    t,
                    z,
                    r,
                    c.init_velocity_sigma,
                    c.init_acceleration_sigma,
                )),
                (MotionModel::ConstantAcceleration, Some((t0, z0))) => Filter::Ca(
                    Kf::init_two_point(t0, &z0, t, z, r, c.init_acceleration_sigma),
                ),
            });
        self.last_rejected = None;
        self.history.clear();
        self.last_accepted = t;
        self.rejections = 0;
        self.counters.initialised += 1;
        self.counters.accepted += 1;
    }

    /// Predict and update `f` with `z` at `t`; gate unless `force`.
    fn apply(
        f: &mut Filter,
        t: f64,
        z: &Vector3<f64>,
        r: &Matrix3<f64>,
        q: f64,
        gate: f64,
        force: bool,
    ) -> Option<(bool, Innovation)> {
        each!(f, k => {
            let mut trial = *k;
            trial.predict_to(t, q);
            let inn = trial.innovation(z, r)?;
            if !force && inn.nis > gate {
                return Some((false, inn));
            }
            trial.update(z, r)?;
            *k = trial;
            Some((true, inn))
        })
    }

    /// Feed one observation; `now` is the current time (the observation's delivery).
    pub fn observe(&mut self, obs: &MarkerObservation, now: f64) -> Result<Outcome, InputError> {
        self.check_now(now)?;
        let t = obs.capture_time;
        if !(t.is_finite() && obs.position_cam.iter().all(|v| v.is_finite())) {
            self.counters.non_finite += 1;
            return Err(InputError::NonFinite);
        }
        if t > now {
            self.counters.future += 1;
            return Err(InputError::FromTheFuture { capture: t, now });
        }
        let cam = obs.camera;
        if cam >= self.n_views {
            self.counters.unknown_camera += 1;
            return Err(InputError::UnknownCamera { camera: cam });
        }
        let (to_base, r) = self.views[cam];
        let z = to_base.transform_point(&obs.position_cam.into()).coords;
        let lost = now - self.last_accepted > self.cfg.coast_s;
        let Some(filter) = self.filter.as_mut() else {
            self.start(t, &z, &r, None);
            self.seen(cam, t);
            return Ok(Outcome::Initialised);
        };
        let (q, gate) = (self.cfg.q(), self.cfg.gate_chi2);
        if lost && t > filter.t() {
            self.start(t, &z, &r, None);
            self.seen(cam, t);
            return Ok(Outcome::Initialised);
        }
        if t >= filter.t() {
            let before = *filter;
            match Self::apply(filter, t, &z, &r, q, gate, false) {
                Some((true, inn)) => {
                    if self.history.len() == self.cfg.history {
                        self.history.remove(0);
                    }
                    self.history.push(Entry { t, z, r, before });
                    self.last_accepted = self.last_accepted.max(t);
                    self.seen(cam, t);
                    self.rejections = 0;
                    self.counters.accepted += 1;
                    Ok(Outcome::Accepted(inn))
                }
                Some((false, inn)) => {
                    self.counters.outliers += 1;
                    self.rejections += 1;
                    if self.rejections >= self.cfg.reinit_after_rejections {
                        let previous = self.last_rejected;
                        self.start(t, &z, &r, previous);
                        self.seen(cam, t);
                        return Ok(Outcome::Initialised);
                    }
                    self.last_rejected = Some((t, z));
                    Ok(Outcome::Outlier(inn))
                }
                None => {
                    self.counters.non_finite += 1;
                    Err(InputError::NonFinite)
                }
            }
        } else {
            // Late: rewind to before the first frame captured after it, apply it, replay.
            let Some(k) = self.history.iter().position(|e| e.t > t) else {
                self.counters.stale += 1;
                return Err(InputError::Stale { capture: t });
            };
            if k == 0 && self.history[0].before.t() > t {
                self.counters.stale += 1;
                return Err(InputError::Stale { capture: t });
            }
            let mut f = self.history[k].before;
            let before = f;
            match Self::apply(&mut f, t, &z, &r, q, gate, false) {
                Some((true, _)) => {}
                Some((false, inn)) => {
                    self.counters.outliers += 1;
                    return Ok(Outcome::Outlier(inn));
                }
                None => {
                    self.counters.non_finite += 1;
                    return Err(InputError::NonFinite);
                }
            }
            if self.history.len() == self.cfg.history {
                // Make room: drop the oldest (k ≥ 1 here unless the history is one entry).
                if k == 0 {
                    self.counters.stale += 1;
                    return Err(InputError::Stale { capture: t });
                }
                self.history.remove(0);
            }
            let k = self
                .history
                .iter()
                .position(|e| e.t > t)
                .expect("still later frames");
            self.history.insert(k, Entry { t, z, r, before });
            for e in self.history[k + 1..].iter_mut() {
                e.before = f;
                Self::apply(&mut f, e.t, &e.z, &e.r, q, gate, true);
            }
            self.filter = Some(f);
            self.seen(cam, t);
            self.counters.accepted += 1;
            self.counters.late += 1;
            Ok(Outcome::LateApplied)
        }
    }

    /// Camera `cam`'s frame captured at `t` was accepted.
    fn seen(&mut self, cam: usize, t: f64) {
        self.last_by_camera[cam] = self.last_by_camera[cam].max(t);
    }

    /// The cameras (bit k: camera k) with a frame accepted within `valid_age_s` of `now`.
    pub fn seen_by(&self, now: f64) -> u8 {
        (0..self.n_views)
            .filter(|&c| now - self.last_by_camera[c] <= self.cfg.valid_age_s)
            .fold(0u8, |m, c| m | (1 << c))
    }

    /// The filter's own time and position: the state after the newest accepted frame (its
    /// capture time), before any prediction to a query time; `None` without a track. What the
    /// cameras' fusion alone achieves, without the latency compensation's extrapolation.
    pub fn filtered(&self) -> Option<(f64, Vector3<f64>)> {
        self.filter
            .as_ref()
            .map(|f| (f.t(), each!(f, k => k.position())))
    }

    /// The estimate at `now` with its predictions (the filter itself is not changed).
    pub fn estimate(&mut self, now: f64) -> Result<ObstacleEstimate, InputError> {
        self.check_now(now)?;
        let empty = Prediction::NONE;
        let mut out = ObstacleEstimate {
            status: TrackStatus::NoTrack,
            time: now,
            age_s: f64::INFINITY,
            mean: Vector3::zeros(),
            cov: Matrix3::identity(),
            velocity: Vector3::zeros(),
            predictions: [empty; MAX_HORIZONS],
            n_predictions: 0,
            body: body::Body::EMPTY,
            points: [PointTrack::NONE; body::POINTS],
            cameras: 0,
        };
        let Some(f) = &self.filter else {
            return Ok(out);
        };
        out.cameras = self.seen_by(now);
        let age = now - self.last_accepted;
        out.age_s = age;
        out.status = if age <= self.cfg.valid_age_s {
            TrackStatus::Valid
        } else if age <= self.cfg.coast_s {
            TrackStatus::Coasting
        } else {
            TrackStatus::Lost
        };
        let q = self.cfg.q();
        let lead = (now - f.t()).max(0.0);
        let (mean, cov) = each!(f, k => k.predict_position(lead, q));
        out.mean = mean;
        out.cov = cov;
        // Predicted to `now` like the mean: with the CA model the two differ by `a · lead`.
        out.velocity = each!(f, k => k.predict_velocity(lead));
        for (slot, &h) in out.predictions.iter_mut().zip(&self.cfg.horizons_s) {
            let (m, c) = each!(f, k => k.predict_position(lead + h, q));
            *slot = Prediction {
                horizon_s: h,
                mean: m,
                cov: c,
            };
        }
        out.n_predictions = self.cfg.horizons_s.len();
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_camera_looks_across_at_the_workspace() {
        let iso = Extrinsics::default().isometry();
        let axis = iso.rotation * Vector3::z();
        let to_target = Vector3::new(0.55 - 0.9, -1.6, 0.25 - 1.2);
        assert!((axis - to_target.normalize()).norm() < 1e-9, "{axis}");
        // Image x lies in the plane of the base x axis and the optical axis.
        let x = iso.rotation * Vector3::x();
        assert!(x.dot(&Vector3::x()) > 0.9 && x.dot(&axis).abs() < 1e-9);
        // The workspace centre is straight ahead of the camera.
        let p = iso.inverse_transform_point(&Vector3::new(0.55, 0.0, 0.25).into());
        assert!((p.coords - Vector3::new(0.0, 0.0, to_target.norm())).norm() < 1e-9);
    }

    #[test]
    fn the_filtered_state_is_at_the_newest_frame_not_at_the_query_time() {
        let mut t = Tracker::new(TrackerConfig::default()).unwrap();
        assert!(t.filtered().is_none());
        let cam = Extrinsics::default().isometry();
        // A hand moving at 1 m/s along x, seen every 33 ms, each frame delivered 40 ms late.
        for k in 0..10 {
            let tc = k as f64 / 30.0;
            let p = Vector3::new(0.4 + tc, 0.0, 0.3);
            let obs = MarkerObservation {
                capture_time: tc,
                position_cam: cam.inverse_transform_point(&p.into()).coords,
                camera: 0,
            };
            t.observe(&obs, tc + 0.04).unwrap();
        }
        let last = 9.0 / 30.0;
        let (tf, at) = t.filtered().unwrap();
        assert_eq!(tf, last);
        assert!(
            (at - Vector3::new(0.4 + last, 0.0, 0.3)).norm() < 0.01,
            "{at}"
        );
        // The estimate at the query time is extrapolated beyond it; the filter is unchanged.
        let now = last + 0.07;
        let e = t.estimate(now).unwrap();
        assert!(e.mean.x - at.x > 0.05, "{} vs {}", e.mean.x, at.x);
        assert_eq!(t.filtered().unwrap(), (tf, at));
    }
}
