//! The camera tools as a user runs them: `hrc camera render` writes a recorded-frame
//! directory, `hrc camera detect` measures it against its truth, and the perception process
//! plays it (`input = "directory"`), detecting the marker and ending by itself; bad input gets
//! a clear error and a non-zero exit.

use std::path::{Path, PathBuf};
use std::process::Command;

fn hrc() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_hrc"));
    c.env("NO_COLOR", "1");
    c
}

fn tmp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("hrc_camera_{tag}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn scenario() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/rendered_camera.toml")
}

#[test]
fn render_detect_and_play_a_recorded_directory() {
    let root = tmp("dir");
    let frames = root.join("frames");
    let st = hrc()
        .args(["camera", "render", "--duration", "4s", "--scenario"])
        .arg(scenario())
        .arg("--out")
        .arg(&frames)
        .status()
        .unwrap();
    assert!(st.success());
    let pngs = std::fs::read_dir(&frames)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == "png")
        })
        .count();
    assert_eq!(pngs, 120, "4 s at 30 fps");
    assert!(!frames.with_extension("part").exists());

    // A corrupt frame in the middle is skipped and counted.
    std::fs::write(frames.join("frame_000060.png"), b"not a png").unwrap();
    let o = hrc()
        .args(["camera", "detect", "--scenario"])
        .arg(scenario())
        .arg(&frames)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows = String::from_utf8(o.stdout).unwrap();
    assert_eq!(rows.lines().count(), 121);
    assert!(rows.contains("frame_000060.png,,undecodable"));
    let report: serde_json::Value = serde_json::from_slice(&o.stderr).unwrap();
    // --json: the same summary alone, on stdout.
    let o = hrc()
        .args(["camera", "detect", "--json", "--scenario"])
        .arg(scenario())
        .arg(&frames)
        .output()
        .unwrap();
    assert!(o.status.success());
    let printed: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(printed["counters"], report["counters"]);
    let c = &report["counters"];
    assert_eq!(c["frames"], 120);
    assert_eq!(c["bad_frames"], 1);
    // The hand is in view from 1 s on (the scenario's start): about 90 frames with the tag.
    let seen = c["observations"].as_u64().unwrap();
    assert!(seen >= 70, "{report:#}");
    assert!(
        report["error_median_m"].as_f64().unwrap() < 0.005,
        "{report:#}"
    );
    assert!(
        report["error_p99_m"].as_f64().unwrap() < 0.015,
        "{report:#}"
    );

    // The perception process plays the directory at its stamps and ends when it is done.
    let cfg = root.join("perception.toml");
    std::fs::write(
        &cfg,
        format!(
            "input = \"directory\"\n[camera]\ndirectory = {:?}\n",
            frames.display().to_string()
        ),
    )
    .unwrap();
    let t0 = std::time::Instant::now();
    // A camera process plays the same directory at the same time (the same config: its input
    // and [camera] source), as camera 0 of its own deployment.
    let camera = hrc()
        .args(["node", "camera", "--camera", "0", "--prefix"])
        .arg(format!("hrc_t_camnode_{}", std::process::id()))
        .arg("--config")
        .arg(&cfg)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let o = hrc()
        .args(["node", "perception", "--prefix"])
        .arg(format!("hrc_t_camdir_{}", std::process::id()))
        .arg("--config")
        .arg(&cfg)
        .output()
        .unwrap();
    let log = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{log}");
    assert!(log.contains("the recorded frames are done"), "{log}");
    let line = log
        .lines()
        .find(|l| l.contains("camera path"))
        .expect("report");
    assert!(line.contains(&format!("observations: {seen}")), "{line}");
    assert!(line.contains("undecodable=1"), "{line}");
    // Paced at the recorded stamps: 4 s of frames take about 4 s.
    assert!(t0.elapsed().as_secs_f64() > 3.5, "{:?}", t0.elapsed());
    let c = camera.wait_with_output().unwrap();
    let clog = String::from_utf8_lossy(&c.stderr);
    assert!(c.status.success(), "{clog}");
    let cline = clog
        .lines()
        .find(|l| l.contains("camera path"))
        .expect("the camera process's report");
    assert!(cline.contains(&format!("observations: {seen}")), "{cline}");
    // A camera the cell does not have is refused, named.
    let o = hrc()
        .args(["node", "camera", "--camera", "1", "--prefix"])
        .arg(format!("hrc_t_camnone_{}", std::process::id()))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("--camera 1"), "{err}");
    std::fs::remove_dir_all(root).ok();
}

