//! Dynamical control points — paper eq. (4)–(6).
//!
//! Every control point `p_i` carries a displacement `d_i = p^(i) − p_i` from its nominal place,
//! driven per axis by `m_i d̈_i + b_i ḋ_i + k_i d_i = F_rep,i` (eq. 6). The defaults are
//! critically damped, `b = 2 sqrt(m k)`: ends `m = 20 kg, b = 310 N s/m, k = 1200 N/m`, interior
//! `m = 5 kg, b = 60 N s/m, k = 180 N/m` (natural frequencies 7.7 rad/s and 6 rad/s).
//!
//! **Integrator (a deviation from the paper, which does not state one):** the exact zero-order-hold
//! discretisation. For the state `x = [d, ḋ]` and a force held over the step,
//! `x⁺ = Φ x + Γ F` with `[Φ Γ; 0 1] = exp([[0, 1, 0], [−k/m, −b/m, 1/m], [0, 0, 0]] dt)`. It is
//! exact for any `dt`, so it is unconditionally stable (a late planner step cannot blow up the
//! points), and it is cached per distinct `dt` so that a steady step costs one 2×2 product.
//!
//! **Exact return:** the repulsion has a cut-off beyond which it is exactly zero
//! ([`crate::repulsion`]); once a point's force is zero and its displacement and velocity are
//! below [`SNAP`], they are set to exactly zero, so the nominal path comes back bit for bit.

use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// Displacement (m) and velocity (m/s) below which an unforced point snaps back to nominal.
pub const SNAP: f64 = 1e-9;

/// Mass (kg), damping (N s/m) and stiffness (N/m) of one control point (eq. 6).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MassSpringDamper {
    /// Mass `m` (kg).
    pub m: f64,
    /// Damping `b` (N s/m).
    pub b: f64,
    /// Stiffness `k` (N/m).
    pub k: f64,
}

impl MassSpringDamper {
    /// The paper's end-point values.
    pub const PAPER_ENDS: Self = Self {
        m: 20.0,
        b: 310.0,
        k: 1200.0,
    };
    /// The paper's interior values.
    pub const PAPER_INTERIOR: Self = Self {
        m: 5.0,
        b: 60.0,
        k: 180.0,
    };

    /// All three multiplied by `factor` (eq. 10a stiffens a point this way; `k/m` and `b/m`,
    /// hence the settling time, do not change, but the static deflection `F/k` shrinks).
    pub fn scaled(self, factor: f64) -> Self {
        Self {
            m: self.m * factor,
            b: self.b * factor,
            k: self.k * factor,
        }
    }

    /// Damping ratio `b / (2 sqrt(m k))`.
    pub fn damping_ratio(&self) -> f64 {
        self.b / (2.0 * (self.m * self.k).sqrt())
    }

    /// Natural frequency `sqrt(k/m)` (rad/s).
    pub fn natural_frequency(&self) -> f64 {
        (self.k / self.m).sqrt()
    }

    /// Time for a released point (from rest at displacement `d0`) to stay within `tol` of
    /// nominal, by simulation of the exact discretisation at 1 ms.
    pub fn settling_time(&self, d0: f64, tol: f64) -> f64 {
        let disc = Discretization::new(self, 1e-3);
        let mut x = Vector2::new(d0, 0.0);
        let mut last_outside = 0.0;
        for i in 1..=200_000 {
            x = disc.phi * x;
            if x[0].abs() > tol {
                last_outside = i as f64 * 1e-3;
            }
        }
        last_outside
    }
}

/// Exact discretisation of one mass-spring-damper for a step `dt`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Discretization {
    /// Step length the matrices were made for (s).
    pub dt: f64,
    /// State transition `Φ` for `[d, ḋ]`.
    pub phi: Matrix2<f64>,
    /// Input gain `Γ` for a force held over the step.
    pub gamma: Vector2<f64>,
}

impl Discretization {
    /// `exp` of the augmented continuous-time matrix (see the module docs).
    pub fn new(p: &MassSpringDamper, dt: f64) -> Self {
        let a = Matrix3::new(
            0.0,
            1.0,
            0.0,
            -p.k / p.m,
            -p.b / p.m,
            1.0 / p.m,
            0.0,
            0.0,
            0.0,
        ) * dt;
        let e = a.exp();
        Self {
            dt,
            phi: Matrix2::new(e[(0, 0)], e[(0, 1)], e[(1, 0)], e[(1, 1)]),
            gamma: Vector2::new(e[(0, 2)], e[(1, 2)]),
        }
    }
}

/// State of one dynamical control point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointState {
    /// Displacement `d_i` (m).
    pub d: Vector3<f64>,
    /// Velocity `ḋ_i` (m/s).
    pub v: Vector3<f64>,
    /// Acceleration `d̈_i` at the end of the last step (m/s²).
    pub a: Vector3<f64>,
}

impl PointState {
    const REST: Self = Self {
        d: Vector3::new(0.0, 0.0, 0.0),
        v: Vector3::new(0.0, 0.0, 0.0),
        a: Vector3::new(0.0, 0.0, 0.0),
    };
}

/// The set of dynamical control points of one path.
#[derive(Debug, Clone)]
pub struct ControlPointDynamics {
    params: Vec<MassSpringDamper>,
    disc: Vec<Discretization>,
    state: Vec<PointState>,
    rigid: bool,
}

