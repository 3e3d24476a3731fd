//! Watchdog: stale setpoints or a stale obstacle stream bring the robot to a controlled stop
//! within the limits, in the time and distance the limits allow, and motion resumes smoothly
//! when fresh data returns. Plus: the bridge cycle allocates nothing.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use nalgebra::Vector3;
use robot_bridge::{Backend, Bridge, BridgeConfig, Limits, Mode, ObstacleIn, SetpointIn};
use sim_robot::{PandaConfig, SimBackend};

struct Counting;
thread_local! {
    static COUNT: Cell<u64> = const { Cell::new(0) };
}
// SAFETY: defers to the system allocator; only counts calls made on this thread.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        COUNT.with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        COUNT.with(|c| c.set(c.get() + 1));
        unsafe { System.realloc(p, l, n) }
    }
}
#[global_allocator]
static GLOBAL: Counting = Counting;

const DT: f64 = 1e-3;

/// The bridge's defaults without the shield: for what the filter, the watchdog and the monitor
/// do on their own.
fn no_shield() -> BridgeConfig {
    BridgeConfig {
        shield: robot_bridge::ShieldConfig {
            enabled: false,
            ..Default::default()
        },
        ..BridgeConfig::default()
    }
}

/// Drive at constant velocity `v` along y through the middle of the workspace; then cut the
/// chosen stream and measure the stop: the speed, the time and distance to rest, and the
/// deceleration and jerk the joints allowed along the motion when the stream was cut.
fn stop_after_cut(cut_setpoints: bool) -> (f64, f64, f64, f64, f64) {
    let mut robot = SimBackend::new(PandaConfig::default());
    let start_m = robot.read().unwrap();
    let start = start_m.pose;
    let mut q = start_m.q;
    // The watchdog's own stop: the shield (which would brake a stale stream its own way) off.
    let mut bridge = Bridge::new(no_shield(), &start).unwrap();
    let lim = bridge.config().limits;
    // Go to the start of the line first.
    let a = Vector3::new(0.45, -0.3, 0.3);
    let mut t = 0.0;
    for _ in 0..3000 {
        t += DT;
        let out = *bridge.cycle(
            t,
            Some(&SetpointIn {
                stamp: t,
                position: a,
                velocity: Vector3::zeros(),
            }),
            Some(&ObstacleIn {
                stamp: t,
                hand: None,
                body: body::Body::EMPTY,
                age_s: 0.0,
            }),
            Some(&q),
            DT,
        );
        q = robot.write(&out.o_t_ee).unwrap().q;
    }
    let v = Vector3::new(0.0, 0.25, 0.0);
    let mut sp = a;
    for _ in 0..2000 {
        t += DT;
        sp += v * DT;
        let out = *bridge.cycle(
            t,
            Some(&SetpointIn {
                stamp: t,
                position: sp,
                velocity: v,
            }),
            Some(&ObstacleIn {
                stamp: t,
                hand: None,
                body: body::Body::EMPTY,
                age_s: 0.0,
            }),
            Some(&q),
            DT,
        );
        q = robot.write(&out.o_t_ee).unwrap().q;
    }
    let v0 = bridge.last().motion.v.norm();
    assert!((v0 - 0.25).abs() < 0.005, "cruising at {v0}");
    let map = bridge.joint_map().expect("joint-aware");
    let a_eff = lim.a_max.min(map.acceleration_along(&v));
    let j_eff = lim.j_max.min(map.jerk_along(&v));
    let mut fired = None;
    let mut last = bridge.last().motion;
    for k in 0..3000 {
        t += DT;
        let spi = (!cut_setpoints).then(|| {
            sp += v * DT;
            SetpointIn {
                stamp: t,
                position: sp,
                velocity: v,
            }
        });
        let obs = cut_setpoints.then_some(ObstacleIn {
            stamp: t,
            hand: None,
            body: body::Body::EMPTY,
            age_s: 0.0,
        });
        let out = *bridge.cycle(t, spi.as_ref(), obs.as_ref(), Some(&q), DT);
        q = robot
            .write(&out.o_t_ee)
            .expect("the stop stays within the robot's limits")
            .q;
        let m = out.motion;
        assert!(m.v.norm() <= lim.v_max * (1.0 + 1e-6) && m.a.norm() <= lim.a_max * (1.0 + 1e-9));
        assert!((m.a - last.a).norm() / DT <= lim.j_max * (1.0 + 1e-9));
        last = m;
        if fired.is_none() && out.mode != Mode::Tracking {
            fired = Some((k, m.p));
        }
        if let Some((k0, p0)) = fired
            && m.v.norm() == 0.0
        {
            return (v0, (k - k0) as f64 * DT, (m.p - p0).norm(), a_eff, j_eff);
        }
    }
    panic!("never stopped");
}

