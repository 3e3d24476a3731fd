//! The avoidance layer around the paper's method (`docs/design.md` §9, §10; `docs/planner.md`,
//! "Avoidance"): ten documented deviations, each switchable on its own
//! (`[planner.avoidance] <switch> = false`) and all of them by `enabled = false` (the paper
//! preset), so that the paper's method alone stays measurable.
//!
//! The paper's equations stay in [`crate::planner`]; the layer meets them at three named hooks
//! where a rule replaces part of an equation, and adds a post-stage after them:
//!
//! | rule | switch | where | what |
//! |---|---|---|---|
//! | A1 | `graded` | hook on eq. (9) ([`Avoidance::alpha_hat`]) | graded slowing across the states instead of the worst case over a window ([`slowing`]) |
//! | A2 | `cov_cap` | hook on eq. (5), (8) ([`Avoidance::covariance`]) | the hand's covariance capped at `obstacle_sigma_cap_m` |
//! | A3 | `stop_rule` | post-stage ([`Avoidance::separation`]) | the flange's stopping-distance rule ([`stopping`]) |
//! | A4 | `unseen_region` | the rules' input ([`Avoidance::prepare`]) | an unseen hand is the region it may have reached |
//! | A5 | `across` | hook on eq. (5)'s direction ([`Avoidance::repulsion_across`]) | repulsion across a moving hand's motion ([`evasion`]) |
//! | A6 | `evade` | post-stage ([`Avoidance::command`]) | evasion out of the hand's predicted path |
//! | A7 | `bypass` | post-stage | a still hand beside the path is passed at `clear_m` |
//! | A8 | `guard` | post-stage | the command never closes in faster than it could stop before `guard_m` ([`guard`]) |
//! | A9 | `arm` | post-stage | the stopping-distance rule for the whole arm's closest point |
//! | A10 | `arm_guard` | post-stage | the guard for the whole arm's closest point, and the hold while the person is at the arm |
//!
//! With `xi` the rules follow the paper's split: the stopping rules are time scaling (blended by
//! eq. 10b like `alpha_hat`), evasion, bypass and the guards' offsets are deformation (scaled by
//! `xi`'s deformation share, [`crate::xi::deformation_share`], like eq. 10a's stiffening; none at
//! `xi = 0`).

mod config;
pub mod evasion;
pub mod guard;
pub mod slowing;
pub mod stopping;

use nalgebra::{Matrix3, Matrix6x3, Vector3};
use panda::Workspace;
use panda::arm::{ArmModel, ArmPoint, ArmPose};

use crate::planner::ObstaclePoint;

pub use config::{AvoidanceConfig, MAX_HORIZON_S, Rule};
pub use evasion::{Evasion, repulsion_direction};
pub use guard::{arm_guard, arm_guard_by, box_envelope, guard};
pub use slowing::graded_speed_scale;
pub use stopping::{
    ArmMotion, HandPoint, arm_separation_scale, arm_separation_scale_by, separation_scale,
};

/// The avoidance layer: its configuration, the hand as its rules see it, the evasion's state
/// between steps, and the cell's robot (arm model, workspace box). Sized at construction; its
/// steps allocate nothing.
#[derive(Debug, Clone)]
pub struct Avoidance {
    cfg: AvoidanceConfig,
    hand: Vec<HandPoint>,
    evasion: Evasion,
    arm_model: ArmModel,
    workspace: Workspace,
    /// The arm at this step's measured joints and its elbow-held rate map, when a whole-arm
    /// rule applies (set by [`Self::separation`], used by [`Self::command`]).
    arm_now: Option<(ArmPose, Matrix6x3<f64>)>,
    /// Holding still for a person at the arm (A10's contact hold).
    holding: bool,
    /// Halted by the stopping rules, and how long they have allowed motion since
    /// (`restart_s`).
    halted: Option<f64>,
    /// The arm's closest point to each of `hand`'s points this step (when `arm_now` is set):
    /// found once, used by A9, A10 and the hold.
    contacts: Vec<ArmPoint>,
}

