//! f64 reference of the mutual-information engine in `cosearch_core::info`.
//!
//! Everything here is written from the definitions (docs/ARCHITECTURE.md, "Math
//! conventions"; paper Eqs. 14-18) in f64 and shares no code with the f32 core: it reads only
//! particle states and weights (or takes plain f64 bearings), never the core's sensor
//! or info functions.
//!
//! Definitions:
//! - bearing `psi = atan2(ty - xy, tx - xx)` in [-pi, pi) (`atan2`'s +pi becomes -pi);
//! - bounded modified Gaussian on Z = [-pi, pi), not wrapped:
//!   `p(z|psi) = N(z; psi, s^2) + (1 - mass of N(psi, s^2) inside Z) / (2 pi)`;
//! - wrapped Gaussian with clutter:
//!   `p(z|psi) = (1 - eps) sum_m N(z; psi + 2 pi m, s^2) + eps / (2 pi)`;
//! - `H(z_1..z_n) = -int p ln p dz` with `p(z) = sum_k w_k prod_v p(z_v | psi_vk)`;
//! - `H(z_1..z_n | theta) = sum_k w_k sum_v c(psi_vk)`, with
//!   `c(psi) = -int p(z|psi) ln p(z|psi) dz` by its own fine quadrature;
//! - `I = H(z) - H(z | theta)`, not clamped.
//!
//! Quadrature. The measurement integrals use a uniform grid of `bins` cells per
//! axis. The wrapped (periodic) model uses the periodic trapezoid rule on `bins`
//! nodes, spectrally accurate for a smooth periodic integrand. The bounded model
//! uses `bins` intervals (`bins + 1` nodes, both ends of Z included) with the
//! end-corrected trapezoid weights `h (17/48, 59/48, 43/48, 49/48, 1, ..., 1, 49/48,
//! 43/48, 59/48, 17/48)`, the "alternative extended Simpson's rule" (Numerical
//! Recipes 4.1.14). Its weights are uniform inside, hence spectrally accurate for
//! peaks inside Z, and it is `O(h^4)` for the integrand cut off at the ends of Z. A
//! midpoint or plain trapezoid rule would leave an `O(h^2)` end error there, and
//! Simpson's rule would lose the interior accuracy. A multi-dimensional integral is
//! the product rule.
//! [`SINGLE_BINS`] = 8192 and [`PAIR_BINS`] = 1024 put `h / sigma` at 0.008 and 0.06
//! for sigma = 0.1; the unit tests check exact values (one particle: I = 0; k
//! well-separated particles: I = ln k), a naive sum over every particle and node,
//! and convergence under refinement (1e-9 nats for one vehicle, 1e-7 for two with
//! the bounded model's mass at the ends of Z).
//!
//! Also here: the error budget the core's f32 quadrature is held to (see the notes
//! above [`F32_UNIT_ROUNDOFF`]) and the random clouds and vehicle positions the MI
//! tests draw ([`random_cloud`]).
//!
//! The density on the grid is assembled exactly: each particle contributes its
//! Gaussian peak (every image, for the wrapped model) at all nodes within
//! [`REACH_SIGMAS`] standard deviations (beyond that the peak is below `e^-72` of
//! its maximum) plus its floor everywhere. Peak values along a row of nodes come
//! from the exact recurrence `g(u + h) = g(u) exp(-(2 u h + h^2) / (2 s^2))`, whose
//! ratio itself changes by the constant factor `exp(-h^2 / s^2)` per node: two
//! multiplications per node instead of an `exp`, with relative rounding growth below
//! 1e-12 over a window. For several vehicles `prod_v (g_v + f_v)` is expanded into
//! the `2^n` products of peaks on a subset of axes times floors on the rest; each is
//! accumulated as a sparse outer product into a dense table over its axes, and the
//! density at a grid point is the sum of the `2^n` table entries.
#![deny(missing_docs)]

use cosearch_core::{Domain, FilterConfig, ParticleFilter, Rng, State};
use nalgebra::Vector2;
use std::f64::consts::{PI, TAU};

/// Peak kernels are summed out to this many standard deviations from each centre.
pub const REACH_SIGMAS: f64 = 12.0;
/// Bins of the 1-D reference grid used by [`single`].
pub const SINGLE_BINS: usize = 8192;
/// Bins per axis of the 2-D reference grid used by [`pair`].
pub const PAIR_BINS: usize = 1024;
/// Simpson intervals over the peak window in [`RefNoise::conditional_entropy`].
const ENTROPY_INTERVALS: usize = 2400;
/// Periodic trapezoid nodes for the wrapped model's conditional entropy.
const ENTROPY_NODES_PERIODIC: usize = 16_384;

/// `-p ln p`, 0 at p = 0.
fn neg_p_ln_p(p: f64) -> f64 {
    if p > 0.0 {
        -p * p.ln()
    } else {
        0.0
    }
}

/// Complementary error function, relative error below 1e-13 for |x| < 26 (where
/// `erfc` is above the f64 underflow), absolute error below 1e-16 everywhere.
///
/// For `0 <= x < 1.5` the everywhere-positive series
/// `erf(x) = 2/sqrt(pi) e^{-x^2} sum_n 2^n x^{2n+1} / (1 3 5 ... (2n+1))`
/// (Abramowitz and Stegun 7.1.6); for `x >= 1.5` the continued fraction
/// `erfc(x) = e^{-x^2} / sqrt(pi) / (x + (1/2) / (x + 1 / (x + (3/2) / (x + ...))))`
/// (A&S 7.1.14), evaluated by the modified Lentz method; `erfc(-x) = 2 - erfc(x)`.
pub fn erfc(x: f64) -> f64 {
    if x.is_nan() {
        return f64::NAN;
    }
    if x < 0.0 {
        return 2.0 - erfc(-x);
    }
    let two_over_sqrt_pi = 2.0 / PI.sqrt();
    if x < 1.5 {
        let x2 = x * x;
        let (mut term, mut sum) = (x, x);
        let mut n = 0.0;
        loop {
            n += 1.0;
            term *= 2.0 * x2 / (2.0 * n + 1.0);
            sum += term;
            if term <= 1e-17 * sum {
                break;
            }
        }
        return 1.0 - two_over_sqrt_pi * (-x2).exp() * sum;
    }
    if x > 27.3 {
        return 0.0;
    }
    // Modified Lentz for f = x + a_1 / (x + a_2 / (x + ...)), a_n = n / 2.
    let tiny = 1e-300;
    let mut f = x;
    let (mut c, mut d) = (f, 0.0);
    // About 90 terms at x = 1.5, fewer beyond; the cap only guards the loop.
    for n in 1..1000 {
        let a = 0.5 * n as f64;
        d = x + a * d;
        if d.abs() < tiny {
            d = tiny;
        }
        c = x + a / c;
        if c.abs() < tiny {
            c = tiny;
        }
        d = 1.0 / d;
        let delta = c * d;
        f *= delta;
        if (delta - 1.0).abs() <= 4.0 * f64::EPSILON {
            break;
        }
    }
    (-x * x).exp() / (PI.sqrt() * f)
}

