//! The `hrc` tool, by role (`src/main.rs` only parses the command line and dispatches):
//!
//! * [`ops`]: operations tooling around the processes — `hrc up` (start, supervise, shut
//!   down, summarise), `hrc record`, `hrc replay`, `hrc profile`, `hrc camera`.
//! * [`harness`]: the evaluation harness on the simulator (feature `sim`, on by default) —
//!   `hrc sim` (`sim_robot`'s lockstep engine), the metrics, `hrc eval`, `hrc tune`, the
//!   reports and plots — and `hrc plan` (the planner alone).
//! * [`cli`]: each command's arguments and what it prints.
//!
//! The processes themselves and the stages they run are the `nodes` crate (the simulator's are
//! `sim_robot`'s), which depends on none of this. Built without the `sim` feature
//! (`--no-default-features --features franka`), `hrc` is a control PC's binary: no simulated
//! cell, no fake Panda, no lockstep engine.
#![forbid(unsafe_code)]

#[cfg(feature = "sim")]
macro_rules! feature_sim {
    () => {
        " sim"
    };
}
#[cfg(not(feature = "sim"))]
macro_rules! feature_sim {
    () => {
        ""
    };
}
#[cfg(feature = "franka")]
macro_rules! feature_franka {
    () => {
        " franka"
    };
}
#[cfg(not(feature = "franka"))]
macro_rules! feature_franka {
    () => {
        ""
    };
}
#[cfg(feature = "v4l")]
macro_rules! feature_v4l {
    () => {
        " v4l"
    };
}
#[cfg(not(feature = "v4l"))]
macro_rules! feature_v4l {
    () => {
        ""
    };
}

/// `hrc --version`: the version and the cargo features this `hrc` was built with
/// (`launch/systemd/install.sh --real-robot` checks for `franka`).
pub const VERSION: &str = concat!(
    env!("CARGO_PKG_VERSION"),
    " (features:",
    feature_sim!(),
    feature_franka!(),
    feature_v4l!(),
    ")"
);

pub mod atomic_file;
pub mod cli;
pub mod harness;
pub mod logfwd;
pub mod ops;
