//! The simulator and the bridge against it, the suite, and the lockstep engine against the process path. One test binary; each file a module.

mod bridge_adversarial;
mod bridge_watchdog;
mod controller;
mod equivalence;
mod suite;
