//! `cosearch filter`: the particle filter alone, on the paper's field.
//!
//! A target sits at a fixed point; each step one noisy position fix
//! `z = theta + N(0, sigma^2 I)` is fused, the filter resamples and roughens when
//! Neff < n/2, and the step's estimate, error, P(theta in D) and entropy are reported.
//! Deterministic from the seed.

use cosearch_core::{
    Domain, FilterConfig, FilterError, FilterScratch, ParticleFilter, Prior, Rng, State,
};
use serde::Serialize;

/// Capacity of the demo's filter.
pub const CAPACITY: usize = 4096;
/// Most fixes one demo fuses.
pub const MAX_STEPS: usize = 100_000;
/// Side of the demo's square field, metres.
pub const FIELD_SIDE: f32 = 40.0;

/// Demo parameters.
#[derive(Debug, Clone, Copy)]
pub struct DemoParams {
    /// Active particles (1..=CAPACITY).
    pub particles: usize,
    /// Steps (fixes) to fuse.
    pub steps: usize,
    /// True target position.
    pub target: [f32; 2],
    /// Standard deviation of each fix, metres.
    pub fix_sigma: f32,
    /// Side of the square D around the estimate, metres.
    pub d_side: f32,
    /// Entropy histogram cell side, metres.
    pub entropy_cell: f32,
    /// Seed of the world and filter.
    pub seed: u64,
}

/// One step of the demo.
#[derive(Debug, Clone, Serialize)]
pub struct DemoStep {
    /// Step index, from 1.
    pub step: usize,
    /// The fused fix.
    pub fix: [f32; 2],
    /// MMSE estimate after the update.
    pub estimate: [f32; 2],
    /// Distance from estimate to target, metres.
    pub error_m: f32,
    /// P(theta in D), D centred on the estimate.
    pub p_in_d: f32,
    /// Histogram entropy estimate, nats.
    pub entropy_nats: f32,
    /// Neff after the update.
    pub neff: f32,
    /// Whether the filter resampled (and roughened) after this step.
    pub resampled: bool,
}

/// Checks the parameters before a run; the message names the `cosearch filter`
/// option at fault (particle counts are left to the filter, whose message names
/// the capacity).
pub fn check(p: &DemoParams) -> Result<(), String> {
    if p.steps > MAX_STEPS {
        return Err(format!("--steps: at most {MAX_STEPS}, got {}", p.steps));
    }
    if !p
        .target
        .iter()
        .all(|x| x.is_finite() && (0.0..=FIELD_SIDE).contains(x))
    {
        return Err(format!(
            "--target: must lie in the {FIELD_SIDE} m field [0, {FIELD_SIDE}]^2, got {:?}",
            p.target
        ));
    }
    let s = p.fix_sigma;
    let var = s * s;
    if !(s.is_finite() && s > 0.0 && var.is_finite() && (1.0 / var).is_finite()) {
        return Err(format!(
            "--sigma: must be finite and > 0 with a finite variance and inverse, got {s}"
        ));
    }
    if !(p.d_side.is_finite() && p.d_side > 0.0) {
        return Err(format!(
            "--d-side: must be finite and > 0, got {}",
            p.d_side
        ));
    }
    // The filter's own rule for the histogram grid, asked of a one-particle filter.
    let domain = Domain::new([0.0, 0.0], [FIELD_SIDE, FIELD_SIDE]).map_err(|e| e.to_string())?;
    let probe = ParticleFilter::<1>::from_particles(
        domain,
        FilterConfig::default(),
        &[State::<2>::zeros()],
        &[1.0],
    )
    .map_err(|e| e.to_string())?;
    probe
        .entropy(p.entropy_cell, &mut FilterScratch::new())
        .map_err(|_| {
            format!(
                "--cell: must be finite, > 0 and coarse enough for at most 2^24 cells, got {}",
                p.entropy_cell
            )
        })?;
    Ok(())
}

/// Runs the demo on the paper's 40 m x 40 m field with a uniform prior.
pub fn run(p: &DemoParams) -> Result<Vec<DemoStep>, FilterError> {
    run_keep(p).map(|(steps, _)| steps)
}

