//! Which samples from the network reach this host's topics. Per key: the payload's type name
//! and byte order must be ours (a mismatch is refused naming both); one gateway owns the key
//! at a time — a second publisher of the same topic is refused, named, until the owner has been
//! silent for `owner_timeout_ns` (then the other takes over); of the owner's samples only those
//! newer than the last one pass (a duplicate, or one that a newer overtook, is dropped). A
//! sample's verdict ([`Admission::check`]) changes nothing; only a sample that is then
//! forwarded ([`Admission::commit`]) takes or keeps the key, so that a sender whose clock is
//! unknown never locks out the one that is known.

/// What becomes of a sample.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Verdict {
    /// Forward it.
    Accept,
    /// Its sequence number is not newer than the last forwarded one of its sender.
    Old {
        /// Its sequence number.
        seq: u64,
        /// The newest forwarded.
        newest: u64,
    },
    /// Another gateway owns the key.
    SecondPublisher {
        /// The owner.
        owner: u64,
        /// The refused sender.
        other: u64,
    },
    /// Another payload type (or version) than this host's.
    WrongType {
        /// Ours.
        ours: &'static str,
        /// Theirs.
        theirs: String,
    },
    /// Another byte order than this host's.
    WrongByteOrder,
}

/// Counts of what was refused, by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct Refusals {
    /// Duplicated or overtaken.
    pub old: u64,
    /// From a second publisher.
    pub second_publisher: u64,
    /// Of another type or byte order, or not understood.
    pub wrong_type: u64,
    /// Without a known clock for their sender.
    pub unsynchronised: u64,
    /// Older than `max_age_s` on arrival (the corrected age).
    pub stale: u64,
}

/// The admission of one key.
#[derive(Debug, Clone)]
pub struct Admission {
    ours: &'static str,
    owner: Option<(u64, u64, u64)>,
    owner_timeout_ns: u64,
}

impl Admission {
    /// For payloads of type `ours`.
    pub fn new(ours: &'static str, owner_timeout_ns: u64) -> Self {
        Self {
            ours,
            owner: None,
            owner_timeout_ns,
        }
    }

    /// The verdict on a sample of `type_name` in `byte_order` from `sender` numbered `seq`,
    /// arriving at `now_ns` (this host's clock), committed at once (tests, and callers with no
    /// other check).
    pub fn admit(
        &mut self,
        type_name: &str,
        byte_order: u8,
        sender: u64,
        seq: u64,
        now_ns: u64,
    ) -> Verdict {
        let v = self.check(type_name, byte_order, sender, seq, now_ns);
        if v == Verdict::Accept {
            self.commit(sender, seq, now_ns);
        }
        v
    }

    /// The sample of `sender` numbered `seq` was forwarded at `now_ns`: its sender owns the
    /// key, and only newer samples pass.
    pub fn commit(&mut self, sender: u64, seq: u64, now_ns: u64) {
        self.owner = Some((sender, seq, now_ns));
    }

    /// The verdict, changing nothing.
    pub fn check(
        &self,
        type_name: &str,
        byte_order: u8,
        sender: u64,
        seq: u64,
        now_ns: u64,
    ) -> Verdict {
        if type_name != self.ours {
            return Verdict::WrongType {
                ours: self.ours,
                theirs: type_name.to_string(),
            };
        }
        if byte_order != msgs::net::BYTE_ORDER {
            return Verdict::WrongByteOrder;
        }
        match self.owner {
            Some((owner, newest, _)) if owner == sender && seq <= newest => {
                Verdict::Old { seq, newest }
            }
            Some((owner, _, seen))
                if owner != sender && now_ns.saturating_sub(seen) <= self.owner_timeout_ns =>
            {
                Verdict::SecondPublisher {
                    owner,
                    other: sender,
                }
            }
            _ => Verdict::Accept,
        }
    }

    /// The owner, if any.
    pub fn owner(&self) -> Option<u64> {
        self.owner.map(|o| o.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn duplicates_late_samples_second_publishers_and_foreign_types_are_refused() {
        let name = "hrc::ObstacleEstimate/v4";
        let bo = msgs::net::BYTE_ORDER;
        let mut a = Admission::new(name, 500);
        // A verdict alone takes nothing.
        assert_eq!(a.check(name, bo, 9, 0, 900), Verdict::Accept);
        assert_eq!(a.owner(), None);
        assert_eq!(a.admit(name, bo, 1, 10, 1000), Verdict::Accept);
        assert_eq!(a.admit(name, bo, 1, 11, 1001), Verdict::Accept);
        assert_eq!(
            a.admit(name, bo, 1, 11, 1002),
            Verdict::Old {
                seq: 11,
                newest: 11
            }
        );
        assert_eq!(a.admit(name, bo, 1, 13, 1003), Verdict::Accept);
        // 12 comes after 13: dropped, never forwarded out of order.
        assert!(matches!(
            a.admit(name, bo, 1, 12, 1004),
            Verdict::Old { .. }
        ));
        assert_eq!(
            a.admit(name, bo, 2, 0, 1100),
            Verdict::SecondPublisher { owner: 1, other: 2 }
        );
        // The owner silent for longer than the timeout: the other takes over.
        assert_eq!(a.admit(name, bo, 2, 1, 1600), Verdict::Accept);
        assert_eq!(a.owner(), Some(2));
        assert_eq!(
            a.admit("hrc::ObstacleEstimate/v3", bo, 2, 5, 1601),
            Verdict::WrongType {
                ours: name,
                theirs: "hrc::ObstacleEstimate/v3".into()
            }
        );
        let other = if bo == b'l' { b'b' } else { b'l' };
        assert_eq!(a.admit(name, other, 2, 6, 1602), Verdict::WrongByteOrder);
    }
}
