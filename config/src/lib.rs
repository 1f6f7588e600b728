//! # cosearch-config
//!
//! What a cosearch vehicle is built from, in one place: the parameter schema of a
//! scenario file's vehicle sections ([`Params`], with `Deserialize` behind the feature
//! `serde`), their checks, their translation into core's
//! configurations ([`Params::agent_config`]), the digest every frame of a team
//! carries ([`Params::team_digest`]), and the paper scenario itself ([`paper`]),
//! which the build script generates from `presets/paper.toml`.
//!
//! The host simulator reads scenario files into [`Params`]; the flight missions
//! and the benchmarks fly [`paper::PARAMS`] through [`paper_agent_config`]. Both
//! end in [`Params::agent_config`], so a vehicle built from the same parameters is
//! the same vehicle everywhere.
//!
//! `#![no_std]`, no allocation.

#![no_std]
#![forbid(unsafe_code)]
#![deny(missing_docs)]

mod params;

pub use params::{
    CoreError, DynamicsSpec, Field, FilterSpec, MethodName, MiSpec, ParamError, Params,
    PlannerSpec, PriorSpec, Problem, RangeScaleName, RangeSpec, ResamplerName, SensorModel,
    SensorSpec,
};

use core::fmt;
use cosearch_core::agent::{AgentConfig, AgentError, Strategy};
use cosearch_core::capacity::flight;
use cosearch_core::filter::{Domain, FilterConfig, Prior, Resampler, State};
use cosearch_core::info::MiMethod;
use cosearch_core::optimize::OptimizerConfig;
use cosearch_core::penalty::{BetaSchedule, CollisionPenalty};
use cosearch_core::planner::{Mode, PlannerConfig};
use cosearch_core::rng::{stream, stream_seed};
use cosearch_core::seal::ConfigDigest;
use cosearch_core::vehicle::{Dynamics, Kinematics};
use cosearch_core::{AnySensor, BearingSensor, FlightAgent, RangeConfig, RangeScale, RangeSensor};
use nalgebra::Vector2;
use params::{core_refused, refuse};

/// The paper scenario (Hoffmann, Waslander, Tomlin, Sec. VI, with the values it
/// leaves open), generated from `presets/paper.toml` when this crate is built.
pub mod paper {
    use crate::{
        DynamicsSpec, Field, FilterSpec, MethodName, MiSpec, Params, PlannerSpec, PriorSpec,
        ResamplerName, SensorModel, SensorSpec,
    };
    include!(concat!(env!("OUT_DIR"), "/paper.rs"));
}

/// The paper's parameters fit the flight capacity set, and its starts its team.
const PAPER_FITS_THE_FLIGHT_CAPACITY: () = assert!(
    paper::PARAMS.filter.particles <= flight::PARTICLES
        && paper::PARAMS.mi.bins <= flight::BINS
        && paper::PARAMS.mi.pair_bins <= flight::BINS
        && paper::STARTS.len() >= flight::TEAM
);

impl Params {
    /// The field as core's domain.
    pub fn field_domain(&self) -> Result<Domain<2>, ParamError> {
        Domain::new(self.field.lo, self.field.hi).map_err(|_| {
            refuse(
                "field",
                "the width hi - lo must be finite in f32 on both axes",
            )
        })
    }

    /// The dynamics over the field.
    pub fn dynamics(&self) -> Result<Dynamics, ParamError> {
        Dynamics::new(
            self.dt,
            self.dynamics.u_max,
            self.dynamics.v_max,
            self.field_domain()?,
        )
        .map_err(|e| core_refused("dt/dynamics.u_max/dynamics.v_max", CoreError::Vehicle(e)))
    }

    /// The bearing sensor (the flight missions' sensor); `Err` for a range model.
    pub fn sensor(&self) -> Result<BearingSensor, ParamError> {
        let s = &self.sensor;
        match s.model {
            SensorModel::Bounded => BearingSensor::bounded(s.sigma),
            SensorModel::Wrapped => BearingSensor::wrapped(s.sigma, s.outlier),
            SensorModel::Range => {
                return Err(refuse(
                    "sensor.model",
                    "this build flies bearing sensors only (\"bounded\" or \"wrapped\")",
                ))
            }
        }
        .map_err(|e| core_refused("sensor.sigma/sensor.outlier", CoreError::Sensor(e)))
    }

