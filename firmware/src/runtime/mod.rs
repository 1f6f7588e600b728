//! The vehicle runtime: one agent (core's [`Agent`], or anything else that
//! implements [`TeamAgent`]) driven by a bearing sensor, a radio link,
//! a setpoint output and a time base, as a non-blocking state machine.
//!
//! [`Vehicle::poll`] does a bounded amount of work and returns at once; call it
//! from the main loop (or a timer task) as often as you like. Each time step t
//! goes through four phases (docs/ARCHITECTURE.md, "Data flow of one time step"):
//!
//! 1. [`Phase::Sense`]: wait for the step's start (`step_period_ms` after the last
//!    one), request a bearing, wait for the reply (`sensor_timeout_ms` per request,
//!    up to `sensor_attempts` requests); a bad reply is reported and re-requested.
//!    A valid reading goes to [`Agent::sense`] and its measurement is queued for
//!    broadcast; with no valid reading at all the vehicle broadcasts a heartbeat
//!    instead ("alive, no measurement"), so peers need not wait for it.
//! 2. [`Phase::Collect`]: take peers' measurements of step t until every teammate
//!    but those the agent presumes failed ([`Agent::presumed_lost`]) has been
//!    heard (a measurement or heartbeat of step t) or `collect_timeout_ms`
//!    passed; then [`Agent::fuse`].
//! 3. [`Phase::Plan`]: [`Agent::plan`], then proposals in through
//!    [`Agent::receive`] and clock ticks through [`Agent::poll`] (tick =
//!    `now_ms / tick_ms`), every proposal out on the link, until
//!    [`Agent::is_planned`] or `plan_timeout_ms`; then [`Agent::control`] is
//!    flown (braking unless the plan is confirmed).
//! 4. [`Phase::Act`]: write the setpoint, [`Agent::advance`], step t + 1. A failed
//!    write is retried on the next polls, `setpoint_attempts` times in all; then
//!    the vehicle advances anyway (its model assumes the control was flown) and
//!    says so in [`Event::Advanced`].
//!
//! Every poll also drains the link (at most [`RX_PER_POLL`] messages) and sends
//! what is queued: this step's measurement (or heartbeat), the agent's query,
//! the sightings answering every query heard this step, and the newest own
//! proposal, one slot each. A message the link refuses ([`LinkError::TxFull`])
//! stays queued and is retried on the next poll; a newer proposal replaces an
//! unsent older one (peers would ignore the older one anyway).
//!
//! Messages are routed by step. A peer's measurement of step t or earlier is fused
//! in step t if it arrives before the fusion, else held and fused in step t + 1
//! (core fuses late measurements; the target does not move). A proposal of step t
//! that arrives before planning began is held, and so is anything of a later step
//! (a faster peer): at most [`HOLD`] messages, replayed when their phase comes.
//! Stale proposals and the vehicle's own echoes are ignored. A query or
//! sightings of step t goes to the agent at once, in any phase (a query's
//! teammates join the answer), and marks its sender heard.
//!
//! **Rejoining.** A frame two or more steps ahead is refused (counted as an
//! implausible step) but its sender's step is noted. When half the teammates
//! (rounded up) are noted two or more steps ahead, the vehicle jumps to the
//! latest step they share ([`Agent::rejoin`], [`Event::Rejoined`]): at a step's
//! start, and also while collecting or planning, abandoning a step of which
//! nothing was flown. Before its first step it listens `join_ms`, so a vehicle
//! restarted mid-mission joins its team's step instead of flying step 0. It
//! rejoins from its navigation fix if it holds one not yet flown from
//! ([`Vehicle::set_navigation_fix`]). While the agent is blind to a silent
//! teammate ([`Agent::blind_to`]) it queries with its measurement, and its
//! collection also waits for the answers.
//!
//! # Errors and events
//!
//! A poll's outcomes (a bad frame, a phase event or error, a refused send) are
//! queued and returned one per call, so none is lost: `Err` reports one problem
//! (a bad sensor reply, a bad frame, a full transmitter, an agent rejecting a
//! peer's message, ...) and never means the vehicle stopped; the next poll carries
//! on. Every outcome is logged through defmt with the `defmt` feature.
//!
//! # Memory
//!
//! The [`Agent`] (tens of KB) is borrowed, not owned: build it in place wherever it
//! fits (a `static` cell, a big stack, a `Box` on the host) and lend it with
//! `&mut`. The vehicle itself is small (its drivers, [`HOLD`] messages and a few
//! words), so it can live on the stack or in a static too.
//!
//! # Example: two vehicles on one MCU
//!
//! Simulated sensors and plants, the real drivers, the in-memory bus:
//!
//! ```
//! use core::cell::Cell;
//! use cosearch_config::{paper, paper_agent_config};
//! use cosearch_core::agent::{Agent, AgentConfig, Strategy};
//! use cosearch_core::planner::PlannerConfig;
//! use cosearch_core::vehicle::Kinematics;
//! use cosearch_core::BearingSensor;
//! use cosearch_firmware::link::link_buffer_len;
//! use cosearch_firmware::sim::{SimBearing, SimPlant};
//! use cosearch_firmware::{Bus, CellClock, RuntimeConfig, SerialBearing, SerialLink, Vehicle};
//!
//! let dynamics = paper::PARAMS.dynamics().unwrap();
//! let sensor = paper::PARAMS.sensor().unwrap();
//! // The paper's vehicles, small (N = 100, Q = 32), waiting 10 ticks for a peer.
//! let config = |id: u8| {
//!     let paper = paper_agent_config(id.into(), 2, Strategy::Single, 7).unwrap();
//!     AgentConfig {
//!         planner: PlannerConfig { timeout_ticks: 10, ..paper.planner },
//!         particles: 100,
//!         bins: 32,
//!         pair_bins: 32,
//!         ..paper
//!     }
//! };
//! let start = |id: usize| Kinematics { position: paper::STARTS[id].into(), velocity: [0.0; 2].into() };
//! // Agents are large: build them where they fit (here the heap; on an MCU a
//! // static cell or main's stack) and lend them to the vehicles.
//! let mut agents = [0u8, 1].map(|id| {
//!     Box::new(Agent::<BearingSensor, 100, 2, 32>::new(&config(id), sensor.clone()).unwrap())
//! });
//! let now = Cell::new(0u64);
//! let bus = Bus::<2, 1024>::new();
//! let truth = [Cell::new(start(0)), Cell::new(start(1))];
//! let runtime = RuntimeConfig { tick_ms: 1, step_period_ms: 0, join_ms: 0, ..RuntimeConfig::paper(2) };
//! let [a0, a1] = &mut agents;
//! let mut vehicles = [(0, &mut **a0), (1, &mut **a1)].map(|(i, agent)| {
//!     Vehicle::new(
//!         agent,
//!         SerialBearing::new(SimBearing::new(sensor.clone(), [30.0, 30.0], &truth[i], 7 + i as u64)),
//!         SerialLink::<_, { link_buffer_len(2) }>::new(bus.port(i).unwrap()),
//!         SimPlant::new(&truth[i], dynamics),
//!         CellClock::new(&now),
//!         runtime,
//!         // The simulated mission's key; a real team reads its own from a file.
//!         cosearch_firmware::mission::seal(2, Strategy::Single, 7),
//!     )
//!     .unwrap()
//! });
//! // The main loop: poll every vehicle, let time pass.
//! while vehicles.iter().any(|v| v.step() < 1) {
//!     for v in vehicles.iter_mut() {
//!         let _ = v.poll(); // Err reports a problem; the vehicle carries on.
//!     }
//!     now.set(now.get() + 1);
//!     assert!(now.get() < 10_000);
//! }
//! assert_eq!(truth[0].get(), vehicles[0].agent().kinematics());
//! ```
//!
//! Invariants: no blocking (every driver call is non-blocking and each poll does
//! bounded work: at most [`RX_PER_POLL`] messages, one phase step, two sends); no
//! hang (every wait has a deadline from the time base); no panic on any input;
//! the agent only ever sees calls in the order of the phases above.

