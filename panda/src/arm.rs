//! The whole arm as capsules (`docs/design.md` §10): a segment and a radius per link, placed by
//! the forward kinematics, and the closest point of the arm to a hand (a sphere), with the link
//! it lies on and its velocity.
//!
//! Every capsule joins two frame origins of the modified-DH chain (or the flange, or the tool's
//! tip) that are fixed in one link's body, so it is rigid in that link and moved by the joints
//! up to it: a point `p` on it moves at `Σ_{j ≤ body} q̇_j z_j × (p − o_j)`.
//!
//! The radii ([`PANDA_CAPSULES`]) are our own enclosure of the Panda's housings: their
//! half-widths plus about a centimetre. Published Panda capsule models (for example the
//! enclosures of the SaRA safety shield) use 0.08–0.14 m per link; ours are at the low end of
//! that range near the flange, where a looser enclosure would slow the robot for hands that are
//! not touching it. They have not been measured on an arm: measure yours, and its tool.
//!
//! Distances are surface to surface: `gap = |h − closest axis point| − r_link − r_hand`,
//! negative when the hand's sphere and a capsule overlap. Pure and allocation free.

use nalgebra::Vector3;

use crate::kinematics::{Joints, joint_frames};
use crate::spec::DOF;

/// Capsules of the arm model.
pub const CAPSULES: usize = 6;
/// Index of the flange's capsule (joint 7 to the flange).
pub const FLANGE_CAPSULE: usize = 4;
/// Radius of the hand's sphere (m): half a palm's width around the marker on its back. The
/// default of the planner's, the monitor's and the metrics' whole-arm distance.
pub const HAND_RADIUS_M: f64 = 0.04;

/// The Franka Hand as a capsule beyond the flange: 0.107 m to the fingertips' plane along the
/// flange's z axis, 0.10 m radius (the housing is about 0.20 m wide).
pub const FRANKA_HAND: Tool = Tool {
    length_m: 0.107,
    radius_m: 0.10,
};

/// Where a capsule's end sits: the base frame's origin, a joint frame's origin, the flange, or
/// the tool's tip.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Anchor {
    /// The base frame's origin.
    Base,
    /// The origin of joint `i`'s frame (1..=7).
    Joint(usize),
    /// The flange.
    Flange,
    /// The tool's tip: `tool_length_m` beyond the flange along its z axis.
    ToolTip,
}

/// One capsule of the model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CapsuleSpec {
    /// Name (for logs and the scene).
    pub name: &'static str,
    /// One end of the segment.
    pub from: Anchor,
    /// The other end.
    pub to: Anchor,
    /// The joints that move it: joints `1..=body` (0: fixed to the base).
    pub body: usize,
    /// Radius (m).
    pub radius: f64,
}

/// The Panda's capsules, base to tool. Lengths from the DH table: the shoulder at 0.333 m, the
/// upper arm 0.316 m with the elbow 0.0825 m aside, the forearm 0.384 m, the wrist's 0.088 m
/// offset, the flange 0.107 m beyond joint 7.
pub const PANDA_CAPSULES: [CapsuleSpec; CAPSULES] = [
    CapsuleSpec {
        name: "base",
        from: Anchor::Base,
        to: Anchor::Joint(1),
        body: 0,
        radius: 0.10,
    },
    CapsuleSpec {
        name: "upper_arm",
        from: Anchor::Joint(2),
        to: Anchor::Joint(4),
        body: 3,
        radius: 0.08,
    },
    CapsuleSpec {
        name: "forearm",
        from: Anchor::Joint(4),
        to: Anchor::Joint(5),
        body: 4,
        radius: 0.08,
    },
    CapsuleSpec {
        name: "wrist",
        from: Anchor::Joint(6),
        to: Anchor::Joint(7),
        body: 6,
        radius: 0.07,
    },
    CapsuleSpec {
        name: "flange",
        from: Anchor::Joint(7),
        to: Anchor::Flange,
        body: 7,
        radius: 0.06,
    },
    CapsuleSpec {
        name: "tool",
        from: Anchor::Flange,
        to: Anchor::ToolTip,
        body: 7,
        radius: 0.05,
    },
];

