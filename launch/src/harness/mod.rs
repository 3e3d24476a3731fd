//! The evaluation harness: the stages in lockstep under a virtual clock ([`sim`]), the paper's
//! Table 1 metrics ([`metrics`]) and a recorded run's ([`summary`]), suite evaluation
//! ([`eval`]), parameter sweeps ([`tune`]), traces and plots ([`report`]), and the planner
//! open loop ([`plan`]).

pub mod eval;
pub mod metrics;
pub mod plan;
pub mod report;
pub mod sim;
pub mod summary;
pub mod tune;
