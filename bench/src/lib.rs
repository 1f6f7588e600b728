//! # cosearch-bench
//!
//! What one control step costs: the workloads behind `cosearch bench`, the `bench`
//! binary (host, armv7, PXA255) and the criterion benches (`benches/core.rs`).
//!
//! `no_std` and allocation-free like core: the fixtures are plain structs the
//! caller places (a `Box` on a host, a `static` on an MCU), and the caller times
//! them (the wall clock on Linux, in [`report`]), so every target runs the same
//! code.
//!
//! The workloads (the paper's parameters, `cosearch_config::paper`):
//! - MI on a fixed cloud, a Gaussian blob of std 4 m around (25, 28) on the 40 m
//!   field (a posterior part-way through a search), seen from (5, 5) and (35, 10);
//! - the filter: one bearing update plus a residual resampling;
//! - the team: the paper mission's agents ([`cosearch_config::paper_agent`]) after
//!   their first fused bearings, planning one step by Algorithm 1 over a lossless
//!   in-memory exchange, and one full step (sense, share, fuse, plan, act).
//!
//! With the `std` feature, [`report`] times them all and writes the report, and
//! [`markdown`] renders it as `BENCHMARKS.md`.
//!
//! Invariants: the MI ops leave their fixture as they found it, so repeated calls
//! time the same work; the filter update moves its cloud but not its cost; the
//! team ops change their agents (filters, planners, memos), so a caller timing
//! them repeatedly restores the agents from a template before each call, as
//! [`report`] does.

#![cfg_attr(not(any(test, feature = "std")), no_std)]
#![forbid(unsafe_code)]
#![deny(missing_docs)]

#[cfg(feature = "std")]
pub mod markdown;
#[cfg(feature = "std")]
pub mod report;

use core::fmt;
use cosearch_config::{paper, BuildError};
use cosearch_core::agent::AgentError;
use cosearch_core::capacity::flight;
use cosearch_core::msg::Message;
use cosearch_core::{
    BearingSensor, FilterConfig, FilterScratch, FlightAgent, Mi, MiError, MiMethod, MiScratch,
    ParticleFilter, Prior, Quadrature, Resampler, Rng, Sensor, State,
};
use nalgebra::Vector2;

/// Largest team of the team workloads.
pub const TEAM: usize = flight::TEAM;

/// The vehicle positions the MI workloads measure from.
pub const FROM: [[f32; 2]; 2] = [[5.0, 5.0], [35.0, 10.0]];

/// Why a workload could not run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BenchError {
    /// The fixture's capacity is below the size asked for.
    Capacity,
    /// Core rejected an MI evaluation (e.g. a ring too small for the pair grid).
    Mi(MiError),
    /// The filter rejected the cloud or an update.
    Filter,
    /// A team's vehicle was not built.
    Build(BuildError),
    /// An agent rejected a call.
    Agent(AgentError),
    /// Planning did not finish within its tick cap.
    Hung,
}

impl From<MiError> for BenchError {
    fn from(e: MiError) -> Self {
        Self::Mi(e)
    }
}

impl From<AgentError> for BenchError {
    fn from(e: AgentError) -> Self {
        Self::Agent(e)
    }
}

impl From<BuildError> for BenchError {
    fn from(e: BuildError) -> Self {
        Self::Build(e)
    }
}

impl fmt::Display for BenchError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Capacity => f.write_str("fixture capacity too small"),
            Self::Mi(e) => write!(f, "MI: {e}"),
            Self::Filter => f.write_str("the filter rejected the cloud or an update"),
            Self::Build(e) => write!(f, "team: {e}"),
            Self::Agent(e) => write!(f, "team: {e}"),
            Self::Hung => f.write_str("team: planning did not finish"),
        }
    }
}

/// The MI and filter workloads over up to N particles and QMAX bins.
#[derive(Debug, Clone)]
pub struct MiBench<const N: usize, const QMAX: usize, const WORK: usize> {
    sensor: BearingSensor,
    filter: ParticleFilter<N>,
    scratch: MiScratch<N, WORK>,
    filter_scratch: FilterScratch<N>,
    /// The MI's bearings of the cloud ([`MiBench::bearings_for_mi`]).
    predicted: [f32; N],
    rng: Rng,
    updates: u32,
}

