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

/// Where the default suite lives in the repository.
pub const SUITE_DIR: &str = "sim_robot/scenarios";

/// The scenario suite: `given`, or the repository's [`SUITE_DIR`] found from the working
/// folder, from the executable's place (`target/release/hrc` in a clone) or from the source this
/// `hrc` was built from; an error names every folder tried.
pub fn suite(given: Option<&std::path::Path>) -> anyhow::Result<std::path::PathBuf> {
    if let Some(p) = given {
        return Ok(p.to_path_buf());
    }
    let mut tried = vec![std::path::PathBuf::from(SUITE_DIR)];
    if let Ok(exe) = std::env::current_exe() {
        tried.extend(exe.ancestors().skip(1).take(4).map(|d| d.join(SUITE_DIR)));
    }
    tried.push(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("..")
            .join(SUITE_DIR),
    );
    match tried.iter().find(|d| d.is_dir()) {
        Some(d) => Ok(d.clone()),
        None => anyhow::bail!(
            "no scenario suite: none of {} is a folder; give --suite DIR (the repository's \
             {SUITE_DIR})",
            tried
                .iter()
                .map(|d| d.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// The longest duration an option takes (s): beyond it a run, a wait or a timeout is a typo.
pub const MAX_SECS: f64 = 1e7;

/// Playback speeds `hrc replay` takes.
pub const SPEEDS: std::ops::RangeInclusive<f64> = 0.01..=100.0;

/// A playback's `--speed` and `--wait`, checked where they are used (a library caller passes
/// them without the command line's parsers).
pub fn check_playback(speed: f64, wait_s: f64) -> anyhow::Result<()> {
    anyhow::ensure!(
        SPEEDS.contains(&speed),
        "--speed must be in [{}, {}], got {speed}",
        SPEEDS.start(),
        SPEEDS.end()
    );
    anyhow::ensure!(
        wait_s.is_finite() && (0.0..=MAX_SECS).contains(&wait_s),
        "--wait must be in [0, {MAX_SECS:e}] s, got {wait_s}"
    );
    Ok(())
}

/// A playback speed: a factor in [`SPEEDS`].
pub fn parse_speed(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a number"))?;
    if !SPEEDS.contains(&v) {
        return Err(format!(
            "`{s}`: the speed must be in [{}, {}] (1 = as recorded)",
            SPEEDS.start(),
            SPEEDS.end()
        ));
    }
    Ok(v)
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
    if v > MAX_SECS {
        return Err(format!(
            "`{s}`: a duration must be at most {MAX_SECS:e} s (about 115 days)"
        ));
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

/// Add the cameras of `files` (`--add-camera`) to `sc`: each file read once per scenario (a few
/// hundred bytes), the scenario checked again with them.
#[cfg(feature = "sim")]
pub fn add_cameras(
    sc: &mut sim_robot::scenario::Scenario,
    files: &[std::path::PathBuf],
) -> anyhow::Result<()> {
    for f in files {
        let c = sim_robot::scenario::AddedCamera::load(f)?;
        sc.add_camera(&c)
            .map_err(|e| anyhow::anyhow!("--add-camera {}: {e}", f.display()))?;
    }
    Ok(())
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

    #[test]
    fn huge_durations_and_speeds_are_refused_by_name() {
        assert!(parse_secs("1e20").unwrap_err().contains("at most"));
        assert_eq!(parse_secs("1e7").unwrap(), 1e7);
        assert!(
            parse_speed("1e-308")
                .unwrap_err()
                .contains("speed must be in")
        );
        assert!(parse_speed("-1").is_err() && parse_speed("101").is_err());
        assert_eq!(parse_speed("0.5").unwrap(), 0.5);
    }

    #[test]
    fn the_default_suite_is_found_from_outside_the_repository_root() {
        // Tests run in launch/, where `sim_robot/scenarios` is not: found from the executable or
        // the source instead.
        assert!(!std::path::Path::new(SUITE_DIR).is_dir());
        let d = suite(None).unwrap();
        assert!(
            d.join("default.toml").is_file() || d.read_dir().unwrap().count() > 10,
            "{d:?}"
        );
        let given = std::path::Path::new("/x/y");
        assert_eq!(suite(Some(given)).unwrap(), given);
    }
}
