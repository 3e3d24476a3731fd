//! Cartesian limits of the commanded stream and the filter that keeps a setpoint stream inside
//! them (`docs/design.md` §5).
//!
//! The filter is a critically damped second-order system (natural frequency `omega`) pulling
//! the commanded position towards the setpoint with the setpoint's velocity as feed-forward:
//! `a* = omega² (p_sp − p) + 2 omega (v_sp − v)`, written as `2 omega (v_des − v)` with the pull
//! term of `v_des` capped at `sqrt(a_max |e|)` (braking at half the acceleration limit), so that
//! a far or teleporting setpoint is approached without overshoot. Each 1 ms the candidate acceleration is
//! clamped, in this order, by norm to `a_max`; so that the next velocity stays within the
//! (possibly scaled) `v_max`, with the outward acceleration bounded so that it can be taken
//! back to zero within the jerk limit before the velocity limit is reached (about
//! `sqrt(2 j_max (v_max − |v|))`, exactly for the 1 ms steps); and its change by norm to
//! `j_max dt`. Then the state is
//! integrated twice. Translation only: the orientation is held at the task's.

use nalgebra::Vector3;
use panda::TRANS_LIMITS;

use crate::joints::JointMap;
use serde::{Deserialize, Serialize};

/// Limits of the commanded translation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Limits {
    /// Speed (m/s).
    pub v_max: f64,
    /// Acceleration (m/s²).
    pub a_max: f64,
    /// Jerk (m/s³).
    pub j_max: f64,
}

impl Limits {
    /// The Panda's Cartesian translation limits.
    pub const PANDA: Self = Self {
        v_max: TRANS_LIMITS[0],
        a_max: TRANS_LIMITS[1],
        j_max: TRANS_LIMITS[2],
    };

    /// Defaults of the bridge: a collaborative speed cap of 0.8 m/s, 6.5 m/s² and 1500 m/s³,
    /// within half the Panda's Cartesian limits. The joint-aware limits
    /// ([`crate::joints`]) lower them, direction by direction, wherever a joint would saturate
    /// (arm folded near the base or stretched out), so braking and evasion use what the arm can
    /// do where it can. The task itself needs about 0.3 m/s and 0.2 m/s².
    pub const BRIDGE_DEFAULT: Self = Self {
        v_max: 0.8,
        a_max: 6.5,
        j_max: 1500.0,
    };

    /// Every limit scaled by `k`.
    pub fn scaled(&self, k: f64) -> Self {
        Self {
            v_max: self.v_max * k,
            a_max: self.a_max * k,
            j_max: self.j_max * k,
        }
    }

    /// Whether the step from `prev` to `next` over `dt` breaks these limits, judged as the
    /// robot judges a commanded stream: velocity by backward difference of the position,
    /// acceleration as commanded, jerk by backward difference of the acceleration. The
    /// lockstep simulation and the bridge process both count it as a limit violation.
    pub fn broken_by(&self, prev: &Motion, next: &Motion, dt: f64) -> bool {
        (next.p - prev.p).norm() / dt > self.v_max
            || next.a.norm() > self.a_max
            || (next.a - prev.a).norm() / dt > self.j_max
    }

    /// True if each limit is positive and at most `(1 − margin)` of the Panda's.
    pub fn within_panda(&self, margin: f64) -> bool {
        self.check_within_panda(margin).is_ok()
    }

    /// As [`Self::within_panda`], the error naming the first limit out of range, its value and
    /// its bound.
    pub fn check_within_panda(&self, margin: f64) -> Result<(), String> {
        let p = Self::PANDA.scaled(1.0 - margin);
        for (f, v, max, unit) in [
            ("v_max", self.v_max, p.v_max, "m/s"),
            ("a_max", self.a_max, p.a_max, "m/s²"),
            ("j_max", self.j_max, p.j_max, "m/s³"),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= max) {
                return Err(format!(
                    "bridge.limits.{f} must be in (0, {max}] {unit} ((1 - panda_margin) of the Panda's), got {v}"
                ));
            }
        }
        Ok(())
    }
}

/// State of the commanded translation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion {
    /// Position (m).
    pub p: Vector3<f64>,
    /// Velocity (m/s).
    pub v: Vector3<f64>,
    /// Acceleration (m/s²).
    pub a: Vector3<f64>,
}

