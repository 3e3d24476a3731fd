//! A simulated Panda behind a Cartesian pose interface stepped at 1 kHz, modelled on libfranka
//! 0.9.2 and the robot's own checks.
//!
//! Per cycle: (1) the command (a column-major 4×4 `O_T_EE_c`, as libfranka's `CartesianPose`)
//! must be finite and a valid frame; the first command of a motion must be the current pose;
//! (2) optional first-order low-pass (libfranka's `cartesianLowpassFilter`, default 100 Hz);
//! (3) optional rate limiter (libfranka's `limitRate`: jerk clamped by norm, then acceleration,
//! then velocity, for translation and rotation); (4) the controller's checks on backward
//! differences of the commanded pose (velocity, acceleration, jerk); (5) inverse kinematics
//! (elbow = joint 3 held at the commanded or the starting value) and the joint position,
//! velocity, acceleration and jerk checks. A failed check aborts the motion with libfranka's
//! error name; the robot stays where it was until [`SimPanda::recover`].
//!
//! The joints track the IK solution exactly (an ideal joint controller). A cycle without a
//! command (a lost packet) extrapolates the last commanded velocity (and, with
//! `carry_acceleration`, its acceleration); more than
//! `max_missed_cycles` in a row raise `communication_constraints_violation`.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use panda::kinematics::{IkSettings, Joints, flange_pose, solve_ik};
use panda::{
    CYCLE_S, DDDQ_MAX, DDQ_MAX, DOF, DQ_MAX, Q_HOME, Q_MAX, Q_MIN, ROT_LIMITS, TRANS_LIMITS,
};
use panda::{PandaError, from_matrix};

/// Settings of the simulated controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PandaConfig {
    /// Low-pass cut-off (Hz); `None` switches the filter off.
    pub lowpass_cutoff_hz: Option<f64>,
    /// libfranka's rate limiter on the command.
    pub rate_limiter: bool,
    /// Tolerance of the start-pose check (m, and rad for the rotation).
    pub start_pose_tolerance: f64,
    /// Consecutive cycles without a command before `communication_constraints_violation`.
    pub max_missed_cycles: u32,
    /// A lost command is carried on at the commanded velocity and acceleration (`true`) or at
    /// the velocity alone (`false`, the default). How the real robot carries it on is not
    /// published; with the acceleration, one missed cycle while the arm brakes or accelerates
    /// at the bridge's limits stays below the robot's jerk limit (the fake Panda's choice).
    pub carry_acceleration: bool,
    /// Initial joint positions.
    pub q_initial: [f64; DOF],
    /// Inverse kinematics settings.
    pub ik: IkSettings,
}

impl Default for PandaConfig {
    fn default() -> Self {
        Self {
            lowpass_cutoff_hz: Some(100.0),
            rate_limiter: false,
            start_pose_tolerance: 1e-3,
            max_missed_cycles: 20,
            carry_acceleration: false,
            q_initial: Q_HOME,
            ik: IkSettings::default(),
        }
    }
}

/// A point the arm cannot reach with the ready pose's orientation.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("the point ({:.4}, {:.4}, {:.4}) m is out of the robot's reach", .0[0], .0[1], .0[2])]
pub struct OutOfReach(pub [f64; 3]);

impl PandaConfig {
    /// A Panda resting where `task` starts ([`planner::TaskConfig::start_point`]): how every
    /// simulated robot (the cell, the lockstep engine, the fake Panda, the bridge's
    /// `internal-sim`) starts a run.
    pub fn at_task_start(task: &planner::TaskConfig) -> anyhow::Result<Self> {
        let p = task.start_point()?;
        Ok(Self::resting_at(&p)?)
    }

