//! The Panda's rigid-body inertia (`docs/design.md` §12.3): the joint-space mass matrix `M(q)`
//! from published link parameters, and the effective mass of a point of the arm in a
//! direction, as power and force limiting (ISO/TS 15066) needs it.
//!
//! Link masses, centres of mass and inertia tensors are the feasible parameters identified by
//! Gaz, Cognetti, Oliva, Robuffo Giordano and De Luca ("Dynamic Identification of the Franka
//! Emika Panda Robot With Retrieval of Feasible Parameters Using Penalty-Based Optimization",
//! IEEE RA-L 4(4), 2019; supplementary material, tables VIII and IX): each link's centre of
//! mass in its own modified-DH frame, its inertia about the centre of mass with the axes of that
//! frame. The tool on the flange is a rigid body of its own ([`Payload`]; by default the Franka
//! Hand as Franka publishes it: 0.73 kg, centre of mass (−0.01, 0, 0.03) m in the flange frame,
//! principal inertia (0.001, 0.0025, 0.0017) kg·m²).
//!
//! `M(q) = Σ_i m_i J_v,iᵀ J_v,i + J_ω,iᵀ R_i I_i R_iᵀ J_ω,i` (the composite sum over the links,
//! each Jacobian taken at the link's centre of mass), plus, optionally, each joint's reflected
//! motor inertia on the diagonal ([`REFLECTED_INERTIA`]). A point `x` of link `b` with the
//! positional Jacobian `J_x` has the Cartesian inverse inertia `Λ⁻¹ = J_x M⁻¹ J_xᵀ`; in a
//! contact along the unit normal `n` it acts as the mass `1 / (nᵀ Λ⁻¹ n)`, and the largest
//! kinetic energy it can put into any contact while moving at `v` is `½ vᵀ Λ v`
//! (`max_n (v·n)² / (nᵀ Λ⁻¹ n) = vᵀ Λ v`, Cauchy–Schwarz in the metric `Λ⁻¹`).
//!
//! Checked against pinocchio's composite-rigid-body algorithm on the same parameters
//! (`panda/reference/pinocchio/dynamics.py`, vectors in `panda/tests/data/dynamics_pinocchio.json`).
//! The closed form the authors publish in C++ is built on their identified dynamic coefficients
//! rather than these parameters and differs from them in small terms (joint 7 about its axis:
//! 0.0013 against 0.0049 kg·m², as their table III lists both).

use nalgebra::{Matrix3, SMatrix, Vector3};

use crate::kinematics::{Joints, joint_frames};
use crate::spec::DOF;

/// The 7×7 joint-space mass matrix.
pub type MassMatrix = SMatrix<f64, DOF, DOF>;

/// A rigid body: mass, centre of mass in its frame, inertia about the centre of mass in the
/// axes of its frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidBody {
    /// Mass (kg).
    pub mass: f64,
    /// Centre of mass in the body's frame (m).
    pub com: [f64; 3],
    /// Inertia about the centre of mass: xx, xy, xz, yy, yz, zz (kg·m²).
    pub inertia: [f64; 6],
}

impl RigidBody {
    fn tensor(&self) -> Matrix3<f64> {
        let [xx, xy, xz, yy, yz, zz] = self.inertia;
        Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz)
    }
}

/// Links 1–7 (Gaz et al. 2019, tables VIII and IX), each in its modified-DH joint frame.
pub const LINKS: [RigidBody; DOF] = [
    RigidBody {
        mass: 4.970684,
        com: [3.875e-03, 2.081e-03, 0.0],
        inertia: [
            7.0337e-01,
            -1.3900e-04,
            6.7720e-03,
            7.0661e-01,
            1.9169e-02,
            9.1170e-03,
        ],
    },
    RigidBody {
        mass: 0.646926,
        com: [-3.141e-03, -2.872e-02, 3.495e-03],
        inertia: [
            7.9620e-03,
            -3.9250e-03,
            1.0254e-02,
            2.8110e-02,
            7.0400e-04,
            2.5995e-02,
        ],
    },
    RigidBody {
        mass: 3.228604,
        com: [2.7518e-02, 3.9252e-02, -6.6502e-02],
        inertia: [
            3.7242e-02,
            -4.7610e-03,
            -1.1396e-02,
            3.6155e-02,
            -1.2805e-02,
            1.0830e-02,
        ],
    },
    RigidBody {
        mass: 3.587895,
        com: [-5.317e-02, 1.04419e-01, 2.7454e-02],
        inertia: [
            2.5853e-02,
            7.7960e-03,
            -1.3320e-03,
            1.9552e-02,
            8.6410e-03,
            2.8323e-02,
        ],
    },
    RigidBody {
        mass: 1.225946,
        com: [-1.1953e-02, 4.1065e-02, -3.8437e-02],
        inertia: [
            3.5549e-02,
            -2.1170e-03,
            -4.0370e-03,
            2.9474e-02,
            2.2900e-04,
            8.6270e-03,
        ],
    },
    RigidBody {
        mass: 1.666555,
        com: [6.0149e-02, -1.4117e-02, -1.0517e-02],
        inertia: [
            1.9640e-03,
            1.0900e-04,
            -1.1580e-03,
            4.3540e-03,
            3.4100e-04,
            5.4330e-03,
        ],
    },
    RigidBody {
        mass: 7.35522e-01,
        com: [1.0517e-02, -4.252e-03, 6.1597e-02],
        inertia: [
            1.2516e-02,
            -4.2800e-04,
            -1.1960e-03,
            1.0027e-02,
            -7.4100e-04,
            4.8150e-03,
        ],
    },
];

