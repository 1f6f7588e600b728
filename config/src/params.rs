//! The parameters every vehicle of a team is built from, in the layout of a
//! scenario file's sections (`[field]`, `[prior]`, `[sensor]`, `[dynamics]`,
//! `[filter]`, `[mi]`, `[planner]`, and the top-level `dt`), and their checks.
//!
//! Invariant: [`Params::validate`] accepts exactly the parameters that core builds
//! a vehicle from ([`Params::agent_config`](crate::Params::agent_config) cannot
//! fail on them but for the team), and its error names the key at fault.

use core::fmt;
use cosearch_core::filter::FilterError;
use cosearch_core::info::quadrature::MIN_BINS;
use cosearch_core::penalty::PenaltyError;
use cosearch_core::sensor::SensorError;
use cosearch_core::vehicle::VehicleError;
#[cfg(feature = "serde")]
use serde::Deserialize;
use serde::Serialize;

/// Everything a vehicle is built from but its id, team, strategy, seed and start.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[cfg_attr(feature = "serde", derive(Deserialize))]
#[serde(deny_unknown_fields)]
pub struct Params {
    /// Step length, seconds.
    pub dt: f32,
    /// Search field.
    pub field: Field,
    /// Prior over the target.
    pub prior: PriorSpec,
    /// Bearing sensor.
    pub sensor: SensorSpec,
    /// Dynamics bounds.
    pub dynamics: DynamicsSpec,
    /// Particle filter.
    pub filter: FilterSpec,
    /// MI quadrature.
    pub mi: MiSpec,
    /// Planner (Algorithm 1) and its optimizer.
    pub planner: PlannerSpec,
}

/// Rectangular field.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[cfg_attr(feature = "serde", derive(Deserialize))]
#[serde(deny_unknown_fields)]
pub struct Field {
    /// Lower corner, metres.
    pub lo: [f32; 2],
    /// Upper corner, metres.
    pub hi: [f32; 2],
}

impl Field {
    /// Whether `p` lies in the field, edges included.
    pub fn contains(&self, p: [f32; 2]) -> bool {
        (0..2).all(|a| p[a] >= self.lo[a] && p[a] <= self.hi[a])
    }
}

/// Prior kinds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[cfg_attr(feature = "serde", derive(Deserialize))]
#[serde(deny_unknown_fields, tag = "kind", rename_all = "kebab-case")]
pub enum PriorSpec {
    /// Uniform over the field.
    Uniform,
    /// Gaussian with per-axis std (folded into the field).
    Gaussian {
        /// Mean.
        mean: [f32; 2],
        /// Per-axis standard deviation.
        std: [f32; 2],
    },
}

/// Sensor models: two bearing noise models and range-only sensing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[cfg_attr(feature = "serde", derive(Deserialize))]
#[serde(rename_all = "kebab-case")]
pub enum SensorModel {
    /// The paper's bounded modified Gaussian (Eq. 29).
    Bounded,
    /// Wrapped Gaussian with outlier weight.
    Wrapped,
    /// Range-only with a maximum range (core `RangeSensor`); its parameters are
    /// the `[sensor.range]` table.
    Range,
}

/// The sensor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[cfg_attr(feature = "serde", derive(Deserialize))]
#[serde(deny_unknown_fields)]
pub struct SensorSpec {
    /// Noise model.
    pub model: SensorModel,
    /// Noise standard deviation: radians for bearings; metres for range, or
    /// the relative error on `range.scale = "log"`.
    pub sigma: f32,
    /// Outlier weight (wrapped model only; 0 for the others).
    pub outlier: f32,
    /// The range sensor's parameters (model `"range"` only).
    #[cfg_attr(feature = "serde", serde(default))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub range: Option<RangeSpec>,
}

/// How a range sensor's noise scales.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[cfg_attr(feature = "serde", derive(Deserialize))]
#[serde(rename_all = "kebab-case")]
pub enum RangeScaleName {
    /// `sigma` metres at any distance.
    Metres,
    /// Proportional to distance: readings are `ln` of metres.
    Log,
}

/// A range sensor's parameters beyond its `sigma`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[cfg_attr(feature = "serde", derive(Deserialize))]
#[serde(deny_unknown_fields)]
pub struct RangeSpec {
    /// Noise scale.
    pub scale: RangeScaleName,
    /// Largest slant range that returns, metres.
    pub max_range: f32,
    /// Flight height above the target's surface, metres.
    pub altitude: f32,
    /// Probability a return within range is missed.
    pub miss: f32,
}

/// Dynamics bounds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[cfg_attr(feature = "serde", derive(Deserialize))]
#[serde(deny_unknown_fields)]
pub struct DynamicsSpec {
    /// Per-axis control bound.
    pub u_max: f32,
    /// Per-axis speed bound.
    pub v_max: f32,
}

/// Resampling schemes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[cfg_attr(feature = "serde", derive(Deserialize))]
#[serde(rename_all = "kebab-case")]
pub enum ResamplerName {
    /// Residual (the paper's).
    Residual,
    /// Systematic.
    Systematic,
}

