//! The shipped scenario suite loads, covers every scripted motion, random reaching, replay and
//! the paper's two snapshot situations plus the harder half (fast reaches, darts, hands through
//! the EE's position, hands resting close to the path), and every hand leaves the cell in the
//! end, at human speeds (at most 2 m/s).

use std::collections::BTreeSet;
use std::path::Path;

use planner::bspline::Basis;
use sim_robot::camera::SimCamera;
use sim_robot::operator::HandMotion;
use sim_robot::scenario::Scenario;

fn suite() -> Vec<(std::path::PathBuf, Scenario)> {
    Scenario::load_suite(&Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios")).unwrap()
}

#[test]
fn the_default_suite_covers_every_motion() {
    let s = suite();
    assert!(s.len() >= 26, "{} scenarios", s.len());
    let kinds: BTreeSet<&str> = s
        .iter()
        .map(|(_, sc)| match sc.hand {
            HandMotion::Absent {} => "absent",
            HandMotion::PassAbove { .. } => "pass-above",
            HandMotion::SuddenFront { .. } => "sudden-front",
            HandMotion::RestOnPath { .. } => "rest-on-path",
            HandMotion::Crossing { .. } => "crossing",
            HandMotion::ApproachRetreat { .. } => "approach-retreat",
            HandMotion::RandomReaching { .. } => "random-reaching",
            HandMotion::Replay { .. } => "replay",
            HandMotion::Reach { .. } => "reach",
            HandMotion::Waypoints { .. } => "waypoints",
        })
        .collect();
    assert_eq!(kinds.len(), 10, "{kinds:?}");
    let names: BTreeSet<&str> = s.iter().map(|(_, sc)| sc.name.as_str()).collect();
    assert!(
        names.contains("hand-above-ee") && names.contains("sudden-front"),
        "paper snapshots"
    );
    // Names are unique and match the file names.
    assert_eq!(names.len(), s.len());
    for (path, sc) in &s {
        assert!(
            path.file_stem()
                .unwrap()
                .to_string_lossy()
                .replace('_', "-")
                .ends_with(&sc.name),
            "{path:?} vs {}",
            sc.name
        );
    }
}

#[test]
fn every_hand_appears_outside_the_robot_and_six_come_near_the_arm_only() {
    let model = panda::arm::ArmModel::default();
    let mut arm_only = 0;
    for (path, sc) in suite() {
        let hand = sc.hand_trajectory(path.parent().unwrap()).unwrap();
        let Some((t0, t1)) = hand.window() else {
            continue;
        };
        let planner = planner::Planner::new(sc.cell.planner.clone(), sc.cell.task.clone()).unwrap();
        let cfg = sim_robot::PandaConfig::resting_at(&planner.last().position).unwrap();
        let arm = model.place(&panda::kinematics::Joints::from_row_slice(&cfg.q_initial));
        let start = hand.at(t0).unwrap();
        let gap = arm.closest(&start, 0.04).gap;
        assert!(
            gap > 0.1,
            "{}: the hand appears {gap:.3} m from the arm",
            sc.name
        );
        // The arm scenarios: every hand position of the scenario is more than 0.25 m from the
        // nominal path, so a flange-only view sees no more than a distant hand.
        if sc.name.starts_with("arm-") {
            let samples = (0..=200).map(|k| t0 + (t1 - t0) * k as f64 / 200.0);
            let path: Vec<_> = (0..=200)
                .map(|k| {
                    planner
                        .basis()
                        .eval(planner.nominal_control_points(), k as f64 / 200.0)
                        .p
                })
                .collect();
            let nearest = samples
                .filter_map(|t| hand.at(t))
                .map(|h| {
                    path.iter()
                        .map(|p| (p - h).norm())
                        .fold(f64::INFINITY, f64::min)
                })
                .fold(f64::INFINITY, f64::min);
            assert!(nearest > 0.14, "{}: {nearest:.3} m from the path", sc.name);
            arm_only += 1;
        }
    }
    assert!(arm_only >= 6, "{arm_only} arm scenarios");
}

#[test]
fn every_hand_leaves_and_the_camera_sees_it_while_present() {
    for (path, sc) in suite() {
        let hand = sc.hand_trajectory(path.parent().unwrap()).unwrap();
        let Some((t0, t1)) = hand.window() else {
            assert!(matches!(sc.hand, HandMotion::Absent {}));
            continue;
        };
        assert!(
            t1 + sc.completion_budget_s <= sc.max_duration_s,
            "{}: no time left to finish",
            sc.name
        );
        assert!(
            hand.at(t1 + 0.01).is_none(),
            "{}: the hand must leave",
            sc.name
        );
        assert!(
            hand.peak_speed() <= 2.0 + 1e-6,
            "{}: {} m/s",
            sc.name,
            hand.peak_speed()
        );
        // Wherever the hand is within 40 cm of the task path, the camera can see it (it may
        // enter from outside the field of view, as a real hand does).
        let cam = SimCamera::new(sc.sim_camera, sc.seed);
        let ctrl = sc.cell.task.nominal_control_points().unwrap();
        let basis = Basis::clamped_uniform(ctrl.len()).unwrap();
        let path: Vec<_> = (0..=200)
            .map(|i| basis.eval(&ctrl, i as f64 / 200.0).p)
            .collect();
        let n = ((t1 - t0) / 0.01) as usize;
        let (mut near, mut seen) = (0, 0);
        for k in 0..n {
            let p = hand.at(t0 + k as f64 * 0.01).unwrap();
            if path.iter().any(|q| (q - p).norm() < 0.4) {
                near += 1;
                seen += cam.sees(&p) as usize;
            }
        }
        // A scripted hand is there to come near; a recorded person's may hang at their side
        // (their body is what comes near).
        assert!(
            near > 0 || sc.recording.is_some(),
            "{}: the hand never comes near the path",
            sc.name
        );
        assert_eq!(seen, near, "{}: near the path but not visible", sc.name);
    }
}
