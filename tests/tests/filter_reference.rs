//! The f32 particle filter agrees with the f64 reference in `cosearch_tests::filter_ref`.
//!
//! Both sides get the same inputs: the core's f32 values (weights, likelihoods,
//! states, uniforms) widened exactly to f64 (the reference takes the weights' logs
//! in f64), so every difference is f32 arithmetic.
//! Tolerances are worst-case rounding bounds for the operations the core performs
//! (`u = 2^-24` is the f32 unit roundoff), times a margin of 2 for second-order terms;
//! each is named below with its justification. They are data-dependent (they scale
//! with n and with the magnitudes involved), never fitted to the observed error.

use cosearch_core::filter::resample;
use cosearch_core::{
    Domain, FilterConfig, FilterScratch, ParticleFilter, Prior, Resampler, Rng, State,
};
use cosearch_tests::filter_ref::{self as r, F32_UNIT_ROUNDOFF as U};
use nalgebra::Vector2;
use std::collections::HashMap;

/// Capacity and active count: the paper's N = 1000.
const CAP: usize = 1024;
const NP: usize = 1000;

type Pf = ParticleFilter<CAP, 2>;

/// Margin over the first-order rounding bounds (covers products of small errors).
const MARGIN: f64 = 2.0;

/// Log-weight error bound factor: the prior log-weight `ln w` (libm `lnf`, within 1
/// ulp = 2 u of its magnitude), one rounding each for `ln w + ll`, the
/// log-sum-exp's final add and the final subtraction (each relative to its
/// magnitude), plus the log-sum-exp's sequential sum of n positive terms in f32
/// (relative error <= n u, plus 2 u per term for `exp` and the shift), which moves
/// every log-weight alike.
fn log_weight_tol(n: usize, staged_max_abs: f64, lse: f64, lw: f64) -> f64 {
    MARGIN * U * (2.0 * n as f64 + 4.0 + 5.0 * staged_max_abs + 2.0 * lse.abs() + lw.abs())
}

/// The filter's log-weights as the f64 reference takes them: `ln` of each weight
/// (`-inf` for a zero one).
fn log_weights_of(f: &Pf) -> Vec<f64> {
    f.weights().iter().map(|&w| f64::from(w).ln()).collect()
}

/// The smallest positive f32 weight's log: below it a weight is 0 (module docs of
/// the filter), at it a subnormal carries few bits.
fn ln_min_normal() -> f64 {
    f64::from(f32::MIN_POSITIVE).ln()
}

/// Weight-level relative bound: a log-weight error `e` is a relative weight error
/// `e^e - 1 ~ e`, plus one `exp` rounding (libm `expf` is within 1 ulp = 2 u).
fn weight_rel_tol(log_tol: f64) -> f64 {
    log_tol.exp_m1() + 2.0 * U
}

fn field() -> Domain<2> {
    Domain::new([0.0, 0.0], [40.0, 40.0]).unwrap()
}

fn uniform_prior(d: &Domain<2>) -> Prior<2> {
    Prior::Uniform {
        lo: State::<2>::from(d.lo()),
        hi: State::<2>::from(d.hi()),
    }
}

fn wrap(a: f32) -> f32 {
    let tau = std::f32::consts::TAU;
    a - tau * ((a + std::f32::consts::PI) / tau).floor()
}

/// The measurement sequence used throughout: Gaussian fixes, a bearing, a
/// zero-likelihood region, and an outlier with a large common offset.
fn likelihood(step: usize, s: &State<2>) -> f32 {
    match step % 5 {
        0 => {
            let d = s - State::<2>::new(27.0, 12.0);
            -0.5 * d.norm_squared() / 36.0
        }
        1 => {
            let psi = (s[1] - 5.0).atan2(s[0] - 5.0);
            let e = wrap(psi - 0.35);
            -0.5 * e * e / (0.3 * 0.3)
        }
        2 => {
            if s[0] > 35.0 {
                f32::NEG_INFINITY
            } else {
                -0.01 * s[1]
            }
        }
        3 => -300.0 - 0.02 * s[0],
        _ => {
            let d = s - State::<2>::new(24.0, 15.0);
            -0.5 * d.norm_squared() / 9.0
        }
    }
}

fn new_filter(seed: u64) -> (Box<Pf>, Box<FilterScratch<CAP>>, Rng) {
    let d = field();
    let mut rng = Rng::new(seed);
    let f =
        Box::new(Pf::new(d, FilterConfig::default(), NP, &uniform_prior(&d), &mut rng).unwrap());
    (f, Box::new(FilterScratch::new()), rng)
}

