//! The 1 kHz robot bridge: setpoint filter, limits, watchdog and backends (DESIGN.md §5).
//!
//! Empty for now; it comes with the closed-loop issue.
#![forbid(unsafe_code)]
