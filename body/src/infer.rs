//! The body the control PC assumes when only the hand's marker is seen (the paper's setup):
//! the operator stands at the cell's station ([`Operator`]), the marker is on the right wrist,
//! and the rest is placed conservatively —
//!
//! * the trunk leans towards the wrist as far as an arm of `lean_reach_m` would need (shorter
//!   than the shortest arm's full reach: people bend over rather than stretch), so the
//!   shoulder, torso and head are never further from the wrist than a real person's;
//! * the elbow is solved with 95th-percentile lengths (`arm`) from that shoulder, at both ends
//!   of the range an elbow takes at a bench — hanging below the shoulder–wrist line and turned
//!   out to the side — the middle and both ends, each forearm and upper arm a capsule;
//! * every radius is the part's ([`crate::Part::radius`]) plus `margin_m`, plus the hand's own
//!   uncertainty.
//!
//! Velocities: the hand and the forearms move with the hand, the upper arms at half its
//! speed, the trunk and head are taken at rest (an operator working at a bench moves the arm,
//! not the trunk; issue a station per operator position otherwise).

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::{Anthropometry, Body, Part, Station, StationError};

/// The cell's `[operator]` table: where the person stands and how their body is inferred.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Operator {
    /// Infer the body (false: the estimate carries the tracked hand alone, the paper's model).
    pub infer_body: bool,
    /// Where the operator stands.
    pub station: Station,
    /// Arm lengths of the inferred arm (95th percentile by default).
    pub arm: Anthropometry,
    /// The trunk leans so that the wrist is within this reach of the shoulder (m; below a
    /// 5th-percentile arm's full reach, 0.50 m: people bend over rather than stretch; 0.40 m
    /// chosen on the odd half of the suite, `docs/results.md`).
    pub lean_reach_m: f64,
    /// Added to every inferred part's radius (m; larger margins did not help on the half of
    /// the suite never tuned on: `docs/results.md`).
    pub margin_m: f64,
    /// The elbow's range, degrees from hanging below the shoulder–wrist line towards the
    /// person's outside: both ends are modelled.
    pub elbow_swivel_deg: [f64; 2],
}

impl Default for Operator {
    fn default() -> Self {
        Self {
            infer_body: true,
            station: Station::default(),
            arm: Anthropometry::P95,
            lean_reach_m: 0.40,
            margin_m: 0.02,
            elbow_swivel_deg: [0.0, 80.0],
        }
    }
}

impl Operator {
    /// Check the numbers; the message names the field (`operator.…`).
    pub fn validate(&self) -> Result<(), StationError> {
        self.station.validate("operator.station")?;
        self.arm.validate("operator.arm")?;
        let bad = |k: &str, v: f64, dom: &str| {
            Err(StationError(format!("operator.{k} must be {dom}, got {v}")))
        };
        if !(self.lean_reach_m.is_finite()
            && self.lean_reach_m >= 0.3
            && self.lean_reach_m <= self.arm.reach())
        {
            return bad(
                "lean_reach_m",
                self.lean_reach_m,
                "within [0.3 m, operator.arm's reach]",
            );
        }
        if !(self.margin_m.is_finite() && (0.0..=0.3).contains(&self.margin_m)) {
            return bad("margin_m", self.margin_m, "within [0, 0.3] m");
        }
        for (i, v) in self.elbow_swivel_deg.iter().enumerate() {
            if !(v.is_finite() && (-180.0..=180.0).contains(v)) {
                return bad(&format!("elbow_swivel_deg[{i}]"), *v, "within ±180°");
            }
        }
        Ok(())
    }

