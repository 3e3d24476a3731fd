//! Detection plus pose per 640×480 frame (issue 6: ≤ 15 ms), and the renderer's cost.
//! `cargo bench -p vision --features bench --bench detect`

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use tag_render::{Lighting, RenderConfig, Renderer, facing_camera};
use vision::{DetectorConfig, Frame, Intrinsics, TagDetector, family::TAG36H11};

fn frames(cam: Intrinsics) -> (Renderer, Vec<Frame>) {
    let mut r = Renderer::new(cam, RenderConfig::default(), &TAG36H11, 0, 0.08, 5).unwrap();
    let poses = [
        facing_camera(&Vector3::new(0.05, -0.03, 0.5), 0.3, 0.2, 0.1),
        facing_camera(&Vector3::new(-0.1, 0.05, 1.0), 0.8, 1.2, -0.4),
        facing_camera(&Vector3::new(0.2, 0.1, 1.5), 1.0, 2.5, 0.7),
    ];
    let mut out = Vec::new();
    for p in &poses {
        let mut f = Frame::default();
        r.render(Some(p), &Lighting::default(), &mut f);
        out.push(f);
    }
    (r, out)
}

fn bench(c: &mut Criterion) {
    let cam = Intrinsics::default();
    let (mut r, frames) = frames(cam);
    for (name, decimate) in [
        ("detect_pose_640x480", 1.5),
        ("detect_pose_640x480_decimate1", 1.0),
        ("detect_pose_640x480_decimate2", 2.0),
    ] {
        let cfg = DetectorConfig {
            decimate,
            ..DetectorConfig::default()
        };
        let mut det = TagDetector::new(cfg, cam).unwrap();
        for f in &frames {
            det.detect(f).expect("bench frames hold the tag");
        }
        let mut k = 0;
        c.bench_function(name, |b| {
            b.iter(|| {
                k = (k + 1) % frames.len();
                black_box(det.detect(&frames[k]).ok())
            })
        });
    }
    let pose = facing_camera(&Vector3::new(0.05, -0.03, 0.8), 0.5, 0.2, 0.1);
    let mut f = Frame::default();
    c.bench_function("render_640x480", |b| {
        b.iter(|| r.render(Some(&pose), &Lighting::default(), black_box(&mut f)))
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30);
    targets = bench
}
criterion_main!(benches);
