//! The simulated cell (`docs/design.md` §5.1, §6): a Panda with its kinematics, limits and the
//! controller's named errors behind a 1 kHz Cartesian pose interface; a scripted or replayed
//! operator's hand; a camera observing the hand marker; and the scenario files that put them
//! together. Every part is a pure object stepped with an injected time.
#![forbid(unsafe_code)]

pub mod backend;
pub mod camera;
pub mod controller;
#[cfg(feature = "fci")]
pub mod fci;
pub mod imaging;
pub mod operator;
pub mod rng;
pub mod scenario;

pub use backend::SimBackend;
pub use controller::{OutOfReach, PandaConfig, PandaState, SimPanda};
