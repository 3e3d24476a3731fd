//! A calibration board: a grid of tags of one family, printed flat (`docs/calibration.md`,
//! "A second camera"). Tag (row r, column c) has id `first_id + r · cols + c`; the board frame
//! has its origin at the centre of tag (0, 0), x along the columns, y along the rows, z into
//! the board (each tag's own frame, [`crate::pose::square_model`], shifted to its centre). A
//! view of any of its tags gives every seen corner's place on the board, and all of them
//! together one pose of the board ([`Board::pose`]).

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::camera::Intrinsics;
use crate::detect::TagObservation;
use crate::pose::{PlanarPose, PoseError, solve_points, square_model};

/// The board's layout.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Board {
    /// Tag family (`tag36h11`).
    pub family: String,
    /// Rows of tags.
    pub rows: u32,
    /// Columns of tags.
    pub cols: u32,
    /// Edge of each tag's black border (m).
    pub tag_size_m: f64,
    /// Gap between neighbouring tags' black borders (m).
    pub spacing_m: f64,
    /// The id of tag (0, 0).
    pub first_id: u32,
}

impl Board {
    /// Check every field; the error names it.
    pub fn validate(&self) -> Result<(), String> {
        let family = crate::family::FamilyLayout::by_name(&self.family)
            .ok_or_else(|| format!("board.family: unknown family {:?}", self.family))?;
        if !(1..=32).contains(&self.rows) || !(1..=32).contains(&self.cols) {
            return Err(format!(
                "board.rows, board.cols: 1 to 32 each, got {} × {}",
                self.rows, self.cols
            ));
        }
        if !(self.tag_size_m.is_finite() && self.tag_size_m > 0.005 && self.tag_size_m < 1.0) {
            return Err(format!(
                "board.tag_size_m must be in (0.005, 1) m, got {}",
                self.tag_size_m
            ));
        }
        if !(self.spacing_m.is_finite() && self.spacing_m >= 0.0 && self.spacing_m < 1.0) {
            return Err(format!(
                "board.spacing_m must be in [0, 1) m, got {}",
                self.spacing_m
            ));
        }
        // Each tag's white ring (one cell wide) is its quiet zone: neighbours must not cover it.
        let ring = 2.0 * self.tag_size_m / family.width_at_border as f64;
        if self.spacing_m + 1e-12 < ring {
            return Err(format!(
                "board.spacing_m: {} m leaves no white ring between the tags (at least {ring} m: \
                 two cells of {})",
                self.spacing_m, self.family
            ));
        }
        let last = self.first_id as u64 + (self.rows * self.cols) as u64 - 1;
        if family.cells(last as u32).is_none() || last > u32::MAX as u64 {
            return Err(format!(
                "board.first_id: ids {} to {last} are not all in {}",
                self.first_id, self.family
            ));
        }
        Ok(())
    }

    /// Distance between neighbouring tags' centres (m).
    pub fn pitch_m(&self) -> f64 {
        self.tag_size_m + self.spacing_m
    }

    /// Every tag's id, row by row.
    pub fn ids(&self) -> Vec<u32> {
        (0..self.rows * self.cols)
            .map(|k| self.first_id + k)
            .collect()
    }

    /// The centre of tag `id` on the board (m, board frame), `None` for a tag not on it.
    pub fn centre(&self, id: u32) -> Option<Vector2<f64>> {
        let k = id.checked_sub(self.first_id)?;
        if k >= self.rows * self.cols {
            return None;
        }
        let (r, c) = (k / self.cols, k % self.cols);
        Some(Vector2::new(c as f64, r as f64) * self.pitch_m())
    }

    /// Tag `id`'s four corners on the board, in the detector's order.
    pub fn corners(&self, id: u32) -> Option<[Vector2<f64>; 4]> {
        let c = self.centre(id)?;
        Some(square_model(self.tag_size_m).map(|m| m + c))
    }

    /// The board's points and pixels of the detected tags that are on it.
    pub fn correspondences(
        &self,
        seen: &[(u32, TagObservation)],
    ) -> (Vec<Vector2<f64>>, Vec<Vector2<f64>>) {
        let (mut model, mut px) = (Vec::new(), Vec::new());
        for (id, o) in seen {
            if let Some(m) = self.corners(*id) {
                model.extend_from_slice(&m);
                px.extend_from_slice(&o.corners_px);
            }
        }
        (model, px)
    }

    /// The board's pose (board → camera) from every corner of its tags among `seen`.
    pub fn pose(
        &self,
        seen: &[(u32, TagObservation)],
        cam: &Intrinsics,
    ) -> Result<PlanarPose, PoseError> {
        let (model, px) = self.correspondences(seen);
        solve_points(&model, &px, cam)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn board() -> Board {
        Board {
            family: "tag36h11".into(),
            rows: 3,
            cols: 4,
            tag_size_m: 0.08,
            spacing_m: 0.02,
            first_id: 100,
        }
    }

    #[test]
    fn ids_place_their_tags_on_the_grid_and_bad_boards_are_named() {
        let b = board();
        b.validate().unwrap();
        assert_eq!(b.ids().len(), 12);
        assert_eq!(b.centre(100), Some(Vector2::zeros()));
        let c = b.centre(100 + 4 + 3).unwrap();
        assert!((c - Vector2::new(0.3, 0.1)).norm() < 1e-12);
        assert!(b.centre(99).is_none() && b.centre(112).is_none());
        let k = b.corners(100).unwrap();
        assert!((k[0] - Vector2::new(-0.04, 0.04)).norm() < 1e-12);
        for (bad, field) in [
            (
                Board {
                    first_id: 585,
                    ..board()
                },
                "board.first_id",
            ),
            (Board { rows: 0, ..board() }, "board.rows"),
            (
                Board {
                    tag_size_m: f64::NAN,
                    ..board()
                },
                "board.tag_size_m",
            ),
            (
                Board {
                    spacing_m: 0.01,
                    ..board()
                },
                "board.spacing_m",
            ),
            (
                Board {
                    family: "tag99".into(),
                    ..board()
                },
                "board.family",
            ),
        ] {
            let e = bad.validate().unwrap_err();
            assert!(e.contains(field), "{e}");
        }
    }
}
