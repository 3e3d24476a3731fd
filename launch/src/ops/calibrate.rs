//! `hrc camera calibrate-extrinsics` and `hrc camera render-board`: a second camera's pose
//! from frames both cameras took of a tag board ([`vision::extrinsics`];
//! `docs/calibration.md`, "A second camera").
//!
//! * `calibrate-extrinsics` detects the board's tags in two recorded-frame directories (camera
//!   0's and camera K's), pairs the frames by capture stamp, calibrates camera K against camera
//!   0, and gives camera K's pose in the base frame (camera 0's, from the cell, composed with
//!   the result) with the residuals, ready for the cell's `[perception] cameras`.
//! * `render-board` renders such directories from a scenario's simulated cameras (their true
//!   poses and the cell's calibrations) with the board at random poses both cameras see, and
//!   writes the true relative pose beside them (`truth.json`): the check on known ground truth.

use std::path::Path;

use anyhow::{Context, Result};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use serde::Serialize;
use vision::board::Board;
use vision::extrinsics::{Calibration, ViewPair, calibrate};
use vision::{DetectorConfig, DirectorySource, FrameSource, TagDetector, TagObservation};

use nodes::cell::{CameraCalibration, CellConfig};

/// Read a board file (TOML, [`Board`]'s fields); errors name the file and the field.
pub fn load_board(path: &Path) -> Result<Board> {
    let text = nodes::cell::read_config_text(path)?;
    let b: Board = toml::from_str(&text).with_context(|| format!("in {}", path.display()))?;
    b.validate()
        .map_err(anyhow::Error::msg)
        .with_context(|| path.display().to_string())?;
    Ok(b)
}

/// A pose as the cell writes it: translation and roll-pitch-yaw.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct PoseRec {
    /// Translation (m).
    pub translation_m: [f64; 3],
    /// Roll, pitch, yaw (rad, extrinsic x-y-z: the cell's `extrinsics`).
    pub rpy_rad: [f64; 3],
}

impl From<&Isometry3<f64>> for PoseRec {
    fn from(p: &Isometry3<f64>) -> Self {
        let (r, pi, y) = p.rotation.euler_angles();
        Self {
            translation_m: p.translation.vector.into(),
            rpy_rad: [r, pi, y],
        }
    }
}

impl PoseRec {
    /// The isometry.
    pub fn isometry(&self) -> Isometry3<f64> {
        let [r, p, y] = self.rpy_rad;
        Isometry3::from_parts(
            Translation3::from(nalgebra::Vector3::from(self.translation_m)),
            UnitQuaternion::from_euler_angles(r, p, y),
        )
    }
}

/// What `calibrate-extrinsics` found.
#[derive(Debug, Clone, Serialize)]
pub struct ExtrinsicsReport {
    /// The calibrated camera.
    pub camera: usize,
    /// Frames in each directory.
    pub frames: [usize; 2],
    /// Frame pairs within the stamp tolerance.
    pub pairs: usize,
    /// The adjustment's residuals and the spread of the single views.
    pub calibration: Calibration,
    /// Camera K in camera 0's frame.
    pub in_camera0: PoseRec,
    /// Camera K in the base frame: camera 0's calibrated pose (the cell's `[perception]
    /// extrinsics`) composed with the result — its `[perception] cameras` entry.
    pub extrinsics: PoseRec,
}

/// A frame's capture stamp and the board tags detected in it.
type Detected = (u64, Vec<(u32, TagObservation)>);

/// Every frame's detections.
fn detections(dir: &Path, cal: &CameraCalibration, board: &Board) -> Result<Vec<Detected>> {
    let cfg = DetectorConfig {
        family: board.family.clone(),
        tag_id: board.first_id,
        tag_size_m: board.tag_size_m,
        ..cal.detector.clone()
    };
    let mut det = TagDetector::new(cfg, cal.intrinsics).map_err(anyhow::Error::msg)?;
    let mut src = DirectorySource::open(dir, 30.0)?;
    let ids = board.ids();
    let (mut frame, mut found, mut out) = (vision::Frame::default(), Vec::new(), Vec::new());
    loop {
        match src.next_frame(&mut frame) {
            Ok(true) => {}
            Ok(false) => break,
            Err(e) if e.is_skippable() => {
                tracing::warn!("{}: skipped: {e}", dir.display());
                continue;
            }
            Err(e) => return Err(e.into()),
        }
        // A frame without the board is simply not a view.
        let _ = det.detect_ids(&frame, &ids, &mut found);
        out.push((frame.capture_ns, std::mem::take(&mut found)));
    }
    Ok(out)
}

