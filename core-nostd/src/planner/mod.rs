//! Algorithm 1 (paper Sec. IV.B) as a per-vehicle state machine, sans-IO.
//!
//! The vehicles take turns in a fixed order (by id) passing a **proposal**: the
//! team's current preferred controls, the round, and beta. On its turn vehicle i
//! maximizes its local objective minus the penalties over beta:
//!
//! - single mode (Eq. 26): `V_s^(i)(u_i) - P(x_i | x_-i) / beta` over its own
//!   control, the others held at the proposal;
//! - pairwise mode: `V_p^(i)(u~) - (P_team(u~) + C(u~)) / beta` over the whole team
//!   copy `u~` (Eq. 21 with Eqs. 24-27), C the consensus penalty against the copies
//!   last heard from the other vehicles;
//!
//! then broadcasts its proposal. A vehicle that acts on a proposal from a vehicle
//! at or after itself in the order starts a new round: `beta <- alpha beta`
//! (Eq. 28), but first it checks convergence: the proposal's controls are
//! epsilon-feasible (largest violation of the collision constraint, see below, <=
//! eps) and settled (no control
//! moved more than `settle` over the last round), or the round cap is reached.
//! Then it broadcasts the proposal marked `done`, and every vehicle applies its
//! entry of that agreed solution (under losses, once it is confirmed: see
//! **Losses** below). If the round cap came first and the plan still
//! violates the constraint by more than eps, that vehicle first repairs it for safety
//! alone (descent on the collision penalty held near the plan, a grid search, and
//! last everyone braking), so a cap never trades safety for information.
//!
//! **Timeouts.** The caller passes a tick with every call. A vehicle that has heard
//! nothing newer for `timeout_ticks` times its distance after the newest proposal's
//! sender in the order acts on that proposal: the first live successor of a silent
//! vehicle takes its turn, and a silent vehicle is skipped, never waited for.
//! Proposals older than the newest heard (by round, then position in the order) are
//! ignored, so a late one cannot fork the sequence. Every vehicle stops by the round
//! cap: a step never hangs.
//!
//! **The constraint.** Eq. 25 constrains the next positions only, and with bounded
//! controls that is not recursively feasible: vehicles closing at speed can reach a
//! state from which every control ends closer than d_min (missions of the paper's
//! scenario did, 1.67 m apart). The planner therefore penalizes and checks the
//! *stopping-path separation* of each pair: the closest approach, in continuous
//! time, over the step and then while both brake to rest
//! ([`Dynamics::step_separation`]), beside the paper's next-position distance. A plan feasible in that sense leaves "everyone brakes" a
//! feasible plan at the next step, and the safety repair falls back on it, so a team
//! that starts safe stays safe. [`Planner::violation`] reports Eq. 25 as written,
//! [`Planner::stopping_violation`] the constraint enforced.
//!
//! **Losses.** A radio that loses frames can leave vehicles planning from stale
//! teammate states, or finishing on different agreed plans, or on none. So every
//! proposal carries its sender's exact state (receivers adopt it, [`Planner::observe`])
//! and which teammates' states of this step its sender lacked; a plan is agreed
//! only from every teammate's state of this step (or at the round cap, then not
//! flyable), save those silent for [`LOST_AFTER`] steps, presumed failed. A vehicle
//! that agrees re-broadcasts the plan ("I hold it"), never switches plans after,
//! and flies its entry only once every teammate not presumed failed has been heard
//! holding that same plan ([`Planner::is_confirmed`]); otherwise it brakes
//! ([`Planner::flight_control`]). Every plan is checked with any of its vehicles
//! braking instead, so whoever flies and whoever brakes, the team keeps its
//! separation. A presumed-failed teammate is planned around by the disc it can
//! reach ([`Dynamics::stopping_disc`]); a vehicle whose braking path already
//! passes through the region the disc holds brakes, whatever the plan says.
//! Outside the guarantee: a live vehicle presumed failed.
//!
//! Invariants: controls in every proposal lie in their vehicle's feasible box; all
//! calls are total (bad input gets a [`PlanError`], unknown or stale proposals are
//! ignored).
//!
//! The parts: [`Proposal`] and the teammate masks (`proposal`), the protocol
//! machine [`Planner`] (`machine`), the constraint and the safety repair
//! (`safety`), the local objectives with their penalties (`objective`), and the
//! centralized reference [`centralized`] (`centralized`).

mod centralized;
mod machine;
mod objective;
mod proposal;
mod safety;

pub use centralized::centralized;
pub use machine::Planner;
pub use proposal::{Proposal, Staleness, LOST_AFTER};

use crate::optimize::OptimizerConfig;
use crate::penalty::{BetaSchedule, CollisionPenalty};
use crate::vehicle::{Dynamics, Kinematics, VehicleError};
use core::fmt;
use nalgebra::Vector2;

/// Which approximation of the team's joint information each vehicle maximizes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Mode {
    /// Single-vehicle approximation V_s (Eq. 19), own control only.
    Single,
    /// Pairwise approximation V_p (Eq. 21), whole team copy with consensus.
    Pairwise,
}

/// Why the planner rejected a call.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum PlanError {
    /// Team size 0 or above capacity, or id not in the team.
    Team,
    /// eps, settle must be finite and > 0; round cap >= 1; timeout >= 1.
    InvalidConfig,
    /// A team member's state is invalid.
    State(VehicleError),
}

impl fmt::Display for PlanError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Team => f.write_str("team size or vehicle id out of range"),
            Self::InvalidConfig => f.write_str(
                "planner configuration out of range (eps, settle > 0; round cap, timeout >= 1)",
            ),
            Self::State(e) => write!(f, "team state: {e}"),
        }
    }
}