mod agent;
mod phases;
mod routing;

pub use agent::TeamAgent;

use crate::bearing::{BearingError, BearingSource};
use crate::link::{Link, LinkError};
use crate::setpoint::{SetpointError, SetpointSink};
use crate::time::TimeBase;
use core::fmt;
#[cfg(doc)]
use cosearch_core::agent::Agent;
use cosearch_core::agent::{AgentError, FuseReport};
use cosearch_core::msg::Message;
use cosearch_core::seal::{Opener, Reject, Rejections, SealError, Sealer, TeamKey};
use cosearch_core::vehicle::Kinematics;
use phases::State;

/// Peer messages held for a later phase or step.
pub const HOLD: usize = 16;
/// The largest team a vehicle runs in.
pub const MAX_TEAM: usize = 8;
/// Bytes of the largest sealed frame of a team of [`MAX_TEAM`].
const SEALED_MAX: usize = cosearch_core::seal::max_sealed_len(MAX_TEAM);
/// Most link messages taken per poll.
pub const RX_PER_POLL: usize = 8;
/// Outcomes one poll can queue: an error per frame received, a phase outcome and
/// the errors around it (a failed agent call, a held message rejected), a send
/// error.
const OUTCOMES: usize = RX_PER_POLL + 8;

/// Timing and retry parameters of the runtime.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct RuntimeConfig {
    /// Team size (the agent's); the vehicle waits for `team - 1` peers.
    pub team: usize,
    /// Length of one planner tick, ms (>= 1); planner timeouts are in ticks.
    pub tick_ms: u64,
    /// Earliest start of a step after the previous step's start, ms (the control
    /// period dt; 0: start as soon as the last step is done).
    pub step_period_ms: u64,
    /// Wait for one bearing reply, ms.
    pub sensor_timeout_ms: u64,
    /// Bearing requests per step before giving up the own measurement (>= 1).
    pub sensor_attempts: u8,
    /// Wait for peers' measurements after the own one, ms.
    pub collect_timeout_ms: u64,
    /// Planning budget from its start, ms; then `Agent::control` is flown (braking unless confirmed).
    pub plan_timeout_ms: u64,
    /// Setpoint writes per step before advancing regardless (>= 1).
    pub setpoint_attempts: u8,
    /// Listening before the first step, ms: a vehicle that restarts mid-mission
    /// hears its team's step first and rejoins it instead of starting at 0.
    pub join_ms: u64,
}

