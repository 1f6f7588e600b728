//! Posterior check: the filter against an exact posterior.
//!
//! Model: prior `N(m0, s0^2 I)` well inside the domain, K position fixes
//! `z_i = theta + N(0, r^2 I)`. The posterior is Gaussian with precision
//! `1/s0^2 + K/r^2` per axis and mean `var (m0/s0^2 + sum z_i / r^2)`
//! (`filter_ref::gaussian_posterior`). The filter's MMSE estimate and covariance must
//! match within Monte Carlo error, for N = 4096 particles, over several seeds.
//!
//! Monte Carlo error: the filter is sequential importance sampling (with resampling
//! and roughening moves in the second test). Its error variance for an estimate
//! `g_hat = sum_k w_k g(x_k)` is estimated from the particles themselves with the
//! Chan-Lai (2013) estimator `sum_e (sum_{k: eve(k) = e} w_k (g(x_k) - g_hat))^2`,
//! where `eve(k)` is the prior draw that particle k descends from through every
//! resampling (without resampling each particle is its own eve, and this is the
//! usual delta-method variance of self-normalized importance sampling, about
//! `Var_post(g) / Neff`). Tolerance: `Z` such standard errors.

use cosearch_core::{
    Domain, FilterConfig, FilterScratch, ParticleFilter, Prior, Resampler, Rng, State,
};
use cosearch_tests::filter_ref as r;
use std::collections::HashMap;

const N: usize = 4096;
type Pf = ParticleFilter<N, 2>;

/// Standard errors allowed per comparison: 40 comparisons per test at a normal tail
/// probability of 5.7e-7 each.
const Z: f64 = 5.0;
/// Prior mean and per-axis standard deviation: 6.7 s0 from every wall of [0, 40]^2,
/// so reflection at the walls moves a fraction < 3e-11 of the mass.
const M0: [f64; 2] = [20.0, 20.0];
const S0: f64 = 3.0;
/// Fix noise and number of fixes.
const R: f64 = 2.0;
const K: usize = 5;
/// True target.
const THETA: [f32; 2] = [21.3, 18.6];
const SEEDS: [u64; 8] = [1, 2, 3, 4, 5, 6, 7, 8];

struct Run {
    est: [f64; 2],
    cov: [[f64; 2]; 2],
    /// Standard errors of the estimate (per axis) and covariance entries.
    se_est: [f64; 2],
    se_cov: [[f64; 2]; 2],
    /// Known bias allowance of each covariance entry (roughening's added variance).
    cov_bias: [[f64; 2]; 2],
    mean: [f64; 2],
    var: f64,
}

/// Chan-Lai error variances of the weighted mean and covariance of the filter's
/// current particle set, with `eve[k]` the ancestor (a prior draw) of particle k.
fn error_variances(f: &Pf, eve: &[usize]) -> ([f64; 2], [[f64; 2]; 2]) {
    let xs = r::widen_states(f.states());
    let w = r::filter_weights(f);
    let m = r::estimate(&xs, &w);
    let c = r::covariance(&xs, &w);
    let mut sm = vec![[0.0; 2]; N];
    let mut sc = vec![[[0.0; 2]; 2]; N];
    for ((x, w), &e) in xs.iter().zip(&w).zip(eve) {
        for i in 0..2 {
            sm[e][i] += w * (x[i] - m[i]);
            for j in 0..2 {
                sc[e][i][j] += w * ((x[i] - m[i]) * (x[j] - m[j]) - c[i][j]);
            }
        }
    }
    let mut vm = [0.0; 2];
    let mut vc = [[0.0; 2]; 2];
    for e in 0..N {
        for i in 0..2 {
            vm[i] += sm[e][i] * sm[e][i];
            for j in 0..2 {
                vc[i][j] += sc[e][i][j] * sc[e][i][j];
            }
        }
    }
    (vm, vc)
}

