//! The paper's Table 1 metrics, with our definitions (`docs/design.md` §7, §11), for the whole
//! body against the whole arm (the headline), for the tracked hand's sphere against the whole
//! arm (`hand`) and for the flange alone (`flange`, the paper's).
//!
//! * The body (headline): the gap between every capsule of the person (`body::Skeleton::body`:
//!   hands, forearms, upper arms, torso, head) and every capsule of the arm with its tool,
//!   engagement 0.20 m, contact at a gap ≤ 0. `rho` is the share of encounters without contact,
//!   `contacts` the others, with the body part and robot capsule of each (`contact`);
//!   `robot_caused` counts encounters in which the robot's closest material point moved
//!   towards the person faster than 0.05 m/s within 0.02 m of them.
//! * `rho` of `hand` and `flange`: share of encounters in which the hand stayed at or beyond the safety distance. An
//!   encounter starts when the distance first drops below the engagement distance and ends
//!   when it rises above it plus a 0.05 m hysteresis. For the flange the distance is the
//!   paper's, hand (marker) to flange, with 0.30 m and 0.10 m. For the whole arm it is the gap
//!   between the hand's sphere (0.04 m) and the arm's capsules (`panda::arm`), with 0.20 m and
//!   0 m: for a hand at the flange (its capsule 0.06 m) these are the flange's 0.30 m and
//!   0.10 m, so a hand at the flange counts the same in both, and a hand at the elbow, the
//!   forearm or the wrist counts at all.
//! * `delta_l`: mean distance of the measured EE from the nominal path (sampled every 10 ms
//!   until the task is done), divided by the nominal path length.
//! * `t_stop_s`: from the moment a risk is perceived (`alpha_hat` falls below 0.99 while the
//!   robot moves freely) until `alpha` reaches 0, averaged over the events where it does; `null`
//!   if it never does.
//! * `t_comp_us_p50/p99`: compute time of one controller step.
//! * `robot_caused`: encounters in which, inside the safety distance, the robot's nearest point
//!   moved toward the hand faster than 0.05 m/s (its velocity by backward difference of the
//!   measured flange, or of the same point of the same capsule, projected on the unit vector to
//!   the hand). ISO/TS 15066 accepts a hand moving into a robot at rest, never the robot closing
//!   in; rho keeps the paper's definition beside it.
//! * `min_distance_m`, `completed`, `task_time_s`, `nominal_task_time_s`, `limit_violations`
//!   (commanded stream beyond the Panda's Cartesian limits, or an error from the robot).

use std::collections::BTreeMap;

use body::Body;
use nalgebra::Vector3;
use panda::arm::{ArmModel, ArmPose};
use panda::kinematics::Joints;
use serde::Serialize;

use nodes::stages::controllers::Output;

/// Engagement distance, hand to flange (m).
pub const ENGAGEMENT_M: f64 = 0.30;
/// Hysteresis on leaving an encounter (m).
pub const HYSTERESIS_M: f64 = 0.05;
/// Safety distance, hand to flange (m).
pub const SAFETY_M: f64 = 0.10;
/// Radius of the hand's sphere for the whole-arm distance (m).
pub use panda::arm::HAND_RADIUS_M;
/// Engagement distance of the whole arm: the gap between the hand's sphere and the capsules (m).
pub const ARM_ENGAGEMENT_M: f64 = 0.20;
/// Safety distance of the whole arm (gap, m): the flange's 0.10 m less the hand's and the
/// flange capsule's radii.
pub const ARM_SAFETY_M: f64 = 0.0;
/// Inside the safety distance, an EE approaching the hand faster than this makes the encounter
/// robot-caused (m/s).
pub const ROBOT_CAUSED_MPS: f64 = 0.05;
/// On the body: the robot's closest point approaching faster than [`ROBOT_CAUSED_MPS`] within
/// this gap makes the encounter robot-caused (m).
pub const BODY_CAUSED_WITHIN_M: f64 = 0.02;

/// The safety figures of one distance (the whole arm's or the flange's).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SafetyFigures {
    /// Share of safe encounters (`null` without encounters).
    pub rho: Option<f64>,
    /// Encounters.
    pub encounters: u32,
    /// Encounters in which the robot closed in on the hand inside the safety distance.
    pub robot_caused: u32,
    /// Smallest distance (m).
    pub min_distance_m: Option<f64>,
    /// Engagement distance used (m).
    pub engagement_distance_m: f64,
    /// Safety distance used (m).
    pub safety_distance_m: f64,
    /// Safe encounters (for aggregation).
    #[serde(skip)]
    pub safe_encounters: u32,
}

/// Where the person and the robot touched, counted over contact encounters (the body part and
/// the robot capsule at the encounter's smallest gap).
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct ContactDetail {
    /// Contacts by body part.
    pub by_part: BTreeMap<&'static str, u32>,
    /// Contacts by robot capsule.
    pub by_robot_capsule: BTreeMap<&'static str, u32>,
    /// Contacts in robot-caused encounters.
    pub robot_caused_contacts: u32,
    /// Fastest the robot's closest point moved towards the person within 0.02 m of them
    /// (m/s; `null` if never).
    pub max_closing_speed_mps: Option<f64>,
    /// The first time the robot moved into the person (`null` if never).
    pub first_robot_caused: Option<CausedAt>,
    /// The largest kinetic energy the robot brought into a contact (J; `½ v² / (nᵀ Λ⁻¹ n)` at
    /// the contact point along its normal, the robot's inertia from `panda::dynamics`; `null`
    /// without a robot-caused contact).
    pub max_energy_j: Option<f64>,
    /// Encounters with a contact above the part's ISO/TS 15066-derived energy limit (hand
    /// 0.49 J, forearm 1.3 J, upper arm 1.5 J, torso 1.6 J, head 0.11 J): what power and force
    /// limiting must keep at 0.
    pub over_energy_limit: u32,
}

