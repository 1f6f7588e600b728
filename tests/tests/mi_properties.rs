//! Property tests of the MI engine (`cosearch_core::info`): entropy bounds, the
//! weight-entropy bound, permutation invariance, collapsed clouds, monotonicity in
//! the number of measurements, the two-vehicle pairwise objective against the exact
//! joint MI (and the f64 reference), typed errors for non-finite positions, and
//! finiteness.
//!
//! Tolerances come from the error budget in `cosearch_tests::mi_ref`
//! (`single_tolerance`, `pair_tolerance`), see `tests/mi_accuracy.rs`.
//!
//! On "MI <= H(z)": for differential entropy that bound is false in general.
//! `I = H(z) - H(z|theta)`, and `H(z|theta) = sum_k w_k c(psi_k)` is negative when the
//! noise is narrow (`c = ln(sigma sqrt(2 pi e)) = -0.88` nats at sigma = 0.1), so an
//! informative cloud has `I > H(z)` (`mi_can_exceed_h_z_for_narrow_noise` shows one).
//! What holds is `H(z) <= ln(2 pi)` (the uniform density maximizes entropy on Z) and
//! `I <= H(z) - min_psi c(psi)`, which reduces to the literal claim only when
//! `min c >= 0` (sigma >= 0.242 for the Gaussian peak); both are asserted.

use cosearch_core::info::weight_entropy;
use cosearch_core::{
    BearingSensor, Mi, MiError, MiMethod, MiResult, MiScratch, ParticleFilter, Quadrature, Rng,
    Sensor, State,
};
use cosearch_tests::mi_ref::{self as r, Path, RefCloud, RefNoise, TestCloud, F32_UNIT_ROUNDOFF};
use nalgebra::Vector2;
use proptest::prelude::*;
use proptest::test_runner::Config as ProptestConfig;
use std::f64::consts::{E, PI, TAU};

const CAP: usize = 512;
const QMAX: usize = 256;
type Scratch = MiScratch<CAP, { cosearch_tests::full_work(CAP, QMAX) }>;

fn cases(n: u32) -> ProptestConfig {
    ProptestConfig {
        cases: n,
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

/// Model `kind`: 0 bounded, 1..=3 wrapped with eps 0, 0.05, 0.2.
fn model(kind: usize, sigma: f32) -> (BearingSensor, RefNoise) {
    let s = f64::from(sigma);
    match kind {
        0 => (
            BearingSensor::bounded(sigma).unwrap(),
            RefNoise::Bounded { sigma: s },
        ),
        k => {
            let eps = [0.0f32, 0.05, 0.2][k - 1];
            (
                BearingSensor::wrapped(sigma, eps).unwrap(),
                RefNoise::Wrapped {
                    sigma: s,
                    eps: f64::from(eps),
                },
            )
        }
    }
}

/// `min_psi c(psi)` of the model (by symmetry over psi in [0, pi]).
fn min_conditional_entropy(noise: &RefNoise) -> f64 {
    (0..=64)
        .map(|i| noise.conditional_entropy(PI * (1.0 - i as f64 / 64.0) - 1e-12))
        .fold(f64::INFINITY, f64::min)
}

/// Upper bound of `int |p ln p|` for `n` vehicles: `int |p ln p| = H + 2 int_{p>1} p ln p
/// <= n ln(2 pi) + 2 max(0, ln p_max)`, `p_max <= (g_max + f_max)^n`.
fn abs_integrand_bound(sigma: f64, n: usize) -> f64 {
    let p_max = (1.0 / (sigma * TAU.sqrt()) + 1.0 / TAU).powi(n as i32);
    n as f64 * TAU.ln() + 2.0 * p_max.ln().max(0.0)
}

/// Worst-case change of an f32 evaluation when the order of its particle sums
/// changes: every per-bin (or per-cell) sum of up to `n` terms moves by `n u` relative,
/// which moves `H` by at most `n u int p |ln p + 1|` and `H(z|theta)` by `n u max |c|`.
fn order_tolerance(n: usize, noise: &RefNoise, vehicles: usize) -> f64 {
    let s = noise.sigma();
    let c_max = (0.5 * (TAU * E * s * s).ln()).abs() + TAU.ln();
    2.0 * n as f64
        * F32_UNIT_ROUNDOFF
        * (1.0 + abs_integrand_bound(s, vehicles) + vehicles as f64 * c_max)
        + 1e-6
}

/// A vehicle for a cloud: random, seeing the first particle at the seam, on a
/// particle, or far away.
fn vehicle(rng: &mut Rng, cloud: &TestCloud, how: usize) -> Vector2<f32> {
    let p = cloud.states[0];
    match how {
        0 => r::random_vehicle(rng),
        1 => {
            let d = 0.4 * rng.uniform();
            r::vehicle_seeing([p[0], p[1]], std::f32::consts::PI - d, 5.0)
        }
        2 => Vector2::new(p[0], p[1]),
        _ => Vector2::new(3.0e5, -1.0e5),
    }
}

fn mi_of<'a>(
    sensor: &'a BearingSensor,
    quad: &'a Quadrature<QMAX>,
    path: Path,
) -> Mi<'a, BearingSensor, QMAX> {
    let method = match path {
        Path::Fast => MiMethod::Fast,
        Path::Direct => MiMethod::Direct,
    };
    Mi::new(sensor, quad, method).unwrap()
}

