//! The simulated cell's rendered camera (scenario `camera.source = "rendered"`): a thread of
//! the cell process with its own iceoryx2 node renders each frame at its exposure time — the
//! tag on the hand at its true pose — and publishes it on `camera/frames` `latency_s` later,
//! for the perception process to detect. Off the cell's 1 kHz robot loop, so that rendering
//! (several ms a frame) never delays the robot's answers.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use crate::imaging::RenderedScene;
use crate::operator::HandTrajectory;
use crate::scenario::Scenario;
use anyhow::{Context, Result};
use msgs::Stage;
use msgs::clock::{now_ns, s_to_ns};
use msgs::frames::{FrameHeader, FramePub};
use msgs::ipc::Ipc;

/// Shared between the cell loop and the camera thread.
#[derive(Debug, Default)]
pub struct Clock {
    /// Scenario start (ns, CLOCK_MONOTONIC); 0 until the run starts.
    pub start_ns: AtomicU64,
    /// Set to end the thread.
    pub stop: AtomicBool,
}

/// Start the camera thread.
pub fn spawn(
    prefix: String,
    sc: &Scenario,
    hand: HandTrajectory,
    seed: u64,
    clock: Arc<Clock>,
) -> Result<JoinHandle<Result<u64>>> {
    let mut cam = RenderedScene::new(&sc.vision(), seed).map_err(anyhow::Error::msg)?;
    let cfg = sc.sim_camera;
    let iso = cfg.extrinsics.isometry();
    let (w, h) = (
        sc.cell.camera.intrinsics.width,
        sc.cell.camera.intrinsics.height,
    );
    anyhow::ensure!(
        (w as usize) * (h as usize) <= msgs::frames::MAX_FRAME_BYTES,
        "camera.intrinsics: {w}x{h} is larger than a frame message holds"
    );
    std::thread::Builder::new()
        .name("sim_camera".into())
        .spawn(move || -> Result<u64> {
            let ipc = Ipc::new("sim_camera", &prefix)?;
            let mut out = FramePub::new(&ipc)?;
            let start = loop {
                let s = clock.start_ns.load(Ordering::Acquire);
                if s != 0 {
                    break s;
                }
                if clock.stop.load(Ordering::Relaxed) || !ipc.wait(Duration::from_millis(2)) {
                    return Ok(0);
                }
            };
            let stopped = || clock.stop.load(Ordering::Relaxed);
            let mut sent = 0u64;
            for k in 0u64.. {
                let t = k as f64 / cfg.fps;
                let capture = start + s_to_ns(t);
                if !nodes::common::sleep_until(&ipc, capture, stopped) {
                    break;
                }
                let pose = hand.at(t).and_then(|p| {
                    let p_cam = iso.inverse_transform_point(&p.into()).coords;
                    (p_cam.z > 0.05).then(|| cam.tag_pose(t, &p_cam))
                });
                let frame = cam.render(t, pose.as_ref());
                let mut hd = FrameHeader {
                    width: frame.width,
                    height: frame.height,
                    ..Default::default()
                };
                hd.header.stamp(Stage::Capture, capture);
                if !nodes::common::sleep_until(&ipc, capture + s_to_ns(cfg.latency_s), stopped) {
                    break;
                }
                hd.header.stamp(Stage::CameraOut, now_ns());
                out.send(hd, &frame.data).context("publishing a frame")?;
                sent += 1;
            }
            Ok(sent)
        })
        .context("starting the camera thread")
}
