//! The pipeline's clock: `CLOCK_MONOTONIC` in nanoseconds, the same in every process.

/// Now, in nanoseconds of `CLOCK_MONOTONIC`.
#[allow(unsafe_code)]
pub fn now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    debug_assert_eq!(rc, 0);
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Now on the wall clock, in nanoseconds since the Unix epoch (0 before it): for times that
/// must line up with the world (recordings, log lines), never for latencies.
pub fn wall_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// Now, in seconds of `CLOCK_MONOTONIC` (the unit the stage objects use).
pub fn now_s() -> f64 {
    ns_to_s(now_ns())
}

/// Nanoseconds to seconds.
pub fn ns_to_s(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

/// Seconds to nanoseconds (0 for negative or non-finite input).
pub fn s_to_ns(s: f64) -> u64 {
    if s.is_finite() && s > 0.0 {
        (s * 1e9).round() as u64
    } else {
        0
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn monotonic_and_agrees_with_std() {
        let a = super::now_ns();
        let i = std::time::Instant::now();
        std::thread::sleep(std::time::Duration::from_millis(20));
        let b = super::now_ns();
        let d = i.elapsed().as_nanos() as i64;
        assert!(b > a);
        // std's Instant is CLOCK_MONOTONIC too: the two spans agree to well under a millisecond.
        assert!(((b - a) as i64 - d).abs() < 1_000_000, "{} vs {d}", b - a);
    }
}
