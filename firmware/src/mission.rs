//! The paper's mission flown inside one program, for flight-computer images: a team
//! of [`Vehicle`]s, each with its own core agent, filter and seed, its frames
//! carried by an in-memory broadcast [`Bus`], measuring a simulated target through
//! the bearing-sensor line protocol with seeded noise drawn from core's sensor
//! model, and flying a simulated autopilot over MAVLink 2.
//!
//! The same function runs on the host, in the Cortex-M4F image under QEMU and in the
//! ARM Linux builds (armv7 and the soft-float PXA255 class); it is deterministic
//! from its seed, so all of them must print the same bits (`firmware/run.sh`
//! compares them). The parameters are the paper scenario of `presets/paper.toml`
//! ([`paper`], which `cosearch-config` generates when it is built), and every
//! vehicle is configured by [`init_paper_agent`], from the parameters the host simulator
//! builds its own from.
//!
//! Invariants: allocation-free (the caller provides the agents, which are large,
//! and configures them where they live with [`init`]);
//! the planning loop of a step ends by a tick cap; every error is returned, none
//! panics.

use crate::autopilot::{MavAutopilot, MavConfig};
use crate::bus::{Bus, BusPort};
use crate::link::{link_buffer_len, SerialLink};
use crate::runtime::{
    Event, FailsafeReason, Phase, RuntimeConfig, SealConfig, Vehicle, VehicleError,
};
use crate::sim::{Motion, Perfect, SimAutopilot, SimBearing};
use crate::time::CellClock;
use crate::SerialBearing;
use core::cell::Cell;
use cosearch_config::{init_paper_agent, paper, BuildError, ParamError};
use cosearch_core::agent::{AgentError, Strategy};
use cosearch_core::capacity::flight;
use cosearch_core::monitor::Health;
use cosearch_core::rng::{stream, stream_seed};
use cosearch_core::seal::TeamKey;
use cosearch_core::vehicle::Kinematics;
use cosearch_core::{BearingSensor, FlightAgent};
use nalgebra::Vector2;

/// The seed the flight images fly (`firmware/run.sh`): the preset's single-run
/// seed, so `cosearch run --preset paper-4-pairwise` flies the same mission.
pub const SEED: u64 = paper::SEED;

/// Largest team.
pub const TEAM: usize = flight::TEAM;

/// The simulated mission's team key: the mission runs inside one program, so
/// its key guards nothing; a real team's comes from its key file.
pub const SIMULATION_KEY: [u8; 32] = *b"cosearch simulated mission key!!";

/// How the vehicles of a simulated mission seal their frames: the
/// [`SIMULATION_KEY`], the digest of the paper's parameters for this team,
/// strategy and mission (its seed), counters from the mission clock.
pub fn seal(team: usize, strategy: Strategy, seed: u64) -> SealConfig {
    SealConfig {
        key: TeamKey::new(&SIMULATION_KEY),
        digest: paper::PARAMS.team_digest(team, strategy, seed),
        epoch: 0,
    }
}

/// One mission vehicle.
pub type MissionAgent = FlightAgent<BearingSensor>;

/// Why a mission stopped.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum MissionError {
    /// Team size outside `1..=TEAM`.
    Team,
    /// The paper's parameters were rejected (a bad preset).
    Config(ParamError),
    /// An agent rejected a call.
    Agent(AgentError),
    /// A vehicle's runtime reported a problem.
    Vehicle(VehicleError),
    /// The mission did not finish within its polling cap.
    Hung,
}

impl From<AgentError> for MissionError {
    fn from(e: AgentError) -> Self {
        Self::Agent(e)
    }
}

/// What one step produced, as seen by vehicle 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepReport {
    /// Step, from 1.
    pub step: u32,
    /// MMSE estimate, metres.
    pub estimate: [f32; 2],
    /// Distance of the estimate from the target, metres.
    pub error_m: f32,
    /// P(target within D).
    pub p_in_d: f32,
    /// Smallest separation of the team after the step, metres.
    pub min_separation_m: f32,
    /// Most planner rounds any vehicle took.
    pub rounds: u8,
    /// What vehicle 0's consistency monitor says after the step's fusion.
    pub health: Health,
}

