//! Scenarios: every parameter of a mission, read from TOML.
//!
//! All default values live in one file, `presets/paper.toml` (the paper's scenario
//! and the values it leaves open). The presets `paper-{2,3,4}-{single,pairwise}`
//! and `paper-{2,3}-joint` are that file with the team cut to n vehicles and the
//! strategy set; the range-only presets `range-{2,4}-{single,pairwise,lawnmower}`
//! are `presets/range.toml` laid over it (one hectare, a range sensor, a small
//! multirotor's dynamics) the same way. `cosearch presets --show NAME` prints
//! one as TOML to start a custom scenario from. Unknown keys and bad values are rejected with a message
//! naming the field and the reason.
//!
//! The vehicle sections (`dt`, `[field]`, `[prior]`, `[sensor]`, `[dynamics]`,
//! `[filter]`, `[mi]`, `[planner]`) are `cosearch-config`'s [`Params`], which the
//! flight missions read from the same file; the rest describes the simulated
//! world (target, team, radio, faults) and what is reported.

use crate::input::InputError;
pub use cosearch_config::{
    DynamicsSpec, Field, FilterSpec, MethodName, MiSpec, Params, PlannerSpec, PriorSpec,
    ResamplerName, SensorModel, SensorSpec,
};
use cosearch_core::capacity::sim;
use serde::{Deserialize, Serialize};

/// The file every preset starts from.
pub const PAPER_TOML: &str = include_str!("../../presets/paper.toml");

/// The range-only presets' changes to [`PAPER_TOML`].
pub const RANGE_TOML: &str = include_str!("../../presets/range.toml");

/// Team sizes and strategies of the range-only presets.
const RANGE_PRESETS: [(usize, &str); 6] = [
    (2, "pairwise"),
    (4, "pairwise"),
    (2, "single"),
    (4, "single"),
    (2, "lawnmower"),
    (4, "lawnmower"),
];

/// Largest team the simulator runs.
pub const MAX_TEAM: usize = sim::TEAM;
/// Largest particle count the simulator runs.
pub const MAX_PARTICLES: usize = sim::PARTICLES;
/// Largest bin count the simulator runs.
pub const MAX_BINS: usize = sim::BINS;
/// MI scratch work of the agents ([`Scenario::validate`] refuses a pair grid that
/// needs more).
pub const SIM_WORK: usize = sim::WORK;

/// Name of the preset with radio loss, a vehicle failure and sensor faults on.
pub const FAULTS_PRESET: &str = "faults-4-pairwise";

/// A whole mission description.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Name, for reports.
    pub name: String,
    /// How the team chooses controls.
    pub strategy: StrategyName,
    /// Time steps T.
    pub steps: u32,
    /// Step length, seconds.
    pub dt: f32,
    /// World seed.
    pub seed: u64,
    /// Search field.
    pub field: Field,
    /// Prior over the target.
    pub prior: PriorSpec,
    /// Target placement.
    pub target: TargetSpec,
    /// Team.
    pub team: TeamSpec,
    /// Sensor model.
    pub sensor: SensorSpec,
    /// Dynamics bounds.
    pub dynamics: DynamicsSpec,
    /// Particle filter.
    pub filter: FilterSpec,
    /// MI quadrature.
    pub mi: MiSpec,
    /// Planner (Algorithm 1).
    pub planner: PlannerSpec,
    /// Localization criterion and the entropy reported.
    pub localization: LocalizationSpec,
    /// Simulated radio.
    pub radio: RadioSpec,
    /// Vehicles that fail mid-mission.
    #[serde(default)]
    pub failures: Vec<Failure>,
    /// Vehicles whose flight computer restarts mid-mission.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub restarts: Vec<Restart>,
    /// Vehicles configured unlike their team.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub misconfigured: Vec<Misconfigured>,
    /// Faulty sensor readings.
    #[serde(default)]
    pub sensor_faults: SensorFaults,
    /// A prior that excludes the truth (none by default).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wrong_prior: Option<WrongPrior>,
    /// Each vehicle's simulated autopilot in a team of processes (`cosearch
    /// team`, `cosearch world`); `run` and `batch` fly perfect ones.
    #[serde(default, skip_serializing_if = "AutopilotSim::is_perfect")]
    pub autopilot: AutopilotSim,
}

/// A simulated autopilot ([`cosearch_firmware::sim::Tracking`]): perfect (the
/// vehicle is each setpoint at once; the default) or a second-order tracking
/// controller with wind gusts and a noisy navigation solution.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AutopilotSim {
    /// `perfect` or `tracking`.
    pub kind: AutopilotKind,
    /// Position gain, 1/s^2.
    pub kp: f32,
    /// Velocity gain, 1/s.
    pub kd: f32,
    /// Acceleration limit per axis, m/s^2.
    pub accel_max: f32,
    /// Gust acceleration, uniform in +-gust per axis, m/s^2.
    pub gust: f32,
    /// How long a gust lasts, ms.
    pub gust_ms: u64,
    /// Navigation error: reported positions within this distance of the truth, m.
    pub nav_noise_m: f32,
    /// Position report period, ms.
    pub publish_ms: u64,
}

/// The kind of simulated autopilot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum AutopilotKind {
    /// Where it was told to be, at once.
    #[default]
    Perfect,
    /// A tracking controller with lag, gusts and navigation noise.
    Tracking,
}

impl Default for AutopilotSim {
    /// Perfect; the tracking parameters a small multirotor's position loop
    /// might have (critically damped at 4 rad/s), light gusts, 25 cm of
    /// navigation error, positions at 20 Hz.
    fn default() -> Self {
        Self {
            kind: AutopilotKind::Perfect,
            kp: 16.0,
            kd: 8.0,
            accel_max: 8.0,
            gust: 0.5,
            gust_ms: 500,
            nav_noise_m: 0.25,
            publish_ms: 50,
        }
    }
}

