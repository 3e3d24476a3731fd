//! The `hrc` tool's logic; `src/main.rs` is only the command-line wiring.
#![forbid(unsafe_code)]

pub mod atomic_file;
pub mod baselines;
pub mod camera_cli;
pub mod cpu;
pub mod eval;
pub mod metrics;
pub mod nodes;
pub mod plan;
pub mod profile;
pub mod record;
pub mod recording;
pub mod replay;
pub mod report;
pub mod sim;
pub mod stage;
pub mod tune;
pub mod up;
pub mod wire;
