//! The simulated camera (`docs/design.md` §6): a fixed pinhole camera observing the person's
//! markers (the cell's `[[markers]]`, each by its id) at a frame rate, with latency, Gaussian
//! noise in the camera frame (larger in depth), occasional large errors (up to 4 cm, as the
//! paper saw), burst dropouts and loss outside the field of view, each marker with its own
//! noise and bursts. With `line_of_sight` (on by default) a marker is hidden when the segment
//! from the camera to it passes through one of the robot's capsules or one of the person's
//! own capsules (those that hold the marker itself excepted: it is worn on their surface).
//! Output: marker observations in the camera frame, stamped with their capture time, delivered
//! `latency_s` later. Deterministic given the seed.
//!
//! With `source = "rendered"` the noise model is replaced by the real camera path: each frame
//! is rendered and measured by the AprilTag detector ([`crate::imaging`]); frame rate,
//! latency and occlusion bursts stay. The rendered camera draws one tag: the hand's.

use std::collections::VecDeque;

use nalgebra::Vector3;
use perception::{Extrinsics, MarkerObservation};
use serde::{Deserialize, Serialize};

use crate::imaging::{RenderedCamera, TagMotion, VisionConfig};
use crate::rng::Rng;

/// Where the camera's observations come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CameraSource {
    /// The true marker position plus the configured noise, outliers and field of view.
    #[default]
    Markers,
    /// Rendered frames measured by the AprilTag detector (`render`, `tag` and the cell's
    /// `[camera]`).
    Rendered,
}

/// Camera model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    /// Where observations come from.
    pub source: CameraSource,
    /// True camera pose in the base frame.
    pub extrinsics: Extrinsics,
    /// Frames per second.
    pub fps: f64,
    /// Exposure to delivery (s).
    pub latency_s: f64,
    /// Noise standard deviation along the camera x, y and z (depth) axes (m).
    pub noise_sigma_m: [f64; 3],
    /// Probability that a frame carries a large error.
    pub outlier_prob: f64,
    /// Largest large error (m); its size is uniform in [1 cm, this].
    pub outlier_max_m: f64,
    /// Probability per frame that an occlusion burst starts.
    pub dropout_start_prob: f64,
    /// Mean length of an occlusion burst (frames).
    pub dropout_mean_frames: f64,
    /// Horizontal field of view (deg).
    pub fov_h_deg: f64,
    /// Vertical field of view (deg).
    pub fov_v_deg: f64,
    /// Nearest visible depth (m).
    pub min_range_m: f64,
    /// Farthest visible depth (m).
    pub max_range_m: f64,
    /// The rendered camera's images (`source = "rendered"`).
    pub render: tag_render::RenderConfig,
    /// How the marker moves on the hand (`source = "rendered"`).
    pub tag: TagMotion,
    /// Hide a marker whose line of sight passes through the robot or the person.
    pub line_of_sight: bool,
    /// Hide a marker worn on the person that faces away from the camera by more than this
    /// (deg, between its outward normal and the line to the camera; a flat tag's detector
    /// limit is about 75°): 180, the default, keeps every marker that the line of sight lets
    /// through (the rendered camera's detector judges its own tilt).
    pub max_view_angle_deg: f64,
    /// When its first frame is exposed (s after the scenario's start): cameras are not
    /// synchronised.
    pub clock_offset_s: f64,
    /// Its clock's rate error (parts per million): frame k is exposed at
    /// `clock_offset_s + k / fps · (1 + drift_ppm · 1e-6)`, so two cameras drift apart.
    pub drift_ppm: f64,
}

