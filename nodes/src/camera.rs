//! `hrc node camera --camera K`: one camera of the cell, one process per device
//! (`docs/pipeline.md`, "Cameras"). It reads camera K's frames — the simulated cell's rendered
//! `camera/<k>/frames`, a directory of recorded frames, a live V4L2 device — detects the cell's
//! markers with camera K's calibration (`[camera]` for camera 0, `[[cameras]]` for the others)
//! and publishes each detection on camera K's own topic (`camera/markers`,
//! `camera/<k>/markers`) with the frame's capture stamp, for perception to fuse. A camera that
//! dies or stalls costs only its own view: perception fuses the others, and its estimate ages
//! (and the robot slows and stops) when none is left.

use anyhow::Result;
use iceoryx2::prelude::*;
use msgs::ipc::{Ipc, Svc};
use msgs::topics;
use serde::Deserialize;

use crate::camera_input::{CameraInputConfig, Detection, Input};
use crate::common::Common;

/// The camera process's config file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraNodeConfig {
    /// Where the frames come from (`frames`, `directory` or `v4l`).
    pub input: Input,
    /// The source's settings (device, directory, rate, latency).
    pub camera: CameraInputConfig,
    /// Real-time settings.
    pub rt: msgs::rt::RtConfig,
}

impl Default for CameraNodeConfig {
    fn default() -> Self {
        Self {
            input: Input::Frames,
            camera: CameraInputConfig::default(),
            rt: Default::default(),
        }
    }
}

/// The process's service name and lock: `camera0`, `camera1`, …
pub fn process_name(camera: usize) -> String {
    format!("camera{camera}")
}

/// Run camera `camera`'s process until a termination signal arrives (or recorded frames end);
/// `input` replaces the config file's.
pub fn run(common: &Common, camera: usize, input: Option<Input>) -> Result<()> {
    let mut cfg: CameraNodeConfig = common.config()?;
    if let Some(i) = input {
        cfg.input = i;
    }
    anyhow::ensure!(
        cfg.input != Input::Markers,
        "input = \"markers\": a camera process detects in frames (frames, directory or v4l)"
    );
    crate::common::apply_rt(&cfg.rt)?;
    let cell = common.cell()?;
    let calibration = cell.calibration(camera).ok_or_else(|| {
        anyhow::anyhow!(
            "--camera {camera}: the cell has {} camera(s) (camera 0 and [perception] cameras)",
            cell.camera_count()
        )
    })?;
    let topic = topics::markers(camera).expect("within the cell's count");
    let ids: Vec<u32> = cell.markers.iter().map(|m| m.id).collect();
    let ipc = Ipc::new(&process_name(camera), &common.prefix)?;
    let mut det = Detection::new(calibration, camera, &ids, ipc.publisher(topic)?)?;
    tracing::info!(camera, input = ?cfg.input, topic = topic.name, "camera up");
    msgs::health::ready("camera up");
    // The detections are published by the detector; nothing else to do per frame.
    let mut each = |_: Option<(&[msgs::MarkerObservation], u64)>| Ok(());
    if cfg.input == Input::Frames {
        let waitset = WaitSetBuilder::new()
            .create::<Svc>()
            .map_err(|e| anyhow::anyhow!("WaitSet: {e:?}"))?;
        // Woken now and then without frames too: the loop's beat shows it is alive.
        let _alive = waitset
            .attach_interval(std::time::Duration::from_millis(100))
            .map_err(|e| anyhow::anyhow!("attaching the interval: {e:?}"))?;
        let r = crate::camera_input::run_topic(&ipc, camera, &mut det, &waitset, &mut each)?;
        tracing::info!(?r, "camera stopped");
    } else {
        crate::camera_input::run_source(&ipc, cfg.input, &cfg.camera, &mut det, &mut each)?;
        tracing::info!("camera stopped");
    }
    Ok(())
}
