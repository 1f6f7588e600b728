//! The vehicle runtime: one agent (core's [`Agent`], or anything else that
//! implements [`TeamAgent`]) driven by a bearing sensor, a radio link,
//! a setpoint output and a time base, as a non-blocking state machine.
//!
//! [`Vehicle::poll`] does a bounded amount of work and returns at once; call it
//! from the main loop (or a timer task) as often as you like. Each time step t
//! goes through three phases and the act (docs/ARCHITECTURE.md, "Data flow of one
//! time step" and "Flying beside an autopilot"):
//!
//! 1. [`Phase::Sense`]: wait for the step's start (`step_period_ms` after the last
//!    one), send the boundary setpoint (the last step's end) and take the first
//!    navigation fix after it as the agent's state ([`Agent::set_kinematics`];
//!    up to `nav_wait_ms`, else the model carries on), then request a bearing,
//!    wait for the reply (`sensor_timeout_ms` per request, up to
//!    `sensor_attempts` requests); a bad reply is reported and re-requested.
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
//! 4. The act: [`Agent::advance`], step t + 1, and the step's segment becomes
//!    the autopilot's setpoint stream ([`Event::Advanced`]); until then the
//!    stream flies the braking segment from the step's fix. In real time (a
//!    step period) a setpoint goes out every `stream_ms` while collecting,
//!    planning and between steps; a refused one is reported, and the stream and
//!    the next fix carry on.
//!
//! **Failsafes** ([`FailsafeReason`], checked every poll from the first step
//! on): no fix for `nav_timeout_ms`, no autopilot heartbeat for
//! `heartbeat_timeout_ms`, a fix outside the field grown by `fence_margin_m`.
//! The vehicle enters [`Phase::Failsafe`] for good: it plans nothing, drops the
//! team's frames, tells the autopilot (its heartbeat's status), holds the
//! newest fix's position (the segment's point now when the fix is older than
//! `nav_wait_ms`) or lands ([`FailsafeAction`]), and tells its team it is out:
//! a [`Message::Out`] with the step whose segment it was flying and the state
//! at that step's start, repeated every [`OUT_REPEAT_MS`].
//! A teammate that hears it reports [`Event::TeammateOut`] (once), stops
//! waiting for it at once and plans around it (`Agent::teammates_out`).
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
//! restarted mid-mission joins its team's step instead of flying step 0. The
//! next step's navigation fix replaces the model [`Agent::rejoin`] braked
//! through the skipped steps. While the agent is blind to a silent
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
//!         SimPlant::new(&truth[i]),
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
mod flight;
mod phases;
mod routing;

pub use agent::TeamAgent;
pub use phases::OUT_REPEAT_MS;

use crate::autopilot::{Autopilot, AutopilotError, Setpoint};
use crate::bearing::{BearingError, BearingSource};
use crate::link::{Link, LinkError};
use crate::time::TimeBase;
use core::fmt;
#[cfg(doc)]
use cosearch_core::agent::Agent;
use cosearch_core::agent::{AgentError, FuseReport};
use cosearch_core::msg::Message;
use cosearch_core::seal::{Opener, Reject, Rejections, SealError, Sealer, TeamKey};
use cosearch_core::vehicle::Kinematics;
use flight::Flight;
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

/// What a vehicle in a failsafe commands its autopilot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum FailsafeAction {
    /// Hold the position of the newest fix (a position setpoint at rest,
    /// streamed).
    #[default]
    Hold,
    /// Land where it is (`MAV_CMD_NAV_LAND`, repeated every second).
    Land,
}

/// Why a vehicle left its mission.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum FailsafeReason {
    /// No navigation fix for [`RuntimeConfig::nav_timeout_ms`].
    NoNavigation,
    /// No autopilot heartbeat for [`RuntimeConfig::heartbeat_timeout_ms`].
    NoHeartbeat,
    /// A fix outside the field grown by [`RuntimeConfig::fence_margin_m`].
    Geofence,
    /// The flight computer restarted during the mission and knows it (the
    /// M4F image's watchdog mark): its filter and plans are gone, so it does
    /// not rejoin ([`Vehicle::leave_mission`]). A restart that leaves no
    /// such mark rejoins as any restarted vehicle; teammates that heard it
    /// leave keep it presumed failed, so it flies no agreed plan with them.
    Restarted,
}

