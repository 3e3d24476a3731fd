//! How well perception tracked the person, against the simulator's ground truth: for every
//! body point that wears a marker (the cell's `[[markers]]`), while the person is in the cell,
//! the share of the time its track was `valid` (a frame accepted within the tracker's
//! `valid_age_s`: coverage), the position error of the published estimate (at the estimate's
//! time, so the latency compensation's error is in it) while valid — p50, p95, max — and the
//! longest stretch without a valid track. Sampled at every estimate the planner receives.
//! Beside it, where the simulator can give the truth at any time (`hrc sim`, `hrc eval`), the
//! error at the frame: the filter's own state after its newest frame against the true point
//! at that frame's capture time — the cameras' measurement and fusion without the latency
//! compensation's extrapolation, the figure comparable with a camera's stated accuracy.
//! Memory stays flat however long the run: errors go into 0.1 mm bins up to [`ERROR_MAX_M`].

use nalgebra::Vector3;
use perception::{ObstacleEstimate, TrackStatus};
use serde::Serialize;

/// Errors above this (m) share the last bin (the max stays exact).
pub const ERROR_MAX_M: f64 = 0.5;
const BIN_M: f64 = 1e-4;
const BINS: usize = (ERROR_MAX_M / BIN_M) as usize + 1;

/// One point's figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PointFigures {
    /// The body point (`right_wrist`, `neck`, …).
    pub point: &'static str,
    /// Its marker.
    pub marker_id: u32,
    /// Seconds the point was in the cell (sampled).
    pub in_cell_s: f64,
    /// Share of that time with a valid track (%); `None` when it was never in the cell.
    pub coverage_pct: Option<f64>,
    /// Position error while valid (m): median, 95th percentile, largest.
    pub error_p50_m: Option<f64>,
    pub error_p95_m: Option<f64>,
    pub error_max_m: Option<f64>,
    /// The error at the frame while valid (m): median, 95th percentile; `None` where it was
    /// not measured (a recording) or the track was never valid.
    pub frame_error_p50_m: Option<f64>,
    pub frame_error_p95_m: Option<f64>,
    /// The longest stretch in the cell without a valid track (s).
    pub longest_gap_s: f64,
}

/// The run's tracking figures: the hand's (the right wrist's marker) and every marked point's.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrackingFigures {
    /// The hand's, when it wears a marker.
    pub hand: Option<PointFigures>,
    /// Every marked point's, the hand's first.
    pub points: Vec<PointFigures>,
}

/// Errors in 0.1 mm bins.
#[derive(Debug, Clone)]
struct Histogram {
    n: u64,
    bins: Vec<u32>,
    max: f64,
}

impl Histogram {
    fn new() -> Self {
        Self {
            n: 0,
            bins: vec![0; BINS],
            max: 0.0,
        }
    }

    fn add(&mut self, e: f64) {
        if e.is_finite() {
            self.n += 1;
            self.max = self.max.max(e);
            self.bins[((e / BIN_M) as usize).min(BINS - 1)] += 1;
        }
    }

    fn quantile(&self, q: f64) -> Option<f64> {
        if self.n == 0 {
            return None;
        }
        let rank = ((q * self.n as f64).ceil() as u64).clamp(1, self.n);
        let mut seen = 0u64;
        for (k, &n) in self.bins.iter().enumerate() {
            seen += n as u64;
            if seen >= rank {
                // The bin's upper edge, never above the largest error seen.
                return Some(((k + 1) as f64 * BIN_M).min(self.max));
            }
        }
        Some(self.max)
    }
}

#[derive(Debug, Clone)]
struct Meter {
    point: body::Point,
    marker_id: u32,
    samples: u64,
    valid: u64,
    error: Histogram,
    frame_error: Histogram,
    gap_start: Option<f64>,
    longest_gap: f64,
    last_t: f64,
}

/// The meter of a run.
#[derive(Debug, Clone)]
pub struct TrackingMeter {
    meters: Vec<Meter>,
    dt: f64,
}

