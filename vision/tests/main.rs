//! The camera path: the pose solver against OpenCV, detection on rendered frames, the frame sources. One test binary; each file a module.

mod opencv_reference;
mod rendered;
mod sources;
