//! AprilTag detection (the C library built from the sources bundled in `apriltag-sys`) and
//! the checks that turn a raw detection into a [`TagObservation`] or a counted [`Rejection`]:
//! a frame that does not match the camera, no tag, a tag of another family or id, a weak
//! decode, a degenerate corner set or a pose that does not reproject. Nothing rejected ever
//! becomes an observation.
//!
//! Corners: AprilTag puts pixel centres at +0.5 (its bilinear sampler reads pixel `i` at
//! `i + 0.5`), OpenCV and our [`Intrinsics`] at 0, so corners are shifted by
//! [`APRILTAG_PIXEL_OFFSET`] before the pose solver sees them. The rendered-frame tests check
//! the sign of that shift.

use apriltag::{Detector, DetectorBuilder, Family, Image};
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::{
    camera::Intrinsics,
    family::FamilyLayout,
    frame::Frame,
    pose::{PlanarPose, PoseError, solve_square},
};

/// AprilTag corner coordinate minus OpenCV pixel coordinate.
pub const APRILTAG_PIXEL_OFFSET: f64 = 0.5;

/// Detector parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DetectorConfig {
    /// The marker's family.
    pub family: String,
    /// The marker's id.
    pub tag_id: u32,
    /// The marker's size: the black border's outer edge (m).
    pub tag_size_m: f64,
    /// Other families decoded only so that such tags are counted as wrong-family rejections
    /// (each costs a little decode time).
    pub other_families: Vec<String>,
    /// Bits the decoder may correct (0–2; more accepts more false positives).
    pub max_hamming: u32,
    /// Lowest accepted decision margin (the C library's decode quality).
    pub min_decision_margin: f32,
    /// Quad detection on an image decimated by this factor (1 = full resolution).
    pub decimate: f32,
    /// Gaussian blur before quad detection (px; 0 = off).
    pub blur_sigma: f32,
    /// Refine the quad's edges on the full-resolution image.
    pub refine_edges: bool,
    /// Detector threads.
    pub threads: u8,
    /// Shortest accepted quad edge (px).
    pub min_edge_px: f64,
    /// Largest accepted reprojection error of the pose (px RMS).
    pub max_reprojection_px: f64,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        Self {
            family: "tag36h11".into(),
            tag_id: 0,
            tag_size_m: 0.08,
            other_families: Vec::new(),
            max_hamming: 1,
            min_decision_margin: 20.0,
            decimate: 1.5,
            blur_sigma: 0.0,
            refine_edges: true,
            threads: 1,
            min_edge_px: 6.0,
            max_reprojection_px: 1.5,
        }
    }
}

impl DetectorConfig {
    /// Check every field; the error names it.
    pub fn validate(&self) -> Result<(), String> {
        let Some(fam) = FamilyLayout::by_name(&self.family) else {
            return Err(format!("detector.family: unknown family {:?}", self.family));
        };
        if self.tag_id as usize >= fam.codes.len() {
            return Err(format!(
                "detector.tag_id: {} has ids 0..{}",
                fam.name,
                fam.codes.len() - 1
            ));
        }
        if let Some(o) = self
            .other_families
            .iter()
            .find(|o| FamilyLayout::by_name(o).is_none() || **o == self.family)
        {
            return Err(format!(
                "detector.other_families: {o:?} is unknown or the marker's own"
            ));
        }
        let checks = [
            (
                "detector.tag_size_m",
                self.tag_size_m.is_finite() && self.tag_size_m > 0.0 && self.tag_size_m < 2.0,
            ),
            ("detector.max_hamming", self.max_hamming <= 2),
            (
                "detector.min_decision_margin",
                self.min_decision_margin.is_finite() && self.min_decision_margin >= 0.0,
            ),
            (
                "detector.decimate",
                self.decimate.is_finite() && (1.0..=8.0).contains(&self.decimate),
            ),
            (
                "detector.blur_sigma",
                self.blur_sigma.is_finite() && (0.0..=5.0).contains(&self.blur_sigma),
            ),
            ("detector.threads", (1..=16).contains(&self.threads)),
            (
                "detector.min_edge_px",
                self.min_edge_px.is_finite() && self.min_edge_px >= 2.0,
            ),
            (
                "detector.max_reprojection_px",
                self.max_reprojection_px.is_finite() && self.max_reprojection_px > 0.0,
            ),
        ];
        match checks.iter().find(|(_, ok)| !ok) {
            Some((f, _)) => Err(format!("{f} is out of range")),
            None => Ok(()),
        }
    }
}

