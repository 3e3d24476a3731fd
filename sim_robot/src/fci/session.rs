//! One client's session with the fake Panda: the TCP command connection (`Connect` with its
//! version check, `Move`, `StopMove`, `AutomaticErrorRecovery`, the setters) and the 1 kHz UDP
//! exchange, one cycle at a time. The arm ([`SimPanda`]) outlives the session: a client that
//! goes away mid-motion leaves the robot stopped in `communication_constraints_violation`, as a
//! real Panda does, and the next client has to recover it.

use std::io::{ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpStream, UdpSocket};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use franka::wire::robot::v5;
use panda::PandaError;

use super::Shared;
use super::wire::{self, COMMAND_LEN, Request, StateOut};
use crate::controller::SimPanda;

/// The robot as it is between sessions: the arm and the error in force.
#[derive(Debug)]
pub struct Robot {
    /// The simulated arm.
    pub panda: SimPanda,
    /// The error the robot is stopped in (reflex), until a recovery.
    pub error: Option<PandaError>,
    /// The error that ended the last motion.
    pub last_motion_error: Option<PandaError>,
}

/// Why a session ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum End {
    /// The client closed the connection.
    Closed,
    /// The fake was asked to stop.
    Stopped,
    /// The client broke the protocol (the text says how).
    Protocol(String),
}

/// A motion in progress.
#[derive(Debug, Clone, Copy)]
struct Motion {
    /// The `Move` request's id: its final response goes out under it.
    id: u32,
    command: u32,
    /// State numbering of the controller (`ControllerMode`).
    controller: u8,
}

/// One client's session.
pub struct Session<'a> {
    tcp: TcpStream,
    udp: UdpSocket,
    client_udp: Option<SocketAddr>,
    rx: Vec<u8>,
    shared: &'a Shared,
    version: u16,
    motion: Option<Motion>,
    message_id: u64,
    fresh: u128,
    commands_seen: u64,
    last_sent: u64,
    /// Lockstep: how long a cycle of a motion waits for the answer to the last state.
    lockstep: Option<Duration>,
    /// The motion has had its first command (before it, the client is still starting it).
    commanded: bool,
}

const CONTROLLER_IDLE: u8 = v5::ControllerMode::Other as u8;

impl<'a> Session<'a> {
    /// A session on an accepted connection; states go out from `udp`.
    pub fn new(
        tcp: TcpStream,
        udp: UdpSocket,
        shared: &'a Shared,
        version: u16,
        lockstep: Option<Duration>,
    ) -> std::io::Result<Self> {
        tcp.set_nonblocking(true)?;
        tcp.set_nodelay(true)?;
        Ok(Self {
            tcp,
            udp,
            client_udp: None,
            rx: Vec::new(),
            shared,
            version,
            motion: None,
            message_id: 0,
            fresh: 0,
            commands_seen: 0,
            last_sent: 0,
            lockstep,
            commanded: false,
        })
    }

    fn send(&mut self, bytes: &[u8]) -> Result<(), End> {
        let mut rest = bytes;
        while !rest.is_empty() {
            match self.tcp.write(rest) {
                Ok(0) => return Err(End::Closed),
                Ok(n) => rest = &rest[n..],
                Err(e) if e.kind() == ErrorKind::WouldBlock => std::thread::yield_now(),
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(_) => return Err(End::Closed),
            }
        }
        Ok(())
    }

    fn respond(&mut self, req: &Request, payload: &[u8]) -> Result<(), End> {
        let msg = wire::response(req, payload);
        self.send(&msg)
    }

    /// Read what the client sent on TCP and answer every whole request.
    fn serve_tcp(&mut self, robot: &mut Robot) -> Result<(), End> {
        let mut buf = [0u8; 4096];
        loop {
            match self.tcp.read(&mut buf) {
                Ok(0) => return Err(End::Closed),
                Ok(n) => self.rx.extend_from_slice(&buf[..n]),
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(_) => return Err(End::Closed),
            }
        }
        while let Some(req) = wire::take_request(&mut self.rx).map_err(End::Protocol)? {
            if !self.shared.answering.load(Ordering::Relaxed) {
                continue;
            }
            self.request(&req, robot)?;
        }
        Ok(())
    }

