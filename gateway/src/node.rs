//! The gateway process: a Zenoh session, one thread that forwards this host's iceoryx2 topics
//! to Zenoh (woken by each sample), and the main thread that takes Zenoh's samples (from the
//! session's callbacks, through a channel) through the [`crate::admission`], puts their times
//! on this host's clock ([`crate::retime`]) and publishes them on this host's topics. The clock
//! exchange runs on the main thread too: a ping every [`crate::clock::PING_PERIOD_NS`], a pong
//! at once for every ping of another gateway.

use std::collections::HashMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc;
use std::time::Duration;

use anyhow::{Context, Result, anyhow};
use hdrhistogram::Histogram;
use iceoryx2::prelude::*;
use msgs::clock::now_ns;
use msgs::ipc::{Ipc, Pub, Sub, Svc};
use msgs::{MarkerObservation, ObstacleEstimate, RobotState, topics};
use zenoh::Wait;

use crate::admission::{Admission, Refusals, Verdict};
use crate::clock::{OffsetEstimator, PING_PERIOD_NS, RoundTrip};
use crate::config::{Direction, GatewayConfig, Kind};
use crate::envelope::{ClockMsg, Envelope};
use crate::retime::Retime;

/// What the gateway did.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Report {
    /// Samples sent to Zenoh.
    pub sent: u64,
    /// Samples from Zenoh published here.
    pub delivered: u64,
    /// Samples from Zenoh refused, by reason.
    pub refused: Refusals,
    /// The network hop of delivered samples (µs: arrival here minus the sender's send time on
    /// this clock): p50, p99, max.
    pub hop_us: [f64; 3],
    /// Delivered samples in `hop_us`.
    pub hop_n: u64,
}

enum Inbound {
    Data {
        topic: usize,
        payload: Vec<u8>,
        attachment: Option<Vec<u8>>,
        rx_host_ns: u64,
    },
    Clock {
        bytes: Vec<u8>,
        rx_host_ns: u64,
    },
}

/// This host's clock as the network sees it: the monotonic clock, shifted by the emulated
/// offset (tests on one machine).
#[derive(Debug, Clone, Copy)]
struct HostClock {
    skew_ns: i128,
}

impl HostClock {
    fn now(self) -> u64 {
        self.to_host(now_ns())
    }
    fn to_host(self, t: u64) -> u64 {
        (t as i128 + self.skew_ns).clamp(1, u64::MAX as i128) as u64
    }
    fn to_process(self, t: u64) -> u64 {
        (t as i128 - self.skew_ns).clamp(1, u64::MAX as i128) as u64
    }
}

fn zenoh_config(cfg: &GatewayConfig) -> Result<zenoh::Config> {
    let list = |v: &[String]| {
        let items: Vec<String> = v.iter().map(|e| format!("\"{e}\"")).collect();
        format!("[{}]", items.join(","))
    };
    let mut z = zenoh::Config::default();
    let mut set = |k: &str, v: &str| {
        z.insert_json5(k, v)
            .map_err(|e| anyhow!("zenoh setting {k} = {v}: {e}"))
    };
    set("mode", &format!("\"{}\"", cfg.zenoh.mode))?;
    set("connect/endpoints", &list(&cfg.zenoh.connect))?;
    if !cfg.zenoh.listen.is_empty() {
        set("listen/endpoints", &list(&cfg.zenoh.listen))?;
    }
    set(
        "scouting/multicast/enabled",
        if cfg.zenoh.multicast_scouting {
            "true"
        } else {
            "false"
        },
    )?;
    // A cut link is noticed within 2 s (the session's lease) and retried every 0.25–1 s.
    set("transport/link/tx/lease", "2000")?;
    set(
        "connect/retry",
        "{period_init_ms: 250, period_max_ms: 1000, period_increase_factor: 2}",
    )?;
    Ok(z)
}

fn new_id() -> u64 {
    use std::hash::BuildHasher;
    std::collections::hash_map::RandomState::new().hash_one((std::process::id(), now_ns()))
}

