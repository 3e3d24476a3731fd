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
    metrics.tracking = Some(tracking(rec, sc));
    metrics.shield =
        sim_robot::metrics::ShieldFigures::from_modes(rec.states.iter().map(|s| s.rec.mode), t_end);
    let passed = super::sim::passed(sc, hand_left, &metrics, finish.done_at());
    Ok((metrics, passed))
}

/// The tracking figures of a recorded run (`sim_robot::tracking`), sampled every planner
/// period (10 ms) of ground truth against the newest estimate published by then, as the
/// planner would have it: a track counts as valid while its newest frame is at most the
/// tracker's `valid_age_s` old at that moment, however long ago the estimate was sent.
fn tracking(rec: &Recording, sc: &Scenario) -> sim_robot::tracking::TrackingFigures {
    const PERIOD_S: f64 = 0.01;
    let mut meter = sim_robot::tracking::TrackingMeter::new(&sc.cell.markers, PERIOD_S);
    let valid_age_s = sc.cell.perception.valid_age_s;
    let mut est: Vec<_> = rec.obstacles.iter().map(|a| &a.rec).collect();
    est.sort_by_key(|o| o.header.stamps_ns.perception_out);
    let mut next = 0;
    let mut newest = None;
    let mut due = 0.0;
    for tr in rec.truth.iter().map(|a| &a.rec) {
        if tr.scenario_time_s + 1e-9 < due {
            continue;
        }
        due = tr.scenario_time_s + PERIOD_S;
        let mono = tr.header.stamps_ns.capture;
        while next < est.len() && est[next].header.stamps_ns.perception_out <= mono {
            newest = Some(est[next]);
            next += 1;
        }
        let Some(o) = newest else { continue };
        // What the planner holds at this moment: the newest estimate, its tracks aged by the
        // time since it was made (no estimate for a while — a stalled perception, a cut link —
        // leaves a track that was valid when sent but no longer is).
        let held_s = (mono as f64 * 1e-9 - o.time_s).max(0.0);
        meter.observe_tracks(
            tr.scenario_time_s,
            |point, id| {
                o.points
                    .iter()
                    .find(|p| p.point == point.name() && p.marker_id == id && p.status == "valid")
                    .filter(|p| p.age_s.is_some_and(|a| a + held_s <= valid_age_s))
                    .map(|p| Vector3::from(p.mean))
            },
            |point| match point {
                body::Point::RightWrist if tr.hand.is_some() => tr.hand.map(Vector3::from),
                point => tr.body.map(|b| Vector3::from(b[point as usize])),
            },
        );
    }
    meter.figures()
}
