//! Operations tooling around the processes: [`up`] starts a launch file's processes
//! ([`launch_file`], their [`role`]s), supervises them ([`supervisor`]) and summarises the
//! run; [`recording`] writes every topic to MCAP and serves it live (its writer, the schema
//! table, the reader, the recovery of a cut-off file); [`replay`] feeds a recording into the
//! pipeline, [`serve`] plays it to Foxglove; [`profile`] turns a recording's stage stamps into
//! latency tables; [`camera`] renders and measures recorded camera frames, [`calibrate`] finds a second
//! camera's pose from a tag board; [`cpu`] reads the machine's CPU shares.

pub mod calibrate;
pub mod camera;
pub mod cpu;
pub mod launch_file;
pub mod profile;
pub mod recording;
pub mod replay;
pub mod role;
pub mod serve;
pub mod supervisor;
pub mod up;
