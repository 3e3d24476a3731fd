//! Planar pose from point correspondences: the tag's rotation and translation in the camera
//! frame from its four corners (`docs/design.md` §4.1).
//!
//! 1. Homography by the normalised DLT (Hartley): the model plane `z = 0` → undistorted
//!    normalised image points; the null vector of `AᵀA` (9×9, fixed size).
//! 2. Decomposition: `H ∝ [r1 r2 t]`, scale from the mean column norm, sign so that the tag is
//!    in front (`t_z > 0`), rotation projected onto SO(3) by SVD.
//! 3. Levenberg–Marquardt on the reprojection error in pixels (distortion included), over a
//!    left-multiplied rotation increment and the translation.
//! 4. The planar twin (Collins & Bartoli's IPPE ambiguity: the tilt mirrored about the line of
//!    sight) is refined too, and the pose with the lower reprojection error wins.
//!
//! Nothing here allocates.

use nalgebra::{
    Matrix2, Matrix2x3, Matrix3, Matrix6, Point3, Rotation3, SMatrix, SVector, UnitQuaternion,
    Vector2, Vector3, Vector6,
};

use crate::camera::Intrinsics;

/// A tag pose: tag frame → camera frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanarPose {
    /// Rotation tag → camera.
    pub rotation: UnitQuaternion<f64>,
    /// The tag's origin in the camera frame (m).
    pub translation: Vector3<f64>,
    /// Root-mean-square reprojection error (px).
    pub rms_px: f64,
}

/// Why no pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum PoseError {
    /// A coordinate is NaN or infinite.
    #[error("non-finite corner or model point")]
    NonFinite,
    /// The points do not define a plane's image (collinear, repeated, or a zero-size tag).
    #[error("degenerate point set: {0}")]
    Degenerate(&'static str),
    /// The solution puts the tag behind the camera.
    #[error("the tag would be behind the camera")]
    Behind,
}

/// The tag's corner positions in its own frame (x right, y down, z into the tag), in
/// AprilTag's detection order: bottom-left, bottom-right, top-right, top-left as seen from the
/// front (counter-clockwise in the image).
pub fn square_model(tag_size: f64) -> [Vector2<f64>; 4] {
    let h = tag_size / 2.0;
    [
        Vector2::new(-h, h),
        Vector2::new(h, h),
        Vector2::new(h, -h),
        Vector2::new(-h, -h),
    ]
}

/// Pose of a square tag of edge `tag_size` (m) from its corners in pixels (OpenCV convention,
/// [`square_model`] order).
pub fn solve_square(
    corners_px: &[Vector2<f64>; 4],
    tag_size: f64,
    cam: &Intrinsics,
) -> Result<PlanarPose, PoseError> {
    if !(tag_size.is_finite() && tag_size > 0.0) {
        return Err(PoseError::Degenerate("tag size"));
    }
    solve(&square_model(tag_size), corners_px, cam)
}

/// Pose of a planar target from `N ≥ 4` model points on `z = 0` and their pixels.
pub fn solve<const N: usize>(
    model: &[Vector2<f64>; N],
    px: &[Vector2<f64>; N],
    cam: &Intrinsics,
) -> Result<PlanarPose, PoseError> {
    check(model, px)?;
    let norm: [Vector2<f64>; N] = std::array::from_fn(|i| cam.normalise(px[i]));
    solve_normalised(model, px, &norm, cam)
}

/// [`solve`] for any number of points (a board of tags: every corner seen); `model` and `px`
/// pair up.
pub fn solve_points(
    model: &[Vector2<f64>],
    px: &[Vector2<f64>],
    cam: &Intrinsics,
) -> Result<PlanarPose, PoseError> {
    if model.len() != px.len() {
        return Err(PoseError::Degenerate("model and pixel counts differ"));
    }
    check(model, px)?;
    let norm: Vec<Vector2<f64>> = px.iter().map(|p| cam.normalise(*p)).collect();
    solve_normalised(model, px, &norm, cam)
}

