//! Sensor models: what a vehicle at `x` measures about a target at `theta`.
//!
//! A sensor is a noise-free prediction `psi = h(x, theta)` (for the bearings-only
//! sensor of Eq. 29, `psi = atan2(theta_y - x_y, theta_x - x_x)`) plus a scalar
//! [`NoiseModel`] `p(z | psi)` on a bounded measurement domain Z. Every noise model
//! here has the "peak plus floor" shape the MI engine relies on:
//!
//! `p(z | psi) = g(z - psi) + f(psi)`
//!
//! with `g` a peak kernel that depends only on the offset (wrapped onto the circle
//! when Z is periodic) and `f(psi)` a density constant in z. Two bearing models:
//!
//! - [`BoundedGaussian`] (the paper's modified Gaussian, Eq. 29): on Z = [-pi, pi),
//!   `g = N(0, sigma^2)` not wrapped, and `f(psi) = (1 - mass of N(psi, sigma^2) in Z)
//!   / (2 pi)`: the tails cut off by the bounded domain spread uniformly. Its
//!   conditional entropy `c(psi)` depends on psi near the ends of Z; it is tabulated
//!   at construction against the distance to the nearest end (129 points over
//!   `min(8 sigma, pi)`, cubic interpolation) by a 2048-point midpoint rule.
//! - [`WrappedGaussian`]: `g = (1 - eps) sum_m N(2 pi m, sigma^2)` wrapped onto the
//!   circle, `f = eps / (2 pi)` (clutter). `c` is a constant, computed once.
//!
//! A range sensor ([`RangeSensor`], module `range`) adds a third shape, the
//! censored Gaussian ([`CensoredGaussian`]): readings below the maximum range
//! are `g = (1 - miss) N(0, sigma^2)`, floor 0, and everything beyond it is one
//! outcome, "no return", whose probability [`NoiseModel::atom`] the MI engine
//! adds as a point mass next to its grid ([`NoiseModel::censor`]). [`AnySensor`]
//! picks a bearing or a range sensor at run time.
//!
//! Invariants: constructors reject `sigma <= 0`, non-finite values, a `sigma` whose
//! square or inverse square overflows f32, and `eps` outside
//! [0, 1) with a [`SensorError`]; densities are finite and > 0 on Z for finite
//! inputs (the bounded model's floor can underflow to 0 far from the ends of Z;
//! log-likelihoods are then `-inf`, which the filter accepts).

mod any;
mod range;

pub use any::{AnyNoise, AnySensor};
pub use range::{CensoredGaussian, RangeConfig, RangeScale, RangeSensor};

use crate::filter::State;
use crate::math::{self, PI, TAU};
use crate::rng::Rng;
use core::fmt;
use nalgebra::Vector2;

/// Why a sensor could not be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum SensorError {
    /// `sigma` must be finite and > 0, with `sigma^2` and `1 / sigma^2` finite too
    /// (about `1.1e-19 <= sigma <= 1.8e19` radians).
    InvalidSigma,
    /// The outlier weight must be finite and in [0, 1).
    InvalidOutlier,
    /// A range sensor's span: its altitude finite and >= 0, its maximum range
    /// finite and at least 4 sigma beyond the smallest prediction (the altitude,
    /// or its `ln`; see [`RangeSensor::new`]).
    InvalidRange,
    /// A range sensor's miss probability must be finite and in [0, 1).
    InvalidMiss,
}

impl fmt::Display for SensorError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::InvalidSigma => f.write_str(
                "noise sigma must be finite and > 0, with sigma^2 and 1 / sigma^2 finite",
            ),
            Self::InvalidOutlier => f.write_str("outlier weight must be finite and in [0, 1)"),
            Self::InvalidRange => f.write_str(
                "altitude must be finite and >= 0, and the maximum range finite and at least \
                 4 sigma beyond it",
            ),
            Self::InvalidMiss => f.write_str("miss probability must be finite and in [0, 1)"),
        }
    }
}

impl core::error::Error for SensorError {}

