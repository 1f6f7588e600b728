//! The team's reported P(D) and estimate held to the exact Bayes posterior.
//!
//! Ten seeded paper missions (`paper-2-pairwise` and `paper-4-pairwise`, seeds
//! 1-5 each, the target drawn as a batch draws it) are flown by the simulator.
//! Every bearing of every step is fused into the exact posterior on a 0.05 m
//! grid (uniform prior, Eq. 29, `grid_ref`), and after each step the lead
//! vehicle's reported P(D) (the mass of the square of side d_side centred on
//! its estimate) is compared with the exact mass of that same square, and its
//! MMSE estimate with the exact posterior mean.
//!
//! Printed with `--nocapture`: the mean and 95th percentile of |P(D) - exact|
//! over the 100 steps, and the largest distance of the estimate from the exact
//! mean in exact posterior standard deviations.

use cosearch_sim::batch::run_target;
use cosearch_sim::scenario::Scenario;
use cosearch_sim::world::{run_mission, StepRecord, Trace};
use cosearch_tests::grid_ref::GridPosterior;
use cosearch_tests::mi_ref::RefNoise;

const CELL: f64 = 0.05;
const SEEDS: std::ops::RangeInclusive<u64> = 1..=5;

/// One step held to the exact posterior.
#[derive(Debug, Clone, Copy)]
struct Held {
    /// The reported P(D) less the exact mass of the same square.
    p_error: f64,
    /// The estimate's distance from the exact mean over the exact posterior's
    /// standard deviation (sqrt of the covariance's trace).
    offset_sd: f64,
}

/// Every step of the ten missions of `paper-{2,4}-pairwise` (seeds 1-5 each),
/// the scenario changed by `edit`; the missions are flown and held on two
/// threads.
fn hold(edit: impl Fn(&mut Scenario) + Sync) -> Vec<Held> {
    let missions: Vec<(&str, u64)> = ["paper-2-pairwise", "paper-4-pairwise"]
        .into_iter()
        .flat_map(|p| SEEDS.map(move |seed| (p, seed)))
        .collect();
    let (a, b) = missions.split_at(missions.len() / 2);
    std::thread::scope(|scope| {
        let edit = &edit;
        let other = scope.spawn(move || hold_missions(b, edit));
        let mut out = hold_missions(a, edit);
        out.extend(other.join().expect("the second half"));
        out
    })
}

fn hold_missions(missions: &[(&str, u64)], edit: &(impl Fn(&mut Scenario) + Sync)) -> Vec<Held> {
    let mut out = Vec::new();
    for &(preset, seed) in missions {
        let mut s = Scenario::preset(preset).expect("preset");
        edit(&mut s);
        let side = f64::from(s.localization.d_side);
        with_exact(&s, seed, |_, st, grid| {
            let est = st.estimate.map(f64::from);
            let exact = grid.mass_in_square(est, side);
            let (mean, cov) = grid.moments();
            let sd = (cov[0][0] + cov[1][1]).sqrt();
            let off = ((est[0] - mean[0]).powi(2) + (est[1] - mean[1]).powi(2)).sqrt();
            out.push(Held {
                p_error: f64::from(st.p_in_d) - exact,
                offset_sd: off / sd,
            });
        });
    }
    out
}

/// Flies `s` with world seed `seed` against the target a batch draws for it,
/// and after each step calls `f` with the trace, the step and the exact
/// posterior of every bearing so far.
fn with_exact(s: &Scenario, seed: u64, mut f: impl FnMut(&Trace, &StepRecord, &GridPosterior)) {
    let noise = RefNoise::Bounded {
        sigma: f64::from(s.sensor.sigma),
    };
    let (lo, hi) = (s.field.lo.map(f64::from), s.field.hi.map(f64::from));
    let trace = run_mission(s, seed, run_target(s, seed)).expect("mission");
    let mut grid = GridPosterior::uniform(lo, hi, CELL);
    for st in &trace.steps {
        for m in &st.measurements {
            if let Some(z) = m.z {
                assert!(grid.update(&noise, m.from.map(f64::from), f64::from(z)));
            }
        }
        f(&trace, st, &grid);
    }
}

/// Mean |error|, its 95th percentile, the mean signed error, and the largest
/// estimate offset, in posterior sd.
fn figures(held: &[Held]) -> (f64, f64, f64, f64) {
    let mut d: Vec<f64> = held.iter().map(|h| h.p_error.abs()).collect();
    d.sort_by(f64::total_cmp);
    let n = d.len().max(1) as f64;
    let mean = d.iter().sum::<f64>() / n;
    let p95 = d
        .get((0.95 * (d.len().max(1) - 1) as f64).round() as usize)
        .copied()
        .unwrap_or(0.0);
    let bias = held.iter().map(|h| h.p_error).sum::<f64>() / n;
    let off = held.iter().map(|h| h.offset_sd).fold(0.0, f64::max);
    (mean, p95, bias, off)
}

