//! Closed-form behaviour of the planner on the paper's Figure 6 task: deformation, slowing,
//! the passed-hand rule, the xi limits, exact return to the nominal path, and input rejection.

use nalgebra::{Matrix3, Vector3};
use planner::{ObstaclePoint, Planner, PlannerConfig, PlannerError, RobotInput, TaskConfig};

const DT: f64 = 1e-3;

fn hand(x: f64, y: f64, z: f64) -> ObstaclePoint {
    // 1 cm perception uncertainty
    ObstaclePoint::still(Vector3::new(x, y, z), Matrix3::identity() * 1e-4)
}

fn planner(xi: f64) -> Planner {
    let cfg = PlannerConfig {
        xi,
        ..PlannerConfig::paper()
    };
    Planner::new(cfg, TaskConfig::figure6()).unwrap()
}

fn nominal_point(p: &Planner, s: f64) -> Vector3<f64> {
    p.basis().eval(p.nominal_control_points(), s).p
}

/// Run `secs` with an obstacle given as a function of time; return every setpoint.
fn run(
    p: &mut Planner,
    secs: f64,
    obstacle: impl Fn(f64) -> Option<ObstaclePoint>,
) -> Vec<planner::Setpoint> {
    let mut out = Vec::new();
    let steps = (secs / DT).round() as usize;
    for i in 0..steps {
        let t = i as f64 * DT;
        let obs: Vec<ObstaclePoint> = obstacle(t).into_iter().collect();
        out.push(p.step(&obs, &RobotInput::default(), DT).unwrap().clone());
    }
    out
}

#[test]
fn far_obstacle_changes_nothing() {
    let mut a = planner(0.5);
    let mut b = planner(0.5);
    let with = run(&mut a, 6.0, |_| Some(hand(2.0, 2.0, 2.0)));
    let without = run(&mut b, 6.0, |_| None);
    for (w, o) in with.iter().zip(&without) {
        assert_eq!(w.position, o.position);
        assert_eq!(w.alpha, 1.0);
        assert!(w.displacements.iter().all(|d| *d == Vector3::zeros()));
    }
    assert!(with.last().unwrap().done);
    // The nominal run follows the nominal path and ends on the goal.
    let end = without.last().unwrap();
    assert!((end.position - nominal_point(&b, 1.0)).norm() < 1e-12);
}

#[test]
fn alpha_falls_monotonically_as_the_obstacle_nears_the_path_ahead() {
    // Robot at the start; the obstacle approaches, from above, the path point of the next
    // state (the Greville abscissa of control point 1).
    let p0 = planner(0.0);
    let target = nominal_point(&p0, p0.basis().greville(1));
    let mut last = f64::INFINITY;
    let mut seen = Vec::new();
    for i in (0..=40).rev() {
        let h = i as f64 * 0.01; // 40 cm .. 0 cm above the path
        let mut p = planner(0.0);
        let sp = p
            .step(
                &[hand(target.x, target.y, target.z + h)],
                &RobotInput::default(),
                DT,
            )
            .unwrap();
        assert!(sp.alpha_hat <= last + 1e-15, "alpha_hat rose at h = {h}");
        last = sp.alpha_hat;
        seen.push((h, sp.alpha_hat));
    }
    assert!(seen[0].1 > 0.99, "far: {:?}", seen[0]);
    assert_eq!(seen[40].1, 0.0, "on the path: {:?}", seen[40]);
}

#[test]
fn obstacle_on_the_path_ahead_stops_the_robot_before_it() {
    // xi = 0: time scaling only, so the path stays put and the robot must stop.
    let mut p = planner(0.0);
    let spot = nominal_point(&p, 0.5);
    let trace = run(&mut p, 10.0, |_| Some(hand(spot.x, spot.y, spot.z)));
    let min_dist = trace
        .iter()
        .map(|s| (s.position - spot).norm())
        .fold(f64::INFINITY, f64::min);
    let end = trace.last().unwrap();
    assert_eq!(end.alpha, 0.0);
    // A full stop, not a creep: the last second did not move the setpoint at all.
    assert_eq!(trace[trace.len() - 1000].position, end.position);
    assert!(!end.done);
    assert!(
        min_dist > 0.10,
        "robot came within {min_dist} m of the hand"
    );
    // No deformation with xi = 0.
    assert!(
        trace
            .iter()
            .all(|s| s.displacements.iter().all(|d| *d == Vector3::zeros()))
    );
}