/// The measurement domain Z = [lo, hi), periodic or not.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct MeasurementDomain {
    /// Lower end (included).
    pub lo: f32,
    /// Upper end (excluded).
    pub hi: f32,
    /// Whether z wraps around (offsets are taken modulo `hi - lo`).
    pub periodic: bool,
}

impl MeasurementDomain {
    /// Width `hi - lo`.
    pub fn width(&self) -> f32 {
        self.hi - self.lo
    }
}

/// The bearing domain [-pi, pi).
const BEARINGS: (f32, f32) = (-PI, PI);

/// A scalar noise model of "peak plus floor" shape (see the module docs).
pub trait NoiseModel {
    /// The measurement domain Z.
    fn domain(&self) -> MeasurementDomain;
    /// Scale of the peak kernel (its standard deviation), for sizing kernel tables.
    fn sigma(&self) -> f32;
    /// Peak kernel `g(d)` at offset `d = z - psi` (already wrapped if Z is periodic).
    fn peak(&self, d: f32) -> f32;
    /// Second derivative `g''(d)` of the peak kernel.
    fn peak_curvature(&self, d: f32) -> f32;
    /// Floor density `f(psi)`, constant in z.
    fn floor(&self, psi: f32) -> f32;
    /// Conditional entropy `c(psi) = -int_Z p(z|psi) ln p(z|psi) dz`, nats.
    fn conditional_entropy(&self, psi: f32) -> f32;
    /// Draws z from `p(. | psi)`.
    fn sample(&self, psi: f32, rng: &mut Rng) -> f32;

    /// The reading that means "no return", for a model with that outcome
    /// ([`CensoredGaussian`]): readings at or above it are that one outcome, of
    /// probability [`NoiseModel::atom`], and readings below it are densities on
    /// the grid. `None` (the default): every reading in Z is a density.
    fn censor(&self) -> Option<f32> {
        None
    }

    /// Probability of "no return" given `psi` (0 for a model without one).
    fn atom(&self, psi: f32) -> f32 {
        let _ = psi;
        0.0
    }

    /// `(floor(psi), conditional_entropy(psi))` at once (one table lookup where the
    /// model tabulates both).
    fn floor_and_entropy(&self, psi: f32) -> (f32, f32) {
        (self.floor(psi), self.conditional_entropy(psi))
    }

    /// The offset `z - psi`, wrapped into [-w/2, w/2) when Z is periodic.
    fn offset(&self, z: f32, psi: f32) -> f32 {
        let dom = self.domain();
        if dom.periodic {
            // Scaled to the circle so one wrap routine serves any periodic width.
            let s = TAU / dom.width();
            math::wrap_angle((z - psi) * s) / s
        } else {
            z - psi
        }
    }

    /// `p(z | psi)`; 0 outside Z (on a periodic Z, z is first wrapped into it, so
    /// `atan2`'s +pi counts as -pi).
    fn density(&self, z: f32, psi: f32) -> f32 {
        let dom = self.domain();
        let z = if dom.periodic && z == dom.hi {
            dom.lo
        } else {
            z
        };
        if !(z >= dom.lo && z < dom.hi) {
            return 0.0;
        }
        self.peak(self.offset(z, psi)) + self.floor(psi)
    }

    /// `ln p(z | psi)`; `-inf` where the density is 0, NaN for NaN input.
    fn log_density(&self, z: f32, psi: f32) -> f32 {
        if z.is_nan() || psi.is_nan() {
            return f32::NAN;
        }
        math::ln(self.density(z, psi))
    }
}

/// `N(d; 0, sigma^2)` and its second derivative, shared by both bearing models.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Gaussian {
    sigma: f32,
    inv_two_var: f32,
    norm: f32,
}

impl Gaussian {
    pub(crate) fn new(sigma: f32) -> Result<Self, SensorError> {
        if !(sigma.is_finite() && sigma > 0.0) {
            return Err(SensorError::InvalidSigma);
        }
        let inv_two_var = 0.5 / (sigma * sigma);
        let norm = 1.0 / (sigma * math::sqrt(TAU));
        // The variance itself must be finite too, or the curvature `g''` (which
        // divides by it) is NaN and no quadrature can tabulate the model.
        if !(inv_two_var.is_finite() && norm.is_finite() && (sigma * sigma).is_finite()) {
            return Err(SensorError::InvalidSigma);
        }
        Ok(Self {
            sigma,
            inv_two_var,
            norm,
        })
    }