/// Runs one update on the filter and the reference from the filter's current state,
/// checking log-weights, weights, log-evidence and Neff against the reference.
/// Returns the largest log-weight tolerance used (for the multi-step check).
fn checked_update(f: &mut Pf, scratch: &mut FilterScratch<CAP>, step: usize) -> f64 {
    let prior = log_weights_of(f);
    let mut lls = Vec::with_capacity(f.len());
    let rep = f
        .update(
            |s| {
                let l = likelihood(step, s);
                lls.push(l);
                l
            },
            scratch,
        )
        .unwrap();
    let reference = r::bayes_update(&prior, &r::widen(&lls)).unwrap();
    let n = f.len();
    let staged_max = reference
        .staged
        .iter()
        .filter(|x| x.is_finite())
        .fold(0.0f64, |m, x| m.max(x.abs()));
    let lse = reference.log_evidence;
    let mut worst = 0.0f64;
    for (k, (&w32, &lw64)) in f.weights().iter().zip(&reference.log_weights).enumerate() {
        if lw64 == f64::NEG_INFINITY {
            assert_eq!(w32, 0.0, "step {step} particle {k}: zero weight");
            continue;
        }
        let tol = log_weight_tol(n, staged_max, lse, lw64);
        worst = worst.max(tol);
        let w64 = lw64.exp();
        // The weight is exp of the f32 log-weight, one more rounding (2 u); below
        // the normal range it keeps an absolute error of a subnormal step.
        let wtol = weight_rel_tol(tol) * w64 + f64::from(f32::MIN_POSITIVE);
        assert!(
            (f64::from(w32) - w64).abs() <= wtol,
            "step {step} particle {k}: weight {w32} vs {w64}"
        );
        if w32 >= f32::MIN_POSITIVE {
            let err = (f64::from(w32).ln() - lw64).abs();
            assert!(
                err <= tol + 2.0 * U,
                "step {step} particle {k}: log-weight {} vs {lw64}, err {err:e} > {tol:e}",
                f64::from(w32).ln()
            );
        }
    }
    // The log-evidence carries the log-sum-exp's error: every term but the final `lw`.
    let lse_tol = log_weight_tol(n, staged_max, lse, 0.0);
    assert!(
        (f64::from(rep.log_evidence) - lse).abs() <= lse_tol,
        "step {step}: log-evidence {} vs {lse}",
        rep.log_evidence
    );
    // Neff = 1/sum w^2: each w^2 has relative error <= 2 * weight tolerance + u, and the
    // sequential f32 sum of n positive terms adds <= n u.
    let w64 = r::weights_from_log(&reference.log_weights);
    let neff64 = r::neff(&w64).clamp(1.0, n as f64);
    let neff_rel_tol = MARGIN * (2.0 * weight_rel_tol(worst) + (n as f64 + 2.0) * U);
    assert!(
        (f64::from(f.neff()) - neff64).abs() <= neff_rel_tol * neff64,
        "step {step}: Neff {} vs {neff64}",
        f.neff()
    );
    assert_eq!(
        rep.neff.to_bits(),
        f.neff().to_bits(),
        "report carries neff()"
    );
    worst
}

#[test]
fn bayes_update_matches_reference_step_by_step() {
    for seed in [1, 2, 3] {
        let (mut f, mut scratch, _) = new_filter(seed);
        for step in 0..10 {
            checked_update(&mut f, &mut scratch, step);
        }
    }
}