/// `N(d; 0, sigma^2)`.
pub fn normal_pdf(d: f64, sigma: f64) -> f64 {
    (-0.5 * (d / sigma) * (d / sigma)).exp() / (sigma * TAU.sqrt())
}

/// Mass of `N(psi, sigma^2)` inside [-pi, pi).
pub fn gaussian_mass_inside(psi: f64, sigma: f64) -> f64 {
    let k = 1.0 / (sigma * std::f64::consts::SQRT_2);
    // 1 - P(z >= pi) - P(z < -pi), each tail by erfc so that small tails keep their digits.
    1.0 - 0.5 * erfc((PI - psi) * k) - 0.5 * erfc((PI + psi) * k)
}

/// Bearing from `from` to `to`, counter-clockwise from +x, in [-pi, pi).
pub fn bearing(from: [f64; 2], to: [f64; 2]) -> f64 {
    let b = (to[1] - from[1]).atan2(to[0] - from[0]);
    if b >= PI {
        -PI
    } else {
        b
    }
}

/// An f32 position widened exactly to f64.
pub fn widen(v: Vector2<f32>) -> [f64; 2] {
    [f64::from(v[0]), f64::from(v[1])]
}

/// A bearing noise model in f64. Pass the core's f32 parameters widened exactly
/// (`f64::from(0.1f32)`), so both sides describe the same model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RefNoise {
    /// The paper's bounded modified Gaussian on [-pi, pi).
    Bounded {
        /// Standard deviation (rad).
        sigma: f64,
    },
    /// Wrapped Gaussian with uniform clutter weight `eps`.
    Wrapped {
        /// Standard deviation (rad).
        sigma: f64,
        /// Clutter weight in [0, 1).
        eps: f64,
    },
}

impl RefNoise {
    /// Standard deviation of the peak.
    pub fn sigma(&self) -> f64 {
        match *self {
            Self::Bounded { sigma } | Self::Wrapped { sigma, .. } => sigma,
        }
    }

    /// Whether Z is periodic (the wrapped model).
    pub fn periodic(&self) -> bool {
        matches!(self, Self::Wrapped { .. })
    }

    /// Weight of the Gaussian peak: 1 (bounded) or `1 - eps` (wrapped).
    pub fn peak_weight(&self) -> f64 {
        match *self {
            Self::Bounded { .. } => 1.0,
            Self::Wrapped { eps, .. } => 1.0 - eps,
        }
    }

    /// The density constant in z: `(1 - mass inside) / (2 pi)` or `eps / (2 pi)`.
    pub fn floor(&self, psi: f64) -> f64 {
        match *self {
            Self::Bounded { sigma } => {
                let k = 1.0 / (sigma * std::f64::consts::SQRT_2);
                (0.5 * erfc((PI - psi) * k) + 0.5 * erfc((PI + psi) * k)) / TAU
            }
            Self::Wrapped { eps, .. } => eps / TAU,
        }
    }

    /// `p(z | psi)` straight from the definition (every image that matters, for the
    /// wrapped model); 0 outside [-pi, pi].
    pub fn density(&self, z: f64, psi: f64) -> f64 {
        if !(-PI..=PI).contains(&z) {
            return 0.0;
        }
        let s = self.sigma();
        let peak = match *self {
            Self::Bounded { .. } => normal_pdf(z - psi, s),
            Self::Wrapped { .. } => {
                let m_max = (REACH_SIGMAS * s / TAU).ceil() as i64 + 1;
                (-m_max..=m_max)
                    .map(|m| normal_pdf(z - psi + TAU * m as f64, s))
                    .sum()
            }
        };
        self.peak_weight() * peak + self.floor(psi)
    }

    /// `c(psi) = -int_Z p(z|psi) ln p(z|psi) dz` (nats) by its own quadrature: for the
    /// bounded model composite Simpson on 2400 intervals over the peak's
    /// `+-12 sigma` window clipped to Z, plus the exact constant-floor part elsewhere;
    /// for the wrapped model (independent of psi) the periodic trapezoid rule on
    /// 16384 nodes.
    pub fn conditional_entropy(&self, psi: f64) -> f64 {
        let s = self.sigma();
        match *self {
            Self::Bounded { .. } => {
                let f = self.floor(psi);
                let a = (psi - REACH_SIGMAS * s).max(-PI);
                let b = (psi + REACH_SIGMAS * s).min(PI);
                let n = ENTROPY_INTERVALS;
                let h = (b - a) / n as f64;
                let mut sum = 0.0;
                for i in 0..=n {
                    let z = a + i as f64 * h;
                    let wt = if i == 0 || i == n {
                        1.0
                    } else if i % 2 == 1 {
                        4.0
                    } else {
                        2.0
                    };
                    sum += wt * neg_p_ln_p(normal_pdf(z - psi, s) + f);
                }
                sum * h / 3.0 + (TAU - (b - a)) * neg_p_ln_p(f)
            }
            Self::Wrapped { .. } => {
                let n = ENTROPY_NODES_PERIODIC;
                let h = TAU / n as f64;
                (0..n)
                    .map(|i| neg_p_ln_p(self.density(-PI + i as f64 * h, 0.0)))
                    .sum::<f64>()
                    * h
            }
        }
    }
}

/// A weighted particle cloud, weights normalized in f64, zero-weight particles dropped.
#[derive(Debug, Clone, PartialEq)]
pub struct RefCloud {
    positions: Vec<[f64; 2]>,
    weights: Vec<f64>,
}

