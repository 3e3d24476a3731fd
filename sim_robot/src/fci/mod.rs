//! A fake Panda on the robot's own network protocol (FCI version 5: the Franka Emika Panda as
//! libfranka 0.9 talks to it), with the simulated Panda ([`SimPanda`]) behind it, so the real
//! backend (`robot_bridge --features franka`) can be run and tested without an arm.
//!
//! ```text
//!  client (libfranka / franka-rs)            fake Panda
//!  TCP ── Connect(version, udp port) ──────▶ version check ──▶ Success | IncompatibleLibraryVersion
//!      ── Move(Cartesian pose) ────────────▶ MotionStarted … Success | ReflexAborted | Aborted
//!      ── StopMove, AutomaticErrorRecovery, setters ─▶ status
//!  UDP ◀── RobotState (2373 B) every 1 ms ── SimPanda::step(newest command)
//!      ── RobotCommand (370 B) ────────────▶ (the answer to the last state; none → carry on)
//! ```
//!
//! The arm runs the simulated Panda's checks (the robot-side ones: velocity, acceleration and
//! jerk of the commanded pose, inverse kinematics and the joint limits; libfranka filters on
//! the client, so the fake does not filter again); a failed check, a command stream that stops
//! for more than 20 cycles, or a client that goes away mid-motion stops the robot in a reflex
//! with libfranka's error name, which stays until `AutomaticErrorRecovery`. Faults can be
//! injected while it runs ([`FakePanda::inject_reflex`], [`FakePanda::drop_every`],
//! [`FakePanda::stall`], [`FakePanda::set_answering`]). One client at a time, as the robot.

mod session;
pub mod wire;

