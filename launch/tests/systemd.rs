//! The systemd services as a control PC gets them (`launch/systemd/install.sh` into a scratch
//! root): every unit verifies clean and is sandboxed to an exposure of at most 5
//! (`systemd-analyze`), the real-robot install never starts the simulator, a reinstall keeps
//! the engineer's configs, and a process started by systemd says it is ready and feeds its
//! watchdog. `systemd-analyze` comes with Debian's `systemd` package (`.ci/run` installs it;
//! `HRC_REQUIRE_SYSTEMD_ANALYZE=1` makes its absence a failure).

use std::io::ErrorKind;
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const SERVICES: [&str; 7] = [
    "hrc-camera@1.service",
    "hrc-gateway.service",
    "hrc-perception.service",
    "hrc-planner.service",
    "hrc-recorder.service",
    "hrc-robot-bridge.service",
    "hrc-sim-robot.service",
];

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

fn scratch(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("hrc_systemd_{tag}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn analyze() -> Option<()> {
    let found = Command::new("systemd-analyze")
        .arg("--version")
        .stdout(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !found {
        assert!(
            std::env::var_os("HRC_REQUIRE_SYSTEMD_ANALYZE").is_none(),
            "systemd-analyze is required (apt install systemd)"
        );
        eprintln!("systemd-analyze not found: skipped");
    }
    found.then_some(())
}

/// `systemctl` is here (install.sh enables its units with it); skipped where it is not, unless
/// `HRC_REQUIRE_SYSTEMD_ANALYZE` asks for it.
fn systemctl() -> Option<()> {
    let found = Command::new("systemctl").arg("--version").output().is_ok();
    if !found {
        assert!(
            std::env::var_os("HRC_REQUIRE_SYSTEMD_ANALYZE").is_none(),
            "systemctl is required (apt install systemd)"
        );
        eprintln!("systemctl not found: skipped");
    }
    found.then_some(())
}

/// `install.sh --root ROOT ARGS…`; its output.
fn install(root: &Path, args: &[&str], binary: &Path) -> String {
    let out = install_output(root, args, binary);
    let text =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "install.sh failed: {text}");
    text
}

/// `install.sh --root ROOT --binary BINARY ARGS…` as it ran, refused or not.
fn install_output(root: &Path, args: &[&str], binary: &Path) -> std::process::Output {
    Command::new(repo().join("launch/systemd/install.sh"))
        .arg("--root")
        .arg(root)
        .arg("--binary")
        .arg(binary)
        .args(args)
        .output()
        .unwrap()
}

/// A stand-in in `dir` for an hrc built with the franka backend (the install checks for it).
fn fake_franka_binary(dir: &Path) -> PathBuf {
    let bin = dir.join("hrc-franka");
    std::fs::write(&bin, "#!/bin/sh\necho 'hrc 0.1.0 (features: franka)'\n").unwrap();
    let st = Command::new("chmod").arg("755").arg(&bin).status().unwrap();
    assert!(st.success());
    bin
}

fn units(root: &Path) -> PathBuf {
    root.join("etc/systemd/system")
}

#[test]
fn the_units_verify_clean_and_are_sandboxed_to_an_exposure_of_at_most_5() {
    if analyze().is_none() {
        return;
    }
    let root = scratch("verify");
    install(&root, &[], Path::new(env!("CARGO_BIN_EXE_hrc")));
    // systemd's own units (sysinit.target, …) for the dependency checks of `verify`.
    let own = root.join("usr/lib/systemd");
    std::fs::create_dir_all(&own).unwrap();
    let st = Command::new("cp")
        .args(["-r", "/usr/lib/systemd/system"])
        .arg(&own)
        .status()
        .unwrap();
    assert!(st.success());
    let dir = units(&root);
    let all: Vec<&str> = SERVICES.iter().copied().chain(["hrc.target"]).collect();
    let out = Command::new("systemd-analyze")
        .arg("verify")
        .arg(format!("--root={}", root.display()))
        .args(&all)
        .current_dir(&dir)
        .output()
        .unwrap();
    let said =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success() && said.trim().is_empty(),
        "systemd-analyze verify: {said}"
    );
    for unit in SERVICES {
        let out = Command::new("systemd-analyze")
            // The threshold is on systemd's internal scale, ten times the printed level.
            .args(["security", "--offline=true", "--threshold=50"])
            .arg(format!("--root={}", root.display()))
            .arg(unit)
            .current_dir(&dir)
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout).to_string();
        let level: f64 = text
            .lines()
            .find_map(|l| l.split("Overall exposure level for ").nth(1))
            .and_then(|l| l.split(": ").nth(1))
            .and_then(|l| l.split_whitespace().next())
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("{unit}: no exposure level in {text}"));
        eprintln!("{unit}: exposure {level}");
        assert!(
            level <= 5.0 && out.status.success(),
            "{unit}: {level}\n{text}"
        );
    }
    // Watchdog and real-time limits where the issue of each process lies.
    let dropin = std::fs::read_to_string(dir.join("hrc-.service.d/10-hardening.conf")).unwrap();
    for line in [
        "User=hrc",
        "Type=notify",
        "WatchdogSec=",
        "NoNewPrivileges=yes",
    ] {
        assert!(dropin.lines().any(|l| l.starts_with(line)), "{line}");
    }
    for unit in ["hrc-robot-bridge.service", "hrc-planner.service"] {
        let text = std::fs::read_to_string(dir.join(unit)).unwrap();
        for line in ["LimitRTPRIO=", "LimitMEMLOCK=infinity", "#CPUAffinity="] {
            assert!(text.lines().any(|l| l.starts_with(line)), "{unit}: {line}");
        }
    }
}