/// [`run`], also returning the final particle set.
pub fn run_keep(
    p: &DemoParams,
) -> Result<(Vec<DemoStep>, Box<ParticleFilter<CAPACITY>>), FilterError> {
    let domain = Domain::new([0.0, 0.0], [40.0, 40.0])?;
    let prior = Prior::Uniform {
        lo: State::<2>::new(0.0, 0.0),
        hi: State::<2>::new(40.0, 40.0),
    };
    if !(p.fix_sigma.is_finite() && p.fix_sigma > 0.0) || p.steps > MAX_STEPS {
        return Err(FilterError::InvalidArgument);
    }
    let mut rng = Rng::new(p.seed);
    let mut filter = Box::new(ParticleFilter::<CAPACITY>::new(
        domain,
        FilterConfig::default(),
        p.particles,
        &prior,
        &mut rng,
    )?);
    let mut scratch = Box::new(FilterScratch::<CAPACITY>::new());
    let target = State::<2>::from(p.target);
    let inv_var = 1.0 / (p.fix_sigma * p.fix_sigma);
    let mut out = Vec::with_capacity(p.steps);
    for step in 1..=p.steps {
        let z = target + State::<2>::new(p.fix_sigma * rng.normal(), p.fix_sigma * rng.normal());
        let report = filter.update(|s| -0.5 * (s - z).norm_squared() * inv_var, &mut scratch)?;
        let estimate = filter.position_estimate();
        let p_in_d = filter.prob_near_estimate(p.d_side)?;
        let entropy_nats = filter.entropy(p.entropy_cell, &mut scratch)?;
        let resampled = filter.resample_if_needed(&mut rng, &mut scratch);
        out.push(DemoStep {
            step,
            fix: [z[0], z[1]],
            estimate: [estimate[0], estimate[1]],
            error_m: (estimate - target).norm(),
            p_in_d,
            entropy_nats,
            neff: report.neff,
            resampled,
        });
    }
    Ok((out, filter))
}

/// Writes a particle set as CSV with the header `x,y,weight` (the format `cosearch mi` reads).
pub fn write_particles<const N: usize>(
    filter: &ParticleFilter<N>,
    out: &mut impl std::io::Write,
) -> std::io::Result<()> {
    writeln!(out, "x,y,weight")?;
    for (s, w) in filter.states().iter().zip(filter.weights()) {
        writeln!(out, "{},{},{}", s[0], s[1], w)?;
    }
    Ok(())
}

/// Formats the steps as a plain table.
pub fn format_table(steps: &[DemoStep]) -> String {
    let mut out = String::from(
        "step  estimate_x  estimate_y  error_m  p_in_d  entropy_nats    neff  resampled\n",
    );
    for s in steps {
        out.push_str(&format!(
            "{:>4}  {:>10.3}  {:>10.3}  {:>7.3}  {:>6.3}  {:>12.3}  {:>6.1}  {}\n",
            s.step,
            s.estimate[0],
            s.estimate[1],
            s.error_m,
            s.p_in_d,
            s.entropy_nats,
            s.neff,
            s.resampled
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> DemoParams {
        DemoParams {
            particles: 1000,
            steps: 10,
            target: [30.0, 30.0],
            fix_sigma: 4.0,
            d_side: 2.0,
            entropy_cell: 1.0,
            seed: 1,
        }
    }

    #[test]
    fn localizes_and_is_deterministic() {
        let a = run(&params()).unwrap();
        let b = run(&params()).unwrap();
        let last = a.last().unwrap();
        // Ten 4 m fixes: posterior std 4 / sqrt(10) = 1.26 m per axis.
        assert!(last.error_m < 4.0, "{last:?}");
        assert!(last.entropy_nats < a[0].entropy_nats);
        assert_eq!(
            serde_json::to_string(&a).unwrap(),
            serde_json::to_string(&b).unwrap()
        );
    }

    #[test]
    fn rejects_bad_parameters() {
        let mut p = params();
        p.particles = CAPACITY + 1;
        assert!(matches!(run(&p), Err(FilterError::InvalidCount { .. })));
        p = params();
        p.fix_sigma = f32::NAN;
        assert_eq!(run(&p).unwrap_err(), FilterError::InvalidArgument);
        p = params();
        p.d_side = -1.0;
        assert_eq!(run(&p).unwrap_err(), FilterError::InvalidArgument);
    }
}