use std::net::{SocketAddr, TcpListener, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use nalgebra::Isometry3;
use panda::PandaError;

use crate::controller::{PandaConfig, PandaState, SimPanda};
use session::{End, Robot, Session};

/// The FCI version a Panda (Franka Emika Robot) speaks.
pub const PANDA_FCI_VERSION: u16 = 5;

/// Settings of the fake.
#[derive(Debug, Clone)]
pub struct FakePandaConfig {
    /// Address of the TCP command port (the robot's is port 1337); port 0 picks a free one.
    pub listen: SocketAddr,
    /// The protocol version the fake announces (5 for a Panda).
    pub version: u16,
    /// The simulated arm.
    pub panda: PandaConfig,
    /// `None`: the robot's own 1 kHz clock, whatever the client does (as the robot). `Some(p)`:
    /// lockstep, for tests on a busy machine: a cycle of a running motion waits up to `p` for
    /// the answer to the last state (a virtual clock that the client's scheduling cannot
    /// outrun); a command lost by injection still counts as missed at once.
    pub lockstep: Option<Duration>,
}

impl FakePandaConfig {
    /// A Panda at `panda.q_initial` listening on `listen`. The arm's own low-pass filter and
    /// rate limiter are switched off (libfranka applies its filter on the client), and a lost
    /// command is carried on at its velocity and acceleration.
    pub fn new(listen: SocketAddr, panda: PandaConfig) -> Self {
        Self {
            listen,
            version: PANDA_FCI_VERSION,
            lockstep: None,
            panda: PandaConfig {
                lowpass_cutoff_hz: None,
                rate_limiter: false,
                carry_acceleration: true,
                ..panda
            },
        }
    }
}

/// What the fake has seen and done (for tests and the command line).
#[derive(Debug, Clone, Default)]
pub struct Snapshot {
    /// Sessions that connected with the right version.
    pub connections: u64,
    /// The versions of refused `Connect` requests.
    pub refused_versions: Vec<u16>,
    /// Motions started.
    pub motions: u64,
    /// Cycles in a motion with a fresh command.
    pub commands: u64,
    /// Cycles in a motion without one (lost or late).
    pub missed: u64,
    /// Commands that answered an earlier state than the last one sent (came too late).
    pub late: u64,
    /// Commands dropped by [`FakePanda::drop_every`].
    pub dropped: u64,
    /// Datagrams of the wrong size.
    pub malformed: u64,
    /// States sent, and withheld by [`FakePanda::stall`].
    pub states: u64,
    /// States withheld.
    pub stalled: u64,
    /// Reflexes, by libfranka's error name, in order.
    pub reflexes: Vec<String>,
    /// Automatic error recoveries that cleared an error.
    pub recoveries: u64,
    /// The arm's flange pose and joints.
    pub pose: Option<Isometry3<f64>>,
    /// Joint positions.
    pub q: [f64; 7],
    /// Joint velocities (rad/s).
    pub dq: [f64; 7],
    /// The error the robot is stopped in.
    pub error: Option<String>,
    /// A motion is running.
    pub moving: bool,
    /// Protocol errors of clients whose connection was dropped.
    pub protocol_errors: Vec<String>,
}

/// State shared between the fake's thread and its handle.
#[derive(Debug, Default)]
pub struct Shared {
    stop: AtomicBool,
    answering: AtomicBool,
    drop_every: AtomicU32,
    stall_cycles: AtomicU32,
    reflex: Mutex<Option<PandaError>>,
    snapshot: Mutex<Snapshot>,
}

impl Shared {
    fn count(&self, f: impl FnOnce(&mut Snapshot)) {
        if let Ok(mut s) = self.snapshot.lock() {
            f(&mut s);
        }
    }

    fn publish(&self, s: &PandaState, error: Option<PandaError>, moving: bool) {
        self.count(|snap| {
            snap.pose = Some(s.o_t_ee);
            snap.q = std::array::from_fn(|i| s.q[i]);
            snap.dq = std::array::from_fn(|i| s.dq[i]);
            snap.error = error.map(|e| e.name());
            snap.moving = moving;
        });
    }
}

/// A running fake Panda.
pub struct FakePanda {
    addr: SocketAddr,
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
}

impl FakePanda {
    /// Bind and start serving (1 kHz, its own thread).
    pub fn start(cfg: FakePandaConfig) -> std::io::Result<Self> {
        let listener = TcpListener::bind(cfg.listen)?;
        listener.set_nonblocking(true)?;
        let addr = listener.local_addr()?;
        let shared = Arc::new(Shared {
            answering: AtomicBool::new(true),
            ..Shared::default()
        });
        let mut robot = Robot {
            panda: SimPanda::new(cfg.panda),
            error: None,
            last_motion_error: None,
        };
        shared.publish(robot.panda.state(), None, false);
        let sh = Arc::clone(&shared);
        let thread = std::thread::Builder::new()
            .name("fake-panda".into())
            .spawn(move || serve(&listener, &sh, cfg.version, cfg.lockstep, &mut robot))?;
        Ok(Self {
            addr,
            shared,
            thread: Some(thread),
        })
    }

    /// The TCP command address (`host:port`, what the client connects to).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// What the fake has seen so far.
    pub fn snapshot(&self) -> Snapshot {
        self.shared
            .snapshot
            .lock()
            .map(|s| s.clone())
            .unwrap_or_default()
    }

    /// Abort the running motion with `e` in the next cycle (a reflex raised by the robot).
    pub fn inject_reflex(&self, e: PandaError) {
        if let Ok(mut r) = self.shared.reflex.lock() {
            *r = Some(e);
        }
    }

    /// Drop every `n`-th command datagram (0: none).
    pub fn drop_every(&self, n: u32) {
        self.shared.drop_every.store(n, Ordering::Relaxed);
    }

    /// Send no state for the next `cycles` cycles (the robot's side of a late network).
    pub fn stall(&self, cycles: u32) {
        self.shared.stall_cycles.store(cycles, Ordering::Relaxed);
    }

    /// Answer requests (`true`, the default) or accept connections and never answer.
    pub fn set_answering(&self, on: bool) {
        self.shared.answering.store(on, Ordering::Relaxed);
    }

    /// Stop serving and wait for the thread.
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for FakePanda {
    fn drop(&mut self) {
        self.shutdown();
    }
}

const PERIOD: Duration = Duration::from_millis(1);

/// Sleep to the next absolute 1 ms deadline (no catch-up burst after a late wake).
fn pace(deadline: &mut Instant) {
    let now = Instant::now();
    if *deadline > now {
        std::thread::sleep(*deadline - now);
    }
    *deadline += PERIOD;
    let now = Instant::now();
    if *deadline + PERIOD < now {
        *deadline = now + PERIOD;
    }
}

fn serve(
    listener: &TcpListener,
    shared: &Shared,
    version: u16,
    lockstep: Option<Duration>,
    robot: &mut Robot,
) {
    let mut deadline = Instant::now();
    while !shared.stop.load(Ordering::Relaxed) {
        let (tcp, _) = match listener.accept() {
            Ok(c) => c,
            Err(_) => {
                // No client: the arm stands still (its clock still runs).
                let _ = robot.panda.step(None);
                shared.publish(robot.panda.state(), robot.error, false);
                pace(&mut deadline);
                continue;
            }
        };
        let ip = listener.local_addr().map(|a| a.ip());
        let session = ip
            .and_then(|ip| UdpSocket::bind((ip, 0)))
            .and_then(|udp| udp.set_nonblocking(true).map(|()| udp))
            .and_then(|udp| Session::new(tcp, udp, shared, version, lockstep));
        let Ok(mut session) = session else {
            continue;
        };
        let end = loop {
            if let Err(end) = session.cycle(robot) {
                break end;
            }
            pace(&mut deadline);
        };
        session.abandon(robot);
        shared.publish(robot.panda.state(), robot.error, false);
        if let End::Protocol(why) = end {
            shared.count(|s| s.protocol_errors.push(why));
        }
    }
}
