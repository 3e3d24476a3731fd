//! Progress of a long batch (`hrc eval`, `hrc tune`) on standard error: a bar redrawn in place
//! on a terminal; elsewhere (a log file, CI, a pipe) one log line per tenth, so a redirected log
//! never holds a line of carriage returns.

use std::io::Write;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// Progress over `total` items.
#[derive(Debug)]
pub struct Progress {
    what: &'static str,
    total: usize,
    start: Instant,
    terminal: bool,
    logged_tenths: AtomicUsize,
}

impl Progress {
    /// Progress over `total` `what` (plural noun), drawn as a bar when standard error is a
    /// terminal.
    pub fn new(what: &'static str, total: usize) -> Self {
        Self::with_terminal(
            what,
            total,
            std::io::IsTerminal::is_terminal(&std::io::stderr()),
        )
    }

    /// As [`Progress::new`], saying whether to draw on a terminal.
    pub fn with_terminal(what: &'static str, total: usize, terminal: bool) -> Self {
        Self {
            what,
            total: total.max(1),
            start: Instant::now(),
            terminal,
            logged_tenths: AtomicUsize::new(0),
        }
    }

    /// The text for `n` done: counts, elapsed and remaining seconds.
    pub fn text(&self, n: usize) -> String {
        let el = self.start.elapsed().as_secs_f64();
        let left = el / n.max(1) as f64 * self.total.saturating_sub(n) as f64;
        format!(
            "{n}/{} {}, {el:.0} s elapsed, {left:.0} s left",
            self.total, self.what
        )
    }

    /// Whether `n` done crosses into a new tenth (what a non-terminal logs).
    pub fn new_tenth(&self, n: usize) -> bool {
        let tenth = n * 10 / self.total;
        self.logged_tenths.fetch_max(tenth, Ordering::Relaxed) < tenth
    }

    /// `n` items are done.
    pub fn done(&self, n: usize) {
        if self.terminal {
            let w = 30;
            let filled = (n * w / self.total).min(w);
            eprint!(
                "\r[{}{}] {}   ",
                "#".repeat(filled),
                ".".repeat(w - filled),
                self.text(n)
            );
            let _ = std::io::stderr().flush();
        } else if self.new_tenth(n) {
            tracing::info!("{}", self.text(n));
        }
    }

    /// The batch is over (ends the bar's line).
    pub fn finish(&self) {
        if self.terminal {
            eprintln!();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn off_a_terminal_each_tenth_is_told_once() {
        let p = Progress::with_terminal("runs", 40, false);
        let told: Vec<usize> = (1..=40).filter(|&n| p.new_tenth(n)).collect();
        assert_eq!(told, [4, 8, 12, 16, 20, 24, 28, 32, 36, 40]);
        assert!(p.text(10).starts_with("10/40 runs, "));
        // Fewer items than tenths: each one.
        let p = Progress::with_terminal("runs", 3, false);
        assert_eq!((1..=3).filter(|&n| p.new_tenth(n)).count(), 3);
    }
}
