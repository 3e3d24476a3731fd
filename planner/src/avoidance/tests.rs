//! The avoidance rules one by one.

use nalgebra::Vector3;
use panda::Workspace;
use panda::stopping_speed;

use super::evasion::Evasion;
use super::*;

fn still(mean: Vector3<f64>) -> HandPoint {
    HandPoint {
        mean,
        end: mean,
        radius: 0.0,
        velocity: Vector3::zeros(),
        horizon_s: 0.0,
        capsule: false,
    }
}

#[test]
fn graded_scale_is_continuous_in_the_progress() {
    let grev = [0.0, 1.0 / 6.0, 1.0 / 3.0, 0.5, 2.0 / 3.0, 5.0 / 6.0, 1.0];
    let a = [1.0, 1.0, 1.0, 0.1, 1.0, 1.0, 1.0];
    let mut prev = graded_speed_scale(&a, &grev, 0.0, 1.0, 0.5);
    assert_eq!(prev, 1.0, "far before the state: no effect");
    let mut min = 1.0f64;
    for i in 1..=1000 {
        let u = i as f64 / 1000.0;
        let s = graded_speed_scale(&a, &grev, u, 1.0, 0.5);
        assert!((s - prev).abs() < 0.02, "jump at u = {u}: {prev} → {s}");
        prev = s;
        min = min.min(s);
    }
    assert!(
        (min - 0.1).abs() < 1e-12,
        "the state's own value at its abscissa"
    );
    assert_eq!(prev, 1.0, "passed long ago: no effect");
}

#[test]
fn separation_scale_slows_only_motion_towards_the_hand() {
    let cfg = AvoidanceConfig::default();
    let x = Vector3::zeros();
    let v_path = Vector3::new(0.3, 0.0, 0.0);
    let ahead = [still(Vector3::new(0.17, 0.0, 0.0))];
    let beside = [still(Vector3::new(0.0, 0.15, 0.0))];
    let s_ahead = separation_scale(&ahead, &x, &v_path, &v_path, &cfg);
    assert!(s_ahead < 0.95 && s_ahead > 0.5, "{s_ahead}");
    // Moving across a hand 15 cm away: not slowed.
    assert_eq!(separation_scale(&beside, &x, &v_path, &v_path, &cfg), 1.0);
    // A hand inside the stop distance ahead: a full stop.
    let close = [still(Vector3::new(0.1, 0.0, 0.0))];
    assert_eq!(separation_scale(&close, &x, &v_path, &v_path, &cfg), 0.0);
    // ...but not when the path leads away from it.
    let behind = [still(Vector3::new(-0.1, 0.0, 0.0))];
    assert_eq!(separation_scale(&behind, &x, &v_path, &v_path, &cfg), 1.0);
    // Closer is slower.
    let nearer = [still(Vector3::new(0.15, 0.0, 0.0))];
    assert!(separation_scale(&nearer, &x, &v_path, &v_path, &cfg) < s_ahead);
}

#[test]
fn repulsion_across_a_moving_hand() {
    let hand = Vector3::zeros();
    let v = Vector3::new(1.3, 0.0, 0.0);
    // A point straight ahead of the hand: pushed up, not along the hand's motion.
    let d = repulsion_direction(&Vector3::new(0.2, 0.0, 0.0), &hand, &v, 0.3);
    assert!(d.dot(&v).abs() < 1e-12 && (d - Vector3::z()).norm() < 1e-12);
    // Slightly to the side: pushed to that side.
    let d = repulsion_direction(&Vector3::new(0.2, 0.05, 0.0), &hand, &v, 0.3);
    assert!((d - Vector3::y()).norm() < 1e-12, "{d}");
    // A still hand pushes radially.
    let d = repulsion_direction(&Vector3::new(0.2, 0.0, 0.0), &hand, &Vector3::zeros(), 0.3);
    assert!((d - Vector3::x()).norm() < 1e-12);
}

