//! The 1 kHz bridge cycle (read → update → write): newest setpoint in, validated and clamped;
//! watchdog on the setpoint and obstacle streams; the ISO/TS 15066 monitor; the
//! limit-respecting filter; a finite command out. Pure: time is passed in. Allocates nothing.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use panda::arm::{ArmModel, ArmPose, FLANGE_CAPSULE};
use panda::to_matrix;
use serde::{Deserialize, Serialize};

use crate::joints::JointMap;
use crate::limits::{Bounds, Limits, Motion, SecondOrderFilter, Target};
use crate::ruckig_filter::RuckigFilter;
use crate::shield::{PersonIn, Shield, ShieldConfig};
use crate::ssm::{Contacts, SsmConfig, SsmVerdict};

/// Which setpoint filter the bridge runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum FilterKind {
    /// The critically damped second-order filter with clamps ([`SecondOrderFilter`]).
    #[default]
    SecondOrder,
    /// Ruckig, jerk-limited and time-optimal ([`RuckigFilter`]).
    Ruckig,
}

/// Bridge parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BridgeConfig {
    /// Setpoint filter.
    pub filter: FilterKind,
    /// Natural frequency of the second-order filter (rad/s).
    pub omega: f64,
    /// Limits of the commanded translation.
    pub limits: Limits,
    /// The limits must stay at most `(1 − panda_margin)` of the Panda's.
    pub panda_margin: f64,
    /// Map each cycle's command through the Jacobian at the measured joints and keep every
    /// joint's velocity, acceleration and jerk within `joint_margin` of its limit.
    pub joint_aware: bool,
    /// Fraction of the joint limits the command may use (joint-aware).
    pub joint_margin: f64,
    /// A setpoint older than this triggers the watchdog (s).
    pub setpoint_timeout_s: f64,
    /// An obstacle estimate older than this triggers the watchdog (s).
    pub obstacle_timeout_s: f64,
    /// Speed and separation monitoring.
    pub ssm: SsmConfig,
    /// The verified braking check under everything else (`crate::shield`).
    pub shield: ShieldConfig,
    /// With a hand tracked nearer than this to the command, the command never moves towards
    /// it (m; 0 switches the rule off): the last, 1 kHz line of ISO/TS 15066's rule that the
    /// robot must not close in on a person.
    pub guard_m: f64,
    /// The tool on the flange, for the whole-arm distance (not in the bridge's file: it is the
    /// cell's `[robot]`).
    #[serde(skip)]
    pub tool: panda::arm::Tool,
    /// The workspace box setpoints are clamped into and the command brakes before (not in the
    /// bridge's file: it is the cell's `[workspace]`, the planner's too).
    #[serde(skip)]
    pub workspace: panda::Workspace,
}

impl Default for BridgeConfig {
    fn default() -> Self {
        Self {
            filter: FilterKind::SecondOrder,
            omega: 40.0,
            limits: Limits::BRIDGE_DEFAULT,
            panda_margin: 0.5,
            joint_aware: true,
            joint_margin: 0.6,
            setpoint_timeout_s: 0.05,
            obstacle_timeout_s: 0.5,
            ssm: SsmConfig::default(),
            shield: ShieldConfig::default(),
            guard_m: 0.13,
            tool: panda::arm::Tool::default(),
            workspace: panda::Workspace::default(),
        }
    }
}

