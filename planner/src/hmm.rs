//! Left–right hidden Markov model and the speed scale — paper eq. (3), (8), (9).
//!
//! States `h_1..h_N` are the control points taken in travel order. The transition matrix is
//! left–right: only `a_ii` and `a_{i,i+1}` are non-zero, `a_ii = 1 − a_{i,i+1}`, rows sum to one,
//! `pi_1 = 1`, and the last state is absorbing (`a_NN = 1`).
//!
//! From the obstacle estimate (eq. 8):
//! `a_{i,i+1} = phi(D_M(mu_obs; mu_i, Sigma_i + Sigma_obs))`,
//! `phi(D) = 1 / (1 + exp(−slope (D − gamma)))`.
//!
//! **Sign deviation:** the paper prints `exp(−(D_M + gamma))`, but its text says a positive
//! `gamma` shifts the sigmoid right so that the probability falls to zero near the obstacle;
//! with `gamma = 10` the printed form never drops below 0.99995. We implement the shifted form.
//!
//! The speed scale (eq. 9) is `alpha_hat = a_{i,i+1}` for the state `i` the robot is in. We take
//! the worst case over the robot's state and the next `lookahead` states, and we also use
//! `phi(D_M)` of the last component as the "advance" probability of the absorbing last state
//! (otherwise nothing could slow the robot on the final stretch to the goal).

use nalgebra::{Matrix3, Vector3};

use crate::gmm::Component;
use crate::stats::mahalanobis_sq_spd;

/// The shifted sigmoid `phi(D) = 1 / (1 + exp(−slope (D − gamma)))` of eq. (8).
#[inline]
pub fn phi(d: f64, gamma: f64, slope: f64) -> f64 {
    1.0 / (1.0 + (-slope * (d - gamma)).exp())
}

/// Eq. (8) for every component: `a_{i,i+1} = phi(D_M(mu_obs; mu_i, Sigma_i + Sigma_obs))` with
/// the worst (nearest) of the obstacle points `(mean, cov)`, 1 when there is none.
pub fn transition_probabilities<'a>(
    components: &[Component],
    obstacles: impl Iterator<Item = (&'a Vector3<f64>, &'a Matrix3<f64>)> + Clone,
    gamma: f64,
    slope: f64,
    out: &mut [f64],
) {
    for (a, c) in out.iter_mut().zip(components) {
        // phi is increasing in D: the worst point is the nearest one.
        let mut d2_min = f64::INFINITY;
        for (mean, cov) in obstacles.clone() {
            d2_min = d2_min.min(mahalanobis_sq_spd(&(mean - c.mean), &(c.cov + cov)));
        }
        *a = if d2_min.is_finite() {
            phi(d2_min.sqrt(), gamma, slope)
        } else {
            1.0
        };
    }
}

/// Eq. (9): the speed scale `alpha_hat = a_{k,k+1}` of the robot's state `k` (travel order),
/// taken as the worst over `k` and the next `lookahead` states, and exactly 0 below
/// `stop_below` (the sigmoid never reaches zero).
pub fn speed_scale(advance: &[f64], state: usize, lookahead: usize, stop_below: f64) -> f64 {
    let last = (state + lookahead).min(advance.len() - 1);
    let alpha_hat = advance[state..=last].iter().copied().fold(1.0f64, f64::min);
    if alpha_hat < stop_below {
        0.0
    } else {
        alpha_hat
    }
}

/// `ln(e^a + e^b)`, exact when either is `−∞`.
fn log_add_exp(a: f64, b: f64) -> f64 {
    let (hi, lo) = if a >= b { (a, b) } else { (b, a) };
    if lo == f64::NEG_INFINITY {
        hi
    } else {
        hi + (lo - hi).exp().ln_1p()
    }
}

/// A left–right HMM over `n` states with a forward filter (belief only moves forward).
#[derive(Debug, Clone)]
pub struct LeftRightHmm {
    advance: Vec<f64>,
    belief: Vec<f64>,
    /// `ln belief`, the filter's own state: probabilities far below `f64`'s range stay
    /// representable, so evidence can revive a state the linear belief would have lost.
    log_belief: Vec<f64>,
    scratch: Vec<f64>,
    state: usize,
}

