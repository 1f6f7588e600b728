//! The timed run of every workload of this crate on this machine (wall clock), as a
//! text table or JSON: what `cosearch bench` and the `bench` binary print.
//!
//! Each op runs for its time budget in [`SLICES`] equal slices (at least one call
//! each) and is reported as the mean per call of its fastest slice, so a slow spell
//! of a shared machine does not count. The fast single MI and its two floors (the N
//! exact bearings, and the N bearings as the MI computes them) run their slices in
//! turn, so a change of the machine's speed hits them alike. The
//! team workloads restore their agents from a template before every call; that copy
//! is timed on its own and subtracted.

use crate::{
    first_step, plan_team, plan_team_metered, team_step, BenchError, Meter, MiBench, TEAM,
};
use cosearch_config::{paper, paper_agent_config, BuildError};
use cosearch_core::agent::Strategy;
use cosearch_core::optimize::OptimizerConfig;
use cosearch_core::{FlightAgent, MiMethod, Rng};
use serde::Serialize;
use std::boxed::Box;
use std::format;
use std::hint::black_box;
use std::string::{String, ToString};
use std::time::{Duration, Instant};
use std::vec::Vec;

/// Largest particle count of the sweep.
pub const MAX_N: usize = 4096;
/// Largest bin count of the sweep.
pub const MAX_Q: usize = 1024;
/// MI scratch work for the 64-bin pair grid (and any up to 256 bins at sigma = 0.1).
pub const WORK: usize = 16_384;

/// The MI fixture of the report.
pub type Fixture = MiBench<MAX_N, MAX_Q, WORK>;

/// What to run.
#[derive(Debug, Clone, Copy)]
pub struct Options {
    /// Also sweep N in {256, 1000, 4096} and Q in {64, 256, 1024}.
    pub sweep: bool,
    /// Run time per op, in [`SLICES`] slices.
    pub budget: Duration,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            sweep: false,
            budget: Duration::from_millis(200),
        }
    }
}

/// One timed op.
#[derive(Debug, Clone, Serialize)]
pub struct Entry {
    /// Operation.
    pub op: String,
    /// Path or strategy (`fast`, `direct`, `single`, `pairwise`, or empty).
    pub variant: String,
    /// Particles.
    pub n: usize,
    /// Bins (0 where none).
    pub q: usize,
    /// Vehicles (0 where none).
    pub vehicles: usize,
    /// Calls timed, over all slices.
    pub calls: u64,
    /// Mean seconds per call of the fastest slice.
    pub seconds: f64,
}

/// The headline ratios at N = 1000, Q = 256 (pair grid 64), with their targets.
#[derive(Debug, Clone, Serialize)]
pub struct Ratios {
    /// Direct over fast single MI (target >= 50).
    pub single_direct_over_fast: f64,
    /// Fast single MI over the bearings-only loop (target <= 2).
    pub single_fast_over_bearings: f64,
    /// Fast single MI over the N bearings computed as it computes them (no target:
    /// the floor above is the sensor's exact bearings).
    pub single_fast_over_mi_bearings: f64,
    /// Direct over fast pairwise MI, both on the 64-bin grid (target >= 20).
    pub pair_direct_over_fast: f64,
}

/// The MI each path gave on the benchmark cloud (nats).
#[derive(Debug, Clone, Serialize)]
pub struct Agreement {
    /// Fast single MI, Q = 256.
    pub single_fast: f32,
    /// Direct single MI, Q = 256.
    pub single_direct: f32,
    /// Fast pairwise MI, 64-bin grid.
    pub pair_fast: f32,
    /// Direct pairwise MI, 64-bin grid.
    pub pair_direct: f32,
}

impl core::fmt::Display for Agreement {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "single {:.6} against {:.6} nats ({:+.2e}); pair {:.6} against {:.6} nats ({:+.2e})",
            self.single_fast,
            self.single_direct,
            self.single_fast - self.single_direct,
            self.pair_fast,
            self.pair_direct,
            self.pair_fast - self.pair_direct
        )
    }
}

/// Everything a run measured.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// CPU model, architecture and cores, as far as the OS tells.
    pub machine: String,
    /// The unit of `seconds` (wall clock).
    pub clock: String,
    /// Every op.
    pub entries: Vec<Entry>,
    /// The headline ratios.
    pub ratios: Ratios,
    /// The MI values behind them.
    pub agreement: Agreement,
}

/// Slices of an op's time budget (see the module docs).
pub const SLICES: usize = 5;