    /// The sensor, bearing or range, as the hosts fly it.
    pub fn any_sensor(&self) -> Result<AnySensor, ParamError> {
        let s = &self.sensor;
        match (s.model, s.range) {
            (SensorModel::Range, Some(r)) => RangeSensor::new(RangeConfig {
                sigma: s.sigma,
                scale: match r.scale {
                    RangeScaleName::Metres => RangeScale::Metres,
                    RangeScaleName::Log => RangeScale::Log,
                },
                max_range: r.max_range,
                altitude: r.altitude,
                miss: r.miss,
            })
            .map(AnySensor::from)
            .map_err(|e| core_refused("sensor.sigma/sensor.range", CoreError::Sensor(e))),
            (SensorModel::Range, None) => {
                Err(refuse("sensor.range", "is needed by model = \"range\""))
            }
            _ => self.sensor().map(AnySensor::from),
        }
    }

    /// The filter's configuration.
    pub fn filter_config(&self) -> FilterConfig {
        FilterConfig {
            resampler: match self.filter.resampler {
                ResamplerName::Residual => Resampler::Residual,
                ResamplerName::Systematic => Resampler::Systematic,
            },
            neff_fraction: self.filter.neff_fraction,
            roughening: self.filter.roughening,
            monitor: self.filter.monitor,
        }
    }

    /// The prior over the target.
    pub fn prior(&self) -> Prior<2> {
        match self.prior {
            PriorSpec::Uniform => Prior::Uniform {
                lo: State::<2>::from(self.field.lo),
                hi: State::<2>::from(self.field.hi),
            },
            PriorSpec::Gaussian { mean, std } => Prior::Gaussian {
                mean: State::<2>::from(mean),
                std: State::<2>::from(std),
            },
        }
    }

    /// The MI path.
    pub fn method(&self) -> MiMethod {
        match self.mi.method {
            MethodName::Fast => MiMethod::Fast,
            MethodName::Direct => MiMethod::Direct,
        }
    }

    /// The planner's configuration (its mode follows the agent's strategy).
    pub fn planner_config(&self) -> Result<PlannerConfig, ParamError> {
        let p = &self.planner;
        Ok(PlannerConfig {
            mode: Mode::Single,
            penalty: CollisionPenalty::new(p.planned_separation(), p.gamma)
                .map_err(|e| core_refused("planner.d_min/planner.gamma", CoreError::Penalty(e)))?,
            schedule: BetaSchedule::new(p.beta0, p.alpha)
                .map_err(|e| core_refused("planner.beta0/planner.alpha", CoreError::Penalty(e)))?,
            eps: p.eps,
            settle: p.settle,
            round_cap: p.round_cap,
            timeout_ticks: p.timeout_ticks,
            optimizer: OptimizerConfig {
                coarse: p.coarse,
                max_evals: p.max_evals,
                sweeps: p.sweeps,
                ..OptimizerConfig::default()
            },
        })
    }

    /// Vehicle `id` of a team of `team` flying `strategy` from `start` (at rest),
    /// its filter seeded from the mission seed `seed`: the agent's stream of it
    /// ([`stream::agent`]), the one the flight missions and the host simulator
    /// share. Every vehicle of a joint team draws stream 0's: each solves the
    /// centralized problem from its own particle set, and they agree only if
    /// those are one.
    pub fn agent_config(
        &self,
        id: usize,
        team: usize,
        strategy: Strategy,
        seed: u64,
        start: [f32; 2],
    ) -> Result<AgentConfig, ParamError> {
        let id8 = u8::try_from(id)
            .ok()
            .filter(|_| id < team)
            .ok_or(refuse("team", "the vehicle id must be below the team size"))?;
        let stream_id = if strategy == Strategy::Joint { 0 } else { id8 };
        Ok(AgentConfig {
            id: id8,
            team,
            strategy,
            dynamics: self.dynamics()?,
            planner: self.planner_config()?,
            filter: self.filter_config(),
            particles: self.filter.particles,
            prior: self.prior(),
            bins: self.mi.bins,
            pair_bins: self.mi.pair_bins,
            method: self.method(),
            seed: stream_seed(seed, stream::agent(stream_id)),
            start: Kinematics {
                position: Vector2::from(start),
                velocity: Vector2::zeros(),
            },
        })
    }
}

