//! The `cosearch` command line. Bad input: a message on stderr, exit code 2.

use clap::{Parser, Subcommand};
use cosearch_sim::filter_demo;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "cosearch",
    version,
    about = "Cooperative information-theoretic search for UAV teams"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Particle filter alone: localize a fixed target on the 40 m field from noisy position fixes.
    Filter {
        /// Active particles (at most 4096).
        #[arg(long, default_value_t = 1000)]
        particles: usize,
        /// Number of fixes to fuse.
        #[arg(long, default_value_t = 10)]
        steps: usize,
        /// True target position X,Y in metres.
        #[arg(long, default_value = "30,30", value_parser = parse_point)]
        target: [f32; 2],
        /// Standard deviation of each fix, metres.
        #[arg(long, default_value_t = 4.0)]
        sigma: f32,
        /// Side of the square D around the estimate, metres.
        #[arg(long, default_value_t = 2.0)]
        d_side: f32,
        /// Entropy histogram cell side, metres.
        #[arg(long, default_value_t = 1.0)]
        cell: f32,
        /// Seed of the world and the filter.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
}

/// Parses `X,Y` into two finite numbers.
fn parse_point(s: &str) -> Result<[f32; 2], String> {
    let (x, y) = s
        .split_once(',')
        .ok_or_else(|| format!("expected X,Y, got {s:?}"))?;
    let p = |v: &str| {
        v.trim()
            .parse::<f32>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| format!("{v:?} is not a finite number"))
    };
    Ok([p(x)?, p(y)?])
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Filter {
            particles,
            steps,
            target,
            sigma,
            d_side,
            cell,
            seed,
            json,
        } => {
            let params = filter_demo::DemoParams {
                particles,
                steps,
                target,
                fix_sigma: sigma,
                d_side,
                entropy_cell: cell,
                seed,
            };
            match filter_demo::run(&params) {
                Ok(steps) => {
                    if json {
                        println!(
                            "{}",
                            serde_json::to_string_pretty(&steps).expect("plain data serializes")
                        );
                    } else {
                        println!("step  estimate_x  estimate_y  error_m  p_in_d  entropy_nats    neff  resampled");
                        for s in &steps {
                            println!(
                                "{:>4}  {:>10.3}  {:>10.3}  {:>7.3}  {:>6.3}  {:>12.3}  {:>6.1}  {}",
                                s.step, s.estimate[0], s.estimate[1], s.error_m, s.p_in_d, s.entropy_nats, s.neff, s.resampled
                            );
                        }
                    }
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("cosearch filter: {e}");
                    ExitCode::from(2)
                }
            }
        }
    }
}
