//! f64 reference of the particle-filter steps in `cosearch_core::filter`.
//!
//! Each function here is the textbook definition of one filter step, written in
//! f64 for clarity rather than speed, with no shared code with the f32 core. The
//! tests in `tests/tests/filter_*.rs` feed the core and this module the same inputs
//! (the core's f32 values widened exactly to f64) and hold the core to stated
//! tolerances.
//!
//! Conventions, matching the core's documentation:
//! - weights are kept as natural logarithms; `-inf` is a zero weight;
//! - systematic resampling puts the points `(j + u0) / n`, `j = 0..n`, on the
//!   cumulative weights and gives particle k the points in `[C_{k-1}, C_k)`;
//! - residual resampling gives `floor(n w_k)` copies, then draws the rest from the
//!   residuals `n w_k - floor(n w_k)`;
//! - the covariance is the biased ("population") weighted form;
//! - the square D of P(theta in D) is closed, on axes 0 and 1;
//! - the histogram entropy uses square cells of side `c` anchored at the domain's
//!   lower corner: `H = -sum_j P_j ln(P_j / c^2)`;
//! - Gordon roughening uses `sigma_a = K E_a n^(-1/d)`, `E_a` the particles' range.
//!
//! Also here: small exact-variance formulas for the two resamplers (used to state
//! Monte Carlo tolerances), a Bernstein tolerance, the analytic linear-Gaussian
//! posterior, and bit-exact snapshots of a filter for "left unchanged" checks.
#![deny(missing_docs)]

use cosearch_core::{ParticleFilter, State};
use std::collections::BTreeMap;

/// Unit roundoff of f32 (half an ulp of 1): `2^-24`. Every correctly rounded f32
/// operation has relative error at most this.
pub const F32_UNIT_ROUNDOFF: f64 = 1.0 / 16_777_216.0;

/// `ln(sum_k exp(x_k))`, stably (the maximum factored out). `None` when the slice is
/// empty, every term is `-inf`, or some term is NaN or `+inf`.
pub fn log_sum_exp(xs: &[f64]) -> Option<f64> {
    if xs.iter().any(|x| x.is_nan() || *x == f64::INFINITY) {
        return None;
    }
    let max = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if max == f64::NEG_INFINITY {
        return None;
    }
    let sum: f64 = xs.iter().map(|&x| (x - max).exp()).sum();
    Some(max + sum.ln())
}

/// Result of [`bayes_update`].
#[derive(Debug, Clone, PartialEq)]
pub struct BayesUpdate {
    /// Normalized posterior log-weights.
    pub log_weights: Vec<f64>,
    /// `ln sum_k w_k p(z | theta_k)`: the log predictive density of the measurement.
    pub log_evidence: f64,
    /// Unnormalized posterior log-weights `ln w_k + ln p(z | theta_k)`.
    pub staged: Vec<f64>,
}

/// Bayes update (paper Eq. 12) in the log domain: `ln w_k + ln p(z|theta_k)`,
/// normalized by log-sum-exp. `None` when the inputs have different lengths, any
/// log-likelihood is NaN or `+inf`, or every posterior weight is zero.
pub fn bayes_update(prior_log_weights: &[f64], log_likelihoods: &[f64]) -> Option<BayesUpdate> {
    if prior_log_weights.len() != log_likelihoods.len()
        || log_likelihoods
            .iter()
            .any(|l| l.is_nan() || *l == f64::INFINITY)
    {
        return None;
    }
    let staged: Vec<f64> = prior_log_weights
        .iter()
        .zip(log_likelihoods)
        .map(|(w, l)| w + l)
        .collect();
    let log_evidence = log_sum_exp(&staged)?;
    let log_weights = staged.iter().map(|s| s - log_evidence).collect();
    Some(BayesUpdate {
        log_weights,
        log_evidence,
        staged,
    })
}

/// Log-weights shifted so that their log-sum-exp is 0. `None` as for [`log_sum_exp`].
pub fn normalize_log_weights(log_weights: &[f64]) -> Option<Vec<f64>> {
    let lse = log_sum_exp(log_weights)?;
    Some(log_weights.iter().map(|l| l - lse).collect())
}

/// Linear weights `exp(ln w_k)`.
pub fn weights_from_log(log_weights: &[f64]) -> Vec<f64> {
    log_weights.iter().map(|l| l.exp()).collect()
}

/// Linear weights proportional to `weights`, summing to 1. `None` if the sum is not
/// positive and finite.
pub fn normalize_weights(weights: &[f64]) -> Option<Vec<f64>> {
    let total: f64 = weights.iter().sum();
    (total > 0.0 && total.is_finite()).then(|| weights.iter().map(|w| w / total).collect())
}

