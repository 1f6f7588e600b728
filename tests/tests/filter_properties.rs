//! Property tests of the particle filter (`cosearch_core::filter`): normalization,
//! Neff, resampling (floor copies, unbiased counts, weighted mean), roughening,
//! finiteness, and typed rejection of bad input with the state left bit-identical.
//!
//! `u = 2^-24` is the f32 unit roundoff. Monte Carlo bounds use Bernstein's
//! inequality (`filter_ref::bernstein_half_width`) at a per-comparison failure
//! probability of `MC_DELTA`; a whole run makes fewer than 2 * 10^4 such comparisons,
//! so a correct implementation fails a run with probability below 2 * 10^-5.

use cosearch_core::filter::resample;
use cosearch_core::{
    Domain, FilterConfig, FilterError, FilterScratch, ParticleFilter, Prior, Resampler, Rng, State,
};
use cosearch_tests::filter_ref::{self as r, FilterSnapshot, F32_UNIT_ROUNDOFF as U};
use nalgebra::Vector2;
use proptest::prelude::*;
use proptest::test_runner::Config as ProptestConfig;

/// Capacity of the filters under test: small, so each case is cheap.
const CAP: usize = 64;
type Pf = ParticleFilter<CAP, 2>;
type Scratch = FilterScratch<CAP>;

/// The core documents weights summing to 1 "to f32 rounding, about n 2^-24": at
/// n <= 64 that is 3.8e-6, plus `u |lse|` <= 3.4e-6 for the log-sum-exp's rounding
/// at the |log-likelihood| <= `LL_RANGE` used here; 1e-5 covers both.
const SUM_TOL: f64 = 1e-5;
/// Range of the moderate log-likelihoods (see `SUM_TOL` and finding F1 in
/// `huge_common_offset_keeps_weights_normalized`).
const LL_RANGE: f32 = 50.0;
/// Per-comparison failure probability of the Monte Carlo bounds.
const MC_DELTA: f64 = 1e-9;
/// Seeds per Monte Carlo property case.
const MC_SEEDS: usize = 2000;

