//! Cubic B-spline with clamped (open-uniform) knots — paper eq. (1)–(2).
//!
//! `p(s) = Σ_{i=1..N} p_i β_i^3(s)`, `s ∈ [0, 1]`. The knot vector is
//! `[0, 0, 0, 0, 1/(N-3), 2/(N-3), …, 1, 1, 1, 1]` (N + 4 knots), so the curve starts at `p_1`
//! and ends at `p_N`, is C² everywhere (cubic) and has local support: `β_i` is non-zero only on
//! `[t_i, t_{i+4})`. Basis values and derivatives use the Cox–de Boor recursion in the form of
//! Piegl & Tiller, *The NURBS Book*, algorithm A2.3, written for degree 3 on stack arrays so that
//! evaluation allocates nothing.
//!
//! Control points are passed in as a slice rather than owned, so the same basis evaluates the
//! nominal and the displaced (eq. 4) curve.

use nalgebra::Vector3;

use crate::PlannerError;

/// Polynomial degree of the spline (cubic).
pub const DEGREE: usize = 3;
/// Number of basis functions that are non-zero on one knot span (degree + 1).
pub const ORDER: usize = DEGREE + 1;

/// Position and its first two derivatives with respect to the curve parameter `s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurvePoint {
    /// `p(s)`.
    pub p: Vector3<f64>,
    /// `dp/ds`.
    pub dp: Vector3<f64>,
    /// `d²p/ds²`.
    pub ddp: Vector3<f64>,
}

/// Non-zero basis functions on one span: `values[d][r]` is the d-th derivative of `β_{first + r}`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BasisAt {
    /// Index of the first non-zero basis function (`span - 3`).
    pub first: usize,
    /// `values[d][r]`: derivative order `d` (0, 1, 2) of basis `first + r`.
    pub values: [[f64; ORDER]; 3],
}

/// The clamped uniform cubic basis for `n` control points.
#[derive(Debug, Clone, PartialEq)]
pub struct Basis {
    n: usize,
    knots: Vec<f64>,
}

impl Basis {
    /// Clamped, uniform knots for `n ≥ 4` control points on `s ∈ [0, 1]`.
    pub fn clamped_uniform(n: usize) -> Result<Self, PlannerError> {
        if n < ORDER {
            return Err(PlannerError::TooFewControlPoints { got: n, min: ORDER });
        }
        let spans = (n - DEGREE) as f64;
        let mut knots = Vec::with_capacity(n + ORDER);
        knots.extend([0.0; ORDER]);
        for j in 1..(n - DEGREE) {
            knots.push(j as f64 / spans);
        }
        knots.extend([1.0; ORDER]);
        debug_assert_eq!(knots.len(), n + ORDER);
        Ok(Self { n, knots })
    }

    /// Number of control points (basis functions).
    pub fn len(&self) -> usize {
        self.n
    }

    /// Always false: a basis has at least four functions.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The knot vector (`n + 4` values).
    pub fn knots(&self) -> &[f64] {
        &self.knots
    }

    /// Index `k` of the knot span with `t_k ≤ s < t_{k+1}` (`k ∈ [3, n-1]`); `s` is clamped to
    /// `[0, 1]` and `s = 1` belongs to the last span.
    pub fn span(&self, s: f64) -> usize {
        let s = s.clamp(0.0, 1.0);
        let spans = self.n - DEGREE;
        // Uniform interior knots: the span follows from a multiplication.
        let j = ((s * spans as f64).floor() as usize).min(spans - 1);
        j + DEGREE
    }

    /// Greville abscissa of basis `i` (0-based): `(t_{i+1} + t_{i+2} + t_{i+3}) / 3`, the
    /// parameter where `β_i` carries most weight. Used to place the GMM components (eq. 7).
    pub fn greville(&self, i: usize) -> f64 {
        (self.knots[i + 1] + self.knots[i + 2] + self.knots[i + 3]) / 3.0
    }