/// Effective sample size `1 / sum_k w_k^2` (paper Eq. 13) of normalized weights.
pub fn neff(weights: &[f64]) -> f64 {
    1.0 / weights.iter().map(|w| w * w).sum::<f64>()
}

/// Normalized cumulative weights `C_k = (w_0 + ... + w_k) / sum w` for systematic
/// resampling. From the last positive weight on, `C_k` is exactly 1 (the total), so
/// the last grid point always has a particle. All-zero weights give all zeros.
pub fn cumulative_weights(weights: &[f64]) -> Vec<f64> {
    let total: f64 = weights.iter().sum();
    let last = weights.iter().rposition(|&w| w > 0.0);
    let mut cum = 0.0;
    weights
        .iter()
        .enumerate()
        .map(|(k, &w)| {
            cum += w;
            match last {
                Some(l) if k >= l => 1.0,
                Some(_) => cum / total,
                None => 0.0,
            }
        })
        .collect()
}

/// Number of systematic grid points `(j + u0) / n`, `j = 0..n`, strictly below `c`.
fn points_below(c: f64, u0: f64, n: usize) -> usize {
    let m = (n as f64 * c - u0).ceil();
    m.clamp(0.0, n as f64) as usize
}

/// Systematic resampling copy counts: particle k gets the number of points
/// `(j + u0) / n`, `j = 0..n`, in `[C_{k-1}, C_k)` (see [`cumulative_weights`]), for
/// `u0` in [0, 1). The counts sum to n; all-zero weights give every copy to particle 0.
pub fn systematic_counts(weights: &[f64], u0: f64) -> Vec<usize> {
    let n = weights.len();
    if n == 0 {
        return Vec::new();
    }
    if !weights.iter().any(|&w| w > 0.0) {
        let mut counts = vec![0; n];
        counts[0] = n;
        return counts;
    }
    let cum = cumulative_weights(weights);
    let mut below_prev = 0;
    cum.iter()
        .map(|&c| {
            let below = points_below(c, u0, n);
            let count = below - below_prev;
            below_prev = below;
            count
        })
        .collect()
}

/// The deterministic part of residual resampling: `floor(n w_k)` for normalized
/// weights (`n` is the number of weights).
pub fn residual_floor_counts(weights: &[f64]) -> Vec<usize> {
    let n = weights.len() as f64;
    weights.iter().map(|w| (n * w).floor() as usize).collect()
}

/// Residual weights `n w_k - floor(n w_k)`, not normalized (they sum to the number of
/// residual draws `r = n - sum_k floor(n w_k)`, up to rounding).
pub fn residual_remainders(weights: &[f64]) -> Vec<f64> {
    let n = weights.len() as f64;
    weights
        .iter()
        .map(|w| {
            let e = n * w;
            e - e.floor()
        })
        .collect()
}

/// Residual resampling copy counts of normalized `weights`: `floor(n w_k)` each, then
/// `r = n - sum floor(n w_k)` draws from the residual weights, each by inverting the
/// residuals' cumulative sum at `u * total` for the next `uniform()` value `u` in
/// [0, 1) (the draw goes to the first particle whose cumulative residual exceeds it).
pub fn residual_counts(weights: &[f64], mut uniform: impl FnMut() -> f64) -> Vec<usize> {
    let n = weights.len();
    let mut counts = residual_floor_counts(weights);
    let assigned: usize = counts.iter().sum();
    let rem = residual_remainders(weights);
    let mut cum = Vec::with_capacity(n);
    let mut acc = 0.0;
    for r in &rem {
        acc += r;
        cum.push(acc);
    }
    let last = rem
        .iter()
        .rposition(|&r| r > 0.0)
        .unwrap_or(n.saturating_sub(1));
    for _ in assigned..n {
        let x = uniform() * acc;
        let pick = cum.partition_point(|&c| c <= x).min(last);
        counts[pick] += 1;
    }
    counts
}

/// The systematic resampler as indicator functions of the offset: for normalized
/// weights, `F_k(u0) = #{points below C_k} = floor(n C_k) + [u0 < frac(n C_k)]`.
/// Returns `(floor(n C_k), frac(n C_k))` per k.
fn systematic_fracs(weights: &[f64]) -> Vec<(f64, f64)> {
    let n = weights.len() as f64;
    cumulative_weights(weights)
        .iter()
        .map(|&c| {
            let a = n * c;
            (a.floor(), a - a.floor())
        })
        .collect()
}

