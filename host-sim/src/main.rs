//! The `cosearch` command line. Bad input: a message on stderr, exit code 2, and
//! nothing on stdout.

use clap::{Parser, Subcommand, ValueEnum};
use cosearch_core::MiMethod;
use cosearch_firmware::process;
use cosearch_sim::batch::{self, CompareRow, Shard};
use cosearch_sim::input::{parse_pair, parse_point, InputError, SensorKind};
use cosearch_sim::mi_cmd::{self, Evaluator, SensorOptions};
use cosearch_sim::scenario::{self, Scenario};
use cosearch_sim::summary::MissionSummary;
use cosearch_sim::{figures, filter_demo, mi_map, server, team, world};
use std::path::{Path, PathBuf};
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

/// MI quadrature path.
#[derive(Debug, Clone, Copy, ValueEnum)]
enum Method {
    /// Binned deposit convolved with the tabulated kernel.
    Fast,
    /// Kernel evaluated per particle and bin.
    Direct,
}

#[derive(clap::Args)]
struct SensorArgs {
    /// Particle file with header `x,y,weight` (weights need not be normalized).
    #[arg(long)]
    particles: PathBuf,
    /// Bearing noise model.
    #[arg(long, value_enum, default_value_t = SensorKind::Bounded)]
    sensor: SensorKind,
    /// Bearing noise standard deviation, radians.
    #[arg(long, default_value_t = 0.1)]
    sigma: f32,
    /// Outlier (clutter) weight in [0, 1), wrapped model only.
    #[arg(long)]
    outlier: Option<f32>,
    /// Quadrature bins Q over [-pi, pi) (4..=1024).
    #[arg(long, default_value_t = 256)]
    bins: usize,
    /// Quadrature path.
    #[arg(long, value_enum, default_value_t = Method::Fast)]
    method: Method,
}

impl SensorArgs {
    fn options(&self) -> SensorOptions {
        SensorOptions {
            kind: self.sensor,
            sigma: self.sigma,
            outlier: self.outlier,
            bins: self.bins,
            method: match self.method {
                Method::Fast => MiMethod::Fast,
                Method::Direct => MiMethod::Direct,
            },
        }
    }
}

