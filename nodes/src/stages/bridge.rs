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
    /// The robot cycle of the state the last bridge cycle ran on.
    clock: u64,
    /// A new motion starts: its first command is the robot's pose, and the clock starts from
    /// the state that answers it.
    resync: bool,
    limit_violations: u64,
    robot_errors: u64,
}

/// Longest gap in the robot's clock (cycles) the bridge catches up on in one step: the robot
/// carries a motion on through at most this many cycles without a command
/// (`communication_constraints_violation` after it). A longer gap is a new motion (after a
/// recovery): the bridge starts it with one ordinary 1 ms step.
const MAX_CATCH_UP_CYCLES: u64 = 20;

impl BridgeStage {
    /// A bridge at rest where the robot was measured (`start`).
    pub fn new(cfg: BridgeConfig, start: Measured) -> Result<Self, String> {
        let bridge = Bridge::new(cfg, &start.pose)?;
        Ok(Self {
            last_cmd: bridge.last().motion,
            bridge,
            clock: start.cycle,
            resync: true,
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
        let paced = backend.paced_by_robot();
        let dt = if !paced {
            1e-3
        } else if self.resync {
            0.0
        } else {
            match self.measured.cycle.saturating_sub(self.clock) {
                ms @ 0..=MAX_CATCH_UP_CYCLES => ms as f64 * 1e-3,
                _ => 1e-3,
            }
        };
        self.clock = self.measured.cycle;
        let (out, limit_violation) = if dt > 0.0 {
            let out = *self.bridge.cycle(now, setpoint, obstacle, Some(&q), dt);
            let limit_violation = Limits::PANDA.broken_by(&self.last_cmd, &out.motion, dt);
            if limit_violation {
                self.limit_violations += 1;
            }
            self.last_cmd = out.motion;
            (out, limit_violation)
        } else {
            // No robot time has passed (its state is late): the same command again.
            (*self.bridge.last(), false)
        };
        let robot_error = match backend.write(&out.o_t_ee) {
            Ok(m) => {
                if paced && std::mem::take(&mut self.resync) {
                    self.clock = m.cycle.saturating_sub(1);
                }
                self.measured = m;
                None
            }
            Err(e) => {
                self.robot_errors += 1;
                backend.recover()?;
                // Start again where the robot is now (its reflex may have ended a cycle
                // later than the last state the bridge saw): the new motion's first command
                // must be the robot's pose.
                if let Ok(m) = backend.read() {
                    self.measured = m;
                }
                let cfg = *self.bridge.config();
                self.bridge = Bridge::new(cfg, &self.measured.pose).map_err(BackendError::Robot)?;
                self.last_cmd = self.bridge.last().motion;
                self.resync = true;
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
