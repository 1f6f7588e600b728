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
//! separation. Outside the guarantee: a live vehicle presumed failed.
//!
//! Invariants: controls in every proposal lie in their vehicle's feasible box; all
//! calls are total (bad input gets a [`PlanError`], unknown or stale proposals are
//! ignored).

use crate::optimize::{maximize_2d, maximize_blocks, OptimizerConfig};
use crate::penalty::{BetaSchedule, CollisionPenalty};
use crate::vehicle::{ControlBox, Dynamics, Kinematics, VehicleError};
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

/// A proposal passed along the order (one per turn).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Proposal<const V: usize> {
    /// Sender's id.
    pub from: u8,
    /// Time step this proposal plans for.
    pub step: u32,
    /// Round of Algorithm 1 (0 is the initial solution).
    pub round: u8,
    /// Current beta.
    pub beta: f32,
    /// Whether this is the agreed final solution.
    pub done: bool,
    /// Team size n (entries `0..n` of the arrays are meaningful).
    pub n: u8,
    /// The team controls (single mode: each vehicle's latest; pairwise: the sender's copy).
    pub controls: [Vector2<f32>; V],
    /// The controls at the start of this round, for the settle test.
    pub reference: [Vector2<f32>; V],
    /// The sender's own state this step (exact: peers adopt it).
    pub state: Kinematics,
    /// Vehicles whose state this step the proposal's author did not hold when it
    /// planned (bit i: vehicle i), apart from those in `lost` (a re-broadcast
    /// agreed plan keeps the masks of the vehicle that agreed it).
    pub stale: u32,
    /// Vehicles the author presumed failed: not heard for [`LOST_AFTER`] steps.
    pub lost: u32,
}

impl<const V: usize> Proposal<V> {
    /// Whether vehicle `id` may fly its entry: an agreed plan made from every
    /// teammate's state of this step (presumed-failed ones aside), `id`'s included.
    pub fn flyable_by(&self, id: usize) -> bool {
        self.done && self.stale == 0 && self.lost & bit(id) == 0
    }

    /// Whether `other` is the same agreed plan for a team of `n` (whoever sent it).
    fn same_plan(&self, other: &Self, n: usize) -> bool {
        self.round == other.round
            && self.stale == other.stale
            && self.lost == other.lost
            && self.controls[..n] == other.controls[..n]
    }

    /// Ordering key: the agreed (done) solution is newest; then later rounds, then
    /// later positions in the order.
    fn key(&self) -> (bool, u8, u8) {
        (self.done, self.round, self.from)
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    Idle,
    Waiting {
        since: u64,
    },
    /// Agreed; the plan is broadcast again every timeout from `since`.
    Done {
        since: u64,
    },
}

/// Steps without a state from a teammate after which an agent presumes it failed
/// ([`Staleness::lost`]): it stays in the plan at its last known state, but no
/// longer keeps the team from agreeing (a silent vehicle cannot stall everyone's
/// plan for ever).
pub const LOST_AFTER: u32 = 2;

/// Which teammates' states a plan starts from are not this step's: `stale` (still
/// expected) and `lost` (presumed failed, [`LOST_AFTER`]); bit i is vehicle i.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Staleness {
    /// States older than this step, of vehicles still expected.
    pub stale: u32,
    /// States of vehicles presumed failed.
    pub lost: u32,
}

/// The bits of a team of `n` (all 32 from n = 32 on).
fn team_mask(n: usize) -> u32 {
    1u32.checked_shl(n as u32).map_or(u32::MAX, |b| b - 1)
}

/// Bit of vehicle `i` in a [`Staleness`] mask (0 outside the mask's 32 vehicles).
fn bit(i: usize) -> u32 {
    1u32.checked_shl(i as u32).unwrap_or(0)
}

/// Weight of the pull towards the agreed controls in the safety repair: small
/// against the penalty of a violation of eps (eps^2 = 2.5e-3 at eps = 0.05).
const REPAIR_PULL: f32 = 1e-4;
/// Grid points per axis of the repair's feasibility search.
const REPAIR_GRID: usize = 5;
/// Most candidates the repair's feasibility search tries (a few milliseconds on a
/// host, spent only when the round cap comes with the plan unsafe). 20 000 left 3
/// of 2000 crowded 4-vehicle cases unrepaired that a 5 x 5 grid can separate.
const REPAIR_NODES: usize = 100_000;

/// One vehicle's side of Algorithm 1, for teams of up to V vehicles.
#[derive(Debug, Clone)]
pub struct Planner<const V: usize> {
    id: usize,
    n: usize,
    config: PlannerConfig,
    dynamics: Dynamics,
    step: u32,
    team: [Kinematics; V],
    /// Each vehicle's next state if it brakes instead of flying the plan.
    braked: [Kinematics; V],
    boxes: [ControlBox; V],
    latest: Option<Proposal<V>>,
    copies: [Option<[Vector2<f32>; V]>; V],
    phase: Phase,
    rounds_acted: u8,
    staleness: Staleness,
    /// Vehicles heard holding the agreed plan (the own bit once done).
    confirmed: u32,
}

impl<const V: usize> Planner<V> {
    const CAPACITY_OK: () = assert!(V >= 1 && V <= 32);

