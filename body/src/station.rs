//! Where the operator stands, the lengths of an arm, and the skeleton of a person at the
//! station reaching for a wrist position: the shoulder at the station (leaning towards the
//! wrist when it is out of reach), the elbow by two-link inverse kinematics, turned out of the
//! vertical plane by a swivel angle; the other arm hanging at the side.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::skeleton::{POINTS, Point, Skeleton};

/// Arm segment lengths (m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Anthropometry {
    /// Shoulder joint to elbow (m).
    pub upper_arm_m: f64,
    /// Elbow to wrist (m).
    pub forearm_m: f64,
    /// Wrist to fingertips (m).
    pub hand_m: f64,
}

impl Anthropometry {
    /// A median adult (DIN 33402 orders of magnitude): 0.30, 0.27, 0.19 m is the whole hand;
    /// the capsule of a hand holding a part is shorter.
    pub const P50: Self = Self {
        upper_arm_m: 0.30,
        forearm_m: 0.27,
        hand_m: 0.08,
    };
    /// A 95th-percentile adult: the inferred arm's lengths.
    pub const P95: Self = Self {
        upper_arm_m: 0.36,
        forearm_m: 0.30,
        hand_m: 0.10,
    };

    /// Shoulder to wrist at full stretch (m).
    pub fn reach(&self) -> f64 {
        self.upper_arm_m + self.forearm_m
    }

    /// Check the numbers; the message names the field under `table`.
    pub fn validate(&self, table: &str) -> Result<(), StationError> {
        for (k, v, lo, hi) in [
            ("upper_arm_m", self.upper_arm_m, 0.15, 0.5),
            ("forearm_m", self.forearm_m, 0.15, 0.5),
            ("hand_m", self.hand_m, 0.0, 0.25),
        ] {
            if !(v.is_finite() && (lo..=hi).contains(&v)) {
                return Err(StationError(format!(
                    "{table}.{k} must be within [{lo}, {hi}] m, got {v}"
                )));
            }
        }
        Ok(())
    }
}

impl Default for Anthropometry {
    fn default() -> Self {
        Self::P50
    }
}

/// A station's or an arm's number out of its domain; the text names the field.
#[derive(Debug, Clone, PartialEq)]
pub struct StationError(pub String);

impl std::fmt::Display for StationError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for StationError {}

/// Where the operator stands (the cell's `[operator]` table): the pelvis on the floor plan,
/// the direction the person faces, and the heights of the body points, all in the robot's base
/// frame (z up, the base's flange plane at 0).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Station {
    /// Pelvis position on the floor plan (m, base frame x, y).
    pub pelvis_xy: [f64; 2],
    /// Direction the person faces (degrees from the base's x axis about z; 180: facing the
    /// robot from +x).
    pub facing_deg: f64,
    /// Height of the pelvis above the robot's base (m; a robot on a 0.9 m bench and a standing
    /// adult: about 0).
    pub pelvis_height_m: f64,
    /// Height of the base of the neck (between the shoulders; m).
    pub neck_height_m: f64,
    /// Height of the head's centre (m).
    pub head_height_m: f64,
    /// Neck to each shoulder joint (m).
    pub shoulder_half_width_m: f64,
}

impl Default for Station {
    /// A standing adult 1.05 m from the robot's base axis on the +x side, facing the robot.
    fn default() -> Self {
        Self {
            pelvis_xy: [1.05, 0.0],
            facing_deg: 180.0,
            pelvis_height_m: 0.0,
            neck_height_m: 0.50,
            head_height_m: 0.70,
            shoulder_half_width_m: 0.19,
        }
    }
}

