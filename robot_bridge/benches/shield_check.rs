//! `cargo bench -p robot_bridge --features bench --bench shield_check`
//!
//! One cycle of the safety shield's check (`robot_bridge::shield`): the proposed command, its
//! braking trajectory sampled every 10 ms, the arm's six capsules with the tool swept over every
//! slice against a person of 10 capsules grown to their reach. Target ≤ 100 µs.
//!
//! * `shield/accept`: the robot at 0.3 m/s along y, the person's nearest capsule 0.45 m from the
//!   arm: every slice checked, none touching (the most work a cycle does in SSM mode).
//! * `shield/refuse`: 0.2 m: a slice touches the reach, the check stops there.
//! * `shield/pfl`: 0.2 m in PFL mode: the slices touch the reach and each contact's energy is
//!   computed from the inertia model.
//! * `shield/far`: 1.5 m: the broad phase skips every capsule.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use panda::arm::{ArmModel, FRANKA_HAND};
use panda::dynamics::Payload;
use panda::kinematics::{Joints, flange_pose};
use robot_bridge::shield::{PersonIn, Shield, ShieldConfig, ShieldMode};
use robot_bridge::{Limits, Motion, SecondOrderFilter, Target};

fn setup(mode: ShieldMode, gap: f64) -> (Shield, Motion, Motion, [f64; 7], Limits) {
    let q = [0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785];
    let p = flange_pose(&Joints::from_row_slice(&q)).translation.vector;
    let current = Motion {
        p,
        v: Vector3::new(0.0, 0.3, 0.0),
        a: Vector3::zeros(),
    };
    let f = SecondOrderFilter {
        omega: 40.0,
        limits: Limits::BRIDGE_DEFAULT,
    };
    let cand = f.step(
        &current,
        Target::Track(p + Vector3::new(0.0, 0.1, 0.0), Vector3::new(0.0, 0.3, 0.0)),
        1.0,
        1e-3,
    );
    // A 10-capsule person whose nearest capsule is `gap` from the arm.
    let wrist = p + Vector3::new(0.0, 0.3, 0.05);
    let mut body = body::infer::Operator::default().infer(&wrist, &Vector3::zeros(), 0.0);
    let mut trimmed = body::Body::EMPTY;
    for c in body.capsules().iter().take(10) {
        trimmed.push(*c);
    }
    body = trimmed;
    assert_eq!(body.len(), 10);
    let arm = ArmModel::with(FRANKA_HAND).place(&Joints::from_row_slice(&q));
    for _ in 0..4 {
        let (g, dir) = body
            .capsules()
            .iter()
            .map(|c| {
                let k = arm.closest_capsule(c);
                (k.arm.gap, k.arm.normal)
            })
            .min_by(|x, y| x.0.total_cmp(&y.0))
            .unwrap();
        body = body.shifted_grown(&(dir * (gap - g)), 0.0);
    }
    let cfg = ShieldConfig {
        enabled: true,
        mode,
        ..ShieldConfig::default()
    };
    let mut s = Shield::new(cfg, ArmModel::with(FRANKA_HAND), Payload::FRANKA_HAND, p);
    s.observe(Some(&PersonIn {
        body: &body,
        stamp: 1.0,
        age_s: 0.05,
        fresh: true,
    }));
    let limits = Limits {
        v_max: 1.7,
        a_max: 5.0,
        j_max: 1000.0,
    };
    (s, current, cand, q, limits)
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("shield");
    for (name, mode, gap) in [
        ("accept", ShieldMode::Ssm, 0.45),
        ("refuse", ShieldMode::Ssm, 0.2),
        ("pfl", ShieldMode::Pfl, 0.2),
        ("far", ShieldMode::Ssm, 1.5),
    ] {
        let (mut s, current, cand, q, limits) = setup(mode, gap);
        eprintln!(
            "{name}: {:?}",
            s.verify(1.0, &current, &cand, &limits, Some(&q))
        );
        g.bench_function(name, |b| {
            b.iter(|| {
                black_box(s.verify(
                    black_box(1.0),
                    &current,
                    black_box(&cand),
                    &limits,
                    Some(&q),
                ))
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
