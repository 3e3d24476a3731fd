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

fn exercise(state_source: StateSource) {
    let cfg = PlannerConfig {
        state_source,
        ..PlannerConfig::paper()
    };
    let mut task = TaskConfig::figure6();
    task.passes = 2;
    let mut p = Planner::new(cfg, task).unwrap();
    let obstacles: Vec<ObstaclePoint> = (0..4)
        .map(|k| ObstaclePoint {
            mean: Vector3::new(0.55, -0.1 + 0.02 * k as f64, 0.38),
            cov: Matrix3::identity() * 1e-4,
            velocity: Vector3::new(0.0, 0.4, 0.0),
            horizon_s: 0.05 * k as f64,
            age_s: 0.04,
        })
        .collect();
    let mut ee = p.last().position;
    // Warm up: the first step with a new dt builds the discretisation.
    p.step(
        &obstacles,
        &RobotInput {
            ee_position: Some(ee),
        },
        1e-3,
    )
    .unwrap();
    let before = allocations();
    for i in 0..12_000 {
        // Hand present, then gone, then present again; a pass reversal on the way; a bad input.
        let obs: &[ObstaclePoint] = if (3000..6000).contains(&i) {
            &[]
        } else {
            &obstacles
        };
        let robot = RobotInput {
            ee_position: Some(ee),
        };
        let sp = p.step(obs, &robot, 1e-3).unwrap();
        ee = sp.position;
        if i == 100 {
            let _ = p.step(
                obs,
                &RobotInput {
                    ee_position: Some(Vector3::repeat(f64::NAN)),
                },
                1e-3,
            );
        }
    }
    let n = allocations() - before;
    assert_eq!(n, 0, "{n} allocations in 12 000 steps ({state_source:?})");
}

#[test]
fn step_allocates_nothing() {
    exercise(StateSource::Phase);
    exercise(StateSource::Filter);
}
