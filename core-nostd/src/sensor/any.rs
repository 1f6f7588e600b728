//! A bearing or a range sensor chosen at run time, for the simulator and the
//! vehicle processes, which fly either from one build.
//!
//! Invariant: an [`AnySensor`] predicts, and its [`AnyNoise`] evaluates, exactly
//! what the sensor it wraps does (the same calls on the same values), so a
//! mission flies the same bits through it as through the concrete sensor.

use super::{BearingNoise, BearingSensor, CensoredGaussian};
use super::{RangeSensor, Sensor};
use crate::filter::State;
use crate::rng::Rng;
use nalgebra::Vector2;

/// The noise model of an [`AnySensor`].
// One sensor per vehicle, built once: the bearing table inline beats a heap core cannot have.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum AnyNoise {
    /// A bearing sensor's.
    Bearing(BearingNoise),
    /// A range sensor's.
    Range(CensoredGaussian),
}

super::noise_model_enum!(AnyNoise { Bearing, Range } + censored);

/// Which sensor an [`AnySensor`] is.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
enum Kind {
    Bearing(BearingSensor),
    Range(RangeSensor),
}

/// A bearing or a range sensor (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct AnySensor {
    kind: Kind,
    /// A copy of the wrapped sensor's noise model, which [`Sensor::noise`] lends.
    noise: AnyNoise,
}

impl From<BearingSensor> for AnySensor {
    fn from(s: BearingSensor) -> Self {
        Self {
            noise: AnyNoise::Bearing(s.noise().clone()),
            kind: Kind::Bearing(s),
        }
    }
}

impl From<RangeSensor> for AnySensor {
    fn from(s: RangeSensor) -> Self {
        Self {
            noise: AnyNoise::Range(*s.noise()),
            kind: Kind::Range(s),
        }
    }
}

impl AnySensor {
    /// The range sensor, if it is one.
    pub fn as_range(&self) -> Option<&RangeSensor> {
        match &self.kind {
            Kind::Range(r) => Some(r),
            Kind::Bearing(_) => None,
        }
    }

    /// Whether reading `z` carries a return: always for a bearing sensor, below
    /// the maximum range for a range sensor.
    pub fn is_return(&self, z: f32) -> bool {
        self.as_range().is_none_or(|r| r.is_return(z))
    }
}

macro_rules! sensor {
    ($self:ident, $s:ident => $e:expr) => {
        match &$self.kind {
            Kind::Bearing($s) => $e,
            Kind::Range($s) => $e,
        }
    };
}

impl Sensor for AnySensor {
    type Noise = AnyNoise;

    fn noise(&self) -> &AnyNoise {
        &self.noise
    }

    fn predict<const D: usize>(&self, vehicle: &Vector2<f32>, target: &State<D>) -> f32 {
        sensor!(self, s => s.predict(vehicle, target))
    }

    fn predict_for_mi<const D: usize>(&self, vehicle: &Vector2<f32>, target: &State<D>) -> f32 {
        sensor!(self, s => s.predict_for_mi(vehicle, target))
    }

    fn predict_all_for_mi<const D: usize>(
        &self,
        vehicle: &Vector2<f32>,
        targets: &[State<D>],
        out: &mut [f32],
    ) {
        sensor!(self, s => s.predict_all_for_mi(vehicle, targets, out))
    }

    fn log_likelihood<const D: usize>(
        &self,
        z: f32,
        vehicle: &Vector2<f32>,
        target: &State<D>,
    ) -> f32 {
        sensor!(self, s => s.log_likelihood(z, vehicle, target))
    }

    fn sample<const D: usize>(
        &self,
        vehicle: &Vector2<f32>,
        target: &State<D>,
        rng: &mut Rng,
    ) -> f32 {
        sensor!(self, s => s.sample(vehicle, target, rng))
    }
}

#[cfg(test)]
mod tests {
    use super::super::{NoiseModel, RangeConfig, RangeScale};
    use super::*;

    #[test]
    fn the_wrapper_gives_the_wrapped_sensors_bits() {
        let bearing = BearingSensor::bounded(0.1).unwrap();
        let range = RangeSensor::new(RangeConfig {
            sigma: 0.1,
            scale: RangeScale::Log,
            max_range: 50.0,
            altitude: 2.0,
            miss: 0.01,
        })
        .unwrap();
        let (ab, ar) = (
            AnySensor::from(bearing.clone()),
            AnySensor::from(range.clone()),
        );
        let mut rng = Rng::new(3);
        for _ in 0..200 {
            let v = Vector2::new(rng.uniform_in(-60.0, 60.0), rng.uniform_in(-60.0, 60.0));
            let t = State::<2>::new(rng.uniform_in(-60.0, 60.0), rng.uniform_in(-60.0, 60.0));
            let z = rng.uniform_in(-3.0, 5.0);
            let (pb, pr) = (bearing.predict(&v, &t), range.predict(&v, &t));
            assert_eq!(ab.predict(&v, &t).to_bits(), pb.to_bits());
            assert_eq!(ar.predict(&v, &t).to_bits(), pr.to_bits());
            assert_eq!(
                ab.log_likelihood(z, &v, &t).to_bits(),
                bearing.log_likelihood(z, &v, &t).to_bits()
            );
            assert_eq!(
                ar.log_likelihood(z, &v, &t).to_bits(),
                range.log_likelihood(z, &v, &t).to_bits()
            );
            assert_eq!(
                ar.noise().conditional_entropy(pr).to_bits(),
                range.noise().conditional_entropy(pr).to_bits()
            );
            assert_eq!(
                ar.noise().atom(pr).to_bits(),
                range.noise().atom(pr).to_bits()
            );
        }
        assert!(ab.is_return(4.0) && !ar.is_return(range.no_return()));
    }
}
