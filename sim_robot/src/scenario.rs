//! Scenario files (TOML): the task, the operator's hand, the camera, and the planner and
//! perception settings, plus the time limits that judge a run. Format: `docs/scenarios.md`.
//! The default suite lives in `sim_robot/scenarios/`.

use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use perception::TrackerConfig;
use planner::bspline::Basis;
use planner::{PlannerConfig, TaskConfig};
use serde::{Deserialize, Serialize};

use crate::camera::CameraConfig;
use crate::imaging::VisionConfig;
use crate::operator::{Anchor, HandMotion, HandTrajectory, Tremor};

/// A scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name (the file stem by convention).
    pub name: String,
    /// What it exercises.
    #[serde(default)]
    pub description: String,
    /// Seed of the camera noise (and of anything else random but the hand's own seed).
    #[serde(default)]
    pub seed: u64,
    /// Longest simulated time (s).
    pub max_duration_s: f64,
    /// After the hand has left, the passes must be done within this (s).
    pub completion_budget_s: f64,
    /// The task.
    pub task: TaskConfig,
    /// The operator's hand.
    pub hand: HandMotion,
    /// Optional seeded tremor on top of the hand's motion.
    #[serde(default)]
    pub hand_tremor: Option<Tremor>,
    /// The camera.
    #[serde(default)]
    pub camera: CameraConfig,
    /// Planner settings.
    #[serde(default)]
    pub planner: PlannerConfig,
    /// Perception settings.
    #[serde(default)]
    pub perception: TrackerConfig,
    /// The rendered camera (used when `camera.source = "rendered"`).
    #[serde(default)]
    pub vision: VisionConfig,
    /// The robot of the cell: its tool, for the whole-arm distance of the planner, the bridge
    /// and the metrics.
    #[serde(default)]
    pub robot: RobotCell,
}

/// `[robot]`: what the cell's Panda carries on its flange.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotCell {
    /// Tool length beyond the flange along its z axis (m; 0: no tool).
    pub tool_length_m: f64,
    /// Tool radius (m).
    pub tool_radius_m: f64,
}

impl Default for RobotCell {
    fn default() -> Self {
        let t = panda::arm::Tool::default();
        Self {
            tool_length_m: t.length_m,
            tool_radius_m: t.radius_m,
        }
    }
}

impl RobotCell {
    /// The tool.
    pub fn tool(&self) -> panda::arm::Tool {
        panda::arm::Tool {
            length_m: self.tool_length_m,
            radius_m: self.tool_radius_m,
        }
    }

    /// The arm model with the tool.
    pub fn arm(&self) -> panda::arm::ArmModel {
        panda::arm::ArmModel::with(self.tool())
    }
}

/// A scenario that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("cannot read scenario {path}: {reason}")]
    Io {
        /// File.
        path: String,
        /// Why.
        reason: String,
    },
    /// TOML syntax, an unknown field, or a wrong type (the message names the field).
    #[error("scenario {path} is malformed: {reason}")]
    Parse {
        /// File.
        path: String,
        /// The parser's message, with the field and line.
        reason: String,
    },
    /// A field is out of its domain.
    #[error("scenario {path}: {reason}")]
    Invalid {
        /// File.
        path: String,
        /// Names the field.
        reason: String,
    },
}

