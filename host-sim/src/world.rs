//! The simulated world: a true target, a team of core
//! [`Agent`](cosearch_core::agent::Agent)s, and a radio that carries their encoded
//! messages, sealed as on a vehicle ([`crate::radio`]), with loss, bursts of
//! loss, outages, duplication, hostile frames, measurement delay, delay and
//! reordering of planning frames, vehicle failure and sensor faults.
//! Deterministic from the scenario and one seed.
//!
//! One time step t follows docs/ARCHITECTURE.md, "Data flow of one time step".
//! Every live vehicle senses (truth plus noise drawn from core's sensor model, then
//! the injected faults) and broadcasts its measurement (none after a dropout). Due
//! frames are delivered, and every live vehicle fuses. Then the team plans
//! (Algorithm 1 over the radio in planner ticks, the centralized joint problem, or
//! a baseline) and moves.
//!
//! A failed vehicle stops sensing, talking and moving. The others skip it by
//! timeout, brake while they still expect it, and plan around its last known state
//! once they presume it failed (core's `LOST_AFTER`). A vehicle whose computer
//! restarts ([`crate::scenario::Restart`]) is a fresh agent from then on; while
//! it is down it neither senses nor talks and its plant brakes to rest; when it
//! is back it rejoins the team's step from its plant's state (its navigation
//! fix), asks about teammates it cannot place, and answers to such queries go
//! out before fusion, as the runtime's collection waits for them. A
//! misconfigured vehicle ([`crate::scenario::Misconfigured`]) seals with its own
//! configuration digest; every vehicle that holds a teammate's latest frame of
//! another digest brakes, as the runtime does. The separation reported is among
//! live and restarting vehicles.

use crate::radio::{rejections_json, DelayQueue, Radio};
use crate::scenario::{Scenario, SensorFaults, StrategyName, MAX_PARTICLES, MAX_TEAM};
use cosearch_core::agent::{AgentConfig, Strategy};
use cosearch_core::filter::{Prior, State};
use cosearch_core::monitor::Health;
use cosearch_core::msg::Message;
use cosearch_core::rng::{stream, stream_seed};
use cosearch_core::seal::Rejections;
use cosearch_core::vehicle::{Dynamics, Kinematics};
use cosearch_core::{AnySensor, Rng, Sensor};
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The simulator's agent: core's [`sim`](cosearch_core::capacity::sim) capacity set.
pub type SimAgent = cosearch_core::SimAgent<AnySensor>;

/// What went wrong building or running a mission.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldError(pub String);

impl std::fmt::Display for WorldError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for WorldError {}

fn werr(e: impl std::fmt::Display) -> WorldError {
    WorldError(e.to_string())
}

/// One measurement in the trace.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeasurementRecord {
    /// Vehicle.
    pub vehicle: usize,
    /// Where it measured from.
    pub from: [f32; 2],
    /// The bearing, radians; `None` for a missing or non-finite reading.
    pub z: Option<f32>,
    /// The injected sensor fault, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fault: Option<SensorFault>,
}

/// A faulty reading injected by [`SensorFaults`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SensorFault {
    /// No reading: nothing sensed or shared this step.
    Dropout,
    /// A NaN reading.
    Nan,
    /// A reading of +infinity or -infinity.
    Inf,
    /// The sensor's last reading before it froze.
    Stuck,
}

/// The reading vehicle `vehicle` reports at step `step` (1-based) when its true
/// one is `z`: the faults of `faults`, drawn from `draw` (one draw per live
/// vehicle and step, whichever faults fire), and `last`, its last real reading.
/// A bias shifts a bearing round the circle and a range sensor's returns (not
/// its "no return").
fn faulty_reading(
    faults: &SensorFaults,
    sensor: &AnySensor,
    vehicle: usize,
    step: u32,
    z: f32,
    last: Option<f32>,
    draw: f32,
) -> (Option<f32>, Option<SensorFault>) {
    let bias: f32 = faults
        .bias
        .iter()
        .filter(|b| b.vehicle == vehicle && step >= b.at_step)
        .map(|b| b.radians)
        .sum();
    let z = if bias == 0.0 || !sensor.is_return(z) {
        z
    } else if let Some(range) = sensor.as_range() {
        (z + bias).min(range.no_return())
    } else {
        cosearch_core::math::wrap_angle(z + bias)
    };
    let stuck = faults
        .stuck
        .iter()
        .any(|st| st.vehicle == vehicle && step >= st.at_step);
    if stuck {
        return match last {
            Some(old) => (Some(old), Some(SensorFault::Stuck)),
            None => (None, Some(SensorFault::Dropout)),
        };
    }
    let nan_from = faults.dropout;
    let inf_from = nan_from + faults.nan;
    let inf_to = inf_from + faults.inf;
    if draw < nan_from {
        (None, Some(SensorFault::Dropout))
    } else if draw < inf_from {
        (Some(f32::NAN), Some(SensorFault::Nan))
    } else if draw < inf_to {
        // The first half of the interval reads +inf, the second -inf.
        let sign = if draw < 0.5 * (inf_from + inf_to) {
            1.0
        } else {
            -1.0
        };
        (Some(sign * f32::INFINITY), Some(SensorFault::Inf))
    } else {
        (Some(z), None)
    }
}

