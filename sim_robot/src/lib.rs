//! The simulated cell: Panda kinematics and controller checks, operator, camera (DESIGN.md §6).
//!
//! Empty for now; it comes with the simulated-cell issue.
#![forbid(unsafe_code)]