/// The mission's end.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    /// The last step's report.
    pub last: StepReport,
    /// Whether the target lies inside D (the square of side `paper::D_SIDE`
    /// centred on the last estimate): localized within D.
    pub localized: bool,
    /// Whether the last P(D) also reached the preset's threshold (the confidence
    /// the host simulator's `time_to_localize` asks for).
    pub confident: bool,
    /// Smallest separation over the whole mission, metres: after each step.
    pub min_separation_m: f32,
    /// Smallest distance of two true positions at any instant (polling
    /// round), metres.
    pub closest_m: f32,
}

/// The paper's sensor model, for [`MissionAgent::empty`]; building it fills its
/// tables (about 32 M instructions on the M4F), so build it once and clone it.
pub fn sensor() -> Result<BearingSensor, MissionError> {
    paper::PARAMS.sensor().map_err(MissionError::Config)
}

/// Configures `agent` in place as vehicle `id` of a team of `team` flying
/// `strategy`, seeded from `seed` ([`init_paper_agent`]); an `Err` leaves it as it
/// was.
pub fn init(
    agent: &mut MissionAgent,
    id: usize,
    team: usize,
    strategy: Strategy,
    seed: u64,
) -> Result<(), MissionError> {
    let () = STEPS_FIT;
    if team == 0 || team > TEAM {
        return Err(MissionError::Team);
    }
    init_paper_agent(agent, id, team, strategy, seed).map_err(|e| match e {
        BuildError::Param(e) => MissionError::Config(e),
        BuildError::Agent(e) => MissionError::Agent(e),
    })
}

/// Vehicle `id` of a team of `team` flying `strategy`, seeded from `seed`, returned
/// by value (for hosts; [`init`] builds one where it lives).
pub fn build(
    id: usize,
    team: usize,
    strategy: Strategy,
    seed: u64,
) -> Result<MissionAgent, MissionError> {
    let mut agent = MissionAgent::empty(sensor()?);
    init(&mut agent, id, team, strategy, seed)?;
    Ok(agent)
}

/// Bytes each vehicle's receive queue on the in-memory bus holds.
const BUS_CAP: usize = 2048;
/// The in-memory broadcast medium of a mission.
pub type MissionBus = Bus<TEAM, BUS_CAP>;
/// How a mission vehicle meets its simulated autopilot: MAVLink 2, system 1,
/// the field at the local origin flown 10 m up.
pub const MAV: MavConfig = MavConfig::new(10.0);

/// One mission vehicle: the agent and its drivers, a simulated bearing sensor on a
/// serial line, a framed link on the bus, a simulated perfect autopilot speaking
/// MAVLink 2 on a serial line, and the mission's shared clock.
pub type MissionVehicle<'a, M = Perfect> = Vehicle<
    'a,
    MissionAgent,
    SerialBearing<SimBearing<'a, BearingSensor>>,
    SerialLink<MissionPort<'a>, { link_buffer_len(TEAM) }>,
    MavAutopilot<SimAutopilot<'a, M>>,
    CellClock<'a>,
    TEAM,
>;
/// A vehicle's port on the mission bus.
pub type MissionPort<'a> = BusPort<'a, TEAM, BUS_CAP>;

/// A mission vehicle: `agent` flown with `runtime` on `port` (port i for the
/// vehicle in place i of [`fly`]'s slice, which is its id), its frames sealed
/// by [`seal`], a simulated bearing sensor measuring the target at `target` from
/// the true state `truth` (noise seeded from `seed` and the port), the simulated
/// autopilot moving `truth` ([`SimAutopilot`]), and the mission clock `clock` (ms). [`fly`] builds
/// every vehicle of its team so.
#[allow(clippy::too_many_arguments)]
pub fn vehicle<'a, M: Motion>(
    agent: &'a mut MissionAgent,
    port: MissionPort<'a>,
    runtime: RuntimeConfig,
    seed: u64,
    target: [f32; 2],
    truth: &'a Cell<Kinematics>,
    clock: &'a Cell<u64>,
    motion: M,
) -> Result<MissionVehicle<'a, M>, MissionError> {
    let noise = stream_seed(seed, stream::sensor(port.id() as u8));
    // The agent's model, cloned: building one fills its tables (about 32 M
    // instructions on the M4F).
    let model = agent.sensor().clone();
    let sealing = seal(runtime.team, agent.strategy(), seed);
    Vehicle::new(
        agent,
        SerialBearing::new(SimBearing::new(model, target, truth, noise)),
        SerialLink::new(port),
        MavAutopilot::new(SimAutopilot::with_motion(truth, &MAV, motion), MAV),
        CellClock::new(clock),
        runtime,
        sealing,
    )
    .map_err(MissionError::Vehicle)
}