/// A detected marker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TagObservation {
    /// The tag's pose in the camera frame; `pose.translation` is the marker position the
    /// perception stage takes.
    pub pose: PlanarPose,
    /// Corners (px, OpenCV convention), bottom-left, bottom-right, top-right, top-left.
    pub corners_px: [Vector2<f64>; 4],
    /// Decode quality.
    pub decision_margin: f32,
    /// Bits corrected.
    pub hamming: u32,
}

/// Why a frame gave no observation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Rejection {
    /// The frame does not match the camera (size) or is inconsistent.
    #[error("bad frame: {0}")]
    BadFrame(String),
    /// No tag found.
    #[error("no tag")]
    NoTag,
    /// Only tags of another family.
    #[error("tag of the wrong family ({0})")]
    WrongFamily(&'static str),
    /// Only tags of another id of our family.
    #[error("tag of the wrong id ({0})")]
    WrongId(u32),
    /// Our tag, but decoded with too little margin or too many corrected bits.
    #[error("weak decode: margin {margin}, hamming {hamming}")]
    WeakDecode {
        /// Decision margin.
        margin: f32,
        /// Corrected bits.
        hamming: u32,
    },
    /// The corners do not make a proper quad.
    #[error("degenerate corners: {0}")]
    Degenerate(&'static str),
    /// No pose from the corners, or one that does not reproject onto them.
    #[error("pose: {0}")]
    Pose(String),
}

/// What happened to the frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct DetectCounters {
    /// Frames looked at.
    pub frames: u64,
    /// Observations produced.
    pub observations: u64,
    /// Frames that did not match the camera.
    pub bad_frames: u64,
    /// Frames without any tag.
    pub no_tag: u64,
    /// Frames with only wrong-family tags.
    pub wrong_family: u64,
    /// Frames with only wrong-id tags.
    pub wrong_id: u64,
    /// Frames whose tag decoded weakly.
    pub weak_decode: u64,
    /// Frames whose tag had degenerate corners.
    pub degenerate: u64,
    /// Frames whose pose failed or did not reproject.
    pub pose_failed: u64,
}

impl DetectCounters {
    /// Count a rejection.
    pub fn count(&mut self, r: &Rejection) {
        match r {
            Rejection::BadFrame(_) => self.bad_frames += 1,
            Rejection::NoTag => self.no_tag += 1,
            Rejection::WrongFamily(_) => self.wrong_family += 1,
            Rejection::WrongId(_) => self.wrong_id += 1,
            Rejection::WeakDecode { .. } => self.weak_decode += 1,
            Rejection::Degenerate(_) => self.degenerate += 1,
            Rejection::Pose(_) => self.pose_failed += 1,
        }
    }
}

/// Check that four corners (detection order) make a convex quad of sane size inside the
/// image.
pub fn check_corners(
    c: &[Vector2<f64>; 4],
    cam: &Intrinsics,
    min_edge_px: f64,
) -> Result<(), &'static str> {
    if !c.iter().all(|p| p.x.is_finite() && p.y.is_finite()) {
        return Err("non-finite corner");
    }
    if !c.iter().all(|p| cam.contains(p, -1.0)) {
        return Err("corner outside the image");
    }
    let mut sign = 0.0;
    for i in 0..4 {
        let (a, b, d) = (c[i], c[(i + 1) % 4], c[(i + 2) % 4]);
        if (b - a).norm() < min_edge_px {
            return Err("edge too short");
        }
        let e1 = b - a;
        let e2 = d - b;
        let cross = e1.x * e2.y - e1.y * e2.x;
        if cross.abs() < 1e-9 * e1.norm() * e2.norm() + 1e-12 {
            return Err("collinear corners");
        }
        if sign == 0.0 {
            sign = cross.signum();
        } else if cross.signum() != sign {
            return Err("not convex");
        }
    }
    let area = 0.5
        * ((c[0].x * c[1].y - c[1].x * c[0].y)
            + (c[1].x * c[2].y - c[2].x * c[1].y)
            + (c[2].x * c[3].y - c[3].x * c[2].y)
            + (c[3].x * c[0].y - c[0].x * c[3].y))
            .abs();
    if area < 0.5 * min_edge_px * min_edge_px {
        return Err("area too small");
    }
    Ok(())
}

