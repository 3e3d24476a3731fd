//! `hrc params` and `hrc tune` as a user runs them; grid files; the Pareto front.

use std::path::{Path, PathBuf};
use std::process::Command;

use launch::harness::tune::{self, Evaluated};
use sim_robot::scenario::Scenario;

fn hrc() -> Command {
    Command::new(env!("CARGO_BIN_EXE_hrc"))
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("hrc-tune-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

#[test]
fn grid_and_random_points() {
    let pts = tune::load_points(
        "[grid]\nxi = [0.0, 0.5]\n\"physical.stop_m\" = [0.02, 0.04, 0.06]\n",
        "g",
    )
    .unwrap();
    assert_eq!(pts.len(), 6);
    let r = "[random]\nsamples = 5\nseed = 3\n[random.ranges]\n\"physical.half_speed_m\" = [0.2, 0.4]\n";
    let a = tune::load_points(r, "g").unwrap();
    assert_eq!(a, tune::load_points(r, "g").unwrap(), "seeded");
    assert_eq!(a.len(), 5);
    assert!(a.iter().all(|p| (0.2..0.4).contains(&p[0].1)));
}

#[test]
fn bad_grid_files_name_the_field() {
    for (text, field) in [
        ("[grid]\nxii = [0.5]\n", "grid.xii"),
        ("[grid]\nxi = []\n", "grid.xi"),
        ("[grid]\nxi = [1.5]\n", "xi"),
        ("[grid]\n\"physical.stop_m\" = [0.5]\n", "physical.stop_m"),
        ("[grid]\nlookahead_states = [1.5]\n", "lookahead_states"),
        (
            "[random]\nsamples = 0\n[random.ranges]\nxi = [0, 1]\n",
            "random.samples",
        ),
        (
            "[random]\nsamples = 3\n[random.ranges]\nxi = [1, 0]\n",
            "random.ranges.xi",
        ),
        ("[grdi]\nxi = [0.5]\n", "grdi"),
        ("", "neither"),
    ] {
        let e = tune::load_points(text, "g").expect_err(field);
        let msg = format!("{e:#}");
        assert!(msg.contains(field), "`{msg}` does not name {field}");
    }
    // And through the command line: non-zero exit, the field on stderr.
    let g = tmp("bad.toml");
    std::fs::write(&g, "[grid]\nslope = [-1.0]\n").unwrap();
    let o = hrc().args(["tune", "--grid"]).arg(&g).output().unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("slope") && err.contains("must be > 0"),
        "{err}"
    );
}

fn ev(rho: f64, overhead: f64) -> Evaluated {
    let json = format!(
        r#"{{"point":{{}},"row":{{"controller":"bspline-hmm","xi":null,"ssm":false,"runs":1,"encounters":1,"robot_caused":0,"robot_caused_pct":0,"rho_pct":{rho},"delta_l_mean":0,"delta_l_sd":0,"t_stop_mean_s":null,"t_stop_sd_s":null,"stops":0,"t_comp_mean_us":0,"t_comp_sd_us":0,"completed_pct":100,"passed_pct":100,"time_overhead_pct":{overhead},"min_distance_m":null,"limit_violations":0,"speedup":1,"simulated_s":1}},"pareto":false}}"#
    );
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    // Build through the public fields.
    let row: launch::harness::eval::Row = serde_json::from_value(v["row"].clone()).unwrap();
    Evaluated {
        point: Default::default(),
        row,
        pareto: false,
    }
}

#[test]
fn pareto_front_is_the_non_dominated_points() {
    let mut pts = vec![
        ev(90.0, 30.0),
        ev(85.0, 20.0),
        ev(80.0, 25.0),
        ev(95.0, 40.0),
        ev(85.0, 20.0),
    ];
    tune::mark_pareto(&mut pts);
    let front: Vec<bool> = pts.iter().map(|e| e.pareto).collect();
    assert_eq!(front, vec![true, true, false, true, true]);
}

#[test]
fn params_prints_the_implied_distances() {
    let o = hrc().args(["params", "--json"]).output().unwrap();
    assert!(o.status.success());
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(
        (v["implied"]["half_speed_across_m"].as_f64().unwrap() - 0.14).abs() < 5e-4,
        "{v:#}"
    );
    assert!(v["resolved"]["gamma"].is_number(), "{v:#}");
    let o = hrc().arg("params").output().unwrap();
    assert!(o.status.success());
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("half speed: 0.140 m beside the path"), "{out}");
    assert!(out.contains("full stop:  0.030 m beside the path"), "{out}");
    assert!(out.contains("interior 0.120 /"), "{out}");
    // A scenario file: its [planner] table.
    let sc =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../sim_robot/scenarios/06_rest_on_path.toml");
    let o = hrc()
        .args(["params", "--config"])
        .arg(&sc)
        .output()
        .unwrap();
    assert!(o.status.success());
    let f = tmp("phys.toml");
    std::fs::write(&f, "[planner.physical]\nhalf_speed_m = 0.4\nstop_m = 0.2\ndeflection_m = 0.05\ndeflection_at_m = 0.2\nreturn_time_s = 0.9\n").unwrap();
    let o = hrc().args(["params", "--config"]).arg(&f).output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("half speed: 0.400 m")
            && out.contains("full stop:  0.200 m")
            && out.contains("/ 0.050 /"),
        "{out}"
    );
    std::fs::write(&f, "[planner.physical]\nstop_m = 0.5\n").unwrap();
    let o = hrc().args(["params", "--config"]).arg(&f).output().unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("physical.stop_m"));
}

#[test]
fn tune_writes_a_table_points_and_a_plot() {
    let g = tmp("grid.toml");
    std::fs::write(&g, "[grid]\nxi = [0.0, 1.0]\n").unwrap();
    let out = tmp("out");
    let suite = Path::new(env!("CARGO_MANIFEST_DIR")).join("../sim_robot/scenarios");
    let o = hrc()
        .args(["tune", "--suite"])
        .arg(&suite)
        .args(["--split", "odd", "--grid"])
        .arg(&g)
        .arg("--out")
        .arg(&out)
        .arg("--json")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // --json: the points and their figures on stdout.
    let printed: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(printed.as_array().unwrap().len(), 2);
    let written: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("points.json")).unwrap()).unwrap();
    assert_eq!(
        printed, written,
        "stdout holds the points written to points.json"
    );
    // Off a terminal the progress is log lines, not a bar redrawn with carriage returns.
    assert!(
        !o.stderr.contains(&b'\r'),
        "a progress bar in a redirected log"
    );
    let odd = Scenario::load_suite(&suite).unwrap().len().div_ceil(2);
    assert!(
        String::from_utf8_lossy(&o.stderr).contains(&format!("{0}/{0} runs", 2 * odd)),
        "progress bar: 2 points × {odd} scenarios × 1 seed"
    );
    let points: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("points.json")).unwrap()).unwrap();
    let rows = points.as_array().unwrap();
    assert_eq!(rows.len(), 2);
    // xi = 1 never slows (eq. 10b: alpha = 1); xi = 0 slows for the hands.
    let overhead = |i: usize| rows[i]["row"]["time_overhead_pct"].as_f64().unwrap();
    assert!(overhead(1) < 1.0, "xi = 1: {}", overhead(1));
    assert!(overhead(0) > 5.0, "xi = 0: {}", overhead(0));
    assert!(
        std::fs::read_to_string(out.join("pareto.svg"))
            .unwrap()
            .contains("<circle")
    );
    assert!(
        std::fs::read_to_string(out.join("table.md"))
            .unwrap()
            .contains("| xi |")
    );
}
