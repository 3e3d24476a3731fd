//! The machine's CPU time over a run, from the aggregate `cpu` line of `/proc/stat`.
//!
//! On a virtual machine the *steal* share (time the hypervisor gave this guest's virtual CPUs
//! to other guests) sets the latency tails of the 1 kHz loop and of every wake-up, and nothing
//! in this project's configuration removes it. A run summary therefore carries the shares, so
//! a latency figure is never read without the state of the machine it was measured on.

use serde::Serialize;

/// Cumulative CPU time over all CPUs, in clock ticks (`/proc/stat`, see proc(5)).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CpuTimes {
    pub user: u64,
    pub nice: u64,
    pub system: u64,
    pub idle: u64,
    pub iowait: u64,
    pub irq: u64,
    pub softirq: u64,
    pub steal: u64,
}

/// The shares of CPU time between two readings (percent of all CPUs' time).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CpuShare {
    /// user, nice, system, irq and softirq.
    pub busy_pct: f64,
    pub idle_pct: f64,
    pub iowait_pct: f64,
    /// Taken by the hypervisor for other guests.
    pub steal_pct: f64,
}

impl CpuTimes {
    /// The aggregate `cpu` line of a `/proc/stat` text; `None` if it is missing or malformed.
    /// Kernels before 2.6.11 have no steal column; it then reads as 0.
    pub fn parse(stat: &str) -> Option<Self> {
        let line = stat
            .lines()
            .find(|l| l.split_whitespace().next() == Some("cpu"))?;
        let v: Vec<u64> = line
            .split_whitespace()
            .skip(1)
            .map(str::parse)
            .collect::<Result<_, _>>()
            .ok()?;
        if v.len() < 7 {
            return None;
        }
        Some(Self {
            user: v[0],
            nice: v[1],
            system: v[2],
            idle: v[3],
            iowait: v[4],
            irq: v[5],
            softirq: v[6],
            steal: v.get(7).copied().unwrap_or(0),
        })
    }

    /// This machine's reading now; `None` where `/proc/stat` cannot be read.
    pub fn now() -> Option<Self> {
        Self::parse(&std::fs::read_to_string("/proc/stat").ok()?)
    }

    /// The shares from `earlier` to `self`; `None` if no time passed or the counters went
    /// backwards (a different machine's reading).
    pub fn share_since(&self, earlier: &Self) -> Option<CpuShare> {
        let d = |a: u64, b: u64| a.checked_sub(b);
        let busy = d(self.user, earlier.user)?
            + d(self.nice, earlier.nice)?
            + d(self.system, earlier.system)?
            + d(self.irq, earlier.irq)?
            + d(self.softirq, earlier.softirq)?;
        let idle = d(self.idle, earlier.idle)?;
        let iowait = d(self.iowait, earlier.iowait)?;
        let steal = d(self.steal, earlier.steal)?;
        let total = busy + idle + iowait + steal;
        if total == 0 {
            return None;
        }
        let pct = |x: u64| 100.0 * x as f64 / total as f64;
        Some(CpuShare {
            busy_pct: pct(busy),
            idle_pct: pct(idle),
            iowait_pct: pct(iowait),
            steal_pct: pct(steal),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const A: &str = "cpu  100 5 50 800 10 2 3 30 0 0\ncpu0 50 2 25 400 5 1 1 15 0 0\nintr 1 2\n";
    const B: &str = "cpu  160 5 70 1000 10 4 5 130 0 0\ncpu0 80 2 35 500 5 2 2 65 0 0\n";

    #[test]
    fn shares_come_from_the_aggregate_line_and_add_up() {
        let a = CpuTimes::parse(A).unwrap();
        let b = CpuTimes::parse(B).unwrap();
        assert_eq!(a.steal, 30);
        let s = b.share_since(&a).unwrap();
        // busy 60 + 20 + 2 + 2 = 84, idle 200, iowait 0, steal 100: 384 ticks.
        assert!((s.busy_pct - 8400.0 / 384.0).abs() < 1e-9);
        assert!((s.idle_pct - 20000.0 / 384.0).abs() < 1e-9);
        assert!((s.steal_pct - 10000.0 / 384.0).abs() < 1e-9);
        let sum = s.busy_pct + s.idle_pct + s.iowait_pct + s.steal_pct;
        assert!((sum - 100.0).abs() < 1e-9);
    }

    #[test]
    fn malformed_or_backwards_readings_give_none() {
        assert_eq!(CpuTimes::parse("cpu0 1 2 3 4 5 6 7\n"), None);
        assert_eq!(CpuTimes::parse("cpu 1 2 x 4 5 6 7\n"), None);
        assert_eq!(CpuTimes::parse("cpu 1 2 3\n"), None);
        let old = CpuTimes::parse("cpu 1 2 3 4 5 6 7\n").unwrap();
        assert_eq!(old.steal, 0);
        let a = CpuTimes::parse(A).unwrap();
        let b = CpuTimes::parse(B).unwrap();
        assert_eq!(a.share_since(&b), None);
        assert_eq!(a.share_since(&a), None);
    }

    #[test]
    fn this_machine_can_be_read() {
        if std::path::Path::new("/proc/stat").exists() {
            let t = CpuTimes::now().expect("/proc/stat parses");
            assert!(t.user + t.system + t.idle > 0);
        }
    }
}