impl AutopilotSim {
    /// Whether it is the perfect autopilot (and so left out of written files).
    pub fn is_perfect(&self) -> bool {
        self.kind == AutopilotKind::Perfect
    }

    /// `Err` naming the key of a gain, limit or noise that is not finite and
    /// at least 0, or a period of 0.
    pub fn check(&self) -> Result<(), InputError> {
        let a = self;
        for (key, v) in [
            ("kp", a.kp),
            ("kd", a.kd),
            ("accel_max", a.accel_max),
            ("gust", a.gust),
            ("nav_noise_m", a.nav_noise_m),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(InputError(format!(
                    "autopilot.{key}: must be finite and at least 0, got {v}"
                )));
            }
        }
        if a.gust_ms == 0 || a.publish_ms == 0 {
            return Err(InputError(
                "autopilot.gust_ms and autopilot.publish_ms: must be at least 1".into(),
            ));
        }
        Ok(())
    }

    /// The tracking model's parameters.
    pub fn tracking(&self) -> cosearch_firmware::sim::TrackingConfig {
        cosearch_firmware::sim::TrackingConfig {
            kp: self.kp,
            kd: self.kd,
            accel_max: self.accel_max,
            gust: self.gust,
            gust_ms: self.gust_ms,
            nav_noise_m: self.nav_noise_m,
            publish_ms: self.publish_ms,
        }
    }
}

/// Where the target is.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TargetSpec {
    /// Position for a single run.
    pub position: [f32; 2],
    /// Lower corner of the batch draw.
    pub random_lo: [f32; 2],
    /// Upper corner of the batch draw.
    pub random_hi: [f32; 2],
}

/// The team.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TeamSpec {
    /// Start positions (at rest), one per vehicle.
    pub starts: Vec<[f32; 2]>,
}

/// Strategies: the paper's three and the baselines.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StrategyName {
    /// Algorithm 1, single-vehicle approximation.
    Single,
    /// Algorithm 1, pairwise approximation.
    Pairwise,
    /// Centralized exact joint MI (teams of up to 3).
    Joint,
    /// Baseline: boustrophedon sweep of the field.
    Lawnmower,
    /// Baseline: uniformly random controls.
    RandomWalk,
    /// Baseline: fly to the current MMSE estimate.
    ToEstimate,
    /// Baseline: hover where the vehicle started.
    Stay,
}

impl StrategyName {
    /// Every strategy, paper's first.
    pub const ALL: [StrategyName; 7] = [
        Self::Single,
        Self::Pairwise,
        Self::Joint,
        Self::Lawnmower,
        Self::RandomWalk,
        Self::ToEstimate,
        Self::Stay,
    ];

    /// The kebab-case name used in scenario files and preset names.
    pub fn name(self) -> &'static str {
        match self {
            Self::Single => "single",
            Self::Pairwise => "pairwise",
            Self::Joint => "joint",
            Self::Lawnmower => "lawnmower",
            Self::RandomWalk => "random-walk",
            Self::ToEstimate => "to-estimate",
            Self::Stay => "stay",
        }
    }

    /// The strategy of that name.
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.name() == name)
    }
}

/// Localization criterion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LocalizationSpec {
    /// Side of the square D around the estimate, metres.
    pub d_side: f32,
    /// P(D) at which the target counts as localized.
    pub p_threshold: f32,
    /// Entropy histogram cell side, metres.
    pub entropy_cell: f32,
}

/// Most steps a measurement frame may be late: a step carries some tens of a
/// sender's frames, and a frame overtaken by more than
/// [`cosearch_core::seal::WINDOW`] of them is refused as a replay.
pub const MAX_DELAY_STEPS: u32 = 4;

/// Simulated radio.
///
/// Steps here (outages, phases) are the frames' own steps, counted from 0 as the
/// agents count them. Every impairment past `loss`, `delay_steps` and `outages`
/// is optional, and its default leaves the radio as it was without it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RadioSpec {
    /// Probability that a frame is lost, per receiver (in the good state of a
    /// link, when `burst` is on).
    pub loss: f32,
    /// Measurement frames arrive this many steps late.
    pub delay_steps: u32,
    /// One-way links that carry nothing for a while (none by default).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub outages: Vec<Outage>,
    /// Probability that a frame that got through arrives twice.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub duplicate: f32,
    /// Frames forged with another key per step, each to every receiver.
    #[serde(default, skip_serializing_if = "is_zero_count")]
    pub forged_per_step: u32,
    /// Genuine frames of the previous step replayed per step, to every receiver.
    #[serde(default, skip_serializing_if = "is_zero_count")]
    pub replayed_per_step: u32,
    /// Bursts of loss: a Gilbert-Elliott chain per directed link (off by
    /// default).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub burst: Option<Burst>,
    /// Every frame through the multi-process team's relay
    /// ([`crate::relay`]) arrives this many milliseconds late. The in-process
    /// simulator has no milliseconds and ignores it (its planning frames have
    /// `plan_delay_ticks`).
    #[serde(default, skip_serializing_if = "is_zero_count")]
    pub delay_ms: u32,
    /// Each frame through the relay is late by a further uniform draw in
    /// `0..=jitter_ms` milliseconds, so frames reorder. Ignored in process.
    #[serde(default, skip_serializing_if = "is_zero_count")]
    pub jitter_ms: u32,
    /// In process, every planning frame arrives this many planner ticks later
    /// than the tick after it was sent.
    #[serde(default, skip_serializing_if = "is_zero_count")]
    pub plan_delay_ticks: u32,
    /// In process, each planning frame is late by a further uniform draw in
    /// `0..=plan_jitter_ticks` ticks, so planning frames reorder.
    #[serde(default, skip_serializing_if = "is_zero_count")]
    pub plan_jitter_ticks: u32,
    /// Spans of steps with other values of the impairments above (none by
    /// default).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub phases: Vec<Phase>,
}