/// One step of a mission, after fusing that step's measurements and moving.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    /// Step, from 1.
    pub step: u32,
    /// Vehicle positions when measuring.
    pub positions: Vec<[f32; 2]>,
    /// Vehicle velocities when measuring.
    pub velocities: Vec<[f32; 2]>,
    /// Controls applied after planning.
    pub controls: Vec<[f32; 2]>,
    /// Whether each vehicle is alive.
    pub alive: Vec<bool>,
    /// Measurements taken this step.
    pub measurements: Vec<MeasurementRecord>,
    /// Whether some vehicle's sensor returned a signal this step
    /// ([`signal_in`]). True when absent, as in traces written before the field.
    #[serde(default = "yes")]
    pub signal: bool,
    /// MMSE estimate of the lead vehicle (lowest live id).
    pub estimate: [f32; 2],
    /// Histogram entropy of the lead's posterior, nats.
    pub entropy_nats: f32,
    /// Estimate error, metres.
    pub error_m: f32,
    /// P(theta in D), D centred on the estimate: 0 while the lead's
    /// consistency monitor finds its estimate inconsistent.
    pub p_in_d: f32,
    /// Whether the lead's consistency monitor trusts its estimate.
    #[serde(default = "yes")]
    pub consistent: bool,
    /// Vehicles whose latest reading the lead found stuck (absent when none).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub stuck: Vec<usize>,
    /// Vehicles whose readings the lead sets aside (absent when none).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub suspect: Vec<usize>,
    /// Times the lead's monitor widened its filter so far (absent when none).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub widenings: u16,
    /// Most Algorithm-1 rounds any vehicle took part in.
    pub planner_rounds: u8,
    /// Smallest separation among live vehicles after moving, metres.
    pub min_separation_m: f32,
    /// Frames the vehicles rejected this step, by reason (absent when none).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub rejected_frames: BTreeMap<String, u32>,
}

fn yes() -> bool {
    true
}

/// Whether the step's `measurements` hold a signal: at least one reading taken
/// by some vehicle (a finite `z`; a dropout, NaN or infinite reading is none)
/// that `sensor` returned (a range sensor's "no return" is none).
///
/// The one place a step's [`StepRecord::signal`] is decided, for `run`'s and
/// `team`'s traces alike.
pub fn signal_in(measurements: &[MeasurementRecord], sensor: &AnySensor) -> bool {
    measurements
        .iter()
        .any(|m| m.z.is_some_and(|z| sensor.is_return(z)))
}

fn is_zero(n: &u16) -> bool {
    *n == 0
}

/// The ids whose bit is set in `mask`.
pub(crate) fn ids(mask: u32) -> Vec<usize> {
    (0..32).filter(|i| mask & (1 << i) != 0).collect()
}

/// The lead vehicle's particle set at a step, for the snapshot figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Snapshot {
    /// Step.
    pub step: u32,
    /// Particle positions.
    pub particles: Vec<[f32; 2]>,
    /// Normalized weights.
    pub weights: Vec<f32>,
}

/// A whole mission.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trace {
    /// Scenario name.
    pub scenario: String,
    /// Strategy.
    pub strategy: StrategyName,
    /// World seed.
    pub seed: u64,
    /// True target.
    pub target: [f32; 2],
    /// Start positions.
    pub starts: Vec<[f32; 2]>,
    /// Steps.
    pub steps: Vec<StepRecord>,
    /// Particle sets after fusing at the snapshot steps (1, 3, 5, 10 when present).
    pub snapshots: Vec<Snapshot>,
}

impl Trace {
    /// A trace of `s` from seed `seed` with the target at `target`, no step
    /// flown yet.
    pub fn empty(s: &Scenario, seed: u64, target: [f32; 2]) -> Self {
        Self {
            scenario: s.name.clone(),
            strategy: s.strategy,
            seed,
            target,
            starts: s.team.starts.clone(),
            steps: Vec::new(),
            snapshots: Vec::new(),
        }
    }
}

/// Steps whose particle set is kept for the Fig. 7-8 snapshots.
pub const SNAPSHOT_STEPS: [u32; 4] = [1, 3, 5, 10];

/// A frame in flight to a receiver.
struct Frame {
    to: usize,
    bytes: Vec<u8>,
}

/// Stream index of the sensor-fault draws (the radio's are in [`crate::radio`]).
const FAULT_STREAM: usize = 0x4641_554C;

/// Seed of stream `i` of the world seed (the agents' and sensors' streams are core's
/// [`stream`], the ones the flight missions draw).
fn vehicle_seed(seed: u64, i: usize) -> u64 {
    stream_seed(seed, i as u64)
}

/// Runs one mission of `s` with world seed `seed` and the target at `target`.
pub fn run_mission(s: &Scenario, seed: u64, target: [f32; 2]) -> Result<Trace, WorldError> {
    fly(s, seed, target).map(|(trace, _)| trace)
}

