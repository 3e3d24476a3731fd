//! A live V4L2 camera (feature `v4l`), through the pure-Rust `linuxvideo` crate: grey (`GREY`)
//! or `YUYV` frames (the luma plane is taken), at the configured size and rate, stamped with
//! the caller's clock at dequeue (the pipeline's CLOCK_MONOTONIC) minus a configured exposure
//! latency.

use std::path::{Path, PathBuf};

use linuxvideo::{
    BufType, Device, Fract,
    format::{PixFormat, PixelFormat},
    stream::ReadStream,
};
use serde::{Deserialize, Serialize};

use crate::{
    frame::{Frame, FrameError},
    source::FrameSource,
};

/// Live-camera settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct V4lConfig {
    /// The device, e.g. /dev/video0.
    pub device: PathBuf,
    /// Frames per second requested from the driver.
    pub fps: u32,
    /// Exposure to dequeue (s), subtracted from the dequeue time to stamp the frame.
    pub latency_s: f64,
}

impl Default for V4lConfig {
    fn default() -> Self {
        Self {
            device: PathBuf::from("/dev/video0"),
            fps: 30,
            latency_s: 0.03,
        }
    }
}

const GREY: PixelFormat = PixelFormat::from_fourcc(*b"GREY");

/// A V4L2 capture stream.
pub struct V4lSource {
    stream: ReadStream,
    path: PathBuf,
    width: u32,
    height: u32,
    bytes_per_line: u32,
    yuyv: bool,
    clock: fn() -> u64,
    latency_ns: u64,
    seq: u64,
}

impl V4lSource {
    /// Open `cfg.device` at `width × height` (the camera's calibrated size); `clock` stamps
    /// frames (ns).
    pub fn open(
        cfg: &V4lConfig,
        width: u32,
        height: u32,
        clock: fn() -> u64,
    ) -> Result<Self, FrameError> {
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |e| FrameError::Io { path, source: e }
        };
        if !(cfg.latency_s.is_finite() && (0.0..1.0).contains(&cfg.latency_s)) || cfg.fps == 0 {
            return Err(FrameError::Config(
                "v4l.fps or v4l.latency_s is out of range".into(),
            ));
        }
        let dev = Device::open(&cfg.device).map_err(io(&cfg.device))?;
        let formats: Vec<PixelFormat> = dev
            .formats(BufType::VIDEO_CAPTURE)
            .filter_map(|f| f.ok().map(|f| f.pixel_format()))
            .collect();
        let pf = if formats.contains(&GREY) {
            GREY
        } else if formats.contains(&PixelFormat::YUYV) {
            PixelFormat::YUYV
        } else {
            return Err(FrameError::Config(format!(
                "{}: offers neither GREY nor YUYV ({formats:?})",
                cfg.device.display()
            )));
        };
        let capture = dev
            .video_capture(PixFormat::new(width, height, pf))
            .map_err(io(&cfg.device))?;
        let got = capture.format();
        if (got.width(), got.height()) != (width, height) || got.pixel_format() != pf {
            return Err(FrameError::Config(format!(
                "{}: asked for {width}x{height} {pf:?}, the driver chose {}x{} {:?}; \
                 calibrate the camera at a size it offers",
                cfg.device.display(),
                got.width(),
                got.height(),
                got.pixel_format()
            )));
        }
        let bytes_per_line = got.bytes_per_line();
        if let Err(e) = capture.set_frame_interval(Fract::new(1, cfg.fps)) {
            tracing::warn!(device = %cfg.device.display(), "frame interval not set: {e}");
        }
        let stream = capture.into_stream().map_err(io(&cfg.device))?;
        Ok(Self {
            stream,
            path: cfg.device.clone(),
            width,
            height,
            bytes_per_line,
            yuyv: pf == PixelFormat::YUYV,
            clock,
            latency_ns: (cfg.latency_s * 1e9) as u64,
            seq: 0,
        })
    }
}

impl FrameSource for V4lSource {
    fn next_frame(&mut self, frame: &mut Frame) -> Result<bool, FrameError> {
        let (w, h, bpl, yuyv) = (
            self.width as usize,
            self.height as usize,
            self.bytes_per_line as usize,
            self.yuyv,
        );
        frame.resize(self.width, self.height);
        let data = &mut frame.data;
        let res = self.stream.dequeue(|buf| {
            if buf.is_error() || buf.len() < bpl * h {
                return Ok(Err(format!(
                    "short or corrupt buffer ({} bytes)",
                    buf.len()
                )));
            }
            for y in 0..h {
                let row = &buf[y * bpl..];
                let dst = &mut data[y * w..(y + 1) * w];
                if yuyv {
                    for (x, d) in dst.iter_mut().enumerate() {
                        *d = row[2 * x];
                    }
                } else {
                    dst.copy_from_slice(&row[..w]);
                }
            }
            Ok(Ok(()))
        });
        let now = (self.clock)();
        match res {
            Err(e) => Err(FrameError::Io {
                path: self.path.clone(),
                source: e,
            }),
            Ok(Err(reason)) => Err(FrameError::Decode {
                path: self.path.clone(),
                reason,
            }),
            Ok(Ok(())) => {
                frame.capture_ns = now.saturating_sub(self.latency_ns);
                frame.seq = self.seq;
                self.seq += 1;
                Ok(true)
            }
        }
    }
}