impl Default for RadioSpec {
    /// A perfect radio.
    fn default() -> Self {
        Self {
            loss: 0.0,
            delay_steps: 0,
            outages: Vec::new(),
            duplicate: 0.0,
            forged_per_step: 0,
            replayed_per_step: 0,
            burst: None,
            delay_ms: 0,
            jitter_ms: 0,
            plan_delay_ticks: 0,
            plan_jitter_ticks: 0,
            phases: Vec::new(),
        }
    }
}

fn is_zero(x: &f32) -> bool {
    *x == 0.0
}

fn is_zero_count(x: &u32) -> bool {
    *x == 0
}

fn certain() -> f32 {
    1.0
}

/// Most milliseconds of `delay_ms` and of `jitter_ms`.
pub const MAX_DELAY_MS: u32 = 60_000;
/// Most ticks of `plan_delay_ticks` and of `plan_jitter_ticks`.
pub const MAX_PLAN_DELAY_TICKS: u32 = 100;

/// Bursts of loss on every directed link: a Gilbert-Elliott chain of a good
/// and a bad state, advanced once per frame offered on the link (before that
/// frame's fate is drawn). A frame is lost with `loss` in the good state and
/// `loss_bad` in the bad one. A chain starts good, and is put back to good
/// at every step without bursts. Bad spells last `1 / leave` frames on
/// average, good ones `1 / enter`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Burst {
    /// Probability that a good link turns bad, per frame.
    pub enter: f32,
    /// Probability that a bad link turns good, per frame.
    pub leave: f32,
    /// Probability that a frame is lost while the link is bad (1 by default).
    #[serde(default = "certain")]
    pub loss_bad: f32,
}

/// Other values of the radio's impairments over the steps from `start_step`
/// until before `end_step` (to the end when it is absent). Each value given
/// replaces the base one; where phases overlap, the last one that gives a
/// value wins. A phase turns bursts off with `burst = { enter = 0.0, leave =
/// 1.0 }`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Phase {
    /// First step of the phase.
    pub start_step: u32,
    /// First step after it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub end_step: Option<u32>,
    /// Loss (in the good state, with bursts).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub loss: Option<f32>,
    /// Bursts.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub burst: Option<Burst>,
    /// Duplication.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duplicate: Option<f32>,
    /// The relay's delay (ignored in process).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub delay_ms: Option<u32>,
    /// The relay's jitter (ignored in process).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jitter_ms: Option<u32>,
    /// The in-process planning frames' delay.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plan_delay_ticks: Option<u32>,
    /// The in-process planning frames' jitter.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plan_jitter_ticks: Option<u32>,
}

impl Phase {
    /// Whether step `t` is in the phase.
    pub fn covers(&self, t: u32) -> bool {
        t >= self.start_step && self.end_step.is_none_or(|e| t < e)
    }
}

/// The impairments in force at one step: [`RadioSpec::at`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Impairments {
    /// Loss (in the good state, with bursts).
    pub loss: f32,
    /// Bursts, if on.
    pub burst: Option<Burst>,
    /// Duplication.
    pub duplicate: f32,
    /// The relay's delay, ms.
    pub delay_ms: u32,
    /// The relay's jitter, ms.
    pub jitter_ms: u32,
    /// The in-process planning frames' delay, ticks.
    pub plan_delay_ticks: u32,
    /// The in-process planning frames' jitter, ticks.
    pub plan_jitter_ticks: u32,
}

/// A one-way link that carries nothing from step `start_step` until before
/// `end_step` (for good when it is absent): a partition is two of them, one
/// each way.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Outage {
    /// Sending vehicle.
    pub from: usize,
    /// Receiving vehicle.
    pub to: usize,
    /// First step without the link.
    pub start_step: u32,
    /// First step with it again.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub end_step: Option<u32>,
}

impl RadioSpec {
    /// Whether the link from `from` to `to` is out at step `t`.
    pub fn is_out(&self, from: usize, to: usize, t: u32) -> bool {
        self.outages.iter().any(|o| {
            o.from == from && o.to == to && t >= o.start_step && o.end_step.is_none_or(|e| t < e)
        })
    }

    /// The impairments at step `t`: the base values, each replaced by the last
    /// phase covering `t` that gives one.
    pub fn at(&self, t: u32) -> Impairments {
        let mut now = Impairments {
            loss: self.loss,
            burst: self.burst,
            duplicate: self.duplicate,
            delay_ms: self.delay_ms,
            jitter_ms: self.jitter_ms,
            plan_delay_ticks: self.plan_delay_ticks,
            plan_jitter_ticks: self.plan_jitter_ticks,
        };
        for p in self.phases.iter().filter(|p| p.covers(t)) {
            now.loss = p.loss.unwrap_or(now.loss);
            now.burst = p.burst.or(now.burst);
            now.duplicate = p.duplicate.unwrap_or(now.duplicate);
            now.delay_ms = p.delay_ms.unwrap_or(now.delay_ms);
            now.jitter_ms = p.jitter_ms.unwrap_or(now.jitter_ms);
            now.plan_delay_ticks = p.plan_delay_ticks.unwrap_or(now.plan_delay_ticks);
            now.plan_jitter_ticks = p.plan_jitter_ticks.unwrap_or(now.plan_jitter_ticks);
        }
        now
    }

    /// Whether any frame may be lost: loss, bursts or outages at some step.
    pub fn may_lose(&self) -> bool {
        let lossy = |loss: Option<f32>, burst: Option<Burst>| {
            loss.is_some_and(|l| l > 0.0)
                || burst.is_some_and(|b| b.enter > 0.0 && b.loss_bad > 0.0)
        };
        lossy(Some(self.loss), self.burst)
            || !self.outages.is_empty()
            || self.phases.iter().any(|p| lossy(p.loss, p.burst))
    }

