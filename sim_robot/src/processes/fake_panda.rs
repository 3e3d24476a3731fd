//! `hrc node fake_panda`: the fake Panda on the robot's network protocol
//! ([`crate::fci`]), resting where the scenario's task starts, so that
//! `hrc node robot_bridge --backend franka` can be tried without an arm. Serves until a
//! termination signal arrives; logs connections, reflexes and recoveries as they happen.

use std::net::SocketAddr;
use std::time::Duration;

use anyhow::{Context, Result};
use msgs::ipc::Ipc;

use super::SimArgs;
use crate::PandaConfig;
use crate::fci::{FakePanda, FakePandaConfig};
use crate::scenario::load_scenario;

/// Serve on `listen`, announcing protocol `version`.
pub fn run(common: &SimArgs, listen: SocketAddr, version: u16) -> Result<()> {
    let (sc, _) = load_scenario(common.scenario.as_deref())?;
    let mut cfg = FakePandaConfig::new(listen, PandaConfig::at_task_start(&sc.cell.task)?);
    cfg.version = version;
    let fake = FakePanda::start(cfg).with_context(|| format!("listening on {listen}"))?;
    tracing::info!(
        address = %fake.addr(),
        version,
        "fake Panda up: set robot_ip = \"{}\" and franka_realtime = false in the bridge's config",
        fake.addr()
    );
    // The iceoryx2 node only for its signal handling (SIGINT/SIGTERM end the wait).
    let ipc = Ipc::new("fake_panda", &common.prefix)?;
    msgs::health::ready("fake Panda up");
    let mut seen = (0, 0, 0);
    while ipc.wait(Duration::from_millis(100)) {
        let s = fake.snapshot();
        if s.connections > seen.0 {
            tracing::info!(connections = s.connections, "a client connected");
        }
        if s.reflexes.len() > seen.1 {
            tracing::warn!(reflex = %s.reflexes[s.reflexes.len() - 1], "motion aborted");
        }
        if s.recoveries > seen.2 {
            tracing::info!(recoveries = s.recoveries, "error recovered");
        }
        seen = (s.connections, s.reflexes.len(), s.recoveries);
    }
    let s = fake.snapshot();
    tracing::info!(
        motions = s.motions,
        commands = s.commands,
        missed = s.missed,
        late = s.late,
        reflexes = s.reflexes.len(),
        "fake Panda stopped"
    );
    fake.stop();
    Ok(())
}