fn finite(m: &MiResult) -> bool {
    m.mi.is_finite() && m.h_z.is_finite() && m.h_z_given_theta.is_finite() && m.mi >= 0.0
}

fn path_strategy() -> impl Strategy<Value = Path> {
    prop_oneof![Just(Path::Fast), Just(Path::Direct)]
}

proptest! {
    #![proptest_config(cases(40))]

    /// `H(z) <= ln(2 pi)`, `H(z|theta) >= min c`, `0 <= I <= H(z) - min c`, and the
    /// literal `I <= H(z)` where `min c >= 0`.
    #[test]
    fn entropy_bounds(
        seed in any::<u64>(),
        n in 1usize..=300,
        kind in 0usize..4,
        sigma in prop_oneof![Just(0.05f32), Just(0.1), Just(0.4), Just(1.0)],
        q in prop_oneof![Just(64usize), Just(128), Just(256)],
        how in 0usize..4,
        path in path_strategy(),
    ) {
        let mut rng = Rng::new(seed);
        let cloud = r::random_cloud(&mut rng, n);
        let f = cloud.filter::<CAP>();
        let (sensor, noise) = model(kind, sigma);
        let q = q.max(r::min_bins(f64::from(sigma)));
        let quad = Quadrature::<QMAX>::new(sensor.noise(), q).unwrap();
        let at = vehicle(&mut rng, &cloud, how);
        let got = mi_of(&sensor, &quad, path).single(&*f, at, &mut Box::new(Scratch::new())).unwrap();
        let tol = r::single_tolerance(path, &noise, q);
        let c_min = min_conditional_entropy(&noise);
        let (h, hc, mi) = (f64::from(got.h_z), f64::from(got.h_z_given_theta), f64::from(got.mi));
        prop_assert!(h <= TAU.ln() + tol, "{got:?}");
        prop_assert!(hc >= c_min - r::F32_FLOOR, "{got:?} c_min {c_min}");
        prop_assert!(h - hc >= -tol, "{got:?}");
        prop_assert!(mi <= h - c_min + tol, "{got:?}");
        if c_min >= 0.0 {
            prop_assert!(mi <= h + tol, "{got:?}");
        }
    }

    /// The MI about N values of theta cannot exceed their entropy, for one vehicle
    /// and for two.
    #[test]
    fn mi_below_weight_entropy(
        seed in any::<u64>(),
        n in 1usize..=200,
        kind in 0usize..4,
        sigma in prop_oneof![Just(0.05f32), Just(0.1), Just(0.3)],
        path in path_strategy(),
    ) {
        let mut rng = Rng::new(seed);
        let cloud = r::random_cloud(&mut rng, n);
        let f = cloud.filter::<CAP>();
        let (sensor, noise) = model(kind, sigma);
        let hw = f64::from(weight_entropy(&*f));
        let exact_hw = RefCloud::from_filter(&*f).weight_entropy();
        prop_assert!((hw - exact_hw).abs() <= 1e-5 + n as f64 * F32_UNIT_ROUNDOFF * 8.0);
        let mut scratch = Box::new(Scratch::new());
        let quad = Quadrature::<QMAX>::new(sensor.noise(), 256).unwrap();
        let a = r::random_vehicle(&mut rng);
        let single = mi_of(&sensor, &quad, path).single(&*f, a, &mut scratch).unwrap();
        prop_assert!(f64::from(single.mi) <= hw + r::single_tolerance(path, &noise, 256), "{single:?} H(w) {hw}");
        let q = r::min_bins(f64::from(sigma)).max(64);
        let quad = Quadrature::<QMAX>::new(sensor.noise(), q).unwrap();
        let b = r::random_vehicle(&mut rng);
        let pair = mi_of(&sensor, &quad, path).pair(&*f, a, b, &mut scratch).unwrap();
        let tol = r::pair_tolerance(path, &noise, q, abs_integrand_bound(f64::from(sigma), 2));
        prop_assert!(f64::from(pair.mi) <= hw + tol, "{pair:?} H(w) {hw}");
    }
}