#[derive(Subcommand)]
enum Command {
    /// Particle filter alone: localize a fixed target on the 40 m field from noisy position fixes.
    Filter {
        /// Active particles (1..=4096).
        #[arg(long, default_value_t = 1000)]
        particles: usize,
        /// Number of fixes to fuse (at most 100000).
        #[arg(long, default_value_t = 10)]
        steps: usize,
        /// True target position X,Y in metres, inside the field [0, 40]^2.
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
        /// Also write the final particle set to this CSV file (`x,y,weight`).
        #[arg(long)]
        particles_out: Option<PathBuf>,
    },
    /// Mutual information of the next bearing(s) with the target, from a particle file.
    Mi {
        #[command(flatten)]
        sensor: SensorArgs,
        /// Candidate vehicle position X,Y (repeatable): single-vehicle MI.
        #[arg(long = "at", value_parser = parse_point)]
        at: Vec<[f32; 2]>,
        /// Candidate pair X1,Y1:X2,Y2 (repeatable): pairwise MI I(z_i, z_j; theta).
        #[arg(long = "pair", value_parser = parse_pair)]
        pair: Vec<[[f32; 2]; 2]>,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// List the scenario presets, or print one as TOML.
    Presets {
        /// Print this preset as TOML (a starting point for a custom scenario).
        #[arg(long)]
        show: Option<String>,
    },
    /// Fly one mission and write trace.json, summary.json and the figures.
    Run {
        #[command(flatten)]
        scenario: ScenarioArgs,
        /// World seed (default: the scenario's).
        #[arg(long)]
        seed: Option<u64>,
        /// Output directory (created).
        #[arg(long)]
        out: PathBuf,
    },
    /// Monte Carlo over seeds with random targets; writes runs.json and summary.json.
    Batch {
        #[command(flatten)]
        scenario: ScenarioArgs,
        /// Number of runs (seeds).
        #[arg(long)]
        runs: u64,
        /// Base seed (default: the scenario's).
        #[arg(long)]
        seed: Option<u64>,
        /// Worker threads (default: all cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// Run only the I-th of K disjoint slices of the runs (e.g. a Slurm array task).
        #[arg(long, value_parser = Shard::parse)]
        shard: Option<Shard>,
        /// Output directory (created).
        #[arg(long)]
        out: PathBuf,
    },
    /// Batches of paper-4-pairwise at rising fault levels (radio loss, missing,
    /// NaN and infinite readings), plus the faults-4-pairwise preset: faults.md,
    /// faults.json and a plot of the localization rate against the level.
    Faults {
        /// Comma-separated fault levels in [0, 1].
        #[arg(long, value_delimiter = ',', default_value = "0,0.25,0.5,0.75,1")]
        levels: Vec<f32>,
        #[command(flatten)]
        series: Series,
    },
    /// Combine batch (shard) directories into one summary.
    Merge {
        /// Shard directories.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Output directory (default: print the summary only).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// The same seeds and targets for several presets: a table and a plot.
    Compare {
        /// Comma-separated preset names.
        #[arg(long, value_delimiter = ',', required = true)]
        presets: Vec<String>,
        #[command(flatten)]
        series: Series,
    },
    /// Time core's operations on this machine (N = 1000, Q = 256): per-op cost, the
    /// fast/direct ratios and the MI difference between the paths.
    Bench {
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
        /// Also sweep N in {256, 1000, 4096} and Q in {64, 256, 1024}.
        #[arg(long)]
        sweep: bool,
        /// Run time per op, milliseconds (its figure is the fastest of five slices).
        #[arg(long, default_value_t = 200)]
        budget_ms: u64,
        /// Write the report as Markdown (BENCHMARKS.md) here.
        #[arg(long)]
        markdown: Option<PathBuf>,
        /// With --markdown: the commit named in it.
        #[arg(long, default_value = "unknown")]
        commit: String,
        /// Write the log-log cost plot (needs --sweep) as DIR/bench-cost.png and .svg.
        #[arg(long)]
        plot: Option<PathBuf>,
    },
    /// Fly a mission as a team of processes on loopback: the world server here,
    /// one `cosearch vehicle` process per vehicle; writes run's outputs and team.json.
    Team {
        #[command(flatten)]
        scenario: ScenarioArgs,
        /// World seed (default: the scenario's).
        #[arg(long)]
        seed: Option<u64>,
        /// Steps are dt / TIME_SCALE of wall time (10: a 1 s step takes 100 ms).
        #[arg(long, default_value_t = 10.0)]
        time_scale: f32,
        /// SIGKILL vehicle V's process once it reported step K (repeatable).
        #[arg(long = "kill", value_parser = team::At::parse)]
        kills: Vec<team::At>,
        /// Start vehicle V again once a teammate reported step K (repeatable).
        #[arg(long = "restart", value_parser = team::At::parse)]
        restarts: Vec<team::At>,
        /// The vehicle program with its arguments, split at spaces (default: this
        /// program's `vehicle` command), e.g. an ARM build under qemu-arm.
        #[arg(long)]
        vehicle_cmd: Option<String>,
        /// Output directory (created); the vehicles' files go to OUT/team/.
        #[arg(long)]
        out: PathBuf,
    },
    /// Serve the world to vehicle processes started by hand: writes DIR/team.key
    /// and DIR/vehicle-<id>.toml, then serves until every vehicle has left.
    World {
        #[command(flatten)]
        scenario: ScenarioArgs,
        /// World seed (default: the scenario's).
        #[arg(long)]
        seed: Option<u64>,
        /// Steps are dt / TIME_SCALE of wall time.
        #[arg(long, default_value_t = 1.0)]
        time_scale: f32,
        /// Where the key and the vehicles' configurations go (created).
        #[arg(long)]
        dir: PathBuf,
    },
    /// Fly one vehicle of a team (as `cosearch-vehicle CONFIG` does).
    Vehicle {
        /// The vehicle's configuration file (see docs/usage.md).
        config: PathBuf,
    },
    /// Heat map of single-vehicle MI over the field, particles drawn on it (PNG or SVG).
    MiMap {
        #[command(flatten)]
        sensor: SensorArgs,
        /// Output image, .png or .svg.
        #[arg(long)]
        out: PathBuf,
        /// Field corners X0,Y0,X1,Y1 in metres.
        #[arg(long, default_value = "0,0,40,40", value_parser = parse_field)]
        field: [f32; 4],
        /// Cells per axis.
        #[arg(long, default_value_t = 80)]
        grid: usize,
    },
}

#[derive(clap::Args)]
#[group(required = true, multiple = false)]
struct ScenarioArgs {
    /// A preset name (see `cosearch presets`).
    #[arg(long)]
    preset: Option<String>,
    /// A scenario TOML file.
    #[arg(long)]
    scenario: Option<PathBuf>,
}

impl ScenarioArgs {
    fn load(&self) -> Result<Scenario, InputError> {
        match (&self.preset, &self.scenario) {
            (Some(name), _) => Scenario::preset(name),
            (None, Some(path)) => {
                let text = std::fs::read_to_string(path)
                    .map_err(|e| InputError(format!("{}: {e}", path.display())))?;
                Scenario::from_toml(&text)
                    .map_err(|e| InputError(format!("{}: {e}", path.display())))
            }
            (None, None) => Err(InputError("give --preset NAME or --scenario FILE".into())),
        }
    }
}

/// What `faults` and `compare` share: one batch per row of a table, every row on
/// the same seeds and targets.
#[derive(clap::Args)]
struct Series {
    /// Runs per row (per fault level or preset).
    #[arg(long)]
    runs: u64,
    /// Base seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Output directory (created).
    #[arg(long)]
    out: PathBuf,
}

impl Series {
    /// One row's batch of `s`, summarized under `name`.
    fn summary(&self, s: &Scenario, name: &str) -> Result<batch::BatchSummary, InputError> {
        let jobs = self.jobs.unwrap_or_else(cores);
        let file = batch::run_batch(s, self.seed, self.runs, None, jobs)?;
        Ok(batch::BatchSummary::of(name, self.seed, &file.runs))
    }

    /// Writes `<stem>.md` (the table, which it returns), `<stem>.json` (the rows)
    /// and the figure into the output directory.
    fn write(
        &self,
        stem: &str,
        table: String,
        rows: &impl serde::Serialize,
        figure: impl FnOnce(&std::path::Path) -> Result<Vec<PathBuf>, String>,
    ) -> Result<String, InputError> {
        let out = &self.out;
        let io = |e: std::io::Error| InputError(format!("{}: {e}", out.display()));
        std::fs::create_dir_all(out).map_err(io)?;
        std::fs::write(out.join(format!("{stem}.md")), &table).map_err(io)?;
        write_json(&out.join(format!("{stem}.json")), rows)?;
        figure(out).map_err(|e| InputError(format!("figures: {e}")))?;
        Ok(table)
    }
}

fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<(), InputError> {
    let text = serde_json::to_string_pretty(value).expect("plain data serializes");
    std::fs::write(path, text + "\n").map_err(|e| InputError(format!("{}: {e}", path.display())))
}

fn parse_field(s: &str) -> Result<[f32; 4], String> {
    let v: Vec<f32> = s
        .split(',')
        .map(|t| t.trim().parse::<f32>().ok().filter(|x| x.is_finite()))
        .collect::<Option<_>>()
        .ok_or_else(|| format!("expected four finite numbers X0,Y0,X1,Y1, got {s:?}"))?;
    <[f32; 4]>::try_from(v).map_err(|_| format!("expected X0,Y0,X1,Y1, got {s:?}"))
}

fn run(cli: Cli) -> Result<String, InputError> {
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
            particles_out,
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
            filter(&params, json, particles_out.as_deref())
        }
        Command::Mi {
            sensor,
            at,
            pair,
            json,
        } => mi(&sensor, &at, &pair, json),
        Command::Presets { show } => match show {
            Some(name) => Ok(Scenario::preset(&name)?.to_toml()),
            None => Ok(Scenario::preset_names().join("\n") + "\n"),
        },
        Command::Run {
            scenario,
            seed,
            out,
        } => mission(&scenario.load()?, seed, &out),
        Command::Batch {
            scenario,
            runs,
            seed,
            jobs,
            shard,
            out,
        } => {
            let s = scenario.load()?;
            batch::check_runs(runs)?;
            let seed = seed.unwrap_or(s.seed);
            let file = batch::run_batch(&s, seed, runs, shard, jobs.unwrap_or_else(cores))?;
            let summary = batch::write_batch(&file, &out)?;
            Ok(serde_json::to_string_pretty(&summary).expect("serializes") + "\n")
        }
        Command::Faults { levels, series } => faults(&levels, &series),
        Command::Merge { dirs, out } => {
            let refs: Vec<&Path> = dirs.iter().map(|d| d.as_path()).collect();
            let file = batch::merge(&refs)?;
            let summary = match out {
                Some(dir) => batch::write_batch(&file, &dir)?,
                None => batch::BatchSummary::of(&file.scenario.name, file.seed, &file.runs),
            };
            Ok(serde_json::to_string_pretty(&summary).expect("serializes") + "\n")
        }
        Command::Compare { presets, series } => compare(&presets, &series),
        Command::Bench {
            json,
            sweep,
            budget_ms,
            markdown,
            commit,
            plot,
        } => {
            let options = cosearch_bench::report::Options {
                sweep,
                budget: std::time::Duration::from_millis(budget_ms),
            };
            let out = BenchOutputs {
                json,
                markdown: markdown.as_deref(),
                commit: &commit,
                plot: plot.as_deref(),
            };
            bench(&options, budget_ms, &out)
        }
        Command::Team {
            scenario,
            seed,
            time_scale,
            kills,
            restarts,
            vehicle_cmd,
            out,
        } => {
            let vehicle = match vehicle_cmd {
                Some(cmd) => cmd.split_whitespace().map(Into::into).collect(),
                None => {
                    let exe = std::env::current_exe()
                        .map_err(|e| InputError(format!("this program's path: {e}")))?;
                    vec![exe.into_os_string(), "vehicle".into()]
                }
            };
            let options = team::TeamOptions {
                time_scale,
                kills,
                restarts,
                vehicle,
            };
            team_mission(&scenario.load()?, seed, &options, &out)
        }
        Command::World {
            scenario,
            seed,
            time_scale,
            dir,
        } => {
            let s = scenario.load()?;
            let seed = seed.unwrap_or(s.seed);
            let setup = server::WorldSetup::new(&s, seed, server::TeamTiming { time_scale })
                .map_err(InputError)?;
            let files = setup.write(&dir).map_err(InputError)?;
            eprintln!(
                "cosearch world: serving {}; start each vehicle with",
                s.name
            );
            for f in &files {
                eprintln!("  cosearch-vehicle {}", f.display());
            }
            let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
            let report = setup
                .serve(&s, seed, s.target.position, stop, true)
                .map_err(InputError)?;
            Ok(serde_json::to_string_pretty(&report).expect("serializes") + "\n")
        }
        Command::Vehicle { .. } => unreachable!("main runs the vehicle command"),
        Command::MiMap {
            sensor,
            out,
            field,
            grid,
        } => {
            let mut ev = Evaluator::new(&sensor.particles, &sensor.options())?;
            let map = mi_map::evaluate(&mut ev, field, grid)?;
            mi_map::draw(&map, &ev, &out)?;
            let (best, v) = map.argmax();
            Ok(format!(
                "wrote {}: max {v:.4} nats at ({:.2}, {:.2})\n",
                out.display(),
                best[0],
                best[1]
            ))
        }
    }
}