impl Avoidance {
    /// The layer with room for `capacity` obstacle points, the Panda without a tool in the
    /// default workspace box.
    pub fn new(cfg: AvoidanceConfig, capacity: usize) -> Self {
        Self {
            cfg,
            hand: Vec::with_capacity(capacity),
            evasion: Evasion::default(),
            arm_model: ArmModel::default(),
            workspace: Workspace::default(),
            arm_now: None,
            holding: false,
            halted: None,
            contacts: Vec::with_capacity(capacity),
        }
    }

    /// Its configuration.
    #[inline]
    pub fn config(&self) -> &AvoidanceConfig {
        &self.cfg
    }

    /// Use `model` for the whole arm (A9, A10): the cell's tool.
    pub fn set_arm_model(&mut self, model: ArmModel) {
        self.arm_model = model;
    }

    /// The arm model in use.
    pub fn arm_model(&self) -> &ArmModel {
        &self.arm_model
    }

    /// Keep the command inside `ws` (the cell's workspace box).
    pub fn set_workspace(&mut self, ws: Workspace) {
        self.workspace = ws;
    }

    /// The workspace box.
    pub fn workspace(&self) -> &Workspace {
        &self.workspace
    }

    /// The command's offset from the deformed curve (A6, A7 and the guards; m).
    #[inline]
    pub fn offset(&self) -> Vector3<f64> {
        self.evasion.offset
    }

    /// The rules' input (A3, A4): every obstacle point inflated by `uncertainty_k` standard
    /// deviations, a prediction's (and an unseen hand's) inflation capped at
    /// `obstacle_radius_cap_m`, and a hand unseen for longer than `unseen_grace_s` turned into
    /// the region it may have reached since it was last seen.
    pub fn prepare(&mut self, obstacles: &[ObstaclePoint]) {
        self.hand.clear();
        if !self.cfg.enabled {
            return;
        }
        let av = &self.cfg;
        let k = av.uncertainty_k;
        let cap = k * av.obstacle_radius_cap_m;
        let region = av.on(Rule::UnseenRegion);
        for o in obstacles {
            let mut h = HandPoint::new(o.mean, &o.cov, o.velocity, o.horizon_s, k);
            if let Some(c) = o.capsule {
                h.end = c.end;
                h.capsule = true;
            }
            let unseen = if region {
                (o.age_s - av.unseen_grace_s).max(0.0)
            } else {
                0.0
            };
            // A seen estimate keeps its whole uncertainty. A prediction's is capped: its spread
            // is mostly the model's process noise. So is an unseen hand's, whose coasting
            // covariance grows without bound (a CA track is metres wide within a second).
            if o.horizon_s > 0.0 || unseen > 0.0 {
                h.radius = h.radius.min(cap);
            }
            if unseen > 0.0 {
                // Unseen for longer than the grace: anywhere it could have reached since it was
                // last seen (SaRA's reachable set, a sphere) — not where its last velocity would
                // have carried it (a reach decelerates at its end) — up to `unseen_reach_m` (a
                // hand that left the view far from the robot has left; one lost near it keeps
                // the robot cautious).
                let back = o.velocity * (unseen + o.horizon_s);
                h.mean -= back;
                h.end -= back;
                h.radius +=
                    (av.unseen_hand_speed_mps * (unseen + o.horizon_s)).min(av.unseen_reach_m);
                h.velocity = Vector3::zeros();
            }
            if let Some(c) = o.capsule {
                // How much wider than the hand's sphere the part is: the rules measure to the
                // hand's sphere.
                h.radius += (c.radius - av.hand_radius_m).max(0.0);
            }
            self.hand.push(h);
        }
    }

    /// Hook on eq. (5) and (8), A2: the covariance they see — the point's, scaled down so that
    /// no deviation exceeds `obstacle_sigma_cap_m`: the predictions' spread is mostly the motion
    /// model's process noise (13 cm at 0.3 s), and an unseen hand's grows without bound; either
    /// would stop the robot and push its path hard for a hand far away. The uncertainty is the
    /// stopping rule's business (the hand's inflated radius, an unseen hand's region).
    #[inline]
    pub fn covariance(&self, o: &ObstaclePoint) -> Matrix3<f64> {
        let cov = &o.cov;
        if !self.cfg.on(Rule::CovCap) {
            return *cov;
        }
        let max = cov[(0, 0)].max(cov[(1, 1)]).max(cov[(2, 2)]);
        let cap = self.cfg.obstacle_sigma_cap_m * self.cfg.obstacle_sigma_cap_m;
        if max > cap { cov * (cap / max) } else { *cov }
    }

