//! The payloads that may leave the host (the Zenoh gateway, `docs/pipeline.md`, "Two
//! machines"): each as the bytes it is in memory, with its versioned type name. The derives
//! (`zerocopy`) prove at compile time that these `#[repr(C)]` types have no padding and that
//! any bytes of the right length are a value, so nothing here is `unsafe` but reading the type
//! name. Both ends of a link must share the byte order and the type name; [`BYTE_ORDER`] and
//! [`type_name`] travel with every sample so that a mismatch is refused, never misread.

use iceoryx2::prelude::ZeroCopySend;
use zerocopy::{FromBytes, Immutable, IntoBytes, KnownLayout};

use crate::ipc::Message;

/// A payload that may cross a network.
pub trait Wire: Message + IntoBytes + FromBytes + Immutable + KnownLayout {}
impl<T: Message + IntoBytes + FromBytes + Immutable + KnownLayout> Wire for T {}

/// This build's byte order, as it travels: `b'l'` little-endian, `b'b'` big-endian.
pub const BYTE_ORDER: u8 = if cfg!(target_endian = "little") {
    b'l'
} else {
    b'b'
};

/// The payload's versioned type name (`hrc::ObstacleEstimate/v4`): the name iceoryx2 checks
/// between processes, checked between machines too.
pub fn type_name<T: Message>() -> &'static str {
    // SAFETY: `type_name` is `unsafe` to implement (a wrong name would let two processes map
    // different layouts onto one service), not to call: it returns a `'static` string and
    // touches nothing else. Our payloads' names come from their `#[type_name]` attributes.
    unsafe { <T as ZeroCopySend>::type_name() }
}

/// The payload's bytes.
pub fn to_bytes<T: Wire>(m: &T) -> &[u8] {
    m.as_bytes()
}

/// The payload from exactly its bytes (`None` for another length).
pub fn from_bytes<T: Wire>(b: &[u8]) -> Option<T> {
    T::read_from_bytes(b).ok()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ObstacleEstimate, RobotState, Stage};

    #[test]
    fn payloads_round_trip_through_their_bytes_and_name_their_type() {
        let mut e = ObstacleEstimate {
            time_s: 12.5,
            mean: [0.1, -0.2, 0.3],
            status: crate::track_status::VALID,
            cameras: 0b11,
            ..Default::default()
        };
        e.header.seq = 7;
        e.header.stamp(Stage::Capture, 123_456_789);
        e.points[5].age_s = 0.02;
        let b = to_bytes(&e).to_vec();
        assert_eq!(b.len(), std::mem::size_of::<ObstacleEstimate>());
        assert_eq!(from_bytes::<ObstacleEstimate>(&b), Some(e));
        assert_eq!(from_bytes::<ObstacleEstimate>(&b[1..]), None);
        assert_eq!(type_name::<ObstacleEstimate>(), "hrc::ObstacleEstimate/v4");
        assert_eq!(type_name::<RobotState>(), "hrc::RobotState/v1");
        assert_eq!(
            type_name::<crate::MarkerObservation>(),
            "hrc::MarkerObservation/v2"
        );
    }
}
