//! How surprising a reading is to the filter: the predictive tail mass and
//! rank of a measurement, the consistency monitor's statistics
//! (`crate::monitor`).
//!
//! The filter predicts a vehicle's next reading with the density
//! `p(z) = sum_k w_k p(z | theta_k)` (the denominator of Eq. 12, as a function of
//! z). The tail mass of a reading z is `u = P(p(Z) <= p(z))`, the predictive
//! probability of a reading at most as likely as this one. While the filter's
//! model of the world holds, `u` is uniform on (0, 1]; a reading the filter
//! could not have predicted has `u` near 0. Unlike a one-sided or two-sided
//! p-value it needs no origin on the circle and stays meaningful for a
//! multimodal prediction.
//!
//! `p(z)` is the single MI's fast predictive density (Eq. 19's `H(z)` term,
//! `single.rs`): the particles' predictions deposited on the Q bins and
//! convolved with the tabulated kernel, plus the floor. `u` sums the mass of
//! the bins less dense than z's bin and half that of the bins as dense (z's
//! own: the mid-p value, which keeps a bin's worth of mass from biasing `u`
//! upwards): a reading in the densest bin has `u` near 1, and `u = 0` only
//! where the prediction puts no density at all.
//!
//! The tail mass says how unlikely a reading is, not on which side. A bias
//! puts readings consistently to one side of the prediction, each only
//! moderately unlikely, so the module also gives the reading's rank: the
//! predictive CDF at z, `P(Z < z)`, counted round the circle from the least
//! likely bin (so that a prediction that straddles the ends of Z is not cut),
//! the density taken constant across each bin. It too is uniform while the
//! model holds.
//!
//! For a model with a "no return" outcome, a return is ranked among the
//! returns (the returned bins, the predictive density given a return) and a
//! "no return" reading is refused ([`MiError::Censored`]): it has no density.
//!
//! Invariants: both results are in [0, 1]; `Err` for a non-finite position or
//! reading and for scratch too small, with nothing changed.

use super::single::predictive_window;
use super::{check_position, check_work, Mi, MiError, MiScratch, CHUNK};
use crate::filter::ParticleFilter;
use crate::math;
use crate::sensor::{NoiseModel, Sensor};
use nalgebra::Vector2;

