//! The planar pose solver against OpenCV (`scripts/gen_pose_vectors.py`: solvePnP with
//! SOLVEPNP_IPPE_SQUARE, then solvePnPRefineLM), on exact and noisy corners, with and without
//! lens distortion.

use nalgebra::{UnitQuaternion, Vector2, Vector3};
use serde::Deserialize;
use vision::{Intrinsics, pose::solve_square};

#[derive(Deserialize)]
struct Case {
    noise_px: f64,
    distortion: [f64; 5],
    corners_px: [[f64; 2]; 4],
    true_translation: [f64; 3],
    opencv_translation: [f64; 3],
    opencv_rvec: [f64; 3],
    opencv_rms_px: f64,
}

#[derive(Deserialize)]
struct File {
    tag_size_m: f64,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    width: u32,
    height: u32,
    cases: Vec<Case>,
}

#[test]
fn matches_opencv_ippe_square_refined() {
    let f: File =
        serde_json::from_str(include_str!("data/opencv_pose.json")).expect("reference vectors");
    assert_eq!(f.cases.len(), 60);
    let mut worst_t: f64 = 0.0;
    let mut worst_r: f64 = 0.0;
    let mut better = 0;
    for (i, c) in f.cases.iter().enumerate() {
        let cam = Intrinsics {
            width: f.width,
            height: f.height,
            fx: f.fx,
            fy: f.fy,
            cx: f.cx,
            cy: f.cy,
            distortion: c.distortion,
        };
        let px = c.corners_px.map(|[x, y]| Vector2::new(x, y));
        let got = solve_square(&px, f.tag_size_m, &cam).unwrap_or_else(|e| panic!("case {i}: {e}"));
        let t = Vector3::from(c.opencv_translation);
        let r = UnitQuaternion::from_scaled_axis(Vector3::from(c.opencv_rvec));
        let dt = (got.translation - t).norm();
        let dr = got.rotation.angle_to(&r);
        // Never a worse minimum than OpenCV's.
        assert!(
            got.rms_px <= c.opencv_rms_px + 1e-6,
            "case {i}: rms {} above OpenCV's {}",
            got.rms_px,
            c.opencv_rms_px
        );
        if got.rms_px < c.opencv_rms_px - 1e-6 {
            // A lower minimum (the planar twin of OpenCV's): allowed on noisy corners only.
            assert!(c.noise_px > 0.0, "case {i}");
            better += 1;
            continue;
        }
        // The same minimum: translation within 1 µm per metre of range, rotation within
        // 2e-5 rad (the cost is flat in rotation for small, far tags), same reprojection error.
        assert!(
            dt <= 1e-6 * t.norm() + 1e-9,
            "case {i}: translation off by {dt} m"
        );
        assert!(dr <= 2e-5, "case {i}: rotation off by {dr} rad");
        if c.noise_px == 0.0 {
            assert!((got.translation - Vector3::from(c.true_translation)).norm() < 1e-8);
        }
        worst_t = worst_t.max(dt);
        worst_r = worst_r.max(dr);
    }
    eprintln!(
        "worst difference to OpenCV: {worst_t:.2e} m, {worst_r:.2e} rad; {better} cases with a lower minimum"
    );
    assert!(better <= 3, "{better} cases disagree with OpenCV");
}
