//! 10 000 adversarial setpoint streams (jumps, teleports, NaN, inf, out-of-workspace values,
//! bursts, silence): the commanded stream never breaks a Cartesian limit, nothing non-finite
//! reaches the backend, and the simulated Panda (low-pass on, as on a real robot) never
//! raises an error.

use nalgebra::Vector3;
use proptest::prelude::*;
use robot_bridge::{Backend, Bridge, BridgeConfig, FilterKind, Limits, ObstacleIn, SetpointIn};
use sim_robot::{PandaConfig, SimBackend};

#[derive(Debug, Clone)]
enum Event {
    /// Smooth drift at a velocity for some cycles.
    Drift(Vector3<f64>, u16),
    /// A jump of the setpoint by an offset.
    Jump(Vector3<f64>),
    /// A teleport to an absolute point (possibly outside the workspace).
    Teleport(Vector3<f64>),
    /// A non-finite setpoint.
    Garbage(u8),
    /// Several different setpoints in consecutive cycles.
    Burst(Vec<Vector3<f64>>),
    /// No setpoint for some cycles (the watchdog must stop the robot).
    Silence(u16),
    /// The obstacle stream goes silent for some cycles.
    ObstacleSilence(u16),
}

fn vec3(r: f64) -> impl Strategy<Value = Vector3<f64>> {
    (-r..r, -r..r, -r..r).prop_map(|(x, y, z)| Vector3::new(x, y, z))
}

fn event() -> impl Strategy<Value = Event> {
    prop_oneof![
        (vec3(0.6), 5u16..60).prop_map(|(v, n)| Event::Drift(v, n)),
        vec3(0.5).prop_map(Event::Jump),
        vec3(1.5).prop_map(|v| Event::Teleport(v + Vector3::new(0.5, 0.0, 0.4))),
        (0u8..4).prop_map(Event::Garbage),
        prop::collection::vec(vec3(0.3), 2..8).prop_map(Event::Burst),
        (10u16..120).prop_map(Event::Silence),
        (10u16..700).prop_map(Event::ObstacleSilence),
    ]
}

/// The filter and the watchdog on their own: the shield off (its brake is the same filter
/// within the same limits; the suite's runs with it on break no limit, `docs/results.md`), so
/// that the 10⁴ streams stay within the test's time.
fn reachable() -> BridgeConfig {
    with_filter(FilterKind::SecondOrder)
}

fn with_filter(filter: FilterKind) -> BridgeConfig {
    BridgeConfig {
        filter,
        shield: robot_bridge::ShieldConfig {
            enabled: false,
            ..Default::default()
        },
        ..BridgeConfig::default()
    }
}

struct Harness {
    robot: SimBackend,
    bridge: Bridge,
    t: f64,
    obstacle_quiet: u16,
    last: robot_bridge::Motion,
    q: [f64; 7],
}

const DT: f64 = 1e-3;

impl Harness {
    fn new(cfg: BridgeConfig) -> Self {
        let mut robot = SimBackend::new(PandaConfig::default());
        let start = robot.read().unwrap();
        let bridge = Bridge::new(cfg, &start.pose).unwrap();
        let last = bridge.last().motion;
        Self {
            robot,
            bridge,
            t: 0.0,
            obstacle_quiet: 0,
            last,
            q: start.q,
        }
    }

    /// One cycle with an optional setpoint (position, velocity) stamped now.
    fn cycle(&mut self, sp: Option<(Vector3<f64>, Vector3<f64>)>) -> Result<(), TestCaseError> {
        self.t += DT;
        let t = self.t;
        let setpoint = sp.map(|(position, velocity)| SetpointIn {
            stamp: t,
            position,
            velocity,
        });
        let obs = if self.obstacle_quiet > 0 {
            self.obstacle_quiet -= 1;
            None
        } else {
            Some(ObstacleIn {
                stamp: t,
                hand: None,
                body: body::Body::EMPTY,
                age_s: 0.0,
            })
        };
        let out = *self
            .bridge
            .cycle(t, setpoint.as_ref(), obs.as_ref(), Some(&self.q), DT);
        prop_assert!(out.o_t_ee.iter().all(|v| v.is_finite()));
        let (m, lim) = (out.motion, Limits::PANDA);
        prop_assert!(m.v.norm() <= lim.v_max);
        prop_assert!(m.a.norm() <= lim.a_max);
        prop_assert!((m.a - self.last.a).norm() / DT <= lim.j_max);
        // Backward differences of the commanded position, as the robot computes them.
        let v_fd = (m.p - self.last.p) / DT;
        prop_assert!(v_fd.norm() <= lim.v_max);
        self.last = m;
        self.q = self
            .robot
            .write(&out.o_t_ee)
            .map_err(|e| TestCaseError::fail(format!("robot: {e}")))?
            .q;
        Ok(())
    }
}

fn check_stream(filter: FilterKind, events: Vec<Event>) -> Result<(), TestCaseError> {
    let mut h = Harness::new(with_filter(filter));
    let mut sp = h.bridge.last().motion.p;
    let zero = Vector3::zeros();
    for e in events {
        match e {
            Event::Drift(v, n) => {
                for _ in 0..n {
                    sp += v * DT;
                    h.cycle(Some((sp, v)))?;
                }
            }
            Event::Jump(d) => {
                sp += d;
                h.cycle(Some((sp, zero)))?;
            }
            Event::Teleport(p) => {
                sp = p;
                h.cycle(Some((sp, zero)))?;
            }
            Event::Garbage(k) => {
                let bad = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, f64::MAX][k as usize];
                h.cycle(Some((Vector3::new(bad, sp.y, sp.z), Vector3::repeat(bad))))?;
            }
            Event::Burst(ps) => {
                for d in ps {
                    h.cycle(Some((sp + d, d * 10.0)))?;
                }
            }
            Event::Silence(n) => {
                for _ in 0..n {
                    h.cycle(None)?;
                }
            }
            Event::ObstacleSilence(n) => {
                h.obstacle_quiet = n;
                h.cycle(Some((sp, zero)))?;
            }
        }
        // Keep the next setpoints near the cell; the bridge clamps anything else.
        sp = sp.zip_map(&Vector3::new(0.5, 0.0, 0.4), |v, c| {
            if v.is_finite() {
                v.clamp(c - 1.0, c + 1.0)
            } else {
                c
            }
        });
    }
    // Finally settle; the command must come to rest inside the workspace (Ruckig, with its
    // per-axis limits at 1/sqrt(3) of the norms, takes longer).
    let settle = if filter == FilterKind::Ruckig {
        3500
    } else {
        2000
    };
    for _ in 0..settle {
        h.cycle(Some((sp, zero)))?;
    }
    prop_assert_eq!(h.bridge.counters().non_finite_commands, 0);
    let p = h.bridge.last().motion.p;
    let cfg = reachable();
    prop_assert!(
        (0..3).all(|i| p[i] >= cfg.workspace.min[i] - 0.02 && p[i] <= cfg.workspace.max[i] + 0.02),
        "{:?}",
        p
    );
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 10_000, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn no_stream_breaks_a_limit(events in prop::collection::vec(event(), 3..8)) {
        check_stream(FilterKind::SecondOrder, events)?;
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1_000, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn no_stream_breaks_a_limit_with_ruckig(events in prop::collection::vec(event(), 3..8)) {
        check_stream(FilterKind::Ruckig, events)?;
    }
}