impl fmt::Display for FailsafeReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::NoNavigation => "no navigation solution",
            Self::NoHeartbeat => "no autopilot heartbeat",
            Self::Geofence => "outside the geofence",
            Self::Restarted => "restarted during the mission",
        })
    }
}

/// Timing and retry parameters of the runtime.
#[derive(Debug, Clone, Copy, PartialEq)]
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
    /// Listening before the first step, ms: a vehicle that restarts mid-mission
    /// hears its team's step first and rejoins it instead of starting at 0.
    pub join_ms: u64,
    /// Setpoint stream period, ms (>= 1): PX4's offboard mode leaves below
    /// 2 Hz. The stream runs only with a step period (in real time).
    pub stream_ms: u64,
    /// Wait at a step's start for the first fix after the boundary setpoint, ms.
    pub nav_wait_ms: u64,
    /// No fix for this long: failsafe, ms.
    pub nav_timeout_ms: u64,
    /// No autopilot heartbeat for this long: failsafe, ms.
    pub heartbeat_timeout_ms: u64,
    /// What a failsafe commands.
    pub failsafe: FailsafeAction,
    /// How far outside the field a fix may lie before the geofence holds the
    /// vehicle, m (>= 0).
    pub fence_margin_m: f32,
}

impl RuntimeConfig {
    /// The defaults for the paper's dt = 1 s: ticks of 10 ms, 50 ms per bearing
    /// request and three requests, 150 ms to collect, 600 ms to plan, two
    /// seconds of listening before the first step; setpoints at 20 Hz, 100 ms
    /// for the step's fix, a failsafe after a second without a fix or three
    /// without a heartbeat (MAVLink's 1 Hz), holding; a 2 m geofence margin.
    pub const fn paper(team: usize) -> Self {
        Self {
            team,
            tick_ms: 10,
            step_period_ms: 1000,
            sensor_timeout_ms: 50,
            sensor_attempts: 3,
            collect_timeout_ms: 150,
            plan_timeout_ms: 600,
            join_ms: 2000,
            stream_ms: 50,
            nav_wait_ms: 100,
            nav_timeout_ms: 1000,
            heartbeat_timeout_ms: 3000,
            failsafe: FailsafeAction::Hold,
            fence_margin_m: 2.0,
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
            join_ms: 0,
            stream_ms: 50,
            nav_wait_ms: 20,
            nav_timeout_ms: 20_000,
            heartbeat_timeout_ms: 20_000,
            failsafe: FailsafeAction::Hold,
            fence_margin_m: 2.0,
        }
    }

