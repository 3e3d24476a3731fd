//! The safety shield (`docs/design.md` §12): a verified braking check under the planner, on
//! the robot side, every 1 kHz cycle, independent of the planner's rules and of the monitor.
//!
//! Each cycle the bridge proposes a command (the filter's next state). The shield accepts it
//! only if the robot, commanded there and then braked to rest along its path, cannot touch the
//! person while it moves (`ssm`), or can touch a body part only below that part's energy limit
//! (`pfl`) — for every motion of the person within its speed bounds. Otherwise the bridge offers
//! the same command slowed (`crate::bridge::SHIELD_SLOW`), and failing that the command is
//! replaced by the next step of the last braking trajectory that was verified, so the robot is
//! always on a trajectory that was proven safe one cycle earlier.
//!
//! * **The braking trajectory.** From the proposed state, the bridge's stop (the second-order
//!   filter with `Target::Stop`) within `braking_decel` and `braking_jerk`, both capped by what
//!   the joints allow along the velocity at the measured configuration: a deterministic function
//!   of the state, stepped at 1 ms, so what runs is exactly what was verified. It is sampled
//!   every `slice_s` (and at the start, the proposed command and the stop): the time slices.
//! * **The robot over a slice.** The joints follow the flange through the elbow-held map
//!   re-linearised at every sample (`q_{k+1} = q_k + M(q_k) (p_{k+1} − p_k)`); each capsule over
//!   the slice is enclosed by the capsule through its two ends' midpoints grown by half the
//!   larger end displacement (every point of a rigid segment that moves from one pose to the
//!   other along a path of length `L` stays within `L/2` of that midpoint segment), plus
//!   `robot_margin_m`. The first slice runs from the measured joints to the command, and every
//!   slice's reach is taken `robot_lag_s` later, for the robot's tracking lag.
//! * **The person over a slice.** Every capsule of the latest estimate, moved back to where it
//!   was last measured (less its velocity times its age), grown by `measurement_error_m` plus
//!   its part's speed bound times the time since that measurement (`latency_s` of delay the
//!   stamps do not show, the estimate's age, the time since the estimate, the slice's end):
//!   everywhere that part can be by then.
//! * **Unknown, stale or lost.** Before the first estimate the person could be anywhere: only
//!   standstill is accepted. When the estimate stream stops, the last person keeps growing (the
//!   robot stops once the reach covers it). When perception reports nobody after having seen
//!   someone, the last body keeps growing; it is dropped once it is `forget_after_s` old, unless
//!   the arm stands between the camera and where it was last measured: a marker the arm hides
//!   keeps the robot waiting until it is seen again, for at most `hidden_hold_s` more (counted:
//!   the guarantee assumes a person lost that long has left the cell).
//! * **PFL** (`mode = "pfl"`): a slice may reach a body part if the robot's largest contact
//!   energy there, `½ vᵀ Λ v` at the robot capsule's ends and middle (`panda::dynamics`: Gaz et
//!   al.'s inertia, the tool's, the rotors'; at the measured configuration, with
//!   [`PFL_INERTIA_MARGIN`]), stays under the part's limit
//!   (`energy_limit_j`: ISO/TS 15066-derived, hand 0.49 J, forearm 1.3 J, upper arm 1.5 J, torso
//!   1.6 J, head 0.11 J). Never for the head (no motion towards it), and never where the robot's
//!   capsule comes down towards the table plane (`table_z_m`: over the slice, or faster than
//!   1 cm/s at an end at its start) with less room under it than the
//!   part's thickness plus `clamp_clearance_m`: a part there can be clamped between the robot
//!   and the table (a contact while the capsule moves level or up pushes the part aside, a
//!   transient contact). The person's mass is left out (the robot's alone is the larger
//!   effective mass, so the energy is over-, not under-estimated).
//!
//! What the guarantee assumes is counted ([`ShieldCounters`]): estimates whose capsules move
//! faster than their bound, cycles on a stale estimate stream, people forgotten after being lost.
//! Allocation free.