impl BridgeConfig {
    /// Check every field; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.omega.is_finite() && self.omega > 0.0) {
            return Err("bridge.omega must be > 0".into());
        }
        if !(0.0..1.0).contains(&self.panda_margin) {
            return Err(format!(
                "bridge.panda_margin must be in [0, 1), got {}",
                self.panda_margin
            ));
        }
        if !(self.joint_margin > 0.0 && self.joint_margin <= 1.0) {
            return Err(format!(
                "bridge.joint_margin must be in (0, 1], got {}",
                self.joint_margin
            ));
        }
        self.limits.check_within_panda(self.panda_margin)?;
        if !(self.guard_m.is_finite() && (0.0..=1.0).contains(&self.guard_m)) {
            return Err(format!(
                "bridge.guard_m must be in [0, 1] m, got {}",
                self.guard_m
            ));
        }
        // Bounded: a watchdog that waits longer than this is off.
        for (f, v, max) in [
            ("bridge.setpoint_timeout_s", self.setpoint_timeout_s, 0.5),
            ("bridge.obstacle_timeout_s", self.obstacle_timeout_s, 2.0),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= max) {
                return Err(format!("{f} must be in (0, {max}] s, got {v}"));
            }
        }
        self.workspace.validate()?;
        self.shield.validate(&self.limits)?;
        self.ssm.validate()
    }
}

/// A planner setpoint as the bridge receives it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SetpointIn {
    /// When the planner produced it (s).
    pub stamp: f64,
    /// Position (m).
    pub position: Vector3<f64>,
    /// Velocity (m/s).
    pub velocity: Vector3<f64>,
}

/// The obstacle stream as the bridge receives it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObstacleIn {
    /// When perception produced it (s).
    pub stamp: f64,
    /// Hand position if a hand is tracked (m).
    pub hand: Option<Vector3<f64>>,
    /// The person's capsules around it (`docs/design.md` §11); empty: the hand's sphere
    /// (`ssm.hand_radius_m`) alone.
    pub body: body::Body,
    /// How long before `stamp` the oldest measurement the person's capsules rest on was taken
    /// (s; the shield's reach grows from it).
    pub age_s: f64,
}

/// Why the bridge is not tracking.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Following the planner.
    Tracking,
    /// Setpoints stale: controlled stop.
    StaleSetpoint,
    /// Obstacle stream stale: controlled stop.
    StaleObstacle,
    /// Inside the protective separation: controlled stop.
    ProtectiveStop,
    /// The shield refused the command: following the last verified braking trajectory.
    ShieldBrake,
}

/// What the bridge counted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct BridgeCounters {
    /// Cycles run.
    pub cycles: u64,
    /// Setpoints refused as non-finite.
    pub rejected_non_finite: u64,
    /// Setpoints clamped into the workspace.
    pub clamped_workspace: u64,
    /// Entries into a watchdog stop.
    pub watchdog_stops: u64,
    /// Entries into a protective stop.
    pub protective_stops: u64,
    /// Commands that would not have been finite (must stay 0; the last command is held).
    pub non_finite_commands: u64,
    /// Cycles without a joint map (no joints measured, or a singular arm): the robot is
    /// braked to rest within the Cartesian limits.
    pub no_joint_map: u64,
    /// Cycles in which a hand inside `guard_m` kept the command from moving towards it.
    pub guarded: u64,
}

/// Output of one cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BridgeOutput {
    /// `O_T_EE_c`, column-major, for the backend.
    pub o_t_ee: [f64; 16],
    /// Commanded translation state.
    pub motion: Motion,
    /// Mode this cycle.
    pub mode: Mode,
    /// The monitor's verdict, when enabled and a hand is tracked.
    pub ssm: Option<SsmVerdict>,
    /// The shield's factor on the speed: 1, [`SHIELD_SLOW`] when only a slower command was
    /// verified, 0 on its brake.
    pub shield_scale: f64,
}

/// When the shield refuses the filter's command, the bridge offers it the command at this
/// fraction of the speed limit before it brakes: near a person the robot slows on a verified
/// trajectory rather than stopping and starting.
pub const SHIELD_SLOW: f64 = 0.25;

impl BridgeOutput {
    /// The factor on the planner's speed the bridge's safety layers ask for: the monitor's
    /// times the shield's.
    pub fn speed_scale(&self) -> f64 {
        self.ssm.map_or(1.0, |v| v.speed_scale) * self.shield_scale
    }
}

