//! What the MI paths share, tested across them: sessions against fresh calls,
//! the scratch's work checks, grids of another model, fast against direct.

extern crate std;
use super::CHUNK;
use super::*;
use crate::filter::{Domain, FilterConfig, Prior, State};
use crate::rng::Rng;
use crate::sensor::BearingSensor;
use std::boxed::Box;

type Pf = ParticleFilter<2000>;
/// Work of a 256-bin pair grid at sigma = 0.1: (2 * 21 + 1 + 8) * 256 floats.
const WORK_256: usize = 13_056;
type Scratch256 = MiScratch<2000, WORK_256>;

fn cloud(seed: u64, center: (f32, f32), spread: f32, n: usize) -> Box<Pf> {
    let domain = Domain::new([0.0, 0.0], [40.0, 40.0]).unwrap();
    let prior = Prior::Gaussian {
        mean: State::<2>::new(center.0, center.1),
        std: State::<2>::new(spread, spread),
    };
    let mut f = Box::new(
        Pf::new(
            domain,
            FilterConfig::default(),
            n,
            &prior,
            &mut Rng::new(seed),
        )
        .unwrap(),
    );
    let mut s = Box::new(crate::filter::FilterScratch::new());
    f.update(|x| -0.05 * (x[0] - center.0), &mut s).unwrap();
    f
}

#[test]
fn a_session_gives_the_bits_of_fresh_evaluations() {
    let sensors = [
        BearingSensor::bounded(0.1).unwrap(),
        BearingSensor::wrapped(0.1, 0.1).unwrap(),
    ];
    for sensor in &sensors {
        let quad = Quadrature::<256>::new(sensor.noise(), 256).unwrap();
        let pair_quad = Quadrature::<256>::new(sensor.noise(), 64).unwrap();
        let mi = Mi::with_pair_grid(sensor, &quad, &pair_quad, MiMethod::Fast).unwrap();
        let mut half = cloud(3, (20.0, 20.0), 6.0, 800);
        // Half the particles at weight exactly 0 (exp(-200) underflows f32).
        let mut s = Box::new(crate::filter::FilterScratch::new());
        half.update(|x| if x[0] < 20.0 { -200.0 } else { 0.0 }, &mut s)
            .unwrap();
        for f in [cloud(1, (25.0, 28.0), 4.0, 1000), half] {
            let (a, b, c) = (
                Vector2::new(5.0f32, 5.0),
                Vector2::new(9.0f32, 5.0),
                Vector2::new(5.0f32, 9.0),
            );
            let calls: [(Vector2<f32>, Option<Vector2<f32>>); 7] = [
                (a, Some(b)),
                (a, Some(c)),
                (a, None),
                (b, Some(a)),
                (a, Some(b)),
                (c, None),
                (c, Some(b)),
            ];
            let mut scratch = Box::new(Scratch256::new());
            // Another cloud's weights and side left in the scratch must not leak.
            mi.pair(&cloud(9, (10.0, 10.0), 2.0, 500), a, b, &mut scratch)
                .unwrap();
            let mut session = mi.session(&f, &mut scratch);
            for (x, y) in calls {
                let mut fresh = Box::new(Scratch256::new());
                let (got, want) = match y {
                    Some(y) => (
                        session.pair(x, y).unwrap(),
                        mi.pair(&f, x, y, &mut fresh).unwrap(),
                    ),
                    None => (
                        session.single(x).unwrap(),
                        mi.single(&f, x, &mut fresh).unwrap(),
                    ),
                };
                assert_eq!(got.mi.to_bits(), want.mi.to_bits(), "{x:?} {y:?}");
                assert_eq!(got.h_z.to_bits(), want.h_z.to_bits());
                assert_eq!(
                    got.h_z_given_theta.to_bits(),
                    want.h_z_given_theta.to_bits()
                );
            }
        }
    }
}

#[test]
fn a_grid_tabulated_for_another_model_is_refused() {
    let clean = BearingSensor::wrapped(0.1, 0.0).unwrap();
    let cluttered = BearingSensor::wrapped(0.1, 0.2).unwrap();
    let bounded = BearingSensor::bounded(0.1).unwrap();
    let quad = Quadrature::<64>::new(clean.noise(), 64).unwrap();
    for other in [&cluttered, &bounded] {
        let e = Mi::new(other, &quad, MiMethod::Fast).unwrap_err();
        assert_eq!(e, MiError::QuadratureMismatch);
    }
    assert!(Mi::new(&clean, &quad, MiMethod::Fast).is_ok());
}