    /// Hook on eq. (5)'s direction, A5: a control point ahead of a hand faster than this (m/s)
    /// is pushed across its motion; `None`: away from it, as printed.
    #[inline]
    pub fn repulsion_across(&self) -> Option<f64> {
        self.cfg
            .on(Rule::Across)
            .then_some(self.cfg.min_hand_speed_mps)
    }

    /// Hook on eq. (9), A1: `alpha_hat` graded over the states (`advance`: each state's
    /// `a_{j,j+1}` in travel order, `grev` their Greville abscissae) at the robot's progress
    /// `u`; `None` when the rule is off (eq. 9's worst case holds).
    #[inline]
    pub fn alpha_hat(&self, advance: &[f64], grev: &[f64], u: f64) -> Option<f64> {
        self.cfg.on(Rule::Graded).then(|| {
            graded_speed_scale(
                advance,
                grev,
                u,
                self.cfg.fade_in_states,
                self.cfg.fade_out_states,
            )
        })
    }

    /// Post-stage, A3 and A9: the stopping-distance rules' speed scales `(flange and arm
    /// together, the arm's alone)` for the command at `x` moving at `v_now`, whose path
    /// velocity at `alpha = 1` is `v_path`, and the arm at the measured `joints` (none: the
    /// flange alone). 1 for a rule that is off, without a hand, or once every pass is `done`.
    pub fn separation(
        &mut self,
        joints: Option<&[f64; 7]>,
        x: &Vector3<f64>,
        v_now: &Vector3<f64>,
        v_path: &Vector3<f64>,
        done: bool,
    ) -> (f64, f64) {
        self.arm_now = None;
        if self.hand.is_empty() || done {
            return (1.0, 1.0);
        }
        let av = &self.cfg;
        let mut alpha_arm = 1.0;
        if let Some(q) = joints
            && (av.on(Rule::Arm) || av.on(Rule::ArmGuard))
        {
            let q = panda::kinematics::Joints::from_row_slice(q);
            let (j, _) = panda::kinematics::jacobian(&q);
            // Where the arm is singular the bridge brakes it.
            if let Some(m) = panda::kinematics::elbow_held_map(&j) {
                let arm = ArmMotion {
                    pose: self.arm_model.place(&q),
                    dq_now: panda::kinematics::elbow_held_rates(&m, v_now),
                    dq_path: panda::kinematics::elbow_held_rates(&m, v_path),
                };
                self.arm_now = Some((arm.pose, m));
                let r = av.hand_radius_m;
                self.contacts.clear();
                self.contacts.extend(
                    self.hand
                        .iter()
                        .map(|h| arm.pose.closest_capsule(&h.as_capsule(r)).arm),
                );
                if av.on(Rule::Arm) {
                    let contacts = &self.contacts;
                    alpha_arm =
                        arm_separation_scale_by(&self.hand, &arm, v_path, av, |i, p| match i {
                            Some(i) => contacts[i],
                            None => arm.pose.closest_capsule(&p.as_capsule(r)).arm,
                        });
                }
            }
        }
        let alpha_flange = if av.on(Rule::StopRule) {
            separation_scale(&self.hand, x, v_now, v_path, av)
        } else {
            1.0
        };
        (alpha_flange.min(alpha_arm), alpha_arm)
    }

    /// `restart_s` on the stopping rules' scale `alpha_sep` over a step of `dt`: once it has
    /// reached 0 with a person seen, 0 until it has stayed above 0 for `restart_s`; with nobody
    /// seen, no wait.
    pub fn restart_after_stop(&mut self, alpha_sep: f64, dt: f64) -> f64 {
        if self.hand.is_empty() || self.cfg.restart_s <= 0.0 {
            self.halted = None;
            return alpha_sep;
        }
        if alpha_sep <= 0.0 {
            self.halted = Some(0.0);
            return 0.0;
        }
        match &mut self.halted {
            Some(clear) if *clear + dt < self.cfg.restart_s => {
                *clear += dt;
                0.0
            }
            _ => {
                self.halted = None;
                alpha_sep
            }
        }
    }

