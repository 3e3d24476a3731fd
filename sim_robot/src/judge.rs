//! When a simulated run is over, one definition for the simulated cell's process, the lockstep
//! engine and the summary of a recorded run: every pass is *done* once the planner reports its
//! passes done and the measured flange is within [`GOAL_TOLERANCE_M`] of the planner's goal; the
//! robot has *settled* [`SETTLE_S`] after that; the run is *finished* once it has settled and
//! the hand has left the cell.

use nalgebra::Vector3;

/// The flange is on the goal within this (m).
pub const GOAL_TOLERANCE_M: f64 = 5e-3;
/// The robot must rest on the goal this long before the run counts as finished (s).
pub const SETTLE_S: f64 = 0.5;

/// Tracks when a run is done, settled and finished.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Finish {
    settle_s: f64,
    done_at: Option<f64>,
}

impl Finish {
    /// Settled `settle_s` after done.
    pub fn new(settle_s: f64) -> Self {
        Self {
            settle_s,
            done_at: None,
        }
    }

    /// At scenario time `t` the planner reported `planner_done` with its setpoint at `goal`, and
    /// the flange was measured at `ee`: the first such moment with the flange on the goal is
    /// when every pass was done.
    pub fn observe(&mut self, t: f64, planner_done: bool, goal: &Vector3<f64>, ee: &Vector3<f64>) {
        if planner_done && self.done_at.is_none() && (ee - goal).norm() < GOAL_TOLERANCE_M {
            self.done_at = Some(t);
        }
    }

    /// When every pass was done, if it was.
    pub fn done_at(&self) -> Option<f64> {
        self.done_at
    }

    /// The robot has rested on the goal for the settle time by `t`.
    pub fn settled(&self, t: f64) -> bool {
        self.done_at.is_some_and(|d| t - d > self.settle_s)
    }

    /// Settled, and the hand left the cell (at `hand_left`) before `t`.
    pub fn finished(&self, t: f64, hand_left: f64) -> bool {
        self.settled(t) && t > hand_left
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn done_on_the_goal_settled_after_the_settle_time_finished_once_the_hand_left() {
        let goal = Vector3::new(0.4, 0.3, 0.3);
        let mut f = Finish::new(SETTLE_S);
        f.observe(1.0, false, &goal, &goal);
        f.observe(2.0, true, &goal, &(goal + Vector3::new(0.006, 0.0, 0.0)));
        assert_eq!(f.done_at(), None, "done but 6 mm off the goal");
        f.observe(3.0, true, &goal, &(goal + Vector3::new(0.004, 0.0, 0.0)));
        f.observe(3.2, true, &goal, &goal);
        assert_eq!(f.done_at(), Some(3.0), "the first moment counts");
        assert!(!f.settled(3.5) && f.settled(3.51));
        assert!(!f.finished(4.0, 5.0) && f.finished(5.1, 5.0));
    }
}
