//! The bridge stage, as `hrc sim` steps it in lockstep and the bridge process runs it at 1 kHz
//! (ros2_control style: read → update → write): the bridge cycle (filter, limits, watchdog,
//! separation monitor), an independent check of the commanded stream against the Panda's
//! Cartesian limits, the write to the robot backend, and recovery from a robot error (the
//! backend's error recovery, then a new bridge at rest where the robot was last measured).

use robot_bridge::{
    Backend, BackendError, Bridge, BridgeConfig, BridgeOutput, Limits, Measured, Motion,
    ObstacleIn, SetpointIn,
};

/// What one cycle did.
#[derive(Debug, Clone, PartialEq)]
pub struct Cycle {
    /// The bridge's output (command, mode, monitor verdict).
    pub out: BridgeOutput,
    /// The robot's state after the command (the last good one after an error).
    pub measured: Measured,
    /// The commanded stream broke the Panda's Cartesian limits this cycle.
    pub limit_violation: bool,
    /// The backend refused the command or the robot aborted the motion this cycle.
    pub robot_error: Option<BackendError>,
}

/// The bridge stage.
#[derive(Debug)]
pub struct BridgeStage {
    bridge: Bridge,
    last_cmd: Motion,
    measured: Measured,
    limit_violations: u64,
    robot_errors: u64,
}

impl BridgeStage {
    /// A bridge at rest where the robot was measured (`start`).
    pub fn new(cfg: BridgeConfig, start: Measured) -> Result<Self, String> {
        let bridge = Bridge::new(cfg, &start.pose)?;
        Ok(Self {
            last_cmd: bridge.last().motion,
            bridge,
            measured: start,
            limit_violations: 0,
            robot_errors: 0,
        })
    }

    /// The bridge.
    pub fn bridge(&self) -> &Bridge {
        &self.bridge
    }

    /// Cycles whose command broke the Panda's Cartesian limits.
    pub fn limit_violations(&self) -> u64 {
        self.limit_violations
    }

    /// Commands the backend refused or robot errors.
    pub fn robot_errors(&self) -> u64 {
        self.robot_errors
    }

    /// The robot's last measured state.
    pub fn measured(&self) -> &Measured {
        &self.measured
    }

    /// One 1 ms cycle at `now` (s) with the newest setpoint and obstacle messages, written to
    /// `backend`. Fails only when the backend cannot recover from an error.
    pub fn cycle(
        &mut self,
        now: f64,
        setpoint: Option<&SetpointIn>,
        obstacle: Option<&ObstacleIn>,
        backend: &mut dyn Backend,
    ) -> Result<Cycle, BackendError> {
        let q = self.measured.q;
        let out = *self.bridge.cycle(now, setpoint, obstacle, Some(&q), 1e-3);
        let limit_violation = Limits::PANDA.broken_by(&self.last_cmd, &out.motion, 1e-3);
        if limit_violation {
            self.limit_violations += 1;
        }
        self.last_cmd = out.motion;
        let robot_error = match backend.write(&out.o_t_ee) {
            Ok(m) => {
                self.measured = m;
                None
            }
            Err(e) => {
                self.robot_errors += 1;
                backend.recover()?;
                let cfg = *self.bridge.config();
                self.bridge = Bridge::new(cfg, &self.measured.pose).map_err(BackendError::Robot)?;
                self.last_cmd = self.bridge.last().motion;
                Some(e)
            }
        };
        Ok(Cycle {
            out,
            measured: self.measured,
            limit_violation,
            robot_error,
        })
    }
}
