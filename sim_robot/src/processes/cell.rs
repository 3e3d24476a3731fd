//! `hrc node sim_robot`: the simulated cell. The operator's hand moves by the scenario, the
//! camera sees its marker (fps, latency, noise, dropouts) and publishes observations, and the
//! simulated Panda answers every 1 kHz command of the bridge with its measured state. Ground
//! truth (true hand, flange) goes out for the recorder and the metrics. With a rendered camera
//! (`source = "rendered"`) the cell publishes that camera's frames instead
//! ([`super::frames`]) and a detector (the camera process, or perception itself) finds the
//! marker in them. Each camera publishes on its own topics (`camera/markers` or
//! `camera/<k>/markers`, `camera/frames` or `camera/<k>/frames`), on its own clock.
//!
//! The scenario clock starts with the first command that carries a planner setpoint (the whole
//! pipeline is up), so the hand arrives when the robot is moving, as in `hrc sim`. The process
//! ends by itself (exit 0) once the run is finished (`crate::judge`: every pass done, the robot
//! settled on the goal, the hand gone), or at the scenario's `max_duration_s`.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use anyhow::{Context, Result};
use iceoryx2::prelude::*;
use msgs::clock::{now_ns, ns_to_s};
use msgs::ipc::{Ipc, Svc};
use msgs::{GroundTruth, Header, MarkerObservation, RobotState, Stage, command_flags, topics};
use nalgebra::Vector3;
use robot_bridge::{Backend, Measured};
use serde::Deserialize;

use super::{SimArgs, frames as sim_frames};
use crate::camera::{CameraSource, SimCamera};
use crate::judge::{Finish, SETTLE_S};
use crate::scenario::load_scenario;
use crate::{PandaConfig, SimBackend};

/// No command for this long: the bridge may be gone (its 1 kHz stream has stopped), so the
/// state is published without one (ns).
const BRIDGE_GONE_NS: u64 = 20_000_000;

/// `[sim_robot]` process settings.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimCellConfig {
    /// Seed override (the scenario's seed without it).
    pub seed: Option<u64>,
    /// Seconds the robot must rest on the goal before the run counts as finished.
    pub settle_s: f64,
    /// Real-time settings.
    pub rt: msgs::rt::RtConfig,
}

impl Default for SimCellConfig {
    fn default() -> Self {
        Self {
            seed: None,
            settle_s: SETTLE_S,
            rt: Default::default(),
        }
    }
}

/// A camera observation as the cell publishes it: exposed at `capture_ns`, published at
/// `out_ns`, its own sequence number `seq` as its source. The lockstep recording builds it here
/// too.
pub fn marker_msg(
    marker_id: u32,
    position_cam: &Vector3<f64>,
    capture_ns: u64,
    out_ns: u64,
    seq: u64,
) -> MarkerObservation {
    let mut header = Header::new(seq);
    header.source_seq = seq;
    header.stamp(Stage::Capture, capture_ns);
    header.stamp(Stage::CameraOut, out_ns);
    MarkerObservation {
        header,
        position_cam: (*position_cam).into(),
        marker_id,
        camera: 0,
    }
}

/// The cell's ground truth at scenario time `t`, taken at `now_ns`: the person (if in the cell;
/// the hand is their right wrist), the flange and the joints, whether the hand's motion and the
/// whole run are over.
pub fn truth_msg(
    now_ns: u64,
    t: f64,
    person: Option<&body::Skeleton>,
    ee: &Vector3<f64>,
    q: &[f64; 7],
    hand_done: bool,
    finished: bool,
) -> GroundTruth {
    let mut header = Header::new(0);
    header.stamp(Stage::Capture, now_ns);
    // The hand's marker is on the right wrist.
    let hand = person.map(|s| s.at(body::Point::RightWrist));
    GroundTruth {
        header,
        scenario_time_s: t,
        hand: hand.map_or([0.0; 3], Into::into),
        ee: (*ee).into(),
        q: *q,
        hand_present: hand.is_some() as u32,
        hand_done: hand_done as u32,
        finished: finished as u32,
        body_present: person.is_some() as u32,
        body: person.map_or([[0.0; 3]; msgs::BODY_POINTS], crate::person::points_msg),
        hand_length_m: person.map_or(0.0, |s| s.hand_m),
    }
}

