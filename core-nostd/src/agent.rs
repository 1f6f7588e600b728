//! One vehicle: particle filter + sensor model + MI engine + planner, driven by
//! explicit calls (sans-IO). The data flow of one time step t
//! (docs/ARCHITECTURE.md, "Data flow of one time step"):
//!
//! 1. **sense**: [`Agent::sense`] records the own measurement and returns the
//!    [`Measurement`] to broadcast;
//! 2. **share**: [`Agent::receive`] takes peers' messages (any order);
//! 3. **fuse**: [`Agent::fuse`] updates the filter with every measurement of step t
//!    in vehicle-id order (deterministic), rejecting non-finite ones, then resamples
//!    and roughens when Neff < n/2; the consistency monitor ([`crate::monitor`])
//!    first holds the readings to the filter's prediction of them, and sets aside
//!    stuck and suspect ones or widens a filter they show wrong;
//! 4. **plan**: [`Agent::plan`] starts Algorithm 1 (or solves the centralized
//!    joint problem for the `Joint` strategy); proposals come back from
//!    [`Agent::receive`] and [`Agent::poll`] until [`Agent::is_planned`] (the plan
//!    agreed and confirmed); [`Agent::control`] is then what to fly;
//! 5. **act**: [`Agent::advance`] applies the control to the own state and moves to
//!    step t + 1.
//!
//! A vehicle that restarted, or fell two or more steps behind its team, jumps to
//! the team's step with [`Agent::rejoin`]. What it knew of its teammates is then
//! from before the jump: it counts each as possibly flying every skipped step,
//! and while it presumes failed a teammate it has not heard since, it asks its
//! team ([`Agent::query`]); a teammate that witnessed the silent one answers
//! with its last state ([`Message::Sightings`]). Still blind when it plans, it
//! stands down (plans nothing and brakes: it cannot tell where that teammate
//! may be) and says so.
//!
//! A vehicle that leaves the mission for good (its runtime's failsafe) says so
//! ([`Message::Out`]). A teammate that hears it (of any step up to its own)
//! presumes it failed from then on ([`Agent::teammates_out`]), from the state
//! it gave, as it would a teammate silent for [`LOST_AFTER`] steps: it still
//! counts toward the planning quorum, since a vehicle that restarted after
//! leaving does not know it left and may fly again.
//!
//! Invariants: the same configuration, seed and inputs give the same bits; a
//! rejected call returns an [`AgentError`] and changes nothing it has not reported.

use crate::filter::{FilterConfig, FilterError, ParticleFilter, Prior};
use crate::info::{
    Mi, MiError, MiMemo, MiMethod, MiScratch, MiSession, Quadrature, Surprise, DEFAULT_WORK,
};
use crate::mask::{self, bit};
use crate::monitor::{Health, Judgement, Monitor, WIDEN_SHARE};
use crate::msg::{Measurement, Message, ProposalWire, Query, Sighting, Sightings};
#[cfg(feature = "joint")]
use crate::planner::centralized;
use crate::planner::{
    Mode, PlanError, Planner, PlannerConfig, Proposal, Staleness, TeamObjective, LOST_AFTER,
};
use crate::rng::Rng;
use crate::seal::Reject;
use crate::sensor::{NoiseModel, Sensor};
use crate::vehicle::{Dynamics, Kinematics, VehicleError};
use core::fmt;
use nalgebra::Vector2;

/// Measurements an agent holds between fusions (several steps of a team of 8).
pub const INBOX: usize = 32;

/// Steps back over which an agent remembers which measurements it fused: a
/// measurement older than this is refused ([`AgentError::WrongStep`]), since it
/// can no longer be told from one already fused.
pub const FUSED_WINDOW: u32 = 64;

/// How the team chooses controls.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Strategy {
    /// Algorithm 1 with the single-vehicle approximation.
    Single,
    /// Algorithm 1 with the pairwise approximation.
    Pairwise,
    /// Centralized optimization of the exact joint MI (teams of up to 3), solved
    /// identically on every vehicle from its own filter, without proposals.
    Joint,
}

/// Why an agent call was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum AgentError {
    /// From the particle filter.
    Filter(FilterError),
    /// From the MI engine.
    Mi(MiError),
    /// From the planner.
    Plan(PlanError),
    /// From the vehicle model.
    Vehicle(VehicleError),
    /// A message or measurement for another step than the current one.
    WrongStep,
    /// Sender id outside the team.
    UnknownVehicle,
    /// A message naming this vehicle as its sender.
    OwnId,
    /// A measurement of a sender and step already fused.
    Duplicate,
    /// Joint strategy for more than 3 vehicles.
    JointTeamTooLarge,
    /// Joint strategy in a build without it (core's feature `joint`).
    JointNotBuilt,
    /// [`INBOX`] measurements already await fusion.
    InboxFull,
    /// An [`Agent::empty`] agent that [`Agent::init`] has not configured.
    NotConfigured,
}

impl fmt::Display for AgentError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Filter(e) => write!(f, "filter: {e}"),
            Self::Mi(e) => write!(f, "mi: {e}"),
            Self::Plan(e) => write!(f, "planner: {e}"),
            Self::Vehicle(e) => write!(f, "vehicle: {e}"),
            Self::WrongStep => f.write_str("message for another time step"),
            Self::UnknownVehicle => f.write_str("sender is not in the team"),
            Self::OwnId => f.write_str("message names this vehicle as its sender"),
            Self::Duplicate => f.write_str("measurement already fused"),
            Self::JointTeamTooLarge => f.write_str("the joint strategy supports teams of up to 3"),
            Self::JointNotBuilt => {
                f.write_str("this build has no joint strategy (feature `joint`)")
            }
            Self::InboxFull => f.write_str("measurement inbox full; fuse first"),
            Self::NotConfigured => f.write_str("agent not configured; init it first"),
        }
    }
}

impl core::error::Error for AgentError {}

impl AgentError {
    /// The frame rejection this refusal of a peer's message is, if it is one
    /// (a step it cannot take, a measurement already fused, its own id, a
    /// sender outside the team): what a receiver counts next to the opener's.
    pub fn rejection(self) -> Option<Reject> {
        match self {
            Self::WrongStep => Some(Reject::Step),
            Self::Duplicate => Some(Reject::Duplicate),
            Self::OwnId => Some(Reject::OwnId),
            Self::UnknownVehicle => Some(Reject::UnknownSender),
            _ => None,
        }
    }
}

/// Everything an agent is built from.
#[derive(Debug, Clone)]
pub struct AgentConfig {
    /// Own id in `0..team`.
    pub id: u8,
    /// Team size.
    pub team: usize,
    /// Strategy.
    pub strategy: Strategy,
    /// Dynamics and field.
    pub dynamics: Dynamics,
    /// Planner parameters (its `mode` follows `strategy`).
    pub planner: PlannerConfig,
    /// Filter parameters.
    pub filter: FilterConfig,
    /// Active particles.
    pub particles: usize,
    /// Prior over the target.
    pub prior: Prior<2>,
    /// Quadrature bins Q (single and joint MI).
    pub bins: usize,
    /// Bins of the fast pairwise sweep (see [`Mi::with_pair_grid`]).
    pub pair_bins: usize,
    /// MI path.
    pub method: MiMethod,
    /// Seed of the filter's random stream.
    pub seed: u64,
    /// Starting state.
    pub start: Kinematics,
}

/// What [`Agent::fuse`] did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct FuseReport {
    /// Measurements fused.
    pub fused: u8,
    /// Measurements rejected (non-finite, or impossible under the posterior).
    pub rejected: u8,
    /// Whether the filter resampled.
    pub resampled: bool,
    /// Readings not fused because they repeated their sender's last one
    /// ([`crate::monitor`]).
    pub stuck: u8,
    /// Readings not fused because their sender is suspect.
    pub set_aside: u8,
    /// Whether the monitor widened the filter before fusing.
    pub widened: bool,
}

/// Default capacity of an agent's MI memo (see [`MiMemo`]): 20 bytes a slot.
pub const DEFAULT_MEMO: usize = 512;

/// One vehicle: capacity for N particles, a team of up to V, QMAX quadrature bins
/// with kernel tables of TAPS taps ([`Quadrature`]), WORK floats of MI scratch
/// work and an MI memo of MEMO entries (a power of two). An agent whose MI terms
/// need more work ([`Mi::single_work_floats`], [`Mi::pair_work_floats`],
/// [`Mi::joint_work_floats`]) is refused by [`Agent::init`]. The standard
/// capacity sets have aliases in [`crate::capacity`].
#[derive(Debug, Clone)]
pub struct Agent<
    S: Sensor,
    const N: usize,
    const V: usize,
    const QMAX: usize,
    const TAPS: usize = QMAX,
    const WORK: usize = DEFAULT_WORK,
    const MEMO: usize = DEFAULT_MEMO,
