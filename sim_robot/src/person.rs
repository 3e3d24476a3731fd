//! The simulated person (`docs/design.md` §11). Either a whole body around the scripted hand —
//! the hand's path is the right wrist's (where the marker is); the shoulder stands at the
//! station, the trunk leans when the wrist is beyond the arm's reach, the elbow is placed by
//! two-link inverse kinematics with the person's arm lengths, turned out by a swivel angle; the
//! left arm hangs at the side — or a recorded person (`replay`: a CSV of body points from motion
//! capture, `sim_robot/mocap/convert.py`) placed as a worker standing at the station, whose right
//! wrist is the hand. A scenario's `[person]` table sets the station (the cell's `[operator]`
//! station by default: the person stands where the cell expects them).

use std::path::{Path, PathBuf};

use body::{Anthropometry, POINTS, Point, Skeleton, Station};
use nalgebra::{Rotation3, Vector3};
use serde::{Deserialize, Serialize};

/// `[person]`: the simulated person around the scenario's hand, or a recorded one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PersonConfig {
    /// Where the person stands (none: the cell's `[operator]` station).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub station: Option<Station>,
    /// Their arm (a median adult's by default).
    pub arm: Anthropometry,
    /// The elbow's angle out of the vertical plane through shoulder and wrist (degrees).
    pub elbow_swivel_deg: f64,
    /// A recorded person: a CSV of body points (relative to the scenario's folder); the
    /// scenario then has no `[hand]`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub replay: Option<PathBuf>,
    /// When the recording starts (scenario time, s).
    pub start_s: f64,
    /// Playback speed (1: real time).
    pub speed: f64,
    /// Placement beyond the station: forward (towards where the person faces), right, up (m).
    pub offset_m: [f64; 3],
    /// Turned this much beyond facing the station's direction (degrees, about z).
    pub turn_deg: f64,
    /// Left and right swapped (the recording's left hand becomes the tracked one).
    pub mirror: bool,
}

impl Default for PersonConfig {
    fn default() -> Self {
        Self {
            station: None,
            arm: Anthropometry::P50,
            elbow_swivel_deg: 30.0,
            replay: None,
            start_s: 1.0,
            speed: 1.0,
            offset_m: [0.0; 3],
            turn_deg: 0.0,
            mirror: false,
        }
    }
}

impl PersonConfig {
    /// Check the numbers; the message names the field (`person.…`).
    pub fn validate(&self) -> Result<(), String> {
        if let Some(s) = &self.station {
            s.validate("person.station").map_err(|e| e.0)?;
        }
        self.arm.validate("person.arm").map_err(|e| e.0)?;
        if !(self.elbow_swivel_deg.is_finite() && self.elbow_swivel_deg.abs() <= 180.0) {
            return Err(format!(
                "person.elbow_swivel_deg must be within ±180°, got {}",
                self.elbow_swivel_deg
            ));
        }
        if !(self.start_s.is_finite() && (0.0..=3600.0).contains(&self.start_s)) {
            return Err(format!(
                "person.start_s must be within [0, 3600] s, got {}",
                self.start_s
            ));
        }
        if !(self.speed.is_finite() && (0.1..=10.0).contains(&self.speed)) {
            return Err(format!(
                "person.speed must be within [0.1, 10], got {}",
                self.speed
            ));
        }
        for (i, v) in self.offset_m.iter().enumerate() {
            if !(v.is_finite() && v.abs() <= 2.0) {
                return Err(format!("person.offset_m[{i}] must be within ±2 m, got {v}"));
            }
        }
        if !(self.turn_deg.is_finite() && self.turn_deg.abs() <= 360.0) {
            return Err(format!(
                "person.turn_deg must be within ±360°, got {}",
                self.turn_deg
            ));
        }
        Ok(())
    }

    /// The station the person stands at: theirs, or the cell's.
    pub fn station_or<'a>(&'a self, cell_station: &'a Station) -> &'a Station {
        self.station.as_ref().unwrap_or(cell_station)
    }

    /// The person's skeleton for the right wrist at `wrist`, standing at their station (or at
    /// `cell_station`).
    pub fn skeleton(&self, cell_station: &Station, wrist: &Vector3<f64>) -> Skeleton {
        self.station_or(cell_station)
            .reach(&self.arm, wrist, self.elbow_swivel_deg)
    }
}

/// A recorded person placed in the cell: body points over scenario time.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    times: Vec<f64>,
    frames: Vec<[Vector3<f64>; POINTS]>,
}

/// Hands of a recorded person: the distance from the wrist to the fingertips (m).
const RECORDED_HAND_M: f64 = 0.08;