#[test]
fn repeated_updates_do_not_amplify_rounding() {
    // The reference runs on its own in f64 from the same initial weights and the same
    // likelihood values (the states do not move); after K updates the error must stay
    // within the sum of the K one-step bounds: rounding errors add, never multiply.
    let (mut f, mut scratch, _) = new_filter(11);
    let mut ref_lw = log_weights_of(&f);
    let mut budget = 0.0;
    for step in 0..10 {
        let mut lls = Vec::new();
        f.update(
            |s| {
                let l = likelihood(step, s);
                lls.push(l);
                l
            },
            &mut scratch,
        )
        .unwrap();
        let up = r::bayes_update(&ref_lw, &r::widen(&lls)).unwrap();
        let staged_max = up
            .staged
            .iter()
            .filter(|x| x.is_finite())
            .fold(0.0f64, |m, x| m.max(x.abs()));
        let lw_max = up
            .log_weights
            .iter()
            .filter(|x| x.is_finite())
            .fold(0.0f64, |m, x| m.max(x.abs()));
        // Each step also stores the weight linear and takes its `ln` again: one
        // `exp` and one `ln` rounding more (2 u each, relative to 1 and |lw|).
        budget +=
            log_weight_tol(NP, staged_max, up.log_evidence, lw_max) + 2.0 * U * (2.0 + lw_max);
        ref_lw = up.log_weights;
    }
    for (k, (&w, &b)) in f.weights().iter().zip(&ref_lw).enumerate() {
        if b == f64::NEG_INFINITY {
            assert_eq!(w, 0.0);
        } else if w >= f32::MIN_POSITIVE {
            let a = f64::from(w).ln();
            let err = (a - b).abs();
            assert!(
                err <= budget,
                "particle {k}: {a} vs {b}, err {err:e} > {budget:e}"
            );
        } else {
            // Subnormal or flushed to 0: the reference is as small.
            assert!(b <= ln_min_normal() + budget, "particle {k}: {w} vs {b}");
        }
    }
}

/// Bound on `|sum_k w_k x_k|` rounding for a sequential f32 sum of n products:
/// `(n + 1) u sum |w x|`.
fn dot_tol(n: usize, abs_sum: f64) -> f64 {
    MARGIN * (n as f64 + 1.0) * U * abs_sum
}

fn check_summaries(f: &Pf, scratch: &mut FilterScratch<CAP>, label: &str) {
    let n = f.len();
    let xs = r::widen_states(f.states());
    let w = r::filter_weights(f);
    let total: f64 = w.iter().sum();

    // MMSE estimate: a sequential sum of n products per axis.
    let m64 = r::estimate(&xs, &w);
    let m32 = f.estimate();
    let mut m_tol = [0.0; 2];
    for a in 0..2 {
        let abs_sum: f64 = xs.iter().zip(&w).map(|(x, w)| (x[a] * w).abs()).sum();
        m_tol[a] = dot_tol(n, abs_sum);
        let err = (f64::from(m32[a]) - m64[a]).abs();
        assert!(
            err <= m_tol[a],
            "{label}: estimate[{a}] {} vs {}, err {err:e}",
            m32[a],
            m64[a]
        );
    }
    assert_eq!(f.position_estimate(), Vector2::new(m32[0], m32[1]));

    // Covariance: the core centres on its own estimate (off by dm <= m_tol, which
    // moves each entry by <= 2 dm sum w |d| + dm^2), then sums n products of three
    // rounded factors ((n + 4) u relative to sum w |d_i d_j|).
    let c64 = r::covariance(&xs, &w);
    let c32 = f.covariance();
    for i in 0..2 {
        for j in 0..2 {
            let abs_sum: f64 = xs
                .iter()
                .zip(&w)
                .map(|(x, w)| w * ((x[i] - m64[i]) * (x[j] - m64[j])).abs())
                .sum();
            let spread = |a: usize| {
                xs.iter()
                    .zip(&w)
                    .map(|(x, w)| w * (x[a] - m64[a]).abs())
                    .sum::<f64>()
            };
            let tol = MARGIN
                * ((n as f64 + 4.0) * U * abs_sum
                    + m_tol[i] * spread(j)
                    + m_tol[j] * spread(i)
                    + m_tol[i] * m_tol[j]
                    + (total - 1.0).abs() * abs_sum);
            let err = (f64::from(c32[(i, j)]) - c64[i][j]).abs();
            assert!(
                err <= tol,
                "{label}: cov[{i}{j}] {} vs {}, err {err:e} > {tol:e}",
                c32[(i, j)],
                c64[i][j]
            );
        }
    }
    assert_eq!(c32[(0, 1)], c32[(1, 0)], "{label}: covariance is symmetric");

    // P(theta in D), closed square. The core tests |fl(x - c)| <= h; rounding is
    // monotone and h is exact, so only a particle with h < |x - c| <= h (1 + 2u) can be
    // counted by the core and not by the reference: its mass is allowed, plus the
    // sequential sum's (n + 1) u.
    let centres = [
        (Vector2::new(m32[0], m32[1]), 2.0f32),
        (Vector2::new(20.0, 20.0), 10.0),
        (Vector2::new(27.0, 12.0), 4.0),
        (Vector2::new(0.0, 40.0), 30.0),
        (Vector2::new(13.3, 7.7), 0.5),
    ];
    for (c, side) in centres {
        let cc = [f64::from(c[0]), f64::from(c[1])];
        let h = 0.5 * f64::from(side);
        let edge_mass: f64 = xs
            .iter()
            .zip(&w)
            .filter(|(x, _)| {
                let d = (x[0] - cc[0]).abs().max((x[1] - cc[1]).abs());
                d > h && d <= h * (1.0 + 2.0 * U)
            })
            .map(|(_, w)| w)
            .sum();
        let p64 = r::prob_in_square(&xs, &w, cc, f64::from(side)).min(1.0);
        let p32 = f.prob_in_square(c, side).unwrap();
        let tol = dot_tol(n, total) + edge_mass;
        assert!(
            (f64::from(p32) - p64).abs() <= tol,
            "{label}: P(D) at {cc:?} side {side}: {p32} vs {p64}"
        );
    }
    let p_est = f.prob_near_estimate(2.0).unwrap();
    assert_eq!(p_est, f.prob_in_square(f.position_estimate(), 2.0).unwrap());

    // Entropy: histogram cells.
    for cell in [0.5f32, 1.0, 2.0, 4.0] {
        check_entropy(f, scratch, &xs, &w, cell, label);
    }
    // Gordon sigma: range (one subtraction), powf (1 ulp), two products: <= 5 roundings.
    let s64 = r::roughening_sigma(&xs, f64::from(f.config().roughening));
    let s32 = f.roughening_sigma();
    for a in 0..2 {
        let tol = MARGIN * 5.0 * U * s64[a];
        assert!(
            (f64::from(s32[a]) - s64[a]).abs() <= tol,
            "{label}: sigma[{a}] {} vs {}",
            s32[a],
            s64[a]
        );
    }
}

