//! The code that runs on the control PC: the pipeline's processes (`hrc node <name>`, each its
//! own OS process connected over iceoryx2) and the stages they run. See `docs/design.md` §2 for
//! the process graph and its topics.
//!
//! * [`stages`]: the stage objects with `step(inputs, now) -> outputs` and no transport: the
//!   planner stage with its controllers, and the bridge stage (bridge cycle, independent limit
//!   check, backend write, recovery). The lockstep simulation (`hrc sim`) steps the very same
//!   objects by direct calls; only sources and sinks differ.
//! * The processes: [`camera`] (one per device), [`perception`], [`planner`] and
//!   [`robot_bridge`] (with its [`backends`]).
//! * [`cell`]: the cell configuration they run with (task, planner, perception, camera, robot,
//!   workspace) — no simulated person, no seed, no run limits.
//! * [`wire`]: stage types to and from their `msgs` payloads; [`common`]: what every process
//!   shares (command-line options, config loading, the WaitSet loop, real-time settings).
//!
//! Nothing here depends on the simulator (`sim_robot`, whose simulated cell, camera and fake
//! Panda processes sit on top of this crate), the evaluation harness or the operations
//! tooling of `launch`: the crate boundaries keep the direction, and
//! `cargo tree -p nodes -e normal` shows neither the simulator nor the renderer.
#![forbid(unsafe_code)]

pub mod backends;
pub mod camera;
pub mod camera_input;
pub mod cell;
pub mod common;
pub mod ownership;
pub mod perception;
pub mod planner;
pub mod robot_bridge;
pub mod stages;
pub mod wire;

pub use cell::CellConfig;
pub use common::{Common, load_config};