/// When and where the robot first moved into the person.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CausedAt {
    /// Run time (s).
    pub t_s: f64,
    /// The gap then (m).
    pub gap_m: f64,
    /// The body part.
    pub part: &'static str,
    /// The robot capsule.
    pub robot_capsule: &'static str,
    /// The robot point's speed towards the person (m/s).
    pub speed_mps: f64,
}

/// Metrics of one run; serialises to exactly the keys `hrc sim --json` prints. The top-level
/// safety figures are the whole body's against the whole arm (`docs/design.md` §11); `hand`
/// holds the tracked hand's sphere against the whole arm (the previous headline) and `flange`
/// the paper's hand-to-flange figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunMetrics {
    /// Share of encounters without contact (`null` without encounters), whole body.
    pub rho: Option<f64>,
    /// Encounters, whole body.
    pub encounters: u32,
    /// Encounters with a contact (gap ≤ 0), whole body.
    pub contacts: u32,
    /// Encounters in which the arm's closest point moved towards the person faster than
    /// 0.05 m/s within 0.02 m of them.
    pub robot_caused: u32,
    /// Normalised mean path deviation.
    pub delta_l: f64,
    /// Mean stop time (s).
    pub t_stop_s: Option<f64>,
    /// Median controller step (µs).
    pub t_comp_us_p50: f64,
    /// 99th percentile controller step (µs).
    pub t_comp_us_p99: f64,
    /// Smallest true gap between the person's body and the arm (m).
    pub min_distance_m: Option<f64>,
    /// Every pass done.
    pub completed: bool,
    /// Time to finish (s; the run's length if not done).
    pub task_time_s: f64,
    /// Passes × pass time (s).
    pub nominal_task_time_s: f64,
    /// Limit violations.
    pub limit_violations: u64,
    /// Engagement distance used, whole body (m).
    pub engagement_distance_m: f64,
    /// Safety distance used, whole body (m).
    pub safety_distance_m: f64,
    /// Where the contacts were.
    pub contact: ContactDetail,
    /// The tracked hand's sphere against the whole arm.
    pub hand: SafetyFigures,
    /// The paper's figures: hand to flange.
    pub flange: SafetyFigures,
    /// What the bridge's safety shield did (`null` when it is off).
    pub shield: Option<ShieldFigures>,
    /// How well perception tracked the marked body points against the ground truth
    /// ([`crate::tracking`]; a recorded run's from its estimates and ground truth; `null` where
    /// no tracker ran).
    pub tracking: Option<crate::tracking::TrackingFigures>,
    /// Safe encounters, whole body (for aggregation).
    #[serde(skip)]
    pub safe_encounters: u32,
    /// Every stop time (for aggregation).
    #[serde(skip)]
    pub stop_times: Vec<f64>,
    /// The compute times (for aggregation; bounded memory however long the run).
    #[serde(skip)]
    pub compute: ComputeStats,
}

/// What the safety shield did in a run, and how often its guarantee's assumptions failed
/// (`robot_bridge::shield`). From a recording (`hrc up`) only what the bridge's states show:
/// the mode is `null` and so is every counter the states do not carry.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ShieldFigures {
    /// `ssm` or `pfl`.
    pub mode: Option<&'static str>,
    /// Entries into braking on the verified trajectory.
    pub interventions: u64,
    /// Interventions per minute of the run.
    pub interventions_per_min: f64,
    /// Time spent on the verified brake (s).
    pub braking_s: f64,
    /// Cycles that could not be verified (no joints, singular arm).
    pub unverifiable: Option<u64>,
    /// Assumption: estimates with a capsule faster than its part's bound.
    pub over_speed: Option<u64>,
    /// Assumption: cycles on a stale estimate stream (the reach grew from the last one).
    pub stale_cycles: Option<u64>,
    /// Assumption: people dropped after being lost for `forget_after_s`.
    pub forgotten: Option<u64>,
    /// Assumption: time a part of the true person lay outside the estimate's reach (its
    /// part's capsules grown by the measurement error and the part's speed over the estimate's
    /// age; sampled every 10 ms) — an unseen limb not where the body model put it (s).
    pub outside_estimate_s: Option<f64>,
    /// Commands refused, by the body part whose reach they met.
    pub refused_by_part: BTreeMap<&'static str, u64>,
}

impl ShieldFigures {
    /// From the bridge's counters over a run of `duration_s`.
    pub fn of(
        c: &robot_bridge::ShieldCounters,
        mode: robot_bridge::ShieldMode,
        duration_s: f64,
    ) -> Self {
        Self {
            mode: Some(match mode {
                robot_bridge::ShieldMode::Ssm => "ssm",
                robot_bridge::ShieldMode::Pfl => "pfl",
            }),
            interventions: c.interventions,
            interventions_per_min: c.interventions as f64 / (duration_s / 60.0).max(1e-9),
            braking_s: c.braking_cycles as f64 * 1e-3,
            unverifiable: Some(c.unverifiable),
            over_speed: Some(c.over_speed),
            stale_cycles: Some(c.stale),
            forgotten: Some(c.forgotten),
            outside_estimate_s: Some(0.0),
            refused_by_part: body::PARTS
                .iter()
                .map(|p| (p.name(), c.refused_by_part[p.code() as usize]))
                .filter(|(_, n)| *n > 0)
                .collect(),
        }
    }

