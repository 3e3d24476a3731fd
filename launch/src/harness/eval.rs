//! `hrc eval`: every scenario of a folder × controllers × xi values × seeds, on both cores, and
//! a table per controller and xi aggregated over encounters like the paper: rho as a
//! percentage of all encounters, means ± standard deviations over runs (ΔL, T_comp) or events
//! (T_stop), plus completion, passes and time overhead.

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use anyhow::{Context, Result};
use serde::Serialize;
use sim_robot::scenario::Scenario;

use super::sim::{self, SimOptions};
use nodes::stages::controllers::Controller;

/// One configuration to evaluate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Config {
    /// Controller.
    pub controller: Controller,
    /// xi (bspline-hmm only).
    pub xi: Option<f64>,
    /// ISO/TS 15066 monitor on.
    pub ssm: bool,
    /// The bridge's safety shield, in this mode.
    pub shield: Option<robot_bridge::ShieldMode>,
}

/// The configurations of a run, for each shield setting: `bspline-hmm` once per xi (each
/// checked by the planner's own rule), every other controller once.
pub fn expand(
    controllers: &[Controller],
    xis: &[f64],
    ssm: bool,
    shields: &[Option<robot_bridge::ShieldMode>],
) -> Result<Vec<Config>> {
    for &x in xis {
        planner::xi::check(x).context("--xi")?;
    }
    let mut configs = Vec::new();
    for &shield in shields {
        for &controller in controllers {
            if controller == Controller::BsplineHmm {
                configs.extend(xis.iter().map(|&x| Config {
                    controller,
                    xi: Some(x),
                    ssm,
                    shield,
                }));
            } else {
                configs.push(Config {
                    controller,
                    xi: None,
                    ssm,
                    shield,
                });
            }
        }
    }
    Ok(configs)
}

/// The shield mode's name, `off` without one.
pub fn shield_name(s: Option<robot_bridge::ShieldMode>) -> &'static str {
    match s {
        None => "off",
        Some(robot_bridge::ShieldMode::Ssm) => "ssm",
        Some(robot_bridge::ShieldMode::Pfl) => "pfl",
    }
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
    /// The shield: `off`, `ssm` or `pfl`.
    #[serde(default = "shield_off")]
    pub shield: String,
    /// Shield interventions per minute of simulated time (shield on).
    #[serde(default)]
    pub shield_interventions_per_min: Option<f64>,
    /// Share of the time on the shield's verified brake (%, shield on).
    #[serde(default)]
    pub shield_braking_pct: Option<f64>,
    /// What the guarantee assumed and did not get, all runs: estimates faster than the bound,
    /// stale-stream cycles, people forgotten after being lost.
    #[serde(default)]
    pub shield_assumptions: Option<[u64; 3]>,
    /// Share of the time a part of the true person lay outside the estimate's reach (%).
    #[serde(default)]
    pub shield_outside_pct: Option<f64>,
    /// The hand marker's tracking over all runs: the share of its time in the cell with a
    /// valid track (%), the worst run's 95th-percentile position error (m), the longest gap
    /// without a valid track (s) (`sim_robot::tracking`).
    #[serde(default)]
    pub hand_coverage_pct: Option<f64>,
    #[serde(default)]
    pub hand_error_p95_m: Option<f64>,
    /// The worst run's 95th-percentile error at the frame (m): the filter after its newest
    /// frame against the truth at its capture time, without the latency compensation.
    #[serde(default)]
    pub hand_frame_error_p95_m: Option<f64>,
    #[serde(default)]
    pub hand_longest_gap_s: Option<f64>,
    /// Runs.
    pub runs: usize,
    /// Encounters, all runs (whole arm: the headline).
    pub encounters: u32,
    /// Robot-caused encounters, all runs.
    pub robot_caused: u32,
    /// Encounters with a contact above the part's energy limit, all runs (what PFL must keep
    /// at 0).
    #[serde(default)]
    pub over_energy_limit: u32,
    /// The largest energy the robot brought into a contact, all runs (J).
    #[serde(default)]
    pub max_energy_j: Option<f64>,
    /// Robot-caused encounters over all encounters (%).
    pub robot_caused_pct: Option<f64>,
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
    /// Smallest gap between the hand and the arm over all runs (m).
    pub min_distance_m: Option<f64>,
    /// The paper's hand-to-flange figures beside the whole arm's.
    #[serde(default)]
    pub flange: FlangeRow,
    /// Limit violations, all runs.
    pub limit_violations: u64,
    /// Real-time factor per core: simulated seconds over the wall seconds of the runs.
    pub speedup: f64,
    /// Simulated seconds, all runs.
    pub simulated_s: f64,
}