use body::{Body, Capsule, MAX_CAPSULES, Part};
use nalgebra::{Matrix3, Vector3};
use panda::arm::{ArmModel, ArmPose, CAPSULES};
use panda::dynamics::{Dynamics, Payload, contact_energy};
use panda::kinematics::{Joints, elbow_held_map, elbow_held_rates, flange_pose, jacobian};
use serde::{Deserialize, Serialize};

use crate::joints::JointMap;
use crate::limits::{Limits, Motion, SecondOrderFilter, Target};

/// Most time slices of one braking trajectory (the proposed command and the stop included).
pub const MAX_SLICES: usize = 40;

/// What the shield guarantees.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ShieldMode {
    /// Speed and separation: at standstill before any contact.
    #[default]
    Ssm,
    /// Power and force limiting: a contact only below the body part's energy limit.
    Pfl,
}

/// A number per body part (speed bound, energy limit).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerPart {
    /// Hands.
    pub hand: f64,
    /// Forearms.
    pub forearm: f64,
    /// Upper arms.
    pub upper_arm: f64,
    /// Torso.
    pub torso: f64,
    /// Head.
    pub head: f64,
}

impl PerPart {
    /// The value for `p`.
    pub fn of(&self, p: Part) -> f64 {
        match p {
            Part::RightHand | Part::LeftHand => self.hand,
            Part::RightForearm | Part::LeftForearm => self.forearm,
            Part::RightUpperArm | Part::LeftUpperArm => self.upper_arm,
            Part::Torso => self.torso,
            Part::Head => self.head,
        }
    }

    fn check(&self, field: &str, positive: bool) -> Result<(), String> {
        for (n, v) in [
            ("hand", self.hand),
            ("forearm", self.forearm),
            ("upper_arm", self.upper_arm),
            ("torso", self.torso),
            ("head", self.head),
        ] {
            let ok = v.is_finite() && if positive { v > 0.0 } else { v >= 0.0 } && v <= 10.0;
            if !ok {
                return Err(format!("{field}.{n} must be in (0, 10], got {v}"));
            }
        }
        Ok(())
    }
}

/// Parameters of the shield (the bridge's `[shield]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ShieldConfig {
    /// Switch (on by default: a bridge without it relies on rules that are not a guarantee).
    pub enabled: bool,
    /// `ssm` or `pfl`.
    pub mode: ShieldMode,
    /// The person's speed bounds (m/s): ISO 13855's 2 m/s for hands and arms, 1.6 m/s (its
    /// walking speed) for the trunk and the head.
    pub speed_mps: PerPart,
    /// Delay between a marker's capture and its time stamp that the stamps do not show (s).
    pub latency_s: f64,
    /// How far a capsule of the estimate may be from the part it encloses (m).
    pub measurement_error_m: f64,
    /// Grown onto every robot capsule (m).
    pub robot_margin_m: f64,
    /// How long the robot may lag its command (s).
    pub robot_lag_s: f64,
    /// Deceleration of the braking trajectory (m/s²; the joints may lower it).
    pub braking_decel: f64,
    /// Jerk of the braking trajectory (m/s³; the joints may lower it).
    pub braking_jerk: f64,
    /// Duration of a time slice (s).
    pub slice_s: f64,
    /// A lost person is kept, growing, at least this long after their last measurement (s).
    pub forget_after_s: f64,
    /// ... and not while the arm stands between the camera and where they were last measured
    /// (within this margin of its capsules, m): a marker the robot hides is still there ...
    pub hidden_margin_m: f64,
    /// ... for at most this much longer (s): a person who left behind the robot's back must not
    /// hold it for ever.
    pub hidden_hold_s: f64,
    /// Where the camera is (base frame, m; not in the bridge's file: the cell's `[perception]`
    /// extrinsics). Without it a lost person is forgotten after `forget_after_s` alone.
    #[serde(skip)]
    pub camera: Option<[f64; 3]>,
    /// Energy limits of a transient contact, PFL mode (J).
    pub energy_limit_j: PerPart,
    /// A body part can be clamped between the robot and the table where the robot's capsule
    /// passes lower over the table than the part's thickness plus this (m): no contact there.
    pub clamp_clearance_m: f64,
    /// Height of the table plane in the base frame (m).
    pub table_z_m: f64,
}

