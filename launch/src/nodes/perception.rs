//! `hrc node perception`: marker observations in, obstacle estimates out (DESIGN §4). Wakes on
//! every observation (iceoryx2 event) and publishes the estimate it caused, carrying the
//! observation's stamps; between observations a timer publishes the estimate every
//! `period_s`, so that readers see the track coast and get lost when the hand disappears, and
//! a silent perception is noticed downstream.

use std::time::Duration;

use anyhow::{Context, Result};
use iceoryx2::prelude::*;
use msgs::clock::{now_ns, now_s, ns_to_s};
use msgs::ipc::{Ipc, Svc};
use msgs::{Header, Stage, topics};
use nalgebra::Vector3;
use perception::{MarkerObservation, Tracker};
use serde::Deserialize;

use super::Common;
use crate::wire;

/// `[perception]` process settings.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PerceptionNodeConfig {
    /// Period of the estimates published between observations (s).
    pub period_s: f64,
    /// Real-time settings.
    pub rt: msgs::rt::RtConfig,
}

impl Default for PerceptionNodeConfig {
    fn default() -> Self {
        Self {
            period_s: 0.01,
            rt: Default::default(),
        }
    }
}

/// Run perception until a termination signal arrives.
pub fn run(common: &Common) -> Result<()> {
    let cfg: PerceptionNodeConfig = common.config()?;
    anyhow::ensure!(
        cfg.period_s.is_finite() && cfg.period_s > 0.0 && cfg.period_s <= 0.1,
        "period_s must be in (0, 0.1] s, got {}",
        cfg.period_s
    );
    super::apply_rt(&cfg.rt)?;
    let (sc, _) = common.scenario()?;
    let mut tracker = Tracker::new(sc.perception.clone())?;
    let ipc = Ipc::new("perception", &common.prefix)?;
    let markers = ipc.subscriber(topics::MARKERS, 64, true)?;
    let mut out = ipc.publisher(topics::OBSTACLE)?;
    let waitset = WaitSetBuilder::new().create::<Svc>().context("WaitSet")?;
    let on_marker = waitset
        .attach_notification(markers.listener().context("marker listener")?)
        .context("attaching the marker listener")?;
    let _tick = waitset
        .attach_interval(Duration::from_secs_f64(cfg.period_s))
        .context("attaching the interval")?;
    let mut last_pub = 0u64;
    let step = |woke_on_marker: bool| -> Result<bool> {
        if woke_on_marker {
            markers.clear_events();
        }
        while let Some(m) = markers.receive()? {
            let rx = now_ns();
            let now = ns_to_s(rx);
            let obs = MarkerObservation {
                capture_time: m.header.at(Stage::Capture).map_or(f64::NAN, ns_to_s),
                position_cam: Vector3::from(m.position_cam),
            };
            // Refused input (non-finite, out of order, outliers) is counted by the tracker.
            let _ = tracker.observe(&obs, now);
            let mut e = wire::estimate_to_msg(&tracker.estimate(now)?);
            e.header.inherit(&m.header);
            e.header.source_seq = m.header.seq;
            e.header.stamp(Stage::PerceptionIn, rx);
            e.header.stamp(Stage::PerceptionOut, now_ns());
            out.send(e)?;
            last_pub = rx;
        }
        let now = now_ns();
        if ns_to_s(now.saturating_sub(last_pub)) >= 0.9 * cfg.period_s {
            let mut e = wire::estimate_to_msg(&tracker.estimate(now_s())?);
            e.header = Header::new(0);
            e.header.stamp(Stage::PerceptionOut, now_ns());
            out.send(e)?;
            last_pub = now;
        }
        Ok(true)
    };
    let r = super::drive(&waitset, &on_marker, step)?;
    let c = tracker.counters();
    tracing::info!(?r, counters = ?c, "perception stopped");
    Ok(())
}