> {
    id: usize,
    n: usize,
    strategy: Strategy,
    dynamics: Dynamics,
    sensor: S,
    quad: Quadrature<QMAX, TAPS>,
    pair_quad: Quadrature<QMAX, TAPS>,
    method: MiMethod,
    filter: ParticleFilter<N>,
    mi_scratch: MiScratch<N, WORK>,
    /// MI values on the current particle set; cleared whenever the filter changes.
    memo: MiMemo<MEMO>,
    planner: Planner<V>,
    planner_config: PlannerConfig,
    rng: Rng,
    step: u32,
    own: Kinematics,
    team: [Kinematics; V],
    /// Step of the newest state heard from each vehicle (None: only the start).
    team_step: [Option<u32>; V],
    /// Last step with a plan in flight that flew each vehicle
    /// ([`Planner::plan_in_flight`]): how long a teammate not heard since may
    /// have kept flying.
    plan_step: [Option<u32>; V],
    /// Teammates whose last state this agent holds only from before its last
    /// [`Agent::rejoin`] (bit per id): neither heard since nor learned from a
    /// teammate that witnessed them.
    unwitnessed: u32,
    /// Teammates last learned of from witnesses since that rejoin, not heard
    /// since: later sightings of them are merged too.
    learned: u32,
    /// The step of the last rejoin (0: none).
    jumped_to: u32,
    /// Whether this step's plan was refused for a silent teammate in
    /// `unwitnessed` ([`Agent::plan`]): no plan is made, held or flown.
    standing_down: bool,
    /// Teammates that asked a [`Query`] this step, so stand down (bit per id).
    stood_down: u32,
    /// Teammates that said they left the mission ([`Out`]; bit per id).
    out: u32,
    inbox: heapless::Vec<Measurement, INBOX>,
    /// The consistency monitor over what is fused.
    monitor: Monitor<V>,
    /// Bit d of entry j: sender j's measurement of step `step - d` was fused
    /// (or refused by the filter, or kept out by the monitor as stuck or
    /// suspect), so it is never fused again.
    fused: [u64; V],
    joint_control: Option<Vector2<f32>>,
}

/// The planner's view of the information in this agent's particle set: an MI
/// session on the filter (which it keeps borrowed, so the particles cannot change
/// under the memo or the session's reuse) behind the memo.
struct FilterObjective<
    'a,
    S: Sensor,
    const N: usize,
    const QMAX: usize,
    const TAPS: usize,
    const WORK: usize,
    const MEMO: usize,
> {
    session: MiSession<'a, 'a, S, N, 2, QMAX, TAPS, WORK>,
    memo: &'a mut MiMemo<MEMO>,
}

impl<
        S: Sensor,
        const N: usize,
        const QMAX: usize,
        const TAPS: usize,
        const WORK: usize,
        const MEMO: usize,
    > FilterObjective<'_, S, N, QMAX, TAPS, WORK, MEMO>
{
    /// The exact joint MI of a team of up to 3 at `x` (NaN on error).
    #[cfg(feature = "joint")]
    fn joint(&mut self, x: &[Vector2<f32>]) -> f32 {
        self.session.joint(x).map_or(f32::NAN, |r| r.mi)
    }
}

impl<
        S: Sensor,
        const N: usize,
        const QMAX: usize,
        const TAPS: usize,
        const WORK: usize,
        const MEMO: usize,
    > TeamObjective for FilterObjective<'_, S, N, QMAX, TAPS, WORK, MEMO>
{
    fn single(&mut self, at: Vector2<f32>) -> f32 {
        let Self { session, memo } = self;
        // An error (non-finite position) scores NaN, which the optimizer never picks.
        memo.single(at.into(), || session.single(at).map_or(f32::NAN, |r| r.mi))
    }

    fn pair(&mut self, a: Vector2<f32>, b: Vector2<f32>) -> f32 {
        let Self { session, memo } = self;
        memo.pair(a.into(), b.into(), || {
            session.pair(a, b).map_or(f32::NAN, |r| r.mi)
        })
    }
}