#[test]
fn stale_streams_stop_the_robot_within_what_the_limits_allow() {
    let lim = Limits::BRIDGE_DEFAULT;
    for cut_setpoints in [true, false] {
        let (v0, time, dist, a, j) = stop_after_cut(cut_setpoints);
        assert!(a <= lim.a_max && j <= lim.j_max);
        // Braking at the deceleration the joints allow (at most a_max) with jerk-limited
        // ramps: v/a + a/j, and v²/(2a) + v a/j (10 % for the change of configuration).
        let t_bound = 1.1 * (v0 / a + a / j) + 0.01;
        let d_bound = 1.1 * (v0 * v0 / (2.0 * a) + v0 * a / j) + 0.002;
        eprintln!("stop from {v0} m/s at {a:.2} m/s², {j:.0} m/s³: {time} s, {dist} m");
        assert!(time <= t_bound, "stop took {time} s > {t_bound} s");
        assert!(dist <= d_bound, "stop took {dist} m > {d_bound} m");
    }
}

#[test]
fn motion_resumes_smoothly_and_the_cycle_allocates_nothing() {
    let mut robot = SimBackend::new(PandaConfig::default());
    let start_m = robot.read().unwrap();
    let start = start_m.pose;
    let mut q = start_m.q;
    // The monitor and the shield on, and a person tracked far from the robot (the hand 1.6 m
    // out, the body inferred around it): the monitor and the guard measure all twelve capsules
    // every cycle, and the shield verifies every command's brake against them.
    let cfg = BridgeConfig {
        ssm: robot_bridge::SsmConfig {
            enabled: true,
            ..Default::default()
        },
        shield: robot_bridge::ShieldConfig {
            enabled: true,
            ..Default::default()
        },
        ..BridgeConfig::default()
    };
    let mut bridge = Bridge::new(cfg, &start).unwrap();
    let operator = body::infer::Operator {
        station: body::Station {
            pelvis_xy: [2.2, 0.0],
            ..Default::default()
        },
        ..Default::default()
    };
    let hand = Vector3::new(1.6, 0.0, 0.4);
    let person = operator.infer(&hand, &Vector3::zeros(), 0.0);
    assert_eq!(person.len(), 12);
    let target = Vector3::new(0.45, 0.1, 0.3);
    let mut t = 0.0;
    let before = COUNT.with(|c| c.get());
    let mut modes = [0u32; 2];
    for k in 0..6000 {
        t += DT;
        // Setpoints missing between 1 s and 1.5 s; obstacle missing between 3 s and 4 s.
        let sp = (!(1000..1500).contains(&k)).then_some(SetpointIn {
            stamp: t,
            position: target,
            velocity: Vector3::zeros(),
        });
        let obs = (!(3000..4000).contains(&k)).then_some(ObstacleIn {
            stamp: t,
            hand: Some(hand),
            body: person,
            age_s: 0.0,
        });
        let out = bridge.cycle(t, sp.as_ref(), obs.as_ref(), Some(&q), DT);
        modes[(out.mode == Mode::Tracking) as usize] += 1;
        let o = out.o_t_ee;
        q = robot.write(&o).unwrap().q;
    }
    let allocations = COUNT.with(|c| c.get()) - before;
    assert_eq!(
        allocations, 0,
        "bridge cycle + simulated Panda allocated {allocations} times"
    );
    assert!(modes[0] > 400 && modes[1] > 4000, "{modes:?}");
    // The monitor saw the person every cycle and never stopped the robot for them.
    assert!(
        bridge
            .last()
            .ssm
            .is_some_and(|v| !v.protective_stop && v.separation > 0.5)
    );
    assert_eq!(bridge.counters().watchdog_stops, 2); // the setpoint gap and the obstacle gap
    assert!(
        (bridge.last().motion.p - target).norm() < 1e-6,
        "resumed and arrived"
    );
    assert!(bridge.shield().counters().checks >= 6000);
}

