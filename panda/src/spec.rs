//! Franka Emika Panda facts (Franka documentation, libfranka 0.9.2): the modified DH table
//! (Craig convention), the flange, joint and Cartesian limits, and a comfortable posture.

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};

/// Number of joints.
pub const DOF: usize = 7;

/// DH `a_{i-1}` (m), modified convention.
pub const DH_A: [f64; DOF] = [0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088];
/// DH `d_i` (m).
pub const DH_D: [f64; DOF] = [0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0];
/// DH `alpha_{i-1}` (rad).
pub const DH_ALPHA: [f64; DOF] = [
    0.0, -FRAC_PI_2, FRAC_PI_2, FRAC_PI_2, -FRAC_PI_2, FRAC_PI_2, FRAC_PI_2,
];
/// Flange offset along the last joint axis (m).
pub const FLANGE_D: f64 = 0.107;

/// Upper joint limits (rad).
pub const Q_MAX: [f64; DOF] = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973];
/// Lower joint limits (rad).
pub const Q_MIN: [f64; DOF] = [
    -2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973,
];
/// Joint velocity limits (rad/s).
pub const DQ_MAX: [f64; DOF] = [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61];
/// Joint acceleration limits (rad/s²).
pub const DDQ_MAX: [f64; DOF] = [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0];
/// Joint jerk limits (rad/s³).
pub const DDDQ_MAX: [f64; DOF] = [7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0];

/// Cartesian translation limits: velocity (m/s), acceleration (m/s²), jerk (m/s³).
pub const TRANS_LIMITS: [f64; 3] = [1.7, 13.0, 6500.0];
/// Cartesian rotation limits: velocity (rad/s), acceleration (rad/s²), jerk (rad/s³).
pub const ROT_LIMITS: [f64; 3] = [2.5, 25.0, 12500.0];
/// Elbow limits: velocity (rad/s), acceleration (rad/s²), jerk (rad/s³).
pub const ELBOW_LIMITS: [f64; 3] = [2.175, 10.0, 5000.0];

/// The control period (s).
pub const CYCLE_S: f64 = 1e-3;

/// libfranka's "ready" posture; the flange is at about (0.3069, 0, 0.5903) m, pointing down.
pub const Q_HOME: [f64; DOF] = [
    0.0,
    -FRAC_PI_4,
    0.0,
    -3.0 * FRAC_PI_4,
    0.0,
    FRAC_PI_2,
    FRAC_PI_4,
];