/// One outgoing topic: what to subscribe to here and its Zenoh publisher (the subscriber is
/// made by the outgoing thread: iceoryx2's ports stay on the thread that made them).
struct Outgoing {
    kind: Kind,
    publisher: zenoh::pubsub::Publisher<'static>,
    seq: u64,
}

enum OutSub {
    Markers(Sub<MarkerObservation>),
    Obstacle(Sub<ObstacleEstimate>),
    State(Sub<RobotState>),
}

enum Outlet {
    Markers(Pub<MarkerObservation>),
    Obstacle(Pub<ObstacleEstimate>),
    State(Pub<RobotState>),
}

fn type_name_of(kind: Kind) -> &'static str {
    match kind {
        Kind::Markers(_) => msgs::net::type_name::<MarkerObservation>(),
        Kind::Obstacle => msgs::net::type_name::<ObstacleEstimate>(),
        Kind::State => msgs::net::type_name::<RobotState>(),
    }
}

/// Send every waiting sample of `sub` (moved onto the host clock) to Zenoh.
fn send_all<T: Retime>(
    sub: &Sub<T>,
    publisher: &zenoh::pubsub::Publisher<'static>,
    seq: &mut u64,
    id: u64,
    clock: HostClock,
    env: &mut Vec<u8>,
) -> Result<u64> {
    let mut n = 0;
    while let Some(mut m) = sub.receive()? {
        if clock.skew_ns != 0 {
            m.retime(&|t| clock.to_host(t));
        }
        Envelope {
            byte_order: msgs::net::BYTE_ORDER,
            sender: id,
            seq: *seq,
            sent_ns: clock.now(),
            type_name: msgs::net::type_name::<T>().to_string(),
        }
        .encode(env);
        *seq += 1;
        // A lost link drops samples (congestion control "drop"): never queued for later.
        if let Err(e) = publisher
            .put(msgs::net::to_bytes(&m).to_vec())
            .attachment(env.clone())
            .wait()
        {
            tracing::debug!("put: {e}");
        }
        n += 1;
    }
    Ok(n)
}

fn forward_out(
    prefix: String,
    mut out: Vec<Outgoing>,
    id: u64,
    clock: HostClock,
    stop: Arc<AtomicBool>,
    sent: Arc<AtomicU64>,
) -> Result<()> {
    let ipc = Ipc::new("gateway_out", &prefix)?;
    let mut subs = Vec::new();
    for o in &out {
        subs.push(match o.kind {
            Kind::Markers(k) => {
                OutSub::Markers(ipc.subscriber(topics::CAMERA_MARKERS[k], 64, true)?)
            }
            Kind::Obstacle => OutSub::Obstacle(ipc.subscriber(topics::OBSTACLE, 64, true)?),
            Kind::State => OutSub::State(ipc.subscriber(topics::STATE, 64, false)?),
        });
    }
    let waitset = WaitSetBuilder::new()
        .create::<Svc>()
        .map_err(|e| anyhow!("WaitSet: {e:?}"))?;
    let mut guards = Vec::new();
    for sub in &subs {
        let l = match sub {
            OutSub::Markers(s) => s.listener(),
            OutSub::Obstacle(s) => s.listener(),
            OutSub::State(s) => s.listener(),
        };
        if let Some(l) = l {
            guards.push(
                waitset
                    .attach_notification(l)
                    .map_err(|e| anyhow!("attaching a listener: {e:?}"))?,
            );
        }
    }
    // Topics without wake-up events (the robot's state) are polled every millisecond, and the
    // stop flag with them.
    let _tick = waitset
        .attach_interval(Duration::from_millis(1))
        .map_err(|e| anyhow!("attaching the interval: {e:?}"))?;
    let mut env = Vec::with_capacity(64);
    let mut failure = None;
    let r = waitset.wait_and_process(|_| {
        if stop.load(Ordering::Relaxed) {
            return CallbackProgression::Stop;
        }
        for (sub, o) in subs.iter().zip(out.iter_mut()) {
            let r = match sub {
                OutSub::Markers(s) => {
                    s.clear_events();
                    send_all(s, &o.publisher, &mut o.seq, id, clock, &mut env)
                }
                OutSub::Obstacle(s) => {
                    s.clear_events();
                    send_all(s, &o.publisher, &mut o.seq, id, clock, &mut env)
                }
                OutSub::State(s) => send_all(s, &o.publisher, &mut o.seq, id, clock, &mut env),
            };
            match r {
                Ok(n) => {
                    sent.fetch_add(n, Ordering::Relaxed);
                }
                Err(e) => {
                    failure = Some(e);
                    return CallbackProgression::Stop;
                }
            }
        }
        CallbackProgression::Continue
    });
    stop.store(true, Ordering::Relaxed);
    if let Some(e) = failure {
        return Err(e);
    }
    r.map(|_| ()).map_err(|e| anyhow!("WaitSet: {e:?}"))
}

