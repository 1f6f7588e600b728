//! Bad input everywhere: every public constructor and update path of
//! `cosearch_core` fed NaN, +-inf, subnormals (`f32::MIN_POSITIVE / 2`, `1e-40`),
//! huge values (`1e30`, `f32::MAX`, `-f32::MAX`) and zeros, mixed with ordinary
//! values. For each call one of two things must hold:
//!
//! - it returns the documented typed `Err`, and the object is unchanged (compared
//!   by observable state: particle states and log-weights as bits, kinematics and
//!   step, the planner's latest proposal, ...), and nothing panics;
//! - or the value is legitimately accepted (a huge but finite position, a
//!   subnormal weight), and then every output and the object's state stay finite
//!   and inside their documented ranges: no NaN gets in.
//!
//! Covered, one `proptest!` block per area:
//! - `math`: `wrap_angle`, `log_sum_exp`, `ceil_to_usize`, `catmull_rom`, the
//!   `exp`/`ln`-family wrappers (totality);
//! - `rng`: `Rng::new`, `uniform`, `uniform_open`, `uniform_in` (finite ranges up to
//!   `[-f32::MAX, f32::MAX)`), `below`, `normal`;
//! - `filter`: `Domain::new`, `ParticleFilter::new` / `from_particles` (config,
//!   count, prior, particles, weights), `reinitialize`, `set_particles`, `update`,
//!   `resample_if_needed`, `resample`, `roughen`, and the queries `estimate`,
//!   `covariance`, `prob_in_square`, `prob_near_estimate`, `entropy`;
//! - `sensor`: `BoundedGaussian::new`, `WrappedGaussian::new`, `BearingSensor::{bounded,
//!   wrapped}` and every `NoiseModel` / `Sensor` method of an accepted model;
//! - `info`: `Quadrature::new`, `Mi::new` / `with_pair_grid`, `single`, `pair`,
//!   `pairwise_objective`, `joint`, `pair_ring_floats`, `weight_entropy`, `MiMemo`;
//! - `vehicle`: `Dynamics::new`, `check`, `control_box`, `step`, `next_position`,
//!   `braking_control`, `stopping_separation`, `step_separation`,
//!   `segment_separation`, `ControlBox::{clamp, contains, center}`;
//! - `penalty`: `CollisionPenalty::new` and its penalties, `BetaSchedule::new` / `next`;
//! - `optimize`: `maximize_2d`, `maximize_blocks` (any finite box, any seed, any
//!   objective values, degenerate optimizer configs);
//! - `planner`: `Planner::new`, `begin`, `on_proposal`, `poll`, `violation`,
//!   `stopping_violation`, `centralized`;
//! - `agent`: `Agent::new`, `set_kinematics`, `set_peer`, `sense`, `receive`,
//!   `fuse`, `plan`, `advance`.
//!
//! Not here: the wire decoder (`msg`), which `msg_properties.rs` already feeds
//! arbitrary bytes.

use cosearch_config::paper;
use cosearch_core::agent::{Agent, AgentConfig, AgentError, Strategy as Team};
use cosearch_core::filter::{FilterScratch, Resampler};
use cosearch_core::info::{weight_entropy, MiMemo};
use cosearch_core::math::{self, LogSumExp};
use cosearch_core::msg::{Heartbeat, Measurement, Message, ProposalWire};
use cosearch_core::optimize::{maximize_2d, maximize_blocks, OptimizerConfig};
use cosearch_core::penalty::{BetaSchedule, CollisionPenalty, PenaltyError};
use cosearch_core::planner::{
    centralized, Mode, PlanError, Planner, PlannerConfig, Proposal, TeamObjective,
};
use cosearch_core::sensor::{
    BoundedGaussian, NoiseModel, RangeConfig, RangeScale, RangeSensor, WrappedGaussian,
};
use cosearch_core::vehicle::{segment_separation, ControlBox, Dynamics, Kinematics, VehicleError};
use cosearch_core::{
    BearingSensor, Domain, FilterConfig, FilterError, Mi, MiError, MiMethod, MiScratch,
    ParticleFilter, Prior, Quadrature, Rng, Sensor, SensorError, State,
};
use cosearch_tests::filter_ref::FilterSnapshot;
use cosearch_tests::proposal_bits;
use nalgebra::Vector2;
use proptest::prelude::*;
use proptest::test_runner::Config as ProptestConfig;

const PI: f32 = core::f32::consts::PI;

