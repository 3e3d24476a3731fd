//! `hrc tune`: a parameter grid (or a seeded random search) over a scenario suite, with the
//! lockstep simulation on both cores; every point's safety and productivity, and the Pareto
//! front of rho (the whole arm's, higher is better) against task-time overhead (lower is better).
//!
//! Grid file:
//!
//! ```toml
//! [grid]                      # every combination
//! xi = [0.0, 0.5]
//! "physical.half_speed_m" = [0.2, 0.3]
//!
//! [random]                    # or: seeded random search
//! samples = 20
//! seed = 1
//! [random.ranges]
//! "physical.stop_m" = [0.08, 0.16]
//! ```
//!
//! Parameters: any number or switch of the `[planner]` table by its dotted name ([`set`]).
//! Physical parameters (`physical.*`) start from the default physical preset and replace the
//! raw `gamma`, GMM deviations, `chi` and dynamics.

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use planner::PlannerConfig;
use serde::{Deserialize, Serialize};
use sim_robot::rng::Rng;
use sim_robot::scenario::Scenario;

use super::eval::{self, Row};
use nodes::stages::controllers::Controller;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RandomSpec {
    samples: usize,
    #[serde(default)]
    seed: u64,
    ranges: BTreeMap<String, [f64; 2]>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct GridFile {
    #[serde(default)]
    grid: BTreeMap<String, Vec<f64>>,
    #[serde(default)]
    random: Option<RandomSpec>,
}

/// One point of the sweep: parameter values by name.
pub type Point = Vec<(String, f64)>;

/// Set one named parameter on a planner configuration: any number or switch of the
/// `[planner]` table by its dotted name (`xi`, `repulsion.chi`, `avoidance.clear_m`,
/// `physical.half_speed_m`, ...; a switch takes 0 or 1, a count a whole number). Physical
/// parameters (`physical.*`) start from the shipped physical preset when the configuration has
/// none. The error names the parameter.
pub fn set(cfg: &mut PlannerConfig, name: &str, v: f64) -> Result<()> {
    let mut root = toml::Value::try_from(&*cfg).context("the planner configuration")?;
    let keys: Vec<&str> = name.split('.').collect();
    if keys.first() == Some(&"physical")
        && let toml::Value::Table(t) = &mut root
        && !t.contains_key("physical")
    {
        t.insert(
            "physical".into(),
            toml::Value::try_from(planner::physical::PhysicalParams::default())?,
        );
    }
    let unknown = || anyhow::anyhow!("unknown parameter `{name}`: not a field of [planner]");
    let mut node = &mut root;
    for k in &keys {
        node = match node {
            toml::Value::Table(t) => t.get_mut(*k).ok_or_else(unknown)?,
            _ => return Err(unknown()),
        };
    }
    *node = match node {
        toml::Value::Float(_) => toml::Value::Float(v),
        toml::Value::Integer(_) if v >= 0.0 && v.fract() == 0.0 => toml::Value::Integer(v as i64),
        toml::Value::Integer(_) => bail!("{name} must be a whole number >= 0, got {v}"),
        toml::Value::Boolean(_) if v == 0.0 || v == 1.0 => toml::Value::Boolean(v == 1.0),
        toml::Value::Boolean(_) => bail!("{name} is a switch: 0 or 1, got {v}"),
        _ => bail!("{name} is not a number or a switch"),
    };
    *cfg = root.try_into().with_context(|| format!("setting {name}"))?;
    Ok(())
}

/// A `NAME=VALUE` assignment (`hrc sim --set`, `hrc eval --set`).
pub fn parse_assignment(s: &str) -> Result<(String, f64), String> {
    let (k, v) = s
        .split_once('=')
        .ok_or_else(|| format!("expected NAME=VALUE, got `{s}`"))?;
    let k = k.trim();
    let v: f64 = v
        .trim()
        .parse()
        .map_err(|_| format!("{k}: `{}` is not a number", v.trim()))?;
    if !v.is_finite() {
        return Err(format!("{k}: {v} is not a finite number"));
    }
    set(&mut PlannerConfig::default(), k, v).map_err(|e| format!("{e:#}"))?;
    Ok((k.to_string(), v))
}

/// Apply assignments to a planner configuration and check the result.
pub fn apply(cfg: &mut PlannerConfig, sets: &[(String, f64)]) -> Result<()> {
    for (k, v) in sets {
        set(cfg, k, *v).with_context(|| format!("--set {k}={v}"))?;
    }
    cfg.validate().context("--set")?;
    Ok(())
}

/// Read a grid file into the list of points; errors name the field.
pub fn load_points(text: &str, name: &str) -> Result<Vec<Point>> {
    let g: GridFile =
        toml::from_str(text).with_context(|| format!("grid file {name} is malformed"))?;
    let mut points: Vec<Point> = vec![Vec::new()];
    for (k, vals) in &g.grid {
        set(
            &mut PlannerConfig::default(),
            k,
            vals.first().copied().unwrap_or(0.0),
        )
        .with_context(|| format!("grid.{k}"))?;
        if vals.is_empty() {
            bail!("grid.{k}: empty list of values");
        }
        if let Some(v) = vals.iter().find(|v| !v.is_finite()) {
            bail!("grid.{k}: {v} is not a finite number");
        }
        points = points
            .into_iter()
            .flat_map(|p| {
                vals.iter().map(move |v| {
                    let mut q = p.clone();
                    q.push((k.clone(), *v));
                    q
                })
            })
            .collect();
    }
    if let Some(r) = &g.random {
        if r.samples == 0 {
            bail!("random.samples: must be >= 1");
        }
        if r.ranges.is_empty() {
            bail!("random.ranges: empty");
        }
        for (k, [lo, hi]) in &r.ranges {
            set(&mut PlannerConfig::default(), k, *lo)
                .with_context(|| format!("random.ranges.{k}"))?;
            if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                bail!("random.ranges.{k}: must be [low, high] with low <= high");
            }
        }
        let mut rng = Rng::new(r.seed);
        let base = points;
        points = Vec::new();
        for p in &base {
            for _ in 0..r.samples {
                let mut q = p.clone();
                for (k, [lo, hi]) in &r.ranges {
                    q.push((k.clone(), rng.range(*lo, *hi)));
                }
                points.push(q);
            }
        }
    }
    if points.len() == 1 && points[0].is_empty() {
        bail!("grid file {name}: neither [grid] nor [random] names a parameter");
    }
    // Every point must make a valid configuration: name the field that is out of its domain.
    for p in &points {
        let mut cfg = PlannerConfig::default();
        for (k, v) in p {
            set(&mut cfg, k, *v).with_context(|| format!("grid.{k}"))?;
        }
        cfg.validate()
            .and_then(|_| cfg.resolved())
            .with_context(|| format!("the point {} is invalid", describe(p)))?;
    }
    Ok(points)
}

