//! Every process's log lines to the recorder (the `log` topic, written as `foxglove.Log`).
//!
//! A `tracing` layer ([`Forward`]) turns each event into a fixed-size [`msgs::LogLine`] and
//! offers it to a bounded queue (full: the line is dropped and counted, a logging burst never
//! blocks a loop); a thread of its own, with its own iceoryx2 node, publishes them. The loops
//! themselves never touch the queue: only a log call does, as it already formats its line.
//! Until [`start`] is called (a tool that is not a pipeline process) the layer does nothing.

use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};

use anyhow::{Context as _, Result};
use msgs::log_level;
use tracing::field::{Field, Visit};
use tracing::{Event, Level, Subscriber};
use tracing_subscriber::layer::{Context, Layer};

/// Lines waiting for the publishing thread, at most.
pub const QUEUE: usize = 256;

struct Queue {
    tx: SyncSender<msgs::LogLine>,
    process: String,
    thread: std::thread::JoinHandle<()>,
}

static QUEUE_TX: Mutex<Option<Queue>> = Mutex::new(None);
static DROPPED: AtomicU64 = AtomicU64::new(0);

/// Lines dropped because the queue was full.
pub fn dropped() -> u64 {
    DROPPED.load(Ordering::Relaxed)
}

/// The layer; install it with the process's subscriber.
#[derive(Debug, Default, Clone, Copy)]
pub struct Forward;

struct Text(String);

impl Visit for Text {
    fn record_str(&mut self, field: &Field, value: &str) {
        if field.name() == "message" {
            self.0.insert_str(0, value);
        } else {
            self.0.push_str(&format!(" {}={value}", field.name()));
        }
    }
    fn record_debug(&mut self, field: &Field, value: &dyn std::fmt::Debug) {
        if field.name() == "message" {
            self.0.insert_str(0, &format!("{value:?}"));
        } else {
            self.0.push_str(&format!(" {}={value:?}", field.name()));
        }
    }
}

fn level_code(l: &Level) -> u8 {
    match *l {
        Level::ERROR => log_level::ERROR,
        Level::WARN => log_level::WARNING,
        Level::INFO => log_level::INFO,
        _ => log_level::DEBUG,
    }
}

/// The line of an event.
fn line(process: &str, event: &Event<'_>) -> msgs::LogLine {
    let mut text = Text(String::new());
    event.record(&mut text);
    let meta = event.metadata();
    let mut l = msgs::LogLine::new(
        process,
        meta.target(),
        level_code(meta.level()),
        text.0.trim_start(),
    );
    l.mono_ns = msgs::clock::now_ns();
    l.wall_ns = msgs::clock::wall_ns();
    l
}

impl<S: Subscriber> Layer<S> for Forward {
    fn on_event(&self, event: &Event<'_>, _ctx: Context<'_, S>) {
        let guard = QUEUE_TX.lock().unwrap_or_else(|e| e.into_inner());
        let Some(q) = guard.as_ref() else { return };
        match q.tx.try_send(line(&q.process, event)) {
            Ok(()) | Err(TrySendError::Disconnected(_)) => {}
            Err(TrySendError::Full(_)) => {
                DROPPED.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}

fn publish(rx: Receiver<msgs::LogLine>, mut tx: msgs::ipc::Pub<msgs::LogLine>) {
    for l in rx {
        let _ = tx.send(l);
    }
}

/// Forward this process's log lines, as `process`, on `prefix`'s `log` topic (once per
/// process; a second call does nothing). A process whose lines cannot be forwarded runs on
/// with a warning: its log still goes to standard error.
pub fn start(process: &str, prefix: &str) {
    if let Err(e) = try_start(process, prefix) {
        tracing::warn!("log lines not forwarded to the recorder: {e:#}");
    }
}

fn try_start(process: &str, prefix: &str) -> Result<()> {
    if QUEUE_TX.lock().unwrap_or_else(|e| e.into_inner()).is_some() {
        return Ok(());
    }
    let (tx, rx) = sync_channel(QUEUE);
    let (ok_tx, ok_rx) = sync_channel(1);
    let (name, prefix) = (format!("{process}_log"), prefix.to_string());
    let thread = std::thread::Builder::new()
        .name("log-forward".into())
        .spawn(move || {
            let port = msgs::ipc::Ipc::new(&name, &prefix)
                .and_then(|ipc| Ok((ipc.publisher(msgs::topics::LOG)?, ipc)));
            match port {
                Ok((publisher, _ipc)) => {
                    let _ = ok_tx.send(Ok(()));
                    publish(rx, publisher);
                }
                Err(e) => {
                    let _ = ok_tx.send(Err(e));
                }
            }
        })
        .context("starting the log thread")?;
    ok_rx
        .recv()
        .context("the log thread ended")?
        .context("the log thread's node")?;
    *QUEUE_TX.lock().unwrap_or_else(|e| e.into_inner()) = Some(Queue {
        tx,
        process: process.into(),
        thread,
    });
    Ok(())
}

/// Publish what is queued and end the thread (its node is removed cleanly); later lines are
/// only printed.
pub fn stop() {
    let q = QUEUE_TX.lock().unwrap_or_else(|e| e.into_inner()).take();
    if let Some(q) = q {
        drop(q.tx);
        let _ = q.thread.join();
    }
}
