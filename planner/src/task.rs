//! A task: the nominal path (control points given directly, or computed from via-points by
//! interpolation) and its timing (nominal pass duration, number of passes, time law). Passes
//! alternate direction: forward, back, forward, …

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::PlannerError;
use crate::bspline::Basis;
use crate::timing::TimeLaw;

/// The box every task point must lie in (base frame, m): the Panda's reach (0.855 m from the
/// shoulder, 0.333 m above the base) rounded out. A point outside it is a unit or sign error.
pub const TASK_WORKSPACE: [[f64; 3]; 2] = [[-0.9, -0.9, -0.4], [0.9, 0.9, 1.2]];

/// Successive task points closer than this coincide (m): a path must have length.
pub const MIN_POINT_SPACING_M: f64 = 1e-3;

/// The task the planner repeats.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskConfig {
    /// Control points `p_i` (m, robot base frame). Give this or `via_points`.
    #[serde(default)]
    pub control_points: Option<Vec<[f64; 3]>>,
    /// Points the path must pass through (m); control points are interpolated from them.
    #[serde(default)]
    pub via_points: Option<Vec<[f64; 3]>>,
    /// Nominal duration of one pass (s).
    pub pass_time_s: f64,
    /// Number of passes (alternating direction).
    #[serde(default = "one")]
    pub passes: u32,
    /// Time law of a pass.
    #[serde(default)]
    pub time_law: TimeLaw,
}

fn one() -> u32 {
    1
}

impl TaskConfig {
    /// The paper's Figure 6 task: a planar start–goal path of 7 control points at `z = 0.3 m`
    /// in front of the robot. The paper shows the path but prints no coordinates; these are
    /// ours, chosen to match its shape and size (an arc about 0.75 m long, 0.25 m in front of
    /// the base at its closest).
    pub fn figure6() -> Self {
        Self {
            control_points: Some(vec![
                [0.40, -0.30, 0.30],
                [0.50, -0.25, 0.30],
                [0.55, -0.12, 0.30],
                [0.55, 0.00, 0.30],
                [0.55, 0.12, 0.30],
                [0.50, 0.25, 0.30],
                [0.40, 0.30, 0.30],
            ]),
            via_points: None,
            pass_time_s: 5.0,
            passes: 1,
            time_law: TimeLaw::MinJerk,
        }
    }

    /// Check the fields; the error names the first wrong one.
    pub fn validate(&self) -> Result<(), PlannerError> {
        let bad = |field: &str, reason: String| PlannerError::Config {
            field: format!("task.{field}"),
            reason,
        };
        let pts = match (&self.control_points, &self.via_points) {
            (Some(p), None) => ("control_points", p),
            (None, Some(v)) => ("via_points", v),
            (Some(_), Some(_)) => {
                return Err(bad(
                    "control_points",
                    "give either control_points or via_points, not both".into(),
                ));
            }
            (None, None) => {
                return Err(bad(
                    "control_points",
                    "one of control_points or via_points is required".into(),
                ));
            }
        };
        if pts.1.len() < 4 {
            return Err(bad(
                pts.0,
                format!("needs at least 4 points, got {}", pts.1.len()),
            ));
        }
        if let Some(i) = pts.1.iter().position(|p| p.iter().any(|v| !v.is_finite())) {
            return Err(bad(&format!("{}[{i}]", pts.0), "must be finite".into()));
        }
        let [lo, hi] = TASK_WORKSPACE;
        if let Some(i) = pts
            .1
            .iter()
            .position(|p| (0..3).any(|k| !(lo[k]..=hi[k]).contains(&p[k])))
        {
            return Err(bad(
                &format!("{}[{i}]", pts.0),
                format!(
                    "{:?} lies outside the robot's workspace, x and y in [{}, {}] m, z in [{}, {}] m",
                    pts.1[i], lo[0], hi[0], lo[2], hi[2]
                ),
            ));
        }
        if let Some(i) = (1..pts.1.len()).find(|&i| {
            let d: f64 = (0..3)
                .map(|k| (pts.1[i][k] - pts.1[i - 1][k]).powi(2))
                .sum();
            d.sqrt() < MIN_POINT_SPACING_M
        }) {
            return Err(bad(
                &format!("{}[{i}]", pts.0),
                format!(
                    "{:?} coincides with the point before it (closer than {} m)",
                    pts.1[i], MIN_POINT_SPACING_M
                ),
            ));
        }
        if !(self.pass_time_s.is_finite() && self.pass_time_s > 0.0) {
            return Err(bad(
                "pass_time_s",
                format!("must be > 0, got {}", self.pass_time_s),
            ));
        }
        if self.passes == 0 {
            return Err(bad("passes", "must be >= 1".into()));
        }
        Ok(())
    }

    /// Nominal control points (interpolated from via-points if those were given).
    pub fn nominal_control_points(&self) -> Result<Vec<Vector3<f64>>, PlannerError> {
        self.validate()?;
        let to_v = |p: &Vec<[f64; 3]>| p.iter().map(|&[x, y, z]| Vector3::new(x, y, z)).collect();
        match (&self.control_points, &self.via_points) {
            (Some(p), _) => Ok(to_v(p)),
            (None, Some(v)) => {
                let via: Vec<Vector3<f64>> = to_v(v);
                Basis::clamped_uniform(via.len())?.interpolate(&via)
            }
            (None, None) => unreachable!("validated"),
        }
    }

    /// Where every pass of the task starts its first time: the curve at `s = 0` (the first
    /// control point of the clamped spline), the planner's first setpoint. The robot of a
    /// simulation rests here at the start.
    pub fn start_point(&self) -> Result<Vector3<f64>, PlannerError> {
        let nominal = self.nominal_control_points()?;
        Ok(Basis::clamped_uniform(nominal.len())?.eval(&nominal, 0.0).p)
    }
}