/// The hand-to-flange figures of a [`Row`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct FlangeRow {
    /// Encounters, all runs.
    pub encounters: u32,
    /// rho over all encounters (%).
    pub rho_pct: Option<f64>,
    /// Robot-caused encounters.
    pub robot_caused: u32,
    /// Smallest hand-to-flange distance (m).
    pub min_distance_m: Option<f64>,
}

fn shield_off() -> String {
    "off".into()
}

fn mean_sd(v: &[f64]) -> (f64, f64) {
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let m = v.iter().sum::<f64>() / v.len() as f64;
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len().max(2) - 1) as f64;
    (m, var.sqrt())
}

/// One simulation of a job list: scenario `scenario` of the suite under `cfg` with seed offset
/// `seed`.
#[derive(Debug, Clone, Copy)]
pub struct Job {
    /// Index of the scenario in the suite.
    pub scenario: usize,
    /// Seed offset (the scenario's seed plus 1000 × this).
    pub seed: u64,
    /// Configuration.
    pub cfg: Config,
}

/// Run `jobs` over `suites[k]` (the suite of job group `k`) on `threads` threads, taking the
/// next job whenever a thread is free so both cores stay busy to the end. `done` is called
/// after every job with the number finished. Results come back in job order.
pub fn run_jobs(
    suites: &[&[(PathBuf, Scenario)]],
    jobs: &[(usize, Job)],
    threads: usize,
    done: &(dyn Fn(usize) + Sync),
) -> Result<Vec<sim::SimRun>> {
    let next = AtomicUsize::new(0);
    let finished = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Result<sim::SimRun>>>> =
        Mutex::new((0..jobs.len()).map(|_| None).collect());
    std::thread::scope(|scope| {
        for _ in 0..threads.max(1) {
            scope.spawn(|| {
                loop {
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    let Some(&(g, job)) = jobs.get(k) else { break };
                    let (path, sc) = &suites[g][job.scenario];
                    let opts = SimOptions {
                        controller: job.cfg.controller,
                        xi: job.cfg.xi,
                        seed: Some(sc.seed.wrapping_add(1000 * job.seed)),
                        ssm: job.cfg.ssm,
                        shield: job.cfg.shield,
                        trace_every: 0,
                        ..SimOptions::default()
                    };
                    let r = sim::run(sc, path.parent().unwrap_or(Path::new(".")), &opts)
                        .with_context(|| path.display().to_string());
                    results.lock().expect("lock")[k] = Some(r);
                    done(finished.fetch_add(1, Ordering::Relaxed) + 1);
                }
            });
        }
    });
    results
        .into_inner()
        .expect("lock")
        .into_iter()
        .map(|r| r.expect("every job ran"))
        .collect()
}

/// Jobs for one configuration: every scenario of a suite of `n` × `seeds` seeds.
pub fn jobs(n: usize, cfg: Config, seeds: u64) -> Vec<Job> {
    (0..n)
        .flat_map(|scenario| {
            (0..seeds).map(move |seed| Job {
                scenario,
                seed,
                cfg,
            })
        })
        .collect()
}

/// Run a configuration over the suite with `seeds` seeds each, on `threads` threads.
pub fn evaluate(
    suite: &[(PathBuf, Scenario)],
    cfg: Config,
    seeds: u64,
    threads: usize,
) -> Result<Row> {
    Ok(aggregate(cfg, &evaluate_runs(suite, cfg, seeds, threads)?))
}

/// The runs of [`evaluate`], scenario by scenario (`seeds` consecutive runs each).
pub fn evaluate_runs(
    suite: &[(PathBuf, Scenario)],
    cfg: Config,
    seeds: u64,
    threads: usize,
) -> Result<Vec<sim::SimRun>> {
    let jobs: Vec<(usize, Job)> = jobs(suite.len(), cfg, seeds)
        .into_iter()
        .map(|j| (0, j))
        .collect();
    let progress = super::progress::Progress::new("runs", jobs.len());
    let runs = run_jobs(&[suite], &jobs, threads, &|n| progress.done(n));
    progress.finish();
    runs
}

/// One configuration on one scenario, over its seeds.
#[derive(Debug, Clone, Serialize)]
pub struct ScenarioRow {
    /// Scenario name.
    pub scenario: String,
    /// The aggregate over the scenario's seeds.
    pub row: Row,
}

