//! Two machines on one (`docs/pipeline.md`, "Two machines"): a network namespace joined to this
//! one by a veth pair is the vision PC — perception and its gateway, on a prefix of their own,
//! with a clock emulated 3 s ahead — and this namespace the control PC: the simulated cell (its
//! robot and its camera), planner, bridge and the other gateway. One run agrees with `hrc sim`
//! as the one-host run does; in a second the link goes down for 1.5 s mid-run: the robot comes to
//! rest within its limits on the bridge's stale-estimate watchdog and resumes by itself when the
//! estimates return, with no process restarted. Needs root (network namespaces): skipped
//! without it unless `HRC_REQUIRE_NETNS` is set (CI sets it).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use launch::ops::recording::reader::Recording;
use serde_json::Value;

use crate::common::free_port;

fn hrc() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_hrc"));
    c.env("NO_COLOR", "1");
    c
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).to_path_buf()
}

fn ip(args: &[&str]) -> bool {
    Command::new("ip")
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// The vision PC's namespace and the veth pair; removed on drop.
struct Net {
    ns: String,
    host_if: String,
    peer_if: String,
    host_ip: String,
}

impl Net {
    fn new() -> Option<Self> {
        let id = std::process::id() % 100_000;
        let octet = 20 + std::process::id() % 200;
        let n = Net {
            ns: format!("hrcv{id}"),
            host_if: format!("hrch{id}"),
            peer_if: format!("hrcp{id}"),
            host_ip: format!("10.77.{octet}.1"),
        };
        let peer_ip = format!("10.77.{octet}.2/24");
        let ok = ip(&["netns", "add", &n.ns])
            && ip(&[
                "link", "add", &n.host_if, "type", "veth", "peer", "name", &n.peer_if,
            ])
            && ip(&["link", "set", &n.peer_if, "netns", &n.ns])
            && ip(&[
                "addr",
                "add",
                &format!("{}/24", n.host_ip),
                "dev",
                &n.host_if,
            ])
            && ip(&["link", "set", &n.host_if, "up"])
            && n.exec_ip(&["addr", "add", &peer_ip, "dev", &n.peer_if])
            && n.exec_ip(&["link", "set", &n.peer_if, "up"])
            && n.exec_ip(&["link", "set", "lo", "up"]);
        ok.then_some(n)
    }

    fn exec_ip(&self, args: &[&str]) -> bool {
        let mut a = vec!["netns", "exec", &self.ns, "ip"];
        a.extend_from_slice(args);
        ip(&a)
    }

    fn link(&self, up: bool) {
        assert!(self.exec_ip(&["link", "set", &self.peer_if, if up { "up" } else { "down" }]));
    }
}

impl Drop for Net {
    fn drop(&mut self) {
        ip(&["link", "del", &self.host_if]);
        ip(&["netns", "del", &self.ns]);
    }
}

/// The launch files and configs of both machines in `dir`.
fn layout(dir: &Path, net: &Net, port: u16, tag: &str) -> (PathBuf, PathBuf) {
    let scenario = root().join("scenarios/demo.toml");
    let cell = dir.join("cell.toml");
    let o = hrc()
        .args(["cell", "--scenario"])
        .arg(&scenario)
        .output()
        .unwrap();
    assert!(o.status.success());
    std::fs::write(&cell, &o.stdout).unwrap();
    let key = format!("hrc2m{tag}{}", std::process::id());
    std::fs::write(
        dir.join("gw_control.toml"),
        format!(
            "key_prefix = \"{key}\"\n[zenoh]\nlisten = [\"tcp/{}:{port}\"]\n\
             [[forward]]\ntopic = \"perception/obstacle\"\ndirection = \"from-zenoh\"\n\
             [[forward]]\ntopic = \"camera/markers\"\ndirection = \"to-zenoh\"\n",
            net.host_ip
        ),
    )
    .unwrap();
    std::fs::write(
        dir.join("gw_vision.toml"),
        format!(
            "key_prefix = \"{key}\"\nemulate_clock_offset_s = 3.0\n[zenoh]\n\
             connect = [\"tcp/{}:{port}\"]\n\
             [[forward]]\ntopic = \"perception/obstacle\"\ndirection = \"to-zenoh\"\n\
             [[forward]]\ntopic = \"camera/markers\"\ndirection = \"from-zenoh\"\n",
            net.host_ip
        ),
    )
    .unwrap();
    let control = std::fs::read_to_string(root().join("launch/two_pc_control.toml"))
        .unwrap()
        .replace("../scenarios/demo.toml", &scenario.display().to_string())
        .replace("../config/gateway_control.toml", "gw_control.toml");
    let vision = std::fs::read_to_string(root().join("launch/two_pc_vision.toml"))
        .unwrap()
        .replace("../cells/bench.toml", "cell.toml")
        .replace("../config/gateway_vision.toml", "gw_vision.toml");
    let (c, v) = (dir.join("control.toml"), dir.join("vision.toml"));
    std::fs::write(&c, control).unwrap();
    std::fs::write(&v, vision).unwrap();
    (c, v)
}

fn up(launch: &Path, prefix: &str, out: &Path, ns: Option<&str>, duration: &str) -> Child {
    let exe = env!("CARGO_BIN_EXE_hrc");
    let mut c = match ns {
        Some(ns) => {
            let mut c = Command::new("ip");
            c.args(["netns", "exec", ns, exe]);
            c
        }
        None => Command::new(exe),
    };
    c.env("NO_COLOR", "1")
        .arg("up")
        .arg(launch)
        .args([
            "--prefix",
            prefix,
            "--live",
            "off",
            "--after",
            "exit",
            "--duration",
            duration,
        ])
        .arg("--out")
        .arg(out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn summary(c: Child) -> Value {
    let o = c.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "hrc up failed: {err}");
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("summary: {e}\n{err}"))
}

fn stop(mut c: Child) -> String {
    let _ = Command::new("kill")
        .args(["-INT", &c.id().to_string()])
        .status();
    let t0 = Instant::now();
    while c.try_wait().unwrap().is_none() {
        if t0.elapsed() > Duration::from_secs(15) {
            let _ = c.kill();
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let o = c.wait_with_output().unwrap();
    String::from_utf8_lossy(&o.stderr).to_string()
}

#[test]
fn perception_on_a_second_machine_drives_the_robot_and_a_cut_link_stops_and_resumes_it() {
    let Some(net) = Net::new() else {
        assert!(
            std::env::var_os("HRC_REQUIRE_NETNS").is_none(),
            "HRC_REQUIRE_NETNS is set but no network namespace could be made (root needed)"
        );
        eprintln!("skipped: no network namespaces here (root needed)");
        return;
    };
    let dir = std::env::temp_dir().join(format!("hrc_2m_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let pid = std::process::id();
    let sim = {
        let o = hrc()
            .args(["sim", "--json", "--scenario"])
            .arg(root().join("scenarios/demo.toml"))
            .output()
            .unwrap();
        assert!(o.status.success());
        serde_json::from_slice::<Value>(&o.stdout).unwrap()
    };
    let f = |v: &Value, k: &str| v[k].as_f64().unwrap_or_else(|| panic!("{k}: {v}"));

    for cut in [false, true] {
        let tag = if cut { "cut" } else { "ok" };
        let (control, vision) = layout(&dir, &net, free_port(), tag);
        let vis = up(
            &vision,
            &format!("hrc2mv{tag}{pid}"),
            &dir.join(format!("vision_{tag}")),
            Some(&net.ns),
            "60",
        );
        std::thread::sleep(Duration::from_millis(1500));
        let ctl = up(
            &control,
            &format!("hrc2mc{tag}{pid}"),
            &dir.join(format!("control_{tag}")),
            None,
            "40",
        );
        let t0 = Instant::now();
        let mut cut_at = None;
        if cut {
            // A slow link first: the vision PC's gateway stalls for 0.8 s (SIGSTOP), then
            // delivers what it held — estimates computed before and during the stall, which the
            // control PC's gateway must drop as stale instead of passing them on as fresh.
            std::thread::sleep(Duration::from_secs(3));
            let gw = crate::pipeline::pid_of(&dir.join(format!("vision_{tag}")), "gateway");
            crate::pipeline::signal(gw, "-STOP");
            std::thread::sleep(Duration::from_millis(800));
            crate::pipeline::signal(gw, "-CONT");
            // Well into the run: the link goes down.
            std::thread::sleep(Duration::from_millis(1200));
            net.link(false);
            cut_at = Some(t0.elapsed());
            std::thread::sleep(Duration::from_millis(1500));
            net.link(true);
        }
        let s = summary(ctl);
        let vlog = stop(vis);
        let m = &s["metrics"];
        eprintln!("{tag}: {}", serde_json::to_string(m).unwrap());
        assert_eq!(m["limit_violations"], 0, "{s:#}");
        assert_eq!(m["completed"], true, "{s:#}\n{vlog}");
        for p in ["sim_robot", "gateway", "planner", "robot_bridge"] {
            assert_eq!(s["restarts"][p], 0, "{p} restarted: {s:#}");
        }
        let rec = Recording::load(&dir.join(format!("control_{tag}/run.mcap"))).unwrap();
        // The estimates came across, on this host's clock: each inherits its frame's capture
        // stamp, which went to the vision PC (3 s ahead) and back; it must land at or a little
        // before the frame's original stamp, never after it (that would make it look fresher).
        assert!(
            rec.obstacles.len() > 300,
            "{} estimates",
            rec.obstacles.len()
        );
        let mut frames: Vec<u64> = rec
            .markers
            .iter()
            .map(|m| m.rec.header.stamps_ns.capture)
            .collect();
        frames.sort_unstable();
        let mut checked = 0;
        for o in &rec.obstacles {
            let c = o.rec.header.stamps_ns.capture;
            if c == 0 {
                continue;
            }
            let i = frames.partition_point(|&f| f < c);
            let f0 = frames.get(i).copied().unwrap_or(u64::MAX);
            assert!(
                f0 - c <= 5_000_000,
                "an estimate's capture stamp {c} is not its frame's ({f0}) moved back by a bound"
            );
            checked += 1;
        }
        assert!(checked > 30, "{checked} estimates from frames");
        // No estimate reached the control PC older than the gateway's max_age_s (0.1 s) plus
        // the recorder's own delay: its time against its arrival on the recorder's clock.
        let wall_minus_mono: i128 = rec.metadata["wall_minus_monotonic_ns"].parse().unwrap();
        let oldest = rec
            .obstacles
            .iter()
            .filter(|o| o.rec.time_s > 0.0)
            .map(|o| o.log_time as i128 - wall_minus_mono - (o.rec.time_s * 1e9) as i128)
            .max()
            .unwrap();
        eprintln!(
            "{tag}: the oldest estimate on arrival: {:.1} ms",
            oldest as f64 / 1e6
        );
        assert!(
            oldest < 130_000_000,
            "an estimate {oldest} ns old reached the control PC"
        );
        if !cut {
            // As the one-host run: the same encounters, the minimum distance within 2 cm
            // nearer to 5 cm farther (the estimates are older than the lockstep's).
            assert_eq!(m["encounters"], sim["encounters"], "{m} vs {sim}");
            let dd = f(m, "min_distance_m") - f(&sim, "min_distance_m");
            assert!((-0.02..0.05).contains(&dd), "min distance: {m} vs {sim}");
            // `hrc profile` over both machines: the stamps made on the vision PC are on the
            // control PC's clock, so the spans from the exposure to the command hold.
            let p = launch::ops::profile::profile(&rec);
            eprintln!("{}", launch::ops::profile::table(&p));
            for (from, to) in [("capture", "bridge_out"), ("perception_out", "bridge_out")] {
                let s = p
                    .spans
                    .iter()
                    .find(|s| s.from == from && s.to == to)
                    .unwrap();
                let n = s.latency.map_or(0, |l| l.n);
                assert!(n > 30, "{from} → {to}: {n} samples");
                // On one clock: tens of ms (42 ms measured), nowhere near the 3 s offset.
                let p50 = s.latency.unwrap().p50_us;
                assert!(p50 < 200_000.0, "{from} → {to}: p50 {p50} µs");
            }
            continue;
        }
        // While the link is down the control PC holds the last estimate; its track does not
        // count as valid once its frame is older than the tracker's valid age, so no valid
        // track is the hand of seconds ago.
        let hand = &m["tracking"]["hand"];
        assert!(f(hand, "error_max_m") < 0.15, "{hand}");
        // The cut: a hole in the estimates of about the cut's length, the bridge's watchdog
        // (mode 2) bringing the commanded motion to rest during it, and motion again after.
        let times: Vec<u64> = rec.obstacles.iter().map(|o| o.log_time).collect();
        let (gap_at, gap) = times
            .windows(2)
            .map(|w| (w[0], w[1] - w[0]))
            .max_by_key(|(_, g)| *g)
            .unwrap();
        eprintln!(
            "longest hole in the estimates: {:.2} s (cut at {cut_at:?})",
            gap as f64 * 1e-9
        );
        assert!(gap > 1_000_000_000, "the cut left no hole: {gap} ns");
        let during: Vec<_> = rec
            .states
            .iter()
            .filter(|st| st.log_time > gap_at && st.log_time < gap_at + gap)
            .collect();
        assert!(
            during.iter().any(|st| st.rec.mode == 2),
            "no stale-estimate stop"
        );
        let speed =
            |st: &&launch::ops::recording::reader::At<launch::ops::recording::schema::StateRec>| {
                st.rec
                    .command_velocity
                    .iter()
                    .map(|v| v * v)
                    .sum::<f64>()
                    .sqrt()
            };
        let rest = during
            .iter()
            .filter(|st| st.log_time > gap_at + 1_200_000_000)
            .map(speed)
            .fold(0.0, f64::max);
        assert!(rest < 1e-3, "still moving {rest} m/s late in the cut");
        let after = rec
            .states
            .iter()
            .filter(|st| st.log_time > gap_at + gap + 500_000_000)
            .map(|st| speed(&st))
            .fold(0.0, f64::max);
        assert!(after > 0.02, "the robot never resumed ({after} m/s)");
    }
    std::fs::remove_dir_all(&dir).ok();
}
