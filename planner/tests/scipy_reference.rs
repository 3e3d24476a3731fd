//! B-spline values, derivatives, arc length and interpolation against scipy.interpolate
//! (vectors made by `planner/scripts/gen_bspline_vectors.py`).

use nalgebra::Vector3;
use planner::bspline::Basis;
use serde::Deserialize;

#[derive(Deserialize)]
struct File {
    cases: Vec<Case>,
}

#[derive(Deserialize)]
struct Case {
    name: String,
    knots: Vec<f64>,
    control_points: Vec<[f64; 3]>,
    s: Vec<f64>,
    p: Vec<[f64; 3]>,
    dp: Vec<[f64; 3]>,
    ddp: Vec<[f64; 3]>,
    arc_length: f64,
    greville: Vec<f64>,
    via_points: Vec<[f64; 3]>,
    interpolated_control_points: Vec<[f64; 3]>,
}

fn v(a: &[f64; 3]) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}

fn cases() -> Vec<Case> {
    let text = include_str!("data/bspline_scipy.json");
    let f: File = serde_json::from_str(text).expect("reference vectors parse");
    assert!(f.cases.len() >= 5);
    f.cases
}

#[test]
fn values_and_derivatives_match_scipy_to_1e12() {
    for c in cases() {
        let n = c.control_points.len();
        let basis = Basis::clamped_uniform(n).unwrap();
        assert_eq!(basis.knots(), &c.knots[..], "{}: knots", c.name);
        let ctrl: Vec<_> = c.control_points.iter().map(v).collect();
        let mut worst = [0.0f64; 3];
        for (i, &s) in c.s.iter().enumerate() {
            let got = basis.eval(&ctrl, s);
            // Second derivatives are O(100) m for these parameterisations: compare relative to
            // the magnitude, absolute below 1.
            for (d, (g, w)) in [(got.p, &c.p[i]), (got.dp, &c.dp[i]), (got.ddp, &c.ddp[i])]
                .into_iter()
                .enumerate()
            {
                let w = v(w);
                let err = (g - w).amax() / w.amax().max(1.0);
                worst[d] = worst[d].max(err);
            }
        }
        assert!(
            worst.iter().all(|&e| e <= 1e-12),
            "{}: worst {worst:?}",
            c.name
        );
    }
}

#[test]
fn arc_length_matches_scipy_quad() {
    for c in cases() {
        let basis = Basis::clamped_uniform(c.control_points.len()).unwrap();
        let ctrl: Vec<_> = c.control_points.iter().map(v).collect();
        let got = basis.arc_length(&ctrl);
        assert!(
            (got - c.arc_length).abs() <= 1e-9 * c.arc_length,
            "{}: {got} vs {}",
            c.name,
            c.arc_length
        );
    }
}

#[test]
fn greville_and_interpolation_match_scipy() {
    for c in cases() {
        let n = c.via_points.len();
        let basis = Basis::clamped_uniform(n).unwrap();
        for (i, &g) in c.greville.iter().enumerate() {
            assert!(
                (basis.greville(i) - g).abs() < 1e-15,
                "{}: greville {i}",
                c.name
            );
        }
        let via: Vec<_> = c.via_points.iter().map(v).collect();
        let got = basis.interpolate(&via).unwrap();
        for (i, (g, w)) in got.iter().zip(&c.interpolated_control_points).enumerate() {
            assert!(
                (g - v(w)).amax() < 1e-12,
                "{}: control point {i}: {g:?} vs {w:?}",
                c.name
            );
        }
    }
}