fn wants(root: &Path) -> Vec<String> {
    std::fs::read_dir(units(root).join("hrc.target.wants"))
        .map(|d| {
            d.map(|e| e.unwrap().file_name().to_string_lossy().to_string())
                .collect()
        })
        .unwrap_or_default()
}

#[test]
fn the_real_robot_install_keeps_the_simulator_from_starting_and_configs_are_kept() {
    if systemctl().is_none() {
        return;
    }
    let dir = scratch("install");
    let bin = fake_franka_binary(&dir);

    let sim = dir.join("sim");
    install(&sim, &[], Path::new(env!("CARGO_BIN_EXE_hrc")));
    assert_eq!(wants(&sim), ["hrc-sim-robot.service"]);
    // (Links point inside the root as seen from the target: not followed here.)
    let link = units(&sim).join("multi-user.target.wants/hrc.target");
    assert!(std::fs::symlink_metadata(&link).is_ok(), "{link:?}");

    // The simulated install: the demo scenario, and its cell as the processes' cell file.
    let cell = std::fs::read_to_string(sim.join("etc/hrc/cell.toml")).unwrap();
    assert!(
        cell.contains("[task]") && !cell.contains("[hand]"),
        "{cell}"
    );
    assert!(sim.join("etc/hrc/scenario.toml").exists());

    let real = dir.join("real");
    install(&real, &["--real-robot"], &bin);
    assert!(wants(&real).is_empty(), "{:?}", wants(&real));
    // The robot is configured with a cell file that holds no simulated person, and the
    // simulator is not installed at all.
    let cell = std::fs::read_to_string(real.join("etc/hrc/cell.toml")).unwrap();
    assert!(
        cell.contains("[task]") && !cell.contains("[hand]"),
        "{cell}"
    );
    assert!(!real.join("etc/hrc/scenario.toml").exists());
    assert!(!real.join("etc/hrc/sim_robot.toml").exists());
    assert!(!units(&real).join("hrc-sim-robot.service").exists());
    for unit in [
        "hrc-planner.service",
        "hrc-perception.service",
        "hrc-robot-bridge.service",
    ] {
        let u = std::fs::read_to_string(units(&real).join(unit)).unwrap();
        assert!(
            u.contains("--cell /etc/hrc/cell.toml") && !u.contains("scenario"),
            "{unit}: {u}"
        );
    }
    let bridge = std::fs::read_to_string(real.join("etc/hrc/robot_bridge.toml")).unwrap();
    assert!(
        bridge
            .lines()
            .any(|l| l.starts_with("backend = \"franka\""))
    );
    // Nothing else pulls the simulator in: the target wants only the common processes.
    let target = std::fs::read_to_string(units(&real).join("hrc.target")).unwrap();
    let want_line = target.lines().find(|l| l.starts_with("Wants=")).unwrap();
    assert!(!want_line.contains("sim-robot"), "{want_line}");

    // A simulated cell later turned into a real one: disabling the simulator removes it.
    let st = Command::new("systemctl")
        .arg(format!("--root={}", sim.display()))
        .args(["disable", "hrc-sim-robot.service"])
        .stderr(Stdio::null())
        .status()
        .unwrap();
    assert!(st.success());
    assert!(wants(&sim).is_empty());

    // A reinstall keeps an edited config.
    let cfg = real.join("etc/hrc/planner.toml");
    std::fs::write(&cfg, "# edited by hand\n").unwrap();
    let said = install(&real, &["--real-robot"], &bin);
    assert_eq!(std::fs::read_to_string(&cfg).unwrap(), "# edited by hand\n");
    assert!(said.contains("kept"), "{said}");

    // Without the franka backend the real-robot install refuses, naming the build.
    let out = install_output(
        &dir.join("refused"),
        &["--real-robot"],
        Path::new(env!("CARGO_BIN_EXE_hrc")),
    );
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--features franka"));
    assert!(
        !dir.join("refused/usr/local/bin/hrc").exists(),
        "nothing half-installed"
    );
}

/// The `Wants=` of an installed `hrc.target`, sorted.
fn target_wants(root: &Path) -> Vec<String> {
    let target = std::fs::read_to_string(units(root).join("hrc.target")).unwrap();
    let line = target.lines().find(|l| l.starts_with("Wants=")).unwrap();
    let mut w: Vec<String> = line["Wants=".len()..]
        .split_whitespace()
        .map(String::from)
        .collect();
    w.sort();
    w
}

