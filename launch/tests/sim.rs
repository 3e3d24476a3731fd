//! `hrc sim` and `hrc eval` as a user runs them, and the lockstep loop's guarantees.

use std::path::{Path, PathBuf};
use std::process::Command;

use launch::harness::sim::{self, SimOptions};
use nodes::stages::controllers::Controller;
use sim_robot::scenario::Scenario;

fn suite_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../sim_robot/scenarios")
}

fn scenario(name: &str) -> (Scenario, PathBuf) {
    let dir = suite_dir();
    (Scenario::load(&dir.join(name)).unwrap(), dir)
}

#[test]
fn same_inputs_and_seed_give_bit_identical_traces() {
    let (sc, dir) = scenario("14_occluded_front.toml");
    let opts = SimOptions {
        trace_every: 1,
        ..SimOptions::default()
    };
    let a = sim::run(&sc, &dir, &opts).unwrap();
    let b = sim::run(&sc, &dir, &opts).unwrap();
    assert_eq!(a.trace, b.trace);
    let mut ma = a.metrics.clone();
    let mut mb = b.metrics.clone();
    // Compute times are measured on the wall clock; everything else must be identical.
    for m in [&mut ma, &mut mb] {
        m.t_comp_us_p50 = 0.0;
        m.t_comp_us_p99 = 0.0;
        m.compute_ns.clear();
    }
    assert_eq!(ma, mb);
    let other = sim::run(
        &sc,
        &dir,
        &SimOptions {
            seed: Some(99),
            ..opts
        },
    )
    .unwrap();
    assert_ne!(a.trace, other.trace, "another seed gives another camera");
}

#[test]
fn every_controller_finishes_the_nominal_task_without_violations() {
    let (sc, dir) = scenario("01_absent.toml");
    for c in Controller::ALL {
        let r = sim::run(
            &sc,
            &dir,
            &SimOptions {
                controller: c,
                ..SimOptions::default()
            },
        )
        .unwrap();
        assert!(r.metrics.completed && r.passed, "{}", c.name());
        assert_eq!(r.metrics.limit_violations, 0);
        assert!(
            (r.metrics.task_time_s - r.metrics.nominal_task_time_s).abs() < 0.1,
            "{}: {}",
            c.name(),
            r.metrics.task_time_s
        );
        assert!(
            r.metrics.delta_l < 0.01,
            "{}: the robot follows the nominal path ({})",
            c.name(),
            r.metrics.delta_l
        );
    }
}

#[test]
fn a_hand_resting_on_the_path_slows_the_robot_and_it_resumes() {
    let (sc, dir) = scenario("06_rest_on_path.toml");
    let r = sim::run(
        &sc,
        &dir,
        &SimOptions {
            xi: Some(0.0),
            trace_every: 1,
            ..SimOptions::default()
        },
    )
    .unwrap();
    let m = &r.metrics;
    assert!(m.completed && m.limit_violations == 0);
    assert!(m.min_distance_m.unwrap() >= 0.10, "{m:?}");
    assert!(m.t_stop_s.is_some(), "the robot stopped for the hand");
    assert!(r.trace.iter().any(|t| t.alpha == 0.0));
    assert!(m.task_time_s > m.nominal_task_time_s + 1.0, "it waited");
}

fn hrc() -> Command {
    Command::new(env!("CARGO_BIN_EXE_hrc"))
}

#[test]
fn json_output_has_exactly_the_documented_keys() {
    let o = hrc().args(["sim", "--json"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let mut keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
    keys.sort();
    let mut want = vec![
        "rho",
        "encounters",
        "robot_caused",
        "delta_l",
        "t_stop_s",
        "t_comp_us_p50",
        "t_comp_us_p99",
        "min_distance_m",
        "completed",
        "task_time_s",
        "nominal_task_time_s",
        "limit_violations",
        "engagement_distance_m",
        "safety_distance_m",
    ];
    want.sort();
    assert_eq!(keys, want);
    assert_eq!(v["completed"], true);
}

#[test]
fn out_writes_the_trace_and_three_plots() {
    let dir = std::env::temp_dir().join(format!("hrc-sim-out-{}", std::process::id()));
    let st = hrc()
        .args(["sim", "--xi", "0.5", "--out"])
        .arg(&dir)
        .status()
        .unwrap();
    assert!(st.success());
    let csv = std::fs::read_to_string(dir.join("trace.csv")).unwrap();
    assert!(csv.starts_with("t,ee_x,ee_y,ee_z") && csv.lines().count() > 1000);
    for f in ["path_xy.svg", "positions.svg", "alpha.svg"] {
        let svg = std::fs::read_to_string(dir.join(f)).unwrap();
        assert!(svg.starts_with("<svg") && svg.contains("<path"), "{f}");
    }
}

#[test]
fn a_malformed_scenario_is_refused_naming_the_field() {
    let dir = std::env::temp_dir().join(format!("hrc-sim-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let good = std::fs::read_to_string(suite_dir().join("06_rest_on_path.toml")).unwrap();
    for (i, (text, field)) in [
        (
            good.replace("pass_time_s = 5.0", "pass_time_s = -5.0"),
            "task.pass_time_s",
        ),
        (
            good.replace("hold_s = 5.0", "hold_s = 5.0\nwobble = 1"),
            "wobble",
        ),
        (good.replace("at_s = 0.35", "at_s = 2.0"), "hand.at_s"),
        (format!("{good}\n[camera]\nfps = -30\n"), "camera.fps"),
    ]
    .into_iter()
    .enumerate()
    {
        let f = dir.join(format!("bad{i}.toml"));
        std::fs::write(&f, text).unwrap();
        let o = hrc().args(["sim", "--scenario"]).arg(&f).output().unwrap();
        assert!(!o.status.success(), "case {i}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains(field),
            "case {i}: `{err}` does not name {field}"
        );
    }
}

#[test]
fn eval_prints_a_row_per_controller_and_xi() {
    let o = hrc()
        .args(["eval", "--suite"])
        .arg(suite_dir())
        .args([
            "--xi",
            "0,1",
            "--controller",
            "bspline-hmm,servo-scale",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let rows = v.as_array().unwrap();
    assert_eq!(rows.len(), 3);
    let n = Scenario::load_suite(&suite_dir()).unwrap().len();
    assert!(
        rows.iter()
            .all(|r| r["runs"] == n && r["limit_violations"] == 0),
        "{rows:?}"
    );
}
