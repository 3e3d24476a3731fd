//! The paper's online planner as a pure library: Braglia, Tagliavini, Pini, Biagiotti,
//! "Online Motion Planning for Safe Human–Robot Cooperation Using B-Splines and Hidden Markov
//! Models", *Robotics* 12(4):118, 2023.
//!
//! | idea | paper | module |
//! |---|---|---|
//! | cubic B-spline path | eq. (1)–(2) | [`bspline`] |
//! | time scaling of the phase | eq. (9) | [`timing`] |
//! | repulsion `chi / D_M` | eq. (5) | [`repulsion`] |
//! | mass-spring-damper control points | eq. (4), (6) | [`dynamics`] |
//! | GMM along the path | eq. (7) | [`gmm`] |
//! | left–right HMM, `a_{i,i+1} = phi(D_M)`, `alpha` | eq. (3), (8), (9) | [`hmm`] |
//! | the `xi` blend | eq. (10a), (10b) | [`xi`] |
//! | graded slowing, stopping-distance rule, repulsion across the hand's motion, evasion, guard | deviations (`docs/design.md` §9) | [`avoidance`] |
//! | one step of all of the above | – | [`planner`] |
//!
//! No I/O, no IPC, no clock but the step's own compute-time measurement: time is the `dt`
//! passed to [`Planner::step`]. Deviations from the paper are listed in `docs/planner.md`.
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod avoidance;
pub mod bspline;
pub mod config;
pub mod dynamics;
pub mod gmm;
pub mod hmm;
pub mod physical;
pub mod planner;
pub mod repulsion;
pub mod stats;
pub mod task;
pub mod timing;
pub mod xi;

pub use avoidance::AvoidanceConfig;
pub use config::{PlannerConfig, StateSource};
pub use planner::{BodySegment, ObstaclePoint, Planner, RobotInput, Setpoint};
pub use task::TaskConfig;

/// Everything that can go wrong in the planner.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlannerError {
    /// A B-spline needs at least four control points.
    #[error("a cubic B-spline needs at least {min} control points, got {got}")]
    TooFewControlPoints {
        /// Given.
        got: usize,
        /// Minimum.
        min: usize,
    },
    /// Interpolation needs one via-point per control point.
    #[error("interpolation needs {expected} via-points, got {got}")]
    ViaPointCount {
        /// Given.
        got: usize,
        /// Expected.
        expected: usize,
    },
    /// The collocation matrix is singular (coincident parameters).
    #[error("the interpolation system is singular")]
    SingularInterpolation,
    /// A configuration field is invalid.
    #[error("invalid configuration field `{field}`: {reason}")]
    Config {
        /// Dotted field path.
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// An obstacle point has a non-finite mean or covariance.
    #[error("obstacle point {index} is not finite")]
    NonFiniteObstacle {
        /// Index in the slice passed to `step`.
        index: usize,
    },
    /// An obstacle covariance is not symmetric positive semi-definite.
    #[error("obstacle point {index} has a covariance that is not symmetric positive semi-definite")]
    ObstacleCovariance {
        /// Index in the slice passed to `step`.
        index: usize,
    },
    /// More obstacle points than configured capacity.
    #[error("{got} obstacle points exceed max_obstacle_points = {max}")]
    TooManyObstacles {
        /// Given.
        got: usize,
        /// Capacity.
        max: usize,
    },
    /// The robot input is not finite.
    #[error("robot EE position is not finite")]
    NonFiniteRobot,
    /// Forward filtering needs the measured EE position.
    #[error("state_source = \"filter\" needs the measured EE position")]
    MissingRobotPosition,
    /// The external cap on alpha is not a finite number.
    #[error("alpha cap {cap} is not a finite number")]
    InvalidAlphaCap {
        /// Given.
        cap: f64,
    },
    /// The step length is not a positive finite number.
    #[error("step length dt = {dt} is not a positive finite number")]
    InvalidDt {
        /// Given.
        dt: f64,
    },
}