    /// Planner of vehicle `id` in a team of `n`.
    pub fn new(
        id: usize,
        n: usize,
        config: PlannerConfig,
        dynamics: Dynamics,
    ) -> Result<Self, PlanError> {
        let () = Self::CAPACITY_OK;
        if n == 0 || n > V || id >= n {
            return Err(PlanError::Team);
        }
        config.validate()?;
        let zero_box = ControlBox {
            lo: Vector2::zeros(),
            hi: Vector2::zeros(),
        };
        Ok(Self {
            id,
            n,
            config,
            dynamics,
            step: 0,
            team: [Kinematics::default(); V],
            braked: [Kinematics::default(); V],
            boxes: [zero_box; V],
            latest: None,
            copies: [None; V],
            phase: Phase::Idle,
            rounds_acted: 0,
            staleness: Staleness::default(),
            confirmed: 0,
        })
    }

    /// Team size as an index bound: `n`, which [`Self::new`] keeps in `1..=V`
    /// (the clamp only lets the optimizer see it, for the panic-never check).
    fn n(&self) -> usize {
        self.n.clamp(1, V)
    }

    /// Own id as an index bound: `id`, which [`Self::new`] keeps below `n <= V`.
    fn id(&self) -> usize {
        self.id.min(V - 1)
    }

    /// The configuration.
    pub fn config(&self) -> &PlannerConfig {
        &self.config
    }

    /// Starts planning time step `step` for the team in state `team` (all n
    /// vehicles, by id), every state of this step. Vehicle 0 acts at once and
    /// returns its proposal; the others wait. The state is unchanged on `Err`.
    pub fn begin(
        &mut self,
        step: u32,
        team: &[Kinematics],
        tick: u64,
        objective: &mut impl TeamObjective,
    ) -> Result<Option<Proposal<V>>, PlanError> {
        self.begin_from(step, team, Staleness::default(), tick, objective)
    }

    /// [`Self::begin`] from states of which `staleness` are older than this step:
    /// the team keeps planning until proposals carrying those states arrive (or the
    /// round cap), and a plan made without them is not flyable
    /// ([`Proposal::flyable_by`]). The own bit is ignored.
    pub fn begin_from(
        &mut self,
        step: u32,
        team: &[Kinematics],
        staleness: Staleness,
        tick: u64,
        objective: &mut impl TeamObjective,
    ) -> Result<Option<Proposal<V>>, PlanError> {
        if team.len() != self.n() {
            return Err(PlanError::Team);
        }
        for k in team {
            self.dynamics.check(k).map_err(PlanError::State)?;
        }
        // Only teammates' bits: the own one, and any beyond the team, never clear.
        let mates = team_mask(self.n()) & !bit(self.id());
        let lost = staleness.lost & mates;
        self.staleness = Staleness {
            stale: staleness.stale & mates & !lost,
            lost,
        };
        self.step = step;
        let n = self.n();
        self.team[..n].copy_from_slice(team);
        self.braked = braked_states(&self.dynamics, team);
        for (b, k) in self.boxes.iter_mut().zip(team) {
            *b = self.dynamics.control_box(k);
        }
        // Everyone builds the same initial solution (round 0: hover, clamped into the
        // boxes), as if vehicle n-1 had sent it.
        let mut controls = [Vector2::zeros(); V];
        for (c, b) in controls.iter_mut().zip(head(&self.boxes, n)) {
            *c = b.clamp(Vector2::zeros());
        }
        let initial = Proposal {
            from: (n - 1) as u8,
            step,
            round: 0,
            beta: self.config.schedule.beta0(),
            done: false,
            n: self.n() as u8,
            controls,
            reference: controls,
            // `team` holds n >= 1 states (checked above).
            state: team.last().copied().unwrap_or_default(),
            stale: 0,
            lost: 0,
        };
        self.latest = Some(initial);
        self.copies = [None; V];
        self.rounds_acted = 0;
        self.confirmed = 0;
        self.phase = Phase::Waiting { since: tick };
        Ok(if self.id() == 0 {
            Some(self.act(initial, tick, objective))
        } else {
            None
        })
    }

    /// Takes a proposal heard on the radio; returns this vehicle's proposal when it
    /// is its turn. Proposals for another step, from outside the team, malformed
    /// (non-finite, controls beyond u_max, an invalid sender state) or older than
    /// the newest known are ignored, except that a well-formed one still delivers
    /// its sender's state ([`Self::observe`]).
    pub fn on_proposal(
        &mut self,
        p: &Proposal<V>,
        tick: u64,
        objective: &mut impl TeamObjective,
    ) -> Option<Proposal<V>> {
        if self.phase == Phase::Idle || !self.well_formed(p) {
            return None;
        }
        let from = usize::from(p.from);
        self.observe(from, p.step, &p.state);
        if self.is_done() {
            // Never switch plans once done (others may count us as holding ours);
            // a teammate heard holding the same plan confirms it.
            if self
                .latest
                .is_some_and(|l| p.done && l.same_plan(p, self.n()))
            {
                self.confirmed |= bit(from);
            }
            return None;
        }
        if self.latest.is_some_and(|l| p.key() <= l.key()) {
            return None;
        }
        self.latest = Some(*p);
        // `well_formed` checked from < n <= V.
        if let Some(copy) = self.copies.get_mut(from) {
            *copy = Some(p.controls);
        }
        if p.done {
            self.phase = Phase::Done { since: tick };
            self.confirmed = bit(self.id()) | bit(from);
            return Some(self.rebroadcast(p));
        }
        self.phase = Phase::Waiting { since: tick };
        if usize::from(p.from) == (self.id() + self.n() - 1) % self.n() {
            Some(self.act(*p, tick, objective))
        } else {
            None
        }
    }