    /// Checks every value for a team of `n`; the message names the field.
    fn check(&self, n: usize) -> Result<(), InputError> {
        probability("radio.loss", self.loss)?;
        for (k, o) in self.outages.iter().enumerate() {
            let at = |field: &str| format!("radio.outages[{k}].{field}");
            if o.from >= n {
                return Err(bad(&at("from"), "must be a vehicle of the team"));
            }
            if o.to >= n || o.to == o.from {
                return Err(bad(&at("to"), "must be another vehicle of the team"));
            }
            if o.end_step.is_some_and(|e| e <= o.start_step) {
                return Err(bad(&at("end_step"), "must be after start_step"));
            }
        }
        probability("radio.duplicate", self.duplicate)?;
        if self.forged_per_step > 1000 {
            return Err(bad("radio.forged_per_step", "must be in 0..=1000"));
        }
        if self.replayed_per_step > 1000 {
            return Err(bad("radio.replayed_per_step", "must be in 0..=1000"));
        }
        if self.delay_steps > MAX_DELAY_STEPS {
            return Err(bad(
                "radio.delay_steps",
                "must be in 0..=4: a frame later than that falls out of its sender's replay window",
            ));
        }
        check_burst("radio.burst", self.burst)?;
        check_delays(
            "radio",
            [
                self.delay_ms,
                self.jitter_ms,
                self.plan_delay_ticks,
                self.plan_jitter_ticks,
            ],
        )?;
        for (k, p) in self.phases.iter().enumerate() {
            let at = format!("radio.phases[{k}]");
            if p.end_step.is_some_and(|e| e <= p.start_step) {
                return Err(bad(&format!("{at}.end_step"), "must be after start_step"));
            }
            if let Some(l) = p.loss {
                probability(&format!("{at}.loss"), l)?;
            }
            if let Some(d) = p.duplicate {
                probability(&format!("{at}.duplicate"), d)?;
            }
            check_burst(&format!("{at}.burst"), p.burst)?;
            check_delays(
                &at,
                [
                    p.delay_ms.unwrap_or(0),
                    p.jitter_ms.unwrap_or(0),
                    p.plan_delay_ticks.unwrap_or(0),
                    p.plan_jitter_ticks.unwrap_or(0),
                ],
            )?;
        }
        Ok(())
    }
}

fn probability(field: &str, p: f32) -> Result<(), InputError> {
    if p.is_finite() && (0.0..=1.0).contains(&p) {
        Ok(())
    } else {
        Err(bad(field, format!("must be in [0, 1], got {p}")))
    }
}

fn check_burst(field: &str, burst: Option<Burst>) -> Result<(), InputError> {
    let Some(b) = burst else { return Ok(()) };
    probability(&format!("{field}.enter"), b.enter)?;
    probability(&format!("{field}.leave"), b.leave)?;
    probability(&format!("{field}.loss_bad"), b.loss_bad)
}

/// `[delay_ms, jitter_ms, plan_delay_ticks, plan_jitter_ticks]` of `section`.
fn check_delays(section: &str, values: [u32; 4]) -> Result<(), InputError> {
    let names = [
        ("delay_ms", MAX_DELAY_MS),
        ("jitter_ms", MAX_DELAY_MS),
        ("plan_delay_ticks", MAX_PLAN_DELAY_TICKS),
        ("plan_jitter_ticks", MAX_PLAN_DELAY_TICKS),
    ];
    for ((name, max), v) in names.into_iter().zip(values) {
        if v > max {
            return Err(bad(
                &format!("{section}.{name}"),
                format!("must be in 0..={max}, got {v}"),
            ));
        }
    }
    Ok(())
}

/// A vehicle that stops (no sensing, no radio, no motion) from a step on.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Failure {
    /// Vehicle id.
    pub vehicle: usize,
    /// First step at which it is down.
    pub at_step: u32,
}

/// A vehicle whose flight computer restarts: down over the `down_steps` steps
/// from `at_step` (no sensing and no radio; its plant brakes to rest, as an
/// autopilot without setpoints does), then a fresh agent, configured afresh
/// with its own state from the plant and knowing nothing of its team, which
/// rejoins the team's step (`Agent::rejoin`, having heard it while listening)
/// and flies on.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Restart {
    /// Vehicle id.
    pub vehicle: usize,
    /// The step the restart happens before (2 or later).
    pub at_step: u32,
    /// Steps it is down (0: back for the same step).
    #[serde(default)]
    pub down_steps: u32,
}

/// A vehicle flown with another `d_min` than its team's: its configuration
/// digest differs, so its frames and its teammates' are dropped both ways and
/// counted (`wrong_config`), and every vehicle that holds such a frame as a
/// teammate's latest brakes instead of flying, as the runtime does.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Misconfigured {
    /// Vehicle id.
    pub vehicle: usize,
    /// Its separation distance, m.
    pub d_min: f32,
}

/// Faulty bearing readings, drawn per vehicle and step from their own random
/// stream (so turning faults on never shifts the measurement noise).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorFaults {
    /// Probability that a reading is missing (nothing sensed or shared).
    #[serde(default)]
    pub dropout: f32,
    /// Probability that a reading is NaN.
    #[serde(default)]
    pub nan: f32,
    /// Probability that a reading is +infinity or -infinity.
    #[serde(default)]
    pub inf: f32,
    /// Sensors that freeze from a step on.
    #[serde(default)]
    pub stuck: Vec<StuckSensor>,
    /// Sensors whose readings are off by a fixed angle from a step on.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub bias: Vec<BiasedSensor>,
}

/// A sensor that, from a step on, reads the true bearing plus a fixed offset
/// (a misaligned mount, a compass error), wrapped into [-pi, pi).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BiasedSensor {
    /// Vehicle id.
    pub vehicle: usize,
    /// First step whose reading is off.
    #[serde(default)]
    pub at_step: u32,
    /// The offset, radians.
    pub radians: f32,
}

