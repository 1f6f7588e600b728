//! The centralized reference (Eq. 23): one solver over the whole team's
//! controls, for tests and the `joint` strategy of small teams.
//!
//! Invariant: the same constraint as Algorithm 1 (stopping paths, either vehicle
//! braking); if everyone braking is safer than the solution found, that is
//! returned.

use super::safety::{collision_penalty, Safety};
use super::{braked_states, head, head_mut, next_states, positions, PlanError, PlannerConfig};
use crate::optimize::maximize_blocks;
use crate::vehicle::{ControlBox, Dynamics, Kinematics};
use nalgebra::Vector2;

/// The centralized reference (Eq. 23): one solver over the whole team's controls
/// maximizing `objective(next positions) - P_team / beta` with the same beta
/// schedule and round cap as Algorithm 1, block-coordinate ascent per round. Used by
/// tests and as the `joint` strategy of small teams. Returns the controls.
pub fn centralized<const V: usize>(
    team: &[Kinematics],
    dynamics: &Dynamics,
    config: &PlannerConfig,
    mut objective: impl FnMut(&[Vector2<f32>]) -> f32,
) -> Result<[Vector2<f32>; V], PlanError> {
    let n = team.len();
    if n == 0 || n > V {
        return Err(PlanError::Team);
    }
    config.validate()?;
    for k in team {
        dynamics.check(k).map_err(PlanError::State)?;
    }
    let mut boxes = [ControlBox {
        lo: Vector2::zeros(),
        hi: Vector2::zeros(),
    }; V];
    let mut controls = [Vector2::zeros(); V];
    for ((b, c), k) in boxes.iter_mut().zip(controls.iter_mut()).zip(team) {
        *b = dynamics.control_box(k);
        *c = b.clamp(Vector2::zeros());
    }
    let states = |u: &[Vector2<f32>]| next_states::<V>(dynamics, team, u);
    let braked = braked_states::<V>(dynamics, team);
    let mut beta = config.schedule.beta0();
    for _ in 0..config.round_cap {
        beta = config.schedule.next(beta);
        let before = controls;
        maximize_blocks(
            |u| {
                let s = states(u);
                let x = positions::<V>(head(&s, n));
                objective(head(&x, n))
                    - collision_penalty(
                        &config.penalty,
                        dynamics,
                        team,
                        head(&s, n),
                        head(&braked, n),
                        &[],
                    ) / beta
            },
            head(&boxes, n),
            head_mut(&mut controls, n),
            &config.optimizer,
        );
        let moved = head(&controls, n)
            .iter()
            .zip(&before)
            .map(|(c, b)| (c - b).abs().max())
            .fold(0.0f32, f32::max);
        let s = states(head(&controls, n));
        if Safety::of(
            config,
            dynamics,
            team,
            head(&s, n),
            head(&braked, n),
            &[],
            0,
        )
        .stopping
            <= config.eps
            && moved <= config.settle
        {
            break;
        }
    }
    // As in the distributed repair: if everyone braking is safer, fly that.
    let mut brake = controls;
    for ((u, b), k) in brake.iter_mut().zip(&boxes).zip(team) {
        *u = b.clamp(dynamics.braking_control(k));
    }
    let safety = |u: &[Vector2<f32>]| {
        Safety::of(
            config,
            dynamics,
            team,
            head(&states(u), n),
            head(&braked, n),
            &[],
            0,
        )
        .key(config.eps)
    };
    if safety(head(&brake, n)) < safety(head(&controls, n)) {
        controls = brake;
    }
    Ok(controls)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optimize::OptimizerConfig;
    use crate::planner::{Mode, Planner};
    use crate::testkit::{dynamics, planner_config as config, square_team, Crowd};

    #[test]
    fn centralized_reference_separates_the_crowd() {
        let team = square_team();
        let cfg = PlannerConfig {
            optimizer: OptimizerConfig {
                max_evals: 800,
                ..OptimizerConfig::default()
            },
            ..config(Mode::Pairwise)
        };
        let goal = Vector2::new(8.0, 8.0);
        let u = centralized::<4>(&team, &dynamics(), &cfg, |x| {
            -x.iter().map(|p| (p - goal).norm_squared()).sum::<f32>()
        })
        .unwrap();
        let mut q = Planner::<4>::new(0, 4, cfg, dynamics()).unwrap();
        q.begin(0, &team, 0, &mut Crowd(goal)).unwrap();
        assert!(q.violation(&u) <= 0.05, "violation {}", q.violation(&u));
    }
}
