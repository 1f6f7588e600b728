//! Range-only sensing with a maximum range: the censored Gaussian noise model
//! and the range sensor built on it.
//!
//! A vehicle flying at `altitude` above a target on the surface predicts the
//! slant range `d = sqrt(dx^2 + dy^2 + altitude^2)`. The reading is
//! `z = psi + sigma n`, n standard normal, with `psi = d` (noise in metres) or
//! `psi = ln d` (noise proportional to distance: `sigma` is then the relative
//! error, and readings are natural logarithms of metres). A reading at or
//! beyond the maximum range `c` (`ln` of it on the log scale) is not a number
//! but "no return", and a return is also missed outright with probability
//! `miss`. So, with `u = (c - psi) / sigma`:
//!
//! - a return `z < c` has density `(1 - miss) N(z; psi, sigma^2)`;
//! - "no return" has probability `A(psi) = miss + (1 - miss) Phi(-u)`;
//! - the conditional entropy (nats, the continuous part against dz, the atom
//!   against counting measure, as the MI engine takes them) is
//!   `c(psi) = (1 - miss) [Phi(u) (ln(sigma sqrt(2 pi)) + 1/2) - u phi(u) / 2]
//!   - (1 - miss) Phi(u) ln(1 - miss) - A ln A`,
//!   from `int_{-inf}^{u} phi(t) t^2 dt = Phi(u) - u phi(u)`.
//!
//! "No return" is a measurement (negative information), not a dropout: it
//! tells the filter the target is probably out of range. The sensor reports it
//! as the reading `c` itself ([`RangeSensor::no_return`]); any reading at or
//! above `c` means the same.
//!
//! The measurement domain Z runs from `lo = psi_min - 6 sigma` (predictions never
//! fall below `psi_min`, the altitude or 0.1 m, so the mass below `lo` is under
//! 1e-9 and is left out) to `c + 8 sigma`: the MI grid extends 8 sigma beyond
//! the maximum range so that predictions of targets out of range, clamped to its
//! top, still place their kernels beyond `c` (the grid's bins from `c` up are not
//! readings; see `info::quadrature`).
//!
//! Invariants: the constructor rejects a non-finite or non-positive sigma, a
//! negative or non-finite altitude, a maximum range less than 4 sigma beyond the
//! smallest prediction, and `miss` outside [0, 1), each with a typed
//! [`SensorError`]; `atom` is in [miss, 1]; densities are finite and >= 0.

use super::{Gaussian, MeasurementDomain, NoiseModel, Sensor, SensorError};
use crate::filter::State;
use crate::math::{self, TAU};
use crate::rng::Rng;
use nalgebra::Vector2;

/// Standard deviations of the domain below the smallest prediction.
const BELOW_SIGMAS: f32 = 6.0;
/// Standard deviations of the MI grid beyond the maximum range.
const BEYOND_SIGMAS: f32 = 8.0;
/// The smallest range a log-scale sensor predicts, metres (its `ln` must be finite).
const MIN_LOG_RANGE: f32 = 0.1;

/// Gaussian noise censored at `censor`: readings above it are one outcome, "no
/// return" (see the module docs), and a return is missed with probability `miss`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CensoredGaussian {
    gauss: Gaussian,
    lo: f32,
    censor: f32,
    miss: f32,
    /// `1 - miss`, the scale of the peak.
    keep: f32,
    /// `ln(sigma sqrt(2 pi)) + 1/2 - ln(1 - miss)`: the entropy of a return per
    /// unit of its probability `Phi(u)` before the `u phi(u)` term.
    per_return: f32,
}

impl CensoredGaussian {
    /// Noise of `sigma` on readings from `lo` to the censoring point `censor`, a
    /// return missed with probability `miss`.
    pub fn new(sigma: f32, lo: f32, censor: f32, miss: f32) -> Result<Self, SensorError> {
        let gauss = Gaussian::new(sigma)?;
        if !(miss.is_finite() && (0.0..1.0).contains(&miss)) {
            return Err(SensorError::InvalidMiss);
        }
        if !(lo.is_finite() && censor.is_finite() && censor - lo >= 4.0 * sigma) {
            return Err(SensorError::InvalidRange);
        }
        let keep = 1.0 - miss;
        let per_return = math::ln(sigma * math::sqrt(TAU)) + 0.5 - math::ln(keep);
        if !(censor + BEYOND_SIGMAS * sigma).is_finite() || !per_return.is_finite() {
            return Err(SensorError::InvalidRange);
        }
        Ok(Self {
            gauss,
            lo,
            censor,
            miss,
            keep,
            per_return,
        })
    }