impl Station {
    /// Check the numbers; the message names the field under `table`.
    pub fn validate(&self, table: &str) -> Result<(), StationError> {
        let bad = |k: &str, v: f64, dom: &str| {
            Err(StationError(format!("{table}.{k} must be {dom}, got {v}")))
        };
        for (i, v) in self.pelvis_xy.iter().enumerate() {
            if !(v.is_finite() && v.abs() <= 5.0) {
                return bad(&format!("pelvis_xy[{i}]"), *v, "within ±5 m");
            }
        }
        if !(self.facing_deg.is_finite() && self.facing_deg.abs() <= 360.0) {
            return bad("facing_deg", self.facing_deg, "within ±360°");
        }
        if !(self.pelvis_height_m.is_finite() && self.pelvis_height_m.abs() <= 1.5) {
            return bad("pelvis_height_m", self.pelvis_height_m, "within ±1.5 m");
        }
        if !(self.neck_height_m.is_finite()
            && self.neck_height_m > self.pelvis_height_m + 0.2
            && self.neck_height_m <= self.pelvis_height_m + 1.0)
        {
            return bad(
                "neck_height_m",
                self.neck_height_m,
                "0.2 to 1.0 m above pelvis_height_m",
            );
        }
        if !(self.head_height_m.is_finite()
            && self.head_height_m > self.neck_height_m
            && self.head_height_m <= self.neck_height_m + 0.5)
        {
            return bad(
                "head_height_m",
                self.head_height_m,
                "above neck_height_m by at most 0.5 m",
            );
        }
        if !(self.shoulder_half_width_m.is_finite()
            && (0.05..=0.4).contains(&self.shoulder_half_width_m))
        {
            return bad(
                "shoulder_half_width_m",
                self.shoulder_half_width_m,
                "within [0.05, 0.4] m",
            );
        }
        Ok(())
    }

    /// The unit vector the person faces.
    pub fn forward(&self) -> Vector3<f64> {
        let a = self.facing_deg.to_radians();
        Vector3::new(a.cos(), a.sin(), 0.0)
    }

    /// The person's right (`forward × up`).
    pub fn right(&self) -> Vector3<f64> {
        self.forward().cross(&Vector3::z())
    }

    /// The trunk leaning by `shift` (neck, head and shoulders moved by it, the pelvis kept):
    /// pelvis, neck, head, right and left shoulder.
    pub fn trunk(&self, shift: &Vector3<f64>) -> [Vector3<f64>; 5] {
        let [x, y] = self.pelvis_xy;
        let pelvis = Vector3::new(x, y, self.pelvis_height_m);
        let neck = Vector3::new(x, y, self.neck_height_m) + shift;
        let head = Vector3::new(x, y, self.head_height_m) + shift;
        let r = self.right() * self.shoulder_half_width_m;
        [pelvis, neck, head, neck + r, neck - r]
    }

    /// The right shoulder of the person standing upright.
    pub fn right_shoulder(&self) -> Vector3<f64> {
        self.trunk(&Vector3::zeros())[3]
    }

    /// The left arm hanging at the side, the forearm bent forward and down: its elbow and
    /// wrist.
    pub fn hanging_left_arm(
        &self,
        left_shoulder: &Vector3<f64>,
        arm: &Anthropometry,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let f = self.forward();
        let elbow =
            left_shoulder - Vector3::z() * (0.98 * arm.upper_arm_m) + f * (0.2 * arm.upper_arm_m);
        let wrist = elbow + (f - Vector3::z()) * (std::f64::consts::FRAC_1_SQRT_2 * arm.forearm_m);
        (elbow, wrist)
    }

    /// How far the trunk leans towards `wrist` (a translation of neck, head and shoulders; the
    /// pelvis stays) so that the wrist is within `stretch` of the right shoulder.
    pub fn lean(&self, wrist: &Vector3<f64>, stretch: f64) -> Vector3<f64> {
        let s = self.right_shoulder();
        let e = wrist - s;
        let d = e.norm();
        if d > stretch && d > 1e-9 {
            e * ((d - stretch) / d)
        } else {
            Vector3::zeros()
        }
    }

    /// The skeleton of a person with arms `arm` at this station whose right wrist is at
    /// `wrist`: the trunk leans when the wrist is beyond 98 % of the arm's reach, the elbow
    /// solves the two-link chain and hangs below the shoulder–wrist line turned outwards by
    /// `swivel_deg`; the left arm hangs at the side.
    pub fn reach(&self, arm: &Anthropometry, wrist: &Vector3<f64>, swivel_deg: f64) -> Skeleton {
        let shift = self.lean(wrist, 0.98 * arm.reach());
        let [pelvis, neck, head, rs, ls] = self.trunk(&shift);
        let elbow = elbow(&rs, wrist, arm, &self.right(), swivel_deg);
        let (l_elbow, l_wrist) = self.hanging_left_arm(&ls, arm);
        let mut points = [Vector3::zeros(); POINTS];
        for (p, v) in [
            (Point::Pelvis, pelvis),
            (Point::Neck, neck),
            (Point::Head, head),
            (Point::RightShoulder, rs),
            (Point::RightElbow, elbow),
            (Point::RightWrist, *wrist),
            (Point::LeftShoulder, ls),
            (Point::LeftElbow, l_elbow),
            (Point::LeftWrist, l_wrist),
        ] {
            points[p as usize] = v;
        }
        Skeleton {
            points,
            hand_m: arm.hand_m,
        }
    }
}

