//! `hrc node <name>`: one process of the pipeline (the `nodes` crate).

use anyhow::Result;
use nodes::Common;
use nodes::backends::BackendKind;

/// The pipeline's processes, each started as `hrc node <name>` (by `hrc up`, a shell script or
/// a systemd unit).
#[derive(Debug, clap::Subcommand)]
pub enum NodeKind {
    /// The simulated cell: operator, camera, and the simulated Panda answering the bridge.
    #[command(name = "sim_robot")]
    SimRobot {
        #[command(flatten)]
        common: Common,
    },
    /// Marker observations to obstacle estimates.
    Perception {
        #[command(flatten)]
        common: Common,
    },
    /// Obstacle estimates and robot state to setpoints.
    Planner {
        #[command(flatten)]
        common: Common,
    },
    /// The 1 kHz robot bridge.
    #[command(name = "robot_bridge")]
    RobotBridge {
        #[command(flatten)]
        common: Common,
        /// Backend, replacing the config file's.
        #[arg(long, value_enum)]
        backend: Option<BackendKind>,
    },
    /// A fake Panda on the robot's network protocol, the simulated arm behind it, for trying
    /// `robot_bridge --backend franka` without a robot (built with `--features franka`).
    #[cfg(feature = "franka")]
    #[command(name = "fake_panda")]
    FakePanda {
        #[command(flatten)]
        common: Common,
        /// Address of its command port (the robot's is port 1337).
        #[arg(long, default_value = "127.0.0.1:1337")]
        listen: std::net::SocketAddr,
        /// The protocol version it announces (5, the Panda's; another tries the bridge's
        /// refusal).
        #[arg(long, default_value_t = sim_robot::fci::PANDA_FCI_VERSION)]
        fci_version: u16,
    },
}

/// Run the process until it ends or a termination signal arrives.
pub fn run(which: NodeKind) -> Result<()> {
    // One live process per role and prefix (`nodes::ownership`), held until this one ends.
    let (role, common) = match &which {
        NodeKind::SimRobot { common } => ("sim_robot", common),
        NodeKind::Perception { common } => ("perception", common),
        NodeKind::Planner { common } => ("planner", common),
        NodeKind::RobotBridge { common, .. } => ("robot_bridge", common),
        #[cfg(feature = "franka")]
        NodeKind::FakePanda { common, .. } => ("fake_panda", common),
    };
    let _role = nodes::ownership::claim(&common.prefix, role)?;
    nodes::common::follow_supervisor()?;
    crate::logfwd::start(role, &common.prefix);
    match which {
        NodeKind::SimRobot { common } => nodes::sim_cell::run(&common),
        NodeKind::Perception { common } => nodes::perception::run(&common),
        NodeKind::Planner { common } => nodes::planner::run(&common),
        NodeKind::RobotBridge { common, backend } => nodes::robot_bridge::run(&common, backend),
        #[cfg(feature = "franka")]
        NodeKind::FakePanda {
            common,
            listen,
            fci_version,
        } => nodes::fake_panda::run(&common, listen, fci_version),
    }
}