    /// The agreed plan `p` as this vehicle broadcasts it: "I hold it too".
    fn rebroadcast(&self, p: &Proposal<V>) -> Proposal<V> {
        Proposal {
            from: self.id() as u8,
            state: self.team[self.id()],
            ..*p
        }
    }

    /// Whether every teammate the agreed plan does not presume failed has been
    /// heard holding it: only then can no teammate fly another plan, so only then
    /// is it flown ([`Self::flight_control`]). False before the plan is agreed.
    pub fn is_confirmed(&self) -> bool {
        let all = team_mask(self.n());
        match self.latest {
            Some(p) if self.is_done() => (self.confirmed | p.lost) & all == all,
            _ => false,
        }
    }

    /// Whether the agreed plan may be flown here: flyable by this vehicle
    /// ([`Proposal::flyable_by`]), and presuming failed no teammate this vehicle
    /// still hears from (one vehicle's view alone must not drop a live teammate).
    fn may_fly(&self, p: &Proposal<V>) -> bool {
        p.flyable_by(self.id()) && p.lost & !self.staleness.lost == 0
    }

    /// Whether nothing is left to wait for this step: the agreed plan is
    /// confirmed ([`Self::is_confirmed`]), or it is one this vehicle may not fly
    /// anyway (it brakes, [`Self::flight_control`]).
    pub fn is_settled(&self) -> bool {
        match self.latest {
            Some(p) if self.is_done() => self.is_confirmed() || !self.may_fly(&p),
            _ => false,
        }
    }

    /// Takes teammate `id`'s state at `step` (from its measurement or proposal):
    /// if that is the step being planned, the plan uses it from now on. Ignored for
    /// the own id, ids outside the team, invalid states, and before [`Self::begin`].
    pub fn observe(&mut self, id: usize, step: u32, state: &Kinematics) {
        if self.phase == Phase::Idle || step != self.step || id >= self.n() || id == self.id() {
            return;
        }
        if self.dynamics.check(state).is_err() {
            return;
        }
        self.team[id] = *state;
        self.braked[id] = self
            .dynamics
            .step(state, self.dynamics.braking_control(state));
        self.boxes[id] = self.dynamics.control_box(state);
        self.staleness.stale &= !bit(id);
        self.staleness.lost &= !bit(id);
    }

    /// The teammates whose states this step the plan still lacks.
    pub fn staleness(&self) -> Staleness {
        self.staleness
    }

    /// Advances time: after `timeout_ticks` without hearing a proposal, acts on the
    /// newest known one (skipping the silent predecessor). Once done, returns the
    /// agreed plan again every `timeout_ticks`, so that teammates that missed it can
    /// still adopt it, and confirm it ([`Self::is_confirmed`]), before the deadline.
    pub fn poll(&mut self, tick: u64, objective: &mut impl TeamObjective) -> Option<Proposal<V>> {
        match (self.phase, self.latest) {
            (Phase::Waiting { since }, Some(latest))
                if tick.saturating_sub(since) >= self.timeout_for(&latest) =>
            {
                Some(self.act(latest, tick, objective))
            }
            (Phase::Done { since }, Some(latest))
                if tick.saturating_sub(since) >= self.config.timeout_ticks =>
            {
                self.phase = Phase::Done { since: tick };
                Some(self.rebroadcast(&latest))
            }
            _ => None,
        }
    }

    /// Ticks to wait after `latest` before acting on it: `timeout` times this
    /// vehicle's distance after the sender in the order, so the first live
    /// successor of a silent vehicle acts first, the next one only if that one is
    /// silent too, and the sender itself last.
    fn timeout_for(&self, latest: &Proposal<V>) -> u64 {
        let from = usize::from(latest.from);
        let d = (self.id() + self.n() - from - 1) % self.n() + 1;
        self.config.timeout_ticks.saturating_mul(d as u64)
    }

    /// Whether the step's plan is agreed (or given up on by the round cap).
    pub fn is_done(&self) -> bool {
        matches!(self.phase, Phase::Done { .. })
    }

    /// This vehicle's control from the newest known proposal: the agreed one once
    /// done, else the best known so far (not necessarily safe to fly: see
    /// [`Self::flight_control`]).
    pub fn control(&self) -> Option<Vector2<f32>> {
        self.latest
            .map(|p| self.boxes[self.id()].clamp(p.controls[self.id()]))
    }

    /// The control to fly this step: the own entry of a confirmed agreed plan
    /// ([`Self::is_confirmed`]) that is flyable ([`Proposal::flyable_by`]) and
    /// presumes failed no teammate this vehicle still hears from, else the braking
    /// control. Every plan is
    /// checked against any of its vehicles braking instead, so a team in which
    /// each vehicle flies the agreed plan or brakes keeps its separation, whatever
    /// the radio lost. `None` before [`Self::begin`].
    pub fn flight_control(&self) -> Option<Vector2<f32>> {
        if self.phase == Phase::Idle {
            return None;
        }
        let bx = &self.boxes[self.id()];
        Some(match self.latest {
            Some(p) if self.is_confirmed() && self.may_fly(&p) => bx.clamp(p.controls[self.id()]),
            _ => bx.clamp(self.dynamics.braking_control(&self.team[self.id()])),
        })
    }

    /// The newest proposal known.
    pub fn latest(&self) -> Option<&Proposal<V>> {
        self.latest.as_ref()
    }

    /// Rounds this vehicle took part in during the current step.
    pub fn rounds(&self) -> u8 {
        self.rounds_acted
    }