/// Exact variance, over the offset `u0 ~ U[0, 1)`, of the linear statistic
/// `sum_k a_k count_k` of systematic resampling of normalized `weights`.
///
/// Summation by parts turns it into `const + sum_k [u0 < f_k] (a_k - a_{k+1})` with
/// `f_k = frac(n C_k)`; nested indicators of one uniform have
/// `Cov([u0 < f], [u0 < g]) = min(f, g) - f g`.
pub fn systematic_linear_variance(weights: &[f64], a: &[f64]) -> f64 {
    let fr = systematic_fracs(weights);
    let n = fr.len().min(a.len());
    let terms: Vec<(f64, f64)> = (0..n)
        .map(|k| {
            let next = if k + 1 < n { a[k + 1] } else { 0.0 };
            (fr[k].1, a[k] - next)
        })
        .filter(|&(f, d)| f > 0.0 && d != 0.0)
        .collect();
    let mut var = 0.0;
    for &(f, d) in &terms {
        for &(g, e) in &terms {
            var += (f.min(g) - f * g) * d * e;
        }
    }
    var.max(0.0)
}

/// Exact variance of the linear statistic `sum_k a_k count_k` of residual
/// resampling of normalized `weights`: the residual draws are multinomial with
/// `r` trials and probabilities `p_k` proportional to the residuals, so the variance
/// is `r (sum p a^2 - (sum p a)^2)`.
pub fn residual_linear_variance(weights: &[f64], a: &[f64]) -> f64 {
    let rem = residual_remainders(weights);
    let total: f64 = rem.iter().sum();
    if total <= 0.0 {
        return 0.0;
    }
    let r = weights.len() - residual_floor_counts(weights).iter().sum::<usize>();
    let p = |k: usize| rem[k] / total;
    let m1: f64 = (0..rem.len().min(a.len())).map(|k| p(k) * a[k]).sum();
    let m2: f64 = (0..rem.len().min(a.len()))
        .map(|k| p(k) * a[k] * a[k])
        .sum();
    (r as f64 * (m2 - m1 * m1)).max(0.0)
}

/// Half-width `t` such that the mean of `samples` independent draws, each within
/// `bound` of its expectation and with the given `variance`, is within `t` of the
/// expectation except with probability at most `delta` (Bernstein's inequality:
/// `P(|mean - mu| >= t) <= 2 exp(-m t^2 / (2 v + 2 b t / 3))`). Unlike a fixed number
/// of standard errors it stays valid for rare, large deviations (a particle of tiny
/// residual weight), where the normal approximation is poor.
///
/// A statistic that is a sum of independent pieces each bounded by 1 (a binomial
/// count) may pass `bound = 1` with the variance of the whole sum: Bernstein's
/// inequality holds for the sum of all the pieces of all the samples.
pub fn bernstein_half_width(variance: f64, bound: f64, samples: usize, delta: f64) -> f64 {
    let m = samples as f64;
    let l = (2.0 / delta).ln();
    let b = bound * l / 3.0;
    (b + (b * b + 2.0 * m * variance * l).sqrt()) / m
}

/// Weighted mean (MMSE estimate) of `states` with normalized `weights`.
pub fn estimate<const D: usize>(states: &[[f64; D]], weights: &[f64]) -> [f64; D] {
    let mut m = [0.0; D];
    for (s, w) in states.iter().zip(weights) {
        for a in 0..D {
            m[a] += w * s[a];
        }
    }
    m
}

/// Weighted covariance `sum_k w_k (x_k - m)(x_k - m)^T` about the weighted mean m,
/// normalized weights (the biased form: no `n - 1` correction).
pub fn covariance<const D: usize>(states: &[[f64; D]], weights: &[f64]) -> [[f64; D]; D] {
    let m = estimate(states, weights);
    let mut c = [[0.0; D]; D];
    for (s, w) in states.iter().zip(weights) {
        for i in 0..D {
            for j in 0..D {
                c[i][j] += w * (s[i] - m[i]) * (s[j] - m[j]);
            }
        }
    }
    c
}

/// P(theta in D): total weight of the particles whose position (axes 0 and 1) lies in
/// the closed square of side `side` centred on `center`.
pub fn prob_in_square<const D: usize>(
    states: &[[f64; D]],
    weights: &[f64],
    center: [f64; 2],
    side: f64,
) -> f64 {
    let h = 0.5 * side;
    states
        .iter()
        .zip(weights)
        .filter(|(s, _)| (s[0] - center[0]).abs() <= h && (s[1] - center[1]).abs() <= h)
        .map(|(_, w)| w)
        .sum()
}