impl Default for CameraConfig {
    /// A RealSense D435-like colour camera: 30 fps, 40 ms latency, 69° × 42°, a few mm of noise.
    fn default() -> Self {
        Self {
            source: CameraSource::Markers,
            extrinsics: Extrinsics::default(),
            fps: 30.0,
            latency_s: 0.04,
            noise_sigma_m: [0.003, 0.003, 0.006],
            outlier_prob: 0.01,
            outlier_max_m: 0.04,
            dropout_start_prob: 0.005,
            dropout_mean_frames: 6.0,
            fov_h_deg: 69.0,
            fov_v_deg: 42.0,
            min_range_m: 0.2,
            max_range_m: 3.0,
            render: tag_render::RenderConfig::default(),
            tag: TagMotion::default(),
            line_of_sight: true,
            max_view_angle_deg: 180.0,
            clock_offset_s: 0.0,
            drift_ppm: 0.0,
        }
    }
}

impl CameraConfig {
    /// Check every field; the error names it.
    pub fn validate(&self) -> Result<(), String> {
        let pos = |v: f64| v.is_finite() && v > 0.0;
        let prob = |v: f64| (0.0..=1.0).contains(&v);
        let checks: [(&str, bool); 14] = [
            (
                "sim_camera.max_view_angle_deg",
                self.max_view_angle_deg.is_finite()
                    && self.max_view_angle_deg > 0.0
                    && self.max_view_angle_deg <= 180.0,
            ),
            (
                "sim_camera.clock_offset_s",
                self.clock_offset_s.is_finite() && (0.0..=1.0).contains(&self.clock_offset_s),
            ),
            (
                "sim_camera.drift_ppm",
                self.drift_ppm.is_finite() && self.drift_ppm.abs() <= 1000.0,
            ),
            // A real camera: at most 1000 frames per second (a faster one would only spin).
            ("sim_camera.fps", pos(self.fps) && self.fps <= 1000.0),
            (
                "sim_camera.latency_s",
                self.latency_s.is_finite() && self.latency_s >= 0.0,
            ),
            (
                "sim_camera.noise_sigma_m",
                self.noise_sigma_m
                    .iter()
                    .all(|&v| v.is_finite() && v >= 0.0),
            ),
            ("sim_camera.outlier_prob", prob(self.outlier_prob)),
            (
                "sim_camera.outlier_max_m",
                self.outlier_max_m.is_finite() && self.outlier_max_m >= 0.01,
            ),
            (
                "sim_camera.dropout_start_prob",
                prob(self.dropout_start_prob),
            ),
            (
                "sim_camera.dropout_mean_frames",
                self.dropout_mean_frames.is_finite() && self.dropout_mean_frames >= 1.0,
            ),
            (
                "sim_camera.fov_h_deg",
                pos(self.fov_h_deg) && self.fov_h_deg < 180.0,
            ),
            (
                "sim_camera.fov_v_deg",
                pos(self.fov_v_deg) && self.fov_v_deg < 180.0,
            ),
            (
                "sim_camera.min_range_m",
                self.min_range_m.is_finite() && self.min_range_m >= 0.0,
            ),
            (
                "sim_camera.max_range_m",
                self.max_range_m.is_finite() && self.max_range_m > self.min_range_m,
            ),
        ];
        match checks.iter().find(|(_, ok)| !ok) {
            Some((f, _)) => Err(format!("{f} is out of range")),
            None => Ok(()),
        }
    }
}

/// What happened to the frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CameraCounters {
    /// Frames exposed.
    pub frames: u64,
    /// Observations produced.
    pub observed: u64,
    /// No hand in the cell.
    pub no_hand: u64,
    /// Hand outside the field of view or range.
    pub out_of_view: u64,
    /// Lost to occlusion bursts.
    pub occluded: u64,
    /// Hidden behind the robot or the person (line of sight).
    pub hidden: u64,
    /// Facing away from the camera beyond `max_view_angle_deg`.
    pub facing_away: u64,
    /// Observations with a large error.
    pub large_errors: u64,
    /// Rendered frames the detector rejected.
    pub undetected: u64,
}