    /// Structure only: entries are checked against this vehicle's boxes when it
    /// acts (a sender may hold newer states, so boxes, than this vehicle).
    fn well_formed(&self, p: &Proposal<V>) -> bool {
        let n = usize::from(p.n);
        let u_max = self.dynamics.u_max();
        let ok = |u: &Vector2<f32>| u.iter().all(|c| c.is_finite() && c.abs() <= u_max);
        p.step == self.step
            && n == self.n()
            && usize::from(p.from) < self.n()
            && p.beta.is_finite()
            && p.beta > 0.0
            && self.dynamics.check(&p.state).is_ok()
            && p.controls
                .iter()
                .zip(&p.reference)
                .take(n)
                .all(|(c, r)| ok(c) && ok(r))
    }

    fn next_states(&self, controls: &[Vector2<f32>]) -> [Kinematics; V] {
        next_states(&self.dynamics, head(&self.team, self.n()), controls)
    }

    /// Largest violation of Eq. 25 by a team solution, metres: d_min minus the
    /// smallest distance of any pair of next positions, or 0.
    pub fn violation(&self, controls: &[Vector2<f32>]) -> f32 {
        self.safety(controls).next
    }

    /// Largest violation of the constraint the planner enforces, metres: d_min
    /// minus the smallest stopping-path separation of any pair over the step and
    /// its stopping paths ([`Dynamics::step_separation`]), with both flying the
    /// plan or either braking instead, or 0. At least [`Self::violation`].
    pub fn stopping_violation(&self, controls: &[Vector2<f32>]) -> f32 {
        self.safety(controls).stopping
    }

    fn safety(&self, controls: &[Vector2<f32>]) -> Safety {
        let next = self.next_states(controls);
        Safety::of(
            &self.config,
            &self.dynamics,
            head(&self.team, self.n()),
            head(&next, self.n()),
            head(&self.braked, self.n()),
        )
    }

    fn converged(&self, p: &Proposal<V>) -> bool {
        let n = self.n();
        let moved = head(&p.controls, n)
            .iter()
            .zip(&p.reference)
            .map(|(c, r)| (c - r).abs().max())
            .fold(0.0f32, f32::max);
        self.stopping_violation(&p.controls[..n]) <= self.config.eps && moved <= self.config.settle
    }

    fn act(
        &mut self,
        mut token: Proposal<V>,
        tick: u64,
        objective: &mut impl TeamObjective,
    ) -> Proposal<V> {
        for (c, b) in token.controls.iter_mut().zip(head(&self.boxes, self.n())) {
            *c = b.clamp(*c);
        }
        let wrapped = usize::from(token.from) >= self.id();
        let (round, beta, reference) = if wrapped {
            let agreed = self.staleness.stale == 0 && self.converged(&token);
            if token.round >= 1 && (token.round >= self.config.round_cap || agreed) {
                let mut controls = token.controls;
                if self.stopping_violation(head(&controls, self.n())) > self.config.eps {
                    // The cap came before feasibility: repair the plan for safety alone.
                    self.repair(&mut controls);
                }
                let done = Proposal {
                    from: self.id() as u8,
                    done: true,
                    controls,
                    state: self.team[self.id()],
                    stale: self.staleness.stale,
                    lost: self.staleness.lost,
                    ..token
                };
                self.latest = Some(done);
                self.phase = Phase::Done { since: tick };
                self.confirmed = bit(self.id());
                return done;
            }
            (
                token.round + 1,
                self.config.schedule.next(token.beta),
                token.controls,
            )
        } else {
            (token.round, token.beta, token.reference)
        };
        let mut controls = token.controls;
        match self.config.mode {
            Mode::Single => self.optimize_single(&mut controls, beta, objective),
            Mode::Pairwise => self.optimize_pairwise(&mut controls, beta, objective),
        }
        let out = Proposal {
            from: self.id() as u8,
            step: self.step,
            round,
            beta,
            done: false,
            n: self.n() as u8,
            controls,
            reference,
            state: self.team[self.id()],
            stale: self.staleness.stale,
            lost: self.staleness.lost,
        };
        self.rounds_acted = self.rounds_acted.saturating_add(1);
        self.latest = Some(out);
        self.copies[self.id()] = Some(controls);
        self.phase = Phase::Waiting { since: tick };
        out
    }

    /// Safety repair when the round cap is reached with the plan still violating
    /// the stopping-path constraint by more than eps: block-coordinate descent on the
    /// team collision penalty alone, plus a small pull towards the agreed controls
    /// so vehicles in no conflict keep their plan; if that still violates, a bounded
    /// grid search for a plan whose stopping paths are feasible, then for one whose
    /// next positions are; last, everyone braking. The safest of these is kept
    /// ([`Safety::key`]). Deterministic, so every vehicle that acts on the same
    /// proposal repairs it the same way.
    fn repair(&self, controls: &mut [Vector2<f32>; V]) {
        let n = self.n();
        let agreed = *controls;
        let penalty = &self.config.penalty;
        let eps = self.config.eps;
        let keep = |c: &[Vector2<f32>; V], best: &mut [Vector2<f32>; V]| {
            if self.safety(head(c, n)).key(eps) < self.safety(head(&best[..], n)).key(eps) {
                *best = *c;
            }
        };
        let mut trial = agreed;
        let budget = OptimizerConfig {
            max_evals: self.config.optimizer.max_evals.max(64).saturating_mul(n),
            sweeps: self.config.optimizer.sweeps.max(2),
            ..self.config.optimizer
        };
        maximize_blocks(
            |u| {
                let s = self.next_states(u);
                let pull: f32 = u
                    .iter()
                    .zip(&agreed)
                    .map(|(a, b)| (a - b).norm_squared())
                    .sum();
                -collision_penalty(
                    penalty,
                    &self.dynamics,
                    head(&self.team, n),
                    head(&s, n),
                    head(&self.braked, n),
                ) - REPAIR_PULL * pull
            },
            head(&self.boxes, n),
            head_mut(&mut trial, n),
            &budget,
        );
        keep(&trial, controls);
        // Descent can jam when two vehicles must move at once: search the grid of
        // each box, nearest to the plan first, for a feasible plan.
        for stopping in [true, false] {
            if self.safety(head(&controls[..], n)).key(eps) <= Safety::FEASIBLE {
                break;
            }
            let mut chosen = *controls;
            let mut s = [Kinematics::default(); V];
            let mut nodes = 0usize;
            if self.feasible_search(0, &agreed, stopping, &mut chosen, &mut s, &mut nodes) {
                keep(&chosen, controls);
            }
        }
        // Everyone braking continues the stopping paths the previous step's plan kept
        // apart, so it is feasible whenever that plan was.
        let mut brake = *controls;
        for ((u, b), k) in brake.iter_mut().zip(head(&self.boxes, n)).zip(&self.team) {
            *u = b.clamp(self.dynamics.braking_control(k));
        }
        keep(&brake, controls);
    }