    /// A Panda resting with its flange at `p` and the ready pose's orientation (pointing down),
    /// the joints found by inverse kinematics walked from the ready pose in 1 mm steps so that
    /// the solution stays on the ready pose's branch.
    pub fn resting_at(p: &Vector3<f64>) -> Result<Self, OutOfReach> {
        let home = Joints::from_row_slice(&Q_HOME);
        let ready = flange_pose(&home);
        let target = Isometry3::from_parts(Translation3::from(*p), ready.rotation);
        let mut q = home;
        let steps = ((p - ready.translation.vector).norm() / 1e-3)
            .ceil()
            .max(1.0) as usize;
        for k in 1..=steps {
            let x = k as f64 / steps as f64;
            let via = Isometry3::from_parts(
                Translation3::from(ready.translation.vector.lerp(p, x)),
                ready.rotation,
            );
            q = solve_ik(&via, &q, Some(0.0), &IkSettings::default()).q;
        }
        let sol = solve_ik(
            &target,
            &q,
            Some(0.0),
            &IkSettings {
                max_iterations: 50,
                ..IkSettings::default()
            },
        );
        if sol.position_error > 1e-6 {
            return Err(OutOfReach([p.x, p.y, p.z]));
        }
        let mut q_initial = [0.0; DOF];
        q_initial.copy_from_slice(sol.q.as_slice());
        Ok(Self {
            q_initial,
            ..Self::default()
        })
    }
}

/// The measured state, as libfranka's `RobotState` reports it (the parts we simulate).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PandaState {
    /// Joint positions (rad).
    pub q: Joints,
    /// Joint velocities (rad/s).
    pub dq: Joints,
    /// Joint accelerations (rad/s²).
    pub ddq: Joints,
    /// Measured flange pose in the base frame.
    pub o_t_ee: Isometry3<f64>,
    /// Last commanded (filtered, limited) pose.
    pub o_t_ee_c: Isometry3<f64>,
    /// Commanded translational velocity (m/s).
    pub o_dp_ee_c: Vector3<f64>,
    /// Commanded translational acceleration (m/s²).
    pub o_ddp_ee_c: Vector3<f64>,
    /// The error that aborted the motion, if any.
    pub last_error: Option<PandaError>,
    /// 1 ms cycles stepped.
    pub cycle: u64,
    /// A motion is running (started and not aborted).
    pub motion_running: bool,
}

#[derive(Debug, Clone, Copy)]
struct Derivs {
    v: Vector3<f64>,
    a: Vector3<f64>,
}

/// The simulated Panda.
#[derive(Debug, Clone)]
pub struct SimPanda {
    cfg: PandaConfig,
    state: PandaState,
    trans: Derivs,
    rot: Derivs,
    ddq_prev: Joints,
    missed: u32,
    elbow: f64,
}

/// libfranka's `limitRate` on one group (translation or rotation): jerk clamped by norm, then
/// acceleration, then velocity. Returns the limited velocity.
fn limit_rate(limits: [f64; 3], v_cmd: Vector3<f64>, last: &Derivs) -> Vector3<f64> {
    let clamp = |x: Vector3<f64>, max: f64| {
        let n = x.norm();
        if n > max { x * (max / n) } else { x }
    };
    let jerk = ((v_cmd - last.v) / CYCLE_S - last.a) / CYCLE_S;
    let jerk = clamp(jerk, limits[2]);
    let acc = clamp(last.a + jerk * CYCLE_S, limits[1]);
    clamp(last.v + acc * CYCLE_S, limits[0])
}

impl SimPanda {
    /// A Panda at rest at `cfg.q_initial`.
    pub fn new(cfg: PandaConfig) -> Self {
        let q = Joints::from_row_slice(&cfg.q_initial);
        let pose = flange_pose(&q);
        let zero = Derivs {
            v: Vector3::zeros(),
            a: Vector3::zeros(),
        };
        Self {
            state: PandaState {
                q,
                dq: Joints::zeros(),
                ddq: Joints::zeros(),
                o_t_ee: pose,
                o_t_ee_c: pose,
                o_dp_ee_c: Vector3::zeros(),
                o_ddp_ee_c: Vector3::zeros(),
                last_error: None,
                cycle: 0,
                motion_running: false,
            },
            trans: zero,
            rot: zero,
            ddq_prev: Joints::zeros(),
            missed: 0,
            elbow: q[2],
            cfg,
        }
    }