/// A prior that excludes the truth: every vehicle's prior is a Gaussian
/// centred `offset` away from the target (clamped into the field), with
/// standard deviation `std` on each axis, whatever the `[prior]` section says.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WrongPrior {
    /// The prior's centre less the target, metres.
    pub offset: [f32; 2],
    /// Its standard deviation on each axis, metres.
    pub std: f32,
}

impl WrongPrior {
    /// The prior's centre for the target at `target` in `field`.
    pub fn mean(&self, target: [f32; 2], field: &Field) -> [f32; 2] {
        [0, 1].map(|a| (target[a] + self.offset[a]).clamp(field.lo[a], field.hi[a]))
    }
}

/// A sensor that, from a step on, repeats its last reading before that step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StuckSensor {
    /// Vehicle id.
    pub vehicle: usize,
    /// First step whose reading is the stale one.
    pub at_step: u32,
}

impl SensorFaults {
    /// The faults at `level` in [0, 1] of the `faults-4-pairwise` preset's mix:
    /// dropout 0.2 level, NaN and infinity 0.1 level each.
    pub fn at_level(level: f32) -> Self {
        Self {
            dropout: 0.2 * level,
            nan: 0.1 * level,
            inf: 0.1 * level,
            stuck: Vec::new(),
            bias: Vec::new(),
        }
    }
}

fn bad(field: &str, reason: impl std::fmt::Display) -> InputError {
    InputError(format!("{field}: {reason}"))
}

impl Scenario {
    /// The paper's defaults (`presets/paper.toml`).
    pub fn paper() -> Self {
        Self::from_toml(PAPER_TOML).expect("presets/paper.toml is valid")
    }

    /// The range-only scenario: `presets/paper.toml` with `presets/range.toml`'s
    /// values in place of its own.
    pub fn range() -> Self {
        let mut base: toml::Table = PAPER_TOML.parse().expect("presets/paper.toml is TOML");
        let overlay: toml::Table = RANGE_TOML.parse().expect("presets/range.toml is TOML");
        overlay_table(&mut base, overlay);
        Self::from_toml(&base.to_string()).expect("presets/range.toml is valid")
    }

    /// Parses and validates TOML.
    pub fn from_toml(text: &str) -> Result<Self, InputError> {
        let s: Scenario = toml::from_str(text).map_err(|e| {
            let msg = e.message().to_owned();
            InputError(format!("scenario: {msg}"))
        })?;
        s.validate()?;
        Ok(s)
    }