/// A planner that drives the flange straight at a person standing still (their right hand and
/// forearm 0.35 m ahead along y, their head beside it when `head`), setpoints streaming at
/// 0.4 m/s through them. The smallest true gap between the arm and the person, the flange's
/// speed whenever they touch, the largest contact energy toward the hand, and the shield's
/// interventions.
fn aim_at_person(shield: Option<robot_bridge::ShieldMode>, head: bool) -> (f64, f64, f64, u64) {
    use panda::arm::ArmModel;
    let mut robot = SimBackend::new(PandaConfig::default());
    let m0 = robot.read().unwrap();
    let mut q = m0.q;
    let cfg = BridgeConfig {
        guard_m: 0.0,
        shield: robot_bridge::ShieldConfig {
            enabled: shield.is_some(),
            mode: shield.unwrap_or_default(),
            ..Default::default()
        },
        tool: panda::arm::FRANKA_HAND,
        ..BridgeConfig::default()
    };
    let mut bridge = Bridge::new(cfg, &m0.pose).unwrap();
    let model = ArmModel::with(panda::arm::FRANKA_HAND);
    let dynamics = panda::dynamics::Dynamics::default();
    let p0 = m0.pose.translation.vector;
    let ahead = Vector3::new(0.0, 1.0, 0.0);
    let arm0 = model.place(&panda::kinematics::Joints::from_row_slice(&q));
    let tip = arm0.segments[5].1;
    let wrist = tip + ahead * (0.35 + 0.05 + 0.10);
    let mut person = body::Body::EMPTY;
    person.push(body::Capsule::new(
        body::Part::RightHand,
        wrist,
        wrist - ahead * 0.1,
        0.05,
    ));
    person.push(body::Capsule::new(
        body::Part::RightForearm,
        wrist,
        wrist + ahead * 0.26 + Vector3::new(0.0, 0.0, -0.05),
        0.045,
    ));
    if head {
        let h = wrist + Vector3::new(0.0, 0.0, 0.05);
        person = body::Body::EMPTY;
        person.push(body::Capsule::new(body::Part::Head, h, h, 0.10));
    }
    let (mut min_gap, mut touch_speed, mut energy) = (f64::INFINITY, 0.0f64, 0.0f64);
    let mut prev = p0;
    for k in 0..4000 {
        let t = (k + 1) as f64 * DT;
        let sp = p0 + ahead * (0.4 * (t - 0.5).clamp(0.0, 2.0));
        let out = *bridge.cycle(
            t,
            Some(&SetpointIn {
                stamp: t,
                position: sp,
                velocity: if (0.5..2.5).contains(&t) {
                    ahead * 0.4
                } else {
                    Vector3::zeros()
                },
            }),
            Some(&ObstacleIn {
                stamp: t,
                hand: None,
                body: person,
                age_s: 0.03,
            }),
            Some(&q),
            DT,
        );
        let m = robot.write(&out.o_t_ee).unwrap();
        q = m.q;
        let p = m.pose.translation.vector;
        let speed = (p - prev).norm() / DT;
        prev = p;
        let qj = panda::kinematics::Joints::from_row_slice(&q);
        let arm = model.place(&qj);
        for c in person.capsules() {
            let k = arm.closest_capsule(c);
            min_gap = min_gap.min(k.arm.gap);
            if k.arm.gap <= 0.0 {
                touch_speed = touch_speed.max(speed);
                let mm = dynamics.mass_matrix(&qj);
                let body_of = model.capsules[k.arm.link].body;
                let inv = dynamics
                    .inverse_inertia_at(&qj, &mm, body_of, &k.arm.surface_point)
                    .unwrap();
                // The flange's velocity stands for the contact point's (translation only,
                // orientation held): the energy along the contact normal.
                let v = out.motion.v;
                let n = k.arm.normal;
                energy = energy.max(0.5 * v.dot(&n).max(0.0).powi(2) / n.dot(&(inv * n)));
            }
        }
    }
    (
        min_gap,
        touch_speed,
        energy,
        bridge.shield().counters().interventions,
    )
}

#[test]
fn the_shield_catches_a_planner_that_aims_at_the_person() {
    // Without the shield (and without the monitor and the guard) the arm runs into them.
    let (gap, _, _, _) = aim_at_person(None, false);
    assert!(gap < -0.05, "the planner does aim at the person: {gap}");
    // SSM: the robot stops short of everyone within reach.
    let (gap, speed, _, n) = aim_at_person(Some(robot_bridge::ShieldMode::Ssm), false);
    assert!(gap > 0.02, "stopped short: {gap}");
    assert_eq!(speed, 0.0);
    assert!(n >= 1, "{n}");
    // PFL: the robot may reach the hand, never with more than the hand's 0.49 J.
    let (gap, _, energy, _) = aim_at_person(Some(robot_bridge::ShieldMode::Pfl), false);
    eprintln!("pfl: gap {gap:.3} m, energy {energy:.3} J");
    assert!(energy <= 0.49, "{energy}");
    // ... and never moves towards a head.
    let (gap, speed, _, _) = aim_at_person(Some(robot_bridge::ShieldMode::Pfl), true);
    assert!(gap > 0.0 && speed == 0.0, "{gap} {speed}");
}

