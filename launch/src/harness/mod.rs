//! The evaluation harness on the simulator: the lockstep engine ([`sim`], `sim_robot::lockstep`,
//! with a recording tap), the paper's Table 1 metrics ([`metrics`], `sim_robot::metrics`) and a
//! recorded run's ([`summary`]), suite evaluation ([`eval`]), parameter sweeps ([`tune`]),
//! traces and plots ([`report`]), and a batch's [`progress`]. The planner's open loop
//! ([`plan`]) needs no simulator.

#[cfg(feature = "sim")]
pub mod eval;
#[cfg(feature = "sim")]
pub use sim_robot::metrics;
pub mod plan;
pub mod progress;
#[cfg(feature = "sim")]
pub mod report;
#[cfg(feature = "sim")]
pub mod sim;
#[cfg(feature = "sim")]
pub mod summary;
#[cfg(feature = "sim")]
pub mod tune;
