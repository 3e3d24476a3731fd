//! The tracker: against filterpy's Kalman filter, and its behaviour. One test binary; each file a module.

mod filterpy_reference;
mod person;
mod tracker;
