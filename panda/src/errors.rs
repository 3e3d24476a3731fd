//! The reasons a Panda aborts a Cartesian pose motion, with libfranka's names.

/// A controller error, named as libfranka 0.9.2 names it (`franka::Errors`), except
/// `NonFiniteCommand`, which libfranka raises as an exception before sending.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, thiserror::Error)]
pub enum PandaError {
    /// Translational or rotational velocity of the command above the limit.
    #[error("cartesian_motion_generator_velocity_limits_violation")]
    CartesianVelocityLimits,
    /// Acceleration of the command above the limit.
    #[error("cartesian_motion_generator_velocity_discontinuity")]
    CartesianVelocityDiscontinuity,
    /// Jerk of the command above the limit.
    #[error("cartesian_motion_generator_acceleration_discontinuity")]
    CartesianAccelerationDiscontinuity,
    /// The IK solution leaves the joint position range.
    #[error("cartesian_motion_generator_joint_position_limits_violation")]
    JointPositionLimits,
    /// The IK solution moves a joint faster than its limit.
    #[error("cartesian_motion_generator_joint_velocity_limits_violation")]
    JointVelocityLimits,
    /// Joint acceleration above the limit.
    #[error("cartesian_motion_generator_joint_velocity_discontinuity")]
    JointVelocityDiscontinuity,
    /// Joint jerk above the limit.
    #[error("cartesian_motion_generator_joint_acceleration_discontinuity")]
    JointAccelerationDiscontinuity,
    /// The first command of a motion is not the current pose.
    #[error("cartesian_position_motion_generator_start_pose_invalid")]
    StartPoseInvalid,
    /// The commanded matrix is not a homogeneous transform with an orthonormal rotation.
    #[error("cartesian_position_motion_generator_invalid_frame_flag")]
    InvalidFrame,
    /// Too many consecutive 1 ms cycles without a command.
    #[error("communication_constraints_violation")]
    CommunicationConstraints,
    /// A command with NaN or infinity (libfranka: an exception before sending).
    #[error("non_finite_command")]
    NonFiniteCommand,
}

impl PandaError {
    /// Every variant.
    pub const ALL: [PandaError; 11] = [
        PandaError::CartesianVelocityLimits,
        PandaError::CartesianVelocityDiscontinuity,
        PandaError::CartesianAccelerationDiscontinuity,
        PandaError::JointPositionLimits,
        PandaError::JointVelocityLimits,
        PandaError::JointVelocityDiscontinuity,
        PandaError::JointAccelerationDiscontinuity,
        PandaError::StartPoseInvalid,
        PandaError::InvalidFrame,
        PandaError::CommunicationConstraints,
        PandaError::NonFiniteCommand,
    ];

    /// libfranka's name for the error.
    pub fn name(&self) -> String {
        self.to_string()
    }
}
