//! Our Panda model against an independent one, franka-rs 0.4: the kinematics against its
//! offline FER model (`franka::Model::native_fer`) on 1000 random configurations inside the
//! joint limits, and our error names against libfranka's.

mod common;
use common::{IDENTITY, Rng};
use franka::{Frame, Model};
use nalgebra::Vector3;
use panda::kinematics::{Joints, flange_pose, jacobian};
use panda::{DOF, Q_HOME, Q_MAX, Q_MIN};

#[test]
fn forward_kinematics_and_jacobian_match_franka_rs_on_1000_configurations() {
    let model = Model::native_fer();
    let mut rng = Rng::new(15066);
    let (mut worst_p, mut worst_r, mut worst_j) = (0.0f64, 0.0f64, 0.0f64);
    for _ in 0..1000 {
        let mut q = [0.0; DOF];
        for i in 0..DOF {
            q[i] = rng.range(Q_MIN[i], Q_MAX[i]);
        }
        let theirs = model.pose_q(Frame::Flange, &q, &IDENTITY, &IDENTITY);
        let ours = flange_pose(&Joints::from_row_slice(&q)).to_homogeneous();
        for c in 0..4 {
            for r in 0..3 {
                let d = (ours[(r, c)] - theirs[c * 4 + r]).abs();
                if c == 3 {
                    worst_p = worst_p.max(d);
                } else {
                    worst_r = worst_r.max(d);
                }
            }
        }
        let jt = model.zero_jacobian_q(Frame::Flange, &q, &IDENTITY, &IDENTITY);
        let (j, _) = jacobian(&Joints::from_row_slice(&q));
        for c in 0..DOF {
            for r in 0..6 {
                worst_j = worst_j.max((j[(r, c)] - jt[c * 6 + r]).abs());
            }
        }
    }
    eprintln!(
        "franka-rs agreement: position {worst_p:e} m, rotation {worst_r:e}, Jacobian {worst_j:e}"
    );
    assert!(worst_p < 1e-9, "position differs by {worst_p} m");
    assert!(worst_r < 1e-9, "rotation differs by {worst_r}");
    assert!(worst_j < 1e-9, "Jacobian differs by {worst_j}");
}

#[test]
fn home_pose_flange_position() {
    let p = flange_pose(&Joints::from_row_slice(&Q_HOME))
        .translation
        .vector;
    assert!(
        (p - Vector3::new(0.306891, 0.0, 0.590282)).amax() < 1e-6,
        "{p:?}"
    );
    // The number the docs give is this one.
    let doc = include_str!("../../docs/sim_robot.md");
    assert!(
        doc.contains("(0.306891, 0, 0.590282) m"),
        "docs/sim_robot.md must give the ready-pose flange as computed"
    );
    let theirs = Model::native_fer().pose_q(Frame::Flange, &Q_HOME, &IDENTITY, &IDENTITY);
    assert!((p - Vector3::new(theirs[12], theirs[13], theirs[14])).amax() < 1e-12);
}

#[test]
fn every_error_name_is_libfrankas() {
    for e in panda::PandaError::ALL {
        if e == panda::PandaError::NonFiniteCommand {
            continue; // an exception in libfranka, not a robot error
        }
        assert!(
            franka::ERROR_NAMES.contains(&e.name().as_str()),
            "{} is not a libfranka error name",
            e.name()
        );
    }
}
