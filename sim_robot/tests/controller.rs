//! The simulated Cartesian pose interface: each named error fires on a command that breaks its
//! limit, and a smooth, limit-respecting stream never triggers any.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use panda::{PandaError, Q_HOME, to_matrix};
use sim_robot::{PandaConfig, SimPanda};

fn raw() -> SimPanda {
    SimPanda::new(PandaConfig {
        lowpass_cutoff_hz: None,
        ..PandaConfig::default()
    })
}

fn at(p: &SimPanda, offset: Vector3<f64>) -> [f64; 16] {
    let start = p.state().o_t_ee_c;
    to_matrix(&Isometry3::from_parts(
        Translation3::from(start.translation.vector + offset),
        start.rotation,
    ))
}

/// Drive the robot with a translation whose jerk is `jerk(t)` along `dir`; return the first
/// error, if any, within `secs`.
fn drive(
    p: &mut SimPanda,
    dir: Vector3<f64>,
    secs: f64,
    jerk: impl Fn(f64) -> f64,
) -> Option<PandaError> {
    let start = p.state().o_t_ee;
    let (mut x, mut v, mut a) = (0.0, 0.0, 0.0);
    let dt = 1e-3;
    p.step(Some((&to_matrix(&start), None))).unwrap();
    for k in 0..(secs / dt) as usize {
        a += jerk(k as f64 * dt) * dt;
        v += a * dt;
        x += v * dt;
        let pose = Isometry3::from_parts(
            Translation3::from(start.translation.vector + dir * x),
            start.rotation,
        );
        if let Err(e) = p.step(Some((&to_matrix(&pose), None))) {
            return Some(e);
        }
    }
    None
}

#[test]
fn smooth_limit_respecting_stream_raises_nothing() {
    for cfg in [
        PandaConfig::default(),
        PandaConfig {
            lowpass_cutoff_hz: None,
            ..PandaConfig::default()
        },
        PandaConfig {
            rate_limiter: true,
            ..PandaConfig::default()
        },
    ] {
        let mut p = SimPanda::new(cfg);
        let start = p.state().o_t_ee;
        let goal = start.translation.vector + Vector3::new(0.15, -0.3, -0.25);
        let twist = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.4) * start.rotation;
        let n = 3000;
        for k in 0..=n + 500 {
            let x = (k as f64 / n as f64).min(1.0);
            let s = x * x * x * (10.0 - 15.0 * x + 6.0 * x * x);
            let pose = Isometry3::from_parts(
                Translation3::from(start.translation.vector.lerp(&goal, s)),
                start.rotation.slerp(&twist, s),
            );
            p.step(Some((&to_matrix(&pose), None)))
                .expect("smooth stream");
        }
        let st = p.state();
        assert!((st.o_t_ee.translation.vector - goal).norm() < 1e-6);
        assert!(st.o_t_ee.rotation.angle_to(&twist) < 1e-6);
        assert!(st.last_error.is_none() && st.cycle == n as u64 + 501);
    }
}

#[test]
fn cartesian_velocity_acceleration_and_jerk_errors() {
    // From rest: a 2 mm jump is 2 m/s; a 1 mm jump is 1 m/s but 1000 m/s²; 10 µm is 0.01 m/s
    // and 10 m/s² (both fine) but 10 000 m/s³.
    for (jump, want) in [
        (2e-3, PandaError::CartesianVelocityLimits),
        (1e-3, PandaError::CartesianVelocityDiscontinuity),
        (1e-5, PandaError::CartesianAccelerationDiscontinuity),
    ] {
        let mut p = raw();
        p.step(Some((&at(&p, Vector3::zeros()), None))).unwrap();
        let e = p
            .step(Some((&at(&p, Vector3::new(0.0, jump, 0.0)), None)))
            .unwrap_err();
        assert_eq!(e, want, "jump {jump}");
        assert_eq!(e.name(), want.to_string());
    }
    // Rotation: 3 mrad in one cycle is 3 rad/s.
    let mut p = raw();
    p.step(Some((&at(&p, Vector3::zeros()), None))).unwrap();
    let start = p.state().o_t_ee;
    let turned = Isometry3::from_parts(
        start.translation,
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 3e-3) * start.rotation,
    );
    assert_eq!(
        p.step(Some((&to_matrix(&turned), None))).unwrap_err(),
        PandaError::CartesianVelocityLimits
    );
}