fn cases(n: u32) -> ProptestConfig {
    ProptestConfig {
        cases: n,
        // Keep regressions in the failure message, not in files of the source tree.
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

// ---- value generators ------------------------------------------------------

/// Every kind of nasty f32: non-finite, subnormal, huge, signed zeros.
const NASTY: [f32; 16] = [
    f32::NAN,
    f32::INFINITY,
    f32::NEG_INFINITY,
    f32::MIN_POSITIVE / 2.0,
    -f32::MIN_POSITIVE / 2.0,
    1e-40,
    -1e-40,
    f32::MIN_POSITIVE,
    1e-30,
    1e30,
    -1e30,
    f32::MAX,
    -f32::MAX,
    0.0,
    -0.0,
    1e19,
];

fn nasty() -> impl Strategy<Value = f32> + Clone {
    prop::sample::select(NASTY.to_vec())
}

/// Mostly ordinary values (in `[-lo, hi]`), often nasty ones.
fn mixed(lo: f32, hi: f32) -> impl Strategy<Value = f32> + Clone {
    prop_oneof![2 => -lo..hi, 1 => nasty()]
}

/// Positive ordinary values, often nasty ones.
fn mixed_pos(hi: f32) -> impl Strategy<Value = f32> + Clone {
    prop_oneof![2 => 1e-3f32..hi, 1 => nasty()]
}

fn finite_nasty() -> impl Strategy<Value = f32> + Clone {
    prop::sample::select(
        NASTY
            .iter()
            .copied()
            .filter(|x| x.is_finite())
            .collect::<Vec<_>>(),
    )
}

fn bits(xs: impl IntoIterator<Item = f32>) -> Vec<u32> {
    xs.into_iter().map(f32::to_bits).collect()
}

fn field() -> Domain<2> {
    paper::PARAMS.field_domain().unwrap()
}

/// The paper's prior: uniform over the field.
fn whole_field() -> Prior<2> {
    paper::PARAMS.prior()
}

// ---- math ------------------------------------------------------------------

proptest! {
    #![proptest_config(cases(256))]

    #[test]
    fn math_functions_are_total(x in mixed(1e3, 1e3), y in mixed(1e3, 1e3), xs in prop::collection::vec(mixed(1e3, 1e3), 0..8)) {
        let w = math::wrap_angle(x);
        if x.is_finite() {
            prop_assert!((-PI..PI).contains(&w), "wrap_angle({x}) = {w}");
        } else {
            prop_assert!(w.is_nan());
        }
        let _ = math::ceil_to_usize(x);
        let _ = (math::exp(x), math::ln(x), math::sqrt(x), math::sin(x), math::cos(x), math::atan2(x, y), math::powf(x, y), math::erfc(x), math::floor(x), math::ceil(x));
        if (0.0..1.0).contains(&x) {
            let c = math::catmull_rom(x);
            prop_assert!(c.iter().all(|v| v.is_finite()));
            prop_assert!((c.iter().sum::<f32>() - 1.0).abs() < 1e-5);
        }
        let first_bad = xs.iter().position(|v| v.is_nan() || *v == f32::INFINITY);
        match math::log_sum_exp(&xs) {
            LogSumExp::NonFinite(k) => prop_assert_eq!(Some(k), first_bad),
            LogSumExp::AllNegInfinite => {
                prop_assert!(first_bad.is_none() && xs.iter().all(|v| *v == f32::NEG_INFINITY));
            }
            LogSumExp::Finite { max, ln_sum } => {
                prop_assert!(first_bad.is_none());
                prop_assert!(max.is_finite() && ln_sum.is_finite() && ln_sum >= 0.0, "{max} {ln_sum}");
                prop_assert!(ln_sum <= (xs.len() as f32).ln() + 1e-5);
            }
        }
    }
}

// ---- rng -------------------------------------------------------------------

proptest! {
    #![proptest_config(cases(128))]

    #[test]
    fn rng_draws_stay_in_range_for_any_finite_interval(
        seed in any::<u64>(), a in finite_nasty(), b in mixed(1e3, 1e3), n in any::<u32>(),
    ) {
        let mut r = Rng::new(seed);
        for _ in 0..16 {
            let u = r.uniform();
            prop_assert!((0.0..1.0).contains(&u));
            let v = r.uniform_open();
            prop_assert!(v > 0.0 && v <= 1.0);
            prop_assert!(r.normal().is_finite());
            prop_assert!(n == 0 && r.below(n) == 0 || r.below(n) < n);
        }
        if b.is_finite() && a != b {
            let (lo, hi) = (a.min(b), a.max(b));
            for _ in 0..16 {
                let x = r.uniform_in(lo, hi);
                prop_assert!(x >= lo && x < hi, "uniform_in({lo}, {hi}) = {x}");
            }
        }
    }
}

/// `uniform_in` over an interval whose width overflows f32 is still spread over it
/// (it once returned `lo` every time: `lo + inf * u` is never below `hi`).
#[test]
fn rng_uniform_in_spreads_over_the_widest_intervals() {
    let mut r = Rng::new(3);
    for (lo, hi) in [(-f32::MAX, f32::MAX), (-3e38, 2e38), (-1e38, f32::MAX)] {
        let xs: Vec<f32> = (0..64).map(|_| r.uniform_in(lo, hi)).collect();
        assert!(xs.iter().all(|&x| x >= lo && x < hi), "{lo} {hi}: {xs:?}");
        let (min, max) = xs
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &x| {
                (a.min(x), b.max(x))
            });
        assert!(
            min < lo / 2.0 + hi / 2.0 && max > lo / 2.0 + hi / 2.0,
            "{lo} {hi}: draws span only [{min}, {max}]"
        );
    }
}

// ---- filter ----------------------------------------------------------------

const CAP: usize = 32;
type Pf = ParticleFilter<CAP>;

/// The filter invariants of `filter/mod.rs`, held after every call.
fn check_filter(f: &Pf) -> Result<(), TestCaseError> {
    prop_assert!(!f.is_empty() && f.len() <= CAP);
    for s in f.states() {
        prop_assert!(f.domain().contains(s), "state {s:?} outside the domain");
    }
    let w = f.weights();
    prop_assert!(w.iter().all(|w| w.is_finite() && *w >= 0.0), "{w:?}");
    prop_assert!(w.iter().any(|&w| w > 0.0));
    let sum: f64 = w.iter().map(|&w| f64::from(w)).sum();
    prop_assert!((sum - 1.0).abs() < 1e-4, "weights sum to {sum}");
    prop_assert!(f.estimate().iter().all(|x| x.is_finite()));
    prop_assert!(f.covariance().iter().all(|x| x.is_finite()));
    prop_assert!(f.neff().is_finite() && f.neff() >= 1.0 - 1e-3);
    Ok(())
}

fn ordinary_filter(n: usize, seed: u64) -> Pf {
    Pf::new(
        field(),
        FilterConfig::default(),
        n,
        &whole_field(),
        &mut Rng::new(seed),
    )
    .unwrap()
}

fn prior_strategy() -> impl Strategy<Value = Prior<2>> {
    let v = || mixed(0.0, 40.0);
    prop_oneof![
        (v(), v(), v(), v()).prop_map(|(a, b, c, d)| Prior::Uniform {
            lo: State::<2>::new(a, b),
            hi: State::<2>::new(c, d)
        }),
        (v(), v(), mixed_pos(10.0), mixed_pos(10.0)).prop_map(|(a, b, c, d)| Prior::Gaussian {
            mean: State::<2>::new(a, b),
            std: State::<2>::new(c, d)
        }),
    ]
}

proptest! {
    #![proptest_config(cases(128))]

    #[test]
    fn domain_accepts_only_finite_nonempty_boxes(lo in prop::array::uniform2(mixed(100.0, 100.0)), hi in prop::array::uniform2(mixed(100.0, 100.0))) {
        match Domain::new(lo, hi) {
            Ok(d) => {
                for a in 0..2 {
                    prop_assert!(lo[a].is_finite() && hi[a].is_finite() && lo[a] < hi[a]);
                    prop_assert!(d.width(a).is_finite() && d.width(a) > 0.0);
                }
                // Folding anything lands inside.
                for x in NASTY {
                    let mut s = State::<2>::new(x, -x);
                    d.fold(&mut s);
                    prop_assert!(d.contains(&s), "fold({x}) = {s:?} in {lo:?}..{hi:?}");
                }
            }
            Err(e) => prop_assert_eq!(e, FilterError::InvalidDomain),
        }
    }

    #[test]
    fn filter_construction_and_redraw_reject_or_stay_valid(
        seed in any::<u64>(), n in prop_oneof![1usize..=CAP, Just(0usize), Just(CAP + 1), Just(usize::MAX)],
        neff_fraction in prop_oneof![2 => 0.01f32..=1.0, 1 => nasty()],
        roughening in prop_oneof![2 => 0.0f32..1.0, 1 => nasty()],
        prior in prior_strategy(),
    ) {
        let cfg = FilterConfig { resampler: Resampler::Systematic, neff_fraction, roughening, monitor: true };
        let cfg_ok = neff_fraction > 0.0 && neff_fraction <= 1.0 && roughening.is_finite() && roughening >= 0.0;
        let mut rng = Rng::new(seed);
        match Pf::new(field(), cfg, n, &prior, &mut rng) {
            Ok(mut f) => {
                prop_assert!(cfg_ok);
                check_filter(&f)?;
                // Accepted configs keep the invariants through resampling and roughening,
                // whatever the (huge) roughening constant.
                let mut s = FilterScratch::new();
                f.update(|x| -0.3 * x[0], &mut s).unwrap();
                f.resample_if_needed(&mut rng, &mut s);
                f.resample(Resampler::Residual, &mut rng, &mut s);
                f.roughen(&mut rng);
                check_filter(&f)?;
            }
            Err(e) => prop_assert!(
                matches!(e, FilterError::InvalidConfig | FilterError::InvalidCount { .. } | FilterError::InvalidPrior),
                "{e:?}"
            ),
        }
        // The same on an existing filter: an Err leaves it bit-identical.
        let mut f = ordinary_filter(CAP / 2, seed);
        let before = FilterSnapshot::of(&f);
        match f.reinitialize(n, &prior, &mut rng) {
            Ok(()) => check_filter(&f)?,
            Err(e) => {
                prop_assert!(matches!(e, FilterError::InvalidCount { .. } | FilterError::InvalidPrior), "{e:?}");
                prop_assert_eq!(FilterSnapshot::of(&f), before);
            }
        }
    }

    #[test]
    fn particles_and_weights_reject_or_stay_valid(
        seed in any::<u64>(),
        xs in prop::collection::vec(prop::array::uniform2(mixed(0.0, 40.0)), 1..=CAP),
        ws in prop::collection::vec(prop_oneof![3 => 0.0f32..10.0, 1 => nasty()], 1..=CAP),
    ) {
        let m = xs.len().min(ws.len());
        let states: Vec<State<2>> = xs[..m].iter().map(|&p| State::<2>::from(p)).collect();
        let weights = &ws[..m];
        let mut f = ordinary_filter(CAP / 2, seed);
        f.update(|x| -0.1 * x[1], &mut FilterScratch::new()).unwrap();
        let before = FilterSnapshot::of(&f);
        let built = Pf::from_particles(field(), FilterConfig::default(), &states, weights);
        match f.set_particles(&states, weights) {
            Ok(()) => {
                check_filter(&f)?;
                prop_assert!(built.is_ok());
                // Zero stays zero; a positive weight stays positive unless it is
                // below the smallest f32 relative to the total (filter module docs).
                let total: f64 = weights.iter().map(|&w| f64::from(w)).sum();
                for (&w, &got) in weights.iter().zip(f.weights()) {
                    if w == 0.0 {
                        prop_assert_eq!(got, 0.0);
                    } else if f64::from(w) / total > 1e-40 {
                        prop_assert!(got > 0.0, "{w} of {total} became 0");
                    }
                }
            }
            Err(e) => {
                prop_assert_eq!(built.unwrap_err(), e);
                prop_assert!(matches!(e, FilterError::InvalidParticle { .. } | FilterError::InvalidWeight { .. }), "{e:?}");
                prop_assert_eq!(FilterSnapshot::of(&f), before);
            }
        }
    }

    #[test]
    fn updates_reject_unchanged_or_stay_valid(
        seed in any::<u64>(), n in 1usize..=CAP,
        lls in prop::collection::vec(prop_oneof![3 => -50.0f32..50.0, 1 => nasty()], CAP),
        offset in mixed(1e3, 1e3),
    ) {
        let mut f = ordinary_filter(n, seed);
        let mut s = FilterScratch::new();
        let mut rng = Rng::new(seed ^ 1);
        for round in 0..3 {
            let before = FilterSnapshot::of(&f);
            let mut k = 0;
            let r = f.update(|_| { let v = lls[(k + round) % CAP] + offset; k += 1; v }, &mut s);
            match r {
                Ok(rep) => {
                    prop_assert!(!rep.log_evidence.is_nan(), "{rep:?}");
                    prop_assert!(rep.neff.is_finite());
                    check_filter(&f)?;
                }
                Err(e) => {
                    prop_assert!(matches!(e, FilterError::NonFiniteLikelihood { .. } | FilterError::ZeroLikelihood), "{e:?}");
                    prop_assert_eq!(FilterSnapshot::of(&f), before);
                }
            }
            f.resample_if_needed(&mut rng, &mut s);
            check_filter(&f)?;
        }
    }

    #[test]
    fn queries_reject_or_answer_in_range(
        seed in any::<u64>(), n in 1usize..=CAP,
        cx in mixed(0.0, 40.0), cy in mixed(0.0, 40.0), side in mixed_pos(50.0), cell in mixed_pos(10.0),
    ) {
        let f = ordinary_filter(n, seed);
        let mut s = FilterScratch::new();
        let before = FilterSnapshot::of(&f);
        for r in [f.prob_in_square(Vector2::new(cx, cy), side), f.prob_near_estimate(side)] {
            match r {
                Ok(p) => prop_assert!((0.0..=1.0).contains(&p) && side.is_finite() && side > 0.0),
                Err(e) => prop_assert_eq!(e, FilterError::InvalidArgument),
            }
        }
        match f.entropy(cell, &mut s) {
            Ok(h) => prop_assert!(h.is_finite(), "entropy({cell}) = {h}"),
            Err(e) => prop_assert_eq!(e, FilterError::InvalidArgument),
        }
        prop_assert_eq!(FilterSnapshot::of(&f), before);
    }
}

/// A roughening constant so large that the jitter overflows f32 spreads the
/// particles over the domain (the limit of an ever wider folded Gaussian); it once
/// collapsed every particle onto the domain's midpoint (`fold` of +-inf).
#[test]
fn huge_roughening_does_not_collapse_the_cloud() {
    for k in [1e36f32, 1e38, f32::MAX] {
        let cfg = FilterConfig {
            roughening: k,
            ..FilterConfig::default()
        };
        let mut rng = Rng::new(5);
        let mut f = Pf::new(field(), cfg, CAP, &whole_field(), &mut rng).unwrap();
        f.roughen(&mut rng);
        let first = f.states()[0];
        assert!(
            f.states().iter().any(|s| *s != first),
            "K = {k}: every particle at {first:?}"
        );
        for s in f.states() {
            assert!(f.domain().contains(s));
        }
    }
}

// ---- sensor ----------------------------------------------------------------

/// Every method of an accepted noise model gives finite values for finite input.
fn check_noise(m: &impl NoiseModel, rng: &mut Rng, psi: f32, z: f32) -> Result<(), TestCaseError> {
    let sigma = m.sigma();
    prop_assert!(sigma.is_finite() && sigma > 0.0);
    for d in [0.0, 1e-3, 0.5, PI, -2.0, z - psi] {
        prop_assert!(
            m.peak(d).is_finite() && m.peak(d) >= 0.0,
            "peak({d}) = {}",
            m.peak(d)
        );
        prop_assert!(
            m.peak_curvature(d).is_finite(),
            "sigma {sigma}: peak_curvature({d}) = {}",
            m.peak_curvature(d)
        );
    }
    let (f, c) = m.floor_and_entropy(psi);
    prop_assert!(
        f.is_finite() && f >= 0.0 && c.is_finite(),
        "floor {f} entropy {c}"
    );
    prop_assert_eq!(f.to_bits(), m.floor(psi).to_bits());
    let p = m.density(z, psi);
    prop_assert!(p.is_finite() && p >= 0.0, "density {p}");
    prop_assert!(m.log_density(z, psi) != f32::INFINITY && !m.log_density(z, psi).is_nan());
    let s = m.sample(psi, rng);
    prop_assert!((-PI..PI).contains(&s), "sample {s}");
    Ok(())
}

/// The two paper-like sensors, built once (the bounded model tabulates its
/// entropy at construction, which is slow in an unoptimized build).
fn sensors() -> &'static [BearingSensor; 2] {
    static S: std::sync::OnceLock<[BearingSensor; 2]> = std::sync::OnceLock::new();
    S.get_or_init(|| {
        [
            BearingSensor::bounded(0.1).unwrap(),
            BearingSensor::wrapped(0.2, 0.1).unwrap(),
        ]
    })
}

