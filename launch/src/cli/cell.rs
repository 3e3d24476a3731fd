//! `hrc cell`: check a cell and print it in full.

use std::path::PathBuf;

use anyhow::Result;

/// `hrc cell` arguments.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Cell file (the built-in bench cell without it).
    pub file: Option<PathBuf>,
    /// Or a scenario file: its cell (the cell the control PC's processes get from `hrc up`).
    #[cfg(feature = "sim")]
    #[arg(long, conflicts_with = "file")]
    pub scenario: Option<PathBuf>,
}

/// Check it; print it as TOML with every default filled in.
pub fn run(a: Args) -> Result<()> {
    #[cfg(feature = "sim")]
    let cell = match &a.scenario {
        Some(s) => sim_robot::scenario::load_scenario(Some(s))?.0.cell,
        None => nodes::CellConfig::load(a.file.as_deref())?,
    };
    #[cfg(not(feature = "sim"))]
    let cell = nodes::CellConfig::load(a.file.as_deref())?;
    print!("{}", toml::to_string(&cell)?);
    Ok(())
}