impl<S: Sensor, const QMAX: usize, const TAPS: usize> Mi<'_, S, QMAX, TAPS> {
    /// Floats of [`MiScratch`] work [`Self::surprise`] needs: `3 Q + 64`.
    pub fn tail_work_floats(&self) -> usize {
        3 * self.quad.bins() + CHUNK
    }

    /// How surprising reading `z` taken from `at` is (see the module docs): its
    /// tail mass and its rank.
    pub fn surprise<const N: usize, const D: usize, const W: usize>(
        &self,
        filter: &ParticleFilter<N, D>,
        at: Vector2<f32>,
        z: f32,
        scratch: &mut MiScratch<N, W>,
    ) -> Result<Surprise, MiError> {
        check_position(&at)?;
        if !z.is_finite() {
            return Err(MiError::NonFiniteMeasurement);
        }
        check_work::<W>(self.tail_work_floats())?;
        if self.noise().censor().is_some_and(|c| !(z < c)) {
            return Err(MiError::Censored);
        }
        let quad = self.quad;
        let q = quad.bins();
        // The bins that are readings: a return is ranked among returns.
        let ret = quad.returned_bins();
        let p = self.fast_predictive(filter, &at, scratch);
        let density = predictive_window(&scratch.work, q, p.lo, p.hi);
        // The deposit's second-order correction can leave a bin a hair below 0.
        let at_bin = |b: usize| {
            let d = b.checked_sub(p.lo).and_then(|i| density.get(i)).copied();
            p.floor + d.map_or(0.0, math::max0)
        };
        let floor = p.floor;
        let dom = quad.domain();
        // On a periodic Z a reading is wrapped into it first (as the noise
        // model's density does), about Z's middle.
        let z = if dom.periodic {
            let mid = dom.lo + 0.5 * dom.width();
            mid + self.noise().offset(z, mid)
        } else {
            z
        };
        let x = (z - dom.lo) * (1.0 / quad.bin_width());
        // x >= 0 here, so truncation is the floor.
        let z_bin = if x > 0.0 {
            (x as usize).min(ret.saturating_sub(1))
        } else {
            0
        };
        // A reading outside Z (a bounded sensor's cut) is as likely as the floor. A
        // censored model's return is below its censor (checked above), whatever
        // rounding makes of x there.
        let censored = self.noise().censor().is_some();
        let inside = x >= 0.0 && (x < ret as f32 || censored);
        let p_z = if inside || dom.periodic {
            at_bin(z_bin)
        } else {
            floor
        };
        // Mid-p: the bins as likely as z's (its own) count half, so that a
        // bin's worth of mass does not bias u upwards. The least likely bin
        // (the first of them) is where the rank starts.
        let (mut tail, mut total) = (0.0f32, 0.0f32);
        let (mut least, mut least_p) = (0, f32::INFINITY);
        for b in 0..ret {
            let p = at_bin(b);
            total += p;
            if p < least_p {
                (least, least_p) = (b, p);
            }
            if p < p_z {
                tail += p;
            } else if p == p_z {
                tail += 0.5 * p;
            }
        }
        // The mass from just after the least likely bin round to z's bin, and
        // of that one the share below z (the density constant across a bin).
        let mut below = 0.0f32;
        let mut b = (least + 1) % ret.max(1);
        while b != z_bin {
            below += at_bin(b);
            b = (b + 1) % ret.max(1);
        }
        let within = math::clamp(x - z_bin as f32, 0.0, 1.0);
        below += within * at_bin(z_bin);
        let h = quad.bin_width();
        Ok(Surprise {
            // Given a return: divided by its probability (exactly 1 without a censor).
            tail: math::clamp(tail * h / (1.0 - p.atom).max(f32::MIN_POSITIVE), 0.0, 1.0),
            rank: if total > 0.0 {
                math::clamp(below / total, 0.0, 1.0)
            } else {
                0.5
            },
        })
    }
}