/// The bridge.
#[derive(Debug)]
pub struct Bridge {
    cfg: BridgeConfig,
    filter: SecondOrderFilter,
    ruckig: Option<Box<RuckigFilter>>,
    joints: Option<JointMap>,
    orientation: UnitQuaternion<f64>,
    motion: Motion,
    setpoint: Option<SetpointIn>,
    counters: BridgeCounters,
    shield: Box<Shield>,
    out: BridgeOutput,
}

impl Bridge {
    /// A bridge at rest at the robot's measured pose (its orientation is held).
    pub fn new(cfg: BridgeConfig, measured: &Isometry3<f64>) -> Result<Self, String> {
        cfg.validate()?;
        let motion = Motion::rest(measured.translation.vector);
        let filter = SecondOrderFilter {
            omega: cfg.omega,
            limits: cfg.limits,
        };
        Ok(Self {
            ruckig: (cfg.filter == FilterKind::Ruckig)
                .then(|| Box::new(RuckigFilter::new(filter, 1e-3))),
            filter,
            joints: None,
            orientation: measured.rotation,
            motion,
            setpoint: None,
            counters: BridgeCounters::default(),
            shield: Box::new(Shield::new(
                cfg.shield,
                ArmModel::with(cfg.tool),
                if cfg.tool.length_m > 0.0 {
                    panda::dynamics::Payload::FRANKA_HAND
                } else {
                    panda::dynamics::Payload::NONE
                },
                measured.translation.vector,
            )),
            out: BridgeOutput {
                o_t_ee: to_matrix(measured),
                motion,
                mode: Mode::StaleSetpoint,
                ssm: None,
                shield_scale: 1.0,
            },
            cfg,
        })
    }

    /// Configuration.
    pub fn config(&self) -> &BridgeConfig {
        &self.cfg
    }

    /// Counters.
    pub fn counters(&self) -> &BridgeCounters {
        &self.counters
    }

    /// The shield (its counters; it acts only when `shield.enabled`).
    pub fn shield(&self) -> &Shield {
        &self.shield
    }

    /// Cycles in which Ruckig refused its input and the second-order filter stepped instead.
    pub fn ruckig_fallbacks(&self) -> u64 {
        self.ruckig.as_ref().map_or(0, |r| r.fallbacks())
    }

    /// The last output.
    pub fn last(&self) -> &BridgeOutput {
        &self.out
    }

    /// The joint map of the last cycle (joint-aware, when the joints were known).
    pub fn joint_map(&self) -> Option<&JointMap> {
        self.joints.as_ref()
    }

    /// The separation monitor's verdict for the whole arm (`arm`, at the measured joints; its
    /// closest point's speed from the commanded velocity through the joint map, or the
    /// commanded velocity itself when there is no map, `joint_aware = false`), or without
    /// joints for the commanded point with the flange's capsule.
    fn monitor(
        &self,
        person: Option<&body::Body>,
        arm: Option<&(ArmPose, Contacts)>,
    ) -> Option<SsmVerdict> {
        let b = person.filter(|_| self.cfg.ssm.enabled)?;
        let (p, v) = (&self.motion.p, &self.motion.v);
        Some(match arm {
            Some((a, contacts)) => {
                let dq = self.joints.as_ref().map(|m| m.joint_rates(v));
                self.cfg.ssm.evaluate_contacts(contacts, a, dq.as_ref(), v)
            }
            None => {
                let model = ArmModel::with(self.cfg.tool);
                self.cfg
                    .ssm
                    .evaluate_body_robot(b, &model, None, None, p, v)
            }
        })
    }

