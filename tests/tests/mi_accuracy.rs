//! Accuracy of the core's f32 mutual-information paths (`MiMethod::Fast` and
//! `MiMethod::Direct`) against the f64 brute-force reference in
//! `cosearch_tests::mi_ref`, for the bounded modified Gaussian and the wrapped
//! Gaussian with clutter eps in {0, 0.05, 0.2}.
//!
//! Errors are on the unclamped `h_z - h_z_given_theta` (the core clamps `mi` at 0,
//! which can only move it closer to the reference). Clouds are random (uniform over
//! the field, Gaussian blobs of spread 0.05..10 m, mixtures, single points; equal,
//! uniform or log-normal weights with ~10% zeros; N up to 4096), seen either from a
//! random position in and around the field or from a "seam" position that sees the
//! cloud's first particle within 4 sigma of bearing +-pi, the ends of the bounded
//! model's domain.
//!
//! Tolerances are the error budget of `mi_ref` (`single_tolerance`,
//! `pair_tolerance`), a function of `x = h / sigma = 2 pi / (sigma Q)`:
//! - fast: `x^3 / 50` (the core's derived cloud-in-cell residual);
//! - direct: `3e-3 x^4` (spectral in the interior; envelope of the next end term);
//! - bounded model: plus the midpoint rule's end term `-(h^2/24)(F'(pi) - F'(-pi))`,
//!   `F = -p ln p`, at most `mi_ref::worst_end_error` (1.15e-3 nats at sigma = 0.1,
//!   Q = 256, roughly `0.01 x^2 (1 + ln(0.24 / sigma))`);
//! - f32: 1e-4 nats, plus for the Q^2-cell pairwise sums the worst-case bound of
//!   recursive f32 summation, `Q^2 u int |p ln p|`.
//!
//! The headline tolerances, at sigma = 0.1 and Q = 256 for every model, are 2e-3
//! nats for the fast path and 5e-4 for the direct one.
//!
//! Measured maxima of |error| (this file's seeds), nats, fast / direct ("wrapped" is
//! the largest over eps in {0, 0.05, 0.2}); `--nocapture` prints them with their
//! tolerances:
//!
//! | single, sigma = 0.1 | bounded | wrapped |
//! | --- | --- | --- |
//! | Q = 64 (sigma Q 6.4) | 3.8e-3 / 1.5e-3 | 2.3e-3 / 1.2e-4 |
//! | Q = 128 | 3.5e-3 / 4.2e-3 | 1.8e-4 / 5.8e-7 |
//! | Q = 256 | 2.8e-4 / 1.9e-4 | 1.3e-5 / 9.6e-6 |
//! | Q = 512 | 3.0e-5 / 1.2e-5 | 3.0e-5 / 5.7e-6 |
//!
//! | single, Q = 256 | bounded | wrapped |
//! | --- | --- | --- |
//! | sigma = 0.05 | 4.7e-3 / 4.0e-3 | 2.1e-4 / 3.9e-6 |
//! | sigma = 0.2 | 9.5e-6 / 7.9e-6 | 4.8e-6 / 9.4e-7 |
//! | sigma = 0.4 | 2.6e-6 / 1.7e-6 | 1.5e-5 / 1.4e-5 |
//!
//! The core corrects the bounded model's end term only on grids with h <= 0.3 sigma
//! (at sigma = 0.1: Q = 256 and 512, not 64 or 128), hence the larger bounded
//! errors on coarser grids.
//!
//! | pair, sigma = 0.1 | bounded | wrapped eps 0 | eps 0.05 | eps 0.2 |
//! | --- | --- | --- | --- | --- |
//! | Q = 64 | 3.1e-2 / 2.9e-2 | 1.5e-3 / 3.7e-6 | 1.1e-3 / 1.0e-5 | 4.7e-3 / 2.4e-5 |
//! | Q = 128 | 7.2e-3 / 6.9e-3 | 1.5e-4 / 1.3e-6 | 2.5e-4 / 4.1e-6 | 3.4e-4 / 7.2e-7 |
//! | Q = 256 (fast only) | 4.6e-4 | 7.4e-5 | 6.0e-5 | 3.8e-5 |
//!
//! `seam_*` and `pair_f32_summation` pin the two hard cases by their exact inputs:
//! the bounded model's ends (the end correction) and the Q^2-cell pairwise sums
//! (compensated summation).

