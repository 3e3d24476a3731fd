//! The gateway's config file (`launch/config/gateway_*.toml`): the Zenoh session, the key
//! prefix, the clock's limits and which topics go which way. Errors name the field.

use serde::Deserialize;

/// Which way a topic goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Direction {
    /// This host's iceoryx2 topic to Zenoh.
    ToZenoh,
    /// Zenoh to this host's iceoryx2 topic.
    FromZenoh,
}

/// The payload types a gateway forwards.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Camera `k`'s detections (`camera/markers`, `camera/<k>/markers`).
    Markers(usize),
    /// Perception's estimates (`perception/obstacle`).
    Obstacle,
    /// The robot's state (`robot/state`, for a viewer on the other machine).
    State,
}

/// One forwarded topic.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Forward {
    /// The iceoryx2 topic under this host's prefix (`perception/obstacle`).
    pub topic: String,
    /// Which way.
    pub direction: Direction,
}

impl Forward {
    /// The topic's payload type and its `msgs::topics` entry name.
    pub fn kind(&self) -> Option<(Kind, &'static str)> {
        use msgs::topics;
        if let Some(k) = topics::CAMERA_MARKERS
            .iter()
            .position(|t| t.name == self.topic)
        {
            return Some((Kind::Markers(k), topics::CAMERA_MARKERS[k].name));
        }
        match self.topic.as_str() {
            t if t == topics::OBSTACLE.name => Some((Kind::Obstacle, topics::OBSTACLE.name)),
            t if t == topics::STATE.name => Some((Kind::State, topics::STATE.name)),
            _ => None,
        }
    }
}

/// `[zenoh]`: the session.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ZenohConfig {
    /// `peer` (the default: the two gateways talk directly) or `client` (through a router).
    pub mode: String,
    /// Endpoints to connect to (`tcp/10.0.0.2:7447`); retried until they answer.
    pub connect: Vec<String>,
    /// Endpoints to listen on (`tcp/0.0.0.0:7447`).
    pub listen: Vec<String>,
    /// Find peers by multicast scouting (off: the endpoints are explicit).
    pub multicast_scouting: bool,
}

impl Default for ZenohConfig {
    fn default() -> Self {
        Self {
            mode: "peer".into(),
            connect: Vec::new(),
            listen: Vec::new(),
            multicast_scouting: false,
        }
    }
}

/// The gateway's settings.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GatewayConfig {
    /// Key expressions are `<key_prefix>/<topic>` (one per deployment; both machines' gateways
    /// give the same).
    pub key_prefix: String,
    /// The Zenoh session.
    #[serde(default)]
    pub zenoh: ZenohConfig,
    /// No forwarding of timed samples once the newest clock exchange is older than this (s).
    #[serde(default = "default_sync_age")]
    pub max_sync_age_s: f64,
    /// A sample older than this on arrival (its corrected time) is dropped, so that a slow or
    /// healed link never hands a stale estimate on as fresh (s).
    #[serde(default = "default_max_age")]
    pub max_age_s: f64,
    /// Another gateway may take over a topic once its owner has been silent this long (s).
    #[serde(default = "default_owner_timeout")]
    pub owner_timeout_s: f64,
    /// For tests on one machine: pretend this host's clock runs this far ahead (s), as a second
    /// machine's would (its samples and pings carry the shifted times).
    #[serde(default)]
    pub emulate_clock_offset_s: f64,
    /// The topics.
    pub forward: Vec<Forward>,
}

fn default_sync_age() -> f64 {
    2.0
}
fn default_max_age() -> f64 {
    0.1
}
fn default_owner_timeout() -> f64 {
    0.5
}

impl GatewayConfig {
    /// Parse and check; errors name the field.
    pub fn parse(text: &str) -> Result<Self, String> {
        let c: Self = toml::from_str(text).map_err(|e| e.to_string())?;
        c.validate()?;
        Ok(c)
    }

    /// Check the fields serde cannot.
    pub fn validate(&self) -> Result<(), String> {
        let key_ok = |k: &str| {
            !k.is_empty()
                && !k.starts_with('/')
                && !k.ends_with('/')
                && !k.contains(['*', '$', '?', '#', ' '])
                && !k.contains("//")
        };
        if !key_ok(&self.key_prefix) {
            return Err(format!(
                "key_prefix: {:?} is not a plain key expression (no wildcards, no leading or \
                 trailing /)",
                self.key_prefix
            ));
        }
        if !matches!(self.zenoh.mode.as_str(), "peer" | "client") {
            return Err(format!(
                "zenoh.mode: {:?} (peer or client)",
                self.zenoh.mode
            ));
        }
        for (name, e) in self
            .zenoh
            .connect
            .iter()
            .map(|e| ("zenoh.connect", e))
            .chain(self.zenoh.listen.iter().map(|e| ("zenoh.listen", e)))
        {
            if !e.starts_with("tcp/") {
                return Err(format!(
                    "{name}: {e:?} (this gateway speaks TCP: tcp/HOST:PORT)"
                ));
            }
        }
        for (f, v, lo, hi) in [
            ("max_sync_age_s", self.max_sync_age_s, 0.1, 60.0),
            ("max_age_s", self.max_age_s, 0.001, 10.0),
            ("owner_timeout_s", self.owner_timeout_s, 0.01, 60.0),
            (
                "emulate_clock_offset_s",
                self.emulate_clock_offset_s,
                -1e6,
                1e6,
            ),
        ] {
            if !(v.is_finite() && (lo..=hi).contains(&v)) {
                return Err(format!("{f} must be in [{lo}, {hi}], got {v}"));
            }
        }
        if self.forward.is_empty() {
            return Err("forward: no topics".into());
        }
        for (i, f) in self.forward.iter().enumerate() {
            if f.kind().is_none() {
                return Err(format!(
                    "forward[{i}].topic: {:?} is not forwarded (camera/markers, \
                     camera/<k>/markers, perception/obstacle, robot/state)",
                    f.topic
                ));
            }
            if self.forward[..i].iter().any(|g| g.topic == f.topic) {
                return Err(format!("forward[{i}].topic: {:?} appears twice", f.topic));
            }
        }
        Ok(())
    }

    /// A topic's key expression.
    pub fn key(&self, topic: &str) -> String {
        format!("{}/{topic}", self.key_prefix)
    }

    /// The clock messages' key expression.
    pub fn clock_key(&self) -> String {
        format!("{}/@gateway/clock", self.key_prefix)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_configs_parse_and_bad_fields_are_named() {
        for text in [
            include_str!("../../launch/config/gateway_control.toml"),
            include_str!("../../launch/config/gateway_vision.toml"),
        ] {
            GatewayConfig::parse(text).unwrap();
        }
        let base = include_str!("../../launch/config/gateway_control.toml");
        for (bad, field) in [
            (
                base.replace("key_prefix = \"hrc\"", "key_prefix = \"hrc/*\""),
                "key_prefix",
            ),
            (
                base.replace(
                    "topic = \"perception/obstacle\"",
                    "topic = \"planner/setpoint\"",
                ),
                "forward[",
            ),
            (format!("{base}\nmax_age_s = -1.0\n"), "max_age_s"),
            (
                base.replace("direction = \"from-zenoh\"", "direction = \"both\""),
                "direction",
            ),
        ] {
            let e = GatewayConfig::parse(&bad).unwrap_err();
            assert!(e.contains(field), "{e}");
        }
    }
}
