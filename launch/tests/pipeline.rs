//! The multi-process pipeline end to end: `hrc up` on the default launch file, faults
//! (SIGKILL of the planner, of perception), agreement with `hrc sim`, replay without the cell.
//! Each test uses its own service prefix; they run one at a time (a lock) so that the six
//! processes of one run get the machine's two cores.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use launch::ops::recording::reader::Recording;
use serde_json::Value;

use crate::common;

pub(crate) static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

pub(crate) fn hrc() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_hrc"));
    c.env("NO_COLOR", "1");
    c
}

pub(crate) fn tmp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("hrc_pipeline_{tag}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

pub(crate) fn prefix(tag: &str) -> String {
    format!("hrc_t_{tag}_{}", std::process::id())
}

pub(crate) fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

pub(crate) fn start_up(out: &Path, tag: &str, duration: f64) -> Child {
    start_launch(None, out, tag, duration)
}

pub(crate) fn start_launch(launch: Option<&Path>, out: &Path, tag: &str, duration: f64) -> Child {
    // Every run serves its live view, each on a free port (a viewer elsewhere on 8765 stays).
    start_live(launch, out, tag, duration, "127.0.0.1:0")
}

pub(crate) fn start_live(
    launch: Option<&Path>,
    out: &Path,
    tag: &str,
    duration: f64,
    live: &str,
) -> Child {
    let mut c = hrc();
    c.arg("up");
    if let Some(l) = launch {
        c.arg(l);
    }
    c.args([
        "--duration",
        &duration.to_string(),
        "--prefix",
        &prefix(tag),
        "--live",
        live,
        "--out",
    ])
    .arg(out)
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap()
}

/// The number after `key` in `text` (`key` includes its separator, e.g. "skipped=").
fn number_after(text: &str, key: &str) -> u64 {
    let i = text
        .find(key)
        .unwrap_or_else(|| panic!("{key} not in {text}"))
        + key.len();
    text[i..]
        .chars()
        .take_while(char::is_ascii_digit)
        .collect::<String>()
        .parse()
        .unwrap()
}

pub(crate) fn finish(child: Child) -> Value {
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "hrc up failed: {err}");
    // It says where the recording goes, and a redirected log carries no colour codes.
    assert!(err.contains("recording to "), "{err}");
    assert!(!o.stderr.contains(&0x1b), "ANSI codes in a redirected log");
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("summary: {e}\n{err}"))
}

pub(crate) fn pid_of(out: &Path, name: &str) -> u32 {
    let t0 = Instant::now();
    loop {
        if let Ok(text) = std::fs::read_to_string(out.join("pids"))
            && let Some(l) = text.lines().find(|l| l.starts_with(&format!("{name}=")))
        {
            return l[name.len() + 1..].parse().unwrap();
        }
        assert!(t0.elapsed() < Duration::from_secs(20), "no pids file");
        std::thread::sleep(Duration::from_millis(50));
    }
}

pub(crate) fn signal(pid: u32, sig: &str) {
    let st = Command::new("kill")
        .args([sig, &pid.to_string()])
        .status()
        .unwrap();
    assert!(st.success(), "kill {sig} {pid}");
}

pub(crate) fn kill9(pid: u32) {
    signal(pid, "-KILL");
}

/// The flange's speed over the recording's last 20 ms of ground truth (m/s): the robot at rest
/// when the cell stopped, or not.
pub(crate) fn flange_speed_at_end(rec: &Recording) -> f64 {
    let mut tr: Vec<(u64, [f64; 3])> = rec
        .truth
        .iter()
        .map(|t| (t.rec.header.stamps_ns.capture, t.rec.ee))
        .collect();
    tr.sort_by_key(|t| t.0);
    let end = tr.last().expect("ground truth").0;
    let w: Vec<_> = tr.iter().filter(|t| t.0 + 20_000_000 >= end).collect();
    let (a, b) = (w[0], w[w.len() - 1]);
    let d = nalgebra::Vector3::from(b.1) - nalgebra::Vector3::from(a.1);
    d.norm() / ((b.0 - a.0).max(1) as f64 * 1e-9)
}

/// Scenario time (s) of a monotonic stamp, from the ground truth's own stamps.
pub(crate) fn scenario_clock(rec: &Recording) -> impl Fn(u64) -> f64 {
    let t = &rec.truth[0].rec;
    let t0 = t.header.stamps_ns.capture as f64 * 1e-9 - t.scenario_time_s;
    move |ns| ns as f64 * 1e-9 - t0
}