#[test]
fn joint_errors_after_ik() {
    let side = Vector3::y();
    // Joint jerk: a Cartesian acceleration step of 3 m/s² (3000 m/s³, inside the Cartesian
    // limits) at 0.31 m from joint 1 is ~10 rad/s² but ~10 000 rad/s³ for joint 1.
    let mut p = raw();
    let e = drive(&mut p, side, 0.5, |t| if t < 1e-3 { 3000.0 } else { 0.0 });
    assert_eq!(e, Some(PandaError::JointAccelerationDiscontinuity));
    // Joint acceleration: a gentle jerk of 1500 m/s³ ramps the acceleration past 15 rad/s² of
    // joint 1 (about 4.6 m/s²) while every Cartesian limit holds.
    let mut p = raw();
    let e = drive(&mut p, side, 0.5, |t| if t < 8e-3 { 1500.0 } else { 0.0 });
    assert_eq!(e, Some(PandaError::JointVelocityDiscontinuity));
    // Joint velocity: 1 m/s² held until joint 1 turns faster than 2.175 rad/s (~0.7 m/s).
    let mut p = raw();
    let e = drive(&mut p, side, 1.5, |t| if t < 1e-3 { 1000.0 } else { 0.0 });
    assert_eq!(e, Some(PandaError::JointVelocityLimits));
    // Joint position: start with joint 7 at 2.85 rad and turn the flange about its axis.
    let mut q = Q_HOME;
    q[6] = 2.85;
    let mut p = SimPanda::new(PandaConfig {
        lowpass_cutoff_hz: None,
        q_initial: q,
        ..PandaConfig::default()
    });
    let start = p.state().o_t_ee;
    let mut got = None;
    for k in 0..2000 {
        let x = (k as f64 / 2000.0).min(1.0);
        let s = x * x * x * (10.0 - 15.0 * x + 6.0 * x * x);
        // The flange z axis points down, so a negative turn about base z turns joint 7 up.
        let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -0.2 * s) * start.rotation;
        if let Err(e) = p.step(Some((
            &to_matrix(&Isometry3::from_parts(start.translation, r)),
            None,
        ))) {
            got = Some(e);
            break;
        }
    }
    assert_eq!(got, Some(PandaError::JointPositionLimits));
}

#[test]
fn start_pose_frame_nonfinite_and_lost_packets() {
    let mut p = raw();
    assert_eq!(
        p.step(Some((&at(&p, Vector3::new(0.005, 0.0, 0.0)), None)))
            .unwrap_err(),
        PandaError::StartPoseInvalid
    );
    let mut p = raw();
    let mut m = at(&p, Vector3::zeros());
    m[0] *= 1.1; // not a rotation
    assert_eq!(
        p.step(Some((&m, None))).unwrap_err(),
        PandaError::InvalidFrame
    );
    let mut p = raw();
    let mut m = at(&p, Vector3::zeros());
    m[12] = f64::NAN;
    assert_eq!(
        p.step(Some((&m, None))).unwrap_err(),
        PandaError::NonFiniteCommand
    );
    let mut p = raw();
    p.step(Some((&at(&p, Vector3::zeros()), None))).unwrap();
    for _ in 0..20 {
        p.step(None).expect("up to 20 lost cycles are tolerated");
    }
    assert_eq!(
        p.step(None).unwrap_err(),
        PandaError::CommunicationConstraints
    );
}

#[test]
fn an_error_holds_until_recovery() {
    let mut p = raw();
    p.step(Some((&at(&p, Vector3::zeros()), None))).unwrap();
    let q_before = p.state().q;
    let e = p
        .step(Some((&at(&p, Vector3::new(0.01, 0.0, 0.0)), None)))
        .unwrap_err();
    // Further commands are refused with the same error; the robot does not move.
    assert_eq!(
        p.step(Some((&at(&p, Vector3::zeros()), None))).unwrap_err(),
        e
    );
    assert_eq!(p.state().q, q_before);
    assert_eq!(p.state().last_error, Some(e));
    p.recover();
    assert!(p.state().last_error.is_none());
    p.step(Some((&at(&p, Vector3::zeros()), None))).unwrap();
}