/// An observation and when it reaches the program.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Delivered {
    /// The observation (capture time, camera-frame position).
    pub obs: MarkerObservation,
    /// The marker's id.
    pub marker_id: u32,
    /// Delivery time (s).
    pub delivery_time: f64,
}

/// Something that can stand between the camera and a marker: a capsule (m, base frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Occluder {
    /// One end of its axis.
    pub a: Vector3<f64>,
    /// The other end.
    pub b: Vector3<f64>,
    /// Radius.
    pub radius: f64,
}

/// What the camera has in front of it at one instant.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct View {
    /// The markers present (id, true base-frame position).
    pub markers: Vec<(u32, Vector3<f64>)>,
    /// The robot's and the person's capsules.
    pub occluders: Vec<Occluder>,
    /// The outward normals of the markers worn on the person (id, unit vector): a marker on
    /// the body's surface faces away from the trunk's axis.
    pub normals: Vec<(u32, Vector3<f64>)>,
}

impl View {
    /// One marker (id 0, the hand's) and nothing in the way; nothing at all for `None`.
    pub fn hand(p: Option<Vector3<f64>>) -> Self {
        Self {
            markers: p.map(|p| (0, p)).into_iter().collect(),
            occluders: Vec::new(),
            normals: Vec::new(),
        }
    }

    /// Add the capsules of a body.
    pub fn add_body(&mut self, b: &body::Body) {
        for c in b.capsules() {
            self.occluders.push(Occluder {
                a: c.a,
                b: c.b,
                radius: c.radius,
            });
        }
    }

    /// Add the robot's capsules.
    pub fn add_arm(&mut self, arm: &panda::arm::ArmPose) {
        for (&(a, b), &radius) in arm.segments.iter().zip(&arm.radius) {
            self.occluders.push(Occluder { a, b, radius });
        }
    }
}

/// Each marker's own noise and dropout process (by the marker's order of appearance).
#[derive(Debug)]
struct MarkerChannel {
    id: u32,
    rng: Rng,
    burst_left: u64,
}

/// The simulated camera.
#[derive(Debug)]
pub struct SimCamera {
    cfg: CameraConfig,
    seed: u64,
    channels: Vec<MarkerChannel>,
    next_frame: u64,
    queue: VecDeque<Delivered>,
    counters: CameraCounters,
    tan_h: f64,
    tan_v: f64,
    rendered: Option<Box<RenderedCamera>>,
    /// Set while [`SimCamera::expose_for_drawing`] runs: a marker that passes the dropout and
    /// line-of-sight checks is kept in `to_draw` (camera frame) instead of being measured.
    drawing: bool,
    to_draw: Option<Vector3<f64>>,
}

impl SimCamera {
    /// A camera whose first frame is exposed at t = 0.
    pub fn new(cfg: CameraConfig, seed: u64) -> Self {
        let cap = (cfg.fps * cfg.latency_s).ceil() as usize + 4;
        Self {
            seed,
            channels: Vec::new(),
            next_frame: 0,
            queue: VecDeque::with_capacity(cap),
            counters: CameraCounters::default(),
            tan_h: (cfg.fov_h_deg.to_radians() / 2.0).tan(),
            tan_v: (cfg.fov_v_deg.to_radians() / 2.0).tan(),
            rendered: None,
            drawing: false,
            to_draw: None,
            cfg,
        }
    }

    /// The camera `cfg.source` asks for: the noise model, or rendered frames measured by the
    /// detector with the `vision` settings (`Scenario::vision`).
    pub fn with_source(
        cfg: CameraConfig,
        vision: &VisionConfig,
        seed: u64,
    ) -> Result<Self, String> {
        let mut cam = Self::new(cfg, seed);
        if cfg.source == CameraSource::Rendered {
            cam.rendered = Some(Box::new(RenderedCamera::new(vision.clone(), seed)?));
        }
        Ok(cam)
    }

    /// The rendered camera, if this camera renders.
    pub fn rendered(&self) -> Option<&RenderedCamera> {
        self.rendered.as_deref()
    }