    fn valid(&self, id: usize, v: usize) -> bool {
        (1..=v.min(32)).contains(&self.team)
            && id < self.team
            && self.tick_ms >= 1
            && self.sensor_attempts >= 1
            && self.stream_ms >= 1
            && self.nav_timeout_ms >= 1
            && self.heartbeat_timeout_ms >= 1
            && self.fence_margin_m >= 0.0
            && self.fence_margin_m.is_finite()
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
    /// Waiting for the step start, its navigation fix, a bearing request or
    /// its reply.
    Sense,
    /// Waiting for peers' measurements.
    Collect,
    /// Planning (Algorithm 1).
    Plan,
    /// Out of the mission: holding or landing (latched).
    Failsafe,
}

/// What a poll did.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Event {
    /// Nothing changed: waiting for a device, a peer or the clock.
    Waiting,
    /// The step's navigation fix was taken.
    Navigated {
        /// Time step.
        step: u32,
        /// Whether a usable fix came (else the model carries on).
        fresh: bool,
        /// How far the fix put the vehicle from the model's prediction, m.
        offset_m: f32,
    },
    /// A failsafe took the vehicle out of the mission (latched).
    Failsafe {
        /// The step it left.
        step: u32,
        /// Why.
        reason: FailsafeReason,
    },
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
    /// The step's flight began (its first setpoint sent, or refused) and the
    /// agent moved to the next step.
    Advanced {
        /// The step just flown.
        step: u32,
        /// The control.
        u: [f32; 2],
        /// Whether the team agreed on it (else the planning deadline passed).
        agreed: bool,
        /// Whether its first setpoint reached the autopilot.
        written: bool,
        /// Own position after the step (the agent's model).
        position: [f32; 2],
    },
    /// A teammate said it left the mission ([`Message::Out`]); reported once.
    TeammateOut {
        /// The teammate.
        id: u8,
        /// The step it left.
        step: u32,
        /// Its position at that step's start.
        position: [f32; 2],
        /// Its velocity then.
        velocity: [f32; 2],
        /// Whether it lands.
        landing: bool,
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
    /// From the autopilot link.
    Autopilot(AutopilotError),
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
            Self::Autopilot(e) => write!(f, "autopilot: {e}"),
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
    /// Steps begun without a usable navigation fix (the model carried on).
    pub nav_misses: u32,
    /// Steps whose plan came after their period was over (in real time): the
    /// segment was flown late, so the vehicle's tracking error grew.
    pub late_steps: u32,
}

/// One vehicle: an agent and its drivers (see the module docs).
///
/// `A` the agent ([`TeamAgent`], of a team of up to `V`), `B` bearing source, `L`
/// link, `P` autopilot, `T` time base.
pub struct Vehicle<'a, A, B, L, P, T, const V: usize> {
    agent: &'a mut A,
    bearing: B,
    link: L,
    autopilot: P,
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
    /// The segment the autopilot flies (streamed), if any.
    flight: Option<Flight>,
    /// When the current step began, ms.
    step_start_ms: u64,
    /// The step whose segment is flown (or braked from) and the state at its
    /// start: what an out notice gives.
    segment_start: Option<(u32, Kinematics)>,
    /// When the next streamed setpoint is due, ms.
    next_stream_ms: u64,
    /// Teammates whose out notice was reported ([`Event::TeammateOut`]).
    reported_out: u32,
    /// The first poll's time: "never heard" counts from it.
    born_ms: Option<u64>,
    /// The autopilot's fix count when the geofence last looked.
    fenced_fixes: u32,
    outcomes: heapless::Deque<Result<Event, VehicleError>, OUTCOMES>,
    stats: Stats,
    sealer: Sealer,
    opener: Opener<V>,
    epoch: u64,
}

