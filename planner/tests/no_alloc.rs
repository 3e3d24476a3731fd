//! `Planner::step` allocates nothing in steady state (counting global allocator).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use nalgebra::{Matrix3, Vector3};
use planner::{ObstaclePoint, Planner, PlannerConfig, RobotInput, StateSource, TaskConfig};

struct Counting;

thread_local! {
    static COUNT: Cell<u64> = const { Cell::new(0) };
}

// SAFETY: defers to the system allocator; only counts calls made on this thread.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        COUNT.with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new: usize) -> *mut u8 {
        COUNT.with(|c| c.set(c.get() + 1));
        unsafe { System.realloc(ptr, layout, new) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> u64 {
    COUNT.with(|c| c.get())
}

fn exercise(cfg: PlannerConfig) {
    let label = format!(
        "{:?}, avoidance {}",
        cfg.state_source, cfg.avoidance.enabled
    );
    let cfg_avoidance = cfg.avoidance.enabled;
    let mut task = TaskConfig::figure6();
    task.passes = 2;
    let mut p = Planner::new(cfg, task).unwrap();
    let point = |k: usize, i: usize| {
        // A hand sweeping across the path and through the EE's side at 0.4 m/s, unseen for a
        // while (its region grows), predicted 0.05 s apart.
        let y = -0.3 + 0.4e-3 * (i % 3000) as f64 + 0.02 * k as f64;
        ObstaclePoint {
            mean: Vector3::new(0.55, y, 0.34),
            cov: Matrix3::identity() * 1e-4,
            velocity: Vector3::new(0.0, 0.4, 0.0),
            horizon_s: 0.05 * k as f64,
            age_s: if (7000..7500).contains(&i) { 0.3 } else { 0.04 },
            capsule: None,
        }
    };
    // The hand's estimate and predictions, and two capsules of the body behind it (a forearm
    // and the torso).
    let body = |i: usize, k: usize| {
        let h = point(0, i);
        let (end, radius) = if k == 0 {
            (h.mean + Vector3::new(0.27, 0.0, 0.05), 0.065)
        } else {
            (Vector3::new(1.05, 0.0, 0.5), 0.17)
        };
        let start = if k == 0 {
            h.mean
        } else {
            Vector3::new(1.05, 0.0, 0.0)
        };
        ObstaclePoint {
            mean: start,
            horizon_s: 0.0,
            capsule: Some(planner::BodySegment { end, radius }),
            ..h
        }
    };
    let mut obstacles = [
        point(0, 0),
        point(1, 0),
        point(2, 0),
        point(3, 0),
        body(0, 0),
        body(0, 1),
    ];
    let mut ee = p.last().position;
    // Warm up: the first step with a new dt builds the discretisation.
    p.step(
        &obstacles,
        &RobotInput {
            ee_position: Some(ee),
            joints: Some(panda::Q_HOME),
        },
        1e-3,
    )
    .unwrap();
    let (mut min_alpha, mut max_offset) = (1.0f64, 0.0f64);
    let before = allocations();
    for i in 0..12_000 {
        // Hand present, then gone, then present again; a pass reversal on the way; a bad input.
        for (k, o) in obstacles.iter_mut().enumerate() {
            *o = if k < 4 { point(k, i) } else { body(i, k - 4) };
        }
        let obs: &[ObstaclePoint] = if (3000..6000).contains(&i) {
            &[]
        } else {
            &obstacles
        };
        // The whole-arm rule too (deviation 5): the ready pose's joints, the arm near the hand.
        let robot = RobotInput {
            ee_position: Some(ee),
            joints: Some(panda::Q_HOME),
        };
        let sp = p.step(obs, &robot, 1e-3).unwrap();
        ee = sp.position;
        (min_alpha, max_offset) = (min_alpha.min(sp.alpha), max_offset.max(sp.offset.norm()));
        if i == 100 {
            let _ = p.step(
                obs,
                &RobotInput {
                    ee_position: Some(Vector3::repeat(f64::NAN)),
                    joints: None,
                },
                1e-3,
            );
        }
    }
    let n = allocations() - before;
    assert_eq!(n, 0, "{n} allocations in 12 000 steps ({label})");
    // The hand mattered: the robot slowed, and with avoidance it stepped aside.
    assert!(min_alpha < 0.5, "{label}: min alpha {min_alpha}");
    assert!(
        !cfg_avoidance || max_offset > 0.01,
        "{label}: offset {max_offset}"
    );
}

#[test]
fn step_allocates_nothing() {
    for base in [PlannerConfig::paper(), PlannerConfig::default()] {
        for state_source in [StateSource::Phase, StateSource::Filter] {
            exercise(PlannerConfig {
                state_source,
                ..base.clone()
            });
        }
    }
}
