//! `cargo bench -p sim_robot --features bench --bench panda_step`: one simulated-Panda 1 kHz cycle (low-pass,
//! checks, IK, joint checks) while following a circle (target ≤ 20 µs).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Isometry3, Translation3, Vector3};
use panda::to_matrix;
use sim_robot::{PandaConfig, SimPanda};

fn bench(c: &mut Criterion) {
    let mut p = SimPanda::new(PandaConfig::default());
    let start = p.state().o_t_ee;
    // Back and forth along y and z: y = 0.1 (1 − cos(πt)) / 2, a 10 cm stroke each second.
    let pose_at = |k: u64| {
        let t = k as f64 * 1e-3;
        let s = 0.05 * (1.0 - (std::f64::consts::PI * t).cos());
        Isometry3::from_parts(
            Translation3::from(start.translation.vector + Vector3::new(0.0, s, -0.5 * s)),
            start.rotation,
        )
    };
    let mut k = 0u64;
    c.bench_function("panda_step/cartesian_pose_1khz", |b| {
        b.iter(|| {
            k += 1;
            let m = to_matrix(&pose_at(k));
            let st = p
                .step(Some((black_box(&m), None)))
                .expect("a smooth command never aborts");
            black_box(st.q[0]);
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