    /// From the bridge's modes, one per 1 ms cycle (`msgs::bridge_mode`), over `duration_s`:
    /// `None` if the shield never braked.
    pub fn from_modes(modes: impl Iterator<Item = u32>, duration_s: f64) -> Option<Self> {
        let (mut n, mut cycles, mut prev) = (0u64, 0u64, false);
        for m in modes {
            let braking = m == msgs::bridge_mode::SHIELD_BRAKE;
            cycles += braking as u64;
            n += (braking && !prev) as u64;
            prev = braking;
        }
        (cycles > 0).then(|| Self {
            mode: None,
            interventions: n,
            interventions_per_min: n as f64 / (duration_s / 60.0).max(1e-9),
            braking_s: cycles as f64 * 1e-3,
            unverifiable: None,
            over_speed: None,
            stale_cycles: None,
            forgotten: None,
            outside_estimate_s: None,
            refused_by_part: BTreeMap::new(),
        })
    }
}

/// Whether a capsule of the true `person` at `t` lies outside every capsule of its part in the
/// bridge's estimate `est`, each grown by the shield's measurement error and the part's speed
/// bound over the time since the estimate's measurement (`cfg`).
pub fn outside_estimate(
    person: &Body,
    est: &robot_bridge::ObstacleIn,
    t: f64,
    cfg: &robot_bridge::ShieldConfig,
) -> bool {
    let since = (t - est.stamp).max(0.0) + est.age_s.max(0.0);
    let hand = est
        .hand
        .map(|h| body::Capsule::new(body::Part::RightHand, h, h, HAND_RADIUS_M));
    person.capsules().iter().any(|c| {
        let grow = cfg.measurement_error_m + cfg.speed_mps.of(c.part) * since;
        // Five points along the true capsule's axis, each inside some estimated capsule of its
        // part (the union of the elbow's swivel capsules holds a forearm none holds alone).
        let inside = |p: &Vector3<f64>, e: &body::Capsule| {
            let (_, x) = body::geometry::closest_on_segment(p, &e.a, &e.b);
            (p - x).norm() + c.radius <= e.radius + grow + 1e-9
        };
        (0..5).any(|k| {
            let p = c.a + (c.b - c.a) * (k as f64 / 4.0);
            !(est
                .body
                .capsules()
                .iter()
                .filter(|e| e.part == c.part)
                .any(|e| inside(&p, e))
                || (c.part == body::Part::RightHand
                    && hand.as_ref().is_some_and(|h| inside(&p, h))))
        })
    })
}

impl RunMetrics {
    /// The robot never moved into the person (no robot-caused encounter on the body), the
    /// tracked hand never touched the arm, and the robot never broke a limit.
    pub fn safe(&self) -> bool {
        self.robot_caused == 0
            && self.hand.safe_encounters == self.hand.encounters
            && self.limit_violations == 0
    }

    /// The whole body's figures.
    pub fn body(&self) -> SafetyFigures {
        SafetyFigures {
            rho: self.rho,
            encounters: self.encounters,
            robot_caused: self.robot_caused,
            min_distance_m: self.min_distance_m,
            engagement_distance_m: self.engagement_distance_m,
            safety_distance_m: self.safety_distance_m,
            safe_encounters: self.safe_encounters,
        }
    }
}

/// Encounters of one distance: entered below the engagement distance, left above it plus the
/// hysteresis, safe if the distance never fell below the safety distance, robot-caused if the
/// robot approached faster than [`ROBOT_CAUSED_MPS`] inside it.
#[derive(Debug, Clone, Copy)]
struct EncounterCounter {
    engagement: f64,
    safety: f64,
    caused_within: f64,
    in_encounter: Option<f64>,
    caused: bool,
    encounters: u32,
    safe: u32,
    robot_caused: u32,
    min: Option<f64>,
}

impl EncounterCounter {
    fn new(engagement: f64, safety: f64) -> Self {
        Self::with_caused_within(engagement, safety, safety)
    }

    /// Robot-caused when the robot approaches faster than [`ROBOT_CAUSED_MPS`] within
    /// `caused_within` (rather than within the safety distance).
    fn with_caused_within(engagement: f64, safety: f64, caused_within: f64) -> Self {
        Self {
            engagement,
            safety,
            caused_within,
            in_encounter: None,
            caused: false,
            encounters: 0,
            safe: 0,
            robot_caused: 0,
            min: None,
        }
    }

    /// One sample: distance `d` and the robot's speed towards the hand (if known).
    fn observe(&mut self, d: f64, approach: Option<f64>) {
        if d < self.caused_within && approach.is_some_and(|v| v > ROBOT_CAUSED_MPS) {
            self.caused = true;
        }
        self.min = Some(self.min.map_or(d, |m| m.min(d)));
        match self.in_encounter {
            None if d < self.engagement => self.in_encounter = Some(d),
            Some(m) if d > self.engagement + HYSTERESIS_M => self.close(m),
            Some(m) => self.in_encounter = Some(m.min(d)),
            None => {}
        }
    }

    /// The hand left the cell.
    fn leave(&mut self) {
        if let Some(m) = self.in_encounter {
            self.close(m);
        }
    }