impl TrackingMeter {
    /// For the cell's `markers`, sampled every `dt` seconds.
    pub fn new(markers: &[perception::MarkerMap], dt: f64) -> Self {
        let wrist = body::Point::RightWrist;
        let mut ordered: Vec<_> = markers.to_vec();
        ordered.sort_by_key(|m| m.point != wrist);
        Self {
            meters: ordered
                .iter()
                .map(|m| Meter {
                    point: m.point,
                    marker_id: m.id,
                    samples: 0,
                    valid: 0,
                    error: Histogram::new(),
                    frame_error: Histogram::new(),
                    gap_start: None,
                    longest_gap: 0.0,
                    last_t: 0.0,
                })
                .collect(),
            dt,
        }
    }

    /// The estimate `est` at `t`, the true marker positions `truth(point)` (`None`: not in
    /// the cell).
    pub fn observe(
        &mut self,
        t: f64,
        est: &ObstacleEstimate,
        truth: impl Fn(body::Point) -> Option<Vector3<f64>>,
    ) {
        self.observe_tracks(
            t,
            |point, id| {
                let track = &est.points[point as usize];
                (track.marker_id == Some(id) && track.status == TrackStatus::Valid)
                    .then_some(track.mean)
            },
            truth,
        );
    }

    /// As [`Self::observe`], the estimate given by `valid(point, marker_id)`: the point's
    /// tracked position when its track of that marker is valid (a recorded estimate's).
    pub fn observe_tracks(
        &mut self,
        t: f64,
        valid: impl Fn(body::Point, u32) -> Option<Vector3<f64>>,
        truth: impl Fn(body::Point) -> Option<Vector3<f64>>,
    ) {
        let dt = self.dt;
        for m in &mut self.meters {
            let Some(p) = truth(m.point) else {
                // Left the cell untracked: the gap ran to the end of its last sample.
                if let Some(s) = m.gap_start.take() {
                    m.longest_gap = m.longest_gap.max(m.last_t + dt - s);
                }
                continue;
            };
            m.samples += 1;
            m.last_t = t;
            if let Some(mean) = valid(m.point, m.marker_id) {
                m.valid += 1;
                m.error.add((mean - p).norm());
                if let Some(s) = m.gap_start.take() {
                    m.longest_gap = m.longest_gap.max(t - s);
                }
            } else if m.gap_start.is_none() {
                m.gap_start = Some(t);
            }
        }
    }

    /// The error at the frame of `point`'s valid track at this sample: its filter's position
    /// after the newest frame against the truth at that frame's capture time (m).
    pub fn frame_error(&mut self, point: body::Point, error_m: f64) {
        if let Some(m) = self.meters.iter_mut().find(|m| m.point == point) {
            m.frame_error.add(error_m);
        }
    }

