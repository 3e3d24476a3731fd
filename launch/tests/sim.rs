//! `hrc sim` and `hrc eval` as a user runs them, and the lockstep loop's guarantees.

use std::path::{Path, PathBuf};
use std::process::Command;

use launch::harness::sim::{self, SimOptions};
use nodes::stages::controllers::Controller;
use sim_robot::scenario::Scenario;

use crate::common;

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
        m.compute = Default::default();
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
    assert!(m.flange.min_distance_m.unwrap() >= 0.10, "{:?}", m.flange);
    assert!(
        m.hand.min_distance_m.unwrap() >= 0.0,
        "whole arm: {:?}",
        m.hand.min_distance_m
    );
    assert_eq!(m.robot_caused, 0, "never into the body: {m:?}");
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
        "contacts",
        "contact",
        "hand",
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
        "shield",
        "tracking",
        "engagement_distance_m",
        "safety_distance_m",
        "flange",
        "passed",
    ];
    want.sort();
    assert_eq!(keys, want);
    assert_eq!(v["completed"], true);
    assert_eq!(v["passed"], true);
    // A log redirected to a file carries no colour codes.
    assert!(
        !o.stderr.contains(&0x1b),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // The headline is the whole arm's (a gap, safety distance 0); the flange's beside it.
    assert_eq!(v["safety_distance_m"], 0.0);
    let mut flange: Vec<&str> = v["flange"]
        .as_object()
        .unwrap()
        .keys()
        .map(String::as_str)
        .collect();
    flange.sort();
    assert_eq!(
        flange,
        [
            "encounters",
            "engagement_distance_m",
            "min_distance_m",
            "rho",
            "robot_caused",
            "safety_distance_m"
        ]
    );
    assert_eq!(v["flange"]["safety_distance_m"], 0.10);
}

#[test]
fn out_writes_the_trace_and_the_plots() {
    let dir = std::env::temp_dir().join(format!("hrc-sim-out-{}", std::process::id()));
    let st = hrc()
        .args(["sim", "--xi", "0.5", "--out"])
        .arg(&dir)
        .status()
        .unwrap();
    assert!(st.success());
    let csv = std::fs::read_to_string(dir.join("trace.csv")).unwrap();
    assert!(csv.starts_with("t,ee_x,ee_y,ee_z") && csv.lines().count() > 1000);
    for f in [
        "path_xy.svg",
        "positions.svg",
        "alpha.svg",
        "hmm_state.svg",
        "distance.svg",
        "figure9.svg",
    ] {
        let svg = std::fs::read_to_string(dir.join(f)).unwrap();
        assert!(svg.starts_with("<svg") && svg.contains("<polyline"), "{f}");
    }
}