impl RuntimeConfig {
    /// The defaults for the paper's dt = 1 s: ticks of 10 ms, 50 ms per bearing
    /// request and three requests, 150 ms to collect, 600 ms to plan, three
    /// setpoint writes, two seconds of listening before the first step.
    pub const fn paper(team: usize) -> Self {
        Self {
            team,
            tick_ms: 10,
            step_period_ms: 1000,
            sensor_timeout_ms: 50,
            sensor_attempts: 3,
            collect_timeout_ms: 150,
            plan_timeout_ms: 600,
            setpoint_attempts: 3,
            join_ms: 2000,
        }
    }

    /// Timing for a simulated clock advanced one millisecond per polling round
    /// (missions and tests on one MCU or host): one planner tick per millisecond,
    /// no step period, and deadlines far beyond what a clean step needs, so every
    /// step ends by agreement and the run does not depend on how fast it computes.
    pub const fn simulated(team: usize) -> Self {
        Self {
            team,
            tick_ms: 1,
            step_period_ms: 0,
            sensor_timeout_ms: 20,
            sensor_attempts: 3,
            collect_timeout_ms: 50,
            plan_timeout_ms: 5_000,
            setpoint_attempts: 3,
            join_ms: 0,
        }
    }

    fn valid(&self, id: usize, v: usize) -> bool {
        (1..=v.min(32)).contains(&self.team)
            && id < self.team
            && self.tick_ms >= 1
            && self.sensor_attempts >= 1
            && self.setpoint_attempts >= 1
    }
}

