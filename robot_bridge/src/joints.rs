//! Joint-aware limits (`docs/design.md` §9): each cycle the commanded Cartesian motion is
//! mapped to joint motion through the Panda's Jacobian at the measured configuration, and the
//! Cartesian velocity, acceleration and jerk the filter may command *in a given direction* are
//! the largest that keep every joint inside `margin` of its velocity, acceleration and jerk
//! limits. Where the arm is well conditioned the Cartesian limits bind; where a joint would
//! saturate (arm folded near the base, stretched out), the command is scaled down in the
//! directions that load that joint.
//!
//! The Panda's internal inverse kinematics for a Cartesian pose command holds the elbow (joint
//! 3), so joint motion is the solution of the 6×6 system of the other six joints with the
//! orientation held: `q̇ = M v`, `M = [J without column 3]⁻¹ [I₃; 0]` (6×3). Acceleration adds
//! the curvature term, `q̈ = M a + Ṁ v`, with `Ṁ` from the previous cycle's map; jerk is bounded
//! by `M j` alone (the robot's own low-pass filter and the margin take the rest).

use nalgebra::{Matrix3x6, Matrix6x3, Vector3, Vector6};
use panda::kinematics::{ELBOW_HELD_MOVING as MOVING, Joints, elbow_held_map, jacobian};
use panda::{DDDQ_MAX, DDQ_MAX, DQ_MAX};

/// Cartesian translation to joint motion at one configuration, with the joint limits it must
/// respect.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointMap {
    /// `q̇ = m v` for the six moving joints.
    m: Matrix6x3<f64>,
    /// The curvature term `Ṁ v` of the acceleration (rad/s²).
    curvature: Vector6<f64>,
    /// Joint velocity limits with the margin (rad/s).
    dq: Vector6<f64>,
    /// Joint acceleration limits with the margin (rad/s²).
    ddq: Vector6<f64>,
    /// Joint jerk limits with the margin (rad/s³).
    dddq: Vector6<f64>,
}

impl JointMap {
    /// The map at joint configuration `q`, keeping joints within `margin` of their limits.
    /// `prev` (the previous cycle's map) and `v` (the commanded velocity) give the curvature
    /// term over `dt`. `None` when the arm is singular for this task (no safe map).
    pub fn new(
        q: &[f64; 7],
        margin: f64,
        prev: Option<&JointMap>,
        v: &Vector3<f64>,
        dt: f64,
    ) -> Option<Self> {
        let (j, _) = jacobian(&Joints::from_row_slice(q));
        let m = elbow_held_map(&j)?;
        let curvature = match prev {
            Some(p) if dt > 0.0 => (m - p.m) * v / dt,
            _ => Vector6::zeros(),
        };
        let pick = |l: &[f64; 7]| Vector6::from_fn(|i, _| l[MOVING[i]] * margin);
        Some(Self {
            m,
            curvature,
            dq: pick(&DQ_MAX),
            ddq: pick(&DDQ_MAX),
            dddq: pick(&DDDQ_MAX),
        })
    }

    /// Joint velocities for a Cartesian velocity (the six moving joints, rad/s).
    pub fn joint_velocity(&self, v: &Vector3<f64>) -> Vector6<f64> {
        self.m * v
    }

    /// The seven joint rates for a Cartesian velocity (joint 3's is 0; rad/s).
    pub fn joint_rates(&self, v: &Vector3<f64>) -> Joints {
        panda::kinematics::elbow_held_rates(&self.m, v)
    }

    /// The largest `s ≥ 0` with `|(m d)_i| s ≤ limit_i − offset_i` for every joint.
    fn along(&self, d: &Vector3<f64>, limit: &Vector6<f64>, offset: &Vector6<f64>) -> f64 {
        let n = d.norm();
        if n < 1e-12 {
            return f64::INFINITY;
        }
        let g = self.m * (d / n);
        let mut s = f64::INFINITY;
        for i in 0..6 {
            let room = (limit[i] - offset[i].abs()).max(0.05 * limit[i]);
            if g[i].abs() > 1e-12 {
                s = s.min(room / g[i].abs());
            }
        }
        s
    }

