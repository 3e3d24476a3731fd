//! `hrc node perception`: cameras in, obstacle estimates out (`docs/design.md` §4). The cameras are
//! either marker observations, each camera's on its own topic (`camera/markers`,
//! `camera/<k>/markers`: the simulated cell's noise-model cameras, or one `hrc node camera`
//! per device, [`crate::camera`]), or camera 0's frames —
//! the simulated cell's rendered `camera/frames`, a directory of recorded frames, a live V4L2
//! camera — in which this process detects the AprilTag itself with the cell's camera
//! calibration ([`crate::camera_input`]). Event driven:
//! it wakes on every observation or frame and publishes the estimate it caused, carrying the
//! camera's stamps; between them a timer publishes the estimate every `period_s`, so that
//! readers see the track coast and get lost when the hand disappears, and a silent perception
//! is noticed downstream.

use std::time::Duration;

use anyhow::{Context, Result};
use iceoryx2::prelude::*;
use msgs::clock::{now_ns, now_s, ns_to_s};
use msgs::ipc::{Ipc, Pub, Svc};
use msgs::{Header, ObstacleEstimate, Stage, topics};
use nalgebra::Vector3;
use perception::{MarkerObservation, PersonTracker};
use serde::Deserialize;

use crate::camera_input::{CameraInputConfig, Detection, Input, capture_s};
use crate::common::Common;
use crate::wire;

/// `[perception]` process settings.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PerceptionNodeConfig {
    /// Period of the estimates published between observations (s).
    pub period_s: f64,
    /// Where observations come from.
    pub input: Input,
    /// The camera path's calibration, marker and source (frame inputs).
    pub camera: CameraInputConfig,
    /// Real-time settings.
    pub rt: msgs::rt::RtConfig,
}

impl Default for PerceptionNodeConfig {
    fn default() -> Self {
        Self {
            period_s: 0.01,
            input: Input::Markers,
            camera: CameraInputConfig::default(),
            rt: Default::default(),
        }
    }
}

/// The tracker and the estimate publisher.
struct Track {
    tracker: PersonTracker,
    out: Pub<ObstacleEstimate>,
    period_s: f64,
    last_pub: u64,
    /// The newest reception fed to the tracker (ns).
    last_rx: u64,
}

impl Track {
    /// Feed a frame's observations (the hand's first when found), received at `rx`, and
    /// publish the estimate they caused.
    fn observe_frame(&mut self, ms: &[msgs::MarkerObservation], rx: u64) -> Result<()> {
        for m in ms {
            self.feed(m, rx);
        }
        match ms.first() {
            Some(m) => self.publish(m, rx),
            None => Ok(()),
        }
    }

    /// Feed an observation received at `rx` to its marker's filter.
    fn feed(&mut self, m: &msgs::MarkerObservation, rx: u64) {
        let obs = MarkerObservation {
            capture_time: capture_s(&m.header),
            position_cam: Vector3::from(m.position_cam),
            camera: m.camera as usize,
        };
        // Refused input (non-finite, out of order, outliers, unknown markers) is counted by
        // the tracker.
        self.last_rx = self.last_rx.max(rx);
        let _ = self
            .tracker
            .observe(m.marker_id, &obs, ns_to_s(self.last_rx));
    }

    /// Publish the estimate at `rx`, caused by observation `m`.
    fn publish(&mut self, m: &msgs::MarkerObservation, rx: u64) -> Result<()> {
        // At the newest reception fed (a frame's other markers may have come after `m`): the
        // tracker's clock never goes back.
        let now = ns_to_s(rx.max(self.last_rx));
        let mut e = wire::estimate_to_msg(&self.tracker.estimate(now)?);
        e.header.inherit(&m.header);
        e.header.source_seq = m.header.seq;
        e.header.stamp(Stage::PerceptionIn, rx);
        let sent = now_ns();
        e.header.stamp(Stage::PerceptionOut, sent);
        self.out.send(e)?;
        // From the publication, not the reception: detection may have taken a while, and a
        // timer estimate right behind this one would hide it from the planner.
        self.last_pub = sent;
        Ok(())
    }

    /// Publish the estimate if nothing went out for about a period.
    fn tick(&mut self) -> Result<()> {
        let now = now_ns();
        if ns_to_s(now.saturating_sub(self.last_pub)) >= 0.9 * self.period_s {
            let mut e = wire::estimate_to_msg(&self.tracker.estimate(now_s())?);
            e.header = Header::new(0);
            e.header.stamp(Stage::PerceptionOut, now_ns());
            self.out.send(e)?;
            self.last_pub = now;
        }
        Ok(())
    }
}

