//! The 1 kHz robot bridge (`docs/design.md` §5): a second-order filter that turns the planner's
//! setpoints into a command stream inside the Panda's Cartesian limits, a watchdog on the
//! setpoint and obstacle streams, an independent ISO/TS 15066 speed-and-separation monitor,
//! input validation, and robot backends behind one trait (simulated Panda; real Panda through
//! franka-rs behind the `franka` feature).
#![forbid(unsafe_code)]

pub mod backend;
pub mod bridge;
#[cfg(feature = "franka")]
pub mod franka;
pub mod joints;
pub mod limits;
pub mod ruckig_filter;
pub mod shield;
pub mod ssm;

pub use backend::{Backend, BackendError, Measured};
pub use bridge::{
    Bridge, BridgeConfig, BridgeCounters, BridgeOutput, FilterKind, Mode, ObstacleIn, SHIELD_SLOW,
    SetpointIn,
};
pub use joints::JointMap;
pub use limits::{Bounds, Limits, Motion, SecondOrderFilter, Target};
pub use shield::{Shield, ShieldConfig, ShieldCounters, ShieldMode};
pub use ssm::{SsmConfig, SsmVerdict};
