//! The evaluation harness: the stages in lockstep under a virtual clock ([`sim`]), the paper's
//! Table 1 metrics ([`metrics`]) and a recorded run's ([`summary`]), suite evaluation
//! ([`eval`]), parameter sweeps ([`tune`]), traces and plots ([`report`]), the planner
//! open loop ([`plan`]), and a batch's [`progress`].

pub mod eval;
pub mod metrics;
pub mod plan;
pub mod progress;
pub mod report;
pub mod sim;
pub mod summary;
pub mod tune;
