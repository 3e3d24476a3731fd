//! `hrc profile`: per-stage latencies of a recording ([`crate::ops::profile`]).

use std::path::PathBuf;

use anyhow::Result;

use crate::ops::profile;

/// `hrc profile` arguments.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The recording.
    pub file: PathBuf,
    /// Print JSON instead of tables.
    #[arg(long)]
    pub json: bool,
}

/// Print the profile.
pub fn run(a: Args) -> Result<()> {
    // Streamed: memory grows with the observations and bridge cycles, not the file.
    let p = profile::profile_file(&a.file)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&p)?);
    } else {
        print!("{}", profile::table(&p));
    }
    Ok(())
}
