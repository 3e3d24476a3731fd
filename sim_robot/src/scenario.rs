//! Scenario files (TOML): a cell (the task, planner, perception, camera, robot and workspace
//! the control PC runs with: `nodes::cell::CellConfig`) plus the simulated world — the
//! operator's hand, the simulated camera, the seed — and the time limits that judge a run.
//! A scenario holds its cell's tables itself or names a cell file (`cell = "…"`, relative to
//! the scenario). Format: `docs/scenarios.md`. The default suite lives in
//! `sim_robot/scenarios/`.

use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use nodes::cell::{CameraCalibration, CellConfig, RobotCell, read_config_text};
use perception::TrackerConfig;
use planner::bspline::Basis;
use planner::{PlannerConfig, TaskConfig};
use serde::{Deserialize, Serialize};

use crate::camera::CameraConfig;
use crate::imaging::VisionConfig;
use crate::operator::{Anchor, HandMotion, HandTrajectory, Tremor};
use crate::person::{PersonConfig, Recording};

/// The built-in default scenario of `hrc sim` (the paper's first snapshot).
pub const DEFAULT_SCENARIO: &str = include_str!("../scenarios/02_hand_above_ee.toml");

/// A scenario: a cell and a simulated world.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Short name (the file stem by convention).
    pub name: String,
    /// What it exercises.
    pub description: String,
    /// Seed of the camera noise (and of anything else random but the hand's own seed).
    pub seed: u64,
    /// Longest simulated time (s).
    pub max_duration_s: f64,
    /// After the hand has left, the passes must be done within this (s).
    pub completion_budget_s: f64,
    /// The cell the robot works in: what the control PC's processes are given.
    pub cell: CellConfig,
    /// The operator's hand.
    pub hand: HandMotion,
    /// Optional seeded tremor on top of the hand's motion.
    pub hand_tremor: Option<Tremor>,
    /// The simulated camera (its true pose, noise and the rendered camera's images).
    pub sim_camera: CameraConfig,
    /// The cameras besides `sim_camera` (cameras 1, 2, …; `[[extra_cameras]]`), each on its own
    /// clock with its own noise and line of sight; the noise model only (`source = "markers"`).
    /// The cell's `[perception] cameras` is what the tracker believes of them (the same count).
    pub extra_cameras: Vec<CameraConfig>,
    /// The simulated person around the hand.
    pub person: PersonConfig,
    /// The recorded person, placed (when `person.replay` names one).
    pub recording: Option<std::sync::Arc<Recording>>,
}

/// The file's layout: the world's keys and the cell's tables (or the cell file's name).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    name: String,
    #[serde(default)]
    description: String,
    #[serde(default)]
    seed: u64,
    max_duration_s: f64,
    completion_budget_s: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    cell: Option<PathBuf>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    task: Option<TaskConfig>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    planner: Option<PlannerConfig>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    perception: Option<TrackerConfig>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    camera: Option<CameraCalibration>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    cameras: Option<Vec<CameraCalibration>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    robot: Option<RobotCell>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    workspace: Option<panda::Workspace>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    operator: Option<body::infer::Operator>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    markers: Option<Vec<perception::MarkerMap>>,
    #[serde(default = "no_hand")]
    hand: HandMotion,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    hand_tremor: Option<Tremor>,
    #[serde(default)]
    sim_camera: CameraConfig,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    extra_cameras: Vec<CameraConfig>,
    #[serde(default)]
    person: PersonConfig,
}

fn no_hand() -> HandMotion {
    HandMotion::Absent {}
}

/// A camera to add to a scenario (`hrc sim --add-camera`, `hrc eval --add-camera`): what is
/// simulated (`[sim]`, a `[[extra_cameras]]` entry) and what the control PC knows of it
/// (`[model]`, a `[perception] cameras` entry: its calibrated pose and noise).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AddedCamera {
    /// The simulated camera.
    pub sim: CameraConfig,
    /// The tracker's model of it.
    pub model: perception::CameraModel,
}