/// [`run_mission`], with the team as it ends.
fn fly<'s>(
    s: &'s Scenario,
    seed: u64,
    target: [f32; 2],
) -> Result<(Trace, Mission<'s>), WorldError> {
    let mut mission = Mission::new(s, seed, target)?;
    let mut trace = Trace::empty(s, seed, target);
    for t in 0..s.steps {
        let before = mission.air.rejected();
        mission.restart(t)?;
        let alive = mission.alive(t);
        let kin: Vec<Kinematics> = mission.agents.iter().map(|a| a.kinematics()).collect();
        // 1-2. sense and share; 3. fuse.
        let measurements = mission.sense_and_share(t, &alive, &kin)?;
        mission.deliver(t, &alive)?;
        mission.fuse(&alive);
        let seen = mission.observe(t, &alive)?;
        trace.snapshots.extend(seen.snapshot);
        // 4. plan; 5. act.
        let (controls, rounds) = mission.plan(&alive)?;
        let min_sep = mission.act(t, &alive, &controls);
        mission.air.end_step();
        let rejected_frames = step_rejections(&before, &mission.air.rejected());
        trace.steps.push(StepRecord {
            step: t + 1,
            positions: kin.iter().map(|k| [k.position[0], k.position[1]]).collect(),
            velocities: kin.iter().map(|k| [k.velocity[0], k.velocity[1]]).collect(),
            controls: controls.iter().map(|u| [u[0], u[1]]).collect(),
            alive,
            signal: signal_in(&measurements, &mission.sensor),
            measurements,
            estimate: seen.estimate,
            entropy_nats: seen.entropy_nats,
            error_m: (Vector2::from(seen.estimate) - Vector2::from(target)).norm(),
            p_in_d: seen.p_in_d,
            consistent: seen.health.consistent,
            stuck: ids(seen.health.stuck),
            suspect: ids(seen.health.suspect),
            widenings: seen.health.widenings,
            planner_rounds: rounds,
            min_separation_m: if min_sep.is_finite() {
                min_sep
            } else {
                f32::MAX
            },
            rejected_frames,
        });
    }
    Ok((trace, mission))
}

/// The rejections between two counts, by reason, only the reasons that occurred.
fn step_rejections(before: &Rejections, after: &Rejections) -> BTreeMap<String, u32> {
    let mut d = Rejections::default();
    for (why, n) in after.iter() {
        for _ in before.get(why)..n {
            d.record(why);
        }
    }
    rejections_json(&d)
        .into_iter()
        .filter(|&(_, n)| n > 0)
        .collect()
}

/// A mission under way: the team, the world's random streams and the radio.
struct Mission<'s> {
    s: &'s Scenario,
    sensor: AnySensor,
    dynamics: Dynamics,
    target: State<2>,
    agents: Vec<Box<SimAgent>>,
    /// Each agent's configuration, for a restart.
    configs: Vec<AgentConfig>,
    /// The baselines' draws.
    world: Rng,
    /// One noise stream per sensor, as on the flight missions: a vehicle's
    /// readings do not depend on its teammates.
    sensors: Vec<Rng>,
    /// Frames sealed and opened, impairments and hostile frames. Its draws
    /// have streams of their own, so that the radio's chatter (how many frames
    /// a plan took) never shifts the sensor noise.
    air: Radio,
    fault_draws: Rng,
    last_reading: Vec<Option<f32>>,
    /// Measurement and hostile frames, due by step.
    in_flight: DelayQueue<Frame>,
    tick: u64,
    baseline: Baseline,
}

/// What the lead vehicle's filter says after the fusion of a step.
struct Seen {
    estimate: [f32; 2],
    entropy_nats: f32,
    p_in_d: f32,
    health: Health,
    snapshot: Option<Snapshot>,
}