#[test]
fn the_ruckig_filter_follows_stops_and_resumes_within_the_limits() {
    let mut robot = SimBackend::new(PandaConfig::default());
    let start_m = robot.read().unwrap();
    let start = start_m.pose;
    let mut q = start_m.q;
    let cfg = BridgeConfig {
        filter: robot_bridge::FilterKind::Ruckig,
        ..no_shield()
    };
    let mut bridge = Bridge::new(cfg, &start).unwrap();
    let lim = cfg.limits;
    let mut t = 0.0;
    let mut last = bridge.last().motion;
    let mut sp = Vector3::new(0.45, -0.3, 0.3);
    let v = Vector3::new(0.0, 0.25, 0.0);
    let mut allocations = 0;
    for k in 0..8000 {
        t += DT;
        if k == 100 {
            allocations = COUNT.with(|c| c.get());
        }
        if k > 3000 {
            sp = (sp + v * DT).zip_map(&Vector3::new(0.6, 0.3, 0.5), f64::min);
        }
        // Setpoints stop for 0.3 s in the middle of the line.
        let spi = (!(4000..4300).contains(&k)).then_some(SetpointIn {
            stamp: t,
            position: sp,
            velocity: if k > 3000 { v } else { Vector3::zeros() },
        });
        let out = *bridge.cycle(
            t,
            spi.as_ref(),
            Some(&ObstacleIn {
                stamp: t,
                hand: None,
                body: body::Body::EMPTY,
                age_s: 0.0,
            }),
            Some(&q),
            DT,
        );
        match robot.write(&out.o_t_ee) {
            Ok(m) => q = m.q,
            Err(e) => {
                panic!(
                    "k {k}: {e}: {:?} last {:?} q {:?}",
                    out.motion,
                    last,
                    robot.panda().state().dq
                );
            }
        }
        let m = out.motion;
        assert!(m.v.norm() <= lim.v_max * (1.0 + 1e-6), "{}", m.v.norm());
        assert!(m.a.norm() <= lim.a_max * (1.0 + 1e-6), "{}", m.a.norm());
        assert!(
            (m.a - last.a).norm() / DT <= lim.j_max * (1.0 + 1e-3),
            "{}",
            (m.a - last.a).norm() / DT
        );
        if (4100..4300).contains(&k) {
            assert!(out.mode != Mode::Tracking);
        }
        last = m;
    }
    let allocations = COUNT.with(|c| c.get()) - allocations;
    assert_eq!(
        allocations, 0,
        "Ruckig cycles allocated {allocations} times"
    );
    assert_eq!(bridge.ruckig_fallbacks(), 0);
    assert!(
        (bridge.last().motion.p - sp).norm() < 1e-3,
        "{:?} vs {sp:?}",
        bridge.last().motion.p
    );
}

#[test]
fn a_body_tracked_without_its_hand_still_stops_the_robot() {
    // The monitor on; the robot cruising along y. A torso capsule (the hand's marker lost,
    // the neck and pelvis tracked) stands across the path ahead: the bridge stops for it.
    let run = |body: body::Body| {
        let mut robot = SimBackend::new(PandaConfig::default());
        let m0 = robot.read().unwrap();
        let mut q = m0.q;
        // The monitor's own stop (the shield off).
        let cfg = BridgeConfig {
            ssm: robot_bridge::SsmConfig {
                enabled: true,
                ..Default::default()
            },
            ..no_shield()
        };
        let mut bridge = Bridge::new(cfg, &m0.pose).unwrap();
        let (a, v) = (Vector3::new(0.45, -0.3, 0.3), Vector3::new(0.0, 0.2, 0.0));
        let (mut t, mut sp, mut stopped) = (0.0, a, false);
        for k in 0..5000 {
            t += DT;
            if k > 2500 {
                sp += v * DT;
            }
            let out = *bridge.cycle(
                t,
                Some(&SetpointIn {
                    stamp: t,
                    position: sp,
                    velocity: if k > 2500 { v } else { Vector3::zeros() },
                }),
                Some(&ObstacleIn {
                    stamp: t,
                    hand: None,
                    body,
                    age_s: 0.0,
                }),
                Some(&q),
                DT,
            );
            q = robot.write(&out.o_t_ee).unwrap().q;
            stopped |= k > 2500 && out.mode == Mode::ProtectiveStop;
        }
        stopped
    };
    let torso = body::Capsule::new(
        body::Part::Torso,
        Vector3::new(0.45, 0.05, 0.0),
        Vector3::new(0.45, 0.05, 0.5),
        0.15,
    );
    let mut b = body::Body::EMPTY;
    b.push(torso);
    assert!(run(b), "the tracked body stops the robot");
    assert!(!run(body::Body::EMPTY), "nobody there: no stop");
}
