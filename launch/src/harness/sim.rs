//! `hrc sim`: the lockstep engine (`sim_robot::lockstep`), here with the recorder's encoder as
//! its tap for `hrc sim --mcap` (the recorder's channels, on the virtual clock).

pub use sim_robot::lockstep::*;

use std::path::Path;

use anyhow::Result;
use nodes::stages::planner::RobotFeedback;
use sim_robot::scenario::Scenario;

use crate::ops::recording::encode::RunEncoder;

/// The engine's messages into a recording, as the recorder writes the processes'.
pub struct Recorder<'a>(pub &'a mut RunEncoder);

impl Tap for Recorder<'_> {
    fn records(&self) -> bool {
        true
    }
    fn marker(&mut self, m: &msgs::MarkerObservation, now: u64) {
        self.0.marker(m, now);
    }
    fn estimate(&mut self, _t: f64, e: &msgs::ObstacleEstimate, now: u64) -> bool {
        self.0.obstacle(e, now);
        true
    }
    fn setpoint(&mut self, _t: f64, sp: &msgs::Setpoint, _fb: &RobotFeedback, now: u64) -> bool {
        self.0.setpoint(sp, now);
        true
    }
    fn cycle(&mut self, c: &CycleMsgs<'_>, now: u64) {
        self.0.command(&c.command, now);
        self.0.state(&c.state, now);
        self.0.truth(&c.truth, now);
        self.0.tick(now);
    }
}

/// Run a scenario and record every stage's messages into `enc`.
pub fn run_recorded(
    sc: &Scenario,
    base_dir: &Path,
    opts: &SimOptions,
    enc: &mut RunEncoder,
) -> Result<SimRun> {
    Engine::new(sc, base_dir, opts)?.run(&mut Recorder(enc))
}