/// How a vehicle seals its frames and opens its teammates'
/// ([`cosearch_core::seal`]).
#[derive(Debug, Clone)]
pub struct SealConfig {
    /// The team key.
    pub key: TeamKey,
    /// The team's configuration digest (`cosearch_config::Params::team_digest`).
    pub digest: u32,
    /// The frame counter at clock 0, in 10 us units: the first frame's counter
    /// is this plus the clock (100 per ms), and every later one the next. A
    /// vehicle with a wall clock puts the wall time at its clock's 0 here, so
    /// after a restart its counters resume above the old ones (while it sealed
    /// fewer than 100 frames a millisecond); a simulation puts 0.
    pub epoch: u64,
}

/// Where in the time step a vehicle is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Phase {
    /// Waiting for the step start, a bearing request or its reply.
    Sense,
    /// Waiting for peers' measurements.
    Collect,
    /// Planning (Algorithm 1).
    Plan,
    /// Writing the setpoint.
    Act,
}

/// What a poll did.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Event {
    /// Nothing changed: waiting for a device, a peer or the clock.
    Waiting,
    /// A bearing was requested.
    Requested {
        /// Time step.
        step: u32,
        /// Request number.
        seq: u32,
    },
    /// The own bearing was recorded and its measurement queued for broadcast.
    Sensed {
        /// Time step.
        step: u32,
        /// The bearing, rad.
        z: f32,
    },
    /// No valid bearing this step; a heartbeat goes out instead.
    NoMeasurement {
        /// Time step.
        step: u32,
    },
    /// The step's measurements were fused.
    Fused {
        /// Time step.
        step: u32,
        /// Teammates heard this step.
        heard: u8,
        /// Whether the collection ended by its timeout.
        timed_out: bool,
        /// What the filter did.
        report: FuseReport,
    },
    /// Planning began.
    Planning {
        /// Time step.
        step: u32,
    },
    /// The setpoint was written (or given up on) and the agent moved to the next step.
    Advanced {
        /// The step just flown.
        step: u32,
        /// The control.
        u: [f32; 2],
        /// Whether the team agreed on it (else the planning deadline passed).
        agreed: bool,
        /// Whether the setpoint reached the sink.
        written: bool,
        /// Own position after the step (the agent's model).
        position: [f32; 2],
    },
    /// Teammates were heard two or more steps ahead: the vehicle jumped to
    /// their step ([`Agent::rejoin`]).
    Rejoined {
        /// The step it left.
        from: u32,
        /// The team's step, now its own.
        to: u32,
    },
}

/// Why a poll reports a problem (the vehicle keeps going).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum VehicleError {
    /// The runtime configuration does not fit the agent (team size, id, zero ticks
    /// or attempts).
    Config,
    /// From the bearing sensor.
    Bearing(BearingError),
    /// From the link.
    Link(LinkError),
    /// From the setpoint output.
    Setpoint(SetpointError),
    /// The agent rejected a call (e.g. a peer's message from outside the team).
    Agent(AgentError),
    /// [`HOLD`] messages were already held; this one was dropped.
    Backlog,
    /// A received frame was rejected (counted in [`Vehicle::rejected`]); nothing
    /// changed.
    Rejected(Reject),
    /// A frame was not sealed; not sent.
    Seal(SealError),
    /// Teammates (bit per id) send authenticated frames of another configuration
    /// or mission: this vehicle does not fly (it brakes every step).
    ConfigMismatch(u32),
}

impl fmt::Display for VehicleError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Config => f.write_str("runtime configuration does not fit the agent"),
            Self::Bearing(e) => write!(f, "bearing: {e}"),
            Self::Link(e) => write!(f, "link: {e}"),
            Self::Setpoint(e) => write!(f, "setpoint: {e}"),
            Self::Agent(e) => write!(f, "agent: {e}"),
            Self::Backlog => f.write_str("held-message queue full; message dropped"),
            Self::Rejected(why) => write!(f, "frame rejected: {why}"),
            Self::Seal(e) => write!(f, "{e}"),
            Self::ConfigMismatch(m) => {
                write!(f, "teammates {m:#b} fly another configuration; not flying")
            }
        }
    }
}

