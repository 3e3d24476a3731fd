//! Extrinsic calibration of a second camera against the first from shared views of a tag
//! board ([`crate::board`]; `docs/calibration.md`, "A second camera").
//!
//! Each view pair (the board still, seen by both cameras) gives the board's pose in camera a,
//! `A_i`, and in camera b, `B_i`, from all the corners each camera saw; camera b's pose in
//! camera a is then `X_i = A_i · B_i⁻¹`. The start is the chordal mean of the `X_i` (the
//! rotation nearest the sum of their matrices, the mean translation). Then one joint
//! Levenberg–Marquardt adjustment of `X` and every board pose `A_i` minimises the pixel
//! reprojection error of every corner in both cameras (corner `m` of view i at `A_i m` in
//! camera a and at `X⁻¹ A_i m` in camera b), so that neither camera's depth error is taken as
//! the truth. Residuals: the reprojection RMS and largest error per camera after the
//! adjustment, and the spread of the single-view `X_i` about the result.

use nalgebra::{
    DMatrix, DVector, Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector2,
    Vector3,
};
use serde::Serialize;

use crate::board::Board;
use crate::camera::Intrinsics;
use crate::detect::TagObservation;

/// Fewest tags of the board a camera must see in a view for it to count.
pub const MIN_TAGS: usize = 2;

/// Why no calibration.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    /// Too few views show the board to both cameras.
    #[error(
        "{usable} view pair(s) show at least {MIN_TAGS} board tags to both cameras; {needed} are needed"
    )]
    TooFewViews {
        /// Usable pairs.
        usable: usize,
        /// Needed.
        needed: usize,
    },
}

/// One view pair's correspondences, board points and pixels, in each camera.
#[derive(Debug, Clone, Default)]
pub struct ViewPair {
    /// Camera a's board points and pixels.
    pub a: (Vec<Vector2<f64>>, Vec<Vector2<f64>>),
    /// Camera b's.
    pub b: (Vec<Vector2<f64>>, Vec<Vector2<f64>>),
}

impl ViewPair {
    /// The pair of what the two cameras detected (`None` unless each saw [`MIN_TAGS`] of the
    /// board's tags).
    pub fn of(
        board: &Board,
        a: &[(u32, TagObservation)],
        b: &[(u32, TagObservation)],
    ) -> Option<Self> {
        let on = |s: &[(u32, TagObservation)]| {
            s.iter()
                .filter(|(id, _)| board.centre(*id).is_some())
                .count()
        };
        (on(a) >= MIN_TAGS && on(b) >= MIN_TAGS).then(|| Self {
            a: board.correspondences(a),
            b: board.correspondences(b),
        })
    }
}

/// The result.
#[derive(Debug, Clone, Serialize)]
pub struct Calibration {
    /// Camera b's pose in camera a's frame (b → a).
    #[serde(skip)]
    pub b_in_a: Isometry3<f64>,
    /// View pairs used.
    pub views: usize,
    /// Reprojection error after the adjustment, camera a (px): root mean square, largest.
    pub rms_px_a: f64,
    /// Largest reprojection error in camera a (px).
    pub max_px_a: f64,
    /// Camera b's root mean square (px).
    pub rms_px_b: f64,
    /// Largest reprojection error in camera b (px).
    pub max_px_b: f64,
    /// The single views' estimates about the result: translation RMS and largest (m).
    pub spread_rms_m: f64,
    /// Largest single-view translation difference (m).
    pub spread_max_m: f64,
    /// Rotation RMS and largest (deg).
    pub spread_rms_deg: f64,
    /// Largest single-view rotation difference (deg).
    pub spread_max_deg: f64,
}

fn project(cam: &Intrinsics, pose: &Isometry3<f64>, m: &Vector2<f64>) -> Option<Vector2<f64>> {
    cam.project(&(pose * Point3::new(m.x, m.y, 0.0)))
}

/// A pose moved by `d` (rotation vector then translation, applied on the left).
fn moved(p: &Isometry3<f64>, d: &[f64]) -> Isometry3<f64> {
    let w = UnitQuaternion::from_scaled_axis(Vector3::new(d[0], d[1], d[2]));
    Isometry3::from_parts(
        Translation3::from(w * p.translation.vector + Vector3::new(d[3], d[4], d[5])),
        w * p.rotation,
    )
}

/// View `v`'s residuals (px) with board pose `a` and camera b at `x` in camera a; a point
/// behind a camera counts 1000 px.
fn residuals(
    v: &ViewPair,
    a: &Isometry3<f64>,
    x_inv_a: &Isometry3<f64>,
    cam_a: &Intrinsics,
    cam_b: &Intrinsics,
    out: &mut Vec<f64>,
) {
    out.clear();
    for (cam, pose, (model, px)) in [(cam_a, a, &v.a), (cam_b, x_inv_a, &v.b)] {
        for (m, p) in model.iter().zip(px) {
            match project(cam, pose, m) {
                Some(q) => out.extend_from_slice(&[q.x - p.x, q.y - p.y]),
                None => out.extend_from_slice(&[1000.0, 1000.0]),
            }
        }
    }
}

