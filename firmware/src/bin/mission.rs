//! The paper's mission on an ARM Linux companion computer (armv7, or the
//! soft-float PXA255 class), or on the host: the same `cosearch_firmware::mission`
//! code the Cortex-M4F image runs. Prints one `RESULT` line per step and a final
//! one with the estimate's exact bits, and exits 0 only when the target was
//! localized within D.
//!
//! Usage: `mission [--team N] [--strategy single|pairwise] [--seed S]` (defaults:
//! 4 vehicles, pairwise, `mission::SEED`); `mission --sizes` prints the RAM one vehicle
//! needs and exits.

use cosearch_config::paper;
use cosearch_core::agent::Strategy;
use cosearch_firmware::mission::{self, MissionError};
use std::process::ExitCode;

fn main() -> ExitCode {
    match run() {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(1),
        Err(e) => {
            eprintln!("mission failed: {e}");
            ExitCode::from(2)
        }
    }
}

fn run() -> Result<bool, String> {
    let (mut team, mut strategy, mut seed) = (4usize, Strategy::Pairwise, mission::SEED);
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = |name: &str| args.next().ok_or(format!("{name} needs a value"));
        match a.as_str() {
            "--team" => {
                team = value("--team")?
                    .parse()
                    .map_err(|e| format!("--team: {e}"))?
            }
            "--seed" => {
                seed = value("--seed")?
                    .parse()
                    .map_err(|e| format!("--seed: {e}"))?
            }
            "--sizes" => {
                // The RAM one vehicle needs (filter, planner, MI scratch and memo).
                println!(
                    "FOOTPRINT vehicle_ram_bytes {}",
                    std::mem::size_of::<mission::MissionAgent>()
                );
                // Its drivers and runtime state, and the team's in-memory radio.
                println!(
                    "FOOTPRINT vehicle_runtime_bytes {}",
                    std::mem::size_of::<mission::MissionVehicle<'_>>()
                );
                println!(
                    "FOOTPRINT bus_bytes {}",
                    std::mem::size_of::<mission::MissionBus>()
                );
                return Ok(true);
            }
            "--strategy" => {
                strategy = match value("--strategy")?.as_str() {
                    "single" => Strategy::Single,
                    "pairwise" => Strategy::Pairwise,
                    other => return Err(format!("--strategy: unknown {other:?}")),
                }
            }
            other => return Err(format!("unknown argument {other:?}")),
        }
    }
    let fail = |e: MissionError| format!("{e:?}");
    let mut agents = Vec::with_capacity(team);
    for id in 0..team {
        agents.push(mission::build(id, team, strategy, seed).map_err(fail)?);
    }
    let bus = mission::MissionBus::new();
    let outcome = mission::fly(&mut agents, &bus, seed, paper::TARGET, |r| {
        println!(
            "RESULT step {} estimate {:x} {:x} rounds {}",
            r.step,
            r.estimate[0].to_bits(),
            r.estimate[1].to_bits(),
            r.rounds
        );
        println!(
            "step {}: error {} m, P(D) {}, separation {} m",
            r.step, r.error_m, r.p_in_d, r.min_separation_m
        );
        let h = r.health;
        if !h.consistent || h.stuck != 0 || h.suspect != 0 {
            println!(
                "step {}: monitor: consistent {}, widened {} times, stuck {:#b}, suspect {:#b}",
                r.step, h.consistent, h.widenings, h.stuck, h.suspect
            );
        }
    })
    .map_err(fail)?;
    let e = outcome.last.estimate;
    println!(
        "RESULT final estimate {:x} {:x} localized {}",
        e[0].to_bits(),
        e[1].to_bits(),
        u8::from(outcome.localized)
    );
    println!(
        "final error {} m, smallest separation {} m",
        outcome.last.error_m, outcome.min_separation_m
    );
    Ok(outcome.localized)
}
