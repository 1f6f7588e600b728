//! `bench [--json] [--sweep] [--budget-ms MS]`: times core's operations on this
//! machine (the paper's N = 1000, Q = 256, pair grid 64; `--sweep` adds N and Q
//! sweeps) and prints a table, or JSON. The same report as `cosearch bench`, built
//! for any std target: `firmware/run.sh bench-armv7` and `bench-pxa255` run it
//! under qemu-arm.

use cosearch_firmware::bench::report::{self, Options};
use std::process::ExitCode;
use std::time::Duration;

fn main() -> ExitCode {
    let mut options = Options::default();
    let mut json = false;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--json" => json = true,
            "--sweep" => options.sweep = true,
            "--budget-ms" => match args.next().and_then(|v| v.parse::<u64>().ok()) {
                Some(ms) => options.budget = Duration::from_millis(ms),
                None => return usage("--budget-ms needs a whole number of milliseconds"),
            },
            other => return usage(&format!("unknown argument {other:?}")),
        }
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

fn usage(why: &str) -> ExitCode {
    eprintln!("bench: {why}\nusage: bench [--json] [--sweep] [--budget-ms MS]");
    ExitCode::from(2)
}