    pub(crate) fn pdf(&self, d: f32) -> f32 {
        self.norm * math::exp(-d * d * self.inv_two_var)
    }

    /// d^2/dd^2 of the pdf: `pdf(d) (d^2 - sigma^2) / sigma^4`.
    pub(crate) fn curvature(&self, d: f32) -> f32 {
        let s2 = self.sigma * self.sigma;
        self.pdf(d) * (d * d - s2) / (s2 * s2)
    }

    /// Mass of N(psi, sigma^2) outside [-pi, pi).
    fn mass_outside_bearings(&self, psi: f32) -> f32 {
        let k = 1.0 / (self.sigma * core::f32::consts::SQRT_2);
        0.5 * (math::erfc((PI - psi) * k) + math::erfc((PI + psi) * k))
    }
}

/// `-integral of p ln p` for `p(z) = gauss.pdf(z - center) * scale + floor` over
/// [lo, hi), by a midpoint rule on `steps` cells over the peak's +-10 sigma support
/// (clipped to [lo, hi)) and the exact constant-floor value elsewhere.
fn entropy_of_peak_plus_floor(
    pdf: impl Fn(f32) -> f32,
    support: (f32, f32),
    domain: (f32, f32),
    floor: f32,
    steps: usize,
) -> f32 {
    let (a, b) = (support.0.max(domain.0), support.1.min(domain.1));
    let neg_p_ln_p = |p: f32| if p > 0.0 { -p * math::ln(p) } else { 0.0 };
    let h = (b - a) / steps as f32;
    // Kahan summation: 2048 terms of mixed sign would otherwise lose ~1e-5.
    let (mut sum, mut comp) = (0.0f32, 0.0f32);
    for i in 0..steps {
        let z = a + (i as f32 + 0.5) * h;
        let term = neg_p_ln_p(pdf(z) + floor) * h - comp;
        let t = sum + term;
        comp = (t - sum) - term;
        sum = t;
    }
    let rest = (domain.1 - domain.0) - (b - a);
    sum + rest.max(0.0) * neg_p_ln_p(floor)
}

/// Midpoint cells for the construction-time entropy integrals.
const ENTROPY_STEPS: usize = 2048;
/// Points of the bounded model's entropy/floor tables.
const TABLE_POINTS: usize = 129;

/// The paper's bounded modified Gaussian on [-pi, pi) (Eq. 29); see the module docs.
#[derive(Debug, Clone, PartialEq)]
pub struct BoundedGaussian {
    gauss: Gaussian,
    /// Table spacing in distance-to-nearest-end d, and its inverse (the MI takes a
    /// table value per particle and vehicle: a multiply, not a division).
    step: f32,
    inv_step: f32,
    entropy: Table,
    floor: Table,
}

impl BoundedGaussian {
    /// The model with bearing noise standard deviation `sigma` (radians).
    pub fn new(sigma: f32) -> Result<Self, SensorError> {
        let gauss = Gaussian::new(sigma)?;
        let d_max = (8.0 * sigma).min(PI);
        let step = d_max / (TABLE_POINTS - 1) as f32;
        let mut entropy = [0.0; TABLE_POINTS];
        let mut floor = [0.0; TABLE_POINTS];
        for i in 0..TABLE_POINTS {
            let psi = PI - i as f32 * step;
            let f = gauss.mass_outside_bearings(psi) / TAU;
            floor[i] = f;
            entropy[i] = entropy_of_peak_plus_floor(
                |z| gauss.pdf(z - psi),
                (psi - 10.0 * sigma, psi + 10.0 * sigma),
                BEARINGS,
                f,
                ENTROPY_STEPS,
            );
        }
        Ok(Self {
            gauss,
            step,
            inv_step: 1.0 / step,
            entropy: with_ghosts(&entropy),
            floor: with_ghosts(&floor),
        })
    }

