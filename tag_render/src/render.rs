//! Rendered synthetic frames: a tag at a known pose seen through the pinhole model
//! ([`Intrinsics`], distortion included), supersampled, under changing light, blurred and with
//! sensor noise. Tests exercise the real detector on these frames; the simulated cell can use
//! them instead of direct marker observations.
//!
//! Each pixel averages `supersample²` rays. A ray's undistorted normalised direction is mapped
//! onto the tag plane by the inverse of the homography `[r1 r2 t]`; inside the tag it takes the
//! cell's albedo (black or white), outside it the fixed, textured background. Then: intensity
//! `255 · gain · albedo · (1 + gradient · position) + offset`, a Gaussian blur (optics and
//! motion), additive noise (approximately Gaussian: the Irwin–Hall sum of four uniforms) and
//! 8-bit quantisation.

use nalgebra::{Isometry3, Matrix3, Point3, UnitQuaternion, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use vision::{FrameError, FrameSource, Intrinsics, family::FamilyLayout, frame::Frame};

/// Rendering parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderConfig {
    /// Rays per pixel along each axis.
    pub supersample: u32,
    /// Sensor noise standard deviation (grey levels).
    pub noise_sigma: f64,
    /// Gaussian blur standard deviation (px); 0 turns it off.
    pub blur_sigma_px: f64,
    /// Albedo of the tag's black cells.
    pub black_albedo: f64,
    /// Albedo of the tag's white cells.
    pub white_albedo: f64,
    /// Mean albedo of the background.
    pub background_albedo: f64,
    /// Amplitude of the background's texture (albedo).
    pub background_texture: f64,
    /// Range of the per-frame light gain (`[min, max]`); see [`Lighting::vary`].
    pub gain_range: [f64; 2],
    /// Largest brightness gradient across the image (fraction of the gain per image width).
    pub max_gradient: f64,
}

impl Default for RenderConfig {
    fn default() -> Self {
        Self {
            supersample: 3,
            noise_sigma: 2.0,
            blur_sigma_px: 0.6,
            black_albedo: 0.06,
            white_albedo: 0.85,
            background_albedo: 0.45,
            background_texture: 0.15,
            gain_range: [0.55, 1.1],
            max_gradient: 0.3,
        }
    }
}

impl RenderConfig {
    /// Check every field; the error names it.
    pub fn validate(&self) -> Result<(), String> {
        let unit = |v: f64| (0.0..=1.0).contains(&v);
        let checks = [
            ("render.supersample", (1..=8).contains(&self.supersample)),
            (
                "render.noise_sigma",
                self.noise_sigma.is_finite() && (0.0..=64.0).contains(&self.noise_sigma),
            ),
            (
                "render.blur_sigma_px",
                self.blur_sigma_px.is_finite() && (0.0..=5.0).contains(&self.blur_sigma_px),
            ),
            ("render.black_albedo", unit(self.black_albedo)),
            (
                "render.white_albedo",
                unit(self.white_albedo) && self.white_albedo > self.black_albedo,
            ),
            ("render.background_albedo", unit(self.background_albedo)),
            ("render.background_texture", unit(self.background_texture)),
            (
                "render.gain_range",
                self.gain_range.iter().all(|g| g.is_finite() && *g > 0.0)
                    && self.gain_range[0] <= self.gain_range[1],
            ),
            (
                "render.max_gradient",
                self.max_gradient.is_finite() && (0.0..1.0).contains(&self.max_gradient),
            ),
        ];
        match checks.iter().find(|(_, ok)| !ok) {
            Some((f, _)) => Err(format!("{f} is out of range")),
            None => Ok(()),
        }
    }
}

/// The light of one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lighting {
    /// Overall gain.
    pub gain: f64,
    /// Offset (grey levels).
    pub offset: f64,
    /// Brightness gradient: fractional change per image width along x and y.
    pub gradient: Vector2<f64>,
}

impl Default for Lighting {
    fn default() -> Self {
        Self {
            gain: 1.0,
            offset: 0.0,
            gradient: Vector2::zeros(),
        }
    }
}

impl Lighting {
    /// Slowly varying light at time `t` (s): the gain sweeps the configured range with a 7 s
    /// period, the gradient turns with an 11 s period (clouds, a person's shadow).
    pub fn vary(cfg: &RenderConfig, t: f64) -> Self {
        let [lo, hi] = cfg.gain_range;
        let w = std::f64::consts::TAU;
        let a = w * t / 11.0;
        Self {
            gain: lo + (hi - lo) * 0.5 * (1.0 + (w * t / 7.0).sin()),
            offset: 4.0,
            gradient: Vector2::new(a.cos(), a.sin()) * cfg.max_gradient,
        }
    }
}

