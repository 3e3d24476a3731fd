//! `cargo bench -p panda --features bench --bench arm_distance`
//!
//! * `arm_distance/place_and_5_points`: the capsules placed at one configuration (a forward
//!   pass) and the whole-arm closest point, with its velocity, for the estimate and four
//!   predictions: one planner cycle's whole-arm work. Target ≤ 2 µs.
//! * `arm_distance/closest_1_point`: one point against the placed capsules.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use panda::arm::ArmModel;
use panda::kinematics::Joints;

fn bench(c: &mut Criterion) {
    let model = ArmModel::default();
    let q = Joints::from_row_slice(&[0.2, -0.3, 0.1, -2.2, 0.05, 1.9, 0.8]);
    let dq = Joints::from_row_slice(&[0.1, -0.2, 0.0, 0.3, 0.1, -0.2, 0.05]);
    let hands: [Vector3<f64>; 5] =
        std::array::from_fn(|k| Vector3::new(0.4 + 0.02 * k as f64, 0.1 - 0.03 * k as f64, 0.5));
    let mut g = c.benchmark_group("arm_distance");
    g.bench_function("place_and_5_points", |b| {
        b.iter(|| {
            let arm = model.place(black_box(&q));
            let mut worst = f64::INFINITY;
            let mut v = Vector3::zeros();
            for h in &hands {
                let p = arm.closest(black_box(h), 0.04);
                if p.gap < worst {
                    worst = p.gap;
                    v = arm.point_velocity(p.link, &p.surface_point, &dq);
                }
            }
            black_box((worst, v))
        })
    });
    let arm = model.place(&q);
    g.bench_function("closest_1_point", |b| {
        b.iter(|| black_box(arm.closest(black_box(&hands[0]), 0.04)))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
