//! Shared fixtures of the planning tests (`optimize_vs_grid`, `planner_safety`,
//! `planner_pairwise_vs_joint`): the paper's dynamics and planner parameters, random
//! particle clouds and random vehicle states, all drawn from the core's seedable RNG
//! so every case is reproducible from its index.

// Each test binary uses its own subset of these helpers.
#![allow(dead_code)]

use cosearch_config::paper;
use cosearch_core::optimize::OptimizerConfig;
use cosearch_core::planner::{Mode, PlannerConfig};
use cosearch_core::vehicle::{Dynamics, Kinematics};
use cosearch_core::{BearingSensor, Domain, FilterConfig, ParticleFilter, Rng, State};
use nalgebra::Vector2;

/// Particle capacity of the random clouds (N is drawn in `200..=500`).
pub const CLOUD_CAP: usize = 512;
/// A random cloud.
pub type Cloud = ParticleFilter<CLOUD_CAP, 2>;

/// Field side, metres (the paper's 40 x 40 field).
pub const FIELD: f32 = paper::PARAMS.field.hi[0];
/// Minimum separation d_min, metres.
pub const D_MIN: f32 = paper::PARAMS.planner.d_min;
/// Feasibility tolerance eps, metres.
pub const EPS: f32 = paper::PARAMS.planner.eps;
/// Algorithm 1 round cap.
pub const ROUND_CAP: u8 = paper::PARAMS.planner.round_cap;
/// Ticks a planner waits for its predecessor before skipping it.
pub const TIMEOUT_TICKS: u64 = paper::PARAMS.planner.timeout_ticks;

pub fn field() -> Domain<2> {
    paper::PARAMS.field_domain().unwrap()
}

/// dt = 1 s, |u| <= 1, |v| <= 4 per axis, in the 40 x 40 field.
pub fn paper_dynamics() -> Dynamics {
    paper::PARAMS.dynamics().unwrap()
}

/// The paper's sensor: bounded modified Gaussian, sigma = 0.1 rad.
pub fn paper_sensor() -> BearingSensor {
    paper::PARAMS.sensor().unwrap()
}

/// The paper's planner parameters (gamma = 2, beta_0 = 1, alpha = 0.5, d_min = 2,
/// eps = 0.05, round cap 10, settle 1e-3) in `mode`, with the optimizer's default
/// budget rather than the presets' leaner one: these tests hold the optimizer to
/// the grid and the joint optimum, not to the flight budget.
pub fn paper_planner(mode: Mode) -> PlannerConfig {
    PlannerConfig {
        mode,
        optimizer: OptimizerConfig::default(),
        ..paper::PARAMS.planner_config().unwrap()
    }
}

/// A random particle cloud of 200..=500 particles: a mixture of 1-3 Gaussian blobs
/// (centres anywhere in the field, standard deviations 0.3..6 m, anisotropic) and a
/// uniform component (0-50 % of the particles), with equal or random weights. With
/// `near`, the first blob's centre is 0.5-5 m from that point instead (a target
/// close to the vehicle: the landscape over the control box is then rugged).
pub fn random_cloud(rng: &mut Rng, near: Option<Vector2<f32>>) -> Box<Cloud> {
    let n = 200 + rng.below(301) as usize;
    let blobs = 1 + rng.below(3) as usize;
    let uniform_fraction = if rng.uniform() < 0.3 {
        0.0
    } else {
        0.5 * rng.uniform()
    };
    let mut centres = [(Vector2::zeros(), Vector2::zeros()); 3];
    for c in centres.iter_mut().take(blobs) {
        *c = (
            Vector2::new(rng.uniform_in(0.0, FIELD), rng.uniform_in(0.0, FIELD)),
            Vector2::new(rng.uniform_in(0.3, 6.0), rng.uniform_in(0.3, 6.0)),
        );
    }
    if let Some(p) = near {
        let angle = rng.uniform_in(-core::f32::consts::PI, core::f32::consts::PI);
        let r = rng.uniform_in(0.5, 5.0);
        centres[0].0 = p + r * Vector2::new(angle.cos(), angle.sin());
    }
    let random_weights = rng.uniform() < 0.5;
    let mut states = vec![State::<2>::zeros(); n];
    let mut weights = vec![1.0f32; n];
    for k in 0..n {
        states[k] = if rng.uniform() < uniform_fraction {
            State::<2>::new(rng.uniform_in(0.0, FIELD), rng.uniform_in(0.0, FIELD))
        } else {
            let (c, s) = centres[rng.below(blobs as u32) as usize];
            let x = c + Vector2::new(s[0] * rng.normal(), s[1] * rng.normal());
            State::<2>::new(x[0].clamp(0.0, FIELD), x[1].clamp(0.0, FIELD))
        };
        if random_weights {
            weights[k] = rng.uniform_in(0.05, 1.0);
        }
    }
    Box::new(Cloud::from_particles(field(), FilterConfig::default(), &states, &weights).unwrap())
}

/// A Gaussian blob of `n` equally weighted particles around `centre`.
pub fn blob(rng: &mut Rng, n: usize, centre: Vector2<f32>, std: Vector2<f32>) -> Box<Cloud> {
    let states: Vec<State<2>> = (0..n)
        .map(|_| {
            let x = centre + Vector2::new(std[0] * rng.normal(), std[1] * rng.normal());
            State::<2>::new(x[0].clamp(0.0, FIELD), x[1].clamp(0.0, FIELD))
        })
        .collect();
    let weights = vec![1.0f32; n];
    Box::new(Cloud::from_particles(field(), FilterConfig::default(), &states, &weights).unwrap())
}

/// A random valid vehicle state: position anywhere in the field, velocity uniform
/// per axis in `[-v, v]`.
pub fn random_kinematics(rng: &mut Rng, v: f32) -> Kinematics {
    Kinematics {
        position: Vector2::new(rng.uniform_in(0.0, FIELD), rng.uniform_in(0.0, FIELD)),
        velocity: Vector2::new(rng.uniform_in(-v, v), rng.uniform_in(-v, v)),
    }
}

/// Smallest pairwise distance of `x`.
pub fn min_separation(x: &[Vector2<f32>]) -> f32 {
    let mut d = f32::INFINITY;
    for i in 0..x.len() {
        for j in i + 1..x.len() {
            d = d.min((x[i] - x[j]).norm());
        }
    }
    d
}

/// Predicted next positions of `team` under `controls`.
pub fn next_positions(
    dynamics: &Dynamics,
    team: &[Kinematics],
    controls: &[Vector2<f32>],
) -> Vec<Vector2<f32>> {
    team.iter()
        .zip(controls)
        .map(|(k, u)| dynamics.next_position(k, *u))
        .collect()
}

/// Quantile `q` in [0, 1] of `xs` (nearest rank); NaN for an empty slice.
pub fn quantile(xs: &[f32], q: f32) -> f32 {
    if xs.is_empty() {
        return f32::NAN;
    }
    let mut v = xs.to_vec();
    v.sort_by(f32::total_cmp);
    let i = ((q * (v.len() - 1) as f32).round() as usize).min(v.len() - 1);
    v[i]
}