/// The main thread's state for the samples from Zenoh.
struct Inlets {
    outlets: Vec<Outlet>,
    admissions: Vec<Admission>,
    clocks: HashMap<u64, OffsetEstimator>,
    max_sync_age_ns: u64,
    max_age_ns: u64,
    refused: Refusals,
    delivered: u64,
    hop_us: Histogram<u64>,
    last_said: u64,
}

impl Inlets {
    fn say(&mut self, what: std::fmt::Arguments<'_>) {
        // At most one warning a second: a flood of refusals must not flood the log.
        let now = now_ns();
        if now.saturating_sub(self.last_said) > 1_000_000_000 {
            self.last_said = now;
            tracing::warn!("{what}");
        }
    }

    fn data(
        &mut self,
        topic: usize,
        payload: &[u8],
        attachment: Option<&[u8]>,
        rx_host_ns: u64,
        clock: HostClock,
    ) -> Result<()> {
        let Some(env) = attachment.and_then(|a| Envelope::decode(a).ok()) else {
            self.refused.wrong_type += 1;
            self.say(format_args!(
                "a sample without an hrc envelope on topic {topic}: refused"
            ));
            return Ok(());
        };
        match self.admissions[topic].check(
            &env.type_name,
            env.byte_order,
            env.sender,
            env.seq,
            rx_host_ns,
        ) {
            Verdict::Accept => {}
            Verdict::Old { .. } => {
                self.refused.old += 1;
                return Ok(());
            }
            Verdict::SecondPublisher { owner, other } => {
                self.refused.second_publisher += 1;
                self.say(format_args!(
                    "a second publisher ({other:016x}) of a topic gateway {owner:016x} owns: \
                     refused until the owner is silent"
                ));
                return Ok(());
            }
            Verdict::WrongType { ours, theirs } => {
                self.refused.wrong_type += 1;
                self.say(format_args!(
                    "payload type {theirs} refused: this host's is {ours}"
                ));
                return Ok(());
            }
            Verdict::WrongByteOrder => {
                self.refused.wrong_type += 1;
                self.say(format_args!("a payload of the other byte order refused"));
                return Ok(());
            }
        }
        let max_sync = self.max_sync_age_ns;
        let Some(offset) = self
            .clocks
            .entry(env.sender)
            .or_insert_with(|| OffsetEstimator::new(max_sync))
            .estimate(rx_host_ns)
        else {
            self.refused.unsynchronised += 1;
            self.say(format_args!(
                "no clock estimate for gateway {:016x} yet (or its link is silent): its samples \
                 are not forwarded",
                env.sender
            ));
            return Ok(());
        };
        let to_local = |t: u64| clock.to_process(offset.to_local_oldest(t));
        let rx_local = clock.to_process(rx_host_ns);
        let hop = rx_host_ns as i128 - (env.sent_ns as i128 - offset.offset_ns);
        let max_age = self.max_age_ns;
        let fresh = |newest: u64| rx_local.saturating_sub(newest) <= max_age;
        // The sender's clock is known: the sample counts for the key's ownership and order
        // whether or not it is fresh enough to forward.
        self.admissions[topic].commit(env.sender, env.seq, rx_host_ns);
        let ok = match &mut self.outlets[topic] {
            Outlet::Markers(p) => deliver(p, payload, &to_local, fresh)?,
            Outlet::Obstacle(p) => deliver(p, payload, &to_local, fresh)?,
            Outlet::State(p) => deliver(p, payload, &to_local, fresh)?,
        };
        match ok {
            Delivery::Sent => {
                self.delivered += 1;
                let us = (hop.max(0) as f64 / 1e3).ceil() as u64;
                self.hop_us.saturating_record(us.max(1));
            }
            Delivery::Stale => {
                self.refused.stale += 1;
                self.say(format_args!(
                    "a sample older than max_age_s on arrival (a slow or healed link): dropped"
                ));
            }
            Delivery::Malformed => {
                self.refused.wrong_type += 1;
                self.say(format_args!("a payload of the wrong length refused"));
            }
        }
        Ok(())
    }
}