#[test]
fn a_malformed_scenario_is_refused_naming_the_field() {
    let dir = std::env::temp_dir().join(format!("hrc-sim-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let good = std::fs::read_to_string(suite_dir().join("06_rest_on_path.toml")).unwrap();
    std::fs::write(
        dir.join("far.csv"),
        "t,x,y,z\n0.0,0.4,0.0,0.3\n0.1,1e300,0.0,0.3\n0.2,0.4,0.0,0.3\n",
    )
    .unwrap();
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
        (
            format!("{good}\n[sim_camera]\nfps = -30\n"),
            "sim_camera.fps",
        ),
        // A camera that would spin the run for minutes.
        (
            format!("{good}\n[sim_camera]\nfps = 1e9\n"),
            "sim_camera.fps",
        ),
        // A path with no length.
        (
            good.replace("[0.50, -0.25, 0.30]", "[0.40, -0.30, 0.30]")
                .replace("[0.55, -0.12, 0.30]", "[0.40, -0.30, 0.30]")
                .replace("[0.55, 0.00, 0.30]", "[0.40, -0.30, 0.30]")
                .replace("[0.55, 0.12, 0.30]", "[0.40, -0.30, 0.30]"),
            "task.control_points[1]",
        ),
        // Out of the robot's reach.
        (
            good.replace("[0.55, 0.00, 0.30]", "[1e9, 0.00, 0.30]"),
            "task.control_points[3]",
        ),
        (
            good.replace("amplitude_m = 0.008", "amplitude_m = -0.01"),
            "hand_tremor.amplitude_m",
        ),
        (
            good.replace(
                "motion = \"rest-on-path\"\nat_s = 0.35\narrive_s = 1.5\nhold_s = 5.0",
                "motion = \"absent\"\nspeed_mps = 1.0",
            ),
            "speed_mps",
        ),
        (
            good.replace("[hand_tremor]", "[planner]\ngamma = -5.0\n\n[hand_tremor]"),
            "gamma",
        ),
        (
            good.replace(
                "motion = \"rest-on-path\"\nat_s = 0.35\narrive_s = 1.5\nhold_s = 5.0",
                "motion = \"replay\"\nfile = \"far.csv\"",
            ),
            "far.csv:3",
        ),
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
    // Its progress, off a terminal: log lines (each configuration's last one says all its runs
    // are done), no bar of carriage returns.
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.matches(&format!("{n}/{n} runs")).count(), 3, "{err}");
    assert!(!o.stderr.contains(&b'\r'));
}

/// Distance from `p` to the sampled nominal path (m).
fn off_path(run: &sim::SimRun, p: &nalgebra::Vector3<f64>) -> f64 {
    run.nominal_path
        .iter()
        .map(|q| (q - p).norm())
        .fold(f64::INFINITY, f64::min)
}

fn run_with(name: &str, sets: &[(&str, f64)]) -> sim::SimRun {
    run_model(name, sets, true)
}

/// [`run_with`] with the body inferred around the hand (`body`) or the hand alone and no tool,
/// as before the body model (the behaviour of the hand-only rules; the body is judged either
/// way).
/// The camera of the hand-only model's days: 1.5 m in front of the robot, 0.9 m up, looking
/// back at the workspace over the operator's shoulder.
const HAND_ONLY_CAMERA: perception::Extrinsics = perception::Extrinsics {
    translation_m: [1.5, 0.0, 0.9],
    rpy_rad: [-2.073_639_537_9, 0.0, std::f64::consts::FRAC_PI_2],
};

/// The world and rules of the hand-only tests, as before the body model: the camera where it
/// stood (behind the operator, looking at the robot), no marker hidden by the robot's or the
/// person's capsules, no restart wait after a halt: the hand-only rules' own behaviour.
fn as_before_the_body_model(sc: &mut Scenario) {
    sc.cell.planner.avoidance.restart_s = 0.0;
    sc.sim_camera.line_of_sight = false;
    sc.sim_camera.extrinsics = HAND_ONLY_CAMERA;
    sc.cell.perception.extrinsics = HAND_ONLY_CAMERA;
}

fn run_model(name: &str, sets: &[(&str, f64)], body: bool) -> sim::SimRun {
    let (mut sc, dir) = scenario(name);
    sc.cell.operator.infer_body = body;
    if !body {
        // As before the body model: no tool either.
        sc.cell.robot.tool = nodes::cell::ToolKind::None;
        as_before_the_body_model(&mut sc);
    }
    let sets: Vec<(String, f64)> = sets.iter().map(|(k, v)| (k.to_string(), *v)).collect();
    launch::harness::tune::apply(&mut sc.cell.planner, &sets).unwrap();
    let opts = SimOptions {
        trace_every: 1,
        ..SimOptions::default()
    };
    sim::run(&sc, &dir, &opts).unwrap()
}

fn demo() -> (Scenario, std::path::PathBuf) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    (Scenario::load(&dir.join("demo.toml")).unwrap(), dir)
}

