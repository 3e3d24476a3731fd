//! The stages the processes run and `hrc sim` steps in lockstep: pure objects, time passed in,
//! no transport.
//!
//! * [`planner`]: obstacle estimate and robot feedback to a setpoint, with the rules for a
//!   silent or lost obstacle stream and for the bridge's verdict.
//! * [`controllers`]: the paper's method and the baselines, on the same path and timing.
//! * [`bridge`]: one 1 kHz cycle of the bridge against a robot backend.
//!
//! Perception's stage is [`perception::Tracker`] itself.

pub mod bridge;
pub mod controllers;
pub mod planner;