/// What [`observe`] reads from a vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observed {
    /// MMSE estimate, metres.
    pub estimate: [f32; 2],
    /// P(target within D) as the vehicle reports it.
    pub p_in_d: f32,
    /// Planner rounds of the step.
    pub rounds: u8,
    /// What the consistency monitor says.
    pub health: Health,
}

/// What the mission reads from a vehicle after it advanced: its MMSE estimate, the
/// P(target within D) around it (0 if the filter cannot say or its consistency
/// monitor finds it inconsistent), what that monitor says, and the planner
/// rounds of the step.
pub fn observe<M: Motion>(v: &MissionVehicle<'_, M>) -> Observed {
    let est = v.agent().filter().position_estimate();
    // 0 while the consistency monitor finds the estimate inconsistent.
    let p = v.agent().p_in_d(paper::D_SIDE);
    Observed {
        estimate: [est[0], est[1]],
        p_in_d: p,
        rounds: v.agent().planner().rounds(),
        health: v.agent().health(),
    }
}

/// Polling rounds (1 ms of the mission clock each) before a mission counts as hung.
const ROUND_CAP: u64 = 100_000;

/// Flies `paper::STEPS` steps of the team in `agents` (built by [`build`] with one
/// team size and strategy) towards the target at `target`: each agent becomes a
/// [`Vehicle`] on `bus` with a simulated bearing sensor (noise seeded from `seed`
/// and the vehicle's id) and a simulated autopilot. Calls `on_step` after every step. Any
/// error a vehicle reports fails the mission (the clean mission has none).
pub fn fly(
    agents: &mut [MissionAgent],
    bus: &MissionBus,
    seed: u64,
    target: [f32; 2],
    on_step: impl FnMut(&StepReport),
) -> Result<Outcome, MissionError> {
    let n = agents.len();
    let runtime = RuntimeConfig::simulated(n.max(1));
    fly_with(
        agents,
        bus,
        seed,
        target,
        runtime,
        |_| Perfect,
        on_step,
        |_, _| {},
    )
}

/// [`fly`] with `runtime` and each vehicle's autopilot flying it with
/// `motion(id)`; every autopilot's clock ticks each polling round.
/// `inspect(id, motion)` sees each motion model at the end. The outcome's
/// `closest_m` is the smallest distance of two true positions at any round.
#[allow(clippy::too_many_arguments)]
pub fn fly_with<M: Motion>(
    agents: &mut [MissionAgent],
    bus: &MissionBus,
    seed: u64,
    target: [f32; 2],
    runtime: RuntimeConfig,
    mut motion: impl FnMut(usize) -> M,
    mut on_step: impl FnMut(&StepReport),
    mut inspect: impl FnMut(usize, &M),
) -> Result<Outcome, MissionError> {
    let n = agents.len();
    if n == 0 || n > TEAM {
        return Err(MissionError::Team);
    }
    let clock = Cell::new(0u64);
    let mut truth: [Cell<Kinematics>; TEAM] = Default::default();
    for (t, a) in truth.iter_mut().zip(agents.iter()) {
        t.set(a.kinematics());
    }
    for i in 0..n {
        for j in (0..n).filter(|&j| j != i) {
            let start = agents[j].kinematics();
            agents[i].set_peer(j, start)?;
        }
    }
    let mut vehicles: heapless::Vec<MissionVehicle<'_, M>, TEAM> = heapless::Vec::new();
    for ((i, a), t) in agents.iter_mut().enumerate().zip(truth.iter()) {
        let port = bus.port(i).ok_or(MissionError::Team)?;
        let v = vehicle(a, port, runtime, seed, target, t, &clock, motion(i))?;
        vehicles.push(v).map_err(|_| MissionError::Team)?;
    }
    // Vehicle 0's estimate and planner rounds when it finished each step.
    let mut seen: [Option<Observed>; MAX_STEPS] = [None; MAX_STEPS];
    let mut reported = 0u32;
    let mut closest = f32::INFINITY;
    let mut closest_any = f32::INFINITY;
    let mut last = None;
    let mut rounds = 0u64;
    while reported < paper::STEPS {
        rounds += 1;
        if rounds > ROUND_CAP {
            return Err(MissionError::Hung);
        }
        for (i, v) in vehicles.iter_mut().enumerate() {
            match v.poll() {
                Ok(Event::Advanced { step, .. }) if i == 0 => {
                    let slot = seen.get_mut(step as usize).ok_or(MissionError::Hung)?;
                    *slot = Some(observe(v));
                }
                Ok(_) => {}
                Err(e) => return Err(MissionError::Vehicle(e)),
            }
        }
        clock.set(clock.get() + 1);
        for v in vehicles.iter_mut() {
            v.autopilot_mut().io_mut().tick(clock.get());
        }
        for i in 0..n {
            for j in i + 1..n {
                let d = truth[i].get().position - truth[j].get().position;
                closest_any = closest_any.min(d.norm());
            }
        }
        // A step is reported once every vehicle has flown it.
        let done = vehicles.iter().map(|v| v.step()).min().unwrap_or(0);
        while reported < done.min(paper::STEPS) {
            let Some(Observed {
                estimate,
                p_in_d,
                rounds: plan_rounds,
                health,
            }) = seen[reported as usize]
            else {
                return Err(MissionError::Hung);
            };
            reported += 1;
            let mut sep = f32::INFINITY;
            for i in 0..n {
                for j in i + 1..n {
                    let d = truth[i].get().position - truth[j].get().position;
                    sep = sep.min(d.norm());
                }
            }
            closest = closest.min(sep);
            let report = StepReport {
                step: reported,
                estimate,
                error_m: (Vector2::from(estimate) - Vector2::from(target)).norm(),
                p_in_d,
                min_separation_m: sep,
                rounds: plan_rounds,
                health,
            };
            on_step(&report);
            last = Some(report);
        }
    }
    for (i, v) in vehicles.iter_mut().enumerate() {
        inspect(i, v.autopilot_mut().io_mut().motion());
    }
    let last = last.ok_or(MissionError::Hung)?;
    let half = 0.5 * paper::D_SIDE;
    let inside = (0..2).all(|a| (last.estimate[a] - target[a]).abs() <= half);
    Ok(Outcome {
        last,
        localized: inside,
        confident: last.p_in_d >= paper::P_THRESHOLD,
        min_separation_m: closest,
        closest_m: closest_any,
    })
}