impl<const N: usize, const QMAX: usize, const WORK: usize> MiBench<N, QMAX, WORK> {
    /// The paper's sensor and the benchmark cloud of `particles` particles.
    pub fn new(particles: usize) -> Result<Self, BenchError> {
        if particles > N {
            return Err(BenchError::Capacity);
        }
        let params = &paper::PARAMS;
        let sensor = params
            .sensor()
            .map_err(|e| BenchError::Build(BuildError::Param(e)))?;
        let field = params.field_domain().map_err(|_| BenchError::Filter)?;
        let prior = Prior::Gaussian {
            mean: State::<2>::new(25.0, 28.0),
            std: State::<2>::new(4.0, 4.0),
        };
        let mut rng = Rng::new(2);
        let filter =
            ParticleFilter::new(field, FilterConfig::default(), particles, &prior, &mut rng)
                .map_err(|_| BenchError::Filter)?;
        Ok(Self {
            sensor,
            filter,
            scratch: MiScratch::new(),
            filter_scratch: FilterScratch::new(),
            predicted: [0.0; N],
            rng,
            updates: 0,
        })
    }

    /// The sensor the workloads use.
    pub fn sensor(&self) -> &BearingSensor {
        &self.sensor
    }

    /// A grid of `q` bins for the paper's sensor.
    pub fn grid(&self, q: usize) -> Result<Quadrature<QMAX>, BenchError> {
        Ok(Quadrature::new(self.sensor.noise(), q)?)
    }

    /// One single-vehicle MI from [`FROM`]`[0]`.
    pub fn single(&mut self, quad: &Quadrature<QMAX>, method: MiMethod) -> Result<f32, BenchError> {
        let mi = Mi::new(&self.sensor, quad, method)?;
        Ok(mi
            .single(&self.filter, FROM[0].into(), &mut self.scratch)?
            .mi)
    }

    /// One pairwise MI from [`FROM`]; the fast path on `pair_quad`, the direct one on
    /// `quad`.
    pub fn pair(
        &mut self,
        quad: &Quadrature<QMAX>,
        pair_quad: &Quadrature<QMAX>,
        method: MiMethod,
    ) -> Result<f32, BenchError> {
        let mi = Mi::with_pair_grid(&self.sensor, quad, pair_quad, method)?;
        let (a, b) = (FROM[0].into(), FROM[1].into());
        Ok(mi.pair(&self.filter, a, b, &mut self.scratch)?.mi)
    }

    /// The floor of any MI from the particle set: the N bearing predictions alone,
    /// each the sensor's `h` (libm's `atan2f`).
    pub fn bearings(&self) -> f32 {
        let at: Vector2<f32> = FROM[0].into();
        self.filter
            .states()
            .iter()
            .map(|s| self.sensor.predict(&at, s))
            .sum()
    }

    /// The N bearings as the fast MI computes them: one pass of the sensor's
    /// polynomial arctangent over the cloud (`Sensor::predict_all_for_mi`).
    pub fn bearings_for_mi(&mut self) -> f32 {
        let at: Vector2<f32> = FROM[0].into();
        let states = self.filter.states();
        let out = &mut self.predicted[..states.len()];
        self.sensor.predict_all_for_mi(&at, states, out);
        out.iter().sum()
    }

    /// One bearing update from alternating vehicle positions, then a residual
    /// resampling; returns N_eff before resampling.
    pub fn filter_update(&mut self) -> Result<f32, BenchError> {
        let at: Vector2<f32> = FROM[(self.updates % 2) as usize].into();
        self.updates = self.updates.wrapping_add(1);
        let target = State::<2>::new(25.0, 28.0);
        let z = self.sensor.sample(&at, &target, &mut self.rng);
        let sensor = &self.sensor;
        self.filter
            .update(
                |s| sensor.log_likelihood(z, &at, s),
                &mut self.filter_scratch,
            )
            .map_err(|_| BenchError::Filter)?;
        let neff = self.filter.neff();
        self.filter
            .resample(Resampler::Residual, &mut self.rng, &mut self.filter_scratch);
        Ok(neff)
    }
}

