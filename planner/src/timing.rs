//! Time scaling of the path — paper eq. (9): the phase advances at `alpha` times its nominal
//! rate, `dτ/dt = alpha`, `alpha ∈ [0, 1]`.
//!
//! A pass has nominal duration `T`. The nominal time `τ ∈ [0, T]` is mapped to the progress
//! `u = σ(τ / T) ∈ [0, 1]` by a time law: `Linear` (`σ(x) = x`, constant `ds/dt`, as the paper)
//! or `MinJerk` (`σ(x) = 10x³ − 15x⁴ + 6x⁵`, so each pass starts and ends at rest, as a Panda
//! motion should). On a forward pass `s = u`, on a backward pass `s = 1 − u`.

use serde::{Deserialize, Serialize};

/// How nominal time maps to progress along the path.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum TimeLaw {
    /// `σ(x) = x`.
    Linear,
    /// `σ(x) = 10x³ − 15x⁴ + 6x⁵` (zero velocity and acceleration at both ends).
    #[default]
    MinJerk,
}

impl TimeLaw {
    /// `(σ(x), σ'(x), σ''(x))` for `x ∈ [0, 1]` (clamped).
    #[inline]
    pub fn eval(self, x: f64) -> (f64, f64, f64) {
        let x = x.clamp(0.0, 1.0);
        match self {
            TimeLaw::Linear => (x, 1.0, 0.0),
            TimeLaw::MinJerk => {
                let (x2, x3) = (x * x, x * x * x);
                (
                    x3 * (10.0 - 15.0 * x + 6.0 * x2),
                    30.0 * x2 * (1.0 - 2.0 * x + x2),
                    60.0 * x * (1.0 - 3.0 * x + 2.0 * x2),
                )
            }
        }
    }
}

/// Direction of travel along the path on the current pass.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// From `p_1` to `p_N` (`s = u`).
    Forward,
    /// From `p_N` back to `p_1` (`s = 1 − u`).
    Backward,
}

impl Direction {
    /// The other direction.
    pub fn flipped(self) -> Self {
        match self {
            Direction::Forward => Direction::Backward,
            Direction::Backward => Direction::Forward,
        }
    }

    /// `ds/du`: +1 forward, −1 backward.
    #[inline]
    pub fn sign(self) -> f64 {
        match self {
            Direction::Forward => 1.0,
            Direction::Backward => -1.0,
        }
    }

    /// Curve parameter `s` for progress `u`.
    #[inline]
    pub fn s_of_u(self, u: f64) -> f64 {
        match self {
            Direction::Forward => u,
            Direction::Backward => 1.0 - u,
        }
    }

    /// Control-point index of the `k`-th state in travel order (the HMM is left–right in travel
    /// order, so on a backward pass its first state is the last control point).
    #[inline]
    pub fn point_of_state(self, k: usize, n: usize) -> usize {
        match self {
            Direction::Forward => k,
            Direction::Backward => n - 1 - k,
        }
    }
}

/// Phase of one pass: nominal time `τ` advanced at rate `alpha`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Phase {
    /// Nominal time into the pass, `τ ∈ [0, T]`.
    pub tau: f64,
    /// Nominal pass duration `T` (s).
    pub duration: f64,
    /// Time law.
    pub law: TimeLaw,
}

/// Progress and its time derivatives for the current `alpha`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhaseRates {
    /// Progress `u ∈ [0, 1]`.
    pub u: f64,
    /// `du/dt`.
    pub du: f64,
    /// `d²u/dt²`.
    pub ddu: f64,
}

impl Phase {
    /// A pass at its start.
    pub fn new(duration: f64, law: TimeLaw) -> Self {
        Self {
            tau: 0.0,
            duration,
            law,
        }
    }

    /// `dτ/dt = alpha` over `dt` (eq. 9); `τ` saturates at `T`.
    #[inline]
    pub fn advance(&mut self, alpha: f64, dt: f64) {
        self.tau = (self.tau + alpha * dt).min(self.duration);
    }

    /// True once `τ = T`.
    #[inline]
    pub fn finished(&self) -> bool {
        self.tau >= self.duration
    }

    /// Progress and its rates for speed scale `alpha` changing at `alpha_dot`.
    #[inline]
    pub fn rates(&self, alpha: f64, alpha_dot: f64) -> PhaseRates {
        let (u, du_dx, ddu_dx) = self.law.eval(self.tau / self.duration);
        let inv_t = 1.0 / self.duration;
        PhaseRates {
            u,
            du: du_dx * inv_t * alpha,
            ddu: ddu_dx * inv_t * inv_t * alpha * alpha + du_dx * inv_t * alpha_dot,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn min_jerk_rests_at_both_ends_and_is_monotone() {
        for x in [0.0, 1.0] {
            let (_, d, dd) = TimeLaw::MinJerk.eval(x);
            assert!(d.abs() < 1e-15 && dd.abs() < 1e-12);
        }
        let mut prev = -1.0;
        for i in 0..=1000 {
            let (u, d, _) = TimeLaw::MinJerk.eval(i as f64 / 1000.0);
            assert!(u >= prev && d >= 0.0);
            prev = u;
        }
        assert_eq!(TimeLaw::MinJerk.eval(1.0).0, 1.0);
    }

    #[test]
    fn derivatives_match_finite_differences() {
        let h = 1e-6;
        for law in [TimeLaw::Linear, TimeLaw::MinJerk] {
            for i in 1..20 {
                let x = i as f64 / 20.0;
                let (_, d, dd) = law.eval(x);
                let fd = (law.eval(x + h).0 - law.eval(x - h).0) / (2.0 * h);
                let fdd = (law.eval(x + h).1 - law.eval(x - h).1) / (2.0 * h);
                assert!((d - fd).abs() < 1e-7 && (dd - fdd).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn alpha_scales_phase_speed() {
        let mut a = Phase::new(2.0, TimeLaw::Linear);
        let mut b = a;
        for _ in 0..100 {
            a.advance(1.0, 0.001);
            b.advance(0.5, 0.001);
        }
        assert!((a.tau - 2.0 * b.tau).abs() < 1e-12);
        let mut c = a;
        c.advance(0.0, 10.0);
        assert_eq!(c.tau, a.tau);
        assert!((a.rates(1.0, 0.0).du - 2.0 * a.rates(0.5, 0.0).du).abs() < 1e-15);
    }
}
