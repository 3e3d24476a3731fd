//! A5, A6 and A7: repulsion across a moving hand (eq. (5)'s direction), evasion out of the
//! hand's predicted path, and the bypass of a still hand beside the path. Evasion and bypass
//! move the command by an offset from the deformed curve, also at `alpha = 0`, inside the
//! workspace box, and bring it back, critically damped, once the hand has gone.

use nalgebra::Vector3;
use panda::Workspace;

use super::AvoidanceConfig;
use super::guard::box_envelope;
use super::stopping::HandPoint;

/// A5, eq. (5)'s direction: from the hand to the point `x`, but for a point ahead of
/// a hand moving faster than `min_speed`, across the hand's velocity (the side `x` is on; up,
/// or horizontal for a vertical motion, when `x` is on the hand's line).
pub fn repulsion_direction(
    x: &Vector3<f64>,
    hand: &Vector3<f64>,
    velocity: &Vector3<f64>,
    min_speed: f64,
) -> Vector3<f64> {
    let e = x - hand;
    let speed = velocity.norm();
    if speed > min_speed && e.dot(velocity) > 0.0 {
        let v = velocity / speed;
        return across(&(e - v * e.dot(&v)), &v);
    }
    let n = e.norm();
    if n > 1e-9 { e / n } else { Vector3::z() }
}

/// Unit vector along `n` (already perpendicular to the unit `v`), or a default perpendicular
/// to `v` when `n` is too short: up, or horizontal for a vertical `v`.
fn across(n: &Vector3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
    let l = n.norm();
    if l > 1e-3 {
        return n / l;
    }
    let up = Vector3::z() - v * v.z;
    if up.norm() > 0.3 {
        up.normalize()
    } else {
        v.cross(&Vector3::x()).normalize()
    }
}

/// A6 and A7: the commanded point's offset from the path, stepping out of the hand's
/// predicted path and back.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Evasion {
    /// Offset added to the path point (m).
    pub offset: Vector3<f64>,
    /// Its velocity (m/s).
    pub velocity: Vector3<f64>,
    /// Its acceleration (m/s²).
    pub acceleration: Vector3<f64>,
    /// Where it is going (m).
    pub target: Vector3<f64>,
    /// Evading: the hand's predicted line comes through where the robot is.
    pub evading: bool,
    /// The direction chosen when the threat was first seen (kept while evading, so a noisy
    /// velocity estimate cannot make the robot dither between sides).
    pub direction: Vector3<f64>,
}

impl Default for Evasion {
    fn default() -> Self {
        Self {
            offset: Vector3::zeros(),
            velocity: Vector3::zeros(),
            acceleration: Vector3::zeros(),
            target: Vector3::zeros(),
            evading: false,
            direction: Vector3::zeros(),
        }
    }
}

/// How far a point at rest can travel in `t` accelerating at `a` up to the speed `v`.
fn reach_in(t: f64, a: f64, v: f64) -> f64 {
    let t_v = v / a;
    if t <= t_v {
        0.5 * a * t * t
    } else {
        0.5 * v * t_v + v * (t - t_v)
    }
}

/// Where the hand's predicted straight path `mean + velocity τ`, `τ ∈ [0, horizon]`, comes
/// closest to `x`: the point and its `τ`; `None` when the hand is not coming closer.
fn closest_approach(x: &Vector3<f64>, h: &HandPoint, horizon: f64) -> Option<(Vector3<f64>, f64)> {
    let v2 = h.velocity.norm_squared();
    if v2 < 1e-12 {
        return None;
    }
    let tau = ((x - h.mean).dot(&h.velocity) / v2).min(horizon);
    if tau <= 0.0 {
        return None;
    }
    Some((h.mean + h.velocity * tau, tau))
}

/// How far the flange at `x` is from the nearest body capsule among `person` (beyond each
/// one's inflated radius, m; infinite without a capsule).
fn body_clearance(x: &Vector3<f64>, person: &[HandPoint]) -> f64 {
    person
        .iter()
        .filter(|p| p.capsule)
        .map(|p| (p.nearest(x) - x).norm() - p.radius)
        .fold(f64::INFINITY, f64::min)
}

/// Whether moving the flange from `x` to `goal` keeps it clear of the body: no nearer to it
/// than it is, or at least `clear` from it.
fn keeps_clear(x: &Vector3<f64>, goal: &Vector3<f64>, person: &[HandPoint], clear: f64) -> bool {
    let to = body_clearance(goal, person);
    to >= clear || to >= body_clearance(x, person) - 1e-9
}