proptest! {
    #![proptest_config(cases(64))]

    #[test]
    fn sensors_reject_bad_parameters_or_are_finite_everywhere(
        sigma in mixed_pos(3.0), eps in prop_oneof![2 => 0.0f32..1.0, 1 => nasty()],
        psi in -PI..PI, z in -PI..PI, seed in any::<u64>(),
    ) {
        let mut rng = Rng::new(seed);
        match BoundedGaussian::new(sigma) {
            Ok(m) => check_noise(&m, &mut rng, psi, z)?,
            Err(e) => prop_assert_eq!(e, SensorError::InvalidSigma),
        }
        match WrappedGaussian::new(sigma, eps) {
            Ok(m) => {
                prop_assert!(eps.is_finite() && (0.0..1.0).contains(&eps));
                check_noise(&m, &mut rng, psi, z)?
            }
            Err(e) => prop_assert!(matches!(e, SensorError::InvalidSigma | SensorError::InvalidOutlier)),
        }
        // The sensors wrap exactly these models, and an accepted sensor can always be
        // tabulated: no sigma gets past the constructor only to fail later as a bad
        // bin count.
        let bounded = BearingSensor::bounded(sigma);
        prop_assert_eq!(bounded.is_ok(), BoundedGaussian::new(sigma).is_ok());
        if let Ok(s) = bounded {
            prop_assert!(Quadrature::<64>::new(s.noise(), 64).is_ok(), "sigma {sigma}");
        }
        let wrapped = BearingSensor::wrapped(sigma, eps);
        prop_assert_eq!(wrapped.is_ok(), WrappedGaussian::new(sigma, eps).is_ok());
        if let Ok(s) = wrapped {
            prop_assert!(Quadrature::<64>::new(s.noise(), 64).is_ok(), "sigma {sigma}");
        }
    }

    #[test]
    fn log_likelihood_is_never_nan_or_plus_inf_for_finite_input(
        x in mixed(1e3, 1e3), y in mixed(1e3, 1e3), tx in 0.0f32..40.0, ty in 0.0f32..40.0, z in mixed(4.0, 4.0),
    ) {
        for s in sensors() {
            let at = Vector2::new(x, y);
            let t = State::<2>::new(tx, ty);
            let ll = s.log_likelihood(z, &at, &t);
            prop_assert!(ll != f32::INFINITY);
            if x.is_finite() && y.is_finite() && z.is_finite() {
                prop_assert!(!ll.is_nan(), "ll({z}; {at:?}) = {ll}");
                let p = s.predict(&at, &t);
                prop_assert!((-PI..PI).contains(&p));
                let zz = s.sample(&at, &t, &mut Rng::new(1));
                prop_assert!((-PI..PI).contains(&zz));
            }
        }
    }
}