impl Default for ShieldConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            mode: ShieldMode::Ssm,
            speed_mps: PerPart {
                hand: 2.0,
                forearm: 2.0,
                upper_arm: 2.0,
                torso: 1.6,
                head: 1.6,
            },
            latency_s: 0.01,
            measurement_error_m: 0.02,
            robot_margin_m: 0.02,
            robot_lag_s: 0.005,
            braking_decel: 5.0,
            braking_jerk: 1000.0,
            slice_s: 0.01,
            forget_after_s: 1.0,
            hidden_margin_m: 0.05,
            hidden_hold_s: 3.0,
            camera: None,
            energy_limit_j: PerPart {
                hand: 0.49,
                forearm: 1.3,
                upper_arm: 1.5,
                torso: 1.6,
                head: 0.11,
            },
            clamp_clearance_m: 0.05,
            table_z_m: 0.0,
        }
    }
}

impl ShieldConfig {
    /// Check every field; the message names it.
    pub fn validate(&self, limits: &Limits) -> Result<(), String> {
        self.speed_mps.check("shield.speed_mps", true)?;
        self.energy_limit_j.check("shield.energy_limit_j", false)?;
        for (f, v, max) in [
            ("shield.latency_s", self.latency_s, 1.0),
            ("shield.measurement_error_m", self.measurement_error_m, 0.5),
            ("shield.robot_margin_m", self.robot_margin_m, 0.5),
            ("shield.robot_lag_s", self.robot_lag_s, 0.1),
            ("shield.clamp_clearance_m", self.clamp_clearance_m, 1.0),
            ("shield.hidden_margin_m", self.hidden_margin_m, 0.5),
        ] {
            if !(v.is_finite() && (0.0..=max).contains(&v)) {
                return Err(format!("{f} must be in [0, {max}], got {v}"));
            }
        }
        if !(self.table_z_m.is_finite() && self.table_z_m.abs() <= 2.0) {
            return Err(format!(
                "shield.table_z_m must be in [-2, 2] m, got {}",
                self.table_z_m
            ));
        }
        if !(self.braking_decel.is_finite()
            && self.braking_decel >= 0.5
            && self.braking_decel <= limits.a_max)
        {
            return Err(format!(
                "shield.braking_decel must be in [0.5, bridge.limits.a_max = {}] m/s², got {}",
                limits.a_max, self.braking_decel
            ));
        }
        if !(self.braking_jerk.is_finite()
            && self.braking_jerk >= 50.0
            && self.braking_jerk <= limits.j_max)
        {
            return Err(format!(
                "shield.braking_jerk must be in [50, bridge.limits.j_max = {}] m/s³, got {}",
                limits.j_max, self.braking_jerk
            ));
        }
        if !(self.slice_s.is_finite() && (0.002..=0.05).contains(&self.slice_s)) {
            return Err(format!(
                "shield.slice_s must be in [0.002, 0.05] s, got {}",
                self.slice_s
            ));
        }
        // The slowest stop from the bridge's top speed must fit in the slices.
        let stop = limits.v_max / self.braking_decel + self.braking_decel / self.braking_jerk;
        if stop / self.slice_s + 3.0 > MAX_SLICES as f64 {
            return Err(format!(
                "shield.slice_s = {} s is too short for a {stop:.3} s stop in {MAX_SLICES} slices",
                self.slice_s
            ));
        }
        if !(self.hidden_hold_s.is_finite() && (0.0..=60.0).contains(&self.hidden_hold_s)) {
            return Err(format!(
                "shield.hidden_hold_s must be in [0, 60] s, got {}",
                self.hidden_hold_s
            ));
        }
        if !(self.forget_after_s.is_finite() && (0.0..=30.0).contains(&self.forget_after_s)) {
            return Err(format!(
                "shield.forget_after_s must be in [0, 30] s, got {}",
                self.forget_after_s
            ));
        }
        Ok(())
    }
}