/// A tool on the flange: a capsule along the flange's z axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tool {
    /// Length beyond the flange (m; 0: no tool).
    pub length_m: f64,
    /// Radius (m).
    pub radius_m: f64,
}

impl Default for Tool {
    /// No tool (the task's point is the flange).
    fn default() -> Self {
        Self {
            length_m: 0.0,
            radius_m: PANDA_CAPSULES[CAPSULES - 1].radius,
        }
    }
}

/// The arm model: the capsules and the tool.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmModel {
    /// The capsules.
    pub capsules: [CapsuleSpec; CAPSULES],
    /// The tool's length beyond the flange along its z axis (m; 0: no tool, the `tool`
    /// capsule is a sphere at the flange inside the flange's).
    pub tool_length_m: f64,
}

impl Default for ArmModel {
    fn default() -> Self {
        Self {
            capsules: PANDA_CAPSULES,
            tool_length_m: 0.0,
        }
    }
}

impl ArmModel {
    /// A Panda carrying `tool`.
    pub fn with(tool: Tool) -> Self {
        Self::with_tool(tool.length_m, tool.radius_m)
    }

    /// A Panda with a tool of `length` (m) and `radius` (m).
    pub fn with_tool(length: f64, radius: f64) -> Self {
        let mut m = Self {
            tool_length_m: length,
            ..Self::default()
        };
        m.capsules[CAPSULES - 1].radius = radius;
        m
    }

    /// Check the numbers; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.tool_length_m.is_finite() && (0.0..=0.5).contains(&self.tool_length_m)) {
            return Err(format!(
                "robot.tool_length_m must be within [0, 0.5] m, got {}",
                self.tool_length_m
            ));
        }
        for c in &self.capsules {
            if !(c.radius.is_finite() && c.radius > 0.0 && c.radius <= 0.5) {
                let field = if c.name == "tool" {
                    "robot.tool_radius_m".to_string()
                } else {
                    format!("the {} capsule's radius", c.name)
                };
                return Err(format!(
                    "{field} must be within (0, 0.5] m, got {}",
                    c.radius
                ));
            }
        }
        Ok(())
    }

    /// Radius of the capsule at the flange (m): where the flange alone stands for the arm.
    pub fn flange_radius(&self) -> f64 {
        self.capsules[FLANGE_CAPSULE].radius
    }

    /// The capsules placed at joint positions `q`.
    pub fn place(&self, q: &Joints) -> ArmPose {
        let frames = joint_frames(q);
        let mut origins = [Vector3::zeros(); DOF];
        let mut axes = [Vector3::z(); DOF];
        for i in 0..DOF {
            origins[i] = frames[i].translation.vector;
            axes[i] = frames[i].rotation * Vector3::z();
        }
        let flange = frames[DOF].translation.vector;
        let tip = flange + frames[DOF].rotation * Vector3::new(0.0, 0.0, self.tool_length_m);
        let at = |a: Anchor| match a {
            Anchor::Base => Vector3::zeros(),
            Anchor::Joint(i) => origins[i.clamp(1, DOF) - 1],
            Anchor::Flange => flange,
            Anchor::ToolTip => tip,
        };
        let mut segments = [(Vector3::zeros(), Vector3::zeros()); CAPSULES];
        let mut radius = [0.0; CAPSULES];
        let mut body = [0; CAPSULES];
        for (k, c) in self.capsules.iter().enumerate() {
            segments[k] = (at(c.from), at(c.to));
            radius[k] = c.radius;
            body[k] = c.body.min(DOF);
        }
        ArmPose {
            segments,
            radius,
            body,
            origins,
            axes,
        }
    }
}

/// The capsules at one configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmPose {
    /// Each capsule's segment, base frame (m).
    pub segments: [(Vector3<f64>, Vector3<f64>); CAPSULES],
    /// Each capsule's radius (m).
    pub radius: [f64; CAPSULES],
    body: [usize; CAPSULES],
    origins: [Vector3<f64>; DOF],
    axes: [Vector3<f64>; DOF],
}