proptest! {
    #![proptest_config(cases(64))]

    /// A range sensor is refused with a typed error, or is finite everywhere:
    /// its densities, entropies and atoms, its samples in `[lo, c]`, and a grid
    /// that is refused with a typed error or gives finite MI on a cloud.
    #[test]
    fn range_sensors_reject_bad_parameters_or_are_finite_everywhere(
        sigma in mixed_pos(10.0), max_range in mixed_pos(500.0), altitude in mixed(-5.0, 50.0),
        miss in prop_oneof![2 => 0.0f32..1.0, 1 => nasty()], log in any::<bool>(),
        x in mixed(1e3, 1e3), z in mixed(-10.0, 600.0), seed in any::<u64>(),
    ) {
        let scale = if log { RangeScale::Log } else { RangeScale::Metres };
        let config = RangeConfig { sigma, scale, max_range, altitude, miss };
        let s = match RangeSensor::new(config) {
            Ok(s) => s,
            Err(e) => {
                prop_assert!(matches!(
                    e,
                    SensorError::InvalidSigma | SensorError::InvalidRange | SensorError::InvalidMiss
                ));
                return Ok(());
            }
        };
        let m = s.noise();
        let mut rng = Rng::new(seed);
        let t = State::<2>::new(20.0, 20.0);
        let at = Vector2::new(x, 5.0);
        let psi = s.predict(&at, &t);
        if x.is_finite() {
            prop_assert!(psi.is_finite());
            let (f, c) = m.floor_and_entropy(psi);
            prop_assert!(f == 0.0 && c.is_finite(), "floor {f} entropy {c}");
            let a = m.atom(psi);
            prop_assert!((miss..=1.0).contains(&a), "atom {a}");
            let zz = s.sample(&at, &t, &mut rng);
            prop_assert!(zz >= m.domain().lo && zz <= s.no_return(), "sample {zz}");
            if z.is_finite() {
                let ll = s.log_likelihood(z, &at, &t);
                prop_assert!(ll != f32::INFINITY && !ll.is_nan(), "ll {ll}");
            }
        }
        for d in [0.0, 0.5 * sigma, 3.0 * sigma] {
            prop_assert!(m.peak(d).is_finite() && m.peak_curvature(d).is_finite());
        }
        match Quadrature::<256>::new(m, 256) {
            Ok(quad) => {
                let f = ordinary_filter(CAP, seed);
                let mut scratch = Box::new(MiScratch::<CAP, 16384>::new());
                for method in [MiMethod::Fast, MiMethod::Direct] {
                    let mi = Mi::new(&s, &quad, method).unwrap();
                    let r = mi.single(&f, Vector2::new(10.0, 10.0), &mut scratch).unwrap();
                    prop_assert!(r.mi.is_finite() && r.h_z.is_finite(), "{r:?}");
                    let r = mi.pair(&f, Vector2::new(10.0, 10.0), Vector2::new(30.0, 5.0), &mut scratch);
                    match r {
                        Ok(r) => prop_assert!(r.mi.is_finite(), "{r:?}"),
                        Err(e) => prop_assert!(matches!(e, MiError::ScratchTooSmall { .. }), "{e:?}"),
                    }
                }
            }
            Err(e) => prop_assert!(matches!(e, MiError::CensorGrid { .. } | MiError::KernelTooWide { .. }), "{e:?}"),
        }
    }
}

// ---- info ------------------------------------------------------------------

const MQ: usize = 32;

proptest! {
    #![proptest_config(cases(32))]

    #[test]
    fn mi_rejects_non_finite_positions_and_is_finite_elsewhere(
        seed in any::<u64>(), n in 1usize..=CAP,
        ax in mixed(1e3, 1e3), ay in mixed(1e3, 1e3), bx in mixed(0.0, 40.0), by in mixed(0.0, 40.0),
        i in 0usize..4, direct in any::<bool>(), wrapped in any::<bool>(),
    ) {
        let f = ordinary_filter(n, seed);
        let before = FilterSnapshot::of(&f);
        let sensor = &sensors()[usize::from(wrapped)];
        let quad = Quadrature::<MQ>::new(sensor.noise(), MQ).unwrap();
        let method = if direct { MiMethod::Direct } else { MiMethod::Fast };
        let mi = Mi::new(sensor, &quad, method).unwrap();
        let mut scratch: Box<MiScratch<CAP, { cosearch_tests::full_work(CAP, MQ) }>> = Box::new(MiScratch::new());
        let (a, b) = (Vector2::new(ax, ay), Vector2::new(bx, by));
        let fin = |v: &Vector2<f32>| v.iter().all(|c| c.is_finite());
        let ok = |r: &cosearch_core::MiResult| r.mi.is_finite() && r.mi >= 0.0 && r.h_z.is_finite() && r.h_z_given_theta.is_finite();
        let check = |r: Result<cosearch_core::MiResult, MiError>, good: bool| -> Result<(), TestCaseError> {
            match r {
                Ok(r) => prop_assert!(good && ok(&r), "{r:?}"),
                Err(e) => prop_assert!(!good && e == MiError::NonFinitePosition, "{e:?}"),
            }
            Ok(())
        };
        check(mi.single(&f, a, &mut scratch), fin(&a))?;
        check(mi.pair(&f, a, b, &mut scratch), fin(&a) && fin(&b))?;
        check(mi.joint(&f, &[a], &mut scratch), fin(&a))?;
        check(mi.joint(&f, &[a, b, Vector2::new(20.0, 1.0)], &mut scratch), fin(&a) && fin(&b))?;
        prop_assert_eq!(mi.joint(&f, &[], &mut scratch).unwrap_err(), MiError::TeamSize);
        let four = [Vector2::new(1.0, 1.0); 4];
        prop_assert_eq!(mi.joint(&f, &four, &mut scratch).unwrap_err(), MiError::TeamSize);
        let team = [a, b, Vector2::new(20.0, 1.0)];
        match mi.pairwise_objective(&f, &team, i, &mut scratch) {
            Ok(v) => prop_assert!(i < 3 && fin(&a) && fin(&b) && v.is_finite(), "{v}"),
            Err(e) => prop_assert!(
                (i >= 3 && e == MiError::VehicleIndex) || (i < 3 && e == MiError::NonFinitePosition),
                "{e:?}"
            ),
        }
        prop_assert_eq!(mi.pairwise_objective(&f, &[], 0, &mut scratch).unwrap_err(), MiError::TeamSize);
        let h = weight_entropy(&f);
        prop_assert!(h.is_finite() && h >= -1e-6);
        prop_assert_eq!(FilterSnapshot::of(&f), before);
    }

    #[test]
    fn quadrature_and_engine_reject_bad_grids(
        q in prop_oneof![Just(0usize), Just(3), Just(MQ + 1), Just(usize::MAX), 4usize..=MQ],
        sigma in prop_oneof![Just(0.1f32), Just(0.3), 1e-3f32..3.0],
    ) {
        let sensor = BearingSensor::bounded(sigma).unwrap();
        match Quadrature::<MQ>::new(sensor.noise(), q) {
            Ok(quad) => {
                prop_assert!((4..=MQ).contains(&q));
                prop_assert!(quad.bin_width().is_finite() && quad.bin_width() > 0.0);
                // Another model's grid is refused by name.
                let other = BearingSensor::bounded(sigma * 1.5 + 0.01).unwrap();
                prop_assert_eq!(Mi::new(&other, &quad, MiMethod::Fast).unwrap_err(), MiError::QuadratureMismatch);
                let good = Quadrature::<MQ>::new(other.noise(), 8).unwrap();
                prop_assert_eq!(Mi::with_pair_grid(&other, &good, &quad, MiMethod::Fast).unwrap_err(), MiError::QuadratureMismatch);
                let mi = Mi::new(&sensor, &quad, MiMethod::Fast).unwrap();
                let need = mi.pair_work_floats();
                // Work too small is an Err naming both sizes, never a truncation.
                let f = ordinary_filter(8, 1);
                let mut tiny: Box<MiScratch<CAP, 16>> = Box::new(MiScratch::new());
                let r = mi.pair(&f, Vector2::new(1.0, 1.0), Vector2::new(39.0, 1.0), &mut tiny);
                if need > 16 {
                    prop_assert_eq!(r.unwrap_err(), MiError::ScratchTooSmall { needed: need, capacity: 16 });
                } else {
                    prop_assert!(r.is_ok());
                }
            }
            Err(e) => prop_assert_eq!(e, MiError::InvalidBins { requested: q, capacity: MQ }),
        }
    }

    #[test]
    fn memo_never_answers_for_another_kind_or_position(
        a in prop::array::uniform2(mixed(0.0, 40.0)), payload in any::<u32>(), v in -10.0f32..10.0,
    ) {
        let mut memo = MiMemo::<64>::new();
        prop_assert_eq!(memo.single(a, || v).to_bits(), v.to_bits());
        // A pair whose second position is any NaN (every payload, the all-ones one too)
        // is a different term from the single at `a`.
        let nan = f32::from_bits(payload | 0x7f80_0000 | 1);
        let w = v + 1.0;
        prop_assert_eq!(memo.pair(a, [nan, nan], || w).to_bits(), w.to_bits());
        prop_assert_eq!(memo.single(a, || f32::NAN).to_bits(), v.to_bits());
        let all_ones = f32::from_bits(u32::MAX);
        prop_assert_eq!(memo.pair(a, [all_ones, all_ones], || w).to_bits(), w.to_bits());
        prop_assert_eq!(memo.single(a, || f32::NAN).to_bits(), v.to_bits());
    }
}