#[test]
fn evasion_steps_out_of_the_hands_path_and_comes_back() {
    let cfg = AvoidanceConfig::default();
    let ws = Workspace::default();
    let c = Vector3::new(0.5, 0.0, 0.3);
    let mut e = Evasion::default();
    // A hand 0.4 m away coming straight at the robot at 1.5 m/s.
    let mut hand = HandPoint {
        radius: 0.01,
        velocity: Vector3::new(0.0, -1.5, 0.0),
        ..still(c + Vector3::new(0.0, 0.4, 0.0))
    };
    let dt = 0.005;
    let mut t = 0.0;
    let mut min_gap = f64::INFINITY;
    while t < 0.4 {
        e.retarget(
            &c,
            &Vector3::zeros(),
            Some(&hand),
            &[],
            (1.0, 1.0),
            &cfg,
            &ws,
        );
        e.advance(&c, &Vector3::zeros(), dt, &cfg, &ws);
        hand.mean += hand.velocity * dt;
        t += dt;
        let robot = c + e.offset;
        min_gap = min_gap.min((robot - hand.mean).norm());
        assert!(e.velocity.norm() <= cfg.max_speed_mps + 1e-12);
        assert!(e.acceleration.norm() <= cfg.max_accel_mps2 + 1e-9);
    }
    // Across the hand's motion (up: the robot was on its line) and back along it, away
    // from the hand, clear of its path.
    assert!(
        e.offset.z > 0.15 && e.offset.y < 0.0 && e.offset.x.abs() < 1e-9,
        "{:?}",
        e.offset
    );
    assert!(min_gap > 0.12, "closest {min_gap}");
    // The hand stops where the robot was: the evasion ends but the offset holds while the
    // hand is near. It leaves: back on the path.
    hand.velocity = Vector3::zeros();
    e.retarget(
        &c,
        &Vector3::zeros(),
        Some(&hand),
        &[],
        (1.0, 1.0),
        &cfg,
        &ws,
    );
    assert!(!e.evading && e.target == e.offset);
    for _ in 0..600 {
        e.retarget(&c, &Vector3::zeros(), None, &[], (1.0, 1.0), &cfg, &ws);
        e.advance(&c, &Vector3::zeros(), dt, &cfg, &ws);
    }
    assert!(e.offset.norm() < 1e-3, "{:?}", e.offset);
}

/// The ready pose moving its flange at 0.8 m/s along +y, and a hand `d` from the forearm's
/// midpoint on the side that point moves to.
fn arm_case(
    d: f64,
) -> (
    ArmMotion,
    Vector3<f64>,
    Vector3<f64>,
    nalgebra::Matrix6x3<f64>,
    HandPoint,
) {
    let q = panda::kinematics::Joints::from_row_slice(&panda::Q_HOME);
    let (j, flange) = panda::kinematics::jacobian(&q);
    let m = panda::kinematics::elbow_held_map(&j).unwrap();
    let pose = panda::arm::ArmModel::default().place(&q);
    let v_path = Vector3::new(0.0, 0.8, 0.0);
    let dq = panda::kinematics::elbow_held_rates(&m, &v_path);
    let p = pose.segment_point(2, 0.5);
    let vp = pose.point_velocity(2, &p, &dq);
    let hand = still(p + vp.normalize() * d);
    let arm = ArmMotion {
        pose,
        dq_now: dq,
        dq_path: dq,
    };
    (arm, flange.translation.vector, v_path, m, hand)
}

#[test]
fn the_arm_rule_sees_a_hand_at_the_forearm_that_the_flange_rule_does_not() {
    let cfg = AvoidanceConfig::default();
    // The hand's sphere 0.05 m from the forearm's capsule, 1 cm beyond the stop gap.
    let (arm, x, v_path, _, hand) = arm_case(0.17);
    assert!((hand.mean - x).norm() > 0.3, "the flange is far");
    assert_eq!(separation_scale(&[hand], &x, &v_path, &v_path, &cfg), 1.0);
    let s = arm_separation_scale(&[hand], &arm, &v_path, &cfg);
    assert!(s > 0.0 && s < 1.0, "slowed: {s}");
    // Nearer, the gap (0.13 − 0.08 − 0.04) is inside the stop gap: a stop.
    let (arm, _, _, _, near) = arm_case(0.13);
    assert_eq!(arm_separation_scale(&[near], &arm, &v_path, &cfg), 0.0);
    // Moving the other way the forearm leaves the hand: not slowed.
    let back = ArmMotion {
        dq_now: -arm.dq_now,
        dq_path: -arm.dq_path,
        ..arm
    };
    assert_eq!(arm_separation_scale(&[near], &back, &(-v_path), &cfg), 1.0);
}