/// The person as the shield sees it this cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PersonIn<'a> {
    /// The capsules (none: nobody in view).
    pub body: &'a Body,
    /// When the estimate was made (s).
    pub stamp: f64,
    /// How long before `stamp` its oldest measurement was taken (s).
    pub age_s: f64,
    /// The estimate stream is fresh (the bridge's watchdog).
    pub fresh: bool,
}

/// What the guarantee assumes and how often the shield acted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ShieldCounters {
    /// Cycles checked.
    pub checks: u64,
    /// Cycles whose command was replaced by the verified brake.
    pub braking_cycles: u64,
    /// Entries into braking (from following the command).
    pub interventions: u64,
    /// Cycles without joints or with a singular arm: nothing can be verified, the robot brakes.
    pub unverifiable: u64,
    /// Estimates with a capsule faster than its part's bound (the guarantee assumes none).
    pub over_speed: u64,
    /// Cycles on a stale estimate stream (the reach keeps growing).
    pub stale: u64,
    /// People dropped `forget_after_s` after they were lost (the guarantee assumes they left).
    pub forgotten: u64,
    /// Cycles before any estimate arrived (only standstill accepted).
    pub unknown: u64,
    /// Refused commands by the body part whose reach they met (`body::Part` code order).
    pub refused_by_part: [u64; 8],
    /// Refused commands the joints could not brake within their limits, or too long a brake.
    pub refused_infeasible: u64,
}

/// The person the shield remembers.
#[derive(Debug, Clone, Copy)]
struct Memory {
    body: Body,
    /// When the oldest capsule was measured (s).
    measured_at: f64,
    /// Perception has since reported nobody.
    lost: bool,
}

#[derive(Debug, Clone, Copy, Default)]
struct Sample {
    t: f64,
    p: Vector3<f64>,
    v: Vector3<f64>,
}

/// The shield.
#[derive(Debug, Clone)]
pub struct Shield {
    cfg: ShieldConfig,
    model: ArmModel,
    dynamics: Dynamics,
    /// The start of the last verified braking trajectory and its limits.
    verified: (Motion, Limits),
    /// Following the verified brake (whose current state `verified` then holds).
    braking: bool,
    memory: Option<Memory>,
    /// An estimate has arrived.
    known: bool,
    /// The estimate stream is stale this cycle.
    stale_now: bool,
    last_stamp: f64,
    counters: ShieldCounters,
    last_refusal: Option<Refusal>,
    samples: [Sample; MAX_SLICES + 1],
}

/// Why a command was refused (for tests and logs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Refusal {
    /// Joints unknown or the arm singular.
    Unverifiable,
    /// The person may be anywhere (no estimate yet).
    Unknown,
    /// The braking trajectory does not come to rest in the slices.
    TooLong,
    /// The joints could not follow the braking trajectory within their speed limits.
    Infeasible,
    /// Slice `slice` may touch `part` while the robot moves (above its limit in PFL).
    Reach {
        /// Slice index (0: measured to command).
        slice: usize,
        /// The body part.
        part: Part,
    },
}

impl Shield {
    /// A shield for an arm with `tool`, at rest at `p`.
    pub fn new(cfg: ShieldConfig, model: ArmModel, payload: Payload, p: Vector3<f64>) -> Self {
        Self {
            cfg,
            model,
            dynamics: Dynamics {
                payload,
                ..Dynamics::default()
            },
            verified: (Motion::rest(p), Limits::BRIDGE_DEFAULT),
            braking: false,
            memory: None,
            known: false,
            stale_now: true,
            last_stamp: f64::NEG_INFINITY,
            counters: ShieldCounters::default(),
            last_refusal: None,
            samples: [Sample::default(); MAX_SLICES + 1],
        }
    }

    /// Configuration.
    pub fn config(&self) -> &ShieldConfig {
        &self.cfg
    }

    /// Counters.
    pub fn counters(&self) -> &ShieldCounters {
        &self.counters
    }

    /// Whether the robot follows the verified brake.
    pub fn braking(&self) -> bool {
        self.braking
    }