/// One occupied cell of the position histogram.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HistogramCell {
    /// Column (axis 0) index, counted from the domain's lower corner.
    pub ix: i64,
    /// Row (axis 1) index, counted from the domain's lower corner.
    pub iy: i64,
    /// Total weight `P_j` of the particles in the cell.
    pub mass: f64,
    /// Number of particles in the cell.
    pub count: usize,
}

/// Cell index of coordinate `x` for cells of side `cell` anchored at `lo`; the upper
/// wall `x = hi` belongs to the last cell.
pub fn cell_index(x: f64, lo: f64, hi: f64, cell: f64) -> i64 {
    let last = ((hi - lo) / cell).floor() as i64;
    (((x - lo) / cell).floor() as i64).min(last)
}

/// The occupied cells of the weighted position histogram, cells of side `cell`
/// anchored at the domain's lower corner `lo` (`hi` is the upper corner, used only to
/// keep a point on the upper wall in the last cell), ordered by (row, column).
pub fn histogram<const D: usize>(
    states: &[[f64; D]],
    weights: &[f64],
    lo: [f64; 2],
    hi: [f64; 2],
    cell: f64,
) -> Vec<HistogramCell> {
    let mut cells: BTreeMap<(i64, i64), (f64, usize)> = BTreeMap::new();
    for (s, &w) in states.iter().zip(weights) {
        let ix = cell_index(s[0], lo[0], hi[0], cell);
        let iy = cell_index(s[1], lo[1], hi[1], cell);
        let e = cells.entry((iy, ix)).or_insert((0.0, 0));
        e.0 += w;
        e.1 += 1;
    }
    cells
        .into_iter()
        .map(|((iy, ix), (mass, count))| HistogramCell {
            ix,
            iy,
            mass,
            count,
        })
        .collect()
}

/// Histogram estimate of the position marginal's differential entropy, in nats:
/// `H = -sum_j P_j ln(P_j / c^2)` over the cells of [`histogram`].
pub fn histogram_entropy<const D: usize>(
    states: &[[f64; D]],
    weights: &[f64],
    lo: [f64; 2],
    hi: [f64; 2],
    cell: f64,
) -> f64 {
    histogram(states, weights, lo, hi, cell)
        .iter()
        .filter(|c| c.mass > 0.0)
        .map(|c| -c.mass * (c.mass / (cell * cell)).ln())
        .sum()
}

/// Histogram entropy `-sum_j P_j ln(P_j / c^2)` for an explicit assignment of
/// particle k to cell `cells[k]` (any labelling of cells of side `cell`).
pub fn entropy_of_assignment(cells: &[(i64, i64)], weights: &[f64], cell: f64) -> f64 {
    let mut mass: BTreeMap<(i64, i64), f64> = BTreeMap::new();
    for (c, &w) in cells.iter().zip(weights) {
        *mass.entry(*c).or_insert(0.0) += w;
    }
    mass.values()
        .filter(|&&m| m > 0.0)
        .map(|&m| -m * (m / (cell * cell)).ln())
        .sum()
}

/// Gordon roughening standard deviation per axis, `K E_a n^(-1/d)`, with `E_a` the
/// range (max - min) of the particles on axis a and d = D the state dimension.
pub fn roughening_sigma<const D: usize>(states: &[[f64; D]], k: f64) -> [f64; D] {
    let n = states.len() as f64;
    let scale = k * n.powf(-1.0 / D as f64);
    core::array::from_fn(|a| {
        let lo = states.iter().map(|s| s[a]).fold(f64::INFINITY, f64::min);
        let hi = states
            .iter()
            .map(|s| s[a])
            .fold(f64::NEG_INFINITY, f64::max);
        scale * (hi - lo)
    })
}

/// The exact posterior of a linear-Gaussian model: prior `N(m0, s0^2 I)` and
/// position fixes `z_i = theta + N(0, r^2 I)`. Returns the posterior mean and the
/// per-axis posterior variance `1 / (1 / s0^2 + K / r^2)` (K = number of fixes; the
/// posterior covariance is that times I).
pub fn gaussian_posterior(m0: [f64; 2], s0: f64, fixes: &[[f64; 2]], r: f64) -> ([f64; 2], f64) {
    let precision = 1.0 / (s0 * s0) + fixes.len() as f64 / (r * r);
    let var = 1.0 / precision;
    let mean = core::array::from_fn(|a| {
        let data: f64 = fixes.iter().map(|z| z[a]).sum();
        var * (m0[a] / (s0 * s0) + data / (r * r))
    });
    (mean, var)
}

