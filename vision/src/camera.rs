//! The pinhole camera with OpenCV's radial-tangential ("plumb bob") distortion.
//!
//! A camera-frame point `(X, Y, Z)`, `Z > 0` (x right, y down, z along the optical axis),
//! projects to the normalised point `(x, y) = (X/Z, Y/Z)`, is distorted with
//! `r² = x² + y²`, `x_d = x (1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x y + p2 (r² + 2x²)`,
//! `y_d = y (1 + k1 r² + k2 r⁴ + k3 r⁶) + p1 (r² + 2y²) + 2 p2 x y`, and lands on the pixel
//! `(u, v) = (fx x_d + cx, fy y_d + cy)`. The centre of pixel (0, 0) is (0, 0), as in OpenCV
//! and ROS `camera_info`, so the values of a standard calibration go in unchanged.

use nalgebra::{Point3, Vector2};
use serde::{Deserialize, Serialize};

/// Camera intrinsics (a calibration's output).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Intrinsics {
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Focal length along x (px).
    pub fx: f64,
    /// Focal length along y (px).
    pub fy: f64,
    /// Principal point x (px).
    pub cx: f64,
    /// Principal point y (px).
    pub cy: f64,
    /// OpenCV distortion `[k1, k2, p1, p2, k3]`.
    #[serde(default)]
    pub distortion: [f64; 5],
}

impl Default for Intrinsics {
    /// A RealSense D435-class colour camera at 640×480: fx = fy = 615 px (55° × 43°), centred,
    /// no distortion (the D435's colour stream is rectified).
    fn default() -> Self {
        Self {
            width: 640,
            height: 480,
            fx: 615.0,
            fy: 615.0,
            cx: 319.5,
            cy: 239.5,
            distortion: [0.0; 5],
        }
    }
}

impl Intrinsics {
    /// Check every field; the error names it.
    pub fn validate(&self) -> Result<(), String> {
        let fin = |v: f64| v.is_finite();
        let checks = [
            ("intrinsics.width", self.width > 0 && self.width <= 8192),
            ("intrinsics.height", self.height > 0 && self.height <= 8192),
            ("intrinsics.fx", fin(self.fx) && self.fx > 0.0),
            ("intrinsics.fy", fin(self.fy) && self.fy > 0.0),
            (
                "intrinsics.cx",
                fin(self.cx) && self.cx >= 0.0 && self.cx < self.width as f64,
            ),
            (
                "intrinsics.cy",
                fin(self.cy) && self.cy >= 0.0 && self.cy < self.height as f64,
            ),
            (
                "intrinsics.distortion",
                self.distortion.iter().all(|&v| fin(v) && v.abs() < 100.0),
            ),
        ];
        match checks.iter().find(|(_, ok)| !ok) {
            Some((f, _)) => Err(format!("{f} is out of range")),
            None => Ok(()),
        }
    }

    fn has_distortion(&self) -> bool {
        self.distortion.iter().any(|&v| v != 0.0)
    }

    /// Apply the distortion to a normalised point.
    pub fn distort(&self, p: Vector2<f64>) -> Vector2<f64> {
        if !self.has_distortion() {
            return p;
        }
        let [k1, k2, p1, p2, k3] = self.distortion;
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        Vector2::new(
            x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
        )
    }

    /// Project a camera-frame point to a pixel; `None` behind the camera.
    pub fn project(&self, p: &Point3<f64>) -> Option<Vector2<f64>> {
        if !(p.z > 1e-9) {
            return None;
        }
        let d = self.distort(Vector2::new(p.x / p.z, p.y / p.z));
        Some(Vector2::new(
            self.fx * d.x + self.cx,
            self.fy * d.y + self.cy,
        ))
    }

    /// The undistorted normalised point of a pixel (fixed-point iteration, as OpenCV's
    /// `undistortPoints`).
    pub fn normalise(&self, px: Vector2<f64>) -> Vector2<f64> {
        let d = Vector2::new((px.x - self.cx) / self.fx, (px.y - self.cy) / self.fy);
        if !self.has_distortion() {
            return d;
        }
        let [k1, k2, p1, p2, k3] = self.distortion;
        let mut p = d;
        for _ in 0..20 {
            let (x, y) = (p.x, p.y);
            let r2 = x * x + y * y;
            let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
            let dx = 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
            let dy = p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
            p = Vector2::new((d.x - dx) / radial, (d.y - dy) / radial);
        }
        p
    }

    /// Is the pixel inside the image (with a margin in px)?
    pub fn contains(&self, px: &Vector2<f64>, margin: f64) -> bool {
        px.x >= margin - 0.5
            && px.y >= margin - 0.5
            && px.x <= self.width as f64 - 0.5 - margin
            && px.y <= self.height as f64 - 0.5 - margin
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projection_and_undistortion_round_trip() {
        let cam = Intrinsics {
            distortion: [-0.12, 0.05, 0.001, -0.002, -0.01],
            ..Intrinsics::default()
        };
        for &(x, y) in &[(0.0, 0.0), (0.3, -0.2), (-0.45, 0.35), (0.5, 0.38)] {
            let px = cam.project(&Point3::new(x, y, 1.0)).unwrap();
            let back = cam.normalise(px);
            assert!((back - Vector2::new(x, y)).norm() < 1e-9, "{x} {y} {back}");
        }
        let plain = Intrinsics::default();
        let px = plain.project(&Point3::new(0.1, 0.2, 2.0)).unwrap();
        assert!((px - Vector2::new(319.5 + 30.75, 239.5 + 61.5)).norm() < 1e-12);
        assert!(plain.project(&Point3::new(0.0, 0.0, -1.0)).is_none());
        assert!(plain.project(&Point3::new(0.0, 0.0, f64::NAN)).is_none());
    }

    #[test]
    fn validation_names_the_field() {
        let bad = Intrinsics {
            fy: f64::NAN,
            ..Intrinsics::default()
        };
        assert_eq!(bad.validate().unwrap_err(), "intrinsics.fy is out of range");
        let bad = Intrinsics {
            cx: 700.0,
            ..Intrinsics::default()
        };
        assert!(bad.validate().unwrap_err().contains("intrinsics.cx"));
        Intrinsics::default().validate().unwrap();
    }
}