use cosearch_core::{
    BearingSensor, Mi, MiMethod, MiResult, MiScratch, ParticleFilter, Quadrature, Rng, Sensor,
    State,
};
use cosearch_tests::mi_ref::{self as r, Path, RefCloud, RefMi, RefNoise, TestCloud};
use nalgebra::Vector2;
use std::f64::consts::PI;

const CAP: usize = 4096;
const QMAX: usize = 512;
/// Ring for the finest pair grid swept here (256 bins at sigma = 0.1 need 13 056).
type Scratch = MiScratch<CAP, { cosearch_tests::full_work(CAP, QMAX) }>;

/// The headline tolerance for the fast path at sigma = 0.1, Q = 256 (nats).
const HEADLINE_FAST: f64 = 2e-3;
/// The headline tolerance for the direct path at sigma = 0.1, Q = 256 (nats).
const HEADLINE_DIRECT: f64 = 5e-4;

struct Model {
    sensor: BearingSensor,
    noise: RefNoise,
    name: String,
}

/// The bounded model and the wrapped model with eps 0, 0.05 and 0.2, at `sigma`.
fn models(sigma: f32) -> Vec<Model> {
    let s = f64::from(sigma);
    let mut v = vec![Model {
        sensor: BearingSensor::bounded(sigma).unwrap(),
        noise: RefNoise::Bounded { sigma: s },
        name: format!("bounded sigma {sigma}"),
    }];
    for eps in [0.0f32, 0.05, 0.2] {
        v.push(Model {
            sensor: BearingSensor::wrapped(sigma, eps).unwrap(),
            noise: RefNoise::Wrapped {
                sigma: s,
                eps: f64::from(eps),
            },
            name: format!("wrapped sigma {sigma} eps {eps}"),
        });
    }
    v
}

/// A vehicle that sees `p` within `4 sigma` of bearing +pi or -pi.
fn seam_vehicle(rng: &mut Rng, p: &State<2>, sigma: f32) -> Vector2<f32> {
    let d = 4.0 * f64::from(sigma) * f64::from(rng.uniform());
    let b = if rng.below(2) == 0 { PI - d } else { -PI + d };
    r::vehicle_seeing([p[0], p[1]], b as f32, rng.uniform_in(2.0, 30.0))
}

/// Core error of an unclamped MI against the reference.
fn err(core: &MiResult, reference: &RefMi) -> f64 {
    f64::from(core.h_z) - f64::from(core.h_z_given_theta) - reference.mi
}

/// Checks one core result against the reference: unclamped and clamped MI within
/// `tol`, `H(z | theta)` within the f32 floor. Returns the unclamped error.
fn check(core: &MiResult, reference: &RefMi, tol: f64, what: &dyn Fn() -> String) -> f64 {
    let e = err(core, reference);
    assert!(
        e.abs() <= tol,
        "{}: error {e:.3e} > {tol:.3e}; core {core:?} ref {reference:?}",
        what()
    );
    let clamped = f64::from(core.mi) - reference.mi.max(0.0);
    assert!(clamped.abs() <= tol, "{}: clamped {clamped:.3e}", what());
    let dc = f64::from(core.h_z_given_theta) - reference.h_z_given_theta;
    assert!(
        dc.abs() <= r::F32_FLOOR,
        "{}: H(z|theta) off by {dc:.3e}",
        what()
    );
    e
}

