//! The shield's guarantee, by test: random arm states and random planner commands against
//! random people (hands, forearms, upper arms, torsos, heads placed around the arm, with an age
//! and an estimate error), and for every command the shield accepts, random motions of every
//! body part within its speed bound — darts at the arm, sweeps, random reaches — from where it
//! really was when it was measured. The robot is then followed along exactly the braking
//! trajectory the shield verified, at 1 ms (its joints integrated at 1 ms, finer than the
//! shield's slices), and every millisecond is checked:
//!
//! * SSM: no contact while the robot moves (its flange faster than 1 mm/s);
//! * PFL: no contact with the head, nor where the arm comes down (faster than 2 cm/s) over the
//!   table with less room than the part is thick plus the clearance (a clamp), while it moves;
//!   and no contact
//!   with more kinetic energy than the part's limit (`½ vᵀ Λ v` at the contact point, with the
//!   inertia at that instant's configuration).
//!
//! A control with the people moving faster than the bound the shield assumes shows that the
//! check finds contacts when the assumption is broken (so the test can fail).

use body::{Body, Capsule, Part};
use nalgebra::Vector3;
use panda::arm::{ArmModel, ArmPose, FRANKA_HAND};
use panda::dynamics::{Dynamics, Payload};
use panda::kinematics::{Joints, elbow_held_map, elbow_held_rates, flange_pose, jacobian};
use panda::{Q_HOME, Q_MAX, Q_MIN};
use robot_bridge::shield::{PersonIn, Shield, ShieldConfig, ShieldMode};
use robot_bridge::{Limits, Motion, SecondOrderFilter, Target};

/// splitmix64: a deterministic generator for the cases.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn unit(&mut self) -> Vector3<f64> {
        loop {
            let v = Vector3::new(
                self.uniform(-1.0, 1.0),
                self.uniform(-1.0, 1.0),
                self.uniform(-1.0, 1.0),
            );
            let n = v.norm();
            if n > 0.1 && n <= 1.0 {
                return v / n;
            }
        }
    }
    fn ball(&mut self, r: f64) -> Vector3<f64> {
        self.unit() * r * self.uniform(0.0, 1.0).cbrt()
    }
}

const BRAKE: Limits = Limits {
    v_max: 1.7,
    a_max: 5.0,
    j_max: 1000.0,
};

/// The robot along the verified trajectory, one entry per millisecond: the arm, the joints,
/// the joint rates and the flange speed.
struct Robot {
    poses: Vec<ArmPose>,
    q: Vec<Joints>,
    dq: Vec<Joints>,
    speed: Vec<f64>,
}

fn follow(model: &ArmModel, q0: &[f64; 7], current: &Motion, cand: &Motion) -> Option<Robot> {
    let f = SecondOrderFilter {
        omega: 40.0,
        limits: BRAKE,
    };
    let mut q = Joints::from_row_slice(q0);
    let mut p = flange_pose(&q).translation.vector;
    let mut m = *cand;
    let map0 = elbow_held_map(&jacobian(&q).0)?;
    let mut out = Robot {
        poses: vec![model.place(&q)],
        q: vec![q],
        dq: vec![elbow_held_rates(&map0, &current.v)],
        speed: vec![current.v.norm()],
    };
    for _ in 0..1000 {
        let (j, _) = jacobian(&q);
        let map = elbow_held_map(&j)?;
        let dq = elbow_held_rates(&map, &((m.p - p) / 1e-3));
        q += dq * 1e-3;
        p = m.p;
        out.poses.push(model.place(&q));
        out.q.push(q);
        out.dq.push(dq);
        out.speed.push(m.v.norm());
        if m.v == Vector3::zeros() && m.a == Vector3::zeros() {
            return Some(out);
        }
        m = f.step(&m, Target::Stop, 1.0, 1e-3);
    }
    None
}

const PARTS: [(Part, f64); 5] = [
    (Part::RightHand, 0.12),
    (Part::RightForearm, 0.26),
    (Part::LeftUpperArm, 0.30),
    (Part::Torso, 0.50),
    (Part::Head, 0.0),
];

