//! Does the pairwise objective (paper Eq. 21) track the exact joint MI (Eq. 11) better
//! than the single-vehicle one (Eq. 19) as one vehicle moves?
//!
//! Three vehicles; vehicles 2 and 3 fixed; vehicle 1 on a 4 x 4 grid of candidate
//! positions over an 8 m square (the scale of one step's reachable set). At each
//! candidate: `V = I(z1, z2, z3; theta)` (`Mi::joint`), `V_p` (`Mi::pairwise_objective`
//! for vehicle 1) and `V_s = I(z1; theta)`. What matters to an optimizer is how much
//! `V - V_p` and `V - V_s` vary over the candidates (a constant offset does not move
//! the argmax), measured as range (max - min) and standard deviation.
//!
//! By the chain rule with conditionally independent sensors, for vehicle 1 of 3:
//! `V - V_s = I(z2, z3; theta | z1) >= 0` and `V - V_p = -I(z2; z3 | z1) <= 0`.
//! The paper's statement (Sec. III.D) is about magnitudes: the control-dependent
//! part of the single error, `I(z2; z1) + I(z3; z1, z2) = H(z1) + H(z2) + H(z3) -
//! H(z1, z2, z3)`, is at least the pairwise error `I(z2; z3 | z1)`. That is a theorem
//! (`I(z3; z1, z2) >= I(z3; z2 | z1)`), checked here on the core's numbers. From it
//! the paper concludes the pairwise form is "a more accurate function to optimize".
//! As a statement about the variation over candidates that is **not** always true.
//! Over 2 x 20 random configurations, the pairwise error varies less in 29 of the 31
//! decisive ones (94%; range and standard deviation alike). The f64 reference
//! confirms the counterexample: for a two-blob cloud at sigma 0.2, the range of
//! `V - V_p` is 0.248 against 0.241 for `V - V_s` (at sigma 0.1 the core gives 0.131
//! against 0.101). The test asserts at least 80%.
//!
//! Noise model: wrapped Gaussian without clutter. With clutter, the Q^3 f32 sum of
//! the joint MI picks up a rounding bias, and the bounded model's end terms depend on
//! where the cloud sits in bearing; both would add quadrature artifacts to the
//! variation being measured.

use cosearch_core::{
    BearingSensor, Mi, MiMethod, MiScratch, ParticleFilter, Quadrature, Rng, Sensor,
};
use cosearch_tests::mi_ref::{self as r, RefCloud, RefNoise, TestCloud};
use nalgebra::Vector2;

const CAP: usize = 256;
const QMAX: usize = 64;
/// Particles per cloud.
const N: usize = 100;
/// Candidate grid: G x G positions over a square of half-width HALF metres.
const G: usize = 4;
const HALF: f32 = 4.0;
/// A configuration is decisive when one of the two error variations exceeds this
/// (nats): comfortably above the core's quadrature error of the differences
/// (measured 1e-3 against the f64 reference at sigma Q = 9.6).
const TIE: f64 = 5e-3;

/// Range and population standard deviation.
fn spread(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let sd = (v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n).sqrt();
    let max = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let min = v.iter().copied().fold(f64::INFINITY, f64::min);
    (max - min, sd)
}

struct Config {
    cloud: TestCloud,
    filter: Box<ParticleFilter<CAP>>,
    x2: Vector2<f32>,
    x3: Vector2<f32>,
    centre: Vector2<f32>,
}

impl Config {
    fn draw(rng: &mut Rng) -> Self {
        let cloud = loop {
            // A cloud on one point carries no information: every term is 0.
            let c = r::random_cloud(rng, N);
            if !c.label.contains("point") {
                break c;
            }
        };
        let filter = cloud.filter::<CAP>();
        let (x2, x3, centre) = (
            r::random_vehicle(rng),
            r::random_vehicle(rng),
            r::random_vehicle(rng),
        );
        Self {
            cloud,
            filter,
            x2,
            x3,
            centre,
        }
    }

    fn candidates(&self) -> Vec<[Vector2<f32>; 3]> {
        let step = 2.0 * HALF / (G - 1) as f32;
        (0..G * G)
            .map(|k| {
                let d = Vector2::new(-HALF + step * (k / G) as f32, -HALF + step * (k % G) as f32);
                [self.centre + d, self.x2, self.x3]
            })
            .collect()
    }
}