/// `a=1, b=2`.
pub fn describe(p: &Point) -> String {
    p.iter()
        .map(|(k, v)| format!("{k}={v}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Result of one point.
#[derive(Debug, Clone, Serialize)]
pub struct Evaluated {
    /// The parameter values.
    pub point: BTreeMap<String, f64>,
    /// Aggregates over the suite.
    pub row: Row,
    /// On the Pareto front of rho against time overhead.
    pub pareto: bool,
}

/// Mark the points that no other point beats on both rho (higher) and time overhead (lower).
pub fn mark_pareto(points: &mut [Evaluated]) {
    let key = |e: &Evaluated| {
        (
            e.row.rho_pct.unwrap_or(100.0),
            e.row.time_overhead_pct,
            e.row.completed_pct,
        )
    };
    let keys: Vec<_> = points.iter().map(key).collect();
    for (i, e) in points.iter_mut().enumerate() {
        let (ri, ti, ci) = keys[i];
        e.pareto = ci >= 100.0
            && !keys.iter().enumerate().any(|(j, &(rj, tj, cj))| {
                j != i && cj >= 100.0 && rj >= ri && tj <= ti && (rj > ri || tj < ti)
            });
    }
}

/// Sweep `points` over `suite` on `threads` threads, showing its progress on stderr. The
/// work is split into one job per (point, scenario, seed), handed to whichever thread is free,
/// so both cores stay busy until the last job.
pub fn sweep(
    suite: &[(PathBuf, Scenario)],
    points: &[Point],
    seeds: u64,
    threads: usize,
) -> Result<Vec<Evaluated>> {
    let cfg = eval::Config {
        controller: Controller::BsplineHmm,
        xi: None,
        ssm: false,
        shield: None,
    };
    // One copy of the suite per point, with the point's parameters applied.
    let mut suites = Vec::with_capacity(points.len());
    for p in points {
        let mut s2 = suite.to_vec();
        for (_, sc) in s2.iter_mut() {
            for (k, v) in p {
                set(&mut sc.cell.planner, k, *v).with_context(|| describe(p))?;
            }
            sc.cell.planner.validate().with_context(|| describe(p))?;
        }
        suites.push(s2);
    }
    let jobs: Vec<(usize, eval::Job)> = (0..points.len())
        .flat_map(|g| {
            eval::jobs(suite.len(), cfg, seeds)
                .into_iter()
                .map(move |j| (g, j))
        })
        .collect();
    let progress = super::progress::Progress::new("runs", jobs.len());
    let refs: Vec<&[(PathBuf, Scenario)]> = suites.iter().map(|s| s.as_slice()).collect();
    let runs = eval::run_jobs(&refs, &jobs, threads, &|n| progress.done(n))?;
    progress.finish();
    let per_point = suite.len() * seeds as usize;
    let mut out = Vec::with_capacity(points.len());
    for (p, chunk) in points.iter().zip(runs.chunks(per_point.max(1))) {
        out.push(Evaluated {
            point: p.iter().cloned().collect(),
            row: eval::aggregate(cfg, chunk),
            pareto: false,
        });
    }
    mark_pareto(&mut out);
    Ok(out)
}

/// Markdown table of a sweep.
pub fn table(ev: &[Evaluated]) -> String {
    let names: Vec<&String> = ev
        .first()
        .map(|e| e.point.keys().collect())
        .unwrap_or_default();
    let mut s = String::from("| ");
    for n in &names {
        s += &format!("{n} | ");
    }
    s += "rho (%) | encounters | completed (%) | passed (%) | time overhead (%) | ΔL | T_stop (s) | min gap (m) | Pareto |\n|";
    for _ in 0..names.len() + 9 {
        s += "---|";
    }
    s += "\n";
    for e in ev {
        s += "| ";
        for n in &names {
            s += &format!("{:.3} | ", e.point[*n]);
        }
        let o = |v: Option<f64>, p: usize| v.map_or("–".into(), |x| format!("{x:.p$}"));
        s += &format!(
            "{} | {} | {:.0} | {:.0} | {:.1} | {:.3} | {} | {} | {} |\n",
            o(e.row.rho_pct, 1),
            e.row.encounters,
            e.row.completed_pct,
            e.row.passed_pct,
            e.row.time_overhead_pct,
            e.row.delta_l_mean,
            o(e.row.t_stop_mean_s, 3),
            o(e.row.min_distance_m, 3),
            if e.pareto { "**yes**" } else { "" }
        );
    }
    s
}

/// Scatter plot (SVG) of rho against time overhead, the front highlighted.
pub fn plot(ev: &[Evaluated]) -> Result<String> {
    super::report::scatter(
        "Safety against productivity",
        "task-time overhead (%)",
        "rho (%)",
        &ev.iter()
            .map(|e| {
                (
                    e.row.time_overhead_pct,
                    e.row.rho_pct.unwrap_or(100.0),
                    e.pareto,
                )
            })
            .collect::<Vec<_>>(),
    )
}
