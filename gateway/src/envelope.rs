//! What travels beside a payload (a Zenoh attachment) and the clock's messages.
//!
//! Data: `HRCG`, version 1, the byte order ([`msgs::net::BYTE_ORDER`]), the sending gateway's
//! id, its sequence number on that key (from 0, +1 per sample: dedup and order), the send time
//! (its host's clock, ns), the payload's type name. Clock: a ping (`from`, `t1`) or a pong
//! (`from`, `to`, `t1`, `t2`, `t3`), little-endian.

/// The first bytes of every attachment.
pub const MAGIC: &[u8; 4] = b"HRCG";
/// This format's version.
pub const VERSION: u8 = 1;

/// Why an attachment or clock message was not understood.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EnvelopeError {
    /// Not ours, or truncated.
    #[error("not an hrc gateway envelope ({0})")]
    Malformed(&'static str),
    /// Another version of the format.
    #[error("envelope version {0}, this gateway reads {VERSION}")]
    Version(u8),
}

/// A data sample's envelope.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Envelope {
    /// The payload's byte order (`b'l'`, `b'b'`).
    pub byte_order: u8,
    /// The sending gateway.
    pub sender: u64,
    /// Its sequence number on this key.
    pub seq: u64,
    /// When it sent the sample (its clock, ns).
    pub sent_ns: u64,
    /// The payload's versioned type name.
    pub type_name: String,
}

fn u64_at(b: &[u8], at: usize) -> Result<u64, EnvelopeError> {
    b.get(at..at + 8)
        .map(|s| u64::from_le_bytes(s.try_into().expect("8 bytes")))
        .ok_or(EnvelopeError::Malformed("truncated"))
}

fn check_head(b: &[u8]) -> Result<(), EnvelopeError> {
    if b.len() < 6 || &b[..4] != MAGIC {
        return Err(EnvelopeError::Malformed("no HRCG header"));
    }
    if b[4] != VERSION {
        return Err(EnvelopeError::Version(b[4]));
    }
    Ok(())
}

impl Envelope {
    /// Its bytes.
    pub fn encode(&self, out: &mut Vec<u8>) {
        out.clear();
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&[VERSION, self.byte_order]);
        for v in [self.sender, self.seq, self.sent_ns] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        let name = self.type_name.as_bytes();
        out.extend_from_slice(&(name.len().min(255) as u8).to_le_bytes());
        out.extend_from_slice(&name[..name.len().min(255)]);
    }

    /// From its bytes.
    pub fn decode(b: &[u8]) -> Result<Self, EnvelopeError> {
        check_head(b)?;
        let n = *b.get(30).ok_or(EnvelopeError::Malformed("truncated"))? as usize;
        let name = b
            .get(31..31 + n)
            .ok_or(EnvelopeError::Malformed("truncated type name"))?;
        Ok(Self {
            byte_order: b[5],
            sender: u64_at(b, 6)?,
            seq: u64_at(b, 14)?,
            sent_ns: u64_at(b, 22)?,
            type_name: String::from_utf8(name.to_vec())
                .map_err(|_| EnvelopeError::Malformed("type name not UTF-8"))?,
        })
    }
}

/// A clock message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ClockMsg {
    /// "My clock reads `t1`."
    Ping {
        /// The pinging gateway.
        from: u64,
        /// Its send time.
        t1: u64,
    },
    /// The answer to `to`'s ping `t1`: received at `t2`, sent at `t3` (the answerer's clock).
    Pong {
        /// The answering gateway.
        from: u64,
        /// The pinging one.
        to: u64,
        /// The ping's send time.
        t1: u64,
        /// Received.
        t2: u64,
        /// Answered.
        t3: u64,
    },
}

impl ClockMsg {
    /// Its bytes.
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(48);
        out.extend_from_slice(MAGIC);
        let (kind, vals): (u8, Vec<u64>) = match *self {
            ClockMsg::Ping { from, t1 } => (1, vec![from, t1]),
            ClockMsg::Pong {
                from,
                to,
                t1,
                t2,
                t3,
            } => (2, vec![from, to, t1, t2, t3]),
        };
        out.extend_from_slice(&[VERSION, kind]);
        for v in vals {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out
    }

    /// From its bytes.
    pub fn decode(b: &[u8]) -> Result<Self, EnvelopeError> {
        check_head(b)?;
        match b[5] {
            1 => Ok(ClockMsg::Ping {
                from: u64_at(b, 6)?,
                t1: u64_at(b, 14)?,
            }),
            2 => Ok(ClockMsg::Pong {
                from: u64_at(b, 6)?,
                to: u64_at(b, 14)?,
                t1: u64_at(b, 22)?,
                t2: u64_at(b, 30)?,
                t3: u64_at(b, 38)?,
            }),
            _ => Err(EnvelopeError::Malformed("unknown clock message")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn envelopes_and_clock_messages_round_trip_and_garbage_is_refused() {
        let e = Envelope {
            byte_order: b'l',
            sender: 0xDEAD_BEEF,
            seq: 42,
            sent_ns: 1_234_567_890,
            type_name: "hrc::ObstacleEstimate/v4".into(),
        };
        let mut b = Vec::new();
        e.encode(&mut b);
        assert_eq!(Envelope::decode(&b), Ok(e));
        assert!(Envelope::decode(&b[..20]).is_err());
        assert!(Envelope::decode(b"hello world, this is not it at all").is_err());
        let mut v2 = b.clone();
        v2[4] = 2;
        assert_eq!(Envelope::decode(&v2), Err(EnvelopeError::Version(2)));
        for m in [
            ClockMsg::Ping { from: 1, t1: 2 },
            ClockMsg::Pong {
                from: 3,
                to: 1,
                t1: 2,
                t2: 10,
                t3: 11,
            },
        ] {
            assert_eq!(ClockMsg::decode(&m.encode()), Ok(m));
        }
        assert!(ClockMsg::decode(&b).is_err());
    }
}
