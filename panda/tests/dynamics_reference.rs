//! The mass matrix against pinocchio's composite-rigid-body algorithm on the same published
//! parameters (Gaz et al. 2019, the Franka Hand): 200 random configurations inside the joint
//! limits, written by `panda/reference/pinocchio/dynamics.py` to
//! `panda/tests/data/dynamics_pinocchio.json`.

use panda::dynamics::Dynamics;
use panda::kinematics::Joints;
use serde::Deserialize;

#[derive(Deserialize)]
struct Case {
    q: [f64; 7],
    mass_matrix: Vec<f64>,
}

#[derive(Deserialize)]
struct Reference {
    cases: Vec<Case>,
}

#[test]
fn the_mass_matrix_matches_pinocchio_on_200_configurations() {
    let r: Reference =
        serde_json::from_str(include_str!("data/dynamics_pinocchio.json")).expect("vectors");
    assert_eq!(r.cases.len(), 200);
    let d = Dynamics {
        rotors: false,
        ..Dynamics::default()
    };
    let mut worst = 0.0f64;
    for c in &r.cases {
        let m = d.mass_matrix(&Joints::from_row_slice(&c.q));
        for i in 0..7 {
            for j in 0..7 {
                worst = worst.max((m[(i, j)] - c.mass_matrix[i * 7 + j]).abs());
            }
        }
    }
    eprintln!("pinocchio agreement: {worst:e} kg·m²");
    assert!(worst < 1e-9, "{worst}");
}