proptest! {
    #![proptest_config(cases(32))]

    /// Shuffling the particles changes only the f32 summation order.
    #[test]
    fn permutation_invariance(
        seed in any::<u64>(),
        n in 2usize..=300,
        kind in 0usize..4,
        sigma in prop_oneof![Just(0.05f32), Just(0.1), Just(0.4)],
    ) {
        let mut rng = Rng::new(seed);
        let cloud = r::random_cloud(&mut rng, n);
        let mut shuffled = cloud.clone();
        for i in (1..n).rev() {
            let j = rng.below(i as u32 + 1) as usize;
            shuffled.states.swap(i, j);
            shuffled.weights.swap(i, j);
        }
        let (f, g) = (cloud.filter::<CAP>(), shuffled.filter::<CAP>());
        let (sensor, noise) = model(kind, sigma);
        let quad = Quadrature::<QMAX>::new(sensor.noise(), 128).unwrap();
        let (a, b) = (r::random_vehicle(&mut rng), vehicle(&mut rng, &cloud, 1));
        let mut scratch = Box::new(Scratch::new());
        for path in [Path::Fast, Path::Direct] {
            let mi = mi_of(&sensor, &quad, path);
            let (x, y) = (mi.single(&*f, a, &mut scratch).unwrap(), mi.single(&*g, a, &mut scratch).unwrap());
            let tol = order_tolerance(n, &noise, 1);
            prop_assert!((f64::from(x.h_z) - f64::from(y.h_z)).abs() <= tol, "{path:?} {x:?} {y:?}");
            prop_assert!((f64::from(x.h_z_given_theta) - f64::from(y.h_z_given_theta)).abs() <= tol);
        }
        let mi = mi_of(&sensor, &quad, Path::Fast);
        let (x, y) = (mi.pair(&*f, a, b, &mut scratch).unwrap(), mi.pair(&*g, a, b, &mut scratch).unwrap());
        let tol = order_tolerance(n, &noise, 2);
        prop_assert!((f64::from(x.h_z) - f64::from(y.h_z)).abs() <= tol, "{x:?} {y:?}");
    }

    /// All particles on one point: no information, within the quadrature tolerance.
    #[test]
    fn collapsed_cloud_carries_no_information(
        seed in any::<u64>(),
        n in 1usize..=300,
        kind in 0usize..4,
        sigma in prop_oneof![Just(0.05f32), Just(0.1), Just(0.4)],
        q in prop_oneof![Just(64usize), Just(256)],
        how in 0usize..4,
    ) {
        let mut rng = Rng::new(seed);
        let p = State::<2>::new(rng.uniform_in(0.0, 40.0), rng.uniform_in(0.0, 40.0));
        let cloud = TestCloud {
            states: vec![p; n],
            weights: (0..n).map(|i| if i == 0 { 1.0 } else { rng.uniform() }).collect(),
            label: "collapsed".into(),
        };
        let f = cloud.filter::<CAP>();
        let (sensor, noise) = model(kind, sigma);
        let q = q.max(r::min_bins(f64::from(sigma)));
        let quad = Quadrature::<QMAX>::new(sensor.noise(), q).unwrap();
        let at = vehicle(&mut rng, &cloud, how);
        let mut scratch = Box::new(Scratch::new());
        for path in [Path::Fast, Path::Direct] {
            let got = mi_of(&sensor, &quad, path).single(&*f, at, &mut scratch).unwrap();
            let e = f64::from(got.h_z) - f64::from(got.h_z_given_theta);
            prop_assert!(e.abs() <= r::single_tolerance(path, &noise, q), "{path:?} {got:?}");
        }
        let b = r::random_vehicle(&mut rng);
        let got = mi_of(&sensor, &quad, Path::Fast).pair(&*f, at, b, &mut scratch).unwrap();
        let e = f64::from(got.h_z) - f64::from(got.h_z_given_theta);
        let tol = r::pair_tolerance(Path::Fast, &noise, q, abs_integrand_bound(f64::from(sigma), 2));
        prop_assert!(e.abs() <= tol, "{got:?}");
    }

    /// A second measurement cannot lose information: `I(z_i) <= I(z_i, z_j)`.
    #[test]
    fn pair_at_least_single(
        seed in any::<u64>(),
        n in 1usize..=300,
        kind in 0usize..4,
        sigma in prop_oneof![Just(0.1f32), Just(0.2)],
        path in path_strategy(),
    ) {
        let mut rng = Rng::new(seed);
        let cloud = r::random_cloud(&mut rng, n);
        let f = cloud.filter::<CAP>();
        let (sensor, noise) = model(kind, sigma);
        let quad = Quadrature::<QMAX>::new(sensor.noise(), 64).unwrap();
        let mi = mi_of(&sensor, &quad, path);
        let how = rng.below(4) as usize;
        let (a, b) = (vehicle(&mut rng, &cloud, how), r::random_vehicle(&mut rng));
        let mut scratch = Box::new(Scratch::new());
        let one = mi.single(&*f, a, &mut scratch).unwrap();
        let two = mi.pair(&*f, a, b, &mut scratch).unwrap();
        let tol = r::single_tolerance(path, &noise, 64)
            + r::pair_tolerance(path, &noise, 64, abs_integrand_bound(f64::from(sigma), 2));
        prop_assert!(f64::from(one.mi) <= f64::from(two.mi) + tol, "{one:?} {two:?}");
    }
}

