//! A1: graded slowing across the HMM states, the hook that replaces eq. (9)'s worst case over
//! a window of states: each state's `a_{j,j+1}` bounds `alpha_hat` with a weight that grows
//! continuously as the robot's progress approaches the state's Greville abscissa and fades
//! once it has passed, so `alpha_hat` stays continuous when the HMM state changes.

/// A1, eq. (9): `alpha_hat = min_j (1 − r_j (1 − a_j))` over the states in travel
/// order, `r_j ∈ [0, 1]` the relevance of state `j` at the robot's progress `u`: 1 within
/// `fade_in` spacings before its Greville abscissa `grev[j]`, fading in linearly over one more
/// spacing before that, and out over `fade_out` spacings after it. Continuous in `u` and in
/// every `a_j`.
pub fn graded_speed_scale(
    advance: &[f64],
    grev: &[f64],
    u: f64,
    fade_in: f64,
    fade_out: f64,
) -> f64 {
    let n = advance.len().min(grev.len());
    if n == 0 {
        return 1.0;
    }
    let spacing = 1.0 / (n.max(2) - 1) as f64;
    let mut alpha = 1.0f64;
    for j in 0..n {
        let ahead = grev[j] - u;
        let r = if ahead >= 0.0 {
            (fade_in + 1.0 - ahead / spacing).clamp(0.0, 1.0)
        } else {
            (1.0 + ahead / (fade_out * spacing)).clamp(0.0, 1.0)
        };
        alpha = alpha.min(1.0 - r * (1.0 - advance[j].clamp(0.0, 1.0)));
    }
    alpha
}