    /// Take in this cycle's view of the person: the newest estimate, if any has arrived.
    pub fn observe(&mut self, person: Option<&PersonIn<'_>>) {
        let Some(p) = person else {
            if self.known {
                self.counters.stale += 1;
            } else {
                self.counters.unknown += 1;
            }
            self.stale_now = true;
            return;
        };
        self.known = true;
        self.stale_now = !p.fresh;
        if self.stale_now {
            self.counters.stale += 1;
        }
        let new = p.stamp > self.last_stamp;
        self.last_stamp = self.last_stamp.max(p.stamp);
        if !p.body.is_empty() {
            if new
                && p.body
                    .capsules()
                    .iter()
                    .any(|c| c.velocity.norm() > self.cfg.speed_mps.of(c.part))
            {
                self.counters.over_speed += 1;
            }
            // An age that is not a number says nothing of when they were measured: the last
            // person keeps growing rather than being taken as just measured.
            if !(p.age_s.is_finite() && p.stamp.is_finite()) {
                return;
            }
            let age = p.age_s.max(0.0);
            // Even from a stale stream: the reach grows with the time since it was measured.
            self.memory = Some(Memory {
                body: *p.body,
                measured_at: p.stamp - age,
                lost: false,
            });
        } else if p.fresh
            && let Some(m) = &mut self.memory
        {
            m.lost = true;
        }
    }

    /// Drop a person lost for `forget_after_s` unless the arm at `q` hides where they were last
    /// measured from the camera (counted).
    fn forget(&mut self, now: f64, q: Option<&[f64; 7]>) {
        let Some(m) = &self.memory else { return };
        let age = now - m.measured_at;
        if !m.lost || age <= self.cfg.forget_after_s {
            return;
        }
        if let Some(cam) = self.cfg.camera
            && age <= self.cfg.forget_after_s + self.cfg.hidden_hold_s
        {
            let Some(q) = q else { return };
            let cam = Vector3::from(cam);
            let arm = self.model.place(&Joints::from_row_slice(q));
            let hidden = m.body.capsules().iter().any(|c| {
                [c.a, c.b, (c.a + c.b) * 0.5].iter().any(|p| {
                    let sight = Capsule::new(c.part, cam, *p, 0.0);
                    arm.closest_capsule(&sight).arm.gap <= self.cfg.hidden_margin_m
                })
            });
            if hidden {
                return;
            }
        }
        self.memory = None;
        self.counters.forgotten += 1;
    }

    /// The command to send this cycle: `candidate` (the filter's next state from `current`) if
    /// its braking trajectory is verified, else the next step of the last verified brake.
    /// `q` are the measured joints, `map` the bridge's joint map there, `dt` the cycle (s).
    pub fn step(
        &mut self,
        now: f64,
        current: &Motion,
        candidate: &Motion,
        q: Option<&[f64; 7]>,
        map: Option<&JointMap>,
        dt: f64,
    ) -> Motion {
        if self.accepts(now, current, candidate, q, map) {
            *candidate
        } else {
            self.brake(dt)
        }
    }

    /// Whether `candidate` (the filter's next state from `current`) may be sent: its braking
    /// trajectory is verified, and becomes the one to follow if a later command is refused.
    pub fn accepts(
        &mut self,
        now: f64,
        current: &Motion,
        candidate: &Motion,
        q: Option<&[f64; 7]>,
        map: Option<&JointMap>,
    ) -> bool {
        self.counters.checks += 1;
        self.forget(now, q);
        let limits = self.brake_limits(candidate, map);
        match self.verify(now, current, candidate, &limits, q) {
            Ok(()) => {
                self.verified = (*candidate, limits);
                self.braking = false;
                true
            }
            Err(why) => {
                match why {
                    Refusal::Reach { part, .. } => {
                        self.counters.refused_by_part[part.code() as usize] += 1
                    }
                    Refusal::Infeasible | Refusal::TooLong => self.counters.refused_infeasible += 1,
                    _ => {}
                }
                self.last_refusal = Some(why);
                false
            }
        }
    }

