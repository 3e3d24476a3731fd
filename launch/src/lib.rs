//! The `hrc` tool, by role (`src/main.rs` only parses the command line and dispatches):
//!
//! * [`ops`]: operations tooling around the processes — `hrc up` (start, supervise, shut
//!   down, summarise), `hrc record`, `hrc replay`, `hrc profile`, `hrc camera`.
//! * [`harness`]: the evaluation harness — `hrc sim` (the stages in lockstep under a virtual
//!   clock), the metrics, `hrc eval`, `hrc tune`, the reports and plots, `hrc plan`.
//! * [`cli`]: each command's arguments and what it prints.
//!
//! The processes themselves and the stages they run are the `nodes` crate, which depends on
//! none of this.
#![forbid(unsafe_code)]

pub mod atomic_file;
pub mod cli;
pub mod harness;
pub mod logfwd;
pub mod ops;