#[test]
fn the_arm_guard_brakes_only_what_brings_the_arm_closer() {
    let cfg = AvoidanceConfig::default();
    let (arm, _, v_path, m, hand) = arm_case(0.13);
    let mut v = v_path;
    let removed = arm_guard([&hand], &arm.pose, &m, &mut v, 0.04, &cfg);
    assert!(removed.norm() > 0.0);
    // What is left no longer moves the forearm's nearest point towards the hand.
    let c = arm.pose.closest(&hand.mean, cfg.hand_radius_m);
    let rates = panda::kinematics::elbow_held_rates(&m, &v);
    let toward = arm
        .pose
        .point_velocity(c.link, &c.surface_point, &rates)
        .dot(&c.normal);
    assert!(toward <= 1e-9, "{toward}");
    let mut away = -v_path;
    assert_eq!(
        arm_guard([&hand], &arm.pose, &m, &mut away, 0.04, &cfg),
        Vector3::zeros()
    );
    assert_eq!(away, -v_path);
}

#[test]
fn the_guard_brakes_the_approach_and_keeps_the_slide() {
    let hand = [still(Vector3::new(0.1, 0.0, 0.0))];
    let x = Vector3::zeros();
    // Inside the guard distance: no approach at all, the motion across is kept.
    let mut v = Vector3::new(2.0, 2.0, 0.0);
    guard(&hand, &x, &mut v, 0.17, 2.5, 0.1);
    assert!((v - Vector3::new(0.0, 2.0, 0.0)).norm() < 1e-12);
    // Moving away is untouched.
    let mut away = Vector3::new(-1.0, 0.0, 0.0);
    assert_eq!(
        guard(&hand, &x, &mut away, 0.17, 2.5, 0.1),
        Vector3::zeros()
    );
    // Further out, the approach is limited to the speed that stops at the guard distance.
    let far = [still(Vector3::new(0.3, 0.0, 0.0))];
    let mut v2 = Vector3::x();
    guard(&far, &x, &mut v2, 0.17, 2.5, 0.1);
    assert!((v2.x - stopping_speed(0.13, 2.5, 0.0)).abs() < 1e-12);
    // Integrated towards a still hand, the command stops at the guard distance.
    let mut p = Vector3::zeros();
    let mut vel = Vector3::new(0.5, 0.0, 0.0);
    for _ in 0..2000 {
        let mut v = vel;
        guard(&far, &p, &mut v, 0.17, 2.5, 0.1);
        p += v * 0.001;
        vel = Vector3::new(0.5, 0.0, 0.0);
    }
    assert!((0.3 - p.x - 0.17).abs() < 0.005, "{}", p.x);
}

/// The layer with every rule on but `off`, after [`Avoidance::prepare`] on `obstacles`.
fn layer(off: Option<&str>, obstacles: &[crate::ObstaclePoint]) -> Avoidance {
    let mut cfg = AvoidanceConfig {
        evade: true,
        ..AvoidanceConfig::default()
    };
    if let Some(name) = off {
        let flag = match name {
            "graded" => &mut cfg.graded,
            "cov_cap" => &mut cfg.cov_cap,
            "stop_rule" => &mut cfg.stop_rule,
            "unseen_region" => &mut cfg.unseen_region,
            "across" => &mut cfg.across,
            "evade" => &mut cfg.evade,
            "bypass" => &mut cfg.bypass,
            "guard" => &mut cfg.guard,
            "arm" => &mut cfg.arm,
            "arm_guard" => &mut cfg.arm_guard,
            _ => unreachable!(),
        };
        *flag = false;
    }
    let mut a = Avoidance::new(cfg, 8);
    a.prepare(obstacles);
    a
}