    fn close(&mut self, min: f64) {
        self.in_encounter = None;
        self.encounters += 1;
        if std::mem::take(&mut self.caused) {
            self.robot_caused += 1;
        }
        if min >= self.safety {
            self.safe += 1;
        }
    }

    fn figures(mut self) -> SafetyFigures {
        self.leave();
        SafetyFigures {
            rho: (self.encounters > 0).then(|| self.safe as f64 / self.encounters as f64),
            encounters: self.encounters,
            robot_caused: self.robot_caused,
            min_distance_m: self.min,
            engagement_distance_m: self.engagement,
            safety_distance_m: self.safety,
            safe_encounters: self.safe,
        }
    }
}

/// Compute times of controller steps in bounded memory: an HDR histogram (1 %) for the
/// percentiles, and the running sums for the mean and deviation.
#[derive(Clone, PartialEq)]
pub struct ComputeStats {
    hist: hdrhistogram::Histogram<u32>,
    n: u64,
    sum_us: f64,
    sum_sq_us: f64,
}

impl Default for ComputeStats {
    fn default() -> Self {
        Self {
            // 10 ns to 1 s at 1 %, fixed size (about 14 kB); a longer step counts as 1 s.
            hist: hdrhistogram::Histogram::new_with_bounds(10, 1_000_000_000, 2)
                .expect("valid bounds"),
            n: 0,
            sum_us: 0.0,
            sum_sq_us: 0.0,
        }
    }
}

impl std::fmt::Debug for ComputeStats {
    /// A summary (the histogram's buckets would fill a test's failure message).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ComputeStats")
            .field("n", &self.len())
            .field("p50_us", &self.quantile_us(0.5))
            .field("p99_us", &self.quantile_us(0.99))
            .finish()
    }
}

impl ComputeStats {
    /// One step's compute time (ns).
    pub fn record(&mut self, ns: u64) {
        self.hist.saturating_record(ns);
        let us = ns as f64 / 1000.0;
        self.n += 1;
        self.sum_us += us;
        self.sum_sq_us += us * us;
    }

    /// Add another run's.
    pub fn add(&mut self, other: &ComputeStats) {
        let _ = self.hist.add(&other.hist);
        self.n += other.n;
        self.sum_us += other.sum_us;
        self.sum_sq_us += other.sum_sq_us;
    }

    /// The `q` quantile (µs; 0 without samples).
    pub fn quantile_us(&self, q: f64) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            self.hist.value_at_quantile(q) as f64 / 1000.0
        }
    }

    /// Mean and sample standard deviation (µs; 0 without samples).
    pub fn mean_sd_us(&self) -> (f64, f64) {
        if self.n == 0 {
            return (0.0, 0.0);
        }
        let n = self.n as f64;
        let mean = self.sum_us / n;
        let var = if self.n > 1 {
            ((self.sum_sq_us - n * mean * mean) / (n - 1.0)).max(0.0)
        } else {
            0.0
        };
        (mean, var.sqrt())
    }

    /// Steps recorded.
    pub fn len(&self) -> u64 {
        self.n
    }

    /// No step recorded.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }
}

/// Accumulates the metrics during a run.
#[derive(Debug, Clone)]
pub struct MetricsBuilder {
    path: Vec<Vector3<f64>>,
    near_segment: usize,
    length: f64,
    nominal_time: f64,
    flange: EncounterCounter,
    arm: EncounterCounter,
    body: EncounterCounter,
    /// The open body encounter's smallest gap, its part and robot capsule, and whether it was
    /// robot-caused so far.
    body_now: Option<(f64, body::Part, usize)>,
    contact: ContactDetail,
    model: ArmModel,
    dynamics: panda::dynamics::Dynamics,
    /// The open body encounter had a contact above its part's energy limit.
    energy_over: bool,
    prev_ee: Option<(f64, Vector3<f64>)>,
    prev_arm: Option<(f64, ArmPose)>,
    dev_sum: f64,
    dev_n: u64,
    ticks: u64,
    done: bool,
    compute: ComputeStats,
    risk_since: Option<f64>,
    armed: bool,
    stops: Vec<f64>,
    violations: u64,
    time: f64,
}

impl MetricsBuilder {
    /// For a nominal path (samples), its length and the nominal task time.
    pub fn new(path: &[Vector3<f64>], length: f64, nominal_time: f64) -> Self {
        Self {
            path: path.to_vec(),
            near_segment: 0,
            length,
            nominal_time,
            flange: EncounterCounter::new(ENGAGEMENT_M, SAFETY_M),
            arm: EncounterCounter::new(ARM_ENGAGEMENT_M, ARM_SAFETY_M),
            body: EncounterCounter::with_caused_within(
                ARM_ENGAGEMENT_M,
                ARM_SAFETY_M,
                BODY_CAUSED_WITHIN_M,
            ),
            body_now: None,
            contact: ContactDetail::default(),
            model: ArmModel::default(),
            dynamics: panda::dynamics::Dynamics {
                payload: panda::dynamics::Payload::NONE,
                ..Default::default()
            },
            energy_over: false,
            prev_ee: None,
            prev_arm: None,
            dev_sum: 0.0,
            dev_n: 0,
            ticks: 0,
            done: false,
            compute: ComputeStats::default(),
            risk_since: None,
            armed: true,
            stops: Vec::new(),
            violations: 0,
            time: 0.0,
        }
    }

