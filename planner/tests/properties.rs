//! Invariants of the B-spline (proptest).

use nalgebra::Vector3;
use planner::bspline::Basis;
use proptest::prelude::*;

fn ctrl_strategy() -> impl Strategy<Value = Vec<Vector3<f64>>> {
    (4usize..=24).prop_flat_map(|n| {
        prop::collection::vec(
            (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0).prop_map(|(x, y, z)| Vector3::new(x, y, z)),
            n,
        )
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn partition_of_unity(n in 4usize..=64, s in 0.0f64..=1.0) {
        let b = Basis::clamped_uniform(n).unwrap().eval_basis(s);
        let sums: Vec<f64> = (0..3).map(|d| b.values[d].iter().sum()).collect();
        prop_assert!((sums[0] - 1.0).abs() < 1e-13);
        prop_assert!(sums[1].abs() < 1e-9 * n as f64);
        prop_assert!(sums[2].abs() < 1e-7 * (n * n) as f64);
        prop_assert!(b.values[0].iter().all(|&v| v >= -1e-15));
    }

    #[test]
    fn endpoint_interpolation(ctrl in ctrl_strategy()) {
        let b = Basis::clamped_uniform(ctrl.len()).unwrap();
        prop_assert!((b.eval(&ctrl, 0.0).p - ctrl[0]).amax() < 1e-14);
        prop_assert!((b.eval(&ctrl, 1.0).p - ctrl[ctrl.len() - 1]).amax() < 1e-14);
    }

    #[test]
    fn local_support(ctrl in ctrl_strategy(), pick in 0usize..64, bump in -0.5f64..0.5, s in 0.0f64..=1.0) {
        let n = ctrl.len();
        let i = pick % n;
        let b = Basis::clamped_uniform(n).unwrap();
        let mut moved = ctrl.clone();
        moved[i] += Vector3::new(bump, -bump, 0.5 * bump);
        let t = b.knots();
        let diff = (b.eval(&moved, s).p - b.eval(&ctrl, s).p).amax();
        if s < t[i] || s > t[i + 4] {
            prop_assert!(diff == 0.0, "moving p_{i} changed s = {s} outside [{}, {}]", t[i], t[i + 4]);
        }
    }

    #[test]
    fn c2_continuity_at_knots(ctrl in ctrl_strategy()) {
        let n = ctrl.len();
        let b = Basis::clamped_uniform(n).unwrap();
        let h = 1e-8;
        for k in 4..n {
            let t = b.knots()[k];
            let (l, r) = (b.eval(&ctrl, t - h), b.eval(&ctrl, t + h));
            // The third derivative is bounded by ~ 6 (n-3)^3 max|Δ³p|, so over 2h the jump must
            // be tiny unless the lower derivative is discontinuous.
            let scale = 48.0 * ((n - 3) as f64).powi(3) * 2.0 * h;
            // Each lower derivative may move by at most 2h times the next one (plus rounding).
            prop_assert!((l.p - r.p).amax() <= 3.0 * h * l.dp.amax().max(r.dp.amax()) + 1e-12);
            prop_assert!((l.dp - r.dp).amax() <= 3.0 * h * l.ddp.amax().max(r.ddp.amax()) + 1e-9);
            prop_assert!((l.ddp - r.ddp).amax() < scale, "ddp jump at knot {k}");
        }
    }

    #[test]
    fn via_point_interpolation(via in ctrl_strategy()) {
        let b = Basis::clamped_uniform(via.len()).unwrap();
        let ctrl = b.interpolate(&via).unwrap();
        for (i, v) in via.iter().enumerate() {
            prop_assert!((b.eval(&ctrl, b.greville(i)).p - v).amax() < 1e-10);
        }
    }
}