#[test]
fn the_path_bends_round_a_resting_hand_and_the_robot_passes_without_stopping() {
    // The demo of `hrc up`: a hand resting 9 cm in front of the middle of the path. With the
    // body inferred around it the robot never moves into the person; the bending round the
    // hand is the hand-only model's (`[operator] infer_body = false`).
    let (sc, dir) = demo();
    let opts = SimOptions {
        trace_every: 1,
        ..SimOptions::default()
    };
    let run = sim::run(&sc, &dir, &opts).unwrap();
    let body = run.metrics.clone();
    assert!(body.completed && body.limit_violations == 0, "{body:?}");
    assert_eq!(body.robot_caused, 0, "{body:?}");
    // It waits in one piece: alpha does not chatter between stop and go while the person
    // rests there (the stopping rules' restart wait, `avoidance.restart_s`; without it the
    // estimate's jitter restarts and halts the robot a dozen times).
    let crossings = |r: &sim::SimRun| {
        r.trace
            .windows(2)
            .filter(|w| w[1].hand.is_some() && ((w[0].alpha < 0.05) != (w[1].alpha < 0.05)))
            .count()
    };
    assert!(crossings(&run) <= 6, "{} crossings", crossings(&run));
    let mut eager = sc.clone();
    eager.cell.planner.avoidance.restart_s = 0.0;
    let eager = sim::run(&eager, &dir, &opts).unwrap();
    assert!(crossings(&eager) >= 15, "{} crossings", crossings(&eager));
    let mut sc = sc;
    sc.cell.operator.infer_body = false;
    // The hand-only rules' own bending: no marker hidden behind the robot, and no restart
    // wait after a halt (both came with the body model).
    sc.sim_camera.line_of_sight = false;
    sc.cell.planner.avoidance.restart_s = 0.0;
    let r = sim::run(&sc, &dir, &opts).unwrap();
    let m = &r.metrics;
    assert!(m.completed && m.limit_violations == 0, "{m:?}");
    assert!(m.flange.min_distance_m.unwrap() >= 0.14, "{:?}", m.flange);
    assert!(
        m.hand.min_distance_m.unwrap() >= 0.05,
        "clear of the whole arm: {m:?}"
    );
    assert_eq!((m.hand.robot_caused, m.flange.robot_caused), (0, 0));
    let near: Vec<&sim::TraceRow> = r
        .trace
        .iter()
        .filter(|t| t.hand.is_some_and(|h| (h - t.ee).norm() < 0.30))
        .collect();
    assert!(!near.is_empty());
    // Slowed, never halted.
    assert!(near.iter().any(|t| t.alpha < 0.7), "it slowed");
    let longest = longest_run(&r.trace, |t| t.alpha == 0.0 && t.hand.is_some());
    assert!(longest < 100, "stopped for {longest} ms");
    let bend = near.iter().map(|t| off_path(&r, &t.ee)).fold(0.0, f64::max);
    assert!(bend > 0.05, "the path bent around the hand: {bend} m");
    let overhead = m.task_time_s / m.nominal_task_time_s - 1.0;
    assert!(overhead <= 0.25, "overhead {overhead}");
    // Back on the nominal path once the hand has gone.
    let gone = r.trace.iter().rposition(|t| t.hand.is_some()).unwrap();
    assert!(
        r.trace[gone + 3000..]
            .iter()
            .all(|t| off_path(&r, &t.ee) < 0.003)
    );
    // The paper's method alone (no avoidance deviations) creeps while the hand is there, far
    // from it, and loses seconds.
    let mut paper_sc = sc.clone();
    launch::harness::tune::apply(
        &mut paper_sc.cell.planner,
        &[("avoidance.enabled".into(), 0.0)],
    )
    .unwrap();
    let paper = sim::run(&paper_sc, &dir, &opts).unwrap();
    assert!(paper.metrics.flange.min_distance_m.unwrap() > 0.3);
    assert!(
        paper.metrics.task_time_s > m.task_time_s + 2.0,
        "{}",
        paper.metrics.task_time_s
    );
}

#[test]
fn a_hand_resting_above_the_path_is_waited_for_clear_of_the_wrist() {
    // Figure 7A's hand, 8 cm above the middle of the path: bending under it (as the flange
    // alone would) sweeps the wrist, 0.107 m above the flange, through it.
    let r = run_model("02_hand_above_ee.toml", &[], false);
    let m = &r.metrics;
    // (The hand alone: the body behind it is not seen, and may be struck; judged on the hand.)
    assert!(m.completed && m.limit_violations == 0, "{m:?}");
    assert_eq!(m.hand.safe_encounters, m.hand.encounters, "{m:?}");
    assert!(
        m.hand.min_distance_m.unwrap() >= 0.02,
        "whole arm {:?}",
        m.hand.min_distance_m
    );
    assert_eq!(m.hand.robot_caused, 0);
    // The planner seeing the flange alone bends under the hand and leaves the wrist to the
    // bridge's 1 kHz guard, which only just keeps it off.
    let flange_only = run_model(
        "02_hand_above_ee.toml",
        &[("avoidance.arm", 0.0), ("avoidance.arm_guard", 0.0)],
        false,
    );
    let f = &flange_only.metrics;
    assert!(
        f.flange.min_distance_m.unwrap() >= 0.14,
        "the flange alone is content"
    );
    assert!(
        f.hand.min_distance_m.unwrap() + 0.02 < m.hand.min_distance_m.unwrap(),
        "{:?} vs {:?}",
        f.hand.min_distance_m,
        m.hand.min_distance_m
    );
}

#[test]
fn a_hand_on_the_path_ahead_stops_the_robot_which_waits_and_resumes() {
    let r = run_with("03_sudden_front.toml", &[]);
    let m = &r.metrics;
    assert!(m.completed && r.passed && m.limit_violations == 0, "{m:?}");
    assert!(m.flange.min_distance_m.unwrap() >= 0.10, "{:?}", m.flange);
    assert!(
        m.min_distance_m.unwrap() >= 0.0,
        "whole arm {:?}",
        m.min_distance_m
    );
    // Brought to (nearly) a halt in front of the hand, it waits there, then resumes.
    let waiting = r
        .trace
        .iter()
        .filter(|t| t.alpha < 0.1 && t.hand.is_some())
        .count();
    assert!(waiting > 1500, "it waited: {waiting} ms");
    let last = r
        .trace
        .iter()
        .rposition(|t| t.alpha < 0.1 && t.hand.is_some())
        .unwrap();
    assert!(
        r.trace[last..].iter().any(|t| t.alpha == 1.0),
        "and resumed"
    );
    assert!(m.t_stop_s.is_some(), "alpha reached 0");
}

