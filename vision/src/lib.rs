//! The real camera path (`docs/design.md` §4.1): image frames → AprilTag (tag36h11) detection → the
//! tag's pose from its four corners with our own planar pose solver → a marker observation in
//! the camera frame for the perception stage (§4).
//!
//! * [`source`]: frame sources behind one trait — a directory of recorded PNG/PGM frames and a
//!   live V4L2 camera (feature `v4l`); the simulator renders synthetic frames with the
//!   `tag_render` crate, which the control PC never links.
//! * [`camera`]: the pinhole model with OpenCV's radial-tangential distortion, intrinsics and
//!   extrinsics from config.
//! * [`detect`]: the `apriltag` C library (bundled sources) plus the checks that turn a raw
//!   detection into an observation or a counted, named rejection.
//! * [`pose`]: homography (normalised DLT) → rotation and translation → Gauss–Newton refinement
//!   of the reprojection error, with the planar twin solution tried as well (IPPE's ambiguity).
//!
//! Pixel convention: OpenCV's — the centre of pixel (0, 0) is at (0, 0). AprilTag reports
//! corners with pixel centres at +0.5; [`detect`] converts.
#![deny(unsafe_code)]
#![warn(missing_docs)]
// `!(x > limit)` is meant: it rejects NaN as well as small values.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod board;
pub mod camera;
pub mod detect;
pub mod extrinsics;
pub mod family;
#[rustfmt::skip]
mod families_data;
pub mod frame;
pub mod pnm;
pub mod pose;
pub mod source;
#[cfg(feature = "v4l")]
pub mod v4l;

pub use camera::Intrinsics;
pub use detect::{DetectCounters, DetectorConfig, Rejection, TagDetector, TagObservation};
pub use family::FamilyLayout;
pub use frame::{Frame, FrameError};
pub use pose::{PlanarPose, PoseError};
pub use source::{DirectorySource, FrameSource};