    /// Catmull-Rom weights at `psi` over the tables (which carry their ghost points),
    /// or `None` beyond the tabulated span, where the model no longer changes.
    #[inline]
    fn interpolation(&self, psi: f32) -> Option<(usize, [f32; 4])> {
        let d = math::max0(PI - psi.abs());
        let x = d * self.inv_step;
        if !(x < (TABLE_POINTS - 1) as f32) {
            // Beyond 8 sigma from both ends the model no longer changes with psi.
            return None;
        }
        let i = x as usize;
        let w = math::catmull_rom(x - i as f32);
        // Table index i + 1 holds grid point i (index 0 is the ghost point -1).
        Some((i, w))
    }

    #[inline]
    fn apply(table: &Table, at: Option<(usize, [f32; 4])>) -> f32 {
        match at {
            None => table[TABLE_POINTS],
            Some((i, w)) => {
                // `interpolation` gives i <= TABLE_POINTS - 2; the `min` shows it.
                let i = i.min(TABLE_POINTS - 2);
                w[0] * table[i] + w[1] * table[i + 1] + w[2] * table[i + 2] + w[3] * table[i + 3]
            }
        }
    }
}

/// A tabulated function of the distance to the nearest end of Z, with one ghost
/// point (a linear extrapolation) beyond each end, so the first and last intervals
/// keep second-order accuracy under cubic interpolation.
type Table = [f32; TABLE_POINTS + 2];

fn with_ghosts(values: &[f32; TABLE_POINTS]) -> Table {
    let mut t = [0.0; TABLE_POINTS + 2];
    t[1..=TABLE_POINTS].copy_from_slice(values);
    t[0] = 2.0 * values[0] - values[1];
    t[TABLE_POINTS + 1] = 2.0 * values[TABLE_POINTS - 1] - values[TABLE_POINTS - 2];
    t
}

impl NoiseModel for BoundedGaussian {
    fn domain(&self) -> MeasurementDomain {
        MeasurementDomain {
            lo: BEARINGS.0,
            hi: BEARINGS.1,
            periodic: false,
        }
    }

    fn sigma(&self) -> f32 {
        self.gauss.sigma
    }

    fn peak(&self, d: f32) -> f32 {
        self.gauss.pdf(d)
    }

    fn peak_curvature(&self, d: f32) -> f32 {
        self.gauss.curvature(d)
    }

    fn floor(&self, psi: f32) -> f32 {
        math::max0(Self::apply(&self.floor, self.interpolation(psi)))
    }

    fn conditional_entropy(&self, psi: f32) -> f32 {
        Self::apply(&self.entropy, self.interpolation(psi))
    }

    fn floor_and_entropy(&self, psi: f32) -> (f32, f32) {
        let at = self.interpolation(psi);
        (
            math::max0(Self::apply(&self.floor, at)),
            Self::apply(&self.entropy, at),
        )
    }

    fn sample(&self, psi: f32, rng: &mut Rng) -> f32 {
        // The modified Gaussian is the mixture "N(psi, sigma^2) if it lands in Z,
        // otherwise uniform on Z", which is exactly this draw.
        let z = psi + self.gauss.sigma * rng.normal();
        if (BEARINGS.0..BEARINGS.1).contains(&z) {
            z
        } else {
            rng.uniform_in(BEARINGS.0, BEARINGS.1)
        }
    }
}

/// Wrapped Gaussian bearing noise with a uniform outlier (clutter) weight `eps`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WrappedGaussian {
    gauss: Gaussian,
    eps: f32,
    /// Images `m` in `-images..=images` of the wrapped sum that can matter.
    images: i32,
    entropy: f32,
}

impl WrappedGaussian {
    /// The model with standard deviation `sigma` (radians) and outlier weight `eps`.
    pub fn new(sigma: f32, eps: f32) -> Result<Self, SensorError> {
        let gauss = Gaussian::new(sigma)?;
        if !(eps.is_finite() && (0.0..1.0).contains(&eps)) {
            return Err(SensorError::InvalidOutlier);
        }
        // Beyond 10 sigma an image contributes < e^-50 of the peak.
        let images = (10.0 * sigma / TAU).min(64.0) as i32 + 1;
        let mut m = Self {
            gauss,
            eps,
            images,
            entropy: 0.0,
        };
        let half = (10.0 * sigma).min(PI);
        m.entropy = entropy_of_peak_plus_floor(
            |z| m.peak(z),
            (-half, half),
            BEARINGS,
            eps / TAU,
            ENTROPY_STEPS,
        );
        Ok(m)
    }