/// A small, fast generator for the sensor noise (xorshift64*).
#[derive(Debug, Clone)]
struct Noise(u64);

impl Noise {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// Approximately standard normal: four 16-bit uniforms summed (Irwin–Hall, variance 1/3).
    fn normal(&mut self) -> f64 {
        let r = self.next();
        let s = (r & 0xffff) + ((r >> 16) & 0xffff) + ((r >> 32) & 0xffff) + (r >> 48);
        (s as f64 / 65535.0 - 2.0) * 3f64.sqrt()
    }
}

/// The tag renderer.
#[derive(Debug, Clone)]
pub struct Renderer {
    cam: Intrinsics,
    cfg: RenderConfig,
    /// The tags it can draw, id and cells: its own first, then those of `add_tag`.
    tags: Vec<(u32, Vec<u8>)>,
    family_name: &'static str,
    total_width: f64,
    cell_m: f64,
    background: Vec<f32>,
    acc: Vec<f32>,
    tmp: Vec<f32>,
    kernel: Vec<f32>,
    noise: Noise,
}

impl Renderer {
    /// A renderer of tag `id` of `family`, `tag_size_m` across its black border.
    pub fn new(
        cam: Intrinsics,
        cfg: RenderConfig,
        family: &FamilyLayout,
        id: u32,
        tag_size_m: f64,
        seed: u64,
    ) -> Result<Self, String> {
        cam.validate()?;
        cfg.validate()?;
        if !(tag_size_m.is_finite() && tag_size_m > 0.0) {
            return Err("tag_size_m is out of range".into());
        }
        let cells = family
            .cells(id)
            .ok_or_else(|| format!("{} has no tag id {id}", family.name))?;
        let (w, h) = (cam.width as usize, cam.height as usize);
        let mut background = vec![0f32; w * h];
        for y in 0..h {
            for x in 0..w {
                let (xf, yf) = (x as f64, y as f64);
                let tex = (xf * 0.043 + yf * 0.011).sin() * (yf * 0.037 - xf * 0.007).cos();
                background[y * w + x] =
                    (cfg.background_albedo + cfg.background_texture * tex) as f32;
            }
        }
        let kernel = if cfg.blur_sigma_px > 0.0 {
            let r = (3.0 * cfg.blur_sigma_px).ceil() as i32;
            let k: Vec<f32> = (-r..=r)
                .map(|i| (-(i * i) as f64 / (2.0 * cfg.blur_sigma_px.powi(2))).exp() as f32)
                .collect();
            let s: f32 = k.iter().sum();
            k.into_iter().map(|v| v / s).collect()
        } else {
            vec![1.0]
        };
        Ok(Self {
            cam,
            total_width: family.total_width as f64,
            cell_m: tag_size_m / family.width_at_border as f64,
            tags: vec![(id, cells)],
            family_name: family.name,
            acc: vec![0.0; w * h],
            tmp: vec![0.0; w * h],
            background,
            kernel,
            noise: Noise(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1),
            cfg,
        })
    }

    /// The camera.
    pub fn intrinsics(&self) -> &Intrinsics {
        &self.cam
    }

    /// The configuration.
    pub fn config(&self) -> &RenderConfig {
        &self.cfg
    }

    /// The tag's outer corners (white ring included) in the tag frame.
    fn outline(&self) -> [Point3<f64>; 4] {
        let h = self.total_width / 2.0 * self.cell_m;
        [
            Point3::new(-h, -h, 0.0),
            Point3::new(h, -h, 0.0),
            Point3::new(h, h, 0.0),
            Point3::new(-h, h, 0.0),
        ]
    }

    /// Let [`Self::render_tags`] draw tag `id` of `family` (the renderer's own) too.
    pub fn add_tag(&mut self, family: &FamilyLayout, id: u32) -> Result<(), String> {
        if family.name != self.family_name {
            return Err(format!(
                "the renderer draws {}, not {}",
                self.family_name, family.name
            ));
        }
        let cells = family
            .cells(id)
            .ok_or_else(|| format!("{} has no tag id {id}", family.name))?;
        self.tags.push((id, cells));
        Ok(())
    }

