//! The perception process's camera path (`docs/design.md` §4.1): frames in — from the simulated cell's
//! `camera/frames` topic, a directory of recorded frames, or a live V4L2 camera — AprilTag
//! detection and our planar pose, and the result as a marker observation: published on
//! `camera/markers` (so recordings, profiling and replay see it) and handed to the tracker.
//! Rejected frames (undecodable, wrong family or id, degenerate corners, bad pose) are counted
//! and never become observations.

use std::path::PathBuf;

use anyhow::{Context, Result};
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use msgs::clock::{now_ns, ns_to_s};
use msgs::frames::FrameSub;
use msgs::ipc::{Ipc, Pub, Svc};
use msgs::{Header, MarkerObservation, Stage};
use serde::Deserialize;
use vision::{Frame, FrameSource, Intrinsics, TagDetector};

use crate::cell::CameraCalibration;

/// Where perception's observations come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Input {
    /// Marker observations on `camera/markers` (the simulated cell's noise-model camera).
    #[default]
    Markers,
    /// Frames on `camera/frames` (the simulated cell's rendered camera).
    Frames,
    /// A directory of recorded PNG/PGM frames (`camera.directory`), played at their stamps.
    Directory,
    /// A live V4L2 camera (`camera.device`; needs the `v4l` feature).
    V4l,
}

/// `[camera]` of the perception process: where its frames come from (the camera's calibration
/// and marker are the cell's `[camera]`, `docs/calibration.md`).
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraInputConfig {
    /// Recorded frames (`input = "directory"`).
    pub directory: Option<PathBuf>,
    /// Rate for recorded frames without stamps (fps; 30 without it).
    pub fps: Option<f64>,
    /// The V4L2 device (`input = "v4l"`; /dev/video0 without it).
    pub device: Option<PathBuf>,
    /// Exposure-to-delivery latency of the live camera (s; 0.03 without it).
    pub latency_s: Option<f64>,
}

/// Detection statistics of the process.
#[derive(Debug)]
pub struct Stats {
    /// Frames skipped because a newer one was waiting (perception fell behind).
    pub skipped: u64,
    /// Frames a source could not decode.
    pub undecodable: u64,
    /// Detection plus pose per frame (µs).
    pub detect_us: hdrhistogram::Histogram<u64>,
}

impl Default for Stats {
    fn default() -> Self {
        Self {
            skipped: 0,
            undecodable: 0,
            detect_us: hdrhistogram::Histogram::new_with_bounds(1, 10_000_000, 3)
                .expect("static bounds"),
        }
    }
}

impl Stats {
    /// p50, p99 and max of the detection time (ms).
    pub fn detect_ms(&self) -> (f64, f64, f64) {
        let h = &self.detect_us;
        let ms = |v: u64| v as f64 / 1e3;
        (
            ms(h.value_at_quantile(0.5)),
            ms(h.value_at_quantile(0.99)),
            ms(h.max()),
        )
    }
}

/// The detector with the publisher of its observations.
pub struct Detection {
    detector: TagDetector,
    markers: Pub<MarkerObservation>,
    /// The tag ids to look for (the cell's markers; the hand's first).
    ids: Vec<u32>,
    found: Vec<(u32, vision::TagObservation)>,
    /// Which camera of the cell this is.
    camera: u32,
    /// The frame being processed (reused).
    pub frame: Frame,
    /// Statistics.
    pub stats: Stats,
}

impl Detection {
    /// A detector for camera `index` of the cell (calibrated by `camera`) looking for the tags
    /// `ids` (the cell's markers), publishing on `markers` (that camera's topic).
    pub fn new(
        camera: &CameraCalibration,
        index: usize,
        ids: &[u32],
        markers: Pub<MarkerObservation>,
    ) -> Result<Self> {
        let detector = camera.detector()?;
        Ok(Self {
            detector,
            markers,
            ids: ids.to_vec(),
            found: Vec::with_capacity(ids.len()),
            camera: index as u32,
            frame: Frame::default(),
            stats: Stats::default(),
        })
    }

    /// The camera's intrinsics.
    pub fn intrinsics(&self) -> &Intrinsics {
        self.detector.intrinsics()
    }

    /// Detect the markers in `self.frame`: one observation per tag found is published, with
    /// the frame's stamps (Capture, CameraOut), and returned (the hand's first when found).
    pub fn process(&mut self, frame_header: &Header) -> Result<Vec<MarkerObservation>> {
        let t0 = now_ns();
        let r = self
            .detector
            .detect_ids(&self.frame, &self.ids, &mut self.found);
        let us = (now_ns().saturating_sub(t0) / 1000).clamp(1, 10_000_000);
        self.stats.detect_us.saturating_record(us);
        if let Err(e) = r {
            tracing::trace!("frame {}: {e}", frame_header.seq);
            return Ok(Vec::new());
        }
        let mut out = Vec::with_capacity(self.found.len());
        for (id, obs) in &self.found {
            let mut h = Header::new(0);
            h.inherit(frame_header);
            h.source_seq = self.markers.next_seq();
            let mut msg = MarkerObservation {
                header: h,
                position_cam: obs.pose.translation.into(),
                marker_id: *id,
                camera: self.camera,
            };
            msg.header.seq = self.markers.send(msg)?;
            out.push(msg);
        }
        Ok(out)
    }