/// Entropy tolerance: the first-order rounding terms of `H = -sum_j P_j ln P_j + 2 ln c`.
/// - Each cell mass `P_j` is a sequential f32 sum of its `m_j` weights (relative
///   error `m_j u`), which moves `-P ln P` by `|ln P + 1| dP`.
/// - `ln` (1 ulp) and the product add `3 u |P ln P|`.
/// - The sum over M cells adds `(M + 1) u sum |P ln P|`.
/// - The final `+ 2 ln c` adds `u (|H| + 6 |ln c|)`.
///
/// The reference's `-sum P ln(P / c^2)` differs from the core's form by
/// `2 ln c (sum P - 1)` when the f32 weights do not sum to 1.
fn check_entropy(
    f: &Pf,
    scratch: &mut FilterScratch<CAP>,
    xs: &[[f64; 2]],
    w: &[f64],
    cell: f32,
    label: &str,
) {
    let d = f.domain();
    let lo = d.lo().map(f64::from);
    let hi = d.hi().map(f64::from);
    let c = f64::from(cell);
    // The core computes a particle's cell as floor(fl(fl(x - lo) / c)): the quotient
    // is within 2 u (t + 1) of the exact t = (x - lo) / c, so a particle whose t is
    // that close to an integer may land in the neighbouring cell. Every combination of
    // such particles' two possible cells is tried; the core must match one of them.
    let last = |a: usize| ((hi[a] - lo[a]) / c).floor() as i64;
    let mut assign: Vec<(i64, i64)> = xs
        .iter()
        .map(|x| {
            (
                r::cell_index(x[0], lo[0], hi[0], c),
                r::cell_index(x[1], lo[1], hi[1], c),
            )
        })
        .collect();
    let mut flips: Vec<(usize, usize, i64)> = Vec::new();
    for (k, x) in xs.iter().enumerate() {
        for a in 0..2 {
            let t = (x[a] - lo[a]) / c;
            let slack = MARGIN * 2.0 * U * (t.abs() + 1.0);
            let near = t.round();
            if (t - near).abs() <= slack {
                // The other side of the edge at `near`.
                let here = if a == 0 { assign[k].0 } else { assign[k].1 };
                let other = if here >= near as i64 {
                    near as i64 - 1
                } else {
                    near as i64
                };
                let other = other.clamp(0, last(a));
                if other != here {
                    flips.push((k, a, other));
                }
            }
        }
    }
    assert!(
        flips.len() <= 10,
        "{label}: {} particles within rounding of a cell edge; reseed",
        flips.len()
    );
    let cells = r::histogram(xs, w, lo, hi, c);
    let h64 = r::histogram_entropy(xs, w, lo, hi, c);
    let h32 = f.entropy(cell, scratch).unwrap();
    let total: f64 = w.iter().sum();
    let mut tol = 0.0;
    let mut plogp = 0.0;
    for cl in cells.iter().filter(|cl| cl.mass > 0.0) {
        let lp = cl.mass.ln().abs();
        tol += cl.mass * (lp + 1.0) * cl.count as f64 * U + 3.0 * U * cl.mass * lp;
        plogp += cl.mass * lp;
    }
    tol += (cells.len() as f64 + 1.0) * U * plogp + U * (h64.abs() + 6.0 * c.ln().abs());
    tol += 2.0 * c.ln().abs() * (total - 1.0).abs();
    let tol = MARGIN * tol;
    let mut best = (f64::from(h32) - h64).abs();
    for mask in 1u32..(1 << flips.len()) {
        let base = assign.clone();
        for (i, &(k, a, other)) in flips.iter().enumerate() {
            if mask & (1 << i) != 0 {
                if a == 0 {
                    assign[k].0 = other;
                } else {
                    assign[k].1 = other;
                }
            }
        }
        let h = r::entropy_of_assignment(&assign, w, c);
        best = best.min((f64::from(h32) - h).abs());
        assign = base;
    }
    assert!(
        best <= tol,
        "{label}: entropy(c = {cell}) {h32} vs {h64}, err {best:e} > tol {tol:e} ({} edge cases)",
        flips.len()
    );
}