    /// As TOML.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("scenario serializes")
    }

    /// Names of the presets: the paper's strategies, then the baselines.
    pub fn preset_names() -> Vec<String> {
        let mut names = Vec::new();
        for n in [2, 3, 4] {
            for s in ["single", "pairwise"] {
                names.push(format!("paper-{n}-{s}"));
            }
        }
        names.push("paper-2-joint".into());
        names.push("paper-3-joint".into());
        for n in [2, 3, 4] {
            for s in &StrategyName::ALL[3..] {
                names.push(format!("paper-{n}-{}", s.name()));
            }
        }
        names.push(FAULTS_PRESET.into());
        for (n, strategy) in RANGE_PRESETS {
            names.push(format!("range-{n}-{strategy}"));
        }
        names
    }

    /// `paper-4-pairwise` at fault level `level` in [0, 1]: radio loss 50% times
    /// the level, and the sensor faults of [`SensorFaults::at_level`].
    pub fn at_fault_level(level: f32) -> Result<Self, InputError> {
        if !(0.0..=1.0).contains(&level) {
            return Err(bad(
                "fault level",
                format!("must be in [0, 1], got {level}"),
            ));
        }
        let mut s = Self::preset("paper-4-pairwise")?;
        s.name = format!("{FAULTS_PRESET}@{level}");
        s.radio.loss = 0.5 * level;
        s.sensor_faults = SensorFaults::at_level(level);
        s.validate()?;
        Ok(s)
    }

    /// `faults-4-pairwise`: fault level 0.5 ([`Self::at_fault_level`]: 25% radio
    /// loss; readings missing 10%, NaN 5%, infinite 5%), vehicle 3 failing at
    /// step 7 and vehicle 1's sensor stuck from step 5.
    fn faults_preset() -> Result<Self, InputError> {
        let mut s = Self::at_fault_level(0.5)?;
        s.name = FAULTS_PRESET.into();
        s.failures = vec![Failure {
            vehicle: 3,
            at_step: 7,
        }];
        s.sensor_faults.stuck = vec![StuckSensor {
            vehicle: 1,
            at_step: 5,
        }];
        s.validate()?;
        Ok(s)
    }

    /// The faults the consistency monitor is for, on `paper-4-pairwise` flown
    /// 20 steps, each named: every sensor stuck from step 2; vehicle 1's
    /// sensor off by 0.3 rad (3 sigma, 17 degrees); a prior 18 m from the
    /// target with a standard deviation of 1.5 m. The monitor is on in each
    /// (`filter.monitor`).
    pub fn monitor_cases() -> Result<Vec<(String, Self)>, InputError> {
        let base = || -> Result<Self, InputError> {
            let mut s = Self::preset("paper-4-pairwise")?;
            s.steps = 20;
            Ok(s)
        };
        let mut stuck = base()?;
        stuck.sensor_faults.stuck = (0..4)
            .map(|vehicle| StuckSensor {
                vehicle,
                at_step: 2,
            })
            .collect();
        let mut bias = base()?;
        bias.sensor_faults.bias = vec![BiasedSensor {
            vehicle: 1,
            at_step: 0,
            radians: 0.3,
        }];
        let mut prior = base()?;
        prior.wrong_prior = Some(WrongPrior {
            offset: [-18.0, 0.0],
            std: 1.5,
        });
        let cases = [
            ("every sensor stuck from step 2", stuck),
            ("vehicle 1's sensor off by 0.3 rad", bias),
            ("a prior 18 m from the target, std 1.5 m", prior),
        ];
        cases
            .into_iter()
            .map(|(name, mut s)| {
                s.name = format!("paper-4-pairwise: {name}");
                s.validate().map(|()| (name.to_owned(), s))
            })
            .collect()
    }

    /// A preset by name.
    pub fn preset(name: &str) -> Result<Self, InputError> {
        let unknown = || {
            InputError(format!(
                "unknown preset {name:?}; presets: {}",
                Self::preset_names().join(", ")
            ))
        };
        if !Self::preset_names().iter().any(|n| n == name) {
            return Err(unknown());
        }
        if name == FAULTS_PRESET {
            return Self::faults_preset();
        }
        let (family, rest) = name.split_once('-').ok_or_else(unknown)?;
        let (n, strategy) = rest.split_once('-').ok_or_else(unknown)?;
        let n: usize = n.parse().map_err(|_| unknown())?;
        let strategy = StrategyName::parse(strategy).ok_or_else(unknown)?;
        let mut s = match family {
            "paper" => Self::paper(),
            "range" => Self::range(),
            _ => return Err(unknown()),
        };
        s.name = name.to_owned();
        s.team.starts.truncate(n);
        s.strategy = strategy;
        s.validate()?;
        Ok(s)
    }

    /// Vehicle `i`'s parameters: the scenario's, with its own `d_min` if it
    /// is misconfigured.
    pub fn vehicle_params(&self, i: usize) -> Params {
        let mut p = self.params();
        if let Some(m) = self.misconfigured.iter().rev().find(|m| m.vehicle == i) {
            p.planner.d_min = m.d_min;
        }
        p
    }

    /// The vehicle parameters (`cosearch-config`'s schema).
    pub fn params(&self) -> Params {
        Params {
            dt: self.dt,
            field: self.field,
            prior: self.prior,
            sensor: self.sensor,
            dynamics: self.dynamics,
            filter: self.filter,
            mi: self.mi,
            planner: self.planner,
        }
    }

    /// Checks every value; the message names the field and the reason.
    pub fn validate(&self) -> Result<(), InputError> {
        self.autopilot.check()?;
        let params = self.params();
        params.validate().map_err(|e| InputError(e.to_string()))?;
        self.check_capacity(&params)?;
        self.check_world()?;
        self.check_strategy()?;
        self.check_faults()
    }

    /// What the simulator's agents were compiled to hold ([`sim`]).
    fn check_capacity(&self, params: &Params) -> Result<(), InputError> {
        if self.filter.particles > MAX_PARTICLES {
            return Err(bad(
                "filter.particles",
                format!("must be in 1..={MAX_PARTICLES}"),
            ));
        }
        for (name, bins) in [
            ("mi.bins", self.mi.bins),
            ("mi.pair_bins", self.mi.pair_bins),
        ] {
            if bins > MAX_BINS {
                return Err(bad(name, format!("must be in 4..={MAX_BINS}")));
            }
        }
        let n = self.team.starts.len();
        let sweeps_pairs = self.strategy == StrategyName::Pairwise
            || (self.strategy == StrategyName::Joint && n == 2);
        if sweeps_pairs && self.mi.method == MethodName::Fast {
            let needed = pair_work_floats(params)?;
            if needed > SIM_WORK {
                return Err(bad(
                    "mi.pair_bins",
                    format!(
                        "{} bins at sensor.sigma = {} need {needed} floats of MI scratch work, \
                         the simulator has {SIM_WORK}: use fewer bins",
                        self.mi.pair_bins, self.sensor.sigma
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The run's length, the target, the team and what is reported.
    fn check_world(&self) -> Result<(), InputError> {
        if self.steps == 0 || self.steps > 10_000 {
            return Err(bad("steps", "must be in 1..=10000"));
        }
        let inside = |p: [f32; 2]| self.field.contains(p);
        if !inside(self.target.position) {
            return Err(bad("target.position", "must be inside the field"));
        }
        let (rl, rh) = (self.target.random_lo, self.target.random_hi);
        if !(inside(rl) && inside(rh) && rl[0] <= rh[0] && rl[1] <= rh[1]) {
            return Err(bad(
                "target.random_lo/random_hi",
                "must be inside the field with lo <= hi",
            ));
        }
        let n = self.team.starts.len();
        if n == 0 || n > MAX_TEAM {
            return Err(bad(
                "team.starts",
                format!("team size must be in 1..={MAX_TEAM}, got {n}"),
            ));
        }
        if let Some(i) = self.team.starts.iter().position(|s| !inside(*s)) {
            return Err(bad(
                &format!("team.starts[{i}]"),
                "must be inside the field",
            ));
        }
        let l = &self.localization;
        finite_pos("localization.d_side", l.d_side)?;
        if !(l.p_threshold > 0.0 && l.p_threshold <= 1.0) {
            return Err(bad("localization.p_threshold", "must be in (0, 1]"));
        }
        finite_pos("localization.entropy_cell", l.entropy_cell)?;
        self.check_entropy_grid()
    }

    /// The entropy histogram over the field, as core would refuse it.
    fn check_entropy_grid(&self) -> Result<(), InputError> {
        use cosearch_core::filter::{Domain, FilterScratch, ParticleFilter, State};
        let field =
            Domain::new(self.field.lo, self.field.hi).map_err(|e| bad("field", e.to_string()))?;
        let probe = ParticleFilter::<1>::from_particles(
            field,
            cosearch_core::FilterConfig::default(),
            &[State::<2>::from(self.field.lo)],
            &[1.0],
        )
        .map_err(|e| bad("field", e))?;
        probe
            .entropy(self.localization.entropy_cell, &mut FilterScratch::new())
            .map_err(|_| {
                bad(
                    "localization.entropy_cell",
                    "too small for the field: the entropy grid may have at most 2^24 cells",
                )
            })?;
        Ok(())
    }

    /// The joint strategy's limits.
    fn check_strategy(&self) -> Result<(), InputError> {
        if self.strategy != StrategyName::Joint {
            return Ok(());
        }
        if self.team.starts.len() > 3 {
            return Err(bad("strategy", "joint supports teams of up to 3"));
        }
        if self.team.starts.len() == 3 && self.sensor.range.is_some() {
            return Err(bad(
                "strategy",
                "joint of three does not take a range sensor's \"no return\": use pairwise",
            ));
        }
        // Every vehicle solves the joint problem alone, from its own copy of the
        // team's states and measurements: they agree only if all arrive.
        let lossy = self.radio.may_lose()
            || self.radio.delay_steps > 0
            || self.sensor_faults.dropout > 0.0
            || !self.failures.is_empty()
            || !self.restarts.is_empty()
            || !self.misconfigured.is_empty();
        if lossy {
            return Err(bad(
                "strategy",
                "joint needs every measurement to reach every vehicle: no radio loss, \
                 bursts, delay, outages, sensor dropout, failures, restarts or \
                 misconfigured vehicles",
            ));
        }
        Ok(())
    }

    /// The radio, the failures and the sensor faults.
    fn check_faults(&self) -> Result<(), InputError> {
        let n = self.team.starts.len();
        self.radio.check(n)?;
        if let Some((k, fl)) = self
            .failures
            .iter()
            .enumerate()
            .find(|(_, f)| f.vehicle >= n)
        {
            return Err(bad(
                &format!("failures[{k}].vehicle"),
                format!("no vehicle {} in a team of {n}", fl.vehicle),
            ));
        }
        for (k, m) in self.misconfigured.iter().enumerate() {
            if m.vehicle >= n {
                return Err(bad(
                    &format!("misconfigured[{k}].vehicle"),
                    format!("no vehicle {} in a team of {n}", m.vehicle),
                ));
            }
            let mut p = self.params();
            p.planner.d_min = m.d_min;
            p.validate()
                .map_err(|e| bad(&format!("misconfigured[{k}].d_min"), e.to_string()))?;
        }
        for (k, r) in self.restarts.iter().enumerate() {
            if r.vehicle >= n {
                return Err(bad(
                    &format!("restarts[{k}].vehicle"),
                    format!("no vehicle {} in a team of {n}", r.vehicle),
                ));
            }
            if !(2..=self.steps).contains(&r.at_step) {
                return Err(bad(
                    &format!("restarts[{k}].at_step"),
                    "must be from 2 (a restart before step 1 is a late start) to the mission's steps",
                ));
            }
            if self.failures.iter().any(|f| f.vehicle == r.vehicle) {
                return Err(bad(
                    &format!("restarts[{k}].vehicle"),
                    format!(
                        "vehicle {} also fails: a failed vehicle does not restart",
                        r.vehicle
                    ),
                ));
            }
            if r.down_steps > self.steps {
                return Err(bad(
                    &format!("restarts[{k}].down_steps"),
                    "must be at most the mission's steps",
                ));
            }
        }
        let f = &self.sensor_faults;
        for (name, p) in [("dropout", f.dropout), ("nan", f.nan), ("inf", f.inf)] {
            if !(p.is_finite() && (0.0..=1.0).contains(&p)) {
                return Err(bad(&format!("sensor_faults.{name}"), "must be in [0, 1]"));
            }
        }
        // In f64, so that probabilities summing to exactly 1 are not refused for
        // the rounding of an f32 sum.
        if !(f64::from(f.dropout) + f64::from(f.nan) + f64::from(f.inf) <= 1.0 + 1e-6) {
            return Err(bad(
                "sensor_faults",
                "dropout + nan + inf must be at most 1",
            ));
        }
        if let Some((k, st)) = f.stuck.iter().enumerate().find(|(_, s)| s.vehicle >= n) {
            return Err(bad(
                &format!("sensor_faults.stuck[{k}].vehicle"),
                format!("no vehicle {} in a team of {n}", st.vehicle),
            ));
        }
        for (k, b) in f.bias.iter().enumerate() {
            if b.vehicle >= n {
                return Err(bad(
                    &format!("sensor_faults.bias[{k}].vehicle"),
                    format!("no vehicle {} in a team of {n}", b.vehicle),
                ));
            }
            if !(b.radians.is_finite() && b.radians.abs() <= std::f32::consts::PI) {
                return Err(bad(
                    &format!("sensor_faults.bias[{k}].radians"),
                    "must be finite and within [-pi, pi]",
                ));
            }
        }
        if let Some(w) = &self.wrong_prior {
            if !(w.offset.iter().all(|x| x.is_finite()) && w.std.is_finite() && w.std > 0.0) {
                return Err(bad(
                    "wrong_prior",
                    "offset must be finite and std finite and > 0",
                ));
            }
        }
        Ok(())
    }
}

fn finite_pos(name: &str, v: f32) -> Result<(), InputError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(bad(name, format!("must be finite and > 0, got {v}")))
    }
}

/// `base` with each of `overlay`'s keys put in place of its own, tables
/// merged key by key.
fn overlay_table(base: &mut toml::Table, overlay: toml::Table) {
    for (key, value) in overlay {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => overlay_table(b, o),
            (_, value) => {
                base.insert(key, value);
            }
        }
    }
}

/// Floats of MI scratch work the parameters' sensor and pair grid need.
fn pair_work_floats(params: &Params) -> Result<usize, InputError> {
    let sensor = params.any_sensor().map_err(|e| InputError(e.to_string()))?;
    let quad = cosearch_core::Quadrature::<MAX_BINS>::new(
        cosearch_core::Sensor::noise(&sensor),
        params.mi.pair_bins,
    )
    .map_err(|e| bad("mi.pair_bins", e.to_string()))?;
    cosearch_core::Mi::new(&sensor, &quad, cosearch_core::MiMethod::Fast)
        .map(|mi| mi.pair_work_floats())
        .map_err(|e| bad("mi.pair_bins", e.to_string()))
}

/// A preset cut down for quick tests: few particles, coarse grids, few steps.
#[cfg(test)]
pub(crate) fn small_preset(name: &str, particles: usize, steps: u32) -> Scenario {
    let mut s = Scenario::preset(name).expect("a preset name");
    s.filter.particles = particles;
    s.mi.bins = 64;
    s.mi.pair_bins = 32;
    s.steps = steps;
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sensor_faults_default_per_field_and_joint_refuses_lossy_sharing() {
        let mut s = Scenario::preset("paper-2-joint").unwrap();
        let only_stuck = "stuck = [{ vehicle = 1, at_step = 5 }]";
        s.sensor_faults = toml::from_str(only_stuck).unwrap();
        assert_eq!(s.sensor_faults.dropout, 0.0);
        assert_eq!(s.sensor_faults.stuck[0].at_step, 5);
        s.validate().unwrap();
        // Probabilities summing to exactly 1 pass, whatever the f32 rounding.
        s.sensor_faults.nan = 0.27;
        s.sensor_faults.inf = 0.66;
        s.sensor_faults.dropout = 0.07;
        assert!(s.validate().unwrap_err().0.starts_with("strategy"));
        s.strategy = StrategyName::Pairwise;
        s.validate().unwrap();
        for lossy in [
            |s: &mut Scenario| s.radio.loss = 0.1,
            |s: &mut Scenario| s.radio.delay_steps = 1,
            |s: &mut Scenario| s.sensor_faults.dropout = 0.1,
            |s: &mut Scenario| {
                s.failures.push(Failure {
                    vehicle: 1,
                    at_step: 3,
                })
            },
        ] {
            let mut j = Scenario::preset("paper-2-joint").unwrap();
            j.validate().unwrap();
            lossy(&mut j);
            assert!(j.validate().unwrap_err().0.starts_with("strategy"));
        }
    }

    #[test]
    fn the_joint_strategy_of_three_refuses_a_range_sensor() {
        let mut s = Scenario::preset("range-4-pairwise").unwrap();
        s.team.starts.truncate(3);
        s.strategy = StrategyName::Joint;
        let e = s.validate().unwrap_err();
        assert!(e.0.contains("range sensor"), "{e}");
        s.team.starts.truncate(2);
        s.validate().unwrap();
    }

    #[test]
    fn presets_are_valid_and_round_trip_through_toml() {
        for name in Scenario::preset_names() {
            let s = Scenario::preset(&name).unwrap();
            assert_eq!(Scenario::from_toml(&s.to_toml()).unwrap(), s, "{name}");
        }
        let p4 = Scenario::preset("paper-4-pairwise").unwrap();
        assert_eq!(p4.team.starts.len(), 4);
        assert_eq!(p4.strategy, StrategyName::Pairwise);
        assert_eq!(
            Scenario::preset("paper-2-joint").unwrap().team.starts.len(),
            2
        );
    }

    #[test]
    fn a_pair_grid_too_fine_for_the_scratch_is_refused_by_name() {
        let mut s = Scenario::preset("paper-4-pairwise").unwrap();
        s.mi.pair_bins = 256;
        assert!(
            s.validate().is_ok(),
            "256 bins at sigma 0.1 fit the MI scratch"
        );
        s.mi.pair_bins = 512;
        let e = s.validate().unwrap_err().to_string();
        assert!(
            e.contains("mi.pair_bins") && e.contains("scratch work"),
            "{e}"
        );
        // The single strategy never sweeps the pair grid; a joint team of two does.
        s.strategy = StrategyName::Single;
        assert!(s.validate().is_ok());
        let mut j = Scenario::preset("paper-2-joint").unwrap();
        j.mi.pair_bins = 512;
        assert!(j.validate().is_err());
    }

    #[test]
    fn rejects_unknown_keys_bad_values_and_unknown_presets() {
        let base = Scenario::paper().to_toml();
        let cases = [
            (
                base.replace("steps = 10", "steps = 10\nspeed = 3"),
                "unknown field `speed`",
            ),
            (base.replace("sigma = 0.1", "sigma = -0.1"), "sensor.sigma"),
            (base.replace("alpha = 0.5", "alpha = 1.5"), "planner.alpha"),
            (base.replace("gamma = 2.0", "gamma = 1.0"), "planner.gamma"),
            (
                base.replace("particles = 1000", "particles = 0"),
                "filter.particles",
            ),
            (
                base.replace("model = \"bounded\"", "model = \"laser\""),
                "unknown variant `laser`",
            ),
            (base.replace("loss = 0.0", "loss = nan"), "radio.loss"),
            (
                base.replace("dropout = 0.0", "dropout = 1.5"),
                "sensor_faults.dropout",
            ),
            (base.replace("nan = 0.0", "nan = nan"), "sensor_faults.nan"),
            (
                base.replace("dropout = 0.0", "dropout = 0.6")
                    .replace("inf = 0.0", "inf = 0.6"),
                "sensor_faults",
            ),
            (
                base.replace("stuck = []", "stuck = [{ vehicle = 9, at_step = 1 }]"),
                "sensor_faults.stuck[0].vehicle",
            ),
        ];
        for (text, want) in cases {
            let e = Scenario::from_toml(&text).unwrap_err();
            assert!(e.0.contains(want), "{want}: {e}");
        }
        assert!(Scenario::preset("paper-9-single")
            .unwrap_err()
            .0
            .contains("unknown preset"));
        let mut s = Scenario::preset("paper-4-single").unwrap();
        s.strategy = StrategyName::Joint;
        assert!(s.validate().unwrap_err().0.contains("joint"));
    }
}