/// What [`time`] measured of one op.
#[derive(Debug, Clone, Copy)]
struct Timing {
    calls: u64,
    /// Mean seconds per call of the fastest slice.
    seconds: f64,
    /// The op's last value.
    value: f32,
    /// Whether the op measured its own time.
    own: bool,
}

/// A timed op: its value and, if it measures its own time, that time (else the
/// call's wall clock counts).
type Op<'a> = dyn FnMut() -> Result<(f32, Option<Duration>), BenchError> + 'a;

/// Runs the `ops` for `budget` each, in [`SLICES`] slices taken in turn.
fn time<const K: usize>(
    budget: Duration,
    ops: [&mut Op<'_>; K],
) -> Result<[Timing; K], BenchError> {
    let slice = budget / SLICES as u32;
    let mut out = [Timing {
        calls: 0,
        seconds: f64::INFINITY,
        value: 0.0,
        own: false,
    }; K];
    let mut ops = ops;
    for _ in 0..SLICES {
        for (op, t) in ops.iter_mut().zip(out.iter_mut()) {
            let (start, mut spent, mut calls) = (Instant::now(), Duration::ZERO, 0u64);
            while calls == 0 || start.elapsed() < slice {
                let call = Instant::now();
                let (value, own) = op()?;
                t.own |= own.is_some();
                spent += own.unwrap_or_else(|| call.elapsed());
                t.value = black_box(value);
                calls += 1;
            }
            t.calls += calls;
            t.seconds = t.seconds.min(spent.as_secs_f64() / calls as f64);
        }
    }
    Ok(out)
}

/// An op that the wall clock times.
fn wall(
    mut f: impl FnMut() -> Result<f32, BenchError>,
) -> impl FnMut() -> Result<(f32, Option<Duration>), BenchError> {
    move || f().map(|v| (v, None))
}

struct Recorder {
    budget: Duration,
    entries: Vec<Entry>,
}

impl Recorder {
    fn push(
        &mut self,
        op: &str,
        variant: &str,
        (n, q, vehicles): (usize, usize, usize),
        t: &Timing,
    ) {
        self.entries.push(Entry {
            op: op.to_string(),
            variant: variant.to_string(),
            n,
            q,
            vehicles,
            calls: t.calls,
            seconds: t.seconds,
        });
    }

    fn run(
        &mut self,
        op: &str,
        variant: &str,
        dims: (usize, usize, usize),
        f: impl FnMut() -> Result<f32, BenchError>,
    ) -> Result<(f64, f32), BenchError> {
        let [t] = time(self.budget, [&mut wall(f)])?;
        self.push(op, variant, dims, &t);
        Ok((t.seconds, t.value))
    }

    /// Times `op` on a fresh copy of `template` per call; the copy is timed on its
    /// own and subtracted, unless `op` measures its own time (see [`Op`]).
    fn run_team(
        &mut self,
        op: &str,
        variant: &str,
        dims: (usize, usize, usize),
        template: &[FlightAgent],
        mut f: impl FnMut(&mut [FlightAgent]) -> Result<(f32, Option<Duration>), BenchError>,
    ) -> Result<(), BenchError> {
        let mut work = template.to_vec();
        let [mut t] = time(
            self.budget,
            [&mut || {
                work.clone_from_slice(template);
                f(&mut work)
            }],
        )?;
        if !t.own {
            let [copy] = time(
                self.budget,
                [&mut wall(|| {
                    work.clone_from_slice(template);
                    Ok(0.0)
                })],
            )?;
            t.seconds = (t.seconds - copy.seconds).max(0.0);
        }
        self.push(op, variant, dims, &t);
        Ok(())
    }
}

/// A [`Meter`] summing, over the ticks of a planning step, the slowest agent's
/// time in each tick.
#[derive(Default)]
struct CriticalPath {
    total: Duration,
    tick: [Duration; TEAM],
}

impl Meter for CriticalPath {
    fn agent<R>(&mut self, agent: usize, work: impl FnOnce() -> R) -> R {
        let start = Instant::now();
        let r = work();
        if let Some(t) = self.tick.get_mut(agent) {
            *t += start.elapsed();
        }
        r
    }

    fn tick(&mut self) {
        self.total += self.tick.iter().copied().max().unwrap_or_default();
        self.tick = [Duration::ZERO; TEAM];
    }
}

/// The MI fixture for `n` particles, boxed (it is about 0.25 MB).
pub fn fixture(n: usize) -> Result<Box<Fixture>, BenchError> {
    Ok(Box::new(Fixture::new(n)?))
}

/// Builds a team of `n` mission agents with `strategy` at their first step.
pub fn team(n: usize, strategy: Strategy) -> Result<Vec<FlightAgent>, BenchError> {
    team_with(n, strategy, None)
}

/// [`team`], its optimizer budget replaced by `optimizer` if given (to measure what
/// a budget costs; the preset's otherwise).
pub fn team_with(
    n: usize,
    strategy: Strategy,
    optimizer: Option<OptimizerConfig>,
) -> Result<Vec<FlightAgent>, BenchError> {
    let mut agents = Vec::with_capacity(n);
    for id in 0..n {
        let mut config = paper_agent_config(id, n, strategy, 1).map_err(BuildError::Param)?;
        if let Some(o) = optimizer {
            config.planner.optimizer = o;
        }
        let sensor = paper::PARAMS.sensor().map_err(BuildError::Param)?;
        agents.push(FlightAgent::new(&config, sensor)?);
    }
    first_step(&mut agents, &mut Rng::new(1))?;
    Ok(agents)
}

/// Runs every workload.
pub fn run(options: &Options) -> Result<Report, BenchError> {
    let mut rec = Recorder {
        budget: options.budget,
        entries: Vec::new(),
    };
    let paper_n = 1000;
    let mut mi = fixture(paper_n)?;
    let (q256, q64) = (mi.grid(256)?, mi.grid(64)?);

    // The ratios' three ops in turn (see the module docs); `mi` is shared.
    let mi_cell = core::cell::RefCell::new(&mut mi);
    let [fast_t, floor_t, mi_floor_t] = time(
        options.budget,
        [
            &mut wall(|| mi_cell.borrow_mut().single(&q256, MiMethod::Fast)),
            &mut wall(|| Ok(mi_cell.borrow_mut().bearings())),
            &mut wall(|| Ok(mi_cell.borrow_mut().bearings_for_mi())),
        ],
    )?;
    rec.push("single MI", "fast", (paper_n, 256, 1), &fast_t);
    let (fast, single_fast, floor) = (fast_t.seconds, fast_t.value, floor_t.seconds);
    let (direct, single_direct) = rec.run("single MI", "direct", (paper_n, 256, 1), || {
        mi.single(&q256, MiMethod::Direct)
    })?;
    rec.push("bearings only", "", (paper_n, 0, 1), &floor_t);
    rec.push("bearings only", "MI's", (paper_n, 0, 1), &mi_floor_t);
    let (pfast, pair_fast) = rec.run("pair MI", "fast", (paper_n, 64, 2), || {
        mi.pair(&q256, &q64, MiMethod::Fast)
    })?;
    let (pdirect, pair_direct) = rec.run("pair MI", "direct", (paper_n, 64, 2), || {
        mi.pair(&q64, &q64, MiMethod::Direct)
    })?;
    let sizes: &[usize] = if options.sweep {
        &[256, 1000, 4096]
    } else {
        &[1000]
    };
    for &n in sizes {
        let mut f = fixture(n)?;
        rec.run("filter update + resample", "", (n, 0, 0), || {
            f.filter_update()
        })?;
        if options.sweep && n != paper_n {
            for method in [MiMethod::Fast, MiMethod::Direct] {
                rec.run("single MI", name(method), (n, 256, 1), || {
                    f.single(&q256, method)
                })?;
            }
            rec.run("bearings only", "", (n, 0, 1), || Ok(f.bearings()))?;
        }
    }
    if options.sweep {
        for q in [64, 1024] {
            let grid = mi.grid(q)?;
            for method in [MiMethod::Fast, MiMethod::Direct] {
                rec.run("single MI", name(method), (paper_n, q, 1), || {
                    mi.single(&grid, method)
                })?;
            }
        }
    }
    drop(mi);

    for strategy in [Strategy::Single, Strategy::Pairwise] {
        for n in 2..=4 {
            let template = team(n, strategy)?;
            let mut tick = 1u64;
            let dims = (paper_n, 256, n);
            rec.run_team(
                "planning step",
                strategy_name(strategy),
                dims,
                &template,
                |work| plan_team(work, &mut tick).map(|r| (f32::from(r), None)),
            )?;
        }
    }
    let template = team(4, Strategy::Pairwise)?;
    let mut tick = 1u64;
    // The same step, the vehicles on their own computers: per tick, the slowest
    // vehicle's calls (the step's critical path), the time each call counts.
    rec.run_team(
        "planning step, per vehicle",
        "pairwise",
        (paper_n, 256, 4),
        &template,
        |work| {
            let mut meter = CriticalPath::default();
            let rounds = plan_team_metered(work, &mut tick, &mut meter)?;
            Ok((f32::from(rounds), Some(meter.total)))
        },
    )?;
    let (mut world, mut tick) = (Rng::new(7), 1u64);
    rec.run_team(
        "team step",
        "pairwise",
        (paper_n, 256, 4),
        &template,
        |work| team_step(work, &mut world, &mut tick).map(|()| (0.0, None)),
    )?;

    Ok(Report {
        machine: machine(),
        clock: "wall clock, seconds per call".to_string(),
        entries: rec.entries,
        ratios: Ratios {
            single_direct_over_fast: direct / fast,
            single_fast_over_bearings: fast / floor,
            single_fast_over_mi_bearings: fast / mi_floor_t.seconds,
            pair_direct_over_fast: pdirect / pfast,
        },
        agreement: Agreement {
            single_fast,
            single_direct,
            pair_fast,
            pair_direct,
        },
    })
}

fn name(m: MiMethod) -> &'static str {
    match m {
        MiMethod::Fast => "fast",
        MiMethod::Direct => "direct",
    }
}