impl<
        S: Sensor,
        const N: usize,
        const V: usize,
        const QMAX: usize,
        const TAPS: usize,
        const WORK: usize,
        const MEMO: usize,
    > Agent<S, N, V, QMAX, TAPS, WORK, MEMO>
{
    /// Builds the agent (filter drawn from the prior with the seed). It is
    /// returned by value; where an agent is too large for the stack, build it
    /// where it lives with [`Agent::empty`] and [`Agent::init`].
    pub fn new(config: &AgentConfig, sensor: S) -> Result<Self, AgentError> {
        let mut agent = Self::empty(sensor);
        agent.init(config)?;
        Ok(agent)
    }

    /// An agent that holds `sensor` and nothing else: no particles, no team. Every
    /// step call refuses it with [`AgentError::NotConfigured`] until
    /// [`Agent::init`] succeeds.
    pub fn empty(sensor: S) -> Self {
        Self {
            id: 0,
            n: 0,
            strategy: Strategy::Single,
            dynamics: Dynamics::unset(),
            sensor,
            quad: Quadrature::unset(),
            pair_quad: Quadrature::unset(),
            method: MiMethod::Fast,
            filter: ParticleFilter::empty(),
            mi_scratch: MiScratch::new(),
            memo: MiMemo::new(),
            planner: Planner::unset(),
            planner_config: PlannerConfig::unset(),
            rng: Rng::new(0),
            step: 0,
            own: Kinematics::default(),
            team: [Kinematics::default(); V],
            team_step: [None; V],
            plan_step: [None; V],
            unwitnessed: 0,
            learned: 0,
            jumped_to: 0,
            standing_down: false,
            stood_down: 0,
            out: 0,
            inbox: heapless::Vec::new(),
            monitor: Monitor::new(),
            fused: [0; V],
            joint_control: None,
        }
    }

    /// Configures this agent in place (filter drawn from the prior with the seed),
    /// as [`Agent::new`] would build it, with the sensor it holds. Everything that
    /// can fail is checked before anything changes: an `Err` leaves the agent as
    /// it was.
    pub fn init(&mut self, config: &AgentConfig) -> Result<(), AgentError> {
        let n = config.team;
        if config.strategy == Strategy::Joint && !cfg!(feature = "joint") {
            return Err(AgentError::JointNotBuilt);
        }
        if config.strategy == Strategy::Joint && n > 3 {
            return Err(AgentError::JointTeamTooLarge);
        }
        // The joint MI of three does not take a "no return" (`MiError::Censored`).
        if config.strategy == Strategy::Joint && n == 3 && self.sensor.noise().censor().is_some() {
            return Err(AgentError::Mi(MiError::Censored));
        }
        config
            .dynamics
            .check(&config.start)
            .map_err(AgentError::Vehicle)?;
        let quad = Quadrature::new(self.sensor.noise(), config.bins).map_err(AgentError::Mi)?;
        let pair_quad =
            Quadrature::new(self.sensor.noise(), config.pair_bins).map_err(AgentError::Mi)?;
        // Every MI term the strategy evaluates must fit the scratch's work.
        let mi = Mi::with_pair_grid(&self.sensor, &quad, &pair_quad, config.method)
            .map_err(AgentError::Mi)?;
        let needed = match config.strategy {
            Strategy::Single => mi.single_work_floats(),
            Strategy::Pairwise => mi.single_work_floats().max(mi.pair_work_floats()),
            Strategy::Joint => mi.joint_work_floats(n, config.particles),
        };
        // The consistency monitor's test of a reading takes the fast path's work.
        let needed = if config.filter.monitor {
            needed.max(mi.tail_work_floats())
        } else {
            needed
        };
        if needed > WORK {
            return Err(AgentError::Mi(MiError::ScratchTooSmall {
                needed,
                capacity: WORK,
            }));
        }
        let planner_config = PlannerConfig {
            mode: match config.strategy {
                Strategy::Single => Mode::Single,
                Strategy::Pairwise | Strategy::Joint => Mode::Pairwise,
            },
            ..config.planner
        };
        let planner = Planner::new(usize::from(config.id), n, planner_config, config.dynamics)
            .map_err(AgentError::Plan)?;
        // The filter is the last fallible step, and it changes nothing on `Err`.
        let mut rng = Rng::new(config.seed);
        self.filter
            .reset(
                *config.dynamics.field(),
                config.filter,
                config.particles,
                &config.prior,
                &mut rng,
            )
            .map_err(AgentError::Filter)?;
        self.id = usize::from(config.id);
        self.n = n;
        self.strategy = config.strategy;
        self.dynamics = config.dynamics;
        self.quad = quad;
        self.pair_quad = pair_quad;
        self.method = config.method;
        self.memo.clear();
        self.planner = planner;
        self.planner_config = planner_config;
        self.rng = rng;
        self.step = 0;
        self.own = config.start;
        self.team = [config.start; V];
        self.team_step = [None; V];
        self.plan_step = [None; V];
        self.unwitnessed = 0;
        self.learned = 0;
        self.jumped_to = 0;
        self.standing_down = false;
        self.stood_down = 0;
        self.out = 0;
        self.inbox.clear();
        self.monitor = Monitor::new();
        self.fused = [0; V];
        self.joint_control = None;
        Ok(())
    }

    /// `Err(NotConfigured)` until [`Agent::init`] has succeeded.
    fn configured(&self) -> Result<(), AgentError> {
        if self.n == 0 {
            Err(AgentError::NotConfigured)
        } else {
            Ok(())
        }
    }

    /// Own id.
    pub fn id(&self) -> usize {
        self.id
    }

    /// How the team chooses controls.
    pub fn strategy(&self) -> Strategy {
        self.strategy
    }

    /// Current time step.
    pub fn step(&self) -> u32 {
        self.step
    }

    /// Own state.
    pub fn kinematics(&self) -> Kinematics {
        self.own
    }

    /// The vehicle dynamics (zero limits before [`Agent::init`]).
    pub fn dynamics(&self) -> &Dynamics {
        &self.dynamics
    }

    /// Overrides the own state (a real vehicle's navigation solution).
    pub fn set_kinematics(&mut self, k: Kinematics) -> Result<(), AgentError> {
        self.configured()?;
        self.dynamics.check(&k).map_err(AgentError::Vehicle)?;
        self.own = k;
        if let Some(t) = self.team.get_mut(self.id) {
            *t = k;
        }
        Ok(())
    }

    /// Sets a teammate's exact state at the current step as known before any
    /// message (e.g. the mission's start positions: plans are made and flown on it,
    /// so it must be the true one); later messages from it replace it.
    pub fn set_peer(&mut self, id: usize, k: Kinematics) -> Result<(), AgentError> {
        self.configured()?;
        if id >= self.n || id == self.id {
            return Err(AgentError::UnknownVehicle);
        }
        self.dynamics.check(&k).map_err(AgentError::Vehicle)?;
        self.team[id] = k;
        self.team_step[id] = Some(self.step);
        Ok(())
    }

    /// The particle filter.
    pub fn filter(&self) -> &ParticleFilter<N> {
        &self.filter
    }

    /// `(hits, misses)` of the MI memo since the particle set last changed.
    pub fn memo_stats(&self) -> (u32, u32) {
        self.memo.stats()
    }

    /// The sensor model.
    pub fn sensor(&self) -> &S {
        &self.sensor
    }

    /// The planner.
    pub fn planner(&self) -> &Planner<V> {
        &self.planner
    }

    /// Records the own measurement `z` of this step; returns the message to broadcast.
    /// `Err(InboxFull)` (nothing recorded) if [`INBOX`] measurements await fusion.
    pub fn sense(&mut self, z: f32) -> Result<Measurement, AgentError> {
        self.configured()?;
        let m = Measurement {
            vehicle: self.id as u8,
            step: self.step,
            position: [self.own.position[0], self.own.position[1]],
            velocity: [self.own.velocity[0], self.own.velocity[1]],
            z,
        };
        self.queue(m)?;
        Ok(m)
    }

    /// Queues a measurement for fusion; a repeat of (sender, step) replaces the first.
    fn queue(&mut self, m: Measurement) -> Result<(), AgentError> {
        if let Some(old) = self
            .inbox
            .iter_mut()
            .find(|o| o.vehicle == m.vehicle && o.step == m.step)
        {
            *old = m;
            return Ok(());
        }
        self.inbox.push(m).map_err(|_| AgentError::InboxFull)
    }

    /// Takes a peer's message. A measurement of this or one of the
    /// [`FUSED_WINDOW`] steps before is queued for [`Agent::fuse`] (the target is
    /// stationary, so a late measurement is still valid; a repeat from the same
    /// sender and step replaces the first; one already fused is
    /// [`AgentError::Duplicate`]); a proposal of this step goes to the planner and
    /// may return this vehicle's proposal to broadcast; a heartbeat is accepted;
    /// a query of this step returns the sightings to answer it with (and one
    /// standing down tells this vehicle that no plan it could fly is confirmed
    /// this step);
    /// sightings of this step teach a vehicle that rejoined where the teammates
    /// it asked about were last heard (one claiming a later step than this one is
    /// [`AgentError::WrongStep`]); an out notice of this step or any before marks
    /// its sender out ([`Agent::teammates_out`]).
    /// The own id is [`AgentError::OwnId`]: the own messages never come back.
    /// Every `Err` leaves the agent as it was.
    pub fn receive(
        &mut self,
        msg: &Message<V>,
        tick: u64,
    ) -> Result<Option<Message<V>>, AgentError> {
        self.configured()?;
        let from = usize::from(msg.sender());
        if from >= self.n {
            return Err(AgentError::UnknownVehicle);
        }
        if from == self.id {
            return Err(AgentError::OwnId);
        }
        let late = msg.step() < self.step;
        let may_be_late = matches!(msg, Message::Measurement(_) | Message::Out(_));
        if msg.step() > self.step || (late && !may_be_late) {
            return Err(AgentError::WrongStep);
        }
        match msg {
            Message::Measurement(m) => {
                let age = self.step - m.step;
                if age >= FUSED_WINDOW {
                    return Err(AgentError::WrongStep);
                }
                if self.fused.get(from).is_some_and(|f| f >> age & 1 == 1) {
                    return Err(AgentError::Duplicate);
                }
                self.queue(*m)?;
                let k = Kinematics {
                    position: Vector2::from(m.position),
                    velocity: Vector2::from(m.velocity),
                };
                // The newest valid peer state feeds the plan (late ones too: with a
                // delayed radio a step-old state beats none); older ones are ignored.
                self.heard(from, m.step, &k);
                Ok(None)
            }
            Message::Proposal(p) => {
                let Some(p) = Proposal::from_wire(p) else {
                    return Ok(None);
                };
                self.heard(from, p.step, &p.state);
                // One that left flies no plan: it takes no part in one,
                // whatever it says (it may have restarted, not knowing).
                if self.out & bit(from) != 0 {
                    return Ok(None);
                }
                let (planner, mut objective) = self.planner_and_objective()?;
                Ok(planner
                    .on_proposal(&p, tick, &mut objective)
                    .map(|out| Message::Proposal(ProposalWire::from(&out))))
            }
            Message::Heartbeat(_) => Ok(None),
            Message::Query(q) => {
                if q.standing_down {
                    self.stood_down |= bit(from);
                }
                Ok(self.sightings(q.about))
            }
            Message::Sightings(s) => {
                self.learn(s)?;
                Ok(None)
            }
            Message::Out(o) => {
                let k = Kinematics {
                    position: Vector2::new(o.state[0], o.state[1]),
                    velocity: Vector2::new(o.state[2], o.state[3]),
                };
                // Out for good, whatever its state: an invalid one is ignored
                // and the last state heard stands.
                self.out |= bit(from);
                self.heard(from, o.step, &k);
                Ok(None)
            }
        }
    }

    /// The teammates that said they left the mission (bit per id,
    /// [`Message::Out`]): presumed failed from then on ([`Agent::presumed_lost`]).
    pub fn teammates_out(&self) -> u32 {
        self.out
    }

    /// What this vehicle witnessed of the teammates in `about` (bit per id), as
    /// the message answering a query: its own state, and the last state it
    /// holds of each teammate it has witnessed (heard since its last rejoin, or
    /// learned of from a witness). `None` if it has nothing to say (or is not
    /// configured).
    pub fn sightings(&self, about: u32) -> Option<Message<V>> {
        self.configured().ok()?;
        self.sightings_of(about).map(Message::Sightings)
    }

    fn sightings_of(&self, about: u32) -> Option<Sightings<V>> {
        let mut seen = heapless::Vec::new();
        for j in 0..self.n.min(V) {
            if about & bit(j) == 0 || (j != self.id && self.unwitnessed & bit(j) != 0) {
                continue;
            }
            let (k, heard) = if j == self.id {
                (self.own, Some(self.step))
            } else {
                (self.team[j], self.team_step[j])
            };
            let Some(heard) = heard else { continue };
            let x = Sighting {
                about: j as u8,
                heard,
                state: [k.position[0], k.position[1], k.velocity[0], k.velocity[1]],
                flown_until: self.plan_step[j],
                out: self.out & bit(j) != 0,
            };
            // V slots, one per teammate: never full.
            let _ = seen.push(x);
        }
        (!seen.is_empty()).then_some(Sightings {
            vehicle: self.id as u8,
            step: self.step,
            seen,
        })
    }

    /// Takes a teammate's sightings: each teammate this agent has not heard
    /// since its last rejoin gets the newer of the two last states, and the
    /// later of its own and the witness's last step a plan flew it (so what
    /// either knows flew it grows its disc; every witness's answer is merged).
    /// Sightings of later steps than this one refuse the whole message
    /// (nothing changes); ones with an invalid state are ignored.
    fn learn(&mut self, s: &Sightings<V>) -> Result<(), AgentError> {
        let later =
            |x: &Sighting| x.heard > self.step || x.flown_until.is_some_and(|f| f > self.step);
        if s.seen.iter().any(later) {
            return Err(AgentError::WrongStep);
        }
        for x in &s.seen {
            let j = usize::from(x.about);
            let k = Kinematics {
                position: Vector2::new(x.state[0], x.state[1]),
                velocity: Vector2::new(x.state[2], x.state[3]),
            };
            let b = bit(j);
            // Out for good, as the witness heard: whatever else it says.
            if x.out && j < self.n && j != self.id {
                self.out |= b;
            }
            let open = (self.unwitnessed | self.learned) & b != 0;
            if j >= self.n || !open || self.dynamics.check(&k).is_err() {
                continue;
            }
            // j < n <= V (checked above); `get_mut` lets the optimizer see it.
            let (Some(t), Some(ts), Some(ps)) = (
                self.team.get_mut(j),
                self.team_step.get_mut(j),
                self.plan_step.get_mut(j),
            ) else {
                continue;
            };
            let newer = ts.is_none_or(|h| x.heard >= h);
            if newer {
                *t = k;
                *ts = Some(x.heard);
            }
            *ps = (*ps).max(x.flown_until);
            if newer {
                self.observe(j, x.heard, &k);
            }
            self.unwitnessed &= !b;
            self.learned |= b;
        }
        Ok(())
    }

    /// Records peer `from`'s state at `step` if it is the newest heard and valid;
    /// one of the step being planned also reaches the plan under way.
    fn heard(&mut self, from: usize, step: u32, k: &Kinematics) {
        // `receive` checked `from < n`; a slot outside the team is never heard.
        let Some(last) = self.team_step.get(from).copied() else {
            return;
        };
        let newest = last.is_none_or(|s| step >= s);
        if newest && from != self.id && self.dynamics.check(k).is_ok() {
            self.team[from] = *k;
            self.team_step[from] = Some(step);
            let b = bit(from);
            if self.unwitnessed & b != 0 {
                // Not seen through the steps skipped: it may have flown each.
                let skipped = Some(self.jumped_to.saturating_sub(1));
                if let Some(p) = self.plan_step.get_mut(from) {
                    *p = (*p).max(skipped);
                }
            }
            self.unwitnessed &= !b;
            self.learned &= !b;
            self.observe(from, step, k);
        }
    }

    /// Gives the plan under way teammate `id`'s state of `step`, unless `id`
    /// left the mission: that one stays presumed failed in every plan, heard
    /// or not.
    fn observe(&mut self, id: usize, step: u32, k: &Kinematics) {
        if self.out & bit(id) == 0 {
            self.planner.observe(id, step, k);
        }
    }

    /// The teammates presumed failed (bit per id): silent for [`LOST_AFTER`]
    /// steps, or out ([`Agent::teammates_out`]). A vehicle need not wait for
    /// their measurements.
    pub fn presumed_lost(&self) -> u32 {
        self.staleness().lost
    }

    /// The teammates presumed failed that this agent has not witnessed since
    /// its last [`Agent::rejoin`] (bit per id): while any is left at planning
    /// time it stands down ([`Agent::plan`]), since it cannot tell where they
    /// may be. A caller collecting measurements waits for their answers.
    pub fn blind_to(&self) -> u32 {
        // The joint strategy plans around no one (it needs a perfect radio).
        if self.strategy == Strategy::Joint {
            return 0;
        }
        self.unwitnessed & self.staleness().lost
    }

    /// The teammates whose last state this agent holds only from before its
    /// last [`Agent::rejoin`] (bit per id): neither heard since nor learned of
    /// from a teammate that witnessed them. It answers no query about them.
    pub fn unwitnessed(&self) -> u32 {
        self.unwitnessed
    }

    /// Whether this step's plan was refused for a silent teammate it is blind
    /// to ([`Agent::plan`]): it brakes and confirms nothing.
    pub fn is_standing_down(&self) -> bool {
        self.standing_down
    }

    /// The query to broadcast this step while [`Agent::blind_to`] is not empty:
    /// teammates that witnessed those vehicles answer with their last states.
    pub fn query(&self) -> Option<Message<V>> {
        self.configured().ok()?;
        let about = self.blind_to();
        (about != 0).then_some(self.query_of(about, false))
    }

    fn query_of(&self, about: u32, standing_down: bool) -> Message<V> {
        Message::Query(Query {
            vehicle: self.id as u8,
            step: self.step,
            about,
            standing_down,
        })
    }

    /// Which peers' states are older than this step ([`Staleness`]): not heard
    /// this step, and presumed failed once silent for [`LOST_AFTER`] steps or
    /// out.
    fn staleness(&self) -> Staleness {
        let mut st = Staleness::default();
        for (i, heard) in self.team_step[..self.n.min(V)].iter().enumerate() {
            if i != self.id && self.out & bit(i) != 0 {
                st.lost |= bit(i);
                continue;
            }
            if i == self.id || *heard == Some(self.step) {
                continue;
            }
            let age = self.step.saturating_sub(heard.unwrap_or(0));
            if age >= LOST_AFTER {
                st.lost |= 1 << i;
            } else {
                st.stale |= 1 << i;
            }
        }
        st
    }

    /// Fuses every queued measurement in (step, vehicle id) order, so the result
    /// does not depend on arrival order, then resamples (and roughens) when Neff <
    /// threshold. Non-finite measurements and ones that every particle finds
    /// impossible are rejected and counted. An unconfigured agent has nothing to
    /// fuse.
    pub fn fuse(&mut self) -> FuseReport {
        let mut report = FuseReport::default();
        if self.configured().is_err() {
            return report;
        }
        // (step, sender) is unique in the inbox (`queue` replaces repeats), so this
        // insertion sort gives the one sorted order; unlike `sort_unstable` it has
        // no panic path in it (the flight image's panic-never check).
        let key = |m: &Measurement| (m.step, m.vehicle);
        let queued = self.inbox.as_mut_slice();
        for i in 1..queued.len() {
            let mut j = i;
            while j > 0 && key(&queued[j - 1]) > key(&queued[j]) {
                queued.swap(j - 1, j);
                j -= 1;
            }
        }
        let inbox = core::mem::take(&mut self.inbox);
        let judgement = self.judge(&inbox);
        if judgement.verdict.widen {
            self.filter
                .widen(WIDEN_SHARE, &mut self.rng, self.mi_scratch.filter_scratch());
            report.widened = true;
        }
        for (k, m) in inbox.iter().enumerate() {
            // `receive` and `sense` queue only steps within the window.
            let age = self.step.wrapping_sub(m.step);
            if let Some(f) = self.fused.get_mut(usize::from(m.vehicle)) {
                *f |= 1u64.checked_shl(age).unwrap_or(0);
            }
            let at = Vector2::from(m.position);
            let finite = m.z.is_finite() && at.iter().all(|c| c.is_finite());
            if finite && judgement.stuck & bit(k) != 0 {
                report.stuck += 1;
                continue;
            }
            if finite && judgement.verdict.set_aside & bit(usize::from(m.vehicle)) != 0 {
                report.set_aside += 1;
                continue;
            }
            let sensor = &self.sensor;
            let ok = finite
                && self
                    .filter
                    .update(
                        |s| sensor.log_likelihood(m.z, &at, s),
                        self.mi_scratch.filter_scratch(),
                    )
                    .is_ok();
            if ok {
                report.fused += 1;
            } else {
                report.rejected += 1;
            }
        }
        report.resampled = self
            .filter
            .resample_if_needed(&mut self.rng, self.mi_scratch.filter_scratch());
        self.memo.clear();
        report
    }

    /// The monitor's judgement of one fusion's readings (in `inbox` order):
    /// which repeat their sender's last one (bit k of `stuck`, by position in
    /// `inbox`), whose sender is suspect, and whether to widen first. Every
    /// finite reading is tested against the filter as it is now. With the
    /// monitor off, nothing is tested or set aside.
    fn judge(&mut self, inbox: &[Measurement]) -> Judged {
        let mut judged = Judged::default();
        if !self.filter.config().monitor {
            return judged;
        }
        // A test that cannot run (scratch too small) finds nothing wrong.
        let calm = Surprise {
            tail: 1.0,
            rank: 0.5,
        };
        let mut tested = [(usize::MAX, calm); INBOX];
        let mi = Mi::new(&self.sensor, &self.quad, MiMethod::Fast);
        let dom = self.sensor.noise().domain();
        let censor = self.sensor.noise().censor();
        for (k, (m, slot)) in inbox.iter().zip(tested.iter_mut()).enumerate() {
            let finite = m.z.is_finite() && m.position.iter().all(|c| c.is_finite());
            // A reading outside a bounded Z is one the filter refuses anyway
            // (zero density): nothing to judge. Nor is "no return": it repeats
            // by nature and has no density to rank.
            let in_z = dom.periodic || (m.z >= dom.lo && m.z < dom.hi);
            let no_return = censor.is_some_and(|c| !(m.z < c));
            if !(finite && in_z) || no_return {
                continue;
            }
            let sender = usize::from(m.vehicle);
            if self.monitor.repeats(sender, m.z) {
                judged.stuck |= bit(k);
                continue;
            }
            let x = mi.as_ref().map_or(Ok(calm), |mi| {
                mi.surprise(
                    &self.filter,
                    Vector2::from(m.position),
                    m.z,
                    &mut self.mi_scratch,
                )
            });
            *slot = (sender, x.unwrap_or(calm));
        }
        let j = self.monitor.judge(
            tested[..inbox.len().min(INBOX)]
                .iter()
                .copied()
                .filter(|&(sender, _)| sender != usize::MAX),
            self.n,
            self.step,
        );
        judged.verdict = j;
        judged
    }

    /// What the consistency monitor says about this vehicle's estimate
    /// ([`crate::monitor`]); with the monitor off, always consistent.
    pub fn health(&self) -> Health {
        self.monitor.health()
    }

    /// P(theta in D) for the square D of side `side` centred on the estimate,
    /// as the vehicle reports it: 0 while the monitor finds the estimate
    /// inconsistent (the filter cannot vouch for its own posterior then), and 0
    /// for a side the filter refuses.
    pub fn p_in_d(&self, side: f32) -> f32 {
        if self.health().consistent {
            self.filter.prob_near_estimate(side).unwrap_or(0.0)
        } else {
            0.0
        }
    }

    /// Starts planning this step from the team states last heard (own state exact).
    /// Returns the proposal to broadcast, if this vehicle moves first; while
    /// [`Agent::blind_to`] is not empty, stands down instead (plans nothing,
    /// [`Agent::control`] brakes) and returns the query that says so.
    pub fn plan(&mut self, tick: u64) -> Result<Option<Message<V>>, AgentError> {
        self.configured()?;
        if let Some(own) = self.team.get_mut(self.id) {
            *own = self.own;
        }
        let team = self.team;
        // `new` keeps the team within V (the `min` lets the optimizer see it).
        let (n, step) = (self.n.min(V), self.step);
        if self.strategy == Strategy::Joint {
            #[cfg(feature = "joint")]
            {
                let id = self.id;
                let (dynamics, config) = (self.dynamics, self.planner_config);
                let (_, mut objective) = self.planner_and_objective()?;
                let controls =
                    centralized::<V>(&team[..n], &dynamics, &config, |x| objective.joint(x))
                        .map_err(AgentError::Plan)?;
                self.joint_control = controls.get(id).copied();
                return Ok(None);
            }
            // `init` refuses the strategy in a build without it.
            #[cfg(not(feature = "joint"))]
            return Err(AgentError::JointNotBuilt);
        }
        self.joint_control = None;
        let staleness = self.staleness();
        let blind = self.unwitnessed & staleness.lost;
        if blind != 0 {
            // Where a silent teammate may be is unknown: no plan is safe.
            self.standing_down = true;
            self.planner.stand_down(step);
            return Ok(Some(self.query_of(blind, true)));
        }
        for j in 0..n {
            // Heard at step h, with plans in flight up to step q: it flew at
            // most the steps h..=q (at least the one it was heard at).
            let heard = self.team_step[j].unwrap_or(0);
            let flights = self.plan_step[j].map_or(1, |q| q.saturating_sub(heard) + 1);
            self.planner.set_flights(j, flights);
        }
        let (planner, mut objective) = self.planner_and_objective()?;
        let out = planner
            .begin_from(step, &team[..n], staleness, tick, &mut objective)
            .map_err(AgentError::Plan)?;
        Ok(out.map(|p| Message::Proposal(ProposalWire::from(&p))))
    }

    /// Advances the planner's clock; returns a proposal if a timeout made it act.
    pub fn poll(&mut self, tick: u64) -> Result<Option<Message<V>>, AgentError> {
        self.configured()?;
        if self.strategy == Strategy::Joint {
            return Ok(None);
        }
        let (planner, mut objective) = self.planner_and_objective()?;
        Ok(planner
            .poll(tick, &mut objective)
            .map(|p| Message::Proposal(ProposalWire::from(&p))))
    }

    /// The planner and, borrowed beside it, the MI objective on this agent's filter.
    fn planner_and_objective(
        &mut self,
    ) -> Result<
        (
            &mut Planner<V>,
            FilterObjective<'_, S, N, QMAX, TAPS, WORK, MEMO>,
        ),
        AgentError,
    > {
        let Self {
            planner,
            sensor,
            quad,
            pair_quad,
            method,
            filter,
            mi_scratch,
            memo,
            ..
        } = self;
        let mi =
            Mi::with_pair_grid(&*sensor, &*quad, &*pair_quad, *method).map_err(AgentError::Mi)?;
        Ok((
            planner,
            FilterObjective {
                session: mi.session(filter, mi_scratch),
                memo,
            },
        ))
    }

    /// Whether this step's control is settled: for Algorithm 1, the plan agreed and
    /// either every live teammate heard holding it, or not one this vehicle may fly
    /// ([`Planner::is_settled`]); until then [`Agent::control`] brakes, and a
    /// caller out of time flies that.
    pub fn is_planned(&self) -> bool {
        // A teammate that stands down confirms nothing: no plan flies this step.
        let standing = self.stood_down & !self.staleness().lost != 0;
        match self.strategy {
            Strategy::Joint => self.joint_control.is_some(),
            _ => self.standing_down || standing || self.planner.is_settled(),
        }
    }

    /// Whether [`Agent::control`] is the own entry of a confirmed agreed plan
    /// this vehicle may fly (for the joint strategy: whether it has solved the
    /// step), not braking for want of one, nor pinned to braking inside a
    /// presumed-failed teammate's reach ([`Planner::is_pinned`]).
    pub fn flies_agreed_plan(&self) -> bool {
        match self.strategy {
            Strategy::Joint => self.joint_control.is_some(),
            _ => {
                let pl = &self.planner;
                !self.standing_down
                    && !pl.is_pinned()
                    && pl.is_confirmed()
                    && pl.plan_in_flight().is_some_and(|p| p.flyable_by(self.id))
            }
        }
    }

    /// The control to apply: for Algorithm 1, the own entry of a flyable agreed
    /// plan, else braking ([`Planner::flight_control`]: safe whatever the radio
    /// lost); for the joint strategy, the centralized solution. `None` before the
    /// first [`Agent::plan`]; between [`Agent::advance`] and the next `plan`, still
    /// the previous step's.
    pub fn control(&self) -> Option<Vector2<f32>> {
        match self.strategy {
            Strategy::Joint => self.joint_control,
            _ if self.standing_down => Some(self.braking_control()),
            _ => self.planner.flight_control(),
        }
    }

    /// Full braking from the own state, clamped into its feasible box: the
    /// control of a vehicle that must not fly a plan.
    pub fn braking_control(&self) -> Vector2<f32> {
        self.dynamics
            .control_box(&self.own)
            .clamp(self.dynamics.braking_control(&self.own))
    }

    /// Applies `u` (clamped into the feasible box) to the own state and moves to the
    /// next step. Returns the new state (an unconfigured agent stays where it is).
    pub fn advance(&mut self, u: Vector2<f32>) -> Kinematics {
        if self.configured().is_err() {
            return self.own;
        }
        if self.standing_down {
            // Teammates that do not hear this vehicle may have flown a plan
            // it never saw.
            self.plan_step = [Some(self.step); V];
        } else if let Some(p) = self.planner.plan_in_flight() {
            for (j, s) in self.plan_step.iter_mut().enumerate() {
                if (p.lost >> j) & 1 == 0 {
                    *s = Some(self.step);
                }
            }
        }
        self.standing_down = false;
        self.stood_down = 0;
        self.own = self.dynamics.step(&self.own, u);
        if let Some(own) = self.team.get_mut(self.id) {
            *own = self.own;
        }
        self.step = self.step.wrapping_add(1);
        self.inbox.clear();
        for f in &mut self.fused {
            *f <<= 1;
        }
        self.joint_control = None;
        self.own
    }

    /// Jumps to the later step `step` that the team is at (a vehicle that
    /// restarted, or fell behind): the own state brakes through the skipped
    /// steps (what an autopilot does without setpoints; a caller with a
    /// navigation fix sets it after, [`Agent::set_kinematics`]), the queued
    /// measurements are dropped, the fused record moves with the steps, and the
    /// filter keeps what it knows (the target does not move). Teammates not heard
    /// since count as silent for the steps skipped, so they are presumed failed
    /// until heard again; until heard (then counted as flying a plan in each
    /// skipped step) or learned of ([`Message::Sightings`]) they are unwitnessed
    /// ([`Agent::blind_to`]). `Err(WrongStep)` unless `step` is after the
    /// current one, by at most [`MAX_REJOIN_STEPS`]; nothing changes on `Err`.
    pub fn rejoin(&mut self, step: u32) -> Result<Kinematics, AgentError> {
        self.configured()?;
        let skipped = step.wrapping_sub(self.step);
        if step <= self.step || skipped > MAX_REJOIN_STEPS {
            return Err(AgentError::WrongStep);
        }
        // Braking reaches rest in v_max / u_max steps; more change nothing.
        for _ in 0..skipped.min(REJOIN_BRAKE_STEPS) {
            let u = self.braking_control();
            self.own = self.dynamics.step(&self.own, u);
        }
        if let Some(own) = self.team.get_mut(self.id) {
            *own = self.own;
        }
        self.step = step;
        self.inbox.clear();
        for f in &mut self.fused {
            *f = f.checked_shl(skipped).unwrap_or(0);
        }
        // Every state held is older than the jump (none is heard ahead of the
        // agent's step): until heard again (a plan may then have flown its
        // vehicle in every step skipped) or learned of from a witness, no
        // teammate is planned around.
        self.jumped_to = step;
        self.unwitnessed = mask::team(self.n) & !bit(self.id);
        self.learned = 0;
        self.standing_down = false;
        self.stood_down = 0;
        self.joint_control = None;
        Ok(self.own)
    }
}