#[test]
fn bad_camera_input_is_refused_with_a_clear_error() {
    let root = tmp("bad");
    // An existing output directory is never overwritten.
    let o = hrc()
        .args(["camera", "render", "--out"])
        .arg(&root)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("exists already"));
    // An empty directory has no frames.
    let o = hrc()
        .args(["camera", "detect"])
        .arg(&root)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("no .png or .pgm frames"));
    // Only bad frames: refused, with the decoder's reason, and the reason in each row.
    let junk = root.join("junk");
    std::fs::create_dir_all(&junk).unwrap();
    for k in 0..3 {
        std::fs::write(junk.join(format!("frame_00000{k}.png")), b"not a png").unwrap();
    }
    let o = hrc()
        .args(["camera", "detect"])
        .arg(&junk)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(
        err.contains("none of the 3 frames") && err.contains("frame_000000.png: "),
        "{err}"
    );
    let rows = String::from_utf8_lossy(&o.stdout);
    assert!(
        rows.lines()
            .skip(1)
            .all(|l| l.contains(",,undecodable: ") && l.len() > 40),
        "{rows}"
    );
    // A misspelt field of the camera table is named.
    let cfg = root.join("p.toml");
    std::fs::write(&cfg, "[camera]\ndirectroy = \"x\"\n").unwrap();
    let o = hrc()
        .args(["camera", "detect", "--config"])
        .arg(&cfg)
        .arg(&root)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("directroy"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // A wrong tag id in the cell's camera table is named.
    let sc = root.join("s.toml");
    let text = std::fs::read_to_string(scenario()).unwrap();
    std::fs::write(&sc, format!("{text}\n[camera.detector]\ntag_id = 9999\n")).unwrap();
    let o = hrc().args(["sim", "--scenario"]).arg(&sc).output().unwrap();
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("camera.detector.tag_id"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    std::fs::remove_dir_all(root).ok();
}

#[test]
fn a_second_camera_is_calibrated_from_rendered_board_frames_to_its_true_pose() {
    let root = tmp("board");
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    let scenario = manifest.join("scenarios/two_cameras.toml");
    let board = manifest.join("config/board.toml");
    let frames = root.join("frames");
    let st = hrc()
        .args(["camera", "render-board", "--views", "12", "--scenario"])
        .arg(&scenario)
        .arg("--board")
        .arg(&board)
        .arg("--out")
        .arg(&frames)
        .status()
        .unwrap();
    assert!(st.success());
    let calibrate = |cell_or_scenario: [&std::ffi::OsStr; 2], dirs: [&Path; 2], extra: &[&str]| {
        let o = hrc()
            .args(["camera", "calibrate-extrinsics", "--json", "--board"])
            .arg(&board)
            .args(cell_or_scenario)
            .args(dirs)
            .arg("--truth")
            .arg(frames.join("truth.json"))
            .args(extra)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        (
            o.status.success(),
            serde_json::from_slice::<serde_json::Value>(&o.stdout),
            err,
        )
    };
    let (c0, c1) = (frames.join("camera0"), frames.join("camera1"));
    let (ok, r, err) = calibrate(
        ["--scenario".as_ref(), scenario.as_os_str()],
        [&c0, &c1],
        &[],
    );
    assert!(ok, "{err}");
    let r = r.unwrap();
    eprintln!("{r:#}");
    let f = |v: &serde_json::Value| v.as_f64().unwrap();
    let c = &r["calibration"];
    assert_eq!(c["views"], 12, "{r:#}");
    assert!(f(&c["rms_px_a"]) < 0.3 && f(&c["rms_px_b"]) < 0.3, "{r:#}");
    assert!(f(&r["truth"]["translation_error_m"]) < 0.003, "{r:#}");
    assert!(f(&r["truth"]["rotation_error_deg"]) < 0.2, "{r:#}");
    // Camera 1's pose in the base frame: the scenario's true overhead camera.
    let t = &r["extrinsics"]["translation_m"];
    let want = [0.55, 0.0, 1.6];
    for k in 0..3 {
        assert!((f(&t[k]) - want[k]).abs() < 0.005, "{r:#}");
    }
    // Its rotation as the cell reads `rpy_rad` (the entry printed for `[perception] cameras`):
    // the true one, looking straight down.
    let rpy = &r["extrinsics"]["rpy_rad"];
    let got = nalgebra::UnitQuaternion::from_euler_angles(f(&rpy[0]), f(&rpy[1]), f(&rpy[2]));
    let truth = nalgebra::UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
    assert!(got.angle_to(&truth).to_degrees() < 0.2, "{r:#}");

    // A focal length of camera 1 5 % off shows in the residuals: mostly taken up by the
    // board's depth in camera 1, so the single views disagree (and the pixels less so).
    let text = std::fs::read_to_string(&scenario).unwrap();
    let wrong = root.join("wrong.toml");
    std::fs::write(
        &wrong,
        text.replace("fx = 457.0, fy = 457.0", "fx = 480.0, fy = 480.0"),
    )
    .unwrap();
    let (ok, r2, err) = calibrate(["--scenario".as_ref(), wrong.as_os_str()], [&c0, &c1], &[]);
    assert!(ok, "{err}");
    let r2 = r2.unwrap();
    let c2 = &r2["calibration"];
    assert!(f(&c2["rms_px_b"]) > 2.0 * f(&c["rms_px_b"]), "{r2:#}");
    assert!(
        f(&c2["spread_rms_m"]) > 5.0 * f(&c["spread_rms_m"]),
        "{r2:#}"
    );

    // Too few shared views, camera 0 as the one calibrated, a bad board: named, non-zero.
    let few = root.join("few");
    std::fs::create_dir_all(&few).unwrap();
    let mut stamps = String::from("file,capture_ns\n");
    for k in 0..2 {
        let name = format!("frame_{k:06}.png");
        std::fs::copy(c1.join(&name), few.join(&name)).unwrap();
        stamps.push_str(&format!("{name},{}\n", k * 500_000_000));
    }
    std::fs::write(few.join("timestamps.csv"), stamps).unwrap();
    let (ok, _, err) = calibrate(
        ["--scenario".as_ref(), scenario.as_os_str()],
        [&c0, &few],
        &[],
    );
    assert!(!ok && err.contains("3 are needed"), "{err}");
    let (ok, _, err) = calibrate(
        ["--scenario".as_ref(), scenario.as_os_str()],
        [&c0, &c1],
        &["--camera", "0"],
    );
    assert!(!ok && err.contains("--camera"), "{err}");
    let bad = root.join("bad_board.toml");
    std::fs::write(
        &bad,
        std::fs::read_to_string(&board)
            .unwrap()
            .replace("spacing_m = 0.02", "spacing_m = 0.005"),
    )
    .unwrap();
    let o = hrc()
        .args(["camera", "calibrate-extrinsics", "--board"])
        .arg(&bad)
        .arg(&c0)
        .arg(&c1)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("board.spacing_m"),
        "{err}"
    );
    std::fs::remove_dir_all(root).ok();
}