fn point(
    mean: Vector3<f64>,
    velocity: Vector3<f64>,
    sigma: f64,
    age_s: f64,
) -> crate::ObstaclePoint {
    crate::ObstaclePoint {
        mean,
        cov: nalgebra::Matrix3::identity() * sigma * sigma,
        velocity,
        horizon_s: 0.0,
        age_s,
        capsule: None,
    }
}

/// What each rule decides in one situation built for it; `None` where it does not apply.
#[derive(Debug, PartialEq)]
struct Decisions {
    graded: Option<f64>,
    cov_cap: f64,
    across: Option<f64>,
    unseen_radius: f64,
    stop_rule: f64,
    arm: f64,
    evade: f64,
    bypass: f64,
    guard: f64,
    arm_guard: f64,
}

fn decide(off: Option<&str>) -> Decisions {
    let dt = 0.005;
    let x = Vector3::new(0.5, 0.0, 0.3);
    let v = Vector3::new(0.0, 0.3, 0.0);
    // Eq. (5)/(8) hooks with a hand seen poorly (5 cm).
    let seen = point(
        x + Vector3::new(0.0, 0.12, 0.0),
        Vector3::zeros(),
        0.05,
        0.0,
    );
    let a = layer(off, &[seen]);
    let graded = a.alpha_hat(&[1.0, 0.1, 1.0], &[0.0, 0.5, 1.0], 0.45);
    let cov_cap = a.covariance(&seen)[(0, 0)];
    let across = a.repulsion_across();
    // A hand unseen for 0.4 s: its region (A4).
    let a = layer(off, &[point(x, Vector3::zeros(), 0.005, 0.4)]);
    let unseen_radius = a.hand[0].radius;
    // A still hand 12 cm ahead along the path: the flange's stopping rule (A3).
    let mut a = layer(off, &[seen]);
    let stop_rule = a.separation(None, &x, &v, &v, false).0;
    // A hand 0.13 m from the forearm where the arm's motion leads: the arm's rule (A9).
    let (arm, flange, v_path, _, hand) = arm_case(0.13);
    let q = panda::Q_HOME;
    let _ = arm;
    let mut a = layer(off, &[point(hand.mean, Vector3::zeros(), 0.005, 0.0)]);
    let alpha_arm = a.separation(Some(&q), &flange, &v_path, &v_path, false).1;
    // ...and the arm's guard (A10) on the command that moves the forearm towards it.
    let (_, v_out, _) = a.command(flange, v_path, Vector3::zeros(), &flange, &v_path, 1.0, dt);
    let arm_guard = v_out.norm();
    // A hand coming at the command at 1.5 m/s: the evasion's offset (A6).
    let coming = point(
        x + Vector3::new(0.0, 0.0, 0.4),
        Vector3::new(0.0, 0.0, -1.5),
        0.005,
        0.0,
    );
    let mut a = layer(off, &[coming]);
    a.command(
        x,
        Vector3::zeros(),
        Vector3::zeros(),
        &x,
        &Vector3::x(),
        1.0,
        dt,
    );
    let evade = a.evasion.target.norm();
    // A still hand 10 cm beside the path: the bypass's offset (A7).
    let beside = point(
        x + Vector3::new(0.0, 0.1, 0.0),
        Vector3::zeros(),
        0.005,
        0.0,
    );
    let mut a = layer(off, &[beside]);
    a.command(
        x,
        Vector3::zeros(),
        Vector3::zeros(),
        &x,
        &Vector3::x(),
        1.0,
        dt,
    );
    let bypass = a.evasion.target.norm();
    // A still hand 10 cm ahead of a command moving at it: the flange's guard (A8).
    let ahead = point(
        x + Vector3::new(0.1, 0.0, 0.0),
        Vector3::zeros(),
        0.005,
        0.0,
    );
    let mut a = layer(off, &[ahead]);
    let (_, v_out, _) = a.command(
        x,
        Vector3::new(0.2, 0.0, 0.0),
        Vector3::zeros(),
        &x,
        &Vector3::x(),
        1.0,
        dt,
    );
    let guard = v_out.x;
    Decisions {
        graded,
        cov_cap,
        across,
        unseen_radius,
        stop_rule,
        arm: alpha_arm,
        evade,
        bypass,
        guard,
        arm_guard,
    }
}