/// Longest run of consecutive rows meeting `f`.
fn longest_run(trace: &[sim::TraceRow], f: impl Fn(&sim::TraceRow) -> bool) -> usize {
    let (mut best, mut cur) = (0, 0);
    for t in trace {
        cur = if f(t) { cur + 1 } else { 0 };
        best = best.max(cur);
    }
    best
}

#[test]
fn a_hand_passing_through_the_robot_moves_it_out_of_the_way_and_back() {
    // A dart (1.9 m/s) onto the robot before it has left the start of the task: evasion (A6,
    // off by default since the body model) on the hand alone.
    let r = run_model(
        "20_dart_still_start.toml",
        &[("avoidance.evade", 1.0)],
        false,
    );
    let m = &r.metrics;
    assert!(m.completed && m.limit_violations == 0, "{m:?}");
    assert_eq!(
        (m.hand.robot_caused, m.flange.robot_caused),
        (0, 0),
        "{m:?}"
    );
    // The largest step aside is across the hand's motion, taken while the robot barely moves
    // along its path.
    let i = (1..r.trace.len())
        .max_by(|&a, &b| {
            r.trace[a]
                .offset
                .norm()
                .total_cmp(&r.trace[b].offset.norm())
        })
        .unwrap();
    let t = &r.trace[i];
    assert!(t.offset.norm() > 0.03, "{:?}", t.offset);
    let (h0, h1) = (r.trace[i - 20].hand.unwrap(), t.hand.unwrap());
    let v = (h1 - h0) / (t.t - r.trace[i - 20].t);
    assert!(v.norm() > 0.3, "the hand moves: {v:?}");
    let along = t.offset.normalize().dot(&v.normalize()).abs();
    assert!(along < 0.5, "across the hand's motion: cos {along}");
    assert!(r.trace.last().unwrap().offset.norm() < 1e-6, "and back");
    // Without evasion the same hand comes 5 cm nearer the flange, and the arm closes in on it.
    let still = run_model(
        "20_dart_still_start.toml",
        &[("avoidance.evade", 0.0)],
        false,
    );
    let (with, without) = (
        m.flange.min_distance_m.unwrap(),
        still.metrics.flange.min_distance_m.unwrap(),
    );
    assert!(with > without + 0.04, "{with} vs {without}");
    assert!(still.metrics.hand.robot_caused > 0, "{:?}", still.metrics);
}

#[test]
fn a_tool_on_the_flange_is_part_of_the_arm() {
    // A hand resting 7 cm below the path; the robot carries a 0.2 m tool pointing down.
    let (mut plain, dir) = scenario("26_rest_7cm_below.toml");
    plain.cell.robot = nodes::cell::RobotCell {
        tool: nodes::cell::ToolKind::None,
        ..Default::default()
    };
    // The hand alone: the subject is the tool's capsule against the hand.
    plain.cell.operator.infer_body = false;
    as_before_the_body_model(&mut plain);
    let mut tooled = plain.clone();
    tooled.cell.robot = nodes::cell::RobotCell::custom(0.2, 0.04);
    tooled.validate().unwrap();
    let opts = SimOptions {
        trace_every: 1,
        ..SimOptions::default()
    };
    let (a, b) = (
        sim::run(&plain, &dir, &opts).unwrap(),
        sim::run(&tooled, &dir, &opts).unwrap(),
    );
    let tool_nearest = |r: &sim::SimRun| {
        r.trace
            .iter()
            .any(|t| t.arm.is_some_and(|(g, l)| l == 5 && g < 0.2))
    };
    assert!(!tool_nearest(&a), "no tool: never the nearest capsule");
    assert!(tool_nearest(&b), "the tool comes nearest the hand");
    let (ga, gb) = (
        a.metrics.hand.min_distance_m.unwrap(),
        b.metrics.hand.min_distance_m.unwrap(),
    );
    assert!(gb < ga - 0.01, "the tool is nearer the hand: {gb} vs {ga}");
    // The planner and the bridge see it too: clear of it, and every pass done.
    assert!(
        gb >= 0.0 && b.metrics.completed && b.metrics.hand.robot_caused == 0,
        "{:?}",
        b.metrics
    );
}

