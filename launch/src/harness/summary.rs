//! The metrics of a run recorded by `hrc up` (`docs/design.md` §7), computed from its ground
//! truth and setpoints exactly as `hrc sim` computes them in lockstep.

use anyhow::Result;
use nalgebra::Vector3;
use nodes::stages::controllers::Output;
use sim_robot::judge::{Finish, SETTLE_S};
use sim_robot::scenario::Scenario;

use super::metrics::RunMetrics;
use crate::ops::recording::reader::Recording;
use crate::ops::recording::schema::SetpointRec;

/// The metrics of a recorded run of scenario `sc` whose hand left at `hand_left` (s), and
/// whether it passed (safe, and done within the scenario's budget).
pub fn from_recording(
    rec: &Recording,
    sc: &Scenario,
    hand_left: f64,
) -> Result<(RunMetrics, bool)> {
    let planner = nodes::planner::planner_for(&sc.cell, None)?;
    let (mut m, _) = super::sim::metrics_for(&planner, &sc.cell);
    let mut sps: Vec<&SetpointRec> = rec.setpoints.iter().map(|a| &a.rec).collect();
    sps.sort_by_key(|s| s.header.stamps_ns.planner_out);
    let mut next = 0;
    let mut last: Option<&SetpointRec> = None;
    let mut finish = Finish::new(SETTLE_S);
    let mut t_end = 0.0;
    for tr in rec.truth.iter().map(|a| &a.rec) {
        let mono = tr.header.stamps_ns.capture;
        while next < sps.len() && sps[next].header.stamps_ns.planner_out <= mono {
            let s = sps[next];
            m.planner_step(&Output {
                position: Vector3::from(s.position),
                velocity: Vector3::from(s.velocity),
                alpha: s.alpha,
                alpha_hat: s.alpha_hat,
                state: s.state as usize,
                done: s.done,
                compute_ns: (s.compute_us * 1e3) as u64,
            });
            last = Some(s);
            next += 1;
        }
        let ee = Vector3::from(tr.ee);
        if let Some(s) = last {
            finish.observe(tr.scenario_time_s, s.done, &Vector3::from(s.position), &ee);
        }
        m.tick(
            tr.scenario_time_s,
            &ee,
            tr.q.as_ref(),
            tr.hand.map(Vector3::from).as_ref(),
            tr.person().as_ref(),
        );
        t_end = tr.scenario_time_s;
    }
    for _ in 0..rec.states.last().map_or(0, |s| s.rec.robot_errors) {
        m.limit_violation();
    }
    let mut metrics = m.finish(finish.done_at(), t_end);
    metrics.shield =
        sim_robot::metrics::ShieldFigures::from_modes(rec.states.iter().map(|s| s.rec.mode), t_end);
    let passed = super::sim::passed(sc, hand_left, &metrics, finish.done_at());
    Ok((metrics, passed))
}