impl Recording {
    /// Parse a person CSV (`t` and a column triple per body point, any order; `name` in
    /// errors, which name the line and column).
    pub fn parse(text: &str, name: &str) -> Result<Self, String> {
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty());
        let (_, header) = lines
            .next()
            .ok_or_else(|| format!("{name}: empty (a header `t,pelvis_x,…` is expected)"))?;
        let cols: Vec<&str> = header.split(',').map(str::trim).collect();
        let find = |c: &str| {
            cols.iter()
                .position(|h| *h == c)
                .ok_or_else(|| format!("{name}: line 1: no column {c}"))
        };
        let t_col = find("t")?;
        let mut at = [[0usize; 3]; POINTS];
        for (i, p) in Point::ALL.iter().enumerate() {
            for (k, axis) in ["x", "y", "z"].iter().enumerate() {
                at[i][k] = find(&format!("{}_{axis}", p.name()))?;
            }
        }
        let (mut times, mut frames) = (Vec::new(), Vec::new());
        for (n, line) in lines {
            let v: Vec<&str> = line.split(',').map(str::trim).collect();
            let num = |c: usize| -> Result<f64, String> {
                let s = v.get(c).ok_or_else(|| {
                    format!(
                        "{name}: line {}: {} columns, the header has {}",
                        n + 1,
                        v.len(),
                        cols.len()
                    )
                })?;
                s.parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite() && x.abs() < 1e6)
                    .ok_or_else(|| {
                        format!(
                            "{name}: line {}: column {}: {s:?} is not a finite number",
                            n + 1,
                            cols[c]
                        )
                    })
            };
            let t = num(t_col)?;
            if let Some(&last) = times.last()
                && t <= last
            {
                return Err(format!("{name}: line {}: t = {t} does not increase", n + 1));
            }
            let mut f = [Vector3::zeros(); POINTS];
            for (i, c) in at.iter().enumerate() {
                f[i] = Vector3::new(num(c[0])?, num(c[1])?, num(c[2])?);
            }
            times.push(t);
            frames.push(f);
        }
        if frames.len() < 2 {
            return Err(format!("{name}: fewer than two frames"));
        }
        Ok(Self { times, frames })
    }

    /// Read and parse a person CSV.
    pub fn load(path: &Path) -> Result<Self, String> {
        let text = nodes::cell::read_config_text(path).map_err(|e| format!("{e:#}"))?;
        Self::parse(&text, &path.display().to_string())
    }

    /// The recording placed by `cfg` at `station` (the recording's mean pelvis on the
    /// station's, facing its direction, then moved by `offset_m`), on scenario time.
    pub fn placed(mut self, cfg: &PersonConfig, station: &Station) -> Self {
        let n = self.frames.len() as f64;
        let mean = |p: Point| {
            self.frames
                .iter()
                .map(|f| f[p as usize])
                .sum::<Vector3<f64>>()
                / n
        };
        let pelvis = mean(Point::Pelvis);
        let across = mean(Point::RightShoulder) - mean(Point::LeftShoulder);
        let right = Vector3::new(across.x, across.y, 0.0);
        let right = if right.norm() > 1e-6 {
            right.normalize()
        } else {
            Vector3::y()
        };
        if cfg.mirror {
            // Reflect across the person's own sagittal plane and swap the sides' labels.
            for f in &mut self.frames {
                for p in f.iter_mut() {
                    *p -= right * (2.0 * (*p - pelvis).dot(&right));
                }
                for (a, b) in [
                    (Point::RightShoulder, Point::LeftShoulder),
                    (Point::RightElbow, Point::LeftElbow),
                    (Point::RightWrist, Point::LeftWrist),
                ] {
                    f.swap(a as usize, b as usize);
                }
            }
        }
        let facing = Vector3::z().cross(&right);
        let turn = (station.facing_deg + cfg.turn_deg).to_radians() - facing.y.atan2(facing.x);
        let r = Rotation3::from_axis_angle(&Vector3::z_axis(), turn);
        let [ox, oy, oz] = cfg.offset_m;
        let target = Vector3::new(
            station.pelvis_xy[0],
            station.pelvis_xy[1],
            station.pelvis_height_m,
        ) + station.forward() * ox
            + station.right() * oy
            + Vector3::z() * oz;
        for f in &mut self.frames {
            for p in f.iter_mut() {
                *p = r * (*p - pelvis) + target;
            }
        }
        let t0 = self.times[0];
        for t in &mut self.times {
            *t = cfg.start_s + (*t - t0) / cfg.speed;
        }
        self
    }

    /// The skeleton at scenario time `t` (linear between frames), `None` outside the
    /// recording.
    pub fn at(&self, t: f64) -> Option<Skeleton> {
        let (first, last) = (self.times[0], *self.times.last()?);
        if !(first..=last).contains(&t) {
            return None;
        }
        let k = self
            .times
            .partition_point(|&x| x <= t)
            .clamp(1, self.times.len() - 1);
        let (t0, t1) = (self.times[k - 1], self.times[k]);
        let w = ((t - t0) / (t1 - t0)).clamp(0.0, 1.0);
        let (a, b) = (&self.frames[k - 1], &self.frames[k]);
        let mut points = [Vector3::zeros(); POINTS];
        for i in 0..POINTS {
            points[i] = a[i].lerp(&b[i], w);
        }
        Some(Skeleton {
            points,
            hand_m: RECORDED_HAND_M,
        })
    }

    /// The right wrist over time: the hand's marker.
    pub fn wrist(&self) -> Vec<(f64, Vector3<f64>)> {
        self.times
            .iter()
            .zip(&self.frames)
            .map(|(t, f)| (*t, f[Point::RightWrist as usize]))
            .collect()
    }
}