#[test]
fn the_arm_rule_stops_the_forearm_short_of_a_hand_the_flange_never_nears() {
    let suite = Scenario::load_suite(&suite_dir()).unwrap();
    let arm: Vec<_> = suite
        .iter()
        .filter(|(_, sc)| sc.name.starts_with("arm-"))
        .collect();
    assert!(arm.len() >= 6);
    let mut unsafe_without = 0;
    for (path, sc) in arm {
        // The hand alone (the arm rule's subject; the body model is judged elsewhere).
        let mut sc = sc.clone();
        sc.cell.operator.infer_body = false;
        as_before_the_body_model(&mut sc);
        let sc = &sc;
        let dir = path.parent().unwrap();
        let r = sim::run(sc, dir, &SimOptions::default()).unwrap();
        let m = &r.metrics;
        assert!(m.completed && m.limit_violations == 0, "{}: {m:?}", sc.name);
        assert_eq!(
            (m.hand.rho, m.hand.robot_caused),
            (Some(1.0), 0),
            "{}",
            sc.name
        );
        let mut off = sc.clone();
        let flange_only = [
            ("avoidance.arm".into(), 0.0),
            ("avoidance.arm_guard".into(), 0.0),
        ];
        launch::harness::tune::apply(&mut off.cell.planner, &flange_only).unwrap();
        let o = sim::run(&off, dir, &SimOptions::default()).unwrap().metrics;
        if o.hand.rho.is_some_and(|r| r < 1.0) && o.hand.robot_caused > 0 {
            unsafe_without += 1;
        }
    }
    assert!(
        unsafe_without >= 4,
        "without the arm rule only {unsafe_without} arm-unsafe"
    );
}

#[test]
fn strict_makes_a_run_that_did_not_pass_exit_non_zero_after_its_figures() {
    let scenario = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../sim_robot/scenarios/09_crossing_fast.toml"
    );
    let run = |extra: &[&str]| {
        hrc()
            .args([
                "sim",
                "--json",
                "--controller",
                "none",
                "--scenario",
                scenario,
            ])
            .args(extra)
            .output()
            .unwrap()
    };
    let o = run(&["--strict"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        v["passed"], false,
        "the robot that ignores the hand does not pass"
    );
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("did not pass (--strict)"));
    // Without --strict the same run exits 0.
    assert!(run(&[]).status.success());
}

#[test]
fn the_robot_waits_for_a_still_person_without_chattering_or_wiggling() {
    // Figure 7A's hand resting 8 cm above the path, the person's arm behind it: the robot waits
    // (alpha at 0) once, smoothly, and holds still while it waits; with the hand alone it
    // chattered (alpha in and out of 0 over a hundred times) and drew 0.3 m of loops.
    let wiggle = |r: &sim::SimRun| {
        let with_hand: Vec<&sim::TraceRow> = r.trace.iter().filter(|t| t.hand.is_some()).collect();
        let crossings = with_hand
            .windows(2)
            .filter(|w| (w[0].alpha < 0.05) != (w[1].alpha < 0.05))
            .count();
        let travel: f64 = with_hand
            .windows(2)
            .filter(|w| w[1].alpha < 0.05)
            .map(|w| (w[1].ee - w[0].ee).norm())
            .sum();
        (crossings, travel)
    };
    let body = run_with("02_hand_above_ee.toml", &[]);
    let (crossings, travel) = wiggle(&body);
    assert!(
        body.metrics.completed && body.metrics.robot_caused == 0,
        "{:?}",
        body.metrics
    );
    assert!(crossings <= 4, "alpha chattered: {crossings} crossings");
    assert!(travel < 0.06, "the flange moved {travel} m while waiting");
    let hand = run_model("02_hand_above_ee.toml", &[("avoidance.evade", 1.0)], false);
    let (c_hand, t_hand) = wiggle(&hand);
    assert!(c_hand > 10 * crossings.max(1), "{c_hand} vs {crossings}");
    assert!(t_hand > 2.0 * travel, "{t_hand} vs {travel}");
}