#[test]
fn obstacle_behind_the_robot_never_slows_it() {
    let mut p = planner(0.0);
    // Let the robot get well past the start, then put the hand on the start point.
    run(&mut p, 3.0, |_| None);
    assert!(p.last().progress > 0.5);
    let start = nominal_point(&p, 0.0);
    let early = nominal_point(&p, 0.2);
    let trace = run(&mut p, 3.0, |t| {
        Some(if t < 1.5 {
            hand(start.x, start.y, start.z)
        } else {
            hand(early.x, early.y, early.z + 0.02)
        })
    });
    for s in &trace {
        assert_eq!(s.alpha, 1.0);
        assert_eq!(s.obstacles_ahead, 0);
    }
    assert!(trace.last().unwrap().done);
}

#[test]
fn robot_overtaking_the_hand_is_not_stopped_by_it() {
    // xi = 1: the path bends around a hand resting beside it and the robot passes it; once
    // past, the hand is behind and the robot must never slow for it again.
    let mut p = planner(1.0);
    let spot = nominal_point(&p, 0.5);
    let trace = run(&mut p, 8.0, |_| Some(hand(spot.x + 0.12, spot.y, spot.z)));
    assert!(trace.last().unwrap().done);
    let passed = trace.iter().position(|s| s.progress > 0.6).unwrap();
    assert!(trace[passed..].iter().all(|s| s.obstacles_ahead == 0));
}

#[test]
fn xi_limits() {
    let mut zero = planner(0.0);
    let mut one = planner(1.0);
    let mut half = planner(0.5);
    let spot = nominal_point(&zero, 0.5);
    let o = |_| Some(hand(spot.x + 0.08, spot.y, spot.z + 0.05));
    let tz = run(&mut zero, 4.0, o);
    let to = run(&mut one, 4.0, o);
    let th = run(&mut half, 4.0, o);
    let max_disp = |t: &[planner::Setpoint]| {
        t.iter()
            .flat_map(|s| s.displacements.iter().map(|d| d.norm()))
            .fold(0.0, f64::max)
    };
    let min_alpha = |t: &[planner::Setpoint]| t.iter().map(|s| s.alpha).fold(1.0, f64::min);
    assert_eq!(max_disp(&tz), 0.0, "xi = 0 must not deform");
    assert!(min_alpha(&tz) < 0.5);
    assert!(to.iter().all(|s| s.alpha == 1.0), "xi = 1 must not slow");
    assert!(max_disp(&to) > 0.01);
    assert!(
        max_disp(&th) > 0.01 && min_alpha(&th) < 0.99,
        "xi = 0.5: both act"
    );
    // Stiffening (eq. 10a): xi = 0.25 deforms less than xi = 0.5.
    let mut quarter = planner(0.25);
    assert!(max_disp(&run(&mut quarter, 4.0, o)) < 0.6 * max_disp(&th));
}

#[test]
fn figure6_obstacle_deforms_the_path_away_and_slows_the_robot() {
    // The paper's first snapshot: the hand slightly above the path ahead of the EE.
    let mut p = planner(0.5);
    let spot = nominal_point(&p, 0.5);
    let h = hand(spot.x, spot.y, spot.z + 0.08);
    let trace = run(&mut p, 1.0, |_| Some(h));
    let basis = p.basis().clone();
    let closest = |ctrl: &[Vector3<f64>]| {
        (0..=1000)
            .map(|i| (basis.eval(ctrl, i as f64 / 1000.0).p - h.mean).norm())
            .fold(f64::INFINITY, f64::min)
    };
    let nominal = closest(p.nominal_control_points());
    let displaced = closest(p.displaced_control_points());
    assert!(
        displaced > nominal + 0.02,
        "nominal {nominal}, displaced {displaced}"
    );
    let mid = p.displaced_control_points()[3] - p.nominal_control_points()[3];
    assert!(
        mid.z < -0.01,
        "the middle control point moves down, away from the hand: {mid:?}"
    );
    assert!(trace.iter().map(|s| s.alpha).fold(1.0, f64::min) < 0.9);
}

#[test]
fn path_returns_to_nominal_exactly_after_the_obstacle_leaves() {
    let mut p = planner(1.0);
    let spot = nominal_point(&p, 0.5);
    let hold = 0.5;
    let trace = run(&mut p, hold + 4.0, |t| {
        (t < hold).then(|| hand(spot.x, spot.y, spot.z + 0.06))
    });
    let left = (hold / DT) as usize;
    let peak = trace[left]
        .displacements
        .iter()
        .map(|d| d.norm())
        .fold(0.0, f64::max);
    assert!(peak > 0.01);
    // Within 1.2 s every point is back within 1 mm (critically damped, ω = 6 rad/s)...
    let t_1mm = trace[left..]
        .iter()
        .position(|s| s.displacements.iter().all(|d| d.norm() < 1e-3))
        .unwrap() as f64
        * DT;
    assert!(t_1mm < 1.2, "{t_1mm}");
    // ...and within 4 s exactly on the nominal path (cut-off plus snap).
    let exact = trace[left..]
        .iter()
        .position(|s| s.displacements.iter().all(|d| *d == Vector3::zeros()))
        .unwrap() as f64
        * DT;
    assert!(exact < 4.0, "{exact}");
    assert!(p.displaced_control_points() == p.nominal_control_points());
}