    /// The outlier weight eps.
    pub fn outlier(&self) -> f32 {
        self.eps
    }

    fn wrapped(&self, d: f32, value: impl Fn(f32) -> f32) -> f32 {
        let d = math::wrap_angle(d);
        let reach = 10.0 * self.gauss.sigma;
        let mut s = 0.0;
        for m in -self.images..=self.images {
            let x = d + TAU * m as f32;
            if x.abs() <= reach {
                s += value(x);
            }
        }
        (1.0 - self.eps) * s
    }
}

impl NoiseModel for WrappedGaussian {
    fn domain(&self) -> MeasurementDomain {
        MeasurementDomain {
            lo: BEARINGS.0,
            hi: BEARINGS.1,
            periodic: true,
        }
    }

    fn sigma(&self) -> f32 {
        self.gauss.sigma
    }

    fn peak(&self, d: f32) -> f32 {
        self.wrapped(d, |x| self.gauss.pdf(x))
    }

    fn peak_curvature(&self, d: f32) -> f32 {
        self.wrapped(d, |x| self.gauss.curvature(x))
    }

    fn floor(&self, _psi: f32) -> f32 {
        self.eps / TAU
    }

    fn conditional_entropy(&self, _psi: f32) -> f32 {
        self.entropy
    }

    fn sample(&self, psi: f32, rng: &mut Rng) -> f32 {
        // Draw the mixture component first, so the stream use is fixed per call (2 + 2 draws).
        let u = rng.uniform();
        let clutter = rng.uniform_in(BEARINGS.0, BEARINGS.1);
        let z = math::wrap_angle(psi + self.gauss.sigma * rng.normal());
        if u < self.eps {
            clutter
        } else {
            z
        }
    }
}

/// Either bearing noise model, so a team or a scenario can pick one at run time.
// One sensor per vehicle, built once: the 1 KiB table inline beats a heap core cannot have.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum BearingNoise {
    /// The paper's bounded modified Gaussian.
    Bounded(BoundedGaussian),
    /// Wrapped Gaussian with outlier weight.
    Wrapped(WrappedGaussian),
}

/// Implements [`NoiseModel`] for an enum of noise models, each method handed
/// to the variant's own (so the enum computes exactly the variant's bits). With
/// `+ censored` it also hands over what a censored model overrides (`censor`,
/// `atom`, `density`, `log_density`, `offset`); without, those keep the trait's
/// defaults, which build on the rest, so the enum's likelihood is one copy in
/// flash rather than one per variant.
macro_rules! noise_model_enum {
    ($ty:ident { $($variant:ident),+ }) => {
        impl $crate::sensor::NoiseModel for $ty {
            $crate::sensor::noise_model_enum!(@peak $ty { $($variant),+ });
        }
    };
    ($ty:ident { $($variant:ident),+ } + censored) => {
        impl $crate::sensor::NoiseModel for $ty {
            $crate::sensor::noise_model_enum!(@peak $ty { $($variant),+ });
            fn censor(&self) -> Option<f32> {
                match self { $($ty::$variant(m) => m.censor()),+ }
            }
            fn atom(&self, psi: f32) -> f32 {
                match self { $($ty::$variant(m) => m.atom(psi)),+ }
            }
            fn offset(&self, z: f32, psi: f32) -> f32 {
                match self { $($ty::$variant(m) => m.offset(z, psi)),+ }
            }
            fn density(&self, z: f32, psi: f32) -> f32 {
                match self { $($ty::$variant(m) => m.density(z, psi)),+ }
            }
            fn log_density(&self, z: f32, psi: f32) -> f32 {
                match self { $($ty::$variant(m) => m.log_density(z, psi)),+ }
            }
        }
    };
    (@peak $ty:ident { $($variant:ident),+ }) => {
        fn domain(&self) -> $crate::sensor::MeasurementDomain {
            match self { $($ty::$variant(m) => m.domain()),+ }
        }
        fn sigma(&self) -> f32 {
            match self { $($ty::$variant(m) => m.sigma()),+ }
        }
        fn peak(&self, d: f32) -> f32 {
            match self { $($ty::$variant(m) => m.peak(d)),+ }
        }
        fn peak_curvature(&self, d: f32) -> f32 {
            match self { $($ty::$variant(m) => m.peak_curvature(d)),+ }
        }
        fn floor(&self, psi: f32) -> f32 {
            match self { $($ty::$variant(m) => m.floor(psi)),+ }
        }
        fn conditional_entropy(&self, psi: f32) -> f32 {
            match self { $($ty::$variant(m) => m.conditional_entropy(psi)),+ }
        }
        fn floor_and_entropy(&self, psi: f32) -> (f32, f32) {
            match self { $($ty::$variant(m) => m.floor_and_entropy(psi)),+ }
        }
        fn sample(&self, psi: f32, rng: &mut $crate::rng::Rng) -> f32 {
            match self { $($ty::$variant(m) => m.sample(psi, rng)),+ }
        }
    };
}
pub(crate) use noise_model_enum;