#[test]
fn summaries_match_reference_through_a_measurement_sequence() {
    let (mut f, mut scratch, _) = new_filter(5);
    check_summaries(&f, &mut scratch, "prior");
    for step in 0..6 {
        checked_update(&mut f, &mut scratch, step);
        check_summaries(&f, &mut scratch, &format!("after update {step}"));
    }
}

#[test]
fn summaries_match_reference_off_origin_domain_and_odd_cells() {
    // A domain away from the origin with a non-dyadic cell: the cell assignment goes
    // through rounded arithmetic in the core (the edge check in `check_entropy` holds).
    let d = Domain::new([-12.0, 100.0], [18.0, 125.0]).unwrap();
    let mut rng = Rng::new(21);
    let mut f =
        Box::new(Pf::new(d, FilterConfig::default(), NP, &uniform_prior(&d), &mut rng).unwrap());
    let mut scratch = Box::new(FilterScratch::<CAP>::new());
    f.update(
        |s| {
            let e = s - State::<2>::new(3.0, 110.0);
            -0.5 * e.norm_squared() / 16.0
        },
        &mut scratch,
    )
    .unwrap();
    let xs = r::widen_states(f.states());
    let w = r::filter_weights(&f);
    for cell in [1.5f32, 0.7, 3.0] {
        check_entropy(&f, &mut scratch, &xs, &w, cell, "off-origin");
    }
    check_summaries(&f, &mut scratch, "off-origin");
}

#[test]
fn prob_in_square_counts_the_closed_edge() {
    // Dyadic coordinates: the edge is hit exactly, and the square is closed.
    let d = field();
    let states = [
        State::<2>::new(9.0, 10.0),  // left edge
        State::<2>::new(11.0, 10.0), // right edge
        State::<2>::new(10.0, 11.0), // top edge
        State::<2>::new(11.0, 9.0),  // corner
        State::<2>::new(11.0, 11.5), // outside
        State::<2>::new(8.5, 10.0),  // outside
    ];
    let w = [1.0f32, 2.0, 3.0, 4.0, 5.0, 5.0];
    let f = Pf::from_particles(d, FilterConfig::default(), &states, &w).unwrap();
    let p = f.prob_in_square(Vector2::new(10.0, 10.0), 2.0).unwrap();
    let xs = r::widen_states(f.states());
    let p64 = r::prob_in_square(&xs, &r::filter_weights(&f), [10.0, 10.0], 2.0);
    assert!(
        (f64::from(p) - 0.5).abs() < 1e-6 && (p64 - 0.5).abs() < 1e-6,
        "{p} {p64}"
    );
}

/// Systematic counts: the core's cumulative sum `cum_k` and grid points differ from the
/// exact ones by rounding only. With `k + 1` additions each rounding by <= u (the sum
/// stays <= 1 + n u), the grid point `(j + u0) / n` computed with 3 roundings
/// (absolute error <= 3 u), and the reference's division by the weights' total (moves
/// C_k by <= |1 - total|), a grid point farther than `W_k` from `C_k` is on the same
/// side of it in both. So at every boundary k with no grid point within `W_k`, the
/// prefix counts (copies to particles 0..=k) agree exactly.
fn systematic_window(k: usize, total: f64) -> f64 {
    MARGIN * ((k as f64 + 1.0) * U + (1.0 - total).abs() + 3.0 * U)
}

