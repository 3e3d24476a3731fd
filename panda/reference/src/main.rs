//! franka-rs 0.4's offline FER model (`franka::Model::native_fer`) on seeded random joint
//! configurations inside the Panda's limits, printed as JSON for panda's reference tests
//! (`panda/tests/franka_reference.rs`, `panda/tests/arm_reference.rs`): per configuration the
//! flange pose and zero Jacobian, the origins of joint frames 1, 2, 4, 5, 6, 7 and the flange,
//! the flange's z axis; the ready pose's flange; libfranka's error names.

use franka::{Frame, Model};
use serde_json::json;

/// splitmix64, as panda's tests draw their samples.
struct Rng(u64);

impl Rng {
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        lo + (hi - lo) * ((z >> 11) as f64 / (1u64 << 53) as f64)
    }
}

const IDENTITY: [f64; 16] = [
    1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
];
/// The Panda's joint limits (libfranka 0.9.2), as `panda::spec` gives them.
const Q_MIN: [f64; 7] = [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973];
const Q_MAX: [f64; 7] = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973];
const Q_HOME: [f64; 7] = [
    0.0,
    -std::f64::consts::FRAC_PI_4,
    0.0,
    -3.0 * std::f64::consts::FRAC_PI_4,
    0.0,
    std::f64::consts::FRAC_PI_2,
    std::f64::consts::FRAC_PI_4,
];
const CONFIGURATIONS: usize = 250;

fn main() {
    let model = Model::native_fer();
    let mut rng = Rng(15066);
    let origin = |q: &[f64; 7], f: Frame| {
        let m = model.pose_q(f, q, &IDENTITY, &IDENTITY);
        [m[12], m[13], m[14]]
    };
    let cases: Vec<_> = (0..CONFIGURATIONS)
        .map(|_| {
            let mut q = [0.0; 7];
            for i in 0..7 {
                q[i] = rng.range(Q_MIN[i], Q_MAX[i]);
            }
            let flange = model.pose_q(Frame::Flange, &q, &IDENTITY, &IDENTITY);
            json!({
                "q": q,
                "flange": flange,
                "jacobian": model.zero_jacobian_q(Frame::Flange, &q, &IDENTITY, &IDENTITY).to_vec(),
                "origins": [
                    origin(&q, Frame::Joint1),
                    origin(&q, Frame::Joint2),
                    origin(&q, Frame::Joint4),
                    origin(&q, Frame::Joint5),
                    origin(&q, Frame::Joint6),
                    origin(&q, Frame::Joint7),
                    origin(&q, Frame::Flange),
                ],
                "flange_z": [flange[8], flange[9], flange[10]],
            })
        })
        .collect();
    let home = model.pose_q(Frame::Flange, &Q_HOME, &IDENTITY, &IDENTITY);
    let out = json!({
        "source": "franka-rs 0.4.0, franka::Model::native_fer (panda/reference)",
        "frames": "column-major 4x4 poses; zero Jacobian column-major 6x7; origins of joints 1, 2, 4, 5, 6, 7 and the flange",
        "cases": cases,
        "home_flange": home,
        "error_names": franka::ERROR_NAMES.to_vec(),
    });
    println!("{}", serde_json::to_string(&out).expect("json"));
}
