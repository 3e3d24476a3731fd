//! The `hrc plan` command as a user runs it.

use std::path::{Path, PathBuf};
use std::process::Command;

fn hrc() -> Command {
    Command::new(env!("CARGO_BIN_EXE_hrc"))
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("hrc-cli-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

#[test]
fn default_plan_writes_the_figure6_trajectory() {
    let out = tmp("default.csv");
    let st = hrc().args(["plan", "--out"]).arg(&out).status().unwrap();
    assert!(st.success());
    let csv = std::fs::read_to_string(&out).unwrap();
    let mut lines = csv.lines();
    assert!(lines.next().unwrap().starts_with("t,x,y,z,alpha,state"));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').take(6).map(|v| v.parse().unwrap()).collect())
        .collect();
    assert!(rows.len() > 5000);
    let last = rows.last().unwrap();
    // Ends on the goal, the last control point of the Figure 6 task.
    assert!(
        (last[1] - 0.40).abs() < 1e-6
            && (last[2] - 0.30).abs() < 1e-6
            && (last[3] - 0.30).abs() < 1e-6
    );
    assert!(
        rows.iter().all(|r| r[4] == 1.0),
        "no obstacle: full speed throughout"
    );
}

#[test]
fn an_obstacle_on_the_command_line_slows_the_robot() {
    let out = tmp("obstacle.csv");
    let st = hrc()
        .args(["plan", "--xi", "0", "--obstacle", "0.55,0.0,0.40", "--out"])
        .arg(&out)
        .status()
        .unwrap();
    assert!(st.success());
    let csv = std::fs::read_to_string(&out).unwrap();
    let min_alpha = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(4).unwrap().parse::<f64>().unwrap())
        .fold(1.0, f64::min);
    assert!(min_alpha < 0.5, "{min_alpha}");
}

#[test]
fn bad_task_files_fail_naming_the_field_and_write_nothing() {
    let cases = [
        (
            "[task]\npass_time_s = 2\ncontrol_points = [[0.4,-0.3,0.3],[0.5,-0.1,0.3],[0.5,0.1,0.3]]\n",
            "task.control_points",
        ),
        (
            "[task]\npass_time_s = 2\ncontrol_points = [[0.4,-0.3,0.3],[0.5,-0.1,0.3],[0.5,0.1,0.3],[0.4,0.3,0.3]]\n[planner]\nxi = 2.0\n",
            "planner.xi",
        ),
        (
            "[task]\npass_time_s = 2\ncontrol_points = [[0.4,-0.3,0.3],[0.5,-0.1,0.3],[0.5,0.1,0.3],[0.4,0.3,0.3]]\n[planner.interior]\nm = 5\nb = 60\nk = -1\n",
            "planner.interior.k",
        ),
        ("[task]\npass_tme_s = 2\n", "pass_tme_s"),
        (
            "[task]\npass_time_s = 2\ncontrol_points = [[0.4,-0.3,0.3],[0.5,-0.1,0.3],[0.5,0.1,0.3],[0.4,0.3,0.3]]\n[obstacle]\nfrom = [0, 0, 0]\nsigma_m = -1\n",
            "obstacle.sigma_m",
        ),
    ];
    for (i, (text, field)) in cases.iter().enumerate() {
        let task = tmp(&format!("bad{i}.toml"));
        std::fs::write(&task, text).unwrap();
        let out = tmp(&format!("bad{i}.csv"));
        let o = hrc()
            .args(["plan", "--task"])
            .arg(&task)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(!o.status.success(), "case {i} should fail");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains(field),
            "case {i}: `{err}` does not name {field}"
        );
        assert!(!out.exists(), "case {i}: nothing may be written");
    }
    let o = hrc().args(["plan", "--obstacle", "1,2"]).output().unwrap();
    assert!(!o.status.success());
}

#[test]
fn bad_bridge_configurations_are_refused_naming_the_field() {
    // A watchdog that never fires, a connect timeout that makes no sense: refused before the
    // bridge opens anything, with the field named and a non-zero exit.
    let dir = tmp("bad-bridge");
    std::fs::create_dir_all(&dir).unwrap();
    for (i, (text, field)) in [
        (
            "[bridge]\nsetpoint_timeout_s = 1e9\n",
            "bridge.setpoint_timeout_s",
        ),
        (
            "[bridge]\nobstacle_timeout_s = 0\n",
            "bridge.obstacle_timeout_s",
        ),
        ("connect_timeout_s = -1\n", "connect_timeout_s"),
        // The limit is named, with its value.
        (
            "[bridge.limits]\nv_max = 5.0\na_max = 6.5\nj_max = 1500.0\n",
            "bridge.limits.v_max must be in (0, 0.85] m/s ((",
        ),
    ]
    .into_iter()
    .enumerate()
    {
        let f = dir.join(format!("bridge{i}.toml"));
        std::fs::write(&f, text).unwrap();
        let o = hrc()
            .args(["node", "robot_bridge", "--prefix"])
            .arg(format!("hrc-cli-bad-bridge-{}-{i}", std::process::id()))
            .arg("--config")
            .arg(&f)
            .output()
            .unwrap();
        assert!(!o.status.success(), "case {i}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains(field),
            "case {i}: `{err}` does not name {field}"
        );
    }
}