/// The arm's closest point to a hand.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmPoint {
    /// The capsule it lies on (index into the model's capsules).
    pub link: usize,
    /// Where on the capsule's segment, from its first end (0) to its second (1).
    pub s: f64,
    /// The closest point of the segment (the capsule's axis; m).
    pub axis_point: Vector3<f64>,
    /// The closest point of the capsule's surface (m).
    pub surface_point: Vector3<f64>,
    /// Unit vector from the arm towards the hand (any unit vector if the hand's centre is on
    /// the axis).
    pub normal: Vector3<f64>,
    /// Surface-to-surface distance (m; negative when they overlap).
    pub gap: f64,
}

pub use body::geometry::closest_on_segment;

/// The arm's closest point to a body capsule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CapsuleContact {
    /// The arm's side (its `normal` points from the arm towards the body).
    pub arm: ArmPoint,
    /// The closest point of the body capsule's axis (m).
    pub body_point: Vector3<f64>,
    /// Where on the body capsule's axis, from its end `a` (0) to `b` (1).
    pub body_s: f64,
}

impl ArmPose {
    /// The point of capsule `link`'s segment at parameter `s`.
    pub fn segment_point(&self, link: usize, s: f64) -> Vector3<f64> {
        let (a, b) = self.segments[link];
        a + (b - a) * s
    }

    /// The arm's closest point to a sphere of `radius` (m) centred at `p`.
    pub fn closest(&self, p: &Vector3<f64>, radius: f64) -> ArmPoint {
        let mut best = (f64::INFINITY, 0, 0.0, Vector3::zeros());
        for (k, (a, b)) in self.segments.iter().enumerate() {
            let (s, x) = closest_on_segment(p, a, b);
            let g = (p - x).norm() - self.radius[k];
            if g < best.0 {
                best = (g, k, s, x);
            }
        }
        let (g, link, s, x) = best;
        let e = p - x;
        let d = e.norm();
        let normal = if d > 1e-12 { e / d } else { Vector3::z() };
        ArmPoint {
            link,
            s,
            axis_point: x,
            surface_point: x + normal * self.radius[link],
            normal,
            gap: g - radius,
        }
    }

    /// The arm's closest point to a body capsule (surface to surface: the gap is less both
    /// radii).
    pub fn closest_capsule(&self, c: &body::Capsule) -> CapsuleContact {
        let mut best = (
            f64::INFINITY,
            0,
            0.0,
            0.0,
            Vector3::zeros(),
            Vector3::zeros(),
        );
        for (k, (a, b)) in self.segments.iter().enumerate() {
            let (s, t, x, y) = body::geometry::closest_segments(a, b, &c.a, &c.b);
            let g = (y - x).norm() - self.radius[k];
            if g < best.0 {
                best = (g, k, s, t, x, y);
            }
        }
        let (g, link, s, t, x, y) = best;
        let e = y - x;
        let d = e.norm();
        let normal = if d > 1e-12 { e / d } else { Vector3::z() };
        CapsuleContact {
            arm: ArmPoint {
                link,
                s,
                axis_point: x,
                surface_point: x + normal * self.radius[link],
                normal,
                gap: g - c.radius,
            },
            body_point: y,
            body_s: t,
        }
    }