impl Params {
    /// The digest of a team flying these parameters ([`cosearch_core::seal`]):
    /// SHA-256 over their postcard encoding (every field, f32 by its bits), the
    /// team size, the strategy and the mission id. Vehicles that differ in any of
    /// them drop each other's frames.
    pub fn team_digest(&self, team: usize, strategy: Strategy, mission: u64) -> u32 {
        let mut digest = ConfigDigest::new();
        // Writing into a digest cannot fail; a failure would leave a digest that
        // no teammate shares, which fails safe.
        let _ = postcard::serialize_with_flavor(self, DigestFlavor(&mut digest));
        digest.update(&(team as u64).to_le_bytes());
        digest.update(&[strategy_code(strategy)]);
        digest.update(&mission.to_le_bytes());
        digest.finish()
    }
}

/// One byte per strategy, stable across builds.
fn strategy_code(s: Strategy) -> u8 {
    match s {
        Strategy::Single => 0,
        Strategy::Pairwise => 1,
        Strategy::Joint => 2,
    }
}

/// A postcard output that feeds a [`ConfigDigest`].
struct DigestFlavor<'a>(&'a mut ConfigDigest);

impl postcard::ser_flavors::Flavor for DigestFlavor<'_> {
    type Output = ();

    fn try_push(&mut self, data: u8) -> postcard::Result<()> {
        self.0.update(&[data]);
        Ok(())
    }

    fn try_extend(&mut self, data: &[u8]) -> postcard::Result<()> {
        self.0.update(data);
        Ok(())
    }

    fn finalize(self) -> postcard::Result<()> {
        Ok(())
    }
}

/// Vehicle `id` of a team of `team` in the paper scenario, starting at its preset
/// start ([`paper::STARTS`]) and seeded from `seed` ([`Params::agent_config`]).
pub fn paper_agent_config(
    id: usize,
    team: usize,
    strategy: Strategy,
    seed: u64,
) -> Result<AgentConfig, ParamError> {
    let () = PAPER_FITS_THE_FLIGHT_CAPACITY;
    let start = *paper::STARTS.get(id).ok_or(refuse(
        "team.starts",
        "the preset has no start for this vehicle",
    ))?;
    paper::PARAMS.agent_config(id, team, strategy, seed, start)
}

/// Why a paper vehicle was not built.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum BuildError {
    /// Its parameters were refused.
    Param(ParamError),
    /// The agent refused its configuration.
    Agent(AgentError),
}

impl fmt::Display for BuildError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Param(e) => write!(f, "{e}"),
            Self::Agent(e) => write!(f, "agent: {e}"),
        }
    }
}

impl core::error::Error for BuildError {}

/// Configures `agent` in place as vehicle `id` of a team of `team` in the paper
/// scenario ([`paper_agent_config`]), with the sensor it holds (the paper's is
/// `paper::PARAMS.sensor()`). An `Err` leaves it as it was ([`FlightAgent::init`]).
pub fn init_paper_agent(
    agent: &mut FlightAgent,
    id: usize,
    team: usize,
    strategy: Strategy,
    seed: u64,
) -> Result<(), BuildError> {
    let config = paper_agent_config(id, team, strategy, seed).map_err(BuildError::Param)?;
    agent.init(&config).map_err(BuildError::Agent)
}

