//! Liveness for a supervisor: systemd's `Type=notify` and `WatchdogSec=`.
//!
//! A process says `READY=1` once it is up ([`ready`]). When systemd asks for a watchdog
//! (`WATCHDOG_USEC`), a thread of its own sends `WATCHDOG=1` every half period — but only while
//! the process's main loop goes on beating ([`beat`], called by [`crate::ipc::Ipc::wait`] and the
//! WaitSet loop): a loop that hangs stops the pings, and systemd kills and restarts the process.
//! The loop itself only increments a counter (no allocation, no system call); the thread does
//! the talking. Without `NOTIFY_SOCKET` (not started by systemd) nothing is sent.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use sd_notify::NotifyState;

static BEATS: AtomicU64 = AtomicU64::new(0);

/// The main loop went round once more.
pub fn beat() {
    BEATS.fetch_add(1, Ordering::Relaxed);
}

/// Whether a ping is due: the main loop has beaten since the last check.
#[derive(Debug, Clone, Copy, Default)]
pub struct Pinger {
    last: Option<u64>,
}

impl Pinger {
    /// `beats` is the loop's counter now; true when it moved since the last call.
    pub fn alive(&mut self, beats: u64) -> bool {
        let moved = self.last != Some(beats);
        self.last = Some(beats);
        moved
    }
}

/// Tell the supervisor the process is up (`status` is shown by `systemctl status`), and start
/// the watchdog pings if it asked for them.
pub fn ready(status: &str) {
    if std::env::var_os("NOTIFY_SOCKET").is_none() {
        return;
    }
    if let Err(e) = sd_notify::notify(&[NotifyState::Ready, NotifyState::Status(status)]) {
        tracing::warn!("sd_notify READY: {e}");
    }
    let Some(period) = sd_notify::watchdog_enabled() else {
        return;
    };
    let every = (period / 2).max(Duration::from_millis(10));
    let spawned = std::thread::Builder::new()
        .name("watchdog".into())
        .spawn(move || {
            let mut pinger = Pinger::default();
            loop {
                if pinger.alive(BEATS.load(Ordering::Relaxed)) {
                    let _ = sd_notify::notify(&[NotifyState::Watchdog]);
                } else {
                    tracing::error!("main loop stalled: no watchdog ping");
                }
                std::thread::sleep(every);
            }
        });
    if let Err(e) = spawned {
        tracing::warn!("watchdog thread: {e}");
    }
}

/// Tell the supervisor the process is stopping.
pub fn stopping() {
    if std::env::var_os("NOTIFY_SOCKET").is_some() {
        let _ = sd_notify::notify(&[NotifyState::Stopping]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pings_only_while_the_loop_beats() {
        let mut p = Pinger::default();
        assert!(p.alive(0), "the first check after ready pings");
        assert!(!p.alive(0), "no beat since: a stalled loop");
        assert!(p.alive(5));
        assert!(!p.alive(5));
        assert!(p.alive(6));
    }
}