#[test]
fn up_runs_the_default_launch_file_end_to_end_and_agrees_with_hrc_sim() {
    let _g = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let out = tmp("up");
    let addr = format!("127.0.0.1:{}", common::free_port());
    let child = start_live(None, &out, "up", 15.0, &addr);
    // A viewer connects while the run goes on, as Foxglove would, and gets the scene, the frame
    // tree, the setpoints and the processes' log lines.
    let live = ["/viz/scene", "/tf", "/hrc/planner/setpoint", "/log"];
    let viewer = std::thread::spawn(move || {
        let mut c = common::Client::connect(&addr, Duration::from_secs(20), &live)?;
        c.subscribe(&live);
        c.one_of_each(&live, Duration::from_secs(20))
    });
    let s = finish(child);
    let got = viewer.join().unwrap().expect("the live view");
    {
        use foxglove::Decode;
        let scene = foxglove::messages::SceneUpdate::decode(&got["/viz/scene"].data[..]).unwrap();
        assert!(scene.entities.iter().any(|e| e.id == "path"), "{scene:?}");
        let tf = foxglove::messages::FrameTransforms::decode(&got["/tf"].data[..]).unwrap();
        assert!(tf.transforms.iter().any(|t| t.child_frame_id == "camera"));
        let log = foxglove::messages::Log::decode(&got["/log"].data[..]).unwrap();
        assert!(!log.name.is_empty() && !log.message.is_empty(), "{log:?}");
    }
    let m = &s["metrics"];
    assert_eq!(m["completed"], true, "every pass completed: {s:#}");
    assert_eq!(m["limit_violations"], 0, "{s:#}");
    assert_eq!(s["sequence_gaps"], 0, "{s:#}");
    assert_eq!(s["passed"], true, "{s:#}");
    // The machine's CPU shares over the run travel with the figures.
    let cpu = &s["cpu"];
    let shares: f64 = ["busy_pct", "idle_pct", "iowait_pct", "steal_pct"]
        .iter()
        .map(|k| cpu[*k].as_f64().unwrap_or_else(|| panic!("cpu.{k}: {s:#}")))
        .sum();
    assert!((shares - 100.0).abs() < 1e-6, "{cpu}");
    assert!(cpu["busy_pct"].as_f64().unwrap() > 0.0, "{cpu}");
    let file = out.join("run.mcap");
    let rec = Recording::load(&file).unwrap();
    for t in msgs::topics::ALL {
        let c = rec.channels.iter().find(|c| c.topic == format!("/hrc/{t}"));
        assert!(
            c.is_some_and(|c| c.count > 0),
            "topic {t} missing: {:?}",
            rec.channels
        );
    }
    for t in ["/viz/ee", "/viz/scene", "/tf", "/log"] {
        let c = rec.channels.iter().find(|c| c.topic == t).expect(t);
        assert!(c.count > 0 && c.encoding == "protobuf", "{c:?}");
    }
    // Every process's log lines are in the recording, by process.
    {
        use foxglove::Decode;
        let bytes = std::fs::read(&file).unwrap();
        let mut by: std::collections::BTreeMap<String, usize> = Default::default();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            if m.channel.topic == "/log" {
                let l = foxglove::messages::Log::decode(&m.data[..]).unwrap();
                *by.entry(l.name).or_default() += 1;
            }
        }
        for p in ["sim_robot", "perception", "planner", "robot_bridge"] {
            assert!(
                by.get(p).is_some_and(|&n| n > 0),
                "no log line of {p}: {by:?}"
            );
        }
    }
    // Log times on the wall clock (the run happened just now), stage stamps monotonic.
    let wall = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64;
    let t = rec.states[0].log_time;
    assert!(
        t < wall && wall - t < 600_000_000_000,
        "log time {t} vs wall {wall}"
    );
    assert!(rec.states[0].rec.header.stamps_ns.bridge_out < t / 2);
    // publish_time never goes back on a robot topic of one publisher.
    assert!(
        rec.feedback
            .windows(2)
            .all(|w| w[1].publish_time >= w[0].publish_time)
    );
    assert_eq!(rec.gaps(), 0);
    // The bridge's commanded stream never broke a Panda limit and nothing non-finite went out.
    assert!(
        rec.commands
            .iter()
            .all(|c| c.rec.position.iter().all(|v| v.is_finite()))
    );
    // The official Python reader sees the same channels, schemas and counts.
    if let Some(v) = common::python_check(&file) {
        for c in &rec.channels {
            let p = &v["channels"][&c.topic];
            assert_eq!(p["count"], c.count, "{}", c.topic);
            assert_eq!(p["schema"], c.schema.as_str(), "{}", c.topic);
            assert_eq!(p["encoding"], c.encoding.as_str(), "{}", c.topic);
        }
        assert_eq!(
            v["channels"]["/viz/scene"]["schema"],
            "foxglove.SceneUpdate"
        );
        assert_eq!(v["channels"]["/viz/ee"]["schema"], "foxglove.PoseInFrame");
        assert_eq!(v["metadata"]["hrc.recording"]["robot/state.gaps"], "0");
        // The run's context is attached: the scenario and the launch file.
        let att: Vec<&str> = v["attachments"]
            .as_array()
            .unwrap()
            .iter()
            .filter_map(Value::as_str)
            .collect();
        assert!(
            att.contains(&"scenario.toml") && att.contains(&"launch.toml"),
            "{att:?}"
        );
        if v["schemas_checked"] == true {
            assert!(
                v["channels"]["/hrc/robot/state"]["validated"]
                    .as_u64()
                    .unwrap()
                    > 100
            );
        }
    }
    // The profile finds the whole chain for every observation.
    let o = hrc()
        .args(["profile", "--json"])
        .arg(&file)
        .output()
        .unwrap();
    assert!(o.status.success());
    let p: Value = serde_json::from_slice(&o.stdout).unwrap();
    // Streamed from the file, the profile is the one of the recording read whole.
    assert_eq!(
        p,
        serde_json::to_value(launch::ops::profile::profile(&rec)).unwrap()
    );
    let e2e = p["spans"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["from"] == "camera_out" && s["to"] == "bridge_out")
        .unwrap();
    // An observation overtaken by the next one before a bridge cycle is never reflected.
    let n = e2e["latency"]["n"].as_u64().unwrap() as usize;
    assert!(
        n * 10 >= rec.markers.len() * 9,
        "{n} of {} reflected: {e2e}",
        rec.markers.len()
    );
    // Agreement with the lockstep simulation of the same scenario (same seed): both complete;
    // task time within 0.5 s, minimum distance from 2 cm nearer to 5 cm farther (the shield waits
    // on the processes' older estimates), the same number of encounters.
    let o = hrc()
        .args(["sim", "--json", "--scenario"])
        .arg(root().join("launch/scenarios/demo.toml"))
        .output()
        .unwrap();
    assert!(o.status.success());
    let sim: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(sim["completed"], true);
    let f = |v: &Value, k: &str| v[k].as_f64().unwrap();
    let dt = (f(m, "task_time_s") - f(&sim, "task_time_s")).abs();
    // The processes' estimates are older than the lockstep's (real latency, more under load),
    // and the shield's reach grows with their age: the robot may wait farther from the person,
    // never nearer.
    let dd = f(m, "min_distance_m") - f(&sim, "min_distance_m");
    assert!(
        dt < 0.5,
        "task time: up {} vs sim {}",
        m["task_time_s"],
        sim["task_time_s"]
    );
    assert!(
        (-0.02..0.05).contains(&dd),
        "min distance: up {} vs sim {}",
        m["min_distance_m"],
        sim["min_distance_m"]
    );
    assert_eq!(m["encounters"], sim["encounters"]);

    // Replay the recorded camera into perception, planner and a bridge with its own simulated
    // Panda: no cell, and the robot still stops for the recorded hand.
    let rp = prefix("replay");
    let rout = tmp("replay");
    let cell = out.join("cell.toml");
    let mut procs: Vec<Child> = Vec::new();
    let log = |n: &str| std::fs::File::create(rout.join(format!("{n}.log"))).unwrap();
    procs.push(
        hrc()
            .args(["record", "--prefix", &rp, "--out"])
            .arg(rout.join("replay.mcap"))
            .stderr(log("recorder"))
            .spawn()
            .unwrap(),
    );
    std::thread::sleep(Duration::from_millis(300));
    for (n, extra) in [
        ("perception", vec![]),
        ("planner", vec![]),
        ("robot_bridge", vec!["--backend", "internal-sim"]),
    ] {
        procs.push(
            hrc()
                .args(["node", n, "--prefix", &rp, "--cell"])
                .arg(&cell)
                .args(extra)
                .stderr(log(n))
                .spawn()
                .unwrap(),
        );
    }
    let st = hrc()
        .args(["replay", "--prefix", &rp, "--wait", "1.0"])
        .arg(&file)
        .status()
        .unwrap();
    assert!(st.success());
    std::thread::sleep(Duration::from_millis(500));
    for c in procs.iter_mut().rev() {
        let _ = Command::new("kill")
            .args(["-TERM", &c.id().to_string()])
            .status();
        let _ = c.wait();
    }
    let r2 = Recording::load(&rout.join("replay.mcap")).unwrap();
    assert_eq!(
        r2.markers.len(),
        rec.markers.len(),
        "every observation replayed"
    );
    assert!(
        r2.truth.is_empty() && r2.feedback.is_empty(),
        "no simulated cell"
    );
    assert!(
        r2.obstacles.iter().any(|o| o.rec.status == "valid"),
        "perception tracked the replayed hand"
    );
    // The planner slowed for the replayed hand and bent its path (the demo's hand is passed,
    // not waited for).
    let min_alpha = r2.setpoints.iter().map(|s| s.rec.alpha).fold(1.0, f64::min);
    assert!(
        min_alpha < 0.5,
        "the planner slowed for the replayed hand: min alpha {min_alpha}"
    );
    let bend = r2
        .setpoints
        .iter()
        .flat_map(|s| s.rec.displacements.iter())
        .map(|d| d.iter().map(|v| v * v).sum::<f64>().sqrt())
        .fold(0.0, f64::max);
    assert!(bend > 0.01, "and deformed its path: {bend} m");
    assert!(
        r2.states.iter().all(|s| s.rec.robot_errors == 0),
        "no limit violation"
    );
    assert_eq!(r2.gaps(), 0);
}