    /// Counters.
    pub fn counters(&self) -> &CameraCounters {
        &self.counters
    }

    /// Configuration.
    pub fn config(&self) -> &CameraConfig {
        &self.cfg
    }

    /// Is the base-frame point visible (in range and field of view)?
    pub fn sees(&self, p_base: &Vector3<f64>) -> bool {
        let p = self
            .cfg
            .extrinsics
            .isometry()
            .inverse_transform_point(&(*p_base).into());
        p.z >= self.cfg.min_range_m
            && p.z <= self.cfg.max_range_m
            && (p.x / p.z).abs() <= self.tan_h
            && (p.y / p.z).abs() <= self.tan_v
    }

    /// The channel of marker `id`, made on its first appearance (the first one's random
    /// stream is the single-marker camera's).
    fn channel(&mut self, id: u32) -> usize {
        if let Some(k) = self.channels.iter().position(|c| c.id == id) {
            return k;
        }
        let k = self.channels.len() as u64;
        self.channels.push(MarkerChannel {
            id,
            rng: Rng::new(self.seed ^ 0xCA3E_7A00 ^ k.wrapping_mul(0x9E37_79B9_7F4A_7C15)),
            burst_left: 0,
        });
        self.channels.len() - 1
    }

    /// Whether the segment from the camera to `p` passes through an occluder that does not
    /// hold `p` itself.
    pub fn hidden(&self, p: &Vector3<f64>, occluders: &[Occluder]) -> bool {
        let cam = Vector3::from(self.cfg.extrinsics.translation_m);
        occluders.iter().any(|o| {
            let (_, _, x, y) = body::geometry::closest_segments(p, p, &o.a, &o.b);
            if (x - y).norm() < o.radius {
                return false; // worn on it
            }
            let (_, _, x, y) = body::geometry::closest_segments(&cam, p, &o.a, &o.b);
            (x - y).norm() < o.radius
        })
    }

    /// Whether a marker at `p` with outward normal `n` faces away from the camera by more than
    /// `max_view_angle_deg`.
    pub fn faces_away(&self, p: &Vector3<f64>, n: &Vector3<f64>) -> bool {
        if self.cfg.max_view_angle_deg >= 180.0 {
            return false;
        }
        let to_cam = Vector3::from(self.cfg.extrinsics.translation_m) - p;
        let Some(dir) = to_cam.try_normalize(1e-9) else {
            return false;
        };
        n.dot(&dir) < self.cfg.max_view_angle_deg.to_radians().cos()
    }

    fn expose(&mut self, t: f64, view: &View) {
        self.counters.frames += 1;
        if view.markers.is_empty() {
            // The first channel's dropout process runs whether or not a hand is there.
            let k = self.channel(0);
            self.expose_marker(t, k, None, &[], None);
            return;
        }
        for &(id, p) in &view.markers {
            let k = self.channel(id);
            let normal = view.normals.iter().find(|(n, _)| *n == id).map(|(_, v)| *v);
            self.expose_marker(t, k, Some(p), &view.occluders, normal);
        }
    }

