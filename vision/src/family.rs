//! Tag families as images: which cells of a tag are black and which white.
//!
//! The tables come from the AprilTag C sources (`scripts/gen_families.py`); the layout follows
//! the C library's `apriltag_to_image`: a `total_width`² grid of cells, a one-cell white ring
//! outside a black ring (the "border" whose outer edge is the tag size), and the code's bits
//! inside, most significant bit first at `(bit_x[i], bit_y[i])` from the black ring's corner.

pub use crate::families_data::{TAG16H5, TAG25H9, TAG36H11};

/// A tag family's layout and codebook.
#[derive(Debug)]
pub struct FamilyLayout {
    /// Name, e.g. "tag36h11".
    pub name: &'static str,
    /// Bits per code.
    pub nbits: u32,
    /// Minimum Hamming distance between codes.
    pub hamming: u32,
    /// Cells across the black border (the tag size is this many cells).
    pub width_at_border: u32,
    /// Cells across the whole tag image, white ring included.
    pub total_width: u32,
    /// Whether the border is white inside black (not for the families here).
    pub reversed_border: bool,
    /// Bit columns, from the black border's corner.
    pub bit_x: &'static [u32],
    /// Bit rows, from the black border's corner.
    pub bit_y: &'static [u32],
    /// The codes.
    pub codes: &'static [u64],
}

/// Every family we know.
pub static ALL: [&FamilyLayout; 3] = [&TAG36H11, &TAG25H9, &TAG16H5];

impl FamilyLayout {
    /// A family by name.
    pub fn by_name(name: &str) -> Option<&'static FamilyLayout> {
        ALL.into_iter().find(|f| f.name == name)
    }

    /// A family by its bits and minimum Hamming distance (what a detection carries).
    pub fn by_bits(nbits: u32, hamming: u32) -> Option<&'static FamilyLayout> {
        ALL.into_iter()
            .find(|f| (f.nbits, f.hamming) == (nbits, hamming))
    }

    /// The tag image of code `id`: `total_width`² cells, row-major, 0 black and 255 white.
    /// `None` if the family has no such code.
    pub fn cells(&self, id: u32) -> Option<Vec<u8>> {
        let code = *self.codes.get(id as usize)?;
        let tw = self.total_width as usize;
        let mut im = vec![0u8; tw * tw];
        let white_ring = self.width_at_border as usize + if self.reversed_border { 0 } else { 2 };
        let ring_start = (tw - white_ring) / 2;
        let ring_end = ring_start + white_ring - 1;
        for y in ring_start..=ring_end {
            for x in ring_start..=ring_end {
                if x == ring_start || x == ring_end || y == ring_start || y == ring_end {
                    im[y * tw + x] = 255;
                }
            }
        }
        let border_start = (tw - self.width_at_border as usize) / 2;
        for i in 0..self.nbits as usize {
            if code & (1u64 << (self.nbits as usize - i - 1)) != 0 {
                let (x, y) = (self.bit_x[i] as usize, self.bit_y[i] as usize);
                im[(y + border_start) * tw + x + border_start] = 255;
            }
        }
        Some(im)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tag36h11_id0_layout() {
        // Code 0 is 0xd7e00984b: its first five bits (MSB first) are 1, 1, 0, 1, 0 and sit
        // along the top data row, x = 1..=5 from the black border's corner (cell offset 1).
        let c = TAG36H11.cells(0).unwrap();
        let at = |row: usize, col: usize| c[row * 10 + col];
        assert_eq!(TAG36H11.codes[0], 0xd_7e00_984b);
        assert_eq!(
            [at(2, 2), at(2, 3), at(2, 4), at(2, 5), at(2, 6)],
            [255, 255, 0, 255, 0]
        );
        // Outer ring white, black ring inside it.
        for i in 0..10 {
            assert_eq!([at(0, i), at(9, i), at(i, 0), at(i, 9)], [255; 4]);
        }
        for i in 1..9 {
            assert_eq!([at(1, i), at(8, i), at(i, 1), at(i, 8)], [0; 4]);
        }
        // 36 data bits, as many white as the code has ones.
        let ones = c.iter().filter(|&&v| v == 255).count() - 36;
        assert_eq!(ones as u32, TAG36H11.codes[0].count_ones());
    }

    #[test]
    fn every_family_is_consistent() {
        for f in ALL {
            assert_eq!(f.bit_x.len(), f.nbits as usize);
            assert_eq!(f.bit_y.len(), f.nbits as usize);
            assert_eq!(f.total_width, f.width_at_border + 2);
            assert!(f.cells(f.codes.len() as u32).is_none());
            let c = f.cells(f.codes.len() as u32 - 1).unwrap();
            assert_eq!(c.len(), (f.total_width * f.total_width) as usize);
            assert_eq!(FamilyLayout::by_name(f.name).unwrap().name, f.name);
            assert_eq!(
                FamilyLayout::by_bits(f.nbits, f.hamming).unwrap().name,
                f.name
            );
        }
        assert_eq!(TAG36H11.codes.len(), 587);
        assert!(FamilyLayout::by_name("tag99h1").is_none());
    }
}