#[test]
fn killing_the_planner_stops_the_robot_within_the_limits_and_the_run_continues() {
    let _g = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let out = tmp("kill_planner");
    let child = start_up(&out, "kp", 12.0);
    let pid = pid_of(&out, "planner");
    // First a stall: SIGSTOP, SIGCONT 1.5 s later. The planner goes on (a stall is not the end
    // of its task: no exit, no restart) while the bridge holds the robot.
    std::thread::sleep(Duration::from_secs(1));
    signal(pid, "-STOP");
    std::thread::sleep(Duration::from_millis(1500));
    signal(pid, "-CONT");
    std::thread::sleep(Duration::from_millis(1500));
    assert_eq!(
        pid_of(&out, "planner"),
        pid,
        "the stalled planner was not replaced"
    );
    kill9(pid);
    let s = finish(child);
    assert_eq!(
        s["restarts"]["planner"], 1,
        "only the kill restarted it: {s:#}"
    );
    assert_eq!(s["metrics"]["limit_violations"], 0, "{s:#}");
    let rec = Recording::load(&out.join("run.mcap")).unwrap();
    let states: Vec<_> = rec.states.iter().map(|a| &a.rec).collect();
    // The bridge noticed the silence and stopped the robot under control, twice: where it
    // turned from tracking (or the shield's brake) to at least 0.5 s of stale setpoints (the stall, then the kill), and
    // it tracked again in between.
    let stale_for = |i: usize| {
        states[i..]
            .iter()
            .take_while(|s| s.mode == msgs::bridge_mode::STALE_SETPOINT)
            .count()
    };
    let turns: Vec<usize> = (1..states.len())
        .filter(|&i| {
            states[i].mode == msgs::bridge_mode::STALE_SETPOINT
                && matches!(
                    states[i - 1].mode,
                    msgs::bridge_mode::TRACKING | msgs::bridge_mode::SHIELD_BRAKE
                )
                && stale_for(i) >= 500
        })
        .collect();
    assert_eq!(
        turns.len(),
        2,
        "stale after the stall and after the kill: {turns:?}"
    );
    let stale = turns[1];
    assert!(states.iter().all(|s| s.robot_errors == 0));
    let lim = robot_bridge::Limits::BRIDGE_DEFAULT;
    for w in states.windows(2) {
        let a = nalgebra::Vector3::from(w[1].command_acceleration);
        let v = nalgebra::Vector3::from(w[1].command_velocity);
        assert!(v.norm() <= lim.v_max * (1.0 + 1e-9) && a.norm() <= lim.a_max * (1.0 + 1e-9));
    }
    // The restarted planner's setpoints reach the bridge and the robot moves again.
    let back = states[stale..]
        .iter()
        .position(|s| s.mode == msgs::bridge_mode::TRACKING)
        .expect("tracking again after the restart")
        + stale;
    // In between (the supervisor waits 1 s before the restart) the robot came to a stop.
    let slowest = states[stale..back]
        .iter()
        .map(|s| nalgebra::Vector3::from(s.command_velocity).norm())
        .fold(f64::INFINITY, f64::min);
    assert!(
        slowest < 1e-3,
        "the robot never stopped: slowest {slowest} m/s"
    );
    let p0 = nalgebra::Vector3::from(states[back].position);
    let moved = states[back..]
        .iter()
        .map(|s| (nalgebra::Vector3::from(s.position) - p0).norm())
        .fold(0.0, f64::max);
    assert!(moved > 0.05, "the robot moved {moved} m after the restart");
    let restarts: u64 = rec.metadata["planner/setpoint.restarts"].parse().unwrap();
    assert!(restarts >= 1, "{:?}", rec.metadata);
    assert_eq!(rec.gaps(), 0);
}

