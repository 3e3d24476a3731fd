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
//! not the trunk; issue a station per operator position otherwise), the unseen left arm as
//! coming towards the robot at `unseen_arm_speed_mps`.
//!
//! With more markers ([`Operator::assemble`]) the capsules between tracked points are measured
//! and only what no marker shows is placed this way.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::{Anthropometry, Body, POINTS, Part, Point, Station, StationError};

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
    /// The inferred (unseen) left arm is taken as moving towards the robot (the station's
    /// facing) at this speed (m/s): the rules' closing-speed margin for a limb no marker shows.
    pub unseen_arm_speed_mps: f64,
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
            unseen_arm_speed_mps: 1.0,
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
        if !(self.unseen_arm_speed_mps.is_finite()
            && (0.0..=2.0).contains(&self.unseen_arm_speed_mps))
        {
            return bad(
                "unseen_arm_speed_mps",
                self.unseen_arm_speed_mps,
                "within [0, 2] m/s",
            );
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
        let mut seen = [None; POINTS];
        seen[Point::RightWrist as usize] = Some(Seen {
            p: *wrist,
            v: *velocity,
        });
        self.assemble(&seen, true, grow)
    }

    /// The body from the body points perception tracks (`seen`, indexed by [`Point`]): a limb
    /// between two seen points is measured; with `infer`, what is not seen is placed as
    /// [`Self::infer`] places it around the right wrist —
    ///
    /// * the trunk: a seen neck (or the middle of two seen shoulders) places the shoulders
    ///   (half the station's width to each side), the head above it and the pelvis below it;
    ///   without one, the trunk leans towards the right wrist as for `lean_reach_m`;
    /// * an arm whose wrist and elbow are seen is measured to the (seen or placed) shoulder;
    ///   a seen wrist without its elbow gets the elbow's range (three swivel angles, two per
    ///   arm when both arms need it: at most [`crate::MAX_CAPSULES`] capsules); a seen elbow
    ///   without its wrist gets a ball around the elbow that holds any forearm and hand
    ///   (`arm`'s lengths); an unseen left arm hangs at the side; an unseen right arm (the
    ///   hand's marker lost) is left out, as the hand is, but for a seen shoulder.
    ///
    /// Nothing seen, no body. Without `infer`, only the capsules whose points are all seen. Radii: the part's plus
    /// `margin_m` plus `grow`. Velocities: a measured capsule's is its faster end's; the
    /// inferred ones as in [`Self::infer`].
    pub fn assemble(&self, seen: &[Option<Seen>; POINTS], infer: bool, grow: f64) -> Body {
        use Point::*;
        if seen.iter().all(Option::is_none) {
            return Body::EMPTY; // nobody seen: nothing to place the rest around
        }
        let st = &self.station;
        let get = |p: Point| seen[p as usize];
        let zero = Vector3::zeros();
        // The trunk.
        let shift = match get(RightWrist) {
            Some(w) => st.lean(&w.p, self.lean_reach_m),
            None => zero,
        };
        let [pelvis_i, neck_i, head_i, rs_i, ls_i] = st.trunk(&shift);
        let neck_seen = get(Neck).or(match (get(RightShoulder), get(LeftShoulder)) {
            (Some(a), Some(b)) => Some(Seen {
                p: (a.p + b.p) / 2.0,
                v: faster(&a.v, &b.v),
            }),
            _ => None,
        });
        let half = st.right() * st.shoulder_half_width_m;
        let up = |h: f64| Vector3::z() * h;
        let placed = |p: Point, from_neck: Vector3<f64>, inferred: Vector3<f64>| -> Option<Seen> {
            get(p).or(match neck_seen {
                Some(n) => infer.then_some(Seen {
                    p: n.p + from_neck,
                    v: n.v,
                }),
                None => infer.then_some(Seen {
                    p: inferred,
                    v: zero,
                }),
            })
        };
        let neck = neck_seen.or(infer.then_some(Seen { p: neck_i, v: zero }));
        let rs = placed(RightShoulder, half, rs_i);
        let ls = placed(LeftShoulder, -half, ls_i);
        let pelvis = get(Pelvis).or(match neck_seen {
            Some(n) => infer.then_some(Seen {
                p: Vector3::new(n.p.x, n.p.y, st.pelvis_height_m),
                v: n.v,
            }),
            None => infer.then_some(Seen {
                p: pelvis_i,
                v: zero,
            }),
        });
        let head = placed(Head, up(st.head_height_m - st.neck_height_m), head_i);

        let mut body = Body::default();
        // A capsule of `part` grown by `extra` beyond the part's radius, the margin and `grow`.
        let mut add =
            |part: Part, x: Vector3<f64>, y: Vector3<f64>, v: Vector3<f64>, extra: f64| {
                let mut c =
                    crate::Capsule::new(part, x, y, part.radius() + self.margin_m + grow + extra);
                c.velocity = v;
                body.push(c);
            };
        // Arms whose elbow must be swivelled: three alternatives for one, two each for both.
        let swivels_needed = [(RightWrist, RightElbow), (LeftWrist, LeftElbow)]
            .iter()
            .filter(|(w, e)| get(*w).is_some() && get(*e).is_none())
            .count();
        let [s0, s1] = self.elbow_swivel_deg;
        let swivels: &[f64] = if swivels_needed > 1 {
            &[s0, s1]
        } else {
            &[s0, 0.5 * (s0 + s1), s1]
        };
        let arm =
            |[hand, fore, upper]: [Part; 3],
             (w, e, s, shoulder_seen): (Option<Seen>, Option<Seen>, Option<Seen>, bool),
             outward: Vector3<f64>,
             add: &mut dyn FnMut(Part, Vector3<f64>, Vector3<f64>, Vector3<f64>, f64)| {
                let along = |from: &Vector3<f64>, to: &Vector3<f64>| {
                    let d = (to - from).normalize();
                    if d.iter().all(|v| v.is_finite()) {
                        d
                    } else {
                        st.forward()
                    }
                };
                match (w, e) {
                    (Some(w), Some(e)) => {
                        add(
                            hand,
                            w.p,
                            w.p + along(&e.p, &w.p) * self.arm.hand_m,
                            w.v,
                            0.0,
                        );
                        add(fore, e.p, w.p, faster(&w.v, &e.v), 0.0);
                        if let Some(s) = s {
                            add(upper, s.p, e.p, faster(&e.v, &s.v), 0.0);
                        }
                    }
                    (Some(w), None) => {
                        let Some(s) = s.filter(|_| infer) else {
                            return;
                        };
                        let n = swivels.len();
                        let mut es = [zero; 3];
                        for (k, sw) in swivels.iter().enumerate() {
                            es[k] = crate::station::elbow(&s.p, &w.p, &self.arm, &outward, *sw);
                        }
                        add(
                            hand,
                            w.p,
                            w.p + along(&es[n / 2], &w.p) * self.arm.hand_m,
                            w.v,
                            0.0,
                        );
                        for e in &es[..n] {
                            add(fore, *e, w.p, w.v, 0.0);
                            add(upper, s.p, *e, faster(&(w.v * 0.5), &s.v), 0.0);
                        }
                    }
                    (None, Some(e)) => {
                        if let Some(s) = s {
                            add(upper, s.p, e.p, faster(&e.v, &s.v), 0.0);
                        }
                        if infer {
                            // Any forearm and hand around the elbow: a ball as large as they reach.
                            let reach = self.arm.forearm_m + self.arm.hand_m + hand.radius();
                            add(fore, e.p, e.p, e.v, reach - fore.radius());
                        }
                    }
                    // A seen shoulder of an arm whose elbow and wrist are not: the shoulder itself.
                    (None, None) => {
                        if let Some(s) = s.filter(|_| shoulder_seen) {
                            add(upper, s.p, s.p, s.v, 0.0);
                        }
                    }
                }
            };
        let right = st.right();
        let right_arm = [Part::RightHand, Part::RightForearm, Part::RightUpperArm];
        arm(
            right_arm,
            (
                get(RightWrist),
                get(RightElbow),
                rs,
                get(RightShoulder).is_some(),
            ),
            right,
            &mut add,
        );
        // The left arm: tracked, or hanging at the side.
        let (lw, le) = (get(LeftWrist), get(LeftElbow));
        if lw.is_none() && le.is_none() {
            if infer && let Some(s) = ls {
                let (e, w) = st.hanging_left_arm(&s.p, &self.arm);
                let v = s.v + st.forward() * self.unseen_arm_speed_mps;
                add(Part::LeftUpperArm, s.p, e, v, 0.0);
                add(Part::LeftForearm, e, w, v, 0.0);
                let tip = w + (w - e).normalize() * self.arm.hand_m;
                add(Part::LeftHand, w, tip, v, 0.0);
            }
        } else {
            let left_arm = [Part::LeftHand, Part::LeftForearm, Part::LeftUpperArm];
            arm(left_arm, (lw, le, ls, true), -right, &mut add);
        }
        if let (Some(p), Some(n)) = (pelvis, neck) {
            add(Part::Torso, p.p, n.p, faster(&p.v, &n.v), 0.0);
        }
        if let Some(h) = head {
            add(Part::Head, h.p, h.p, h.v, 0.0);
        }
        body
    }
}

