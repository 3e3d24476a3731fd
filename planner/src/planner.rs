//! One planner step: eq. (4)–(10) in order.
//!
//! 1. Validate the inputs (a non-finite obstacle or robot input is refused and nothing changes).
//! 2. Repulsive force on every displaced control point from the worst obstacle point (eq. 5).
//! 3. Advance the control-point dynamics (eq. 6; stiffness from `xi`, eq. 10a).
//! 4. Move the GMM components onto the displaced curve (eq. 7).
//! 5. Robot state in the left–right HMM (from its phase, or by forward filtering, eq. 3).
//! 6. Transition probabilities from the obstacle points ahead of the robot (eq. 8); obstacle
//!    points behind the robot are ignored, so a passed hand never slows it.
//! 7. `alpha_hat` = worst advance probability over the robot's state and the lookahead (eq. 9),
//!    below `alpha_stop_below` a full stop; blended by `xi` (eq. 10b), and rate limited.
//! 8. Advance the phase (eq. 9) and evaluate the deformed, time-scaled curve: position,
//!    velocity and acceleration including the motion of the control points themselves.
//!
//! [`Planner::step_capped`] is that list, one named method per equation. The avoidance layer
//! ([`crate::avoidance`], rules A1–A10) meets it at named hooks where a rule replaces part of
//! an equation (the covariance of eq. 5 and 8, eq. 5's direction, eq. 9's `alpha_hat`) and in
//! a post-stage (the stopping rules before eq. 10b, evasion, bypass and guards on the curve's
//! point); with the layer off these are the paper's equations as printed.
//!
//! [`Planner::step`] works on buffers sized at construction and allocates nothing.

use std::time::Instant;

use nalgebra::{Matrix3, Vector3};

use crate::PlannerError;
use crate::avoidance::Avoidance;
use crate::bspline::{Basis, ORDER};
use crate::config::{PlannerConfig, StateSource};
use crate::dynamics::{ControlPointDynamics, MassSpringDamper};
use crate::gmm::PathGmm;
use crate::hmm::{LeftRightHmm, speed_scale, transition_probabilities};
use crate::repulsion::RepulsionSource;
use crate::stats::{is_spd_semi, spd_inverse};
use crate::task::TaskConfig;
use crate::timing::{Direction, Phase, PhaseRates};
use crate::xi::{blend_alpha, deformation_share, stiffness_scale};

/// One obstacle point: the estimate `N(mean, cov)` now or predicted ahead.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObstaclePoint {
    /// Mean (m, robot base frame).
    pub mean: Vector3<f64>,
    /// Covariance (m²); symmetric positive semi-definite (the hand extent makes it definite).
    pub cov: Matrix3<f64>,
    /// The hand's velocity at that time (m/s; zero when unknown).
    pub velocity: Vector3<f64>,
    /// How far ahead of now this point is predicted (s; 0 for the estimate itself).
    pub horizon_s: f64,
    /// How long ago the hand was last measured (s): an unseen hand may have moved since.
    pub age_s: f64,
    /// A capsule of the person's body from `mean` to its other end (`docs/design.md` §11),
    /// seen by the avoidance rules (A3, A4, A8–A10) and not by the paper's equations (5) and
    /// (8), which keep the hand's Gaussian; `None`: the hand's point.
    pub capsule: Option<BodySegment>,
}

/// The rest of a body capsule: its other end and its radius.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodySegment {
    /// The other end (m).
    pub end: Vector3<f64>,
    /// The part's radius (m).
    pub radius: f64,
}

impl ObstaclePoint {
    /// A still hand seen now.
    pub fn still(mean: Vector3<f64>, cov: Matrix3<f64>) -> Self {
        Self {
            mean,
            cov,
            velocity: Vector3::zeros(),
            horizon_s: 0.0,
            age_s: 0.0,
            capsule: None,
        }
    }
}

/// What the planner knows of the robot.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RobotInput {
    /// Measured EE position (m); required by `state_source = "filter"`.
    pub ee_position: Option<Vector3<f64>>,
    /// Measured joint positions (rad): where the whole arm is (A9, A10; without them only the
    /// flange is seen).
    pub joints: Option<[f64; 7]>,
}