    fn request(&mut self, req: &Request, robot: &mut Robot) -> Result<(), End> {
        use v5::Command as C;
        let getter_ok = [v5::GetterSetterStatus::Success as u8];
        match req.command {
            c if c == C::Connect.to_u32() => {
                let (version, udp_port) = wire::connect_request(&req.payload)
                    .ok_or_else(|| End::Protocol("short Connect request".into()))?;
                let ok = version == self.version;
                if ok {
                    let ip = self.tcp.peer_addr().map_err(|_| End::Closed)?.ip();
                    self.client_udp = Some(SocketAddr::new(ip, udp_port));
                    self.shared.count(|s| s.connections += 1);
                } else {
                    self.shared.count(|s| s.refused_versions.push(version));
                }
                self.respond(req, &wire::connect_response(ok, self.version))?;
            }
            c if c == C::Move.to_u32() => {
                let (controller, generator) = wire::move_request(&req.payload)
                    .ok_or_else(|| End::Protocol("short Move request".into()))?;
                let status = if robot.error.is_some() || self.motion.is_some() {
                    v5::MoveStatus::CommandNotPossibleRejected
                } else if generator != v5::MoveMotionGeneratorMode::CartesianPosition.to_u32()
                    || controller > 1
                {
                    // The fake simulates the Cartesian pose interface with the robot's own
                    // impedance controllers, nothing else.
                    v5::MoveStatus::InvalidArgumentRejected
                } else {
                    self.commanded = false;
                    self.motion = Some(Motion {
                        id: req.command_id,
                        command: req.command,
                        controller: controller as u8,
                    });
                    self.shared.count(|s| s.motions += 1);
                    v5::MoveStatus::MotionStarted
                };
                self.respond(req, &[status as u8])?;
            }
            c if c == C::StopMove.to_u32() => {
                self.respond(req, &[v5::StopMoveStatus::Success as u8])?;
                if self.motion.is_some() {
                    robot.panda.finish_motion();
                    self.end_motion(v5::MoveStatus::Aborted)?;
                }
            }
            c if c == C::AutomaticErrorRecovery.to_u32() => {
                if self.motion.is_some() {
                    let status = v5::AutomaticErrorRecoveryStatus::CommandNotPossibleRejected;
                    self.respond(req, &[status as u8])?;
                } else {
                    if robot.error.take().is_some() {
                        robot.panda.recover();
                        self.shared.count(|s| s.recoveries += 1);
                    }
                    let status = v5::AutomaticErrorRecoveryStatus::Success;
                    self.respond(req, &[status as u8])?;
                }
            }
            // The settings a client may send before it moves: accepted; the simulated arm
            // tracks its command exactly, so impedances, loads and frames change nothing.
            c if [
                C::SetCollisionBehavior,
                C::SetJointImpedance,
                C::SetCartesianImpedance,
                C::SetEEToK,
                C::SetNEToEE,
                C::SetLoad,
                C::SetFilters,
            ]
            .iter()
            .any(|k| k.to_u32() == c) =>
            {
                self.respond(req, &getter_ok)?;
            }
            _ => {
                let status = [v5::CommandStatus::CommandNotPossibleRejected as u8];
                self.respond(req, &status)?;
            }
        }
        Ok(())
    }

    fn end_motion(&mut self, status: v5::MoveStatus) -> Result<(), End> {
        if let Some(m) = self.motion.take() {
            let req = Request {
                command: m.command,
                command_id: m.id,
                payload: Vec::new(),
            };
            self.respond(&req, &[status as u8])?;
        }
        Ok(())
    }

    fn reflex(&mut self, robot: &mut Robot, e: PandaError) -> Result<(), End> {
        robot.error = Some(e);
        robot.last_motion_error = Some(e);
        self.shared.count(|s| s.reflexes.push(e.name()));
        self.end_motion(v5::MoveStatus::ReflexAborted)
    }

    /// The command that answers the last state sent, if it arrived in this cycle (after the
    /// injected drops). An answer to an earlier state is late: its cycle has gone by (the arm
    /// carried the motion on), and applying it now would step back. In lockstep a cycle of a
    /// running motion waits for the answer (or its injected loss) up to the patience.
    fn newest_command(&mut self) -> Option<wire::Command> {
        let wait = self.lockstep.filter(|_| {
            self.motion.is_some() && self.commanded && self.last_sent == self.message_id
        });
        let deadline = wait.map(|w| Instant::now() + w);
        loop {
            let (answer, settled) = self.drain();
            if answer.is_some() || settled || deadline.is_none_or(|d| Instant::now() >= d) {
                return answer;
            }
            std::thread::sleep(Duration::from_micros(20));
        }
    }