noise_model_enum!(BearingNoise { Bounded, Wrapped });

/// A sensor: a noise-free prediction from vehicle and target plus a noise model.
pub trait Sensor {
    /// The noise model the MI engine tabulates.
    type Noise: NoiseModel;

    /// The noise model.
    fn noise(&self) -> &Self::Noise;

    /// Noise-free measurement `psi = h(x, theta)` of a target state (its position is
    /// axes 0 and 1) from a vehicle at `vehicle`, inside the measurement domain.
    fn predict<const D: usize>(&self, vehicle: &Vector2<f32>, target: &State<D>) -> f32;

    /// [`Sensor::predict`] as the MI engine places it on its grid: the same value to
    /// within a tolerance far below a bin, computed more cheaply where the exact
    /// function is dear (the bearing sensor's arctangent is [`math::atan2_fast`]).
    /// The filter's likelihood and the simulated readings keep `predict`.
    fn predict_for_mi<const D: usize>(&self, vehicle: &Vector2<f32>, target: &State<D>) -> f32 {
        self.predict(vehicle, target)
    }

    /// [`Sensor::predict_for_mi`] of each of `targets` into `out` (up to the shorter
    /// of the two): one call for a whole cloud, which an implementation may
    /// vectorize, giving the same bits as the calls one by one.
    fn predict_all_for_mi<const D: usize>(
        &self,
        vehicle: &Vector2<f32>,
        targets: &[State<D>],
        out: &mut [f32],
    ) {
        for (o, t) in out.iter_mut().zip(targets) {
            *o = self.predict_for_mi(vehicle, t);
        }
    }

    /// The measurement domain.
    fn domain(&self) -> MeasurementDomain {
        self.noise().domain()
    }

    /// `ln p(z | x, theta)`, the per-particle log-likelihood the filter update takes.
    fn log_likelihood<const D: usize>(
        &self,
        z: f32,
        vehicle: &Vector2<f32>,
        target: &State<D>,
    ) -> f32 {
        self.noise().log_density(z, self.predict(vehicle, target))
    }

    /// A simulated measurement of `target` from `vehicle`.
    fn sample<const D: usize>(
        &self,
        vehicle: &Vector2<f32>,
        target: &State<D>,
        rng: &mut Rng,
    ) -> f32 {
        self.noise().sample(self.predict(vehicle, target), rng)
    }
}

/// Bearings-only sensor (Eq. 29): `z = atan2(dy, dx) + noise`, counter-clockwise
/// from +x, in [-pi, pi).
#[derive(Debug, Clone, PartialEq)]
pub struct BearingSensor {
    noise: BearingNoise,
}

impl BearingSensor {
    /// The paper's sensor: bounded modified Gaussian noise of `sigma` radians.
    pub fn bounded(sigma: f32) -> Result<Self, SensorError> {
        Ok(Self {
            noise: BearingNoise::Bounded(BoundedGaussian::new(sigma)?),
        })
    }