/// Calibrate camera b against camera a from `views`.
pub fn calibrate(
    views: &[ViewPair],
    cam_a: &Intrinsics,
    cam_b: &Intrinsics,
) -> Result<Calibration, CalibrationError> {
    // Single-view poses.
    let mut used = Vec::new();
    let mut boards = Vec::new();
    let mut singles = Vec::new();
    for v in views {
        let (Ok(pa), Ok(pb)) = (
            crate::pose::solve_points(&v.a.0, &v.a.1, cam_a),
            crate::pose::solve_points(&v.b.0, &v.b.1, cam_b),
        ) else {
            continue;
        };
        let iso = |p: crate::pose::PlanarPose| {
            Isometry3::from_parts(Translation3::from(p.translation), p.rotation)
        };
        let (a, b) = (iso(pa), iso(pb));
        used.push(v);
        boards.push(a);
        singles.push(a * b.inverse());
    }
    const NEEDED: usize = 3;
    if used.len() < NEEDED {
        return Err(CalibrationError::TooFewViews {
            usable: used.len(),
            needed: NEEDED,
        });
    }
    let n = used.len() as f64;
    let rsum: Matrix3<f64> = singles
        .iter()
        .map(|x| *x.rotation.to_rotation_matrix().matrix())
        .sum();
    let r0 = Rotation3::from_matrix_unchecked(crate::pose::nearest_rotation(&rsum));
    let t0 = singles
        .iter()
        .map(|x| x.translation.vector)
        .sum::<Vector3<f64>>()
        / n;
    let mut x = Isometry3::from_parts(
        Translation3::from(t0),
        UnitQuaternion::from_rotation_matrix(&r0),
    );
    adjust(&used, &mut boards, &mut x, cam_a, cam_b);

    // Residuals.
    let (mut ea, mut eb) = (Vec::new(), Vec::new());
    let mut r = Vec::new();
    for (v, a) in used.iter().zip(&boards) {
        residuals(v, a, &(x.inverse() * a), cam_a, cam_b, &mut r);
        let na = v.a.0.len();
        for (k, e) in r.chunks(2).enumerate() {
            let d = (e[0] * e[0] + e[1] * e[1]).sqrt();
            if k < na { ea.push(d) } else { eb.push(d) }
        }
    }
    let rms = |e: &[f64]| (e.iter().map(|v| v * v).sum::<f64>() / e.len().max(1) as f64).sqrt();
    let max = |e: &[f64]| e.iter().copied().fold(0.0, f64::max);
    let dt: Vec<f64> = singles
        .iter()
        .map(|s| (s.translation.vector - x.translation.vector).norm())
        .collect();
    let dr: Vec<f64> = singles
        .iter()
        .map(|s| s.rotation.angle_to(&x.rotation).to_degrees())
        .collect();
    Ok(Calibration {
        b_in_a: x,
        views: used.len(),
        rms_px_a: rms(&ea),
        max_px_a: max(&ea),
        rms_px_b: rms(&eb),
        max_px_b: max(&eb),
        spread_rms_m: rms(&dt),
        spread_max_m: max(&dt),
        spread_rms_deg: rms(&dr),
        spread_max_deg: max(&dr),
    })
}