impl core::error::Error for VehicleError {}

/// Counters since the vehicle was built.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Stats {
    /// Messages sent.
    pub sent: u32,
    /// Peer messages received.
    pub received: u32,
    /// Bad frames received.
    pub bad_frames: u32,
    /// Sends refused by the link (retried).
    pub tx_refused: u32,
    /// Bearing errors (bad replies, timeouts, port errors).
    pub bearing_errors: u32,
    /// Unsent messages replaced by newer ones.
    pub superseded: u32,
    /// Stale proposals ignored.
    pub stale: u32,
    /// Messages dropped because the hold queue was full.
    pub backlog: u32,
    /// Steps flown without an agreed plan.
    pub plan_timeouts: u32,
    /// Jumps to the team's step ([`Event::Rejoined`]).
    pub rejoins: u32,
}

/// One vehicle: an agent and its drivers (see the module docs).
///
/// `A` the agent ([`TeamAgent`], of a team of up to `V`), `B` bearing source, `L`
/// link, `C` setpoint sink, `T` time base.
pub struct Vehicle<'a, A, B, L, C, T, const V: usize> {
    agent: &'a mut A,
    bearing: B,
    link: L,
    setpoint: C,
    clock: T,
    config: RuntimeConfig,
    state: State,
    /// Earliest start of the next step's first bearing request.
    next_step_at: u64,
    /// Teammates heard this step (bit per id).
    heard: u32,
    /// The latest step each teammate was heard at when two or more steps
    /// ahead of this vehicle (0: not ahead).
    ahead: [u32; V],
    /// Whether the first step has begun (after [`RuntimeConfig::join_ms`]).
    started: bool,
    held: heapless::Deque<Message<V>, HOLD>,
    out_measurement: Option<Message<V>>,
    /// The agent's query of this step.
    out_query: Option<Message<V>>,
    /// The teammates asked about this step (bit per id): one answer, built
    /// when sent, covers every query heard.
    answer_about: u32,
    out_proposal: Option<Message<V>>,
    /// The latest navigation fix not yet flown from: the own state at a rejoin.
    nav_fix: Option<Kinematics>,
    outcomes: heapless::Deque<Result<Event, VehicleError>, OUTCOMES>,
    stats: Stats,
    sealer: Sealer,
    opener: Opener<V>,
    epoch: u64,
}

/// The bit of vehicle `id` in a team mask (0 outside 32).
pub(super) fn bit(id: usize) -> u32 {
    u32::try_from(id)
        .ok()
        .and_then(|i| 1u32.checked_shl(i))
        .unwrap_or(0)
}