    /// Count a frame the source could not decode.
    pub fn undecodable(&mut self) {
        self.detector.count_bad_frame();
        self.stats.undecodable += 1;
    }

    /// Log what happened.
    pub fn report(&self) {
        let (p50, p99, max) = self.stats.detect_ms();
        tracing::info!(
            counters = ?self.detector.counters(),
            skipped = self.stats.skipped,
            undecodable = self.stats.undecodable,
            detect_ms_p50 = p50,
            detect_ms_p99 = p99,
            detect_ms_max = max,
            "camera path"
        );
    }
}

/// Seconds of the capture stamp (NaN if missing).
pub fn capture_s(h: &Header) -> f64 {
    h.at(Stage::Capture).map_or(f64::NAN, ns_to_s)
}

/// What a frame loop hands its owner: a frame's observations (the hand's first when found)
/// with their reception time, or a wake-up without a frame (`None`: the owner's timer).
pub type OnFrame<'a> = dyn FnMut(Option<(&[MarkerObservation], u64)>) -> Result<()> + 'a;

/// Detect in the frames of camera `camera`'s topic (the simulated cell's rendered camera)
/// until a termination signal arrives; `waitset` may hold the owner's timer as well.
pub fn run_topic(
    ipc: &Ipc,
    camera: usize,
    det: &mut Detection,
    waitset: &WaitSet<Svc>,
    each: &mut OnFrame<'_>,
) -> Result<WaitSetRunResult> {
    let frames = FrameSub::for_camera(ipc, camera)?;
    let on_frame = waitset
        .attach_notification(frames.listener())
        .context("attaching the frame listener")?;
    let r = crate::common::drive(waitset, &on_frame, |woke| {
        if woke {
            frames.clear_events();
        }
        if let Some(fh) = frames.latest(&mut det.frame.data, &mut det.stats.skipped)? {
            let rx = now_ns();
            det.frame.width = fh.width;
            det.frame.height = fh.height;
            let obs = det.process(&fh.header)?;
            each(Some((&obs, rx)))?;
        }
        each(None)?;
        Ok(true)
    })?;
    det.report();
    Ok(r)
}

/// Detect in the frames of a recorded directory (played at its stamps) or a live V4L2 camera
/// until the source ends or a termination signal arrives. Each frame's capture stamp is its
/// exposure on this host's clock (a recorded frame: when it is played).
pub fn run_source(
    ipc: &Ipc,
    input: Input,
    cfg: &CameraInputConfig,
    det: &mut Detection,
    each: &mut OnFrame<'_>,
) -> Result<()> {
    let mut src = open_source(input, cfg, det.intrinsics())?;
    let paced = input == Input::Directory;
    let (mut first, start) = (None::<u64>, now_ns());
    while ipc.wait(std::time::Duration::ZERO) {
        match src.next_frame(&mut det.frame) {
            Ok(true) => {}
            Ok(false) => {
                tracing::info!("the recorded frames are done");
                break;
            }
            Err(e) if e.is_skippable() => {
                tracing::warn!("skipped: {e}");
                det.undecodable();
                continue;
            }
            Err(e) => return Err(e).context("camera"),
        }
        let mut h = Header::new(det.frame.seq);
        if paced {
            // Recorded frames keep their spacing; their stamps are another clock's.
            let f0 = *first.get_or_insert(det.frame.capture_ns);
            let due = start + det.frame.capture_ns.saturating_sub(f0);
            if !crate::common::sleep_until(ipc, due, || false) {
                break;
            }
            h.stamp(Stage::Capture, now_ns());
        } else {
            h.stamp(Stage::Capture, det.frame.capture_ns);
        }
        let rx = now_ns();
        h.stamp(Stage::CameraOut, rx);
        let obs = det.process(&h)?;
        each(Some((&obs, rx)))?;
        each(None)?;
    }
    det.report();
    Ok(())
}

fn open_source(
    input: Input,
    cam: &CameraInputConfig,
    intrinsics: &vision::Intrinsics,
) -> Result<Box<dyn FrameSource>> {
    match input {
        Input::Directory => {
            let dir = cam
                .directory
                .as_ref()
                .context("input = \"directory\" needs camera.directory")?;
            Ok(Box::new(vision::DirectorySource::open(
                dir,
                cam.fps.unwrap_or(30.0),
            )?))
        }
        #[cfg(feature = "v4l")]
        Input::V4l => {
            let c = vision::v4l::V4lConfig {
                device: cam.device.clone().unwrap_or_else(|| "/dev/video0".into()),
                fps: cam.fps.unwrap_or(30.0).round() as u32,
                latency_s: cam.latency_s.unwrap_or(0.03),
            };
            Ok(Box::new(vision::v4l::V4lSource::open(
                &c,
                intrinsics.width,
                intrinsics.height,
                now_ns,
            )?))
        }
        #[cfg(not(feature = "v4l"))]
        Input::V4l => {
            let _ = (intrinsics, &cam.device, cam.latency_s);
            anyhow::bail!("input = \"v4l\": this hrc was built without the `v4l` feature")
        }
        _ => anyhow::bail!("input {input:?} is not a frame source"),
    }
}