    /// Wrapped Gaussian noise of `sigma` radians with outlier weight `eps`.
    pub fn wrapped(sigma: f32, eps: f32) -> Result<Self, SensorError> {
        Ok(Self {
            noise: BearingNoise::Wrapped(WrappedGaussian::new(sigma, eps)?),
        })
    }
}

/// Bearing from `from` to `to`, in [-pi, pi) (a target on the vehicle gives 0).
pub fn bearing(from: &Vector2<f32>, to_x: f32, to_y: f32) -> f32 {
    half_open(math::atan2(to_y - from[1], to_x - from[0]))
}

/// [`bearing`] by [`math::atan2_fast`]: within 2.5e-7 rad of it, and equal to it
/// where the target is on an axis through the vehicle or on the vehicle.
pub fn bearing_fast(from: &Vector2<f32>, to_x: f32, to_y: f32) -> f32 {
    half_open(math::atan2_fast(to_y - from[1], to_x - from[0]))
}

/// An arctangent in [-pi, pi] moved to the convention's [-pi, pi): atan2 returns
/// +pi for targets due -x.
#[inline]
fn half_open(b: f32) -> f32 {
    if b >= PI {
        -PI
    } else {
        b
    }
}

impl Sensor for BearingSensor {
    type Noise = BearingNoise;

    fn noise(&self) -> &BearingNoise {
        &self.noise
    }

    fn predict<const D: usize>(&self, vehicle: &Vector2<f32>, target: &State<D>) -> f32 {
        bearing(vehicle, target[0], target[1])
    }

    fn predict_for_mi<const D: usize>(&self, vehicle: &Vector2<f32>, target: &State<D>) -> f32 {
        bearing_fast(vehicle, target[0], target[1])
    }

