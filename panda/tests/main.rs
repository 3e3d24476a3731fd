//! The Panda model against franka-rs's and the capsule distance against sampling. One test binary; each file a module (the allocation test has its own).

mod arm_reference;
mod common;
mod dynamics_reference;
mod franka_reference;
