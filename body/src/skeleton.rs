//! Body points and the capsules that join them.

use nalgebra::Vector3;

use crate::{Body, Capsule, Part};

/// A body point (the markers a cell may track, and what a motion capture gives).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(usize)]
pub enum Point {
    /// Centre of the pelvis.
    Pelvis = 0,
    /// Base of the neck, between the shoulders.
    Neck = 1,
    /// Centre of the head.
    Head = 2,
    /// Right shoulder joint.
    RightShoulder = 3,
    /// Right elbow.
    RightElbow = 4,
    /// Right wrist (the tracked hand's marker).
    RightWrist = 5,
    /// Left shoulder joint.
    LeftShoulder = 6,
    /// Left elbow.
    LeftElbow = 7,
    /// Left wrist.
    LeftWrist = 8,
}

/// Number of body points.
pub const POINTS: usize = 9;

impl Point {
    /// Every point, by index.
    pub const ALL: [Point; POINTS] = [
        Point::Pelvis,
        Point::Neck,
        Point::Head,
        Point::RightShoulder,
        Point::RightElbow,
        Point::RightWrist,
        Point::LeftShoulder,
        Point::LeftElbow,
        Point::LeftWrist,
    ];

    /// Its name (CSV columns, the scene).
    pub fn name(self) -> &'static str {
        match self {
            Point::Pelvis => "pelvis",
            Point::Neck => "neck",
            Point::Head => "head",
            Point::RightShoulder => "right_shoulder",
            Point::RightElbow => "right_elbow",
            Point::RightWrist => "right_wrist",
            Point::LeftShoulder => "left_shoulder",
            Point::LeftElbow => "left_elbow",
            Point::LeftWrist => "left_wrist",
        }
    }

    /// The point of a name.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == s)
    }
}

/// A whole skeleton: every body point (m, robot base frame) and the hands' length.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Skeleton {
    /// The points, indexed by [`Point`].
    pub points: [Vector3<f64>; POINTS],
    /// Wrist to fingertips (m).
    pub hand_m: f64,
}

impl Skeleton {
    /// A point.
    pub fn at(&self, p: Point) -> Vector3<f64> {
        self.points[p as usize]
    }

    /// The hand's far end: `hand_m` beyond the wrist along the forearm.
    pub fn hand_tip(&self, elbow: Point, wrist: Point) -> Vector3<f64> {
        let (e, w) = (self.at(elbow), self.at(wrist));
        let d = w - e;
        let n = d.norm();
        if n > 1e-9 {
            w + d * (self.hand_m / n)
        } else {
            w
        }
    }

    /// The capsules, with each part's radius ([`Part::radius`]) grown by `grow` (m): hands,
    /// forearms, upper arms, the torso (pelvis to neck) and the head (a sphere).
    pub fn body(&self, grow: f64) -> Body {
        let mut b = Body::default();
        let mut add = |part: Part, a: Vector3<f64>, z: Vector3<f64>| {
            b.push(Capsule::new(part, a, z, part.radius() + grow));
        };
        use Point::*;
        add(
            Part::RightHand,
            self.at(RightWrist),
            self.hand_tip(RightElbow, RightWrist),
        );
        add(Part::RightForearm, self.at(RightElbow), self.at(RightWrist));
        add(
            Part::RightUpperArm,
            self.at(RightShoulder),
            self.at(RightElbow),
        );
        add(
            Part::LeftHand,
            self.at(LeftWrist),
            self.hand_tip(LeftElbow, LeftWrist),
        );
        add(Part::LeftForearm, self.at(LeftElbow), self.at(LeftWrist));
        add(
            Part::LeftUpperArm,
            self.at(LeftShoulder),
            self.at(LeftElbow),
        );
        add(Part::Torso, self.at(Pelvis), self.at(Neck));
        add(Part::Head, self.at(Head), self.at(Head));
        b
    }
}
