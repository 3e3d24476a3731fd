//! `hrc replay FILE.mcap`: republish a recording's camera observations (into perception) or
//! perception estimates (into the planner and bridge) with their recorded spacing and fresh
//! stamps, so the rest of the pipeline runs on recorded data without the simulated cell
//! (run the bridge with `--backend internal-sim`, or a real robot).
//!
//! Observations keep their recorded exposure-to-publish latency; estimates are shifted in time
//! so that their age relative to now is what it was when they were recorded.

use std::time::Duration;

use anyhow::{Result, bail};
use msgs::clock::{now_ns, ns_to_s};
use msgs::ipc::Ipc;
use msgs::{Header, Stage, topics};

use crate::ops::recording::reader::Recording;

/// What to republish.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum What {
    /// Camera marker observations (perception runs on them).
    Markers,
    /// Perception's obstacle estimates (the planner runs on them).
    Obstacle,
}

fn sleep_until(ipc: &Ipc, t: u64) -> bool {
    let now = now_ns();
    if t > now {
        ipc.wait(Duration::from_nanos(t - now))
    } else {
        ipc.wait(Duration::ZERO)
    }
}

/// Replay `what` of `file` on `prefix` at `speed` after waiting `wait_s` for readers.
pub fn run(
    file: &std::path::Path,
    what: What,
    prefix: &str,
    speed: f64,
    wait_s: f64,
) -> Result<()> {
    crate::cli::check_playback(speed, wait_s)?;
    let rec = Recording::load(file)?;
    let ipc = Ipc::new("replay", prefix)?;
    if !ipc.wait(Duration::from_secs_f64(wait_s)) {
        return Ok(());
    }
    let scale = |dt: u64| (dt as f64 / speed) as u64;
    let n = match what {
        What::Markers => {
            let Some(first) = rec.markers.first() else {
                bail!("{} has no camera observations", file.display());
            };
            // Each camera's on its own topic, as the cameras published them.
            let mut txs = Vec::new();
            for k in 0..topics::MAX_CAMERAS {
                if rec.markers.iter().any(|m| m.rec.camera as usize == k) {
                    txs.push((k, ipc.publisher(topics::markers(k).expect("k < MAX"))?));
                }
            }
            let (r0, n0) = (first.log_time, now_ns());
            let mut n = 0;
            for m in &rec.markers {
                if !sleep_until(&ipc, n0 + scale(m.log_time - r0)) {
                    break;
                }
                let mut msg = msgs::MarkerObservation::from(&m.rec);
                let Some((_, tx)) = txs.iter_mut().find(|(k, _)| *k == msg.camera as usize) else {
                    continue; // a camera beyond the cell's largest (refused when recorded)
                };
                let h = m.rec.header.header();
                let latency = h.span(Stage::Capture, Stage::CameraOut).unwrap_or(0);
                let now = now_ns();
                let seq = tx.next_seq();
                msg.header = Header::new(0);
                msg.header.source_seq = seq;
                msg.header.stamp(Stage::Capture, now - latency);
                msg.header.stamp(Stage::CameraOut, now);
                tx.send(msg)?;
                n += 1;
            }
            n
        }
        What::Obstacle => {
            let Some(first) = rec.obstacles.first() else {
                bail!("{} has no obstacle estimates", file.display());
            };
            let mut tx = ipc.publisher(topics::OBSTACLE)?;
            let (r0, n0) = (first.log_time, now_ns());
            let mut n = 0;
            for e in &rec.obstacles {
                if !sleep_until(&ipc, n0 + scale(e.log_time - r0)) {
                    break;
                }
                let mut msg = e.rec.to_msg()?;
                let now = now_ns();
                let orig = e.rec.header.stamps_ns.perception_out.max(1);
                msg.time_s += ns_to_s(now) - ns_to_s(orig);
                msg.header = Header::new(0);
                msg.header.stamp(Stage::PerceptionOut, now);
                tx.send(msg)?;
                n += 1;
            }
            n
        }
    };
    tracing::info!(samples = n, ?what, "replay finished");
    Ok(())
}