/// Resamples and follows the genealogy: each output state is a copy of an input state
/// (found by its bits), whose eve it inherits.
fn resample_tracking_eves(
    f: &mut Pf,
    eve: &mut [usize],
    rng: &mut Rng,
    scratch: &mut FilterScratch<N>,
) {
    let mut index = HashMap::new();
    for (k, s) in f.states().iter().enumerate() {
        index.entry((s[0].to_bits(), s[1].to_bits())).or_insert(k);
    }
    let old = eve.to_vec();
    f.resample(Resampler::Residual, rng, scratch);
    for (k, s) in f.states().iter().enumerate() {
        eve[k] = old[index[&(s[0].to_bits(), s[1].to_bits())]];
    }
}

fn fix(rng: &mut Rng) -> State<2> {
    State::<2>::new(
        THETA[0] + R as f32 * rng.normal(),
        THETA[1] + R as f32 * rng.normal(),
    )
}

/// The filter after `k` fixes (0: the prior draw itself), resampling and roughening
/// between updates if asked.
fn run(seed: u64, resample_between: bool, k: usize) -> Run {
    let d = Domain::new([0.0, 0.0], [40.0, 40.0]).unwrap();
    let mut rng = Rng::new(seed);
    let prior = Prior::Gaussian {
        mean: State::<2>::new(M0[0] as f32, M0[1] as f32),
        std: State::<2>::new(S0 as f32, S0 as f32),
    };
    let mut f = Box::new(Pf::new(d, FilterConfig::default(), N, &prior, &mut rng).unwrap());
    let mut scratch = Box::new(FilterScratch::<N>::new());
    let mut fixes = Vec::new();
    let mut eve: Vec<usize> = (0..N).collect();
    let mut cov_bias = [[0.0; 2]; 2];
    // Exact posterior variance after t fixes.
    let v = |t: usize| 1.0 / (1.0 / (S0 * S0) + t as f64 / (R * R));
    for i in 0..k {
        // Roughening's added variance contracts through each later update as the
        // linear-Gaussian posterior does: by (v_t / v_{t-1})^2.
        let g = v(i + 1) / v(i);
        for a in 0..2 {
            cov_bias[a][a] *= g * g;
        }
        let z = fix(&mut rng);
        fixes.push([f64::from(z[0]), f64::from(z[1])]);
        let inv = 0.5 / (R * R) as f32;
        f.update(|s| -inv * (s - z).norm_squared(), &mut scratch)
            .unwrap();
        if resample_between && i + 1 < k {
            resample_tracking_eves(&mut f, &mut eve, &mut rng, &mut scratch);
            let s = f.roughening_sigma();
            for a in 0..2 {
                // Roughening adds variance s_a^2 per axis: a one-sided bias of the
                // covariance's diagonal.
                cov_bias[a][a] += f64::from(s[a]).powi(2);
            }
            f.roughen(&mut rng);
        }
    }
    let (mean, var) = r::gaussian_posterior(M0, S0, &fixes, R);
    let (vm, vc) = error_variances(&f, &eve);
    let est = f.estimate();
    let cov = f.covariance();
    Run {
        est: [f64::from(est[0]), f64::from(est[1])],
        cov: [
            [f64::from(cov[(0, 0)]), f64::from(cov[(0, 1)])],
            [f64::from(cov[(1, 0)]), f64::from(cov[(1, 1)])],
        ],
        se_est: vm.map(f64::sqrt),
        se_cov: vc.map(|row| row.map(f64::sqrt)),
        cov_bias,
        mean,
        var,
    }
}

