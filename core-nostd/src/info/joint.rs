//! The joint MI of three vehicles on the Q^3 grid (Eq. 11 with Eqs. 15-18):
//! exact in the first two measurements, binned (fast) or summed (direct) in the
//! third. The joint MI of one and two is the single and the pairwise term.
//!
//! Invariant: it holds the three predictions of every particle, `3 n` floats of
//! the scratch's work.

use super::entropy::{neg_p_ln_p, AxisSum};
use super::quadrature::Deposit;
use super::{split_mut, Mi, MiMethod, MiResult, MiScratch};
use crate::filter::ParticleFilter;
use crate::sensor::{NoiseModel, Sensor};
use nalgebra::Vector2;

impl<S: Sensor, const QMAX: usize, const TAPS: usize> Mi<'_, S, QMAX, TAPS> {
    pub(super) fn joint3<const N: usize, const D: usize, const W: usize>(
        &self,
        filter: &ParticleFilter<N, D>,
        at: [&Vector2<f32>; 3],
        scratch: &mut MiScratch<N, W>,
    ) -> MiResult {
        let quad = self.quad;
        let noise = self.noise();
        let q = quad.bins();
        let (states, w) = (filter.states(), filter.weights());
        let n = states.len();
        // The work holds `joint_work_floats(3, n)` = 3 n + 3 Q floats (checked by the caller).
        let (p0, rest) = split_mut(&mut scratch.work, n);
        let (p1, rest) = split_mut(rest, n);
        let (p2, rest) = split_mut(rest, n);
        let (mass, rest) = split_mut(rest, q);
        let (var, rest) = split_mut(rest, q);
        let density = split_mut(rest, q).0;
        for (p, x) in [&mut *p0, &mut *p1, &mut *p2].into_iter().zip(at) {
            self.sensor.predict_all_for_mi(x, states, p);
        }
        let (p0, p1, p2) = (&*p0, &*p1, &*p2);
        let h_cond: f32 = w
            .iter()
            .zip(p0.iter().zip(p1.iter().zip(p2.iter())))
            .filter(|(&wk, _)| wk > 0.0)
            .map(|(&wk, (&a, (&b, &c)))| {
                wk * (noise.conditional_entropy(a)
                    + noise.conditional_entropy(b)
                    + noise.conditional_entropy(c))
            })
            .sum();
        let (hw, correct) = (quad.bin_width(), quad.end_corrected());
        let mut planes = AxisSum::new();
        for qa in 0..q {
            let mut rows = AxisSum::new();
            for qb in 0..q {
                let mut cells = AxisSum::new();
                // Particle k's (w, psi_0, psi_1, psi_2), zipped: no index to check;
                // particles of zero weight add nothing.
                let particles = w
                    .iter()
                    .zip(p0.iter())
                    .zip(p1.iter())
                    .zip(p2.iter())
                    .filter(|(((&wk, _), _), _)| wk > 0.0);
                let v =
                    |wk: f32, a: f32, b: f32| wk * self.density_at(qa, a) * self.density_at(qb, b);
                match self.method {
                    MiMethod::Fast => {
                        let mut dep = Deposit::new(&mut *mass, &mut *var);
                        let mut floor = 0.0f32;
                        for (((&wk, &a), &b), &pc) in particles {
                            let vk = v(wk, a, b);
                            if vk > 0.0 {
                                dep.put(quad, pc, vk);
                                floor += vk * noise.floor(pc);
                            }
                        }
                        dep.convolve_into(quad, 0, density);
                        for &d in density.iter() {
                            cells.push(neg_p_ln_p(floor + d));
                        }
                    }
                    MiMethod::Direct => {
                        for qc in 0..q {
                            let p: f32 = particles
                                .clone()
                                .map(|(((&wk, &a), &b), &pc)| v(wk, a, b) * self.density_at(qc, pc))
                                .sum();
                            cells.push(neg_p_ln_p(p));
                        }
                    }
                }
                rows.push(cells.integral(hw, correct));
            }
            planes.push(rows.integral(hw, correct));
        }
        MiResult::new(planes.integral(hw, correct), h_cond)
    }
}