impl RefCloud {
    /// A cloud from positions and linear weights (>= 0, finite, not all zero).
    ///
    /// # Panics
    /// On a length mismatch or weights that cannot be normalized.
    pub fn new(positions: &[[f64; 2]], weights: &[f64]) -> Self {
        assert_eq!(positions.len(), weights.len(), "positions vs weights");
        assert!(weights.iter().all(|w| w.is_finite() && *w >= 0.0));
        let total: f64 = weights.iter().sum();
        assert!(total > 0.0, "all weights zero");
        let (positions, weights) = positions
            .iter()
            .zip(weights)
            .filter(|(_, &w)| w > 0.0)
            .map(|(p, &w)| (*p, w / total))
            .unzip();
        Self { positions, weights }
    }

    /// The particles of a core filter: positions (axes 0 and 1) widened to f64,
    /// weights widened to f64, renormalized in f64.
    pub fn from_filter<const N: usize, const D: usize>(f: &ParticleFilter<N, D>) -> Self {
        let positions: Vec<[f64; 2]> = f
            .states()
            .iter()
            .map(|s| [f64::from(s[0]), f64::from(s[1])])
            .collect();
        let weights: Vec<f64> = f.weights().iter().map(|&w| f64::from(w)).collect();
        Self::new(&positions, &weights)
    }

    /// Positions of the particles of non-zero weight.
    pub fn positions(&self) -> &[[f64; 2]] {
        &self.positions
    }

    /// Normalized weights (all > 0).
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// Bearings of every particle from a vehicle at `at`.
    pub fn bearings(&self, at: [f64; 2]) -> Vec<f64> {
        self.positions.iter().map(|&p| bearing(at, p)).collect()
    }

    /// `-sum_k w_k ln w_k`.
    pub fn weight_entropy(&self) -> f64 {
        self.weights.iter().map(|&w| neg_p_ln_p(w)).sum()
    }
}

/// An MI value and the two entropies it is the difference of (nats), not clamped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefMi {
    /// `h_z - h_z_given_theta`.
    pub mi: f64,
    /// `H(z)` (joint over the vehicles).
    pub h_z: f64,
    /// `H(z | theta)`.
    pub h_z_given_theta: f64,
    /// `int |p ln p| dz`: scales the worst-case rounding of a summed `H(z)`
    /// ([`summation_bound`]).
    pub abs_integrand: f64,
}

/// The 1-D rule: nodes `z0 + j h` for `j < weights.len()`, with their weights.
struct Grid {
    z0: f64,
    h: f64,
    bins: usize,
    periodic: bool,
    weights: Vec<f64>,
}

impl Grid {
    fn new(noise: &RefNoise, bins: usize) -> Self {
        let h = TAU / bins as f64;
        let periodic = noise.periodic();
        let weights = if periodic {
            vec![h; bins]
        } else {
            assert!(bins >= 8, "the end-corrected rule needs at least 8 bins");
            const END: [f64; 4] = [17.0 / 48.0, 59.0 / 48.0, 43.0 / 48.0, 49.0 / 48.0];
            (0..=bins)
                .map(|j| h * END.get(j.min(bins - j)).copied().unwrap_or(1.0))
                .collect()
        };
        Self {
            z0: -PI,
            h,
            bins,
            periodic,
            weights,
        }
    }

    fn nodes(&self) -> usize {
        self.weights.len()
    }

    /// Appends to `out` the (node, value) pairs of `amp N(z - psi, s^2)` (all images,
    /// merged, when periodic) at the nodes within the reach; `dense` is a zeroed
    /// work row of `nodes()` entries, left zeroed.
    fn peak(&self, psi: f64, s: f64, amp: f64, dense: &mut [f64], out: &mut Vec<(usize, f64)>) {
        out.clear();
        let reach = REACH_SIGMAS * s;
        let x = (psi - self.z0) / self.h;
        let mut lo = ((psi - reach - self.z0) / self.h).ceil() as i64;
        let mut hi = ((psi + reach - self.z0) / self.h).floor() as i64;
        if !self.periodic {
            lo = lo.max(0);
            hi = hi.min(self.bins as i64);
        }
        if lo > hi {
            return;
        }
        let centre = (x.round() as i64).clamp(lo, hi);
        let n = self.bins as i64;
        let index = |j: i64| -> usize {
            if self.periodic {
                j.rem_euclid(n) as usize
            } else {
                j as usize
            }
        };
        let inv2v = 0.5 / (s * s);
        let u0 = self.z0 + centre as f64 * self.h - psi;
        let g0 = amp * (-u0 * u0 * inv2v).exp() / (s * TAU.sqrt());
        let step = (-self.h * self.h / (s * s)).exp();
        // Upwards: g(u + h) = g(u) r, r = exp(-(2 u h + h^2) inv2v), r *= step per node.
        let (mut g, mut r) = (g0, (-(2.0 * u0 * self.h + self.h * self.h) * inv2v).exp());
        dense[index(centre)] += g0;
        for j in centre + 1..=hi {
            g *= r;
            r *= step;
            dense[index(j)] += g;
        }
        // Downwards: g(u - h) = g(u) r', r' = exp(-(h^2 - 2 u h) inv2v).
        let (mut g, mut r) = (g0, (-(self.h * self.h - 2.0 * u0 * self.h) * inv2v).exp());
        for j in (lo..centre).rev() {
            g *= r;
            r *= step;
            dense[index(j)] += g;
        }
        if self.periodic && hi - lo + 1 >= n {
            out.extend((0..self.bins).map(|i| (i, dense[i])));
        } else {
            out.extend((lo..=hi).map(|j| (index(j), dense[index(j)])));
        }
        for &(i, _) in out.iter() {
            dense[i] = 0.0;
        }
    }
}

/// Adds `scale * prod_a lists[a][i_a]` to `table` at `base + sum_a i_a strides[a]`.
fn outer_add(
    table: &mut [f64],
    strides: &[usize],
    lists: &[&[(usize, f64)]],
    base: usize,
    scale: f64,
) {
    match lists {
        [] => table[base] += scale,
        [last] => {
            let st = strides[0];
            for &(i, v) in last.iter() {
                table[base + i * st] += scale * v;
            }
        }
        [first, rest @ ..] => {
            for &(i, v) in first.iter() {
                outer_add(table, &strides[1..], rest, base + i * strides[0], scale * v);
            }
        }
    }
}