impl AddedCamera {
    /// Read a camera file; errors name the file and the field.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let name = path.display().to_string();
        let text = nodes::cell::read_config_text(path).map_err(|e| ScenarioError::Io {
            path: name.clone(),
            reason: format!("{e:#}"),
        })?;
        toml::from_str(&text).map_err(|e| ScenarioError::Parse {
            path: name,
            reason: e.to_string(),
        })
    }
}

/// The scenario's name of camera `k`'s table (errors).
pub fn camera_field(k: usize) -> String {
    match k {
        0 => "sim_camera".into(),
        k => format!("extra_cameras[{}]", k - 1),
    }
}

/// The cell's tables a scenario may hold.
const CELL_TABLES: [&str; 9] = [
    "task",
    "planner",
    "perception",
    "camera",
    "cameras",
    "robot",
    "workspace",
    "operator",
    "markers",
];

impl Serialize for Scenario {
    /// Self-contained: the cell's tables inline.
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let c = self.cell.clone();
        ScenarioFile {
            name: self.name.clone(),
            description: self.description.clone(),
            seed: self.seed,
            max_duration_s: self.max_duration_s,
            completion_budget_s: self.completion_budget_s,
            cell: None,
            task: Some(c.task),
            planner: Some(c.planner),
            perception: Some(c.perception),
            camera: Some(c.camera),
            cameras: (!c.cameras.is_empty()).then_some(c.cameras),
            robot: Some(c.robot),
            workspace: Some(c.workspace),
            operator: Some(c.operator),
            markers: Some(c.markers),
            hand: self.hand.clone(),
            hand_tremor: self.hand_tremor,
            sim_camera: self.sim_camera,
            extra_cameras: self.extra_cameras.clone(),
            person: self.person.clone(),
        }
        .serialize(s)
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
    /// Parse and validate scenario text; `name` is used in errors, `base_dir` resolves a
    /// `cell = "…"` file.
    pub fn parse_in(text: &str, name: &str, base_dir: &Path) -> Result<Self, ScenarioError> {
        let invalid = |reason: String| ScenarioError::Invalid {
            path: name.to_string(),
            reason,
        };
        let f: ScenarioFile = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            path: name.to_string(),
            reason: e.to_string(),
        })?;
        let inline = [
            f.task.is_some(),
            f.planner.is_some(),
            f.perception.is_some(),
            f.camera.is_some(),
            f.cameras.is_some(),
            f.robot.is_some(),
            f.workspace.is_some(),
            f.operator.is_some(),
            f.markers.is_some(),
        ];
        let cell = match &f.cell {
            Some(file) => {
                if let Some(i) = inline.iter().position(|&b| b) {
                    return Err(invalid(format!(
                        "cell names the cell file {} and [{}] is given too: a scenario either \
                         names its cell or holds the cell's tables",
                        file.display(),
                        CELL_TABLES[i]
                    )));
                }
                CellConfig::load(Some(&base_dir.join(file)))
                    .map_err(|e| invalid(format!("cell: {e:#}")))?
            }
            None => CellConfig {
                task: f.task.ok_or_else(|| {
                    invalid(
                        "task: missing (a scenario holds the cell's [task] and the other cell \
                         tables, or names a cell file with `cell = \"…\"`)"
                            .into(),
                    )
                })?,
                planner: f.planner.unwrap_or_default(),
                perception: f.perception.unwrap_or_default(),
                camera: f.camera.unwrap_or_default(),
                cameras: f.cameras.unwrap_or_default(),
                robot: f.robot.unwrap_or_default(),
                workspace: f.workspace.unwrap_or_default(),
                operator: f.operator.unwrap_or_default(),
                markers: f
                    .markers
                    .unwrap_or_else(|| perception::MarkerMap::HAND_ONLY.to_vec()),
            },
        };
        let s = Self {
            name: f.name,
            description: f.description,
            seed: f.seed,
            max_duration_s: f.max_duration_s,
            completion_budget_s: f.completion_budget_s,
            cell,
            hand: f.hand,
            hand_tremor: f.hand_tremor,
            sim_camera: f.sim_camera,
            extra_cameras: f.extra_cameras,
            person: f.person,
            recording: None,
        };
        s.validate().map_err(invalid)?;
        let mut s = s;
        if let Some(file) = &s.person.replay {
            if !matches!(s.hand, HandMotion::Absent {}) || s.hand_tremor.is_some() {
                return Err(invalid(
                    "person.replay gives the hand (the recording's right wrist): a scenario \
                     with it has no [hand] and no [hand_tremor]"
                        .into(),
                ));
            }
            let station = *s.person.station_or(&s.cell.operator.station);
            let rec = Recording::load(&base_dir.join(file))
                .map_err(|e| invalid(format!("person.replay: {e}")))?
                .placed(&s.person, &station);
            s.recording = Some(std::sync::Arc::new(rec));
        }
        Ok(s)
    }

    /// Parse and validate scenario text whose cell is inline; `name` is used in errors.
    pub fn parse(text: &str, name: &str) -> Result<Self, ScenarioError> {
        Self::parse_in(text, name, Path::new("."))
    }

    /// Read and validate a scenario file.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let p = path.display().to_string();
        let text = read_config_text(path).map_err(|e| ScenarioError::Io {
            path: p.clone(),
            reason: format!("{e:#}"),
        })?;
        let dir = path.parent().unwrap_or(Path::new("."));
        let s = Self::parse_in(&text, &p, dir)?;
        // Build the hand once so that a bad replay file is refused at load time.
        s.hand_trajectory(dir)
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

    /// The simulated person at scenario time `t`: the recording's, or the scripted one's
    /// around the hand (right wrist) at `hand`; `None` when nobody is in the cell.
    pub fn person_at(&self, t: f64, hand: Option<Vector3<f64>>) -> Option<body::Skeleton> {
        match &self.recording {
            Some(r) => r.at(t),
            None => hand.map(|h| self.person.skeleton(&self.cell.operator.station, &h)),
        }
    }

    /// What the camera has in front of it at `t`: the cell's markers on the person (the hand's
    /// marker where `hand` is, the others on the person's body points; the hand's first) and,
    /// as occluders, the person's capsules and the robot's (with the cell's tool) at joints `q`
    /// when known.
    pub fn view_at(
        &self,
        t: f64,
        hand: Option<Vector3<f64>>,
        q: Option<&[f64; 7]>,
    ) -> crate::camera::View {
        let mut v = crate::camera::View::default();
        let person = self.person_at(t, hand);
        let wrist = body::Point::RightWrist;
        let markers = self.cell.markers.iter().filter(|m| m.point == wrist);
        for m in markers.chain(self.cell.markers.iter().filter(|m| m.point != wrist)) {
            let p = match (m.point, person.as_ref()) {
                (body::Point::RightWrist, _) if hand.is_some() => hand,
                (point, Some(s)) => Some(s.at(point)),
                (_, None) => None,
            };
            if let Some(p) = p {
                v.markers.push((m.id, p));
            }
        }
        if let Some(s) = &person {
            v.add_body(&s.body(0.0));
            // Each marker faces away from the trunk's axis (pelvis to neck).
            let (a, b) = (s.at(body::Point::Pelvis), s.at(body::Point::Neck));
            for &(id, p) in &v.markers {
                let (_, _, on_axis, _) = body::geometry::closest_segments(&a, &b, &p, &p);
                if let Some(n) = (p - on_axis).try_normalize(1e-6) {
                    v.normals.push((id, n));
                }
            }
        }
        if let Some(q) = q {
            let q = panda::kinematics::Joints::from_row_slice(q);
            v.add_arm(&self.cell.robot.arm().place(&q));
        }
        v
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
        self.cell.validate().map_err(|e| format!("{e:#}"))?;
        self.person.validate()?;
        if let Some(t) = &self.hand_tremor {
            t.validate()?;
        }
        self.sim_camera.validate()?;
        for (k, c) in self.extra_cameras.iter().enumerate() {
            c.validate()
                .map_err(|e| e.replacen("sim_camera", &format!("extra_cameras[{k}]"), 1))?;
        }
        if self.extra_cameras.len() != self.cell.perception.cameras.len() {
            return Err(format!(
                "extra_cameras: {} simulated, but the cell's [perception] cameras describes {} to \
                 the tracker (one entry per extra camera)",
                self.extra_cameras.len(),
                self.cell.perception.cameras.len()
            ));
        }
        for (k, c) in self.cameras().enumerate() {
            if c.source == crate::camera::CameraSource::Rendered && self.cell.markers.len() > 1 {
                return Err(format!(
                    "{}.source = \"rendered\" draws one tag, the hand's: [[markers]] has {}",
                    camera_field(k),
                    self.cell.markers.len()
                ));
            }
            self.vision_of(k)
                .expect("a camera of the scenario")
                .validate()
                .map_err(|e| format!("{}: {e}", camera_field(k)))?;
        }
        Ok(())
    }

    /// The rendered camera's settings: the cell camera's intrinsics and marker (a perfect
    /// calibration) and the simulated camera's images.
    pub fn vision(&self) -> VisionConfig {
        self.vision_of(0).expect("camera 0")
    }

    /// The scenario with camera `c` added after its others (checked as a whole again).
    pub fn add_camera(&mut self, c: &AddedCamera) -> Result<(), String> {
        self.extra_cameras.push(c.sim);
        self.cell.perception.cameras.push(c.model);
        self.cell.validate().map_err(|e| format!("{e:#}"))?;
        self.validate()
    }

    /// Every simulated camera: `sim_camera` (camera 0), then `extra_cameras`.
    pub fn cameras(&self) -> impl Iterator<Item = &CameraConfig> {
        std::iter::once(&self.sim_camera).chain(&self.extra_cameras)
    }

    /// Camera `k`'s rendering settings: the cell's calibration of camera k (intrinsics and
    /// marker: a perfect calibration) and the simulated camera's images.
    pub fn vision_of(&self, k: usize) -> Option<VisionConfig> {
        let sim = self.cameras().nth(k)?;
        let cal = self.cell.calibration(k)?;
        Some(VisionConfig {
            intrinsics: cal.intrinsics,
            detector: cal.detector.clone(),
            render: sim.render,
            tag: sim.tag,
        })
    }

    /// The hand's trajectory, placed on the task's nominal path; `base_dir` resolves replay files.
    pub fn hand_trajectory(&self, base_dir: &Path) -> Result<HandTrajectory, String> {
        if let Some(r) = &self.recording {
            return Ok(HandTrajectory::linear(r.wrist()));
        }
        let ctrl = self
            .cell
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
        self.cell.nominal_task_time_s()
    }
}

/// A scenario file (the built-in default scenario without one) and the folder its relative
/// paths resolve against.
pub fn load_scenario(path: Option<&Path>) -> anyhow::Result<(Scenario, PathBuf)> {
    match path {
        Some(p) => Ok((
            Scenario::load(p).map_err(anyhow::Error::msg)?,
            p.parent().map(Path::to_path_buf).unwrap_or_default(),
        )),
        None => Ok((
            Scenario::parse(DEFAULT_SCENARIO, "built-in hand-above-ee")
                .map_err(anyhow::Error::msg)?,
            PathBuf::from("."),
        )),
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
        assert_eq!(s.sim_camera, CameraConfig::default());
        assert_eq!(s.cell.planner, PlannerConfig::default());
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
                MINIMAL.replace("[hand]", "[sim_camera]\nfps = 0\n[hand]"),
                "sim_camera.fps",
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
