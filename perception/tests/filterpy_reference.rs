//! The Kalman filter against filterpy's `KalmanFilter` (vectors made by
//! `perception/scripts/gen_kalman_vectors.py`).

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};
use perception::kalman::Kf;
use serde::Deserialize;

#[derive(Deserialize)]
struct File {
    cases: Vec<Case>,
}

#[derive(Deserialize)]
struct Case {
    name: String,
    dim: usize,
    q: f64,
    r: Vec<Vec<f64>>,
    x0: Vec<f64>,
    p0: Vec<Vec<f64>>,
    steps: Vec<Step>,
}

#[derive(Deserialize)]
struct Step {
    dt: f64,
    z: Vec<f64>,
    x: Vec<f64>,
    p: Vec<Vec<f64>>,
    lead: f64,
    x_ahead: Vec<f64>,
}

fn run<const D: usize>(c: &Case) {
    assert_eq!(c.dim, D);
    let r = Matrix3::from_fn(|i, j| c.r[i][j]);
    let mut kf = Kf::<D> {
        x: SVector::<f64, D>::from_fn(|i, _| c.x0[i]),
        p: SMatrix::<f64, D, D>::from_fn(|i, j| c.p0[i][j]),
        t: 0.0,
    };
    let mut t = 0.0;
    let (mut wx, mut wp, mut wa) = (0.0f64, 0.0f64, 0.0f64);
    for s in &c.steps {
        t += s.dt;
        kf.predict_to(t, c.q);
        kf.update(&Vector3::new(s.z[0], s.z[1], s.z[2]), &r)
            .unwrap();
        // What the tracker reports `lead` later: position and velocity predicted together.
        let (pos, _) = kf.predict_position(s.lead, c.q);
        let vel = kf.predict_velocity(s.lead);
        for i in 0..3 {
            wa = wa.max((pos[i] - s.x_ahead[i]).abs());
            wa = wa.max((vel[i] - s.x_ahead[3 + i]).abs());
        }
        for i in 0..D {
            wx = wx.max((kf.x[i] - s.x[i]).abs());
            for j in 0..D {
                let scale = s.p[i][i]
                    .abs()
                    .max(s.p[j][j].abs())
                    .sqrt()
                    .powi(2)
                    .max(1e-12);
                wp = wp.max((kf.p[(i, j)] - s.p[i][j]).abs() / scale);
            }
        }
    }
    assert!(wx < 1e-9, "{}: state differs by {wx}", c.name);
    assert!(
        wa < 1e-9,
        "{}: predicted position or velocity differs by {wa}",
        c.name
    );
    assert!(
        wp < 1e-9,
        "{}: covariance differs by {wp} (relative)",
        c.name
    );
}

#[test]
fn cv_and_ca_match_filterpy() {
    let f: File = serde_json::from_str(include_str!("data/kalman_filterpy.json")).unwrap();
    assert_eq!(f.cases.len(), 2);
    run::<6>(&f.cases[0]);
    run::<9>(&f.cases[1]);
}
