//! The simulated person (`docs/design.md` §11): a whole body around the scripted hand. The
//! hand's path is the right wrist's (where the marker is); the shoulder stands at the station,
//! the trunk leans when the wrist is beyond the arm's reach, the elbow is placed by two-link
//! inverse kinematics with the person's arm lengths, turned out by a swivel angle; the left
//! arm hangs at the side. A scenario's `[person]` table sets the station (the cell's
//! `[operator]` station by default: the person stands where the cell expects them), the arm and
//! the swivel.

use body::{Anthropometry, Skeleton, Station};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// `[person]`: the simulated person around the scenario's hand.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PersonConfig {
    /// Where the person stands (none: the cell's `[operator]` station).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub station: Option<Station>,
    /// Their arm (a median adult's by default).
    pub arm: Anthropometry,
    /// The elbow's angle out of the vertical plane through shoulder and wrist (degrees).
    pub elbow_swivel_deg: f64,
}

impl Default for PersonConfig {
    fn default() -> Self {
        Self {
            station: None,
            arm: Anthropometry::P50,
            elbow_swivel_deg: 30.0,
        }
    }
}

impl PersonConfig {
    /// Check the numbers; the message names the field (`person.…`).
    pub fn validate(&self) -> Result<(), String> {
        if let Some(s) = &self.station {
            s.validate("person.station").map_err(|e| e.0)?;
        }
        self.arm.validate("person.arm").map_err(|e| e.0)?;
        if !(self.elbow_swivel_deg.is_finite() && self.elbow_swivel_deg.abs() <= 180.0) {
            return Err(format!(
                "person.elbow_swivel_deg must be within ±180°, got {}",
                self.elbow_swivel_deg
            ));
        }
        Ok(())
    }

    /// The person's skeleton for the right wrist at `wrist`, standing at their station (or at
    /// `cell_station`).
    pub fn skeleton(&self, cell_station: &Station, wrist: &Vector3<f64>) -> Skeleton {
        self.station
            .as_ref()
            .unwrap_or(cell_station)
            .reach(&self.arm, wrist, self.elbow_swivel_deg)
    }
}

/// The body points of a skeleton as the ground truth carries them.
pub fn points_msg(s: &Skeleton) -> [[f64; 3]; msgs::BODY_POINTS] {
    s.points.map(Into::into)
}

/// A skeleton from the ground truth's body points (`None` when it holds none).
pub fn skeleton_from_msg(m: &msgs::GroundTruth) -> Option<Skeleton> {
    (m.body_present != 0).then(|| Skeleton {
        points: m.body.map(Vector3::from),
        hand_m: m.hand_length_m,
    })
}