fn check_systematic(w32: &[f32], u0: f32, label: &str) -> usize {
    let n = w32.len();
    let w64 = r::widen(w32);
    let total: f64 = w64.iter().sum();
    let mut c32 = vec![0u16; n];
    resample::systematic_counts(w32, u0, &mut c32);
    let c64 = r::systematic_counts(&w64, f64::from(u0));
    let cum = r::cumulative_weights(&w64);
    let u0 = f64::from(u0);
    let nf = n as f64;
    let ambiguous: Vec<bool> = cum
        .iter()
        .enumerate()
        .map(|(k, &c)| {
            let win = systematic_window(k, total);
            // Nearest grid point to c: j = round(n c - u0).
            let j = (nf * c - u0).round();
            ((j + u0) / nf - c).abs() <= win
        })
        .collect();
    assert_eq!(
        c32.iter().map(|&c| usize::from(c)).sum::<usize>(),
        n,
        "{label}: f32 total"
    );
    assert_eq!(c64.iter().sum::<usize>(), n, "{label}: f64 total");
    let (mut p32, mut p64) = (0i64, 0i64);
    for k in 0..n {
        p32 += i64::from(c32[k]);
        p64 += c64[k] as i64;
        if w32[k] == 0.0 {
            assert_eq!(c32[k], 0, "{label}: zero-weight particle {k} copied");
        }
        if !ambiguous[k] {
            assert_eq!(p32, p64, "{label}: prefix count through particle {k}");
        } else {
            // The window is far narrower than the grid spacing 1/n, so it holds at
            // most one grid point: the prefix counts differ by at most one.
            assert!(
                (p32 - p64).abs() <= 1,
                "{label}: prefix through {k}: {p32} vs {p64}"
            );
        }
        let diff = (i64::from(c32[k]) - c64[k] as i64).abs();
        let both = ambiguous[k] && k > 0 && ambiguous[k - 1];
        assert!(
            diff <= if both { 2 } else { 1 },
            "{label}: particle {k}: {} vs {}",
            c32[k],
            c64[k]
        );
    }
    ambiguous.iter().filter(|&&a| a).count()
}

#[test]
fn systematic_counts_match_reference() {
    let (mut f, mut scratch, _) = new_filter(31);
    let mut rng = Rng::new(99);
    let mut ambiguous = 0;
    let mut boundaries = 0;
    for step in 0..5 {
        checked_update(&mut f, &mut scratch, step);
        let w32: Vec<f32> = f.weights().to_vec();
        assert!(systematic_window(NP, w32.iter().map(|&w| f64::from(w)).sum()) < 0.5 / NP as f64);
        for _ in 0..20 {
            let u0 = rng.uniform();
            ambiguous += check_systematic(&w32, u0, &format!("step {step} u0 {u0}"));
            boundaries += NP;
        }
        for u0 in [0.0, 0.5, 1.0 - 2f32.powi(-24)] {
            check_systematic(&w32, u0, &format!("step {step} u0 {u0}"));
        }
    }
    // The window W_k ~ 2 (k + 4) u is at most ~1.2e-4 against a grid spacing of 1e-3,
    // so roughly 12% of boundaries are ambiguous: the rest (asserted: over 75%) have
    // their prefix counts held exactly.
    assert!(
        ambiguous * 4 < boundaries,
        "{ambiguous} of {boundaries} ambiguous"
    );
}

#[test]
fn systematic_counts_are_exact_on_dyadic_weights() {
    // Every cumulative sum and grid point is exact in f32: the counts must be equal,
    // including the half-open convention when a grid point lands on a boundary.
    let cases: [&[f32]; 4] = [
        &[0.25, 0.25, 0.5, 0.0],
        &[0.0, 0.5, 0.0, 0.25, 0.25, 0.0, 0.0, 0.0],
        &[0.125; 8],
        &[0.0, 0.0, 1.0, 0.0],
    ];
    for w in cases {
        for u0 in [0.0f32, 0.25, 0.5, 0.75, 0.999] {
            let mut c32 = vec![0u16; w.len()];
            resample::systematic_counts(w, u0, &mut c32);
            let c64 = r::systematic_counts(&r::widen(w), f64::from(u0));
            let c32: Vec<usize> = c32.into_iter().map(usize::from).collect();
            assert_eq!(c32, c64, "weights {w:?} u0 {u0}");
        }
    }
}