    /// Whether the rules see a hand this step (after [`Self::prepare`]).
    #[inline]
    pub fn sees_hand(&self) -> bool {
        !self.hand.is_empty()
    }

    /// Whether [`Self::command`] needs the path's velocity (its `tangent`).
    #[inline]
    pub fn wants_tangent(&self, share: f64) -> bool {
        self.cfg.enabled && share > 0.0 && !self.hand.is_empty()
    }

    /// Post-stage, A6, A7, A8, A10: the offset of evasion and bypass and the guards on the
    /// deformed curve's point `c` (velocity `v`, acceleration `a`), with the last command at
    /// `prev`, the path's velocity at `alpha = 1` `tangent` (for the bypass; computed only when
    /// [`Self::wants_tangent`]) and `xi`'s deformation `share`: the command's point, velocity and
    /// acceleration.
    #[allow(clippy::too_many_arguments)]
    pub fn command(
        &mut self,
        c: Vector3<f64>,
        v: Vector3<f64>,
        a: Vector3<f64>,
        prev: &Vector3<f64>,
        tangent: &Vector3<f64>,
        share: f64,
        dt: f64,
    ) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
        let av = self.cfg;
        if !av.enabled || share == 0.0 {
            return (c, v, a);
        }
        // A10's contact hold: the person's body (its capsules; none with the hand alone) at
        // the arm finds it still (the command stays where it was; the offset absorbs the
        // curve's motion, so the release is continuous).
        if self.arm_now.is_some() && av.on(Rule::ArmGuard) {
            let gap = self
                .hand
                .iter()
                .zip(&self.contacts)
                .filter(|(h, _)| h.horizon_s == 0.0 && h.capsule)
                .map(|(h, c)| c.gap - h.radius)
                .fold(f64::INFINITY, f64::min);
            let release = if self.holding { 0.02 } else { 0.0 };
            self.holding = gap < av.contact_hold_m + release;
            if self.holding {
                let e = &mut self.evasion;
                e.offset = prev - c;
                e.velocity = -v;
                e.acceleration = -a;
                e.target = e.offset;
                return (*prev, Vector3::zeros(), Vector3::zeros());
            }
        } else {
            self.holding = false;
        }
        let now = self
            .hand
            .iter()
            .find(|h| h.horizon_s == 0.0 && !h.capsule)
            .or(self.hand.iter().find(|h| !h.capsule))
            .copied();
        let strengths = (
            if av.on(Rule::Evade) { share } else { 0.0 },
            if av.on(Rule::Bypass) { share } else { 0.0 },
        );
        let ws = self.workspace;
        self.evasion
            .retarget(&c, tangent, now.as_ref(), &self.hand, strengths, &av, &ws);
        self.evasion.advance(&c, &v, dt, &av, &ws);
        // The guards' braking envelope on the whole command (curve and offset): the velocity
        // they remove is taken out of the offset's, so the command slides round the hand.
        let e = &mut self.evasion;
        let mut vel = v + e.velocity;
        let near = |h: &&HandPoint| h.horizon_s <= av.guard_horizon_s;
        let mut removed = Vector3::zeros();
        if let Some((pose, m)) = &self.arm_now
            && av.on(Rule::ArmGuard)
        {
            // The whole arm first (A10): no command velocity that brings the arm's nearest
            // point towards a hand faster than it could stop short of it; then the flange's own
            // rule (A8), which has the last word.
            let gap = av.guard_m - av.hand_radius_m - self.arm_model.flange_radius();
            let pairs = self
                .hand
                .iter()
                .zip(self.contacts.iter().copied())
                .filter(|(h, _)| near(h));
            removed += arm_guard_by(pairs, pose, m, &mut vel, gap, &av);
        }
        if av.on(Rule::Guard) {
            removed += guard(
                self.hand.iter().filter(near),
                prev,
                &mut vel,
                av.guard_m,
                av.brake_decel_mps2,
                av.reaction_s,
            );
        }
        if removed != Vector3::zeros() {
            let dv = -removed;
            e.offset += dv * dt;
            e.velocity += dv;
            e.acceleration += dv / dt;
        }
        (c + e.offset, vel, a + e.acceleration)
    }
}

#[cfg(test)]
mod tests;