/// Largest |error| per model and path.
#[derive(Debug, Clone, Copy, Default)]
struct Worst {
    fast: f64,
    direct: f64,
    /// Bounded model: largest |direct error - predicted end error|.
    direct_residual: f64,
}

/// Single-vehicle accuracy over `configs` random configurations (every other one at
/// the seam) of at most `max_n` particles, at `sigma` and `q` bins.
fn single_sweep(sigma: f32, q: usize, configs: usize, max_n: usize, seed: u64) -> Vec<Worst> {
    let sizes = [1usize, 4096, 10, 1000, 100, 2500, 37, 300];
    let ms = models(sigma);
    let quads: Vec<Quadrature<QMAX>> = ms
        .iter()
        .map(|m| Quadrature::new(m.sensor.noise(), q).unwrap())
        .collect();
    let mut scratch = Box::new(Scratch::new());
    let mut rng = Rng::new(seed);
    let mut worst = vec![Worst::default(); ms.len()];
    for case in 0..configs {
        let n = sizes[case % sizes.len()].min(max_n);
        let cloud = r::random_cloud(&mut rng, n);
        let filter = cloud.filter::<CAP>();
        let rc = RefCloud::from_filter(&*filter);
        let seam = case % 2 == 0;
        let at = if seam {
            seam_vehicle(&mut rng, &cloud.states[0], sigma)
        } else {
            r::random_vehicle(&mut rng)
        };
        let bearings = rc.bearings(r::widen(at));
        for (i, (m, quad)) in ms.iter().zip(&quads).enumerate() {
            let what = || format!("{} Q {q}, {}, at {at:?} (seam {seam})", m.name, cloud.label);
            let reference = r::single(&m.noise, &rc, r::widen(at));
            let w = &mut worst[i];
            for path in [Path::Fast, Path::Direct] {
                let method = match path {
                    Path::Fast => MiMethod::Fast,
                    Path::Direct => MiMethod::Direct,
                };
                let mi = Mi::new(&m.sensor, quad, method).unwrap();
                let got = mi.single(&*filter, at, &mut scratch).unwrap();
                let tol = r::single_tolerance(path, &m.noise, q);
                let e = check(&got, &reference, tol, &what);
                match path {
                    Path::Fast => w.fast = w.fast.max(e.abs()),
                    Path::Direct => {
                        w.direct = w.direct.max(e.abs());
                        // The direct path is the midpoint rule of the exact density
                        // with the end correction applied by the core: what is left is
                        // the interior residual, a tiny fraction of the uncorrected
                        // end term, and f32 rounding.
                        let pred = r::midpoint_end_error(&m.noise, rc.weights(), &bearings, q);
                        let rest = e.abs();
                        let tol = r::direct_residual(f64::from(sigma), q)
                            + r::end_fraction(f64::from(sigma), q) * pred.abs()
                            + r::F32_FLOOR;
                        assert!(
                            rest <= tol,
                            "{}: {e:.3e} (uncorrected end term {pred:.3e})",
                            what()
                        );
                        w.direct_residual = w.direct_residual.max(rest);
                    }
                }
            }
        }
    }
    for (m, w) in ms.iter().zip(&worst) {
        eprintln!(
            "single {} Q {q} (sigma Q {:.1}): max |err| fast {:.2e} (tol {:.2e}), direct {:.2e} \
             (tol {:.2e}), direct residual {:.2e}",
            m.name,
            f64::from(sigma) * q as f64,
            w.fast,
            r::single_tolerance(Path::Fast, &m.noise, q),
            w.direct,
            r::single_tolerance(Path::Direct, &m.noise, q),
            w.direct_residual,
        );
    }
    worst
}

#[test]
fn single_matches_reference_at_sigma_0_1_q_256() {
    let worst = single_sweep(0.1, 256, 32, CAP, 1);
    for (i, w) in worst.iter().enumerate() {
        // The headline fast tolerance holds for every model.
        assert!(w.fast <= HEADLINE_FAST, "model {i}: fast {:.3e}", w.fast);
        // And the headline direct tolerance, for every model (the bounded one thanks
        // to the core's end correction; see `seam_bounded_direct_single`).
        assert!(
            w.direct <= HEADLINE_DIRECT,
            "model {i}: direct {:.3e}",
            w.direct
        );
    }
}