/// An I/O error on `path`, as the command line reports it.
fn io_error(path: &Path) -> impl Fn(std::io::Error) -> InputError + '_ {
    move |e| InputError(format!("{}: {e}", path.display()))
}

/// `cosearch filter`: the demo's steps as a table or JSON, the final particles
/// to `particles_out`.
fn filter(
    params: &filter_demo::DemoParams,
    json: bool,
    particles_out: Option<&Path>,
) -> Result<String, InputError> {
    filter_demo::check(params).map_err(InputError)?;
    let (steps, filter) = filter_demo::run_keep(params).map_err(|e| InputError(e.to_string()))?;
    if let Some(path) = particles_out {
        let mut file =
            std::io::BufWriter::new(std::fs::File::create(path).map_err(io_error(path))?);
        filter_demo::write_particles(&filter, &mut file)
            .and_then(|()| std::io::Write::flush(&mut file))
            .map_err(io_error(path))?;
    }
    Ok(if json {
        serde_json::to_string_pretty(&steps).expect("plain data serializes") + "\n"
    } else {
        filter_demo::format_table(&steps)
    })
}

/// `cosearch mi`: the MI at each point and pair.
fn mi(
    sensor: &SensorArgs,
    at: &[[f32; 2]],
    pair: &[[[f32; 2]; 2]],
    json: bool,
) -> Result<String, InputError> {
    if at.is_empty() && pair.is_empty() {
        return Err(InputError(
            "give at least one --at X,Y or --pair X1,Y1:X2,Y2".into(),
        ));
    }
    let mut ev = Evaluator::new(&sensor.particles, &sensor.options())?;
    let report = ev.report(at, pair)?;
    Ok(if json {
        serde_json::to_string(&report).expect("plain data serializes") + "\n"
    } else {
        mi_cmd::format_table(&report)
    })
}