    /// The measured state.
    pub fn state(&self) -> &PandaState {
        &self.state
    }

    /// The configuration.
    pub fn config(&self) -> &PandaConfig {
        &self.cfg
    }

    /// Clear an error (libfranka's `automaticErrorRecovery`); the robot is at rest where it
    /// stopped, and the next command starts a new motion.
    pub fn recover(&mut self) {
        self.state.last_error = None;
        self.state.motion_running = false;
        self.state.dq = Joints::zeros();
        self.state.ddq = Joints::zeros();
        self.ddq_prev = Joints::zeros();
        self.trans = Derivs {
            v: Vector3::zeros(),
            a: Vector3::zeros(),
        };
        self.rot = self.trans;
        self.state.o_t_ee_c = self.state.o_t_ee;
        self.state.o_dp_ee_c = Vector3::zeros();
        self.state.o_ddp_ee_c = Vector3::zeros();
        self.missed = 0;
    }

    /// The command stream ended (its sender died; a new one begins): the robot ends the motion
    /// at rest where it stands, as a real Panda stops when its packets cease, and the next
    /// command starts a new motion. An error in force stays. (A real Panda also reports
    /// `communication_constraints_violation`, which the bridge recovers; the simulation keeps
    /// the takeover clean so that the run's limit count stays the commanded stream's.)
    pub fn stream_lost(&mut self) {
        if self.state.last_error.is_none() {
            self.recover();
        }
    }

    /// End the motion at rest (libfranka's `MotionFinished`); the next command starts anew.
    pub fn finish_motion(&mut self) {
        self.state.motion_running = false;
    }

    /// A reflex raised by the robot itself (a collision, a safety function): the motion aborts
    /// with `e` as if one of the checks had failed, the arm at rest where it is.
    pub fn raise(&mut self, e: PandaError) {
        let _ = self.abort(e);
    }

    fn abort(&mut self, e: PandaError) -> Result<&PandaState, PandaError> {
        self.state.last_error = Some(e);
        self.state.motion_running = false;
        self.state.dq = Joints::zeros();
        self.state.ddq = Joints::zeros();
        Err(e)
    }