impl Evasion {
    /// The offset's new target for the robot's path point `c` with the offset now in force,
    /// from the hand's estimate `hand` (`None`: no hand); `evade` and `bypass ∈ [0, 1]` scale
    /// the clearance of the evasion (A6) and of the bypass (A7) (`min(1, 2 xi)`, 0 for a rule
    /// that is off). Evasion starts when the hand's predicted straight path comes
    /// within `trigger_m` of the commanded point and lasts while it comes within `clear_m`;
    /// then the target is back on the path (the guard keeps the return from closing in on a
    /// hand that stopped nearby). Neither steps towards the person's body (`person`: its
    /// capsules, `docs/design.md` §11): a side that would bring the flange nearer the body, and
    /// within `clear_m` of it, is not taken; with no side left the robot does not step aside
    /// (the stopping rules and guards hold it).
    #[allow(clippy::too_many_arguments)]
    pub fn retarget(
        &mut self,
        c: &Vector3<f64>,
        tangent: &Vector3<f64>,
        hand: Option<&HandPoint>,
        person: &[HandPoint],
        (evade, bypass): (f64, f64),
        cfg: &AvoidanceConfig,
        ws: &Workspace,
    ) {
        let was = std::mem::take(&mut self.evading);
        let strength = evade.max(bypass);
        let x = c + self.offset;
        // Not evading: back to the path, but not while the hand is still near the command (a
        // return would lead towards a hand whose estimate is off by a few centimetres).
        let hold = hand.is_some_and(|h| (h.mean - x).norm() - h.radius < cfg.hold_m);
        self.target = if hold && strength > 0.0 {
            self.offset
        } else {
            Vector3::zeros()
        };
        let Some(h) = hand.filter(|_| strength > 0.0) else {
            return;
        };
        if h.velocity.norm() <= cfg.min_hand_speed_mps {
            if bypass > 0.0 {
                self.bypass(c, tangent, h, person, bypass, cfg, ws);
            }
            return;
        }
        if evade <= 0.0 {
            return;
        }
        let strength = evade;
        let Some((q, tau)) = closest_approach(&x, h, cfg.horizon_s) else {
            return;
        };
        let d = (x - q).norm();
        let clear = cfg.clear_m * strength + h.radius;
        let trigger = cfg.trigger_m.min(cfg.clear_m) * strength + h.radius;
        if d >= if was { clear } else { trigger } {
            return;
        }
        let v = h.velocity.normalize();
        // Across the hand's motion, with a share along it (away from where the hand comes
        // from; never towards the hand), off its line by `clear` measured across it. The side:
        // the one that is furthest from the hand's line when the hand gets there, given how far
        // the robot can travel by then and the room the box leaves (the robot's own side,
        // unless the box blocks it: the other side means crossing the line first). Once chosen,
        // the side is kept while the threat lasts (a noisy velocity must not make the robot
        // dither), turned only to stay across the hand's current motion.
        let travel = reach_in(tau, cfg.max_accel_mps2, cfg.max_speed_mps);
        let plan = |n: Vector3<f64>| {
            let mut dir = (n + v * cfg.retreat_share).normalize();
            let from_hand = x - h.mean;
            if dir.dot(&from_hand) < 0.0 && from_hand.norm() > 1e-9 {
                dir = n; // the retreat would lead past the hand: across only
            }
            let side = (x - q).dot(&n);
            let across = dir.dot(&n).max(cfg.min_across_share);
            let step = (clear - side).max(0.0) / across;
            let room = ws.room_along(&x, &dir, cfg.box_margin_m);
            let goal = x + dir * step.min(room);
            // Distance from the line when the hand gets there.
            let by_then = (side + travel.min(step.min(room)) * across).abs();
            (goal, by_then)
        };
        let clear_body = cfg.clear_m * strength;
        let n = if was {
            across(&(self.direction - v * self.direction.dot(&v)), &v)
        } else {
            let n = across(&(x - q), &v);
            let (g_own, own) = plan(n);
            let (g_other, other) = plan(-n);
            let own_ok = keeps_clear(&x, &g_own, person, clear_body);
            let other_ok = keeps_clear(&x, &g_other, person, clear_body);
            if (other_ok && !own_ok) || (other_ok == own_ok && other > own + cfg.side_hysteresis_m)
            {
                -n
            } else {
                n
            }
        };
        let (goal, _) = plan(n);
        if !keeps_clear(&x, &goal, person, clear_body) {
            // Both sides lead into the body: stay (the stopping rules and guards hold it).
            return;
        }
        let mut t = goal - c;
        if t.norm() > cfg.max_offset_m {
            t *= cfg.max_offset_m / t.norm();
        }
        self.target = t;
        self.direction = n;
        self.evading = true;
    }