/// What a vehicle did after its computer restarted mid-mission ([`recover`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Recovery {
    /// Whether it stayed out of the mission (its phase `Failsafe` at the end).
    pub out: bool,
    /// Setpoints its autopilot took, every one a hold.
    pub setpoints: u32,
    /// Frames it sent the team: its out notices.
    pub notices: u32,
    /// How far its autopilot moved it, m.
    pub moved_m: f32,
}

/// The safe state after a restart (the M4F image's watchdog reset): vehicle
/// `agent` (built afresh, [`build`]) beside a perfect autopilot that holds it
/// in state `at`, on `bus`, leaves the mission at once
/// ([`Vehicle::leave_mission`], [`FailsafeReason::Restarted`]) and is polled
/// for `ms` of the mission clock, with its real-time stream (step period 1 s):
/// it holds the autopilot's fix and tells the team it is out.
pub fn recover(
    agent: &mut MissionAgent,
    bus: &MissionBus,
    at: Kinematics,
    ms: u64,
) -> Result<Recovery, MissionError> {
    let id = agent.id();
    let runtime = RuntimeConfig {
        step_period_ms: 1000,
        ..RuntimeConfig::simulated(TEAM)
    };
    let (truth, clock) = (Cell::new(at), Cell::new(0u64));
    let port = bus.port(id).ok_or(MissionError::Team)?;
    let mut v = vehicle(
        agent,
        port,
        runtime,
        SEED,
        paper::TARGET,
        &truth,
        &clock,
        Perfect,
    )?;
    v.leave_mission(FailsafeReason::Restarted);
    for t in 1..=ms {
        match v.poll() {
            Ok(_) => {}
            Err(e) => return Err(MissionError::Vehicle(e)),
        }
        clock.set(t);
        v.autopilot_mut().io_mut().tick(t);
    }
    Ok(Recovery {
        out: v.phase() == Phase::Failsafe,
        setpoints: v.autopilot_mut().io_mut().setpoints(),
        notices: v.stats().sent,
        moved_m: (truth.get().position - at.position).norm(),
    })
}

/// Longest mission the step table holds.
const MAX_STEPS: usize = 64;
const STEPS_FIT: () = assert!(paper::STEPS as usize <= MAX_STEPS);
