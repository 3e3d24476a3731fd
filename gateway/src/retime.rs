//! A sample's times moved from one host's clock to another's: every stage stamp of its header
//! and the times in its body (an estimate's `time_s`). Incoming samples are moved with
//! [`crate::clock::Offset::to_local_oldest`] (older by the offset's bound), outgoing ones are
//! sent on this host's clock as they are.

use msgs::{Header, MarkerObservation, ObstacleEstimate, RobotState};

/// A payload whose times can be moved.
pub trait Retime: msgs::net::Wire {
    /// Move every time with `f` (ns → ns).
    fn retime(&mut self, f: &dyn Fn(u64) -> u64);
    /// The newest time the sample speaks for (ns): how old it is on arrival.
    fn newest_ns(&self) -> u64;
}

fn header(h: &mut Header, f: &dyn Fn(u64) -> u64) {
    for s in h.stamps_ns.iter_mut().filter(|s| **s != 0) {
        *s = f(*s).max(1);
    }
}

fn newest(h: &Header) -> u64 {
    h.stamps_ns.iter().copied().max().unwrap_or(0)
}

impl Retime for MarkerObservation {
    fn retime(&mut self, f: &dyn Fn(u64) -> u64) {
        header(&mut self.header, f);
    }
    fn newest_ns(&self) -> u64 {
        // An observation is as old as its frame.
        self.header
            .at(msgs::Stage::Capture)
            .unwrap_or_else(|| newest(&self.header))
    }
}

impl Retime for ObstacleEstimate {
    fn retime(&mut self, f: &dyn Fn(u64) -> u64) {
        header(&mut self.header, f);
        if self.time_s.is_finite() && self.time_s > 0.0 {
            self.time_s = f((self.time_s * 1e9).round() as u64) as f64 * 1e-9;
        }
    }
    fn newest_ns(&self) -> u64 {
        // What the planner and the bridge judge its age by: the estimate's time.
        if self.time_s.is_finite() && self.time_s > 0.0 {
            (self.time_s * 1e9).round() as u64
        } else {
            newest(&self.header)
        }
    }
}

impl Retime for RobotState {
    fn retime(&mut self, f: &dyn Fn(u64) -> u64) {
        header(&mut self.header, f);
        if self.deadline_ns != 0 {
            self.deadline_ns = f(self.deadline_ns);
        }
    }
    fn newest_ns(&self) -> u64 {
        newest(&self.header)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use msgs::Stage;

    #[test]
    fn every_time_moves_and_unset_stamps_stay_unset() {
        let mut e = ObstacleEstimate {
            time_s: 100.0,
            ..Default::default()
        };
        e.header.stamp(Stage::Capture, 99_000_000_000);
        e.header.stamp(Stage::PerceptionOut, 100_000_000_000);
        let back = |t: u64| t - 5_000_000_000;
        e.retime(&back);
        assert_eq!(e.header.at(Stage::Capture), Some(94_000_000_000));
        assert_eq!(e.header.at(Stage::PerceptionOut), Some(95_000_000_000));
        assert_eq!(e.header.at(Stage::PlannerIn), None);
        assert!((e.time_s - 95.0).abs() < 1e-9);
        assert_eq!(e.newest_ns(), 95_000_000_000);
        let mut m = MarkerObservation::default();
        m.header.stamp(Stage::Capture, 7_000_000_000);
        m.header.stamp(Stage::CameraOut, 7_040_000_000);
        m.retime(&back);
        assert_eq!(m.newest_ns(), 2_000_000_000);
    }
}