impl Motion {
    /// At rest at `p`.
    pub fn rest(p: Vector3<f64>) -> Self {
        Self {
            p,
            v: Vector3::zeros(),
            a: Vector3::zeros(),
        }
    }
}

fn clamp_norm(x: Vector3<f64>, max: f64) -> Vector3<f64> {
    let n = x.norm();
    if n > max && n > 0.0 { x * (max / n) } else { x }
}

/// What the filter should do this cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Target {
    /// Track this setpoint (position, feed-forward velocity).
    Track(Vector3<f64>, Vector3<f64>),
    /// Come to rest as fast as the limits allow.
    Stop,
}

/// What bounds one cycle's command beyond the Cartesian limits.
#[derive(Debug, Clone, Copy, Default)]
pub struct Bounds<'a> {
    /// What the joints allow, direction by direction, at the current configuration.
    pub joints: Option<&'a JointMap>,
    /// The workspace box (lower and upper corners): towards each face no faster than the
    /// command can still stop inside it.
    pub workspace: Option<&'a panda::Workspace>,
    /// A unit vector the command must not move along (towards a hand inside the guard).
    pub no_approach: Option<&'a Vector3<f64>>,
}

/// The critically damped, limit-respecting second-order filter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SecondOrderFilter {
    /// Natural frequency (rad/s).
    pub omega: f64,
    /// Limits it keeps.
    pub limits: Limits,
}

impl SecondOrderFilter {
    /// One step of `dt` towards `target` with the speed limit scaled by `v_scale ∈ [0, 1]`.
    pub fn step(&self, m: &Motion, target: Target, v_scale: f64, dt: f64) -> Motion {
        self.step_within(m, target, v_scale, &Bounds::default(), dt)
    }