/// Each joint's motor inertia reflected through its gear (kg·m²). Franka publishes these for
/// its FR3 arm (0.606 for axes 1–2, 0.462 for 3–4, 0.206 for 5–7), not for the Panda; the
/// drives are the same family. In a contact faster than the joint controller the rotors move
/// with the links, so they add to the effective mass.
pub const REFLECTED_INERTIA: [f64; DOF] = [
    0.605721456,
    0.605721456,
    0.462474144,
    0.462474144,
    0.205544064,
    0.205544064,
    0.205544064,
];

/// What the flange carries, in the flange frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Payload(pub RigidBody);

impl Payload {
    /// The Franka Hand, as Franka publishes it for the end-effector settings.
    pub const FRANKA_HAND: Self = Self(RigidBody {
        mass: 0.73,
        com: [-0.01, 0.0, 0.03],
        inertia: [0.001, 0.0, 0.0, 0.0025, 0.0, 0.0017],
    });
    /// Nothing on the flange.
    pub const NONE: Self = Self(RigidBody {
        mass: 0.0,
        com: [0.0; 3],
        inertia: [0.0; 6],
    });
}

/// The arm's inertia model: the links, what the flange carries, and whether the rotors count.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dynamics {
    /// The seven links.
    pub links: [RigidBody; DOF],
    /// The tool and load on the flange.
    pub payload: Payload,
    /// Add [`REFLECTED_INERTIA`] to the diagonal.
    pub rotors: bool,
}

impl Default for Dynamics {
    /// Gaz et al.'s links, the Franka Hand, the rotors counted.
    fn default() -> Self {
        Self {
            links: LINKS,
            payload: Payload::FRANKA_HAND,
            rotors: true,
        }
    }
}

impl Dynamics {
    /// The joint-space mass matrix at `q` (kg·m², symmetric positive definite).
    pub fn mass_matrix(&self, q: &Joints) -> MassMatrix {
        let frames = joint_frames(q);
        let mut m = MassMatrix::zeros();
        // Bodies: link i (0-based) in joint frame i, moved by joints 0..=i; the payload in the
        // flange frame, moved by all seven.
        for i in 0..=DOF {
            let (body, frame, moved) = if i < DOF {
                (&self.links[i], &frames[i], i + 1)
            } else {
                (&self.payload.0, &frames[DOF], DOF)
            };
            if body.mass <= 0.0 {
                continue;
            }
            let c = frame * nalgebra::Point3::from(Vector3::from(body.com));
            let r = frame.rotation.to_rotation_matrix();
            let inertia = r.matrix() * body.tensor() * r.matrix().transpose();
            let mut jv = SMatrix::<f64, 3, DOF>::zeros();
            let mut jw = SMatrix::<f64, 3, DOF>::zeros();
            for (j, f) in frames[..moved].iter().enumerate() {
                let z = f.rotation * Vector3::z();
                jv.set_column(j, &z.cross(&(c.coords - f.translation.vector)));
                jw.set_column(j, &z);
            }
            m += jv.transpose() * jv * body.mass + jw.transpose() * inertia * jw;
        }
        if self.rotors {
            for (j, r) in REFLECTED_INERTIA.iter().enumerate() {
                m[(j, j)] += r;
            }
        }
        m
    }

    /// The Cartesian inverse inertia `Λ⁻¹ = J_x M⁻¹ J_xᵀ` of the point `x` (base frame) fixed
    /// to the body moved by joints `1..=moved` (`panda::arm`'s capsule bodies), at `q`. `None`
    /// if `M` is not positive definite (cannot happen with finite joints and these parameters).
    pub fn inverse_inertia_at(
        &self,
        q: &Joints,
        m: &MassMatrix,
        moved: usize,
        x: &Vector3<f64>,
    ) -> Option<Matrix3<f64>> {
        let chol = m.cholesky()?;
        Some(inverse_inertia(&joint_frames(q), &chol, moved, x))
    }
}

