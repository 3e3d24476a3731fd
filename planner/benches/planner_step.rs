//! `cargo bench -p planner --features bench --bench planner_step`
//!
//! * `planner_step/n7_obs1`: the paper's set-up (N = 7, one obstacle point). Target ≤ 2 µs.
//! * `planner_step/n64_obs8`: N = 64 with 8 obstacle points. Target ≤ 40 µs.
//! * `planner_step/n7_obs5_arm`: N = 7 with the estimate and four predictions and the measured
//!   joints, so the whole-arm rule and guard (deviation 5) run too. Target ≤ 2 µs for the arm's
//!   part (`cargo bench -p panda --features bench --bench arm_distance`).
//! * `scaling/*`: N ∈ {8, 16, 32, 64} × obstacle points ∈ {1, 8}, to check linear scaling.

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use nalgebra::{Matrix3, Vector3};
use planner::{ObstaclePoint, Planner, PlannerConfig, RobotInput, TaskConfig};

fn task(n: usize) -> TaskConfig {
    let mut t = TaskConfig::figure6();
    if n != 7 {
        let pts = (0..n)
            .map(|i| {
                let a = std::f64::consts::PI * i as f64 / (n - 1) as f64;
                [0.3 + 0.25 * a.sin(), -0.3 * a.cos(), 0.3]
            })
            .collect();
        t.control_points = Some(pts);
    }
    // Long passes so that the robot keeps moving (and repeats) during the measurement.
    t.pass_time_s = 20.0;
    t.passes = u32::MAX;
    t
}

fn obstacles(k: usize) -> Vec<ObstaclePoint> {
    // The current estimate and predictions ahead, all near the path (every step exercises the
    // repulsion, the transitions and the behind test).
    (0..k)
        .map(|j| ObstaclePoint {
            mean: Vector3::new(0.52 + 0.01 * j as f64, -0.05 + 0.02 * j as f64, 0.36),
            cov: Matrix3::identity() * (1e-4 * (1.0 + j as f64)),
            velocity: Vector3::new(0.2, 0.4, 0.0),
            horizon_s: 0.05 * j as f64,
            age_s: 0.04,
            capsule: None,
        })
        .collect()
}

/// The estimate and its predictions (`k`) and the person's body inferred around it (`body`
/// capsules of the cell's default operator: up to 12).
fn with_body(k: usize, body: usize) -> Vec<ObstaclePoint> {
    let mut obs = obstacles(k);
    let inferred = body::infer::Operator::default().infer(&obs[0].mean, &obs[0].velocity, 0.0);
    for c in inferred.capsules().iter().take(body) {
        obs.push(ObstaclePoint {
            mean: c.a,
            velocity: c.velocity,
            horizon_s: 0.0,
            capsule: Some(planner::BodySegment {
                end: c.b,
                radius: c.radius,
            }),
            ..obs[0]
        });
    }
    obs
}

fn bench_one(c: &mut Criterion, group: &str, n: usize, k: usize) {
    bench_with(c, group, n, k, None);
}

fn bench_with(c: &mut Criterion, group: &str, n: usize, k: usize, joints: Option<[f64; 7]>) {
    bench_obs(c, group, n, obstacles(k), joints, &format!("n{n}_obs{k}"));
}

fn bench_obs(
    c: &mut Criterion,
    group: &str,
    n: usize,
    obs: Vec<ObstaclePoint>,
    joints: Option<[f64; 7]>,
    name: &str,
) {
    let mut p = Planner::new(PlannerConfig::default(), task(n)).unwrap();
    let robot = RobotInput {
        ee_position: None,
        joints,
    };
    for _ in 0..1000 {
        p.step(&obs, &robot, 1e-3).unwrap();
    }
    let mut g = c.benchmark_group(group);
    let arm = if joints.is_some() { "_arm" } else { "" };
    g.bench_function(BenchmarkId::from_parameter(format!("{name}{arm}")), |b| {
        b.iter(|| {
            black_box(p.step(black_box(&obs), &robot, 1e-3).unwrap().alpha);
        })
    });
    g.finish();
}

fn planner_step(c: &mut Criterion) {
    bench_one(c, "planner_step", 7, 1);
    bench_one(c, "planner_step", 7, 5);
    bench_with(c, "planner_step", 7, 5, Some(panda::Q_HOME));
    bench_one(c, "planner_step", 64, 8);
    // The hand and its 8 predictions with 10 and 12 body capsules, the whole arm (7 capsules
    // with the tool): the body model's cost.
    for body in [10, 12] {
        let name = format!("n7_obs9_body{body}");
        bench_obs(
            c,
            "planner_step",
            7,
            with_body(9, body),
            Some(panda::Q_HOME),
            &name,
        );
    }
}

fn scaling(c: &mut Criterion) {
    for n in [8, 16, 32, 64] {
        for k in [1, 8] {
            bench_one(c, "scaling", n, k);
        }
    }
}

criterion_group!(benches, planner_step, scaling);
criterion_main!(benches);