/// Vehicle `id` of a team of `team` in the paper scenario ([`paper_agent_config`]),
/// with the flight capacity set and the paper's sensor, returned by value (about
/// 32 KB; [`init_paper_agent`] builds one where it lives).
pub fn paper_agent(
    id: usize,
    team: usize,
    strategy: Strategy,
    seed: u64,
) -> Result<FlightAgent, BuildError> {
    let sensor = paper::PARAMS.sensor().map_err(BuildError::Param)?;
    let mut agent = FlightAgent::empty(sensor);
    init_paper_agent(&mut agent, id, team, strategy, seed)?;
    Ok(agent)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_team_digest_tells_every_difference_apart() {
        let p = paper::PARAMS;
        let base = p.team_digest(4, Strategy::Pairwise, 1);
        assert_eq!(base, paper::PARAMS.team_digest(4, Strategy::Pairwise, 1));
        let mut closer = p;
        closer.planner.d_min = 0.3;
        let mut wider = p;
        wider.field.hi[0] += 1.0;
        let mut lagging = p;
        lagging.planner.tracking_error_m = 0.5;
        let others = [
            closer.team_digest(4, Strategy::Pairwise, 1),
            wider.team_digest(4, Strategy::Pairwise, 1),
            lagging.team_digest(4, Strategy::Pairwise, 1),
            p.team_digest(3, Strategy::Pairwise, 1),
            p.team_digest(4, Strategy::Single, 1),
            p.team_digest(4, Strategy::Pairwise, 2),
        ];
        for (i, d) in others.iter().enumerate() {
            assert_ne!(*d, base, "{i}");
        }
    }

    /// Navigation and tracking bounds widen the planner's separation by
    /// twice their sum; bad bounds are refused by name.
    #[test]
    fn error_bounds_widen_the_planned_separation() {
        let mut p = paper::PARAMS;
        assert_eq!(p.planner_config().unwrap().penalty.d_min(), p.planner.d_min);
        p.planner.navigation_error_m = 0.25;
        p.planner.tracking_error_m = 0.5;
        let planned = p.planner_config().unwrap().penalty.d_min();
        assert_eq!(planned, p.planner.d_min + 1.5);
        for bad in [-0.1, f32::NAN, f32::INFINITY] {
            let mut q = paper::PARAMS;
            q.planner.tracking_error_m = bad;
            assert_eq!(q.validate().unwrap_err().field, "planner.tracking_error_m");
            let mut q = paper::PARAMS;
            q.planner.navigation_error_m = bad;
            assert_eq!(
                q.validate().unwrap_err().field,
                "planner.navigation_error_m"
            );
        }
    }

    #[test]
    fn the_paper_parameters_are_valid_and_build_every_vehicle() {
        paper::PARAMS.validate().unwrap();
        for team in 1..=flight::TEAM {
            for id in 0..team {
                let c = paper_agent_config(id, team, Strategy::Pairwise, paper::SEED).unwrap();
                assert_eq!(c.start.position, Vector2::from(paper::STARTS[id]));
                assert_eq!(c.seed, stream_seed(paper::SEED, stream::agent(id as u8)));
            }
        }
        let joint = paper_agent_config(1, 2, Strategy::Joint, 5).unwrap();
        assert_eq!(joint.seed, stream_seed(5, stream::agent(0)));
    }

    #[test]
    fn a_vehicle_outside_its_team_is_refused_by_name() {
        let e = paper_agent_config(2, 2, Strategy::Single, 1).unwrap_err();
        assert_eq!(e.field, "team");
        let e = paper_agent_config(flight::TEAM, flight::TEAM + 1, Strategy::Single, 1);
        assert_eq!(e.unwrap_err().field, "team.starts");
    }

    #[test]
    fn every_refusal_names_its_key() {
        type Edit = fn(&mut Params);
        let cases: [(Edit, &str); 12] = [
            (|p| p.dt = f32::NAN, "dt"),
            (|p| p.field.hi[0] = p.field.lo[0], "field"),
            (|p| (p.field.lo[0], p.field.hi[0]) = (-3e38, 3e38), "field"),
            (|p| p.sensor.sigma = 0.0, "sensor.sigma"),
            (|p| p.sensor.sigma = 1e30, "sensor.sigma/sensor.outlier"),
            (|p| p.sensor.outlier = 0.5, "sensor.outlier"),
            (
                |p| p.dynamics.v_max = 1e30,
                "dt/dynamics.u_max/dynamics.v_max",
            ),
            (|p| p.filter.neff_fraction = 1.5, "filter.neff_fraction"),
            (|p| p.mi.pair_bins = 3, "mi.pair_bins"),
            (|p| p.planner.gamma = 1e30, "planner.d_min/planner.gamma"),
            (|p| p.planner.alpha = 1.0, "planner.alpha"),
            (|p| p.planner.sweeps = 0, "planner.sweeps"),
        ];
        for (edit, field) in cases {
            let mut p = paper::PARAMS;
            edit(&mut p);
            let e = p.validate().expect_err(field);
            assert_eq!(e.field, field, "{e}");
        }
    }
}