/// [`Dynamics::inverse_inertia_at`] with the joint frames and `M`'s Cholesky factor already at
/// hand (several points of one configuration).
pub fn inverse_inertia(
    frames: &[nalgebra::Isometry3<f64>; DOF + 1],
    chol: &nalgebra::Cholesky<f64, nalgebra::Const<DOF>>,
    moved: usize,
    x: &Vector3<f64>,
) -> Matrix3<f64> {
    let mut jx = SMatrix::<f64, 3, DOF>::zeros();
    for (j, f) in frames[..moved.min(DOF)].iter().enumerate() {
        let z = f.rotation * Vector3::z();
        jx.set_column(j, &z.cross(&(x - f.translation.vector)));
    }
    jx * chol.solve(&jx.transpose())
}

/// The largest kinetic energy a point with the inverse inertia `inv` (`Λ⁻¹`) moving at `v` can
/// put into a contact of any normal: `½ vᵀ Λ v` (J). Where `Λ⁻¹` is singular in the direction of
/// `v` (the point cannot move that way) the pseudo-inverse's value, computed on the eigenbasis.
pub fn contact_energy(inv: &Matrix3<f64>, v: &Vector3<f64>) -> f64 {
    // Well conditioned (the usual case): solve directly.
    if let Some(c) = inv.cholesky() {
        let d = c.l().diagonal();
        if d.min() > 1e-4 * d.max() {
            return 0.5 * v.dot(&c.solve(v));
        }
    }
    let e = inv.symmetric_eigen();
    let mut energy = 0.0;
    for k in 0..3 {
        let lam = e.eigenvalues[k];
        let c = e.eigenvectors.column(k).dot(v);
        if lam > 1e-9 {
            energy += c * c / lam;
        }
    }
    0.5 * energy
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spec::Q_HOME;

    #[test]
    fn the_mass_matrix_is_symmetric_positive_definite() {
        let d = Dynamics::default();
        for q in [Q_HOME, [0.3, -0.5, 0.2, -2.0, 0.4, 1.8, 0.1], [0.0; 7]] {
            let m = d.mass_matrix(&Joints::from_row_slice(&q));
            assert!((m - m.transpose()).norm() < 1e-12);
            assert!(m.cholesky().is_some(), "{m}");
        }
    }

    #[test]
    fn kinetic_energy_matches_the_links_moving_by_finite_differences() {
        // ½ q̇ᵀ M q̇ against Σ ½ m |ċ|² + ½ ωᵀ I ω with ċ, ω from two nearby poses.
        let d = Dynamics {
            rotors: false,
            ..Dynamics::default()
        };
        let q = Joints::from_row_slice(&[0.3, -0.5, 0.2, -2.0, 0.4, 1.8, 0.1]);
        let dq = Joints::from_row_slice(&[0.1, -0.2, 0.3, 0.05, -0.4, 0.2, 0.7]);
        let h = 1e-6;
        let (a, b) = (joint_frames(&q), joint_frames(&(q + dq * h)));
        let mut ke = 0.0;
        for i in 0..=DOF {
            let (body, fa, fb) = if i < DOF {
                (&d.links[i], &a[i], &b[i])
            } else {
                (&d.payload.0, &a[DOF], &b[DOF])
            };
            let com = nalgebra::Point3::from(Vector3::from(body.com));
            let v = ((fb * com) - (fa * com)) / h;
            let w = (fb.rotation * fa.rotation.inverse()).scaled_axis() / h;
            let r = fa.rotation.to_rotation_matrix();
            let inertia = r.matrix() * body.tensor() * r.matrix().transpose();
            ke += 0.5 * body.mass * v.norm_squared() + 0.5 * w.dot(&(inertia * w));
        }
        let m = d.mass_matrix(&q);
        let expect = 0.5 * dq.dot(&(m * dq));
        assert!((ke - expect).abs() < 1e-5 * expect, "{ke} vs {expect}");
    }

    #[test]
    fn the_contact_energy_is_the_worst_normal() {
        let d = Dynamics::default();
        let q = Joints::from_row_slice(&Q_HOME);
        let m = d.mass_matrix(&q);
        let x = crate::kinematics::flange_pose(&q).translation.vector;
        let inv = d.inverse_inertia_at(&q, &m, DOF, &x).unwrap();
        let v = Vector3::new(0.2, -0.1, 0.05);
        let e = contact_energy(&inv, &v);
        // Every normal's energy ½ (v·n)² / (nᵀ Λ⁻¹ n) is at most it, and some come close.
        let mut best: f64 = 0.0;
        for i in 0..2000 {
            let (th, ph) = (i as f64 * 0.7, i as f64 * 1.3);
            let n = Vector3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos());
            let en = 0.5 * v.dot(&n).powi(2) / n.dot(&(inv * n));
            assert!(en <= e * (1.0 + 1e-9));
            best = best.max(en);
        }
        assert!(best > 0.95 * e, "{best} vs {e}");
        // The Panda's flange at the ready pose weighs a few kilograms in any direction.
        let m_eff = 1.0 / Vector3::x().dot(&(inv * Vector3::x()));
        assert!((1.0..20.0).contains(&m_eff), "{m_eff}");
    }
}
