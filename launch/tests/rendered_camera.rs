//! Closed loop through the real camera path: `hrc sim` on a scenario with
//! `camera.source = "rendered"` — every frame rendered and measured by the AprilTag detector —
//! must run end to end as safely as with the noise model, and its observations must track the
//! true hand.

use std::path::Path;

use launch::harness::sim::{SimOptions, run};
use sim_robot::camera::CameraSource;
use sim_robot::scenario::Scenario;

#[test]
fn rendered_camera_scenario_runs_closed_loop() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/rendered_camera.toml");
    let sc = Scenario::load(&path).unwrap();
    assert_eq!(sc.sim_camera.source, CameraSource::Rendered);
    let opts = SimOptions {
        trace_every: 10,
        ..SimOptions::default()
    };
    let r = run(&sc, path.parent().unwrap(), &opts).unwrap();
    let det = r.detector.expect("the camera renders");
    eprintln!(
        "camera {:?}\ndetector {det:?}\nmetrics {:?}",
        r.camera, r.metrics
    );

    // Every observation came out of the detector, and most frames with a hand gave one.
    assert_eq!(det.observations, r.camera.observed);
    assert_eq!(det.frames, r.camera.observed + r.camera.undetected);
    assert!(r.camera.observed > 300, "{:?}", r.camera);
    assert!(
        det.observations as f64 >= 0.9 * det.frames as f64,
        "{det:?}"
    );

    // End to end: the robot never closed in on the hand at the flange (the random reaching
    // box holds the forearm, which the hand sweeps through on its own; evasion is off since
    // the body model, so the hand may touch a robot at rest), no limit broken, every pass done.
    let f = &r.metrics.flange;
    assert_eq!(f.robot_caused, 0, "{:?}", r.metrics);
    assert!(r.metrics.completed);
    assert_eq!(r.metrics.limit_violations, 0);
    assert!(f.min_distance_m.is_some(), "the hand came in");

    // The track follows the true hand: median estimate error below 2 cm.
    let mut err: Vec<f64> = r
        .trace
        .iter()
        .filter_map(|row| Some((row.hand_est? - row.hand?).norm()))
        .collect();
    assert!(err.len() > 100);
    err.sort_by(f64::total_cmp);
    let med = err[err.len() / 2];
    eprintln!(
        "track error median {:.1} mm over {} rows",
        med * 1e3,
        err.len()
    );
    assert!(med < 0.02, "{med}");

    // The same scenario with the noise model agrees on the outcome.
    let mut markers = sc.clone();
    markers.sim_camera.source = CameraSource::Markers;
    let m = run(&markers, path.parent().unwrap(), &opts).unwrap();
    assert!(m.detector.is_none());
    let mf = &m.metrics.flange;
    assert!(
        mf.robot_caused == 0 && m.metrics.completed,
        "{:?}",
        m.metrics
    );
    assert!((m.metrics.task_time_s - r.metrics.task_time_s).abs() < 5.0);
}