// ---- vehicle ---------------------------------------------------------------

fn kin(p: [f32; 2], v: [f32; 2]) -> Kinematics {
    Kinematics {
        position: Vector2::from(p),
        velocity: Vector2::from(v),
    }
}

/// A state the dynamics accept: random controls flown from rest.
fn reachable(d: &Dynamics, rng: &mut Rng) -> Kinematics {
    let f = d.field();
    let mut k = kin(
        [
            rng.uniform_in(f.lo()[0], f.hi()[0]),
            rng.uniform_in(f.lo()[1], f.hi()[1]),
        ],
        [0.0, 0.0],
    );
    let u = d.u_max();
    for _ in 0..rng.below(6) {
        let c = Vector2::new(rng.uniform_in(-1.0, 1.0) * u, rng.uniform_in(-1.0, 1.0) * u);
        k = d.step(&k, c);
    }
    k
}

fn box_ok(b: &ControlBox) -> bool {
    (0..2).all(|a| b.lo[a].is_finite() && b.hi[a].is_finite() && b.lo[a] <= b.hi[a])
}

proptest! {
    #![proptest_config(cases(128))]

    #[test]
    fn dynamics_reject_bad_limits_or_keep_every_state_valid(
        dt in mixed_pos(2.0), u_max in mixed_pos(3.0), v_max in mixed_pos(8.0), seed in any::<u64>(),
        u in prop::array::uniform2(mixed(3.0, 3.0)),
    ) {
        let d = match Dynamics::new(dt, u_max, v_max, field()) {
            Ok(d) => d,
            Err(e) => {
                prop_assert_eq!(e, VehicleError::InvalidLimits);
                return Ok(());
            }
        };
        prop_assert!(dt.is_finite() && dt > 0.0 && u_max.is_finite() && u_max > 0.0 && v_max.is_finite() && v_max > 0.0);
        let mut rng = Rng::new(seed);
        let (a, b) = (reachable(&d, &mut rng), reachable(&d, &mut rng));
        for k in [a, b] {
            prop_assert!(d.check(&k).is_ok(), "{k:?}");
            let bx = d.control_box(&k);
            prop_assert!(box_ok(&bx), "{bx:?}");
            prop_assert!(bx.contains(&bx.clamp(Vector2::from(u))));
            let next = d.step(&k, Vector2::from(u));
            prop_assert!(d.check(&next).is_ok(), "step({k:?}, {u:?}) = {next:?}");
            prop_assert_eq!(d.next_position(&k, Vector2::from(u)), next.position);
            let brake = d.braking_control(&k);
            prop_assert!(brake.iter().all(|c| c.is_finite()));
        }
        let s = d.stopping_separation(&a, &b);
        prop_assert!(s.is_finite() && s >= 0.0, "{s}");
        let (na, nb) = (d.step(&a, Vector2::from(u)), d.step(&b, Vector2::zeros()));
        let s = d.step_separation(&a, &na, &b, &nb);
        prop_assert!(s.is_finite() && s >= 0.0, "{s}");
    }

    #[test]
    fn check_rejects_bad_states_and_step_repairs_them(
        p in prop::array::uniform2(mixed(0.0, 40.0)), v in prop::array::uniform2(mixed(4.0, 4.0)),
        u in prop::array::uniform2(mixed(3.0, 3.0)),
    ) {
        let d = Dynamics::new(1.0, 1.0, 4.0, field()).unwrap();
        let k = kin(p, v);
        let valid = p.iter().all(|x| (0.0..=40.0).contains(x)) && v.iter().all(|x| x.is_finite() && x.abs() <= 4.0);
        match d.check(&k) {
            Ok(()) => prop_assert!(valid),
            Err(e) => prop_assert!(!valid && e == VehicleError::InvalidState),
        }
        // Even from an invalid state, the box and the step come out finite.
        let bx = d.control_box(&k);
        prop_assert!(box_ok(&bx), "{bx:?}");
        let c = bx.clamp(Vector2::from(u));
        prop_assert!(c.iter().all(|x| x.is_finite()) && bx.contains(&c));
        prop_assert!(bx.center().iter().all(|x| x.is_finite()));
        if valid {
            prop_assert!(d.check(&d.step(&k, Vector2::from(u))).is_ok());
        }
        let s = segment_separation(k.position, k.position, Vector2::new(3.0, 4.0), Vector2::new(5.0, 6.0));
        // NaN only for non-finite input (a huge position may overflow the norm to +inf).
        if k.position.iter().all(|x| x.is_finite()) {
            prop_assert!(!s.is_nan() && s >= 0.0, "{s}");
        }
    }
}

// ---- penalty ---------------------------------------------------------------