/// f32 values widened (exactly) to f64.
pub fn widen(xs: &[f32]) -> Vec<f64> {
    xs.iter().map(|&x| f64::from(x)).collect()
}

/// Particle states widened (exactly) to f64 arrays.
pub fn widen_states<const D: usize>(states: &[State<D>]) -> Vec<[f64; D]> {
    states
        .iter()
        .map(|s| core::array::from_fn(|a| f64::from(s[a])))
        .collect()
}

/// The filter's normalized linear weights, as the filter reports them, widened to f64.
pub fn filter_weights<const N: usize, const D: usize>(f: &ParticleFilter<N, D>) -> Vec<f64> {
    f.weights().iter().map(|&w| f64::from(w)).collect()
}

/// A bit-exact copy of everything observable about a filter: two snapshots are
/// equal exactly when the filters are bit-identical (NaN-safe, and `0.0 != -0.0`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FilterSnapshot {
    /// Active particle count.
    pub len: usize,
    /// Bits of every component of every active state.
    pub state_bits: Vec<Vec<u32>>,
    /// Bits of every active weight.
    pub weight_bits: Vec<u32>,
    /// Bits of the domain's lower and upper corners.
    pub domain_bits: Vec<u32>,
    /// Bits of the configuration's floats and its resampler, as text.
    pub config: (u32, u32, String),
}

impl FilterSnapshot {
    /// Snapshot of `f`.
    pub fn of<const N: usize, const D: usize>(f: &ParticleFilter<N, D>) -> Self {
        let d = f.domain();
        let c = f.config();
        Self {
            len: f.len(),
            state_bits: f
                .states()
                .iter()
                .map(|s| s.iter().map(|x| x.to_bits()).collect())
                .collect(),
            weight_bits: f.weights().iter().map(|x| x.to_bits()).collect(),
            domain_bits: d.lo().iter().chain(&d.hi()).map(|x| x.to_bits()).collect(),
            config: (
                c.neff_fraction.to_bits(),
                c.roughening.to_bits(),
                format!("{:?}", c.resampler),
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn systematic_reference_counts_match_a_direct_point_count() {
        let w = [0.1, 0.0, 0.35, 0.05, 0.5, 0.0];
        for u0 in [0.0, 0.25, 0.5, 0.999] {
            let n = w.len();
            let cum = cumulative_weights(&w);
            let mut direct = vec![0; n];
            for j in 0..n {
                let u = (j as f64 + u0) / n as f64;
                let k = cum.iter().position(|&c| u < c).unwrap();
                direct[k] += 1;
            }
            assert_eq!(systematic_counts(&w, u0), direct, "u0 = {u0}");
        }
    }

    #[test]
    fn systematic_variance_matches_brute_force_over_the_offset() {
        let w = [0.13, 0.02, 0.3, 0.05, 0.27, 0.23];
        let a = [1.5, -2.0, 0.25, 4.0, -1.0, 3.0];
        let grid = 20_000;
        let (mut s1, mut s2) = (0.0, 0.0);
        for i in 0..grid {
            let u0 = (i as f64 + 0.5) / grid as f64;
            let v: f64 = systematic_counts(&w, u0)
                .iter()
                .zip(&a)
                .map(|(&c, a)| c as f64 * a)
                .sum();
            s1 += v;
            s2 += v * v;
        }
        let mean = s1 / grid as f64;
        let var = s2 / grid as f64 - mean * mean;
        let exact = systematic_linear_variance(&w, &a);
        assert!((var - exact).abs() < 1e-3, "{var} vs {exact}");
        let expected: f64 = w.iter().zip(&a).map(|(w, a)| 6.0 * w * a).sum();
        assert!(
            (mean - expected).abs() < 1e-3,
            "unbiased: {mean} vs {expected}"
        );
    }

    #[test]
    fn residual_reference_gives_floors_and_sums_to_n() {
        let w = [0.55, 0.05, 0.4];
        let mut u = [0.1, 0.9, 0.5].into_iter();
        let c = residual_counts(&w, || u.next().unwrap());
        assert_eq!(c.iter().sum::<usize>(), 3);
        assert!(c[0] >= 1 && c[2] >= 1);
    }

    #[test]
    fn entropy_of_a_uniform_histogram_is_the_log_area() {
        let states: Vec<[f64; 2]> = (0..16)
            .map(|k| [(k % 4) as f64 + 0.5, (k / 4) as f64 + 0.5])
            .collect();
        let w = vec![1.0 / 16.0; 16];
        let h = histogram_entropy(&states, &w, [0.0, 0.0], [4.0, 4.0], 1.0);
        assert!((h - 16f64.ln()).abs() < 1e-12);
    }
}
