//! The 2-D optimizer (`optimize::maximize_2d`, default budget of 160 evaluations)
//! against brute force on a 101 x 101 grid over the control box, on random MI
//! landscapes.
//!
//! The landscape is f(u) = single-vehicle MI (fast path, bounded sensor sigma =
//! 0.1, Q = 64) of a measurement taken at `Dynamics::next_position(k, u)`. The
//! particle clouds are random: 1-3 Gaussian blobs plus a uniform part, N =
//! 200..500. In half the cases the first blob is 0.5-5 m from the vehicle, where the
//! landscape is rugged. The vehicle states are random too: anywhere in the 40 x 40
//! field, velocity up to 4 m/s per axis (paper dynamics dt = 1, u_max = 1,
//! v_max = 4).
//!
//! A case succeeds when the optimizer's value is >= the grid optimum minus 1 % of
//! |grid optimum|. Asserted: success in >= 95 % of the cases, both unseeded and
//! seeded with hover (as the planner's first call is), over all cases and over the
//! non-flat ones (those varying by more than 1 % over the box, >= half the cases);
//! and in every case the result lies in the box, the reported value is f at the
//! reported point (bit for bit), and the budget is respected.
//!
//! Measured (200 cases, 194 non-flat; `--nocapture` prints it): unseeded 200/200,
//! seeded 200/200. The optimizer beats the grid optimum in 76 cases, since its
//! compass search refines below the grid spacing of 0.02. The largest shortfall
//! below the best value known (grid or optimizer) is 0.2 %.

mod planning_common;

use cosearch_core::optimize::{maximize_2d, OptimizerConfig};
use cosearch_core::vehicle::ControlBox;
use cosearch_core::{Mi, MiMethod, MiScratch, Quadrature, Rng, Sensor};
use nalgebra::Vector2;
use planning_common as common;

const Q: usize = 64;
const CASES: u64 = 200;
const GRID: usize = 101;
/// Relative tolerance of a success.
const REL_TOL: f32 = 0.01;
/// Required success rate.
const MIN_RATE: f64 = 0.95;

/// One case's outcome.
#[derive(Debug, Clone, Copy)]
struct Outcome {
    case: u64,
    grid_best: f32,
    grid_worst: f32,
    unseeded: f32,
    seeded: f32,
}

impl Outcome {
    fn ok(&self, v: f32) -> bool {
        v >= self.grid_best - REL_TOL * self.grid_best.abs()
    }
    /// Whether the landscape varies by more than the tolerance over the box.
    fn flat(&self) -> bool {
        self.grid_best - self.grid_worst <= REL_TOL * self.grid_best.abs()
    }
    /// Shortfall of `v` below the best known value (grid or either optimizer run),
    /// relative to it.
    fn shortfall(&self, v: f32) -> f32 {
        let best = self.grid_best.max(self.unseeded).max(self.seeded);
        if best > 0.0 {
            (best - v) / best
        } else {
            0.0
        }
    }
}

fn grid_axis(bx: &ControlBox, a: usize) -> Vec<f32> {
    let w = bx.hi[a] - bx.lo[a];
    if w > 0.0 {
        (0..GRID)
            .map(|i| bx.lo[a] + w * i as f32 / (GRID - 1) as f32)
            .collect()
    } else {
        vec![bx.lo[a]]
    }
}

fn run_case(
    case: u64,
    mi: &Mi<'_, cosearch_core::BearingSensor, Q>,
    scratch: &mut MiScratch<
        { common::CLOUD_CAP },
        { cosearch_tests::full_work(common::CLOUD_CAP, Q) },
    >,
) -> Outcome {
    let dynamics = common::paper_dynamics();
    let mut rng = Rng::new(0x5eed_0000 + case);
    let k = common::random_kinematics(&mut rng, dynamics.v_max());
    // Half the cases with the target close to the vehicle's reachable positions.
    let near = (case % 2 == 1).then(|| dynamics.next_position(&k, Vector2::zeros()));
    let cloud = common::random_cloud(&mut rng, near);
    dynamics.check(&k).unwrap();
    let bx = dynamics.control_box(&k);
    let mut f = |u: Vector2<f32>| {
        mi.single(&cloud, dynamics.next_position(&k, u), scratch)
            .unwrap()
            .mi
    };
    let (mut grid_best, mut grid_worst) = (f32::NEG_INFINITY, f32::INFINITY);
    let (xs, ys) = (grid_axis(&bx, 0), grid_axis(&bx, 1));
    for &x in &xs {
        for &y in &ys {
            let v = f(Vector2::new(x, y));
            assert!(v.is_finite() && v >= 0.0, "case {case}: f = {v}");
            grid_best = grid_best.max(v);
            grid_worst = grid_worst.min(v);
        }
    }
    let cfg = OptimizerConfig::default();
    let hover = bx.clamp(Vector2::zeros());
    let mut values = [0.0f32; 2];
    for (slot, seed) in [None, Some(hover)].into_iter().enumerate() {
        let opt = maximize_2d(&mut f, &bx, seed, &cfg);
        assert!(bx.contains(&opt.x), "case {case}: {opt:?} outside {bx:?}");
        assert!(opt.evals <= cfg.max_evals, "case {case}: {opt:?}");
        assert_eq!(
            opt.value.to_bits(),
            f(opt.x).to_bits(),
            "case {case}: the reported value is f at the reported point"
        );
        values[slot] = opt.value;
    }
    Outcome {
        case,
        grid_best,
        grid_worst,
        unseeded: values[0],
        seeded: values[1],
    }
}