proptest! {
    #![proptest_config(cases(256))]

    #[test]
    fn penalties_reject_bad_parameters_or_stay_finite(
        d_min in mixed_pos(5.0), gamma in prop_oneof![2 => 2.0f32..6.0, 1 => nasty()],
        beta0 in mixed_pos(5.0), alpha in prop_oneof![2 => 0.01f32..0.99, 1 => nasty()],
        d in prop_oneof![2 => 0.0f32..10.0, 1 => finite_nasty().prop_map(f32::abs)],
        a in prop::array::uniform2(mixed(40.0, 40.0)), b in prop::array::uniform2(-40.0f32..40.0),
    ) {
        match CollisionPenalty::new(d_min, gamma) {
            Ok(p) => {
                prop_assert!(d_min.is_finite() && d_min > 0.0 && gamma.is_finite() && gamma >= 2.0);
                let v = p.of_separation(d);
                prop_assert!(v.is_finite() && v >= 0.0, "d_min {d_min} gamma {gamma}: P({d}) = {v}");
                // The peak is not a saturated stand-in for an overflow.
                prop_assert!(p.of_separation(0.0) < f32::MAX, "d_min {d_min} gamma {gamma}");
                let v = p.violation(d);
                prop_assert!(v.is_finite() && v >= 0.0);
                prop_assert_eq!(p.violation(f32::NAN), f32::INFINITY);
                let (a, b) = (Vector2::from(a), Vector2::from(b));
                let v = p.pair(&a, &b);
                prop_assert!(!v.is_nan() && v >= 0.0);
                if a.iter().all(|x| x.is_finite()) {
                    prop_assert!(v.is_finite(), "{v}");
                }
                let own = [Vector2::new(0.5, -0.5), b];
                let other = [Vector2::new(-1.0, 1.0), b];
                let c = p.consensus(&own, [&other[..]]);
                prop_assert!(c.is_finite() && c >= 0.0, "consensus {c}");
            }
            Err(e) => prop_assert!(matches!(e, PenaltyError::InvalidGamma | PenaltyError::InvalidSeparation | PenaltyError::Overflow), "{e:?}"),
        }
        match BetaSchedule::new(beta0, alpha) {
            Ok(s) => {
                prop_assert!(beta0.is_finite() && beta0 > 0.0 && alpha > 0.0 && alpha < 1.0);
                let mut beta = s.beta0();
                for _ in 0..200 {
                    beta = s.next(beta);
                    prop_assert!(beta.is_finite() && beta > 0.0 && (1.0 / beta).is_finite());
                }
            }
            Err(e) => prop_assert_eq!(e, PenaltyError::InvalidSchedule),
        }
    }
}

// ---- optimize --------------------------------------------------------------

fn box_strategy() -> impl Strategy<Value = ControlBox> {
    (prop::array::uniform4(prop_oneof![3 => -5.0f32..5.0, 1 => finite_nasty()])).prop_map(
        |[a, b, c, d]| ControlBox {
            lo: Vector2::new(a.min(b), c.min(d)),
            hi: Vector2::new(a.max(b), c.max(d)),
        },
    )
}

fn cfg_strategy() -> impl Strategy<Value = OptimizerConfig> {
    (0usize..9, mixed_pos(0.1), 0usize..80, 0usize..3).prop_map(
        |(coarse, min_step, max_evals, sweeps)| OptimizerConfig {
            coarse,
            min_step,
            max_evals,
            sweeps,
        },
    )
}

proptest! {
    #![proptest_config(cases(192))]

    #[test]
    fn optimizer_stays_in_the_box_whatever_f_returns(
        bx in box_strategy(), cfg in cfg_strategy(),
        seed in prop::option::of(prop::array::uniform2(mixed(5.0, 5.0))),
        values in prop::collection::vec(mixed(10.0, 10.0), 1..16),
        bx2 in box_strategy(),
    ) {
        let inside = |b: &ControlBox, x: &Vector2<f32>| x.iter().all(|c| c.is_finite()) && b.contains(x);
        // f may see grid points a rounding step past the box (`lo + (hi - lo) * 1`
        // can exceed hi by an ulp; harmless, as the result is clamped, and left so
        // to keep planned controls bit-identical), but never a non-finite point.
        let near = |b: &ControlBox, x: &Vector2<f32>| (0..2).all(|a| {
            let tol = 4.0 * f32::EPSILON * b.lo[a].abs().max(b.hi[a].abs());
            x[a].is_finite() && x[a] >= b.lo[a] - tol && x[a] <= b.hi[a] + tol
        });
        let mut k = 0;
        let mut outside = None;
        let opt = maximize_2d(
            |x| {
                if !near(&bx, &x) { outside = Some(x); }
                k += 1;
                values[k % values.len()]
            },
            &bx, seed.map(Vector2::from), &cfg,
        );
        prop_assert!(outside.is_none(), "f evaluated at {outside:?} outside {bx:?}");
        prop_assert!(inside(&bx, &opt.x), "{opt:?} outside {bx:?}");
        prop_assert!(!opt.value.is_nan());
        prop_assert!(opt.evals <= cfg.max_evals.max(1) && opt.evals == k);

        let boxes = [bx, bx2];
        let mut x = [Vector2::new(f32::NAN, 1e30), Vector2::from(seed.unwrap_or([0.0, 0.0]))];
        let mut outside = None;
        let mut k = 0;
        let opt = maximize_blocks(
            |u| {
                if !(near(&boxes[0], &u[0]) && near(&boxes[1], &u[1])) { outside = Some([u[0], u[1]]); }
                k += 1;
                values[k % values.len()]
            },
            &boxes, &mut x, &cfg,
        );
        prop_assert!(outside.is_none(), "f evaluated at {outside:?} outside {boxes:?}");
        prop_assert!(inside(&boxes[0], &x[0]) && inside(&boxes[1], &x[1]), "{x:?}");
        prop_assert!(!opt.value.is_nan());
        prop_assert!(opt.evals <= cfg.max_evals.max(1));
    }
}

// ---- planner ---------------------------------------------------------------

const PV: usize = 3;

/// A cheap objective that returns nasty values at some points.
struct Nasty {
    values: Vec<f32>,
    k: usize,
}

impl TeamObjective for Nasty {
    fn single(&mut self, at: Vector2<f32>) -> f32 {
        self.k += 1;
        -(at - Vector2::new(20.0, 20.0)).norm() + self.values[self.k % self.values.len()]
    }
    fn pair(&mut self, a: Vector2<f32>, b: Vector2<f32>) -> f32 {
        self.single(a) + self.single(b)
    }
}

/// The paper's penalty and schedule, with the given protocol parameters and a
/// small optimizer budget.
fn planner_config(
    mode: Mode,
    eps: f32,
    settle: f32,
    round_cap: u8,
    timeout_ticks: u64,
) -> PlannerConfig {
    PlannerConfig {
        mode,
        eps,
        settle,
        round_cap,
        timeout_ticks,
        optimizer: OptimizerConfig {
            max_evals: 24,
            ..OptimizerConfig::default()
        },
        ..paper::PARAMS.planner_config().unwrap()
    }
}

fn paper_dynamics() -> Dynamics {
    paper::PARAMS.dynamics().unwrap()
}

/// The planner's observable state, floats as bits.
fn planner_state(p: &Planner<PV>) -> (bool, u8, Option<Vec<u32>>, Option<Vec<u32>>) {
    let latest = p.latest().map(|p| proposal_bits(p, PV));
    let control = p.control().map(|u| bits([u[0], u[1]]));
    (p.is_done(), p.rounds(), latest, control)
}

/// A proposal's controls are finite and inside their vehicles' boxes.
fn proposal_ok(p: &Proposal<PV>, d: &Dynamics, team: &[Kinematics]) -> bool {
    p.beta.is_finite()
        && p.beta > 0.0
        && (0..team.len()).all(|i| {
            let bx = d.control_box(&team[i]);
            [p.controls[i], p.reference[i]]
                .iter()
                .all(|u| u.iter().all(|c| c.is_finite()) && bx.contains(u))
        })
}

/// Whether a planner takes proposal `p` in: structure only (finite beta > 0,
/// finite controls within u_max, a valid sender state); the receiver clamps the
/// controls into its boxes when it acts.
fn proposal_accepted(p: &Proposal<PV>, d: &Dynamics) -> bool {
    let ok = |u: &Vector2<f32>| u.iter().all(|c| c.is_finite() && c.abs() <= d.u_max());
    p.beta.is_finite()
        && p.beta > 0.0
        && d.check(&p.state).is_ok()
        && (0..usize::from(p.n).min(PV)).all(|i| ok(&p.controls[i]) && ok(&p.reference[i]))
}

fn ordinary_team() -> Vec<Kinematics> {
    vec![
        kin([5.0, 5.0], [0.0, 0.0]),
        kin([9.0, 5.0], [1.0, 0.0]),
        kin([5.0, 9.0], [0.0, -1.0]),
    ]
}

