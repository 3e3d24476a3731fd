//! The hot path of the transport: what publishing and receiving allocate in steady state,
//! counted by a global allocator around the system one.
//!
//! Receiving allocates nothing. Publishing allocates exactly one small block per sample, and it
//! is iceoryx2 0.10's own: `Publisher::loan_uninit` creates the sample's shared state behind an
//! `Arc` (48 bytes; `iceoryx2::port::details::chunk_mut_shared_state`), whatever the API used
//! (`send_copy` goes through it too). The test pins that down so that anything we add to the
//! path (a format!, a Vec) fails it.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);
static LARGEST: AtomicUsize = AtomicUsize::new(0);
static ARMED: AtomicBool = AtomicBool::new(false);

fn count(l: &Layout) {
    if ARMED.load(Ordering::Relaxed) {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        LARGEST.fetch_max(l.size(), Ordering::Relaxed);
    }
}

// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        count(&l);
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        count(&l);
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static A: Counting = Counting;

fn counted(f: &mut dyn FnMut()) -> (usize, usize) {
    ALLOCS.store(0, Ordering::Relaxed);
    LARGEST.store(0, Ordering::Relaxed);
    ARMED.store(true, Ordering::Relaxed);
    f();
    ARMED.store(false, Ordering::Relaxed);
    (
        ALLOCS.load(Ordering::Relaxed),
        LARGEST.load(Ordering::Relaxed),
    )
}

#[test]
fn receiving_allocates_nothing_and_publishing_only_iceoryx2s_sample_state() {
    use msgs::ipc::Ipc;
    use msgs::topics;
    let prefix = format!("hrc_test_noalloc_{}", std::process::id());
    let ipc = Ipc::new("noalloc", &prefix).unwrap();
    let mut sp = ipc.publisher(topics::SETPOINT).unwrap();
    let mut ob = ipc.publisher(topics::OBSTACLE).unwrap(); // with an event notification
    let sp_rx = ipc.subscriber(topics::SETPOINT, 1, false).unwrap();
    let ob_rx = ipc.subscriber(topics::OBSTACLE, 16, true).unwrap();
    let mut msg = msgs::Setpoint::default();
    let est = msgs::ObstacleEstimate::default();
    // Warm up: connections are set up on first use.
    for _ in 0..100 {
        sp.send(msg).unwrap();
        ob.send(est).unwrap();
        sp_rx.latest().unwrap();
        while ob_rx.receive().unwrap().is_some() {}
        ob_rx.clear_events();
    }
    const N: usize = 10_000;
    let (sends, largest) = counted(&mut || {
        for k in 0..N {
            msg.alpha = k as f64;
            msg.header
                .stamp(msgs::Stage::PlannerOut, msgs::clock::now_ns());
            sp.send(msg).unwrap();
            ob.send(est).unwrap();
        }
    });
    assert_eq!(sends, 2 * N, "one allocation per sample, iceoryx2's");
    assert!(
        largest <= 64,
        "only iceoryx2's small sample state: {largest} bytes"
    );
    let mut got = 0;
    let (receives, _) = counted(&mut || {
        for k in 0..N {
            msg.alpha = k as f64;
            ARMED.store(false, Ordering::Relaxed);
            sp.send(msg).unwrap();
            ob.send(est).unwrap();
            ARMED.store(true, Ordering::Relaxed);
            if let Some(s) = sp_rx.latest().unwrap() {
                got += (s.alpha == k as f64) as usize;
            }
            while ob_rx.receive().unwrap().is_some() {}
            ob_rx.clear_events();
        }
    });
    assert_eq!(got, N, "every sample arrived");
    assert_eq!(receives, 0, "receiving allocated");
}
