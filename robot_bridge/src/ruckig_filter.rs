//! The jerk-limited alternative to [`crate::limits::SecondOrderFilter`]: Ruckig (`rsruckig`), a
//! time-optimal state-to-state generator, recomputed every cycle from the current commanded
//! state to rest at the newest setpoint, or braking to rest with Ruckig's velocity interface
//! when stopping. (No velocity feed-forward: Ruckig passes through its target state, so a
//! stopping setpoint that still carries a velocity would be overshot.)
//!
//! Ruckig's limits are per axis while the Panda's are norms: each axis gets the limit divided by
//! `sqrt(3)`, so the norm can never exceed it. If Ruckig refuses an input (it should not), the
//! cycle falls back to the second-order filter and the fallback is counted.

use nalgebra::Vector3;
use rsruckig::prelude::*;

use crate::joints::JointMap;
use crate::limits::{Limits, Motion, SecondOrderFilter, Target};

/// Ruckig on the three translation axes.
pub struct RuckigFilter {
    otg: Ruckig<3, IgnoreErrorHandler>,
    input: InputParameter<3>,
    output: OutputParameter<3>,
    fallback: SecondOrderFilter,
    fallbacks: u64,
}

impl std::fmt::Debug for RuckigFilter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RuckigFilter")
            .field("fallbacks", &self.fallbacks)
            .finish()
    }
}

impl RuckigFilter {
    /// A filter for the 1 ms cycle with the given limits (`fallback` for refused inputs).
    pub fn new(fallback: SecondOrderFilter, dt: f64) -> Self {
        Self {
            otg: Ruckig::<3, IgnoreErrorHandler>::new(None, dt),
            input: InputParameter::new(None),
            output: OutputParameter::new(None),
            fallback,
            fallbacks: 0,
        }
    }

    /// Cycles that fell back to the second-order filter.
    pub fn fallbacks(&self) -> u64 {
        self.fallbacks
    }

    /// One step towards `target` with the speed limit scaled by `v_scale`, the limits also
    /// bounded by what the joints allow in every direction (`joints`).
    pub fn step(
        &mut self,
        m: &Motion,
        target: Target,
        v_scale: f64,
        joints: Option<&JointMap>,
        dt: f64,
    ) -> Motion {
        let Limits {
            mut v_max,
            mut a_max,
            mut j_max,
        } = self.fallback.limits;
        if let Some(map) = joints {
            let (v, a, j) = map.isotropic();
            let v = v.min(map.curvature_speed(m.v.norm()));
            (v_max, a_max, j_max) = (v_max.min(v), a_max.min(a), j_max.min(j));
        }
        let k = 1.0 / 3f64.sqrt();
        let v_lim = v_max * v_scale.clamp(0.0, 1.0) * k;
        let inp = &mut self.input;
        for i in 0..3 {
            inp.current_position[i] = m.p[i];
            inp.current_velocity[i] = m.v[i];
            inp.current_acceleration[i] = m.a[i];
            inp.max_velocity[i] = v_lim.max(1e-9);
            inp.max_acceleration[i] = a_max * k;
            inp.max_jerk[i] = j_max * k;
            inp.target_acceleration[i] = 0.0;
        }
        match target {
            Target::Track(p, _) => {
                // Rest at the setpoint: Ruckig's target is a state it passes through, so a
                // setpoint that stops while still carrying a velocity would be overshot. Being
                // recomputed every cycle, the rest target follows a moving setpoint (with lag).
                inp.control_interface = ControlInterface::Position;
                for i in 0..3 {
                    inp.target_position[i] = p[i];
                    inp.target_velocity[i] = 0.0;
                }
            }
            Target::Stop => {
                inp.control_interface = ControlInterface::Velocity;
                for i in 0..3 {
                    inp.target_velocity[i] = 0.0;
                }
            }
        }
        match self.otg.update(&self.input, &mut self.output) {
            Ok(RuckigResult::Working) | Ok(RuckigResult::Finished) => {
                let o = &self.output;
                Motion {
                    p: Vector3::new(o.new_position[0], o.new_position[1], o.new_position[2]),
                    v: Vector3::new(o.new_velocity[0], o.new_velocity[1], o.new_velocity[2]),
                    a: Vector3::new(
                        o.new_acceleration[0],
                        o.new_acceleration[1],
                        o.new_acceleration[2],
                    ),
                }
            }
            _ => {
                self.fallbacks += 1;
                let bounds = crate::limits::Bounds {
                    joints,
                    ..Default::default()
                };
                self.fallback.step_within(m, target, v_scale, &bounds, dt)
            }
        }
    }
}