    /// The next step (`dt`) of the last verified braking trajectory: the command when nothing
    /// else was accepted this cycle.
    pub fn brake(&mut self, dt: f64) -> Motion {
        if self.last_refusal == Some(Refusal::Unverifiable) {
            self.counters.unverifiable += 1;
        }
        self.counters.braking_cycles += 1;
        if !self.braking {
            self.counters.interventions += 1;
        }
        let (mut m, l) = self.verified;
        let f = brake_filter(&l);
        let steps = ((dt / 1e-3).round() as usize).max(1);
        for _ in 0..steps {
            m = f.step(&m, Target::Stop, 1.0, 1e-3);
        }
        self.braking = true;
        self.verified = (m, l);
        m
    }

    /// Why the last refused command was refused.
    pub fn last_refusal(&self) -> Option<Refusal> {
        self.last_refusal
    }

    /// The braking limits from `m`: the configured ones, less where a joint would saturate
    /// along the velocity.
    fn brake_limits(&self, m: &Motion, map: Option<&JointMap>) -> Limits {
        let (mut a, mut j) = (self.cfg.braking_decel, self.cfg.braking_jerk);
        if let Some(map) = map
            && m.v.norm() > 1e-9
        {
            a = a.min(map.acceleration_along(&m.v)).max(0.5);
            j = j.min(map.jerk_along(&m.v)).max(50.0);
        }
        Limits {
            v_max: Limits::PANDA.v_max,
            a_max: a,
            j_max: j,
        }
    }