fn family_from_name(name: &str) -> Family {
    // Names are validated against FamilyLayout, which knows the same three families.
    match name {
        "tag25h9" => Family::tag_25h9(),
        "tag16h5" => Family::tag_16h5(),
        _ => Family::tag_36h11(),
    }
}

/// Which family (by bits and Hamming distance) produced a detection.
#[allow(unsafe_code)]
fn family_of(det: apriltag::Detection) -> (apriltag::Detection, u32, u32) {
    let raw = det.into_raw();
    // SAFETY: `raw` comes from a detection the C library just returned; its `family` points at
    // a family the detector holds for its whole life (the `apriltag` crate never frees
    // families added to a detector). Ownership of `raw` goes straight back into a Detection,
    // which frees it once.
    unsafe {
        let fam = (*raw.as_ptr()).family;
        let (nbits, h) = if fam.is_null() {
            (0, 0)
        } else {
            ((*fam).nbits, (*fam).h)
        };
        (apriltag::Detection::from_raw(raw.as_ptr()), nbits, h)
    }
}

/// The marker detector with its configuration, camera and counters.
#[derive(Debug)]
pub struct TagDetector {
    cfg: DetectorConfig,
    cam: Intrinsics,
    family: &'static FamilyLayout,
    detector: Detector,
    image: Image,
    counters: DetectCounters,
}

impl TagDetector {
    /// A detector for the configured marker, seen by `cam`.
    pub fn new(cfg: DetectorConfig, cam: Intrinsics) -> Result<Self, String> {
        cfg.validate()?;
        cam.validate()?;
        let family = FamilyLayout::by_name(&cfg.family).expect("validated");
        let mut b = DetectorBuilder::new()
            .add_family_bits(family_from_name(&cfg.family), cfg.max_hamming as usize);
        for o in &cfg.other_families {
            b = b.add_family_bits(family_from_name(o), cfg.max_hamming as usize);
        }
        let mut detector = b.build().map_err(|e| format!("detector: {e}"))?;
        detector.set_decimation(cfg.decimate);
        detector.set_sigma(cfg.blur_sigma);
        detector.set_refine_edges(cfg.refine_edges);
        detector.set_thread_number(cfg.threads);
        let image = Image::zeros_with_alignment(
            cam.width as usize,
            cam.height as usize,
            apriltag::image_buf::DEFAULT_ALIGNMENT_U8,
        )
        .map_err(|e| format!("image: {e}"))?;
        Ok(Self {
            cfg,
            cam,
            family,
            detector,
            image,
            counters: DetectCounters::default(),
        })
    }

    /// Configuration.
    pub fn config(&self) -> &DetectorConfig {
        &self.cfg
    }

    /// Camera.
    pub fn intrinsics(&self) -> &Intrinsics {
        &self.cam
    }

    /// Counters.
    pub fn counters(&self) -> &DetectCounters {
        &self.counters
    }

    /// Count a frame a source could not deliver (undecodable file, device error).
    pub fn count_bad_frame(&mut self) {
        self.counters.frames += 1;
        self.counters.bad_frames += 1;
    }

    /// Detect the marker in a frame; every outcome is counted.
    pub fn detect(&mut self, frame: &Frame) -> Result<TagObservation, Rejection> {
        let id = self.cfg.tag_id;
        let mut found = Vec::with_capacity(1);
        self.detect_ids(frame, &[id], &mut found)?;
        Ok(found.swap_remove(0).1)
    }

    /// Detect every tag of `ids` in a frame (the best decode of each), into `out` (cleared
    /// first), in `ids`' order; a frame without any is a rejection, counted as [`Self::detect`]
    /// counts it. Each observation counts once.
    pub fn detect_ids(
        &mut self,
        frame: &Frame,
        ids: &[u32],
        out: &mut Vec<(u32, TagObservation)>,
    ) -> Result<(), Rejection> {
        self.counters.frames += 1;
        out.clear();
        let r = self.detect_inner(frame, ids, out);
        match &r {
            Ok(()) => self.counters.observations += out.len() as u64,
            Err(e) => self.counters.count(e),
        }
        r
    }