/// Joint MI `I(z_1..z_n; theta)` of `n = bearings.len()` (1 to 3) vehicles from
/// plain f64 inputs: `weights[k]` (normalized, > 0) and `bearings[v][k]` the bearing
/// of particle k from vehicle v, on `bins` cells per axis (at least 8).
///
/// # Panics
/// For `n` outside 1..=3, mismatched lengths, or fewer than 8 bins.
pub fn joint_from_bearings(
    noise: &RefNoise,
    weights: &[f64],
    bearings: &[&[f64]],
    bins: usize,
) -> RefMi {
    let n = bearings.len();
    assert!((1..=3).contains(&n), "1 to 3 vehicles");
    assert!(bearings.iter().all(|b| b.len() == weights.len()));
    let grid = Grid::new(noise, bins);
    let nodes = grid.nodes();
    let s = noise.sigma();

    // H(z | theta): c(psi) per particle; far from both ends of Z (bounded) or always
    // (wrapped) it does not depend on psi, so that value is computed once.
    let interior = noise.conditional_entropy(0.0);
    let c_of = |psi: f64| {
        if noise.periodic() || (PI - psi.abs()) > REACH_SIGMAS * s + 1e-9 && PI > REACH_SIGMAS * s {
            interior
        } else {
            noise.conditional_entropy(psi)
        }
    };
    let h_cond: f64 = (0..weights.len())
        .map(|k| weights[k] * bearings.iter().map(|b| c_of(b[k])).sum::<f64>())
        .sum();

    // Tables over each subset of axes (bit v of the mask = axis v carries its peak).
    let subsets = 1usize << n;
    let mut tables: Vec<Vec<f64>> = (0..subsets)
        .map(|mask: usize| vec![0.0; nodes.pow(mask.count_ones())])
        .collect();
    let strides_of = |mask: usize| -> Vec<usize> {
        // Row-major over the axes in the subset, lowest axis slowest.
        let axes: Vec<usize> = (0..n).filter(|v| mask >> v & 1 == 1).collect();
        (0..axes.len())
            .map(|i| nodes.pow((axes.len() - 1 - i) as u32))
            .collect()
    };
    let strides: Vec<Vec<usize>> = (0..subsets).map(strides_of).collect();
    let mut dense = vec![0.0; nodes];
    let mut peaks: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
    let mut floors = vec![0.0; n];
    for k in 0..weights.len() {
        for v in 0..n {
            let psi = bearings[v][k];
            grid.peak(psi, s, noise.peak_weight(), &mut dense, &mut peaks[v]);
            floors[v] = noise.floor(psi);
        }
        for mask in 0..subsets {
            let coef: f64 = weights[k]
                * (0..n)
                    .filter(|v| mask >> v & 1 == 0)
                    .map(|v| floors[v])
                    .product::<f64>();
            if coef == 0.0 {
                continue;
            }
            let lists: Vec<&[(usize, f64)]> = (0..n)
                .filter(|v| mask >> v & 1 == 1)
                .map(|v| peaks[v].as_slice())
                .collect();
            outer_add(&mut tables[mask], &strides[mask], &lists, 0, coef);
        }
    }

    // H(z): product rule over all grid points.
    let total = nodes.pow(n as u32);
    let (mut h, mut abs) = (0.0, 0.0);
    let mut idx = vec![0usize; n];
    for flat in 0..total {
        let mut rem = flat;
        for v in (0..n).rev() {
            idx[v] = rem % nodes;
            rem /= nodes;
        }
        let mut p = 0.0;
        for mask in 0..subsets {
            let mut at = 0;
            let mut a = 0;
            for v in 0..n {
                if mask >> v & 1 == 1 {
                    at += idx[v] * strides[mask][a];
                    a += 1;
                }
            }
            p += tables[mask][at];
        }
        let wt: f64 = idx.iter().map(|&i| grid.weights[i]).product();
        let t = wt * neg_p_ln_p(p);
        h += t;
        abs += t.abs();
    }
    RefMi {
        mi: h - h_cond,
        h_z: h,
        h_z_given_theta: h_cond,
        abs_integrand: abs,
    }
}

/// Joint MI of vehicles at `team` (1 to 3) about `cloud`, on `bins` cells per axis.
pub fn joint(noise: &RefNoise, cloud: &RefCloud, team: &[[f64; 2]], bins: usize) -> RefMi {
    let bearings: Vec<Vec<f64>> = team.iter().map(|&x| cloud.bearings(x)).collect();
    let refs: Vec<&[f64]> = bearings.iter().map(Vec::as_slice).collect();
    joint_from_bearings(noise, cloud.weights(), &refs, bins)
}

/// Single-vehicle MI `I(z; theta)` on [`SINGLE_BINS`] bins.
pub fn single(noise: &RefNoise, cloud: &RefCloud, at: [f64; 2]) -> RefMi {
    joint(noise, cloud, &[at], SINGLE_BINS)
}

/// Pairwise MI `I(z_a, z_b; theta)` on [`PAIR_BINS`]^2 bins.
pub fn pair(noise: &RefNoise, cloud: &RefCloud, a: [f64; 2], b: [f64; 2]) -> RefMi {
    joint(noise, cloud, &[a, b], PAIR_BINS)
}

// ---------------------------------------------------------------------------------
// Error budget of the core's f32 Q-bin quadrature against this reference.
//
// With `x = h / sigma = 2 pi / (sigma Q) <= 1` (h the core's bin width):
// - fast path (cloud-in-cell deposit with curvature correction): third-order
//   residual `x^3 / 50` nats, the bound derived in core's `info/quadrature.rs`;
// - direct path (exact kernel at every bin centre): for a peak inside Z the midpoint
//   rule is spectrally accurate, so only an envelope `3e-3 x^4` is allowed (measured
//   1.2e-4 at x = 0.98 and below the f32 floor for x <= 0.5; `x^4` is the order of the
//   next Euler-Maclaurin end term, measured 7.5e-4 for the bounded model at x = 0.98);
// - bounded model only: the midpoint rule's end term. The integrand `F = -p ln p`
//   does not vanish at the ends of Z, so the Q-bin rule misses
//   `-(h^2 / 24) (F'(pi) - F'(-pi))` ([`midpoint_end_error`]), up to
//   [`worst_end_error`] for a point mass about sigma inside an end (1.15e-3 nats at
//   sigma = 0.1, Q = 256; roughly `0.01 x^2 (1 + ln(0.24 / sigma))`);
// - f32 rounding: [`F32_FLOOR`] for a single vehicle (N <= 4096 terms per bin sum),
//   plus, for sums of many grid cells, the worst-case bound of recursive summation
//   ([`summation_bound`]).
// ---------------------------------------------------------------------------------