/// One fusion's handling of its readings ([`Agent::fuse`]): the monitor's
/// judgement of the senders, and which readings repeat their sender's last.
#[derive(Debug, Clone, Copy, Default)]
struct Judged {
    /// Bit k: the inbox's reading k is stuck.
    stuck: u32,
    /// Widen first, and the senders whose readings are not fused.
    verdict: Judgement,
}

/// The largest jump [`Agent::rejoin`] takes: 65 536 steps (18 hours at the
/// paper's 1 s); a frame claiming more is implausible.
pub const MAX_REJOIN_STEPS: u32 = 1 << 16;

/// Braking steps [`Agent::rejoin`] applies at most (beyond v_max / u_max for
/// every configuration flown; the state is at rest by then).
const REJOIN_BRAKE_STEPS: u32 = 64;

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use crate::filter::State;
    use crate::optimize::OptimizerConfig;
    use crate::sensor::BearingSensor;
    use crate::testkit;
    use std::boxed::Box;
    use std::vec::Vec;

    /// The parts of the flight mission's vehicle (N = 1000, 4 vehicles, Q = 256,
    /// 256 memo slots, 1 344 work floats, 32 taps) as docs/flight-computers.md breaks them down;
    /// on a 64-bit host, whose `usize` fields make a few of them larger than the M4F's
    /// (which reports the total, `FOOTPRINT vehicle_ram_bytes`).
    #[cfg(target_pointer_width = "64")]
    #[test]
    fn the_flight_vehicles_parts_are_as_documented() {
        use core::mem::size_of;
        assert_eq!(size_of::<ParticleFilter<1000>>(), 12_040);
        assert_eq!(size_of::<MiScratch<1000, 1344>>(), 11_396);
        assert_eq!(size_of::<MiMemo<256>>(), 5_128);
        assert_eq!(size_of::<Quadrature<256, 32>>(), 328);
        assert_eq!(size_of::<BearingSensor>(), 1_072);
        assert_eq!(size_of::<Planner<4>>(), 640);
        assert_eq!(
            size_of::<Agent<BearingSensor, 1000, 4, 256, 32, 1344, 256>>(),
            32_288
        );
    }

    type TestAgent = Agent<BearingSensor, 300, 4, 64>;

    /// Vehicle `vehicle`'s measurement `z` of step `step`, from state `(x, v)`.
    fn heard(vehicle: u8, step: u32, x: [f32; 2], v: [f32; 2], z: f32) -> Message<4> {
        Message::Measurement(Measurement {
            vehicle,
            step,
            position: x,
            velocity: v,
            z,
        })
    }

    fn config(id: u8, team: usize, strategy: Strategy, seed: u64) -> AgentConfig {
        AgentConfig {
            id,
            team,
            strategy,
            dynamics: testkit::dynamics(),
            planner: PlannerConfig {
                timeout_ticks: 4,
                optimizer: OptimizerConfig {
                    max_evals: 60,
                    ..OptimizerConfig::default()
                },
                ..testkit::planner_config(Mode::Single)
            },
            filter: FilterConfig::default(),
            particles: 300,
            prior: Prior::Uniform {
                lo: State::<2>::new(0.0, 0.0),
                hi: State::<2>::new(40.0, 40.0),
            },
            bins: 64,
            pair_bins: 64,
            method: MiMethod::Fast,
            seed,
            start: testkit::square_team()[usize::from(id)],
        }
    }

    /// Flies `steps` steps over a perfect in-memory broadcast; returns the agents.
    fn fly(team: usize, strategy: Strategy, seeds: &[u64], steps: u32) -> Vec<Box<TestAgent>> {
        let sensor = BearingSensor::bounded(0.1).unwrap();
        let mut agents: Vec<Box<TestAgent>> = (0..team)
            .map(|i| {
                Box::new(
                    TestAgent::new(&config(i as u8, team, strategy, seeds[i]), sensor.clone())
                        .unwrap(),
                )
            })
            .collect();
        fly_agents(&mut agents, steps);
        agents
    }

    /// Flies `agents` `steps` steps over a perfect in-memory broadcast.
    fn fly_agents(agents: &mut [Box<TestAgent>], steps: u32) {
        let target = State::<2>::new(30.0, 30.0);
        let mut world = Rng::new(99);
        let mut tick = 0u64;
        for _ in 0..steps {
            let measurements: Vec<Message<4>> = agents
                .iter_mut()
                .map(|a| {
                    let z = a
                        .sensor()
                        .sample(&a.kinematics().position, &target, &mut world);
                    Message::Measurement(a.sense(z).unwrap())
                })
                .collect();
            for a in agents.iter_mut() {
                for m in &measurements {
                    if usize::from(m.sender()) != a.id() {
                        a.receive(m, tick).unwrap();
                    }
                }
                a.fuse();
            }
            let mut air: Vec<Message<4>> = Vec::new();
            for a in agents.iter_mut() {
                air.extend(a.plan(tick).unwrap());
            }
            while !agents.iter().all(|a| a.is_planned()) {
                tick += 1;
                assert!(tick < 10_000, "planning never finished");
                let sent = core::mem::take(&mut air);
                for m in &sent {
                    for a in agents
                        .iter_mut()
                        .filter(|a| a.id() != usize::from(m.sender()))
                    {
                        air.extend(a.receive(m, tick).unwrap());
                    }
                }
                for a in agents.iter_mut() {
                    air.extend(a.poll(tick).unwrap());
                }
            }
            let controls: Vec<Vector2<f32>> = agents.iter().map(|a| a.control().unwrap()).collect();
            for (a, u) in agents.iter_mut().zip(controls) {
                a.advance(u);
            }
        }
    }

    /// The bits of an agent that later steps depend on.
    fn bits(a: &TestAgent) -> (u32, [u32; 4], Vec<u32>) {
        let k = a.kinematics();
        let mut bits: Vec<u32> = a.filter().weights().iter().map(|w| w.to_bits()).collect();
        bits.extend(
            a.filter()
                .states()
                .iter()
                .flat_map(|s| s.iter().map(|c| c.to_bits())),
        );
        let kin = [k.position[0], k.position[1], k.velocity[0], k.velocity[1]].map(f32::to_bits);
        (a.step(), kin, bits)
    }

    #[test]
    fn init_in_place_flies_the_same_bits_as_a_new_agent() {
        let seeds = [5, 6];
        let fresh = fly(2, Strategy::Pairwise, &seeds, 3);
        // The same agents, flown for two steps and then configured again in place.
        let mut reused = fly(2, Strategy::Pairwise, &[7, 8], 2);
        for (i, a) in reused.iter_mut().enumerate() {
            a.init(&config(i as u8, 2, Strategy::Pairwise, seeds[i]))
                .unwrap();
        }
        fly_agents(&mut reused, 3);
        for (f, r) in fresh.iter().zip(&reused) {
            assert_eq!(bits(f), bits(r));
        }
    }

    #[test]
    fn an_empty_agent_refuses_every_step_until_init() {
        let sensor = BearingSensor::bounded(0.1).unwrap();
        let mut a = Box::new(TestAgent::empty(sensor));
        let m = Message::Heartbeat(crate::msg::Heartbeat {
            vehicle: 0,
            step: 0,
        });
        assert_eq!(a.sense(0.0), Err(AgentError::NotConfigured));
        assert_eq!(a.receive(&m, 0), Err(AgentError::NotConfigured));
        assert_eq!(a.plan(0), Err(AgentError::NotConfigured));
        assert_eq!(a.poll(0), Err(AgentError::NotConfigured));
        assert_eq!(
            a.set_kinematics(Kinematics::default()),
            Err(AgentError::NotConfigured)
        );
        assert_eq!(a.fuse(), FuseReport::default());
        let before = a.kinematics();
        assert_eq!(a.advance(Vector2::new(1.0, 1.0)), before);
        assert_eq!((a.control(), a.is_planned()), (None, false));
        a.init(&config(0, 2, Strategy::Single, 1)).unwrap();
        assert!(a.sense(0.0).is_ok());
    }

    #[test]
    fn a_refused_init_leaves_the_agent_as_it_was() {
        let mut agents = fly(2, Strategy::Single, &[3, 4], 1);
        let a = &mut agents[0];
        let before = bits(a);
        let bad = [
            AgentConfig {
                particles: 301,
                ..config(0, 2, Strategy::Single, 9)
            },
            AgentConfig {
                team: 4,
                ..config(0, 4, Strategy::Joint, 9)
            },
            AgentConfig {
                bins: 0,
                ..config(0, 2, Strategy::Single, 9)
            },
        ];
        for c in &bad {
            assert!(a.init(c).is_err());
            assert_eq!(bits(a), before);
        }
    }

    fn same_bits(a: &ParticleFilter<300>, b: &ParticleFilter<300>) -> bool {
        a.states() == b.states()
            && a.weights()
                .iter()
                .map(|x| x.to_bits())
                .eq(b.weights().iter().map(|x| x.to_bits()))
    }

    #[test]
    fn agents_seeded_alike_keep_bit_identical_filters_and_stay_apart() {
        for strategy in [Strategy::Single, Strategy::Pairwise] {
            let agents = fly(3, strategy, &[7, 7, 7], 3);
            assert!(
                same_bits(agents[0].filter(), agents[1].filter()),
                "{strategy:?}"
            );
            assert!(
                same_bits(agents[0].filter(), agents[2].filter()),
                "{strategy:?}"
            );
            let pos: Vec<Vector2<f32>> = agents.iter().map(|a| a.kinematics().position).collect();
            for i in 0..3 {
                for j in i + 1..3 {
                    assert!(
                        (pos[i] - pos[j]).norm() >= 2.0 - 0.05,
                        "{strategy:?}: {pos:?}"
                    );
                }
            }
            // Same run twice: same bits.
            let again = fly(3, strategy, &[7, 7, 7], 3);
            assert!(same_bits(agents[0].filter(), again[0].filter()));
            assert_eq!(agents[2].kinematics(), again[2].kinematics());
        }
    }

    #[test]
    fn a_scratch_too_small_for_the_mi_terms_is_refused_up_front() {
        let sensor = || BearingSensor::bounded(0.1).unwrap();
        // 64 pair bins at sigma = 0.1 need 1 344 floats.
        type Small = Agent<BearingSensor, 300, 4, 64, 64, 1343, 64>;
        let strategies: &[_] = if cfg!(feature = "joint") {
            &[(2, Strategy::Pairwise), (2, Strategy::Joint)]
        } else {
            &[(2, Strategy::Pairwise)]
        };
        for &(team, strategy) in strategies {
            let c = AgentConfig {
                pair_bins: 64,
                ..config(0, team, strategy, 1)
            };
            let e = Small::new(&c, sensor()).map(|_| ()).unwrap_err();
            assert_eq!(
                e,
                AgentError::Mi(MiError::ScratchTooSmall {
                    needed: 1344,
                    capacity: 1343
                }),
                "{strategy:?}"
            );
            let ok = Agent::<BearingSensor, 300, 4, 64, 64, 1344>::new(&c, sensor());
            assert!(ok.is_ok(), "{strategy:?}");
        }
        // A single-strategy agent never sweeps the pair grid.
        let c = AgentConfig {
            pair_bins: 64,
            ..config(0, 2, Strategy::Single, 1)
        };
        assert!(Small::new(&c, sensor()).is_ok());
    }

    /// Without the feature `joint`, the strategy is refused up front.
    #[cfg(not(feature = "joint"))]
    #[test]
    fn a_build_without_the_joint_strategy_refuses_it() {
        let c = config(0, 2, Strategy::Joint, 1);
        let e = TestAgent::new(&c, BearingSensor::bounded(0.1).unwrap()).unwrap_err();
        assert_eq!(e, AgentError::JointNotBuilt);
    }

    #[cfg(feature = "joint")]
    #[test]
    fn joint_strategy_plans_without_messages() {
        let agents = fly(2, Strategy::Joint, &[3, 3], 2);
        assert!(same_bits(agents[0].filter(), agents[1].filter()));
        let too_big = TestAgent::new(
            &config(0, 4, Strategy::Joint, 1),
            BearingSensor::bounded(0.1).unwrap(),
        );
        assert_eq!(too_big.unwrap_err(), AgentError::JointTeamTooLarge);
        // The joint MI of three takes no "no return": a range sensor is refused.
        let range = || {
            crate::sensor::RangeSensor::new(crate::sensor::RangeConfig {
                sigma: 1.0,
                scale: crate::sensor::RangeScale::Metres,
                max_range: 30.0,
                altitude: 2.0,
                miss: 0.02,
            })
            .unwrap()
        };
        type RangeAgent = Agent<crate::sensor::RangeSensor, 300, 4, 64>;
        let e = RangeAgent::new(&config(0, 3, Strategy::Joint, 1), range()).unwrap_err();
        assert_eq!(e, AgentError::Mi(MiError::Censored));
        assert!(RangeAgent::new(&config(0, 2, Strategy::Joint, 1), range()).is_ok());
    }

    #[test]
    fn bad_messages_and_measurements_are_rejected() {
        let sensor = BearingSensor::bounded(0.1).unwrap();
        let mut a = Box::new(TestAgent::new(&config(0, 3, Strategy::Single, 1), sensor).unwrap());
        let before = a.filter().clone();
        let m = |vehicle, step, z| heard(vehicle, step, [9.0, 5.0], [0.0, 0.0], z);
        assert_eq!(a.receive(&m(5, 0, 0.1), 0), Err(AgentError::UnknownVehicle));
        assert_eq!(a.receive(&m(1, 3, 0.1), 0), Err(AgentError::WrongStep));
        assert_eq!(a.receive(&m(0, 0, 0.1), 0), Err(AgentError::OwnId));
        a.receive(&m(1, 0, f32::NAN), 0).unwrap();
        a.sense(f32::INFINITY).unwrap();
        let r = a.fuse();
        assert_eq!((r.fused, r.rejected), (0, 2));
        assert!(same_bits(a.filter(), &before));
        // A measurement fused (or refused) once is never fused again.
        assert_eq!(a.receive(&m(1, 0, 0.9), 0), Err(AgentError::Duplicate));

        // Late measurements (a delayed radio) are still fused; repeats of (sender,
        // step) replace each other; a full inbox is an error, not a silent drop.
        let steps = (INBOX / 2) as u32;
        for _ in 0..steps {
            a.advance(Vector2::zeros());
        }
        assert_eq!(a.receive(&m(1, 0, 0.9), 0), Err(AgentError::Duplicate));
        a.receive(&m(1, 1, 0.9), 0).unwrap();
        // Readings that differ step to step: a repeated one is stuck (below).
        for step in 1..=steps {
            for vehicle in 1..3 {
                a.receive(&m(vehicle, step, 0.1 + 1e-3 * step as f32), 0)
                    .unwrap();
            }
        }
        assert_eq!(a.receive(&m(2, 0, 0.1), 0), Err(AgentError::InboxFull));
        let r = a.fuse();
        assert_eq!((r.fused, r.rejected), (INBOX as u8, 0));
        let fused = a.filter().clone();
        for step in 1..=steps {
            assert_eq!(a.receive(&m(2, step, 0.1), 0), Err(AgentError::Duplicate));
        }
        // Older than the window: refused, since it can no longer be told apart.
        for _ in 0..FUSED_WINDOW - steps {
            a.advance(Vector2::zeros());
        }
        assert_eq!(a.receive(&m(2, 0, 0.1), 0), Err(AgentError::WrongStep));
        assert_eq!(a.receive(&m(2, 1, 0.1), 0), Err(AgentError::Duplicate));
        a.receive(&m(2, FUSED_WINDOW, 0.1), 0).unwrap();
        assert!(same_bits(a.filter(), &fused));
    }
    #[test]
    fn a_repeated_reading_is_not_fused_and_a_prior_that_excludes_the_truth_widens() {
        let mut a = fly(1, Strategy::Single, &[3], 0).remove(0);
        a.sense(0.7).unwrap();
        assert_eq!(a.fuse().fused, 1);
        a.advance(Vector2::new(1.0, 0.0));
        a.sense(0.7).unwrap();
        let before = a.filter().clone();
        let r = a.fuse();
        assert_eq!((r.fused, r.stuck), (0, 1));
        assert!(same_bits(a.filter(), &before));
        assert_eq!(a.health().stuck, 0b1);
        a.advance(Vector2::new(1.0, 0.0));
        a.sense(0.71).unwrap();
        assert_eq!(a.fuse().fused, 1);
        assert_eq!(a.health().stuck, 0);

        // A prior around (35, 35), readings from the start towards (30, 5): a
        // lone vehicle is its own majority, so the filter widens, the estimate
        // is inconsistent (P(D) reported 0) for QUIET_STEPS steps, and it moves
        // towards the readings.
        let mut c = config(0, 1, Strategy::Single, 3);
        c.prior = Prior::Gaussian {
            mean: crate::filter::State::<2>::new(35.0, 35.0),
            std: crate::filter::State::<2>::new(1.0, 1.0),
        };
        let mut a = Box::new(TestAgent::new(&c, BearingSensor::bounded(0.1).unwrap()).unwrap());
        let from = a.kinematics().position;
        let to = Vector2::new(30.0f32, 5.0);
        let z = (to[1] - from[1]).atan2(to[0] - from[0]);
        let mut widened = None;
        for step in 0..4u32 {
            a.sense(z + 1e-3 * step as f32).unwrap();
            if a.fuse().widened {
                widened.get_or_insert(step);
            }
            if widened.is_some_and(|w| step - w < crate::monitor::QUIET_STEPS) {
                assert!(!a.health().consistent, "step {step}");
                assert_eq!(a.p_in_d(2.0), 0.0);
            }
            a.advance(Vector2::zeros());
        }
        assert!(widened.is_some(), "never widened");
        assert!(a.health().widenings >= 1);
        let est = a.filter().position_estimate();
        assert!(est[1] < 20.0, "the estimate stayed at the prior: {est:?}");
        for _ in 0..crate::monitor::QUIET_STEPS {
            a.advance(Vector2::zeros());
        }
        assert!(a.health().consistent);
    }

    #[test]
    fn rejoin_jumps_forward_braking_and_keeps_the_fused_record() {
        let sensor = BearingSensor::bounded(0.1).unwrap();
        let mut a = Box::new(TestAgent::new(&config(0, 3, Strategy::Single, 1), sensor).unwrap());
        let m = |step| heard(1, step, [9.0, 5.0], [0.0, 0.0], 0.4);
        a.receive(&m(0), 0).unwrap();
        a.fuse();
        let moving = Kinematics {
            position: Vector2::new(20.0, 20.0),
            velocity: Vector2::new(3.0, -2.0),
        };
        a.set_kinematics(moving).unwrap();
        let filter = a.filter().clone();
        // Not forward, or implausibly far: refused, nothing changes.
        for bad in [0, u32::MAX, MAX_REJOIN_STEPS + 1] {
            assert_eq!(a.rejoin(bad), Err(AgentError::WrongStep));
            assert_eq!((a.step(), a.kinematics()), (0, moving));
        }
        let k = a.rejoin(10).unwrap();
        assert_eq!(a.step(), 10);
        // Braked to rest along the way, never past the field's bounds.
        assert_eq!(k.velocity, Vector2::zeros());
        assert!((k.position - moving.position).norm() < 5.0);
        assert!(same_bits(a.filter(), &filter));
        // Teammates not heard since are presumed failed until heard again.
        assert_eq!(a.staleness().lost, 0b110);
        // Step 0's measurement stays fused; step 10's is new and brings vehicle 1 back.
        assert_eq!(a.receive(&m(0), 0), Err(AgentError::Duplicate));
        a.receive(&m(10), 0).unwrap();
        assert_eq!(a.staleness().lost, 0b100);
        assert_eq!(a.rejoin(10), Err(AgentError::WrongStep));
    }

    /// After a rejoin, what the vehicle knew and what every witness says are
    /// merged: the newest state, and the latest step a plan flew the teammate,
    /// so its disc never shrinks below what either knew. A teammate heard again
    /// with an old state counts as flying every step skipped.
    #[test]
    fn sightings_merge_with_what_the_vehicle_knew_and_with_each_other() {
        let sensor = BearingSensor::bounded(0.1).unwrap();
        let mut r = Box::new(TestAgent::new(&config(0, 4, Strategy::Single, 1), sensor).unwrap());
        for _ in 0..8 {
            r.advance(Vector2::zeros());
        }
        let at = |x: f32| Kinematics {
            position: Vector2::new(x, 20.0),
            velocity: Vector2::zeros(),
        };
        r.team[2] = at(20.0);
        r.team_step[2] = Some(5);
        r.plan_step[2] = Some(7);
        r.rejoin(10).unwrap();
        assert_eq!(r.blind_to() & 0b100, 0b100);
        let answer = |from: u8, heard, flown_until, x| {
            Message::Sightings(Sightings {
                vehicle: from,
                step: 10,
                seen: heapless::Vec::from_slice(&[Sighting {
                    about: 2,
                    heard,
                    state: [x, 20.0, 0.0, 0.0],
                    flown_until,
                    out: false,
                }])
                .unwrap(),
            })
        };
        // An older sighting: its state is not taken, its record does not shrink r's.
        r.receive(&answer(1, 3, Some(4), 30.0), 0).unwrap();
        assert_eq!(
            (r.team_step[2], r.plan_step[2], r.team[2]),
            (Some(5), Some(7), at(20.0))
        );
        assert_eq!(r.blind_to() & 0b100, 0);
        // A second witness's newer one is merged in.
        r.receive(&answer(3, 6, Some(9), 25.0), 0).unwrap();
        assert_eq!(
            (r.team_step[2], r.plan_step[2], r.team[2]),
            (Some(6), Some(9), at(25.0))
        );
        // Vehicle 1, heard again with a state of step 4 (a late frame), may have
        // flown every step up to the jump.
        let late = heard(1, 4, [9.0, 5.0], [0.0, 0.0], 0.1);
        r.receive(&late, 0).unwrap();
        assert_eq!((r.team_step[1], r.plan_step[1]), (Some(4), Some(9)));
    }

    /// A vehicle that rejoined presumes failed a teammate it has not heard since:
    /// it stands down (plans nothing, brakes, and says so), asks, and plans again
    /// once a witness has told it where that teammate was last heard.
    #[test]
    fn a_vehicle_blind_to_a_silent_teammate_stands_down_until_a_witness_answers() {
        let sensor = BearingSensor::bounded(0.1).unwrap();
        let c = |id| config(id, 3, Strategy::Single, 1);
        let mut r = Box::new(TestAgent::new(&c(0), sensor.clone()).unwrap());
        let mut w = Box::new(TestAgent::new(&c(1), sensor).unwrap());
        // The witness heard vehicle 2 at step 3, then nothing; both are at step 9.
        let k2 = Kinematics {
            position: Vector2::new(30.0, 12.0),
            velocity: Vector2::new(1.0, 0.0),
        };
        for _ in 0..3 {
            w.advance(Vector2::zeros());
        }
        let m2 = heard(2, 3, [30.0, 12.0], [1.0, 0.0], 0.0);
        w.receive(&m2, 0).unwrap();
        w.fuse();
        for _ in 3..9 {
            w.advance(Vector2::zeros());
        }
        r.rejoin(9).unwrap();
        assert_eq!(r.blind_to(), 0b110);
        let mine = Message::Measurement(r.sense(0.2).unwrap());
        w.receive(&mine, 0).unwrap();
        let own = Message::Measurement(w.sense(0.1).unwrap());
        r.receive(&own, 0).unwrap();
        assert_eq!(r.blind_to(), 0b100, "vehicle 1 is heard again");
        r.fuse();
        let asking = Query {
            vehicle: 0,
            step: 9,
            about: 0b100,
            standing_down: false,
        };
        assert_eq!(r.query(), Some(Message::Query(asking)));
        let q = r.plan(0).unwrap().unwrap();
        let standing = Query {
            standing_down: true,
            ..asking
        };
        assert_eq!(q, Message::Query(standing));
        assert!(r.is_planned());
        assert_eq!(r.control(), Some(r.braking_control()));
        // The witness answers either query; only the second one settles its
        // step (no plan it could fly is confirmed).
        let Some(Message::Sightings(answer)) = w.receive(&Message::Query(asking), 0).unwrap()
        else {
            panic!("no answer");
        };
        assert!(!w.is_planned());
        assert_eq!(
            w.receive(&q, 0).unwrap(),
            Some(Message::Sightings(answer.clone()))
        );
        assert!(w.is_planned());
        assert_eq!(answer.seen.len(), 1);
        assert_eq!((answer.seen[0].about, answer.seen[0].heard), (2, 3));
        // Sightings claiming a later step change nothing.
        let mut later = answer.clone();
        later.seen[0].heard = 10;
        let before = std::format!("{r:?}");
        assert_eq!(
            r.receive(&Message::Sightings(later), 0),
            Err(AgentError::WrongStep)
        );
        assert_eq!(std::format!("{r:?}"), before);
        r.receive(&Message::Sightings(answer), 0).unwrap();
        assert_eq!((r.blind_to(), r.query()), (0, None));
        assert_eq!(r.team[2], k2);
        r.advance(r.control().unwrap());
        w.advance(Vector2::zeros());
        // Planning again, around vehicle 2's stopping disc.
        assert!(matches!(r.plan(0).unwrap(), Some(Message::Proposal(_))));
        assert!(!r.standing_down);
    }
}
