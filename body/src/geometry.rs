//! Closest points of segments: a point to a segment, and a segment to a segment (the distance
//! of two capsules is their axes' distance less both radii). Pure, allocation free.

use nalgebra::Vector3;

/// The point of segment `a`–`b` nearest to `p`, and its parameter `s ∈ [0, 1]` from `a`.
pub fn closest_on_segment(
    p: &Vector3<f64>,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
) -> (f64, Vector3<f64>) {
    let ab = b - a;
    let l2 = ab.norm_squared();
    let s = if l2 > 0.0 {
        ((p - a).dot(&ab) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (s, a + ab * s)
}

/// The closest points of segments `p0`–`p1` and `q0`–`q1`: their parameters `(s, t) ∈ [0, 1]²`
/// from `p0` and `q0`, and the points. Degenerate segments (points) and parallel ones are
/// handled; for parallel segments one of the closest pairs is returned.
pub fn closest_segments(
    p0: &Vector3<f64>,
    p1: &Vector3<f64>,
    q0: &Vector3<f64>,
    q1: &Vector3<f64>,
) -> (f64, f64, Vector3<f64>, Vector3<f64>) {
    const EPS: f64 = 1e-18;
    let d1 = p1 - p0;
    let d2 = q1 - q0;
    let r = p0 - q0;
    let a = d1.norm_squared();
    let e = d2.norm_squared();
    let f = d2.dot(&r);
    let (s, t) = if a <= EPS && e <= EPS {
        (0.0, 0.0)
    } else if a <= EPS {
        (0.0, (f / e).clamp(0.0, 1.0))
    } else {
        let c = d1.dot(&r);
        if e <= EPS {
            ((-c / a).clamp(0.0, 1.0), 0.0)
        } else {
            let b = d1.dot(&d2);
            let denom = a * e - b * b;
            let mut s = if denom > EPS * a * e {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut t = (b * s + f) / e;
            if t < 0.0 {
                t = 0.0;
                s = (-c / a).clamp(0.0, 1.0);
            } else if t > 1.0 {
                t = 1.0;
                s = ((b - c) / a).clamp(0.0, 1.0);
            }
            (s, t)
        }
    };
    (s, t, p0 + d1 * s, q0 + d2 * t)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute force over a fine grid of both parameters.
    fn brute(p0: &Vector3<f64>, p1: &Vector3<f64>, q0: &Vector3<f64>, q1: &Vector3<f64>) -> f64 {
        let n = 400;
        let mut best = f64::INFINITY;
        for i in 0..=n {
            let x = p0 + (p1 - p0) * (i as f64 / n as f64);
            let (_, y) = closest_on_segment(&x, q0, q1);
            best = best.min((x - y).norm());
        }
        best
    }

    #[test]
    fn segment_distances_match_brute_force() {
        let mut seed = 7u64;
        let mut r = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        for k in 0..300 {
            let mut v = || Vector3::new(r(), r(), r());
            let (p0, p1, q0) = (v(), v(), v());
            // Some parallel pairs, some points.
            let q1 = match k % 5 {
                0 => q0 + (p1 - p0) * 0.7,
                1 => q0,
                _ => v(),
            };
            let (s, t, x, y) = closest_segments(&p0, &p1, &q0, &q1);
            assert!((0.0..=1.0).contains(&s) && (0.0..=1.0).contains(&t));
            let d = (x - y).norm();
            let b = brute(&p0, &p1, &q0, &q1);
            assert!(d <= b + 1e-9, "case {k}: {d} > brute {b}");
            assert!(d >= b - 2e-2, "case {k}: {d} far below brute {b}");
        }
    }

    #[test]
    fn crossing_segments_meet() {
        let (_, _, x, y) = closest_segments(
            &Vector3::new(-1.0, 0.0, 0.0),
            &Vector3::new(1.0, 0.0, 0.0),
            &Vector3::new(0.0, -1.0, 0.5),
            &Vector3::new(0.0, 1.0, 0.5),
        );
        assert!((x - Vector3::zeros()).norm() < 1e-12);
        assert!((y - Vector3::new(0.0, 0.0, 0.5)).norm() < 1e-12);
    }
}
