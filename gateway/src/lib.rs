//! The Zenoh gateway (`hrc node gateway`, `docs/pipeline.md`, "Two machines"): chosen iceoryx2
//! topics of this host forwarded to Zenoh, and Zenoh's to this host's iceoryx2, so that a
//! second PC (the cameras' and perception's, as in the paper's cell) shares samples with the
//! control PC, whose planner and bridge stay on shared memory.
//!
//! * [`config`]: which topics, which way, the key expressions under the deployment's key
//!   prefix, the Zenoh endpoints, the clock mode.
//! * [`envelope`]: what travels beside each payload (its versioned type name and byte order, the
//!   sending gateway's id and sequence number, the send time) and the clock's round trips.
//! * [`clock`]: the other host's clock offset from round trips (the exchange of least delay,
//!   bounded by half its delay plus the clocks' drift since), or synchronised wall clocks.
//! * [`admission`]: a sample is refused when its type name or byte order differ from ours,
//!   when it repeats or comes after a newer one of its sender, when another gateway owns the
//!   topic, when its clock is unknown, and when it is already too old on arrival.
//! * [`retime`]: the stamps of a sample from the other host moved onto this host's clock,
//!   made older by the offset's bound so that an uncertain clock never makes data look fresh.
//! * [`node`]: the process — one thread per direction, each with its own iceoryx2 node.
#![forbid(unsafe_code)]

pub mod admission;
pub mod clock;
pub mod config;
pub mod envelope;
pub mod node;
pub mod retime;

pub use config::GatewayConfig;
