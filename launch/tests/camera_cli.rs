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
