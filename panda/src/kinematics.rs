//! Panda forward kinematics (modified DH, Craig), the geometric Jacobian, and inverse
//! kinematics for a Cartesian pose by damped least squares with a null-space pull towards a
//! comfortable posture and the commanded elbow (joint 3), as a Cartesian pose interface needs.

use nalgebra::{
    Isometry3, Matrix6, Matrix6x1, Matrix6x3, Quaternion, SMatrix, SVector, Translation3,
    UnitQuaternion, Vector3, Vector6,
};

use crate::spec::{DH_A, DH_ALPHA, DH_D, DOF, FLANGE_D, Q_HOME};

/// Joint vector.
pub type Joints = SVector<f64, DOF>;
/// 6×7 geometric Jacobian: rows 0–2 linear, 3–5 angular, base frame.
pub type Jacobian = SMatrix<f64, 6, DOF>;

/// The constant part of each modified-DH link, `Rot_x(alpha) Trans_x(a) Trans_z(d)`, computed
/// once: only `Rot_z(theta)` depends on the joint, so a forward pass costs seven `sincos`.
fn link_constants() -> &'static [Isometry3<f64>; DOF] {
    static C: std::sync::OnceLock<[Isometry3<f64>; DOF]> = std::sync::OnceLock::new();
    C.get_or_init(|| {
        std::array::from_fn(|i| {
            Isometry3::from_parts(
                Translation3::new(DH_A[i], 0.0, 0.0),
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), DH_ALPHA[i]),
            ) * Translation3::new(0.0, 0.0, DH_D[i])
        })
    })
}

/// Frames of joints 1..7 (index 0..6) and of the flange (index 7) in the base frame.
/// Modified DH: link `i` is `Rot_x(alpha) Trans_x(a) Rot_z(theta) Trans_z(d)`, and
/// `Rot_z(theta) Trans_z(d) = Trans_z(d) Rot_z(theta)`.
pub fn joint_frames(q: &Joints) -> [Isometry3<f64>; DOF + 1] {
    let c = link_constants();
    let mut out = [Isometry3::identity(); DOF + 1];
    let mut t = Isometry3::identity();
    for i in 0..DOF {
        let (s, co) = (0.5 * q[i]).sin_cos();
        let rz = UnitQuaternion::new_unchecked(Quaternion::new(co, 0.0, 0.0, s));
        t = t * c[i] * rz;
        out[i] = t;
    }
    out[DOF] = t * Translation3::new(0.0, 0.0, FLANGE_D);
    out
}

/// Pose of the flange in the base frame.
pub fn flange_pose(q: &Joints) -> Isometry3<f64> {
    joint_frames(q)[DOF]
}

/// Geometric Jacobian of the flange in the base frame (`v = J_v dq`, `w = J_w dq`), and the pose.
pub fn jacobian(q: &Joints) -> (Jacobian, Isometry3<f64>) {
    let frames = joint_frames(q);
    let p = frames[DOF].translation.vector;
    let mut j = Jacobian::zeros();
    for (i, f) in frames[..DOF].iter().enumerate() {
        let z = f.rotation * Vector3::z();
        let o = f.translation.vector;
        let lin = z.cross(&(p - o));
        j.fixed_view_mut::<3, 1>(0, i).copy_from(&lin);
        j.fixed_view_mut::<3, 1>(3, i).copy_from(&z);
    }
    (j, frames[DOF])
}

/// The six joints that move under a Cartesian pose command: the Panda's own inverse
/// kinematics holds joint 3 (the elbow).
pub const ELBOW_HELD_MOVING: [usize; 6] = [0, 1, 3, 4, 5, 6];

/// Flange translation to joint rates with the orientation and the elbow (joint 3) held:
/// `q̇ = M v`, `M = [J without column 3]⁻¹ [I₃; 0]` (6×3, rows in [`ELBOW_HELD_MOVING`]
/// order). `None` where the six joints are singular.
pub fn elbow_held_map(j: &Jacobian) -> Option<Matrix6x3<f64>> {
    let mut a = Matrix6::<f64>::zeros();
    for (c, &k) in ELBOW_HELD_MOVING.iter().enumerate() {
        a.set_column(c, &j.column(k));
    }
    let m: Matrix6x3<f64> = a.try_inverse()?.fixed_columns::<3>(0).into_owned();
    m.iter().all(|x| x.is_finite()).then_some(m)
}

/// The seven joint rates of a flange translation `v` through an [`elbow_held_map`] (joint 3's
/// rate is 0).
pub fn elbow_held_rates(m: &Matrix6x3<f64>, v: &Vector3<f64>) -> Joints {
    let dq6 = m * v;
    let mut dq = Joints::zeros();
    for (c, &k) in ELBOW_HELD_MOVING.iter().enumerate() {
        dq[k] = dq6[c];
    }
    dq
}

/// Pose error `[p_des − p; log(R_des Rᵀ)]` (base frame).
pub fn pose_error(target: &Isometry3<f64>, current: &Isometry3<f64>) -> Vector6<f64> {
    let ep = target.translation.vector - current.translation.vector;
    let eo = (target.rotation * current.rotation.inverse()).scaled_axis();
    Vector6::new(ep.x, ep.y, ep.z, eo.x, eo.y, eo.z)
}