    /// Render a frame: the tag at `tag` (tag → camera), or the empty scene for `None`.
    pub fn render(&mut self, tag: Option<&Isometry3<f64>>, light: &Lighting, out: &mut Frame) {
        let id = self.tags[0].0;
        self.render_tags(tag.map(|p| (id, *p)).as_slice(), light, out);
    }

    /// Render a frame with several tags, each `(id, pose)`: the renderer's own id or one
    /// added with [`Self::add_tag`] (another is skipped). Later tags cover earlier ones where
    /// they overlap.
    pub fn render_tags(
        &mut self,
        tags: &[(u32, Isometry3<f64>)],
        light: &Lighting,
        out: &mut Frame,
    ) {
        let (w, h) = (self.cam.width as usize, self.cam.height as usize);
        out.resize(self.cam.width, self.cam.height);
        self.acc.copy_from_slice(&self.background);
        let mut region: Option<(usize, usize, usize, usize)> = None;
        for (id, pose) in tags {
            let Some(k) = self.tags.iter().position(|(t, _)| t == id) else {
                continue;
            };
            // Out for the drawing (it writes `acc`), back after.
            let cells = std::mem::take(&mut self.tags[k].1);
            let r = self.draw_tag(pose, &cells);
            self.tags[k].1 = cells;
            region = match (region, r) {
                (Some(a), Some(b)) => {
                    Some((a.0.min(b.0), a.1.min(b.1), a.2.max(b.2), a.3.max(b.3)))
                }
                (a, b) => a.or(b),
            };
        }
        // Blur where the tag is (the background is smooth already).
        if let Some((x0, y0, x1, y1)) = region
            && self.kernel.len() > 1
        {
            let r = self.kernel.len() / 2;
            let (x0, y0) = (x0.saturating_sub(r), y0.saturating_sub(r));
            let (x1, y1) = ((x1 + r).min(w - 1), (y1 + r).min(h - 1));
            // The vertical pass reads `r` rows beyond the region: the horizontal one covers them.
            for y in y0.saturating_sub(r)..=(y1 + r).min(h - 1) {
                for x in x0..=x1 {
                    let mut s = 0.0;
                    for (k, kv) in self.kernel.iter().enumerate() {
                        let xx = (x + k).saturating_sub(r).min(w - 1);
                        s += kv * self.acc[y * w + xx];
                    }
                    self.tmp[y * w + x] = s;
                }
            }
            for y in y0..=y1 {
                for x in x0..=x1 {
                    let mut s = 0.0;
                    for (k, kv) in self.kernel.iter().enumerate() {
                        let yy = (y + k).saturating_sub(r).min(h - 1);
                        s += kv * self.tmp[yy * w + x];
                    }
                    self.acc[y * w + x] = s;
                }
            }
        }
        let (gx, gy) = (light.gradient.x / w as f64, light.gradient.y / w as f64);
        let (cx, cy) = (w as f64 / 2.0, h as f64 / 2.0);
        let sigma = self.cfg.noise_sigma;
        for y in 0..h {
            let row = 1.0 + gy * (y as f64 - cy);
            for x in 0..w {
                let shade = 255.0 * light.gain * (row + gx * (x as f64 - cx));
                let mut v = shade * self.acc[y * w + x] as f64 + light.offset;
                if sigma > 0.0 {
                    v += sigma * self.noise.normal();
                }
                out.data[y * w + x] = v.round().clamp(0.0, 255.0) as u8;
            }
        }
    }