/// Particle filter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[cfg_attr(feature = "serde", derive(Deserialize))]
#[serde(deny_unknown_fields)]
pub struct FilterSpec {
    /// Particles N.
    pub particles: usize,
    /// Resampling scheme.
    pub resampler: ResamplerName,
    /// Resample when Neff < fraction * N.
    pub neff_fraction: f32,
    /// Gordon roughening K.
    pub roughening: f32,
    /// Whether each vehicle runs the consistency monitor over what it fuses
    /// (on when absent).
    #[serde(default = "monitor_on")]
    pub monitor: bool,
}

#[cfg(feature = "serde")]
fn monitor_on() -> bool {
    true
}

/// MI paths.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[cfg_attr(feature = "serde", derive(Deserialize))]
#[serde(rename_all = "kebab-case")]
pub enum MethodName {
    /// Binned and convolved.
    Fast,
    /// Per particle and bin.
    Direct,
}

/// MI quadrature.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[cfg_attr(feature = "serde", derive(Deserialize))]
#[serde(deny_unknown_fields)]
pub struct MiSpec {
    /// Bins Q.
    pub bins: usize,
    /// Bins of the fast pairwise sweep.
    pub pair_bins: usize,
    /// Path.
    pub method: MethodName,
}

/// Planner.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[cfg_attr(feature = "serde", derive(Deserialize))]
#[serde(deny_unknown_fields)]
pub struct PlannerSpec {
    /// Minimum separation, metres.
    pub d_min: f32,
    /// Penalty exponent (>= 2).
    pub gamma: f32,
    /// Initial beta.
    pub beta0: f32,
    /// beta factor per round, in (0, 1).
    pub alpha: f32,
    /// Feasibility tolerance, metres.
    pub eps: f32,
    /// Settle tolerance, control units.
    pub settle: f32,
    /// Round cap of Algorithm 1.
    pub round_cap: u8,
    /// Planner ticks before a silent vehicle is skipped.
    pub timeout_ticks: u64,
    /// Coarse grid points per axis of the local optimizer.
    pub coarse: usize,
    /// Evaluation cap of one local optimization.
    pub max_evals: usize,
    /// Block-coordinate sweeps (pairwise).
    pub sweeps: usize,
    /// Bound on a vehicle's navigation error (its fix from the truth), metres;
    /// 0 for a perfect autopilot.
    #[cfg_attr(feature = "serde", serde(default))]
    #[serde(skip_serializing_if = "is_zero")]
    pub navigation_error_m: f32,
    /// Bound on a vehicle's tracking error (the truth from its setpoint on
    /// top of the navigation error), metres; 0 for a perfect autopilot.
    #[cfg_attr(feature = "serde", serde(default))]
    #[serde(skip_serializing_if = "is_zero")]
    pub tracking_error_m: f32,
}

/// Margins of 0 are left out of the digest and of written files, so a
/// perfect autopilot's team digest is what it was without them.
fn is_zero(v: &f32) -> bool {
    *v == 0.0
}

impl PlannerSpec {
    /// The separation the planner keeps between planned positions: `d_min`
    /// plus twice the margin for each vehicle's navigation and tracking
    /// error, so the true positions of any two stay `d_min` apart while each
    /// vehicle is within its bounds.
    pub fn planned_separation(&self) -> f32 {
        self.d_min + 2.0 * (self.navigation_error_m + self.tracking_error_m)
    }
}

/// Why a parameter was refused: the key and the problem.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ParamError {
    /// The key at fault, as in a scenario file (`planner.alpha`); several joined
    /// by `/` when core refused their combination.
    pub field: &'static str,
    /// What is wrong with it.
    pub problem: Problem,
}

/// What is wrong with a parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Problem {
    /// Not finite and > 0.
    NotPositive(f32),
    /// Outside its range, stated in words ("must be in (0, 1)").
    Range(&'static str),
    /// Core refused the value.
    Core(CoreError),
}

/// The error of the core constructor that refused a parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum CoreError {
    /// The field or the prior.
    Filter(FilterError),
    /// The dynamics.
    Vehicle(VehicleError),
    /// The collision penalty or the beta schedule.
    Penalty(PenaltyError),
    /// The sensor model.
    Sensor(SensorError),
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: ", self.field)?;
        match self.problem {
            Problem::NotPositive(v) => write!(f, "must be finite and > 0, got {v}"),
            Problem::Range(what) => f.write_str(what),
            Problem::Core(CoreError::Filter(e)) => write!(f, "{e}"),
            Problem::Core(CoreError::Vehicle(e)) => write!(f, "{e}"),
            Problem::Core(CoreError::Penalty(e)) => write!(f, "{e}"),
            Problem::Core(CoreError::Sensor(e)) => write!(f, "{e}"),
        }
    }
}

impl core::error::Error for ParamError {}

pub(crate) fn refuse(field: &'static str, what: &'static str) -> ParamError {
    ParamError {
        field,
        problem: Problem::Range(what),
    }
}