/// Unit roundoff of f32, `2^-24`.
pub const F32_UNIT_ROUNDOFF: f64 = 1.0 / 16_777_216.0;

/// Allowance for the f32 rounding of one core MI evaluation at N <= 4096 particles
/// (sums of up to N weights, whose relative rounding drifts `H(z)` and `H(z|theta)`
/// alike): 1e-4 nats; 4e-5 measured at N = 4096 with equal weights.
pub const F32_FLOOR: f64 = 1e-4;

/// `h / sigma` of a Q-bin grid over [-pi, pi).
pub fn bins_per_sigma(sigma: f64, bins: usize) -> f64 {
    TAU / (sigma * bins as f64)
}

/// The fast path's residual `(h / sigma)^3 / 50` (core `info/quadrature.rs`).
pub fn fast_residual(sigma: f64, bins: usize) -> f64 {
    bins_per_sigma(sigma, bins).powi(3) / 50.0
}

/// The direct path's envelope `3e-3 (h / sigma)^4` (see the error-budget notes).
pub fn direct_residual(sigma: f64, bins: usize) -> f64 {
    3e-3 * bins_per_sigma(sigma, bins).powi(4)
}

/// Leading end term of a Q-bin midpoint rule for `H(z)` of one vehicle:
/// `-(h^2 / 24) (F'(pi) - F'(-pi))` with `F = -p ln p`, `p = sum_k w_k p(z|psi_k)`
/// (weights normalized). Zero for the wrapped model, whose integrand is periodic.
pub fn midpoint_end_error(noise: &RefNoise, weights: &[f64], bearings: &[f64], bins: usize) -> f64 {
    let RefNoise::Bounded { sigma } = *noise else {
        return 0.0;
    };
    let slope = |z: f64| {
        let (mut p, mut dp) = (0.0, 0.0);
        for (&w, &psi) in weights.iter().zip(bearings) {
            let g = normal_pdf(z - psi, sigma);
            p += w * (g + noise.floor(psi));
            dp -= w * (z - psi) / (sigma * sigma) * g;
        }
        if p > 0.0 {
            -(p.ln() + 1.0) * dp
        } else {
            0.0
        }
    };
    let h = TAU / bins as f64;
    -(h * h / 24.0) * (slope(PI) - slope(-PI))
}

/// The largest [`midpoint_end_error`] of a one-point cloud over its bearing (the
/// worst case: concentrating the mass next to an end steepens `F` the most).
pub fn worst_end_error(noise: &RefNoise, bins: usize) -> f64 {
    if noise.periodic() {
        return 0.0;
    }
    let span = (10.0 * noise.sigma()).min(PI);
    (0..=2000)
        .map(|i| {
            let psi = PI - span * i as f64 / 2000.0;
            midpoint_end_error(noise, &[1.0], &[psi.min(PI - 1e-12)], bins).abs()
        })
        .fold(0.0, f64::max)
}

/// Worst-case rounding of an f32 recursive sum of `terms` grid cells whose exact
/// total magnitude is `abs_integrand` (times the cell size): `(terms - 1) u
/// abs_integrand` (Higham, *Accuracy and Stability of Numerical Algorithms*, 4.2).
pub fn summation_bound(terms: usize, abs_integrand: f64) -> f64 {
    terms.saturating_sub(1) as f64 * F32_UNIT_ROUNDOFF * abs_integrand
}

/// Which core path a tolerance is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Path {
    /// `MiMethod::Fast`.
    Fast,
    /// `MiMethod::Direct`.
    Direct,
}

/// The error budget is derived for `h / sigma <= 1` (`sigma Q >= 2 pi`): coarser
/// grids no longer resolve the peak and its expansions do not apply.
pub const MAX_BINS_PER_SIGMA: f64 = 1.0;

/// The smallest bin count the error budget covers for `sigma`.
pub fn min_bins(sigma: f64) -> usize {
    (TAU / (sigma * MAX_BINS_PER_SIGMA) - 1e-9).ceil() as usize
}

/// Panics when `bins` is outside the budget's validity (see [`MAX_BINS_PER_SIGMA`]).
fn check_budget_range(sigma: f64, bins: usize) {
    assert!(
        bins >= min_bins(sigma),
        "error budget applies for h / sigma <= {MAX_BINS_PER_SIGMA}: sigma {sigma}, Q {bins}"
    );
}

/// Tolerance of a core single-vehicle MI on `bins` bins against [`single`]:
/// path residual + worst bounded-model end term + [`F32_FLOOR`].
///
/// # Panics
/// If `bins < min_bins(sigma)`.
pub fn single_tolerance(path: Path, noise: &RefNoise, bins: usize) -> f64 {
    let s = noise.sigma();
    check_budget_range(s, bins);
    let residual = match path {
        Path::Fast => fast_residual(s, bins),
        Path::Direct => direct_residual(s, bins),
    };
    residual + end_fraction(s, bins) * worst_end_error(noise, bins) + F32_FLOOR
}

/// Fraction of the midpoint end term the core's end correction leaves (a one-sided
/// quadratic estimate of F' at the ends of a bounded domain, applied on grids with
/// `h <= 0.3 sigma`; measured up to 17% at h = 0.245 sigma). Coarser grids are not
/// corrected: the whole term remains.
pub const END_RESIDUAL: f64 = 0.25;

/// [`END_RESIDUAL`] where the core corrects the end term, 1 where it does not.
pub fn end_fraction(sigma: f64, bins: usize) -> f64 {
    // The core compares in f32: h <= 0.3 sigma.
    let h = (TAU as f32) / bins as f32;
    if h <= 0.3 * sigma as f32 {
        END_RESIDUAL
    } else {
        1.0
    }
}

