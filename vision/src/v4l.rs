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

/// Copy the luma of a `height`-row buffer with `bpl` bytes per line into `dst` (`width ×
/// height`): every byte of a GREY row, every other byte (Y of Y U Y V) of a YUYV row.
fn copy_luma(
    buf: &[u8],
    bpl: usize,
    (w, h): (usize, usize),
    yuyv: bool,
    dst: &mut [u8],
) -> Result<(), String> {
    let row_bytes = if yuyv { 2 * w } else { w };
    if bpl < row_bytes || buf.len() < bpl * (h - 1) + row_bytes || dst.len() != w * h {
        return Err(format!(
            "short or corrupt buffer ({} bytes for {w}x{h}, {bpl} per line)",
            buf.len()
        ));
    }
    for y in 0..h {
        let row = &buf[y * bpl..y * bpl + row_bytes];
        let out = &mut dst[y * w..(y + 1) * w];
        if yuyv {
            for (d, pair) in out.iter_mut().zip(row.chunks_exact(2)) {
                *d = pair[0];
            }
        } else {
            out.copy_from_slice(row);
        }
    }
    Ok(())
}

impl FrameSource for V4lSource {
    fn next_frame(&mut self, frame: &mut Frame) -> Result<bool, FrameError> {
        let (w, h) = (self.width as usize, self.height as usize);
        let (bpl, yuyv) = (self.bytes_per_line as usize, self.yuyv);
        frame.resize(self.width, self.height);
        let data = &mut frame.data;
        let res = self.stream.dequeue(|buf| {
            if buf.is_error() {
                return Ok(Err("the driver flagged the buffer as corrupt".to_string()));
            }
            Ok(copy_luma(&buf, bpl, (w, h), yuyv, data))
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn luma_from_yuyv_and_padded_grey_rows() {
        // 2×2 YUYV, 6 bytes per line (2 of padding).
        let yuyv = [10, 128, 20, 128, 0, 0, 30, 128, 40, 128, 0, 0];
        let mut dst = [0u8; 4];
        copy_luma(&yuyv, 6, (2, 2), true, &mut dst).unwrap();
        assert_eq!(dst, [10, 20, 30, 40]);
        let grey = [1, 2, 9, 3, 4, 9];
        copy_luma(&grey, 3, (2, 2), false, &mut dst).unwrap();
        assert_eq!(dst, [1, 2, 3, 4]);
        assert!(copy_luma(&grey[..4], 3, (2, 2), false, &mut dst).is_err());
        assert!(copy_luma(&grey, 1, (2, 2), false, &mut dst).is_err());
    }

    #[test]
    fn a_missing_device_is_named() {
        let cfg = V4lConfig {
            device: "/dev/hrc-no-such-camera".into(),
            ..V4lConfig::default()
        };
        let e = V4lSource::open(&cfg, 640, 480, || 0).err().unwrap();
        assert!(matches!(e, FrameError::Io { .. }));
        assert!(e.to_string().contains("/dev/hrc-no-such-camera"), "{e}");
        let bad = V4lConfig {
            fps: 0,
            ..V4lConfig::default()
        };
        assert!(matches!(
            V4lSource::open(&bad, 640, 480, || 0),
            Err(FrameError::Config(_))
        ));
    }
}