fn check(model: &[Vector2<f64>], px: &[Vector2<f64>]) -> Result<(), PoseError> {
    if model.len() < 4 {
        return Err(PoseError::Degenerate("fewer than 4 points"));
    }
    if model
        .iter()
        .chain(px.iter())
        .any(|p| !p.iter().all(|v| v.is_finite()))
    {
        return Err(PoseError::NonFinite);
    }
    Ok(())
}

fn solve_normalised(
    model: &[Vector2<f64>],
    px: &[Vector2<f64>],
    norm: &[Vector2<f64>],
    cam: &Intrinsics,
) -> Result<PlanarPose, PoseError> {
    let h = homography(model, norm)?;
    let (r0, t0) = decompose(&h)?;
    let first = refine(model, px, cam, r0, t0);
    let twin = twin(&first.0, &first.1).map(|(r, t)| refine(model, px, cam, r, t));
    let (r, t, cost) = match twin {
        Some(tw) if tw.2 < first.2 && tw.1.z > 0.0 => tw,
        _ => first,
    };
    if !(t.z > 0.0) || !t.iter().all(|v| v.is_finite()) {
        return Err(PoseError::Behind);
    }
    Ok(PlanarPose {
        rotation: UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r)),
        translation: t,
        rms_px: (cost / model.len() as f64).sqrt(),
    })
}

/// Similarity that moves the points' centroid to 0 and their mean distance to √2.
fn normaliser(pts: &[Vector2<f64>]) -> Result<Matrix3<f64>, PoseError> {
    let n = pts.len() as f64;
    let c = pts.iter().sum::<Vector2<f64>>() / n;
    let d = pts.iter().map(|p| (p - c).norm()).sum::<f64>() / n;
    if !(d > 1e-12) {
        return Err(PoseError::Degenerate("all points coincide"));
    }
    let s = std::f64::consts::SQRT_2 / d;
    Ok(Matrix3::new(
        s,
        0.0,
        -s * c.x,
        0.0,
        s,
        -s * c.y,
        0.0,
        0.0,
        1.0,
    ))
}

fn apply(t: &Matrix3<f64>, p: &Vector2<f64>) -> Vector2<f64> {
    Vector2::new(t.m11 * p.x + t.m13, t.m22 * p.y + t.m23)
}