    /// [`Self::step`] within the [`Bounds`] of this cycle.
    pub fn step_within(
        &self,
        m: &Motion,
        target: Target,
        v_scale: f64,
        bounds: &Bounds<'_>,
        dt: f64,
    ) -> Motion {
        let Bounds {
            joints,
            workspace,
            no_approach,
        } = *bounds;
        let Limits {
            v_max,
            a_max,
            j_max,
        } = self.limits;
        let v_cap = joints.map_or(v_max, |j| v_max.min(j.curvature_speed(m.v.norm())))
            * v_scale.clamp(0.0, 1.0);
        // The limits in direction `d`: the Cartesian ones, or less where a joint would saturate.
        let a_lim = |d: &Vector3<f64>| joints.map_or(a_max, |j| a_max.min(j.acceleration_along(d)));
        // Towards a face of the box, no faster than can stop before it (braking at half what
        // the joints allow along the axis, as the approach of a far setpoint does).
        let face_speed = |d: &Vector3<f64>| {
            let Some(panda::Workspace { min: lo, max: hi }) = workspace else {
                return f64::INFINITY;
            };
            let n = d.norm();
            let mut cap = f64::INFINITY;
            if n < 1e-12 {
                return cap;
            }
            for i in 0..3 {
                let c = d[i] / n;
                if c.abs() < 1e-9 {
                    continue;
                }
                let room = if c > 0.0 {
                    hi[i] - m.p[i]
                } else {
                    m.p[i] - lo[i]
                };
                let mut axis = Vector3::zeros();
                axis[i] = c.signum();
                let a = 0.5 * a_lim(&axis);
                cap = cap.min((2.0 * a * room.max(0.0)).sqrt() / c.abs());
            }
            cap
        };
        let v_lim = |d: &Vector3<f64>| {
            joints
                .map_or(v_cap, |j| v_cap.min(j.speed_along(d)))
                .min(face_speed(d))
        };
        let j_lim = |d: &Vector3<f64>| joints.map_or(j_max, |j| j_max.min(j.jerk_along(d)));
        let w = self.omega;
        let mut a = match target {
            Target::Track(p_sp, v_sp) => {
                // a* = omega² e + 2 omega (v_sp − v) = 2 omega (v_des − v) with
                // v_des = v_sp + (omega / 2) e; the pull towards the setpoint is capped at the
                // speed from which half the acceleration limit stops within |e|, so a far
                // setpoint is approached without overshoot.
                let e = p_sp - m.p;
                let dist = e.norm();
                let pull = if dist > 1e-12 {
                    e * ((0.5 * w).min((a_lim(&e) / dist).sqrt()))
                } else {
                    Vector3::zeros()
                };
                let v_des = v_sp + pull;
                (clamp_norm(v_des, v_lim(&v_des)) - m.v) * (2.0 * w)
            }
            // Brake along the velocity; the jerk limit below shapes it.
            Target::Stop => -m.v / dt,
        };
        a = clamp_norm(a, a_lim(&a));
        // Velocity: stay within the limit next step, and never accelerate outwards faster than
        // can be undone within the jerk limit before reaching it.
        let speed = m.v.norm();
        if speed > 1e-12 {
            let dir = m.v / speed;
            let out = a.dot(&dir);
            let room = (v_lim(&dir) - speed).max(0.0);
            // Taking an outward acceleration `a` back to zero at `j_max dt` per step adds about
            // `a²/(2 j) + 3 a dt / 2` of speed; keep that within the room left.
            let jd = j_lim(&dir);
            let h = 1.5 * dt;
            let max_out = jd * ((h * h + 2.0 * room / jd).sqrt() - h);
            if out > max_out {
                a -= dir * (out - max_out);
            }
        }
        let v_next = m.v + a * dt;
        let v_next_lim = v_lim(&v_next);
        if v_next.norm() > v_next_lim {
            let braking = (clamp_norm(v_next, v_next_lim) - m.v) / dt;
            a = clamp_norm(braking, a_lim(&braking));
        }
        // Never towards `no_approach` (a unit vector to a hand inside the guard distance): the
        // velocity's component towards it is braked away as fast as the limits allow.
        if let Some(u) = no_approach {
            let toward = (m.v + a * dt).dot(u);
            if toward > 0.0 {
                a -= u * (toward / dt).min(a_lim(u));
                a = clamp_norm(a, a_lim(&a));
            }
        }
        // Jerk.
        let da = a - m.a;
        let a = m.a + clamp_norm(da, j_lim(&da) * dt);
        let v = m.v + a * dt;
        // When stopping, land exactly at rest once the velocity is tiny.
        let (v, a) =
            if matches!(target, Target::Stop) && v.norm() < 1e-9 && m.a.norm() <= j_max * dt {
                (Vector3::zeros(), Vector3::zeros())
            } else {
                (v, a)
            };
        Motion {
            p: m.p + m.v * dt + a * (0.5 * dt * dt),
            v,
            a,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_inside_the_panda_limits() {
        assert!(Limits::BRIDGE_DEFAULT.within_panda(0.5));
        assert!(!Limits::PANDA.within_panda(0.1));
    }

    #[test]
    fn a_step_breaks_the_limits_by_finite_differences() {
        let l = Limits::BRIDGE_DEFAULT;
        let dt = 1e-3;
        let a = Motion::rest(Vector3::zeros());
        let mut b = a;
        b.p.x = 0.9 * l.v_max * dt;
        assert!(!l.broken_by(&a, &b, dt));
        b.p.x = 1.1 * l.v_max * dt;
        assert!(l.broken_by(&a, &b, dt), "velocity");
        let mut c = a;
        c.a.x = 1.1 * l.j_max * dt;
        assert!(l.broken_by(&a, &c, dt), "jerk");
        c.a.x = 0.9 * l.j_max * dt;
        assert!(!l.broken_by(&a, &c, dt));
        let mut d = a;
        d.a.y = 1.1 * l.a_max;
        let mut e = d;
        e.a.y = 1.1 * l.a_max;
        assert!(l.broken_by(&d, &e, dt), "acceleration");
    }

    #[test]
    fn a_teleporting_setpoint_is_followed_within_the_limits() {
        let f = SecondOrderFilter {
            omega: 30.0,
            limits: Limits::BRIDGE_DEFAULT,
        };
        let mut m = Motion::rest(Vector3::zeros());
        let goal = Vector3::new(0.3, -0.2, 0.1);
        let dt = 1e-3;
        let mut prev = m;
        for _ in 0..5000 {
            m = f.step(&m, Target::Track(goal, Vector3::zeros()), 1.0, dt);
            let l = f.limits;
            assert!(m.v.norm() <= l.v_max * (1.0 + 1e-6), "{}", m.v.norm());
            assert!(m.a.norm() <= l.a_max * (1.0 + 1e-9));
            assert!((m.a - prev.a).norm() / dt <= l.j_max * (1.0 + 1e-9));
            prev = m;
        }
        assert!((m.p - goal).norm() < 1e-6 && m.v.norm() < 1e-6);
    }
}