/// The planner's output for one step.
#[derive(Debug, Clone, PartialEq)]
pub struct Setpoint {
    /// Planner time: the sum of all accepted `dt` (s).
    pub time: f64,
    /// Commanded EE position (m).
    pub position: Vector3<f64>,
    /// Commanded EE velocity (m/s).
    pub velocity: Vector3<f64>,
    /// Commanded EE acceleration (m/s²).
    pub acceleration: Vector3<f64>,
    /// Curve parameter `s`.
    pub s: f64,
    /// Progress of the current pass `u ∈ [0, 1]`.
    pub progress: f64,
    /// Current pass (0-based).
    pub pass: u32,
    /// All passes done.
    pub done: bool,
    /// Speed scale applied (after eq. 10b and rate limits).
    pub alpha: f64,
    /// Speed scale from the HMM before the blend (eq. 9).
    pub alpha_hat: f64,
    /// Speed scale of the stopping-distance rules before the blend (A3, A9; 1 without
    /// avoidance), the flange's and the whole arm's together.
    pub alpha_sep: f64,
    /// The whole arm's part of it (A9; 1 without joints or with it off).
    pub alpha_arm: f64,
    /// Offset of the command from the deformed curve: evasion, bypass and guards (A6–A10; m).
    pub offset: Vector3<f64>,
    /// Control-point index of the robot's HMM state.
    pub state: usize,
    /// `a_{i,i+1}` for every control point `i` (eq. 8; 1 when no obstacle is ahead).
    pub transitions: Vec<f64>,
    /// Control-point displacements `d_i` (m).
    pub displacements: Vec<Vector3<f64>>,
    /// Obstacle points that were ahead of the robot (used by eq. 8).
    pub obstacles_ahead: u32,
    /// Obstacle points behind the robot (ignored by eq. 8).
    pub obstacles_behind: u32,
    /// Compute time of this step (ns).
    pub compute_ns: u64,
}

#[derive(Debug, Clone, Copy)]
struct Prepared {
    mean: Vector3<f64>,
    cov: Matrix3<f64>,
}

/// The online planner.
#[derive(Debug, Clone)]
pub struct Planner {
    cfg: PlannerConfig,
    task: TaskConfig,
    basis: Basis,
    nominal: Vec<Vector3<f64>>,
    displaced: Vec<Vector3<f64>>,
    dynamics: ControlPointDynamics,
    gmm: PathGmm,
    hmm: LeftRightHmm,
    phase: Phase,
    direction: Direction,
    alpha: f64,
    // Scratch, sized at construction.
    forces: Vec<Vector3<f64>>,
    sources: Vec<RepulsionSource>,
    /// The avoidance layer (A1–A10).
    avoidance: Avoidance,
    ahead: Vec<Prepared>,
    log_emission: Vec<f64>,
    out: Setpoint,
}

impl Planner {
    /// A planner for `task` with `cfg` (both validated), the robot at the start of the first pass.
    pub fn new(cfg: PlannerConfig, task: TaskConfig) -> Result<Self, PlannerError> {
        cfg.validate()?;
        let cfg = cfg.resolved()?;
        let nominal = task.nominal_control_points()?;
        let n = nominal.len();
        let basis = Basis::clamped_uniform(n)?;
        let scale = stiffness_scale(cfg.xi, cfg.max_stiffness_scale);
        let params: Vec<MassSpringDamper> = (0..n)
            .map(|i| {
                let p = if i == 0 || i + 1 == n {
                    cfg.ends
                } else {
                    cfg.interior
                };
                p.scaled(scale.unwrap_or(1.0))
            })
            .collect();
        let dynamics = ControlPointDynamics::new(params, scale.is_none());
        let gmm = PathGmm::new(&basis, &nominal, &cfg.gmm).ok_or_else(|| PlannerError::Config {
            field: "gmm".into(),
            reason: "component covariance is not positive definite".into(),
        })?;
        let phase = Phase::new(task.pass_time_s, task.time_law);
        let cap = cfg.max_obstacle_points;
        let start = basis.eval(&nominal, 0.0).p;
        let out = Setpoint {
            time: 0.0,
            position: start,
            velocity: Vector3::zeros(),
            acceleration: Vector3::zeros(),
            s: 0.0,
            progress: 0.0,
            pass: 0,
            done: false,
            alpha: 1.0,
            alpha_hat: 1.0,
            alpha_sep: 1.0,
            alpha_arm: 1.0,
            offset: Vector3::zeros(),
            state: 0,
            transitions: vec![1.0; n],
            displacements: vec![Vector3::zeros(); n],
            obstacles_ahead: 0,
            obstacles_behind: 0,
            compute_ns: 0,
        };
        Ok(Self {
            hmm: LeftRightHmm::new(n),
            displaced: nominal.clone(),
            forces: vec![Vector3::zeros(); n],
            sources: Vec::with_capacity(cap),
            avoidance: Avoidance::new(cfg.avoidance, cap),
            ahead: Vec::with_capacity(cap),
            log_emission: vec![0.0; n],
            cfg,
            task,
            basis,
            nominal,
            dynamics,
            gmm,
            phase,
            direction: Direction::Forward,
            alpha: 1.0,
            out,
        })
    }