    /// The figures so far.
    pub fn figures(&self) -> TrackingFigures {
        let points: Vec<PointFigures> = self
            .meters
            .iter()
            .map(|m| {
                let open = m.gap_start.map_or(0.0, |s| m.last_t + self.dt - s);
                PointFigures {
                    point: m.point.name(),
                    marker_id: m.marker_id,
                    in_cell_s: m.samples as f64 * self.dt,
                    coverage_pct: (m.samples > 0)
                        .then(|| 100.0 * m.valid as f64 / m.samples as f64),
                    error_p50_m: m.error.quantile(0.5),
                    error_p95_m: m.error.quantile(0.95),
                    error_max_m: (m.error.n > 0).then_some(m.error.max),
                    frame_error_p50_m: m.frame_error.quantile(0.5),
                    frame_error_p95_m: m.frame_error.quantile(0.95),
                    longest_gap_s: m.longest_gap.max(open),
                }
            })
            .collect();
        TrackingFigures {
            hand: points
                .first()
                .filter(|p| p.point == body::Point::RightWrist.name())
                .cloned(),
            points,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn est(status: TrackStatus, id: u32, at: Vector3<f64>) -> ObstacleEstimate {
        let mut e = ObstacleEstimate {
            status,
            time: 0.0,
            age_s: 0.0,
            mean: at,
            cov: nalgebra::Matrix3::identity(),
            velocity: Vector3::zeros(),
            predictions: [perception::Prediction::NONE; perception::tracker::MAX_HORIZONS],
            n_predictions: 0,
            body: Default::default(),
            points: [perception::PointTrack::NONE; body::POINTS],
            cameras: 1,
        };
        let p = &mut e.points[body::Point::RightWrist as usize];
        p.marker_id = Some(id);
        p.status = status;
        p.mean = at;
        e
    }

    #[test]
    fn coverage_errors_and_gaps_are_counted_while_the_point_is_in_the_cell() {
        let map = [perception::MarkerMap {
            id: 0,
            point: body::Point::RightWrist,
        }];
        let mut m = TrackingMeter::new(&map, 0.01);
        let truth = Vector3::new(0.5, 0.0, 0.3);
        // 1 s away (not counted), then 2 s in: 0.5 s valid at 2 mm, 0.3 s lost, 1.2 s valid at
        // 4 mm.
        for k in 0..300 {
            let t = k as f64 * 0.01;
            let (in_cell, status, err) = match k {
                0..=99 => (false, TrackStatus::NoTrack, 0.0),
                100..=149 => (true, TrackStatus::Valid, 0.002),
                150..=179 => (true, TrackStatus::Lost, 0.0),
                _ => (true, TrackStatus::Valid, 0.004),
            };
            let e = est(status, 0, truth + Vector3::new(err, 0.0, 0.0));
            m.observe(t, &e, |_| in_cell.then_some(truth));
        }
        let f = m.figures();
        let h = f.hand.unwrap();
        assert!((h.in_cell_s - 2.0).abs() < 1e-9, "{h:?}");
        assert!((h.coverage_pct.unwrap() - 85.0).abs() < 1e-9, "{h:?}");
        assert!((h.longest_gap_s - 0.3).abs() < 1e-9, "{h:?}");
        assert!((h.error_p50_m.unwrap() - 0.004).abs() < 2e-4, "{h:?}");
        assert!((h.error_max_m.unwrap() - 0.004).abs() < 1e-12, "{h:?}");
        // 50 of 170 valid samples at 2 mm: the 5th percentile would be 2 mm, the 95th 4 mm.
        assert!((h.error_p95_m.unwrap() - 0.004).abs() < 2e-4, "{h:?}");
        // A gap that ends by leaving the cell counts as one still open at the end does.
        let mut m = TrackingMeter::new(&map, 0.01);
        for k in 0..50 {
            let (in_cell, status) = (
                k < 40,
                if k < 10 {
                    TrackStatus::Valid
                } else {
                    TrackStatus::Lost
                },
            );
            m.observe(k as f64 * 0.01, &est(status, 0, truth), |_| {
                in_cell.then_some(truth)
            });
        }
        assert!((m.figures().hand.unwrap().longest_gap_s - 0.3).abs() < 1e-9);
        // No error at the frame unless one is given; the given ones their own figures.
        assert_eq!(h.frame_error_p95_m, None);
        let mut m2 = TrackingMeter::new(&map, 0.01);
        for k in 0..100 {
            m2.frame_error(body::Point::RightWrist, if k < 90 { 0.001 } else { 0.003 });
            // A point without a marker is not metered.
            m2.frame_error(body::Point::Neck, 1.0);
        }
        let h2 = m2.figures().hand.unwrap();
        assert!(
            (h2.frame_error_p50_m.unwrap() - 0.001).abs() < 2e-4,
            "{h2:?}"
        );
        assert!(
            (h2.frame_error_p95_m.unwrap() - 0.003).abs() < 2e-4,
            "{h2:?}"
        );
        assert_eq!(m2.figures().points.len(), 1);
        // Another marker's track is not this point's.
        let mut m = TrackingMeter::new(&map, 0.01);
        m.observe(0.0, &est(TrackStatus::Valid, 7, truth), |_| Some(truth));
        assert_eq!(m.figures().hand.unwrap().coverage_pct, Some(0.0));
        // Never in the cell: no coverage to speak of.
        let m = TrackingMeter::new(&map, 0.01);
        assert_eq!(m.figures().hand.unwrap().coverage_pct, None);
    }
}