proptest! {
    #![proptest_config(cases(16))]

    /// For two vehicles the pairwise objective (Eq. 21 with n = 2) is the exact joint
    /// MI, and the joint MI matches the 2-D f64 reference.
    #[test]
    fn two_vehicle_pairwise_objective_is_the_joint_mi(
        seed in any::<u64>(),
        n in 1usize..=100,
        kind in 0usize..4,
        path in path_strategy(),
    ) {
        let mut rng = Rng::new(seed);
        let cloud = r::random_cloud(&mut rng, n);
        let f = cloud.filter::<CAP>();
        let (sensor, noise) = model(kind, 0.1);
        let quad = Quadrature::<QMAX>::new(sensor.noise(), 128).unwrap();
        let mi = mi_of(&sensor, &quad, path);
        let how = rng.below(4) as usize;
        let team = [vehicle(&mut rng, &cloud, how), r::random_vehicle(&mut rng)];
        let mut scratch = Box::new(Scratch::new());
        let joint = mi.joint(&*f, &team, &mut scratch).unwrap();
        let v0 = mi.pairwise_objective(&*f, &team, 0, &mut scratch).unwrap();
        prop_assert_eq!(v0, joint.mi);
        let reference = r::pair(&noise, &RefCloud::from_filter(&*f), r::widen(team[0]), r::widen(team[1]));
        let tol = r::pair_tolerance(path, &noise, 128, reference.abs_integrand);
        prop_assert!((f64::from(joint.mi) - reference.mi.max(0.0)).abs() <= tol, "{joint:?} {reference:?}");
        // Vehicle 1's view swaps the axes, which only the quadrature can tell apart.
        let v1 = mi.pairwise_objective(&*f, &team, 1, &mut scratch).unwrap();
        prop_assert!((f64::from(v1) - f64::from(joint.mi)).abs() <= 2.0 * tol, "{v1} {joint:?}");
    }
}

/// A position with at least one non-finite coordinate.
fn bad_position() -> impl Strategy<Value = Vector2<f32>> {
    let bad = prop_oneof![Just(f32::NAN), Just(f32::INFINITY), Just(f32::NEG_INFINITY)];
    let any_coord = prop_oneof![-100.0f32..100.0, bad.clone()];
    prop_oneof![
        (bad.clone(), any_coord.clone()).prop_map(|(x, y)| Vector2::new(x, y)),
        (any_coord, bad).prop_map(|(x, y)| Vector2::new(x, y)),
    ]
}

/// Finite positions including the awkward ones: huge, on a particle, sub-metre apart.
fn good_position() -> impl Strategy<Value = Vector2<f32>> {
    prop_oneof![
        (-50.0f32..100.0, -50.0f32..100.0).prop_map(|(x, y)| Vector2::new(x, y)),
        (-1e30f32..1e30, -1e30f32..1e30).prop_map(|(x, y)| Vector2::new(x, y)),
        Just(Vector2::new(10.0, 10.0)),
        Just(Vector2::new(10.0, 10.000_001)),
        Just(Vector2::new(f32::MAX, -f32::MAX)),
    ]
}