impl LeftRightHmm {
    /// `n` states, all advance probabilities 1, belief on the first state (`pi_1 = 1`).
    pub fn new(n: usize) -> Self {
        let mut h = Self {
            advance: vec![1.0; n],
            belief: vec![0.0; n],
            log_belief: vec![f64::NEG_INFINITY; n],
            scratch: vec![0.0; n],
            state: 0,
        };
        h.reset();
        h
    }

    fn put_belief(&mut self, k: usize) {
        self.belief.fill(0.0);
        self.belief[k] = 1.0;
        self.log_belief.fill(f64::NEG_INFINITY);
        self.log_belief[k] = 0.0;
        self.state = k;
    }

    /// Number of states.
    pub fn len(&self) -> usize {
        self.advance.len()
    }

    /// True when the model has no state.
    pub fn is_empty(&self) -> bool {
        self.advance.is_empty()
    }

    /// Back to `pi_1 = 1`.
    pub fn reset(&mut self) {
        self.put_belief(0);
        self.state = 0;
    }

    /// Advance probabilities `a_{i,i+1}` (for the last state, the "advance to done" probability
    /// used by the speed scale; its matrix row stays `[.., 1]`).
    pub fn advance(&self) -> &[f64] {
        &self.advance
    }

    /// Mutable advance probabilities, for the planner to fill from eq. (8).
    pub fn advance_mut(&mut self) -> &mut [f64] {
        &mut self.advance
    }

    /// Row `i` of the transition matrix as `(a_ii, a_{i,i+1})`; the last row is `(1, 0)`.
    pub fn row(&self, i: usize) -> (f64, f64) {
        if i + 1 == self.len() {
            (1.0, 0.0)
        } else {
            let a = self.advance[i].clamp(0.0, 1.0);
            (1.0 - a, a)
        }
    }

    /// The full transition matrix (diagnostics and tests; allocates).
    pub fn matrix(&self) -> Vec<Vec<f64>> {
        let n = self.len();
        (0..n)
            .map(|i| {
                let mut row = vec![0.0; n];
                let (stay, go) = self.row(i);
                row[i] = stay;
                if i + 1 < n {
                    row[i + 1] = go;
                }
                row
            })
            .collect()
    }

    /// The forward belief over the states (travel order; sums to 1).
    pub fn belief(&self) -> &[f64] {
        &self.belief
    }

    /// Current state (index in travel order); never decreases until [`Self::reset`].
    pub fn state(&self) -> usize {
        self.state
    }

    /// Set the state from the robot's phase; the state only moves forward.
    pub fn set_state_from_phase(&mut self, k: usize) {
        let k = k.min(self.len() - 1);
        if k > self.state {
            self.state = k;
            self.put_belief(k);
        }
    }