impl core::error::Error for PlanError {}

/// Planner parameters (shared by the whole team).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannerConfig {
    /// Single or pairwise.
    pub mode: Mode,
    /// Collision penalty (d_min, gamma).
    pub penalty: CollisionPenalty,
    /// beta_0 and alpha.
    pub schedule: BetaSchedule,
    /// Feasibility tolerance eps, metres.
    pub eps: f32,
    /// Settle tolerance on controls, control units.
    pub settle: f32,
    /// Most rounds of Algorithm 1 per time step.
    pub round_cap: u8,
    /// Ticks to wait for a predecessor before skipping it.
    pub timeout_ticks: u64,
    /// Local optimizer budget.
    pub optimizer: OptimizerConfig,
}

impl PlannerConfig {
    /// Zeros, held only by an agent not yet built (`Agent::empty`), which refuses
    /// every call that would read it.
    pub(crate) const fn unset() -> Self {
        Self {
            mode: Mode::Single,
            penalty: CollisionPenalty::unset(),
            schedule: BetaSchedule::unset(),
            eps: 0.0,
            settle: 0.0,
            round_cap: 0,
            timeout_ticks: 0,
            optimizer: OptimizerConfig {
                coarse: 0,
                min_step: 0.0,
                max_evals: 0,
                sweeps: 0,
            },
        }
    }

    fn validate(&self) -> Result<(), PlanError> {
        let pos = |x: f32| x.is_finite() && x > 0.0;
        if pos(self.eps) && pos(self.settle) && self.round_cap >= 1 && self.timeout_ticks >= 1 {
            Ok(())
        } else {
            Err(PlanError::InvalidConfig)
        }
    }
}

/// The information a vehicle's planner maximizes, evaluated on its own particle set.
pub trait TeamObjective {
    /// `I(z; theta)` for a measurement taken at `at`.
    fn single(&mut self, at: Vector2<f32>) -> f32;
    /// `I(z_a, z_b; theta)` for measurements at `a` and `b`.
    fn pair(&mut self, a: Vector2<f32>, b: Vector2<f32>) -> f32;
}

/// The first `n` entries of `s` (all of them if it is shorter): a team's entries
/// for `n` its size, which every caller keeps within `s`. Unlike `&s[..n]` it has
/// no panic path, also where the optimizer cannot see `n <= s.len()` (a captured
/// `n` in a closure), which the panic-never check needs.
#[inline]
fn head<T>(s: &[T], n: usize) -> &[T] {
    &s[..n.min(s.len())]
}

/// [`head`], mutable.
#[inline]
fn head_mut<T>(s: &mut [T], n: usize) -> &mut [T] {
    let n = n.min(s.len());
    &mut s[..n]
}

/// Whether the teammates a plan does not presume failed may fly it: more than
/// half of a team of `n`, or exactly half with vehicle 0 among them. At most one
/// side of a split team has a quorum, so the others never fly around the states
/// they last heard; they brake, which is what [`Planner::presume_failed`] plans
/// around.
pub(super) fn has_quorum(n: usize, lost: u32) -> bool {
    let live = n.saturating_sub(lost.count_ones() as usize);
    2 * live > n || (2 * live == n && lost & 1 == 0)
}

/// The next state of each vehicle of `team` under its entry of `controls`.
fn next_states<const V: usize>(
    dynamics: &Dynamics,
    team: &[Kinematics],
    controls: &[Vector2<f32>],
) -> [Kinematics; V] {
    let mut s = [Kinematics::default(); V];
    for (i, (k, u)) in team.iter().zip(controls).enumerate().take(V) {
        s[i] = dynamics.step(k, *u);
    }
    s
}

/// The next state of each vehicle of `team` under its braking control: what a
/// vehicle flies when it holds no flyable plan ([`Planner::flight_control`]).
fn braked_states<const V: usize>(dynamics: &Dynamics, team: &[Kinematics]) -> [Kinematics; V] {
    let mut s = [Kinematics::default(); V];
    for (s, k) in s.iter_mut().zip(team) {
        *s = dynamics.step(k, dynamics.braking_control(k));
    }
    s
}

/// The positions of `states`, where the next measurements are taken.
fn positions<const V: usize>(states: &[Kinematics]) -> [Vector2<f32>; V] {
    let mut x = [Vector2::zeros(); V];
    for (x, s) in x.iter_mut().zip(states) {
        *x = s.position;
    }
    x
}

#[cfg(test)]
mod tests {
    use super::has_quorum;

    #[test]
    fn only_one_side_of_a_split_team_has_a_quorum() {
        // (team size, lost mask, quorum)
        for (n, lost, want) in [
            (1, 0b0, true),
            (2, 0b00, true),
            (2, 0b10, true),
            (2, 0b01, false),
            (3, 0b100, true),
            (3, 0b110, false),
            (3, 0b001, true),
            (4, 0b0001, true),
            (4, 0b1100, true),
            (4, 0b0011, false),
            (4, 0b1110, false),
            (4, 0b0110, true),
            (4, 0b1001, false),
        ] {
            assert_eq!(has_quorum(n, lost), want, "n {n} lost {lost:#b}");
        }
        // Every split of a team of up to 6 into two sides: exactly one side.
        for n in 1..=6usize {
            let all = (1u32 << n) - 1;
            for side in 0..=all {
                let (a, b) = (has_quorum(n, all & !side), has_quorum(n, side));
                assert!(!(a && b), "n {n} side {side:#b}");
                assert!(a || b, "n {n} side {side:#b}: neither");
            }
        }
    }
}