/// `V - V_p` and `V - V_s` over the candidates, from the core.
struct Errors {
    pairwise: Vec<f64>,
    single: Vec<f64>,
    joint: Vec<f64>,
}

fn core_errors(
    mi: &Mi<'_, BearingSensor, QMAX>,
    cfg: &Config,
    scratch: &mut MiScratch<CAP, { cosearch_tests::full_work(CAP, QMAX) }>,
    tol: f64,
) -> Errors {
    let f = &*cfg.filter;
    let mut e = Errors {
        pairwise: Vec::new(),
        single: Vec::new(),
        joint: Vec::new(),
    };
    let h2 = f64::from(mi.single(f, cfg.x2, scratch).unwrap().h_z);
    let h3 = f64::from(mi.single(f, cfg.x3, scratch).unwrap().h_z);
    for team in cfg.candidates() {
        let joint = mi.joint(f, &team, scratch).unwrap();
        let v = f64::from(joint.mi);
        let vp = f64::from(mi.pairwise_objective(f, &team, 0, scratch).unwrap());
        let one = mi.single(f, team[0], scratch).unwrap();
        let vs = f64::from(one.mi);
        // Signs from the chain rule: V_s <= V <= V_p.
        assert!(
            vs <= v + tol && v <= vp + tol,
            "{}: {vs} {v} {vp}",
            cfg.cloud.label
        );
        // The paper's magnitude statement: I(z2;z3|z1) <= I(z2;z1) + I(z3;z1,z2).
        let control_part = f64::from(one.h_z) + h2 + h3 - f64::from(joint.h_z);
        assert!(
            vp - v <= control_part + tol,
            "{}: pairwise error {} > {control_part}",
            cfg.cloud.label,
            vp - v
        );
        e.pairwise.push(v - vp);
        e.single.push(v - vs);
        e.joint.push(v);
    }
    e
}

/// The same errors from the f64 reference (joint on 96^3, pairs on 256^2, single on
/// 1024 bins: trapezoid rules with `h / sigma <= 0.33` for the periodic model).
fn reference_errors(noise: &RefNoise, cfg: &Config) -> Errors {
    let rc = RefCloud::from_filter(&*cfg.filter);
    let mut e = Errors {
        pairwise: Vec::new(),
        single: Vec::new(),
        joint: Vec::new(),
    };
    for team in cfg.candidates() {
        let t: Vec<[f64; 2]> = team.iter().map(|&x| r::widen(x)).collect();
        let v = r::joint(noise, &rc, &t, 96).mi;
        let v1 = r::joint(noise, &rc, &t[..1], 1024).mi;
        let v12 = r::joint(noise, &rc, &t[..2], 256).mi;
        let v13 = r::joint(noise, &rc, &[t[0], t[2]], 256).mi;
        e.pairwise.push(v - (v12 + v13 - v1));
        e.single.push(v - v1);
        e.joint.push(v);
    }
    e
}