/// Multiset of output states, as copy counts of each distinct input state.
fn copies_by_state(before: &[State<2>], after: &[State<2>]) -> Vec<usize> {
    let key = |s: &State<2>| (s[0].to_bits(), s[1].to_bits());
    let mut first: HashMap<(u32, u32), usize> = HashMap::new();
    for (k, s) in before.iter().enumerate() {
        first.entry(key(s)).or_insert(k);
    }
    let mut counts = vec![0; before.len()];
    for s in after {
        let k = *first
            .get(&key(s))
            .expect("resampled state is one of the inputs");
        counts[k] += 1;
    }
    counts
}

/// Counts merged onto the first index of each distinct state (to compare with
/// [`copies_by_state`] when two inputs coincide).
fn merge_counts(before: &[State<2>], counts: &[usize]) -> Vec<usize> {
    let key = |s: &State<2>| (s[0].to_bits(), s[1].to_bits());
    let mut first: HashMap<(u32, u32), usize> = HashMap::new();
    let mut merged = vec![0; counts.len()];
    for (k, s) in before.iter().enumerate() {
        let i = *first.entry(key(s)).or_insert(k);
        merged[i] += counts[k];
    }
    merged
}

#[test]
fn filter_systematic_resample_applies_the_reference_counts() {
    // The filter draws u0 = rng.uniform() and copies states by the counts.
    let (mut f, mut scratch, _) = new_filter(41);
    for step in 0..3 {
        checked_update(&mut f, &mut scratch, step);
    }
    let before = f.states().to_vec();
    let w32: Vec<f32> = f.weights().to_vec();
    let mut rng = Rng::new(7);
    let u0 = rng.clone().uniform();
    check_systematic(&w32, u0, "filter-level");
    let mut c32 = vec![0u16; NP];
    resample::systematic_counts(&w32, u0, &mut c32);
    f.resample(Resampler::Systematic, &mut rng, &mut scratch);
    let got = copies_by_state(&before, f.states());
    let want = merge_counts(
        &before,
        &c32.iter().map(|&c| usize::from(c)).collect::<Vec<_>>(),
    );
    assert_eq!(got, want);
    let w = (-(NP as f32).ln()).exp();
    assert!(
        f.weights().iter().all(|&x| x == w),
        "equal weights after resampling"
    );
}

/// Residual counts against the reference with the same uniforms. The core's
/// `fl(n w_k)` is monotone in its exact value, so its floor count can only exceed the
/// reference's, and only when `n w_k` is within `u n w_k` below an integer (asserted
/// absent in the test data). The residual cumulative sums differ by at most
/// `sum_i (u n w_i + u cum_i)` (one rounding in the product, one per addition), the
/// draw point `u * total` by `u total + |total32 - total64|`; a draw farther than that
/// from every boundary picks the same particle. Each other draw moves one copy to a
/// neighbour, changing two counts by one.
fn check_residual(w32: &[f32], seed: u64, label: &str) {
    let n = w32.len();
    let w64 = r::widen(w32);
    let nf = n as f64;
    for (k, w) in w64.iter().enumerate() {
        let e = nf * w;
        let gap = e.ceil() - e;
        assert!(
            e == e.floor() || gap > 4.0 * U * e,
            "{label}: n w_{k} = {e} is within rounding of an integer; reseed"
        );
    }
    let rem = r::residual_remainders(&w64);
    let mut cum = Vec::with_capacity(n);
    let mut err = Vec::with_capacity(n);
    let (mut acc, mut e_acc) = (0.0, 0.0);
    for (k, &x) in rem.iter().enumerate() {
        acc += x;
        e_acc += U * nf * w64[k] + U * acc;
        cum.push(acc);
        err.push(MARGIN * e_acc);
    }
    let total = acc;
    let x_err = MARGIN * (U * total + e_acc);

    let mut rng32 = Rng::new(seed);
    let mut rng64 = rng32.clone();
    let mut values = w32.to_vec();
    let mut c32 = vec![0u16; n];
    resample::residual_counts(&mut values, &mut rng32, &mut c32);
    let mut ambiguous_draws = 0;
    let c64 = r::residual_counts(&w64, || {
        let u = f64::from(rng64.uniform());
        let x = u * total;
        let k = cum.partition_point(|&c| c <= x);
        let near = |i: usize| (cum[i] - x).abs() <= err[i] + x_err;
        if (k < n && near(k)) || (k > 0 && near(k - 1)) {
            ambiguous_draws += 1;
        }
        u
    });
    assert_eq!(
        c32.iter().map(|&c| usize::from(c)).sum::<usize>(),
        n,
        "{label}"
    );
    assert_eq!(c64.iter().sum::<usize>(), n, "{label}");
    let floors = r::residual_floor_counts(&w64);
    let mut moved = 0;
    for k in 0..n {
        assert!(
            usize::from(c32[k]) >= floors[k],
            "{label}: particle {k} below its floor"
        );
        if w32[k] == 0.0 {
            assert_eq!(c32[k], 0, "{label}: zero-weight particle {k} copied");
        }
        moved += (i64::from(c32[k]) - c64[k] as i64).unsigned_abs() as usize;
    }
    assert!(
        moved <= 2 * ambiguous_draws,
        "{label}: {moved} count differences, {ambiguous_draws} draws near a boundary"
    );
    // The rng was advanced by exactly the r residual draws in both.
    assert_eq!(
        rng32.next_u32(),
        rng64.next_u32(),
        "{label}: same number of draws"
    );
}

