//! The whole-arm distance allocates nothing: placing the capsules, the closest point for the
//! estimate and four predictions and the closest point's velocity, counted by a global
//! allocator around the system one (on this thread only: the test harness's own threads
//! allocate when they please).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use nalgebra::Vector3;
use panda::arm::ArmModel;
use panda::kinematics::{Joints, elbow_held_map, elbow_held_rates, jacobian};

struct Counting;

thread_local! {
    static ALLOCS: Cell<usize> = const { Cell::new(0) };
}

fn allocations() -> usize {
    ALLOCS.with(Cell::get)
}

// SAFETY: forwards to the system allocator; only counts the calls made on this thread.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        ALLOCS.with(|c| c.set(c.get() + 1));
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn the_whole_arm_distance_allocates_nothing() {
    let model = ArmModel::with_tool(0.1, 0.05);
    let mut q = Joints::from_row_slice(&panda::Q_HOME);
    let mut worst = f64::INFINITY;
    let before = allocations();
    for k in 0..10_000 {
        q[0] = 0.5 * (k as f64 * 1e-3).sin();
        let (j, _) = jacobian(&q);
        let m = elbow_held_map(&j).expect("regular");
        let dq = elbow_held_rates(&m, &Vector3::new(0.1, 0.2, 0.0));
        let arm = model.place(&q);
        for p in 0..5 {
            let h = Vector3::new(0.4 + 0.02 * p as f64, -0.1, 0.5);
            let c = arm.closest(&h, 0.04);
            let v = arm.point_velocity(c.link, &c.surface_point, &dq);
            worst = worst.min(c.gap + 1e-3 * v.norm());
        }
    }
    let n = allocations() - before;
    assert_eq!(n, 0, "{n} allocations in 10 000 cycles");
    assert!(worst.is_finite() && worst < 0.5);
}