#[test]
fn work_too_small_for_a_call_is_an_error() {
    let sensor = BearingSensor::bounded(0.1).unwrap();
    let quad = Quadrature::<256>::new(sensor.noise(), 256).unwrap();
    let mi = Mi::new(&sensor, &quad, MiMethod::Fast).unwrap();
    assert_eq!(mi.pair_work_floats(), WORK_256);
    assert_eq!(mi.single_work_floats(), 3 * 256 + CHUNK);
    let f = cloud(1, (20.0, 20.0), 4.0, 100);
    let (a, b, c) = (
        Vector2::new(5.0, 5.0),
        Vector2::new(35.0, 10.0),
        Vector2::new(5.0, 35.0),
    );
    let mut small = Box::new(MiScratch::<2000, { WORK_256 - 1 }>::new());
    assert_eq!(
        mi.pair(&f, a, b, &mut small),
        Err(MiError::ScratchTooSmall {
            needed: WORK_256,
            capacity: WORK_256 - 1
        })
    );
    let mut exact = Box::new(MiScratch::<2000, WORK_256>::new());
    assert!(mi.pair(&f, a, b, &mut exact).is_ok());
    assert!(mi.single(&f, a, &mut small).is_ok());
    let mut tiny = Box::new(MiScratch::<2000, { 3 * 256 + CHUNK - 1 }>::new());
    assert_eq!(
        mi.single(&f, a, &mut tiny),
        Err(MiError::ScratchTooSmall {
            needed: 3 * 256 + CHUNK,
            capacity: 3 * 256 + CHUNK - 1
        })
    );
    // The joint MI of three holds the cloud's predictions: 3 n + 3 Q.
    assert_eq!(mi.joint_work_floats(3, 100), 3 * 100 + 3 * 256);
    let mut joint = Box::new(MiScratch::<2000, { 3 * 100 + 3 * 256 }>::new());
    assert!(mi.joint(&f, &[a, b, c], &mut joint).is_ok());
    let mut short = Box::new(MiScratch::<2000, { 3 * 100 + 3 * 256 - 1 }>::new());
    assert!(matches!(
        mi.joint(&f, &[a, b, c], &mut short),
        Err(MiError::ScratchTooSmall { .. })
    ));
}

#[test]
fn fast_and_direct_agree_on_varied_clouds() {
    let mut scratch = Box::new(MiScratch::<2000, WORK_256>::new());
    for sensor in [
        BearingSensor::bounded(0.1).unwrap(),
        BearingSensor::wrapped(0.1, 0.05).unwrap(),
    ] {
        let quad = Quadrature::<256>::new(sensor.noise(), 256).unwrap();
        let fast = Mi::new(&sensor, &quad, MiMethod::Fast).unwrap();
        let direct = Mi::new(&sensor, &quad, MiMethod::Direct).unwrap();
        for (seed, c, sp) in [
            (1, (20.0, 20.0), 8.0),
            (2, (30.0, 30.0), 1.0),
            (3, (30.0, 30.0), 0.01),
            (4, (5.0, 20.0), 3.0),
        ] {
            let f = cloud(seed, c, sp, 1000);
            for at in [
                Vector2::new(5.0, 5.0),
                Vector2::new(35.0, 20.0),
                Vector2::new(20.0, 21.0),
            ] {
                let a = fast.single(&f, at, &mut scratch).unwrap();
                let b = direct.single(&f, at, &mut scratch).unwrap();
                // Third-order CIC residual, bounded by ~(h/sigma)^3/50 = 3e-4 (seen: 1e-5).
                assert!(
                    (a.h_z - b.h_z).abs() < 3e-4,
                    "{seed} {at:?}: {a:?} vs {b:?}"
                );
                assert_eq!(a.h_z_given_theta, b.h_z_given_theta);
            }
            // Direct pairwise is O(N Q^2): a smaller cloud keeps the test quick.
            let f = cloud(seed, c, sp, 200);
            let (x, y) = (Vector2::new(5.0, 5.0), Vector2::new(35.0, 10.0));
            let a = fast.pair(&f, x, y, &mut scratch).unwrap();
            let b = direct.pair(&f, x, y, &mut scratch).unwrap();
            assert!((a.h_z - b.h_z).abs() < 3e-4, "{seed}: {a:?} vs {b:?}");
        }
    }
}
