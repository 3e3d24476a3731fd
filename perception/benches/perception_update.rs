//! `cargo bench -p perception --features bench --bench perception_update`: one observation update plus the
//! estimate with all four predictions (target ≤ 5 µs), for the CV and CA models.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use perception::{MarkerObservation, MotionModel, Tracker, TrackerConfig};

fn bench(c: &mut Criterion) {
    for (name, model) in [
        ("cv", MotionModel::ConstantVelocity),
        ("ca", MotionModel::ConstantAcceleration),
    ] {
        let mut tr = Tracker::new(TrackerConfig {
            model,
            ..TrackerConfig::default()
        })
        .unwrap();
        let iso = tr.config().extrinsics.isometry();
        let mut k = 0u64;
        c.bench_function(&format!("perception_update/{name}"), |b| {
            b.iter(|| {
                k += 1;
                let t = k as f64 / 30.0;
                let p = Vector3::new(0.5 + 0.3 * (t * 0.7).sin(), 0.2 * (t * 1.1).cos(), 0.4);
                let obs = MarkerObservation {
                    capture_time: t,
                    position_cam: iso.inverse_transform_point(&p.into()).coords,
                };
                let _ = black_box(tr.observe(black_box(&obs), t + 0.04));
                black_box(tr.estimate(t + 0.04).unwrap().predictions()[3].mean);
            })
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