    /// Forward filtering step with the given per-state log emission likelihoods and a fixed
    /// progress transition probability `p_advance` (the robot's motion model, not the obstacle's
    /// speed scale). Returns the new state: the most probable one, never behind the last.
    pub fn filter(&mut self, log_emission: &[f64], p_advance: f64) -> usize {
        let n = self.len();
        debug_assert_eq!(log_emission.len(), n);
        // A forward step in log space (log-sum-exp): `ln pred_j + le_j` for every state,
        // normalised by the largest of them over the states the prediction reaches, so the
        // largest term is exactly 1 and the sum never underflows. (Normalising by the largest
        // emission over all states lets a far-away observation that favours a state the
        // filter cannot reach yet wipe out every reachable one.)
        let (ln_stay, ln_go) = ((1.0 - p_advance).ln(), p_advance.ln());
        let mut max_joint = f64::NEG_INFINITY;
        for (j, le) in log_emission.iter().enumerate() {
            let stay = if j + 1 == n { 0.0 } else { ln_stay };
            let mut pred = self.log_belief[j] + stay;
            if j > 0 {
                pred = log_add_exp(pred, self.log_belief[j - 1] + ln_go);
            }
            let joint = pred + le;
            self.scratch[j] = joint;
            if joint > max_joint {
                max_joint = joint;
            }
        }
        if max_joint.is_finite() {
            let total: f64 = self.scratch.iter().map(|v| (v - max_joint).exp()).sum();
            let norm = max_joint + total.ln();
            for ((lb, b), v) in self
                .log_belief
                .iter_mut()
                .zip(self.belief.iter_mut())
                .zip(&self.scratch)
            {
                *lb = v - norm;
                *b = lb.exp();
            }
        }
        // Left-right: no mass behind the current state.
        let mut best = self.state;
        for j in self.state..n {
            if self.log_belief[j] > self.log_belief[best] {
                best = j;
            }
        }
        self.state = best;
        self.state
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sigmoid_is_shifted_right_by_gamma() {
        assert!((phi(10.0, 10.0, 1.0) - 0.5).abs() < 1e-15);
        assert!(phi(0.0, 10.0, 1.0) < 5e-5);
        assert!(phi(20.0, 10.0, 1.0) > 0.9999);
        assert!((phi(5.0, 10.0, 1.0) - 0.006_692_850_924_284_856).abs() < 1e-15);
    }

    #[test]
    fn eq_8_takes_the_nearest_obstacle_point_and_is_one_without_any() {
        let comp = |x: f64| Component {
            mean: Vector3::new(x, 0.0, 0.0),
            tangent: Vector3::x(),
            cov: Matrix3::identity() * 1e-4,
            cov_inv: Matrix3::identity() * 1e4,
        };
        let comps = [comp(0.0), comp(1.0)];
        let mut out = [0.0; 2];
        transition_probabilities(&comps, std::iter::empty(), 10.0, 1.0, &mut out);
        assert_eq!(out, [1.0, 1.0]);
        let (near, far) = (Vector3::new(0.0, 0.1, 0.0), Vector3::new(0.0, 0.5, 0.0));
        let cov = Matrix3::identity() * 1e-4;
        let pts = [(&far, &cov), (&near, &cov)];
        transition_probabilities(&comps, pts.iter().copied(), 10.0, 1.0, &mut out);
        // Component 0: 0.1 m over sqrt(2e-4) is D = 7.07; the far point alone would give 35.
        let d = 0.1 / (2e-4f64).sqrt();
        assert!((out[0] - phi(d, 10.0, 1.0)).abs() < 1e-15);
        assert!(out[1] > 0.999_999);
    }

    #[test]
    fn eq_9_takes_the_worst_over_the_lookahead_and_stops_below_the_threshold() {
        let a = [1.0, 0.9, 0.3, 0.8, 0.005];
        assert_eq!(speed_scale(&a, 0, 0, 0.01), 1.0);
        assert_eq!(speed_scale(&a, 0, 1, 0.01), 0.9);
        assert_eq!(speed_scale(&a, 1, 2, 0.01), 0.3);
        assert_eq!(speed_scale(&a, 3, 5, 0.01), 0.0, "0.005 is a full stop");
        assert_eq!(speed_scale(&a, 4, 0, 0.001), 0.005);
    }

    #[test]
    fn rows_sum_to_one_and_are_left_right() {
        let mut h = LeftRightHmm::new(5);
        h.advance_mut().copy_from_slice(&[0.1, 0.5, 0.9, 0.0, 0.3]);
        let m = h.matrix();
        for (i, row) in m.iter().enumerate() {
            assert!((row.iter().sum::<f64>() - 1.0).abs() < 1e-15);
            for (j, &v) in row.iter().enumerate() {
                if j != i && j != i + 1 {
                    assert_eq!(v, 0.0);
                }
            }
        }
        assert_eq!(m[4][4], 1.0);
    }

    #[test]
    fn filter_follows_emissions_forward_only() {
        let mut h = LeftRightHmm::new(4);
        let peak =
            |k: usize| -> Vec<f64> { (0..4).map(|j| if j == k { 0.0 } else { -50.0 }).collect() };
        assert_eq!(h.filter(&peak(0), 0.2), 0);
        assert_eq!(h.filter(&peak(1), 0.2), 1);
        assert_eq!(h.filter(&peak(2), 0.2), 2);
        // Evidence for an earlier state never moves the belief back.
        assert_eq!(h.filter(&peak(0), 0.2), 2);
        h.set_state_from_phase(1);
        assert_eq!(h.state(), 2);
        h.reset();
        assert_eq!(h.state(), 0);
    }
}