#[test]
fn a_restarted_bridge_takes_over_the_running_robot() {
    // SIGKILL of the bridge mid-pass: the simulated Panda keeps its pose, the cell keeps
    // publishing its state while no command comes, and the bridge the supervisor restarts
    // starts from where the robot stands and finishes the task within the limits.
    let _g = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    //
    // First a 0.5 s stall of the simulated cell (SIGSTOP, SIGCONT): the bridge's commands wait
    // in its buffer and are lived one by one when it resumes, as a real Panda (which cannot
    // stall) would have lived them: no discontinuity reflex, no hole in the ground truth.
    let out = tmp("kill_bridge");
    let child = start_up(&out, "kb", 20.0);
    let pid = pid_of(&out, "robot_bridge");
    let cell = pid_of(&out, "sim_robot");
    std::thread::sleep(Duration::from_millis(1200));
    signal(cell, "-STOP");
    std::thread::sleep(Duration::from_millis(500));
    signal(cell, "-CONT");
    std::thread::sleep(Duration::from_millis(1300));
    kill9(pid);
    let s = finish(child);
    assert_eq!(s["restarts"]["robot_bridge"], 1, "{s:#}");
    // The stall left no hole to judge; the bridge's absence is a restart, not a stall.
    let i = &s["integrity"];
    assert_eq!(i["untrusted"], serde_json::json!([]), "{s:#}");
    let holes = i["holes"].as_array().unwrap();
    assert!(
        holes.iter().all(|h| h["kind"] == "restart") && !holes.is_empty(),
        "{s:#}"
    );
    let m = &s["metrics"];
    assert_eq!(
        m["completed"], true,
        "every pass done after the takeover: {s:#}"
    );
    assert_eq!(m["limit_violations"], 0, "{s:#}");
    let rec = Recording::load(&out.join("run.mcap")).unwrap();
    assert!(rec.states.iter().all(|s| s.rec.robot_errors == 0));
    // Two bridges' state streams: the second one's cycle count starts again.
    let restart = rec
        .states
        .windows(2)
        .position(|w| w[1].rec.cycle < w[0].rec.cycle)
        .expect("the restarted bridge published")
        + 1;
    let after = &rec.states[restart..];
    assert!(
        after
            .iter()
            .any(|s| s.rec.mode == msgs::bridge_mode::TRACKING),
        "the new bridge tracks the planner"
    );
    let p0 = nalgebra::Vector3::from(after[0].rec.position);
    let moved = after
        .iter()
        .map(|s| (nalgebra::Vector3::from(s.rec.position) - p0).norm())
        .fold(0.0, f64::max);
    assert!(moved > 0.05, "the robot moved {moved} m after the takeover");
}