    /// The body for a right wrist at `wrist` moving at `velocity`, every part grown by `grow`
    /// (m; the hand's uncertainty) besides `margin_m`: twelve capsules (hand, three forearms and
    /// three upper arms, the hanging left arm's three, torso, head).
    pub fn infer(&self, wrist: &Vector3<f64>, velocity: &Vector3<f64>, grow: f64) -> Body {
        let st = &self.station;
        let shift = st.lean(wrist, self.lean_reach_m);
        let [pelvis, neck, head, shoulder, left_shoulder] = st.trunk(&shift);
        let [s0, s1] = self.elbow_swivel_deg;
        let elbows = [s0, 0.5 * (s0 + s1), s1]
            .map(|sw| crate::station::elbow(&shoulder, wrist, &self.arm, &st.right(), sw));
        let (left_elbow, left_wrist) = st.hanging_left_arm(&left_shoulder, &self.arm);
        let r = |p: Part| p.radius() + self.margin_m + grow;
        let mut body = Body::default();
        let mut add = |part: Part, x: Vector3<f64>, y: Vector3<f64>, v: Vector3<f64>| {
            let mut c = crate::Capsule::new(part, x, y, r(part));
            c.velocity = v;
            body.push(c);
        };
        // The hand along the middle elbow's forearm.
        let dir = (wrist - elbows[1]).normalize();
        let dir = if dir.iter().all(|v| v.is_finite()) {
            dir
        } else {
            st.forward()
        };
        add(
            Part::RightHand,
            *wrist,
            wrist + dir * self.arm.hand_m,
            *velocity,
        );
        for e in elbows {
            add(Part::RightForearm, e, *wrist, *velocity);
            add(Part::RightUpperArm, shoulder, e, velocity * 0.5);
        }
        let zero = Vector3::zeros();
        add(Part::LeftUpperArm, left_shoulder, left_elbow, zero);
        add(Part::LeftForearm, left_elbow, left_wrist, zero);
        let left_tip = left_wrist + (left_wrist - left_elbow).normalize() * self.arm.hand_m;
        add(Part::LeftHand, left_wrist, left_tip, zero);
        add(Part::Torso, pelvis, neck, zero);
        add(Part::Head, head, head, zero);
        body
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Point;
    use crate::geometry::closest_segments;

    /// The smallest margin by which capsule set `outer` encloses capsule `(p, q, r)`: sampled
    /// points of the inner capsule's axis, each must be inside some outer capsule by `r`.
    fn enclosed(outer: &Body, parts: &[Part], p: &Vector3<f64>, q: &Vector3<f64>, r: f64) -> f64 {
        let mut worst = f64::INFINITY;
        for i in 0..=20 {
            let x = p + (q - p) * (i as f64 / 20.0);
            let best = outer
                .capsules()
                .iter()
                .filter(|c| parts.contains(&c.part))
                .map(|c| {
                    let (_, _, _, y) = closest_segments(&x, &x, &c.a, &c.b);
                    c.radius - (x - y).norm() - r
                })
                .fold(f64::NEG_INFINITY, f64::max);
            worst = worst.min(best);
        }
        worst
    }

    #[test]
    fn the_inferred_trunk_is_never_further_from_the_wrist_than_a_real_persons() {
        let op = Operator::default();
        for wrist in [
            Vector3::new(0.55, 0.0, 0.35),
            Vector3::new(0.40, -0.30, 0.30),
            Vector3::new(0.75, 0.2, 0.15),
        ] {
            let inferred = op.infer(&wrist, &Vector3::zeros(), 0.0);
            let torso = inferred
                .capsules()
                .iter()
                .find(|c| c.part == Part::Torso)
                .unwrap();
            for arm in [Anthropometry::P50, Anthropometry::P95] {
                let real = op.station.reach(&arm, &wrist, 30.0);
                let neck_real = (real.at(Point::Neck) - wrist).norm();
                assert!((torso.b - wrist).norm() <= neck_real + 1e-9, "{wrist}");
            }
        }
    }

    #[test]
    fn a_median_forearm_in_the_elbows_range_is_enclosed() {
        let op = Operator::default();
        let wrist = Vector3::new(0.60, 0.05, 0.30);
        let inferred = op.infer(&wrist, &Vector3::zeros(), 0.0);
        // A median person whose elbow is anywhere between hanging and 60° out, with the
        // shoulder where the inferred one is: the forearm lies inside the inferred forearms.
        let shoulder = inferred
            .capsules()
            .iter()
            .find(|c| c.part == Part::RightUpperArm)
            .unwrap()
            .a;
        for swivel in [0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0] {
            let e = crate::station::elbow(
                &shoulder,
                &wrist,
                &Anthropometry::P50,
                &op.station.right(),
                swivel,
            );
            let m = enclosed(
                &inferred,
                &[Part::RightForearm, Part::RightUpperArm, Part::RightHand],
                &e,
                &wrist,
                0.0,
            );
            // Its axis lies inside, up to the arcs between the modelled elbows (2 cm).
            assert!(m > -0.02, "swivel {swivel}: outside by {:.3} m", -m);
        }
    }

    #[test]
    fn twelve_capsules_grown_and_moving_with_the_hand() {
        let op = Operator::default();
        let v = Vector3::new(-1.0, 0.0, 0.0);
        let b = op.infer(&Vector3::new(0.55, 0.0, 0.35), &v, 0.03);
        assert_eq!(b.len(), 12);
        for c in b.capsules() {
            assert!((c.radius - (c.part.radius() + op.margin_m + 0.03)).abs() < 1e-12);
            assert!(c.is_finite());
        }
        assert_eq!(b.capsules()[0].velocity, v);
        assert_eq!(b.capsules()[11].velocity, Vector3::zeros());
    }
}