impl<'s> Mission<'s> {
    /// The team of `s` at its starts, each knowing where the others start.
    fn new(s: &'s Scenario, seed: u64, target: [f32; 2]) -> Result<Self, WorldError> {
        s.validate().map_err(werr)?;
        let params = s.params();
        let sensor = params.any_sensor().map_err(werr)?;
        let dynamics = params.dynamics().map_err(werr)?;
        let n = s.team.starts.len();
        let core_strategy = match s.strategy {
            StrategyName::Pairwise => Strategy::Pairwise,
            StrategyName::Joint => Strategy::Joint,
            // Baselines use the agent for sensing and fusion only.
            _ => Strategy::Single,
        };
        let mut agents: Vec<Box<SimAgent>> = Vec::with_capacity(n);
        let mut configs = Vec::with_capacity(n);
        let mut digests = Vec::with_capacity(n);
        for (i, start) in s.team.starts.iter().enumerate() {
            let own = s.vehicle_params(i);
            let config = own
                .agent_config(i, n, core_strategy, seed, *start)
                .map_err(werr)?;
            digests.push(own.team_digest(n, core_strategy, seed));
            // Configured where it lives: a sim agent is too large for the stack.
            let mut config = config;
            if let Some(w) = &s.wrong_prior {
                config.prior = Prior::Gaussian {
                    mean: State::<2>::from(w.mean(target, &s.field)),
                    std: State::<2>::new(w.std, w.std),
                };
            }
            let mut agent = Box::new(SimAgent::empty(sensor.clone()));
            agent.init(&config).map_err(werr)?;
            agents.push(agent);
            configs.push(config);
        }
        for (i, a) in agents.iter_mut().enumerate() {
            for (j, start) in s.team.starts.iter().enumerate().filter(|&(j, _)| j != i) {
                let k = Kinematics {
                    position: Vector2::from(*start),
                    velocity: Vector2::zeros(),
                };
                a.set_peer(j, k).map_err(werr)?;
            }
        }
        Ok(Self {
            s,
            sensor,
            dynamics,
            target: State::<2>::from(target),
            agents,
            configs,
            world: Rng::new(seed),
            sensors: (0..n)
                .map(|i| Rng::new(stream_seed(seed, stream::sensor(i as u8))))
                .collect(),
            air: Radio::with_digests(&s.radio, &digests, seed),
            fault_draws: Rng::new(vehicle_seed(seed, FAULT_STREAM)),
            last_reading: vec![None; n],
            in_flight: DelayQueue::new(),
            tick: 0,
            baseline: Baseline::new(s, seed),
        })
    }

    /// Which vehicles fly step `t` (0-based): those not failed by its end and
    /// not down for a restart.
    fn alive(&self, t: u32) -> Vec<bool> {
        let down = self.down(t);
        (0..self.agents.len())
            .map(|i| {
                !down[i]
                    && !self
                        .s
                        .failures
                        .iter()
                        .any(|f| f.vehicle == i && t + 1 >= f.at_step)
            })
            .collect()
    }

    /// Which vehicles are down for a restart over step `t` (0-based).
    fn down(&self, t: u32) -> Vec<bool> {
        (0..self.agents.len())
            .map(|i| {
                self.s.restarts.iter().any(|r| {
                    let back = r.at_step.saturating_add(r.down_steps);
                    r.vehicle == i && (r.at_step..back).contains(&(t + 1))
                })
            })
            .collect()
    }

    /// Before step `t` (0-based): a restarting computer comes up as a fresh
    /// agent, its own state the plant's; one coming back rejoins the team's
    /// step from its plant's state (its navigation fix).
    fn restart(&mut self, t: u32) -> Result<(), WorldError> {
        for r in &self.s.restarts {
            let a = &mut self.agents[r.vehicle];
            let plant = a.kinematics();
            if r.at_step == t + 1 {
                a.init(&self.configs[r.vehicle]).map_err(werr)?;
                a.set_kinematics(plant).map_err(werr)?;
                // Its receiver's replay windows and mismatch record go too.
                self.air.restart(r.vehicle);
            }
            if r.at_step.saturating_add(r.down_steps) == t + 1 && a.step() < t {
                a.rejoin(t).map_err(werr)?;
                a.set_kinematics(plant).map_err(werr)?;
            }
        }
        Ok(())
    }

    /// Every live vehicle measures from `kin` (truth plus noise, then the injected
    /// faults) and puts its measurement on the radio.
    fn sense_and_share(
        &mut self,
        t: u32,
        alive: &[bool],
        kin: &[Kinematics],
    ) -> Result<Vec<MeasurementRecord>, WorldError> {
        let (s, n) = (self.s, self.agents.len());
        let mut measurements = Vec::new();
        for i in (0..n).filter(|&i| alive[i]) {
            let truth = self
                .sensor
                .sample(&kin[i].position, &self.target, &mut self.sensors[i]);
            let draw = self.fault_draws.uniform();
            let last = self.last_reading[i];
            let (z, fault) =
                faulty_reading(&s.sensor_faults, &self.sensor, i, t + 1, truth, last, draw);
            // The sensor's own last reading, a bias included: what it freezes on.
            if fault.is_none() {
                self.last_reading[i] = z;
            }
            measurements.push(MeasurementRecord {
                vehicle: i,
                from: [kin[i].position[0], kin[i].position[1]],
                z: z.filter(|z| z.is_finite()),
                fault,
            });
            // A missing reading is neither fused nor shared; a non-finite one is
            // shared like any other, and every filter rejects it at fusion.
            let Some(z) = z else { continue };
            let m = self.agents[i].sense(z).map_err(werr)?;
            // A vehicle blind to a silent teammate asks with its measurement.
            let query = self.agents[i].query();
            for msg in std::iter::once(Message::<MAX_TEAM>::Measurement(m)).chain(query) {
                let bytes = self.air.seal(&msg).map_err(werr)?;
                for to in (0..n).filter(|&j| j != i) {
                    for _ in 0..self.air.offer(i, to, t) {
                        let due = u64::from(t + s.radio.delay_steps);
                        self.in_flight.push(
                            due,
                            Frame {
                                to,
                                bytes: bytes.clone(),
                            },
                        );
                    }
                }
            }
        }
        for (to, bytes) in self.air.hostile(t).map_err(werr)? {
            self.in_flight.push(u64::from(t), Frame { to, bytes });
        }
        Ok(measurements)
    }

