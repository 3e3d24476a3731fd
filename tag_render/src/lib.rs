//! Synthetic camera frames for the simulator and the tests: a tag36h11 marker at a known pose
//! rendered through the calibrated pinhole model ([`render`]), and a frame source of such
//! frames ([`RenderedSource`]). The real camera path (`vision`) measures them exactly as it
//! measures a camera's frames. Only the simulator and the tests link this crate; the control
//! PC's processes never do.
#![deny(unsafe_code)]
#![warn(missing_docs)]
// `!(x > limit)` is meant: it rejects NaN as well as small values.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod render;

pub use render::{Lighting, RenderConfig, RenderedSource, Renderer, facing_camera};
