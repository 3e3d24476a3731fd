//! The other host's clock, seen from this one.
//!
//! Stage stamps are `CLOCK_MONOTONIC` nanoseconds, each host's own: not comparable across
//! machines. Each gateway sends a ping every [`PING_PERIOD_NS`] with its send time `t1`; the
//! other answers at once with its receive and send times `t2`, `t3`; back at `t4` the offset of
//! the other clock is `θ = ((t2 − t1) + (t3 − t4)) / 2` and the exchange's delay
//! `δ = (t4 − t1) − (t3 − t2)`. Whatever the asymmetry of the link, the true offset lies within
//! `θ ± δ/2` (NTP's bound). The estimate is the exchange of least delay among the last
//! [`WINDOW`], its bound `δ/2` plus the clocks' largest drift ([`MAX_DRIFT_PPM`]) times the
//! time since it; none is given once the newest exchange is older than `max_age_ns` (a cut
//! link): the gateway then forwards nothing timed, and the control PC's watchdogs act.

use std::collections::VecDeque;

/// Round trips kept.
pub const WINDOW: usize = 32;
/// Ping period (ns).
pub const PING_PERIOD_NS: u64 = 100_000_000;
/// The largest rate difference of two hosts' clocks assumed (parts per million): crystal
/// oscillators are within ±50 ppm each.
pub const MAX_DRIFT_PPM: f64 = 100.0;

/// One exchange: `t1` and `t4` on this host's clock, `t2` and `t3` on the other's (ns).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RoundTrip {
    /// Ping sent (here).
    pub t1: u64,
    /// Ping received (there).
    pub t2: u64,
    /// Pong sent (there).
    pub t3: u64,
    /// Pong received (here).
    pub t4: u64,
}

impl RoundTrip {
    /// The other clock minus this one (ns).
    pub fn offset_ns(&self) -> i128 {
        ((self.t2 as i128 - self.t1 as i128) + (self.t3 as i128 - self.t4 as i128)) / 2
    }

    /// Time on the link (ns): the round trip minus the other side's turnaround; `None` for an
    /// impossible exchange (times going back).
    pub fn delay_ns(&self) -> Option<u64> {
        let rtt = self.t4.checked_sub(self.t1)?;
        let turn = self.t3.checked_sub(self.t2)?;
        rtt.checked_sub(turn)
    }
}

/// The offset and how far it can be off.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Offset {
    /// The other clock minus this one (ns).
    pub offset_ns: i128,
    /// The true offset is within `offset_ns ± bound_ns`.
    pub bound_ns: u64,
}

impl Offset {
    /// A time of the other clock on this one, made older by the bound: never later than the
    /// true time (ns, saturating at 0).
    pub fn to_local_oldest(&self, remote_ns: u64) -> u64 {
        let l = remote_ns as i128 - self.offset_ns - self.bound_ns as i128;
        l.clamp(0, u64::MAX as i128) as u64
    }
}

/// The estimator of one other host's clock.
#[derive(Debug, Clone)]
pub struct OffsetEstimator {
    trips: VecDeque<(RoundTrip, u64)>,
    max_age_ns: u64,
}

impl OffsetEstimator {
    /// No estimate once the newest round trip is older than `max_age_ns`.
    pub fn new(max_age_ns: u64) -> Self {
        Self {
            trips: VecDeque::with_capacity(WINDOW),
            max_age_ns,
        }
    }

    /// Add an exchange; false (and ignored) when it is impossible.
    pub fn add(&mut self, rt: RoundTrip) -> bool {
        let Some(d) = rt.delay_ns() else {
            return false;
        };
        if self.trips.len() == WINDOW {
            self.trips.pop_front();
        }
        self.trips.push_back((rt, d));
        true
    }

    /// The estimate at `now_ns` (this clock), if a recent exchange exists.
    pub fn estimate(&self, now_ns: u64) -> Option<Offset> {
        let newest = self.trips.back()?.0.t4;
        if now_ns.saturating_sub(newest) > self.max_age_ns {
            return None;
        }
        let (rt, d) = self.trips.iter().min_by_key(|(_, d)| *d)?;
        let drift = (now_ns.saturating_sub(rt.t4) as f64 * MAX_DRIFT_PPM * 1e-6).ceil() as u64;
        Some(Offset {
            offset_ns: rt.offset_ns(),
            bound_ns: d.div_ceil(2) + drift,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A host whose clock is `offset` ahead, a link of `up`/`down` ns each way.
    fn exchange(t1: u64, offset: i64, up: u64, turn: u64, down: u64) -> RoundTrip {
        let t2 = (t1 + up) as i64 + offset;
        let t3 = t2 + turn as i64;
        RoundTrip {
            t1,
            t2: t2 as u64,
            t3: t3 as u64,
            t4: t1 + up + turn + down,
        }
    }

    #[test]
    fn the_bound_holds_for_any_asymmetry_and_the_best_exchange_wins() {
        let offset = 5_000_000_000i64; // 5 s ahead
        let mut e = OffsetEstimator::new(2_000_000_000);
        assert!(e.estimate(0).is_none());
        // A slow exchange, then a fast one: the fast one decides.
        e.add(exchange(1_000_000_000, offset, 3_000_000, 10_000, 200_000));
        e.add(exchange(1_100_000_000, offset, 60_000, 10_000, 40_000));
        let now = 1_100_200_000;
        let o = e.estimate(now).unwrap();
        assert!(
            (o.offset_ns - offset as i128).abs() <= o.bound_ns as i128,
            "{o:?}"
        );
        assert!(o.bound_ns <= 50_000 + 100, "{o:?}");
        // A remote stamp moved here is never later than its true local time.
        let remote = 1_100_150_000u64 + offset as u64;
        assert!(o.to_local_oldest(remote) <= 1_100_150_000);
        assert!(1_100_150_000 - o.to_local_oldest(remote) <= 2 * o.bound_ns);
        // Entirely one-sided links still keep the truth inside the bound.
        for (up, down) in [(100_000, 0), (0, 100_000), (1, 5_000_000)] {
            let rt = exchange(10_000_000_000, -offset, up, 5_000, down);
            let d = rt.delay_ns().unwrap() as i128;
            assert!((rt.offset_ns() + offset as i128).abs() <= (d + 1) / 2);
        }
        // Drift widens the bound with time; a silent link ends the estimate.
        let later = e.estimate(now + 1_000_000_000).unwrap();
        assert!(later.bound_ns >= o.bound_ns + 99_000, "{later:?}");
        assert!(e.estimate(now + 2_100_000_000).is_none());
        // Impossible exchanges are refused.
        assert!(!e.add(RoundTrip {
            t1: 10,
            t2: 5,
            t3: 4,
            t4: 20
        }));
    }
}