    /// Depth-first search for controls, vehicle by vehicle, keeping every pair's
    /// stopping paths (if `stopping`, else next positions) at least d_min apart;
    /// candidates per vehicle are its agreed control, its braking control, then the
    /// points of a `REPAIR_GRID`-square grid over its box, nearest to the agreed
    /// control first. At most `REPAIR_NODES` candidates are tried in all, so the
    /// search always ends.
    fn feasible_search(
        &self,
        i: usize,
        agreed: &[Vector2<f32>; V],
        stopping: bool,
        chosen: &mut [Vector2<f32>; V],
        s: &mut [Kinematics; V],
        nodes: &mut usize,
    ) -> bool {
        // `>=`, not `==`: the same for the calls made (0, 1, ..., n), and it keeps
        // `i` visibly inside the arrays.
        if i >= self.n() {
            return true;
        }
        let bx = &self.boxes[i];
        let mut cands = [Vector2::zeros(); REPAIR_GRID * REPAIR_GRID + 2];
        cands[0] = agreed[i];
        cands[1] = bx.clamp(self.dynamics.braking_control(&self.team[i]));
        for a in 0..REPAIR_GRID {
            for b in 0..REPAIR_GRID {
                let t = |k: usize| k as f32 / (REPAIR_GRID - 1) as f32;
                // Clamped: lo + (hi - lo) can round one step past hi.
                cands[2 + a * REPAIR_GRID + b] = bx.clamp(Vector2::new(
                    bx.lo[0] + (bx.hi[0] - bx.lo[0]) * t(a),
                    bx.lo[1] + (bx.hi[1] - bx.lo[1]) * t(b),
                ));
            }
        }
        let target = agreed[i];
        cands[2..].sort_unstable_by(|p, q| {
            let (dp, dq) = ((p - target).norm_squared(), (q - target).norm_squared());
            dp.total_cmp(&dq)
        });
        let d_min = self.config.penalty.d_min();
        for c in cands {
            *nodes += 1;
            if *nodes > REPAIR_NODES {
                return false;
            }
            let (from_i, brake_i) = (&self.team[i], &self.braked[i]);
            let si = self.dynamics.step(from_i, c);
            let apart = |(j, sj): (usize, &Kinematics)| {
                let d = if stopping {
                    let me = Move {
                        from: from_i,
                        to: &si,
                        brake: brake_i,
                    };
                    // j < i < n: always there.
                    let (Some(from_j), Some(brake_j)) = (self.team.get(j), self.braked.get(j))
                    else {
                        return false;
                    };
                    let them = Move {
                        from: from_j,
                        to: sj,
                        brake: brake_j,
                    };
                    stopping_separation(&self.dynamics, me, them)
                } else {
                    (si.position - sj.position).norm()
                };
                d >= d_min
            };
            if s[..i].iter().enumerate().all(apart) {
                chosen[i] = c;
                s[i] = si;
                if self.feasible_search(i + 1, agreed, stopping, chosen, s, nodes) {
                    return true;
                }
            }
        }
        false
    }

    fn optimize_single(
        &self,
        controls: &mut [Vector2<f32>; V],
        beta: f32,
        objective: &mut impl TeamObjective,
    ) {
        let i = self.id();
        let others = self.next_states(&controls[..]);
        let penalty = &self.config.penalty;
        let (me, brake_i) = (self.team[i], &self.braked[i]);
        let opt = maximize_2d(
            |u| {
                let s = self.dynamics.step(&me, u);
                let mine = Move {
                    from: &me,
                    to: &s,
                    brake: brake_i,
                };
                let p: f32 = (0..self.n())
                    .filter(|&j| j != i)
                    .filter_map(|j| {
                        let them = Move::of(&self.team, &others, &self.braked, j)?;
                        Some(pair_penalty(penalty, &self.dynamics, mine, them))
                    })
                    .sum();
                objective.single(s.position) - p / beta
            },
            &self.boxes[i],
            Some(controls[i]),
            &self.config.optimizer,
        );
        // i < V (`id`); the check survived opt-level 3's inlining in the flight image.
        if let Some(c) = controls.get_mut(i) {
            *c = opt.x;
        }
    }