#[test]
fn worst_case_over_several_obstacle_points() {
    let p0 = planner(0.5);
    let spot = nominal_point(&p0, 0.3);
    let near = hand(spot.x, spot.y, spot.z + 0.1);
    let far = hand(spot.x + 1.0, spot.y, spot.z);
    let mut a = planner(0.5);
    let mut b = planner(0.5);
    let sa = a
        .step(&[far, near, far], &RobotInput::default(), DT)
        .unwrap()
        .clone();
    let sb = b.step(&[near], &RobotInput::default(), DT).unwrap().clone();
    assert_eq!(sa.alpha_hat, sb.alpha_hat);
    assert_eq!(sa.transitions, sb.transitions);
    assert_eq!(sa.displacements, sb.displacements);
}

#[test]
fn bad_input_is_refused_and_the_last_output_kept() {
    let mut p = planner(0.5);
    run(&mut p, 1.0, |_| None);
    let before = p.last().clone();
    let mut nan = hand(0.5, 0.0, 0.3);
    nan.mean.y = f64::NAN;
    assert_eq!(
        p.step(&[hand(1.0, 1.0, 1.0), nan], &RobotInput::default(), DT)
            .unwrap_err(),
        PlannerError::NonFiniteObstacle { index: 1 }
    );
    let mut neg = hand(0.5, 0.0, 0.3);
    neg.cov[(2, 2)] = -1e-3;
    assert_eq!(
        p.step(&[neg], &RobotInput::default(), DT).unwrap_err(),
        PlannerError::ObstacleCovariance { index: 0 }
    );
    let robot = RobotInput {
        ee_position: Some(Vector3::new(f64::INFINITY, 0.0, 0.0)),
        joints: None,
    };
    let mut joints = panda::Q_HOME;
    joints[3] = f64::NAN;
    let bad_joints = RobotInput {
        ee_position: None,
        joints: Some(joints),
    };
    assert_eq!(
        p.step(&[], &bad_joints, DT).unwrap_err(),
        PlannerError::NonFiniteRobot
    );
    assert_eq!(
        p.step(&[], &robot, DT).unwrap_err(),
        PlannerError::NonFiniteRobot
    );
    assert!(matches!(
        p.step(&[], &RobotInput::default(), f64::NAN),
        Err(PlannerError::InvalidDt { .. })
    ));
    assert_eq!(p.last(), &before);
    // And it carries on from where it was.
    let next = p.step(&[], &RobotInput::default(), DT).unwrap();
    assert!((next.time - before.time - DT).abs() < 1e-12);
}

#[test]
fn passes_alternate_direction_and_finish() {
    let mut task = TaskConfig::figure6();
    task.passes = 3;
    task.pass_time_s = 2.0;
    let mut p = Planner::new(PlannerConfig::paper(), task).unwrap();
    let trace = run(&mut p, 7.0, |_| None);
    let at = |t: f64| &trace[(t / DT) as usize - 1];
    let (start, goal) = (nominal_point(&p, 0.0), nominal_point(&p, 1.0));
    assert!((at(2.0).position - goal).norm() < 1e-6);
    assert_eq!(at(3.0).pass, 1);
    assert!((at(4.0).position - start).norm() < 1e-6);
    assert!((at(6.0).position - goal).norm() < 1e-6);
    assert!(at(6.5).done && at(6.5).velocity == Vector3::zeros());
}

#[test]
fn forward_filtering_tracks_a_robot_that_follows_the_setpoint() {
    let cfg = PlannerConfig {
        state_source: planner::StateSource::Filter,
        ..PlannerConfig::paper()
    };
    let mut p = Planner::new(cfg, TaskConfig::figure6()).unwrap();
    let mut measured = p.last().position;
    let mut states = Vec::new();
    for _ in 0..5500 {
        let sp = p
            .step(
                &[],
                &RobotInput {
                    ee_position: Some(measured),
                    joints: None,
                },
                DT,
            )
            .unwrap();
        measured = sp.position;
        states.push(sp.state);
    }
    assert!(
        states.windows(2).all(|w| w[1] >= w[0]),
        "belief only moves forward"
    );
    assert_eq!(*states.last().unwrap(), 6);
    assert!(
        p.step(&[], &RobotInput::default(), DT).is_err(),
        "filter needs the EE position"
    );
}

