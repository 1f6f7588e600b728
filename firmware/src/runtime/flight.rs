//! The flight of one step as the autopilot is told it: a straight segment at
//! constant velocity, streamed as position + velocity setpoints.
//!
//! Core's dynamics (`cosearch_core::vehicle`) move a vehicle per step from x to
//! x' = x + v' dt at its new velocity v', in a straight line; the planner
//! verifies separation along exactly those segments. A [`Flight`] is that
//! segment on the clock: it starts at the step's start and lasts one step
//! period, its setpoint at time t the point `t - start` of the way along it with
//! velocity v', and its end the model's next state, exactly. Before a step's
//! plan is known the vehicle flies the braking segment from its navigation fix
//! (a plan the planner always keeps safe); with the plan, the planned one.
//!
//! Invariants: the setpoint at or after the segment's end is its end state bit
//! for bit; every setpoint lies on the segment.

use crate::autopilot::Setpoint;
use cosearch_core::vehicle::{Dynamics, Kinematics};

/// One step's segment on the clock (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Flight {
    from: [f32; 2],
    to: [f32; 2],
    velocity: [f32; 2],
    start_ms: u64,
}

fn xy(v: nalgebra::Vector2<f32>) -> [f32; 2] {
    [v[0], v[1]]
}

impl Flight {
    /// The step from `from` to `to` (the model's next state), begun at `start_ms`.
    pub(super) fn planned(from: &Kinematics, to: &Kinematics, start_ms: u64) -> Self {
        Self {
            from: xy(from.position),
            to: xy(to.position),
            velocity: xy(to.velocity),
            start_ms,
        }
    }

    /// The braking step from `k`, begun at `start_ms`.
    pub(super) fn braking(k: &Kinematics, dynamics: &Dynamics, start_ms: u64) -> Self {
        let next = dynamics.step(k, dynamics.braking_control(k));
        Self::planned(k, &next, start_ms)
    }

    /// The segment's end: the model's next state.
    pub(super) fn end(&self) -> Setpoint {
        Setpoint {
            position: self.to,
            velocity: self.velocity,
        }
    }

    /// The setpoint at `now_ms` of a segment lasting `period_ms` (0: at once).
    pub(super) fn at(&self, now_ms: u64, period_ms: u64) -> Setpoint {
        let elapsed = now_ms.saturating_sub(self.start_ms);
        if elapsed >= period_ms {
            return self.end();
        }
        let f = elapsed as f32 / period_ms as f32;
        let lerp = |a: f32, b: f32| a + (b - a) * f;
        Setpoint {
            position: [
                lerp(self.from[0], self.to[0]),
                lerp(self.from[1], self.to[1]),
            ],
            velocity: self.velocity,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cosearch_core::filter::Domain;

    #[test]
    fn the_stream_runs_along_the_step_and_ends_on_the_model() {
        let field = Domain::new([0.0, 0.0], [40.0, 40.0]).unwrap();
        let d = Dynamics::new(1.0, 1.0, 4.0, field).unwrap();
        let k = Kinematics {
            position: [10.0, 10.0].into(),
            velocity: [2.0, -1.0].into(),
        };
        let next = d.step(&k, [1.0, 0.5].into());
        let f = Flight::planned(&k, &next, 1_000);
        assert_eq!(f.at(1_000, 1_000).position, [10.0, 10.0]);
        assert_eq!(f.at(1_500, 1_000).position, [11.5, 9.75]);
        for t in [2_000, 2_001, 9_999] {
            assert_eq!(f.at(t, 1_000), f.end());
        }
        assert_eq!(f.end().position, [next.position[0], next.position[1]]);
        assert_eq!(f.at(1_250, 1_000).velocity, [3.0, -0.5]);
        // Simulated time: the end at once.
        assert_eq!(f.at(1_000, 0), f.end());
        // Braking: towards rest, one u_max dt per axis.
        let b = Flight::braking(&k, &d, 0);
        assert_eq!(b.end().velocity, [1.0, 0.0]);
    }
}