/// Under the bridge's safety shield (`docs/design.md` §12), the paper's method keeps its
/// behaviour on the paper's snapshots: in PFL mode the path bends and the robot slows for a
/// hand resting beside the path (SSM mode waits for it: a hand at rest may start at 2 m/s at
/// any moment), and in SSM mode it stops for a hand in front of it, waits and resumes — never
/// moving into the person.
#[test]
fn under_the_shield_the_path_still_bends_and_slows_and_the_robot_stops_in_front_of_a_hand() {
    let shield = |mode| SimOptions {
        trace_every: 1,
        shield: Some(mode),
        ..SimOptions::default()
    };
    // The demo's resting hand, with the hand-only model's own bending (as the test above).
    let (mut sc, dir) = demo();
    sc.cell.operator.infer_body = false;
    sc.sim_camera.line_of_sight = false;
    sc.cell.planner.avoidance.restart_s = 0.0;
    let r = sim::run(&sc, &dir, &shield(robot_bridge::ShieldMode::Pfl)).unwrap();
    let m = &r.metrics;
    assert!(m.completed && m.limit_violations == 0, "{m:?}");
    assert_eq!(m.contact.over_energy_limit, 0, "{m:?}");
    let near: Vec<&sim::TraceRow> = r
        .trace
        .iter()
        .filter(|t| t.hand.is_some_and(|h| (h - t.ee).norm() < 0.30))
        .collect();
    assert!(near.iter().any(|t| t.alpha < 0.7), "it slowed");
    // Less than without the shield (above 0.05 m), which slows the robot while it bends.
    let bend = near.iter().map(|t| off_path(&r, &t.ee)).fold(0.0, f64::max);
    assert!(bend > 0.02, "the path bent around the hand: {bend} m");
    assert!(
        m.shield.as_ref().is_some_and(|s| s.mode == Some("pfl")),
        "{:?}",
        m.shield
    );
    // A hand appearing on the path ahead: alpha reaches 0, the robot waits and resumes.
    let (sc, dir) = scenario("03_sudden_front.toml");
    let r = sim::run(&sc, &dir, &shield(robot_bridge::ShieldMode::Ssm)).unwrap();
    let m = &r.metrics;
    assert!(m.completed && m.limit_violations == 0, "{m:?}");
    assert_eq!(m.robot_caused, 0, "{m:?}");
    assert!(m.t_stop_s.is_some(), "alpha reached 0");
    let last = r
        .trace
        .iter()
        .rposition(|t| t.alpha < 0.1 && t.hand.is_some())
        .expect("it waited");
    assert!(
        r.trace[last..].iter().any(|t| t.alpha == 1.0),
        "and resumed"
    );
}

/// Recorded people tracked by nine markers (the suite's 44–51, every body point measured):
/// under the shield in SSM mode the robot never moves into them; in PFL mode no contact it
/// causes is above the body part's energy limit.
#[test]
fn under_the_shield_the_robot_never_moves_into_a_fully_tracked_person() {
    let suite = Scenario::load_suite(&suite_dir()).unwrap();
    let tracked: Vec<_> = suite
        .iter()
        .filter(|(p, _)| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.ends_with("_markers.toml"))
        })
        .collect();
    assert_eq!(tracked.len(), 8);
    for (path, sc) in tracked {
        let dir = path.parent().unwrap();
        for mode in [robot_bridge::ShieldMode::Ssm, robot_bridge::ShieldMode::Pfl] {
            let r = sim::run(
                sc,
                dir,
                &SimOptions {
                    trace_every: 0,
                    shield: Some(mode),
                    ..SimOptions::default()
                },
            )
            .unwrap();
            let m = &r.metrics;
            assert_eq!(m.limit_violations, 0, "{}", sc.name);
            assert_eq!(
                m.contact.over_energy_limit, 0,
                "{} {mode:?}: {m:?}",
                sc.name
            );
            if mode == robot_bridge::ShieldMode::Ssm {
                assert_eq!(m.robot_caused, 0, "{}: {:?}", sc.name, m.contact);
            }
        }
    }
}