    /// Read every queued command: the answer to the last state if there, and whether that
    /// answer is settled (arrived, or lost by injection).
    fn drain(&mut self) -> (Option<wire::Command>, bool) {
        let mut buf = [0u8; COMMAND_LEN + 1];
        let mut answer: Option<wire::Command> = None;
        let mut settled = false;
        let drop_every = self.shared.drop_every.load(Ordering::Relaxed) as u64;
        while let Ok(n) = self.udp.recv(&mut buf) {
            let Some(c) = (n == COMMAND_LEN)
                .then(|| wire::command(&buf[..n]))
                .flatten()
            else {
                self.shared.count(|s| s.malformed += 1);
                continue;
            };
            self.commands_seen += 1;
            if drop_every > 0 && self.commands_seen.is_multiple_of(drop_every) {
                self.shared.count(|s| s.dropped += 1);
                settled |= c.message_id == self.last_sent;
                continue;
            }
            if c.message_id != self.last_sent {
                self.shared.count(|s| s.late += 1);
                continue;
            }
            settled = true;
            answer = Some(c);
        }
        (answer, settled)
    }

    /// One 1 ms cycle: serve TCP, take the newest command, step the arm, send the state.
    pub fn cycle(&mut self, robot: &mut Robot) -> Result<(), End> {
        if self.shared.stop.load(Ordering::Relaxed) {
            return Err(End::Stopped);
        }
        self.serve_tcp(robot)?;
        let Some(client) = self.client_udp else {
            return Ok(());
        };
        let cmd = self.newest_command();
        self.fresh = (self.fresh << 1) | u128::from(cmd.is_some());
        self.message_id += 1;
        if self.motion.is_some() {
            let injected = self
                .shared
                .reflex
                .lock()
                .map(|mut r| r.take())
                .unwrap_or(None);
            if let Some(e) = injected {
                robot.panda.raise(e);
                self.reflex(robot, e)?;
            } else {
                if cmd.is_some() {
                    self.commanded = true;
                    self.shared.count(|s| s.commands += 1);
                } else {
                    self.shared.count(|s| s.missed += 1);
                }
                let step = robot
                    .panda
                    .step(cmd.as_ref().map(|c| (&c.o_t_ee_c, c.elbow)))
                    .map(|_| ());
                match step {
                    Err(e) => self.reflex(robot, e)?,
                    Ok(()) if cmd.is_some_and(|c| c.finished) => {
                        robot.panda.finish_motion();
                        self.end_motion(v5::MoveStatus::Success)?;
                    }
                    Ok(()) => {}
                }
            }
        } else {
            let _ = robot.panda.step(None);
        }
        self.publish(robot, client);
        Ok(())
    }

    fn publish(&mut self, robot: &Robot, client: SocketAddr) {
        let stall = self.shared.stall_cycles.load(Ordering::Relaxed);
        if stall > 0 {
            self.shared.stall_cycles.store(stall - 1, Ordering::Relaxed);
            self.shared.count(|s| s.stalled += 1);
            return;
        }
        let s = robot.panda.state();
        let modes = match (&self.motion, robot.error) {
            (_, Some(_)) => (
                v5::MotionGeneratorMode::Idle as u8,
                CONTROLLER_IDLE,
                v5::RobotMode::Reflex as u8,
            ),
            (Some(m), None) => (
                v5::MotionGeneratorMode::CartesianPosition as u8,
                m.controller,
                v5::RobotMode::Move as u8,
            ),
            (None, None) => (
                v5::MotionGeneratorMode::Idle as u8,
                CONTROLLER_IDLE,
                v5::RobotMode::Idle as u8,
            ),
        };
        let window = self.fresh & ((1u128 << 100) - 1);
        let out = StateOut {
            message_id: self.message_id,
            o_t_ee: s.o_t_ee,
            o_t_ee_c: s.o_t_ee_c,
            q: std::array::from_fn(|i| s.q[i]),
            dq: std::array::from_fn(|i| s.dq[i]),
            v_c: s.o_dp_ee_c.into(),
            modes,
            error: robot.error,
            last_motion_error: robot.last_motion_error,
            success_rate: f64::from(window.count_ones()) / 100.0,
        };
        let bytes = wire::state(&out);
        if self.udp.send_to(&bytes, client).is_ok() {
            self.last_sent = self.message_id;
            self.shared.count(|st| st.states += 1);
        }
        self.shared.publish(s, robot.error, self.motion.is_some());
    }

    /// The client went away: a motion in progress ends in a reflex (the robot stops).
    pub fn abandon(&mut self, robot: &mut Robot) {
        if self.motion.take().is_some() && robot.error.is_none() {
            let e = PandaError::CommunicationConstraints;
            robot.panda.raise(e);
            robot.error = Some(e);
            robot.last_motion_error = Some(e);
            self.shared.count(|s| s.reflexes.push(e.name()));
        }
    }
}