/// Tolerance of a core pairwise MI on `bins^2` cells against [`pair`]: each axis
/// contributes its single-vehicle residual and end term; the Q^2-term f32 sum of the
/// core adds [`summation_bound`] with the reference's `abs_integrand`.
///
/// # Panics
/// If `bins < min_bins(sigma)`.
pub fn pair_tolerance(path: Path, noise: &RefNoise, bins: usize, abs_integrand: f64) -> f64 {
    let s = noise.sigma();
    check_budget_range(s, bins);
    let residual = match path {
        Path::Fast => fast_residual(s, bins),
        Path::Direct => direct_residual(s, bins),
    };
    2.0 * (residual + end_fraction(s, bins) * worst_end_error(noise, bins))
        + F32_FLOOR
        + summation_bound(bins * bins, abs_integrand)
}

/// The box test particles live in: the paper's 40 m field with a 20 m margin.
pub fn test_domain() -> Domain<2> {
    Domain::new([-20.0, -20.0], [60.0, 60.0]).expect("valid box")
}

/// A random particle set for the core (f32 states and linear weights) with a label
/// saying how it was drawn.
#[derive(Debug, Clone)]
pub struct TestCloud {
    /// Particle positions, inside [`test_domain`].
    pub states: Vec<State<2>>,
    /// Linear weights, >= 0, not all zero.
    pub weights: Vec<f32>,
    /// How the cloud was drawn, for failure messages.
    pub label: String,
}

impl TestCloud {
    /// The cloud as a core filter of capacity `N` (>= the particle count).
    ///
    /// # Panics
    /// If the core rejects the particles (it should not: they are valid).
    pub fn filter<const N: usize>(&self) -> Box<ParticleFilter<N>> {
        Box::new(
            ParticleFilter::from_particles(
                test_domain(),
                FilterConfig::default(),
                &self.states,
                &self.weights,
            )
            .expect("valid particles"),
        )
    }
}

/// A Gaussian draw around `c` of spread `s`, redrawn until inside [`test_domain`].
fn blob_point(rng: &mut Rng, c: [f32; 2], s: f32) -> State<2> {
    let dom = test_domain();
    for _ in 0..100 {
        let p = State::<2>::new(c[0] + s * rng.normal(), c[1] + s * rng.normal());
        if dom.contains(&p) {
            return p;
        }
    }
    State::<2>::new(c[0], c[1])
}

/// Spread log-uniform in [0.05, 10] m.
fn random_spread(rng: &mut Rng) -> f32 {
    0.05 * 200f32.powf(rng.uniform())
}

/// A random cloud of `n` particles: uniform over the 40 m field, one Gaussian blob of
/// random centre (in the field) and spread (log-uniform over 0.05..10 m), a mixture
/// of 2 to 4 such blobs, or every particle on one point; weights equal, uniform in
/// [0, 1), or log-normal (`e^{3 N(0,1)}`, a wide dynamic range), the last two with
/// about 10% exact zeros.
pub fn random_cloud(rng: &mut Rng, n: usize) -> TestCloud {
    let n = n.max(1);
    let centre = |rng: &mut Rng| [rng.uniform_in(0.0, 40.0), rng.uniform_in(0.0, 40.0)];
    let (states, shape): (Vec<State<2>>, String) = match rng.below(4) {
        0 => (
            (0..n)
                .map(|_| State::<2>::new(rng.uniform_in(0.0, 40.0), rng.uniform_in(0.0, 40.0)))
                .collect(),
            "uniform".into(),
        ),
        1 => {
            let (c, s) = (centre(rng), random_spread(rng));
            (
                (0..n).map(|_| blob_point(rng, c, s)).collect(),
                format!("blob at {c:?} spread {s:.3}"),
            )
        }
        2 => {
            let k = 2 + rng.below(3) as usize;
            let comps: Vec<([f32; 2], f32, f32)> = (0..k)
                .map(|_| (centre(rng), random_spread(rng), rng.uniform_open()))
                .collect();
            let total: f32 = comps.iter().map(|c| c.2).sum();
            let states = (0..n)
                .map(|_| {
                    let mut u = rng.uniform() * total;
                    let mut pick = comps[k - 1];
                    for c in &comps {
                        if u < c.2 {
                            pick = *c;
                            break;
                        }
                        u -= c.2;
                    }
                    blob_point(rng, pick.0, pick.1)
                })
                .collect();
            (states, format!("mixture of {k}"))
        }
        _ => {
            let c = centre(rng);
            (
                vec![State::<2>::new(c[0], c[1]); n],
                format!("point at {c:?}"),
            )
        }
    };
    let (mut weights, wlabel): (Vec<f32>, &str) = match rng.below(3) {
        0 => (vec![1.0; n], "equal"),
        1 => (
            (0..n)
                .map(|_| {
                    if rng.below(10) == 0 {
                        0.0
                    } else {
                        rng.uniform()
                    }
                })
                .collect(),
            "uniform",
        ),
        _ => (
            (0..n)
                .map(|_| {
                    if rng.below(10) == 0 {
                        0.0
                    } else {
                        (3.0 * rng.normal()).exp()
                    }
                })
                .collect(),
            "log-normal",
        ),
    };
    if weights.iter().all(|&w| w == 0.0) {
        weights[0] = 1.0;
    }
    TestCloud {
        states,
        weights,
        label: format!("n {n} {shape}, {wlabel} weights"),
    }
}

/// A vehicle position in and around the field: uniform over [-10, 50]^2.
pub fn random_vehicle(rng: &mut Rng) -> Vector2<f32> {
    Vector2::new(rng.uniform_in(-10.0, 50.0), rng.uniform_in(-10.0, 50.0))
}

