//! `hrc replay`: a recording's camera observations or estimates back into the pipeline
//! ([`crate::ops::replay`]).

use std::path::PathBuf;

use anyhow::Result;

use crate::ops::replay::{self, What};

/// `hrc replay` arguments.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The recording.
    pub file: PathBuf,
    /// What to republish.
    #[arg(long, value_enum, default_value_t = What::Markers)]
    pub topic: What,
    /// Service prefix.
    #[arg(long, default_value = msgs::topics::DEFAULT_PREFIX)]
    pub prefix: String,
    /// Playback speed (1 = as recorded).
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Wait this long for the readers before starting (s).
    #[arg(long, default_value_t = 1.0)]
    pub wait: f64,
}

/// Replay the file.
pub fn run(a: Args) -> Result<()> {
    replay::run(&a.file, a.topic, &a.prefix, a.speed, a.wait)
}