impl<'a, A, B, L, P, T, const V: usize> Vehicle<'a, A, B, L, P, T, V>
where
    A: TeamAgent<V>,
    B: BearingSource,
    L: Link,
    P: Autopilot,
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
        autopilot: P,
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
            autopilot,
            clock,
            config,
            state: State::Idle,
            next_step_at: 0,
            heard: 0,
            ahead: [0; V],
            started: false,
            held: heapless::Deque::new(),
            out_measurement: None,
            out_query: None,
            answer_about: 0,
            out_proposal: None,
            flight: None,
            step_start_ms: 0,
            segment_start: None,
            next_stream_ms: 0,
            born_ms: None,
            reported_out: 0,
            fenced_fixes: 0,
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
        if let Err(e) = self.autopilot.service(now) {
            self.report(Err(VehicleError::Autopilot(e)));
        }
        self.drain(tick);
        let before = self.state.phase();
        let r = match self.failsafe_due(now) {
            Some(why) => Ok(self.enter_failsafe(why, now)),
            None => self.step_phase(now, tick),
        };
        if !matches!(r, Ok(Event::Waiting)) {
            self.report(r);
        }
        self.stream(now);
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

    /// Leaves the mission for good now, as a failsafe for `reason` would
    /// (a vehicle that booted after a watchdog reset calls it before its
    /// first poll): the next polls hold the newest fix (or land) and send the
    /// out notice. Reported as [`Event::Failsafe`]; a vehicle already out
    /// stays as it is.
    pub fn leave_mission(&mut self, reason: FailsafeReason) {
        if !matches!(self.state, State::Failsafe { .. }) {
            let now = self.clock.now_ms();
            let e = self.enter_failsafe(reason, now);
            self.report(Ok(e));
        }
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

    /// The agent.
    pub fn agent_mut(&mut self) -> &mut A {
        &mut *self.agent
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

    /// The autopilot.
    pub fn autopilot_mut(&mut self) -> &mut P {
        &mut self.autopilot
    }

    /// The autopilot.
    pub fn autopilot(&self) -> &P {
        &self.autopilot
    }

    /// The time base.
    pub fn clock_mut(&mut self) -> &mut T {
        &mut self.clock
    }

    /// Gives the drivers back (the agent's borrow ends).
    pub fn release(self) -> (B, L, P, T) {
        (self.bearing, self.link, self.autopilot, self.clock)
    }

    /// A failsafe's reason, if one is due now: checked from the first step on
    /// (after [`RuntimeConfig::join_ms`]), once.
    fn failsafe_due(&mut self, now: u64) -> Option<FailsafeReason> {
        let born = *self.born_ms.get_or_insert(now);
        if !self.started || matches!(self.state, State::Failsafe { .. }) {
            return None;
        }
        let since = |t: Option<u64>| now.saturating_sub(t.unwrap_or(born));
        if since(self.autopilot.heartbeat_ms()) > self.config.heartbeat_timeout_ms {
            return Some(FailsafeReason::NoHeartbeat);
        }
        let fix = self.autopilot.fix();
        if since(fix.map(|f| f.received_ms)) > self.config.nav_timeout_ms {
            return Some(FailsafeReason::NoNavigation);
        }
        let fixes = self.autopilot.fixes();
        if fixes != self.fenced_fixes {
            self.fenced_fixes = fixes;
            if fix.is_some_and(|f| !self.inside_fence(&f.kinematics)) {
                return Some(FailsafeReason::Geofence);
            }
        }
        None
    }

    /// Sends the flight's setpoint when one is due: in real time (a step
    /// period), while collecting, planning and between steps; not while the
    /// step's fix and bearing are taken, so they see the step's start.
    fn stream(&mut self, now: u64) {
        let streaming = matches!(
            self.state,
            State::Idle | State::Collect { .. } | State::PlanStart | State::Planning { .. }
        );
        if !streaming || self.config.step_period_ms == 0 || now < self.next_stream_ms {
            return;
        }
        // No segment (before the first step, after a rejoin): hold where the
        // newest fix is, so the autopilot's offboard stream never lapses.
        let setpoint = match self.flight {
            Some(f) => self.setpoint_of(&f, now),
            None => match self.autopilot.fix() {
                Some(fix) => {
                    let p = fix.kinematics.position;
                    Setpoint::hold([p[0], p[1]])
                }
                None => return,
            },
        };
        self.next_stream_ms = now.saturating_add(self.config.stream_ms);
        if let Err(e) = self.autopilot.send_setpoint(setpoint, now) {
            self.report(Err(VehicleError::Autopilot(e)));
        }
    }

    /// The setpoint of flight `f` at `now`: its point then, but its end within
    /// one stream period of the next step's start. The boundary setpoint, the
    /// end too, comes next: a fix that answers any setpoint sent in that
    /// window reports the boundary's state, so the step's fix cannot be the
    /// answer to an earlier point still on its way.
    fn setpoint_of(&self, f: &Flight, now: u64) -> Setpoint {
        let soon = now < self.next_step_at
            && now.saturating_add(self.config.stream_ms) >= self.next_step_at;
        if soon {
            f.end()
        } else {
            f.at(now, self.config.step_period_ms)
        }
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

impl<A: TeamAgent<V>, B, L, P, T, const V: usize> fmt::Debug for Vehicle<'_, A, B, L, P, T, V> {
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