    /// Velocity of a point `p` fixed to capsule `link`'s body when the joints move at `dq`
    /// (m/s).
    pub fn point_velocity(&self, link: usize, p: &Vector3<f64>, dq: &Joints) -> Vector3<f64> {
        let mut v = Vector3::zeros();
        for j in 0..self.body[link] {
            v += self.axes[j].cross(&(p - self.origins[j])) * dq[j];
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::{flange_pose, jacobian};
    use crate::spec::Q_HOME;

    #[test]
    fn the_capsules_join_the_chain() {
        let q = Joints::from_row_slice(&Q_HOME);
        let arm = ArmModel::default().place(&q);
        assert_eq!(arm.segments[0].1, Vector3::new(0.0, 0.0, 0.333));
        // Consecutive links meet: the upper arm starts at the shoulder, the forearm at the
        // elbow, the flange capsule ends at the flange.
        assert!((arm.segments[1].0 - Vector3::new(0.0, 0.0, 0.333)).norm() < 1e-12);
        assert_eq!(arm.segments[1].1, arm.segments[2].0);
        assert_eq!(arm.segments[3].1, arm.segments[4].0);
        let flange = flange_pose(&q).translation.vector;
        assert!((arm.segments[4].1 - flange).norm() < 1e-12);
        assert!((arm.segments[1].0 - arm.segments[1].1).norm() > 0.3);
    }

    #[test]
    fn the_flange_point_moves_as_the_jacobian_says() {
        let q = Joints::from_row_slice(&[0.3, -0.5, 0.2, -2.0, 0.4, 1.8, 0.1]);
        let dq = Joints::from_row_slice(&[0.1, -0.2, 0.3, 0.05, -0.4, 0.2, 0.7]);
        let arm = ArmModel::default().place(&q);
        let (j, pose) = jacobian(&q);
        let v = arm.point_velocity(4, &pose.translation.vector, &dq);
        let expect = (j * dq).fixed_rows::<3>(0).into_owned();
        assert!((v - expect).norm() < 1e-12, "{v} vs {expect}");
    }

    #[test]
    fn a_point_velocity_is_the_derivative_of_its_position() {
        let q = Joints::from_row_slice(&[0.3, -0.5, 0.2, -2.0, 0.4, 1.8, 0.1]);
        let dq = Joints::from_row_slice(&[0.1, -0.2, 0.3, 0.05, -0.4, 0.2, 0.7]);
        let model = ArmModel::with_tool(0.1, 0.05);
        let h = 1e-7;
        let (a, b) = (model.place(&q), model.place(&(q + dq * h)));
        for link in 0..CAPSULES {
            for s in [0.0, 0.4, 1.0] {
                let fd = (b.segment_point(link, s) - a.segment_point(link, s)) / h;
                let v = a.point_velocity(link, &a.segment_point(link, s), &dq);
                assert!((fd - v).norm() < 1e-6, "link {link} s {s}: {fd} vs {v}");
            }
        }
    }

    #[test]
    fn the_gap_is_surface_to_surface() {
        let q = Joints::from_row_slice(&Q_HOME);
        let arm = ArmModel::default().place(&q);
        let flange = arm.segments[4].1;
        // A hand 0.2 m below the flange (pointing down): nearest the flange capsule's end.
        let c = arm.closest(&(flange - Vector3::new(0.0, 0.0, 0.2)), 0.04);
        assert_eq!(c.link, 4);
        assert!((c.gap - (0.2 - 0.06 - 0.04)).abs() < 1e-12, "{c:?}");
        assert!((c.surface_point - (flange - Vector3::new(0.0, 0.0, 0.06))).norm() < 1e-12);
    }

    #[test]
    fn a_capsule_is_measured_along_its_whole_axis() {
        let q = Joints::from_row_slice(&Q_HOME);
        let arm = ArmModel::default().place(&q);
        // A degenerate capsule is the sphere of `closest`.
        for p in [
            Vector3::new(0.5, 0.2, 0.3),
            Vector3::new(0.1, -0.3, 0.6),
            arm.segments[2].0 + Vector3::new(0.0, 0.2, 0.0),
        ] {
            let a = arm.closest(&p, 0.05);
            let b = arm.closest_capsule(&body::Capsule::new(body::Part::Head, p, p, 0.05));
            assert_eq!(a.link, b.arm.link);
            assert!((a.gap - b.arm.gap).abs() < 1e-12, "{a:?} {b:?}");
        }
        // A forearm lying across the robot's forearm, its ends 0.3 m away, overlaps it.
        let mid = arm.segment_point(2, 0.5);
        let (a, b) = arm.segments[2];
        let side = (b - a).cross(&Vector3::z()).normalize();
        let n = (b - a).cross(&side).normalize();
        let c = body::Capsule::new(
            body::Part::RightForearm,
            mid + side * 0.3 + n * 0.05,
            mid - side * 0.3 + n * 0.05,
            0.045,
        );
        let k = arm.closest_capsule(&c);
        assert_eq!(k.arm.link, 2);
        assert!((k.arm.gap - (0.05 - 0.08 - 0.045)).abs() < 1e-9, "{k:?}");
        assert!((k.body_s - 0.5).abs() < 1e-6);
    }
}
