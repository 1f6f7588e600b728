//! Accuracy of the core's MI for a range sensor with a maximum range (a return
//! density plus the "no return" point mass) against the f64 reference
//! `cosearch_tests::range_ref`, on both noise scales, for the fast and direct
//! paths, one vehicle and pairs.
//!
//! Clouds and vehicles are the bearing tests' (`mi_ref::random_cloud`,
//! `random_vehicle`): uniform, blobs of spread 0.05..10 m, mixtures and single
//! points over a 40 m field seen from in and around it, so the maximum range
//! (30 m) cuts through many of them. Errors are on the unclamped
//! `h_z - h_z_given_theta`.
//!
//! Tolerances, nats, as for bearings a function of `x = h / sigma` of the grid:
//! - fast: `x^3 / 50` (the cloud-in-cell residual, `info/quadrature.rs`);
//! - both paths: the midpoint rule's end term at the maximum range, where the
//!   return density is cut off, `(h^2 / 24) |F'(c)|` with `F = -p ln p`, taken as
//!   `0.02 x^2` (an envelope for these sensors: the densities at c of their
//!   clouds stay below about `0.5 / sigma`);
//! - the f32 floor `mi_ref::F32_FLOOR`;
//! - a pair, twice the sum (two axes).
//!
//! Measured maxima (`--nocapture` prints them), Q = 256: one vehicle, fast /
//! direct, 3.0e-5 / 1.1e-5 (metres) and 5.5e-5 / 3.5e-5 (log); a pair, fast /
//! direct, 8.2e-5 / 4.7e-6 and 1.1e-4 / 9.3e-5; coarser pair grids, fast,
//! 128 bins 1.0e-3 (metres, x = 0.33) and 5.2e-3 (log, x = 0.32), 64 bins
//! 5.1e-3 (x = 0.67) and 2.2e-2 (x = 0.65), within 2 (0.02 x^2 + x^3 / 50).

use cosearch_core::{
    Mi, MiMethod, MiScratch, NoiseModel, Quadrature, RangeConfig, RangeScale, RangeSensor, Rng,
    Sensor,
};
use cosearch_tests::mi_ref::{self as r, RefCloud};
use cosearch_tests::range_ref::RefRange;

const CAP: usize = 4096;
const QMAX: usize = 512;
type Scratch = MiScratch<CAP, { cosearch_tests::full_work(CAP, QMAX) }>;

fn sensors() -> Vec<(RangeSensor, RefRange, &'static str)> {
    let mut v = Vec::new();
    for (scale, sigma, name) in [
        (RangeScale::Metres, 1.0f32, "metres"),
        (RangeScale::Log, 0.1, "log"),
    ] {
        let config = RangeConfig {
            sigma,
            scale,
            max_range: 30.0,
            altitude: 2.0,
            miss: 0.02,
        };
        let reference = RefRange {
            sigma: f64::from(sigma),
            log: scale == RangeScale::Log,
            max_range: 30.0,
            altitude: 2.0,
            miss: f64::from(0.02f32),
        };
        v.push((RangeSensor::new(config).unwrap(), reference, name));
    }
    v
}

/// `x = h / sigma` of the grid of `q` bins.
fn x_of(quad: &Quadrature<QMAX>, sensor: &RangeSensor) -> f64 {
    f64::from(quad.bin_width() / sensor.noise().sigma())
}

fn tolerance(x: f64, fast: bool) -> f64 {
    let end = 0.02 * x * x;
    let cic = if fast { x * x * x / 50.0 } else { 0.0 };
    end + cic + r::F32_FLOOR
}

#[test]
fn single_vehicle_mi_matches_the_f64_reference() {
    let mut scratch = Box::new(Scratch::new());
    let mut rng = Rng::new(0x5a17);
    for (sensor, reference, name) in sensors() {
        let mut worst = [0.0f64; 2];
        for case in 0..40 {
            let n = [300usize, 1, 800, 50][case % 4];
            let cloud = r::random_cloud(&mut rng, n);
            let filter = cloud.filter::<CAP>();
            let rc = RefCloud::from_filter(&*filter);
            let at = r::random_vehicle(&mut rng);
            let (i_ref, _, hc_ref) = reference.single(&rc, r::widen(at));
            let quad = Quadrature::<QMAX>::new(sensor.noise(), 256).unwrap();
            let x = x_of(&quad, &sensor);
            for (k, method) in [MiMethod::Fast, MiMethod::Direct].into_iter().enumerate() {
                let mi = Mi::new(&sensor, &quad, method).unwrap();
                let got = mi.single(&*filter, at, &mut scratch).unwrap();
                let e = f64::from(got.h_z) - f64::from(got.h_z_given_theta) - i_ref;
                let tol = tolerance(x, k == 0);
                assert!(
                    e.abs() <= tol,
                    "{name} {method:?} case {case} ({}): error {e:.3e} > {tol:.3e}, core {got:?}, ref I {i_ref}",
                    cloud.label
                );
                let dc = f64::from(got.h_z_given_theta) - hc_ref;
                assert!(
                    dc.abs() <= r::F32_FLOOR,
                    "{name}: H(z|theta) off by {dc:.3e}"
                );
                worst[k] = worst[k].max(e.abs());
            }
        }
        println!(
            "single {name}: fast {:.2e}, direct {:.2e}",
            worst[0], worst[1]
        );
    }
}

#[test]
fn pairwise_mi_matches_the_f64_reference() {
    let mut scratch = Box::new(Scratch::new());
    let mut rng = Rng::new(0x9a17);
    for (sensor, reference, name) in sensors() {
        let mut worst = [0.0f64; 4];
        for case in 0..10 {
            let n = [150usize, 1, 200, 60][case % 4];
            let cloud = r::random_cloud(&mut rng, n);
            let filter = cloud.filter::<CAP>();
            let rc = RefCloud::from_filter(&*filter);
            let (a, b) = (r::random_vehicle(&mut rng), r::random_vehicle(&mut rng));
            let (i_ref, _, _) = reference.pair(&rc, r::widen(a), r::widen(b));
            let runs = [
                (256, MiMethod::Fast),
                (256, MiMethod::Direct),
                (128, MiMethod::Fast),
                (64, MiMethod::Fast),
            ];
            for (k, (q, method)) in runs.into_iter().enumerate() {
                let quad = Quadrature::<QMAX>::new(sensor.noise(), q).unwrap();
                let x = x_of(&quad, &sensor);
                let mi = Mi::new(&sensor, &quad, method).unwrap();
                let got = mi.pair(&*filter, a, b, &mut scratch).unwrap();
                let e = f64::from(got.h_z) - f64::from(got.h_z_given_theta) - i_ref;
                // Two axes: twice each term.
                let tol = 2.0 * tolerance(x, method == MiMethod::Fast);
                assert!(
                    e.abs() <= tol,
                    "{name} {method:?} Q {q} case {case} ({}): error {e:.3e} > {tol:.3e}, core {got:?}, ref I {i_ref}",
                    cloud.label
                );
                worst[k] = worst[k].max(e.abs());
            }
        }
        println!(
            "pair {name}: fast 256 {:.2e}, direct 256 {:.2e}, fast 128 {:.2e}, fast 64 {:.2e}",
            worst[0], worst[1], worst[2], worst[3]
        );
    }
}