    /// The arm model of the whole-arm figures (the cell's tool; no tool by default).
    pub fn with_arm(mut self, model: ArmModel) -> Self {
        self.model = model;
        self.dynamics.payload = if model.tool_length_m > 0.0 {
            panda::dynamics::Payload::FRANKA_HAND
        } else {
            panda::dynamics::Payload::NONE
        };
        self
    }

    /// Distance from `x` to the sampled nominal path: a scan of the 40 segments around the
    /// last nearest one (the EE moves at most a few millimetres per sample), and of the whole
    /// path every 100 samples so that a jump to another part of the path is found.
    fn path_distance(&mut self, x: &Vector3<f64>) -> f64 {
        let segments = self.path.len().saturating_sub(1);
        let (lo, hi) = if self.dev_n.is_multiple_of(100) {
            (0, segments)
        } else {
            (
                self.near_segment.saturating_sub(20),
                (self.near_segment + 20).min(segments),
            )
        };
        let mut best = f64::INFINITY;
        for i in lo..hi {
            let (a, b) = (self.path[i], self.path[i + 1]);
            let ab = b - a;
            let l2 = ab.norm_squared();
            let t = if l2 > 0.0 {
                ((x - a).dot(&ab) / l2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let d = (a + ab * t - x).norm();
            if d < best {
                best = d;
                self.near_segment = i;
            }
        }
        best
    }

    /// After each controller step.
    pub fn planner_step(&mut self, o: &Output) {
        self.compute.record(o.compute_ns);
        self.done |= o.done;
        // An event starts when a risk is perceived while the robot moves freely (alpha > 0.5),
        // and ends when alpha reaches 0 or the risk goes away; it is re-armed once the robot
        // moves freely again (so a stopped robot whose risk flickers is not a new event).
        if o.alpha > 0.5 && o.alpha_hat >= 0.99 {
            self.armed = true;
        }
        if o.alpha_hat >= 0.99 {
            self.risk_since = None;
        } else if self.armed {
            let since = *self.risk_since.get_or_insert(self.time);
            if o.alpha == 0.0 {
                self.stops.push(self.time - since);
                self.risk_since = None;
                self.armed = false;
            }
        }
    }

    /// A limit violation (commanded stream or robot error).
    pub fn limit_violation(&mut self) {
        self.violations += 1;
    }

    /// Every 1 ms tick: the measured flange `ee`, the measured joints `q` (the whole arm; with
    /// none, only the flange is seen), the true hand and the true body around it (none: the
    /// hand's sphere stands for it).
    pub fn tick(
        &mut self,
        t: f64,
        ee: &Vector3<f64>,
        q: Option<&[f64; 7]>,
        hand: Option<&Vector3<f64>>,
        person: Option<&Body>,
    ) {
        self.time = t;
        self.ticks += 1;
        if !self.done && self.ticks.is_multiple_of(10) {
            let d = self.path_distance(ee);
            self.dev_sum += d;
            self.dev_n += 1;
        }
        let velocity = match self.prev_ee.replace((t, *ee)) {
            Some((t0, p0)) if t > t0 => Some((ee - p0) / (t - t0)),
            _ => None,
        };
        let arm = q.map(|q| self.model.place(&Joints::from_row_slice(q)));
        let prev_arm = match arm {
            Some(a) => self.prev_arm.replace((t, a)),
            None => self.prev_arm.take(),
        };
        let Some(h) = hand else {
            self.flange.leave();
            self.arm.leave();
            self.body_leave();
            return;
        };
        let e = h - ee;
        let d = e.norm();
        let approach = velocity.filter(|_| d > 0.0).map(|v| v.dot(&(e / d)));
        self.flange.observe(d, approach);
        let sphere = Body::sphere(body::Part::RightHand, *h, HAND_RADIUS_M);
        let person = person.filter(|b| !b.is_empty()).unwrap_or(&sphere);
        match arm {
            Some(a) => {
                let c = a.closest(h, HAND_RADIUS_M);
                // The same material point of the same capsule one tick earlier.
                let speed = |link: usize, s: f64, n: &Vector3<f64>| {
                    prev_arm.filter(|(t0, _)| t > *t0).map(|(t0, p)| {
                        let v = (a.segment_point(link, s) - p.segment_point(link, s)) / (t - t0);
                        v.dot(n)
                    })
                };
                self.arm.observe(c.gap, speed(c.link, c.s, &c.normal));
                let (gap, part, k) = person
                    .capsules()
                    .iter()
                    .map(|b| (a.closest_capsule(b).arm, b.part))
                    .map(|(k, p)| (k.gap, p, k))
                    .min_by(|x, y| x.0.total_cmp(&y.0))
                    .expect("a body has a capsule");
                let v = speed(k.link, k.s, &k.normal);
                if gap <= 0.0
                    && let (Some(speed), Some(q)) = (v, q)
                    && speed > ROBOT_CAUSED_MPS
                {
                    self.contact_energy(q, &k, part, speed);
                }
                self.body_observe(gap, part, k.link, v);
            }
            // Without joints the flange stands for the arm (its capsule and the hand's sphere).
            None => {
                let r = self.model.flange_radius();
                self.arm.observe(d - HAND_RADIUS_M - r, approach);
                let (gap, part, n) = person
                    .capsules()
                    .iter()
                    .map(|b| {
                        let (_, x) = body::geometry::closest_on_segment(ee, &b.a, &b.b);
                        let e = x - ee;
                        (e.norm() - b.radius - r, b.part, e)
                    })
                    .min_by(|x, y| x.0.total_cmp(&y.0))
                    .expect("a body has a capsule");
                let v = velocity
                    .filter(|_| n.norm() > 0.0)
                    .map(|v| v.dot(&n.normalize()));
                self.body_observe(gap, part, panda::arm::FLANGE_CAPSULE, v);
            }
        }
    }

    /// The energy of a robot-caused contact of `part` at `k` (the robot's point moving towards
    /// it at `speed`), against the part's limit.
    fn contact_energy(
        &mut self,
        q: &[f64; 7],
        k: &panda::arm::ArmPoint,
        part: body::Part,
        speed: f64,
    ) {
        let qj = Joints::from_row_slice(q);
        let m = self.dynamics.mass_matrix(&qj);
        let moved = self.model.capsules[k.link].body;
        let Some(inv) = self
            .dynamics
            .inverse_inertia_at(&qj, &m, moved, &k.surface_point)
        else {
            return;
        };
        let mobility = k.normal.dot(&(inv * k.normal));
        let e = if mobility > 1e-9 {
            0.5 * speed * speed / mobility
        } else {
            0.0
        };
        let d = self.contact.max_energy_j.get_or_insert(e);
        *d = d.max(e);
        if e > robot_bridge::ShieldConfig::default()
            .energy_limit_j
            .of(part)
        {
            self.energy_over = true;
        }
    }

    /// One sample of the body's gap: the counter, and the open encounter's closest contact.
    fn body_observe(&mut self, gap: f64, part: body::Part, link: usize, approach: Option<f64>) {
        if gap < BODY_CAUSED_WITHIN_M
            && let Some(v) = approach
        {
            let m = self.contact.max_closing_speed_mps.get_or_insert(v);
            *m = m.max(v);
            if v > ROBOT_CAUSED_MPS && self.contact.first_robot_caused.is_none() {
                self.contact.first_robot_caused = Some(CausedAt {
                    t_s: self.time,
                    gap_m: gap,
                    part: part.name(),
                    robot_capsule: self.model.capsules[link].name,
                    speed_mps: v,
                });
            }
        }
        let was_caused = self.body.robot_caused;
        self.body.observe(gap, approach);
        if self.body.in_encounter.is_some() {
            if self.body_now.is_none_or(|(g, _, _)| gap < g) {
                self.body_now = Some((gap, part, link));
            }
        } else {
            self.close_body_contact(self.body.robot_caused > was_caused);
        }
    }

    fn body_leave(&mut self) {
        let was_caused = self.body.robot_caused;
        self.body.leave();
        self.close_body_contact(self.body.robot_caused > was_caused);
    }

    /// The body encounter just closed: count its contact, if it had one.
    fn close_body_contact(&mut self, caused: bool) {
        if std::mem::take(&mut self.energy_over) {
            self.contact.over_energy_limit += 1;
        }
        if let Some((g, part, link)) = self.body_now.take()
            && g < self.body.safety
        {
            *self.contact.by_part.entry(part.name()).or_default() += 1;
            *self
                .contact
                .by_robot_capsule
                .entry(self.model.capsules[link].name)
                .or_default() += 1;
            if caused {
                self.contact.robot_caused_contacts += 1;
            }
        }
    }

    /// The final figures; `done_at` is when every pass was done, `duration` the run's length.
    pub fn finish(mut self, done_at: Option<f64>, duration: f64) -> RunMetrics {
        self.body_leave();
        let body = self.body.figures();
        RunMetrics {
            rho: body.rho,
            encounters: body.encounters,
            contacts: body.encounters - body.safe_encounters,
            robot_caused: body.robot_caused,
            delta_l: if self.dev_n > 0 {
                self.dev_sum / self.dev_n as f64 / self.length
            } else {
                0.0
            },
            t_stop_s: (!self.stops.is_empty())
                .then(|| self.stops.iter().sum::<f64>() / self.stops.len() as f64),
            t_comp_us_p50: self.compute.quantile_us(0.5),
            t_comp_us_p99: self.compute.quantile_us(0.99),
            min_distance_m: body.min_distance_m,
            completed: done_at.is_some(),
            task_time_s: done_at.unwrap_or(duration),
            nominal_task_time_s: self.nominal_time,
            limit_violations: self.violations,
            engagement_distance_m: body.engagement_distance_m,
            safety_distance_m: body.safety_distance_m,
            contact: self.contact,
            hand: self.arm.figures(),
            flange: self.flange.figures(),
            shield: None,
            tracking: None,
            safe_encounters: body.safe_encounters,
            stop_times: self.stops,
            compute: self.compute,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn compute_stats_match_the_exact_figures_in_fixed_memory() {
        let mut st = ComputeStats::default();
        let mut all: Vec<u64> = (0..200_000u64).map(|k| 400 + (k * 7919) % 5000).collect();
        for &v in &all {
            st.record(v);
        }
        let heap = st.hist.distinct_values();
        for &v in &all[..50_000] {
            st.record(v); // more samples of the same range: the histogram does not grow
        }
        assert_eq!(st.hist.distinct_values(), heap);
        all.extend_from_within(..50_000);
        all.sort_unstable();
        for q in [0.5, 0.99] {
            let exact = all[((all.len() - 1) as f64 * q).round() as usize] as f64 / 1000.0;
            let got = st.quantile_us(q);
            assert!(
                (got - exact).abs() <= exact * 1e-2,
                "q {q}: {got} vs {exact}"
            );
        }
        let us: Vec<f64> = all.iter().map(|&v| v as f64 / 1000.0).collect();
        let mean = us.iter().sum::<f64>() / us.len() as f64;
        let sd =
            (us.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (us.len() - 1) as f64).sqrt();
        let (m, d) = st.mean_sd_us();
        assert!(
            (m - mean).abs() < 1e-9 && (d - sd).abs() < 1e-6,
            "{m} {d} vs {mean} {sd}"
        );
        let mut other = ComputeStats::default();
        other.add(&st);
        assert_eq!(other.len(), st.len());
    }

    #[test]
    fn encounters_with_hysteresis() {
        let path = [Vector3::zeros(), Vector3::x()];
        let mut m = MetricsBuilder::new(&path, 1.0, 1.0);
        let ee = Vector3::zeros();
        // In at 0.29, jitter around 0.31 (inside the hysteresis), down to 0.08, out at 0.36.
        for (k, d) in [0.5, 0.29, 0.31, 0.32, 0.2, 0.08, 0.2, 0.36, 0.5, 0.25, 0.4]
            .iter()
            .enumerate()
        {
            m.tick(k as f64, &ee, None, Some(&Vector3::new(*d, 0.0, 0.0)), None);
        }
        let r = m.finish(Some(1.0), 1.0);
        assert_eq!((r.flange.encounters, r.flange.safe_encounters), (2, 1));
        assert_eq!(r.flange.rho, Some(0.5));
        assert_eq!(r.flange.min_distance_m, Some(0.08));
        // Without joints the flange's capsule stands for the arm: the same encounters.
        assert_eq!((r.encounters, r.safe_encounters), (2, 1));
        assert!((r.min_distance_m.unwrap() - (0.08 - 0.10)).abs() < 1e-12);
    }

    #[test]
    fn a_hand_at_the_elbow_is_an_encounter_of_the_arm_only() {
        let path = [Vector3::zeros(), Vector3::x()];
        let q = panda::Q_HOME;
        let arm = ArmModel::default().place(&Joints::from_row_slice(&q));
        let ee = arm.segments[4].1;
        let elbow = arm.segments[2].0;
        let mut m = MetricsBuilder::new(&path, 1.0, 1.0);
        // A hand coming from 0.5 m beside the elbow to 0.10 m of its axis and back (the arm
        // at rest); the flange is more than 0.4 m away all along.
        for k in 0..=800 {
            let x = 0.5 - 0.4 * (1.0 - ((k as f64 - 400.0) / 400.0).abs());
            let hand = elbow + Vector3::new(0.0, x, 0.0);
            assert!((hand - ee).norm() > ENGAGEMENT_M + HYSTERESIS_M);
            m.tick(k as f64 * 1e-3, &ee, Some(&q), Some(&hand), None);
        }
        let r = m.finish(None, 1.0);
        assert_eq!(r.flange.encounters, 0);
        assert_eq!((r.encounters, r.safe_encounters, r.robot_caused), (1, 0, 0));
        assert!((r.min_distance_m.unwrap() - (0.10 - 0.08 - HAND_RADIUS_M)).abs() < 1e-9);
    }

    #[test]
    fn an_arm_sweeping_into_a_still_hand_is_robot_caused() {
        let path = [Vector3::zeros(), Vector3::x()];
        let mut q = panda::Q_HOME;
        let arm = ArmModel::default().place(&Joints::from_row_slice(&q));
        // A still hand where the forearm's end will be after joint 1 turns 1 rad at 0.5 rad/s.
        let p = arm.segment_point(2, 0.9);
        let hand = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), 1.0) * p;
        let mut m = MetricsBuilder::new(&path, 1.0, 1.0);
        for k in 0..2000 {
            let a = arm_at(&mut q, k as f64 * 1e-3 * 0.5);
            m.tick(k as f64 * 1e-3, &a, Some(&q), Some(&hand), None);
        }
        let r = m.finish(None, 1.0);
        assert!(
            r.flange.min_distance_m.unwrap() > SAFETY_M,
            "{:?}",
            r.flange
        );
        assert_eq!(
            (r.flange.robot_caused, r.flange.safe_encounters),
            (0, r.flange.encounters)
        );
        assert_eq!((r.encounters, r.robot_caused), (1, 1), "{r:?}");
        assert!(r.min_distance_m.unwrap() < 0.0);
    }

    /// The flange with joint 1 at `a` (rad) from the ready pose; sets `q`.
    fn arm_at(q: &mut [f64; 7], a: f64) -> Vector3<f64> {
        q[0] = a;
        panda::kinematics::flange_pose(&Joints::from_row_slice(q))
            .translation
            .vector
    }

    #[test]
    fn robot_caused_only_when_the_ee_closes_in_inside_the_safety_distance() {
        let path = [Vector3::zeros(), Vector3::x()];
        let dt = 1e-3;
        // (a) A hand that runs into a still EE: an unsafe encounter, not robot-caused.
        let mut m = MetricsBuilder::new(&path, 1.0, 1.0);
        for k in 0..400 {
            let hand = Vector3::new(0.4 - 1.0 * k as f64 * dt, 0.0, 0.0);
            m.tick(k as f64 * dt, &Vector3::zeros(), None, Some(&hand), None);
        }
        let r = m.finish(None, 1.0);
        assert_eq!((r.encounters, r.safe_encounters, r.robot_caused), (1, 0, 0));
        // (b) The EE approaching a still hand at 0.1 m/s from 0.3 m to 0.05 m: robot-caused.
        let mut m = MetricsBuilder::new(&path, 1.0, 1.0);
        let hand = Vector3::new(0.3, 0.0, 0.0);
        for k in 0..2500 {
            let ee = Vector3::new(0.1 * k as f64 * dt, 0.0, 0.0);
            m.tick(k as f64 * dt, &ee, None, Some(&hand), None);
        }
        let r = m.finish(None, 3.0);
        assert_eq!((r.encounters, r.robot_caused), (1, 1));
        // (c) The same at 0.04 m/s (below the threshold), and a fast EE outside 0.10 m: not.
        let mut m = MetricsBuilder::new(&path, 1.0, 1.0);
        for k in 0..7000 {
            let ee = Vector3::new(0.04 * k as f64 * dt, 0.0, 0.0);
            m.tick(k as f64 * dt, &ee, None, Some(&hand), None);
        }
        let mut fast = MetricsBuilder::new(&path, 1.0, 1.0);
        for k in 0..190 {
            let ee = Vector3::new(1.0 * k as f64 * dt, 0.0, 0.0);
            fast.tick(k as f64 * dt, &ee, None, Some(&hand), None);
        }
        assert_eq!(m.finish(None, 7.0).robot_caused, 0);
        let f = fast.finish(None, 1.0);
        assert_eq!(
            (f.hand.encounters, f.hand.robot_caused),
            (1, 0),
            "closest 0.111 m"
        );
    }

    #[test]
    fn stop_time_from_risk_to_zero() {
        let path = [Vector3::zeros(), Vector3::x()];
        let mut m = MetricsBuilder::new(&path, 1.0, 1.0);
        let o = |alpha_hat: f64, alpha: f64| Output {
            position: Vector3::zeros(),
            velocity: Vector3::zeros(),
            alpha,
            alpha_hat,
            state: 0,
            done: false,
            compute_ns: 1000,
        };
        // One real stop (0.2 s), then a flicker of the risk while still stopped: no new event.
        for (k, (ah, a)) in [
            (1.0, 1.0),
            (0.5, 0.9),
            (0.1, 0.5),
            (0.0, 0.0),
            (0.0, 0.0),
            (1.0, 0.01),
            (0.5, 0.0),
            (1.0, 0.2),
        ]
        .iter()
        .enumerate()
        {
            m.tick(k as f64 * 0.1, &Vector3::zeros(), None, None, None);
            m.planner_step(&o(*ah, *a));
        }
        let r = m.finish(None, 1.0);
        assert_eq!(r.stop_times.len(), 1);
        assert!((r.t_stop_s.unwrap() - 0.2).abs() < 1e-12);
        assert!(!r.completed);
    }

    #[test]
    fn the_body_is_judged_apart_from_its_hand() {
        let path = [Vector3::zeros(), Vector3::x()];
        let q0 = panda::Q_HOME;
        let arm = ArmModel::default().place(&Joints::from_row_slice(&q0));
        // The hand (marker) far from the arm; the person's torso where the forearm's end will
        // be after joint 1 turns 1 rad at 0.5 rad/s.
        let p = arm.segment_point(2, 0.9);
        let torso_at = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), 1.0) * p;
        let hand = Vector3::new(1.5, 0.0, 0.5);
        let mut person = Body::EMPTY;
        person.push(body::Capsule::new(
            body::Part::Torso,
            torso_at - Vector3::z() * 0.2,
            torso_at + Vector3::z() * 0.2,
            0.15,
        ));
        let mut m = MetricsBuilder::new(&path, 1.0, 1.0);
        let mut q = q0;
        for k in 0..2000 {
            let a = arm_at(&mut q, k as f64 * 1e-3 * 0.5);
            m.tick(k as f64 * 1e-3, &a, Some(&q), Some(&hand), Some(&person));
        }
        let r = m.finish(None, 1.0);
        // The hand saw nothing; the body was struck by the moving arm.
        assert_eq!(r.hand.encounters, 0);
        assert_eq!(
            (r.encounters, r.contacts, r.robot_caused),
            (1, 1, 1),
            "{r:?}"
        );
        assert_eq!(r.contact.by_part.get("torso"), Some(&1));
        assert_eq!(r.contact.robot_caused_contacts, 1);
        assert!(r.contact.max_closing_speed_mps.unwrap() > ROBOT_CAUSED_MPS);
        assert!(!r.safe());

        // The person's forearm moving into the arm at rest: a contact, not robot-caused.
        let mut m = MetricsBuilder::new(&path, 1.0, 1.0);
        let ee = arm.segments[4].1;
        let mid = arm.segment_point(2, 0.5);
        for k in 0..600 {
            let off = Vector3::new(0.0, 0.4 - 0.001 * k as f64, 0.0);
            let mut b = Body::EMPTY;
            b.push(body::Capsule::new(
                body::Part::RightForearm,
                mid + off + Vector3::x() * 0.15,
                mid + off - Vector3::x() * 0.15,
                0.045,
            ));
            m.tick(k as f64 * 1e-3, &ee, Some(&q0), Some(&hand), Some(&b));
        }
        let r = m.finish(None, 1.0);
        assert_eq!(
            (r.encounters, r.contacts, r.robot_caused),
            (1, 1, 0),
            "{r:?}"
        );
        assert_eq!(r.contact.by_part.get("right_forearm"), Some(&1));
        assert!(r.safe());
    }
}