    /// One 1 ms cycle. `command` is `O_T_EE_c` (column-major 4×4) with an optional elbow (joint
    /// 3 position); `None` is a cycle whose packet was lost.
    pub fn step(
        &mut self,
        command: Option<(&[f64; 16], Option<f64>)>,
    ) -> Result<&PandaState, PandaError> {
        self.state.cycle += 1;
        if let Some(e) = self.state.last_error {
            return Err(e);
        }
        let (target, checked) = match command {
            None => {
                if !self.state.motion_running {
                    return Ok(&self.state);
                }
                self.missed += 1;
                if self.missed > self.cfg.max_missed_cycles {
                    return self.abort(PandaError::CommunicationConstraints);
                }
                // Carry the commanded velocity (and acceleration) on for the lost cycle.
                let last = self.state.o_t_ee_c;
                let k = if self.cfg.carry_acceleration {
                    CYCLE_S
                } else {
                    0.0
                };
                let v = self.trans.v + self.trans.a * k;
                let w = (self.rot.v + self.rot.a * k) * CYCLE_S;
                let pose = Isometry3::from_parts(
                    Translation3::from(last.translation.vector + v * CYCLE_S),
                    UnitQuaternion::from_scaled_axis(w) * last.rotation,
                );
                (pose, false)
            }
            Some((m, elbow)) => {
                self.missed = 0;
                let pose = match from_matrix(m) {
                    Ok(p) => p,
                    Err(e) => return self.abort(e),
                };
                if let Some(e) = elbow {
                    if !e.is_finite() {
                        return self.abort(PandaError::NonFiniteCommand);
                    }
                    self.elbow = e;
                }
                if !self.state.motion_running {
                    let dp =
                        (pose.translation.vector - self.state.o_t_ee.translation.vector).norm();
                    let dr = pose.rotation.angle_to(&self.state.o_t_ee.rotation);
                    if dp > self.cfg.start_pose_tolerance || dr > self.cfg.start_pose_tolerance {
                        return self.abort(PandaError::StartPoseInvalid);
                    }
                    self.state.motion_running = true;
                    self.elbow = elbow.unwrap_or(self.state.q[2]);
                    self.state.o_t_ee_c = self.state.o_t_ee;
                }
                (pose, true)
            }
        };
        let last = self.state.o_t_ee_c;
        let mut cmd = target;
        if checked && let Some(fc) = self.cfg.lowpass_cutoff_hz {
            let g = 2.0 * std::f64::consts::PI * CYCLE_S * fc;
            let k = g / (g + 1.0);
            cmd = Isometry3::from_parts(
                Translation3::from(last.translation.vector.lerp(&cmd.translation.vector, k)),
                last.rotation.slerp(&cmd.rotation, k),
            );
        }
        let mut v = (cmd.translation.vector - last.translation.vector) / CYCLE_S;
        let mut w = (cmd.rotation * last.rotation.inverse()).scaled_axis() / CYCLE_S;
        if checked && self.cfg.rate_limiter {
            v = limit_rate(TRANS_LIMITS, v, &self.trans);
            w = limit_rate(ROT_LIMITS, w, &self.rot);
            cmd = Isometry3::from_parts(
                Translation3::from(last.translation.vector + v * CYCLE_S),
                UnitQuaternion::from_scaled_axis(w * CYCLE_S) * last.rotation,
            );
        }
        let a = (v - self.trans.v) / CYCLE_S;
        let j = (a - self.trans.a) / CYCLE_S;
        let aw = (w - self.rot.v) / CYCLE_S;
        let jw = (aw - self.rot.a) / CYCLE_S;
        if checked {
            let tol = 1.0 + 1e-9;
            if v.norm() > TRANS_LIMITS[0] * tol || w.norm() > ROT_LIMITS[0] * tol {
                return self.abort(PandaError::CartesianVelocityLimits);
            }
            if a.norm() > TRANS_LIMITS[1] * tol || aw.norm() > ROT_LIMITS[1] * tol {
                return self.abort(PandaError::CartesianVelocityDiscontinuity);
            }
            if j.norm() > TRANS_LIMITS[2] * tol || jw.norm() > ROT_LIMITS[2] * tol {
                return self.abort(PandaError::CartesianAccelerationDiscontinuity);
            }
        }
        let sol = solve_ik(&cmd, &self.state.q, Some(self.elbow), &self.cfg.ik);
        let q = sol.q;
        let dq = (q - self.state.q) / CYCLE_S;
        let ddq = (dq - self.state.dq) / CYCLE_S;
        let dddq = (ddq - self.ddq_prev) / CYCLE_S;
        for i in 0..DOF {
            if !(Q_MIN[i]..=Q_MAX[i]).contains(&q[i]) {
                return self.abort(PandaError::JointPositionLimits);
            }
        }
        for i in 0..DOF {
            if dq[i].abs() > DQ_MAX[i] {
                return self.abort(PandaError::JointVelocityLimits);
            }
        }
        for i in 0..DOF {
            if ddq[i].abs() > DDQ_MAX[i] {
                return self.abort(PandaError::JointVelocityDiscontinuity);
            }
        }
        for i in 0..DOF {
            if dddq[i].abs() > DDDQ_MAX[i] {
                return self.abort(PandaError::JointAccelerationDiscontinuity);
            }
        }
        self.trans = Derivs { v, a };
        self.rot = Derivs { v: w, a: aw };
        self.ddq_prev = ddq;
        let s = &mut self.state;
        s.q = q;
        s.dq = dq;
        s.ddq = ddq;
        s.o_t_ee = sol.pose;
        s.o_t_ee_c = cmd;
        s.o_dp_ee_c = v;
        s.o_ddp_ee_c = a;
        Ok(&self.state)
    }
}
