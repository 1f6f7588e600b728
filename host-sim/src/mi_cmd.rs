//! `cosearch mi` and `cosearch mi-map`: the MI engine on a particle file.

use crate::input::{self, CliFilter, InputError, SensorKind, MAX_BINS, MAX_PARTICLES};
use cosearch_core::{BearingSensor, Mi, MiMethod, MiScratch, Quadrature, Sensor};
use nalgebra::Vector2;
use serde::Serialize;
use std::path::Path;

/// MI scratch work: enough for the fast pairwise sweep on 1024 bins at sigma <= 0.1
/// (it grows with sigma Q^2, `Mi::pair_work_floats`); an evaluation that needs
/// more is refused with a message naming both sizes (exit code 2).
pub const CLI_WORK: usize = 180_224;

/// MI scratch for any particle file and grid the CLI accepts.
pub type CliScratch = MiScratch<MAX_PARTICLES, CLI_WORK>;

/// Sensor and grid options shared by `mi` and `mi-map`.
#[derive(Debug, Clone, Copy)]
pub struct SensorOptions {
    /// Noise model.
    pub kind: SensorKind,
    /// Bearing noise standard deviation, radians.
    pub sigma: f32,
    /// Outlier weight (wrapped model only).
    pub outlier: Option<f32>,
    /// Quadrature bins Q.
    pub bins: usize,
    /// Direct or fast path.
    pub method: MiMethod,
}

/// A loaded particle set with a sensor and a grid, ready to evaluate MI.
pub struct Evaluator {
    /// The particle set.
    pub filter: Box<CliFilter>,
    sensor: BearingSensor,
    quad: Box<Quadrature<MAX_BINS>>,
    method: MiMethod,
    scratch: Box<CliScratch>,
}

/// One single-vehicle result, as printed by `--json`.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct SingleOut {
    /// Candidate position.
    pub at: [f32; 2],
    /// `I(z; theta)`, nats.
    pub mi_nats: f32,
    /// `H(z)`, nats.
    pub h_z: f32,
    /// `H(z | theta)`, nats.
    pub h_z_given_theta: f32,
}

/// One pairwise result, as printed by `--json`.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct PairOut {
    /// The two candidate positions.
    pub at: [[f32; 2]; 2],
    /// `I(z_i, z_j; theta)`, nats.
    pub mi_nats: f32,
}

/// The whole `mi` report.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct MiReport {
    /// Single-vehicle results, in `--at` order.
    pub single: Vec<SingleOut>,
    /// Pairwise results, in `--pair` order.
    pub pair: Vec<PairOut>,
}

impl Evaluator {
    /// Loads `particles` and builds the sensor and grid.
    pub fn new(particles: &Path, opts: &SensorOptions) -> Result<Self, InputError> {
        let (states, weights) = input::read_particles(particles)?;
        let filter = input::filter_from(&states, &weights)
            .map_err(|e| InputError(format!("{}: {e}", particles.display())))?;
        Self::from_filter(filter, opts)
    }

    /// Builds the sensor and grid for an existing particle set.
    pub fn from_filter(filter: Box<CliFilter>, opts: &SensorOptions) -> Result<Self, InputError> {
        let sensor = input::sensor(opts.kind, opts.sigma, opts.outlier)?;
        let quad = Quadrature::<MAX_BINS>::new(sensor.noise(), opts.bins)
            .map(Box::new)
            .map_err(|e| InputError(format!("--bins: {e}")))?;
        Ok(Self {
            filter,
            sensor,
            quad,
            method: opts.method,
            scratch: Box::new(CliScratch::new()),
        })
    }

    /// Single-vehicle MI at `at`.
    pub fn single(&mut self, at: [f32; 2]) -> Result<SingleOut, InputError> {
        let engine = Mi::new(&self.sensor, &self.quad, self.method)
            .expect("quadrature built from this sensor");
        let r = engine
            .single(&self.filter, Vector2::from(at), &mut self.scratch)
            .map_err(|e| InputError(e.to_string()))?;
        Ok(SingleOut {
            at,
            mi_nats: r.mi,
            h_z: r.h_z,
            h_z_given_theta: r.h_z_given_theta,
        })
    }

    /// Pairwise MI of two vehicles at `at`.
    pub fn pair(&mut self, at: [[f32; 2]; 2]) -> Result<PairOut, InputError> {
        let engine = Mi::new(&self.sensor, &self.quad, self.method)
            .expect("quadrature built from this sensor");
        let r = engine
            .pair(
                &self.filter,
                Vector2::from(at[0]),
                Vector2::from(at[1]),
                &mut self.scratch,
            )
            .map_err(|e| InputError(e.to_string()))?;
        Ok(PairOut { at, mi_nats: r.mi })
    }

    /// The `mi` command's report.
    pub fn report(
        &mut self,
        singles: &[[f32; 2]],
        pairs: &[[[f32; 2]; 2]],
    ) -> Result<MiReport, InputError> {
        Ok(MiReport {
            single: singles
                .iter()
                .map(|&a| self.single(a))
                .collect::<Result<_, _>>()?,
            pair: pairs
                .iter()
                .map(|&p| self.pair(p))
                .collect::<Result<_, _>>()?,
        })
    }
}

/// Formats a report as a plain table.
pub fn format_table(r: &MiReport) -> String {
    let mut out = String::new();
    if !r.single.is_empty() {
        out.push_str("       x        y   mi_nats       h_z  h_z_given_theta\n");
        for s in &r.single {
            out.push_str(&format!(
                "{:>8.3} {:>8.3} {:>9.5} {:>9.5} {:>16.5}\n",
                s.at[0], s.at[1], s.mi_nats, s.h_z, s.h_z_given_theta
            ));
        }
    }
    if !r.pair.is_empty() {
        out.push_str("      x1       y1       x2       y2   mi_nats\n");
        for p in &r.pair {
            out.push_str(&format!(
                "{:>8.3} {:>8.3} {:>8.3} {:>8.3} {:>9.5}\n",
                p.at[0][0], p.at[0][1], p.at[1][0], p.at[1][1], p.mi_nats
            ));
        }
    }
    out
}