/// `cosearch run`: one mission of `s`; its trace, summary and figures in `out`.
fn mission(s: &Scenario, seed: Option<u64>, out: &Path) -> Result<String, InputError> {
    let seed = seed.unwrap_or(s.seed);
    let trace =
        world::run_mission(s, seed, s.target.position).map_err(|e| InputError(e.to_string()))?;
    let summary = MissionSummary::of(&trace, &s.localization, s.dt);
    std::fs::create_dir_all(out).map_err(io_error(out))?;
    write_json(&out.join("trace.json"), &trace)?;
    write_json(&out.join("summary.json"), &summary)?;
    let files = figures::write_all(&trace, [s.field.lo, s.field.hi], s.localization.d_side, out)
        .map_err(|e| InputError(format!("figures: {e}")))?;
    let mut text = format!(
        "{}: final error {:.2} m, P(D) {:.3}, localized at step {}, within 1 m after {}, \
         min separation {:.2} m\n",
        s.name,
        summary.final_error_m,
        summary.p_in_d.last().copied().unwrap_or(0.0),
        summary
            .time_to_localize
            .map_or("never".to_string(), |t| t.to_string()),
        summary
            .time_to_1m_s
            .map_or("never".to_string(), |t| format!("{t:.1} s")),
        summary.min_separation_m
    );
    text += &monitor_line(&summary);
    for f in ["trace.json", "summary.json"]
        .iter()
        .map(|f| out.join(f))
        .chain(files)
    {
        text += &format!("wrote {}\n", f.display());
    }
    Ok(text)
}

