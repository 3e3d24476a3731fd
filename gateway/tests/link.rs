//! Two gateways on loopback, each on its own iceoryx2 prefix as two machines would be, the
//! "vision PC"'s clock 5 s ahead (emulated): estimates published there arrive here on this
//! host's clock, never later than their true time, and the network hop is measured against a
//! shared-memory hop of the same samples. A third Zenoh session plays a foreign publisher: a
//! payload of another type version and one from a gateway whose clock is unknown are refused.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use gateway::GatewayConfig;
use gateway::envelope::Envelope;
use msgs::clock::now_ns;
use msgs::ipc::Ipc;
use msgs::{ObstacleEstimate, Stage, topics};
use zenoh::Wait;

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn config(
    key: &str,
    listen: Option<u16>,
    connect: Option<u16>,
    dir: &str,
    skew: f64,
) -> GatewayConfig {
    let mut t = format!("key_prefix = \"{key}\"\nemulate_clock_offset_s = {skew}\n[zenoh]\n");
    if let Some(p) = listen {
        t.push_str(&format!("listen = [\"tcp/127.0.0.1:{p}\"]\n"));
    }
    if let Some(p) = connect {
        t.push_str(&format!("connect = [\"tcp/127.0.0.1:{p}\"]\n"));
    }
    t.push_str(&format!(
        "[[forward]]\ntopic = \"perception/obstacle\"\ndirection = \"{dir}\"\n"
    ));
    GatewayConfig::parse(&t).unwrap()
}

/// Send `n` estimates on `tx` every `period`, each with its true send time kept in `mean[0]`
/// (a field no gateway retimes), while a thread of its own polls `prefix`'s estimates every
/// 20 µs: the one-way times (µs, true) and how far each received `PerceptionOut` stamp is from
/// the true send time (ns: the clock correction's error, which must never be positive — later
/// would make data look fresher).
fn hop(
    tx: &mut msgs::ipc::Pub<ObstacleEstimate>,
    prefix: &str,
    n: usize,
    period: Duration,
) -> (Vec<f64>, Vec<i128>) {
    let done = Arc::new(AtomicBool::new(false));
    let (ready_tx, ready) = std::sync::mpsc::channel();
    let reader = {
        let (done, prefix) = (done.clone(), prefix.to_string());
        std::thread::spawn(move || {
            let ipc = Ipc::new("test_reader", &prefix).unwrap();
            let rx = ipc.subscriber(topics::OBSTACLE, 1024, false).unwrap();
            while rx.receive().unwrap().is_some() {}
            ready_tx.send(()).unwrap();
            let (mut us, mut err) = (Vec::new(), Vec::new());
            let mut quiet_since = None;
            loop {
                match rx.receive().unwrap() {
                    // Only this run's estimates (the connection's probes carry no send time).
                    Some(m) if m.mean[0] > 0.0 => {
                        let now = now_ns() as f64;
                        let truth = m.mean[0];
                        us.push((now - truth) / 1e3);
                        err.push(
                            m.header.at(Stage::PerceptionOut).unwrap() as i128 - truth as i128,
                        );
                        quiet_since = None;
                    }
                    Some(_) => {}
                    None => {
                        if done.load(Ordering::Relaxed) {
                            let q = *quiet_since.get_or_insert_with(Instant::now);
                            if q.elapsed() > Duration::from_millis(100) {
                                break;
                            }
                        }
                        std::thread::sleep(Duration::from_micros(20));
                    }
                }
            }
            (us, err)
        })
    };
    ready.recv().unwrap();
    for _ in 0..n {
        let t = now_ns();
        let mut e = ObstacleEstimate {
            time_s: t as f64 * 1e-9,
            mean: [t as f64, 0.0, 0.0],
            status: msgs::track_status::VALID,
            ..Default::default()
        };
        e.header.stamp(Stage::PerceptionOut, t);
        tx.send(e).unwrap();
        std::thread::sleep(period);
    }
    done.store(true, Ordering::Relaxed);
    reader.join().unwrap()
}