fn state_msg(m: &Measured, errors: u64, error: bool) -> RobotState {
    RobotState {
        header: Header::new(0),
        o_t_ee: panda::to_matrix(&m.pose),
        q: m.q,
        cycle: m.cycle,
        robot_errors: errors,
        error: error as u32,
        speed_scale: 1.0,
        ..Default::default()
    }
}

/// Run the simulated cell until it finishes or a termination signal arrives.
pub fn run(common: &SimArgs) -> Result<()> {
    let cfg: SimCellConfig = nodes::load_config(common.config.as_deref())?;
    anyhow::ensure!(
        cfg.settle_s.is_finite() && (0.0..=60.0).contains(&cfg.settle_s),
        "settle_s must be in [0, 60] s, got {}",
        cfg.settle_s
    );
    nodes::common::apply_rt(&cfg.rt)?;
    let (sc, dir) = load_scenario(common.scenario.as_deref())?;
    let hand = sc.hand_trajectory(&dir).map_err(anyhow::Error::msg)?;
    let seed = cfg.seed.unwrap_or(sc.seed);
    let rendered = sc.sim_camera.source == CameraSource::Rendered;
    // The marker cameras run in the loop; each rendered one in its own thread.
    let mut camera = SimCamera::new(sc.sim_camera, seed);
    let mut extra = crate::lockstep::extra_cameras(&sc, seed)?;
    let clock = Arc::new(sim_frames::Clock::default());
    let mut frames = Vec::new();
    for (k, c) in sc.cameras().enumerate() {
        if c.source == CameraSource::Rendered {
            frames.push(sim_frames::spawn(
                common.prefix.clone(),
                &sc,
                k,
                hand.clone(),
                seed,
                clock.clone(),
            )?);
        }
    }
    let mut robot = SimBackend::new(PandaConfig::at_task_start(&sc.cell.task)?);
    let ipc = Ipc::new("sim_robot", &common.prefix)?;
    // Every command is kept for up to a second (the largest buffer): a stall of this process
    // (SIGSTOP, a swapped-out page) is caught up command by command when it resumes, as the
    // real robot, which cannot stall, would have lived them.
    let commands = ipc.subscriber(topics::COMMAND, msgs::ipc::MAX_BUFFER, true)?;
    let setpoints = ipc.subscriber(topics::SETPOINT, 1, false)?;
    let mut feedback = ipc.publisher(topics::FEEDBACK)?;
    let mut markers = ipc.publisher(topics::MARKERS)?;
    let mut extra_markers = (1..sc.cell.camera_count())
        .map(|k| ipc.publisher(topics::markers(k).expect("validated count")))
        .collect::<Result<Vec<_>, _>>()?;
    let mut truth = ipc.publisher(topics::GROUND_TRUTH)?;
    let waitset = WaitSetBuilder::new()
        .create::<Svc>()
        .context("creating the WaitSet")?;
    let listener = commands.listener().context("command listener")?;
    let on_command = waitset
        .attach_notification(listener)
        .context("attaching the command listener")?;
    let _tick = waitset
        .attach_interval(Duration::from_millis(1))
        .context("attaching the 1 ms interval")?;
    let mut meas = robot.read()?;
    let mut errors = 0u64;
    let mut in_error = false;
    let mut t0: Option<u64> = None;
    // Read by the shut-down below as well as by the step.
    let last_command = std::cell::Cell::new(0u64);
    let started = std::cell::Cell::new(false);
    let mut last_cycle: Option<u64> = None;
    let mut finish = Finish::new(cfg.settle_s);
    let mut goal = None::<Vector3<f64>>;
    let mut done = false;
    let hand_end = hand.window().map_or(0.0, |w| w.1);
    feedback.send(state_msg(&meas, errors, in_error))?;
    tracing::info!(
        scenario = sc.name,
        "simulated cell up, waiting for the bridge"
    );
    msgs::health::ready("simulated cell up");
    let step = |woke_on_command: bool| -> Result<bool> {
        let now = now_ns();
        if woke_on_command {
            commands.clear_events();
        }
        let mut any = false;
        while let Some(cmd) = commands.receive()? {
            any = true;
            last_command.set(now);
            // A new bridge's stream counts its cycles from 1 again: the old stream has ended,
            // and the robot ends that motion at rest where it stands (as a real Panda stops
            // when its packets cease), so the new stream starts a new motion. Judged by the
            // stream itself, never by the time since the last command (a stall of this
            // process would look the same).
            if last_cycle.is_some_and(|c| cmd.cycle <= c) && !in_error {
                robot.stream_lost();
                meas = robot.read()?;
                tracing::warn!("a new command stream: the robot's motion starts anew at rest");
            }
            // Commands this process never received (it stalled for longer than its buffer holds):
            // the robot lives those cycles as lost packets, as a real Panda does — the motion
            // carried on, more than 20 in a row a reflex the bridge recovers.
            if let Some(c) = last_cycle
                && cmd.cycle > c + 1
                && !in_error
            {
                tracing::warn!(
                    lost = cmd.cycle - c - 1,
                    "commands lost (this process stalled past its buffer): lost packets to the robot"
                );
                for _ in c + 1..cmd.cycle {
                    match robot.lose_cycle() {
                        Ok(m) => meas = m,
                        Err(e) => {
                            errors += 1;
                            in_error = true;
                            tracing::warn!("simulated Panda: {e}");
                            break;
                        }
                    }
                }
            }
            last_cycle = Some(cmd.cycle);
            if cmd.flags & command_flags::RECOVER != 0 && in_error {
                robot.recover()?;
                in_error = false;
                meas = robot.read()?;
            }
            if t0.is_none() && cmd.header.at(Stage::PlannerOut).is_some() {
                t0 = Some(now);
                clock.start_ns.store(now, Ordering::Release);
                tracing::info!("first planner setpoint reached the robot: scenario clock started");
            }
            if !in_error {
                match robot.write(&cmd.o_t_ee) {
                    Ok(m) => meas = m,
                    Err(e) => {
                        errors += 1;
                        in_error = true;
                        tracing::warn!("simulated Panda: {e}");
                    }
                }
            }
            let mut st = state_msg(&meas, errors, in_error);
            st.header.inherit(&cmd.header);
            st.cycle = cmd.cycle;
            feedback.send(st)?;
            // Ground truth per command, at the time the bridge sent it: after a stall the
            // queued commands are caught up with the person where they were then, so the
            // judging data has no hole.
            if let Some(start) = t0 {
                let at = cmd
                    .header
                    .at(Stage::BridgeOut)
                    .unwrap_or(now)
                    .clamp(start, now);
                let tc = ns_to_s(at - start);
                let person = sc.person_at(tc, hand.at(tc));
                truth.send(truth_msg(
                    at,
                    tc,
                    person.as_ref(),
                    &meas.pose.translation.vector,
                    &meas.q,
                    tc > hand_end,
                    false,
                ))?;
            }
        }
        let gone = t0.is_some() && now.saturating_sub(last_command.get()) > BRIDGE_GONE_NS;
        started.set(t0.is_some());
        if !any && (t0.is_none() || gone) {
            // Until a bridge runs, and whenever it has gone silent (killed, restarting), keep
            // publishing the robot's state: a new subscriber receives it with the next sample,
            // so a restarted bridge takes over the robot where it stands.
            feedback.send(state_msg(&meas, errors, in_error))?;
        }
        let Some(start) = t0 else { return Ok(true) };
        let t = ns_to_s(now.saturating_sub(start));
        if !frames.is_empty() {
            clock.set_q(&meas.q);
        }
        if !any && gone {
            // No bridge (killed, restarting, stopped): the robot rests where it stands and the
            // person goes on; the ground truth says so every millisecond, so that the metrics
            // see the person near a robot nobody commands.
            let person = sc.person_at(t, hand.at(t));
            truth.send(truth_msg(
                now,
                t,
                person.as_ref(),
                &meas.pose.translation.vector,
                &meas.q,
                t > hand_end,
                false,
            ))?;
        }
        // The marker camera runs here; the rendered one publishes frames from its thread.
        while !rendered
            && let Some(d) = camera.poll(t, |tc| sc.view_at(tc, hand.at(tc), Some(&meas.q)))
        {
            let capture = start + msgs::clock::s_to_ns(d.obs.capture_time);
            markers.send(marker_msg(
                d.marker_id,
                &d.obs.position_cam,
                capture,
                now_ns(),
                markers.next_seq(),
            ))?;
        }
        // Cameras 1, 2, … on their own clocks and topics (a rendered one from its thread).
        for ((k, cam), out) in extra.iter_mut().enumerate().zip(&mut extra_markers) {
            if cam.config().source == CameraSource::Rendered {
                continue;
            }
            while let Some(d) = cam.poll(t, |tc| sc.view_at(tc, hand.at(tc), Some(&meas.q))) {
                let capture = start + msgs::clock::s_to_ns(d.obs.capture_time);
                let mut m = marker_msg(
                    d.marker_id,
                    &d.obs.position_cam,
                    capture,
                    now_ns(),
                    out.next_seq(),
                );
                m.camera = k as u32 + 1;
                out.send(m)?;
            }
        }
        if let Some(sp) = setpoints.latest()? {
            done = sp.done != 0;
            goal = Some(Vector3::from(sp.position));
        }
        let ee = meas.pose.translation.vector;
        if let Some(g) = &goal {
            finish.observe(t, done, g, &ee);
        }
        let finished = finish.finished(t, hand_end);
        if finished {
            let person = sc.person_at(t, hand.at(t));
            truth.send(truth_msg(
                now,
                t,
                person.as_ref(),
                &ee,
                &meas.q,
                t > hand_end,
                finished,
            ))?;
        }
        if finished {
            tracing::info!(
                t,
                "every pass done and the robot settled: the run is finished"
            );
            return Ok(false);
        }
        if t > sc.max_duration_s {
            tracing::warn!(
                t,
                "scenario max_duration_s reached before the task finished"
            );
            return Ok(false);
        }
        Ok(true)
    };
    let mut step = step;
    let mut r = nodes::common::drive(&waitset, &on_command, &mut step);
    if matches!(
        r,
        Ok(iceoryx2::waitset::WaitSetRunResult::TerminationRequest)
    ) && started.get()
    {
        // Asked to stop while a bridge may still be bringing the robot to rest (a supervisor
        // that died signals every process at once; systemd may too): go on simulating the
        // robot for its commands until their stream ends, at most 3 s, so that the robot comes
        // to rest in the cell rather than freezing mid-motion with the cell's end.
        let until = now_ns() + 3_000_000_000;
        let mut on = true;
        while on && now_ns() < until && now_ns() - last_command.get() <= BRIDGE_GONE_NS {
            on = match step(true) {
                Ok(go) => go,
                Err(e) => {
                    r = Err(e);
                    false
                }
            };
            std::thread::sleep(Duration::from_micros(200));
        }
        tracing::info!("the bridge's command stream ended: the simulated cell stops");
    }
    clock.stop.store(true, Ordering::Relaxed);
    for th in frames {
        match th.join() {
            Ok(Ok(n)) => tracing::info!(frames = n, "camera thread stopped"),
            Ok(Err(e)) => tracing::error!("camera thread: {e:#}"),
            Err(_) => tracing::error!("camera thread panicked"),
        }
    }
    let r = r?;
    tracing::info!(?r, "simulated cell stopped");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_config_parses_and_unknown_fields_are_named() {
        let s: SimCellConfig =
            toml::from_str(include_str!("../../../launch/config/sim_robot.toml")).unwrap();
        assert_eq!(s.settle_s, SETTLE_S);
        let e = toml::from_str::<SimCellConfig>("settle = 1.0").unwrap_err();
        assert!(e.to_string().contains("settle"), "{e}");
    }
}
