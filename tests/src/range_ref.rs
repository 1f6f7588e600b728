//! f64 reference of the MI of a range sensor with a maximum range, written from
//! the definitions (core `sensor/range.rs` module docs) and sharing no code with
//! the f32 core: it takes the particles' positions and weights
//! ([`crate::mi_ref::RefCloud`]) and the sensor's parameters widened to f64.
//!
//! Definitions, for a vehicle at `x` flying `altitude` above the surface:
//! - slant range `d = sqrt(|theta - x|^2 + altitude^2)`, prediction `psi = d`
//!   (metres) or `ln max(d, 0.1)` (log scale), at least `psi_min` (the altitude
//!   or its log);
//! - a return `z < c` has density `(1 - miss) N(z; psi, sigma^2)`, "no return"
//!   probability `A = miss + (1 - miss) erfc((c - psi) / (sigma sqrt 2)) / 2`
//!   (the f64 `erfc` of the `libm` crate, not the core's f32 one);
//! - the measurement space is the returns on `[lo, c)`, `lo = psi_min - 6 sigma`,
//!   plus the point "no return" (a pair: four parts, returns or not at each);
//! - `H` is `-int p ln p dz` over the returns plus `-P ln P` of each point mass;
//!   `c(psi)` the same for one particle, by its own quadrature (not the closed
//!   form the core uses); `I = H(z) - sum_k w_k c(psi_k)` (pairs: both sensors'
//!   `c`), not clamped.
//!
//! Quadrature: the end-corrected trapezoid rule ("alternative extended
//! Simpson's rule", Numerical Recipes 4.1.14) on `[lo, c]`: uniform weights
//! inside, `O(h^4)` where the integrand is cut off at `c`. [`SINGLE_NODES`] and
//! [`PAIR_NODES`] put `h / sigma` below 0.06 and 0.25 for the test sensors; the
//! unit tests check one particle (I = 0) and refinement.

use crate::mi_ref::RefCloud;

/// Nodes per axis for one vehicle.
pub const SINGLE_NODES: usize = 4001;
/// Nodes per axis for a pair.
pub const PAIR_NODES: usize = 601;

/// A range sensor in f64 (pass the core's f32 parameters widened exactly).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefRange {
    /// Noise standard deviation (metres, or relative on the log scale).
    pub sigma: f64,
    /// Whether the noise is on the log scale.
    pub log: bool,
    /// Maximum range, metres.
    pub max_range: f64,
    /// Altitude above the surface, metres.
    pub altitude: f64,
    /// Probability a return is missed.
    pub miss: f64,
}

impl RefRange {
    fn psi_min(&self) -> f64 {
        if self.log {
            self.altitude.max(0.1).ln()
        } else {
            self.altitude
        }
    }

    fn censor(&self) -> f64 {
        if self.log {
            self.max_range.ln()
        } else {
            self.max_range
        }
    }

    fn lo(&self) -> f64 {
        self.psi_min() - 6.0 * self.sigma
    }

    /// The prediction for a particle at `p` from a vehicle at `x`.
    pub fn psi(&self, x: [f64; 2], p: [f64; 2]) -> f64 {
        let (dx, dy) = (p[0] - x[0], p[1] - x[1]);
        let d = (dx * dx + dy * dy + self.altitude * self.altitude).sqrt();
        let psi = if self.log { d.max(0.1).ln() } else { d };
        psi.max(self.psi_min())
    }

    fn ret(&self, z: f64, psi: f64) -> f64 {
        let t = (z - psi) / self.sigma;
        (1.0 - self.miss) * (-0.5 * t * t).exp()
            / (self.sigma * (2.0 * std::f64::consts::PI).sqrt())
    }

    fn atom(&self, psi: f64) -> f64 {
        let u = (self.censor() - psi) / self.sigma;
        self.miss + (1.0 - self.miss) * 0.5 * libm::erfc(u / std::f64::consts::SQRT_2)
    }

    /// Nodes and end-corrected trapezoid weights on `[lo, c]`.
    fn rule(&self, nodes: usize) -> (Vec<f64>, Vec<f64>) {
        let (lo, c) = (self.lo(), self.censor());
        let n = nodes.max(9) - 1;
        let h = (c - lo) / n as f64;
        let z: Vec<f64> = (0..=n).map(|i| lo + i as f64 * h).collect();
        let mut w = vec![h; n + 1];
        for (i, e) in [17.0, 59.0, 43.0, 49.0].iter().enumerate() {
            w[i] = h * e / 48.0;
            w[n - i] = h * e / 48.0;
        }
        (z, w)
    }

    /// `c(psi)` by quadrature.
    pub fn conditional_entropy(&self, psi: f64) -> f64 {
        let (z, w) = self.rule(SINGLE_NODES);
        let cont: f64 = z
            .iter()
            .zip(&w)
            .map(|(&z, &w)| w * neg_p_ln_p(self.ret(z, psi)))
            .sum();
        cont + neg_p_ln_p(self.atom(psi))
    }