    /// Largest speed in direction `d` that keeps every joint velocity within its limit (m/s).
    pub fn speed_along(&self, d: &Vector3<f64>) -> f64 {
        self.along(d, &self.dq, &Vector6::zeros())
    }

    /// The speed at which the curvature term `Ṁ v` (quadratic in the speed) uses at most half
    /// of every joint's acceleration limit, for the map's current speed `speed` (m/s); infinite
    /// when it is nowhere near. Near a singularity the configuration changes fast even at a low
    /// Cartesian speed, and this is what slows the command there.
    pub fn curvature_speed(&self, speed: f64) -> f64 {
        let mut k = f64::INFINITY;
        for i in 0..6 {
            let c = self.curvature[i].abs();
            if c > 1e-9 {
                k = k.min((0.5 * self.ddq[i] / c).sqrt());
            }
        }
        speed * k
    }

    /// Largest acceleration in direction `d` that keeps every joint acceleration within its
    /// limit, the curvature term included (m/s²).
    pub fn acceleration_along(&self, d: &Vector3<f64>) -> f64 {
        self.along(d, &self.ddq, &self.curvature)
    }

    /// Largest jerk in direction `d` that keeps every joint jerk within its limit (m/s³).
    pub fn jerk_along(&self, d: &Vector3<f64>) -> f64 {
        self.along(d, &self.dddq, &Vector6::zeros())
    }

    /// The worst direction's limits (for per-axis filters such as Ruckig): speed,
    /// acceleration and jerk that hold in every direction.
    pub fn isotropic(&self) -> (f64, f64, f64) {
        let rows: Matrix3x6<f64> = self.m.transpose();
        let mut out = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
        for i in 0..6 {
            let g = rows.column(i).norm();
            if g > 1e-12 {
                let room_a = (self.ddq[i] - self.curvature[i].abs()).max(0.05 * self.ddq[i]);
                out.0 = out.0.min(self.dq[i] / g);
                out.1 = out.1.min(room_a / g);
                out.2 = out.2.min(self.dddq[i] / g);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_map_inverts_the_jacobian_with_the_elbow_held() {
        let q = panda::Q_HOME;
        let map = JointMap::new(&q, 1.0, None, &Vector3::zeros(), 1e-3).unwrap();
        let v = Vector3::new(0.1, -0.2, 0.05);
        let dq6 = map.joint_velocity(&v);
        let mut dq = Joints::zeros();
        for (c, &k) in MOVING.iter().enumerate() {
            dq[k] = dq6[c];
        }
        let (j, _) = jacobian(&Joints::from_row_slice(&q));
        let twist = j * dq;
        assert!((twist.fixed_rows::<3>(0) - v).amax() < 1e-12, "{twist}");
        assert!(twist.fixed_rows::<3>(3).amax() < 1e-12, "orientation held");
    }

    #[test]
    fn directional_limits_keep_every_joint_inside_its_own() {
        let q = panda::Q_HOME;
        let map = JointMap::new(&q, 0.5, None, &Vector3::zeros(), 1e-3).unwrap();
        for d in [
            Vector3::x(),
            Vector3::y(),
            Vector3::z(),
            Vector3::new(1.0, -1.0, 0.5),
        ] {
            let s = map.speed_along(&d);
            let dq = map.joint_velocity(&(d.normalize() * s));
            for i in 0..6 {
                assert!(dq[i].abs() <= 0.5 * DQ_MAX[MOVING[i]] * (1.0 + 1e-12));
            }
            // And at least one joint is at its limit: the bound is tight.
            assert!((0..6).any(|i| (dq[i].abs() / (0.5 * DQ_MAX[MOVING[i]]) - 1.0).abs() < 1e-9));
            let a = map.acceleration_along(&d);
            let ddq = map.joint_velocity(&(d.normalize() * a));
            for i in 0..6 {
                assert!(ddq[i].abs() <= 0.5 * DDQ_MAX[MOVING[i]] * (1.0 + 1e-12));
            }
        }
        let (v, a, j) = map.isotropic();
        assert!(v <= map.speed_along(&Vector3::x()) && a <= map.acceleration_along(&Vector3::y()));
        assert!(j <= map.jerk_along(&Vector3::z()));
    }
}
