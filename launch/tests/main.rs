//! The `hrc` binary end to end: the command line, the simulation, the multi-process pipeline, the recording and its live view, the camera tools, the services. One test binary; each file a module.

mod camera_cli;
mod cli;
mod common;
mod faults;
mod foxglove;
mod pipeline;
mod rendered_camera;
mod sim;
mod systemd;
mod tune;
mod two_machines;