#[test]
fn single_error_follows_the_sigma_law() {
    // sigma in {0.05, 0.1, 0.2, 0.4} at Q = 256: sigma Q = 12.8 .. 102.4.
    let mut fast = Vec::new();
    for sigma in [0.05f32, 0.2, 0.4] {
        let w = single_sweep(sigma, 256, 10, 1000, 10 + (sigma * 100.0) as u64);
        fast.push(w[1].fast);
    }
    // The wrapped eps = 0 fast error falls as sigma Q grows (not just bounded by it).
    assert!(fast[0] > fast[1] && fast[0] > fast[2], "{fast:?}");
}

#[test]
fn single_error_follows_the_q_law() {
    // Q in {64, 128, 512} at sigma = 0.1: sigma Q = 6.4, 12.8, 51.2.
    let mut fast = Vec::new();
    for q in [64usize, 128, 512] {
        let w = single_sweep(0.1, q, 10, 1000, 20 + q as u64);
        fast.push(w[1].fast);
    }
    // Cubic in h / sigma: halving the bins multiplies the wrapped fast error by ~8
    // (at least 3 here, allowing for the f32 floor at Q = 128).
    assert!(fast[0] > 3.0 * fast[1], "{fast:?}");
    assert!(fast[1] > fast[2], "{fast:?}");
}

/// Two vehicles for a pair configuration: random, or both at the seam.
fn pair_vehicles(
    rng: &mut Rng,
    cloud: &TestCloud,
    sigma: f32,
    seam: bool,
) -> (Vector2<f32>, Vector2<f32>) {
    if seam {
        let p = &cloud.states[0];
        (seam_vehicle(rng, p, sigma), seam_vehicle(rng, p, sigma))
    } else {
        (r::random_vehicle(rng), r::random_vehicle(rng))
    }
}

/// Pairwise accuracy of the given models on `configs` random configurations with
/// 200..500 particles (and single points), for each `(q, path)`; `max_n` caps the
/// particle count (the direct pairwise path is O(N Q^2)).
fn pair_sweep(which: &[usize], runs: &[(usize, Path)], configs: usize, max_n: usize, seed: u64) {
    let sigma = 0.1f32;
    let all = models(sigma);
    let mut scratch = Box::new(Scratch::new());
    let mut rng = Rng::new(seed);
    let mut worst = vec![vec![0.0f64; runs.len()]; all.len()];
    for case in 0..configs {
        let n = [200usize, 1, 500, 350][case % 4].min(max_n);
        let cloud = r::random_cloud(&mut rng, n);
        let filter = cloud.filter::<CAP>();
        let rc = RefCloud::from_filter(&*filter);
        let seam = case % 2 == 1;
        let (a, b) = pair_vehicles(&mut rng, &cloud, sigma, seam);
        for &i in which {
            let m = &all[i];
            let reference = r::pair(&m.noise, &rc, r::widen(a), r::widen(b));
            for (k, &(q, path)) in runs.iter().enumerate() {
                let quad = Quadrature::<QMAX>::new(m.sensor.noise(), q).unwrap();
                let method = match path {
                    Path::Fast => MiMethod::Fast,
                    Path::Direct => MiMethod::Direct,
                };
                let mi = Mi::new(&m.sensor, &quad, method).unwrap();
                let got = mi.pair(&*filter, a, b, &mut scratch).unwrap();
                let tol = r::pair_tolerance(path, &m.noise, q, reference.abs_integrand);
                let what = || format!("{} {path:?} Q {q}, {}, seam {seam}", m.name, cloud.label);
                // H(z_a, z_b | theta) is two per-particle sums: the f32 floor twice.
                let e = err(&got, &reference);
                assert!(
                    e.abs() <= tol,
                    "{}: error {e:.3e} > {tol:.3e}; {got:?} vs {reference:?}",
                    what()
                );
                let dc = f64::from(got.h_z_given_theta) - reference.h_z_given_theta;
                assert!(dc.abs() <= 2.0 * r::F32_FLOOR, "{}: {dc:.3e}", what());
                worst[i][k] = worst[i][k].max(e.abs());
            }
        }
    }
    for &i in which {
        for (k, &(q, path)) in runs.iter().enumerate() {
            eprintln!(
                "pair {} {path:?} Q {q}: max |err| {:.2e}",
                all[i].name, worst[i][k]
            );
        }
    }
}