/// Calibrate camera `camera` of `cell` against camera 0 from `dir0` (camera 0's frames) and
/// `dir_k` (camera K's), pairing frames whose stamps differ by at most `max_skew_s`.
pub fn calibrate_extrinsics(
    cell: &CellConfig,
    camera: usize,
    board: &Board,
    dir0: &Path,
    dir_k: &Path,
    max_skew_s: f64,
) -> Result<ExtrinsicsReport> {
    anyhow::ensure!(
        camera >= 1,
        "--camera: camera 0 is the reference; calibrate camera 1 or above against it"
    );
    let cal_k = cell.calibration(camera).ok_or_else(|| {
        anyhow::anyhow!(
            "--camera {camera}: the cell has {} camera(s): add camera {camera} to [perception] \
             cameras first (any pose: this finds it)",
            cell.camera_count()
        )
    })?;
    anyhow::ensure!(
        max_skew_s.is_finite() && (0.0..=1.0).contains(&max_skew_s),
        "--max-skew must be in [0, 1] s, got {max_skew_s}"
    );
    let a = detections(dir0, &cell.camera, board).with_context(|| dir0.display().to_string())?;
    let b = detections(dir_k, cal_k, board).with_context(|| dir_k.display().to_string())?;
    let skew = (max_skew_s * 1e9) as u64;
    let mut views = Vec::new();
    let mut pairs = 0;
    for (t, seen_a) in &a {
        let j = b.partition_point(|(tb, _)| tb < t);
        let near = [j.checked_sub(1), Some(j)]
            .into_iter()
            .flatten()
            .filter_map(|k| b.get(k))
            .min_by_key(|(tb, _)| tb.abs_diff(*t));
        if let Some((tb, seen_b)) = near
            && tb.abs_diff(*t) <= skew
        {
            pairs += 1;
            views.extend(ViewPair::of(board, seen_a, seen_b));
        }
    }
    let c = calibrate(&views, &cell.camera.intrinsics, &cal_k.intrinsics)
        .map_err(anyhow::Error::msg)
        .with_context(|| format!("{pairs} frame pairs within {max_skew_s} s"))?;
    let base = cell.perception.extrinsics.isometry() * c.b_in_a;
    Ok(ExtrinsicsReport {
        camera,
        frames: [a.len(), b.len()],
        pairs,
        in_camera0: (&c.b_in_a).into(),
        extrinsics: (&base).into(),
        calibration: c,
    })
}

/// The true relative pose `render-board` wrote.
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct BoardTruth {
    /// The camera calibrated against camera 0.
    pub camera: usize,
    /// Its true pose in camera 0's frame.
    pub in_camera0: PoseRec,
    /// Its true pose in the base frame.
    pub extrinsics: PoseRec,
}

#[cfg(feature = "sim")]
mod render {
    use super::*;
    use nalgebra::{Matrix3, Rotation3, Vector3};
    use sim_robot::scenario::Scenario;
    use tag_render::{Lighting, Renderer};
    use vision::family::FamilyLayout;
    use vision::source::write_png;