#[test]
fn residual_counts_match_reference_with_the_same_uniforms() {
    let (mut f, mut scratch, _) = new_filter(51);
    for step in 0..5 {
        checked_update(&mut f, &mut scratch, step);
        let w32: Vec<f32> = f.weights().to_vec();
        for seed in 0..10 {
            check_residual(&w32, seed, &format!("step {step} seed {seed}"));
        }
    }
}

#[test]
fn filter_residual_resample_applies_the_core_counts() {
    let (mut f, mut scratch, _) = new_filter(61);
    for step in 0..4 {
        checked_update(&mut f, &mut scratch, step);
    }
    let before = f.states().to_vec();
    let mut values: Vec<f32> = f.weights().to_vec();
    check_residual(&values, 8, "filter-level");
    let mut rng = Rng::new(8);
    let mut c32 = vec![0u16; NP];
    resample::residual_counts(&mut values, &mut rng.clone(), &mut c32);
    f.resample(Resampler::Residual, &mut rng, &mut scratch);
    let got = copies_by_state(&before, f.states());
    let want = merge_counts(
        &before,
        &c32.iter().map(|&c| usize::from(c)).collect::<Vec<_>>(),
    );
    assert_eq!(got, want);
}

#[test]
fn roughening_jitter_has_the_reference_sigma() {
    // A cloud far from the walls (no reflection can occur: |jitter| <= 5.78 sigma by
    // the Box-Muller radius bound), so the displacement is exactly sigma * N(0, 1).
    let d = field();
    let mut rng = Rng::new(71);
    let prior = Prior::Gaussian {
        mean: State::<2>::new(20.0, 18.0),
        std: State::<2>::new(2.0, 1.0),
    };
    let mut f = Box::new(Pf::new(d, FilterConfig::default(), NP, &prior, &mut rng).unwrap());
    let before = f.states().to_vec();
    let lw_before = r::FilterSnapshot::of(&f).weight_bits;
    let sigma64 = r::roughening_sigma(&r::widen_states(&before), f64::from(f.config().roughening));
    let sigma = f.roughening_sigma();
    f.roughen(&mut rng);
    assert_eq!(
        r::FilterSnapshot::of(&f).weight_bits,
        lw_before,
        "weights untouched"
    );
    let n = NP as f64;
    for a in 0..2 {
        assert!((f64::from(sigma[a]) - sigma64[a]).abs() <= MARGIN * 5.0 * U * sigma64[a]);
        let ds: Vec<f64> = before
            .iter()
            .zip(f.states())
            .map(|(b, s)| f64::from(s[a]) - f64::from(b[a]))
            .collect();
        let mean = ds.iter().sum::<f64>() / n;
        let var = ds.iter().map(|d| d * d).sum::<f64>() / n;
        let s2 = sigma64[a] * sigma64[a];
        // Standard errors of the sample mean and second moment of N(0, s^2) draws:
        // s / sqrt(n) and s^2 sqrt(2 / n); 5 of each.
        assert!(
            mean.abs() <= 5.0 * sigma64[a] / n.sqrt(),
            "axis {a}: jitter mean {mean}"
        );
        assert!(
            (var - s2).abs() <= 5.0 * s2 * (2.0 / n).sqrt(),
            "axis {a}: jitter var {var} vs {s2}"
        );
        let max = ds.iter().fold(0.0f64, |m, d| m.max(d.abs()));
        assert!(
            max <= 5.78 * sigma64[a] * (1.0 + 1e-5) + 4.0 * 40.0 * U,
            "axis {a}: {max}"
        );
    }
}