/// Homography model plane → normalised image (normalised DLT).
fn homography(model: &[Vector2<f64>], img: &[Vector2<f64>]) -> Result<Matrix3<f64>, PoseError> {
    let tm = normaliser(model)?;
    let ti = normaliser(img)?;
    let mut ata = SMatrix::<f64, 9, 9>::zeros();
    for (m, p) in model.iter().zip(img) {
        let m = apply(&tm, m);
        let p = apply(&ti, p);
        let rows = [
            SVector::<f64, 9>::from([-m.x, -m.y, -1.0, 0.0, 0.0, 0.0, p.x * m.x, p.x * m.y, p.x]),
            SVector::<f64, 9>::from([0.0, 0.0, 0.0, -m.x, -m.y, -1.0, p.y * m.x, p.y * m.y, p.y]),
        ];
        for r in &rows {
            ata += r * r.transpose();
        }
    }
    let eig = ata.symmetric_eigen();
    let (imin, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .fold(
            (0, f64::INFINITY),
            |b, (i, &v)| if v < b.1 { (i, v) } else { b },
        );
    // The rank of AᵀA must be 8: a second near-zero eigenvalue means a degenerate set.
    let mut sorted = eig.eigenvalues;
    sorted.as_mut_slice().sort_by(|a, b| a.total_cmp(b));
    if !(sorted[1] > 1e-10 * sorted[8].max(1e-300)) {
        return Err(PoseError::Degenerate("collinear or repeated points"));
    }
    let h = eig.eigenvectors.column(imin);
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    let ti_inv = ti
        .try_inverse()
        .ok_or(PoseError::Degenerate("image normaliser"))?;
    Ok(ti_inv * hn * tm)
}

/// Project a 3×3 matrix onto the nearest rotation (the extrinsic calibration's mean of the
/// single views' rotations, too).
pub(crate) fn nearest_rotation(m: &Matrix3<f64>) -> Matrix3<f64> {
    let svd = m.svd(true, true);
    let (u, vt) = (svd.u.unwrap(), svd.v_t.unwrap());
    let mut r = u * vt;
    if r.determinant() < 0.0 {
        let mut u2 = u;
        u2.column_mut(2).neg_mut();
        r = u2 * vt;
    }
    r
}

fn decompose(h: &Matrix3<f64>) -> Result<(Matrix3<f64>, Vector3<f64>), PoseError> {
    let (h1, h2, h3) = (h.column(0), h.column(1), h.column(2));
    let n = (h1.norm() + h2.norm()) / 2.0;
    if !(n > 1e-12) {
        return Err(PoseError::Degenerate("homography"));
    }
    let mut lambda = 1.0 / n;
    if h3.z * lambda < 0.0 {
        lambda = -lambda;
    }
    let r1 = h1 * lambda;
    let r2 = h2 * lambda;
    let r3 = r1.cross(&r2);
    let r = nearest_rotation(&Matrix3::from_columns(&[r1, r2, r3]));
    Ok((r, h3 * lambda))
}

/// The planar twin: the tag normal mirrored about the line of sight to the tag's centre.
fn twin(r: &Matrix3<f64>, t: &Vector3<f64>) -> Option<(Matrix3<f64>, Vector3<f64>)> {
    let v = t.try_normalize(1e-12)?;
    let n: Vector3<f64> = r.column(2).into();
    let n2 = 2.0 * n.dot(&v) * v - n;
    let rot = UnitQuaternion::rotation_between(&n, &n2)?;
    Some((rot.to_rotation_matrix().into_inner() * r, *t))
}

fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Pixel residuals and their Jacobian for one point.
fn residual(
    cam: &Intrinsics,
    r: &Matrix3<f64>,
    t: &Vector3<f64>,
    m: &Vector2<f64>,
    px: &Vector2<f64>,
) -> (Vector2<f64>, SMatrix<f64, 2, 6>) {
    let rp = r * Vector3::new(m.x, m.y, 0.0);
    let pc = rp + t;
    let z = pc.z.max(1e-9);
    let xn = Vector2::new(pc.x / z, pc.y / z);
    let proj = Matrix2x3::new(1.0 / z, 0.0, -pc.x / (z * z), 0.0, 1.0 / z, -pc.y / (z * z));
    // d(pixel)/d(normalised): focal lengths times the distortion's Jacobian.
    let d = cam.distort(xn);
    let dd = if cam.distortion.iter().any(|&v| v != 0.0) {
        let e = 1e-7;
        let dx = (cam.distort(xn + Vector2::new(e, 0.0)) - d) / e;
        let dy = (cam.distort(xn + Vector2::new(0.0, e)) - d) / e;
        Matrix2::from_columns(&[dx, dy])
    } else {
        Matrix2::identity()
    };
    let f = Matrix2::new(cam.fx, 0.0, 0.0, cam.fy);
    let res = Vector2::new(cam.fx * d.x + cam.cx - px.x, cam.fy * d.y + cam.cy - px.y);
    let jp = f * dd * proj;
    let mut j = SMatrix::<f64, 2, 6>::zeros();
    j.fixed_view_mut::<2, 3>(0, 0).copy_from(&(jp * -skew(&rp)));
    j.fixed_view_mut::<2, 3>(0, 3).copy_from(&jp);
    (res, j)
}

fn cost(
    model: &[Vector2<f64>],
    px: &[Vector2<f64>],
    cam: &Intrinsics,
    r: &Matrix3<f64>,
    t: &Vector3<f64>,
) -> f64 {
    model
        .iter()
        .zip(px)
        .map(|(m, p)| residual(cam, r, t, m, p).0.norm_squared())
        .sum()
}

/// Levenberg–Marquardt on the pixel reprojection error; returns rotation, translation and the
/// sum of squared residuals (px²).
fn refine(
    model: &[Vector2<f64>],
    px: &[Vector2<f64>],
    cam: &Intrinsics,
    mut r: Matrix3<f64>,
    mut t: Vector3<f64>,
) -> (Matrix3<f64>, Vector3<f64>, f64) {
    let mut c = cost(model, px, cam, &r, &t);
    let mut mu = 1e-3;
    for _ in 0..50 {
        let mut jtj = Matrix6::<f64>::zeros();
        let mut jtr = Vector6::<f64>::zeros();
        for (m, p) in model.iter().zip(px) {
            let (res, j) = residual(cam, &r, &t, m, p);
            jtj += j.transpose() * j;
            jtr += j.transpose() * res;
        }
        let mut improved = false;
        for _ in 0..10 {
            let mut a = jtj;
            for k in 0..6 {
                a[(k, k)] += mu * jtj[(k, k)].max(1e-9);
            }
            let Some(delta) = a.cholesky().map(|ch| ch.solve(&-jtr)) else {
                mu *= 10.0;
                continue;
            };
            let w = Vector3::new(delta[0], delta[1], delta[2]);
            let r2 = Rotation3::new(w).into_inner() * r;
            let t2 = t + Vector3::new(delta[3], delta[4], delta[5]);
            let c2 = cost(model, px, cam, &r2, &t2);
            if c2 <= c {
                let small = delta.norm() < 1e-13 || c - c2 < 1e-18 * (1.0 + c);
                r = r2;
                t = t2;
                c = c2;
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
    (nearest_rotation(&r), t, c)
}

/// Project the model with a pose (for tests and rendering checks).
pub fn reproject<const N: usize>(
    model: &[Vector2<f64>; N],
    pose: &PlanarPose,
    cam: &Intrinsics,
) -> [Option<Vector2<f64>>; N] {
    std::array::from_fn(|i| {
        let p = pose.rotation * Point3::new(model[i].x, model[i].y, 0.0) + pose.translation;
        cam.project(&p)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(rpy: [f64; 3], t: [f64; 3]) -> PlanarPose {
        PlanarPose {
            rotation: UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
            translation: Vector3::from(t),
            rms_px: 0.0,
        }
    }

    #[test]
    fn exact_corners_give_the_pose_back() {
        let cam = Intrinsics::default();
        for (rpy, t) in [
            ([0.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
            ([0.9, 0.2, 0.4], [0.1, -0.05, 0.6]),
            ([-1.0, 0.3, 2.5], [-0.2, 0.1, 1.5]),
            ([0.1, -1.04, -0.3], [0.05, 0.08, 1.2]),
        ] {
            let truth = pose(rpy, t);
            let m = square_model(0.08);
            let px = reproject(&m, &truth, &cam).map(|p| p.unwrap());
            let got = solve_square(&px, 0.08, &cam).unwrap();
            assert!(
                (got.translation - truth.translation).norm() < 1e-9,
                "{got:?}"
            );
            assert!(got.rotation.angle_to(&truth.rotation) < 1e-8, "{got:?}");
            assert!(got.rms_px < 1e-6);
        }
    }

    #[test]
    fn degenerate_sets_are_refused() {
        let cam = Intrinsics::default();
        let line = [
            Vector2::new(100.0, 100.0),
            Vector2::new(110.0, 100.0),
            Vector2::new(120.0, 100.0),
            Vector2::new(130.0, 100.0),
        ];
        assert!(matches!(
            solve_square(&line, 0.08, &cam),
            Err(PoseError::Degenerate(_))
        ));
        let same = [Vector2::new(5.0, 5.0); 4];
        assert!(matches!(
            solve_square(&same, 0.08, &cam),
            Err(PoseError::Degenerate(_))
        ));
        let mut nan = line;
        nan[2].x = f64::NAN;
        assert_eq!(solve_square(&nan, 0.08, &cam), Err(PoseError::NonFinite));
        let sq = [
            Vector2::new(300.0, 260.0),
            Vector2::new(340.0, 260.0),
            Vector2::new(340.0, 220.0),
            Vector2::new(300.0, 220.0),
        ];
        assert!(solve_square(&sq, 0.0, &cam).is_err());
        assert!(solve_square(&sq, 0.08, &cam).is_ok());
    }
}