pub(crate) fn core_refused(field: &'static str, e: CoreError) -> ParamError {
    ParamError {
        field,
        problem: Problem::Core(e),
    }
}

fn positive(field: &'static str, v: f32) -> Result<(), ParamError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ParamError {
            field,
            problem: Problem::NotPositive(v),
        })
    }
}

fn check(ok: bool, field: &'static str, what: &'static str) -> Result<(), ParamError> {
    if ok {
        Ok(())
    } else {
        Err(refuse(field, what))
    }
}

impl Params {
    /// Checks every value, section by section, then has core build what it
    /// builds from them (dynamics, penalty, schedule, sensor), so nothing core
    /// would refuse passes. Capacity limits (particles, bins, scratch) are the
    /// caller's: they depend on what it was compiled with.
    pub fn validate(&self) -> Result<(), ParamError> {
        positive("dt", self.dt)?;
        self.check_field()?;
        self.check_prior()?;
        self.check_sensor()?;
        positive("dynamics.u_max", self.dynamics.u_max)?;
        positive("dynamics.v_max", self.dynamics.v_max)?;
        self.check_filter()?;
        self.check_mi()?;
        self.check_planner()?;
        self.dynamics()?;
        self.planner_config()?;
        self.any_sensor()?;
        Ok(())
    }

    fn check_field(&self) -> Result<(), ParamError> {
        let Field { lo, hi } = self.field;
        let ordered = (0..2).all(|a| lo[a].is_finite() && hi[a].is_finite() && lo[a] < hi[a]);
        check(ordered, "field", "need finite lo < hi on both axes")?;
        self.field_domain().map(|_| ())
    }

    fn check_prior(&self) -> Result<(), ParamError> {
        if let PriorSpec::Gaussian { mean, std } = self.prior {
            check(
                self.field.contains(mean),
                "prior.mean",
                "must be inside the field",
            )?;
            check(
                std.iter().all(|s| s.is_finite() && *s >= 0.0),
                "prior.std",
                "must be finite and >= 0",
            )?;
        }
        Ok(())
    }

    fn check_sensor(&self) -> Result<(), ParamError> {
        positive("sensor.sigma", self.sensor.sigma)?;
        let o = self.sensor.outlier;
        check(
            o.is_finite() && (0.0..1.0).contains(&o),
            "sensor.outlier",
            "must be in [0, 1)",
        )?;
        check(
            self.sensor.model == SensorModel::Wrapped || o == 0.0,
            "sensor.outlier",
            "applies to model = \"wrapped\" only",
        )?;
        let range = self.sensor.model == SensorModel::Range;
        check(
            range == self.sensor.range.is_some(),
            "sensor.range",
            "is needed by model = \"range\" and by no other",
        )
    }

    fn check_filter(&self) -> Result<(), ParamError> {
        let f = &self.filter;
        check(f.particles >= 1, "filter.particles", "must be >= 1")?;
        check(
            f.neff_fraction > 0.0 && f.neff_fraction <= 1.0,
            "filter.neff_fraction",
            "must be in (0, 1]",
        )?;
        check(
            f.roughening.is_finite() && f.roughening >= 0.0,
            "filter.roughening",
            "must be finite and >= 0",
        )
    }

    fn check_mi(&self) -> Result<(), ParamError> {
        check(self.mi.bins >= MIN_BINS, "mi.bins", "must be >= 4")?;
        check(
            self.mi.pair_bins >= MIN_BINS,
            "mi.pair_bins",
            "must be >= 4",
        )
    }

    fn check_planner(&self) -> Result<(), ParamError> {
        let p = &self.planner;
        positive("planner.d_min", p.d_min)?;
        check(
            p.navigation_error_m.is_finite() && p.navigation_error_m >= 0.0,
            "planner.navigation_error_m",
            "must be finite and >= 0",
        )?;
        check(
            p.tracking_error_m.is_finite() && p.tracking_error_m >= 0.0,
            "planner.tracking_error_m",
            "must be finite and >= 0",
        )?;
        check(
            p.gamma.is_finite() && p.gamma >= 2.0,
            "planner.gamma",
            "must be finite and >= 2",
        )?;
        positive("planner.beta0", p.beta0)?;
        check(
            p.alpha > 0.0 && p.alpha < 1.0,
            "planner.alpha",
            "must be in (0, 1)",
        )?;
        positive("planner.eps", p.eps)?;
        positive("planner.settle", p.settle)?;
        check(p.round_cap >= 1, "planner.round_cap", "must be >= 1")?;
        check(
            (1..=1000).contains(&p.timeout_ticks),
            "planner.timeout_ticks",
            "must be in 1..=1000",
        )?;
        check(
            (2..=33).contains(&p.coarse),
            "planner.coarse",
            "must be in 2..=33",
        )?;
        check(
            (1..=100_000).contains(&p.max_evals),
            "planner.max_evals",
            "must be in 1..=100000",
        )?;
        check(
            (1..=16).contains(&p.sweeps),
            "planner.sweeps",
            "must be in 1..=16",
        )
    }
}
