//! Each `hrc` command: its arguments (clap) and what it does and prints. `src/main.rs` parses
//! the command line into these and dispatches.

pub mod camera;
pub mod cell;
#[cfg(feature = "sim")]
pub mod eval;
pub mod node;
pub mod params;
pub mod plan;
pub mod profile;
pub mod record;
pub mod replay;
#[cfg(feature = "sim")]
pub mod sim;
#[cfg(feature = "sim")]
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

/// A duration in seconds, as every `hrc` option spells it: a number of seconds (`15`, `0.05`)
/// or a number with a unit (`15s`, `50ms`, `2m`). Negative, non-finite or malformed: an error
/// that shows the accepted forms.
pub fn parse_secs(s: &str) -> Result<f64, String> {
    let t = s.trim();
    let (num, scale) = if let Some(n) = t.strip_suffix("ms") {
        (n, 1e-3)
    } else if let Some(n) = t.strip_suffix('s') {
        (n, 1.0)
    } else if let Some(n) = t.strip_suffix("min").or_else(|| t.strip_suffix('m')) {
        (n, 60.0)
    } else {
        (t, 1.0)
    };
    let v: f64 = num
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a duration (seconds, or with a unit: 15s, 50ms, 2m)"))?;
    let v = v * scale;
    if !(v.is_finite() && v >= 0.0) {
        return Err(format!("`{s}`: a duration must be finite and not negative"));
    }
    Ok(v)
}

/// The bridge's safety shield on the command line: `off`, `ssm` (standstill before contact) or
/// `pfl` (contact only below the body part's energy limit).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ShieldArg {
    /// No shield.
    Off,
    /// Speed and separation.
    Ssm,
    /// Power and force limiting.
    Pfl,
}

impl ShieldArg {
    /// The mode, `None` for off.
    pub fn mode(self) -> Option<robot_bridge::ShieldMode> {
        match self {
            Self::Off => None,
            Self::Ssm => Some(robot_bridge::ShieldMode::Ssm),
            Self::Pfl => Some(robot_bridge::ShieldMode::Pfl),
        }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_are_seconds_or_carry_a_unit() {
        for (s, v) in [
            ("15", 15.0),
            ("0.05", 0.05),
            ("15s", 15.0),
            ("50ms", 0.05),
            ("2m", 120.0),
            ("1.5min", 90.0),
            (" 3 s", 3.0),
        ] {
            assert!((parse_secs(s).unwrap() - v).abs() < 1e-12, "{s}");
        }
        for bad in ["", "s", "-1", "1h", "inf", "NaN", "10 parsecs"] {
            assert!(parse_secs(bad).is_err(), "{bad}");
        }
    }
}