#[test]
fn every_rule_switches_off_on_its_own_and_only_itself() {
    let on = decide(None);
    // With every rule on, each one acts in its situation.
    assert!(on.graded.is_some_and(|g| g < 0.5), "{on:?}");
    assert!(on.cov_cap < 0.05 * 0.05 && on.across.is_some(), "{on:?}");
    assert!(
        on.unseen_radius > 0.1 && on.stop_rule < 1.0 && on.arm == 0.0,
        "{on:?}"
    );
    assert!(on.evade > 0.1 && on.bypass > 0.05, "{on:?}");
    assert!(on.guard < 0.2 && on.arm_guard < 0.8, "{on:?}");
    let paper = |name: &str, d: &Decisions| match name {
        "graded" => d.graded.is_none(),
        "cov_cap" => (d.cov_cap - 0.05 * 0.05).abs() < 1e-15,
        "across" => d.across.is_none(),
        "unseen_region" => d.unseen_radius < 0.01,
        "stop_rule" => d.stop_rule == 1.0,
        "arm" => d.arm == 1.0,
        "evade" => d.evade == 0.0,
        "bypass" => d.bypass == 0.0,
        "guard" => d.guard == 0.2,
        "arm_guard" => (d.arm_guard - 0.8).abs() < 1e-12,
        _ => unreachable!(),
    };
    let names = [
        "graded",
        "cov_cap",
        "across",
        "unseen_region",
        "stop_rule",
        "arm",
        "evade",
        "bypass",
        "guard",
        "arm_guard",
    ];
    for off in names {
        let d = decide(Some(off));
        assert!(paper(off, &d), "{off} off: {d:?}");
        for other in names.iter().filter(|n| **n != off) {
            // The others keep deciding as they did (the flange's guard also guards a command
            // the arm's guard no longer slows, so that pair is let be).
            if (off, *other) == ("arm_guard", "guard") || (off, *other) == ("guard", "arm_guard") {
                continue;
            }
            assert!(!paper(other, &d), "{off} off also switched {other}: {d:?}");
        }
    }
    // And the master switch: everything off.
    let mut a = Avoidance::new(AvoidanceConfig::off(), 4);
    let p = point(Vector3::new(0.5, 0.1, 0.3), Vector3::zeros(), 0.05, 1.0);
    a.prepare(&[p]);
    assert!(!a.sees_hand() && a.alpha_hat(&[0.0], &[0.0], 0.0).is_none());
    assert_eq!(a.covariance(&p), p.cov);
    assert!(a.repulsion_across().is_none());
}

/// A body capsule (a forearm, 0.3 m long) lying across the forearm's path at `d` from it, its
/// ends 0.15 m to either side of the point it passes: neither end is near.
fn capsule_across(d: f64, moving: Vector3<f64>) -> (ArmMotion, Vector3<f64>, HandPoint) {
    let (arm, _, v_path, _, h) = arm_case(d);
    let p = arm.pose.segment_point(2, 0.5);
    let toward = (h.mean - p).normalize();
    // Across both the approach and the forearm's axis.
    let (a, b) = arm.pose.segments[2];
    let side = toward.cross(&(b - a)).normalize();
    let c = HandPoint {
        mean: h.mean + side * 0.15,
        end: h.mean - side * 0.15,
        velocity: moving,
        capsule: true,
        ..h
    };
    (arm, v_path, c)
}