impl Scenario {
    /// Parse and validate scenario text; `name` is used in errors.
    pub fn parse(text: &str, name: &str) -> Result<Self, ScenarioError> {
        let s: Self = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            path: name.to_string(),
            reason: e.to_string(),
        })?;
        s.validate().map_err(|reason| ScenarioError::Invalid {
            path: name.to_string(),
            reason,
        })?;
        Ok(s)
    }

    /// Read and validate a scenario file.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError::Io {
            path: p.clone(),
            reason: e.to_string(),
        })?;
        let s = Self::parse(&text, &p)?;
        // Build the hand once so that a bad replay file is refused at load time.
        s.hand_trajectory(path.parent().unwrap_or(Path::new(".")))
            .map_err(|reason| ScenarioError::Invalid { path: p, reason })?;
        Ok(s)
    }

    /// Every `*.toml` in a folder, sorted by file name.
    pub fn load_suite(dir: &Path) -> Result<Vec<(PathBuf, Self)>, ScenarioError> {
        let entries = std::fs::read_dir(dir).map_err(|e| ScenarioError::Io {
            path: dir.display().to_string(),
            reason: e.to_string(),
        })?;
        let mut files: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "toml"))
            .collect();
        files.sort();
        files
            .into_iter()
            .map(|f| Self::load(&f).map(|s| (f, s)))
            .collect()
    }

    /// Check the fields that serde cannot; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        let pos = |v: f64| v.is_finite() && v > 0.0;
        if !pos(self.max_duration_s) {
            return Err(format!(
                "max_duration_s must be > 0, got {}",
                self.max_duration_s
            ));
        }
        if !(self.completion_budget_s.is_finite() && self.completion_budget_s >= 0.0) {
            return Err(format!(
                "completion_budget_s must be >= 0, got {}",
                self.completion_budget_s
            ));
        }
        self.task.validate().map_err(|e| e.to_string())?;
        if let Some(t) = &self.hand_tremor {
            t.validate()?;
        }
        self.planner
            .validate()
            .map_err(|e| e.to_string().replace("field `", "field `planner."))?;
        self.perception
            .validate()
            .map_err(|e| e.to_string().replace("field `", "field `perception."))?;
        self.camera.validate()?;
        self.vision.validate()?;
        self.robot.arm().validate()?;
        Ok(())
    }

    /// The hand's trajectory, placed on the task's nominal path; `base_dir` resolves replay files.
    pub fn hand_trajectory(&self, base_dir: &Path) -> Result<HandTrajectory, String> {
        let ctrl = self
            .task
            .nominal_control_points()
            .map_err(|e| e.to_string())?;
        let basis = Basis::clamped_uniform(ctrl.len()).map_err(|e| e.to_string())?;
        let s = self.hand.anchor_s().unwrap_or(0.5).clamp(0.0, 1.0);
        let cp = basis.eval(&ctrl, s);
        let tangent = if cp.dp.norm() > 1e-9 {
            cp.dp.normalize()
        } else {
            Vector3::x()
        };
        let anchor = Anchor {
            point: cp.p,
            tangent,
        };
        let h = self
            .hand
            .build(&anchor, base_dir)
            .map_err(|e| e.to_string())?;
        match &self.hand_tremor {
            Some(t) => h.with_tremor(t).map_err(|e| e.to_string()),
            None => Ok(h),
        }
    }

    /// Nominal task time: passes × pass time (s).
    pub fn nominal_task_time_s(&self) -> f64 {
        self.task.passes as f64 * self.task.pass_time_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MINIMAL: &str = r#"
name = "t"
max_duration_s = 20
completion_budget_s = 5
[task]
control_points = [[0.4, -0.3, 0.3], [0.5, -0.1, 0.3], [0.5, 0.1, 0.3], [0.4, 0.3, 0.3]]
pass_time_s = 4
[hand]
motion = "rest-on-path"
at_s = 0.5
arrive_s = 2
hold_s = 3
"#;

    #[test]
    fn minimal_scenario_parses_with_defaults() {
        let s = Scenario::parse(MINIMAL, "t").unwrap();
        assert_eq!(s.camera, CameraConfig::default());
        assert_eq!(s.planner, PlannerConfig::default());
        let h = s.hand_trajectory(Path::new(".")).unwrap();
        let mid = h.at(3.0).unwrap();
        // A cubic Bézier at s = 0.5: (p0 + 3 p1 + 3 p2 + p3) / 8.
        assert!(
            (mid - Vector3::new(0.475, 0.0, 0.3)).norm() < 1e-12,
            "{mid:?}"
        );
    }

    #[test]
    fn the_tremor_moves_the_hand_within_its_amplitude() {
        let still = Scenario::parse(MINIMAL, "t").unwrap();
        let shaky = Scenario::parse(
            &format!("{MINIMAL}[hand_tremor]\namplitude_m = 0.01\nseed = 3\n"),
            "t",
        )
        .unwrap();
        let dir = Path::new(".");
        let (a, b) = (
            still.hand_trajectory(dir).unwrap(),
            shaky.hand_trajectory(dir).unwrap(),
        );
        // While the hand rests (arrived at 2 s, leaves at 5 s).
        let offsets: Vec<f64> = (0..300)
            .map(|k| 2.2 + 0.01 * k as f64)
            .map(|t| (b.at(t).unwrap() - a.at(t).unwrap()).amax())
            .collect();
        assert!(offsets.iter().all(|d| *d <= 0.01 + 1e-12), "{offsets:?}");
        assert!(
            offsets.iter().any(|d| *d > 0.003),
            "the tremor moves the hand"
        );
    }

    #[test]
    fn malformed_scenarios_name_the_field() {
        for (edit, field) in [
            (
                MINIMAL.replace("max_duration_s = 20", "max_duration_s = -1"),
                "max_duration_s",
            ),
            (
                MINIMAL.replace("hold_s = 3", "hold_s = 3\nholdd = 1"),
                "holdd",
            ),
            (MINIMAL.replace("at_s = 0.5", "at_s = 1.5"), "hand.at_s"),
            (
                MINIMAL.replace("motion = \"rest-on-path\"", "motion = \"dance\""),
                "dance",
            ),
            (
                MINIMAL.replace("[hand]", "[camera]\nfps = 0\n[hand]"),
                "camera.fps",
            ),
            (
                MINIMAL.replace("[hand]", "[planner]\nxi = 3\n[hand]"),
                "planner.xi",
            ),
            (
                MINIMAL.replace("[hand]", "[perception]\ncoast_s = -1\n[hand]"),
                "perception.coast_s",
            ),
            (
                MINIMAL.replace("pass_time_s = 4", "pass_time_s = \"four\""),
                "pass_time_s",
            ),
            (
                MINIMAL.replace("[hand]", "[robot]\ntool_length_m = 0.9\n[hand]"),
                "robot.tool_length_m",
            ),
            (
                MINIMAL.replace("[hand]", "[robot]\ntool_radius_m = 0\n[hand]"),
                "robot.tool_radius_m",
            ),
            (
                MINIMAL.replace("[hand]", "[robot]\ngripper = 1\n[hand]"),
                "gripper",
            ),
        ] {
            let e = Scenario::parse(&edit, "t").and_then(|s| {
                s.hand_trajectory(Path::new("."))
                    .map_err(|reason| ScenarioError::Invalid {
                        path: "t".into(),
                        reason,
                    })?;
                Ok(s)
            });
            let msg = e.expect_err(field).to_string();
            assert!(msg.contains(field), "`{msg}` does not name {field}");
        }
    }
}