impl ControlPointDynamics {
    /// Points with the given parameters, all at rest on their nominal places. `rigid` points
    /// never move (the limit `xi = 0` of eq. 10a).
    pub fn new(params: Vec<MassSpringDamper>, rigid: bool) -> Self {
        let disc = params
            .iter()
            .map(|p| Discretization::new(p, 1e-3))
            .collect();
        let state = vec![PointState::REST; params.len()];
        Self {
            params,
            disc,
            state,
            rigid,
        }
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.state.len()
    }

    /// True when there are no points.
    pub fn is_empty(&self) -> bool {
        self.state.is_empty()
    }

    /// Current states.
    pub fn states(&self) -> &[PointState] {
        &self.state
    }

    /// Parameters of every point.
    pub fn params(&self) -> &[MassSpringDamper] {
        &self.params
    }

    /// Advance every point by `dt` under the forces `force[i]` held over the step.
    pub fn step(&mut self, force: &[Vector3<f64>], dt: f64) {
        debug_assert_eq!(force.len(), self.state.len());
        if self.rigid {
            return;
        }
        for ((st, (p, disc)), f) in self
            .state
            .iter_mut()
            .zip(self.params.iter().zip(self.disc.iter_mut()))
            .zip(force)
        {
            if disc.dt != dt {
                *disc = Discretization::new(p, dt);
            }
            for ax in 0..3 {
                let x = disc.phi * Vector2::new(st.d[ax], st.v[ax]) + disc.gamma * f[ax];
                st.d[ax] = x[0];
                st.v[ax] = x[1];
            }
            let unforced = f.iter().all(|&c| c == 0.0);
            if unforced && st.d.amax() < SNAP && st.v.amax() < SNAP {
                *st = PointState::REST;
            } else {
                st.a = (f - st.v * p.b - st.d * p.k) / p.m;
            }
        }
    }

    /// Put every point back at rest on its nominal place.
    pub fn reset(&mut self) {
        self.state.fill(PointState::REST);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one(p: MassSpringDamper) -> ControlPointDynamics {
        ControlPointDynamics::new(vec![p], false)
    }

    #[test]
    fn paper_values_are_critically_damped() {
        assert!((MassSpringDamper::PAPER_INTERIOR.damping_ratio() - 1.0).abs() < 1e-12);
        // 310 vs 2 sqrt(20 * 1200) = 309.84: the paper rounded.
        assert!((MassSpringDamper::PAPER_ENDS.damping_ratio() - 1.0).abs() < 1e-3);
    }

    #[test]
    fn no_force_decays_without_overshoot() {
        for p in [
            MassSpringDamper::PAPER_INTERIOR,
            MassSpringDamper::PAPER_ENDS,
        ] {
            let mut dynp = one(p);
            dynp.state[0].d = Vector3::new(0.1, -0.05, 0.02);
            let zero = [Vector3::zeros()];
            let mut prev = dynp.states()[0].d.abs();
            for _ in 0..5000 {
                dynp.step(&zero, 1e-3);
                let d = dynp.states()[0].d;
                // Critically damped from rest: every axis shrinks monotonically and never
                // changes sign.
                assert!(d[0] >= 0.0 && d[1] <= 0.0 && d[2] >= 0.0);
                assert!(d.abs().iter().zip(prev.iter()).all(|(a, b)| a <= b));
                prev = d.abs();
            }
            assert_eq!(
                dynp.states()[0].d,
                Vector3::zeros(),
                "snaps to exactly nominal"
            );
        }
    }

    #[test]
    fn constant_force_settles_at_f_over_k() {
        let p = MassSpringDamper::PAPER_INTERIOR;
        let mut dynp = one(p);
        let f = [Vector3::new(9.0, -18.0, 3.6)];
        for _ in 0..10_000 {
            dynp.step(&f, 1e-3);
        }
        let want = f[0] / p.k;
        assert!((dynp.states()[0].d - want).amax() < 1e-12);
    }

    #[test]
    fn exact_discretisation_is_independent_of_step_size() {
        let p = MassSpringDamper::PAPER_INTERIOR;
        let (mut fine, mut coarse) = (one(p), one(p));
        let f = [Vector3::new(5.0, 0.0, 0.0)];
        for _ in 0..1000 {
            fine.step(&f, 1e-3);
        }
        for _ in 0..10 {
            coarse.step(&f, 0.1);
        }
        assert!((fine.states()[0].d - coarse.states()[0].d).amax() < 1e-12);
        // Even a huge step stays bounded (unconditional stability).
        let mut huge = one(p);
        huge.step(&f, 10.0);
        assert!((huge.states()[0].d[0] - 5.0 / p.k).abs() < 1e-6);
    }

    #[test]
    fn settling_time_of_paper_values() {
        // From 0.1 m to within 1 mm.
        let t_int = MassSpringDamper::PAPER_INTERIOR.settling_time(0.1, 1e-3);
        let t_end = MassSpringDamper::PAPER_ENDS.settling_time(0.1, 1e-3);
        assert!((1.0..1.3).contains(&t_int), "{t_int}");
        assert!((0.7..1.1).contains(&t_end), "{t_end}");
    }

    #[test]
    fn rigid_points_never_move() {
        let mut dynp = ControlPointDynamics::new(vec![MassSpringDamper::PAPER_INTERIOR], true);
        dynp.step(&[Vector3::new(1e6, 0.0, 0.0)], 1e-3);
        assert_eq!(dynp.states()[0].d, Vector3::zeros());
    }
}
