//! The person as capsules (`docs/design.md` §11): every rule, the monitor and the metrics see
//! the operator as a few capsules — hands, forearms, upper arms, torso, head — instead of one
//! ball at the hand's marker.
//!
//! * [`geometry`]: closest points between segments (capsule to capsule distances).
//! * [`Part`], [`Capsule`], [`Body`]: a body as a fixed-size list of capsules (no allocation),
//!   each with its part, radius and velocity.
//! * [`Skeleton`]: body points (pelvis, neck, head, shoulders, elbows, wrists) and the capsules
//!   that join them, with the radii of [`Part::radius`].
//! * [`Station`]: where the operator stands (cell configuration `[operator]`), and the skeleton
//!   of a person there reaching for a wrist position (two-link inverse kinematics, leaning when
//!   the wrist is out of reach): the simulator's scripted person.
//! * [`infer`]: the body the control PC assumes when only the hand's marker is seen — a
//!   conservative enclosure, with 95th-percentile lengths and both plausible elbow positions.

#![forbid(unsafe_code)]

pub mod geometry;
pub mod infer;
mod skeleton;
mod station;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

pub use skeleton::{POINTS, Point, Skeleton};
pub use station::{Anthropometry, Station, StationError};

/// Most capsules a body has.
pub const MAX_CAPSULES: usize = 12;

/// A body part.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
#[repr(u32)]
pub enum Part {
    /// The tracked hand (the marker's), from the wrist to the fingertips.
    #[default]
    RightHand = 0,
    /// Elbow to wrist.
    RightForearm = 1,
    /// Shoulder to elbow.
    RightUpperArm = 2,
    /// The other hand.
    LeftHand = 3,
    /// The other forearm.
    LeftForearm = 4,
    /// The other upper arm.
    LeftUpperArm = 5,
    /// Pelvis to the base of the neck.
    Torso = 6,
    /// The head (a sphere).
    Head = 7,
}

/// Every part, by code.
pub const PARTS: [Part; 8] = [
    Part::RightHand,
    Part::RightForearm,
    Part::RightUpperArm,
    Part::LeftHand,
    Part::LeftForearm,
    Part::LeftUpperArm,
    Part::Torso,
    Part::Head,
];

impl Part {
    /// The part of a code (`None` for an unknown code).
    pub fn from_code(c: u32) -> Option<Self> {
        PARTS.get(c as usize).copied()
    }

    /// Its code on the wire.
    pub fn code(self) -> u32 {
        self as u32
    }

    /// Its name (logs, JSON, the scene).
    pub fn name(self) -> &'static str {
        match self {
            Part::RightHand => "right_hand",
            Part::RightForearm => "right_forearm",
            Part::RightUpperArm => "right_upper_arm",
            Part::LeftHand => "left_hand",
            Part::LeftForearm => "left_forearm",
            Part::LeftUpperArm => "left_upper_arm",
            Part::Torso => "torso",
            Part::Head => "head",
        }
    }

    /// The radius the project models and judges it with (m): hand 0.05, forearm 0.045, upper
    /// arm 0.055, torso 0.15, head 0.10 — an adult's segment half-widths with clothing.
    pub fn radius(self) -> f64 {
        match self {
            Part::RightHand | Part::LeftHand => 0.05,
            Part::RightForearm | Part::LeftForearm => 0.045,
            Part::RightUpperArm | Part::LeftUpperArm => 0.055,
            Part::Torso => 0.15,
            Part::Head => 0.10,
        }
    }

    /// A hand or an arm (ISO 13855's 2 m/s applies), rather than the trunk or the head.
    pub fn is_limb(self) -> bool {
        !matches!(self, Part::Torso | Part::Head)
    }
}

/// One capsule of a body: the segment `a`–`b` with a radius, its part, and the velocity of its
/// points (m/s; of end `a` where the ends move differently, the larger).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Capsule {
    /// One end (m, robot base frame).
    pub a: Vector3<f64>,
    /// The other end (m).
    pub b: Vector3<f64>,
    /// Radius (m).
    pub radius: f64,
    /// Velocity (m/s).
    pub velocity: Vector3<f64>,
    /// The part it encloses.
    pub part: Part,
}

impl Capsule {
    /// A capsule at rest.
    pub fn new(part: Part, a: Vector3<f64>, b: Vector3<f64>, radius: f64) -> Self {
        Self {
            a,
            b,
            radius,
            velocity: Vector3::zeros(),
            part,
        }
    }

    /// Surface-to-surface distance to a sphere at `p` of `radius` (negative: overlap).
    pub fn gap_to_point(&self, p: &Vector3<f64>, radius: f64) -> f64 {
        let (_, x) = geometry::closest_on_segment(p, &self.a, &self.b);
        (p - x).norm() - self.radius - radius
    }

    /// Whether every number is finite.
    pub fn is_finite(&self) -> bool {
        self.a
            .iter()
            .chain(self.b.iter())
            .chain(self.velocity.iter())
            .all(|v| v.is_finite())
            && self.radius.is_finite()
    }
}

/// A body: up to [`MAX_CAPSULES`] capsules, fixed size and `Copy`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Body {
    capsules: [Capsule; MAX_CAPSULES],
    n: usize,
}

impl Body {
    /// No body.
    pub const EMPTY: Self = Self {
        capsules: [Capsule {
            a: Vector3::new(0.0, 0.0, 0.0),
            b: Vector3::new(0.0, 0.0, 0.0),
            radius: 0.0,
            velocity: Vector3::new(0.0, 0.0, 0.0),
            part: Part::RightHand,
        }; MAX_CAPSULES],
        n: 0,
    };

    /// One sphere of `radius` at `p` for `part` (the hand's sphere where no body is known).
    pub fn sphere(part: Part, p: Vector3<f64>, radius: f64) -> Self {
        let mut b = Self::EMPTY;
        b.push(Capsule::new(part, p, p, radius));
        b
    }

    /// Add a capsule; false (and nothing added) when the body is full.
    pub fn push(&mut self, c: Capsule) -> bool {
        if self.n == MAX_CAPSULES {
            return false;
        }
        self.capsules[self.n] = c;
        self.n += 1;
        true
    }

    /// The capsules.
    pub fn capsules(&self) -> &[Capsule] {
        &self.capsules[..self.n]
    }

    /// The capsules, to change in place.
    pub fn capsules_mut(&mut self) -> &mut [Capsule] {
        &mut self.capsules[..self.n]
    }

    /// Number of capsules.
    pub fn len(&self) -> usize {
        self.n
    }

    /// No capsule.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Every capsule moved by `d` and grown by `r` (m): where the body may be after it moved.
    pub fn shifted_grown(&self, d: &Vector3<f64>, r: f64) -> Self {
        let mut out = *self;
        for c in out.capsules_mut() {
            c.a += d;
            c.b += d;
            c.radius += r;
        }
        out
    }

    /// The smallest surface gap to a sphere at `p` of `radius`, and the part (none: no body).
    pub fn gap_to_point(&self, p: &Vector3<f64>, radius: f64) -> Option<(f64, Part)> {
        self.capsules()
            .iter()
            .map(|c| (c.gap_to_point(p, radius), c.part))
            .min_by(|x, y| x.0.total_cmp(&y.0))
    }
}