#[test]
fn a_killed_recorder_is_restarted_and_its_file_recovered_and_the_arm_agrees_with_hrc_sim() {
    let _g = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let out = tmp("kill_recorder");
    // The arm demo: a hand beside the forearm, the person wearing six markers (the recorder's
    // death does not touch the robot, so this launch also checks the whole-arm figures and the
    // markers' path through the processes against the lockstep simulation).
    let child = start_launch(
        Some(&root().join("launch/launch/arm.toml")),
        &out,
        "kr",
        20.0,
    );
    let pid = pid_of(&out, "recorder");
    std::thread::sleep(Duration::from_secs(3));
    kill9(pid);
    let s = finish(child);
    assert_eq!(s["restarts"]["recorder"], 1, "{s:#}");
    assert_eq!(s["metrics"]["completed"], true, "{s:#}");
    let m = &s["metrics"];
    let o = hrc()
        .args(["sim", "--json", "--scenario"])
        .arg(root().join("launch/scenarios/arm_demo.toml"))
        .output()
        .unwrap();
    assert!(o.status.success());
    let sim: Value = serde_json::from_slice(&o.stdout).unwrap();
    let f = |v: &Value, k: &str| v[k].as_f64().unwrap();
    // Farther in the processes is the shield waiting on older estimates (as above).
    assert!(
        (-0.02..0.05).contains(&(f(m, "min_distance_m") - f(&sim, "min_distance_m"))),
        "whole-arm min gap: up {} vs sim {}",
        m["min_distance_m"],
        sim["min_distance_m"]
    );
    assert_eq!(
        (m["encounters"].clone(), m["rho"].clone()),
        (sim["encounters"].clone(), sim["rho"].clone())
    );
    assert_eq!(m["robot_caused"], 0, "{s:#}");
    assert!(f(m, "min_distance_m") > 0.0, "clear of the forearm: {s:#}");
    assert!(
        f(&m["flange"], "min_distance_m") > 0.3,
        "the flange never near: {s:#}"
    );
    assert!(out.join("summary.json").exists());
    assert!(
        !out.join("run.mcap.part").exists(),
        "the cut file was recovered"
    );
    // Both segments are complete files: ours, the official reader and the profiler read them.
    let first = Recording::load(&out.join("run.mcap")).unwrap();
    let second = Recording::load(&out.join("run.2.mcap")).unwrap();
    assert!(!first.states.is_empty() && !second.states.is_empty());
    // The person wears six markers: the camera published each under its id, and perception
    // tracked every one of them as its own body point.
    let ids: std::collections::BTreeSet<u32> =
        second.markers.iter().map(|m| m.rec.marker_id).collect();
    assert_eq!(ids.into_iter().collect::<Vec<_>>(), [0, 1, 2, 3, 4, 5]);
    let most = second
        .obstacles
        .iter()
        .map(|o| o.rec.points.iter().filter(|p| p.status == "valid").count())
        .max()
        .unwrap();
    assert_eq!(most, 6, "every marked point tracked at once");
    assert!(first.states.last().unwrap().log_time < second.states[0].log_time);
    let o = hrc()
        .args(["profile", "--json"])
        .arg(out.join("run.mcap"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    if let Some(v) = common::python_check(&out.join("run.mcap")) {
        let n = v["channels"]["/hrc/robot/state"]["count"].as_u64().unwrap();
        assert_eq!(n as usize, first.states.len());
    }
}

#[test]
fn killing_the_supervisor_stops_every_process() {
    // SIGKILL of `hrc up`: no process runs on unsupervised (each asked the kernel for SIGTERM
    // on its parent's death), the bridge first bringing the robot to rest.
    let _g = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let out = tmp("kill_supervisor");
    let mut child = start_up(&out, "ks", 30.0);
    let names = [
        "recorder",
        "sim_robot",
        "perception",
        "planner",
        "robot_bridge",
    ];
    let pids: Vec<u32> = names.iter().map(|n| pid_of(&out, n)).collect();
    std::thread::sleep(Duration::from_secs(2));
    kill9(child.id());
    let _ = child.wait();
    let alive = |pid: u32| {
        std::fs::read_to_string(format!("/proc/{pid}/stat"))
            // A zombie (state Z) has ended; its parent, now init, reaps it.
            .is_ok_and(|s| {
                s.rsplit(')')
                    .next()
                    .is_some_and(|r| !r.trim_start().starts_with('Z'))
            })
    };
    let t0 = Instant::now();
    while pids.iter().any(|&p| alive(p)) && t0.elapsed() < Duration::from_secs(5) {
        std::thread::sleep(Duration::from_millis(50));
    }
    let left: Vec<&str> = names
        .iter()
        .zip(&pids)
        .filter(|(_, p)| alive(**p))
        .map(|(n, _)| *n)
        .collect();
    for (_, p) in names.iter().zip(&pids).filter(|(_, p)| alive(**p)) {
        signal(*p, "-KILL");
    }
    assert!(
        left.is_empty(),
        "still running 5 s after the supervisor died: {left:?}"
    );
    let log = std::fs::read_to_string(out.join("robot_bridge.log")).unwrap();
    assert!(
        log.contains("before exit"),
        "the bridge did not stop the robot first: {log}"
    );
    // Every process was signalled at once; the cell went on simulating the robot until the
    // bridge's stream ended, and the recorder until both were quiet: the recording ends with
    // the robot at rest, not frozen mid-motion.
    let rec = Recording::load(&out.join("run.mcap")).unwrap();
    let v = flange_speed_at_end(&rec);
    assert!(
        v < 0.005,
        "the flange moved at {v} m/s when the cell stopped"
    );
}

#[test]
fn killing_perception_makes_the_planner_cautious_until_the_track_returns() {
    let _g = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let out = tmp("kill_perception");
    let child = start_up(&out, "kq", 12.0);
    let pid = pid_of(&out, "perception");
    // Two runs, or two planners, on one prefix: refused, naming the owner, writing nothing.
    let second = tmp("kq_second");
    std::fs::remove_dir_all(&second).unwrap();
    let o = hrc()
        .args(["up", "--duration", "5", "--prefix", &prefix("kq"), "--out"])
        .arg(&second)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success(),
        "a second hrc up on the prefix ran: {err}"
    );
    assert!(err.contains("already running"), "{err}");
    assert!(
        !second.exists(),
        "the refused run wrote {}",
        second.display()
    );
    let o = hrc()
        .args(["node", "planner", "--prefix", &prefix("kq")])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "a second planner started: {err}");
    assert!(
        err.contains("planner on prefix") && err.contains("already running"),
        "{err}"
    );
    // A stall of perception (SIGSTOP, SIGCONT 1 s later) is survived in place: same process.
    signal(pid, "-STOP");
    std::thread::sleep(Duration::from_secs(1));
    signal(pid, "-CONT");
    std::thread::sleep(Duration::from_secs(2));
    assert_eq!(
        pid_of(&out, "perception"),
        pid,
        "the stalled perception was not replaced"
    );
    kill9(pid);
    let s = finish(child);
    assert_eq!(
        s["restarts"]["perception"], 1,
        "only the kill restarted it: {s:#}"
    );
    assert_eq!(s["metrics"]["limit_violations"], 0, "{s:#}");
    let rec = Recording::load(&out.join("run.mcap")).unwrap();
    let clock = scenario_clock(&rec);
    let sps: Vec<_> = rec.setpoints.iter().map(|a| &a.rec).collect();
    let first = sps
        .iter()
        .position(|s| s.cautious && clock(s.header.stamps_ns.planner_out) > 0.5)
        .expect("the planner turned cautious after the kill");
    let end = sps[first..]
        .iter()
        .position(|s| !s.cautious)
        .expect("the track came back")
        + first;
    // While cautious the phase is held: alpha falls (never rises) and the robot slows.
    let cautious = &sps[first..end];
    assert!(cautious.len() > 10, "{} cautious steps", cautious.len());
    assert!(
        cautious
            .windows(2)
            .all(|w| w[1].alpha <= w[0].alpha + 1e-12)
    );
    let a_end = cautious.last().unwrap().alpha;
    assert!(
        a_end < cautious[0].alpha || a_end == 0.0,
        "alpha {} → {a_end}",
        cautious[0].alpha
    );
    assert!(
        sps[end..].iter().any(|s| s.alpha > 0.5),
        "the robot resumed"
    );
    assert!(rec.states.iter().all(|s| s.rec.robot_errors == 0));
    assert_eq!(rec.gaps(), 0);
}