proptest! {
    #![proptest_config(cases(48))]

    #[test]
    fn planner_config_and_team_are_checked(
        eps in mixed_pos(0.1), settle in mixed_pos(0.1), round_cap in 0u8..4, timeout in 0u64..4,
        id in 0usize..5, n in 0usize..5, pairwise in any::<bool>(),
    ) {
        let mode = if pairwise { Mode::Pairwise } else { Mode::Single };
        let cfg = planner_config(mode, eps, settle, round_cap, timeout);
        let cfg_ok = eps.is_finite() && eps > 0.0 && settle.is_finite() && settle > 0.0 && round_cap >= 1 && timeout >= 1;
        let team_ok = (1..=PV).contains(&n) && id < n;
        match Planner::<PV>::new(id, n, cfg, paper_dynamics()) {
            Ok(_) => prop_assert!(cfg_ok && team_ok),
            Err(PlanError::Team) => prop_assert!(!team_ok),
            Err(PlanError::InvalidConfig) => prop_assert!(team_ok && !cfg_ok),
            Err(e) => prop_assert!(false, "{e:?}"),
        }
        let team = ordinary_team();
        let n = n.clamp(1, PV);
        match centralized::<PV>(&team[..n], &paper_dynamics(), &cfg, |x| -x.iter().map(|p| p.norm()).sum::<f32>()) {
            Ok(u) => {
                prop_assert!(cfg_ok);
                for i in 0..n {
                    prop_assert!(paper_dynamics().control_box(&team[i]).contains(&u[i]));
                }
            }
            Err(e) => prop_assert!(!cfg_ok && e == PlanError::InvalidConfig, "{e:?}"),
        }
    }

    #[test]
    fn planner_rejects_bad_states_and_proposals_unchanged(
        p in prop::array::uniform2(mixed(0.0, 40.0)), v in prop::array::uniform2(mixed(4.0, 4.0)),
        which in 0usize..3, pairwise in any::<bool>(),
        values in prop::collection::vec(mixed(1.0, 1.0), 1..8),
        c in prop::array::uniform4(mixed(1.0, 1.0)), beta in mixed_pos(2.0),
        step_off in 0u32..2, n_off in 0u8..2, from in 0u8..4, optimizer in cfg_strategy(),
    ) {
        let mode = if pairwise { Mode::Pairwise } else { Mode::Single };
        let d = paper_dynamics();
        let mut obj = Nasty { values, k: 0 };
        let mut team = ordinary_team();
        // Vehicle 1 so that `begin` does not act at once; any optimizer budget and
        // step (a negative min_step once hung the planner).
        let cfg = PlannerConfig { optimizer, ..planner_config(mode, 0.05, 1e-3, 4, 2) };
        let mut pl = Planner::<PV>::new(1, PV, cfg, d).unwrap();
        prop_assert!(pl.begin(7, &team, 0, &mut obj).unwrap().is_none());
        let before = planner_state(&pl);
        // A bad team state: Err, nothing changed.
        let bad = kin(p, v);
        let bad_ok = d.check(&bad).is_ok();
        team[which] = bad;
        match pl.clone().begin(8, &team, 1, &mut obj) {
            Ok(_) => prop_assert!(bad_ok),
            Err(e) => prop_assert!(!bad_ok && e == PlanError::State(VehicleError::InvalidState), "{e:?}"),
        }
        if !bad_ok {
            prop_assert!(pl.begin(8, &team, 1, &mut obj).is_err());
            prop_assert_eq!(planner_state(&pl), before.clone());
            prop_assert!(pl.begin(8, &team[..2], 1, &mut obj) == Err(PlanError::Team));
            prop_assert_eq!(planner_state(&pl), before.clone());
        }
        let team = ordinary_team();
        // A proposal with nasty content: ignored unless well formed.
        let mut controls = [Vector2::zeros(); PV];
        controls[0] = Vector2::new(c[0], c[1]);
        controls[2] = Vector2::new(c[2], c[3]);
        let prop_in = Proposal::<PV> {
            from, step: 7 + step_off, round: 1, beta, done: false, n: PV as u8 + n_off,
            controls, reference: controls,
            state: team[usize::from(from).min(PV - 1)], stale: 0, lost: 0,
        };
        let well_formed = step_off == 0 && n_off == 0 && usize::from(from) < PV && proposal_accepted(&prop_in, &d);
        let out = pl.on_proposal(&prop_in, 2, &mut obj);
        if !well_formed {
            prop_assert!(out.is_none());
            prop_assert_eq!(planner_state(&pl), before.clone());
        }
        if let Some(o) = out {
            prop_assert!(proposal_ok(&o, &d, &team), "{o:?}");
        }
        // Driving the step to its end with nasty objective values: every proposal
        // stays finite and inside the boxes, and the plan is finished by the cap.
        for tick in 3..40 {
            if let Some(o) = pl.poll(tick, &mut obj) {
                prop_assert!(proposal_ok(&o, &d, &team), "{o:?}");
            }
        }
        prop_assert!(pl.is_done());
        if let Some(l) = pl.latest() {
            prop_assert!(proposal_ok(l, &d, &team));
        }
        let u = [Vector2::new(c[0], c[1]), Vector2::new(c[2], c[3]), Vector2::zeros()];
        for viol in [pl.violation(&u), pl.stopping_violation(&u), pl.violation(&u[..1])] {
            prop_assert!(!viol.is_nan() && viol >= 0.0, "{viol}");
        }
    }
}

// ---- agent -----------------------------------------------------------------

const AN: usize = 64;
const AQ: usize = 32;
type TestAgent = Agent<BearingSensor, AN, PV, AQ>;

fn agent_config(id: u8) -> AgentConfig {
    let team = ordinary_team();
    AgentConfig {
        id,
        team: PV,
        strategy: Team::Single,
        dynamics: paper_dynamics(),
        planner: planner_config(Mode::Single, 0.05, 1e-3, 4, 2),
        filter: FilterConfig::default(),
        particles: AN,
        prior: whole_field(),
        bins: AQ,
        pair_bins: AQ,
        method: MiMethod::Fast,
        seed: 3,
        start: team[usize::from(id)],
    }
}

fn agent_state(a: &TestAgent) -> (u32, Vec<u32>, FilterSnapshot) {
    let k = a.kinematics();
    (
        a.step(),
        bits([k.position[0], k.position[1], k.velocity[0], k.velocity[1]]),
        FilterSnapshot::of(a.filter()),
    )
}

fn agent_ok(a: &TestAgent) -> Result<(), TestCaseError> {
    prop_assert!(
        paper_dynamics().check(&a.kinematics()).is_ok(),
        "{:?}",
        a.kinematics()
    );
    let f = a.filter();
    for s in f.states() {
        prop_assert!(f.domain().contains(s));
    }
    prop_assert!(f.weights().iter().all(|w| w.is_finite() && *w >= 0.0));
    Ok(())
}