    fn expose_marker(
        &mut self,
        t: f64,
        k: usize,
        at: Option<Vector3<f64>>,
        occ: &[Occluder],
        normal: Option<Vector3<f64>>,
    ) {
        let ch = &mut self.channels[k];
        let id = ch.id;
        // The occlusion process runs whether or not a marker is there.
        if ch.burst_left > 0 {
            ch.burst_left -= 1;
        } else if ch.rng.chance(self.cfg.dropout_start_prob) {
            // Geometric burst length with the configured mean.
            let p = 1.0 / self.cfg.dropout_mean_frames;
            let mut n = 1;
            while !ch.rng.chance(p) && n < 10_000 {
                n += 1;
            }
            ch.burst_left = n - 1;
            if at.is_some() {
                self.counters.occluded += 1;
            }
            return;
        }
        let noise = Vector3::new(ch.rng.normal(), ch.rng.normal(), ch.rng.normal());
        let large = ch.rng.chance(self.cfg.outlier_prob);
        let dir = Vector3::new(ch.rng.normal(), ch.rng.normal(), ch.rng.normal());
        let size = ch.rng.range(0.01, self.cfg.outlier_max_m);
        let burst = ch.burst_left > 0;
        let Some(p_base) = at else {
            self.counters.no_hand += 1;
            return;
        };
        if burst {
            self.counters.occluded += 1;
            return;
        }
        if self.cfg.line_of_sight && self.hidden(&p_base, occ) {
            self.counters.hidden += 1;
            return;
        }
        if let Some(n) = normal
            && self.faces_away(&p_base, &n)
        {
            self.counters.facing_away += 1;
            return;
        }
        let iso = self.cfg.extrinsics.isometry();
        if self.drawing {
            // Drawn by whoever renders this camera's frames; the image decides the rest.
            let p_cam = iso.inverse_transform_point(&p_base.into()).coords;
            self.to_draw.get_or_insert(p_cam);
            return;
        }
        if let Some(r) = self.rendered.as_mut() {
            // The image decides: out of view, too small or too tilted is simply not detected.
            let p_cam = iso.inverse_transform_point(&p_base.into()).coords;
            match r.measure(t, &p_cam) {
                Some(p) => self.deliver(t, id, p),
                None => self.counters.undetected += 1,
            }
            return;
        }
        if !self.sees(&p_base) {
            self.counters.out_of_view += 1;
            return;
        }
        let mut p = iso.inverse_transform_point(&p_base.into()).coords
            + noise.component_mul(&Vector3::from(self.cfg.noise_sigma_m));
        if large && dir.norm() > 1e-9 {
            p += dir.normalize() * size;
            self.counters.large_errors += 1;
        }
        self.deliver(t, id, p);
    }

    /// Queue the observation of the frame exposed at `t`, due `latency_s` later.
    fn deliver(&mut self, t: f64, marker_id: u32, position_cam: Vector3<f64>) {
        self.counters.observed += 1;
        self.queue.push_back(Delivered {
            obs: MarkerObservation {
                capture_time: t,
                position_cam,
                camera: 0,
            },
            marker_id,
            delivery_time: t + self.cfg.latency_s,
        });
    }

    /// Frame `k`'s exposure time on this camera's clock (offset and drift).
    fn exposure(&self, k: u64) -> f64 {
        self.cfg.clock_offset_s + k as f64 / self.cfg.fps * (1.0 + self.cfg.drift_ppm * 1e-6)
    }

    /// The next frame's exposure time (s, scenario time).
    pub fn next_exposure(&self) -> f64 {
        self.exposure(self.next_frame)
    }

    /// For a camera whose frames are rendered elsewhere (the simulated cell's frame threads):
    /// expose the next frame with `view` in front of the camera — its time, and where the
    /// hand's marker is to be drawn (camera frame), `None` when the occlusion process or the
    /// line of sight hides it. The same random streams as [`Self::poll`]'s.
    pub fn expose_for_drawing(&mut self, view: &View) -> (f64, Option<Vector3<f64>>) {
        let t = self.next_exposure();
        self.next_frame += 1;
        self.drawing = true;
        self.to_draw = None;
        self.expose(t, view);
        self.drawing = false;
        (t, self.to_draw.take())
    }