/// Settings of the inverse kinematics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkSettings {
    /// Damping `lambda` of the least squares (m, rad).
    pub damping: f64,
    /// Null-space gain per iteration towards the posture (fraction of the error).
    pub null_gain: f64,
    /// Largest null-space correction per call (rad, max over joints): the posture pull must
    /// never jerk a joint (2 µrad per 1 ms cycle: a drift of 2 mrad/s, and 2 rad/s² if it
    /// switches on at once).
    pub null_max_step: f64,
    /// Weight of joint 3 (the elbow) in the weighted least squares: it moves this many times
    /// less than an unweighted solve would move it.
    pub elbow_weight: f64,
    /// Stop when the position error is below this (m) and the rotation error below 10× it (rad).
    pub tolerance: f64,
    /// Most iterations per call.
    pub max_iterations: usize,
    /// The comfortable posture pulled towards in the null space.
    pub posture: [f64; DOF],
}

impl Default for IkSettings {
    fn default() -> Self {
        Self {
            damping: 1e-3,
            null_gain: 5e-3,
            null_max_step: 2e-6,
            elbow_weight: 100.0,
            tolerance: 1e-10,
            max_iterations: 8,
            posture: Q_HOME,
        }
    }
}

/// Result of an inverse-kinematics solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkSolution {
    /// Joint positions.
    pub q: Joints,
    /// Remaining position error (m).
    pub position_error: f64,
    /// Remaining rotation error (rad).
    pub rotation_error: f64,
    /// Iterations used.
    pub iterations: usize,
    /// Flange pose at `q` (from the last forward pass, so callers need not compute it again).
    pub pose: Isometry3<f64>,
}

/// Weighted damped least squares from the seed `q0` towards `target`:
/// `dq = W⁻¹Jᵀ(J W⁻¹ Jᵀ + λ²I)⁻¹ e`, joint 3 (the elbow) `elbow_weight` times heavier so the
/// task is solved mostly by the other six joints; plus, on the first iteration, the null-space
/// term `(I − W⁻¹Jᵀ(…)⁻¹J) k (q_posture − q)` (bounded by `null_max_step`), joint 3's posture
/// replaced by `elbow` when given.
pub fn solve_ik(
    target: &Isometry3<f64>,
    q0: &Joints,
    elbow: Option<f64>,
    s: &IkSettings,
) -> IkSolution {
    let mut q = *q0;
    let mut posture = Joints::from_row_slice(&s.posture);
    if let Some(e) = elbow {
        posture[2] = e;
    }
    let mut winv = Joints::repeat(1.0);
    winv[2] = 1.0 / s.elbow_weight;
    let lambda2 = s.damping * s.damping;
    let mut iterations = 0;
    loop {
        let (j, pose) = jacobian(&q);
        let err = pose_error(target, &pose);
        let (ep, eo) = (err.fixed_rows::<3>(0).norm(), err.fixed_rows::<3>(3).norm());
        let done = IkSolution {
            q,
            position_error: ep,
            rotation_error: eo,
            iterations,
            pose,
        };
        if (ep < s.tolerance && eo < 10.0 * s.tolerance) || iterations >= s.max_iterations {
            return done;
        }
        let mut jw = j;
        jw.column_mut(2).scale_mut(winv[2]);
        let a: Matrix6<f64> = jw * j.transpose() + Matrix6::identity() * lambda2;
        let Some(chol) = a.cholesky() else {
            return done;
        };
        let y: Matrix6x1<f64> = chol.solve(&err);
        let dq_task = (j.transpose() * y).component_mul(&winv);
        // The posture pull only on the first iteration: the later ones converge on the task
        // alone (the damped pseudo-inverse leaks a little of any null-space term into it).
        let dq_null = if iterations == 0 {
            let pull = (posture - q) * s.null_gain;
            let dn = pull - (j.transpose() * chol.solve(&(j * pull))).component_mul(&winv);
            let big = dn.amax();
            if big > s.null_max_step {
                dn * (s.null_max_step / big)
            } else {
                dn
            }
        } else {
            Joints::zeros()
        };
        q += dq_task + dq_null;
        iterations += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn home_flange_position() {
        let p = flange_pose(&Joints::from_row_slice(&Q_HOME))
            .translation
            .vector;
        assert!(
            (p - Vector3::new(0.3069, 0.0, 0.5903)).amax() < 1e-4,
            "{p:?}"
        );
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let q = Joints::from_row_slice(&[0.3, -0.5, 0.2, -2.0, 0.4, 1.8, 0.1]);
        let (j, pose) = jacobian(&q);
        let h = 1e-7;
        for i in 0..DOF {
            let mut qp = q;
            qp[i] += h;
            let e = pose_error(&flange_pose(&qp), &pose) / h;
            assert!((e - j.column(i)).amax() < 1e-6, "column {i}");
        }
    }

    #[test]
    fn ik_reaches_a_nearby_pose_and_keeps_the_elbow() {
        let q0 = Joints::from_row_slice(&Q_HOME);
        let start = flange_pose(&q0);
        let target = Isometry3::from_parts(
            Translation3::from(start.translation.vector + Vector3::new(0.1, -0.15, -0.2)),
            start.rotation,
        );
        let mut q = q0;
        // Follow a straight line in 1000 steps (0.27 m/s at 1 kHz).
        for k in 1..=1000 {
            let x = k as f64 / 1000.0;
            let t = Isometry3::from_parts(
                Translation3::from(start.translation.vector.lerp(&target.translation.vector, x)),
                start.rotation,
            );
            let sol = solve_ik(&t, &q, Some(0.0), &IkSettings::default());
            assert!(
                sol.position_error < 1e-9 && sol.rotation_error < 1e-8,
                "{sol:?}"
            );
            q = sol.q;
        }
        assert!(q[2].abs() < 0.05, "elbow drifted to {}", q[2]);
    }
}
