//! The roles of a deployment's processes, named once: what `hrc node <name>` runs, what a
//! launch file may start, the lock each claims (`nodes::ownership`), and the order `hrc up`
//! stops them in.

use serde::{Deserialize, Serialize};

/// A process's role.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// The simulated cell (`hrc node sim_robot`, the simulator).
    SimRobot,
    /// One camera's detector (`hrc node camera --camera K`; launched as `cameraK`).
    Camera,
    /// Perception (`hrc node perception`).
    Perception,
    /// The Zenoh gateway to another machine (`hrc node gateway`).
    Gateway,
    /// The planner (`hrc node planner`).
    Planner,
    /// The 1 kHz bridge (`hrc node robot_bridge`).
    RobotBridge,
    /// The fake Panda on the robot's protocol (`hrc node fake_panda`, the simulator).
    FakePanda,
    /// The recorder (`hrc record`).
    Recorder,
    /// The supervisor (`hrc up`).
    Supervisor,
}

impl Role {
    /// The processes a launch file may start, by name.
    pub const LAUNCHABLE: [Role; 6] = [
        Role::SimRobot,
        Role::Camera,
        Role::Perception,
        Role::Gateway,
        Role::Planner,
        Role::RobotBridge,
    ];

    /// The order `hrc up` stops the launch file's processes in, the recorder after them: the
    /// planner first (the bridge's watchdog then stops the robot on its own), then perception,
    /// the bridge (which brings the robot to rest before it exits), and the simulated cell last,
    /// so that the robot it simulates is at rest when it stops. The cameras go before
    /// perception, which then sees its estimate age as the robot would; the gateway after
    /// them (the other machine's samples end as its own would).
    pub const SHUTDOWN_ORDER: [Role; 6] = [
        Role::Planner,
        Role::Camera,
        Role::Perception,
        Role::Gateway,
        Role::RobotBridge,
        Role::SimRobot,
    ];

    /// The name (`hrc node <name>`, a launch file's `name`, the lock's).
    pub fn name(self) -> &'static str {
        match self {
            Role::SimRobot => "sim_robot",
            Role::Camera => "camera",
            Role::Perception => "perception",
            Role::Gateway => "gateway",
            Role::Planner => "planner",
            Role::RobotBridge => "robot_bridge",
            Role::FakePanda => "fake_panda",
            Role::Recorder => "recorder",
            Role::Supervisor => "supervisor",
        }
    }

    /// The launchable role of that name (`camera0` … `camera7` for the cameras).
    pub fn launchable(name: &str) -> Option<Role> {
        if Self::camera_index(name).is_some() {
            return Some(Role::Camera);
        }
        Self::LAUNCHABLE
            .into_iter()
            .find(|r| *r != Role::Camera && r.name() == name)
    }

    /// The camera a launch file's `cameraK` names (K below `msgs::topics::MAX_CAMERAS`,
    /// without leading zeros).
    pub fn camera_index(name: &str) -> Option<usize> {
        let k = name.strip_prefix("camera")?;
        let n: usize = k.parse().ok()?;
        (n.to_string() == k && n < msgs::topics::MAX_CAMERAS).then_some(n)
    }

    /// Whether the role runs on the simulator (not on a control PC without it).
    pub fn simulated(self) -> bool {
        matches!(self, Role::SimRobot | Role::FakePanda)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_launchable_role_is_stopped_once_and_names_round_trip() {
        let mut order = Role::SHUTDOWN_ORDER.to_vec();
        order.sort();
        let mut all = Role::LAUNCHABLE.to_vec();
        all.sort();
        assert_eq!(order, all);
        for r in Role::LAUNCHABLE.into_iter().filter(|r| *r != Role::Camera) {
            assert_eq!(Role::launchable(r.name()), Some(r));
        }
        assert_eq!(Role::launchable("planer"), None);
        assert_eq!(Role::launchable("camera1"), Some(Role::Camera));
        assert_eq!(Role::camera_index("camera7"), Some(7));
        for bad in ["camera", "camera8", "camera01", "camera-1", "cameraX"] {
            assert_eq!(Role::launchable(bad), None, "{bad}");
        }
    }
}