fn check(runs: &[Run], label: &str) {
    let mut sum_err = [0.0; 2];
    let mut sum_var = [0.0; 2];
    let mut sum_cov_err = [0.0; 2];
    let mut sum_cov_var = [0.0; 2];
    let mut sum_bias = [0.0; 2];
    for (s, run) in runs.iter().enumerate() {
        for a in 0..2 {
            let err = run.est[a] - run.mean[a];
            assert!(
                err.abs() <= Z * run.se_est[a],
                "{label} seed {s} axis {a}: estimate {} vs posterior mean {} (se {})",
                run.est[a],
                run.mean[a],
                run.se_est[a]
            );
            sum_err[a] += err;
            sum_var[a] += run.se_est[a].powi(2);
            for b in 0..2 {
                let want = if a == b { run.var } else { 0.0 };
                let err = run.cov[a][b] - want;
                let tol = Z * run.se_cov[a][b] + run.cov_bias[a][b];
                if a == b {
                    sum_cov_err[a] += err;
                    sum_cov_var[a] += run.se_cov[a][a].powi(2);
                    sum_bias[a] += run.cov_bias[a][a];
                }
                assert!(
                    err.abs() <= tol,
                    "{label} seed {s}: cov[{a}{b}] {} vs {want} (tol {tol})",
                    run.cov[a][b]
                );
            }
        }
    }
    // The check is not vacuous: the standard errors are those of an effective sample
    // in the hundreds (sigma_post / sqrt(Neff) < sigma_post / 10 on average).
    let mean_se =
        runs.iter().map(|r| r.se_est[0] + r.se_est[1]).sum::<f64>() / (2 * runs.len()) as f64;
    assert!(
        mean_se < 0.1 * runs[0].var.sqrt(),
        "{label}: mean se {mean_se}"
    );
    // Across seeds the errors are independent: their mean has a standard error
    // sqrt(sum se^2) / seeds, which catches a bias too small to see in one run.
    for a in 0..2 {
        let m = sum_err[a] / runs.len() as f64;
        let se = sum_var[a].sqrt() / runs.len() as f64;
        assert!(
            m.abs() <= Z * se,
            "{label} axis {a}: mean error over seeds {m} (se {se})"
        );
        let m = sum_cov_err[a] / runs.len() as f64;
        let se = sum_cov_var[a].sqrt() / runs.len() as f64;
        let bias = sum_bias[a] / runs.len() as f64;
        assert!(
            m.abs() <= Z * se + bias,
            "{label} axis {a}: mean variance error over seeds {m} (se {se})"
        );
    }
}

#[test]
fn prior_draws_match_the_gaussian_prior() {
    // Zero fixes: the equally weighted draws from the Gaussian prior (folded at walls
    // 6.7 s0 away) must have mean m0 and covariance s0^2 I within Monte Carlo error.
    let runs: Vec<Run> = SEEDS.iter().map(|&s| run(s, false, 0)).collect();
    assert_eq!(runs[0].mean, M0);
    assert!((runs[0].var - S0 * S0).abs() < 1e-12);
    check(&runs, "prior");
}

#[test]
fn importance_sampling_matches_the_gaussian_posterior() {
    let runs: Vec<Run> = SEEDS.iter().map(|&s| run(s, false, K)).collect();
    check(&runs, "no resampling");
    // The analytic posterior variance here: 1 / (1/9 + 5/4) = 0.735 per axis.
    assert!((runs[0].var - 1.0 / (1.0 / 9.0 + 1.25)).abs() < 1e-12);
}

#[test]
fn resample_and_roughen_between_updates_matches_the_gaussian_posterior() {
    // The tolerance is looser than without resampling, for two stated reasons.
    // (1) Resampling discards particles: the copies of one prior draw are one sample,
    // not many, so the Chan-Lai standard error (grouping by eve) comes out about 1.6
    // times the no-resampling one here, and `Z` of them is allowed. (2) Roughening
    // adds variance s^2 per axis at each step (Gordon: s = K E n^(-1/2)), a one-sided
    // bias of the covariance's diagonal that no number of seeds averages away; the
    // s^2 actually applied (read from `roughening_sigma`), contracted through the
    // later updates, is added to the diagonal's tolerance.
    let runs: Vec<Run> = SEEDS.iter().map(|&s| run(s, true, K)).collect();
    check(&runs, "resample + roughen");
    for run in &runs {
        assert!(run.cov_bias[0][0] > 0.0, "roughening was applied");
    }
}