    /// Delivers the frames due at step `t` to live vehicles (in send order: all
    /// earlier ones went at their steps) and keeps the rest in flight. The
    /// sightings answering a query go out at once, and so do those they prompt,
    /// twice over: a collection waits for them.
    fn deliver(&mut self, t: u32, alive: &[bool]) -> Result<(), WorldError> {
        let n = self.agents.len();
        let mut due = self.in_flight.pop_due(u64::from(t));
        for _ in 0..3 {
            let mut answers = Vec::new();
            for f in due.into_iter().filter(|f| alive[f.to]) {
                let Some(msg) = self.air.open(f.to, &f.bytes) else {
                    continue;
                };
                match self.agents[f.to].receive(&msg, self.tick) {
                    Ok(Some(a @ Message::Sightings(_))) => answers.push((f.to, a)),
                    Ok(_) => {}
                    Err(e) => {
                        let why = e.rejection().ok_or_else(|| werr(e))?;
                        self.air.record(f.to, why);
                    }
                }
            }
            due = Vec::new();
            for (from, a) in answers {
                let bytes = self.air.seal(&a).map_err(werr)?;
                for to in (0..n).filter(|&j| j != from && alive[j]) {
                    for _ in 0..self.air.offer(from, to, t) {
                        due.push(Frame {
                            to,
                            bytes: bytes.clone(),
                        });
                    }
                }
            }
        }
        Ok(())
    }

    fn fuse(&mut self, alive: &[bool]) {
        for (a, _) in self.agents.iter_mut().zip(alive).filter(|(_, &live)| live) {
            a.fuse();
        }
    }

    /// The estimate, entropy and P(D) of the first live vehicle's filter after the
    /// fusion of step `t`, with its particles on a snapshot step.
    fn observe(&self, t: u32, alive: &[bool]) -> Result<Seen, WorldError> {
        let lead = alive.iter().position(|&live| live).unwrap_or(0);
        let agent = &self.agents[lead];
        let filter = agent.filter();
        let est = filter.position_estimate();
        let mut scratch = Box::new(cosearch_core::FilterScratch::<MAX_PARTICLES>::new());
        let loc = &self.s.localization;
        let entropy_nats = filter
            .entropy(loc.entropy_cell, &mut scratch)
            .map_err(werr)?;
        // 0 while the monitor finds the estimate inconsistent (the scenario
        // checks d_side, which the filter would refuse otherwise).
        let p_in_d = agent.p_in_d(loc.d_side);
        let snapshot = SNAPSHOT_STEPS.contains(&(t + 1)).then(|| Snapshot {
            step: t + 1,
            particles: filter.states().iter().map(|p| [p[0], p[1]]).collect(),
            weights: filter.weights().to_vec(),
        });
        Ok(Seen {
            estimate: [est[0], est[1]],
            entropy_nats,
            p_in_d,
            health: agent.health(),
            snapshot,
        })
    }

    /// Every vehicle's control of this step (zero for the failed) and the most
    /// planner rounds any took.
    fn plan(&mut self, alive: &[bool]) -> Result<(Vec<Vector2<f32>>, u8), WorldError> {
        let (s, n) = (self.s, self.agents.len());
        match s.strategy {
            StrategyName::Single | StrategyName::Pairwise => {
                plan_over_radio(&mut self.agents, alive, s, &mut self.air, &mut self.tick)
            }
            StrategyName::Joint => {
                let mut u = vec![Vector2::zeros(); n];
                for i in (0..n).filter(|&i| alive[i]) {
                    self.agents[i].plan(self.tick).map_err(werr)?;
                    u[i] = self.agents[i].control().unwrap_or_else(Vector2::zeros);
                }
                Ok((u, 0))
            }
            strategy => {
                let Self {
                    agents,
                    baseline,
                    dynamics,
                    world,
                    ..
                } = self;
                let u = (0..n)
                    .map(|i| baseline.control(strategy, i, &agents[i], dynamics, world))
                    .collect();
                Ok((u, 0))
            }
        }
    }

    /// Every live vehicle flies its control (a failed one stays where it
    /// stopped, one down for a restart brakes); returns the smallest separation
    /// among the live and restarting ones.
    fn act(&mut self, t: u32, alive: &[bool], controls: &[Vector2<f32>]) -> f32 {
        let n = self.agents.len();
        let down = self.down(t);
        for i in 0..n {
            let a = &mut self.agents[i];
            if alive[i] {
                a.advance(controls[i]);
            } else if down[i] {
                let braked = self.dynamics.step(&a.kinematics(), a.braking_control());
                // The plant's state, where the model comes from after the restart.
                let _ = a.set_kinematics(braked);
            }
        }
        let after: Vec<Vector2<f32>> = self
            .agents
            .iter()
            .map(|a| a.kinematics().position)
            .collect();
        let present = |i: usize| alive[i] || down[i];
        let mut min_sep = f32::INFINITY;
        for i in (0..n).filter(|&i| present(i)) {
            for j in (i + 1..n).filter(|&j| present(j)) {
                min_sep = min_sep.min((after[i] - after[j]).norm());
            }
        }
        min_sep
    }
}