#[test]
fn a_two_machine_install_puts_perception_and_the_cameras_on_one_pc_and_the_robot_on_the_other() {
    if systemctl().is_none() {
        return;
    }
    let dir = scratch("two_pc");
    let hrc = Path::new(env!("CARGO_BIN_EXE_hrc"));
    let shipped = |name: &str| std::fs::read_to_string(repo().join("launch/config").join(name));

    // The vision PC: perception, its gateway and a camera process per extra camera; no robot,
    // no planner, no recorder, no simulator.
    let vision = dir.join("vision");
    let said = install(&vision, &["--vision-pc", "--cameras", "3"], hrc);
    assert!(said.contains("cell.toml"), "tells to copy the cell: {said}");
    assert_eq!(
        target_wants(&vision),
        ["hrc-gateway.service", "hrc-perception.service"]
    );
    let mut enabled = wants(&vision);
    enabled.sort();
    assert_eq!(enabled, ["hrc-camera@1.service", "hrc-camera@2.service"]);
    for unit in [
        "hrc-planner.service",
        "hrc-robot-bridge.service",
        "hrc-recorder.service",
        "hrc-sim-robot.service",
    ] {
        assert!(
            !units(&vision).join(unit).exists(),
            "{unit} on the vision PC"
        );
    }
    let etc = vision.join("etc/hrc");
    assert_eq!(
        std::fs::read_to_string(etc.join("gateway.toml")).unwrap(),
        shipped("gateway_vision.toml").unwrap()
    );
    for k in [1, 2] {
        assert_eq!(
            std::fs::read_to_string(etc.join(format!("camera{k}.toml"))).unwrap(),
            shipped("camera.toml").unwrap()
        );
    }
    assert!(!etc.join("camera3.toml").exists() && !etc.join("planner.toml").exists());
    // The camera unit runs camera %i with its own config.
    let cam = std::fs::read_to_string(units(&vision).join("hrc-camera@.service")).unwrap();
    assert!(
        cam.contains("node camera --camera %i") && cam.contains("/etc/hrc/camera%i.toml"),
        "{cam}"
    );

    // The control PC: the robot's processes and the gateway, no perception of its own (a
    // second publisher of the estimate).
    let bin = fake_franka_binary(&dir);
    let control = dir.join("control");
    install(&control, &["--control-pc", "--real-robot"], &bin);
    assert_eq!(
        target_wants(&control),
        [
            "hrc-gateway.service",
            "hrc-planner.service",
            "hrc-recorder.service",
            "hrc-robot-bridge.service"
        ]
    );
    assert!(wants(&control).is_empty(), "{:?}", wants(&control));
    assert!(!units(&control).join("hrc-perception.service").exists());
    assert_eq!(
        std::fs::read_to_string(control.join("etc/hrc/gateway.toml")).unwrap(),
        shipped("gateway_control.toml").unwrap()
    );

    // The one-machine install is as before: every process, the gateway only installed.
    let one = dir.join("one");
    install(&one, &[], hrc);
    assert_eq!(
        target_wants(&one),
        [
            "hrc-perception.service",
            "hrc-planner.service",
            "hrc-recorder.service",
            "hrc-robot-bridge.service"
        ]
    );

    // Refused, with nothing installed: a robot on the vision PC, cameras on the control PC, a
    // camera count out of range.
    for args in [
        &["--vision-pc", "--real-robot"][..],
        &["--control-pc", "--cameras", "2"],
        &["--vision-pc", "--cameras", "9"],
    ] {
        let root = dir.join("refused");
        let out = install_output(&root, args, hrc);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(!String::from_utf8_lossy(&out.stderr).is_empty(), "{args:?}");
        assert!(!root.exists(), "{args:?}: nothing half-installed");
    }
}

#[test]
fn a_process_started_by_systemd_says_ready_and_feeds_its_watchdog() {
    let dir = scratch("notify");
    let sock_path = dir.join("notify.sock");
    let sock = UnixDatagram::bind(&sock_path).unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(100)))
        .unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_hrc"))
        .args(["node", "planner", "--prefix"])
        .arg(format!("hrc_t_notify_{}", std::process::id()))
        .env("NOTIFY_SOCKET", &sock_path)
        .env("WATCHDOG_USEC", "100000")
        .env("NO_COLOR", "1")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut seen = Vec::new();
    let start = Instant::now();
    let mut buf = [0u8; 512];
    while start.elapsed() < Duration::from_secs(20) {
        match sock.recv(&mut buf) {
            Ok(n) => seen.push(String::from_utf8_lossy(&buf[..n]).to_string()),
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
            Err(e) => panic!("{e}"),
        }
        let pings = seen.iter().filter(|m| m.contains("WATCHDOG=1")).count();
        if pings >= 5 {
            break;
        }
    }
    let _ = Command::new("kill").arg(child.id().to_string()).status();
    let st = child.wait().unwrap();
    assert!(
        seen.first().is_some_and(|m| m.contains("READY=1")),
        "first message: {seen:?}"
    );
    assert!(
        seen.iter().filter(|m| m.contains("WATCHDOG=1")).count() >= 5,
        "{seen:?}"
    );
    assert!(st.success(), "ended by SIGTERM cleanly: {st:?}");
}