    /// Whether `candidate`, then its brake, is safe for the remembered person.
    pub fn verify(
        &mut self,
        now: f64,
        current: &Motion,
        candidate: &Motion,
        limits: &Limits,
        q: Option<&[f64; 7]>,
    ) -> Result<(), Refusal> {
        let still = |m: &Motion| m.v.norm() < 1e-9 && m.a.norm() < 1e-9;
        let moves =
            !(still(candidate) && still(current) && (candidate.p - current.p).norm() < 1e-9);
        if !moves {
            return Ok(()); // standstill is always safe
        }
        // Nobody seen yet, or the stream went stale on "nobody": they could be anywhere.
        if !self.known || (self.stale_now && self.memory.is_none()) {
            return Err(Refusal::Unknown);
        }
        let Some(q) = q.filter(|q| q.iter().all(|v| v.is_finite())) else {
            return Err(Refusal::Unverifiable);
        };
        let Some(mem) = self.memory else {
            return Ok(()); // nobody in the cell
        };
        let n = self.sample(current, candidate, limits)?;
        let cfg = self.cfg;
        // Time from the person's last measurement to now, with what the stamps do not show.
        let since = (now - mem.measured_at).max(0.0) + cfg.latency_s + cfg.robot_lag_s;
        let age = (now - mem.measured_at).max(0.0);
        // The capsules where they were measured.
        let mut centres = [(Vector3::zeros(), Vector3::zeros()); MAX_CAPSULES];
        for (c, o) in mem.body.capsules().iter().zip(centres.iter_mut()) {
            let back = c.velocity * age.min(1.0);
            *o = (c.a - back, c.b - back);
        }
        let mut qk = Joints::from_row_slice(q);
        let mut pfl = PflCache {
            q0: qk,
            base: None,
            inv: [[None; 3]; CAPSULES],
        };
        let mut pk = flange_pose(&qk).translation.vector;
        let mut pose = self.model.place(&qk);
        for k in 0..n {
            let (s0, s1) = (self.samples[k], self.samples[k + 1]);
            let (j, _) = jacobian(&qk);
            let map = elbow_held_map(&j).ok_or(Refusal::Unverifiable)?;
            // The brake must be one the joints can follow: within their speed limits.
            let dq = elbow_held_rates(&map, &s0.v);
            if dq
                .iter()
                .zip(panda::DQ_MAX.iter())
                .any(|(v, m)| v.abs() > *m)
            {
                return Err(Refusal::Infeasible);
            }
            // The first slice starts at the measured joints (where the robot really is).
            let from = if k == 0 { pk } else { s0.p };
            let q_next = qk + elbow_held_rates(&map, &(s1.p - from));
            let next = self.model.place(&q_next);
            let t_end = s1.t;
            // The arm over the slice: each capsule's midpoint segment and grown radius, and a
            // sphere around them all (the broad phase).
            let mut swept = [(Vector3::zeros(), Vector3::zeros(), 0.0); CAPSULES];
            let mut descends = [false; CAPSULES];
            let (mut lo, mut hi) = (
                Vector3::repeat(f64::INFINITY),
                Vector3::repeat(f64::NEG_INFINITY),
            );
            for (i, w) in swept.iter_mut().enumerate() {
                let (a0, b0) = pose.segments[i];
                let (a1, b1) = next.segments[i];
                let sweep = 0.5 * (a1 - a0).norm().max((b1 - b0).norm());
                let (ma, mb) = ((a0 + a1) * 0.5, (b0 + b1) * 0.5);
                *w = (ma, mb, pose.radius[i] + cfg.robot_margin_m + sweep);
                // Coming down: over the slice, or at its start faster than 1 cm/s at an end.
                let (va, vb) = (
                    pose.point_velocity(i, &a0, &dq),
                    pose.point_velocity(i, &b0, &dq),
                );
                descends[i] = (a1.z - a0.z).min(b1.z - b0.z) < -1e-4 || va.z.min(vb.z) < -0.01;
                lo = lo.inf(&ma.inf(&mb));
                hi = hi.sup(&ma.sup(&mb));
            }
            let centre = (lo + hi) * 0.5;
            let ball = swept
                .iter()
                .map(|(a, b, r)| (a - centre).norm().max((b - centre).norm()) + r)
                .fold(0.0, f64::max);
            let mut energy: [Option<f64>; CAPSULES] = [None; CAPSULES];
            for (ci, c) in mem.body.capsules().iter().enumerate() {
                let grow = cfg.measurement_error_m + cfg.speed_mps.of(c.part) * (since + t_end);
                let (ca, cb) = centres[ci];
                let (_, near) = body::geometry::closest_on_segment(&centre, &ca, &cb);
                if (near - centre).norm() - ball - c.radius - grow >= 0.0 {
                    continue;
                }
                for (i, (ma, mb, r)) in swept.iter().enumerate() {
                    let (_, _, x, y) = body::geometry::closest_segments(ma, mb, &ca, &cb);
                    if (y - x).norm() - r - c.radius - grow >= 0.0 {
                        continue;
                    }
                    // Room under the robot's capsule over this slice for a part to be squeezed,
                    // if it comes down on it.
                    let room = if descends[i] {
                        ma.z.min(mb.z) - r - cfg.table_z_m
                    } else {
                        f64::INFINITY
                    };
                    if !self.contact_allowed(
                        c,
                        room,
                        i,
                        &pose,
                        &map,
                        &[s0.v, current.v],
                        k,
                        &mut pfl,
                        &mut energy,
                    ) {
                        return Err(Refusal::Reach {
                            slice: k,
                            part: c.part,
                        });
                    }
                }
            }
            qk = q_next;
            pose = next;
            pk = s1.p;
        }
        Ok(())
    }