    /// `(I, H(z), H(z | theta))` of one vehicle at `x`.
    pub fn single(&self, cloud: &RefCloud, x: [f64; 2]) -> (f64, f64, f64) {
        let psi: Vec<f64> = cloud.positions().iter().map(|&p| self.psi(x, p)).collect();
        let wk = cloud.weights();
        let (z, w) = self.rule(SINGLE_NODES);
        let mut h = 0.0;
        for (&z, &wz) in z.iter().zip(&w) {
            let p: f64 = psi.iter().zip(wk).map(|(&s, &k)| k * self.ret(z, s)).sum();
            h += wz * neg_p_ln_p(p);
        }
        let a: f64 = psi.iter().zip(wk).map(|(&s, &k)| k * self.atom(s)).sum();
        h += neg_p_ln_p(a);
        let hc: f64 = psi
            .iter()
            .zip(wk)
            .map(|(&s, &k)| k * self.conditional_entropy(s))
            .sum();
        (h - hc, h, hc)
    }

    /// `(I, H(z_a, z_b), H(z_a, z_b | theta))` of vehicles at `a` and `b`.
    pub fn pair(&self, cloud: &RefCloud, a: [f64; 2], b: [f64; 2]) -> (f64, f64, f64) {
        let wk = cloud.weights();
        let pa: Vec<f64> = cloud.positions().iter().map(|&p| self.psi(a, p)).collect();
        let pb: Vec<f64> = cloud.positions().iter().map(|&p| self.psi(b, p)).collect();
        let (z, w) = self.rule(PAIR_NODES);
        // Per particle, its return density at every node along each axis.
        let ga: Vec<Vec<f64>> = pa
            .iter()
            .map(|&s| z.iter().map(|&z| self.ret(z, s)).collect())
            .collect();
        let gb: Vec<Vec<f64>> = pb
            .iter()
            .map(|&s| z.iter().map(|&z| self.ret(z, s)).collect())
            .collect();
        let (ta, tb): (Vec<f64>, Vec<f64>) = pa
            .iter()
            .zip(&pb)
            .map(|(&x, &y)| (self.atom(x), self.atom(y)))
            .unzip();
        let mut h = 0.0;
        let m = z.len();
        for i in 0..m {
            let mut row = vec![0.0f64; m];
            let (mut a_none_b, mut none_a_b) = (0.0, 0.0);
            for k in 0..wk.len() {
                let r = wk[k] * ga[k][i];
                a_none_b += r * tb[k];
                none_a_b += wk[k] * ta[k] * gb[k][i];
                for (j, v) in row.iter_mut().enumerate() {
                    *v += r * gb[k][j];
                }
            }
            let inner: f64 = row.iter().zip(&w).map(|(&p, &wj)| wj * neg_p_ln_p(p)).sum();
            h += w[i] * (inner + neg_p_ln_p(a_none_b) + neg_p_ln_p(none_a_b));
        }
        let both: f64 = (0..wk.len()).map(|k| wk[k] * ta[k] * tb[k]).sum();
        h += neg_p_ln_p(both);
        let hc: f64 = (0..wk.len())
            .map(|k| wk[k] * (self.conditional_entropy(pa[k]) + self.conditional_entropy(pb[k])))
            .sum();
        (h - hc, h, hc)
    }
}

fn neg_p_ln_p(p: f64) -> f64 {
    if p > 0.0 {
        -p * p.ln()
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sensors() -> [RefRange; 2] {
        [
            RefRange {
                sigma: 1.0,
                log: false,
                max_range: 30.0,
                altitude: 2.0,
                miss: 0.02,
            },
            RefRange {
                sigma: 0.1,
                log: true,
                max_range: 30.0,
                altitude: 2.0,
                miss: 0.02,
            },
        ]
    }

    #[test]
    fn one_particle_carries_no_information_and_two_far_apart_carry_ln_2() {
        for s in sensors() {
            let one = RefCloud::new(&[[10.0, 3.0]], &[1.0]);
            let (i, _, _) = s.single(&one, [0.0, 0.0]);
            assert!(i.abs() < 1e-9, "{s:?}: {i}");
            let (i, _, _) = s.pair(&one, [0.0, 0.0], [5.0, 5.0]);
            assert!(i.abs() < 1e-6, "{s:?}: {i}");
            // Both far inside range and many sigma apart: one bit, ln 2 nats,
            // less what the miss probability hides (both then read "no return").
            let two = RefCloud::new(&[[3.0, 0.0], [15.0, 0.0]], &[0.5, 0.5]);
            let (i, _, _) = s.single(&two, [0.0, 0.0]);
            let m = s.miss;
            let expect = (1.0 - m) * std::f64::consts::LN_2;
            assert!((i - expect).abs() < 1e-6, "{s:?}: {i} against {expect}");
        }
    }

    #[test]
    fn out_of_range_and_in_range_halves_are_told_apart_by_no_return() {
        // Half the cloud far out of range, half within: "no return" or not is
        // almost one bit, though a return carries more.
        for s in sensors() {
            let cloud = RefCloud::new(&[[5.0, 0.0], [200.0, 0.0]], &[0.5, 0.5]);
            let (i, _, _) = s.single(&cloud, [0.0, 0.0]);
            let q: f64 = 0.5 * (1.0 - s.miss);
            let bits = -(q * q.ln() + (1.0 - q) * (1.0 - q).ln())
                + 0.5 * (s.miss * s.miss.ln() + (1.0 - s.miss) * (1.0 - s.miss).ln());
            assert!((i - bits).abs() < 1e-6, "{s:?}: {i} against {bits}");
        }
    }
}
