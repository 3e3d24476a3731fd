//! The left–right HMM's forward filter against an exact log-space forward step in numpy/scipy
//! (`planner/scripts/gen_hmm_vectors.py`), on observations far from the path: the log
//! emissions differ by thousands of nats, and in 3 of the 60 steps a filter normalised by the
//! largest emission over *all* states (reachable or not) underflowed to an all-zero update and
//! kept its old belief.

use planner::hmm::LeftRightHmm;
use serde::Deserialize;

#[derive(Deserialize)]
struct File {
    advance_probability: f64,
    steps_where_linear_normalisation_underflows: u32,
    steps: Vec<Step>,
}

#[derive(Deserialize)]
struct Step {
    reset: bool,
    log_emission: Vec<f64>,
    posterior: Vec<f64>,
    state: usize,
}

#[test]
fn forward_filtering_matches_the_exact_log_space_posterior() {
    let f: File = serde_json::from_str(include_str!("data/hmm_forward.json")).unwrap();
    assert_eq!(f.steps_where_linear_normalisation_underflows, 3);
    let mut hmm = LeftRightHmm::new(f.steps[0].posterior.len());
    let mut worst = 0.0f64;
    for (k, s) in f.steps.iter().enumerate() {
        if s.reset {
            hmm.reset();
        }
        let state = hmm.filter(&s.log_emission, f.advance_probability);
        for (j, (ours, exact)) in hmm.belief().iter().zip(&s.posterior).enumerate() {
            let e = (ours - exact).abs();
            worst = worst.max(e);
            assert!(
                e < 1e-9,
                "step {k}, state {j}: belief {ours}, exact {exact}"
            );
        }
        assert_eq!(state, s.state, "step {k}");
        let total: f64 = hmm.belief().iter().sum();
        assert!(
            (total - 1.0).abs() < 1e-12,
            "step {k}: belief sums to {total}"
        );
    }
    eprintln!("worst belief error {worst:.2e}");
}
