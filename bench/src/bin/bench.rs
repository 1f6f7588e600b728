//! `bench [--json] [--sweep] [--budget-ms MS]`: times core's operations on this
//! machine (the paper's N = 1000, Q = 256, pair grid 64; `--sweep` adds N and Q
//! sweeps) and prints a table, or JSON. The same report as `cosearch bench`, built
//! for any std target: `firmware/run.sh bench-armv7` and `bench-pxa255` run it
//! under qemu-arm.
//!
//! `bench --count single-mi|team-step --repeat K`: runs one workload K times and
//! nothing else (K = 0: only its setup), for an instruction counter that sees the
//! whole process (`scripts/pxa255-icount.sh`: the count of K = 1 minus that of
//! K = 0 is one call). `single-mi`: one fast single MI of the report's fixture,
//! N = 1000, Q = 256. `team-step`: one full step (plan by Algorithm 1, act, sense,
//! share, fuse) of the report's 4-vehicle pairwise team at its first planning step,
//! N = 1000; every call after the first restores the team from its template first
//! (a copy of the four agents, counted with the call). `plan-step`: Algorithm 1
//! alone, all rounds, for that team, restored the same way. `--optimizer C,E,S`
//! replaces the preset's optimizer budget (coarse grid, evaluations per block,
//! sweeps) for `team-step` and `plan-step`.

use cosearch_bench::report::{self, Options};
use cosearch_bench::{plan_team, team_step, BenchError};
use cosearch_core::agent::Strategy;
use cosearch_core::optimize::OptimizerConfig;
use cosearch_core::{MiMethod, Rng};
use std::hint::black_box;
use std::process::ExitCode;
use std::time::Duration;

/// A workload of `--count`.
#[derive(Clone, Copy)]
enum Workload {
    SingleMi,
    TeamStep,
    PlanStep,
}

fn main() -> ExitCode {
    let mut options = Options::default();
    let mut json = false;
    let (mut count, mut repeat, mut optimizer) = (None, 1u32, None);
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--json" => json = true,
            "--sweep" => options.sweep = true,
            "--budget-ms" => match args.next().and_then(|v| v.parse::<u64>().ok()) {
                Some(ms) => options.budget = Duration::from_millis(ms),
                None => return usage("--budget-ms needs a whole number of milliseconds"),
            },
            "--count" => match args.next().as_deref() {
                Some("single-mi") => count = Some(Workload::SingleMi),
                Some("team-step") => count = Some(Workload::TeamStep),
                Some("plan-step") => count = Some(Workload::PlanStep),
                _ => return usage("--count needs single-mi, team-step or plan-step"),
            },
            "--optimizer" => match args.next().as_deref().and_then(parse_budget) {
                Some(o) => optimizer = Some(o),
                None => return usage("--optimizer needs COARSE,EVALS,SWEEPS (whole numbers)"),
            },
            "--repeat" => match args.next().and_then(|v| v.parse::<u32>().ok()) {
                Some(k) => repeat = k,
                None => return usage("--repeat needs a whole number"),
            },
            other => return usage(&format!("unknown argument {other:?}")),
        }
    }
    if let Some(workload) = count {
        return match run_count(workload, repeat, optimizer) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("bench: {e}");
                ExitCode::FAILURE
            }
        };
    }
    match report::run(&options) {
        Ok(r) if json => match serde_json::to_string_pretty(&r) {
            Ok(s) => {
                println!("{s}");
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("bench: {e}");
                ExitCode::FAILURE
            }
        },
        Ok(r) => {
            print!("{r}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("bench: {e}");
            ExitCode::FAILURE
        }
    }
}

/// `C,E,S` as an optimizer budget (the default refinement step).
fn parse_budget(v: &str) -> Option<OptimizerConfig> {
    let mut parts = v.split(',').map(|p| p.trim().parse::<usize>().ok());
    let (Some(Some(coarse)), Some(Some(max_evals)), Some(Some(sweeps)), None) =
        (parts.next(), parts.next(), parts.next(), parts.next())
    else {
        return None;
    };
    Some(OptimizerConfig {
        coarse,
        max_evals,
        sweeps,
        ..OptimizerConfig::default()
    })
}

/// Sets `workload` up, then runs it `repeat` times; prints the same line whatever
/// the result, so runs of every `repeat` do the same output work.
fn run_count(
    workload: Workload,
    repeat: u32,
    optimizer: Option<OptimizerConfig>,
) -> Result<(), BenchError> {
    match workload {
        Workload::SingleMi => {
            let mut mi = report::fixture(1000)?;
            let q256 = mi.grid(256)?;
            for _ in 0..repeat {
                black_box(mi.single(black_box(&q256), MiMethod::Fast)?);
            }
        }
        Workload::TeamStep | Workload::PlanStep => {
            let template = report::team_with(4, Strategy::Pairwise, optimizer)?;
            let mut work = template.clone();
            let (mut world, mut tick) = (Rng::new(7), 1u64);
            for k in 0..repeat {
                if k > 0 {
                    work.clone_from_slice(&template);
                }
                if matches!(workload, Workload::PlanStep) {
                    plan_team(black_box(&mut work), &mut tick)?;
                } else {
                    team_step(black_box(&mut work), &mut world, &mut tick)?;
                }
            }
            black_box(&work);
        }
    }
    println!("count repeat {repeat}");
    Ok(())
}

fn usage(why: &str) -> ExitCode {
    eprintln!(
        "bench: {why}\nusage: bench [--json] [--sweep] [--budget-ms MS]\n       bench --count single-mi|team-step|plan-step [--repeat K] [--optimizer C,E,S]"
    );
    ExitCode::from(2)
}
