//! Perception stage: marker observations → robot base frame → multistep Kalman predictor →
//! obstacle estimate `N(mu_obs, Sigma_obs)` with predictions (DESIGN.md §4).
//!
//! Empty for now; the tracker and predictor come with the simulated-cell issue.
#![forbid(unsafe_code)]
