//! The cell configuration: everything the control PC's processes run with, and nothing about a
//! simulated world. One TOML file per cell (`launch/cells/bench.toml` is the shipped one):
//!
//! | table | what | type |
//! |---|---|---|
//! | `[task]` | the path the robot repeats | [`planner::TaskConfig`] |
//! | `[planner]` | the planner's parameters | [`planner::PlannerConfig`] |
//! | `[perception]` | the tracker, and the camera's pose in the base frame (`extrinsics`) | [`perception::TrackerConfig`] |
//! | `[camera]` | the camera's calibration and its marker (the frame path) | [`CameraCalibration`] |
//! | `[[cameras]]` | cameras 1, 2, …'s calibration, in the order of `[perception] cameras` (each absent one is `[camera]`'s) | [`CameraCalibration`] |
//! | `[robot]` | the tool on the flange | [`RobotCell`] |
//! | `[workspace]` | the one box the commanded flange stays in (planner and bridge) | [`panda::Workspace`] |
//! | `[operator]` | where the person stands, and the body inferred around the hand's marker | [`body::infer::Operator`] |
//! | `[[markers]]` | which marker id is worn on which body point (`id`, `point`) | [`perception::MarkerMap`] |
//!
//! A scenario of the simulator is a cell plus a simulated world (`sim_robot::scenario`); the
//! processes of the control PC read only this. Every table but `[task]` has defaults; unknown
//! keys are refused and a value out of its domain is named (`planner.xi`, `workspace.min`).

use std::path::Path;

use anyhow::{Context, Result};
use perception::TrackerConfig;
use planner::{PlannerConfig, TaskConfig};
use serde::{Deserialize, Serialize};
use vision::{DetectorConfig, Intrinsics, TagDetector};

/// The built-in cell: the bench of the default suite (the paper's Figure 6 task, four passes of
/// 5 s, the shipped planner and tracker, the D435-class camera, no tool, the default box).
pub const DEFAULT_CELL: &str = include_str!("../../launch/cells/bench.toml");

/// Largest configuration file read (bytes): a cell, a scenario or a process's config is a few
/// kilobytes; anything larger is not one.
pub const MAX_CONFIG_BYTES: u64 = 4 << 20;

/// The cell.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CellConfig {
    /// The task.
    pub task: TaskConfig,
    /// Planner settings.
    #[serde(default)]
    pub planner: PlannerConfig,
    /// Perception settings (with the camera's calibrated pose).
    #[serde(default)]
    pub perception: TrackerConfig,
    /// The camera's intrinsics and marker.
    #[serde(default)]
    pub camera: CameraCalibration,
    /// `[[cameras]]`: the calibration of cameras 1, 2, … (intrinsics and marker), in the
    /// order of `[perception] cameras`; a camera without an entry has `[camera]`'s.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub cameras: Vec<CameraCalibration>,
    /// The robot's tool.
    #[serde(default)]
    pub robot: RobotCell,
    /// The workspace box.
    #[serde(default)]
    pub workspace: panda::Workspace,
    /// Where the operator stands and how their body is inferred around the hand's marker.
    #[serde(default)]
    pub operator: body::infer::Operator,
    /// `[[markers]]`: which marker id is worn on which body point (default: marker 0 on the
    /// right wrist, the paper's setup).
    #[serde(default = "hand_marker")]
    pub markers: Vec<perception::MarkerMap>,
}

fn hand_marker() -> Vec<perception::MarkerMap> {
    perception::MarkerMap::HAND_ONLY.to_vec()
}

/// `[camera]`: the camera's calibration (`docs/calibration.md`) and the marker it looks for.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraCalibration {
    /// Intrinsics (OpenCV convention).
    pub intrinsics: Intrinsics,
    /// The detector and the marker (family, id, size).
    pub detector: DetectorConfig,
}

impl CameraCalibration {
    /// Check every field; the message names it (`camera.…`).
    pub fn validate(&self) -> Result<(), String> {
        self.intrinsics
            .validate()
            .map_err(|e| format!("camera.{e}"))?;
        self.detector.validate().map_err(|e| format!("camera.{e}"))
    }

