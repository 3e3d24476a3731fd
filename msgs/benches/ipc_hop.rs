//! One hop of our messages against a raw iceoryx2 ping-pong of the same payload, in the same
//! run: two threads bounce a `Setpoint` (2.3 kB) back and forth by busy polling; a hop is half
//! a round trip. `msgs` adds the sequence number and the typed wrapper; `msgs+event` also
//! notifies an iceoryx2 event per sample (the topics with event-driven readers), still read by
//! polling here so that only the sender's cost is added.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use iceoryx2::prelude::*;
use msgs::Setpoint;
use msgs::ipc::{Ipc, Svc};
use msgs::topics::Topic;

const PING: Topic<Setpoint> = Topic::new("bench/ping", false);
const PONG: Topic<Setpoint> = Topic::new("bench/pong", false);
const PING_EV: Topic<Setpoint> = Topic::new("bench/ping_ev", true);
const PONG_EV: Topic<Setpoint> = Topic::new("bench/pong_ev", true);

fn prefix(tag: &str) -> String {
    format!("hrc_bench_{tag}_{}", std::process::id())
}

fn ours(c: &mut Criterion, name: &str, ping: Topic<Setpoint>, pong: Topic<Setpoint>) {
    let p = prefix(name);
    let stop = Arc::new(AtomicBool::new(false));
    let (p2, s2) = (p.clone(), stop.clone());
    let echo = std::thread::spawn(move || {
        let ipc = Ipc::new("echo", &p2).unwrap();
        let rx = ipc.subscriber(ping, 1, false).unwrap();
        let mut tx = ipc.publisher(pong).unwrap();
        while !s2.load(Ordering::Relaxed) {
            if let Some(m) = rx.receive().unwrap() {
                tx.send(m).unwrap();
            }
        }
    });
    let ipc = Ipc::new("pinger", &p).unwrap();
    let mut tx = ipc.publisher(ping).unwrap();
    let rx = ipc.subscriber(pong, 1, false).unwrap();
    std::thread::sleep(Duration::from_millis(100));
    let msg = Setpoint::default();
    c.bench_function(&format!("ipc_hop/{name}"), |b| {
        b.iter_custom(|iters| {
            let t = Instant::now();
            for _ in 0..iters {
                tx.send(msg).unwrap();
                while rx.receive().unwrap().is_none() {
                    std::hint::spin_loop();
                }
            }
            t.elapsed() / 2
        })
    });
    stop.store(true, Ordering::Relaxed);
    echo.join().unwrap();
}

/// A service with the settings `msgs::ipc` gives every topic, opened raw.
fn raw_service(
    node: &Node<Svc>,
    name: &ServiceName,
) -> iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, Setpoint, ()> {
    node.service_builder(name)
        .publish_subscribe::<Setpoint>()
        .history_size(1)
        .subscriber_max_buffer_size(msgs::ipc::MAX_BUFFER)
        .max_publishers(msgs::ipc::MAX_PUBLISHERS)
        .max_subscribers(msgs::ipc::MAX_SUBSCRIBERS)
        .max_nodes(msgs::ipc::MAX_PUBLISHERS + msgs::ipc::MAX_SUBSCRIBERS + 2)
        .open_or_create()
        .unwrap()
}

fn raw(c: &mut Criterion) {
    let p = prefix("raw");
    let ping_name = ServiceName::new(&format!("{p}/ping")).unwrap();
    let pong_name = ServiceName::new(&format!("{p}/pong")).unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let s2 = stop.clone();
    let node = NodeBuilder::new().create::<Svc>().unwrap();
    let ping = raw_service(&node, &ping_name);
    let pong = raw_service(&node, &pong_name);
    let echo = std::thread::spawn(move || {
        let node = NodeBuilder::new().create::<Svc>().unwrap();
        let rx = raw_service(&node, &ping_name)
            .subscriber_builder()
            .buffer_size(1)
            .create()
            .unwrap();
        let tx = raw_service(&node, &pong_name)
            .publisher_builder()
            .create()
            .unwrap();
        while !s2.load(Ordering::Relaxed) {
            if let Some(m) = rx.receive().unwrap() {
                tx.send_copy(*m).unwrap();
            }
        }
    });
    let tx = ping.publisher_builder().create().unwrap();
    let rx = pong.subscriber_builder().buffer_size(1).create().unwrap();
    std::thread::sleep(Duration::from_millis(100));
    let msg = Setpoint::default();
    c.bench_function("ipc_hop/raw_iceoryx2", |b| {
        b.iter_custom(|iters| {
            let t = Instant::now();
            for _ in 0..iters {
                tx.send_copy(msg).unwrap();
                loop {
                    if let Some(s) = rx.receive().unwrap() {
                        std::hint::black_box(*s);
                        break;
                    }
                    std::hint::spin_loop();
                }
            }
            t.elapsed() / 2
        })
    });
    stop.store(true, Ordering::Relaxed);
    echo.join().unwrap();
}

fn benches(c: &mut Criterion) {
    raw(c);
    ours(c, "msgs", PING, PONG);
    ours(c, "msgs_with_event", PING_EV, PONG_EV);
}

criterion_group!(hop, benches);
criterion_main!(hop);