    /// The non-zero basis functions at `s` and their first and second derivatives.
    pub fn eval_basis(&self, s: f64) -> BasisAt {
        let s = s.clamp(0.0, 1.0);
        let k = self.span(s);
        let t = &self.knots;
        // Piegl & Tiller A2.3 with p = 3, n = 2 derivatives.
        let mut ndu = [[0.0f64; ORDER]; ORDER];
        let mut left = [0.0f64; ORDER];
        let mut right = [0.0f64; ORDER];
        ndu[0][0] = 1.0;
        for j in 1..=DEGREE {
            left[j] = s - t[k + 1 - j];
            right[j] = t[k + j] - s;
            let mut saved = 0.0;
            for r in 0..j {
                ndu[j][r] = right[r + 1] + left[j - r];
                let temp = ndu[r][j - 1] / ndu[j][r];
                ndu[r][j] = saved + right[r + 1] * temp;
                saved = left[j - r] * temp;
            }
            ndu[j][j] = saved;
        }
        let mut values = [[0.0f64; ORDER]; 3];
        for j in 0..=DEGREE {
            values[0][j] = ndu[j][DEGREE];
        }
        let mut a = [[0.0f64; ORDER]; 2];
        for r in 0..=DEGREE {
            let (mut s1, mut s2) = (0usize, 1usize);
            a[0][0] = 1.0;
            for kd in 1..=2usize {
                let mut d = 0.0;
                let rk = r as isize - kd as isize;
                let pk = DEGREE - kd;
                if r >= kd {
                    a[s2][0] = a[s1][0] / ndu[pk + 1][rk as usize];
                    d = a[s2][0] * ndu[rk as usize][pk];
                }
                let j1 = if rk >= -1 { 1 } else { (-rk) as usize };
                let j2 = if (r as isize - 1) <= pk as isize {
                    kd - 1
                } else {
                    DEGREE - r
                };
                for j in j1..=j2 {
                    let idx = (rk + j as isize) as usize;
                    a[s2][j] = (a[s1][j] - a[s1][j - 1]) / ndu[pk + 1][idx];
                    d += a[s2][j] * ndu[idx][pk];
                }
                if r as isize <= pk as isize {
                    a[s2][kd] = -a[s1][kd - 1] / ndu[pk + 1][r];
                    d += a[s2][kd] * ndu[r][pk];
                }
                values[kd][r] = d;
                std::mem::swap(&mut s1, &mut s2);
            }
        }
        // Multiply by p!/(p-k)!: 3 for the first derivative, 6 for the second.
        values[1].iter_mut().for_each(|v| *v *= 3.0);
        values[2].iter_mut().for_each(|v| *v *= 6.0);
        BasisAt {
            first: k - DEGREE,
            values,
        }
    }

    /// Curve point and derivatives at `s` for the given control points (`ctrl.len() == n`).
    pub fn eval(&self, ctrl: &[Vector3<f64>], s: f64) -> CurvePoint {
        debug_assert_eq!(ctrl.len(), self.n);
        let b = self.eval_basis(s);
        let mut out = CurvePoint {
            p: Vector3::zeros(),
            dp: Vector3::zeros(),
            ddp: Vector3::zeros(),
        };
        for r in 0..ORDER {
            let c = &ctrl[b.first + r];
            out.p += c * b.values[0][r];
            out.dp += c * b.values[1][r];
            out.ddp += c * b.values[2][r];
        }
        out
    }

