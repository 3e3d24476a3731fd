//! `hrc eval`: every scenario of a folder × controllers × xi values × seeds, on both cores, and
//! a table per controller and xi aggregated over encounters like the paper: rho as a
//! percentage of all encounters, means ± standard deviations over runs (ΔL, T_comp) or events
//! (T_stop), plus completion, passes and time overhead.

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use anyhow::Result;
use serde::Serialize;
use sim_robot::scenario::Scenario;

use crate::baselines::Controller;
use crate::sim::{self, SimOptions};

/// One configuration to evaluate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Config {
    /// Controller.
    pub controller: Controller,
    /// xi (bspline-hmm only).
    pub xi: Option<f64>,
    /// ISO/TS 15066 monitor on.
    pub ssm: bool,
}

/// Aggregate of one configuration.
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct Row {
    /// Controller name.
    pub controller: String,
    /// xi, when it applies.
    pub xi: Option<f64>,
    /// Monitor on.
    pub ssm: bool,
    /// Runs.
    pub runs: usize,
    /// Encounters, all runs.
    pub encounters: u32,
    /// rho over all encounters (%).
    pub rho_pct: Option<f64>,
    /// ΔL mean.
    pub delta_l_mean: f64,
    /// ΔL standard deviation.
    pub delta_l_sd: f64,
    /// T_stop mean over stop events (s).
    pub t_stop_mean_s: Option<f64>,
    /// T_stop standard deviation (s).
    pub t_stop_sd_s: Option<f64>,
    /// Stop events.
    pub stops: usize,
    /// T_comp mean (µs).
    pub t_comp_mean_us: f64,
    /// T_comp standard deviation (µs).
    pub t_comp_sd_us: f64,
    /// Runs that completed every pass (%).
    pub completed_pct: f64,
    /// Runs that passed: safe and done within budget (%).
    pub passed_pct: f64,
    /// Mean task-time overhead versus nominal (%), completed runs.
    pub time_overhead_pct: f64,
    /// Smallest distance over all runs (m).
    pub min_distance_m: Option<f64>,
    /// Limit violations, all runs.
    pub limit_violations: u64,
    /// Simulated seconds per wall second.
    pub speedup: f64,
    /// Simulated seconds, all runs.
    pub simulated_s: f64,
}

fn mean_sd(v: &[f64]) -> (f64, f64) {
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let m = v.iter().sum::<f64>() / v.len() as f64;
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len().max(2) - 1) as f64;
    (m, var.sqrt())
}