#[test]
fn two_camera_processes_detect_each_cameras_frames_and_agree_with_hrc_sim() {
    let _g = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let out = tmp("rendered");
    let launch = root().join("launch/launch/two_cameras.toml");
    let scenario = root().join("launch/scenarios/two_cameras.toml");
    let s = finish(start_launch(Some(&launch), &out, "rendered", 16.0));
    let m = &s["metrics"];
    assert_eq!(m["limit_violations"], 0, "{s:#}");
    // Each camera's detections numbered on their own topic: none lost.
    assert_eq!(s["sequence_gaps"], 0, "{s:#}");
    for p in [
        "sim_robot",
        "camera0",
        "camera1",
        "perception",
        "planner",
        "robot_bridge",
    ] {
        assert_eq!(s["restarts"][p], 0, "{s:#}");
    }
    // The robot never closed in on the hand at the flange (the hand may sweep into a robot at
    // rest: evasion is off since the body model).
    assert_eq!(m["flange"]["robot_caused"], 0, "{s:#}");

    // Each camera process detected the marker in its own camera's frames and kept up.
    let mut observations = 0;
    for cam in ["camera0", "camera1"] {
        let log = std::fs::read_to_string(out.join(format!("{cam}.log"))).unwrap();
        let line = log
            .lines()
            .find(|l| l.contains("camera path"))
            .unwrap_or_else(|| panic!("no camera path report in {log}"));
        let (frames, seen) = (
            number_after(line, "frames: "),
            number_after(line, "observations: "),
        );
        let skipped = number_after(line, "skipped=");
        eprintln!("{cam}: {line}");
        assert!(frames > 300, "{line}");
        assert!(seen > 100, "{line}");
        assert!(skipped * 20 <= frames, "{cam} fell behind: {line}");
        observations += seen;
    }
    let rec = Recording::load(&out.join("run.mcap")).unwrap();
    for k in 0..2 {
        assert!(
            rec.markers.iter().filter(|m| m.rec.camera == k).count() > 100,
            "camera {k}'s detections recorded"
        );
    }
    // The estimates say both cameras saw the hand.
    assert!(
        rec.obstacles.iter().any(|o| o.rec.cameras == [0, 1]),
        "no estimate fused both cameras"
    );

    // Agreement with the lockstep simulation of the same scenario (same seeds, the same
    // renderer and detector): the hand tracked as well, the robot as safe.
    let o = hrc()
        .args(["sim", "--json", "--scenario"])
        .arg(&scenario)
        .output()
        .unwrap();
    assert!(o.status.success());
    let sim: Value = serde_json::from_slice(&o.stdout).unwrap();
    let (up, lock) = (&m["tracking"]["hand"], &sim["tracking"]["hand"]);
    let f = |v: &Value, k: &str| v[k].as_f64().unwrap_or_else(|| panic!("{k}: {v}"));
    eprintln!("tracking: up {up} · sim {lock}");
    assert!(f(lock, "coverage_pct") >= 99.0, "{lock}");
    // The processes' estimates are older (real latency, two cores shared by two renderers and
    // two detectors), so a little less is valid and the error a little larger.
    assert!(
        (f(up, "coverage_pct") - f(lock, "coverage_pct")).abs() < 4.0,
        "coverage: up {up} vs sim {lock}"
    );
    assert!(
        (f(up, "error_p95_m") - f(lock, "error_p95_m")).abs() < 0.01,
        "p95: up {up} vs sim {lock}"
    );
    assert!(f(up, "longest_gap_s") < 0.5, "{up}");
    assert_eq!(sim["flange"]["robot_caused"], 0);
    assert_eq!(sim["limit_violations"], 0);

    // Camera frames in the recording, rate-limited (the launch file's default 2 a second), as
    // PNG of the camera's size, each with the calibration of the scenario's intrinsics.
    {
        use foxglove::Decode;
        let sc = sim_robot::scenario::Scenario::load(&scenario).unwrap();
        let k = sc.cell.camera.intrinsics;
        let bytes = std::fs::read(out.join("run.mcap")).unwrap();
        let (mut images, mut calibrations) = (Vec::new(), 0);
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            match m.channel.topic.as_str() {
                "/camera/image" => images.push((
                    m.log_time,
                    foxglove::messages::CompressedImage::decode(&m.data[..]).unwrap(),
                )),
                "/camera/calibration" => {
                    let c = foxglove::messages::CameraCalibration::decode(&m.data[..]).unwrap();
                    assert_eq!(
                        (c.width, c.height, c.k[0], c.k[2]),
                        (k.width, k.height, k.fx, k.cx)
                    );
                    assert_eq!(c.frame_id, "camera");
                    calibrations += 1;
                }
                _ => {}
            }
        }
        assert!(
            images.len() >= 10 && images.len() <= 2 * 16 + 2,
            "{} frames",
            images.len()
        );
        assert_eq!(calibrations, images.len());
        assert!(
            images.windows(2).all(|w| w[1].0 - w[0].0 >= 450_000_000),
            "at most 2 a second"
        );
        let (_, img) = &images[images.len() / 2];
        assert_eq!(img.format, "png");
        let dec = png::Decoder::new(std::io::Cursor::new(img.data.to_vec()));
        let info = dec.read_info().unwrap();
        assert_eq!((info.info().width, info.info().height), (k.width, k.height));
    }

    // Every recorded marker is one of those detections, and the track follows the true hand.
    assert_eq!(rec.markers.len() as u64, observations);
    let mut err = Vec::new();
    for o in rec.obstacles.iter().filter(|o| o.rec.status == "valid") {
        let i = rec.truth.partition_point(|t| t.log_time < o.log_time);
        if let Some(h) = rec.truth.get(i).and_then(|t| t.rec.hand) {
            let d: f64 = (0..3)
                .map(|k| (o.rec.mean[k] - h[k]).powi(2))
                .sum::<f64>()
                .sqrt();
            err.push(d);
        }
    }
    assert!(err.len() > 100, "{} valid estimates", err.len());
    err.sort_by(f64::total_cmp);
    let med = err[err.len() / 2];
    eprintln!(
        "pipeline track error: median {:.1} mm over {}",
        med * 1e3,
        err.len()
    );
    assert!(med < 0.015, "median track error {med}");
}