    fn detect_inner(
        &mut self,
        frame: &Frame,
        ids: &[u32],
        out: &mut Vec<(u32, TagObservation)>,
    ) -> Result<(), Rejection> {
        if !frame.is_consistent() {
            return Err(Rejection::BadFrame("inconsistent buffer".into()));
        }
        if (frame.width, frame.height) != (self.cam.width, self.cam.height) {
            return Err(Rejection::BadFrame(format!(
                "{}x{} frame from a {}x{} camera",
                frame.width, frame.height, self.cam.width, self.cam.height
            )));
        }
        let (w, stride) = (frame.width as usize, self.image.stride());
        let dst = self.image.as_slice_mut();
        for (row, src) in frame.data.chunks_exact(w).enumerate() {
            dst[row * stride..row * stride + w].copy_from_slice(src);
        }
        let detections = self.detector.detect(&self.image);
        // The best decode of each wanted id.
        let mut best: Vec<Option<(apriltag::Detection, f32)>> = ids.iter().map(|_| None).collect();
        let mut wrong_id = None;
        let mut wrong_family = None;
        for det in detections {
            let (det, nbits, h) = family_of(det);
            if (nbits, h) != (self.family.nbits, self.family.hamming) {
                wrong_family = Some(
                    [
                        &crate::family::TAG36H11,
                        &crate::family::TAG25H9,
                        &crate::family::TAG16H5,
                    ]
                    .into_iter()
                    .find(|f| (f.nbits, f.hamming) == (nbits, h))
                    .map_or("unknown", |f| f.name),
                );
                continue;
            }
            let Some(k) = ids.iter().position(|&i| i == det.id() as u32) else {
                wrong_id = Some(det.id() as u32);
                continue;
            };
            let m = det.decision_margin();
            if best[k].as_ref().is_none_or(|(_, bm)| m > *bm) {
                best[k] = Some((det, m));
            }
        }
        let mut first_rejection = None;
        for (k, b) in best.into_iter().enumerate() {
            let Some((det, margin)) = b else { continue };
            let hamming = det.hamming() as u32;
            if margin < self.cfg.min_decision_margin || hamming > self.cfg.max_hamming {
                first_rejection.get_or_insert(Rejection::WeakDecode { margin, hamming });
                continue;
            }
            let corners = det
                .corners()
                .map(|[x, y]| Vector2::new(x - APRILTAG_PIXEL_OFFSET, y - APRILTAG_PIXEL_OFFSET));
            match self.observation(corners, margin, hamming) {
                Ok(o) => out.push((ids[k], o)),
                Err(e) => {
                    first_rejection.get_or_insert(e);
                }
            }
        }
        if !out.is_empty() {
            return Ok(());
        }
        Err(first_rejection.unwrap_or(match (wrong_id, wrong_family) {
            (Some(id), _) => Rejection::WrongId(id),
            (None, Some(f)) => Rejection::WrongFamily(f),
            (None, None) => Rejection::NoTag,
        }))
    }

    /// Turn four corners (px, OpenCV convention, detection order) into an observation, or
    /// say why not. Used on every detection; public so that corner sets from elsewhere get the
    /// same checks.
    pub fn observation(
        &self,
        corners: [Vector2<f64>; 4],
        decision_margin: f32,
        hamming: u32,
    ) -> Result<TagObservation, Rejection> {
        check_corners(&corners, &self.cam, self.cfg.min_edge_px).map_err(Rejection::Degenerate)?;
        let pose = solve_square(&corners, self.cfg.tag_size_m, &self.cam).map_err(|e| match e {
            PoseError::Degenerate(why) => Rejection::Degenerate(why),
            e => Rejection::Pose(e.to_string()),
        })?;
        if !(pose.rms_px <= self.cfg.max_reprojection_px) {
            return Err(Rejection::Pose(format!(
                "reprojection error {:.2} px above {:.2}",
                pose.rms_px, self.cfg.max_reprojection_px
            )));
        }
        Ok(TagObservation {
            pose,
            corners_px: corners,
            decision_margin,
            hamming,
        })
    }
}
