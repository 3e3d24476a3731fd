//! Our Panda model against an independent one, franka-rs 0.4's offline FER model
//! (`franka::Model::native_fer`): the kinematics on 250 random configurations inside the joint
//! limits, the ready pose, and our error names against libfranka's. The vectors are franka-rs's
//! own output, `panda/tests/data/franka_rs.json`, written by `panda/reference` (`cargo run
//! --release --manifest-path panda/reference/Cargo.toml > panda/tests/data/franka_rs.json`), so
//! that the tests need not build franka-rs.

use crate::common;
use common::reference;
use nalgebra::Vector3;
use panda::Q_HOME;
use panda::kinematics::{Joints, flange_pose, jacobian};

#[test]
fn forward_kinematics_and_jacobian_match_franka_rs_on_250_configurations() {
    let r = reference();
    assert_eq!(r.cases.len(), 250);
    let (mut worst_p, mut worst_r, mut worst_j) = (0.0f64, 0.0f64, 0.0f64);
    for c in &r.cases {
        let q = Joints::from_row_slice(&c.q);
        let ours = flange_pose(&q).to_homogeneous();
        for col in 0..4 {
            for row in 0..3 {
                let d = (ours[(row, col)] - c.flange[col * 4 + row]).abs();
                if col == 3 {
                    worst_p = worst_p.max(d);
                } else {
                    worst_r = worst_r.max(d);
                }
            }
        }
        let (j, _) = jacobian(&q);
        for col in 0..7 {
            for row in 0..6 {
                worst_j = worst_j.max((j[(row, col)] - c.jacobian[col * 6 + row]).abs());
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
    let theirs = reference().home_flange;
    assert!((p - Vector3::new(theirs[12], theirs[13], theirs[14])).amax() < 1e-12);
}

#[test]
fn every_error_name_is_libfrankas() {
    let names = reference().error_names;
    assert!(names.len() > 30, "libfranka's list");
    for e in panda::PandaError::ALL {
        if e == panda::PandaError::NonFiniteCommand {
            continue; // an exception in libfranka, not a robot error
        }
        assert!(
            names.contains(&e.name()),
            "{} is not a libfranka error name",
            e.name()
        );
    }
}