/// Run perception until a termination signal arrives (or a recorded source ends); `input`
/// replaces the config file's.
pub fn run(common: &Common, input: Option<Input>) -> Result<()> {
    let mut cfg: PerceptionNodeConfig = common.config()?;
    if let Some(i) = input {
        cfg.input = i;
    }
    anyhow::ensure!(
        cfg.period_s.is_finite() && cfg.period_s > 0.0 && cfg.period_s <= 0.1,
        "period_s must be in (0, 0.1] s, got {}",
        cfg.period_s
    );
    crate::common::apply_rt(&cfg.rt)?;
    let cell = common.cell()?;
    let input = cfg.input;
    let ipc = Ipc::new("perception", &common.prefix)?;
    let mut track = Track {
        tracker: cell.tracker()?,
        out: ipc.publisher(topics::OBSTACLE)?,
        period_s: cfg.period_s,
        last_pub: 0,
        last_rx: 0,
    };
    let hand_id = track.tracker.markers().next().map_or(0, |m| m.id);
    let ids: Vec<u32> = track.tracker.markers().map(|m| m.id).collect();
    if input != Input::Markers {
        // The camera path finds every tag of [[markers]]; `camera.detector.tag_id` names the
        // hand's, which must be the right wrist's marker.
        let tag = cell.camera.detector.tag_id;
        anyhow::ensure!(
            tag == hand_id,
            "camera.detector.tag_id is {tag} but the right wrist's marker in [[markers]] is \
             {hand_id}: the two name the same (the hand's) tag"
        );
    }
    tracing::info!(?input, markers = ?track.tracker.markers().collect::<Vec<_>>(), "perception up");
    msgs::health::ready("perception up");
    let waitset = WaitSetBuilder::new().create::<Svc>().context("WaitSet")?;
    let _tick = waitset
        .attach_interval(Duration::from_secs_f64(cfg.period_s))
        .context("attaching the interval")?;
    match input {
        Input::Markers => {
            // Each camera on its own topic (camera 0's `camera/markers`, then `camera/<k>/…`).
            let subs = (0..cell.camera_count())
                .map(|k| ipc.subscriber(topics::markers(k).expect("validated count"), 64, true))
                .collect::<Result<Vec<_>, _>>()?;
            let guards = subs
                .iter()
                .map(|m| {
                    waitset
                        .attach_notification(m.listener().context("marker listener")?)
                        .context("attaching a marker listener")
                })
                .collect::<Result<Vec<_>>>()?;
            let r = crate::common::drive(&waitset, &guards[0], |_| {
                // Every marker of a frame arrives together: feed them all, then publish one
                // estimate, stamped by the hand's observation when it is among them (the
                // newest camera's frame when several are).
                let mut cause: Option<(msgs::MarkerObservation, u64)> = None;
                for markers in &subs {
                    markers.clear_events();
                    while let Some(m) = markers.receive()? {
                        let rx = now_ns();
                        track.feed(&m, rx);
                        let hand = m.marker_id == hand_id;
                        if cause.is_none_or(|(c, _)| hand || c.marker_id != hand_id) {
                            cause = Some((m, rx));
                        }
                    }
                }
                if let Some((m, rx)) = cause {
                    track.publish(&m, rx)?;
                }
                track.tick()?;
                Ok(true)
            })?;
            tracing::info!(?r, "perception stopped");
        }
        Input::Frames | Input::Directory | Input::V4l => {
            // Camera 0's frames detected here (one camera; several run a camera process each).
            let mut det = Detection::new(&cell.camera, 0, &ids, ipc.publisher(topics::MARKERS)?)?;
            let mut each = |f: Option<(&[msgs::MarkerObservation], u64)>| match f {
                Some((obs, rx)) => track.observe_frame(obs, rx),
                None => track.tick(),
            };
            if input == Input::Frames {
                let r = crate::camera_input::run_topic(&ipc, 0, &mut det, &waitset, &mut each)?;
                tracing::info!(?r, "perception stopped");
            } else {
                crate::camera_input::run_source(&ipc, input, &cfg.camera, &mut det, &mut each)?;
                tracing::info!("perception stopped");
            }
        }
    }
    tracing::info!(counters = ?track.tracker.counters(), "tracker");
    Ok(())
}