/// Runs `configs` random configurations at `sigma`, `q`; returns the fraction of
/// decisive configurations in which the pairwise error varies less (by range, by
/// standard deviation), and the configuration where it loses the most, if any.
fn measure(sigma: f32, q: usize, configs: usize, seed: u64) -> (f64, f64, Option<Config>) {
    let sensor = BearingSensor::wrapped(sigma, 0.0).unwrap();
    let quad = Quadrature::<QMAX>::new(sensor.noise(), q).unwrap();
    let mi = Mi::new(&sensor, &quad, MiMethod::Fast).unwrap();
    let mut scratch = Box::new(MiScratch::<CAP, { cosearch_tests::full_work(CAP, QMAX) }>::new());
    let mut rng = Rng::new(seed);
    // Sum of the budgets of the four terms in V_p - V (fast residual per axis).
    let tol = 6.0 * r::fast_residual(f64::from(sigma), q) + 4.0 * r::F32_FLOOR;
    let (mut decisive, mut wins_range, mut wins_sd) = (0, 0, 0);
    let mut worst: Option<(f64, Config)> = None;
    for k in 0..configs {
        let cfg = Config::draw(&mut rng);
        let e = core_errors(&mi, &cfg, &mut scratch, tol);
        let (rp, sp) = spread(&e.pairwise);
        let (rs, ss) = spread(&e.single);
        let (rv, _) = spread(&e.joint);
        let is_decisive = rp.max(rs) > TIE;
        eprintln!(
            "sigma {sigma} Q {q} config {k} ({}): V range {rv:.4}; range of V-V_p {rp:.4}, \
             V-V_s {rs:.4}; sd {sp:.4} vs {ss:.4}{}",
            cfg.cloud.label,
            if is_decisive { "" } else { " (tie)" }
        );
        if !is_decisive {
            continue;
        }
        decisive += 1;
        wins_range += usize::from(rp < rs);
        wins_sd += usize::from(sp < ss);
        let loss = rp / rs;
        if loss > 1.0 && worst.as_ref().is_none_or(|(l, _)| loss > *l) {
            worst = Some((loss, cfg));
        }
    }
    let fr = wins_range as f64 / decisive as f64;
    let fs = wins_sd as f64 / decisive as f64;
    eprintln!(
        "sigma {sigma} Q {q}: pairwise varies less in {wins_range}/{decisive} decisive \
         configurations by range ({:.0}%), {wins_sd}/{decisive} by sd ({:.0}%)",
        100.0 * fr,
        100.0 * fs
    );
    assert!(decisive >= configs / 2, "too few decisive configurations");
    (fr, fs, worst.map(|(_, c)| c))
}

#[test]
fn pairwise_varies_less_mostly_sigma_0_2() {
    // Measured: 14/15 decisive configurations by range, 14/15 by sd (93%); the loss is
    // a two-blob cloud, confirmed below.
    let (fr, fs, worst) = measure(0.2, 48, 20, 3);
    assert!(fr >= 0.8 && fs >= 0.8, "{fr} {fs}");

    // Confirm the worst loss (if any) with the f64 reference, so that it is the
    // objectives and not the quadrature; the same configuration validates the core's
    // 3-vehicle joint MI against the reference.
    let noise = RefNoise::Wrapped {
        sigma: f64::from(0.2f32),
        eps: 0.0,
    };
    let sensor = BearingSensor::wrapped(0.2, 0.0).unwrap();
    let quad = Quadrature::<QMAX>::new(sensor.noise(), 48).unwrap();
    let mi = Mi::new(&sensor, &quad, MiMethod::Fast).unwrap();
    let mut scratch = Box::new(MiScratch::<CAP, { cosearch_tests::full_work(CAP, QMAX) }>::new());
    let cfg = worst.unwrap_or_else(|| Config::draw(&mut Rng::new(3)));
    let core = core_errors(&mi, &cfg, &mut scratch, 1.0);
    let reference = reference_errors(&noise, &cfg);
    // Fast joint MI: exact on two axes, binned on the third (core docs).
    let tol = 2.0 * r::direct_residual(0.2, 48) + r::fast_residual(0.2, 48) + r::F32_FLOOR;
    for (c, rf) in core.joint.iter().zip(&reference.joint) {
        assert!((c - rf).abs() <= tol, "joint MI {c} vs reference {rf}");
    }
    let (rp, rs) = (spread(&reference.pairwise).0, spread(&reference.single).0);
    eprintln!(
        "reference on {}: range of V-V_p {rp:.4}, V-V_s {rs:.4}",
        cfg.cloud.label
    );
    if fr < 1.0 {
        // Measured 0.2478 against 0.2409: the paper's "never varies more" fails.
        assert!(
            rp > rs,
            "the core's counterexample is not confirmed: {rp} <= {rs}"
        );
    }
}

#[test]
fn pairwise_varies_less_mostly_sigma_0_1() {
    // The paper's sigma. Measured: 15/16 by range, 15/16 by sd (94%); the loss is the
    // same two-blob configuration, by more (range 0.131 of V - V_p against 0.101).
    let (fr, fs, _) = measure(0.1, 64, 20, 3);
    assert!(fr >= 0.8 && fs >= 0.8, "{fr} {fs}");
}