    /// The detector for this camera and marker.
    pub fn detector(&self) -> Result<TagDetector> {
        TagDetector::new(self.detector.clone(), self.intrinsics)
            .map_err(anyhow::Error::msg)
            .context("camera")
    }
}

/// The tool on the flange (`[robot] tool`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ToolKind {
    /// The Franka Hand ([`panda::arm::FRANKA_HAND`]: 0.107 m beyond the flange, 0.10 m radius).
    #[default]
    FrankaHand,
    /// Nothing on the flange.
    None,
    /// A tool of `tool_length_m` and `tool_radius_m`.
    Custom,
}

/// `[robot]`: what the cell's Panda carries on its flange. The tool is a capsule along the
/// flange's z axis in every whole-arm rule, the monitor, the metrics and the scene; the task's
/// point stays the flange.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct RobotCell {
    /// `"franka-hand"` (the default), `"none"` or `"custom"`.
    pub tool: ToolKind,
    /// A custom tool's length beyond the flange (m; only with `tool = "custom"`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tool_length_m: Option<f64>,
    /// A custom tool's radius (m; only with `tool = "custom"`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tool_radius_m: Option<f64>,
}

impl RobotCell {
    /// A custom tool.
    pub fn custom(length_m: f64, radius_m: f64) -> Self {
        Self {
            tool: ToolKind::Custom,
            tool_length_m: Some(length_m),
            tool_radius_m: Some(radius_m),
        }
    }

    /// The tool (a custom one without both numbers: an invalid one, refused by
    /// [`Self::validate`]).
    pub fn tool(&self) -> panda::arm::Tool {
        match self.tool {
            ToolKind::FrankaHand => panda::arm::FRANKA_HAND,
            ToolKind::None => panda::arm::Tool::default(),
            ToolKind::Custom => panda::arm::Tool {
                length_m: self.tool_length_m.unwrap_or(f64::NAN),
                radius_m: self.tool_radius_m.unwrap_or(f64::NAN),
            },
        }
    }

    /// The arm model with the tool.
    pub fn arm(&self) -> panda::arm::ArmModel {
        panda::arm::ArmModel::with(self.tool())
    }

    /// Check the tool; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        match self.tool {
            ToolKind::Custom => {
                for (k, v) in [
                    ("tool_length_m", self.tool_length_m),
                    ("tool_radius_m", self.tool_radius_m),
                ] {
                    if v.is_none() {
                        return Err(format!("robot.{k} is required with tool = \"custom\""));
                    }
                }
            }
            _ => {
                for (k, v) in [
                    ("tool_length_m", self.tool_length_m),
                    ("tool_radius_m", self.tool_radius_m),
                ] {
                    if v.is_some() {
                        return Err(format!(
                            "robot.{k} is only for tool = \"custom\" (the tool is {:?})",
                            self.tool
                        ));
                    }
                }
            }
        }
        self.arm().validate()
    }
}

/// Read a configuration file of at most [`MAX_CONFIG_BYTES`], refusing what is not a regular
/// file (a device or a pipe would be read without end).
pub fn read_config_text(path: &Path) -> Result<String> {
    read_text(path, MAX_CONFIG_BYTES, "a configuration is a TOML file")
}

/// The largest data file (a recorded trajectory, a frame list) read whole (bytes).
pub const MAX_DATA_BYTES: u64 = 256 << 20;

/// Read a regular file of at most `max` bytes as UTF-8; `what` says what the file should be.
/// The size is taken from the opened file and the read itself is bounded, so a file that grows
/// (or a device put in its place) is never read without end.
pub fn read_text(path: &Path, max: u64, what: &str) -> Result<String> {
    let bytes = read_bounded(path, max, what)?;
    String::from_utf8(bytes).with_context(|| format!("{} is not UTF-8 text", path.display()))
}