    /// The guard's direction: with a hand inside `guard_m` of the flange (or, where the joints
    /// are known, inside the same distance of the whole arm: a gap of `guard_m` less the hand's
    /// and the flange capsule's radii), the unit direction of flange velocity that would move
    /// the arm's nearest point towards it. The command's component along it is braked away.
    fn no_approach(
        &self,
        person: Option<&body::Body>,
        arm: Option<&(ArmPose, Contacts)>,
    ) -> Option<Vector3<f64>> {
        let b = person?;
        let hand_r = self.cfg.ssm.hand_radius_m;
        if let (Some((arm, contacts)), Some(map)) = (arm, self.joints.as_ref()) {
            // The body capsule nearest the arm (surface to surface).
            let c = contacts
                .iter()
                .flatten()
                .min_by(|x, y| x.gap.total_cmp(&y.gap))?;
            if c.gap >= self.cfg.guard_m - hand_r - arm.radius[FLANGE_CAPSULE] {
                return None;
            }
            // n · v_closest is linear in the flange velocity: its gradient, axis by axis.
            let g = Vector3::from_fn(|k, _| {
                let rates = map.joint_rates(&Vector3::ith(k, 1.0));
                arm.point_velocity(c.link, &c.surface_point, &rates)
                    .dot(&c.normal)
            });
            return (g.norm() > 1e-9).then(|| g.normalize());
        }
        // The flange alone: the nearest capsule's axis, less how much wider than the hand's
        // sphere the part is.
        let (d, e) = b
            .capsules()
            .iter()
            .map(|c| {
                let (_, x) = body::geometry::closest_on_segment(&self.motion.p, &c.a, &c.b);
                let e = x - self.motion.p;
                (e.norm() - (c.radius - hand_r).max(0.0), e)
            })
            .min_by(|x, y| x.0.total_cmp(&y.0))?;
        (e.norm() > 1e-9 && d < self.cfg.guard_m).then(|| e.normalize())
    }

    fn accept(&mut self, sp: &SetpointIn) {
        let finite = sp.stamp.is_finite()
            && sp
                .position
                .iter()
                .chain(sp.velocity.iter())
                .all(|v| v.is_finite());
        if !finite {
            self.counters.rejected_non_finite += 1;
            return;
        }
        if self.setpoint.is_some_and(|s| sp.stamp < s.stamp) {
            return; // older than what we have
        }
        let clamped = self.cfg.workspace.clamp(&sp.position);
        let mut s = *sp;
        if clamped != sp.position {
            self.counters.clamped_workspace += 1;
            s.position = clamped;
            s.velocity = Vector3::zeros();
        }
        self.setpoint = Some(s);
    }