/// A random person of 1–4 capsules, the nearest within `reach` of a random point of the arm.
fn person(rng: &mut Rng, arm: &ArmPose) -> Body {
    let mut b = Body::EMPTY;
    let n = 1 + (rng.next() % 4) as usize;
    for _ in 0..n {
        let (part, len) = PARTS[(rng.next() % PARTS.len() as u64) as usize];
        let link = (rng.next() % 6) as usize;
        let anchor = arm.segment_point(link, rng.uniform(0.0, 1.0));
        let centre =
            anchor + rng.unit() * (arm.radius[link] + part.radius() + rng.uniform(0.0, 0.7));
        let axis = rng.unit() * len * 0.5;
        let mut c = Capsule::new(part, centre - axis, centre + axis, part.radius());
        c.velocity = rng.unit() * rng.uniform(0.0, 1.0);
        b.push(c);
    }
    b
}

/// One motion of one capsule's ends: position at `t` after the measurement.
#[derive(Clone, Copy)]
enum Kind {
    /// Straight at `dir` at full speed.
    Dart(Vector3<f64>),
    /// A random fixed direction at full speed.
    Sweep(Vector3<f64>),
    /// A new random direction every `every` seconds, at 50–100 % of the bound.
    Reach(u64, f64),
}

fn motion_at(kind: Kind, speed: f64, t: f64) -> Vector3<f64> {
    match kind {
        Kind::Dart(d) | Kind::Sweep(d) => d * speed * t,
        Kind::Reach(seed, every) => {
            let mut rng = Rng(seed);
            let mut x = Vector3::zeros();
            let mut left = t;
            while left > 0.0 {
                let h = left.min(every);
                x += rng.unit() * speed * rng.uniform(0.5, 1.0) * h;
                left -= h;
            }
            x
        }
    }
}

#[derive(Default, Debug)]
struct Tally {
    states: u64,
    accepted: u64,
    motions: u64,
    /// Motions that came within 6 cm of the arm while it moved.
    close: u64,
    contacts_moving: u64,
    pfl_contacts: u64,
    over_limit: u64,
    /// The largest energy over its limit seen (J over J), and the part.
    worst: (f64, Option<Part>, bool),
}