    /// Expose every frame due up to `now` (what is in front of the camera at a frame's time
    /// from `view`) and return the next observation delivered by `now`, if any. Call until it
    /// returns `None`.
    pub fn poll(&mut self, now: f64, view: impl Fn(f64) -> View) -> Option<Delivered> {
        loop {
            let t = self.next_exposure();
            if t > now {
                break;
            }
            self.next_frame += 1;
            self.expose(t, &view(t));
        }
        if self.queue.front().is_some_and(|d| d.delivery_time <= now) {
            self.queue.pop_front()
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(
        cfg: CameraConfig,
        seed: u64,
        secs: f64,
        hand: impl Fn(f64) -> Option<Vector3<f64>> + Copy,
    ) -> (Vec<Delivered>, CameraCounters) {
        let mut cam = SimCamera::new(cfg, seed);
        let mut out = Vec::new();
        for k in 0..(secs * 1000.0) as usize {
            let now = k as f64 * 1e-3;
            while let Some(d) = cam.poll(now, |t| View::hand(hand(t))) {
                out.push(d);
            }
        }
        (out, *cam.counters())
    }

    fn still(_: f64) -> Option<Vector3<f64>> {
        Some(Vector3::new(0.5, 0.0, 0.4))
    }

    #[test]
    fn a_marker_facing_away_beyond_the_angle_limit_is_not_seen() {
        let cfg = CameraConfig {
            outlier_prob: 0.0,
            dropout_start_prob: 0.0,
            max_view_angle_deg: 75.0,
            ..CameraConfig::default()
        };
        let p = still(0.0).unwrap();
        let to_cam = (Vector3::from(cfg.extrinsics.translation_m) - p).normalize();
        // Facing the camera, at 60° to it, at 80°, and its back to it.
        let side = to_cam.cross(&Vector3::z()).normalize();
        let at = |deg: f64| {
            let r = deg.to_radians();
            to_cam * r.cos() + side * r.sin()
        };
        for (normal, seen, limit) in [
            (at(0.0), true, 75.0),
            (at(60.0), true, 75.0),
            (at(80.0), false, 75.0),
            (-to_cam, false, 75.0),
            (-to_cam, true, 180.0),
        ] {
            let mut cam = SimCamera::new(
                CameraConfig {
                    max_view_angle_deg: limit,
                    ..cfg
                },
                3,
            );
            let mut got = 0;
            for k in 0..1000 {
                let view = |_: f64| View {
                    normals: vec![(0, normal)],
                    ..View::hand(Some(p))
                };
                while cam.poll(k as f64 * 1e-3, view).is_some() {
                    got += 1;
                }
            }
            assert_eq!(got > 0, seen, "normal {normal:?}, limit {limit}");
            assert_eq!(cam.counters().facing_away > 0, !seen);
        }
        assert!(
            CameraConfig {
                max_view_angle_deg: 0.0,
                ..cfg
            }
            .validate()
            .unwrap_err()
            .contains("max_view_angle_deg")
        );
    }

    #[test]
    fn a_camera_drawn_elsewhere_hides_the_marker_in_the_frames_the_measured_one_loses() {
        // Bursts and a bar that crosses the line of sight half the time: the frame threads of
        // the simulated cell must lose the marker exactly where `hrc sim`'s camera does.
        let cfg = CameraConfig {
            outlier_prob: 0.0,
            dropout_start_prob: 0.05,
            clock_offset_s: 0.013,
            drift_ppm: 80.0,
            ..CameraConfig::default()
        };
        let p = still(0.0).unwrap();
        let cam = Vector3::from(cfg.extrinsics.translation_m);
        let mid = (p + cam) / 2.0;
        let view = |t: f64| {
            let mut v = View::hand(Some(p));
            if (t * 2.0).fract() < 0.5 {
                v.occluders.push(Occluder {
                    a: mid - Vector3::z(),
                    b: mid + Vector3::z(),
                    radius: 0.05,
                });
            }
            v
        };
        let mut measured = SimCamera::new(cfg, 9);
        let mut seen = Vec::new();
        for k in 0..5000 {
            while let Some(d) = measured.poll(k as f64 * 1e-3, view) {
                seen.push(d.obs.capture_time);
            }
        }
        let mut drawn = SimCamera::new(cfg, 9);
        let mut drawn_at = Vec::new();
        while drawn.next_exposure() < seen.last().copied().unwrap() + 1e-9 {
            let t = drawn.next_exposure();
            let (te, at) = drawn.expose_for_drawing(&view(t));
            assert_eq!(te, t);
            if let Some(q) = at {
                let truth = cfg.extrinsics.isometry().inverse_transform_point(&p.into());
                assert!((q - truth.coords).norm() < 1e-12, "drawn at its true place");
                drawn_at.push(t);
            }
        }
        let c = measured.counters();
        assert!(c.hidden > 20 && c.occluded > 5, "{c:?}");
        assert_eq!(drawn_at, seen);
    }

    #[test]
    fn rate_latency_and_noise() {
        let cfg = CameraConfig {
            outlier_prob: 0.0,
            dropout_start_prob: 0.0,
            ..CameraConfig::default()
        };
        let (obs, c) = run(cfg, 1, 10.0, still);
        assert_eq!(c.frames, 300);
        assert_eq!(
            obs.len(),
            299,
            "the last frame is still in flight at t = 10 s"
        );
        for d in &obs {
            assert!((d.delivery_time - d.obs.capture_time - 0.04).abs() < 1e-12);
        }
        let truth = cfg
            .extrinsics
            .isometry()
            .inverse_transform_point(&Vector3::new(0.5, 0.0, 0.4).into())
            .coords;
        let n = obs.len() as f64;
        let var: Vector3<f64> = obs
            .iter()
            .map(|d| (d.obs.position_cam - truth).map(|e| e * e))
            .sum::<Vector3<f64>>()
            / n;
        assert!(
            (var.x.sqrt() - 0.003).abs() < 0.0006 && (var.z.sqrt() - 0.006).abs() < 0.0012,
            "{var:?}"
        );
    }

    #[test]
    fn large_errors_are_at_most_4_cm_and_dropouts_come_in_bursts() {
        let cfg = CameraConfig {
            noise_sigma_m: [0.0; 3],
            outlier_prob: 0.05,
            dropout_start_prob: 0.02,
            dropout_mean_frames: 8.0,
            ..CameraConfig::default()
        };
        let (obs, c) = run(cfg, 3, 60.0, still);
        let truth = cfg
            .extrinsics
            .isometry()
            .inverse_transform_point(&Vector3::new(0.5, 0.0, 0.4).into())
            .coords;
        let errs: Vec<f64> = obs
            .iter()
            .map(|d| (d.obs.position_cam - truth).norm())
            .collect();
        assert!(errs.iter().all(|&e| e <= 0.04 + 1e-12));
        assert_eq!(
            errs.iter().filter(|&&e| e >= 0.01 - 1e-12).count() as u64,
            c.large_errors
        );
        assert!(c.large_errors > 40);
        // Bursts: the gaps between consecutive observations are often several frames long.
        let gaps = obs
            .windows(2)
            .filter(|w| w[1].obs.capture_time - w[0].obs.capture_time > 3.5 / 30.0)
            .count();
        assert!(
            gaps > 10 && c.occluded > 5 * gaps as u64 / 2,
            "gaps {gaps}, occluded {}",
            c.occluded
        );
    }

    #[test]
    fn outside_the_field_of_view_is_not_seen() {
        let cfg = CameraConfig::default();
        let cam = SimCamera::new(cfg, 0);
        assert!(cam.sees(&Vector3::new(0.5, 0.0, 0.4)));
        assert!(!cam.sees(&Vector3::new(0.5, 1.5, 0.4)), "far to the side");
        assert!(!cam.sees(&Vector3::new(2.0, 0.0, 0.6)), "behind the camera");
        let (obs, c) = run(cfg, 0, 2.0, |_| Some(Vector3::new(0.5, 1.5, 0.4)));
        assert!(obs.is_empty() && c.out_of_view > 50);
        let (obs, c) = run(cfg, 0, 2.0, |_| None);
        assert!(obs.is_empty() && c.no_hand + c.occluded == c.frames);
    }

    #[test]
    fn same_seed_same_frames() {
        let cfg = CameraConfig::default();
        let a = run(cfg, 9, 5.0, still);
        let b = run(cfg, 9, 5.0, still);
        let c = run(cfg, 10, 5.0, still);
        assert_eq!(a, b);
        assert_ne!(a.0, c.0);
    }

    #[test]
    fn a_marker_behind_a_capsule_is_hidden_and_one_worn_on_it_is_not() {
        let cfg = CameraConfig {
            outlier_prob: 0.0,
            dropout_start_prob: 0.0,
            ..CameraConfig::default()
        };
        let cam = SimCamera::new(cfg, 0);
        let c = Vector3::from(cfg.extrinsics.translation_m);
        let marker = Vector3::new(0.55, 0.0, 0.3);
        // A 5 cm capsule across the line of sight, halfway.
        let mid = (c + marker) / 2.0;
        let across = (marker - c).cross(&Vector3::z()).normalize() * 0.2;
        let wall = Occluder {
            a: mid - across,
            b: mid + across,
            radius: 0.05,
        };
        assert!(cam.hidden(&marker, &[wall]));
        // Moved 8 cm off the line: seen.
        let off = Occluder {
            a: wall.a + Vector3::z() * 0.08,
            b: wall.b + Vector3::z() * 0.08,
            ..wall
        };
        assert!(!cam.hidden(&marker, &[off]));
        // The forearm the marker is worn on does not hide it, whichever way it points.
        let forearm = Occluder {
            a: marker,
            b: marker + (marker - c).normalize() * -0.25,
            radius: 0.045,
        };
        assert!(!cam.hidden(&marker, &[forearm]));
        // Behind the wall, frames of marker 4 are lost and counted; with line of sight off
        // they are seen.
        for (los, seen) in [(true, false), (false, true)] {
            let mut cam = SimCamera::new(
                CameraConfig {
                    line_of_sight: los,
                    ..cfg
                },
                0,
            );
            let view = |_: f64| View {
                markers: vec![(4, marker)],
                occluders: vec![wall],
                normals: Vec::new(),
            };
            let mut got = Vec::new();
            for k in 0..1000 {
                while let Some(d) = cam.poll(k as f64 * 1e-3, view) {
                    got.push(d);
                }
            }
            assert_eq!(!got.is_empty(), seen);
            assert!(got.iter().all(|d| d.marker_id == 4));
            assert_eq!(cam.counters().hidden > 25, !seen);
        }
    }

    #[test]
    fn every_marker_has_its_own_noise_and_dropouts() {
        let cfg = CameraConfig {
            dropout_start_prob: 0.05,
            ..CameraConfig::default()
        };
        let mut cam = SimCamera::new(cfg, 5);
        let (a, b) = (Vector3::new(0.5, 0.0, 0.3), Vector3::new(0.7, 0.1, 0.4));
        let view = |_: f64| View {
            markers: vec![(0, a), (9, b)],
            occluders: Vec::new(),
            normals: Vec::new(),
        };
        let mut by_id: [Vec<f64>; 2] = Default::default();
        for k in 0..20_000 {
            while let Some(d) = cam.poll(k as f64 * 1e-3, view) {
                by_id[usize::from(d.marker_id == 9)].push(d.obs.capture_time);
            }
        }
        // Both are seen most of the time, but not in the same frames.
        let (na, nb) = (by_id[0].len(), by_id[1].len());
        assert!(na > 400 && nb > 400, "{na} {nb}");
        assert_ne!(by_id[0], by_id[1]);
        // The first marker's frames are the single-marker camera's.
        let (single, _) = run(cfg, 5, 20.0, |_| Some(a));
        let times: Vec<f64> = single.iter().map(|d| d.obs.capture_time).collect();
        assert_eq!(times, by_id[0]);
    }
}
