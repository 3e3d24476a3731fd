//! The simulated cell's rendered cameras (a scenario camera with `source = "rendered"`): a
//! thread of the cell process per camera, each with its own iceoryx2 node, renders the
//! camera's frames at their exposure times on the camera's own clock (offset and drift) — the
//! tag on the hand at its true pose, unless the camera's occlusion process or the line of sight
//! through the robot's and the person's capsules hides it — and publishes each on the camera's
//! frame topic (`camera/frames`, `camera/<k>/frames`) `latency_s` later, for that camera's
//! detector. Off the cell's 1 kHz robot loop, so that rendering (several ms a frame) never
//! delays the robot's answers.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use crate::camera::SimCamera;
use crate::imaging::RenderedScene;
use crate::operator::HandTrajectory;
use crate::scenario::Scenario;
use anyhow::{Context, Result};
use msgs::Stage;
use msgs::clock::{now_ns, s_to_ns};
use msgs::frames::{FrameHeader, FramePub};
use msgs::ipc::Ipc;

/// Shared between the cell loop and the camera threads.
#[derive(Debug, Default)]
pub struct Clock {
    /// Scenario start (ns, CLOCK_MONOTONIC); 0 until the run starts.
    pub start_ns: AtomicU64,
    /// Set to end the threads.
    pub stop: AtomicBool,
    /// The robot's measured joints (the cell loop writes them every cycle): what stands in the
    /// cameras' lines of sight.
    pub q: Mutex<Option<[f64; 7]>>,
}

impl Clock {
    /// The cell loop's new joints (skipped when a camera thread holds the lock: the next cycle
    /// writes them).
    pub fn set_q(&self, q: &[f64; 7]) {
        if let Ok(mut g) = self.q.try_lock() {
            *g = Some(*q);
        }
    }

    fn q(&self) -> Option<[f64; 7]> {
        self.q.lock().map_or(None, |g| *g)
    }
}

/// Start camera `k`'s thread (the scenario's camera `k` renders).
pub fn spawn(
    prefix: String,
    sc: &Scenario,
    k: usize,
    hand: HandTrajectory,
    seed: u64,
    clock: Arc<Clock>,
) -> Result<JoinHandle<Result<u64>>> {
    let field = crate::scenario::camera_field(k);
    let vision = sc.vision_of(k).context("no such camera")?;
    let cfg = *sc.cameras().nth(k).context("no such camera")?;
    let seed = crate::lockstep::camera_seed(seed, k);
    let mut cam = RenderedScene::new(&vision, seed)
        .map_err(anyhow::Error::msg)
        .context(field.clone())?;
    let (w, h) = (vision.intrinsics.width, vision.intrinsics.height);
    anyhow::ensure!(
        (w as usize) * (h as usize) <= msgs::frames::MAX_FRAME_BYTES,
        "{field}: the camera's intrinsics ({w}x{h}) are larger than a frame message holds"
    );
    let sc = sc.clone();
    std::thread::Builder::new()
        .name(format!("sim_camera{k}"))
        .spawn(move || -> Result<u64> {
            // The occlusion process and the line of sight, with the lockstep camera's random
            // streams.
            let mut gate = SimCamera::new(cfg, seed);
            let ipc = Ipc::new(&format!("sim_camera{k}"), &prefix)?;
            let mut out = FramePub::for_camera(&ipc, k)?;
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
            loop {
                let t = gate.next_exposure();
                let capture = start + s_to_ns(t);
                if !nodes::common::sleep_until(&ipc, capture, stopped) {
                    break;
                }
                let q = clock.q();
                let view = sc.view_at(t, hand.at(t), q.as_ref());
                let (_, p_cam) = gate.expose_for_drawing(&view);
                let pose = p_cam.filter(|p| p.z > 0.05).map(|p| cam.tag_pose(t, &p));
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
        .context("starting a camera thread")
}