/// A body point perception tracks: where it is and how fast it moves (base frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Seen {
    /// Position (m).
    pub p: Vector3<f64>,
    /// Velocity (m/s).
    pub v: Vector3<f64>,
}

/// The faster of two velocities.
fn faster(a: &Vector3<f64>, b: &Vector3<f64>) -> Vector3<f64> {
    if a.norm_squared() >= b.norm_squared() {
        *a
    } else {
        *b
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

    fn seen_of(s: &crate::Skeleton, mask: u32) -> [Option<Seen>; POINTS] {
        let mut seen = [None; POINTS];
        for p in Point::ALL {
            if mask & (1 << p as u32) != 0 {
                seen[p as usize] = Some(Seen {
                    p: s.at(p),
                    v: Vector3::new(0.1 * p as usize as f64, 0.0, 0.0),
                });
            }
        }
        seen
    }

    #[test]
    fn a_fully_tracked_person_is_measured_not_inferred() {
        let op = Operator::default();
        let st = op.station;
        let person = st.reach(&Anthropometry::P50, &Vector3::new(0.55, 0.1, 0.30), 30.0);
        let b = op.assemble(&seen_of(&person, (1 << POINTS) - 1), true, 0.0);
        let truth = person.body(op.margin_m);
        assert_eq!(b.len(), truth.len());
        for c in truth.capsules() {
            let m = b.capsules().iter().find(|k| k.part == c.part).unwrap();
            assert!((m.a - c.a).norm() < 1e-12, "{:?}", c.part);
            assert!((m.radius - c.radius).abs() < 1e-12, "{:?}", c.part);
            if !matches!(c.part, Part::RightHand | Part::LeftHand) {
                assert!((m.b - c.b).norm() < 1e-12, "{:?}", c.part);
            }
        }
        // Each capsule moves with its faster end: the forearm with the wrist (index 5).
        let fore = b
            .capsules()
            .iter()
            .find(|k| k.part == Part::RightForearm)
            .unwrap();
        assert_eq!(fore.velocity.x, 0.5);
        // Without inference, the same: nothing was missing.
        assert_eq!(
            op.assemble(&seen_of(&person, (1 << POINTS) - 1), false, 0.0),
            b
        );
    }

    #[test]
    fn every_seen_point_lies_inside_the_body_whatever_is_missing() {
        let op = Operator::default();
        let st = op.station;
        for wrist in [
            Vector3::new(0.55, 0.1, 0.30),
            Vector3::new(0.45, -0.25, 0.45),
        ] {
            let person = st.reach(&Anthropometry::P50, &wrist, 40.0);
            for mask in 0u32..(1 << POINTS) {
                let seen = seen_of(&person, mask);
                for infer in [false, true] {
                    let b = op.assemble(&seen, infer, 0.0);
                    assert!(b.len() <= crate::MAX_CAPSULES, "{mask:b}");
                    if !infer {
                        continue;
                    }
                    for p in Point::ALL {
                        // The right arm's points are only placed around a seen wrist or elbow.
                        let right_arm_unseen = mask
                            & (1 << Point::RightWrist as u32 | 1 << Point::RightElbow as u32)
                            == 0;
                        if seen[p as usize].is_none()
                            || (right_arm_unseen
                                && matches!(p, Point::RightWrist | Point::RightElbow))
                        {
                            continue;
                        }
                        let x = person.at(p);
                        let inside = b.capsules().iter().any(|c| c.gap_to_point(&x, 0.0) <= 1e-9);
                        assert!(inside, "{p:?} outside with mask {mask:09b}");
                    }
                }
            }
        }
    }

    #[test]
    fn an_elbow_without_its_wrist_holds_any_forearm_and_hand() {
        let op = Operator::default();
        let person = op
            .station
            .reach(&Anthropometry::P95, &Vector3::new(0.5, 0.0, 0.3), 30.0);
        let mask = !(1u32 << Point::RightWrist as u32) & ((1 << POINTS) - 1);
        let b = op.assemble(&seen_of(&person, mask), true, 0.0);
        let ball = b
            .capsules()
            .iter()
            .find(|c| c.part == Part::RightForearm)
            .unwrap();
        assert_eq!(ball.a, ball.b);
        // The real wrist and the fingertips, with the hand's radius, are inside.
        let tip = person.hand_tip(Point::RightElbow, Point::RightWrist);
        for x in [person.at(Point::RightWrist), tip] {
            assert!(ball.gap_to_point(&x, Part::RightHand.radius()) <= 1e-9);
        }
        // The hand itself is not claimed: no hand capsule.
        assert!(!b.capsules().iter().any(|c| c.part == Part::RightHand));
    }

    #[test]
    fn an_unseen_left_arm_is_taken_as_coming_towards_the_robot() {
        let op = Operator::default();
        assert_eq!(op.unseen_arm_speed_mps, 1.0);
        let person = op
            .station
            .reach(&Anthropometry::P50, &Vector3::new(0.55, 0.1, 0.3), 30.0);
        let left = |b: &Body| -> Vec<Vector3<f64>> {
            b.capsules()
                .iter()
                .filter(|c| {
                    matches!(
                        c.part,
                        Part::LeftHand | Part::LeftForearm | Part::LeftUpperArm
                    )
                })
                .map(|c| c.velocity)
                .collect()
        };
        // The hand's marker alone: the hanging left arm closes in at 1 m/s along the facing.
        let wrist_only = seen_of(&person, 1 << Point::RightWrist as u32);
        let vs = left(&op.assemble(&wrist_only, true, 0.0));
        assert_eq!(vs.len(), 3);
        for v in vs {
            assert!((v - op.station.forward()).norm() < 1e-12, "{v}");
        }
        // The left arm tracked: its own (measured) velocities.
        let all = seen_of(&person, (1 << POINTS) - 1);
        for v in left(&op.assemble(&all, true, 0.0)) {
            assert!(v.x >= 0.0 && v.y == 0.0 && v.z == 0.0, "{v}");
        }
    }
}