    /// A7: a still hand seen well (uncertainty radius below `bypass_min_m`) beside the
    /// path (that radius at least `bypass_min_m` from the line through `c` along the path's
    /// `tangent`) is passed at `clear_m · strength` plus its
    /// radius: the target offset moves the path point straight away from the hand, across the
    /// path, by what that clearance needs at the point's distance along the path from the hand
    /// (`sqrt(clear² − along²) − across`, 0 once the point is `clear` along the path from it),
    /// within the box. A hand on the path is not bypassed: the robot waits for it.
    #[allow(clippy::too_many_arguments)]
    fn bypass(
        &mut self,
        c: &Vector3<f64>,
        tangent: &Vector3<f64>,
        h: &HandPoint,
        person: &[HandPoint],
        strength: f64,
        cfg: &AvoidanceConfig,
        ws: &Workspace,
    ) {
        let t = tangent.norm();
        if t < 1e-9 {
            return;
        }
        let t = tangent / t;
        let e = c - h.mean;
        let along = e.dot(&t);
        let perp = e - t * along;
        let across = perp.norm();
        let clear = cfg.clear_m * strength + h.radius;
        // Only a hand seen well (an unseen hand's region is not where it is, only where it may
        // be), and the whole of its uncertainty off the path.
        if h.radius >= cfg.bypass_min_m
            || across - h.radius < cfg.bypass_min_m
            || along.abs() >= clear
        {
            return;
        }
        let n = perp / across;
        let step = ((clear * clear - along * along).sqrt() - across).max(0.0);
        let step = step
            .min(ws.room_along(c, &n, cfg.box_margin_m))
            .min(cfg.max_offset_m);
        // Never less than the offset in force along n (the return waits for the hold); never
        // round the hand into the arm behind it.
        if !keeps_clear(&(c + self.offset), &(c + n * step), person, clear) {
            return;
        }
        if step > self.target.dot(&n) {
            self.target = n * step;
            self.direction = n;
            self.evading = true;
        }
    }

    /// Advance the offset towards its target over `dt`. Evading, it goes as fast as its speed
    /// and acceleration bounds allow (accelerating at `max_accel_mps2`, braking on the curve
    /// `sqrt(2 a d)` with the gentler `brake_decel_mps2`, which the arm can follow anywhere in
    /// its workspace); returning, it is a critically damped system at `return_omega`, bounded
    /// the same way. The resulting velocity of `c + offset` (`v_c`: the curve's) is kept within
    /// the box's braking envelope.
    pub fn advance(
        &mut self,
        c: &Vector3<f64>,
        v_c: &Vector3<f64>,
        dt: f64,
        cfg: &AvoidanceConfig,
        ws: &Workspace,
    ) {
        let e = self.target - self.offset;
        let (a_max, brake) = (
            cfg.max_accel_mps2,
            cfg.brake_decel_mps2.min(cfg.max_accel_mps2),
        );
        let mut a = if self.evading {
            let d = e.norm();
            let v_des = if d > 1e-9 {
                e * (cfg.max_speed_mps.min((2.0 * brake * d).sqrt()) / d)
            } else {
                Vector3::zeros()
            };
            (v_des - self.velocity) / dt.max(cfg.evade_response_s)
        } else {
            let w = cfg.return_omega;
            e * (w * w) - self.velocity * (2.0 * w)
        };
        if a.norm() > a_max {
            a *= a_max / a.norm();
        }
        let mut v = self.velocity + a * dt;
        if v.norm() > cfg.max_speed_mps {
            v *= cfg.max_speed_mps / v.norm();
        }
        let mut total = v_c + v;
        box_envelope(&(c + self.offset), &mut total, ws, brake);
        let v = total - v_c;
        self.offset += (self.velocity + v) * (0.5 * dt);
        self.acceleration = (v - self.velocity) / dt;
        self.velocity = v;
    }
}
