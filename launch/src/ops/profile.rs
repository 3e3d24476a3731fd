//! `hrc profile FILE.mcap`: per-stage and end-to-end latency from the stage stamps the samples
//! carry (`docs/design.md` §2), the bridge's 1 kHz period error and overruns, and message rates.
//!
//! Latency is taken from the bridge's published state: every state carries the stamps of the
//! setpoint it used, which carries the estimate's, which carries the observation's. For each
//! observation only the first state that reflects it counts ("camera sample to the first 1 kHz
//! command that reflects it").

use std::collections::HashSet;

use msgs::{STAGE_NAMES, Stage};
use serde::Serialize;

use crate::ops::recording::Recording;
use crate::ops::records::StateRec;

/// Percentiles of a sample (µs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Percentiles {
    /// Samples.
    pub n: usize,
    pub p50_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
}

impl Percentiles {
    /// Of nanosecond values (None when empty).
    pub fn of(mut ns: Vec<u64>) -> Option<Self> {
        if ns.is_empty() {
            return None;
        }
        ns.sort_unstable();
        let q = |p: f64| {
            let i = ((p * ns.len() as f64).ceil() as usize).clamp(1, ns.len()) - 1;
            ns[i] as f64 * 1e-3
        };
        Some(Self {
            n: ns.len(),
            p50_us: q(0.5),
            p99_us: q(0.99),
            p999_us: q(0.999),
            max_us: *ns.last().expect("non-empty") as f64 * 1e-3,
        })
    }
}

/// One row of the latency table.
#[derive(Debug, Clone, Serialize)]
pub struct Span {
    /// From stage.
    pub from: &'static str,
    /// To stage.
    pub to: &'static str,
    /// Percentiles.
    pub latency: Option<Percentiles>,
}

/// A profile of a recording.
#[derive(Debug, Clone, Serialize)]
pub struct Profile {
    /// Per-stage spans and the end-to-end ones.
    pub spans: Vec<Span>,
    /// Bridge cycle start minus its deadline.
    pub period_error: Option<Percentiles>,
    /// Bridge cycles that started more than 1 ms late.
    pub late_over_1ms: usize,
    /// Bridge overruns as the bridge counted them (cycle work past the next deadline).
    pub overruns: u64,
    /// Messages per second by topic.
    pub rates_hz: Vec<(String, f64)>,
    /// Recording length (s).
    pub duration_s: f64,
}

const SPANS: [(Stage, Stage); 9] = [
    (Stage::CameraOut, Stage::PerceptionIn),
    (Stage::PerceptionIn, Stage::PerceptionOut),
    (Stage::PerceptionOut, Stage::PlannerIn),
    (Stage::PlannerIn, Stage::PlannerOut),
    (Stage::PlannerOut, Stage::BridgeIn),
    (Stage::BridgeIn, Stage::BridgeOut),
    // End to end: pipeline-added (camera publish → command), and from the exposure.
    (Stage::CameraOut, Stage::BridgeOut),
    (Stage::Capture, Stage::BridgeOut),
    (Stage::PerceptionOut, Stage::BridgeOut),
];

/// The first state reflecting each observation.
pub fn first_reflecting(states: &[StateRec]) -> Vec<&StateRec> {
    let mut seen = HashSet::new();
    states
        .iter()
        .filter(|s| s.header.source_seq.is_some_and(|q| seen.insert(q)))
        .collect()
}

/// Profile a recording.
pub fn profile(r: &Recording) -> Profile {
    let states: Vec<StateRec> = r.states.iter().map(|a| a.rec).collect();
    let firsts = first_reflecting(&states);
    let spans = SPANS
        .iter()
        .map(|&(a, b)| Span {
            from: STAGE_NAMES[a as usize],
            to: STAGE_NAMES[b as usize],
            latency: Percentiles::of(
                firsts
                    .iter()
                    .filter_map(|s| s.header.header().span(a, b))
                    .collect(),
            ),
        })
        .collect();
    let errs: Vec<u64> = states
        .iter()
        .filter_map(|s| s.header.stamps_ns.bridge_in.checked_sub(s.deadline_ns))
        .collect();
    let late = errs.iter().filter(|&&e| e > 1_000_000).count();
    let times: Vec<u64> = r
        .states
        .iter()
        .map(|a| a.log_time)
        .chain(r.markers.iter().map(|a| a.log_time))
        .collect();
    let duration_s = match (times.iter().min(), times.iter().max()) {
        (Some(a), Some(b)) if b > a => (b - a) as f64 * 1e-9,
        _ => 0.0,
    };
    Profile {
        spans,
        period_error: Percentiles::of(errs),
        late_over_1ms: late,
        overruns: states.last().map_or(0, |s| s.overruns),
        rates_hz: r
            .channels
            .iter()
            .map(|c| {
                (
                    c.topic.clone(),
                    if duration_s > 0.0 {
                        c.count as f64 / duration_s
                    } else {
                        0.0
                    },
                )
            })
            .collect(),
        duration_s,
    }
}

/// A text table of a profile.
pub fn table(p: &Profile) -> String {
    let mut s = format!(
        "recording: {:.1} s\n\nlatency (first 1 kHz state reflecting each observation)\n| from | to | n | p50 (µs) | p99 (µs) | p99.9 (µs) | max (µs) |\n|---|---|---|---|---|---|---|\n",
        p.duration_s
    );
    for sp in &p.spans {
        match sp.latency {
            Some(l) => {
                s += &format!(
                    "| {} | {} | {} | {:.1} | {:.1} | {:.1} | {:.1} |\n",
                    sp.from, sp.to, l.n, l.p50_us, l.p99_us, l.p999_us, l.max_us
                )
            }
            None => s += &format!("| {} | {} | 0 | – | – | – | – |\n", sp.from, sp.to),
        }
    }
    if let Some(e) = p.period_error {
        s += &format!(
            "\nbridge period error (cycle start − deadline): n {} p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs, max {:.1} µs; started > 1 ms late: {}; overruns: {}\n",
            e.n, e.p50_us, e.p99_us, e.p999_us, e.max_us, p.late_over_1ms, p.overruns
        );
    }
    s += "\nrates\n| topic | Hz |\n|---|---|\n";
    for (t, hz) in &p.rates_hz {
        s += &format!("| {t} | {hz:.1} |\n");
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_use_the_nearest_rank() {
        let p = Percentiles::of((1..=1000).map(|v| v * 1000).collect()).unwrap();
        assert_eq!(
            (p.n, p.p50_us, p.p99_us, p.p999_us, p.max_us),
            (1000, 500.0, 990.0, 999.0, 1000.0)
        );
        assert!(Percentiles::of(vec![]).is_none());
    }
}