/// The elbow of a two-link arm from `shoulder` to `wrist`: on the circle the two lengths allow
/// (the wrist pulled to the reach when beyond it), at `swivel_deg` from the circle's lowest
/// point towards `outward`.
pub fn elbow(
    shoulder: &Vector3<f64>,
    wrist: &Vector3<f64>,
    arm: &Anthropometry,
    outward: &Vector3<f64>,
    swivel_deg: f64,
) -> Vector3<f64> {
    let (u_len, f_len) = (arm.upper_arm_m, arm.forearm_m);
    let e = wrist - shoulder;
    let d = e.norm().clamp((u_len - f_len).abs() + 1e-6, u_len + f_len);
    let axis = if e.norm() > 1e-9 {
        e / e.norm()
    } else {
        -Vector3::z()
    };
    let along = (d * d + u_len * u_len - f_len * f_len) / (2.0 * d);
    let h = (u_len * u_len - along * along).max(0.0).sqrt();
    // The circle's lowest point's direction, and the outward one, both perpendicular to it.
    let down = -Vector3::z() - axis * (-axis.z);
    let down = if down.norm() > 1e-6 {
        down.normalize()
    } else {
        let o = outward - axis * outward.dot(&axis);
        if o.norm() > 1e-6 {
            o.normalize()
        } else {
            Vector3::x()
        }
    };
    let mut out = axis.cross(&down);
    if out.dot(outward) < 0.0 {
        out = -out;
    }
    let a = swivel_deg.to_radians();
    shoulder + axis * along + (down * a.cos() + out * a.sin()) * h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_arm_keeps_its_lengths_and_the_wrist() {
        let st = Station::default();
        let arm = Anthropometry::P50;
        for wrist in [
            Vector3::new(0.55, 0.0, 0.35),
            Vector3::new(0.80, 0.3, 0.10),
            Vector3::new(0.30, -0.30, 0.30), // beyond reach: the trunk leans
        ] {
            for swivel in [0.0, 30.0, 90.0] {
                let s = st.reach(&arm, &wrist, swivel);
                let (sh, el, wr) = (
                    s.at(Point::RightShoulder),
                    s.at(Point::RightElbow),
                    s.at(Point::RightWrist),
                );
                assert_eq!(wr, wrist);
                assert!(
                    ((sh - el).norm() - arm.upper_arm_m).abs() < 1e-9,
                    "{wrist} {swivel}"
                );
                assert!(
                    ((el - wr).norm() - arm.forearm_m).abs() < 1e-9,
                    "{wrist} {swivel}"
                );
                // The pelvis never moves; the shoulder stays on the person's right.
                assert_eq!(s.at(Point::Pelvis), Vector3::new(1.05, 0.0, 0.0));
                assert!((sh - s.at(Point::Neck)).dot(&st.right()) > 0.18);
            }
            // Swivel 0: the elbow is below the shoulder–wrist line; 90: out to the right.
            let down = st.reach(&arm, &wrist, 0.0);
            let mid = (down.at(Point::RightShoulder) + wrist) / 2.0;
            assert!(down.at(Point::RightElbow).z < mid.z);
            let out = st.reach(&arm, &wrist, 90.0);
            assert!((out.at(Point::RightElbow) - mid).dot(&st.right()) > 0.0);
        }
    }

    #[test]
    fn the_body_has_every_part_once() {
        let s = Station::default().reach(&Anthropometry::P50, &Vector3::new(0.55, 0.0, 0.35), 30.0);
        let b = s.body(0.0);
        assert_eq!(b.len(), crate::PARTS.len());
        for p in crate::PARTS {
            let c: Vec<_> = b.capsules().iter().filter(|c| c.part == p).collect();
            assert_eq!(c.len(), 1, "{p:?}");
            assert_eq!(c[0].radius, p.radius());
        }
        // The hand capsule starts at the wrist and points away from the elbow.
        let h = b.capsules()[0];
        assert!(((h.b - h.a).norm() - 0.08).abs() < 1e-12);
        assert!((h.b - h.a).dot(&(h.a - s.at(Point::RightElbow))) > 0.0);
    }

    #[test]
    fn a_station_out_of_domain_is_named() {
        let st = Station {
            neck_height_m: f64::NAN,
            ..Station::default()
        };
        let e = st.validate("operator.station").unwrap_err();
        assert!(e.0.contains("operator.station.neck_height_m"), "{e}");
    }
}