/// A small cloud with a particle at (10, 10).
fn small_cloud(seed: u64, n: usize) -> Box<ParticleFilter<CAP>> {
    let mut cloud = r::random_cloud(&mut Rng::new(seed), n);
    cloud.states[0] = State::<2>::new(10.0, 10.0);
    cloud.filter::<CAP>()
}

proptest! {
    #![proptest_config(cases(48))]

    /// Any non-finite vehicle position gives `Err(NonFinitePosition)`, whichever slot
    /// it is in, for every entry point.
    #[test]
    fn non_finite_positions_are_rejected(
        seed in any::<u64>(),
        bad in bad_position(),
        good in good_position(),
        slot in 0usize..3,
        kind in 0usize..4,
        path in path_strategy(),
    ) {
        let f = small_cloud(seed, 20);
        let (sensor, _) = model(kind, 0.1);
        let quad = Quadrature::<QMAX>::new(sensor.noise(), 16).unwrap();
        let mi = mi_of(&sensor, &quad, path);
        let mut s = Box::new(Scratch::new());
        let e = Err(MiError::NonFinitePosition);
        prop_assert_eq!(mi.single(&*f, bad, &mut s), e);
        prop_assert_eq!(mi.pair(&*f, bad, good, &mut s), e);
        prop_assert_eq!(mi.pair(&*f, good, bad, &mut s), e);
        let mut team = [good, good, good];
        team[slot] = bad;
        for len in 1..=3 {
            if slot < len {
                prop_assert_eq!(mi.joint(&*f, &team[..len], &mut s), e);
                for i in 0..len {
                    prop_assert_eq!(mi.pairwise_objective(&*f, &team[..len], i, &mut s), e.map(|m| m.mi));
                }
            }
        }
    }

    /// Finite positions, however awkward, give finite results with `mi >= 0`.
    #[test]
    fn results_are_finite(
        seed in any::<u64>(),
        n in 1usize..=60,
        team in proptest::collection::vec(good_position(), 1..=4),
        kind in 0usize..4,
        sigma in prop_oneof![Just(0.01f32), Just(0.1), Just(3.0)],
        q in prop_oneof![Just(4usize), Just(16), Just(64)],
        path in path_strategy(),
    ) {
        let f = small_cloud(seed, n);
        let (sensor, _) = model(kind, sigma);
        let quad = Quadrature::<QMAX>::new(sensor.noise(), q).unwrap();
        let mi = mi_of(&sensor, &quad, path);
        let mut s = Box::new(Scratch::new());
        let single = mi.single(&*f, team[0], &mut s).unwrap();
        prop_assert!(finite(&single), "{single:?}");
        let other = *team.last().unwrap();
        let pair = mi.pair(&*f, team[0], other, &mut s).unwrap();
        prop_assert!(finite(&pair), "{pair:?}");
        for i in 0..team.len() {
            let v = mi.pairwise_objective(&*f, &team, i, &mut s).unwrap();
            prop_assert!(v.is_finite(), "{v}");
        }
        if team.len() <= 3 {
            let joint = mi.joint(&*f, &team, &mut s).unwrap();
            prop_assert!(finite(&joint), "{joint:?}");
        } else {
            prop_assert_eq!(mi.joint(&*f, &team, &mut s), Err(MiError::TeamSize));
        }
    }
}

#[test]
fn mi_can_exceed_h_z_for_narrow_noise() {
    // Why the literal "MI <= H(z)" is not asserted: a uniform cloud seen at sigma 0.1
    // has H(z|theta) = -0.88 < 0, so I = H(z) + 0.88 > H(z).
    let mut rng = Rng::new(4);
    let cloud = TestCloud {
        states: (0..300)
            .map(|_| State::<2>::new(rng.uniform_in(0.0, 40.0), rng.uniform_in(0.0, 40.0)))
            .collect(),
        weights: vec![1.0; 300],
        label: "uniform".into(),
    };
    let f = cloud.filter::<CAP>();
    let (sensor, _) = model(1, 0.1);
    let quad = Quadrature::<QMAX>::new(sensor.noise(), 256).unwrap();
    let got = mi_of(&sensor, &quad, Path::Fast)
        .single(&*f, Vector2::new(20.0, -5.0), &mut Box::new(Scratch::new()))
        .unwrap();
    assert!(got.h_z_given_theta < -0.8, "{got:?}");
    assert!(got.mi > got.h_z + 0.8, "{got:?}");
}