/// Runs Algorithm 1 over the simulated radio until every live vehicle holds a
/// confirmed plan (or a tick cap); each then flies its
/// [`Agent::control`](cosearch_core::agent::Agent::control): the agreed plan if
/// it is flyable, else braking.
///
/// A frame sent in a tick is offered to each live receiver in the next tick
/// (loss, bursts, outages, duplication) and each copy is delivered then, or
/// `plan_delay_ticks` plus a jitter draw later; frames due at one tick arrive in
/// due order, ties in the order offered. Frames still in flight when the step's
/// planning ends are dropped, as the ones sent in its last tick always were.
fn plan_over_radio(
    agents: &mut [Box<SimAgent>],
    alive: &[bool],
    s: &Scenario,
    radio: &mut Radio,
    tick: &mut u64,
) -> Result<(Vec<Vector2<f32>>, u8), WorldError> {
    let n = agents.len();
    let mut air: Vec<(usize, Vec<u8>)> = Vec::new();
    let mut in_flight = DelayQueue::<Frame>::new();
    let send = |from: usize,
                msg: Option<Message<MAX_TEAM>>,
                air: &mut Vec<(usize, Vec<u8>)>,
                radio: &mut Radio|
     -> Result<(), WorldError> {
        if let Some(m) = msg {
            air.push((from, radio.seal(&m).map_err(werr)?));
        }
        Ok(())
    };
    for i in (0..n).filter(|&i| alive[i]) {
        let out = agents[i].plan(*tick).map_err(werr)?;
        send(i, out, &mut air, radio)?;
    }
    // Every round visits n vehicles, each of which may time out once, and each
    // hop may be late by the most the radio delays a planning frame.
    let step = (0..n).find(|&i| alive[i]).map_or(0, |i| agents[i].step());
    let now = s.radio.at(step);
    let late = u64::from(now.plan_delay_ticks) + u64::from(now.plan_jitter_ticks);
    let cap =
        u64::from(s.planner.round_cap) * (n as u64 + 1) * (s.planner.timeout_ticks + 1 + late) + 16;
    let start = *tick;
    while !(0..n).filter(|&i| alive[i]).all(|i| agents[i].is_planned()) && *tick - start < cap {
        *tick += 1;
        for (from, bytes) in std::mem::take(&mut air) {
            let t = agents[from].step();
            for to in (0..n).filter(|&j| j != from && alive[j]) {
                for _ in 0..radio.offer(from, to, t) {
                    let due = *tick + radio.plan_delay_ticks(t);
                    let bytes = bytes.clone();
                    in_flight.push(due, Frame { to, bytes });
                }
            }
        }
        for Frame { to, bytes } in in_flight.pop_due(*tick) {
            let Some(msg) = radio.open(to, &bytes) else {
                continue;
            };
            match agents[to].receive(&msg, *tick) {
                Ok(out) => send(to, out, &mut air, radio)?,
                Err(e) => radio.record(to, e.rejection().ok_or_else(|| werr(e))?),
            }
        }
        for i in (0..n).filter(|&i| alive[i]) {
            let out = agents[i].poll(*tick).map_err(werr)?;
            send(i, out, &mut air, radio)?;
        }
    }
    *tick += 1;
    let rounds = (0..n)
        .filter(|&i| alive[i])
        .map(|i| agents[i].planner().rounds())
        .max()
        .unwrap_or(0);
    // A vehicle holding a teammate's latest frame of another configuration
    // brakes, as the runtime does (`ConfigMismatch`).
    let u = (0..n)
        .map(|i| match (alive[i], radio.mismatched(i)) {
            (false, _) => Vector2::zeros(),
            (true, 0) => agents[i].control().unwrap_or_else(Vector2::zeros),
            (true, _) => agents[i].braking_control(),
        })
        .collect();
    Ok((u, rounds))
}

/// The baseline strategies' state.
struct Baseline {
    rng: Rng,
    waypoints: Vec<Vec<Vector2<f32>>>,
    next: Vec<usize>,
}

impl Baseline {
    fn new(s: &Scenario, seed: u64) -> Self {
        let n = s.team.starts.len();
        // Lawnmower: the field split into n vertical strips, each swept in lanes at
        // most 4 m apart, or for a range sensor at most 1.5 times its reach on the
        // ground apart: the fewest lanes that space, evenly over the field's
        // height, so every point is within half a spacing (0.75 reach) of a lane.
        let [x0, y0] = s.field.lo;
        let [x1, y1] = s.field.hi;
        let widest = s.sensor.range.map_or(4.0f32, |r| {
            1.5 * (r.max_range * r.max_range - r.altitude * r.altitude)
                .max(1.0)
                .sqrt()
        });
        let lane = (y1 - y0) / ((y1 - y0) / widest).ceil().max(1.0);
        let waypoints = (0..n)
            .map(|i| {
                let (a, b) = (
                    x0 + (x1 - x0) * i as f32 / n as f32,
                    x0 + (x1 - x0) * (i + 1) as f32 / n as f32,
                );
                let mut w = Vec::new();
                let mut y = y0 + 0.5 * lane;
                let mut left = true;
                while y < y1 {
                    let (p, q) = if left {
                        (a + 1.0, b - 1.0)
                    } else {
                        (b - 1.0, a + 1.0)
                    };
                    w.push(Vector2::new(p, y));
                    w.push(Vector2::new(q, y));
                    y += lane;
                    left = !left;
                }
                w
            })
            .collect();
        Self {
            rng: Rng::new(vehicle_seed(seed, 1000)),
            waypoints,
            next: vec![0; n],
        }
    }