    /// The probability a return is missed.
    pub fn miss(&self) -> f32 {
        self.miss
    }

    /// `(Phi(u), Phi(-u))` for `u = (c - psi) / sigma`, each from its own erfc so
    /// neither loses its tail to `1 - x`.
    #[inline]
    fn split(&self, psi: f32) -> (f32, f32, f32) {
        let u = (self.censor - psi) / self.gauss.sigma;
        let k = core::f32::consts::FRAC_1_SQRT_2;
        (u, 0.5 * math::erfc(-u * k), 0.5 * math::erfc(u * k))
    }
}

impl NoiseModel for CensoredGaussian {
    fn domain(&self) -> MeasurementDomain {
        MeasurementDomain {
            lo: self.lo,
            hi: self.censor + BEYOND_SIGMAS * self.gauss.sigma,
            periodic: false,
        }
    }

    fn sigma(&self) -> f32 {
        self.gauss.sigma
    }

    fn peak(&self, d: f32) -> f32 {
        self.keep * self.gauss.pdf(d)
    }

    fn peak_curvature(&self, d: f32) -> f32 {
        self.keep * self.gauss.curvature(d)
    }

    fn floor(&self, _psi: f32) -> f32 {
        0.0
    }

    fn conditional_entropy(&self, psi: f32) -> f32 {
        if psi.is_nan() {
            return f32::NAN;
        }
        let (u, below, above) = self.split(psi);
        let a = self.atom_of(above);
        // u phi(u) -> 0 as |u| -> inf; exp underflows to 0 first, so it stays finite.
        let u_phi = if u.abs() < 20.0 {
            u * math::exp(-0.5 * u * u) / math::sqrt(TAU)
        } else {
            0.0
        };
        let ret = self.keep * (below * self.per_return - 0.5 * u_phi);
        let atom = if a > 0.0 { -a * math::ln(a) } else { 0.0 };
        ret + atom
    }

    fn sample(&self, psi: f32, rng: &mut Rng) -> f32 {
        let missed = rng.uniform() < self.miss;
        let z = psi + self.gauss.sigma * rng.normal();
        if missed || !(z < self.censor) {
            self.censor
        } else {
            z.max(self.lo)
        }
    }

    fn censor(&self) -> Option<f32> {
        Some(self.censor)
    }

    fn atom(&self, psi: f32) -> f32 {
        self.atom_of(self.split(psi).2)
    }

    /// A return's density below the censoring point, the atom's probability at
    /// or above it, 0 below Z.
    fn density(&self, z: f32, psi: f32) -> f32 {
        if z.is_nan() || psi.is_nan() || z < self.lo {
            0.0
        } else if z >= self.censor {
            self.atom(psi)
        } else {
            self.peak(z - psi)
        }
    }
}

impl CensoredGaussian {
    #[inline]
    fn atom_of(&self, above: f32) -> f32 {
        math::clamp(self.miss + self.keep * above, 0.0, 1.0)
    }
}

/// How a [`RangeSensor`]'s noise scales.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum RangeScale {
    /// Noise of `sigma` metres at any distance; readings in metres.
    Metres,
    /// Noise proportional to distance, `sigma` the relative error; readings are
    /// `ln` of metres.
    Log,
}

/// What a [`RangeSensor`] is built from.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct RangeConfig {
    /// Noise standard deviation: metres, or the relative error on the log scale.
    pub sigma: f32,
    /// The noise's scale.
    pub scale: RangeScale,
    /// Largest slant range that returns, metres.
    pub max_range: f32,
    /// Height of the sensor above the target's surface, metres.
    pub altitude: f32,
    /// Probability a return within range is missed.
    pub miss: f32,
}

