//! The code that runs on the control PC: the pipeline's processes (`hrc node <name>`, each its
//! own OS process connected over iceoryx2) and the stages they run. See `docs/design.md` §2 for
//! the process graph and its topics.
//!
//! * [`stages`]: the stage objects with `step(inputs, now) -> outputs` and no transport: the
//!   planner stage with its controllers, and the bridge stage (bridge cycle, independent limit
//!   check, backend write, recovery). The lockstep simulation (`hrc sim`) steps the very same
//!   objects by direct calls; only sources and sinks differ.
//! * The processes: [`perception`], [`planner`], [`robot_bridge`] (with its [`backends`]) and
//!   the simulated cell, [`sim_cell`] (operator, camera and simulated Panda).
//! * [`wire`]: stage types to and from their `msgs` payloads; [`common`]: what every process
//!   shares (command-line options, config loading, the WaitSet loop, real-time settings).
//!
//! Nothing here depends on the evaluation harness or the operations tooling of `launch`: the
//! crate boundary keeps the direction.
#![forbid(unsafe_code)]

pub mod backends;
pub mod camera_input;
pub mod common;
#[cfg(feature = "franka")]
pub mod fake_panda;
pub mod ownership;
pub mod perception;
pub mod planner;
pub mod robot_bridge;
pub mod sim_cell;
pub mod sim_frames;
pub mod stages;
pub mod wire;

pub use common::{Common, load_config, load_scenario};