impl<'a, A, B, L, C, T, const V: usize> Vehicle<'a, A, B, L, C, T, V>
where
    A: TeamAgent<V>,
    B: BearingSource,
    L: Link,
    C: SetpointSink,
    T: TimeBase,
{
    /// A vehicle flying `agent` (at whatever step it is) with these drivers,
    /// its frames sealed by `seal`. `Err(Config)` if `config` does not fit (team
    /// outside `1..=V`, the agent's id outside the team, zero `tick_ms` or
    /// attempts).
    pub fn new(
        agent: &'a mut A,
        bearing: B,
        link: L,
        setpoint: C,
        clock: T,
        config: RuntimeConfig,
        seal: SealConfig,
    ) -> Result<Self, VehicleError> {
        const { assert!(V <= MAX_TEAM, "a vehicle's team is at most MAX_TEAM") };
        let id = u8::try_from(agent.id()).map_err(|_| VehicleError::Config)?;
        if !config.valid(agent.id(), V) {
            return Err(VehicleError::Config);
        }
        let SealConfig { key, digest, epoch } = seal;
        Ok(Self {
            sealer: Sealer::new(key.clone(), id, digest),
            opener: Opener::new(key, id, config.team, digest),
            epoch,
            agent,
            bearing,
            link,
            setpoint,
            clock,
            config,
            state: State::Sense {
                request: None,
                attempts: 0,
            },
            next_step_at: 0,
            heard: 0,
            ahead: [0; V],
            started: false,
            held: heapless::Deque::new(),
            out_measurement: None,
            out_query: None,
            answer_about: 0,
            out_proposal: None,
            nav_fix: None,
            outcomes: heapless::Deque::new(),
            stats: Stats::default(),
        })
    }

    /// Does the next bounded piece of work (see the module docs). `Err` reports a
    /// problem; the vehicle carries on with the next call either way.
    pub fn poll(&mut self) -> Result<Event, VehicleError> {
        if let Some(o) = self.outcomes.pop_front() {
            return o;
        }
        let now = self.clock.now_ms();
        let tick = now / self.config.tick_ms.max(1);
        self.drain(tick);
        let before = self.state.phase();
        let r = self.step_phase(now, tick);
        if !matches!(r, Ok(Event::Waiting)) {
            self.report(r);
        }
        let after = self.state.phase();
        if before != after {
            log_info!(
                "vehicle {} step {}: {} -> {}",
                self.agent.id(),
                self.agent.step(),
                before,
                after
            );
        }
        if let Err(e) = self.flush() {
            self.report(Err(e));
        }
        self.outcomes.pop_front().unwrap_or(Ok(Event::Waiting))
    }

    /// Received frames rejected so far, per reason.
    pub fn rejected(&self) -> &Rejections {
        self.opener.rejected()
    }

    /// The current phase.
    pub fn phase(&self) -> Phase {
        self.state.phase()
    }

    /// The current time step (the agent's).
    pub fn step(&self) -> u32 {
        self.agent.step()
    }

    /// Own id.
    pub fn id(&self) -> usize {
        self.agent.id()
    }

    /// The agent.
    pub fn agent(&self) -> &A {
        &*self.agent
    }

    /// The agent, e.g. to feed it a navigation solution
    /// ([`Agent::set_kinematics`]) between steps.
    pub fn agent_mut(&mut self) -> &mut A {
        &mut *self.agent
    }

    /// Gives the vehicle where its plant is now (a navigation solution, e.g.
    /// read when its computer booted). Until the vehicle flies a step, the
    /// latest fix replaces the model's state at a rejoin, which otherwise
    /// brakes through the skipped steps ([`Agent::rejoin`]): a computer that
    /// restarts while its plant still moves plans from where the plant is. A
    /// fix the agent refuses then is reported, and the braked model kept.
    pub fn set_navigation_fix(&mut self, k: Kinematics) {
        self.nav_fix = Some(k);
    }

    /// The configuration.
    pub fn config(&self) -> &RuntimeConfig {
        &self.config
    }

    /// Counters.
    pub fn stats(&self) -> Stats {
        self.stats
    }

    /// The bearing source.
    pub fn bearing_mut(&mut self) -> &mut B {
        &mut self.bearing
    }

    /// The link.
    pub fn link_mut(&mut self) -> &mut L {
        &mut self.link
    }

    /// The setpoint sink.
    pub fn setpoint_mut(&mut self) -> &mut C {
        &mut self.setpoint
    }

    /// The time base.
    pub fn clock_mut(&mut self) -> &mut T {
        &mut self.clock
    }

    /// Gives the drivers back (the agent's borrow ends).
    pub fn release(self) -> (B, L, C, T) {
        (self.bearing, self.link, self.setpoint, self.clock)
    }

    pub(super) fn report(&mut self, o: Result<Event, VehicleError>) {
        match &o {
            Err(e) => log_warn!("vehicle {}: {}", self.agent.id(), e),
            Ok(ev) => log_info!("vehicle {}: {}", self.agent.id(), ev),
        }
        // Capacity covers every outcome one poll makes; were it full, the counters
        // still hold the error.
        let _ = self.outcomes.push_back(o);
    }
}

impl<A: TeamAgent<V>, B, L, C, T, const V: usize> fmt::Debug for Vehicle<'_, A, B, L, C, T, V> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Vehicle")
            .field("id", &self.agent.id())
            .field("step", &self.agent.step())
            .field("state", &self.state)
            .field("held", &self.held.len())
            .field("stats", &self.stats)
            .finish()
    }
}