    /// One 1 ms cycle at time `now` with the newest setpoint and obstacle messages (if any)
    /// and the robot's last measured joints (joint-aware limits; without them the robot is
    /// braked to rest).
    pub fn cycle(
        &mut self,
        now: f64,
        setpoint: Option<&SetpointIn>,
        obstacle: Option<&ObstacleIn>,
        joints: Option<&[f64; 7]>,
        dt: f64,
    ) -> &BridgeOutput {
        self.counters.cycles += 1;
        if let Some(sp) = setpoint {
            self.accept(sp);
        }
        let stale_sp = self
            .setpoint
            .is_none_or(|s| now - s.stamp > self.cfg.setpoint_timeout_s);
        let stale_obs = obstacle
            .is_none_or(|o| !o.stamp.is_finite() || now - o.stamp > self.cfg.obstacle_timeout_s);
        let map = if self.cfg.joint_aware {
            let prev = self.joints.take();
            joints
                .filter(|q| q.iter().all(|v| v.is_finite()))
                .and_then(|q| {
                    JointMap::new(q, self.cfg.joint_margin, prev.as_ref(), &self.motion.v, dt)
                })
        } else {
            None
        };
        let unmapped = self.cfg.joint_aware && map.is_none();
        if unmapped {
            self.counters.no_joint_map += 1;
        }
        self.joints = map;
        // The person and, where there is one and the joints are known, the arm placed once for
        // the monitor and the guard.
        let person = obstacle.and_then(|o| self.cfg.ssm.person(&o.body, o.hand.as_ref()));
        let arm = person
            .as_ref()
            .and(joints)
            .filter(|q| q.iter().all(|v| v.is_finite()))
            .map(|q| {
                ArmModel::with(self.cfg.tool).place(&panda::kinematics::Joints::from_row_slice(q))
            });
        // The arm's closest point to each of the person's capsules, once for both.
        let arm = arm.zip(person.as_ref()).map(|(a, b)| {
            let c = crate::ssm::arm_contacts(b, &a);
            (a, c)
        });
        let ssm = self.monitor(person.as_ref(), arm.as_ref());
        let mut mode = if stale_sp {
            Mode::StaleSetpoint
        } else if stale_obs {
            Mode::StaleObstacle
        } else if ssm.is_some_and(|v| v.protective_stop) {
            Mode::ProtectiveStop
        } else {
            Mode::Tracking
        };
        if mode != self.out.mode {
            match mode {
                Mode::StaleSetpoint | Mode::StaleObstacle if self.out.mode == Mode::Tracking => {
                    self.counters.watchdog_stops += 1
                }
                Mode::ProtectiveStop => self.counters.protective_stops += 1,
                _ => {}
            }
        }
        let target = match (mode, self.setpoint) {
            (Mode::Tracking, Some(s)) if !unmapped => Target::Track(s.position, s.velocity),
            _ => Target::Stop,
        };
        let scale = ssm.map_or(1.0, |v| v.speed_scale);
        let no_approach = self.no_approach(person.as_ref(), arm.as_ref());
        if no_approach.is_some() {
            self.counters.guarded += 1;
        }
        let bounds = Bounds {
            joints: self.joints.as_ref(),
            workspace: Some(&self.cfg.workspace),
            no_approach: no_approach.as_ref(),
        };
        let next = match self.ruckig.as_mut() {
            Some(r) => r.step(&self.motion, target, scale, self.joints.as_ref(), dt),
            None => self
                .filter
                .step_within(&self.motion, target, scale, &bounds, dt),
        };
        // The shield under everything: the command only if its brake is verified; else the
        // same command slowed; else the verified brake.
        let mut shield_scale = 1.0;
        let next = if self.cfg.shield.enabled {
            let empty = body::Body::EMPTY;
            let seen = obstacle.map(|o| PersonIn {
                body: person.as_ref().unwrap_or(&empty),
                stamp: o.stamp,
                age_s: o.age_s,
                fresh: !stale_obs,
            });
            self.shield.observe(seen.as_ref());
            let q = joints.filter(|q| q.iter().all(|v| v.is_finite()));
            let map = self.joints.as_ref();
            if self.shield.accepts(now, &self.motion, &next, q, map) {
                next
            } else {
                let slow = (self.ruckig.is_none() && matches!(target, Target::Track(..)))
                    .then(|| {
                        self.filter.step_within(
                            &self.motion,
                            target,
                            scale * SHIELD_SLOW,
                            &bounds,
                            dt,
                        )
                    })
                    .filter(|s| self.shield.accepts(now, &self.motion, s, q, map));
                match slow {
                    Some(s) => {
                        shield_scale = SHIELD_SLOW;
                        s
                    }
                    None => {
                        shield_scale = 0.0;
                        if mode == Mode::Tracking {
                            mode = Mode::ShieldBrake;
                        }
                        self.shield.brake(dt)
                    }
                }
            }
        } else {
            next
        };
        if next
            .p
            .iter()
            .chain(next.v.iter())
            .chain(next.a.iter())
            .all(|v| v.is_finite())
        {
            self.motion = next;
        } else {
            // Cannot happen with finite inputs; hold the last command rather than send garbage.
            self.counters.non_finite_commands += 1;
            self.motion = Motion::rest(self.motion.p);
        }
        self.out = BridgeOutput {
            o_t_ee: to_matrix(&Isometry3::from_parts(
                Translation3::from(self.motion.p),
                self.orientation,
            )),
            motion: self.motion,
            mode,
            ssm,
            shield_scale,
        };
        &self.out
    }
}