    /// PFL: whether capsule `link` of the robot at `pose` may touch `c` at its slice's speed:
    /// the largest contact energy at the capsule's ends and middle (the speed of a rigid
    /// segment's points is largest at an end), once per capsule and slice. A capsule touches
    /// along its surface normal `n`, and at the surface point `x + r n` both the normal speed
    /// and `nᵀ Λ⁻¹ n` are the axis point's (the link's rotation adds only tangential speed, and
    /// `J_ω` drops out of `J(x + r n)ᵀ n`), so the axis points bound the surface's energy. The inertia is the
    /// measured configuration's (the brake moves the arm by centimetres), with
    /// [`PFL_INERTIA_MARGIN`] on the energy for the change.
    #[allow(clippy::too_many_arguments)]
    fn contact_allowed(
        &self,
        c: &Capsule,
        room: f64,
        link: usize,
        pose: &ArmPose,
        map: &nalgebra::Matrix6x3<f64>,
        speeds: &[Vector3<f64>; 2],
        slice: usize,
        pfl: &mut PflCache,
        energy: &mut [Option<f64>; CAPSULES],
    ) -> bool {
        if self.cfg.mode != ShieldMode::Pfl || c.part == Part::Head {
            return false;
        }
        // Where the robot passes over the table lower than the part is thick, it can squeeze it.
        if room < 2.0 * c.radius + self.cfg.clamp_clearance_m {
            return false;
        }
        let limit = self.cfg.energy_limit_j.of(c.part) / PFL_INERTIA_MARGIN;
        if let Some(e) = energy[link] {
            return e <= limit;
        }
        let (frames, chol, at) = match &pfl.base {
            Some(b) => b,
            None => {
                let m = self.dynamics.mass_matrix(&pfl.q0);
                let Some(chol) = m.cholesky() else {
                    return false;
                };
                pfl.base.insert((
                    panda::kinematics::joint_frames(&pfl.q0),
                    chol,
                    self.model.place(&pfl.q0),
                ))
            }
        };
        let moved = self.model.capsules[link].body;
        let (a0, b0) = at.segments[link];
        let (a, b) = pose.segments[link];
        let points = [(a0, a), (b0, b), ((a0 + b0) * 0.5, (a + b) * 0.5)];
        // The first slice's speed is the larger of the command's and the previous one's.
        let vs: &[Vector3<f64>] = if slice == 0 { speeds } else { &speeds[..1] };
        let mut worst: f64 = 0.0;
        for (k, (p0, p)) in points.iter().enumerate() {
            let inv = *pfl.inv[link][k]
                .get_or_insert_with(|| panda::dynamics::inverse_inertia(frames, chol, moved, p0));
            for v in vs {
                let dq = elbow_held_rates(map, v);
                let vp = pose.point_velocity(link, p, &dq);
                worst = worst.max(contact_energy(&inv, &vp));
            }
        }
        energy[link] = Some(worst);
        worst <= limit
    }

    /// Samples of the trajectory: the measured state, the command, then the brake every
    /// `slice_s` until rest. The number of slices (samples less one).
    fn sample(
        &mut self,
        current: &Motion,
        candidate: &Motion,
        limits: &Limits,
    ) -> Result<usize, Refusal> {
        let f = brake_filter(limits);
        let every = ((self.cfg.slice_s / 1e-3).round() as usize).max(1);
        self.samples[0] = Sample {
            t: 0.0,
            p: current.p,
            v: current.v,
        };
        let dt = 1e-3;
        self.samples[1] = Sample {
            t: dt,
            p: candidate.p,
            v: candidate.v,
        };
        let mut n = 1;
        let mut m = *candidate;
        let mut t = dt;
        let mut step = 0;
        while !(m.v == Vector3::zeros() && m.a == Vector3::zeros()) {
            m = f.step(&m, Target::Stop, 1.0, dt);
            t += dt;
            step += 1;
            if step % every == 0 || (m.v == Vector3::zeros() && m.a == Vector3::zeros()) {
                n += 1;
                if n > MAX_SLICES {
                    return Err(Refusal::TooLong);
                }
                self.samples[n] = Sample { t, p: m.p, v: m.v };
            }
        }
        Ok(n)
    }
}

/// The energy of a PFL contact is compared with the part's limit divided by this: the inertia
/// is taken at the measured configuration for the whole brake.
pub const PFL_INERTIA_MARGIN: f64 = 1.1;

/// The joint frames, `M`'s Cholesky factor and the arm at one configuration.
type PflBase = (
    [nalgebra::Isometry3<f64>; 8],
    nalgebra::Cholesky<f64, nalgebra::Const<7>>,
    ArmPose,
);

/// The inertia at the measured configuration, for PFL: the joint frames, `M`'s Cholesky
/// factor, the arm placed there, and each capsule's `Λ⁻¹` at its ends and middle.
struct PflCache {
    q0: Joints,
    base: Option<PflBase>,
    inv: [[Option<Matrix3<f64>>; 3]; CAPSULES],
}

/// The filter that brakes within `l`.
fn brake_filter(l: &Limits) -> SecondOrderFilter {
    SecondOrderFilter {
        omega: 40.0,
        limits: *l,
    }
}