#[test]
fn the_arm_rule_sees_a_body_capsule_whose_ends_are_far() {
    let cfg = AvoidanceConfig::default();
    let (arm, v_path, c) = capsule_across(0.13, Vector3::zeros());
    // Its ends alone (points) are far enough: not slowed.
    let ends = [
        HandPoint {
            capsule: false,
            end: c.mean,
            ..c
        },
        HandPoint {
            capsule: false,
            mean: c.end,
            ..c
        },
    ];
    assert_eq!(arm_separation_scale(&ends, &arm, &v_path, &cfg), 1.0);
    // The capsule between them lies inside the stop gap: a stop.
    assert_eq!(arm_separation_scale(&[c], &arm, &v_path, &cfg), 0.0);
    // And the arm guard brakes the approach to it.
    let (_, _, _, m, _) = arm_case(0.13);
    let mut v = v_path;
    let removed = arm_guard([&c], &arm.pose, &m, &mut v, 0.04, &cfg);
    assert!(removed.norm() > 0.0, "{removed}");
}

#[test]
fn a_body_capsule_closing_in_slows_the_arm_earlier_than_a_still_one() {
    let cfg = AvoidanceConfig::default();
    let (arm, v_path, still_c) = capsule_across(0.30, Vector3::zeros());
    let toward_arm = -(still_c.nearest(&arm.pose.segment_point(2, 0.5))
        - arm.pose.segment_point(2, 0.5))
    .normalize();
    let (_, _, moving) = capsule_across(0.30, toward_arm * 0.8);
    let s_still = arm_separation_scale(&[still_c], &arm, &v_path, &cfg);
    let s_moving = arm_separation_scale(&[moving], &arm, &v_path, &cfg);
    assert!(s_moving < s_still, "moving {s_moving} vs still {s_still}");
    // One moving away is not worse than the still one.
    let (_, _, away) = capsule_across(0.30, -toward_arm * 0.8);
    assert_eq!(arm_separation_scale(&[away], &arm, &v_path, &cfg), s_still);
}

#[test]
fn prepare_widens_a_body_capsule_by_its_part_beyond_the_hand() {
    let mut o = point(Vector3::zeros(), Vector3::zeros(), 0.0, 0.0);
    o.capsule = Some(crate::BodySegment {
        end: Vector3::new(0.3, 0.0, 0.0),
        radius: 0.15,
    });
    let a = layer(None, &[o]);
    let h = a.hand[0];
    let cfg = AvoidanceConfig::default();
    assert!(h.capsule && h.end == Vector3::new(0.3, 0.0, 0.0));
    assert!(
        (h.radius - (0.15 - cfg.hand_radius_m)).abs() < 1e-12,
        "{}",
        h.radius
    );
    // Evasion keeps to the hand's point: there is none here.
    assert!(a.hand.iter().all(|h| h.capsule));
}

#[test]
fn after_a_halt_the_robot_moves_only_once_the_rules_have_allowed_it_for_restart_s() {
    let cfg = AvoidanceConfig::default();
    assert_eq!(cfg.restart_s, 0.2);
    let mut a = Avoidance::new(cfg, 8);
    let dt = 0.005;
    // Nobody seen: no wait.
    a.prepare(&[]);
    assert_eq!(a.restart_after_stop(0.0, dt), 0.0);
    assert_eq!(a.restart_after_stop(0.7, dt), 0.7);
    a.prepare(&[point(
        Vector3::new(0.5, 0.0, 0.3),
        Vector3::zeros(),
        0.003,
        0.0,
    )]);
    assert_eq!(
        a.restart_after_stop(0.7, dt),
        0.7,
        "not halted: as the rules say"
    );
    assert_eq!(a.restart_after_stop(0.0, dt), 0.0);
    // The rules allow motion again, with a break: the wait starts over.
    let mut held = 0;
    for k in 0..200 {
        let rule = if k == 20 { 0.0 } else { 0.6 };
        if a.restart_after_stop(rule, dt) == 0.0 {
            held += 1;
        } else {
            break;
        }
    }
    // 20 steps, the break, then 0.2 s (40 steps) less the step that releases it.
    assert_eq!(held, 20 + 1 + 39, "{held}");
    assert_eq!(a.restart_after_stop(0.6, dt), 0.6);
    // The person gone mid-wait: motion at once.
    assert_eq!(a.restart_after_stop(0.0, dt), 0.0);
    a.prepare(&[]);
    assert_eq!(a.restart_after_stop(1.0, dt), 1.0);
}