const MODEST: [(usize, Path); 4] = [
    (64, Path::Direct),
    (128, Path::Direct),
    (64, Path::Fast),
    (128, Path::Fast),
];

#[test]
fn pair_at_modest_q_bounded_and_clutter_free() {
    pair_sweep(&[0, 1], &MODEST, 6, 300, 31);
}

#[test]
fn pair_at_modest_q_with_clutter() {
    pair_sweep(&[2, 3], &MODEST, 6, 300, 32);
}

#[test]
fn pair_fast_at_q_256() {
    // Measured: bounded 4.6e-4, wrapped eps 0 / 0.05 / 0.2 7.4e-5 / 6.0e-5 / 3.8e-5.
    // The hard parts are the f32 summation of 65536 cells (`pair_f32_summation`) and
    // the bounded model's end terms on both axes (`seam_*`).
    pair_sweep(&[0, 1, 2, 3], &[(256, Path::Fast)], 10, 500, 33);
}

/// Two particles, `(x0, y0)` and `(x1, y1)`, equal weights.
fn two_points(p: [[f32; 2]; 2]) -> Box<ParticleFilter<CAP>> {
    TestCloud {
        states: p.iter().map(|q| State::<2>::new(q[0], q[1])).collect(),
        weights: vec![1.0, 1.0],
        label: format!("two points {p:?}"),
    }
    .filter::<CAP>()
}

/// Seen from the origin, these two sit at bearings -pi + 0.100 and -pi + 0.129: next
/// to the lower end of the bounded domain.
const SEAM_PAIR: [[f32; 2]; 2] = [[-10.0, -1.0], [-10.0, -1.3]];

/// Seen from `clutter_vehicles()`, these two sit at bearings (-3.000, -2.952) and
/// (-1.500, -1.403); with clutter every one of the Q^2 cells is occupied.
const CLUTTER_PAIR: [[f32; 2]; 2] = [[0.0, 0.0], [0.0, 0.5]];

fn clutter_vehicles() -> (Vector2<f32>, Vector2<f32>) {
    (
        r::vehicle_seeing([0.0, 0.0], -3.0, 10.0),
        r::vehicle_seeing([0.0, 0.0], -1.5, 5.0),
    )
}

/// The core's `mi` minus the reference MI (both clamped at 0).
fn mi_error(core: &MiResult, reference: &RefMi) -> f64 {
    f64::from(core.mi) - reference.mi.max(0.0)
}

#[test]
/// Regression: before the end correction this was -1.0e-3 (> 5e-4).
fn seam_bounded_direct_single() {
    // Exact MI 0.009734 nats; the core's direct path gives 0.008711 (-1.02e-3), its
    // fast path 0.008713. The Q-bin midpoint H(z) misses the end term
    // -(h^2/24)(F'(pi) - F'(-pi)) of F = -p ln p, which does not vanish at the ends of
    // the bounded domain, while H(z|theta) comes from an accurate table.
    let sensor = BearingSensor::bounded(0.1).unwrap();
    let noise = RefNoise::Bounded {
        sigma: f64::from(0.1f32),
    };
    let quad = Quadrature::<QMAX>::new(sensor.noise(), 256).unwrap();
    let mi = Mi::new(&sensor, &quad, MiMethod::Direct).unwrap();
    let f = two_points(SEAM_PAIR);
    let at = Vector2::new(0.0, 0.0);
    let got = mi.single(&*f, at, &mut Box::new(Scratch::new())).unwrap();
    let reference = r::single(&noise, &RefCloud::from_filter(&*f), r::widen(at));
    let e = mi_error(&got, &reference);
    assert!(
        e.abs() <= HEADLINE_DIRECT,
        "{got:?} vs {reference:?}: {e:.3e}"
    );
}