#[test]
fn optimizer_reaches_the_grid_optimum_on_random_mi_landscapes() {
    let sensor = common::paper_sensor();
    let quad = Box::new(Quadrature::<Q>::new(sensor.noise(), Q).unwrap());
    let mi = Mi::new(&sensor, &quad, MiMethod::Fast).unwrap();
    let mi = &mi;
    let workers = std::thread::available_parallelism().map_or(2, |n| n.get().min(4)) as u64;
    let mut outcomes: Vec<Outcome> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..workers)
            .map(|w| {
                s.spawn(move || {
                    let mut scratch = Box::new(MiScratch::<
                        { common::CLOUD_CAP },
                        { cosearch_tests::full_work(common::CLOUD_CAP, Q) },
                    >::new());
                    (w..CASES)
                        .step_by(workers as usize)
                        .map(|case| run_case(case, mi, &mut scratch))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap())
            .collect()
    });
    outcomes.sort_by_key(|o| o.case);

    let total = outcomes.len();
    let count = |pred: &dyn Fn(&Outcome) -> bool| outcomes.iter().filter(|o| pred(o)).count();
    let non_flat = count(&|o| !o.flat());
    let unseeded_ok = count(&|o| o.ok(o.unseeded));
    let seeded_ok = count(&|o| o.ok(o.seeded));
    let unseeded_ok_nf = count(&|o| !o.flat() && o.ok(o.unseeded));
    let seeded_ok_nf = count(&|o| !o.flat() && o.ok(o.seeded));
    let beats = count(&|o| o.unseeded > o.grid_best);
    let worst = |pick: fn(&Outcome) -> f32| {
        outcomes
            .iter()
            .map(|o| (o.shortfall(pick(o)), o.case))
            .fold((0.0f32, 0), |a, b| if b.0 > a.0 { b } else { a })
    };
    let (worst_u, case_u) = worst(|o| o.unseeded);
    let (worst_s, case_s) = worst(|o| o.seeded);
    let shortfalls: Vec<f32> = outcomes.iter().map(|o| o.shortfall(o.unseeded)).collect();
    eprintln!(
        "optimize_vs_grid: {total} cases ({non_flat} non-flat), Q = {Q}, grid {GRID}x{GRID}\n  \
         unseeded: {unseeded_ok}/{total} = {:.2} % within 1 % of the grid optimum \
         (non-flat {unseeded_ok_nf}/{non_flat}); beats the grid in {beats}\n  \
         seeded with hover: {seeded_ok}/{total} = {:.2} % (non-flat {seeded_ok_nf}/{non_flat})\n  \
         shortfall below best known: unseeded median {:.2e}, p95 {:.2e}, \
         worst {:.3} (case {case_u}); seeded worst {:.3} (case {case_s})",
        100.0 * unseeded_ok as f64 / total as f64,
        100.0 * seeded_ok as f64 / total as f64,
        common::quantile(&shortfalls, 0.5),
        common::quantile(&shortfalls, 0.95),
        worst_u,
        worst_s,
    );
    for (name, ok, n) in [
        ("unseeded", unseeded_ok, total),
        ("seeded", seeded_ok, total),
        ("unseeded, non-flat", unseeded_ok_nf, non_flat),
        ("seeded, non-flat", seeded_ok_nf, non_flat),
    ] {
        assert!(
            ok as f64 >= MIN_RATE * n as f64,
            "{name}: only {ok}/{n} cases within 1 % of the grid optimum"
        );
    }
    // The landscapes must not be trivially flat, or the test proves little.
    assert!(
        non_flat as f64 >= 0.5 * total as f64,
        "only {non_flat}/{total} landscapes vary over the box"
    );
}