/// Random states in `mode` until the shield has accepted `n` commands, `per_state` motions
/// each; people move at `speed_factor` × the shield's bounds.
fn run(mode: ShieldMode, n: u64, per_state: u64, speed_factor: f64, seed: u64) -> Tally {
    let mut rng = Rng(seed);
    let model = ArmModel::with(FRANKA_HAND);
    let dynamics = Dynamics::default();
    let cfg = ShieldConfig {
        enabled: true,
        mode,
        braking_decel: BRAKE.a_max,
        braking_jerk: BRAKE.j_max,
        ..ShieldConfig::default()
    };
    let filter = SecondOrderFilter {
        omega: 40.0,
        limits: Limits::BRIDGE_DEFAULT,
    };
    let mut tally = Tally::default();
    let now = 10.0;
    while tally.accepted < n {
        // The arm near the ready pose, moving; the planner's command anywhere near.
        let mut q = Q_HOME;
        for (i, v) in q.iter_mut().enumerate() {
            *v = (*v + rng.uniform(-0.6, 0.6)).clamp(Q_MIN[i] + 0.1, Q_MAX[i] - 0.1);
        }
        let qj = Joints::from_row_slice(&q);
        if elbow_held_map(&jacobian(&qj).0).is_none() {
            continue;
        }
        let p = flange_pose(&qj).translation.vector;
        let current = Motion {
            p,
            v: rng.unit() * rng.uniform(0.0, 0.6),
            a: rng.unit() * rng.uniform(0.0, 2.0),
        };
        let target = p + rng.ball(0.4);
        let cand = filter.step(
            &current,
            Target::Track(target, rng.unit() * rng.uniform(0.0, 0.5)),
            1.0,
            1e-3,
        );
        let arm0 = model.place(&qj);
        let body = person(&mut rng, &arm0);
        let age = rng.uniform(0.0, 0.1);
        let stamp = now - rng.uniform(0.0, 0.02);
        // What the estimate says: the measured capsules moved on by their velocity for their
        // age (the shield moves them back).
        let mut estimate = body;
        for c in estimate.capsules_mut() {
            c.a += c.velocity * age;
            c.b += c.velocity * age;
        }
        let mut shield = Shield::new(cfg, model, Payload::FRANKA_HAND, p);
        shield.observe(Some(&PersonIn {
            body: &estimate,
            stamp,
            age_s: age,
            fresh: true,
        }));
        tally.states += 1;
        if shield
            .verify(now, &current, &cand, &BRAKE, Some(&q))
            .is_err()
        {
            continue;
        }
        let Some(robot) = follow(&model, &q, &current, &cand) else {
            continue;
        };
        tally.accepted += 1;
        // Seconds from the true measurement to the bridge's now (up to `latency_s` more than
        // the stamps say).
        let since = now - (stamp - age) + rng.uniform(0.0, cfg.latency_s);
        for _ in 0..per_state {
            tally.motions += 1;
            // Each capsule's two ends move on their own (any point between them then moves
            // no faster than the bound): from within the measurement error of the measured
            // capsule.
            let moves: Vec<[(Vector3<f64>, Kind); 2]> = body
                .capsules()
                .iter()
                .map(|c| {
                    let mid = (c.a + c.b) * 0.5;
                    let toward = (robot.poses[0].closest(&mid, 0.0).axis_point - mid).normalize();
                    let kind = |rng: &mut Rng| match rng.next() % 10 {
                        0..=3 => Kind::Dart(toward),
                        4..=6 => Kind::Sweep(rng.unit()),
                        _ => Kind::Reach(rng.next(), rng.uniform(0.02, 0.08)),
                    };
                    let err = cfg.measurement_error_m;
                    [
                        (rng.ball(err), kind(&mut rng)),
                        (rng.ball(err), kind(&mut rng)),
                    ]
                })
                .collect();
            let mut close = false;
            for (k, pose) in robot.poses.iter().enumerate() {
                let moving = robot.speed[k] > 1e-3 || k == 0;
                let t = since + k as f64 * 1e-3;
                for (c, m) in body.capsules().iter().zip(&moves) {
                    let v = cfg.speed_mps.of(c.part) * speed_factor;
                    let a = c.a + m[0].0 + motion_at(m[0].1, v, t);
                    let b = c.b + m[1].0 + motion_at(m[1].1, v, t);
                    let now_c = Capsule::new(c.part, a, b, c.radius);
                    let contact = pose.closest_capsule(&now_c);
                    if moving && contact.arm.gap < 0.06 {
                        close = true;
                    }
                    if !(moving && contact.arm.gap <= 0.0) {
                        continue;
                    }
                    match mode {
                        ShieldMode::Ssm => tally.contacts_moving += 1,
                        ShieldMode::Pfl => {
                            tally.pfl_contacts += 1;
                            let link = contact.arm.link;
                            let (ra, rb) = pose.segments[link];
                            let prev = &robot.poses[k.saturating_sub(1)].segments[link];
                            // Pushing down faster than 2 cm/s.
                            let descends = (ra.z - prev.0.z).min(rb.z - prev.1.z) < -0.02e-3;
                            let clamp = descends
                                && ra.z.min(rb.z) - pose.radius[link] - cfg.table_z_m
                                    < 2.0 * c.radius + cfg.clamp_clearance_m;
                            let x = contact.arm.surface_point;
                            let vp = pose.point_velocity(link, &x, &robot.dq[k]);
                            let mm = dynamics.mass_matrix(&robot.q[k]);
                            let inv = dynamics
                                .inverse_inertia_at(&robot.q[k], &mm, model.capsules[link].body, &x)
                                .expect("positive definite");
                            // The energy along the contact's normal (ISO/TS 15066's transient
                            // contact): ½ (v·n)² / (nᵀ Λ⁻¹ n).
                            let n = contact.arm.normal;
                            let mobility = n.dot(&(inv * n));
                            let e = if mobility > 1e-9 {
                                0.5 * vp.dot(&n).max(0.0).powi(2) / mobility
                            } else {
                                0.0
                            };
                            // Where the robot may not be in contact at all, any speed is too much.
                            let limit = if c.part == Part::Head || clamp {
                                0.0
                            } else {
                                cfg.energy_limit_j.of(c.part)
                            };
                            if e > limit && robot.speed[k] > 1e-3 {
                                tally.over_limit += 1;
                                let r = if limit > 0.0 {
                                    e / limit
                                } else {
                                    f64::INFINITY
                                };
                                if r > tally.worst.0 || tally.worst.1.is_none() {
                                    tally.worst = (r, Some(c.part), clamp);
                                }
                            }
                        }
                    }
                }
            }
            tally.close += close as u64;
        }
    }
    tally
}