    /// Render `views` board poses seen by the scenario's camera 0 and camera `camera` into
    /// `out/camera0` and `out/camera<K>` (frames and timestamps.csv; the same stamp for both
    /// frames of a view) and `out/truth.json`. `out` must not exist; it appears whole or not at
    /// all. Returns the views written.
    pub fn render_board(
        sc: &Scenario,
        camera: usize,
        board: &Board,
        views: usize,
        out: &Path,
    ) -> Result<usize> {
        anyhow::ensure!(
            camera >= 1,
            "--camera: camera 0 is the reference; render for camera 1 or above"
        );
        anyhow::ensure!((3..=500).contains(&views), "--views must be in [3, 500]");
        anyhow::ensure!(!out.exists(), "{} exists already", out.display());
        let sims: Vec<_> = sc.cameras().collect();
        let Some(sim_k) = sims.get(camera) else {
            anyhow::bail!(
                "--camera {camera}: the scenario simulates {} camera(s)",
                sims.len()
            );
        };
        let poses = [sims[0].extrinsics.isometry(), sim_k.extrinsics.isometry()];
        let visions = [
            sc.vision_of(0).expect("camera 0"),
            sc.vision_of(camera).expect("checked"),
        ];
        let family = FamilyLayout::by_name(&board.family).expect("validated");
        let mut renderers = Vec::new();
        for (k, v) in visions.iter().enumerate() {
            let mut r = Renderer::new(
                v.intrinsics,
                v.render,
                family,
                board.first_id,
                board.tag_size_m,
                sc.seed ^ (0xB0A2D + k as u64),
            )
            .map_err(anyhow::Error::msg)?;
            for id in board.ids().into_iter().skip(1) {
                r.add_tag(family, id).map_err(anyhow::Error::msg)?;
            }
            renderers.push(r);
        }
        let names = ["camera0".to_string(), format!("camera{camera}")];
        let part = out.with_extension("part");
        let _ = std::fs::remove_dir_all(&part);
        let mut rng = sim_robot::rng::Rng::new(sc.seed ^ 0xB0A2D);
        // The board's own centre, from tag (0, 0)'s.
        let half = Vector3::new(
            (board.cols - 1) as f64 * board.pitch_m() / 2.0,
            (board.rows - 1) as f64 * board.pitch_m() / 2.0,
            0.0,
        );
        // Where both cameras look: the task's middle.
        let target = sc
            .cell
            .task
            .nominal_control_points()
            .ok()
            .map(|c| c.iter().sum::<Vector3<f64>>() / c.len() as f64)
            .unwrap_or(Vector3::new(0.5, 0.0, 0.3));
        let result = (|| -> Result<usize> {
            for n in &names {
                std::fs::create_dir_all(part.join(n))?;
            }
            let mut stamps = [
                String::from("file,capture_ns\n"),
                String::from("file,capture_ns\n"),
            ];
            let mut frame = vision::Frame::default();
            for v in 0..views {
                let centre = target
                    + Vector3::new(
                        rng.range(-0.15, 0.15),
                        rng.range(-0.15, 0.15),
                        rng.range(0.0, 0.25),
                    );
                // Facing both cameras: z (into the board) along the mean of their lines of
                // sight, tilted by up to 15°, turned about its normal at random.
                let z = poses
                    .iter()
                    .map(|p| (centre - p.translation.vector).normalize())
                    .sum::<Vector3<f64>>()
                    .normalize();
                let x0 = Vector3::z()
                    .cross(&z)
                    .try_normalize(1e-9)
                    .unwrap_or(Vector3::x());
                let base =
                    Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x0, z.cross(&x0), z]));
                let tilt = UnitQuaternion::from_euler_angles(
                    rng.range(-0.26, 0.26),
                    rng.range(-0.26, 0.26),
                    rng.range(-0.5, 0.5),
                );
                let rot = UnitQuaternion::from_rotation_matrix(&base) * tilt;
                let board_in_base =
                    Isometry3::from_parts(Translation3::from(centre - rot * half), rot);
                let t = v as f64 * 0.5;
                let capture_ns = (t * 1e9) as u64;
                for (k, r) in renderers.iter_mut().enumerate() {
                    let to_cam = poses[k].inverse() * board_in_base;
                    let tags: Vec<(u32, Isometry3<f64>)> = board
                        .ids()
                        .into_iter()
                        .map(|id| {
                            let c = board.centre(id).expect("on the board");
                            (id, to_cam * Translation3::new(c.x, c.y, 0.0))
                        })
                        .collect();
                    let light = Lighting::vary(r.config(), t);
                    r.render_tags(&tags, &light, &mut frame);
                    let name = format!("frame_{v:06}.png");
                    write_png(&part.join(&names[k]).join(&name), &frame)?;
                    use std::fmt::Write as _;
                    writeln!(stamps[k], "{name},{capture_ns}")?;
                }
            }
            for (k, n) in names.iter().enumerate() {
                std::fs::write(part.join(n).join("timestamps.csv"), &stamps[k])?;
            }
            let truth = BoardTruth {
                camera,
                in_camera0: (&(poses[0].inverse() * poses[1])).into(),
                extrinsics: (&poses[1]).into(),
            };
            std::fs::write(
                part.join("truth.json"),
                serde_json::to_string_pretty(&truth)?,
            )?;
            std::fs::rename(&part, out)?;
            Ok(views)
        })();
        if result.is_err() {
            let _ = std::fs::remove_dir_all(&part);
        }
        result
    }
}

#[cfg(feature = "sim")]
pub use render::render_board;