#[test]
fn the_soak_script_reports_the_run_beside_the_machine_floor() {
    let _g = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let out = tmp("soak");
    let script = root().join("launch/soak.sh");
    let o = Command::new("bash")
        .arg(&script)
        .arg("4")
        .arg(root().join("launch/launch/default.toml"))
        .args(["0", "--prefix", &prefix("soak")])
        .env("HRC", env!("CARGO_BIN_EXE_hrc"))
        .env("OUT", &out)
        .env("NO_COLOR", "1")
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{text}\n{err}");
    // The run's own profile, from its recording: 4 s of 1 kHz cycles.
    assert!(number_after(&text, "deadline): n ") > 2000, "{text}");
    assert!(text.contains("\"steal_pct\""), "{text}");
    assert!(out.join("run.mcap").is_file() && out.join("summary.json").is_file());
    let have_cyclictest = Command::new("cyclictest").arg("--help").output().is_ok();
    if have_cyclictest || std::env::var_os("HRC_REQUIRE_CYCLICTEST").is_some() {
        // The floor over the same window: about one wake-up per millisecond of the run.
        let n = number_after(&text, "machine floor (cyclictest, 1 ms deadlines): n ");
        assert!((2000..=4100).contains(&n), "{text}");
    } else {
        assert!(err.contains("cyclictest not found"), "{err}");
    }
    // Bad arguments are refused before anything starts.
    let default = root().join("launch/launch/default.toml");
    let missing = root().join("launch/launch/no_such.toml");
    for (args, field) in [
        (["2.5".as_ref(), default.as_os_str()], "SECONDS"),
        (["4".as_ref(), missing.as_os_str()], "LAUNCH.toml"),
    ] {
        let o = Command::new("bash")
            .arg(&script)
            .args(args)
            .env("HRC", env!("CARGO_BIN_EXE_hrc"))
            .env("OUT", out.join("refused"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(field), "{args:?}: {err}");
        assert!(!out.join("refused").exists());
    }
}

#[test]
fn run_sh_uses_the_built_binary_and_stops_in_order_on_sigint() {
    let _g = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let out = tmp("run_sh");
    let _ = std::fs::remove_dir_all(&out);
    // A `cargo` that fails first on the PATH: the script must not build when the binary is there.
    let bin = tmp("run_sh_bin");
    let fake = bin.join("cargo");
    std::fs::write(&fake, "#!/bin/sh\necho cargo must not run >&2\nexit 1\n").unwrap();
    std::fs::set_permissions(&fake, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
    let path = format!(
        "{}:{}",
        bin.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let child = Command::new("bash")
        .arg(root().join("launch/run.sh"))
        .arg(root().join("launch/scenarios/demo.toml"))
        .arg(prefix("runsh"))
        .env("HRC", env!("CARGO_BIN_EXE_hrc"))
        .env("HRC_OUT", &out)
        .env("PATH", path)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Mid-run (the demo's hand is in the cell), interrupt the script alone.
    std::thread::sleep(Duration::from_secs(4));
    signal(child.id(), "-INT");
    let o = child.wait_with_output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{text}\n{err}");
    assert!(
        !text.contains("Compiling") && !err.contains("Compiling"),
        "{err}"
    );
    assert!(!err.contains("did not stop"), "{err}");
    // The recorder, stopped last, closed a complete file holding the robot's last states.
    assert!(!out.join("run.mcap.part").exists());
    let rec = Recording::load(&out.join("run.mcap")).unwrap();
    assert!(!rec.states.is_empty());
    // The bridge stopped before the cell, and the planner before the bridge: the last bridge
    // state was written after the last setpoint.
    let last_sp = rec.setpoints.last().unwrap().log_time;
    let last_state = rec.states.last().unwrap().log_time;
    assert!(last_state > last_sp, "{last_state} vs {last_sp}");
    let v = flange_speed_at_end(&rec);
    assert!(
        v < 0.005,
        "the flange moved at {v} m/s when the cell stopped"
    );
}
