//! Operations tooling around the processes: [`up`] starts and supervises a launch file's
//! processes and summarises the run; [`record`] writes every topic to MCAP and serves it live
//! ([`encode`] makes the channels, [`scene`] the 3D view, [`sink`] the file and the WebSocket
//! server; [`records`] are the JSON records, [`recording`] reads a file back); [`replay`] feeds a recording into the
//! pipeline, [`serve`] plays it to Foxglove; [`profile`] turns a recording's stage stamps into latency tables; [`camera`]
//! renders and measures recorded camera frames; [`cpu`] reads the machine's CPU shares.

pub mod camera;
pub mod cpu;
pub mod encode;
pub mod launch_file;
pub mod profile;
pub mod record;
pub mod recording;
pub mod records;
pub mod recover;
pub mod replay;
pub mod role;
pub mod scene;
pub mod serve;
pub mod sink;
pub mod supervisor;
pub mod up;
pub mod ws_front;