#[test]
fn the_compact_encoding_holds_the_same_records_in_a_fraction_of_the_bytes() {
    // One deterministic run recorded twice, JSON and protobuf: our reader gets the same states,
    // commands and ground truth from both, the official Python reader decodes the protobuf
    // channels from the file's own schemas to the same values, and the file is smaller.
    let dir = std::env::temp_dir().join(format!("hrc-compact-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (json, compact) = (dir.join("json.mcap"), dir.join("compact.mcap"));
    for (f, extra) in [(&json, None), (&compact, Some("--compact"))] {
        let o = hrc()
            .args(["sim", "--mcap"])
            .arg(f)
            .args(extra)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    use launch::ops::recording::reader::Recording;
    let (a, b) = (
        Recording::load(&json).unwrap(),
        Recording::load(&compact).unwrap(),
    );
    fn recs<T: Copy>(v: &[launch::ops::recording::reader::At<T>]) -> Vec<T> {
        v.iter().map(|x| x.rec).collect()
    }
    assert!(a.states.len() > 5000);
    assert_eq!(recs(&a.states), recs(&b.states));
    assert_eq!(recs(&a.feedback), recs(&b.feedback));
    assert_eq!(recs(&a.commands), recs(&b.commands));
    assert_eq!(recs(&a.truth), recs(&b.truth));
    let enc = |r: &Recording, t: &str| {
        r.channels
            .iter()
            .find(|c| c.topic == t)
            .unwrap()
            .encoding
            .clone()
    };
    assert_eq!(enc(&b, "/hrc/robot/state"), "protobuf");
    assert_eq!(enc(&a, "/hrc/robot/state"), "json");
    let (sa, sb) = (
        std::fs::metadata(&json).unwrap().len(),
        std::fs::metadata(&compact).unwrap().len(),
    );
    // What a live viewer receives is the messages' own bytes (the file adds LZ4, which JSON
    // suits well): the 1 kHz streams' bytes shrink more than threefold.
    let fast_bytes = |f: &Path| -> u64 {
        let bytes = std::fs::read(f).unwrap();
        mcap::MessageStream::new(&bytes)
            .unwrap()
            .map(|m| m.unwrap())
            .filter(|m| {
                [
                    "/hrc/robot/state",
                    "/hrc/robot/command",
                    "/hrc/robot/feedback",
                    "/hrc/sim/ground_truth",
                ]
                .contains(&m.channel.topic.as_str())
            })
            .map(|m| m.data.len() as u64)
            .sum()
    };
    let (fa, fb) = (fast_bytes(&json), fast_bytes(&compact));
    eprintln!("file: json {sa} B, compact {sb} B; 1 kHz messages: json {fa} B, compact {fb} B");
    assert!(sb < sa, "compact {sb} vs json {sa} bytes");
    assert!(
        fb * 3 < fa,
        "1 kHz messages: compact {fb} vs json {fa} bytes"
    );
    if let Some(py) = common::python_protobuf(&compact) {
        assert_eq!(
            py["channels"]["/hrc/robot/state"]["schema"],
            "hrc.compact.RobotState"
        );
        assert_eq!(
            py["channels"]["/hrc/robot/state"]["count"]
                .as_u64()
                .unwrap() as usize,
            b.states.len()
        );
        for (k, s) in b.states.iter().enumerate().step_by(997) {
            let p = &py["states"][k];
            assert_eq!(p["seq"].as_u64().unwrap(), s.rec.header.seq);
            assert_eq!(
                p["stamps_ns"][7].as_u64().unwrap(),
                s.rec.header.stamps_ns.bridge_out
            );
            for j in 0..7 {
                assert_eq!(p["q"][j].as_f64().unwrap(), s.rec.q[j]);
            }
            assert_eq!(p["mode"].as_u64().unwrap(), s.rec.mode as u64);
        }
        for (k, t) in b.truth.iter().enumerate().step_by(997) {
            let p = &py["truth"][k];
            assert_eq!(
                p["scenario_time_s"].as_f64().unwrap(),
                t.rec.scenario_time_s
            );
            assert_eq!(p["ee"][2].as_f64().unwrap(), t.rec.ee[2]);
            assert_eq!(p["gap_m"].as_f64(), t.rec.gap_m);
        }
    }
}

#[test]
fn a_second_camera_overhead_tracks_what_the_side_camera_loses() {
    // The same scenario with the cell's side camera alone and with an overhead one on its own
    // clock: every marker message says its camera, and the hand is tracked for more of its time
    // in the cell with two (each camera hides it behind the arm or the body from other places).
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../sim_robot/scenarios/cameras");
    let run = |name: &str| -> serde_json::Value {
        let o = hrc()
            .args(["sim", "--json", "--scenario"])
            .arg(dir.join(name))
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    for stem in ["arm_under_forearm", "person_mocapbank_markers"] {
        let (one, two) = (
            run(&format!("{stem}_one.toml")),
            run(&format!("{stem}_two.toml")),
        );
        let cov = |v: &serde_json::Value| v["tracking"]["hand"]["coverage_pct"].as_f64().unwrap();
        let gap = |v: &serde_json::Value| v["tracking"]["hand"]["longest_gap_s"].as_f64().unwrap();
        eprintln!(
            "{stem}: hand tracked {:.1} % → {:.1} %, longest gap {:.2} → {:.2} s, p95 error {} → {} m",
            cov(&one),
            cov(&two),
            gap(&one),
            gap(&two),
            one["tracking"]["hand"]["error_p95_m"],
            two["tracking"]["hand"]["error_p95_m"]
        );
        assert!(cov(&two) >= cov(&one), "{stem}");
        assert!(gap(&two) <= gap(&one) + 1e-9, "{stem}");
        // The error at the frame is the fusion's alone: below what the planner receives (the
        // state extrapolated over the camera's latency), and smaller with two cameras.
        let e = |v: &serde_json::Value, k: &str| v["tracking"]["hand"][k].as_f64().unwrap();
        eprintln!(
            "{stem}: at the frame p50 {:.4} → {:.4} m, p95 {:.4} → {:.4} m",
            e(&one, "frame_error_p50_m"),
            e(&two, "frame_error_p50_m"),
            e(&one, "frame_error_p95_m"),
            e(&two, "frame_error_p95_m")
        );
        for v in [&one, &two] {
            assert!(
                e(v, "frame_error_p95_m") < e(v, "error_p95_m"),
                "{stem}: {v}"
            );
        }
        assert!(
            e(&two, "frame_error_p50_m") < e(&one, "frame_error_p50_m"),
            "{stem}"
        );
        assert_eq!(two["limit_violations"], 0);
    }
    // Under the forearm the overhead camera sees what the side one loses (92.8 → 98.9 %, the
    // longest gap 0.28 → 0.05 s); the recorded worker's hand hangs below the bench behind their
    // own body, where neither sees it (66 → 67 %).
    let (one, two) = (
        run("arm_under_forearm_one.toml"),
        run("arm_under_forearm_two.toml"),
    );
    let cov = |v: &serde_json::Value| v["tracking"]["hand"]["coverage_pct"].as_f64().unwrap();
    assert!(
        cov(&two) > 97.0 && cov(&two) > cov(&one) + 3.0,
        "{} vs {}",
        cov(&two),
        cov(&one)
    );
    // The recording says which camera saw each marker.
    let f = std::env::temp_dir().join(format!("hrc-two-cams-{}.mcap", std::process::id()));
    let o = hrc()
        .args(["sim", "--scenario"])
        .arg(dir.join("arm_under_forearm_two.toml"))
        .arg("--mcap")
        .arg(&f)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rec = launch::ops::recording::reader::Recording::load(&f).unwrap();
    let by = |c: u32| rec.markers.iter().filter(|m| m.rec.camera == c).count();
    assert!(by(0) > 100 && by(1) > 100, "{} and {}", by(0), by(1));
    let _ = std::fs::remove_file(&f);
}

#[test]
fn an_added_overhead_camera_tracks_the_hand_the_arm_hides_from_the_side() {
    let run = |extra: &[&str]| {
        let o = hrc()
            .args(["sim", "--json", "--scenario"])
            .arg(suite_dir().join("18_reach_low_backward.toml"))
            .args(extra)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        (o.status.success(), o.stdout, err)
    };
    let coverage = |out: &[u8]| {
        let v: serde_json::Value = serde_json::from_slice(out).unwrap();
        v["tracking"]["hand"]["coverage_pct"].as_f64().unwrap()
    };
    let (ok, one, err) = run(&[]);
    assert!(ok, "{err}");
    let overhead = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/overhead_camera.toml");
    let (ok, two, err) = run(&["--add-camera", overhead.to_str().unwrap()]);
    assert!(ok, "{err}");
    let (c1, c2) = (coverage(&one), coverage(&two));
    assert!(c1 < 70.0 && c2 > 95.0, "coverage {c1} → {c2}");
    // A hand resting under the flange: the arm hides it from above, the person's body from the
    // side camera; a third camera on the person's left sees it (34.8 → 97.5 % over 3 seeds).
    let left = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/left_camera.toml");
    let under = |extra: &[&Path]| {
        let mut c = hrc();
        c.args(["sim", "--json", "--scenario"])
            .arg(suite_dir().join("27_rest_9cm_front_side.toml"));
        for f in extra {
            c.arg("--add-camera").arg(f);
        }
        let o = c.output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        coverage(&o.stdout)
    };
    let (c2, c3) = (under(&[&overhead]), under(&[&overhead, &left]));
    assert!(c2 < 60.0 && c3 > 90.0, "under the flange: {c2} → {c3}");
    // A bad camera file is named, field and file.
    let dir = std::env::temp_dir().join(format!("hrc_addcam_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("cam.toml");
    std::fs::write(
        &bad,
        std::fs::read_to_string(&overhead)
            .unwrap()
            .replace("drift_ppm = 50.0", "drift_ppm = 5000.0"),
    )
    .unwrap();
    let (ok, _, err) = run(&["--add-camera", bad.to_str().unwrap()]);
    assert!(
        !ok && err.contains("--add-camera") && err.contains("drift_ppm"),
        "{err}"
    );
    std::fs::remove_dir_all(dir).ok();
}
