//! The person from several markers (`docs/design.md` §11): every marker the camera reports is
//! routed by its id to the body point the cell maps it to (`[[markers]]`), each point has its
//! own filter ([`Tracker`]) with its multistep predictions, and the estimate is the person —
//! the right wrist as the hand the planner's Gaussian rules follow, every point with its
//! status, mean, covariance, velocity and predictions, and the capsules built from the points
//! that are tracked (the rest inferred around them from the operator station, or left out).

use body::{POINTS, Point};
use serde::{Deserialize, Serialize};

use crate::tracker::{
    ConfigError, Counters, InputError, MarkerObservation, ObstacleEstimate, Outcome, PointTrack,
    TrackStatus, Tracker, TrackerConfig,
};

/// One entry of the cell's `[[markers]]`: the marker with this id is worn on this body point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MarkerMap {
    /// The marker's id (the AprilTag id on a real camera).
    pub id: u32,
    /// The body point it is worn on.
    pub point: Point,
}

impl MarkerMap {
    /// The paper's setup: marker 0 on the right wrist, nothing else.
    pub const HAND_ONLY: [MarkerMap; 1] = [MarkerMap {
        id: 0,
        point: Point::RightWrist,
    }];
}

/// Check a marker map: at least one marker, one of them on the right wrist (the hand the
/// planner follows), no id and no point twice. The error names the entry (`markers[2]`).
pub fn validate_markers(markers: &[MarkerMap]) -> Result<(), ConfigError> {
    let bad = |reason: String| {
        Err(ConfigError {
            field: "markers",
            reason,
        })
    };
    if !markers.iter().any(|m| m.point == Point::RightWrist) {
        return bad("one marker must be on right_wrist (the hand the planner follows)".into());
    }
    for (i, m) in markers.iter().enumerate() {
        if let Some(j) = markers[..i].iter().position(|o| o.id == m.id) {
            return bad(format!("markers[{i}] repeats id {} of markers[{j}]", m.id));
        }
        if let Some(j) = markers[..i].iter().position(|o| o.point == m.point) {
            return bad(format!(
                "markers[{i}] puts a second marker on {} (markers[{j}])",
                m.point.name()
            ));
        }
    }
    Ok(())
}

/// The tracker of a person: one filter per marked body point.
#[derive(Debug, Clone)]
pub struct PersonTracker {
    /// The right wrist's first, then the others in the map's order.
    tracks: Vec<(u32, Point, Tracker)>,
    operator: Option<body::infer::Operator>,
    unknown: u64,
}

impl PersonTracker {
    /// A tracker for the `markers` (each point's filter configured by `cfg`); `operator`
    /// infers what the markers do not show (`None`: the tracked points' capsules only, and the
    /// hand alone with one marker).
    pub fn new(
        cfg: TrackerConfig,
        markers: &[MarkerMap],
        operator: Option<body::infer::Operator>,
    ) -> Result<Self, ConfigError> {
        validate_markers(markers)?;
        let mut ordered: Vec<MarkerMap> = markers.to_vec();
        ordered.sort_by_key(|m| m.point != Point::RightWrist);
        let mut tracks = Vec::with_capacity(ordered.len());
        for m in ordered {
            tracks.push((m.id, m.point, Tracker::new(cfg.clone())?));
        }
        Ok(Self {
            tracks,
            operator,
            unknown: 0,
        })
    }

    /// The hand's marker alone (the paper's setup), no body.
    pub fn hand_only(cfg: TrackerConfig) -> Result<Self, ConfigError> {
        Self::new(cfg, &MarkerMap::HAND_ONLY, None)
    }

    /// The filters' configuration.
    pub fn config(&self) -> &TrackerConfig {
        self.tracks[0].2.config()
    }

    /// The hand's (right wrist's) filter.
    pub fn hand(&self) -> &Tracker {
        &self.tracks[0].2
    }

    /// The marker ids and the points they are worn on (the hand's first).
    pub fn markers(&self) -> impl Iterator<Item = MarkerMap> + '_ {
        self.tracks.iter().map(|(id, point, _)| MarkerMap {
            id: *id,
            point: *point,
        })
    }

    /// Every filter's counters summed; `unknown_marker` counts observations of ids the map
    /// does not have.
    pub fn counters(&self) -> Counters {
        let mut c = Counters {
            unknown_marker: self.unknown,
            ..Counters::default()
        };
        for (_, _, t) in &self.tracks {
            let k = t.counters();
            c.accepted += k.accepted;
            c.outliers += k.outliers;
            c.initialised += k.initialised;
            c.late += k.late;
            c.non_finite += k.non_finite;
            c.future += k.future;
            c.stale += k.stale;
            c.clock_backwards += k.clock_backwards;
        }
        c
    }

    /// Marker `marker_id`'s filter at its newest frame ([`Tracker::filtered`]).
    pub fn filtered(&self, marker_id: u32) -> Option<(f64, nalgebra::Vector3<f64>)> {
        self.tracks
            .iter()
            .find(|(id, _, _)| *id == marker_id)
            .and_then(|(_, _, t)| t.filtered())
    }

    /// Feed the observation of marker `marker_id`; `now` is its delivery time.
    pub fn observe(
        &mut self,
        marker_id: u32,
        obs: &MarkerObservation,
        now: f64,
    ) -> Result<Outcome, InputError> {
        match self.tracks.iter_mut().find(|(id, _, _)| *id == marker_id) {
            Some((_, _, t)) => t.observe(obs, now),
            None => {
                self.unknown += 1;
                Err(InputError::UnknownMarker { id: marker_id })
            }
        }
    }

    /// The person at `now`: the hand's estimate, every marked point's, and the capsules.
    pub fn estimate(&mut self, now: f64) -> Result<ObstacleEstimate, InputError> {
        let mut out = self.tracks[0].2.estimate(now)?;
        let mut seen = [None; POINTS];
        for (id, point, t) in self.tracks.iter_mut() {
            let e = if *point == Point::RightWrist {
                out
            } else {
                t.estimate(now)?
            };
            let mut p = PointTrack::of(&e);
            p.marker_id = Some(*id);
            if matches!(e.status, TrackStatus::Valid | TrackStatus::Coasting) {
                seen[*point as usize] = Some(body::infer::Seen {
                    p: e.mean,
                    v: e.velocity,
                });
            }
            out.points[*point as usize] = p;
        }
        out.body = match &self.operator {
            Some(op) => op.assemble(&seen, true, 0.0),
            // The tracked points' capsules, with the default operator's lengths and margin.
            None if self.tracks.len() > 1 => {
                body::infer::Operator::default().assemble(&seen, false, 0.0)
            }
            None => body::Body::EMPTY,
        };
        Ok(out)
    }
}