/// Brings freshly built team agents ([`cosearch_config::paper_agent`], one team) to their
/// first planning step: each has sensed the paper's target ([`paper::TARGET`]) and
/// fused everyone's bearing. `world` draws the noise.
pub fn first_step(agents: &mut [FlightAgent], world: &mut Rng) -> Result<(), BenchError> {
    sense_share_fuse(agents, world, 0)
}

fn sense_share_fuse(
    agents: &mut [FlightAgent],
    world: &mut Rng,
    tick: u64,
) -> Result<(), BenchError> {
    let target = State::<2>::from(paper::TARGET);
    for i in 0..agents.len() {
        let at = agents[i].kinematics().position;
        let z = agents[i].sensor().sample(&at, &target, world);
        let m = agents[i].sense(z)?;
        for (j, other) in agents.iter_mut().enumerate() {
            if j != i {
                other.receive(&Message::Measurement(m), tick)?;
            }
        }
    }
    for a in agents.iter_mut() {
        a.fuse();
    }
    Ok(())
}

/// Where [`plan_team_metered`] reports the exchange's structure, so a caller with a
/// clock can tell each vehicle's share of a planning step apart from the team's.
pub trait Meter {
    /// Runs `work`: a call of agent `agent` in the current tick.
    fn agent<R>(&mut self, agent: usize, work: impl FnOnce() -> R) -> R;
    /// The current tick's calls are all made; the exchange moves on.
    fn tick(&mut self);
}

/// No meter.
impl Meter for () {
    fn agent<R>(&mut self, _: usize, work: impl FnOnce() -> R) -> R {
        work()
    }

    fn tick(&mut self) {}
}

/// Algorithm 1 for one step over a lossless exchange (each proposal reaches every
/// other agent at the next tick); returns the largest round count.
pub fn plan_team(agents: &mut [FlightAgent], tick: &mut u64) -> Result<u8, BenchError> {
    plan_team_metered(agents, tick, &mut ())
}

/// [`plan_team`], each agent's calls run through `meter`, tick by tick: within a
/// tick the agents' calls depend only on the previous tick's messages, so vehicles
/// flying their own computers would make them at the same time.
pub fn plan_team_metered(
    agents: &mut [FlightAgent],
    tick: &mut u64,
    meter: &mut impl Meter,
) -> Result<u8, BenchError> {
    let mut air: heapless::Deque<(usize, Message<TEAM>), { 4 * TEAM }> = heapless::Deque::new();
    let send = |air: &mut heapless::Deque<_, _>, from: usize, m: Option<Message<TEAM>>| {
        m.map_or(Ok(()), |m| {
            air.push_back((from, m)).map_err(|_| BenchError::Capacity)
        })
    };
    for (i, a) in agents.iter_mut().enumerate() {
        let out = meter.agent(i, || a.plan(*tick))?;
        send(&mut air, i, out)?;
    }
    meter.tick();
    // A bound far above any round cap: a hang is an error, not a long benchmark.
    for _ in 0..10_000 {
        if agents.iter().all(|a| a.is_planned()) {
            let rounds = agents.iter().map(|a| a.planner().rounds()).max();
            return Ok(rounds.unwrap_or(0));
        }
        *tick += 1;
        for _ in 0..air.len() {
            let Some((from, msg)) = air.pop_front() else {
                break;
            };
            for (to, a) in agents.iter_mut().enumerate().filter(|&(j, _)| j != from) {
                let out = meter.agent(to, || a.receive(&msg, *tick))?;
                send(&mut air, to, out)?;
            }
        }
        for (i, a) in agents.iter_mut().enumerate() {
            let out = meter.agent(i, || a.poll(*tick))?;
            send(&mut air, i, out)?;
        }
        meter.tick();
    }
    Err(BenchError::Hung)
}

/// One full step of the team: plan (Algorithm 1), act, then sense, share and fuse
/// the next bearings.
pub fn team_step(
    agents: &mut [FlightAgent],
    world: &mut Rng,
    tick: &mut u64,
) -> Result<(), BenchError> {
    plan_team(agents, tick)?;
    for a in agents.iter_mut() {
        let u = a.control().unwrap_or_else(Vector2::zeros);
        a.advance(u);
    }
    *tick += 1;
    sense_share_fuse(agents, world, *tick)
}