fn strategy_name(s: Strategy) -> &'static str {
    match s {
        Strategy::Single => "single",
        Strategy::Pairwise => "pairwise",
        Strategy::Joint => "joint",
    }
}

/// CPU model, architecture and core count, from `/proc/cpuinfo` where there is one.
pub fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name") || l.starts_with("Processor"))
                .and_then(|l| l.split(':').nth(1))
                .map(|v| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".to_string());
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    format!("{cpu}, {}, {cores} cores", std::env::consts::ARCH)
}

/// `seconds` in s, ms or us, as the tables print it.
pub fn human(seconds: f64) -> String {
    match seconds {
        s if s >= 1.0 => format!("{s:.2} s"),
        s if s >= 1e-3 => format!("{:.2} ms", s * 1e3),
        s => format!("{:.1} us", s * 1e6),
    }
}

impl core::fmt::Display for Report {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        writeln!(f, "cosearch bench on {} ({})", self.machine, self.clock)?;
        writeln!(
            f,
            "{:<26} {:<9} {:>5} {:>5} {:>3} {:>7} {:>10}",
            "op", "variant", "N", "Q", "n_v", "calls", "per call"
        )?;
        for e in &self.entries {
            writeln!(
                f,
                "{:<26} {:<9} {:>5} {:>5} {:>3} {:>7} {:>10}",
                e.op,
                e.variant,
                e.n,
                e.q,
                e.vehicles,
                e.calls,
                human(e.seconds)
            )?;
        }
        let r = &self.ratios;
        writeln!(
            f,
            "single MI, direct / fast: {:.0}x (target >= 50x)",
            r.single_direct_over_fast
        )?;
        writeln!(
            f,
            "single MI, fast / bearings only: {:.2}x (target <= 2x); over the MI's own bearings {:.2}x",
            r.single_fast_over_bearings, r.single_fast_over_mi_bearings
        )?;
        writeln!(
            f,
            "pair MI, direct / fast (64 bins): {:.0}x (target >= 20x)",
            r.pair_direct_over_fast
        )?;
        writeln!(f, "MI, fast against direct: {}", self.agreement)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::cell::RefCell;