#[test]
fn up_with_an_invalid_scenario_is_refused_and_writes_nothing() {
    let dir = tmp("bad-up");
    std::fs::create_dir_all(&dir).unwrap();
    let good =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/demo.toml"))
            .unwrap();
    std::fs::write(
        dir.join("bad.toml"),
        good.replace("pass_time_s = 3.5", "pass_time_s = -3.5"),
    )
    .unwrap();
    std::fs::write(
        dir.join("launch.toml"),
        "scenario = \"bad.toml\"\n[[process]]\nname = \"sim_robot\"\n",
    )
    .unwrap();
    let out = dir.join("run");
    let o = hrc()
        .arg("up")
        .arg(dir.join("launch.toml"))
        .args([
            "--prefix",
            &format!("hrc-cli-bad-up-{}", std::process::id()),
        ])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("task.pass_time_s"), "{err}");
    assert!(!out.exists(), "a refused run left {}", out.display());
}

#[test]
fn up_without_a_process_for_a_rendered_camera_or_with_one_too_many_is_refused() {
    let dir = tmp("cams-up");
    std::fs::create_dir_all(&dir).unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let two = root.join("scenarios/two_cameras.toml");
    let demo = root.join("scenarios/demo.toml");
    let cases: [(&Path, &[&str], &str); 2] = [
        // Camera 1 renders and nobody detects in its frames.
        (
            &two,
            &["sim_robot"],
            "extra_cameras[0] renders frames, but the launch file starts no camera1",
        ),
        // The demo's cell has one camera.
        (
            &demo,
            &["sim_robot", "camera1"],
            "\"camera1\" is camera 1, but the cell has 1 camera",
        ),
    ];
    for (scenario, processes, said) in cases {
        let list: Vec<String> = processes
            .iter()
            .map(|p| format!("[[process]]\nname = \"{p}\"\n"))
            .collect();
        std::fs::write(
            dir.join("launch.toml"),
            format!(
                "scenario = {:?}\n{}",
                scenario.display().to_string(),
                list.concat()
            ),
        )
        .unwrap();
        let out = dir.join("run");
        let o = hrc()
            .arg("up")
            .arg(dir.join("launch.toml"))
            .args(["--prefix", &format!("hrc-cli-cams-{}", std::process::id())])
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(!o.status.success());
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(said), "{err}");
        assert!(!out.exists(), "a refused run left {}", out.display());
    }
}

#[test]
fn up_into_a_folder_that_holds_a_recording_is_refused_and_writes_nothing() {
    let out = tmp("up-twice");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("run.mcap"), b"an earlier run").unwrap();
    let o = hrc()
        .args([
            "up",
            "--prefix",
            &format!("hrc-cli-up-twice-{}", std::process::id()),
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("already holds a recording"), "{err}");
    let left: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .flatten()
        .map(|e| e.file_name())
        .collect();
    assert_eq!(left, ["run.mcap"], "nothing written beside it");
    assert_eq!(
        std::fs::read(out.join("run.mcap")).unwrap(),
        b"an earlier run"
    );
}