/// [`read_text`]'s bytes.
pub fn read_bounded(path: &Path, max: u64, what: &str) -> Result<Vec<u8>> {
    use std::io::Read;
    let f = std::fs::File::open(path).with_context(|| format!("reading {}", path.display()))?;
    let meta = f
        .metadata()
        .with_context(|| format!("reading {}", path.display()))?;
    anyhow::ensure!(
        meta.is_file(),
        "{} is not a regular file: {what}",
        path.display()
    );
    let too_big = |n: u64| {
        anyhow::anyhow!(
            "{} is {n} bytes: larger than any such file ({max} bytes at most)",
            path.display()
        )
    };
    if meta.len() > max {
        return Err(too_big(meta.len()));
    }
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    f.take(max + 1)
        .read_to_end(&mut bytes)
        .with_context(|| format!("reading {}", path.display()))?;
    if bytes.len() as u64 > max {
        return Err(too_big(bytes.len() as u64));
    }
    Ok(bytes)
}

impl CellConfig {
    /// Parse and validate cell text; `name` is used in errors.
    pub fn parse(text: &str, name: &str) -> Result<Self> {
        let c: Self = toml::from_str(text).with_context(|| format!("cell {name} is malformed"))?;
        c.validate().with_context(|| format!("cell {name}"))?;
        Ok(c)
    }

    /// Read and validate a cell file (the built-in cell without one).
    pub fn load(path: Option<&Path>) -> Result<Self> {
        match path {
            Some(p) => Self::parse(&read_config_text(p)?, &p.display().to_string()),
            None => Self::parse(DEFAULT_CELL, "built-in bench"),
        }
    }

    /// Check the fields that serde cannot; the message names the field.
    pub fn validate(&self) -> Result<()> {
        self.task.validate().map_err(|e| anyhow::anyhow!("{e}"))?;
        self.planner.validate().map_err(|e| {
            anyhow::anyhow!("{}", e.to_string().replace("field `", "field `planner."))
        })?;
        self.perception.validate().map_err(|e| {
            anyhow::anyhow!("{}", e.to_string().replace("field `", "field `perception."))
        })?;
        self.camera.validate().map_err(anyhow::Error::msg)?;
        for (k, c) in self.cameras.iter().enumerate() {
            c.validate().map_err(|e| {
                anyhow::anyhow!("{}", e.replacen("camera.", &format!("cameras[{k}]."), 1))
            })?;
            if c.detector.tag_id != self.camera.detector.tag_id
                || c.detector.family != self.camera.detector.family
            {
                anyhow::bail!(
                    "cameras[{k}].detector: camera {} looks for tag {} of {}, camera 0 for tag {} \
                     of {}: every camera looks for the same marker",
                    k + 1,
                    c.detector.tag_id,
                    c.detector.family,
                    self.camera.detector.tag_id,
                    self.camera.detector.family
                );
            }
        }
        if self.cameras.len() > self.perception.cameras.len() {
            anyhow::bail!(
                "cameras: {} calibrated, but [perception] cameras places {} besides camera 0",
                self.cameras.len(),
                self.perception.cameras.len()
            );
        }
        self.robot.validate().map_err(anyhow::Error::msg)?;
        self.operator.validate().map_err(anyhow::Error::msg)?;
        perception::person::validate_markers(&self.markers).map_err(|e| {
            anyhow::anyhow!("{}", e.to_string().replace("field `markers", "`markers"))
        })?;
        self.workspace.validate().map_err(anyhow::Error::msg)?;
        Ok(())
    }

    /// The cell's tracker: its `[perception]` settings, inferring the person's body from the
    /// `[operator]` station (unless `infer_body = false`). The perception process and the
    /// lockstep simulation both build it here.
    pub fn tracker(&self) -> Result<perception::PersonTracker> {
        Ok(perception::PersonTracker::new(
            self.perception.clone(),
            &self.markers,
            self.operator.infer_body.then_some(self.operator),
        )?)
    }

    /// How many cameras the cell has (camera 0 and `[perception] cameras`).
    pub fn camera_count(&self) -> usize {
        1 + self.perception.cameras.len()
    }