/// What the lead's consistency monitor did, as a line (empty when it stayed
/// quiet).
fn monitor_line(m: &MissionSummary) -> String {
    if m.widenings == 0 && m.stuck_vehicles.is_empty() && m.suspect_vehicles.is_empty() {
        return String::new();
    }
    format!(
        "monitor: widened {} times, inconsistent {} steps, stuck vehicles {:?}, suspect vehicles {:?}\n",
        m.widenings, m.inconsistent_steps, m.stuck_vehicles, m.suspect_vehicles
    )
}

/// `cosearch team`: the mission as a team of processes, `run`'s outputs and
/// team.json.
fn team_mission(
    s: &Scenario,
    seed: Option<u64>,
    options: &team::TeamOptions,
    out: &Path,
) -> Result<String, InputError> {
    let seed = seed.unwrap_or(s.seed);
    let flown =
        team::fly(s, seed, s.target.position, options, &out.join("team")).map_err(InputError)?;
    let summary = MissionSummary::of(&flown.trace, &s.localization, s.dt);
    write_json(&out.join("trace.json"), &flown.trace)?;
    write_json(&out.join("summary.json"), &summary)?;
    write_json(&out.join("team.json"), &flown.team)?;
    let files = figures::write_all(
        &flown.trace,
        [s.field.lo, s.field.hi],
        s.localization.d_side,
        out,
    )
    .map_err(|e| InputError(format!("figures: {e}")))?;
    let mut text =
        format!(
        "{} as {} processes ({:.1} s): final error {:.2} m, P(D) {:.3}, min separation {:.2} m \
         ({:.2} m with dead vehicles), {} restarts\n",
        s.name,
        s.team.starts.len(),
        flown.team.wall_s,
        summary.final_error_m,
        summary.p_in_d.last().copied().unwrap_or(0.0),
        summary.min_separation_m,
        flown.team.min_separation_all_m,
        flown.team.vehicles.iter().map(|v| v.processes - 1).sum::<u32>(),
    );
    text += &monitor_line(&summary);
    for f in ["trace.json", "summary.json", "team.json"]
        .iter()
        .map(|f| out.join(f))
        .chain(files)
    {
        text += &format!("wrote {}\n", f.display());
    }
    Ok(text)
}