fn cases(n: u32) -> ProptestConfig {
    ProptestConfig {
        cases: n,
        // Keep regressions in the failure message, not in files of the source tree.
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

fn field() -> Domain<2> {
    Domain::new([0.0, 0.0], [40.0, 40.0]).unwrap()
}

fn uniform(d: &Domain<2>) -> Prior<2> {
    Prior::Uniform {
        lo: State::<2>::from(d.lo()),
        hi: State::<2>::from(d.hi()),
    }
}

fn filter(n: usize, seed: u64) -> Pf {
    let d = field();
    Pf::new(
        d,
        FilterConfig::default(),
        n,
        &uniform(&d),
        &mut Rng::new(seed),
    )
    .unwrap()
}

/// A moderate log-likelihood, zero likelihood (-inf) one time in ten.
fn moderate_ll() -> impl Strategy<Value = f32> + Clone {
    prop_oneof![
        9 => -LL_RANGE..LL_RANGE,
        1 => Just(f32::NEG_INFINITY),
    ]
}

/// Any finite f32 or -inf: zero, subnormal, normal of every magnitude up to f32::MAX.
fn extreme_ll() -> impl Strategy<Value = f32> + Clone {
    prop_oneof![
        3 => -LL_RANGE..LL_RANGE,
        2 => proptest::num::f32::NORMAL,
        2 => proptest::num::f32::SUBNORMAL | proptest::num::f32::ZERO,
        1 => Just(f32::MAX),
        1 => Just(-f32::MAX),
        1 => Just(f32::NEG_INFINITY),
    ]
}

/// Applies `lls[k]` to particle k. Returns the result of the update.
fn update_with(
    f: &mut Pf,
    s: &mut Scratch,
    lls: &[f32],
) -> Result<cosearch_core::UpdateReport, FilterError> {
    let mut k = 0;
    f.update(
        |_| {
            let l = lls[k % lls.len()];
            k += 1;
            l
        },
        s,
    )
}

fn weight_sum(f: &Pf) -> f64 {
    f.weights().iter().map(|&w| f64::from(w)).sum()
}

/// Filter after up to four updates by the given likelihood vectors; updates that
/// are rejected (all zero likelihood) are checked to leave the state unchanged.
fn updated(n: usize, seed: u64, lls: &[Vec<f32>]) -> Pf {
    let mut f = filter(n, seed);
    let mut s = Scratch::new();
    for l in lls {
        let before = FilterSnapshot::of(&f);
        match update_with(&mut f, &mut s, &l[..n]) {
            Ok(_) => {}
            Err(e) => {
                assert_eq!(e, FilterError::ZeroLikelihood);
                assert_eq!(FilterSnapshot::of(&f), before);
            }
        }
    }
    f
}

fn ll_vecs(strategy: impl Strategy<Value = f32>) -> impl Strategy<Value = Vec<Vec<f32>>> {
    prop::collection::vec(prop::collection::vec(strategy, CAP), 1..=4)
}

/// Normalized f32 weights of a filter after random updates (the core's own output,
/// so they sum to 1 within `SUM_TOL`: the precondition of the resampling functions).
fn weights_strategy() -> impl Strategy<Value = Vec<f32>> {
    (1usize..=CAP, any::<u64>(), ll_vecs(moderate_ll()))
        .prop_map(|(n, seed, lls)| updated(n, seed, &lls).weights().to_vec())
}

/// Rounding allowance on the expected copy count: the core's cumulative sums (or
/// cumulative residuals, which sum to r <= n) drift by <= (n + 4) u per unit of
/// total, i.e. <= n (n + 4) u, and each count has two such boundaries, with a
/// factor 2 margin.
fn count_rounding_bias(n: usize) -> f64 {
    let n = n as f64;
    4.0 * n * (n + 4.0) * U
}

proptest! {
    #![proptest_config(cases(256))]

    #[test]
    fn weights_sum_to_one_after_updates(n in 1usize..=CAP, seed in any::<u64>(), lls in ll_vecs(moderate_ll())) {
        let mut f = filter(n, seed);
        let mut s = Scratch::new();
        prop_assert!((weight_sum(&f) - 1.0).abs() <= SUM_TOL);
        for l in &lls {
            let before = FilterSnapshot::of(&f);
            match update_with(&mut f, &mut s, &l[..n]) {
                Ok(rep) => {
                    let sum = weight_sum(&f);
                    prop_assert!((sum - 1.0).abs() <= SUM_TOL, "sum {sum}");
                    prop_assert!(rep.log_evidence.is_finite());
                }
                Err(e) => {
                    // Only zero likelihood on every weighted particle can be rejected.
                    prop_assert!(f.weights().iter().zip(&l[..n]).all(|(&w, &x)| w == 0.0 || x == f32::NEG_INFINITY));
                    prop_assert_eq!(e, FilterError::ZeroLikelihood);
                    prop_assert_eq!(FilterSnapshot::of(&f), before);
                }
            }
        }
    }

    #[test]
    fn neff_is_in_range_and_is_inverse_sum_of_squares(n in 1usize..=CAP, seed in any::<u64>(), lls in ll_vecs(moderate_ll())) {
        let mut f = filter(n, seed);
        let mut s = Scratch::new();
        // Equal weights: Neff = n up to the rounding of exp(-ln n) and the f32 sum of n
        // squares, (n + 4) u relative, doubled for margin.
        let tol = 2.0 * (n as f64 + 4.0) * U * n as f64;
        prop_assert!((f64::from(f.neff()) - n as f64).abs() <= tol, "equal weights: {}", f.neff());
        for l in &lls {
            if let Ok(rep) = update_with(&mut f, &mut s, &l[..n]) {
                let neff = f.neff();
                prop_assert_eq!(rep.neff.to_bits(), neff.to_bits());
                prop_assert!((1.0..=n as f32).contains(&neff), "neff {neff} n {n}");
                // 1 / sum w^2 of the filter's own weights: the f32 sum of n squares has
                // relative error <= (n + 2) u, doubled for margin.
                let w = r::filter_weights(&f);
                let want = r::neff(&w).clamp(1.0, n as f64);
                let tol = 2.0 * (n as f64 + 2.0) * U * want;
                prop_assert!((f64::from(neff) - want).abs() <= tol, "neff {neff} vs {want}");
            }
        }
    }

    #[test]
    fn residual_gives_at_least_the_floor_copies(w in weights_strategy(), seed in any::<u64>()) {
        let n = w.len();
        let mut values = w.clone();
        let mut counts = vec![0u16; n];
        resample::residual_counts(&mut values, &mut Rng::new(seed), &mut counts);
        prop_assert_eq!(counts.iter().map(|&c| usize::from(c)).sum::<usize>(), n);
        for k in 0..n {
            // floor(n w_k) in f64 is exact (a 24-bit mantissa times n <= 2^16 fits in
            // 53 bits), and the core's fl(n w_k) is monotone in n w_k with every integer
            // up to 2^24 representable, so fl(n w_k) >= floor(n w_k): no rounding guard
            // is needed and the floor is asserted exactly.
            let floor = (n as f64 * f64::from(w[k])).floor() as u16;
            prop_assert!(counts[k] >= floor, "particle {}: {} copies < floor {}", k, counts[k], floor);
            if w[k] == 0.0 {
                prop_assert_eq!(counts[k], 0);
            }
        }
    }

    #[test]
    fn systematic_gives_floor_or_ceil_copies(w in weights_strategy(), u0 in 0.0f32..1.0) {
        let n = w.len();
        let mut counts = vec![0u16; n];
        resample::systematic_counts(&w, u0, &mut counts);
        prop_assert_eq!(counts.iter().map(|&c| usize::from(c)).sum::<usize>(), n);
        let total: f64 = w.iter().map(|&x| f64::from(x)).sum();
        // A slice of length w_k holds floor(n w_k) or ceil(n w_k) grid points; the
        // core's rounded cumulative sums move each end by <= (n + 4) u + |1 - total|,
        // so the slice length may change by twice that (times 2 for margin).
        let slack = 4.0 * ((n as f64 + 4.0) * U + (1.0 - total).abs());
        for k in 0..n {
            let e = n as f64 * f64::from(w[k]);
            let lo = (n as f64 * (f64::from(w[k]) - slack)).floor().max(0.0);
            let hi = (n as f64 * (f64::from(w[k]) + slack)).ceil();
            let c = f64::from(counts[k]);
            prop_assert!(c >= lo && c <= hi, "particle {}: {} copies for n w = {}", k, c, e);
            if w[k] == 0.0 {
                prop_assert_eq!(counts[k], 0);
            }
        }
    }
}

proptest! {
    #![proptest_config(cases(128))]

    #[test]
    fn mean_copy_count_is_n_w_for_both_resamplers(w in weights_strategy(), base in any::<u64>()) {
        let n = w.len();
        let w64 = r::widen(&w);
        let mut sys = vec![0u64; n];
        let mut res = vec![0u64; n];
        let mut counts = vec![0u16; n];
        for i in 0..MC_SEEDS {
            let mut rng = Rng::new(base.wrapping_add(i as u64));
            resample::systematic_counts(&w, rng.uniform(), &mut counts);
            for k in 0..n { sys[k] += u64::from(counts[k]); }
            let mut values = w.clone();
            resample::residual_counts(&mut values, &mut rng, &mut counts);
            for k in 0..n { res[k] += u64::from(counts[k]); }
        }
        let bias = count_rounding_bias(n);
        for k in 0..n {
            let mut e = vec![0.0; n];
            e[k] = 1.0;
            let want = n as f64 * w64[k];
            // Each count is a sum of Bernoulli pieces bounded by 1 (one indicator of the
            // offset for systematic, r multinomial trials for residual); Bernstein on
            // the pieces with the exact variance of the count (filter_ref).
            for (name, sum, var) in [
                ("systematic", &sys, r::systematic_linear_variance(&w64, &e)),
                ("residual", &res, r::residual_linear_variance(&w64, &e)),
            ] {
                let mean = sum[k] as f64 / MC_SEEDS as f64;
                let tol = r::bernstein_half_width(var, 1.0, MC_SEEDS, MC_DELTA) + bias;
                prop_assert!((mean - want).abs() <= tol,
                    "{} particle {}: mean copies {} vs n w = {} (tol {})", name, k, mean, want, tol);
            }
        }
    }

    #[test]
    fn resampling_keeps_the_weighted_mean(
        n in 2usize..=CAP,
        seed in any::<u64>(),
        lls in ll_vecs(moderate_ll()),
        base in any::<u64>(),
    ) {
        let f = updated(n, seed, &lls);
        let xs = r::widen_states(f.states());
        let w = r::filter_weights(&f);
        let m = r::estimate(&xs, &w);
        let mut scratch = Scratch::new();
        let draws = MC_SEEDS / 4;
        for scheme in [Resampler::Systematic, Resampler::Residual] {
            let mut err_sum = [0.0f64; 2];
            for a in 0..2 {
                let coord: Vec<f64> = xs.iter().map(|x| x[a] / n as f64).collect();
                let lo = xs.iter().map(|x| x[a]).fold(f64::INFINITY, f64::min);
                let hi = xs.iter().map(|x| x[a]).fold(f64::NEG_INFINITY, f64::max);
                let range = hi - lo;
                // Deterministic bound on one run's error of the mean: systematic moves each
                // boundary by less than one copy, so by summation by parts the error is at
                // most (1/n) sum_k |x_k - x_{k+1}|; residual's r random copies move it by at
                // most (r / n) * range. For the Monte Carlo bound, the systematic error is one
                // piece bounded by that; the residual error is r independent draws, each
                // moving the mean by at most range / n (Bernstein on all the draws).
                let (var, bound, piece) = match scheme {
                    Resampler::Systematic => {
                        let tv: f64 = xs.windows(2).map(|p| (p[0][a] - p[1][a]).abs()).sum();
                        let b = (tv / n as f64).min(range);
                        (r::systematic_linear_variance(&w, &coord), b, b)
                    }
                    Resampler::Residual => {
                        let rr = n - r::residual_floor_counts(&w).iter().sum::<usize>();
                        (r::residual_linear_variance(&w, &coord), rr as f64 / n as f64 * range, range / n as f64)
                    }
                };
                let rounding = count_rounding_bias(n) * hi.abs().max(lo.abs());
                err_sum[a] = 0.0;
                for i in 0..draws {
                    let mut g = f.clone();
                    g.resample(scheme, &mut Rng::new(base.wrapping_add(i as u64)), &mut scratch);
                    let mean: f64 = g.states().iter().map(|s| f64::from(s[a])).sum::<f64>() / n as f64;
                    let e = mean - m[a];
                    prop_assert!(e.abs() <= bound + rounding + 1e-9 * (1.0 + m[a].abs()),
                        "{:?} axis {}: one-run error {} > bound {}", scheme, a, e, bound);
                    err_sum[a] += e;
                }
                let avg = err_sum[a] / draws as f64;
                let tol = r::bernstein_half_width(var, piece, draws, MC_DELTA) + rounding;
                prop_assert!(avg.abs() <= tol, "{:?} axis {}: mean error {} > {}", scheme, a, avg, tol);
            }
        }
    }

    #[test]
    fn roughened_particles_stay_in_the_domain(
        lo in (-100.0f32..100.0, -100.0f32..100.0),
        width in (0.5f32..200.0, 0.5f32..200.0),
        pts in prop::collection::vec((prop_oneof![3 => 0.0f32..=1.0, 1 => Just(0.0f32), 1 => Just(1.0f32)],
                                       prop_oneof![3 => 0.0f32..=1.0, 1 => Just(0.0f32), 1 => Just(1.0f32)]), 1..=CAP),
        k in prop_oneof![0.0f32..5.0, Just(0.0f32), Just(50.0f32)],
        seed in any::<u64>(),
    ) {
        let d = Domain::new([lo.0, lo.1], [lo.0 + width.0, lo.1 + width.1]).unwrap();
        let (l, h) = (d.lo(), d.hi());
        let states: Vec<State<2>> = pts
            .iter()
            .map(|&(a, b)| State::<2>::new(
                (l[0] + a * (h[0] - l[0])).clamp(l[0], h[0]),
                (l[1] + b * (h[1] - l[1])).clamp(l[1], h[1]),
            ))
            .collect();
        let cfg = FilterConfig { roughening: k, ..FilterConfig::default() };
        let mut f = Pf::from_particles(d, cfg, &states, &vec![1.0; states.len()]).unwrap();
        let mut rng = Rng::new(seed);
        let mut scratch = Scratch::new();
        for round in 0..3 {
            let sigma = f.roughening_sigma();
            prop_assert!(sigma.iter().all(|s| s.is_finite() && *s >= 0.0), "sigma {:?}", sigma);
            let before = FilterSnapshot::of(&f);
            f.roughen(&mut rng);
            let after = FilterSnapshot::of(&f);
            prop_assert_eq!(&after.weight_bits, &before.weight_bits, "weights untouched");
            if k == 0.0 {
                prop_assert_eq!(&after, &before, "K = 0 turns roughening off");
            }
            for (i, s) in f.states().iter().enumerate() {
                prop_assert!(d.contains(s), "round {} particle {}: {:?} outside {:?}", round, i, s, d);
            }
            f.update(|s| -0.01 * (s[0] - l[0]), &mut scratch).unwrap();
            f.resample(Resampler::Residual, &mut rng, &mut scratch);
            prop_assert!(f.states().iter().all(|s| d.contains(s)));
        }
    }

    #[test]
    fn every_output_is_finite_for_finite_input(
        n in 1usize..=CAP,
        seed in any::<u64>(),
        lls in ll_vecs(extreme_ll()),
    ) {
        let mut f = filter(n, seed);
        let mut s = Scratch::new();
        let mut rng = Rng::new(seed ^ 0x5eed);
        for l in &lls {
            let l = &l[..n];
            let before = FilterSnapshot::of(&f);
            match update_with(&mut f, &mut s, l) {
                Ok(rep) => {
                    prop_assert!(rep.log_evidence.is_finite(), "log-evidence {}", rep.log_evidence);
                    prop_assert!(rep.neff.is_finite());
                }
                Err(e) => {
                    // Only zero likelihood on every weighted particle can be rejected.
                    prop_assert_eq!(e, FilterError::ZeroLikelihood);
                    prop_assert!(f.weights().iter().zip(l).all(|(&w, &x)| w == 0.0 || x == f32::NEG_INFINITY));
                    prop_assert_eq!(FilterSnapshot::of(&f), before);
                }
            }
            check_all_finite(&f, &mut s)?;
            f.resample_if_needed(&mut rng, &mut s);
            check_all_finite(&f, &mut s)?;
        }
    }

    #[test]
    fn subnormal_and_huge_log_likelihoods_give_no_nan(
        n in 1usize..=CAP,
        seed in any::<u64>(),
        mags in prop::collection::vec(prop_oneof![
            proptest::num::f32::SUBNORMAL,
            1e30f32..f32::MAX,
            -f32::MAX..-1e30f32,
            Just(f32::MAX),
            Just(-f32::MAX),
            Just(f32::MIN_POSITIVE),
        ], CAP),
    ) {
        let mut f = filter(n, seed);
        let mut s = Scratch::new();
        // Twice: the second update sees log-weights the first made extreme.
        for _ in 0..2 {
            let rep = update_with(&mut f, &mut s, &mags[..n]).unwrap();
            prop_assert!(!rep.log_evidence.is_nan() && rep.log_evidence.is_finite());
            prop_assert!(!rep.neff.is_nan());
            check_all_finite(&f, &mut s)?;
        }
    }
}

/// No NaN or infinity in any output (weights may be 0).
fn check_all_finite(f: &Pf, s: &mut Scratch) -> Result<(), TestCaseError> {
    let d = *f.domain();
    prop_assert!(
        f.weights().iter().all(|w| w.is_finite() && *w >= 0.0),
        "weights {:?}",
        f.weights()
    );
    prop_assert!(
        f.weights().iter().any(|&w| w > 0.0),
        "some weight is positive"
    );
    prop_assert!(f.states().iter().all(|x| d.contains(x)));
    let neff = f.neff();
    prop_assert!(neff.is_finite() && (1.0..=f.len() as f32).contains(&neff));
    let m = f.estimate();
    prop_assert!(d.contains(&m), "estimate {:?}", m);
    prop_assert!(f.covariance().iter().all(|c| c.is_finite()));
    let p = f.prob_near_estimate(2.0).unwrap();
    prop_assert!((0.0..=1.0).contains(&p));
    let p = f.prob_in_square(Vector2::new(20.0, 20.0), 1e30).unwrap();
    prop_assert!((0.0..=1.0).contains(&p));
    for cell in [0.01f32, 1.0, 1e6] {
        let h = f.entropy(cell, s).unwrap();
        prop_assert!(h.is_finite(), "entropy {}", h);
    }
    prop_assert!(f.roughening_sigma().iter().all(|x| x.is_finite()));
    Ok(())
}

// ---- rejected input: typed error, state bit-identical -------------------------

/// A filter with some zero-weight particles and varied weights.
fn rich_filter(n: usize, seed: u64) -> Pf {
    let mut rng = Rng::new(seed);
    let states: Vec<State<2>> = (0..n)
        .map(|_| State::<2>::new(rng.uniform_in(0.0, 40.0), rng.uniform_in(0.0, 40.0)))
        .collect();
    let weights: Vec<f32> = (0..n)
        .map(|k| {
            if k % 3 == 1 {
                0.0
            } else {
                rng.uniform() + 1e-3
            }
        })
        .collect();
    Pf::from_particles(field(), FilterConfig::default(), &states, &weights).unwrap()
}

fn bad_value() -> impl Strategy<Value = f32> {
    prop_oneof![
        Just(f32::NAN),
        Just(f32::INFINITY),
        Just(f32::NEG_INFINITY),
        Just(-1.0f32),
        Just(41.0f32),
        Just(-f32::MAX)
    ]
}

proptest! {
    #![proptest_config(cases(256))]

    #[test]
    fn nan_or_pos_inf_likelihood_is_rejected_unchanged(
        n in 1usize..=CAP, seed in any::<u64>(), at in any::<prop::sample::Index>(),
        bad in prop_oneof![Just(f32::NAN), Just(f32::INFINITY), Just(-f32::NAN)],
        lls in prop::collection::vec(moderate_ll(), CAP),
    ) {
        let mut f = rich_filter(n, seed);
        let mut s = Scratch::new();
        let i = at.index(n);
        let mut l = lls[..n].to_vec();
        l[i] = bad;
        // The first offending particle is reported; NaN/+inf also placed later.
        if i + 1 < n { l[n - 1] = f32::NAN; }
        let before = FilterSnapshot::of(&f);
        prop_assert_eq!(update_with(&mut f, &mut s, &l), Err(FilterError::NonFiniteLikelihood { index: i }));
        prop_assert_eq!(FilterSnapshot::of(&f), before);
    }

    #[test]
    fn zero_likelihood_everywhere_is_rejected_unchanged(
        n in 1usize..=CAP, seed in any::<u64>(), lls in prop::collection::vec(-LL_RANGE..LL_RANGE, CAP),
    ) {
        let mut f = rich_filter(n, seed);
        let mut s = Scratch::new();
        let before = FilterSnapshot::of(&f);
        prop_assert_eq!(update_with(&mut f, &mut s, &vec![f32::NEG_INFINITY; n]), Err(FilterError::ZeroLikelihood));
        prop_assert_eq!(FilterSnapshot::of(&f), before.clone());
        // Finite likelihood only on the zero-weight particles is still zero everywhere.
        let l: Vec<f32> = f.weights().iter().zip(&lls).map(|(&w, &x)| if w == 0.0 { x } else { f32::NEG_INFINITY }).collect();
        prop_assert_eq!(update_with(&mut f, &mut s, &l), Err(FilterError::ZeroLikelihood));
        prop_assert_eq!(FilterSnapshot::of(&f), before);
    }

    #[test]
    fn bad_count_or_prior_is_rejected_unchanged(
        n in 1usize..=CAP, seed in any::<u64>(),
        bad_n in prop_oneof![Just(0usize), (CAP + 1)..=(4 * CAP), Just(usize::MAX)],
        which in 0usize..8, axis in 0usize..2, bad in bad_value(),
    ) {
        let mut f = rich_filter(n, seed);
        let before = FilterSnapshot::of(&f);
        let mut rng = Rng::new(seed);
        let good = uniform(&field());
        prop_assert_eq!(
            f.reinitialize(bad_n, &good, &mut rng),
            Err(FilterError::InvalidCount { requested: bad_n, capacity: CAP })
        );
        prop_assert_eq!(FilterSnapshot::of(&f), before.clone());
        let mut lo = State::<2>::new(1.0, 2.0);
        let mut hi = State::<2>::new(30.0, 31.0);
        let mut mean = State::<2>::new(20.0, 20.0);
        let mut std = State::<2>::new(3.0, 4.0);
        let prior = match which {
            0 => { lo[axis] = bad; Prior::Uniform { lo, hi } }
            1 => { hi[axis] = bad; Prior::Uniform { lo, hi } }
            2 => { lo[axis] = 35.0; hi[axis] = 34.0; Prior::Uniform { lo, hi } }
            3 => { mean[axis] = bad; Prior::Gaussian { mean, std } }
            4 | 5 => {
                std[axis] = match bad { b if b.is_nan() => b, b if b == f32::NEG_INFINITY || b == 41.0 => f32::INFINITY, b => b.min(-f32::MIN_POSITIVE) };
                Prior::Gaussian { mean, std }
            }
            6 => { lo = State::<2>::new(f32::NAN, f32::NAN); Prior::Uniform { lo, hi } }
            _ => { mean[axis] = 40.0 + 1e-3; Prior::Gaussian { mean, std } }
        };
        // Every variant is invalid: a bound or mean outside the [0, 40]^2 domain or
        // non-finite, an inverted box, or a NaN, infinite or negative spread.
        prop_assert_eq!(f.reinitialize(n, &prior, &mut rng), Err(FilterError::InvalidPrior), "{:?}", prior);
        prop_assert_eq!(FilterSnapshot::of(&f), before.clone());
        // The count is checked first.
        prop_assert_eq!(f.reinitialize(0, &prior, &mut rng), Err(FilterError::InvalidCount { requested: 0, capacity: CAP }));
        prop_assert_eq!(FilterSnapshot::of(&f), before);
    }

    #[test]
    fn bad_particles_or_weights_are_rejected_unchanged(
        n in 1usize..=CAP, m in 1usize..=CAP, seed in any::<u64>(), at in any::<prop::sample::Index>(),
        axis in 0usize..2, bad in bad_value(),
        bad_w in prop_oneof![Just(f32::NAN), Just(f32::INFINITY), Just(f32::NEG_INFINITY), Just(-1.0f32), Just(-f32::MIN_POSITIVE), Just(-0.5f32)],
    ) {
        let mut f = rich_filter(n, seed);
        let donor = rich_filter(m, seed.wrapping_add(1));
        let before = FilterSnapshot::of(&f);
        let states = donor.states().to_vec();
        let weights: Vec<f32> = donor.weights().to_vec();
        let i = at.index(m);

        let mut s_bad = states.clone();
        s_bad[i][axis] = bad;
        let want = FilterError::InvalidParticle { index: i };
        prop_assert_eq!(f.set_particles(&s_bad, &weights), Err(want));
        prop_assert_eq!(Pf::from_particles(field(), FilterConfig::default(), &s_bad, &weights).unwrap_err(), want);
        prop_assert_eq!(FilterSnapshot::of(&f), before.clone());

        let mut w_bad = weights.clone();
        w_bad[i] = bad_w;
        let want = FilterError::InvalidWeight { index: i };
        prop_assert_eq!(f.set_particles(&states, &w_bad), Err(want));
        prop_assert_eq!(Pf::from_particles(field(), FilterConfig::default(), &states, &w_bad).unwrap_err(), want);
        prop_assert_eq!(FilterSnapshot::of(&f), before.clone());

        let zeros = vec![0.0f32; m];
        prop_assert_eq!(f.set_particles(&states, &zeros), Err(FilterError::InvalidWeight { index: usize::MAX }));
        prop_assert_eq!(FilterSnapshot::of(&f), before.clone());

        prop_assert_eq!(f.set_particles(&states, &weights[..m - 1]), Err(FilterError::LengthMismatch));
        prop_assert_eq!(FilterSnapshot::of(&f), before.clone());

        prop_assert_eq!(f.set_particles(&[], &[]), Err(FilterError::InvalidCount { requested: 0, capacity: CAP }));
        let many = vec![states[0]; CAP + 1];
        prop_assert_eq!(f.set_particles(&many, &vec![1.0; CAP + 1]), Err(FilterError::InvalidCount { requested: CAP + 1, capacity: CAP }));
        prop_assert_eq!(FilterSnapshot::of(&f), before.clone());

        // The valid call goes through and gives the donor's weights.
        f.set_particles(&states, &weights).unwrap();
        prop_assert_eq!(f.states(), donor.states());
    }

    #[test]
    fn bad_queries_are_rejected_unchanged(
        n in 1usize..=CAP, seed in any::<u64>(),
        bad in prop_oneof![Just(f32::NAN), Just(f32::INFINITY), Just(f32::NEG_INFINITY), Just(0.0f32), Just(-0.0f32), Just(-1.0f32), Just(-f32::MIN_POSITIVE)],
        tiny in prop_oneof![Just(1e-30f32), Just(f32::MIN_POSITIVE), Just(1e-45f32)],
    ) {
        let f = rich_filter(n, seed);
        let mut s = Scratch::new();
        let before = FilterSnapshot::of(&f);
        prop_assert_eq!(f.prob_in_square(Vector2::new(10.0, 10.0), bad), Err(FilterError::InvalidArgument));
        if !bad.is_finite() {
            prop_assert_eq!(f.prob_in_square(Vector2::new(bad, 10.0), 1.0), Err(FilterError::InvalidArgument));
            prop_assert_eq!(f.prob_in_square(Vector2::new(10.0, bad), 1.0), Err(FilterError::InvalidArgument));
        }
        prop_assert_eq!(f.prob_near_estimate(bad), Err(FilterError::InvalidArgument));
        prop_assert_eq!(f.entropy(bad, &mut s), Err(FilterError::InvalidArgument));
        // A cell so small that the grid cannot be indexed.
        prop_assert_eq!(f.entropy(tiny, &mut s), Err(FilterError::InvalidArgument));
        prop_assert_eq!(FilterSnapshot::of(&f), before);
    }

    #[test]
    fn bad_domain_and_config_are_rejected(
        a in -1e3f32..1e3, w in 1e-3f32..1e3, axis in 0usize..2,
        bad in prop_oneof![Just(f32::NAN), Just(f32::INFINITY), Just(f32::NEG_INFINITY)],
        frac in prop_oneof![Just(0.0f32), Just(-0.5f32), Just(1.0001f32), Just(f32::NAN), Just(f32::INFINITY)],
        k in prop_oneof![Just(-1e-6f32), Just(f32::NAN), Just(f32::INFINITY), Just(-f32::INFINITY)],
    ) {
        let mut lo = [0.0f32, 0.0];
        let mut hi = [40.0f32, 40.0];
        lo[axis] = a;
        hi[axis] = a + w;
        prop_assert!(Domain::new(lo, hi).is_ok());
        let mut l2 = lo; l2[axis] = bad;
        prop_assert_eq!(Domain::new(l2, hi), Err(FilterError::InvalidDomain));
        let mut h2 = hi; h2[axis] = bad;
        prop_assert_eq!(Domain::new(lo, h2), Err(FilterError::InvalidDomain));
        prop_assert_eq!(Domain::new(hi, lo), Err(FilterError::InvalidDomain), "inverted");
        let mut h3 = hi; h3[axis] = lo[axis];
        prop_assert_eq!(Domain::new(lo, h3), Err(FilterError::InvalidDomain), "empty");
        let mut l4 = lo; l4[axis] = -f32::MAX;
        let mut h4 = hi; h4[axis] = f32::MAX;
        prop_assert_eq!(Domain::new(l4, h4), Err(FilterError::InvalidDomain), "width overflows");

        let d = field();
        let mut rng = Rng::new(1);
        for cfg in [
            FilterConfig { neff_fraction: frac, ..FilterConfig::default() },
            FilterConfig { roughening: k, ..FilterConfig::default() },
        ] {
            prop_assert_eq!(Pf::new(d, cfg, 10, &uniform(&d), &mut rng).unwrap_err(), FilterError::InvalidConfig);
            prop_assert_eq!(
                Pf::from_particles(d, cfg, &[State::<2>::new(1.0, 1.0)], &[1.0]).unwrap_err(),
                FilterError::InvalidConfig
            );
        }
    }
}

/// A common log-likelihood offset cancels in Bayes' rule (Eq. 12), so the posterior
/// must stay normalized however large it is. Normalizing by the rounded
/// `max + ln S` would shift every log-weight (weight sums of 0.97 at an offset of
/// 1e6, 64 at 1e9); the update shifts the likelihoods by their maximum first.
#[test]
fn huge_common_offset_keeps_weights_normalized() {
    for offset in [1e3f32, 1e6, 1e9, -1e9, f32::MAX] {
        let mut f = filter(64, 1);
        let mut s = Scratch::new();
        f.update(|x| offset - 0.01 * x[0], &mut s).unwrap();
        let sum = weight_sum(&f);
        assert!(
            (sum - 1.0).abs() <= SUM_TOL,
            "offset {offset:e}: weights sum to {sum}"
        );
    }
}