proptest! {
    #![proptest_config(cases(16))]

    #[test]
    fn agent_construction_rejects_bad_config(
        particles in prop_oneof![Just(0usize), Just(AN + 1), 1usize..=AN],
        bins in prop_oneof![Just(0usize), Just(3), Just(AQ + 1), 4usize..=AQ],
        prior in prior_strategy(),
        p in prop::array::uniform2(mixed(0.0, 40.0)), v in prop::array::uniform2(mixed(4.0, 4.0)),
        id in 0u8..4, team in 0usize..5, joint in any::<bool>(),
        eps in mixed_pos(0.1), neff_fraction in prop_oneof![3 => 0.1f32..=1.0, 1 => nasty()],
        roughening in prop_oneof![3 => 0.0f32..1.0, 1 => nasty()],
    ) {
        let mut cfg = agent_config(0);
        cfg.planner.eps = eps;
        cfg.filter.neff_fraction = neff_fraction;
        cfg.filter.roughening = roughening;
        cfg.particles = particles;
        cfg.bins = bins;
        cfg.prior = prior;
        cfg.start = kin(p, v);
        cfg.id = id;
        cfg.team = team;
        if joint { cfg.strategy = Team::Joint; }
        match TestAgent::new(&cfg, sensor_of()).map(Box::new) {
            Ok(a) => agent_ok(&a)?,
            Err(e) => prop_assert!(matches!(e,
                AgentError::Filter(_) | AgentError::Mi(MiError::InvalidBins { .. }) | AgentError::Vehicle(VehicleError::InvalidState)
                | AgentError::Plan(PlanError::Team | PlanError::InvalidConfig) | AgentError::JointTeamTooLarge), "{e:?}"),
        }
    }

    #[test]
    fn agent_rejects_bad_input_unchanged_and_never_takes_nan(
        p in prop::array::uniform2(mixed(0.0, 40.0)), v in prop::array::uniform2(mixed(4.0, 4.0)),
        z in mixed(4.0, 4.0), peer in 0usize..4, u in prop::array::uniform2(mixed(2.0, 2.0)),
        c in prop::array::uniform2(mixed(1.0, 1.0)), beta in mixed_pos(2.0), step_off in 0u32..2,
    ) {
        let mut a = Box::new(TestAgent::new(&agent_config(1), sensor_of()).unwrap());
        let before = agent_state(&a);
        let k = kin(p, v);
        let k_ok = paper_dynamics().check(&k).is_ok();
        match a.set_kinematics(k) {
            Ok(()) => prop_assert!(k_ok),
            Err(e) => {
                prop_assert!(!k_ok && e == AgentError::Vehicle(VehicleError::InvalidState));
                prop_assert_eq!(agent_state(&a), before.clone());
            }
        }
        match a.set_peer(peer, k) {
            Ok(()) => prop_assert!(k_ok && peer < PV && peer != 1),
            Err(e) => prop_assert!(e == AgentError::UnknownVehicle || (!k_ok && e == AgentError::Vehicle(VehicleError::InvalidState)), "{e:?}"),
        }
        // Measurements with nasty content are queued (the wire format carries them) and
        // rejected at fusion, leaving the filter bit-identical.
        let mut a = Box::new(TestAgent::new(&agent_config(1), sensor_of()).unwrap());
        let before = agent_state(&a);
        let m = Measurement { vehicle: 0, step: 0, position: p, velocity: v, z };
        a.receive(&Message::Measurement(m), 0).unwrap();
        a.sense(z).unwrap();
        // The peer's measurement is bad if z or its position is not finite, the own
        // one if z is not.
        let bad = u8::from(!(z.is_finite() && p.iter().all(|x| x.is_finite()))) + u8::from(!z.is_finite());
        let r = a.fuse();
        // Each is fused, rejected, or kept out by the consistency monitor (a
        // reading no particle predicts sets its sender aside).
        prop_assert_eq!(u32::from(r.fused + r.rejected + r.set_aside + r.stuck), 2);
        prop_assert!(r.rejected >= bad, "{r:?}");
        if bad == 2 {
            prop_assert!(!r.resampled);
            prop_assert_eq!(agent_state(&a), before.clone());
        }
        agent_ok(&a)?;
        // Messages from outside the team or a future step are typed errors.
        let hb = |vehicle: u8, step: u32| Message::<PV>::Heartbeat(Heartbeat { vehicle, step });
        prop_assert_eq!(a.receive(&hb(PV as u8, 0), 0), Err(AgentError::UnknownVehicle));
        prop_assert_eq!(a.receive(&hb(0, 1), 0), Err(AgentError::WrongStep));
        // A proposal with nasty floats is ignored by the planner.
        a.plan(0).unwrap();
        let planned = a.planner().latest().map(|p| proposal_bits(p, PV));
        let mut controls = [Vector2::zeros(); PV];
        controls[0] = Vector2::from(c);
        let team = ordinary_team();
        let bad = Proposal::<PV> {
            from: 0, step: step_off, round: 1, beta, done: false, n: PV as u8, controls, reference: controls,
            state: team[0], stale: 0, lost: 0,
        };
        let ok = step_off == 0 && proposal_accepted(&bad, &paper_dynamics());
        let wire = Message::Proposal(ProposalWire::from(&bad));
        match a.receive(&wire, 1) {
            Ok(Some(Message::Proposal(w))) => {
                let out = Proposal::from_wire(&w).unwrap();
                prop_assert!(ok && proposal_ok(&out, &paper_dynamics(), &team), "{out:?}");
            }
            Ok(_) => if !ok { prop_assert_eq!(a.planner().latest().map(|p| proposal_bits(p, PV)), planned); },
            Err(e) => prop_assert!(step_off > 0 && e == AgentError::WrongStep, "{e:?}"),
        }
        for tick in 2..30 {
            a.poll(tick).unwrap();
        }
        let uc = a.control().unwrap_or(Vector2::from(u));
        prop_assert!(uc.iter().all(|x| x.is_finite()));
        a.advance(Vector2::from(u));
        agent_ok(&a)?;
    }
}

fn sensor_of() -> BearingSensor {
    sensors()[0].clone()
}

/// A negative `min_step` once kept the compass search looping forever on a zero
/// step that evaluates nothing (here it must end within the evaluation cap).
#[test]
fn optimizer_with_negative_min_step_terminates() {
    let bx = ControlBox {
        lo: Vector2::new(-1.0, -1.0),
        hi: Vector2::new(1.0, 1.0),
    };
    for min_step in [-1.0f32, -f32::MAX, f32::NEG_INFINITY, -1e-40] {
        let cfg = OptimizerConfig {
            min_step,
            max_evals: 1000,
            ..OptimizerConfig::default()
        };
        let opt = maximize_2d(|x| -x.norm(), &bx, None, &cfg);
        assert!(bx.contains(&opt.x) && opt.evals <= 1000, "{opt:?}");
    }
}

/// Inputs pinned exactly that the properties above draw only some of the time.
#[test]
fn regressions_found_by_bad_input() {
    // A sigma whose variance overflows would make g'' NaN, so it is refused up front.
    for sigma in [1.9e19f32, 1e30, f32::MAX] {
        assert_eq!(BoundedGaussian::new(sigma), Err(SensorError::InvalidSigma));
        assert_eq!(
            WrappedGaussian::new(sigma, 0.1),
            Err(SensorError::InvalidSigma)
        );
    }
    let ok = BearingSensor::bounded(1e19).unwrap();
    assert!(Quadrature::<MQ>::new(ok.noise(), MQ).is_ok());
    // d_min^gamma overflowing gave an infinite collision penalty.
    assert_eq!(
        CollisionPenalty::new(1e30, 2.0),
        Err(PenaltyError::Overflow)
    );
    assert_eq!(
        CollisionPenalty::new(2.0, 1e30),
        Err(PenaltyError::Overflow)
    );
    let p = CollisionPenalty::new(0.5, 1e30).unwrap();
    let far = [Vector2::new(1e20, 0.0)];
    assert_eq!(p.consensus(&[Vector2::zeros()], [&far[..]]), f32::MAX);
    // fold on a box wider than half the f32 range returned NaN.
    let wide = Domain::new([-3e38, 0.0], [0.0, 1.0]).unwrap();
    let mut s = State::<2>::new(f32::MAX, 0.5);
    wide.fold(&mut s);
    assert!(wide.contains(&s), "{s:?}");
    // maximize_2d over a box wider than f32::MAX evaluated f at NaN.
    let bx = ControlBox {
        lo: Vector2::new(-f32::MAX, -1.0),
        hi: Vector2::new(f32::MAX, 1.0),
    };
    let opt = maximize_2d(
        |x| {
            assert!(x.iter().all(|c| c.is_finite()), "f at {x:?}");
            -x[1].abs()
        },
        &bx,
        None,
        &OptimizerConfig::default(),
    );
    assert!(bx.contains(&opt.x));
    assert!(bx.center().iter().all(|c| c.is_finite()));
    let high = ControlBox {
        lo: Vector2::new(2e38, 2e38),
        hi: Vector2::new(3e38, 3e38),
    };
    assert!(
        high.contains(&high.center()) && high.contains(&high.clamp(Vector2::new(f32::NAN, 0.0)))
    );
}