#[test]
/// One plain f32 sum over the Q^2 cells would err by -3.3e-3 here.
fn pair_f32_summation() {
    // Wrapped model, sigma 0.1, eps 0.02, Q = 256. Exact MI 0.029856 nats; fast
    // 0.026641 (-3.21e-3), direct 0.026542 (-3.31e-3). Every cell carries clutter;
    // after the peak rows the running f32 sum is ~2000 (in cell units) and each of the
    // remaining ~60 000 additions of ~1e-4 rounds with the same bias. Summing the
    // same cell values in f64 instead recovers the midpoint rule's value to 1e-7, so
    // this is rounding, not quadrature (one particle: -3.2e-3 at Q = 256, -3.8e-3 at
    // Q = 512). Per-row partial sums or compensated summation would remove it.
    let sensor = BearingSensor::wrapped(0.1, 0.02).unwrap();
    let noise = RefNoise::Wrapped {
        sigma: f64::from(0.1f32),
        eps: f64::from(0.02f32),
    };
    let quad = Quadrature::<QMAX>::new(sensor.noise(), 256).unwrap();
    let (a, b) = clutter_vehicles();
    let f = two_points(CLUTTER_PAIR);
    let reference = r::pair(
        &noise,
        &RefCloud::from_filter(&*f),
        r::widen(a),
        r::widen(b),
    );
    let mut scratch = Box::new(Scratch::new());
    for (method, tol) in [
        (MiMethod::Fast, HEADLINE_FAST),
        (MiMethod::Direct, HEADLINE_DIRECT),
    ] {
        let mi = Mi::new(&sensor, &quad, method).unwrap();
        let got = mi.pair(&*f, a, b, &mut scratch).unwrap();
        let e = mi_error(&got, &reference);
        assert!(
            e.abs() <= tol,
            "{method:?} {got:?} vs {reference:?}: {e:.3e}"
        );
    }
}

#[test]
/// Regression: before the end correction and compensated sums this was -4.0e-3.
fn seam_bounded_fast_pair() {
    // Both vehicles see the cloud next to an end of the bounded domain (bearings
    // -pi + 0.10.. from one, pi - 0.13.. from the other), so the end terms of both
    // axes count, with the clutter-like floor of the cut-off tails in every cell on
    // top. Exact MI 0.019281 nats; the fast path gives 0.015254 (-4.0e-3).
    let sensor = BearingSensor::bounded(0.1).unwrap();
    let noise = RefNoise::Bounded {
        sigma: f64::from(0.1f32),
    };
    let quad = Quadrature::<QMAX>::new(sensor.noise(), 256).unwrap();
    let mi = Mi::new(&sensor, &quad, MiMethod::Fast).unwrap();
    let f = two_points(SEAM_PAIR);
    let (a, b) = (Vector2::new(0.0, 0.0), Vector2::new(0.0, -2.3));
    let got = mi.pair(&*f, a, b, &mut Box::new(Scratch::new())).unwrap();
    let reference = r::pair(
        &noise,
        &RefCloud::from_filter(&*f),
        r::widen(a),
        r::widen(b),
    );
    let e = mi_error(&got, &reference);
    assert!(
        e.abs() <= HEADLINE_FAST,
        "{got:?} vs {reference:?}: {e:.3e}"
    );
}