/// How surprising a reading is to the filter ([`Mi::surprise`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Surprise {
    /// `u = P(p(Z) <= p(z))`, in [0, 1]: uniform while the model holds, near 0
    /// for a reading the filter could not have predicted.
    pub tail: f32,
    /// The predictive CDF at z, `P(Z < z)`, counted round the circle from the
    /// least likely bin, in [0, 1]: uniform while the model holds, near 1 (or
    /// near 0) for readings consistently to one side of the prediction, as a
    /// bias makes them.
    pub rank: f32,
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use crate::filter::{Domain, FilterConfig, FilterScratch, Prior, State};
    use crate::rng::Rng;
    use crate::sensor::BearingSensor;
    use crate::Quadrature;
    use std::boxed::Box;
    use std::vec::Vec;

    type Pf = ParticleFilter<1000>;

    /// A banana-shaped posterior: a uniform cloud updated with two bearings.
    fn posterior(sensor: &BearingSensor, rng: &mut Rng) -> Box<Pf> {
        let domain = Domain::new([0.0, 0.0], [40.0, 40.0]).unwrap();
        let prior = Prior::Uniform {
            lo: State::<2>::new(0.0, 0.0),
            hi: State::<2>::new(40.0, 40.0),
        };
        let mut f = Box::new(Pf::new(domain, FilterConfig::default(), 1000, &prior, rng).unwrap());
        let mut s = Box::new(FilterScratch::new());
        let target = State::<2>::new(25.0, 20.0);
        for from in [Vector2::new(5.0, 5.0), Vector2::new(10.0, 30.0)] {
            let z = sensor.sample(&from, &target, rng);
            f.update(|x| sensor.log_likelihood(z, &from, x), &mut s)
                .unwrap();
        }
        f
    }

    /// The Kolmogorov-Smirnov distance of `us` from the uniform on [0, 1].
    fn ks_uniform(mut us: Vec<f32>) -> f32 {
        us.sort_by(f32::total_cmp);
        let n = us.len() as f32;
        us.iter()
            .enumerate()
            .map(|(i, &u)| {
                ((i as f32 + 1.0) / n - u)
                    .abs()
                    .max((u - i as f32 / n).abs())
            })
            .fold(0.0f32, f32::max)
    }

    #[test]
    fn readings_drawn_from_the_prediction_have_uniform_tails_and_ranks() {
        // The property the monitor rests on: z drawn from the filter's own
        // predictive (a particle by weight, then the sensor's noise) has its
        // tail mass and its rank uniform on [0, 1]. Held by the
        // Kolmogorov-Smirnov distance of 2000 draws, whose 1% critical value
        // is 1.63 / sqrt(2000) = 0.036, with room for the binned density. From
        // (35, 5) the first sensor sees the cloud; from (1, 1) the second sees
        // it near bearing pi/4, and the third with the cloud behind it, where
        // the bounded model's prediction straddles the ends of Z.
        let cases = [
            (
                BearingSensor::bounded(0.1).unwrap(),
                Vector2::new(35.0, 5.0),
            ),
            (
                BearingSensor::wrapped(0.1, 0.1).unwrap(),
                Vector2::new(1.0, 1.0),
            ),
            (
                BearingSensor::bounded(0.1).unwrap(),
                Vector2::new(39.5, 20.0),
            ),
        ];
        for (sensor, at) in cases {
            let mut rng = Rng::new(11);
            let f = posterior(&sensor, &mut rng);
            let quad = Quadrature::<256>::new(sensor.noise(), 256).unwrap();
            let mi = Mi::new(&sensor, &quad, crate::MiMethod::Fast).unwrap();
            let mut scratch = Box::new(MiScratch::<1000, 1024>::new());
            let cum: Vec<f32> = f
                .weights()
                .iter()
                .scan(0.0, |c, w| {
                    *c += w;
                    Some(*c)
                })
                .collect();
            let draws: Vec<Surprise> = (0..2000)
                .map(|_| {
                    let r = rng.uniform();
                    let k = cum.iter().position(|&c| c > r).unwrap_or(cum.len() - 1);
                    let z = sensor.sample(&at, &f.states()[k], &mut rng);
                    mi.surprise(&f, at, z, &mut scratch).unwrap()
                })
                .collect();
            let tail = ks_uniform(draws.iter().map(|d| d.tail).collect());
            let rank = ks_uniform(draws.iter().map(|d| d.rank).collect());
            assert!(
                tail < 0.05 && rank < 0.05,
                "from {at:?}: KS {tail} (tail), {rank} (rank)"
            );
        }
    }

    /// A range sensor's returns, drawn from the filter's own predictive, have
    /// uniform tails and ranks among the returns (the tail divided by the
    /// probability of a return), with the maximum range cutting through the
    /// cloud; a return just below the cut is as likely as its bin, and "no
    /// return" is refused.
    #[test]
    fn range_returns_from_the_prediction_have_uniform_tails_and_ranks() {
        use crate::sensor::{RangeConfig, RangeScale, RangeSensor};
        let sensor = RangeSensor::new(RangeConfig {
            sigma: 1.0,
            scale: RangeScale::Metres,
            max_range: 30.0,
            altitude: 2.0,
            miss: 0.02,
        })
        .unwrap();
        let mut rng = Rng::new(17);
        let domain = Domain::new([0.0, 0.0], [40.0, 40.0]).unwrap();
        let prior = Prior::Uniform {
            lo: State::<2>::new(0.0, 0.0),
            hi: State::<2>::new(40.0, 40.0),
        };
        let f = Box::new(Pf::new(domain, FilterConfig::default(), 1000, &prior, &mut rng).unwrap());
        let quad = Quadrature::<256>::new(sensor.noise(), 256).unwrap();
        let mi = Mi::new(&sensor, &quad, crate::MiMethod::Fast).unwrap();
        let mut scratch = Box::new(MiScratch::<1000, 1024>::new());
        let at = Vector2::new(35.0, 5.0);
        let mut draws = Vec::new();
        while draws.len() < 2000 {
            let k = rng.below(1000) as usize;
            let z = sensor.sample(&at, &f.states()[k], &mut rng);
            if sensor.is_return(z) {
                draws.push(mi.surprise(&f, at, z, &mut scratch).unwrap());
            } else {
                assert_eq!(mi.surprise(&f, at, z, &mut scratch), Err(MiError::Censored));
            }
        }
        let tail = ks_uniform(draws.iter().map(|d| d.tail).collect());
        let rank = ks_uniform(draws.iter().map(|d| d.rank).collect());
        assert!(
            tail < 0.05 && rank < 0.05,
            "KS {tail} (tail), {rank} (rank)"
        );
        let c = sensor.no_return();
        let edge = mi
            .surprise(&f, at, f32::from_bits(c.to_bits() - 1), &mut scratch)
            .unwrap();
        let near = mi.surprise(&f, at, c - 1e-3, &mut scratch).unwrap();
        assert!(
            edge.tail > 0.0 && (edge.tail - near.tail).abs() < 0.05,
            "{edge:?} {near:?}"
        );
    }

    #[test]
    fn readings_off_the_prediction_have_tiny_tails_and_ranks_by_side() {
        let sensor = BearingSensor::bounded(0.1).unwrap();
        let mut rng = Rng::new(3);
        let f = posterior(&sensor, &mut rng);
        let quad = Quadrature::<256>::new(sensor.noise(), 256).unwrap();
        let mi = Mi::new(&sensor, &quad, crate::MiMethod::Fast).unwrap();
        let mut scratch = Box::new(MiScratch::<1000, 1024>::new());
        let at = Vector2::new(35.0, 5.0);
        // The cloud lies up and to the left of (35, 5): bearings near 2 rad.
        // A reading pointing away from it, down and to the right, is not predicted.
        let far = mi.surprise(&f, at, -0.8, &mut scratch).unwrap();
        assert!(far.tail < 1e-6, "{far:?}");
        let all: Vec<Surprise> = (0..256)
            .map(|q| mi.surprise(&f, at, quad.center(q), &mut scratch).unwrap())
            .collect();
        // The densest bin's tail is all the mass but half its own (a bin
        // holds at most h times the peak density, under 0.1 here).
        let densest = all.iter().map(|s| s.tail).fold(0.0f32, f32::max);
        assert!(densest > 0.95 && densest < 1.0, "{densest}");
        // Ranks rise with z round the circle from the least likely bin: low
        // below the densest bin, high above it.
        let densest_bin = (0..256)
            .max_by(|&a, &b| all[a].tail.total_cmp(&all[b].tail))
            .unwrap();
        let z = quad.center(densest_bin);
        let below = mi.surprise(&f, at, z - 0.3, &mut scratch).unwrap().rank;
        let above = mi.surprise(&f, at, z + 0.3, &mut scratch).unwrap().rank;
        let at_mode = all[densest_bin].rank;
        assert!(
            below < 0.25 && below < at_mode && at_mode < above && above > 0.75,
            "{below} {at_mode} {above}"
        );
        assert_eq!(
            mi.surprise(&f, at, f32::NAN, &mut scratch),
            Err(MiError::NonFiniteMeasurement)
        );
        assert_eq!(
            mi.surprise(&f, Vector2::new(f32::INFINITY, 0.0), 0.1, &mut scratch),
            Err(MiError::NonFinitePosition)
        );
        let mut small = Box::new(MiScratch::<1000, 64>::new());
        assert!(matches!(
            mi.surprise(&f, at, 0.1, &mut small),
            Err(MiError::ScratchTooSmall { .. })
        ));
    }
}