    #[test]
    fn an_op_counts_its_fastest_slice_and_ops_take_turns() {
        // An op that reports its own time: 1 ms on its first call, 1 us after, so
        // only the first slice is slow. The other op is timed by the wall clock.
        let (calls, mut first) = (RefCell::new(Vec::new()), true);
        let mut own = || {
            calls.borrow_mut().push('a');
            let us = if core::mem::take(&mut first) { 1000 } else { 1 };
            Ok((1.0, Some(Duration::from_micros(us))))
        };
        let mut walled = wall(|| {
            calls.borrow_mut().push('b');
            Ok(2.0)
        });
        let [a, b] = time(Duration::from_millis(5), [&mut own, &mut walled]).unwrap();
        assert!((a.seconds - 1e-6).abs() < 1e-12, "{}", a.seconds);
        assert!(a.own && !b.own);
        assert!(a.calls >= SLICES as u64 && b.calls >= SLICES as u64);
        assert!(b.seconds > 0.0 && b.seconds.is_finite());
        assert_eq!((a.value, b.value), (1.0, 2.0));
        // a's slice, b's, a's, ...: 2 SLICES runs of calls.
        drop((own, walled));
        let calls = calls.into_inner();
        let runs = 1 + calls.windows(2).filter(|w| w[0] != w[1]).count();
        assert_eq!((runs, calls.first()), (2 * SLICES, Some(&'a')));
    }
}