#[test]
fn ssm_no_contact_while_the_robot_moves_over_100k_person_motions() {
    let t = run(ShieldMode::Ssm, 4000, 25, 1.0, 1);
    eprintln!("ssm: {t:?}");
    assert!(
        t.motions >= 100_000,
        "at least 10⁵ motions against accepted commands: {t:?}"
    );
    // Most random commands near a person are refused, but not all.
    assert!(t.states > t.accepted && t.accepted > 0);
    // Not vacuous: many motions came within 6 cm of the moving arm.
    assert!(t.close > 300, "{t:?}");
    assert_eq!(t.contacts_moving, 0, "{t:?}");
}

#[test]
fn pfl_no_contact_above_the_energy_limits() {
    let t = run(ShieldMode::Pfl, 4000, 25, 1.0, 2);
    eprintln!("pfl: {t:?}");
    assert!(t.motions >= 100_000, "{t:?}");
    // PFL lets the robot move where the person can reach it: contacts happen, below the limits.
    assert!(t.pfl_contacts > 0, "{t:?}");
    assert_eq!(t.over_limit, 0, "{t:?}");
}

#[test]
fn people_faster_than_the_bound_break_the_guarantee() {
    // The control: the same check finds contacts when the people move at three times the
    // speed the shield assumes.
    let t = run(ShieldMode::Ssm, 500, 25, 3.0, 3);
    eprintln!("control: {t:?}");
    assert!(t.contacts_moving > 0, "{t:?}");
}

#[test]
fn an_estimate_without_a_finite_age_is_not_taken_as_fresh() {
    // A hand 0.6 m from the arm, measured at t = 0; at t = 1 s an estimate of the same place
    // arrives whose age is not a number. Taken as measured then, the command would pass; the
    // shield keeps the person measured at 0, grown by 2 m/s × 1 s, and refuses it.
    let q = Q_HOME;
    let model = ArmModel::with(FRANKA_HAND);
    let p = flange_pose(&Joints::from_row_slice(&q)).translation.vector;
    let current = Motion {
        p,
        v: Vector3::new(0.0, 0.2, 0.0),
        a: Vector3::zeros(),
    };
    let cand = SecondOrderFilter {
        omega: 40.0,
        limits: Limits::BRIDGE_DEFAULT,
    }
    .step(&current, Target::Track(p, current.v), 1.0, 1e-3);
    let hand = p + Vector3::new(0.6, 0.0, 0.0);
    let body = Body::sphere(Part::RightHand, hand, 0.05);
    let seen = |age_s: f64, stamp: f64| PersonIn {
        body: &body,
        stamp,
        age_s,
        fresh: true,
    };
    let cfg = ShieldConfig {
        braking_decel: BRAKE.a_max,
        braking_jerk: BRAKE.j_max,
        ..ShieldConfig::default()
    };
    let mut fresh = Shield::new(cfg, model, Payload::FRANKA_HAND, p);
    fresh.observe(Some(&seen(0.0, 1.0)));
    assert!(fresh.verify(1.0, &current, &cand, &BRAKE, Some(&q)).is_ok());
    let mut s = Shield::new(cfg, model, Payload::FRANKA_HAND, p);
    s.observe(Some(&seen(0.0, 0.0)));
    s.observe(Some(&seen(f64::NAN, 1.0)));
    assert!(s.verify(1.0, &current, &cand, &BRAKE, Some(&q)).is_err());
}