fn pct(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

#[test]
fn estimates_cross_on_this_hosts_clock_and_foreign_samples_are_refused() {
    let pid = std::process::id();
    let (pa, pb) = (format!("hrc_gw_a_{pid}"), format!("hrc_gw_b_{pid}"));
    let key = format!("hrc_gw_{pid}");
    let port = free_port();
    let stop = Arc::new(AtomicBool::new(false));
    let a = {
        let (cfg, p, s) = (
            config(&key, Some(port), None, "from-zenoh", 0.0),
            pa.clone(),
            stop.clone(),
        );
        std::thread::spawn(move || gateway::node::run(&cfg, &p, s))
    };
    let b = {
        let (cfg, p, s) = (
            config(&key, None, Some(port), "to-zenoh", 5.0),
            pb.clone(),
            stop.clone(),
        );
        std::thread::spawn(move || gateway::node::run(&cfg, &p, s))
    };
    let ipc_a = Ipc::new("test_a", &pa).unwrap();
    let ipc_b = Ipc::new("test_b", &pb).unwrap();
    let rx = ipc_a.subscriber(topics::OBSTACLE, 1024, false).unwrap();
    let mut tx = ipc_b.publisher(topics::OBSTACLE).unwrap();
    // Until the gateways met and measured each other's clock. What B sends before A has an
    // estimate of B's clock is refused as unsynchronised: counted, to account for it below.
    let t0 = Instant::now();
    let mut before_sync = 0u64;
    loop {
        before_sync += 1;
        let mut e = ObstacleEstimate {
            time_s: now_ns() as f64 * 1e-9,
            ..Default::default()
        };
        e.header.stamp(Stage::PerceptionOut, now_ns());
        tx.send(e).unwrap();
        std::thread::sleep(Duration::from_millis(20));
        if rx.receive().unwrap().is_some() {
            break;
        }
        if a.is_finished() || b.is_finished() {
            let (ra, rb) = (a.join().unwrap(), b.join().unwrap());
            panic!("a gateway ended early: A {ra:?}, B {rb:?}");
        }
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "the gateways never connected"
        );
    }
    while rx.receive().unwrap().is_some() {}

    // 10⁴ estimates at about 2 kHz across the gateways. The stamps are made on this machine's
    // clock, moved 5 s ahead by B and back by A: what arrives must be on A's clock, never
    // later than its true time (the offset's bound makes it older by at most ~a round trip).
    let n = 10_000;
    drop(rx);
    let (mut net_us, err) = hop(&mut tx, &pa, n, Duration::from_micros(500));
    // The same through shared memory alone.
    let mut direct = ipc_a.publisher(topics::OBSTACLE).unwrap();
    let (mut shm_us, _) = hop(&mut direct, &pa, n, Duration::from_micros(500));
    let rx = ipc_a.subscriber(topics::OBSTACLE, 1024, false).unwrap();
    let got = net_us.len();
    assert!(got * 100 >= n * 99, "{got} of {n} crossed");
    // Every corrected stamp at or before the true time (1 µs of float rounding), and close to
    // it: the 5 s offset is gone, within the bound of a loopback round trip.
    let worst_late = err.iter().copied().max().unwrap();
    let worst_early = err.iter().copied().min().unwrap();
    eprintln!("corrected stamps minus true ones: {worst_early} … {worst_late} ns");
    assert!(
        worst_late <= 1_000,
        "a stamp {worst_late} ns later than the truth"
    );
    assert!(worst_early > -10_000_000, "a stamp {worst_early} ns early");
    let (p50, p99, max) = (
        pct(&mut net_us, 0.5),
        pct(&mut net_us, 0.99),
        pct(&mut net_us, 1.0),
    );
    let (s50, s99, smax) = (
        pct(&mut shm_us, 0.5),
        pct(&mut shm_us, 0.99),
        pct(&mut shm_us, 1.0),
    );
    eprintln!(
        "network hop (two gateways, loopback, 5 s clock offset corrected; PerceptionOut stamp → \
         received, µs over {got}): p50 {p50:.0}, p99 {p99:.0}, max {max:.0}; shared memory alone \
         ({}): p50 {s50:.0}, p99 {s99:.0}, max {smax:.0}; gateway-added p50 {:.0}, p99 {:.0}",
        shm_us.len(),
        p50 - s50,
        p99 - s99
    );
    assert!(p99 < 50_000.0, "p99 {p99} µs");

    // A foreign publisher on the same key: another type version, then the right type from a
    // gateway that never answers the clock's pings.
    let z = zenoh::open(zenoh::Config::from_json5(&format!(
        "{{mode: \"peer\", connect: {{endpoints: [\"tcp/127.0.0.1:{port}\"]}}, scouting: {{multicast: {{enabled: false}}}}}}"
    )).unwrap())
    .wait()
    .unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let k = format!("{key}/perception/obstacle");
    let e = ObstacleEstimate {
        time_s: now_ns() as f64 * 1e-9,
        mean: [9.0; 3],
        ..Default::default()
    };
    let put = |name: &str, sender: u64, seq: u64| {
        let mut att = Vec::new();
        Envelope {
            byte_order: msgs::net::BYTE_ORDER,
            sender,
            seq,
            sent_ns: now_ns(),
            type_name: name.into(),
        }
        .encode(&mut att);
        z.put(k.clone(), msgs::net::to_bytes(&e).to_vec())
            .attachment(att)
            .wait()
            .unwrap();
    };
    // While B publishes: another type version, and the right type from a second publisher.
    let b_says = |tx: &mut msgs::ipc::Pub<ObstacleEstimate>| {
        let mut m = ObstacleEstimate {
            time_s: now_ns() as f64 * 1e-9,
            ..Default::default()
        };
        m.header.stamp(Stage::PerceptionOut, now_ns());
        tx.send(m).unwrap();
    };
    b_says(&mut tx);
    std::thread::sleep(Duration::from_millis(50));
    while rx.receive().unwrap().is_some() {}
    let mut from_b = 0;
    for seq in 1..=5 {
        put("hrc::ObstacleEstimate/v3", 77, seq);
        put("hrc::ObstacleEstimate/v4", 78, seq);
        b_says(&mut tx);
        std::thread::sleep(Duration::from_millis(20));
        while let Some(m) = rx.receive().unwrap() {
            assert_ne!(m.mean, [9.0; 3], "a foreign estimate was forwarded");
            from_b += 1;
        }
    }
    assert!(from_b >= 4, "B's estimates go on arriving: {from_b}");
    // B silent for longer than the owner timeout: the other sender may take the key over, but
    // its clock is unknown (it answers no pings): still nothing is forwarded.
    std::thread::sleep(Duration::from_millis(700));
    for seq in 6..=10 {
        put("hrc::ObstacleEstimate/v4", 78, seq);
    }
    std::thread::sleep(Duration::from_millis(300));
    assert!(
        rx.receive().unwrap().is_none(),
        "a foreign sample was forwarded"
    );
    stop.store(true, Ordering::Relaxed);
    let ra = a.join().unwrap().unwrap();
    let rb = b.join().unwrap().unwrap();
    eprintln!("A: {ra:?}\nB: {rb:?}");
    assert_eq!(ra.refused.wrong_type, 5, "{ra:?}");
    assert_eq!(ra.refused.second_publisher, 5, "{ra:?}");
    // Sender 78's five after the takeover, and at most the samples of B's that did not arrive:
    // those sent while connecting and those the hop lost.
    let lost = before_sync + (n - got) as u64;
    assert!(
        (5..=5 + lost).contains(&ra.refused.unsynchronised),
        "{ra:?}, {before_sync} sent while connecting, {} lost in the hop",
        n - got
    );
    assert!(rb.sent as usize >= n);
}