/// Per-scenario aggregates of [`evaluate_runs`]' output.
pub fn per_scenario(
    suite: &[(PathBuf, Scenario)],
    cfg: Config,
    seeds: u64,
    runs: &[sim::SimRun],
) -> Vec<ScenarioRow> {
    suite
        .iter()
        .zip(runs.chunks(seeds.max(1) as usize))
        .map(|((_, sc), r)| ScenarioRow {
            scenario: sc.name.clone(),
            row: aggregate(cfg, r),
        })
        .collect()
}

/// A Markdown table of per-scenario rows: safety and productivity side by side.
pub fn scenario_table(rows: &[ScenarioRow]) -> String {
    let mut s = String::from(
        "| scenario | controller | xi | shield | encounters | rho (%) | robot-caused | over energy limit | min gap (m) | flange: enc. | rho (%) | robot-caused | min dist (m) | time overhead (%) | passed (%) |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let opt = |v: Option<f64>, p: usize| v.map_or("–".to_string(), |x| format!("{x:.p$}"));
        s += &format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {:.1} | {:.0} |\n",
            r.scenario,
            r.row.controller,
            opt(r.row.xi, 2),
            r.row.shield,
            r.row.encounters,
            opt(r.row.rho_pct, 1),
            r.row.robot_caused,
            r.row.over_energy_limit,
            opt(r.row.min_distance_m, 3),
            r.row.flange.encounters,
            opt(r.row.flange.rho_pct, 1),
            r.row.flange.robot_caused,
            opt(r.row.flange.min_distance_m, 3),
            r.row.time_overhead_pct,
            r.row.passed_pct,
        );
    }
    s
}

/// Aggregate the runs of one configuration. `speedup` is the real-time factor per core:
/// simulated seconds over the wall seconds the runs took, each on its own core.
pub fn aggregate(cfg: Config, runs: &[sim::SimRun]) -> Row {
    let simulated: f64 = runs.iter().map(|r| r.simulated_s).sum();
    let encounters: u32 = runs.iter().map(|r| r.metrics.encounters).sum();
    let safe: u32 = runs.iter().map(|r| r.metrics.safe_encounters).sum();
    let robot_caused: u32 = runs.iter().map(|r| r.metrics.robot_caused).sum();
    let f_enc: u32 = runs.iter().map(|r| r.metrics.flange.encounters).sum();
    let f_safe: u32 = runs.iter().map(|r| r.metrics.flange.safe_encounters).sum();
    let flange = FlangeRow {
        encounters: f_enc,
        rho_pct: (f_enc > 0).then(|| 100.0 * f_safe as f64 / f_enc as f64),
        robot_caused: runs.iter().map(|r| r.metrics.flange.robot_caused).sum(),
        min_distance_m: runs
            .iter()
            .filter_map(|r| r.metrics.flange.min_distance_m)
            .reduce(f64::min),
    };
    let dl: Vec<f64> = runs.iter().map(|r| r.metrics.delta_l).collect();
    let stops: Vec<f64> = runs
        .iter()
        .flat_map(|r| r.metrics.stop_times.iter().copied())
        .collect();
    let mut comp = crate::harness::metrics::ComputeStats::default();
    for r in runs {
        comp.add(&r.metrics.compute);
    }
    let (dlm, dls) = mean_sd(&dl);
    let (tsm, tss) = mean_sd(&stops);
    let (tcm, tcs) = comp.mean_sd_us();
    let n = runs.len().max(1) as f64;
    let done: Vec<&sim::SimRun> = runs.iter().filter(|r| r.metrics.completed).collect();
    let overhead = done
        .iter()
        .map(|r| (r.metrics.task_time_s / r.metrics.nominal_task_time_s - 1.0) * 100.0)
        .sum::<f64>()
        / done.len().max(1) as f64;
    let shield: Vec<_> = runs
        .iter()
        .filter_map(|r| r.metrics.shield.as_ref())
        .collect();
    let on = cfg.shield.is_some() && !shield.is_empty();
    let hands: Vec<_> = runs
        .iter()
        .filter_map(|r| r.metrics.tracking.as_ref()?.hand.as_ref())
        .filter(|h| h.in_cell_s > 0.0)
        .collect();
    let in_cell: f64 = hands.iter().map(|h| h.in_cell_s).sum();
    Row {
        hand_coverage_pct: (in_cell > 0.0).then(|| {
            hands
                .iter()
                .map(|h| h.in_cell_s * h.coverage_pct.unwrap_or(0.0))
                .sum::<f64>()
                / in_cell
        }),
        hand_error_p95_m: hands.iter().filter_map(|h| h.error_p95_m).reduce(f64::max),
        hand_frame_error_p95_m: hands
            .iter()
            .filter_map(|h| h.frame_error_p95_m)
            .reduce(f64::max),
        hand_longest_gap_s: hands.iter().map(|h| h.longest_gap_s).reduce(f64::max),
        controller: cfg.controller.name().into(),
        xi: cfg.xi,
        ssm: cfg.ssm,
        shield: shield_name(cfg.shield).into(),
        shield_interventions_per_min: on.then(|| {
            shield.iter().map(|s| s.interventions).sum::<u64>() as f64 / (simulated / 60.0)
        }),
        shield_braking_pct: on
            .then(|| 100.0 * shield.iter().map(|s| s.braking_s).sum::<f64>() / simulated),
        shield_outside_pct: on.then(|| {
            100.0
                * shield
                    .iter()
                    .filter_map(|s| s.outside_estimate_s)
                    .sum::<f64>()
                / simulated
        }),
        shield_assumptions: on.then(|| {
            [
                shield.iter().filter_map(|s| s.over_speed).sum(),
                shield.iter().filter_map(|s| s.stale_cycles).sum(),
                shield.iter().filter_map(|s| s.forgotten).sum(),
            ]
        }),
        runs: runs.len(),
        encounters,
        robot_caused,
        over_energy_limit: runs
            .iter()
            .map(|r| r.metrics.contact.over_energy_limit)
            .sum(),
        max_energy_j: runs
            .iter()
            .filter_map(|r| r.metrics.contact.max_energy_j)
            .reduce(f64::max),
        robot_caused_pct: (encounters > 0).then(|| 100.0 * robot_caused as f64 / encounters as f64),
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
        flange,
        limit_violations: runs.iter().map(|r| r.metrics.limit_violations).sum(),
        speedup: simulated / runs.iter().map(|r| r.wall_s).sum::<f64>(),
        simulated_s: simulated,
    }
}