    fn optimize_pairwise(
        &self,
        controls: &mut [Vector2<f32>; V],
        beta: f32,
        objective: &mut impl TeamObjective,
    ) {
        let (i, n) = (self.id(), self.n());
        let penalty = &self.config.penalty;
        let copies = &self.copies;
        let mut cache = TermCache::<V>::default();
        let f = |u: &[Vector2<f32>]| {
            let s = self.next_states(u);
            let x = positions::<V>(head(&s, n));
            let v = cache.pairwise_objective(objective, head(&x, n), i);
            let consensus = penalty.consensus(
                head(u, n),
                (0..n)
                    .filter(|&j| j != i)
                    .filter_map(|j| copies.get(j)?.as_ref().map(|c| head(c, n))),
            );
            let collision = collision_penalty(
                penalty,
                &self.dynamics,
                head(&self.team, n),
                head(&s, n),
                head(&self.braked, n),
            );
            v - (collision + consensus) / beta
        };
        maximize_blocks(
            f,
            head(&self.boxes, n),
            head_mut(&mut controls[..], n),
            &self.config.optimizer,
        );
    }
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

/// The positions of `states`, where the next measurements are taken.
fn positions<const V: usize>(states: &[Kinematics]) -> [Vector2<f32>; V] {
    let mut x = [Vector2::zeros(); V];
    for (x, s) in x.iter_mut().zip(states) {
        *x = s.position;
    }
    x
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

/// One vehicle's move over a step: from its state, to its planned next state, or
/// to its braked one instead.
#[derive(Clone, Copy)]
struct Move<'a> {
    from: &'a Kinematics,
    to: &'a Kinematics,
    brake: &'a Kinematics,
}

impl<'a> Move<'a> {
    /// Vehicle `i`'s move in a team moving from `from` to `to` (or `brake`).
    /// `None` if a slice lacks entry `i` (never, for the equally long team slices
    /// callers pass with `i` inside them).
    fn of(
        from: &'a [Kinematics],
        to: &'a [Kinematics],
        brake: &'a [Kinematics],
        i: usize,
    ) -> Option<Self> {
        Some(Self {
            from: from.get(i)?,
            to: to.get(i)?,
            brake: brake.get(i)?,
        })
    }
}

/// The stopping-path separation of a pair ([`Dynamics::step_separation`]) when
/// both fly the plan, or either brakes instead: the smallest of the three. Both
/// braking is the previous plan's stopping path, kept by that plan.
fn stopping_separation(dynamics: &Dynamics, a: Move<'_>, b: Move<'_>) -> f32 {
    let sep = |x: &Kinematics, y: &Kinematics| dynamics.step_separation(a.from, x, b.from, y);
    sep(a.to, b.to)
        .min(sep(a.to, b.brake))
        .min(sep(a.brake, b.to))
}

/// Eqs. 24-25 for one pair of moves, on both separations the planner keeps: the
/// next positions' (the paper's) and the stopping paths' ([`stopping_separation`],
/// which is never larger). The first term keeps the next step safe even where the
/// stronger constraint cannot be met.
fn pair_penalty(p: &CollisionPenalty, dynamics: &Dynamics, a: Move<'_>, b: Move<'_>) -> f32 {
    p.of_separation((a.to.position - b.to.position).norm())
        + p.of_separation(stopping_separation(dynamics, a, b))
}

/// The three per-vehicle slices of a team's move cut to their common length
/// (callers pass them equally long, so this changes nothing; it lets the optimizer
/// see every `Move::of` in bounds).
fn same_len<'a>(
    from: &'a [Kinematics],
    states: &'a [Kinematics],
    brake: &'a [Kinematics],
) -> (&'a [Kinematics], &'a [Kinematics], &'a [Kinematics]) {
    let n = states.len().min(from.len()).min(brake.len());
    (head(from, n), head(states, n), head(brake, n))
}

/// [`pair_penalty`] summed over every pair of the team moving from `from` to
/// `states` (or `brake`).
fn collision_penalty(
    p: &CollisionPenalty,
    dynamics: &Dynamics,
    from: &[Kinematics],
    states: &[Kinematics],
    brake: &[Kinematics],
) -> f32 {
    let (from, states, brake) = same_len(from, states, brake);
    let mut total = 0.0;
    for i in 0..states.len() {
        for k in i + 1..states.len() {
            if let (Some(a), Some(b)) = (
                Move::of(from, states, brake, i),
                Move::of(from, states, brake, k),
            ) {
                total += pair_penalty(p, dynamics, a, b);
            }
        }
    }
    total
}

/// The two constraint violations of a team's next states, metres.
#[derive(Debug, Clone, Copy)]
struct Safety {
    /// Eq. 25 on the next positions.
    next: f32,
    /// Eq. 25 on the stopping paths (>= `next`).
    stopping: f32,
}

impl Safety {
    /// The key of a plan that meets both constraints within eps.
    const FEASIBLE: (bool, bool, u32) = (false, false, 0);

    /// The violations of the team moving from `from` to `states` (or `brake`).
    fn of(
        config: &PlannerConfig,
        dynamics: &Dynamics,
        from: &[Kinematics],
        states: &[Kinematics],
        brake: &[Kinematics],
    ) -> Self {
        let (mut next, mut stopping) = (0.0f32, 0.0f32);
        let violation = |d: f32| config.penalty.violation(d);
        let (from, states, brake) = same_len(from, states, brake);
        for i in 0..states.len() {
            for k in i + 1..states.len() {
                if let (Some(a), Some(b)) = (
                    Move::of(from, states, brake, i),
                    Move::of(from, states, brake, k),
                ) {
                    next = next.max(violation((a.to.position - b.to.position).norm()));
                    stopping = stopping.max(violation(stopping_separation(dynamics, a, b)));
                }
            }
        }
        Self { next, stopping }
    }

