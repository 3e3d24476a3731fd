//! The bytes of FCI version 5 (the Franka Emika Panda as libfranka 0.9 speaks to it), through
//! franka-rs's public wire structs: the 12-byte TCP header, the requests the fake answers, and
//! the 1 kHz UDP state and command datagrams.

use franka::ERROR_NAMES;
use franka::wire::robot::v5;
use franka::wire::{HeaderLayout, ROBOT_HEADER_LEN};
use nalgebra::Isometry3;
use panda::PandaError;
use zerocopy::little_endian::{F64, U64};
use zerocopy::{FromBytes, FromZeros, IntoBytes};

/// Size of one UDP state datagram (2373 bytes).
pub const STATE_LEN: usize = std::mem::size_of::<v5::RobotState>();
/// Size of one UDP command datagram (370 bytes).
pub const COMMAND_LEN: usize = std::mem::size_of::<v5::RobotCommand>();

/// One TCP request: its command number, id and payload.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Request {
    /// `research_interface::robot::Command` as a number.
    pub command: u32,
    /// The id the response must echo.
    pub command_id: u32,
    /// The bytes after the header.
    pub payload: Vec<u8>,
}

/// Take one whole request off the front of `buf`, if one is there. A header whose size is
/// shorter than the header itself is a protocol error (the connection is dropped).
pub fn take_request(buf: &mut Vec<u8>) -> Result<Option<Request>, String> {
    let Some((command, command_id, size)) = HeaderLayout::Robot.decode_header(buf) else {
        return Ok(None);
    };
    let size = size as usize;
    if size < ROBOT_HEADER_LEN {
        return Err(format!("request header announces {size} bytes"));
    }
    if buf.len() < size {
        return Ok(None);
    }
    let payload = buf[ROBOT_HEADER_LEN..size].to_vec();
    buf.drain(..size);
    Ok(Some(Request {
        command,
        command_id,
        payload,
    }))
}

/// A response: header (echoing the request's command and id) and payload.
pub fn response(req: &Request, payload: &[u8]) -> Vec<u8> {
    let mut out = HeaderLayout::Robot.encode_header(req.command, req.command_id, payload.len());
    out.extend_from_slice(payload);
    out
}

/// The `Connect` request's announced version and UDP port.
pub fn connect_request(payload: &[u8]) -> Option<(u16, u16)> {
    let (r, _) = v5::ConnectRequest::read_from_prefix(payload).ok()?;
    Some((r.version.get(), r.udp_port.get()))
}

/// The `Connect` response.
pub fn connect_response(ok: bool, version: u16) -> Vec<u8> {
    let status = if ok {
        v5::ConnectStatus::Success
    } else {
        v5::ConnectStatus::IncompatibleLibraryVersion
    };
    v5::ConnectResponse::new(status, version)
        .as_bytes()
        .to_vec()
}

/// The `Move` request's controller and motion generator modes (wire numbers).
pub fn move_request(payload: &[u8]) -> Option<(u32, u32)> {
    let (r, _) = v5::MoveRequest::read_from_prefix(payload).ok()?;
    Some((r.controller_mode.get(), r.motion_generator_mode.get()))
}

/// A parsed UDP command: the state it answers and the motion part.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    /// The `message_id` of the state it answers.
    pub message_id: u64,
    /// `O_T_EE_c`, column-major.
    pub o_t_ee_c: [f64; 16],
    /// Joint 3 position of the elbow, when the command carries one.
    pub elbow: Option<f64>,
    /// The client ends the motion.
    pub finished: bool,
}

/// Parse one UDP command datagram (`None` when its size is wrong).
pub fn command(bytes: &[u8]) -> Option<Command> {
    let c = v5::RobotCommand::read_from_bytes(bytes).ok()?;
    let m = c.motion;
    let mut o_t_ee_c = [0.0; 16];
    for (o, v) in o_t_ee_c.iter_mut().zip(m.O_T_EE_c.iter()) {
        *o = v.get();
    }
    Some(Command {
        message_id: c.message_id.get(),
        o_t_ee_c,
        elbow: (m.valid_elbow != 0).then(|| m.elbow_c[0].get()),
        finished: m.motion_generation_finished != 0,
    })
}

/// The index of `e` in libfranka's error list. The one error the robot has no name for (a
/// non-finite command, which libfranka refuses before sending) reports as an invalid frame.
pub fn error_index(e: PandaError) -> usize {
    let name = e.name();
    ERROR_NAMES
        .iter()
        .position(|n| *n == name)
        .or_else(|| {
            ERROR_NAMES
                .iter()
                .position(|n| *n == "cartesian_position_motion_generator_invalid_frame_flag")
        })
        .unwrap_or(0)
}