#[test]
fn durations_take_seconds_or_a_unit_and_a_bad_one_is_named() {
    for (args, flag) in [
        (vec!["up", "--duration", "2x"], "--duration"),
        (vec!["record", "--scene-period=-1"], "--scene-period"),
        (vec!["replay", "x.mcap", "--wait", "soon"], "--wait"),
    ] {
        let o = hrc().args(&args).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(flag), "{args:?}: {err}");
    }
    let o = hrc().args(["up", "--duration", "2x"]).output().unwrap();
    assert!(String::from_utf8_lossy(&o.stderr).contains("15s, 50ms, 2m"));
    // A unit is as good as seconds: the planner open loop with a 5 ms period for 2 s.
    let o = hrc()
        .args(["plan", "--dt", "5ms", "--max-duration", "2s"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// `hrc` with `args`, stopped after 20 s (a read without end would hang): its status and
/// standard error.
fn run_bounded(args: &[&str]) -> (Option<i32>, String) {
    let mut c = hrc()
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let t = std::time::Instant::now();
    loop {
        if let Some(st) = c.try_wait().unwrap() {
            let mut err = String::new();
            std::io::Read::read_to_string(&mut c.stderr.take().unwrap(), &mut err).unwrap();
            return (st.code(), err);
        }
        if t.elapsed() > std::time::Duration::from_secs(20) {
            let _ = c.kill();
            let _ = c.wait();
            return (None, format!("{args:?} still running after 20 s"));
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

#[test]
fn huge_numbers_devices_and_corrupt_files_are_refused_with_a_named_error_never_a_panic() {
    // Exit 1 with a message naming the field: never 101 (a panic), 134 (an abort) or a hang.
    let launch = tmp("huge_timeout.toml");
    std::fs::write(
        &launch,
        "stop_timeout_s = 1e308\n[[process]]\nname = \"planner\"\n",
    )
    .unwrap();
    let mcap = {
        // A small real recording, then its header's length flipped, and a chunk length huge.
        let out = tmp("corrupt_src.mcap");
        let o = hrc().args(["sim", "--mcap"]).arg(&out).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        std::fs::read(&out).unwrap()
    };
    let mut flipped = mcap.clone();
    for b in &mut flipped[9..40] {
        *b ^= 0xff;
    }
    let flipped_path = tmp("flipped.mcap");
    std::fs::write(&flipped_path, &flipped).unwrap();
    let empty = tmp("empty.mcap.part");
    std::fs::write(&empty, b"").unwrap();
    let noise = tmp("noise.mcap.part");
    std::fs::write(
        &noise,
        (0..200u32)
            .map(|i| (i * 37 % 251) as u8)
            .collect::<Vec<_>>(),
    )
    .unwrap();
    let s = |p: &Path| p.display().to_string();
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec!["up".into(), s(&launch), "--out".into(), s(&tmp("huge_out"))],
            "stop_timeout_s",
        ),
        (
            vec![
                "replay".into(),
                "x.mcap".into(),
                "--wait".into(),
                "1e20".into(),
            ],
            "--wait",
        ),
        (
            vec![
                "replay".into(),
                "x.mcap".into(),
                "--speed".into(),
                "1e-308".into(),
            ],
            "speed must be in",
        ),
        (
            vec!["up".into(), "--duration".into(), "1e300".into()],
            "--duration",
        ),
        (
            vec![
                "eval".into(),
                "--xi".into(),
                "-1".into(),
                "--controller".into(),
                "bspline-hmm".into(),
            ],
            "--xi",
        ),
        (
            vec!["plan".into(), "--dt".into(), "-1".into()],
            "not negative",
        ),
        (
            vec![
                "node".into(),
                "planner".into(),
                "--config".into(),
                "/dev/zero".into(),
                "--prefix".into(),
                format!("hrc-cli-zero-{}", std::process::id()),
            ],
            "not a regular file",
        ),
        (
            vec!["sim".into(), "--scenario".into(), "/dev/zero".into()],
            "not a regular file",
        ),
        (vec!["up".into(), "/dev/zero".into()], "not a regular file"),
        (
            vec!["params".into(), "--config".into(), "/dev/zero".into()],
            "not a regular file",
        ),
        (
            vec!["tune".into(), "--grid".into(), "/dev/zero".into()],
            "not a regular file",
        ),
        (
            vec!["plan".into(), "--task".into(), "/dev/zero".into()],
            "not a regular file",
        ),
        (vec!["profile".into(), s(&flipped_path)], "claims"),
        (
            vec![
                "replay".into(),
                s(&flipped_path),
                "--serve".into(),
                "127.0.0.1:0".into(),
            ],
            "claims",
        ),
        (
            vec!["record".into(), "--recover".into(), s(&empty)],
            "not an MCAP file",
        ),
        (
            vec!["record".into(), "--recover".into(), s(&noise)],
            "not an MCAP file",
        ),
    ];
    for (args, says) in &cases {
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        let (code, err) = run_bounded(&a);
        assert!(
            matches!(code, Some(1) | Some(2)) && err.contains(says),
            "{a:?}: exit {code:?}, expected 1 or 2 and `{says}`: {err}"
        );
        assert!(!err.contains("unexpected argument '-1'"), "{a:?}: {err}");
    }
    assert!(
        !tmp("huge_out").exists(),
        "the refused run wrote its folder"
    );
    assert!(!noise.with_extension("").exists() && !tmp("noise.mcap.recovering").exists());
}

#[test]
fn params_say_their_units() {
    let o = hrc().arg("params").output().unwrap();
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success());
    for unit in [
        "d_min 0.5 σ",
        "d_cut 6 σ",
        "m 5.00 kg",
        "N·s/m",
        "N/m",
        "chi 42.855 N",
    ] {
        assert!(s.contains(unit), "`{unit}` missing: {s}");
    }
}