    /// Camera `k`'s calibration: `[camera]` for camera 0, `[[cameras]]`' entry k − 1 for the
    /// others (`[camera]`'s without one); `None` beyond [`Self::camera_count`].
    pub fn calibration(&self, k: usize) -> Option<&CameraCalibration> {
        match k {
            0 => Some(&self.camera),
            k if k < self.camera_count() => Some(self.cameras.get(k - 1).unwrap_or(&self.camera)),
            _ => None,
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

    #[test]
    fn the_built_in_cell_is_the_default_suites_bench() {
        let c = CellConfig::load(None).unwrap();
        assert_eq!(
            c.task,
            TaskConfig {
                passes: 4,
                ..TaskConfig::figure6()
            }
        );
        assert_eq!(c.planner, PlannerConfig::default());
        assert_eq!(c.perception, TrackerConfig::default());
        assert_eq!(c.robot, RobotCell::default());
        assert_eq!(c.workspace, panda::Workspace::default());
    }

    #[test]
    fn a_cell_refuses_a_simulated_person_and_names_bad_fields() {
        let base = DEFAULT_CELL;
        for (text, field) in [
            (format!("{base}\n[hand]\nmotion = \"absent\"\n"), "hand"),
            (
                base.replace("min = [0.30, -0.36, 0.18]", "min = [0.70, -0.36, 0.18]"),
                "workspace.min",
            ),
            (
                base.replace("pass_time_s = 5.0", "pass_time_s = -5.0"),
                "pass_time_s",
            ),
            (
                format!(
                    "{base}\n[robot]\ntool = \"custom\"\ntool_length_m = 0.9\ntool_radius_m = 0.05\n"
                ),
                "robot.tool_length_m",
            ),
            (format!("{base}\n[planner]\nxi = 2\n"), "planner.xi"),
        ] {
            let e = format!("{:#}", CellConfig::parse(&text, "t").unwrap_err());
            assert!(e.contains(field), "`{e}` does not name {field}");
        }
    }

    #[test]
    fn each_camera_has_its_calibration_and_a_surplus_or_another_marker_is_refused() {
        // The wire's camera topics cover every camera the tracker fuses.
        assert_eq!(msgs::topics::MAX_CAMERAS, perception::tracker::MAX_CAMERAS);
        let one = CellConfig::load(None).unwrap();
        assert_eq!(one.camera_count(), 1);
        assert!(one.calibration(1).is_none());
        let mut two = one.clone();
        let cam1 = perception::CameraModel {
            extrinsics: perception::Extrinsics {
                translation_m: [0.5, 0.0, 2.0],
                rpy_rad: [std::f64::consts::PI, 0.0, 0.0],
            },
            measurement_sigma_m: [0.003, 0.003, 0.006],
        };
        two.perception.cameras = vec![cam1; 2];
        two.validate().unwrap();
        // Without [[cameras]], cameras 1 and 2 are calibrated as camera 0.
        assert_eq!(two.camera_count(), 3);
        assert_eq!(two.calibration(2), Some(&two.camera));
        let mut wide = two.camera.clone();
        wide.intrinsics.fx = 457.0;
        wide.intrinsics.fy = 457.0;
        two.cameras = vec![wide.clone()];
        two.validate().unwrap();
        assert_eq!(two.calibration(1), Some(&wide));
        assert_eq!(two.calibration(2), Some(&two.camera));
        assert!(two.calibration(3).is_none());
        // Round trip through the cell file the run folder keeps.
        let back = CellConfig::parse(&toml::to_string(&two).unwrap(), "t").unwrap();
        assert_eq!(back, two);
        let mut bad = two.clone();
        bad.cameras = vec![wide.clone(); 3];
        let e = format!("{:#}", bad.validate().unwrap_err());
        assert!(e.contains("cameras: 3 calibrated"), "{e}");
        let mut bad = two.clone();
        bad.cameras[0].detector.tag_id = 5;
        let e = format!("{:#}", bad.validate().unwrap_err());
        assert!(
            e.contains("cameras[0].detector") && e.contains("same marker"),
            "{e}"
        );
        let mut bad = two;
        bad.cameras[0].intrinsics.fx = -1.0;
        let e = format!("{:#}", bad.validate().unwrap_err());
        assert!(e.contains("cameras[0].intrinsics"), "{e}");
    }

    #[test]
    fn a_config_read_is_bounded_and_regular() {
        let e = format!(
            "{:#}",
            read_config_text(Path::new("/dev/zero")).unwrap_err()
        );
        assert!(e.contains("not a regular file"), "{e}");
    }
}