/// The body points of a skeleton as the ground truth carries them.
pub fn points_msg(s: &Skeleton) -> [[f64; 3]; msgs::BODY_POINTS] {
    s.points.map(Into::into)
}

/// A skeleton from the ground truth's body points (`None` when it holds none).
pub fn skeleton_from_msg(m: &msgs::GroundTruth) -> Option<Skeleton> {
    (m.body_present != 0).then(|| Skeleton {
        points: m.body.map(Vector3::from),
        hand_m: m.hand_length_m,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two frames of a person facing +y (right = +x), pelvis at the origin.
    fn csv(rows: &[(f64, f64)]) -> String {
        let mut s = String::from("t");
        for p in Point::ALL {
            for a in ["x", "y", "z"] {
                s.push_str(&format!(",{}_{a}", p.name()));
            }
        }
        s.push('\n');
        for (t, dz) in rows {
            s.push_str(&format!("{t}"));
            let pts: [(f64, f64, f64); POINTS] = [
                (0.0, 0.0, 0.9),
                (0.0, 0.0, 1.4),
                (0.0, 0.0, 1.6),
                (0.18, 0.0, 1.4),
                (0.2, 0.1, 1.15),
                (0.2, 0.35, 1.1 + dz),
                (-0.18, 0.0, 1.4),
                (-0.2, 0.05, 1.15),
                (-0.2, 0.2, 0.95),
            ];
            for (x, y, z) in pts {
                s.push_str(&format!(",{x},{y},{z}"));
            }
            s.push('\n');
        }
        s
    }

    #[test]
    fn a_recording_is_placed_at_the_station_facing_the_robot() {
        let rec = Recording::parse(&csv(&[(0.0, 0.0), (1.0, 0.1)]), "two.csv").unwrap();
        let cfg = PersonConfig {
            start_s: 2.0,
            offset_m: [0.1, 0.0, 0.0],
            ..PersonConfig::default()
        };
        let st = Station::default();
        let placed = rec.clone().placed(&cfg, &st);
        // Scenario time: from start_s; nobody before or after.
        assert!(placed.at(1.9).is_none() && placed.at(3.1).is_none());
        let s = placed.at(2.5).unwrap();
        // The pelvis 0.1 m in front of the station's, at its height; the person faces -x
        // (towards the robot), so their right is +y; the wrist interpolated half way.
        assert!((s.at(Point::Pelvis) - Vector3::new(0.95, 0.0, 0.0)).norm() < 1e-9);
        let right = s.at(Point::RightShoulder) - s.at(Point::LeftShoulder);
        assert!((right.normalize() - Vector3::y()).norm() < 1e-9, "{right}");
        let w = s.at(Point::RightWrist);
        assert!(w.x < 0.95 - 0.3 && (w.z - (1.15 - 0.9)).abs() < 1e-9, "{w}");
        // Mirrored: the recording's left wrist is the tracked one, still on the right side.
        let m = rec
            .placed(
                &PersonConfig {
                    mirror: true,
                    ..cfg.clone()
                },
                &st,
            )
            .at(2.0)
            .unwrap();
        assert!((m.at(Point::RightWrist).z - (0.95 - 0.9)).abs() < 1e-9);
        assert!((m.at(Point::RightShoulder) - m.at(Point::LeftShoulder)).dot(&Vector3::y()) > 0.0);
        // The hand's path is the right wrist's.
        assert_eq!(placed.wrist().len(), 2);
    }

    #[test]
    fn a_bad_recording_is_refused_naming_the_line() {
        let good = csv(&[(0.0, 0.0), (1.0, 0.0)]);
        for (text, want) in [
            (good.replace("head_z", "head_q"), "no column head_z"),
            (good.replacen(",1.6", ",nan", 1), "line 2"),
            (csv(&[(0.0, 0.0), (0.0, 0.0)]), "does not increase"),
            (csv(&[(0.0, 0.0)]), "fewer than two frames"),
            (String::new(), "empty"),
        ] {
            let e = Recording::parse(&text, "p.csv").unwrap_err();
            assert!(e.contains(want) && e.starts_with("p.csv"), "{e}");
        }
    }
}