/// Range-only sensor with a maximum range (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct RangeSensor {
    noise: CensoredGaussian,
    config: RangeConfig,
    /// The smallest prediction (metres, or its `ln`).
    psi_min: f32,
}

impl RangeSensor {
    /// The sensor; `Err` for the parameters the module docs list.
    pub fn new(config: RangeConfig) -> Result<Self, SensorError> {
        let RangeConfig {
            sigma,
            scale,
            max_range,
            altitude,
            miss,
        } = config;
        if !(altitude.is_finite() && altitude >= 0.0 && max_range.is_finite() && max_range > 0.0) {
            return Err(SensorError::InvalidRange);
        }
        let (psi_min, censor) = match scale {
            RangeScale::Metres => (altitude, max_range),
            RangeScale::Log => (math::ln(altitude.max(MIN_LOG_RANGE)), math::ln(max_range)),
        };
        if !(sigma.is_finite() && sigma > 0.0) {
            return Err(SensorError::InvalidSigma);
        }
        let lo = psi_min - BELOW_SIGMAS * sigma;
        if !(censor - psi_min >= 4.0 * sigma) {
            return Err(SensorError::InvalidRange);
        }
        Ok(Self {
            noise: CensoredGaussian::new(sigma, lo, censor, miss)?,
            config,
            psi_min,
        })
    }

    /// The parameters it was built from.
    pub fn config(&self) -> &RangeConfig {
        &self.config
    }

    /// The reading that means "no return".
    pub fn no_return(&self) -> f32 {
        self.noise.censor
    }

    /// Whether reading `z` is a return (a finite reading below the maximum range).
    pub fn is_return(&self, z: f32) -> bool {
        z < self.noise.censor
    }

    /// A reading as metres (`None` for "no return" or a non-finite reading).
    pub fn metres(&self, z: f32) -> Option<f32> {
        if !(z.is_finite() && self.is_return(z)) {
            return None;
        }
        Some(match self.config.scale {
            RangeScale::Metres => z,
            RangeScale::Log => math::exp(z),
        })
    }

    /// A range in metres as a reading (`no_return` at or beyond the maximum
    /// range; NaN stays NaN).
    pub fn reading(&self, metres: f32) -> f32 {
        if !(metres < self.config.max_range) {
            return if metres.is_nan() {
                f32::NAN
            } else {
                self.no_return()
            };
        }
        match self.config.scale {
            RangeScale::Metres => metres,
            RangeScale::Log => math::ln(metres.max(MIN_LOG_RANGE)),
        }
    }

    /// The noise-free prediction for a target at `(x, y)` on the surface.
    #[inline]
    fn psi(&self, vehicle: &Vector2<f32>, x: f32, y: f32) -> f32 {
        let (dx, dy) = (x - vehicle[0], y - vehicle[1]);
        let h = self.config.altitude;
        let squares = dx * dx + dy * dy + h * h;
        let d = if squares.is_finite() {
            math::sqrt(squares)
        } else {
            // Squares beyond f32 (a vehicle ~1e19 m off): scaled by the largest
            // part, and saturated at f32::MAX so a finite position never gives an
            // infinite prediction (the MI grid would read +inf as its bottom bin),
            // even where the difference itself overflows. NaN stays NaN (`max`
            // passes it over, the division keeps it).
            let m = dx.abs().max(dy.abs()).max(h);
            if m == f32::INFINITY {
                f32::MAX
            } else {
                let (a, b, c) = (dx / m, dy / m, h / m);
                let d = m * math::sqrt(a * a + b * b + c * c);
                // Not `min`, which would turn NaN into f32::MAX.
                if d == f32::INFINITY {
                    f32::MAX
                } else {
                    d
                }
            }
        };
        let psi = match self.config.scale {
            RangeScale::Metres => d,
            RangeScale::Log => math::ln(d.max(MIN_LOG_RANGE)),
        };
        // NaN (a non-finite position) stays NaN; rounding never goes below psi_min.
        if psi < self.psi_min {
            self.psi_min
        } else {
            psi
        }
    }
}

impl Sensor for RangeSensor {
    type Noise = CensoredGaussian;

    fn noise(&self) -> &CensoredGaussian {
        &self.noise
    }

