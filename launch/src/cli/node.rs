//! `hrc node <name>`: one process of the pipeline (the `nodes` crate; the simulator's from
//! `sim_robot` when `hrc` is built with it).

use anyhow::Result;
use nodes::Common;
use nodes::backends::BackendKind;
use nodes::camera_input::Input;

use crate::ops::role::Role;

/// The pipeline's processes, each started as `hrc node <name>` (by `hrc up`, a shell script or
/// a systemd unit).
#[derive(Debug, clap::Subcommand)]
pub enum NodeKind {
    /// The simulated cell: operator, camera, and the simulated Panda answering the bridge.
    #[cfg(feature = "sim")]
    #[command(name = "sim_robot")]
    SimRobot {
        #[command(flatten)]
        args: sim_robot::processes::SimArgs,
    },
    /// One camera: its frames (the simulated cell's rendered ones, a frame directory, a V4L2
    /// device) to marker detections on its own topic, with the frames' capture stamps.
    Camera {
        #[command(flatten)]
        common: Common,
        /// Which camera of the cell (0: `[camera]`; 1, 2, …: `[perception] cameras` and
        /// `[[cameras]]`).
        #[arg(long, default_value_t = 0)]
        camera: usize,
        /// Where frames come from, replacing the config file's `input` (frames, directory, v4l).
        #[arg(long, value_enum)]
        input: Option<Input>,
    },
    /// Marker observations (or camera frames) to obstacle estimates.
    Perception {
        #[command(flatten)]
        common: Common,
        /// Where observations come from, replacing the config file's `input`.
        #[arg(long, value_enum)]
        input: Option<Input>,
    },
    /// The Zenoh gateway: chosen topics to and from another machine (its `--config` names
    /// them; `launch/config/gateway_control.toml`, `gateway_vision.toml`).
    Gateway {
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
    #[cfg(all(feature = "sim", feature = "franka"))]
    #[command(name = "fake_panda")]
    FakePanda {
        #[command(flatten)]
        args: sim_robot::processes::SimArgs,
        /// Address of its command port (the robot's is port 1337).
        #[arg(long, default_value = "127.0.0.1:1337")]
        listen: std::net::SocketAddr,
        /// The protocol version it announces (5, the Panda's; another tries the bridge's
        /// refusal).
        #[arg(long, default_value_t = sim_robot::fci::PANDA_FCI_VERSION)]
        fci_version: u16,
    },
}

impl NodeKind {
    /// Its process name (the lock's and the log's: a camera's is `cameraK`) and prefix.
    fn role(&self) -> (String, &str) {
        let (role, prefix) = match self {
            #[cfg(feature = "sim")]
            NodeKind::SimRobot { args } => (Role::SimRobot, &args.prefix),
            NodeKind::Camera { common, camera, .. } => {
                return (nodes::camera::process_name(*camera), &common.prefix);
            }
            NodeKind::Perception { common, .. } => (Role::Perception, &common.prefix),
            NodeKind::Planner { common } => (Role::Planner, &common.prefix),
            NodeKind::Gateway { common } => (Role::Gateway, &common.prefix),
            NodeKind::RobotBridge { common, .. } => (Role::RobotBridge, &common.prefix),
            #[cfg(all(feature = "sim", feature = "franka"))]
            NodeKind::FakePanda { args, .. } => (Role::FakePanda, &args.prefix),
        };
        (role.name().to_string(), prefix)
    }
}

/// Run the process until it ends or a termination signal arrives.
pub fn run(which: NodeKind) -> Result<()> {
    // One live process per role and prefix (`nodes::ownership`), held until this one ends.
    let (name, prefix) = which.role();
    if let NodeKind::Camera { camera, .. } = &which {
        anyhow::ensure!(
            *camera < msgs::topics::MAX_CAMERAS,
            "--camera {camera}: a cell has at most {} cameras (0 to {})",
            msgs::topics::MAX_CAMERAS,
            msgs::topics::MAX_CAMERAS - 1
        );
    }
    let _role = nodes::ownership::claim(prefix, &name)?;
    nodes::common::follow_supervisor()?;
    crate::logfwd::start(&name, prefix);
    match which {
        #[cfg(feature = "sim")]
        NodeKind::SimRobot { args } => sim_robot::processes::cell::run(&args),
        NodeKind::Camera {
            common,
            camera,
            input,
        } => nodes::camera::run(&common, camera, input),
        NodeKind::Perception { common, input } => nodes::perception::run(&common, input),
        NodeKind::Planner { common } => nodes::planner::run(&common),
        NodeKind::Gateway { common } => {
            let path = common.config.as_deref().ok_or_else(|| {
                anyhow::anyhow!("the gateway needs --config (its topics and peers)")
            })?;
            let text = nodes::cell::read_config_text(path)?;
            let cfg = gateway::GatewayConfig::parse(&text)
                .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
            let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
            gateway::node::run(&cfg, &common.prefix, stop).map(|_| ())
        }
        NodeKind::RobotBridge { common, backend } => {
            #[cfg(feature = "sim")]
            let internal: Option<&nodes::robot_bridge::InternalSim> =
                Some(&sim_robot::processes::internal_sim);
            #[cfg(not(feature = "sim"))]
            let internal = None;
            nodes::robot_bridge::run(&common, backend, internal)
        }
        #[cfg(all(feature = "sim", feature = "franka"))]
        NodeKind::FakePanda {
            args,
            listen,
            fci_version,
        } => sim_robot::processes::fake_panda::run(&args, listen, fci_version),
    }
}
