//! `hrc camera`: tools for the camera path.
//!
//! * `render` writes the frames a scenario's rendered camera sees — PNG files, their
//!   `timestamps.csv`, and `truth.csv` with the marker's true camera-frame position — as a
//!   recorded-frame directory (for `input = "directory"`, for trying a calibration, for tests).
//! * `detect` runs the detector and pose solver over a directory of frames and prints one CSV
//!   row per frame; with a `truth.csv` beside the frames it reports the position error.

#[cfg(feature = "sim")]
use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};
#[cfg(feature = "sim")]
use sim_robot::{imaging::RenderedScene, scenario::Scenario};
#[cfg(feature = "sim")]
use vision::source::write_png;
use vision::{DirectorySource, FrameSource};

use nodes::camera_input::CameraInputConfig;
use nodes::cell::CameraCalibration;

/// Render `seconds` of the scenario's camera (from t = 0) into `out`, which must not exist;
/// the directory appears complete or not at all. Returns the number of frames.
#[cfg(feature = "sim")]
pub fn render(sc: &Scenario, base_dir: &Path, out: &Path, seconds: f64) -> Result<usize> {
    anyhow::ensure!(
        seconds.is_finite() && seconds > 0.0 && seconds <= 3600.0,
        "--seconds must be in (0, 3600], got {seconds}"
    );
    anyhow::ensure!(!out.exists(), "{} exists already", out.display());
    let hand = sc.hand_trajectory(base_dir).map_err(anyhow::Error::msg)?;
    let mut scene = RenderedScene::new(&sc.vision(), sc.seed).map_err(anyhow::Error::msg)?;
    let iso = sc.sim_camera.extrinsics.isometry();
    let part = out.with_extension("part");
    let _ = std::fs::remove_dir_all(&part);
    std::fs::create_dir_all(&part).with_context(|| format!("creating {}", part.display()))?;
    let n = (seconds * sc.sim_camera.fps).floor() as usize;
    let (mut stamps, mut truth) = (
        String::from("file,capture_ns\n"),
        String::from("file,x,y,z\n"),
    );
    let result = (|| -> Result<()> {
        for k in 0..n {
            let t = k as f64 / sc.sim_camera.fps;
            let p_cam = hand
                .at(t)
                .map(|p| iso.inverse_transform_point(&p.into()).coords)
                .filter(|p| p.z > 0.05);
            let pose = p_cam.map(|p| scene.tag_pose(t, &p));
            let frame = scene.render(t, pose.as_ref());
            let name = format!("frame_{k:06}.png");
            write_png(&part.join(&name), frame)?;
            writeln!(stamps, "{name},{}", frame.capture_ns)?;
            if let Some(p) = p_cam {
                writeln!(truth, "{name},{:.6},{:.6},{:.6}", p.x, p.y, p.z)?;
            }
        }
        std::fs::write(part.join("timestamps.csv"), &stamps)?;
        std::fs::write(part.join("truth.csv"), &truth)?;
        std::fs::rename(&part, out)?;
        Ok(())
    })();
    if result.is_err() {
        let _ = std::fs::remove_dir_all(&part);
    }
    result.map(|_| n)
}

/// What `detect` found.
#[derive(Debug, Clone, serde::Serialize)]
pub struct DetectReport {
    /// The detector's counters.
    pub counters: vision::DetectCounters,
    /// Frames with a truth row that were detected.
    pub compared: usize,
    /// Median position error against `truth.csv` (m).
    pub error_median_m: Option<f64>,
    /// 99th-percentile position error (m).
    pub error_p99_m: Option<f64>,
}

fn read_truth(dir: &Path) -> Result<std::collections::HashMap<String, [f64; 3]>> {
    let mut m = std::collections::HashMap::new();
    let path = dir.join("truth.csv");
    let Ok(text) = std::fs::read_to_string(&path) else {
        return Ok(m);
    };
    let mut rd = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .flexible(true)
        .from_reader(text.as_bytes());
    for rec in rd.records() {
        let rec = rec.with_context(|| format!("{}: expected `file,x,y,z`", path.display()))?;
        let line = rec.position().map_or(0, |p| p.line());
        let bad = || format!("{}:{line}: expected `file,x,y,z`", path.display());
        anyhow::ensure!(rec.len() == 4, bad());
        let v: Vec<f64> = rec
            .iter()
            .skip(1)
            .map(str::parse::<f64>)
            .collect::<Result<_, _>>()
            .map_err(|_| anyhow::anyhow!(bad()))?;
        m.insert(rec[0].to_string(), [v[0], v[1], v[2]]);
    }
    Ok(m)
}

/// Detect the marker of the cell's `camera` in every frame of `dir` (recorded as `cam` says);
/// one CSV row per frame goes to `rows`.
pub fn detect(
    dir: &Path,
    cam: &CameraInputConfig,
    camera: &CameraCalibration,
    rows: &mut impl std::io::Write,
) -> Result<DetectReport> {
    let mut det = camera.detector()?;
    let mut src = DirectorySource::open(dir, cam.fps.unwrap_or(30.0))?;
    let truth = read_truth(dir)?;
    writeln!(rows, "file,capture_ns,result,x,y,z,rms_px,decision_margin")?;
    let mut frame = vision::Frame::default();
    let mut errors = Vec::new();
    let (mut decoded, mut bad) = (0usize, Vec::<String>::new());
    loop {
        let r = src.next_frame(&mut frame);
        let file = src
            .last_path()
            .and_then(|p| p.file_name())
            .map(|f| f.to_string_lossy().to_string())
            .unwrap_or_default();
        match r {
            Ok(true) => {}
            Ok(false) => break,
            Err(e) if e.is_skippable() => {
                det.count_bad_frame();
                let why = e.to_string().replace([',', '\n'], ";");
                writeln!(rows, "{file},,undecodable: {why},,,,,")?;
                bad.push(format!("{file}: {why}"));
                continue;
            }
            Err(e) => return Err(e.into()),
        }
        decoded += 1;
        match det.detect(&frame) {
            Ok(o) => {
                let p = o.pose.translation;
                writeln!(
                    rows,
                    "{file},{},ok,{:.6},{:.6},{:.6},{:.3},{:.1}",
                    frame.capture_ns, p.x, p.y, p.z, o.pose.rms_px, o.decision_margin
                )?;
                if let Some(t) = truth.get(&file) {
                    errors.push((p - nalgebra::Vector3::from(*t)).norm());
                }
            }
            Err(r) => {
                let kind = format!("{r}").replace(',', ";");
                writeln!(rows, "{file},{},{kind},,,,,", frame.capture_ns)?;
            }
        }
    }
    if decoded == 0 && !bad.is_empty() {
        anyhow::bail!(
            "none of the {} frames in {} could be decoded (first: {})",
            bad.len(),
            dir.display(),
            bad[0]
        );
    }
    errors.sort_by(f64::total_cmp);
    let q = |p: f64| {
        (!errors.is_empty()).then(|| errors[((errors.len() - 1) as f64 * p).round() as usize])
    };
    Ok(DetectReport {
        counters: *det.counters(),
        compared: errors.len(),
        error_median_m: q(0.5),
        error_p99_m: q(0.99),
    })
}
