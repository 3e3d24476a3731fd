//! The rendered camera of the simulated cell (`docs/design.md` §4.1, §6): instead of a noisy
//! position, each frame is rendered — the tag36h11 marker on the back of the hand, at its true
//! pose, through the calibrated pinhole camera — and the real detector and pose solver measure
//! it. What the perception stage receives is then exactly what a real camera path would give:
//! detection misses at steep tilts, depth noise that grows with distance, no fixed noise model.
//!
//! The tag faces the camera and wobbles: its tilt swings between 0 and `max_tilt_deg` with
//! period `tilt_period_s`, about an in-plane axis that turns with `axis_period_s`, and it rolls
//! about its normal with `roll_period_s` (a hand is never held still).

use nalgebra::{Isometry3, Vector3};
use serde::{Deserialize, Serialize};
use tag_render::{Lighting, RenderConfig, Renderer, facing_camera};
use vision::{
    DetectCounters, DetectorConfig, Frame, Intrinsics, TagDetector, family::FamilyLayout,
};

/// How the marker moves on the hand.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TagMotion {
    /// Largest tilt away from facing the camera (deg).
    pub max_tilt_deg: f64,
    /// Period of the tilt's swing (s).
    pub tilt_period_s: f64,
    /// Period of the tilt axis' turn (s).
    pub axis_period_s: f64,
    /// Period of the roll about the tag's normal (s).
    pub roll_period_s: f64,
}

impl Default for TagMotion {
    fn default() -> Self {
        Self {
            max_tilt_deg: 45.0,
            tilt_period_s: 2.3,
            axis_period_s: 5.9,
            roll_period_s: 7.3,
        }
    }
}

/// The rendered camera's settings, assembled by `Scenario::vision`: the cell camera's
/// intrinsics and marker (`[camera]`) and the simulated camera's images (`[sim_camera]`'s
/// `render` and `tag`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct VisionConfig {
    /// The camera's intrinsics (the true ones render; the detector uses the same, i.e. a
    /// perfect calibration).
    pub intrinsics: Intrinsics,
    /// Rendering: supersampling, noise, blur, light.
    pub render: RenderConfig,
    /// The detector and the marker (family, id, size).
    pub detector: DetectorConfig,
    /// The marker's motion on the hand.
    pub tag: TagMotion,
}

impl VisionConfig {
    /// Check every field; the error names it.
    pub fn validate(&self) -> Result<(), String> {
        self.intrinsics
            .validate()
            .map_err(|e| format!("camera.{e}"))?;
        self.render
            .validate()
            .map_err(|e| format!("sim_camera.{e}"))?;
        self.detector
            .validate()
            .map_err(|e| format!("camera.{e}"))?;
        let t = &self.tag;
        let per = |v: f64| v.is_finite() && v > 0.0;
        let checks = [
            (
                "sim_camera.tag.max_tilt_deg",
                t.max_tilt_deg.is_finite() && (0.0..=85.0).contains(&t.max_tilt_deg),
            ),
            ("sim_camera.tag.tilt_period_s", per(t.tilt_period_s)),
            ("sim_camera.tag.axis_period_s", per(t.axis_period_s)),
            ("sim_camera.tag.roll_period_s", per(t.roll_period_s)),
        ];
        match checks.iter().find(|(_, ok)| !ok) {
            Some((f, _)) => Err(format!("{f} is out of range")),
            None => Ok(()),
        }
    }
}

/// Renders the marker on the hand, one frame at a time (no detector: `Send`, for a camera
/// thread that publishes frames).
#[derive(Debug)]
pub struct RenderedScene {
    renderer: Renderer,
    frame: Frame,
    motion: TagMotion,
}

impl RenderedScene {
    /// Build from the settings; `seed` drives the sensor noise.
    pub fn new(cfg: &VisionConfig, seed: u64) -> Result<Self, String> {
        cfg.validate()?;
        let family = FamilyLayout::by_name(&cfg.detector.family).expect("validated");
        let renderer = Renderer::new(
            cfg.intrinsics,
            cfg.render,
            family,
            cfg.detector.tag_id,
            cfg.detector.tag_size_m,
            seed ^ 0x7A6_0000,
        )?;
        Ok(Self {
            renderer,
            frame: Frame::default(),
            motion: cfg.tag,
        })
    }

    /// The tag's pose (tag → camera) when its centre is at `p_cam` at time `t`.
    pub fn tag_pose(&self, t: f64, p_cam: &Vector3<f64>) -> Isometry3<f64> {
        let m = &self.motion;
        let tau = std::f64::consts::TAU;
        let tilt = m.max_tilt_deg.to_radians() * (tau * t / m.tilt_period_s).sin().abs();
        facing_camera(
            p_cam,
            tilt,
            tau * t / m.axis_period_s,
            0.6 * (tau * t / m.roll_period_s).sin(),
        )
    }

    /// Render the frame exposed at `t` (the tag at `pose`, or no tag).
    pub fn render(&mut self, t: f64, pose: Option<&Isometry3<f64>>) -> &Frame {
        let light = Lighting::vary(self.renderer.config(), t);
        self.renderer.render(pose, &light, &mut self.frame);
        self.frame.capture_ns = (t.max(0.0) * 1e9).round() as u64;
        &self.frame
    }
}

/// Renders and measures one frame at a time.
#[derive(Debug)]
pub struct RenderedCamera {
    scene: RenderedScene,
    detector: TagDetector,
}

impl RenderedCamera {
    /// Build from the settings; `seed` drives the sensor noise.
    pub fn new(cfg: VisionConfig, seed: u64) -> Result<Self, String> {
        let scene = RenderedScene::new(&cfg, seed)?;
        let detector = TagDetector::new(cfg.detector.clone(), cfg.intrinsics)?;
        Ok(Self { scene, detector })
    }

    /// Render the frame exposed at `t` with the marker's centre at `p_cam` (camera frame) and
    /// measure it: the detected tag's position, or `None` when the detector rejects the frame.
    pub fn measure(&mut self, t: f64, p_cam: &Vector3<f64>) -> Option<Vector3<f64>> {
        let pose = self.scene.tag_pose(t, p_cam);
        let frame = self.scene.render(t, Some(&pose));
        self.detector.detect(frame).ok().map(|o| o.pose.translation)
    }

    /// The detector's counters.
    pub fn counters(&self) -> &DetectCounters {
        self.detector.counters()
    }
}