    /// Arc length of the curve between `s0` and `s1` (`s0 ≤ s1`), by 5-point Gauss–Legendre
    /// quadrature on sixteen sub-intervals of every knot span (|p'| is smooth inside a span).
    pub fn arc_length_between(&self, ctrl: &[Vector3<f64>], s0: f64, s1: f64) -> f64 {
        const X: [f64; 5] = [
            0.0,
            -0.538_469_310_105_683_1,
            0.538_469_310_105_683_1,
            -0.906_179_845_938_664,
            0.906_179_845_938_664,
        ];
        const W: [f64; 5] = [
            0.568_888_888_888_888_9,
            0.478_628_670_499_366_5,
            0.478_628_670_499_366_5,
            0.236_926_885_056_189_1,
            0.236_926_885_056_189_1,
        ];
        const SUB: usize = 16;
        let (s0, s1) = (s0.clamp(0.0, 1.0), s1.clamp(0.0, 1.0));
        if s1 <= s0 {
            return 0.0;
        }
        let mut total = 0.0;
        for k in DEGREE..self.n {
            let (a, b) = (self.knots[k].max(s0), self.knots[k + 1].min(s1));
            if b <= a {
                continue;
            }
            let h = (b - a) / SUB as f64;
            for q in 0..SUB {
                let (lo, hi) = (a + q as f64 * h, a + (q + 1) as f64 * h);
                let (mid, half) = (0.5 * (lo + hi), 0.5 * (hi - lo));
                for (x, w) in X.iter().zip(W) {
                    total += w * half * self.eval(ctrl, mid + half * x).dp.norm();
                }
            }
        }
        total
    }

    /// Arc length of the whole curve.
    pub fn arc_length(&self, ctrl: &[Vector3<f64>]) -> f64 {
        self.arc_length_between(ctrl, 0.0, 1.0)
    }

    /// Control points whose curve passes through `via[i]` at the Greville abscissa `ξ_i`
    /// (collocation; the first and last via-points are the curve's end points).
    ///
    /// The collocation matrix `A[r][c] = β_c(ξ_r)` is banded (one diagonal either side for
    /// uniform interior knots, never more than three) and totally positive, so Gaussian
    /// elimination without pivoting is stable (de Boor, *A Practical Guide to Splines*,
    /// ch. XIII); the solve is `O(n)`.
    pub fn interpolate(&self, via: &[Vector3<f64>]) -> Result<Vec<Vector3<f64>>, PlannerError> {
        if via.len() != self.n {
            return Err(PlannerError::ViaPointCount {
                got: via.len(),
                expected: self.n,
            });
        }
        const BW: usize = DEGREE; // band half-width: no basis reaches further
        const W: usize = 2 * BW + 1;
        let n = self.n;
        // band[r][BW + c - r] = A[r][c]
        let mut band = vec![[0.0f64; W]; n];
        let mut rhs: Vec<Vector3<f64>> = via.to_vec();
        for (r, row) in band.iter_mut().enumerate() {
            let b = self.eval_basis(self.greville(r));
            for q in 0..ORDER {
                let c = b.first + q;
                let v = b.values[0][q];
                if v != 0.0 {
                    let off = BW as isize + c as isize - r as isize;
                    if !(0..W as isize).contains(&off) {
                        return Err(PlannerError::SingularInterpolation);
                    }
                    row[off as usize] = v;
                }
            }
        }
        // Forward elimination.
        for r in 0..n {
            let pivot = band[r][BW];
            if pivot.abs() < 1e-14 {
                return Err(PlannerError::SingularInterpolation);
            }
            for below in 1..=BW.min(n - 1 - r) {
                let rr = r + below;
                let factor = band[rr][BW - below] / pivot;
                if factor == 0.0 {
                    continue;
                }
                for c in r..=(r + BW).min(n - 1) {
                    let v = band[r][BW + c - r];
                    band[rr][BW + c - rr] -= factor * v;
                }
                let sub = rhs[r] * factor;
                rhs[rr] -= sub;
            }
        }
        // Back substitution.
        let mut x = vec![Vector3::zeros(); n];
        for r in (0..n).rev() {
            let mut acc = rhs[r];
            for c in (r + 1)..=(r + BW).min(n - 1) {
                acc -= x[c] * band[r][BW + c - r];
            }
            x[r] = acc / band[r][BW];
        }
        Ok(x)
    }
}