    /// Supersample the tag with `cells` into `acc`; returns the pixel box it covers.
    fn draw_tag(
        &mut self,
        pose: &Isometry3<f64>,
        cells: &[u8],
    ) -> Option<(usize, usize, usize, usize)> {
        let (w, h) = (self.cam.width as usize, self.cam.height as usize);
        let r = pose.rotation.to_rotation_matrix().into_inner();
        let t = pose.translation.vector;
        // Homography tag plane (m) → normalised image, and its inverse.
        let hm = Matrix3::from_columns(&[r.column(0).into(), r.column(1).into(), t]);
        let hinv = hm.try_inverse()?;
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for c in self.outline() {
            let p = pose * c;
            let px = self.cam.project(&p)?;
            x0 = x0.min(px.x);
            y0 = y0.min(px.y);
            x1 = x1.max(px.x);
            y1 = y1.max(px.y);
        }
        let clamp_x = |v: f64| v.clamp(0.0, (w - 1) as f64) as usize;
        let clamp_y = |v: f64| v.clamp(0.0, (h - 1) as f64) as usize;
        if x1 < 0.0 || y1 < 0.0 || x0 > (w - 1) as f64 || y0 > (h - 1) as f64 {
            return None;
        }
        let (bx0, by0) = (clamp_x(x0.floor() - 2.0), clamp_y(y0.floor() - 2.0));
        let (bx1, by1) = (clamp_x(x1.ceil() + 2.0), clamp_y(y1.ceil() + 2.0));
        let s = self.cfg.supersample as usize;
        let inv = 1.0 / (s * s) as f32;
        let tw = self.total_width;
        let twu = tw as usize;
        let (black, white) = (self.cfg.black_albedo as f32, self.cfg.white_albedo as f32);
        for y in by0..=by1 {
            for x in bx0..=bx1 {
                // What is there already: the background, or a tag drawn before.
                let bg = self.acc[y * w + x];
                let mut sum = 0f32;
                for j in 0..s {
                    let sy = y as f64 + (j as f64 + 0.5) / s as f64 - 0.5;
                    for i in 0..s {
                        let sx = x as f64 + (i as f64 + 0.5) / s as f64 - 0.5;
                        let n = self.cam.normalise(Vector2::new(sx, sy));
                        let q = hinv * Vector3::new(n.x, n.y, 1.0);
                        let mut v = bg;
                        if q.z > 0.0 {
                            let u = q.x / q.z / self.cell_m + tw / 2.0;
                            let vv = q.y / q.z / self.cell_m + tw / 2.0;
                            if u >= 0.0 && vv >= 0.0 && u < tw && vv < tw {
                                let cell = cells[vv as usize * twu + u as usize];
                                v = if cell == 255 { white } else { black };
                            }
                        }
                        sum += v;
                    }
                }
                self.acc[y * w + x] = sum * inv;
            }
        }
        Some((bx0, by0, bx1, by1))
    }
}

/// A tag at camera-frame position `p` facing the camera (its z axis along the line of sight,
/// away from the camera), then tilted by `tilt` (rad) about an in-plane axis at angle
/// `tilt_axis` (rad) from the tag's x axis, and turned by `roll` (rad) about its normal.
pub fn facing_camera(p: &Vector3<f64>, tilt: f64, tilt_axis: f64, roll: f64) -> Isometry3<f64> {
    let z = p.normalize();
    // Keep the tag's y axis close to the image's down direction.
    let x = Vector3::y()
        .cross(&z)
        .try_normalize(1e-9)
        .unwrap_or(Vector3::x());
    let y = z.cross(&x);
    let base = UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(
        Matrix3::from_columns(&[x, y, z]),
    ));
    let axis = nalgebra::Unit::new_normalize(Vector3::new(tilt_axis.cos(), tilt_axis.sin(), 0.0));
    let local = UnitQuaternion::from_axis_angle(&axis, tilt)
        * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll);
    Isometry3::from_parts((*p).into(), base * local)
}

/// Rendered frames at a fixed rate: frame `k` is exposed at `k / fps` and shows the tag at
/// the pose `pose_at(t)` returns (tag → camera; `None` for no tag in view).
pub struct RenderedSource<F> {
    renderer: Renderer,
    pose_at: F,
    fps: f64,
    next: u64,
    frames: Option<u64>,
}

impl<F: FnMut(f64) -> Option<Isometry3<f64>>> RenderedSource<F> {
    /// A source of `frames` frames (`None`: endless) at `fps`.
    pub fn new(renderer: Renderer, fps: f64, frames: Option<u64>, pose_at: F) -> Self {
        Self {
            renderer,
            pose_at,
            fps,
            next: 0,
            frames,
        }
    }

    /// Exposure time of the next frame (s).
    pub fn next_time(&self) -> f64 {
        self.next as f64 / self.fps
    }
}

impl<F: FnMut(f64) -> Option<Isometry3<f64>>> FrameSource for RenderedSource<F> {
    fn next_frame(&mut self, frame: &mut Frame) -> Result<bool, FrameError> {
        if self.frames.is_some_and(|n| self.next >= n) {
            return Ok(false);
        }
        let t = self.next_time();
        let pose = (self.pose_at)(t);
        let light = Lighting::vary(self.renderer.config(), t);
        self.renderer.render(pose.as_ref(), &light, frame);
        frame.capture_ns = (t * 1e9).round() as u64;
        frame.seq = self.next;
        self.next += 1;
        Ok(true)
    }
}