enum Delivery {
    Sent,
    Stale,
    Malformed,
}

fn deliver<T: Retime>(
    p: &mut Pub<T>,
    payload: &[u8],
    to_local: &dyn Fn(u64) -> u64,
    fresh: impl Fn(u64) -> bool,
) -> Result<Delivery> {
    let Some(mut m) = msgs::net::from_bytes::<T>(payload) else {
        return Ok(Delivery::Malformed);
    };
    m.retime(to_local);
    if !fresh(m.newest_ns()) {
        return Ok(Delivery::Stale);
    }
    p.send(m)?;
    Ok(Delivery::Sent)
}

/// Run the gateway on `prefix`'s topics until a termination signal arrives (or `stop`).
pub fn run(cfg: &GatewayConfig, prefix: &str, stop: Arc<AtomicBool>) -> Result<Report> {
    let id = new_id();
    let clock = HostClock {
        skew_ns: (cfg.emulate_clock_offset_s * 1e9) as i128,
    };
    let session = zenoh::open(zenoh_config(cfg)?)
        .wait()
        .map_err(|e| anyhow!("opening the Zenoh session: {e}"))?;
    let ipc = Ipc::new("gateway", prefix)?;
    let (tx, rx) = mpsc::sync_channel::<Inbound>(4096);
    let mut outgoing = Vec::new();
    let mut inlets = Inlets {
        outlets: Vec::new(),
        admissions: Vec::new(),
        clocks: HashMap::new(),
        max_sync_age_ns: (cfg.max_sync_age_s * 1e9) as u64,
        max_age_ns: (cfg.max_age_s * 1e9) as u64,
        refused: Refusals::default(),
        delivered: 0,
        hop_us: Histogram::new_with_bounds(1, 60_000_000, 3).expect("static bounds"),
        last_said: 0,
    };
    let mut subscribers = Vec::new();
    for f in &cfg.forward {
        let (kind, name) = f.kind().expect("validated");
        let key = cfg.key(name);
        match f.direction {
            Direction::ToZenoh => {
                let publisher = session
                    .declare_publisher(key.clone())
                    .congestion_control(zenoh::qos::CongestionControl::Drop)
                    .priority(zenoh::qos::Priority::RealTime)
                    .express(true)
                    .wait()
                    .map_err(|e| anyhow!("publisher {key}: {e}"))?;
                outgoing.push(Outgoing {
                    kind,
                    publisher,
                    seq: 0,
                });
            }
            Direction::FromZenoh => {
                let idx = inlets.outlets.len();
                inlets.outlets.push(match kind {
                    Kind::Markers(k) => Outlet::Markers(ipc.publisher(topics::CAMERA_MARKERS[k])?),
                    Kind::Obstacle => Outlet::Obstacle(ipc.publisher(topics::OBSTACLE)?),
                    Kind::State => Outlet::State(ipc.publisher(topics::STATE)?),
                });
                inlets.admissions.push(Admission::new(
                    type_name_of(kind),
                    (cfg.owner_timeout_s * 1e9) as u64,
                ));
                let tx = tx.clone();
                let sub = session
                    .declare_subscriber(key.clone())
                    .callback(move |s: zenoh::sample::Sample| {
                        let _ = tx.try_send(Inbound::Data {
                            topic: idx,
                            payload: s.payload().to_bytes().into_owned(),
                            attachment: s.attachment().map(|a| a.to_bytes().into_owned()),
                            rx_host_ns: clock.now(),
                        });
                    })
                    .wait()
                    .map_err(|e| anyhow!("subscriber {key}: {e}"))?;
                subscribers.push(sub);
            }
        }
    }
    let clock_key = cfg.clock_key();
    let txc = tx.clone();
    let _clock_sub = session
        .declare_subscriber(clock_key.clone())
        .callback(move |s: zenoh::sample::Sample| {
            let _ = txc.try_send(Inbound::Clock {
                bytes: s.payload().to_bytes().into_owned(),
                rx_host_ns: clock.now(),
            });
        })
        .wait()
        .map_err(|e| anyhow!("subscriber {clock_key}: {e}"))?;
    drop(tx);
    let sent = Arc::new(AtomicU64::new(0));
    let out_thread = {
        let (stop, sent, prefix) = (stop.clone(), sent.clone(), prefix.to_string());
        std::thread::Builder::new()
            .name("gateway_out".into())
            .spawn(move || forward_out(prefix, outgoing, id, clock, stop, sent))
            .context("starting the outgoing thread")?
    };
    tracing::info!(
        id = format!("{id:016x}"),
        key_prefix = cfg.key_prefix,
        "gateway up"
    );
    msgs::health::ready("gateway up");
    let mut next_ping = 0u64;
    let mut next_report = now_ns() + 5_000_000_000;
    while !stop.load(Ordering::Relaxed) && ipc.wait(Duration::ZERO) {
        let now = clock.now();
        if now >= next_ping {
            next_ping = now + PING_PERIOD_NS;
            let _ = session
                .put(
                    clock_key.clone(),
                    ClockMsg::Ping { from: id, t1: now }.encode(),
                )
                .congestion_control(zenoh::qos::CongestionControl::Drop)
                .express(true)
                .wait();
        }
        if now_ns() >= next_report {
            next_report = now_ns() + 5_000_000_000;
            tracing::info!(
                sent = sent.load(Ordering::Relaxed),
                delivered = inlets.delivered,
                refused = ?inlets.refused,
                "gateway"
            );
        }
        match rx.recv_timeout(Duration::from_millis(10)) {
            Ok(Inbound::Data {
                topic,
                payload,
                attachment,
                rx_host_ns,
            }) => inlets.data(topic, &payload, attachment.as_deref(), rx_host_ns, clock)?,
            Ok(Inbound::Clock { bytes, rx_host_ns }) => match ClockMsg::decode(&bytes) {
                Ok(ClockMsg::Ping { from, t1 }) if from != id => {
                    let pong = ClockMsg::Pong {
                        from: id,
                        to: from,
                        t1,
                        t2: rx_host_ns,
                        t3: clock.now(),
                    };
                    let _ = session
                        .put(clock_key.clone(), pong.encode())
                        .congestion_control(zenoh::qos::CongestionControl::Drop)
                        .express(true)
                        .wait();
                }
                Ok(ClockMsg::Pong {
                    from,
                    to,
                    t1,
                    t2,
                    t3,
                }) if to == id => {
                    let max = inlets.max_sync_age_ns;
                    inlets
                        .clocks
                        .entry(from)
                        .or_insert_with(|| OffsetEstimator::new(max))
                        .add(RoundTrip {
                            t1,
                            t2,
                            t3,
                            t4: rx_host_ns,
                        });
                }
                _ => {}
            },
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
    }
    stop.store(true, Ordering::Relaxed);
    match out_thread.join() {
        Ok(r) => r?,
        Err(_) => anyhow::bail!("the outgoing thread panicked"),
    }
    drop(subscribers);
    let h = &inlets.hop_us;
    let report = Report {
        sent: sent.load(Ordering::Relaxed),
        delivered: inlets.delivered,
        refused: inlets.refused,
        hop_us: [
            h.value_at_quantile(0.5) as f64,
            h.value_at_quantile(0.99) as f64,
            h.max() as f64,
        ],
        hop_n: h.len(),
    };
    tracing::info!(report = ?report, "gateway stopped");
    let _ = session.close().wait();
    Ok(report)
}
