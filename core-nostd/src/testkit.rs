//! What the core unit tests share: a paper-like field, dynamics, planner
//! configuration and team, and a toy objective.

use crate::filter::Domain;
use crate::optimize::OptimizerConfig;
use crate::penalty::{BetaSchedule, CollisionPenalty};
use crate::planner::{Mode, PlannerConfig, TeamObjective};
use crate::vehicle::{Dynamics, Kinematics};
use nalgebra::Vector2;

/// The paper's 40 m field.
pub fn field() -> Domain<2> {
    Domain::new([0.0, 0.0], [40.0, 40.0]).unwrap()
}

/// The paper's dynamics: dt = 1 s, |u| <= 1, |v| <= 4 per axis, on [`field`].
pub fn dynamics() -> Dynamics {
    Dynamics::new(1.0, 1.0, 4.0, field()).unwrap()
}

/// The paper's planner values (d_min = 2, gamma = 2, beta_0 = 1, alpha = 0.5,
/// eps = 0.05, settle = 1e-3, 10 rounds) with the thorough optimizer budget.
pub fn planner_config(mode: Mode) -> PlannerConfig {
    PlannerConfig {
        mode,
        penalty: CollisionPenalty::new(2.0, 2.0).unwrap(),
        schedule: BetaSchedule::new(1.0, 0.5).unwrap(),
        eps: 0.05,
        settle: 1e-3,
        round_cap: 10,
        timeout_ticks: 3,
        optimizer: OptimizerConfig::default(),
    }
}

/// The paper's four starts, at rest.
pub fn square_team() -> [Kinematics; 4] {
    [(5.0, 5.0), (9.0, 5.0), (5.0, 9.0), (9.0, 9.0)].map(|(x, y)| Kinematics {
        position: Vector2::new(x, y),
        velocity: Vector2::zeros(),
    })
}

/// Every vehicle wants to be at the same point: only the penalty keeps them apart.
pub struct Crowd(pub Vector2<f32>);

impl TeamObjective for Crowd {
    fn single(&mut self, at: Vector2<f32>) -> f32 {
        -(at - self.0).norm_squared()
    }
    fn pair(&mut self, a: Vector2<f32>, b: Vector2<f32>) -> f32 {
        self.single(a) + self.single(b)
    }
}
