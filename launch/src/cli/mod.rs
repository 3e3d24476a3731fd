//! Each `hrc` command: its arguments (clap) and what it does and prints. `src/main.rs` parses
//! the command line into these and dispatches.

pub mod camera;
pub mod eval;
pub mod node;
pub mod params;
pub mod plan;
pub mod profile;
pub mod record;
pub mod replay;
pub mod sim;
pub mod tune;
pub mod up;

/// Parse `X,Y,Z` (three finite numbers).
pub fn parse_point(s: &str) -> Result<[f64; 3], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>().map_err(|e| format!("`{p}`: {e}")))
        .collect::<Result<_, _>>()?;
    match v[..] {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok([x, y, z]),
        _ => Err(format!("expected three finite numbers X,Y,Z, got `{s}`")),
    }
}

/// Keep the scenarios at odd (1st, 3rd, …) or even file positions: a tune/report split.
pub fn split<T>(items: Vec<T>, split: Option<&str>) -> anyhow::Result<Vec<T>> {
    let keep = match split {
        None => return Ok(items),
        Some("odd") => 0,
        Some("even") => 1,
        Some(other) => anyhow::bail!("--split must be odd or even, got {other}"),
    };
    Ok(items
        .into_iter()
        .enumerate()
        .filter(|(i, _)| i % 2 == keep)
        .map(|(_, x)| x)
        .collect())
}