    /// A PD step towards `goal` that stops there, inside the feasible box.
    fn towards(dynamics: &Dynamics, k: &Kinematics, goal: Vector2<f32>) -> Vector2<f32> {
        let dt = dynamics.dt();
        // Aim for the velocity that reaches the goal in ~3 steps, then brake.
        let want = (goal - k.position) / (3.0 * dt);
        dynamics.control_box(k).clamp((want - k.velocity) / dt)
    }

    fn control(
        &mut self,
        strategy: StrategyName,
        i: usize,
        agent: &SimAgent,
        dynamics: &Dynamics,
        _world: &mut Rng,
    ) -> Vector2<f32> {
        let k = agent.kinematics();
        let bx = dynamics.control_box(&k);
        match strategy {
            StrategyName::Stay => bx.clamp(-k.velocity / dynamics.dt()),
            StrategyName::RandomWalk => Vector2::new(
                self.rng
                    .uniform_in(bx.lo[0], bx.hi[0].max(bx.lo[0] + f32::EPSILON)),
                self.rng
                    .uniform_in(bx.lo[1], bx.hi[1].max(bx.lo[1] + f32::EPSILON)),
            ),
            StrategyName::ToEstimate => {
                Self::towards(dynamics, &k, agent.filter().position_estimate())
            }
            StrategyName::Lawnmower => {
                let w = &self.waypoints[i];
                if w.is_empty() {
                    return bx.clamp(Vector2::zeros());
                }
                if (w[self.next[i] % w.len()] - k.position).norm() < 1.5 {
                    self.next[i] += 1;
                }
                Self::towards(dynamics, &k, w[self.next[i] % w.len()])
            }
            _ => bx.clamp(Vector2::zeros()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small(preset: &str) -> Scenario {
        crate::scenario::small_preset(preset, 300, 4)
    }

    /// The lawnmower's lanes leave no point of the field further than half
    /// their spacing from a lane: 2 m for bearings, 0.75 of the range sensor's
    /// reach on the ground.
    #[test]
    fn lawnmower_lanes_cover_the_field() {
        for (preset, most) in [
            ("paper-4-lawnmower", 2.0f32),
            ("range-4-lawnmower", 0.75 * (30.0f32 * 30.0 - 4.0).sqrt()),
            ("range-2-lawnmower", 0.75 * (30.0f32 * 30.0 - 4.0).sqrt()),
        ] {
            let s = Scenario::preset(preset).unwrap();
            let b = Baseline::new(&s, 1);
            let [_, y0] = s.field.lo;
            let [_, y1] = s.field.hi;
            for k in 0..=200 {
                let y = y0 + (y1 - y0) * k as f32 / 200.0;
                let nearest = b
                    .waypoints
                    .iter()
                    .flatten()
                    .map(|w| (w[1] - y).abs())
                    .fold(f32::INFINITY, f32::min);
                assert!(
                    nearest <= most + 1e-3,
                    "{preset}: y {y} is {nearest} m from a lane"
                );
            }
        }
    }

    #[test]
    fn missions_are_deterministic_and_keep_separation() {
        for preset in ["paper-2-single", "paper-3-pairwise", "paper-2-joint"] {
            let s = small(preset);
            let a = run_mission(&s, 5, [30.0, 30.0]).unwrap();
            let b = run_mission(&s, 5, [30.0, 30.0]).unwrap();
            assert_eq!(
                serde_json::to_string(&a).unwrap(),
                serde_json::to_string(&b).unwrap(),
                "{preset}"
            );
            assert_eq!(a.steps.len(), 4);
            for st in &a.steps {
                assert!(
                    st.min_separation_m >= s.planner.d_min - s.planner.eps,
                    "{preset}: {st:?}"
                );
                assert!(st.error_m.is_finite() && st.entropy_nats.is_finite());
            }
        }
    }

    /// A vehicle restarts after a teammate died: while down its plant brakes;
    /// back, it rejoins, learns where the dead one was from the others, and
    /// flies plans again. The team keeps its separation throughout.
    #[test]
    fn a_restarted_vehicle_rejoins_and_flies_around_a_dead_teammate() {
        let mut s = crate::scenario::small_preset("paper-4-pairwise", 300, 9);
        s.failures.push(crate::scenario::Failure {
            vehicle: 3,
            at_step: 3,
        });
        s.restarts.push(crate::scenario::Restart {
            vehicle: 1,
            at_step: 5,
            down_steps: 2,
        });
        s.validate().unwrap();
        let t = run_mission(&s, 4, [30.0, 30.0]).unwrap();
        let alive1: Vec<bool> = t.steps.iter().map(|st| st.alive[1]).collect();
        assert_eq!(
            alive1,
            [true, true, true, true, false, false, true, true, true]
        );
        for st in &t.steps {
            assert!(
                st.min_separation_m >= s.planner.d_min - s.planner.eps,
                "{st:?}"
            );
        }
        // Back at step 7 at its team's step, it never heard vehicle 3 again,
        // yet knows where it was last heard: its teammates told it.
        let (_, m) = fly(&s, 4, [30.0, 30.0]).unwrap();
        let a1 = &m.agents[1];
        assert_eq!((a1.step(), a1.presumed_lost()), (9, 0b1000));
        assert_eq!((a1.unwitnessed(), a1.blind_to()), (0, 0));
        let mut bad = s.clone();
        bad.restarts[0].at_step = 1;
        assert!(bad
            .validate()
            .unwrap_err()
            .0
            .starts_with("restarts[0].at_step"));
    }

    /// One vehicle flown with another d_min: its frames and its teammates'
    /// are dropped both ways and counted, and every vehicle brakes (none flies
    /// with a teammate it cannot check), so nobody leaves its start.
    #[test]
    fn a_misconfigured_teammate_grounds_the_team() {
        let mut s = small("paper-3-pairwise");
        s.misconfigured.push(crate::scenario::Misconfigured {
            vehicle: 1,
            d_min: 0.3,
        });
        s.validate().unwrap();
        let t = run_mission(&s, 2, [30.0, 30.0]).unwrap();
        let last = t.steps.last().unwrap();
        assert_eq!(last.positions, t.steps[0].positions);
        let wrong: u32 = t
            .steps
            .iter()
            .filter_map(|st| st.rejected_frames.get("wrong_config"))
            .sum();
        assert!(wrong > 0);
        let mut bad = s.clone();
        bad.misconfigured[0].d_min = -1.0;
        assert!(bad
            .validate()
            .unwrap_err()
            .0
            .starts_with("misconfigured[0].d_min"));
    }

    /// A step has a signal when some vehicle took a reading: every step of a
    /// bearing mission, none when every reading is missing or NaN, and every
    /// step while one vehicle still reads.
    #[test]
    fn a_step_has_a_signal_when_some_vehicle_took_a_reading() {
        use crate::scenario::StuckSensor;
        use crate::summary::MissionSummary;
        let s = small("paper-2-single");
        let t = run_mission(&s, 5, [30.0, 30.0]).unwrap();
        assert!(t.steps.iter().all(|st| st.signal));
        let m = MissionSummary::of(&t, &s.localization, s.dt);
        assert_eq!(m.time_to_first_signal_s, Some(s.dt));
        let blind: [fn(&mut SensorFaults); 2] = [|f| f.dropout = 1.0, |f| f.nan = 1.0];
        for fault in blind {
            let mut b = s.clone();
            fault(&mut b.sensor_faults);
            b.validate().unwrap();
            let t = run_mission(&b, 5, [30.0, 30.0]).unwrap();
            assert!(t.steps.iter().all(|st| !st.signal), "{:?}", b.sensor_faults);
            let m = MissionSummary::of(&t, &b.localization, b.dt);
            assert_eq!(m.time_to_first_signal_s, None);
        }
        // Vehicle 0's sensor stuck before its first reading: no reading from
        // it, ever; vehicle 1's readings are the signal.
        let mut one = s.clone();
        one.sensor_faults.stuck.push(StuckSensor {
            vehicle: 0,
            at_step: 1,
        });
        let t = run_mission(&one, 5, [30.0, 30.0]).unwrap();
        for st in &t.steps {
            assert_eq!(st.measurements[0].z, None);
            assert!(st.signal);
        }
    }

    #[test]
    fn faults_do_not_stop_the_mission() {
        let mut s = small("paper-3-single");
        s.radio.loss = 0.3;
        s.radio.delay_steps = 1;
        s.failures.push(crate::scenario::Failure {
            vehicle: 1,
            at_step: 2,
        });
        let t = run_mission(&s, 9, [20.0, 25.0]).unwrap();
        assert_eq!(t.steps.len(), 4);
        assert!(!t.steps[3].alive[1] && t.steps[0].alive[1]);
        assert_eq!(
            t.steps[3].positions[1], t.steps[2].positions[1],
            "a failed vehicle stays put"
        );
        for strategy in [
            StrategyName::Lawnmower,
            StrategyName::RandomWalk,
            StrategyName::ToEstimate,
            StrategyName::Stay,
        ] {
            let mut b = small("paper-2-single");
            b.strategy = strategy;
            let t = run_mission(&b, 3, [30.0, 30.0]).unwrap();
            assert!(
                t.steps.iter().all(|s| s.error_m.is_finite()),
                "{strategy:?}"
            );
        }
    }
}
