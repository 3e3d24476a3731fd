//! A8 and A10: the guards, the last line of the planner's rule that the robot never closes in
//! on a hand faster than it could stop short of it; and the braking envelope of the workspace
//! box. ISO/TS 15066 accepts a hand moving into a robot at rest, never the robot closing in.

use nalgebra::Vector3;
use panda::{Workspace, stopping_speed};

use super::AvoidanceConfig;
use super::stopping::HandPoint;

/// A8: the command's velocity `v` at `x` never closes in on a hand point (inflated
/// by its uncertainty) faster than the speed from which it can stop, braking at `decel`,
/// before `guard_m` from it: inside `guard_m` it never closes in at all. The excess of the
/// velocity towards each point is removed (the motion across is kept, so the command slides
/// round a hand near its path). A body capsule closing in is met where it will be after
/// `reaction_s`. Returns the velocity removed.
pub fn guard<'a>(
    hand: impl IntoIterator<Item = &'a HandPoint>,
    x: &Vector3<f64>,
    v: &mut Vector3<f64>,
    guard_m: f64,
    decel: f64,
    reaction_s: f64,
) -> Vector3<f64> {
    let start = *v;
    for h in hand {
        let e = h.nearest(x) - x;
        let dist = e.norm();
        if dist < 1e-9 {
            continue;
        }
        let u = e / dist;
        let free = dist - h.radius - guard_m - h.closing(&u, reaction_s);
        let allowed = panda::stopping_speed(free, decel, 0.0);
        let toward = v.dot(&u);
        if toward > allowed {
            *v -= u * (toward - allowed);
        }
    }
    start - *v
}

/// A10: [`guard`] for the whole arm: for each hand point the arm's closest point (`pose`) approaches
/// it at `G · v` for a flange velocity `v` (`G` through the elbow-held rate map `m`); that
/// approach is limited to the speed from which the point, braking at `decel · |G|`, stops before
/// the gap falls below `gap_m`. Returns the velocity removed.
pub fn arm_guard<'a>(
    hand: impl IntoIterator<Item = &'a HandPoint>,
    pose: &panda::arm::ArmPose,
    m: &nalgebra::Matrix6x3<f64>,
    v: &mut Vector3<f64>,
    gap_m: f64,
    cfg: &AvoidanceConfig,
) -> Vector3<f64> {
    let r = cfg.hand_radius_m;
    let pairs = hand
        .into_iter()
        .map(|h| (h, pose.closest_capsule(&h.as_capsule(r)).arm));
    arm_guard_by(pairs, pose, m, v, gap_m, cfg)
}

/// [`arm_guard`] for hand points with the arm's closest point to each already found.
pub fn arm_guard_by<'a>(
    pairs: impl IntoIterator<Item = (&'a HandPoint, panda::arm::ArmPoint)>,
    pose: &panda::arm::ArmPose,
    m: &nalgebra::Matrix6x3<f64>,
    v: &mut Vector3<f64>,
    gap_m: f64,
    cfg: &AvoidanceConfig,
) -> Vector3<f64> {
    let start = *v;
    // The joint rates of a unit flange velocity along each axis: the same for every point.
    let rates: [panda::kinematics::Joints; 3] =
        std::array::from_fn(|k| panda::kinematics::elbow_held_rates(m, &Vector3::ith(k, 1.0)));
    for (h, c) in pairs {
        let g = Vector3::from_fn(|k, _| {
            pose.point_velocity(c.link, &c.surface_point, &rates[k])
                .dot(&c.normal)
        });
        let gn = g.norm();
        if gn < 1e-9 {
            continue;
        }
        // A body capsule closing in is met where it will be after the reaction time.
        let gap = c.gap - h.radius - gap_m - h.closing(&c.normal, cfg.reaction_s);
        let allowed = panda::stopping_speed(gap, cfg.brake_decel_mps2 * gn, 0.0);
        let toward = g.dot(v);
        if toward > allowed {
            *v -= g * ((toward - allowed) / (gn * gn));
        }
    }
    start - *v
}

/// The velocity `v` at `x` limited, axis by axis, to what can still stop inside the box
/// braking at `decel`.
pub fn box_envelope(x: &Vector3<f64>, v: &mut Vector3<f64>, ws: &Workspace, decel: f64) {
    for i in 0..3 {
        let (lo, hi) = (ws.min[i], ws.max[i]);
        if v[i] > 0.0 {
            v[i] = v[i].min(stopping_speed(hi - x[i], decel, 0.0));
        } else {
            v[i] = v[i].max(-stopping_speed(x[i] - lo, decel, 0.0));
        }
    }
}