/// The vehicle position that sees `target` at bearing `b` from `range` metres.
pub fn vehicle_seeing(target: [f32; 2], b: f32, range: f32) -> Vector2<f32> {
    Vector2::new(target[0] - range * b.cos(), target[1] - range * b.sin())
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: f64 = 0.1;

    fn models() -> [RefNoise; 4] {
        [
            RefNoise::Bounded { sigma: S },
            RefNoise::Wrapped { sigma: S, eps: 0.0 },
            RefNoise::Wrapped {
                sigma: S,
                eps: 0.05,
            },
            RefNoise::Wrapped { sigma: S, eps: 0.2 },
        ]
    }

    /// Composite Simpson's rule of `f` over [a, b] on `n` (even) intervals.
    fn simpson(f: impl Fn(f64) -> f64, a: f64, b: f64, n: usize) -> f64 {
        let h = (b - a) / n as f64;
        let inner: f64 = (1..n)
            .map(|i| f(a + i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 })
            .sum();
        (f(a) + f(b) + inner) * h / 3.0
    }

    #[test]
    fn erfc_matches_known_values() {
        // Python's math.erfc (the C library's, accurate to an ulp or two).
        let known = [
            (0.0, 1.0),
            (0.1, 0.887_537_083_981_715_2),
            (0.5, 0.479_500_122_186_953_5),
            (1.0, 0.157_299_207_050_285_13),
            (1.5, 0.033_894_853_524_689_274),
            (2.0, 0.004_677_734_981_047_265),
            (2.4999, 4.071_699_003_334_514e-4),
            (3.0, 2.209_049_699_858_544e-5),
            (5.0, 1.537_459_794_428_035_1e-12),
            (10.0, 2.088_487_583_762_545e-45),
            (-1.0, 1.842_700_792_949_715),
        ];
        for (x, want) in known {
            let got = erfc(x);
            assert!(
                ((got - want) / want).abs() < 1e-13,
                "erfc({x}) = {got:e}, want {want:e}"
            );
        }
        // Continuity across the switch between series and continued fraction.
        let (a, b) = (erfc(1.5 - 1e-12), erfc(1.5));
        assert!(((a - b) / b).abs() < 1e-10, "{a:e} {b:e}");
        assert_eq!(erfc(30.0), 0.0);
        assert_eq!(erfc(-30.0), 2.0);
        assert!(erfc(f64::NAN).is_nan());
    }

    #[test]
    fn gaussian_mass_inside_matches_quadrature() {
        for sigma in [0.05, 0.1, 0.4, 2.0] {
            for psi in [-PI, -3.1, -2.0, 0.0, 1.0, 3.0, PI - 1e-9] {
                let q = simpson(|z| normal_pdf(z - psi, sigma), -PI, PI, 200_000);
                let m = gaussian_mass_inside(psi, sigma);
                assert!((q - m).abs() < 1e-11, "sigma {sigma} psi {psi}: {q} vs {m}");
                let f = RefNoise::Bounded { sigma }.floor(psi);
                assert!((f * TAU - (1.0 - m)).abs() < 1e-15);
            }
        }
    }

    #[test]
    fn densities_integrate_to_one() {
        for noise in models().into_iter().chain([
            RefNoise::Bounded { sigma: 1.5 },
            RefNoise::Wrapped {
                sigma: 1.5,
                eps: 0.1,
            },
        ]) {
            for psi in [-PI, -3.0, -0.3, 1.0, 3.1, PI - 1e-6] {
                let total = simpson(|z| noise.density(z, psi), -PI, PI, 100_000);
                assert!((total - 1.0).abs() < 1e-11, "{noise:?} {psi}: {total}");
            }
        }
    }

    #[test]
    fn conditional_entropy_matches_closed_forms_and_brute_force() {
        let gauss = 0.5 * (TAU * std::f64::consts::E * S * S).ln();
        for noise in [
            RefNoise::Bounded { sigma: S },
            RefNoise::Wrapped { sigma: S, eps: 0.0 },
        ] {
            for psi in [0.0, 1.0, -2.0] {
                let c = noise.conditional_entropy(psi);
                assert!((c - gauss).abs() < 1e-11, "{noise:?} {psi}: {c} vs {gauss}");
            }
        }
        // Against a plain Simpson rule of the pointwise density on 400 000 intervals.
        for noise in models()
            .into_iter()
            .chain([RefNoise::Bounded { sigma: 0.7 }])
        {
            for psi in [-PI, -3.0, 0.5, 3.1, PI - 1e-3] {
                let brute = simpson(|z| neg_p_ln_p(noise.density(z, psi)), -PI, PI, 400_000);
                let c = noise.conditional_entropy(psi);
                assert!((c - brute).abs() < 1e-9, "{noise:?} {psi}: {c} vs {brute}");
            }
        }
        // Near an end of Z half the peak spreads over Z: more entropy.
        let b = RefNoise::Bounded { sigma: S };
        assert!(b.conditional_entropy(PI - 1e-6) > gauss + 0.5);
    }

    #[test]
    fn peak_rows_match_pointwise_density() {
        for noise in models().into_iter().chain([RefNoise::Wrapped {
            sigma: 2.0,
            eps: 0.1,
        }]) {
            let grid = Grid::new(&noise, 512);
            let mut dense = vec![0.0; grid.nodes()];
            let mut out = Vec::new();
            for psi in [-PI, -3.1, 0.0, 0.01234, 3.1, PI - 1e-7] {
                let (s, a) = (noise.sigma(), noise.peak_weight());
                grid.peak(psi, s, a, &mut dense, &mut out);
                assert!(dense.iter().all(|&v| v == 0.0));
                let mut row = vec![0.0; grid.nodes()];
                for &(i, v) in &out {
                    row[i] += v;
                }
                for (i, &v) in row.iter().enumerate() {
                    let z = grid.z0 + i as f64 * grid.h;
                    let want = noise.density(z, psi) - noise.floor(psi);
                    assert!(
                        (v - want).abs() < 1e-12 * (1.0 + want),
                        "{noise:?} psi {psi} node {i}: {v} vs {want}"
                    );
                }
            }
        }
    }

    /// `H(z)` of `n` vehicles by the plainest possible sum over the product grid:
    /// the pointwise density of every particle at every node, no sparsity.
    fn naive_h(noise: &RefNoise, w: &[f64], psi: &[Vec<f64>], bins: usize) -> f64 {
        let grid = Grid::new(noise, bins);
        let nodes = grid.nodes();
        let n = psi.len();
        let mut h = 0.0;
        for flat in 0..nodes.pow(n as u32) {
            let idx: Vec<usize> = (0..n)
                .map(|v| flat / nodes.pow((n - 1 - v) as u32) % nodes)
                .collect();
            let mut p = 0.0;
            for k in 0..w.len() {
                let mut term = w[k];
                for v in 0..n {
                    let z = grid.z0 + idx[v] as f64 * grid.h;
                    term *= noise.density(z, psi[v][k]);
                }
                p += term;
            }
            let wt: f64 = idx.iter().map(|&i| grid.weights[i]).product();
            h += wt * neg_p_ln_p(p);
        }
        h
    }

    #[test]
    fn sparse_assembly_matches_naive_sum() {
        let w = [0.1, 0.25, 0.3, 0.15, 0.2];
        let psi = [
            vec![-PI, 3.1, 0.2, 0.25, -1.0],
            vec![2.0, -3.05, 0.3, PI - 1e-4, 1.9],
            vec![0.0, 0.1, -2.9, 3.0, 1.2],
        ];
        for noise in models()
            .into_iter()
            .chain([RefNoise::Bounded { sigma: 0.5 }])
        {
            for (n, bins) in [(1, 512), (2, 96), (3, 24)] {
                let refs: Vec<&[f64]> = psi[..n].iter().map(Vec::as_slice).collect();
                let got = joint_from_bearings(&noise, &w, &refs, bins).h_z;
                let want = naive_h(&noise, &w, &psi[..n], bins);
                assert!(
                    (got - want).abs() < 1e-11,
                    "{noise:?} n {n}: {got} vs {want}"
                );
            }
        }
    }

    #[test]
    fn end_error_predicts_the_midpoint_rule() {
        // One particle: H(z) = c(psi) exactly, so the Q-bin midpoint rule's error is
        // its end error, which the leading Euler-Maclaurin term must predict.
        let noise = RefNoise::Bounded { sigma: S };
        for q in [128, 256, 512] {
            let h = TAU / q as f64;
            for d in [0.0, 0.03, 0.1, 0.2, 0.4] {
                for psi in [PI - d - 1e-12, -PI + d] {
                    let midpoint: f64 = (0..q)
                        .map(|i| neg_p_ln_p(noise.density(-PI + (i as f64 + 0.5) * h, psi)) * h)
                        .sum();
                    let err = midpoint - noise.conditional_entropy(psi);
                    let pred = midpoint_end_error(&noise, &[1.0], &[psi], q);
                    let next = direct_residual(S, q);
                    assert!(
                        (err - pred).abs() <= next,
                        "Q {q} psi {psi}: error {err:e}, predicted {pred:e}"
                    );
                }
            }
        }
        let worst = worst_end_error(&noise, 256);
        assert!((1.0e-3..1.3e-3).contains(&worst), "{worst}");
        assert_eq!(
            worst_end_error(&RefNoise::Wrapped { sigma: S, eps: 0.1 }, 256),
            0.0
        );
    }

    /// Bearings 0, pi/2 (and -2.0) seen from the origin.
    fn separated_cloud(n: usize) -> RefCloud {
        let p = [[10.0, 0.0], [0.0, 10.0], [-4.16, -9.09]];
        RefCloud::new(&p[..n], &vec![1.0; n])
    }

    #[test]
    fn analytic_values() {
        // One particle carries no information; k well-separated equal-weight particles
        // carry exactly ln k (their overlap is below e^-100).
        for noise in [
            RefNoise::Bounded { sigma: S },
            RefNoise::Wrapped { sigma: S, eps: 0.0 },
        ] {
            let o = [0.0, 0.0];
            let one = RefCloud::new(&[[3.0, 4.0]], &[1.0]);
            let m = single(&noise, &one, o);
            assert!(m.mi.abs() < 1e-10, "{noise:?} {m:?}");
            for k in [2, 3] {
                let c = separated_cloud(k);
                let m = single(&noise, &c, o);
                assert!(
                    (m.mi - (k as f64).ln()).abs() < 1e-10,
                    "{noise:?} {k} {m:?}"
                );
                let p = joint(&noise, &c, &[o, [1.0, -20.0]], 256);
                assert!((p.mi - (k as f64).ln()).abs() < 1e-9, "{noise:?} {k} {p:?}");
            }
            let team = [o, [1.0, -20.0], [5.0, 5.0]];
            let m = joint(&noise, &separated_cloud(3), &team, 96);
            assert!((m.mi - 3f64.ln()).abs() < 1e-7, "{noise:?} {m:?}");
        }
        // With clutter the information is less than ln 2; check H(z) against a plain
        // Simpson rule of the pointwise mixture.
        let noise = RefNoise::Wrapped { sigma: S, eps: 0.2 };
        let c = separated_cloud(2);
        let m = single(&noise, &c, [0.0, 0.0]);
        let hz = simpson(
            |z| neg_p_ln_p(0.5 * noise.density(z, 0.0) + 0.5 * noise.density(z, PI / 2.0)),
            -PI,
            PI,
            400_000,
        );
        assert!((m.h_z - hz).abs() < 1e-9, "{m:?} vs {hz}");
        assert!(m.mi < 2f64.ln() - 0.1);
    }

    #[test]
    fn grids_converge() {
        // A spread cloud with particles behind the vehicle (bearings near +-pi, where
        // the bounded model's ends matter) and zero weights.
        let mut pos = Vec::new();
        let mut w = Vec::new();
        for i in 0..60 {
            let t = i as f64 * 0.37;
            pos.push([-3.0 - (t * 1.3).sin().abs() * 2.0, 0.3 * (t * 0.7).cos()]);
            w.push(if i % 7 == 0 {
                0.0
            } else {
                1.0 + (t * 2.1).sin() * 0.5
            });
        }
        let c = RefCloud::new(&pos, &w);
        let (a, b) = ([0.0, 0.0], [-2.0, 3.0]);
        for noise in models() {
            let s1 = joint(&noise, &c, &[a], SINGLE_BINS);
            let s2 = joint(&noise, &c, &[a], 4 * SINGLE_BINS);
            assert!((s1.mi - s2.mi).abs() < 1e-9, "{noise:?} {s1:?} {s2:?}");
            let p1 = joint(&noise, &c, &[a, b], PAIR_BINS);
            let p2 = joint(&noise, &c, &[a, b], 2 * PAIR_BINS);
            // The bounded model's O(h^4) end error: 1.0e-7 measured at 1024 bins.
            assert!((p1.mi - p2.mi).abs() < 5e-7, "{noise:?} {p1:?} {p2:?}");
            // Chain rule: a second measurement cannot lose information.
            assert!(s1.mi <= p1.mi + 1e-9);
        }
    }
}