/// A Markdown table of rows. When an `ssm-stop` row is among them, every row's time overhead
/// is also given relative to that row's (same monitor setting, no shield): the stop-only baseline is what
/// a controller has to beat on productivity.
pub fn table(rows: &[Row]) -> String {
    let ssm_overhead = |ssm: bool| {
        rows.iter()
            .find(|r| r.controller == "ssm-stop" && r.ssm == ssm && r.shield == "off")
            .map(|r| r.time_overhead_pct)
    };
    let relative = rows.iter().any(|r| r.controller == "ssm-stop");
    let mut s = String::from(
        "| controller | xi | SSM | shield | interventions / min | braking (%) | runs | encounters | rho (%) | robot-caused | over energy limit | ΔL | T_stop (s) | T_comp (µs) | completed (%) | passed (%) | time overhead (%) |",
    );
    if relative {
        s += " overhead / ssm-stop's |";
    }
    s += " min gap (m) | flange: rho (%) | robot-caused | min dist (m) | limit viol. | hand tracked (%) | hand error p95 (cm) | at the frame (cm) | longest gap (s) |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|";
    if relative {
        s += "---|";
    }
    s += "---|---|---|---|---|---|---|---|---|\n";
    for r in rows {
        let opt = |v: Option<f64>, p: usize| v.map_or("–".to_string(), |x| format!("{x:.p$}"));
        s += &format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} ({}) | {} | {:.3} ± {:.3} | {} | {:.2} ± {:.2} | {:.0} | {:.0} | {:.1} |",
            r.controller,
            opt(r.xi, 2),
            if r.ssm { "on" } else { "off" },
            r.shield,
            opt(r.shield_interventions_per_min, 1),
            opt(r.shield_braking_pct, 1),
            r.runs,
            r.encounters,
            opt(r.rho_pct, 2),
            r.robot_caused,
            r.robot_caused_pct
                .map_or("–".into(), |p| format!("{p:.1} %")),
            r.over_energy_limit,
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
        );
        if relative {
            s += &match ssm_overhead(r.ssm) {
                Some(o) if o > 0.0 => format!(" {:.2}× |", r.time_overhead_pct / o),
                _ => " – |".into(),
            };
        }
        s += &format!(
            " {} | {} ({}) | {} | {} | {} | {} | {} | {} | {} |\n",
            opt(r.min_distance_m, 3),
            opt(r.flange.rho_pct, 2),
            r.flange.encounters,
            r.flange.robot_caused,
            opt(r.flange.min_distance_m, 3),
            r.limit_violations,
            opt(r.hand_coverage_pct, 1),
            opt(r.hand_error_p95_m.map(|e| e * 100.0), 2),
            opt(r.hand_frame_error_p95_m.map(|e| e * 100.0), 2),
            opt(r.hand_longest_gap_s, 2),
        );
    }
    s
}
