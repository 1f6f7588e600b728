//! The exact Bayes posterior of a stationary target on a grid, in f64: the
//! reference the filter's P(D) and estimate are held to.
//!
//! The field is cut into square cells of side `cell`; each cell stands for its
//! centre. The prior is uniform over the field (the paper's, Eq. 29's setting);
//! every bearing `z` taken from `from` multiplies each cell by
//! `p(z | bearing(from, centre))` ([`RefNoise::density`]), accumulated in logs
//! and normalized by log-sum-exp, so hundreds of sharp bearings lose nothing.
//!
//! Invariants: the weights are finite, non-negative and sum to 1 after every
//! update that any cell finds possible; an update every cell finds impossible
//! is refused (`false`) and changes nothing.

use crate::mi_ref::{bearing, RefNoise};

/// A grid posterior over `[lo, hi]` with cells of side `cell`.
#[derive(Debug, Clone)]
pub struct GridPosterior {
    lo: [f64; 2],
    cell: f64,
    cols: usize,
    /// Log of the unnormalized posterior, per cell (row-major, x fastest).
    log_w: Vec<f64>,
}

impl GridPosterior {
    /// The uniform prior over `[lo, hi]` (sides multiples of `cell`, within
    /// rounding).
    pub fn uniform(lo: [f64; 2], hi: [f64; 2], cell: f64) -> Self {
        let cols = ((hi[0] - lo[0]) / cell).round() as usize;
        let rows = ((hi[1] - lo[1]) / cell).round() as usize;
        Self {
            lo,
            cell,
            cols,
            log_w: vec![0.0; cols * rows],
        }
    }

    /// The centre of cell `k`.
    pub fn centre(&self, k: usize) -> [f64; 2] {
        let (ix, iy) = (k % self.cols, k / self.cols);
        [
            self.lo[0] + (ix as f64 + 0.5) * self.cell,
            self.lo[1] + (iy as f64 + 0.5) * self.cell,
        ]
    }

    /// Fuses a bearing `z` taken from `from`; `false` (and nothing changes) when
    /// no cell finds it possible.
    pub fn update(&mut self, noise: &RefNoise, from: [f64; 2], z: f64) -> bool {
        let like: Vec<f64> = (0..self.log_w.len())
            .map(|k| noise.density(z, bearing(from, self.centre(k))).ln())
            .collect();
        if like.iter().all(|l| *l == f64::NEG_INFINITY) {
            return false;
        }
        for (w, l) in self.log_w.iter_mut().zip(like) {
            *w += l;
        }
        true
    }

    /// The normalized weights.
    pub fn weights(&self) -> Vec<f64> {
        let max = self.log_w.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let w: Vec<f64> = self.log_w.iter().map(|l| (l - max).exp()).collect();
        let sum: f64 = w.iter().sum();
        w.into_iter().map(|x| x / sum).collect()
    }

    /// Posterior mass in the closed square of side `side` centred on `centre`,
    /// each cell counted by the share of its area inside (so the answer is
    /// exact for the piecewise-constant density the grid holds).
    pub fn mass_in_square(&self, centre: [f64; 2], side: f64) -> f64 {
        let w = self.weights();
        let h = 0.5 * side;
        let overlap = |c: f64, axis: usize| {
            let (a, b) = (c - 0.5 * self.cell, c + 0.5 * self.cell);
            let (lo, hi) = (centre[axis] - h, centre[axis] + h);
            ((b.min(hi) - a.max(lo)).max(0.0)) / self.cell
        };
        w.iter()
            .enumerate()
            .filter(|(_, w)| **w > 0.0)
            .map(|(k, w)| {
                let c = self.centre(k);
                w * overlap(c[0], 0) * overlap(c[1], 1)
            })
            .sum()
    }

    /// Posterior mean and covariance of the position.
    pub fn moments(&self) -> ([f64; 2], [[f64; 2]; 2]) {
        let w = self.weights();
        let mut m = [0.0; 2];
        for (k, w) in w.iter().enumerate() {
            let c = self.centre(k);
            m[0] += w * c[0];
            m[1] += w * c[1];
        }
        let mut cov = [[0.0; 2]; 2];
        for (k, w) in w.iter().enumerate() {
            let c = self.centre(k);
            let d = [c[0] - m[0], c[1] - m[1]];
            for i in 0..2 {
                for j in 0..2 {
                    cov[i][j] += w * d[i] * d[j];
                }
            }
        }
        // A cell's own spread (uniform over the cell).
        let own = self.cell * self.cell / 12.0;
        cov[0][0] += own;
        cov[1][1] += own;
        (m, cov)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_crossing_bearings_put_the_mass_where_they_cross() {
        let noise = RefNoise::Bounded { sigma: 0.05 };
        let mut g = GridPosterior::uniform([0.0, 0.0], [20.0, 20.0], 0.1);
        assert!((g.mass_in_square([10.0, 10.0], 20.0) - 1.0).abs() < 1e-9);
        // From (0, 10) looking east and from (10, 0) looking north: (10, 10).
        assert!(g.update(&noise, [0.0, 10.0], 0.0));
        assert!(g.update(&noise, [10.0, 0.0], std::f64::consts::FRAC_PI_2));
        let (mean, cov) = g.moments();
        assert!(
            (mean[0] - 10.0).abs() < 0.05 && (mean[1] - 10.0).abs() < 0.05,
            "{mean:?}"
        );
        // Each bearing's spread at 10 m is about 10 sigma = 0.5 m.
        assert!(cov[0][0] > 0.1 && cov[0][0] < 0.4, "{cov:?}");
        assert!(g.mass_in_square([10.0, 10.0], 2.0) > 0.9);
        assert!((g.weights().iter().sum::<f64>() - 1.0).abs() < 1e-9);
        // A bearing no cell finds possible changes nothing (z outside Z).
        let before = g.weights();
        assert!(!g.update(&noise, [0.0, 10.0], 7.0));
        assert_eq!(g.weights(), before);
    }
}
