//! Shared by the reference tests.

/// splitmix64: a seeded, dependency-free source of uniform samples.
pub struct Rng(u64);

impl Rng {
    /// Seeded.
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// Uniform in `[lo, hi)`.
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        lo + (hi - lo) * ((z >> 11) as f64 / (1u64 << 53) as f64)
    }
}

/// One configuration of franka-rs's model (`panda/reference`).
#[derive(Debug, serde::Deserialize)]
#[allow(dead_code)]
pub struct Case {
    /// Joint positions (rad).
    pub q: [f64; 7],
    /// The flange's pose, column-major 4×4.
    pub flange: Vec<f64>,
    /// The flange's zero Jacobian, column-major 6×7.
    pub jacobian: Vec<f64>,
    /// The origins of joint frames 1, 2, 4, 5, 6, 7 and the flange (m).
    pub origins: [[f64; 3]; 7],
    /// The flange's z axis.
    pub flange_z: [f64; 3],
}

/// franka-rs's vectors.
#[derive(Debug, serde::Deserialize)]
#[allow(dead_code)]
pub struct Reference {
    /// The configurations.
    pub cases: Vec<Case>,
    /// The ready pose's flange, column-major 4×4.
    pub home_flange: Vec<f64>,
    /// libfranka's error names.
    pub error_names: Vec<String>,
}

/// franka-rs's vectors (`panda/tests/data/franka_rs.json`).
#[allow(dead_code)]
pub fn reference() -> Reference {
    serde_json::from_str(include_str!("../data/franka_rs.json")).expect("franka_rs.json")
}