/// What the fake reports in one state datagram.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateOut {
    /// Cycle counter (ms since the session began).
    pub message_id: u64,
    /// Measured flange pose.
    pub o_t_ee: Isometry3<f64>,
    /// Last commanded pose.
    pub o_t_ee_c: Isometry3<f64>,
    /// Joints and their velocities.
    pub q: [f64; 7],
    /// Joint velocities.
    pub dq: [f64; 7],
    /// Commanded translational velocity.
    pub v_c: [f64; 3],
    /// `MotionGeneratorMode`, `ControllerMode`, `RobotMode` (FCI v5 state numbering).
    pub modes: (u8, u8, u8),
    /// The error in force (robot in reflex).
    pub error: Option<PandaError>,
    /// The error that ended the last motion.
    pub last_motion_error: Option<PandaError>,
    /// Share of the last 100 cycles that had a fresh command.
    pub success_rate: f64,
}

fn put<const N: usize>(dst: &mut [F64; N], src: &[f64]) {
    for (d, s) in dst.iter_mut().zip(src) {
        *d = F64::new(*s);
    }
}

/// Encode one state datagram.
pub fn state(s: &StateOut) -> Vec<u8> {
    let mut w = v5::RobotState::new_zeroed();
    w.message_id = U64::new(s.message_id);
    let m = s.o_t_ee.to_homogeneous();
    let mc = s.o_t_ee_c.to_homogeneous();
    put(&mut w.O_T_EE, m.as_slice());
    put(&mut w.O_T_EE_d, mc.as_slice());
    put(&mut w.O_T_EE_c, mc.as_slice());
    let identity = nalgebra::Matrix4::<f64>::identity();
    // The end effector is the flange (no hand configured in Desk).
    for frame in [&mut w.F_T_EE, &mut w.EE_T_K, &mut w.F_T_NE, &mut w.NE_T_EE] {
        put(frame, identity.as_slice());
    }
    put(&mut w.q, &s.q);
    put(&mut w.q_d, &s.q);
    put(&mut w.theta, &s.q);
    put(&mut w.dq, &s.dq);
    put(&mut w.dq_d, &s.dq);
    put(&mut w.dtheta, &s.dq);
    put(&mut w.elbow, &[s.q[2], -1.0]);
    put(&mut w.elbow_d, &[s.q[2], -1.0]);
    put(&mut w.elbow_c, &[s.q[2], -1.0]);
    put(
        &mut w.O_dP_EE_c,
        &[s.v_c[0], s.v_c[1], s.v_c[2], 0.0, 0.0, 0.0],
    );
    put(
        &mut w.O_dP_EE_d,
        &[s.v_c[0], s.v_c[1], s.v_c[2], 0.0, 0.0, 0.0],
    );
    w.motion_generator_mode = s.modes.0;
    w.controller_mode = s.modes.1;
    w.robot_mode = s.modes.2;
    if let Some(e) = s.error {
        w.errors[error_index(e)] = 1;
    }
    if let Some(e) = s.last_motion_error {
        w.reflex_reason[error_index(e)] = 1;
    }
    w.control_command_success_rate = F64::new(s.success_rate);
    w.as_bytes().to_vec()
}

/// Encode one command datagram (what a client sends; the tests' own client uses it).
pub fn encode_command(c: &Command) -> Vec<u8> {
    let mut w = v5::RobotCommand::new_zeroed();
    w.message_id = U64::new(c.message_id);
    put(&mut w.motion.O_T_EE_c, &c.o_t_ee_c);
    if let Some(e) = c.elbow {
        w.motion.valid_elbow = 1;
        put(&mut w.motion.elbow_c, &[e, -1.0]);
    }
    w.motion.motion_generation_finished = u8::from(c.finished);
    w.as_bytes().to_vec()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_are_the_fci_v5_datagrams() {
        assert_eq!(STATE_LEN, 2373);
        assert_eq!(COMMAND_LEN, 370);
    }

    #[test]
    fn requests_are_framed_by_their_size() {
        let mut buf = HeaderLayout::Robot.encode_header(1, 7, 3);
        buf.extend_from_slice(&[1, 2, 3]);
        let mut partial = buf[..13].to_vec();
        assert_eq!(take_request(&mut partial).unwrap(), None);
        buf.extend_from_slice(&HeaderLayout::Robot.encode_header(2, 8, 0));
        let r = take_request(&mut buf).unwrap().unwrap();
        assert_eq!((r.command, r.command_id, r.payload), (1, 7, vec![1, 2, 3]));
        let r = take_request(&mut buf).unwrap().unwrap();
        assert_eq!((r.command, r.command_id), (2, 8));
        assert!(buf.is_empty());
        let mut bad = HeaderLayout::Robot.encode_header(0, 0, 0);
        bad[8] = 4;
        assert!(take_request(&mut bad).is_err());
    }

    #[test]
    fn every_simulated_error_has_its_libfranka_name() {
        for e in PandaError::ALL {
            let i = error_index(e);
            if e != PandaError::NonFiniteCommand {
                assert_eq!(ERROR_NAMES[i], e.name());
            }
        }
    }

    #[test]
    fn a_command_round_trips() {
        let c = Command {
            message_id: 42,
            o_t_ee_c: std::array::from_fn(|i| i as f64 * 0.5),
            elbow: Some(0.3),
            finished: true,
        };
        let bytes = encode_command(&c);
        assert_eq!(bytes.len(), COMMAND_LEN);
        assert_eq!(command(&bytes), Some(c));
        assert_eq!(command(&bytes[1..]), None);
    }
}