/// The project's P(D) figures at the presets' settings (docs/ARCHITECTURE.md,
/// "P(D) against the exact posterior"): measured mean |error| 0.0326, 95th
/// percentile 0.0887, the estimate within 0.81 sd. The bounds leave a little
/// room for changes that move single particles; the paper's K = 0.2 fails all
/// three (0.0643, 0.198, 2.52 sd).
#[test]
fn reported_p_in_d_and_the_estimate_against_the_exact_posterior() {
    let held = hold(|_| {});
    let (mean, p95, bias, off) = figures(&held);
    eprintln!(
        "P(D) against the exact posterior over {} steps: mean |error| {mean:.4}, 95th \
         percentile {p95:.4}, mean signed error {bias:+.4}; estimate within {off:.3} posterior \
         sd of the exact mean",
        held.len()
    );
    assert_eq!(held.len(), 100);
    assert!(mean <= 0.035, "mean |P(D) - exact| {mean}");
    assert!(p95 <= 0.10, "95th percentile {p95}");
    assert!(bias.abs() <= 0.015, "mean signed error {bias}");
    assert!(
        off <= 1.0,
        "estimate {off} posterior sd from the exact mean"
    );
}

/// Experiment (issue 21): P(D) of the lead's particle set at the snapshot
/// steps, counted and as the mass of Gaussian kernels of several widths,
/// against the exact posterior. Prints the mean |error| of each.
#[test]
#[ignore = "an experiment: run with --ignored --nocapture"]
fn kernel_widths_for_p_in_d() {
    use cosearch_tests::mi_ref::erfc;
    let phi = |x: f64| 0.5 * erfc(-x / std::f64::consts::SQRT_2);
    let widths = [0.0, 0.25, 0.5, 0.75, 1.0, 1.5];
    let mut err = vec![Vec::new(); widths.len()];
    for preset in ["paper-2-pairwise", "paper-4-pairwise"] {
        let s = Scenario::preset(preset).expect("preset");
        let side = f64::from(s.localization.d_side);
        for seed in SEEDS {
            with_exact(&s, seed, |trace, st, grid| {
                let Some(snap) = trace.snapshots.iter().find(|x| x.step == st.step) else {
                    return;
                };
                let est = st.estimate.map(f64::from);
                let exact = grid.mass_in_square(est, side);
                let w: Vec<f64> = snap.weights.iter().map(|&x| f64::from(x)).collect();
                let xs: Vec<[f64; 2]> = snap.particles.iter().map(|p| p.map(f64::from)).collect();
                let sw: f64 = w.iter().sum();
                let neff = sw * sw / w.iter().map(|x| x * x).sum::<f64>();
                let mean =
                    [0, 1].map(|a| xs.iter().zip(&w).map(|(x, w)| w * x[a]).sum::<f64>() / sw);
                let sd = [0, 1].map(|a| {
                    (xs.iter()
                        .zip(&w)
                        .map(|(x, w)| w * (x[a] - mean[a]).powi(2))
                        .sum::<f64>()
                        / sw)
                        .sqrt()
                });
                for (k, &c) in widths.iter().enumerate() {
                    let p: f64 = xs
                        .iter()
                        .zip(&w)
                        .map(|(x, w)| {
                            let mass = |a: usize| {
                                let (l, u) = (est[a] - 0.5 * side, est[a] + 0.5 * side);
                                let h = c * sd[a] * neff.powf(-1.0 / 6.0);
                                if h == 0.0 {
                                    f64::from(u8::from(x[a] >= l && x[a] <= u))
                                } else {
                                    phi((u - x[a]) / h) - phi((l - x[a]) / h)
                                }
                            };
                            w * mass(0) * mass(1)
                        })
                        .sum::<f64>()
                        / sw;
                    err[k].push((p - exact).abs());
                }
            });
        }
    }
    for (c, e) in widths.iter().zip(&err) {
        let mut e = e.clone();
        e.sort_by(f64::total_cmp);
        let mean = e.iter().sum::<f64>() / e.len() as f64;
        let p95 = e[(0.95 * (e.len() - 1) as f64).round() as usize];
        eprintln!(
            "kernel width {c} x Silverman: {} steps, mean |err| {mean:.4}, p95 {p95:.4}",
            e.len()
        );
    }
}

/// Experiment (issue 21): the filter's settings against the exact posterior,
/// the table of docs/ARCHITECTURE.md, "P(D) against the exact posterior".
#[test]
#[ignore = "an experiment: run with --ignored --nocapture (about 4.5 minutes)"]
fn filter_settings_for_p_in_d() {
    use cosearch_config::ResamplerName;
    let settings: [(&str, f32, f32, Option<ResamplerName>); 8] = [
        ("K 0.2 (the paper's Gordon constant)", 0.2, 0.5, None),
        ("K 0.5", 0.5, 0.5, None),
        ("K 0.6", 0.6, 0.5, None),
        ("K 0.7 (the presets)", 0.7, 0.5, None),
        ("K 0.85", 0.85, 0.5, None),
        ("K 1.0", 1.0, 0.5, None),
        ("K 0.7, Neff 0.9", 0.7, 0.9, None),
        (
            "K 0.7, systematic",
            0.7,
            0.5,
            Some(ResamplerName::Systematic),
        ),
    ];
    for (name, k, neff, resampler) in settings {
        let held = hold(|s: &mut Scenario| {
            s.filter.roughening = k;
            s.filter.neff_fraction = neff;
            if let Some(r) = resampler {
                s.filter.resampler = r;
            }
        });
        let (mean, p95, bias, off) = figures(&held);
        eprintln!("| {name} | {mean:.4} | {p95:.4} | {bias:+.4} | {off:.2} |");
    }
}