/// Run a configuration over the suite with `seeds` seeds each, on `threads` threads.
pub fn evaluate(
    suite: &[(PathBuf, Scenario)],
    cfg: Config,
    seeds: u64,
    threads: usize,
) -> Result<Row> {
    let jobs: Vec<(usize, u64)> = (0..suite.len())
        .flat_map(|i| (0..seeds).map(move |s| (i, s)))
        .collect();
    let next = AtomicUsize::new(0);
    let results = Mutex::new(Vec::new());
    let errors = Mutex::new(Vec::new());
    let wall = std::time::Instant::now();
    std::thread::scope(|scope| {
        for _ in 0..threads.max(1) {
            scope.spawn(|| {
                loop {
                    let j = next.fetch_add(1, Ordering::Relaxed);
                    let Some(&(i, s)) = jobs.get(j) else { break };
                    let (path, sc) = &suite[i];
                    let opts = SimOptions {
                        controller: cfg.controller,
                        xi: cfg.xi,
                        seed: Some(sc.seed.wrapping_add(1000 * s)),
                        ssm: cfg.ssm,
                        trace_every: 0,
                        ..SimOptions::default()
                    };
                    match sim::run(sc, path.parent().unwrap_or(Path::new(".")), &opts) {
                        Ok(r) => results.lock().expect("lock").push(r),
                        Err(e) => errors
                            .lock()
                            .expect("lock")
                            .push(format!("{}: {e:#}", path.display())),
                    }
                }
            });
        }
    });
    if let Some(e) = errors.into_inner().expect("lock").into_iter().next() {
        anyhow::bail!(e);
    }
    let runs = results.into_inner().expect("lock");
    let simulated: f64 = runs.iter().map(|r| r.simulated_s).sum();
    let encounters: u32 = runs.iter().map(|r| r.metrics.encounters).sum();
    let safe: u32 = runs.iter().map(|r| r.metrics.safe_encounters).sum();
    let dl: Vec<f64> = runs.iter().map(|r| r.metrics.delta_l).collect();
    let stops: Vec<f64> = runs
        .iter()
        .flat_map(|r| r.metrics.stop_times.iter().copied())
        .collect();
    let comp: Vec<f64> = runs
        .iter()
        .flat_map(|r| r.metrics.compute_ns.iter().map(|&c| c as f64 / 1000.0))
        .collect();
    let (dlm, dls) = mean_sd(&dl);
    let (tsm, tss) = mean_sd(&stops);
    let (tcm, tcs) = mean_sd(&comp);
    let n = runs.len().max(1) as f64;
    let done: Vec<&sim::SimRun> = runs.iter().filter(|r| r.metrics.completed).collect();
    let overhead = done
        .iter()
        .map(|r| (r.metrics.task_time_s / r.metrics.nominal_task_time_s - 1.0) * 100.0)
        .sum::<f64>()
        / done.len().max(1) as f64;
    Ok(Row {
        controller: cfg.controller.name().into(),
        xi: cfg.xi,
        ssm: cfg.ssm,
        runs: runs.len(),
        encounters,
        rho_pct: (encounters > 0).then(|| 100.0 * safe as f64 / encounters as f64),
        delta_l_mean: dlm,
        delta_l_sd: dls,
        t_stop_mean_s: (!stops.is_empty()).then_some(tsm),
        t_stop_sd_s: (stops.len() > 1).then_some(tss),
        stops: stops.len(),
        t_comp_mean_us: tcm,
        t_comp_sd_us: tcs,
        completed_pct: 100.0 * done.len() as f64 / n,
        passed_pct: 100.0 * runs.iter().filter(|r| r.passed).count() as f64 / n,
        time_overhead_pct: overhead,
        min_distance_m: runs
            .iter()
            .filter_map(|r| r.metrics.min_distance_m)
            .reduce(f64::min),
        limit_violations: runs.iter().map(|r| r.metrics.limit_violations).sum(),
        speedup: simulated / wall.elapsed().as_secs_f64(),
        simulated_s: simulated,
    })
}

/// A Markdown table of rows.
pub fn table(rows: &[Row]) -> String {
    let mut s = String::from(
        "| controller | xi | SSM | runs | encounters | rho (%) | ΔL | T_stop (s) | T_comp (µs) | completed (%) | passed (%) | time overhead (%) | min dist (m) | limit viol. |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let opt = |v: Option<f64>, p: usize| v.map_or("–".to_string(), |x| format!("{x:.p$}"));
        s += &format!(
            "| {} | {} | {} | {} | {} | {} | {:.3} ± {:.3} | {} | {:.2} ± {:.2} | {:.0} | {:.0} | {:.1} | {} | {} |\n",
            r.controller,
            opt(r.xi, 2),
            if r.ssm { "on" } else { "off" },
            r.runs,
            r.encounters,
            opt(r.rho_pct, 2),
            r.delta_l_mean,
            r.delta_l_sd,
            match (r.t_stop_mean_s, r.t_stop_sd_s) {
                (Some(m), Some(sd)) => format!("{m:.3} ± {sd:.3} ({})", r.stops),
                (Some(m), None) => format!("{m:.3} ({})", r.stops),
                _ => "–".into(),
            },
            r.t_comp_mean_us,
            r.t_comp_sd_us,
            r.completed_pct,
            r.passed_pct,
            r.time_overhead_pct,
            opt(r.min_distance_m, 3),
            r.limit_violations
        );
    }
    s
}
