//! A greyscale frame and the errors frame sources report.

use std::path::PathBuf;

/// An 8-bit greyscale image, row-major, no padding, with its capture time.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Frame {
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// `width * height` bytes.
    pub data: Vec<u8>,
    /// When the frame was exposed (ns on the source's clock: the pipeline's monotonic clock
    /// for live and rendered frames, the recording's stamps for recorded ones).
    pub capture_ns: u64,
    /// The source's frame counter.
    pub seq: u64,
}

impl Frame {
    /// A black frame.
    pub fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            data: vec![0; width as usize * height as usize],
            capture_ns: 0,
            seq: 0,
        }
    }

    /// Resize (reusing the buffer) to `width × height`.
    pub fn resize(&mut self, width: u32, height: u32) {
        self.width = width;
        self.height = height;
        self.data.resize(width as usize * height as usize, 0);
    }

    /// The pixel at column `x`, row `y`.
    pub fn at(&self, x: u32, y: u32) -> u8 {
        self.data[y as usize * self.width as usize + x as usize]
    }

    /// Is the buffer as large as the dimensions say, and non-empty?
    pub fn is_consistent(&self) -> bool {
        self.width > 0
            && self.height > 0
            && self.data.len() == self.width as usize * self.height as usize
    }
}

/// Why a source produced no frame.
#[derive(Debug, thiserror::Error)]
pub enum FrameError {
    /// A file or device could not be read.
    #[error("{path}: {source}")]
    Io {
        /// What was read.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// A frame that cannot be decoded: the frame is skipped, the source goes on.
    #[error("{path}: cannot decode the frame: {reason}")]
    Decode {
        /// The file or device.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// The source is misconfigured (empty directory, bad timestamps file, unsupported format).
    #[error("{0}")]
    Config(String),
}

impl FrameError {
    /// Can the source go on after this (the frame is skipped), or is it finished?
    pub fn is_skippable(&self) -> bool {
        matches!(self, FrameError::Decode { .. })
    }
}