/// The joint adjustment: parameters `x` (6) then every board pose (6 each); each view's
/// residuals depend on `x` and its own board only, so the normal equations are summed view by
/// view from a numeric 12-column Jacobian.
fn adjust(
    views: &[&ViewPair],
    boards: &mut [Isometry3<f64>],
    x: &mut Isometry3<f64>,
    cam_a: &Intrinsics,
    cam_b: &Intrinsics,
) {
    let p = 6 + 6 * views.len();
    let total = |boards: &[Isometry3<f64>], x: &Isometry3<f64>| -> f64 {
        let mut r = Vec::new();
        let xi = x.inverse();
        views
            .iter()
            .zip(boards)
            .map(|(v, a)| {
                residuals(v, a, &(xi * a), cam_a, cam_b, &mut r);
                r.iter().map(|e| e * e).sum::<f64>()
            })
            .sum()
    };
    let mut cost = total(boards, x);
    let mut mu = 1e-3;
    let (mut r0, mut r1) = (Vec::new(), Vec::new());
    let h = 1e-6;
    for _ in 0..40 {
        let mut jtj = DMatrix::<f64>::zeros(p, p);
        let mut jtr = DVector::<f64>::zeros(p);
        let xi = x.inverse();
        for (i, (v, a)) in views.iter().zip(boards.iter()).enumerate() {
            residuals(v, a, &(xi * a), cam_a, cam_b, &mut r0);
            let m = r0.len();
            let mut j = DMatrix::<f64>::zeros(m, 12);
            for k in 0..12 {
                let mut d = [0.0; 6];
                d[k % 6] = h;
                let (xx, aa) = if k < 6 {
                    (moved(x, &d), *a)
                } else {
                    (*x, moved(a, &d))
                };
                residuals(v, &aa, &(xx.inverse() * aa), cam_a, cam_b, &mut r1);
                for row in 0..m {
                    j[(row, k)] = (r1[row] - r0[row]) / h;
                }
            }
            let jt = j.transpose();
            let g = &jt * &j;
            let e = &jt * DVector::from_column_slice(&r0);
            let idx = |k: usize| if k < 6 { k } else { 6 + 6 * i + (k - 6) };
            for a in 0..12 {
                jtr[idx(a)] += e[a];
                for b in 0..12 {
                    jtj[(idx(a), idx(b))] += g[(a, b)];
                }
            }
        }
        let mut improved = false;
        for _ in 0..10 {
            let mut lhs = jtj.clone();
            for k in 0..p {
                lhs[(k, k)] += mu * jtj[(k, k)].max(1e-9);
            }
            let Some(ch) = lhs.cholesky() else {
                mu *= 10.0;
                continue;
            };
            let delta = ch.solve(&-&jtr);
            let x2 = moved(x, &delta.as_slice()[..6]);
            let b2: Vec<Isometry3<f64>> = boards
                .iter()
                .enumerate()
                .map(|(i, a)| moved(a, &delta.as_slice()[6 + 6 * i..12 + 6 * i]))
                .collect();
            let c2 = total(&b2, &x2);
            if c2 <= cost {
                let small = cost - c2 < 1e-12 * (1.0 + cost);
                *x = x2;
                boards.copy_from_slice(&b2);
                cost = c2;
                mu = (mu * 0.3).max(1e-12);
                improved = !small;
                break;
            }
            mu *= 10.0;
        }
        if !improved {
            break;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Exact pixels of a board seen by two cameras: the calibration gives camera b back, and
    /// pixel noise moves it little.
    #[test]
    fn exact_and_noisy_views_give_the_second_camera_back() {
        let board = Board {
            family: "tag36h11".into(),
            rows: 3,
            cols: 4,
            tag_size_m: 0.08,
            spacing_m: 0.02,
            first_id: 0,
        };
        let cam = Intrinsics::default();
        // Camera b 0.8 m to the side of a, turned 35° towards the board.
        let b_in_a = Isometry3::from_parts(
            Translation3::new(0.8, 0.05, 0.1),
            UnitQuaternion::from_euler_angles(0.02, -0.61, 0.03),
        );
        let mut seed = 7u64;
        let mut rnd = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed % 10_000) as f64 / 10_000.0 - 0.5
        };
        let mut exact = Vec::new();
        let mut noisy = Vec::new();
        for k in 0..8 {
            let a = Isometry3::from_parts(
                Translation3::new(0.1 * rnd() - 0.15, 0.1 * rnd() - 0.1, 1.3 + 0.3 * rnd()),
                UnitQuaternion::from_euler_angles(0.3 * rnd(), -0.3 - 0.2 * rnd(), 0.1 * k as f64),
            );
            let b = b_in_a.inverse() * a;
            let mut v = ViewPair::default();
            let mut w = ViewPair::default();
            for id in board.ids() {
                for m in board.corners(id).unwrap() {
                    for (pose, side, noisy_side) in
                        [(a, &mut v.a, &mut w.a), (b, &mut v.b, &mut w.b)]
                    {
                        let q = project(&cam, &pose, &m).unwrap();
                        side.0.push(m);
                        side.1.push(q);
                        noisy_side.0.push(m);
                        noisy_side
                            .1
                            .push(q + Vector2::new(0.6 * rnd(), 0.6 * rnd()));
                    }
                }
            }
            exact.push(v);
            noisy.push(w);
        }
        let c = calibrate(&exact, &cam, &cam).unwrap();
        assert_eq!(c.views, 8);
        assert!((c.b_in_a.translation.vector - b_in_a.translation.vector).norm() < 1e-6);
        assert!(c.b_in_a.rotation.angle_to(&b_in_a.rotation) < 1e-6);
        assert!(c.rms_px_a < 1e-6 && c.rms_px_b < 1e-6, "{c:?}");
        let c = calibrate(&noisy, &cam, &cam).unwrap();
        let dt = (c.b_in_a.translation.vector - b_in_a.translation.vector).norm();
        let dr = c.b_in_a.rotation.angle_to(&b_in_a.rotation).to_degrees();
        assert!(dt < 0.003 && dr < 0.1, "{dt} m, {dr} deg: {c:?}");
        // Uniform noise of ±0.3 px: about 0.17 px RMS per axis, 0.25 px per point.
        assert!((0.15..0.35).contains(&c.rms_px_b), "{c:?}");
        let e = calibrate(&noisy[..2], &cam, &cam).unwrap_err();
        assert!(e.to_string().contains("3 are needed"), "{e}");
    }
}