    /// Ordering of plans by safety, smaller is safer: meeting the stopping-path
    /// constraint first, then the next step's, then the smaller violation of the
    /// first one missed (the bits of a non-negative f32 order like its value).
    fn key(&self, eps: f32) -> (bool, bool, u32) {
        let (stop, next) = (self.stopping > eps, self.next > eps);
        let by = if next {
            self.next.to_bits()
        } else if stop {
            self.stopping.to_bits()
        } else {
            0
        };
        (stop, next, by)
    }
}

/// Memo of the MI terms of `V_p`: while one block of the team vector moves, the
/// terms not involving that vehicle keep their positions and are not recomputed.
struct TermCache<const V: usize> {
    single: Option<(Vector2<f32>, f32)>,
    pairs: [Option<PairTerm>; V],
}

/// A pair term's two positions and its value.
type PairTerm = (Vector2<f32>, Vector2<f32>, f32);

impl<const V: usize> Default for TermCache<V> {
    fn default() -> Self {
        Self {
            single: None,
            pairs: [None; V],
        }
    }
}

impl<const V: usize> TermCache<V> {
    /// `V_p^(i) = -(n - 2) I(z_i) + sum_{j != i} I(z_i, z_j)` (Eq. 21); the single MI
    /// for a team of one.
    fn pairwise_objective(
        &mut self,
        objective: &mut impl TeamObjective,
        x: &[Vector2<f32>],
        i: usize,
    ) -> f32 {
        let n = x.len();
        // Callers pass their own index in the team; NaN (never picked) otherwise.
        let Some(&own) = x.get(i) else {
            return f32::NAN;
        };
        let single = match self.single {
            Some((at, v)) if at == own => v,
            _ => {
                let v = objective.single(own);
                self.single = Some((own, v));
                v
            }
        };
        if n == 1 {
            return single;
        }
        let mut total = -((n - 2) as f32) * single;
        for (j, &other) in x.iter().enumerate().filter(|&(j, _)| j != i) {
            // x holds at most V positions, so every j has its slot.
            let slot = self.pairs.get_mut(j);
            total += match slot.as_deref().copied().flatten() {
                Some((a, b, v)) if a == own && b == other => v,
                _ => {
                    let v = objective.pair(own, other);
                    if let Some(slot) = slot {
                        *slot = Some((own, other, v));
                    }
                    v
                }
            };
        }
        total
    }
}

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
        if Safety::of(config, dynamics, team, head(&s, n), head(&braked, n)).stopping <= config.eps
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
    use crate::filter::Domain;

    /// Every vehicle wants to be at the same point: only the penalty keeps them apart.
    struct Crowd(Vector2<f32>);

    impl TeamObjective for Crowd {
        fn single(&mut self, at: Vector2<f32>) -> f32 {
            -(at - self.0).norm_squared()
        }
        fn pair(&mut self, a: Vector2<f32>, b: Vector2<f32>) -> f32 {
            self.single(a) + self.single(b)
        }
    }

    fn config(mode: Mode) -> PlannerConfig {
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

    fn dynamics() -> Dynamics {
        Dynamics::new(
            1.0,
            1.0,
            4.0,
            Domain::new([0.0, 0.0], [40.0, 40.0]).unwrap(),
        )
        .unwrap()
    }

    /// Runs one step over a perfect broadcast medium, with `dead` vehicles silent.
    /// Returns the agreed controls and the ticks it took.
    fn run(mode: Mode, team: &[Kinematics], dead: &[usize]) -> ([Vector2<f32>; 4], u64, [u8; 4]) {
        let n = team.len();
        let mut planners: [Planner<4>; 4] = core::array::from_fn(|i| {
            Planner::new(i.min(n - 1), n, config(mode), dynamics()).unwrap()
        });
        let goal = Vector2::new(8.0, 8.0);
        let mut obj = Crowd(goal);
        let mut queue: [Option<Proposal<4>>; 64] = [None; 64];
        let mut len = 0;
        for i in 0..n {
            if dead.contains(&i) {
                continue;
            }
            if let Some(p) = planners[i].begin(0, team, 0, &mut obj).unwrap() {
                queue[len] = Some(p);
                len += 1;
            }
        }
        for tick in 1..500u64 {
            let msgs = queue;
            let count = len;
            len = 0;
            for p in msgs[..count].iter().flatten() {
                for i in (0..n).filter(|i| !dead.contains(i) && *i != usize::from(p.from)) {
                    if let Some(out) = planners[i].on_proposal(p, tick, &mut obj) {
                        queue[len] = Some(out);
                        len += 1;
                    }
                }
            }
            for i in (0..n).filter(|i| !dead.contains(i)) {
                if let Some(out) = planners[i].poll(tick, &mut obj) {
                    queue[len] = Some(out);
                    len += 1;
                }
            }
            if (0..n)
                .filter(|i| !dead.contains(i))
                .all(|i| planners[i].is_done())
            {
                let mut u = [Vector2::zeros(); 4];
                let alive = (0..n).find(|j| !dead.contains(j)).unwrap();
                u[..n].copy_from_slice(&planners[alive].latest().unwrap().controls[..n]);
                for i in (0..n).filter(|i| !dead.contains(i)) {
                    assert_eq!(
                        planners[i].control(),
                        Some(u[i]),
                        "vehicle {i} applies the agreed control"
                    );
                }
                let rounds = core::array::from_fn(|i| planners[i].rounds());
                return (u, tick, rounds);
            }
        }
        panic!("planner did not finish");
    }

    fn square_team() -> [Kinematics; 4] {
        [(5.0, 5.0), (9.0, 5.0), (5.0, 9.0), (9.0, 9.0)].map(|(x, y)| Kinematics {
            position: Vector2::new(x, y),
            velocity: Vector2::zeros(),
        })
    }

    #[test]
    fn team_converges_to_a_safe_agreed_plan() {
        let team = square_team();
        for mode in [Mode::Single, Mode::Pairwise] {
            let (u, _, _) = run(mode, &team, &[]);
            let p = Planner::<4>::new(0, 4, config(mode), dynamics()).unwrap();
            let mut q = p.clone();
            q.begin(0, &team, 0, &mut Crowd(Vector2::zeros())).unwrap();
            assert!(
                q.violation(&u) <= 0.05,
                "{mode:?}: violation {}",
                q.violation(&u)
            );
            for i in 0..4 {
                assert!(q.boxes[i].contains(&u[i]));
            }
        }
    }

    #[test]
    fn a_silent_vehicle_is_skipped_not_waited_for() {
        let team = square_team();
        for dead in [[1usize], [0], [3]] {
            let (u, ticks, rounds) = run(Mode::Single, &team, &dead);
            assert!(ticks < 200, "took {ticks} ticks");
            assert!(u.iter().all(|c| c.iter().all(|v| v.is_finite())));
            // Every live vehicle gets its turns: the one after the silent vehicle
            // is not starved by the one before it.
            for i in (0..4).filter(|i| !dead.contains(i)) {
                assert!(
                    rounds[i] >= 2,
                    "dead {dead:?}: vehicle {i} acted {} times",
                    rounds[i]
                );
            }
        }
    }

    #[test]
    fn rejects_bad_setup_and_ignores_malformed_proposals() {
        assert_eq!(
            Planner::<4>::new(4, 4, config(Mode::Single), dynamics()).unwrap_err(),
            PlanError::Team
        );
        assert_eq!(
            Planner::<4>::new(0, 5, config(Mode::Single), dynamics()).unwrap_err(),
            PlanError::Team
        );
        let bad = PlannerConfig {
            eps: f32::NAN,
            ..config(Mode::Single)
        };
        assert_eq!(
            Planner::<4>::new(0, 4, bad, dynamics()).unwrap_err(),
            PlanError::InvalidConfig
        );
        let mut p = Planner::<4>::new(1, 4, config(Mode::Single), dynamics()).unwrap();
        let mut obj = Crowd(Vector2::zeros());
        let mut team = square_team();
        team[2].position[0] = f32::NAN;
        assert!(matches!(
            p.begin(0, &team, 0, &mut obj),
            Err(PlanError::State(_))
        ));
        let team = square_team();
        assert_eq!(p.begin(0, &team, 0, &mut obj).unwrap(), None);
        let mut evil = *p.latest().unwrap();
        evil.from = 0;
        evil.round = 1;
        evil.controls[1] = Vector2::new(f32::NAN, 0.0);
        assert_eq!(p.on_proposal(&evil, 1, &mut obj), None);
        evil.controls[1] = Vector2::new(50.0, 0.0);
        assert_eq!(p.on_proposal(&evil, 1, &mut obj), None);
        evil.controls[1] = Vector2::zeros();
        evil.step = 9;
        assert_eq!(p.on_proposal(&evil, 1, &mut obj), None);
        evil.step = 0;
        assert!(
            p.on_proposal(&evil, 1, &mut obj).is_some(),
            "its predecessor's proposal: its turn"
        );
    }

    #[test]
    fn a_plan_that_drops_a_teammate_this_vehicle_hears_is_not_flown() {
        let team = &square_team()[..3];
        let mut obj = Crowd(Vector2::new(8.0, 8.0));
        let mut receiver = Planner::<4>::new(1, 3, config(Mode::Single), dynamics()).unwrap();
        // Vehicle 1 holds every state of this step, vehicle 2's included.
        assert_eq!(receiver.begin(0, team, 0, &mut obj).unwrap(), None);
        let mut controls = [Vector2::zeros(); 4];
        controls[1] = Vector2::new(0.5, 0.5);
        let plan = |lost: u32| Proposal {
            from: 0,
            step: 0,
            round: 1,
            beta: 0.5,
            done: true,
            n: 3,
            controls,
            reference: controls,
            state: team[0],
            stale: 0,
            lost,
        };
        // Vehicle 0 agreed a plan presuming vehicle 2 failed: confirmed by the two
        // it names, but vehicle 1 brakes rather than fly around a stale vehicle 2.
        let mut r = receiver.clone();
        assert!(r.on_proposal(&plan(1 << 2), 1, &mut obj).is_some());
        assert!(r.is_confirmed() && r.is_settled());
        let brake = dynamics().braking_control(&team[1]);
        assert_eq!(r.flight_control(), Some(brake));
        // The same plan presuming nobody failed flies once vehicle 2 holds it too.
        assert!(receiver.on_proposal(&plan(0), 1, &mut obj).is_some());
        assert!(!receiver.is_confirmed() && !receiver.is_settled());
        assert_eq!(receiver.flight_control(), Some(brake));
        let echo = Proposal {
            from: 2,
            state: team[2],
            ..plan(0)
        };
        assert_eq!(receiver.on_proposal(&echo, 2, &mut obj), None);
        assert!(receiver.is_confirmed());
        assert_eq!(receiver.flight_control(), Some(controls[1]));
    }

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