    fn predict_all_for_mi<const D: usize>(
        &self,
        vehicle: &Vector2<f32>,
        targets: &[State<D>],
        out: &mut [f32],
    ) {
        // Free of branches, so it vectorizes; the special cases (a particle on the
        // vehicle) come out NaN and are redone exactly below, as `bearing_fast` does.
        for (o, t) in out.iter_mut().zip(targets) {
            *o = half_open(math::atan2_fast_or_nan(
                t[1] - vehicle[1],
                t[0] - vehicle[0],
            ));
        }
        for (o, t) in out.iter_mut().zip(targets) {
            if o.is_nan() {
                *o = bearing(vehicle, t[0], t[1]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn integral(m: &impl NoiseModel, psi: f32) -> f32 {
        let n = 20_000;
        let h = TAU / n as f32;
        (0..n)
            .map(|i| m.density(-PI + (i as f32 + 0.5) * h, psi) * h)
            .sum()
    }

    #[test]
    fn constructors_reject_bad_parameters() {
        for s in [0.0, -1.0, f32::NAN, f32::INFINITY, 1e-30] {
            assert_eq!(
                BoundedGaussian::new(s).unwrap_err(),
                SensorError::InvalidSigma,
                "{s}"
            );
            assert_eq!(
                WrappedGaussian::new(s, 0.1).unwrap_err(),
                SensorError::InvalidSigma
            );
        }
        for e in [-0.1, 1.0, f32::NAN, f32::INFINITY] {
            assert_eq!(
                WrappedGaussian::new(0.1, e).unwrap_err(),
                SensorError::InvalidOutlier
            );
        }
    }

    #[test]
    fn densities_integrate_to_one() {
        let b = BoundedGaussian::new(0.1).unwrap();
        let w = WrappedGaussian::new(0.1, 0.05).unwrap();
        for psi in [-PI, -3.1, -1.0, 0.0, 2.0, 3.1, PI - 1.6e-3] {
            assert!(
                (integral(&b, psi) - 1.0).abs() < 1e-3,
                "bounded {psi}: {}",
                integral(&b, psi)
            );
            assert!((integral(&w, psi) - 1.0).abs() < 1e-3, "wrapped {psi}");
        }
        let wide = BoundedGaussian::new(2.0).unwrap();
        assert!((integral(&wide, 1.0) - 1.0).abs() < 1e-3);
    }

    #[test]
    fn entropy_matches_gaussian_in_the_interior() {
        let b = BoundedGaussian::new(0.1).unwrap();
        let gauss = 0.5 * math::ln(TAU * core::f32::consts::E * 0.01);
        assert!((b.conditional_entropy(0.0) - gauss).abs() < 1e-4);
        // At the end of Z half the mass is spread thin: more entropy.
        assert!(b.conditional_entropy(PI - 1e-4) > gauss + 0.5);
        let w = WrappedGaussian::new(0.1, 0.0).unwrap();
        assert!((w.conditional_entropy(1.0) - gauss).abs() < 1e-4);
    }

    #[test]
    fn bounded_tables_match_direct_evaluation() {
        for sigma in [0.02, 0.1, 0.5, 2.0] {
            let b = BoundedGaussian::new(sigma).unwrap();
            for i in 0..=400 {
                let psi = -PI + i as f32 * (TAU / 400.0) * 0.999_99;
                let f = b.gauss.mass_outside_bearings(psi) / TAU;
                assert!(
                    (b.floor(psi) - f).abs() < 2e-5,
                    "sigma {sigma} psi {psi}: {} vs {f}",
                    b.floor(psi)
                );
                let c = entropy_of_peak_plus_floor(
                    |z| b.gauss.pdf(z - psi),
                    (psi - 10.0 * sigma, psi + 10.0 * sigma),
                    BEARINGS,
                    f,
                    ENTROPY_STEPS,
                );
                let got = b.conditional_entropy(psi);
                assert!(
                    (got - c).abs() < 1e-4,
                    "sigma {sigma} psi {psi}: {got} vs {c}"
                );
            }
        }
    }

    #[test]
    fn bearing_convention() {
        let o = Vector2::new(0.0, 0.0);
        assert_eq!(bearing(&o, 1.0, 0.0), 0.0);
        assert!((bearing(&o, 0.0, 1.0) - PI / 2.0).abs() < 1e-6);
        assert_eq!(bearing(&o, -1.0, 0.0), -PI);
        assert_eq!(bearing(&o, -1.0, -0.0), -PI);
    }

    #[test]
    fn the_mis_bearings_of_a_cloud_are_its_bearings_one_by_one() {
        let sensor = BearingSensor::bounded(0.1).unwrap();
        let at = Vector2::new(3.0f32, -2.0);
        // A lattice around the vehicle: on it, on its axes, due -x (+pi), diagonals.
        let mut cloud = [State::<2>::new(0.0, 0.0); 81];
        for (k, s) in cloud.iter_mut().enumerate() {
            let (i, j) = ((k % 9) as f32 - 4.0, (k / 9) as f32 - 4.0);
            *s = State::<2>::new(at[0] + i * 1.5, at[1] + j * 0.75);
        }
        let mut all = [f32::NAN; 81];
        sensor.predict_all_for_mi(&at, &cloud, &mut all);
        for (s, &b) in cloud.iter().zip(&all) {
            let one = sensor.predict_for_mi(&at, s);
            assert_eq!(b.to_bits(), one.to_bits(), "{:?}", (s[0], s[1]));
            let exact = sensor.predict(&at, s);
            assert!((-PI..PI).contains(&b), "{b}");
            let d = (b - exact).abs();
            assert!(d.min(TAU - d) <= 2.5e-7, "{b} against {exact}");
            if s[0] == at[0] || s[1] == at[1] {
                assert_eq!(
                    b.to_bits(),
                    exact.to_bits(),
                    "on an axis: {b} against {exact}"
                );
            }
        }
    }

    #[test]
    fn samples_stay_in_the_domain() {
        let s = BearingSensor::bounded(0.5).unwrap();
        let w = BearingSensor::wrapped(0.5, 0.2).unwrap();
        let mut rng = Rng::new(9);
        let x = Vector2::new(5.0, 5.0);
        let t = State::<2>::new(-30.0, 5.1);
        for _ in 0..10_000 {
            for z in [s.sample(&x, &t, &mut rng), w.sample(&x, &t, &mut rng)] {
                assert!((-PI..PI).contains(&z), "{z}");
            }
        }
        assert!(s.log_likelihood(0.0, &x, &t).is_finite());
    }
}