    /// The configuration in force.
    pub fn config(&self) -> &PlannerConfig {
        &self.cfg
    }

    /// The task.
    pub fn task(&self) -> &TaskConfig {
        &self.task
    }

    /// The B-spline basis.
    pub fn basis(&self) -> &Basis {
        &self.basis
    }

    /// Nominal control points.
    pub fn nominal_control_points(&self) -> &[Vector3<f64>] {
        &self.nominal
    }

    /// Displaced control points `p^(i) = p_i + d_i`.
    pub fn displaced_control_points(&self) -> &[Vector3<f64>] {
        &self.displaced
    }

    /// The GMM along the displaced path.
    pub fn gmm(&self) -> &PathGmm {
        &self.gmm
    }

    /// The HMM.
    pub fn hmm(&self) -> &LeftRightHmm {
        &self.hmm
    }

    /// The last accepted output (the "last safe output" after a refused input).
    pub fn last(&self) -> &Setpoint {
        &self.out
    }

    fn validate_inputs(
        &self,
        obstacles: &[ObstaclePoint],
        robot: &RobotInput,
        dt: f64,
    ) -> Result<(), PlannerError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(PlannerError::InvalidDt { dt });
        }
        if obstacles.len() > self.cfg.max_obstacle_points {
            return Err(PlannerError::TooManyObstacles {
                got: obstacles.len(),
                max: self.cfg.max_obstacle_points,
            });
        }
        for (index, o) in obstacles.iter().enumerate() {
            if !o
                .mean
                .iter()
                .chain(o.cov.iter())
                .chain(o.velocity.iter())
                .chain([&o.horizon_s, &o.age_s])
                .all(|v| v.is_finite())
                || o.capsule.is_some_and(|c| {
                    !(c.end.iter().all(|v| v.is_finite())
                        && c.radius.is_finite()
                        && c.radius >= 0.0)
                })
                || o.horizon_s < 0.0
                || o.age_s < 0.0
            {
                return Err(PlannerError::NonFiniteObstacle { index });
            }
            if !is_spd_semi(&o.cov) {
                return Err(PlannerError::ObstacleCovariance { index });
            }
        }
        if let Some(p) = robot.ee_position
            && !p.iter().all(|v| v.is_finite())
        {
            return Err(PlannerError::NonFiniteRobot);
        }
        if let Some(q) = robot.joints
            && !q.iter().all(|v| v.is_finite())
        {
            return Err(PlannerError::NonFiniteRobot);
        }
        if self.cfg.state_source == StateSource::Filter && robot.ee_position.is_none() {
            return Err(PlannerError::MissingRobotPosition);
        }
        Ok(())
    }

    fn hand_cov(&self) -> Matrix3<f64> {
        let s = self.cfg.repulsion.hand_sigma_m;
        Matrix3::identity() * (s * s)
    }

    /// Progress coordinate of the obstacle: its projection on the polyline through the GMM
    /// means in travel order, whose vertices sit at the Greville abscissae.
    fn project_progress(&self, x: &Vector3<f64>) -> f64 {
        let comps = self.gmm.components();
        let grev = self.gmm.greville();
        let n = comps.len();
        let (mut best_d2, mut best_u) = (f64::INFINITY, 0.0);
        for k in 0..n - 1 {
            let a = comps[self.direction.point_of_state(k, n)].mean;
            let b = comps[self.direction.point_of_state(k + 1, n)].mean;
            let ab = b - a;
            let len2 = ab.norm_squared();
            let t = if len2 > 0.0 {
                ((x - a).dot(&ab) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let d2 = (a + ab * t - x).norm_squared();
            if d2 < best_d2 {
                best_d2 = d2;
                // Greville abscissae are symmetric, so grev[k] is also the progress of the
                // k-th state of a backward pass.
                best_u = grev[k] + t * (grev[k + 1] - grev[k]);
            }
        }
        best_u
    }

    /// Use `model` for the whole arm (A9, A10): the cell's tool. The Panda without a tool by
    /// default.
    pub fn set_arm_model(&mut self, model: panda::arm::ArmModel) {
        self.avoidance.set_arm_model(model);
    }

    /// The arm model in use.
    pub fn arm_model(&self) -> &panda::arm::ArmModel {
        self.avoidance.arm_model()
    }

    /// Keep the command inside `ws` (the cell's workspace box; the default box without it).
    pub fn set_workspace(&mut self, ws: panda::Workspace) {
        self.avoidance.set_workspace(ws);
    }

    /// The avoidance layer.
    pub fn avoidance(&self) -> &Avoidance {
        &self.avoidance
    }

    /// One planner step of length `dt` (s) with the obstacle points of this instant (the
    /// current estimate and any predictions; empty when no hand is tracked).
    pub fn step(
        &mut self,
        obstacles: &[ObstaclePoint],
        robot: &RobotInput,
        dt: f64,
    ) -> Result<&Setpoint, PlannerError> {
        self.step_capped(obstacles, robot, dt, 1.0)
    }

    /// [`Planner::step`] with `alpha` additionally capped at `alpha_cap ∈ [0, 1]`: how an outer
    /// layer (a baseline controller, a safety monitor) slows the robot along the same path and
    /// timing. The cap goes through the same rate limits as the planner's own `alpha`.
    pub fn step_capped(
        &mut self,
        obstacles: &[ObstaclePoint],
        robot: &RobotInput,
        dt: f64,
        alpha_cap: f64,
    ) -> Result<&Setpoint, PlannerError> {
        let t0 = Instant::now();
        if !alpha_cap.is_finite() {
            return Err(PlannerError::InvalidAlphaCap { cap: alpha_cap });
        }
        self.validate_inputs(obstacles, robot, dt)?;
        self.avoidance.prepare(obstacles); // the avoidance rules' input (A3, A4)
        self.repel(obstacles); // eq. (5)
        self.move_control_points(dt); // eq. (6), (10a)
        self.gmm.update(&self.displaced); // eq. (7)
        let u_robot = self.locate_robot(robot); // eq. (3)
        let behind = self.transitions(obstacles, u_robot); // eq. (8)
        let k_robot = self.hmm.state();
        let alpha_hat = self.speed_scale(u_robot); // eq. (9)
        let (alpha_sep, alpha_arm) = self.separation(robot); // A3, A9: the stopping rules
        let alpha_sep = self.avoidance.restart_after_stop(alpha_sep, dt);
        self.out.alpha_sep = alpha_sep;
        self.out.alpha_arm = alpha_arm;
        let alpha_dot = self.blend_alpha(alpha_hat, alpha_sep, alpha_cap, dt); // eq. (10b)
        let phase = self.advance_phase(alpha_dot, dt); // eq. (9)
        self.output(phase, k_robot, alpha_hat, behind, dt); // eq. (1)–(2), deformed curve
        self.out.compute_ns = t0.elapsed().as_nanos() as u64;
        Ok(&self.out)
    }

    /// Eq. (5): the repulsive force on every displaced control point from the worst obstacle
    /// point, `Sigma_obs` being the estimate's covariance plus the hand extent.
    fn repel(&mut self, obstacles: &[ObstaclePoint]) {
        let hand = self.hand_cov();
        self.sources.clear();
        for o in obstacles.iter().filter(|o| o.capsule.is_none()) {
            let cov = self.avoidance.covariance(o); // hook: A2
            // PSD plus the hand extent is SPD; with a zero extent and a singular estimate fall
            // back to a 1 mm deviation rather than dividing by zero.
            let cov_inv = spd_inverse(&(cov + hand))
                .or_else(|| spd_inverse(&(cov + Matrix3::identity() * 1e-6)))
                .unwrap_or_else(|| Matrix3::identity() * 1e6);
            self.sources.push(RepulsionSource {
                mean: o.mean,
                cov_inv,
                velocity: o.velocity,
            });
        }
        let across = self.avoidance.repulsion_across(); // hook: A5
        for (f, x) in self.forces.iter_mut().zip(&self.displaced) {
            *f = self.cfg.repulsion.force(x, &self.sources, across);
        }
    }

    /// Eq. (6), (10a): the control points' dynamics under the forces, `p^(i) = p_i + d_i`.
    fn move_control_points(&mut self, dt: f64) {
        self.dynamics.step(&self.forces, dt);
        for ((p, nom), st) in self
            .displaced
            .iter_mut()
            .zip(&self.nominal)
            .zip(self.dynamics.states())
        {
            *p = nom + st.d;
        }
    }

    /// Eq. (3): the robot's state in the left–right HMM, in travel order, from its phase or by
    /// forward filtering its measured position; returns the robot's progress `u`.
    fn locate_robot(&mut self, robot: &RobotInput) -> f64 {
        let n = self.nominal.len();
        let u_robot = self.phase.rates(self.alpha, 0.0).u;
        match self.cfg.state_source {
            StateSource::Phase => {
                let grev = self.gmm.greville();
                let k = (0..n)
                    .min_by(|&a, &b| {
                        (grev[a] - u_robot)
                            .abs()
                            .total_cmp(&(grev[b] - u_robot).abs())
                    })
                    .unwrap_or(0);
                self.hmm.set_state_from_phase(k);
            }
            StateSource::Filter => {
                let r = robot.ee_position.expect("validated");
                for k in 0..n {
                    self.log_emission[k] = self
                        .gmm
                        .log_density(self.direction.point_of_state(k, n), &r);
                }
                self.hmm
                    .filter(&self.log_emission, self.cfg.filter_advance_prob);
            }
        }
        u_robot
    }

    /// Eq. (8): the transition probabilities from the obstacle points ahead of the robot
    /// (points behind it are ignored: a passed hand never slows the robot), into the HMM in
    /// travel order; returns the number of points behind.
    fn transitions(&mut self, obstacles: &[ObstaclePoint], u_robot: f64) -> u32 {
        let n = self.nominal.len();
        self.ahead.clear();
        let mut behind = 0u32;
        for o in obstacles.iter().filter(|o| o.capsule.is_none()) {
            if self.project_progress(&o.mean) < u_robot {
                behind += 1;
            } else {
                self.ahead.push(Prepared {
                    mean: o.mean,
                    cov: self.avoidance.covariance(o), // hook: A2
                });
            }
        }
        transition_probabilities(
            self.gmm.components(),
            self.ahead.iter().map(|o| (&o.mean, &o.cov)),
            self.cfg.gamma,
            self.cfg.slope,
            &mut self.out.transitions,
        );
        for k in 0..n {
            self.hmm.advance_mut()[k] = self.out.transitions[self.direction.point_of_state(k, n)];
        }
        behind
    }

    /// Eq. (9): `alpha_hat` from the robot's state and the lookahead (the paper's worst case
    /// over a window of states), or graded over the states by the robot's progress `u` (the
    /// hook of A1).
    fn speed_scale(&self, u: f64) -> f64 {
        let alpha_hat = self
            .avoidance
            .alpha_hat(self.hmm.advance(), self.gmm.greville(), u)
            .unwrap_or_else(|| {
                speed_scale(
                    self.hmm.advance(),
                    self.hmm.state(),
                    self.cfg.lookahead_states,
                    self.cfg.alpha_stop_below,
                )
            });
        if alpha_hat < self.cfg.alpha_stop_below {
            0.0
        } else {
            alpha_hat
        }
    }

    /// The curve's velocity at `alpha = 1` where the robot is (m/s).
    fn path_velocity(&self) -> Vector3<f64> {
        let rates = self.phase.rates(1.0, 0.0);
        let s = self.direction.s_of_u(rates.u);
        let b = self.basis.eval_basis(s);
        let mut dp = Vector3::zeros();
        for r in 0..ORDER {
            dp += self.displaced[b.first + r] * b.values[1][r];
        }
        dp * (self.direction.sign() * rates.du)
    }

    /// The avoidance layer's stopping rules (A3 for the flange, A9 for the whole arm at the
    /// measured joints): `(alpha_sep, alpha_arm)`, 1 for rules that are off.
    fn separation(&mut self, robot: &RobotInput) -> (f64, f64) {
        let v_path = if self.avoidance.sees_hand() && !self.out.done {
            self.path_velocity()
        } else {
            Vector3::zeros()
        };
        self.avoidance.separation(
            robot.joints.as_ref(),
            &self.out.position,
            &self.out.velocity,
            &v_path,
            self.out.done,
        )
    }

    /// Eq. (10b) and the rate limits: the new `alpha` from `alpha_hat`, the stopping-distance
    /// scale and the outer cap; returns its rate of change.
    fn blend_alpha(&mut self, alpha_hat: f64, alpha_sep: f64, alpha_cap: f64, dt: f64) -> f64 {
        let target = blend_alpha(alpha_hat, self.cfg.xi)
            .min(blend_alpha(alpha_sep, self.cfg.xi))
            .min(alpha_cap.clamp(0.0, 1.0));
        let prev = self.alpha;
        self.alpha = if target < prev {
            target.max(prev - self.cfg.alpha_fall_per_s * dt)
        } else {
            target.min(prev + self.cfg.alpha_rise_per_s * dt)
        };
        (self.alpha - prev) / dt
    }

    /// Eq. (9): advance the phase at `alpha`; the next pass (reversed) when this one is done.
    /// Returns the progress and its rates, and whether every pass is done.
    fn advance_phase(&mut self, alpha_dot: f64, dt: f64) -> (PhaseRates, u32, bool) {
        let done = self.out.done;
        if !done {
            self.phase.advance(self.alpha, dt);
        }
        let mut rates = self.phase.rates(self.alpha, alpha_dot);
        let mut pass = self.out.pass;
        let mut all_done = done;
        if !done && self.phase.finished() {
            if pass + 1 < self.task.passes {
                pass += 1;
                self.direction = self.direction.flipped();
                self.phase.tau = 0.0;
                self.hmm.reset();
                rates = self.phase.rates(self.alpha, 0.0);
            } else {
                all_done = true;
            }
        }
        if all_done {
            rates.du = 0.0;
            rates.ddu = 0.0;
        }
        (rates, pass, all_done)
    }

    /// The deformed, time-scaled curve and its time derivatives, including the motion of the
    /// control points: `p = Σ P_j β_j(s)`, `ṗ = Σ P_j β_j' ṡ + Σ ḋ_j β_j`, and so on.
    fn output(
        &mut self,
        phase: (PhaseRates, u32, bool),
        k_robot: usize,
        alpha_hat: f64,
        behind: u32,
        dt: f64,
    ) {
        let (rates, pass, all_done) = phase;
        let n = self.nominal.len();
        let sign = self.direction.sign();
        let s = self.direction.s_of_u(rates.u);
        let (sd, sdd) = (sign * rates.du, sign * rates.ddu);
        let b = self.basis.eval_basis(s);
        let states = self.dynamics.states();
        let (mut p, mut v, mut a) = (Vector3::zeros(), Vector3::zeros(), Vector3::zeros());
        for r in 0..ORDER {
            let j = b.first + r;
            let (pj, st) = (&self.displaced[j], &states[j]);
            let (b0, b1, b2) = (b.values[0][r], b.values[1][r], b.values[2][r]);
            p += pj * b0;
            v += pj * (b1 * sd) + st.v * b0;
            a += pj * (b2 * sd * sd + b1 * sdd) + st.v * (2.0 * b1 * sd) + st.a * b0;
        }
        // The avoidance layer's post-stage (A6, A7, A8, A10) on the curve's point.
        let share = deformation_share(self.cfg.xi);
        let tangent = if self.avoidance.wants_tangent(share) {
            self.path_velocity()
        } else {
            Vector3::zeros()
        };
        let prev = self.out.position;
        let (p, v, a) = self.avoidance.command(p, v, a, &prev, &tangent, share, dt);
        let states = self.dynamics.states();
        let out = &mut self.out;
        out.time += dt;
        out.position = p;
        out.velocity = v;
        out.acceleration = a;
        out.s = s;
        out.progress = rates.u;
        out.pass = pass;
        out.done = all_done;
        out.alpha = self.alpha;
        out.alpha_hat = alpha_hat;
        out.offset = self.avoidance.offset();
        out.state = self.direction.point_of_state(k_robot, n);
        for (d, st) in out.displacements.iter_mut().zip(states) {
            *d = st.d;
        }
        out.obstacles_ahead = self.ahead.len() as u32;
        out.obstacles_behind = behind;
    }
}
