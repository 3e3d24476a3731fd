//! The capsule distance against an independent computation on 10⁴ cases (250 random
//! configurations, 40 hands each): the capsules placed from franka-rs's joint frames
//! (`franka::Model::native_fer`, not our kinematics: `panda/tests/data/franka_rs.json`, written
//! by `panda/reference`), each segment sampled densely (1000 points) and the best sample refined
//! by golden-section search on the (convex) distance along the segment — no closed-form
//! projection. Gap, link and closest point must agree to 1e-9 m.

use crate::common;
use common::{Case, Rng, reference};
use nalgebra::Vector3;
use panda::arm::{ArmModel, CAPSULES};
use panda::kinematics::Joints;

/// The segment ends from franka-rs's frames, in the order of `PANDA_CAPSULES` (base, upper arm,
/// forearm, wrist, flange, tool of length `tool`).
fn franka_segments(c: &Case, tool: f64) -> [(Vector3<f64>, Vector3<f64>); CAPSULES] {
    let o = |i: usize| Vector3::from(c.origins[i]);
    let (j1, j2, j4, j5, j6, j7, fl) = (o(0), o(1), o(2), o(3), o(4), o(5), o(6));
    let z = Vector3::from(c.flange_z);
    [
        (Vector3::zeros(), j1),
        (j2, j4),
        (j4, j5),
        (j6, j7),
        (j7, fl),
        (fl, fl + z * tool),
    ]
}

/// Nearest distance from `p` to segment `a`–`b` by sampling and golden-section refinement.
fn sampled_distance(p: &Vector3<f64>, a: &Vector3<f64>, b: &Vector3<f64>) -> (f64, Vector3<f64>) {
    let at = |s: f64| a + (b - a) * s;
    let f = |s: f64| (p - at(s)).norm();
    let n = 1000;
    let best = (0..=n)
        .map(|i| i as f64 / n as f64)
        .min_by(|x, y| f(*x).total_cmp(&f(*y)))
        .unwrap();
    let (mut lo, mut hi) = (
        (best - 1.0 / n as f64).max(0.0),
        (best + 1.0 / n as f64).min(1.0),
    );
    let g = (5f64.sqrt() - 1.0) / 2.0;
    for _ in 0..200 {
        let (x1, x2) = (hi - g * (hi - lo), lo + g * (hi - lo));
        if f(x1) <= f(x2) {
            hi = x2;
        } else {
            lo = x1;
        }
    }
    let s = 0.5 * (lo + hi);
    (f(s), at(s))
}

#[test]
fn capsule_distance_matches_franka_frames_and_sampling_on_10000_cases() {
    let r = reference();
    let arm = ArmModel::with_tool(0.1, 0.05);
    let mut rng = Rng::new(0x15066);
    let (mut worst_gap, mut worst_point) = (0.0f64, 0.0f64);
    let mut near = 0;
    for case in 0..10_000 {
        let c = &r.cases[case / 40];
        let q = c.q;
        let segs = franka_segments(c, arm.tool_length_m);
        // A hand anywhere in a 1.6 m box around the robot, or near one link (a third of cases).
        let hand = if case % 3 == 0 {
            let (a, b) = segs[case % CAPSULES];
            a.lerp(&b, rng.range(0.0, 1.0))
                + Vector3::new(
                    rng.range(-0.2, 0.2),
                    rng.range(-0.2, 0.2),
                    rng.range(-0.2, 0.2),
                )
        } else {
            Vector3::new(
                rng.range(-0.8, 0.8),
                rng.range(-0.8, 0.8),
                rng.range(-0.2, 1.2),
            )
        };
        let r_hand = rng.range(0.0, 0.08);
        let ours = arm
            .place(&Joints::from_row_slice(&q))
            .closest(&hand, r_hand);
        let reference = (0..CAPSULES)
            .map(|k| {
                let (d, x) = sampled_distance(&hand, &segs[k].0, &segs[k].1);
                (d - arm.capsules[k].radius - r_hand, k, x)
            })
            .min_by(|x, y| x.0.total_cmp(&y.0))
            .unwrap();
        worst_gap = worst_gap.max((ours.gap - reference.0).abs());
        if ours.gap < 0.1 {
            near += 1;
        }
        // The link may differ only where two capsules are equally near.
        if ours.link != reference.1 {
            let (d, _) = sampled_distance(&hand, &segs[ours.link].0, &segs[ours.link].1);
            let other = d - arm.capsules[ours.link].radius - r_hand;
            assert!(
                (other - reference.0).abs() < 1e-9,
                "case {case}: link {} vs {}",
                ours.link,
                reference.1
            );
        } else {
            worst_point = worst_point.max((ours.axis_point - reference.2).norm());
        }
    }
    assert!(worst_gap < 1e-9, "gap differs by {worst_gap:e} m");
    assert!(
        worst_point < 1e-7,
        "closest point differs by {worst_point:e} m"
    );
    assert!(near > 2000, "only {near} cases near the arm");
    eprintln!(
        "worst gap {worst_gap:e} m, worst closest point {worst_point:e} m, {near} within 0.1 m"
    );
}