#[test]
fn velocity_and_acceleration_are_the_derivatives_of_position() {
    let mut p = planner(0.5);
    let spot = nominal_point(&p, 0.5);
    let trace = run(&mut p, 5.0, |t| {
        (t > 1.0 && t < 2.0).then(|| hand(spot.x, spot.y + 0.15, spot.z))
    });
    for w in trace.windows(3).skip(10).step_by(97) {
        let fd_v = (w[2].position - w[0].position) / (2.0 * DT);
        assert!(
            (fd_v - w[1].velocity).amax() < 2e-3,
            "{fd_v:?} vs {:?}",
            w[1].velocity
        );
    }
}

#[test]
fn an_external_cap_slows_the_robot_along_the_same_path() {
    let mut free = planner(0.5);
    let mut capped = planner(0.5);
    for _ in 0..2000 {
        free.step(&[], &RobotInput::default(), DT).unwrap();
        capped
            .step_capped(&[], &RobotInput::default(), DT, 0.5)
            .unwrap();
    }
    assert_eq!(capped.last().alpha, 0.5);
    assert!(capped.last().progress < free.last().progress);
    let on_path = nominal_point(&capped, capped.last().s);
    assert!((capped.last().position - on_path).norm() < 1e-12);
    let stopped = capped.last().clone();
    for _ in 0..500 {
        capped
            .step_capped(&[], &RobotInput::default(), DT, 0.0)
            .unwrap();
    }
    assert_eq!(capped.last().alpha, 0.0);
    assert!((capped.last().progress - stopped.progress) < 0.01);
}

#[test]
fn graded_speed_scale_is_continuous_where_the_state_changes() {
    // A still hand 12 cm above the middle of the path: the robot slows as it nears and passes
    // under it, through several HMM states.
    let jumps = |cfg: PlannerConfig| {
        let mut p = Planner::new(cfg, TaskConfig::figure6()).unwrap();
        let spot = nominal_point(&p, 0.5) + Vector3::new(0.0, 0.0, 0.12);
        let trace = run(&mut p, 12.0, |_| Some(hand(spot.x, spot.y, spot.z)));
        let changes: Vec<f64> = trace
            .windows(2)
            .filter(|w| w[0].state != w[1].state)
            .map(|w| (w[1].alpha_hat - w[0].alpha_hat).abs())
            .collect();
        let slowed = trace.iter().map(|s| s.alpha).fold(1.0, f64::min);
        assert!(changes.len() >= 2, "{} state changes", changes.len());
        let done = trace.last().unwrap().done;
        (changes.into_iter().fold(0.0, f64::max), slowed, done)
    };
    let (graded, slowed, done) = jumps(PlannerConfig {
        xi: 0.5,
        ..PlannerConfig::default()
    });
    assert!(
        graded < 0.05,
        "alpha_hat jumps by {graded} at a state change"
    );
    assert!(
        slowed < 0.9 && slowed > 0.05,
        "slowed without stopping: {slowed}"
    );
    assert!(done, "and passed the hand");
    // The paper's eq. (9) switches to the new state's transition probability at once.
    let (paper, _, _) = jumps(PlannerConfig {
        xi: 0.5,
        ..PlannerConfig::paper()
    });
    assert!(paper > 0.2, "the paper's alpha_hat jumps by {paper}");
}

#[test]
fn a_still_hand_beside_the_path_is_passed_and_one_on_it_is_waited_for() {
    // A hand simply there (no arrival motion), 8 cm above the middle of the path: the curve's
    // deflection alone (about 6 cm) leaves less than the stop distance, so without the bypass
    // the robot waits for it; with it, the path bends round the hand and the pass is done.
    let pass = |bypass: bool, above: f64| {
        let mut cfg = PlannerConfig {
            xi: 0.5,
            ..PlannerConfig::default()
        };
        cfg.avoidance.bypass = bypass;
        let mut p = Planner::new(cfg, TaskConfig::figure6()).unwrap();
        let spot = nominal_point(&p, 0.5) + Vector3::new(0.0, 0.0, above);
        let trace = run(&mut p, 15.0, |_| Some(hand(spot.x, spot.y, spot.z)));
        let closest = trace
            .iter()
            .map(|s| (s.position - spot).norm())
            .fold(f64::INFINITY, f64::min);
        let halted = trace.iter().filter(|s| s.alpha == 0.0).count();
        (trace.last().unwrap().done, closest, halted)
    };
    let (done, closest, halted) = pass(true, 0.08);
    assert!(done, "passed the hand");
    assert!(closest >= 0.14, "kept the stop distance: {closest}");
    assert!(halted < 100, "never halted: {halted} ms at alpha 0");
    let (done, closest, _) = pass(false, 0.08);
    assert!(!done, "without the bypass it waits");
    assert!(closest >= 0.14, "{closest}");
    // A hand on the path (2 cm above it) is not bypassed: the robot waits before it.
    let (done, closest, _) = pass(true, 0.02);
    assert!(
        !done && closest >= 0.14,
        "waits for a hand on the path: {closest}"
    );
}
