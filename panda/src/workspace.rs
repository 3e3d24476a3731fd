//! The cell's workspace box and the braking rule the whole system shares.
//!
//! * [`Workspace`]: the axis-aligned box in front of the robot the commanded flange stays in.
//!   One box per cell (`[workspace]` of the cell configuration): the planner's evasion keeps its
//!   offset inside it, the bridge clamps setpoints into it and brakes before its faces.
//! * [`stopping_speed`]: the speed from which a robot that reacts after `t_r` and then brakes
//!   at `a` stops within `d` — ISO/TS 15066's speed-and-separation rule, used by the planner's
//!   stopping rule and guards and by the bridge's separation monitor.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Lower corner of the default workspace box (m).
pub const WORKSPACE_MIN: [f64; 3] = [0.30, -0.36, 0.18];
/// Upper corner of the default workspace box (m).
pub const WORKSPACE_MAX: [f64; 3] = [0.60, 0.36, 0.50];

/// An axis-aligned box in the base frame (m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Workspace {
    /// Lower corner (m).
    pub min: [f64; 3],
    /// Upper corner (m).
    pub max: [f64; 3],
}

impl Default for Workspace {
    /// The region in front of the robot the flange (pointing down) may reach: the bridge's
    /// joint-aware limits keep the joints within their limits anywhere in it, and the bridge's
    /// adversarial test drives every corner of it.
    fn default() -> Self {
        Self {
            min: WORKSPACE_MIN,
            max: WORKSPACE_MAX,
        }
    }
}

impl Workspace {
    /// Check the box; the message names the field (`workspace.min`).
    pub fn validate(&self) -> Result<(), String> {
        let ok = (0..3).all(|i| {
            self.min[i].is_finite() && self.max[i].is_finite() && self.min[i] < self.max[i]
        });
        if ok {
            Ok(())
        } else {
            Err(format!(
                "workspace.min must be finite and below workspace.max on every axis, got {:?} and {:?}",
                self.min, self.max
            ))
        }
    }

    /// `p` clamped into the box.
    pub fn clamp(&self, p: &Vector3<f64>) -> Vector3<f64> {
        Vector3::from_fn(|i, _| p[i].clamp(self.min[i], self.max[i]))
    }

    /// How far from `x` along the unit `dir` before leaving the box shrunk by `margin` (0 when
    /// `x` is already outside it in that direction).
    pub fn room_along(&self, x: &Vector3<f64>, dir: &Vector3<f64>, margin: f64) -> f64 {
        let mut t = f64::INFINITY;
        for i in 0..3 {
            let (lo, hi) = (self.min[i] + margin, self.max[i] - margin);
            if dir[i] > 1e-12 {
                t = t.min((hi - x[i]) / dir[i]);
            } else if dir[i] < -1e-12 {
                t = t.min((lo - x[i]) / dir[i]);
            }
        }
        t.max(0.0)
    }
}

/// The speed from which a robot reacting after `t_r` and braking at `a` stops within `d`:
/// `sqrt((a t_r)² + 2 a d) − a t_r` (0 for `d ≤ 0`).
pub fn stopping_speed(d: f64, a: f64, t_r: f64) -> f64 {
    if d <= 0.0 {
        0.0
    } else {
        ((a * t_r).powi(2) + 2.0 * a * d).sqrt() - a * t_r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stopping_speed_is_the_ssm_formula() {
        let (a, t) = (2.0, 0.1);
        let v = stopping_speed(0.05, a, t);
        // Reacting for t then braking at a covers exactly d.
        assert!((v * t + v * v / (2.0 * a) - 0.05).abs() < 1e-12);
        assert_eq!(stopping_speed(-0.01, a, t), 0.0);
    }

    #[test]
    fn the_box_clamps_and_measures_room() {
        let w = Workspace::default();
        w.validate().unwrap();
        let p = w.clamp(&Vector3::new(1.0, 0.0, 0.0));
        assert_eq!(p, Vector3::new(0.60, 0.0, 0.18));
        let room = w.room_along(&Vector3::new(0.5, 0.0, 0.3), &Vector3::x(), 0.01);
        assert!((room - 0.09).abs() < 1e-12);
        let bad = Workspace {
            min: [0.0, 0.0, 1.0],
            ..w
        };
        assert!(bad.validate().unwrap_err().contains("workspace.min"));
    }
}