    fn predict<const D: usize>(&self, vehicle: &Vector2<f32>, target: &State<D>) -> f32 {
        self.psi(vehicle, target[0], target[1])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sensor(scale: RangeScale) -> RangeSensor {
        RangeSensor::new(RangeConfig {
            sigma: if scale == RangeScale::Log { 0.1 } else { 1.0 },
            scale,
            max_range: 30.0,
            altitude: 2.0,
            miss: 0.02,
        })
        .unwrap()
    }

    /// f64 midpoint integrals of the returned density and of its `-p ln p`.
    fn integrals(n: &CensoredGaussian, psi: f32) -> (f64, f64) {
        let dom = n.domain();
        let (lo, c) = (dom.lo as f64, n.censor as f64);
        let steps = 200_000;
        let h = (c - lo) / steps as f64;
        let (mut mass, mut ent) = (0.0f64, 0.0f64);
        for i in 0..steps {
            let z = lo + (i as f64 + 0.5) * h;
            let p = n.density(z as f32, psi) as f64;
            mass += p * h;
            if p > 0.0 {
                ent -= p * p.ln() * h;
            }
        }
        (mass, ent)
    }

    #[test]
    fn returns_and_no_return_make_one_distribution_and_its_entropy() {
        for scale in [RangeScale::Metres, RangeScale::Log] {
            let s = sensor(scale);
            let n = s.noise();
            let c = s.no_return();
            let sigma = n.sigma();
            for u in [-9.0f32, -3.0, -1.0, -0.3, 0.0, 0.5, 2.0, 5.0, 12.0] {
                let psi = c - u * sigma;
                if psi < s.psi_min {
                    continue;
                }
                let (mass, ent) = integrals(n, psi);
                let a = n.atom(psi) as f64;
                assert!(
                    (mass + a - 1.0).abs() < 1e-4,
                    "{scale:?} u {u}: {mass} + {a}"
                );
                let exact = ent - if a > 0.0 { a * a.ln() } else { 0.0 };
                let c_psi = n.conditional_entropy(psi) as f64;
                assert!(
                    (c_psi - exact).abs() < 2e-4,
                    "{scale:?} u {u}: c {c_psi} against {exact}"
                );
                assert!(a >= n.miss() as f64 && a <= 1.0);
            }
        }
    }

    #[test]
    fn out_of_range_readings_are_no_return_and_samples_follow_the_model() {
        let s = sensor(RangeScale::Metres);
        let mut rng = Rng::new(5);
        let vehicle = Vector2::new(0.0, 0.0);
        // A target 29 m off: mostly returns; 40 m off: returns only by noise.
        for (x, sd) in [(29.0f32, 5.0f64), (40.0, 4.0)] {
            let t = State::<2>::new(x, 0.0);
            let psi = s.predict(&vehicle, &t);
            let p = f64::from(s.noise().atom(psi));
            let runs = 20_000;
            let none = (0..runs)
                .filter(|_| !s.is_return(s.sample(&vehicle, &t, &mut rng)))
                .count() as f64
                / runs as f64;
            let se = (p * (1.0 - p) / runs as f64).sqrt().max(1e-4);
            assert!((none - p).abs() < sd * se, "{x}: {none} against {p}");
        }
        assert_eq!(s.reading(30.0), s.no_return());
        assert_eq!(s.reading(f32::INFINITY), s.no_return());
        assert!(s.reading(f32::NAN).is_nan());
        assert_eq!(s.metres(s.no_return()), None);
        assert_eq!(s.metres(12.5), Some(12.5));
        let l = sensor(RangeScale::Log);
        assert!((l.metres(l.reading(12.5)).unwrap() - 12.5).abs() < 1e-5);
        // "No return" of a target in range is possible (the miss), never -inf.
        let near = State::<2>::new(3.0, 0.0);
        let ll = s.log_likelihood(s.no_return(), &vehicle, &near);
        assert!((ll - 0.02f32.ln()).abs() < 1e-4, "{ll}");
    }

    /// "No return" is negative information: fused into a uniform cloud over a
    /// hectare, it leaves the particles within range with the miss
    /// probability's share of their weight and those beyond it untouched.
    #[test]
    fn no_return_moves_the_weight_out_of_range() {
        extern crate std;
        use crate::filter::{Domain, FilterConfig, FilterScratch, ParticleFilter};
        use std::boxed::Box;
        use std::vec::Vec;
        let s = sensor(RangeScale::Metres);
        let states: Vec<State<2>> = (0..900)
            .map(|i| {
                State::<2>::new(
                    (i % 30) as f32 * 100.0 / 29.0,
                    (i / 30) as f32 * 100.0 / 29.0,
                )
            })
            .collect();
        let domain = Domain::new([0.0, 0.0], [100.0, 100.0]).unwrap();
        let weights = [1.0f32; 900];
        let mut f: Box<ParticleFilter<900>> = Box::new(
            ParticleFilter::from_particles(domain, FilterConfig::default(), &states, &weights)
                .unwrap(),
        );
        let mut scratch = Box::new(FilterScratch::new());
        let at = Vector2::new(50.0, 50.0);
        let z = s.no_return();
        f.update(|x| s.log_likelihood(z, &at, x), &mut scratch)
            .unwrap();
        let slant = |x: &State<2>| ((x[0] - 50.0).powi(2) + (x[1] - 50.0).powi(2) + 4.0).sqrt();
        let (mut near, mut far) = (Vec::new(), Vec::new());
        for (x, &w) in f.states().iter().zip(f.weights()) {
            if slant(x) < 25.0 {
                near.push(w);
            } else if slant(x) > 36.0 {
                far.push(w);
            }
        }
        let (w_near, w_far) = (near[0], far[0]);
        assert!(near.iter().all(|&w| (w / w_near - 1.0).abs() < 1e-4));
        assert!(far.iter().all(|&w| (w / w_far - 1.0).abs() < 1e-4));
        // The ratio is the likelihood ratio of "no return": miss against 1.
        assert!((w_near / w_far - 0.02).abs() < 1e-5, "{}", w_near / w_far);
    }

    /// A vehicle so far off that the squares, or the differences, overflow f32
    /// still predicts a finite range: the largest, every particle out of range.
    #[test]
    fn far_vehicles_predict_finite_ranges() {
        let s = sensor(RangeScale::Metres);
        let t = State::<2>::new(1.0, 1.0);
        for v in [
            Vector2::new(3e38, 3e38),
            Vector2::new(-3.4e38, 0.0),
            Vector2::new(2e19, 0.0),
        ] {
            let psi = s.predict(&v, &(-t));
            assert!(psi.is_finite() && psi > 1e19, "{v:?}: {psi}");
            assert_eq!(s.noise().atom(psi), 1.0);
        }
        assert!(s.predict(&Vector2::new(f32::NAN, 0.0), &t).is_nan());
    }

    #[test]
    fn bad_parameters_are_typed_errors() {
        let ok = RangeConfig {
            sigma: 1.0,
            scale: RangeScale::Metres,
            max_range: 30.0,
            altitude: 2.0,
            miss: 0.0,
        };
        assert!(RangeSensor::new(ok).is_ok());
        let cases = [
            (RangeConfig { sigma: 0.0, ..ok }, SensorError::InvalidSigma),
            (
                RangeConfig {
                    sigma: f32::NAN,
                    ..ok
                },
                SensorError::InvalidSigma,
            ),
            (
                RangeConfig {
                    max_range: f32::INFINITY,
                    ..ok
                },
                SensorError::InvalidRange,
            ),
            (
                RangeConfig {
                    max_range: 4.0,
                    ..ok
                },
                SensorError::InvalidRange,
            ),
            (
                RangeConfig {
                    altitude: -1.0,
                    ..ok
                },
                SensorError::InvalidRange,
            ),
            (
                RangeConfig {
                    altitude: f32::NAN,
                    ..ok
                },
                SensorError::InvalidRange,
            ),
            (RangeConfig { miss: 1.0, ..ok }, SensorError::InvalidMiss),
            (
                RangeConfig {
                    miss: f32::NAN,
                    ..ok
                },
                SensorError::InvalidMiss,
            ),
        ];
        for (c, e) in cases {
            assert_eq!(RangeSensor::new(c).unwrap_err(), e, "{c:?}");
        }
    }
}