/// `cosearch faults`: one batch per fault level and the preset's own faults.
fn faults(levels: &[f32], series: &Series) -> Result<String, InputError> {
    batch::check_runs(series.runs)?;
    let mut scenarios = levels
        .iter()
        .map(|&l| Scenario::at_fault_level(l).map(|s| (Some(l), s)))
        .collect::<Result<Vec<_>, _>>()?;
    scenarios.push((None, Scenario::preset(scenario::FAULTS_PRESET)?));
    let mut rows = Vec::new();
    for (level, s) in &scenarios {
        rows.push(batch::FaultRow {
            level: *level,
            radio_loss: s.radio.loss,
            faults: s.sensor_faults.clone(),
            summary: series.summary(s, &s.name)?,
        });
    }
    let table = batch::faults_markdown(&rows);
    let table = series.write("faults", table, &rows, |dir| {
        figures::write_faults(&rows, dir)
    })?;
    let mut monitor = Vec::new();
    for (fault, s) in Scenario::monitor_cases()? {
        for on in [false, true] {
            let mut s = s.clone();
            s.filter.monitor = on;
            monitor.push(batch::MonitorRow {
                fault: fault.clone(),
                monitor: on,
                summary: series.summary(&s, &s.name)?,
            });
        }
    }
    let monitor_table = batch::monitor_markdown(&monitor);
    let monitor_table = series.write("monitor", monitor_table, &monitor, |_| Ok(Vec::new()))?;
    Ok(format!("{table}\n{monitor_table}"))
}

/// `cosearch compare`: one batch per preset, on the same seeds and targets.
fn compare(presets: &[String], series: &Series) -> Result<String, InputError> {
    batch::check_runs(series.runs)?;
    let mut rows = Vec::new();
    for name in presets {
        let s = Scenario::preset(name)?;
        rows.push(CompareRow {
            preset: name.clone(),
            summary: series.summary(&s, name)?,
        });
    }
    let table = batch::compare_markdown(&rows);
    series.write("compare", table, &rows, |dir| {
        figures::write_compare(&rows, dir)
    })
}

/// Where `cosearch bench` writes its report besides stdout.
struct BenchOutputs<'a> {
    /// JSON on stdout instead of the text table.
    json: bool,
    /// The BENCHMARKS.md page.
    markdown: Option<&'a Path>,
    /// The commit the page names.
    commit: &'a str,
    /// The directory of the sweep's figure.
    plot: Option<&'a Path>,
}

/// `cosearch bench`: the workloads' report, its page and its figure.
fn bench(
    options: &cosearch_bench::report::Options,
    budget_ms: u64,
    out: &BenchOutputs<'_>,
) -> Result<String, InputError> {
    use cosearch_bench::report;
    if out.plot.is_some() && !options.sweep {
        return Err(InputError("--plot draws the sweep: add --sweep".into()));
    }
    let r = report::run(options).map_err(|e| InputError(format!("bench: {e}")))?;
    let mut plotted = None;
    if let Some(dir) = out.plot {
        std::fs::create_dir_all(dir).map_err(io_error(dir))?;
        let files = figures::write_bench(&r, dir, "bench-cost")
            .map_err(|e| InputError(format!("plot: {e}")))?;
        plotted = files.first().cloned();
    }
    if let Some(path) = out.markdown {
        let base = path.parent().unwrap_or(Path::new("."));
        let rel = plotted
            .as_ref()
            .map(|p| p.strip_prefix(base).unwrap_or(p).display().to_string());
        let command = format!(
            "cosearch bench{}{} --budget-ms {budget_ms}",
            if options.sweep { " --sweep" } else { "" },
            if out.json { " --json" } else { "" }
        );
        let text = cosearch_bench::markdown::markdown(&r, &command, out.commit, rel.as_deref());
        std::fs::write(path, text).map_err(io_error(path))?;
    }
    if out.json {
        serde_json::to_string_pretty(&r)
            .map(|s| s + "\n")
            .map_err(|e| InputError(format!("json: {e}")))
    } else {
        Ok(r.to_string())
    }
}

fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Command::Vehicle { config } = &cli.command {
        let code = match process::run(config, &mut std::io::stdout().lock()) {
            Ok(()) => 0,
            Err(e) => {
                eprintln!("cosearch vehicle: {e}");
                e.exit_code()
            }
        };
        return ExitCode::from(u8::try_from(code).unwrap_or(1));
    }
    match run(cli) {
        Ok(text) => {
            print!("{text}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("cosearch: {e}");
            ExitCode::from(2)
        }
    }
}
