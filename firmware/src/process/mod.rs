//! The vehicle as a Linux process (`cosearch-vehicle CONFIG`): one
//! [`Vehicle`] flying a [`FlightAgent`], its radio on UDP, its bearing sensor
//! on a TCP stream speaking the line protocol of [`crate::bearing`], its
//! autopilot on MAVLink 2 over UDP ([`crate::autopilot::mav`]), its clock the
//! monotonic one.
//!
//! The loop polls the vehicle, sleeping a millisecond whenever it waits, and
//! prints a [`Report`] line per step flown ([`report`]); errors and rejected
//! frames go to stderr as the vehicle's log. It ends after the mission's last
//! step and a linger (so teammates still hear its answers), or when the world
//! closes its device stream.
//!
//! Exit status: 0 when every step was flown, 1 when the world or a device went
//! away first, 2 when the configuration or the key was refused (nothing flown).
//!
//! Invariants: the agent is configured from the file alone, and flies from
//! its autopilot's navigation solution; every frame it
//! sends is sealed with the team key and the digest of its parameters, team,
//! strategy and mission, counters from the wall clock (10 us units), so a
//! restarted process resumes above what it sent before.

pub mod config;
pub mod net;
pub mod report;

use crate::autopilot::MavAutopilot;
use crate::bearing::SerialBearing;
use crate::runtime::{Event, SealConfig, Vehicle, VehicleError};
use config::{ConfigError, VehicleConfig};
use cosearch_core::agent::FuseReport;
use cosearch_core::capacity::flight;
use cosearch_core::monitor::Health;
use cosearch_core::seal::Rejections;
use cosearch_core::vehicle::Kinematics;
use cosearch_core::{FilterScratch, FlightAgent};
use embedded_io::ReadReady;
use net::{TcpPort, UdpLink, UdpPort, WallClock};
use report::{Report, StepLine};
use std::io;
use std::net::{SocketAddr, TcpStream};
use std::path::Path;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// How long the devices are waited for at start.
const CONNECT_WAIT: Duration = Duration::from_secs(10);

/// Why a vehicle process stopped early.
#[derive(Debug)]
pub enum ProcessError {
    /// The configuration or the key was refused.
    Config(ConfigError),
    /// A device, the radio or the world failed.
    Io(String),
}

impl std::fmt::Display for ProcessError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Config(e) => write!(f, "{e}"),
            Self::Io(e) => f.write_str(e),
        }
    }
}

impl std::error::Error for ProcessError {}

impl ProcessError {
    /// The process's exit status for this error.
    pub fn exit_code(&self) -> i32 {
        match self {
            Self::Config(_) => 2,
            Self::Io(_) => 1,
        }
    }
}

fn config_error(e: impl std::fmt::Display) -> ProcessError {
    ProcessError::Config(ConfigError(e.to_string()))
}

fn io_error(what: &str) -> impl Fn(io::Error) -> ProcessError + '_ {
    move |e| ProcessError::Io(format!("{what}: {e}"))
}

/// Connects to `addr`, retrying while the world starts.
fn connect(addr: SocketAddr) -> Result<TcpStream, ProcessError> {
    let start = Instant::now();
    loop {
        match TcpStream::connect(addr) {
            Ok(s) => return Ok(s),
            Err(e) if start.elapsed() >= CONNECT_WAIT => {
                return Err(ProcessError::Io(format!("device {addr}: {e}")))
            }
            Err(_) => std::thread::sleep(Duration::from_millis(20)),
        }
    }
}

/// The frame counter's floor: wall time in 10 us units.
fn wall_epoch() -> u64 {
    let since = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap_or_default();
    u64::try_from(since.as_micros() / 10).unwrap_or(u64::MAX)
}

/// The agent of `c`, configured, knowing where its teammates start.
fn build_agent(c: &VehicleConfig) -> Result<Box<FlightAgent>, ProcessError> {
    let sensor = c
        .params
        .sensor()
        .map_err(|e| config_error(format!("params.{e}")))?;
    let mut agent = Box::new(FlightAgent::empty(sensor));
    let m = &c.mission;
    let config = c
        .params
        .agent_config(c.id, m.team, c.strategy(), m.seed, m.starts[c.id])
        .map_err(|e| config_error(format!("params.{e}")))?;
    agent
        .init(&config)
        .map_err(|e| config_error(format!("agent: {e}")))?;
    for (j, s) in m.starts.iter().enumerate().filter(|&(j, _)| j != c.id) {
        let k = Kinematics {
            position: (*s).into(),
            velocity: [0.0, 0.0].into(),
        };
        agent
            .set_peer(j, k)
            .map_err(|e| config_error(format!("mission.starts: {e}")))?;
    }
    Ok(agent)
}

/// What the vehicle saw of the step under way.
#[derive(Default)]
struct StepSoFar {
    start: Option<Kinematics>,
    z: Option<f32>,
    seen: Option<Seen>,
    heard: u8,
}

/// The filter's summary after a step's fusion.
struct Seen {
    estimate: [f32; 2],
    entropy_nats: f32,
    p_in_d: f32,
    health: Health,
    particles: Option<(Vec<[f32; 2]>, Vec<f32>)>,
}

/// The filter's summary, its particles too when `snapshot`.
fn observe(
    agent: &FlightAgent,
    c: &VehicleConfig,
    snapshot: bool,
    scratch: &mut FilterScratch<{ flight::PARTICLES }>,
) -> Seen {
    let f = agent.filter();
    let est = f.position_estimate();
    let r = &c.report;
    let particles = snapshot.then(|| {
        (
            f.states().iter().map(|p| [p[0], p[1]]).collect(),
            f.weights().to_vec(),
        )
    });
    Seen {
        estimate: [est[0], est[1]],
        // Checked positive by the configuration: these cannot fail.
        entropy_nats: f.entropy(r.entropy_cell, scratch).unwrap_or(f32::NAN),
        p_in_d: agent.p_in_d(r.d_side),
        health: agent.health(),
        particles,
    }
}

fn print(out: &mut impl io::Write, r: &Report) -> Result<(), ProcessError> {
    writeln!(out, "{}", r.to_line())
        .and_then(|()| out.flush())
        .map_err(io_error("stdout"))
}

/// Flies the vehicle configured at `path`, printing its reports to `out` and
/// its log to stderr.
pub fn run(path: &Path, out: &mut impl io::Write) -> Result<(), ProcessError> {
    let (c, key) = VehicleConfig::load(path).map_err(ProcessError::Config)?;
    let id = c.id;
    let mut agent = build_agent(&c)?;
    let stream = connect(c.devices.sensor)?;
    let sensor = TcpPort::new(stream).map_err(io_error("sensor stream"))?;
    let autopilot = UdpPort::bind(c.autopilot.bind, c.autopilot.address)
        .map_err(io_error("autopilot socket"))?;
    let mut watch = sensor.handle().map_err(io_error("sensor stream"))?;
    let link = UdpLink::bind(c.radio.bind, c.radio.peers.clone()).map_err(io_error("radio"))?;
    let m = &c.mission;
    let seal = SealConfig {
        key,
        digest: c.params.team_digest(m.team, c.strategy(), m.seed),
        epoch: wall_epoch(),
    };
    let steps = m.steps;
    let mut vehicle: Vehicle<'_, _, _, _, _, _, { flight::TEAM }> = Vehicle::new(
        &mut *agent,
        SerialBearing::new(sensor),
        link,
        MavAutopilot::new(autopilot, c.autopilot.mav()),
        WallClock::start(),
        c.runtime(),
        seal,
    )
    .map_err(|e| config_error(format!("runtime: {e}")))?;
    eprintln!(
        "cosearch-vehicle {id}: team of {}, {} steps, radio {}",
        m.team,
        steps,
        vehicle
            .link_mut()
            .local_addr()
            .map_or("?".into(), |a| a.to_string())
    );
    let mut scratch = Box::new(FilterScratch::<{ flight::PARTICLES }>::new());
    let mut now = StepSoFar::default();
    let mut flown = 0u32;
    let mut done_at: Option<Instant> = None;
    let mut last_watch = Instant::now();
    let linger = Duration::from_millis(c.timing.linger_ms);
    let mut rejected_before = 0u32;
    loop {
        if done_at.is_some_and(|t| t.elapsed() >= linger) {
            return Ok(());
        }
        if last_watch.elapsed() >= Duration::from_millis(20) {
            last_watch = Instant::now();
            if watch.read_ready().is_err() || watch.closed() {
                return if flown >= steps {
                    Ok(())
                } else {
                    Err(ProcessError::Io(format!(
                        "the world closed the device stream after {flown} of {steps} steps"
                    )))
                };
            }
        }
        let step = vehicle.step();
        if now.start.is_none() {
            now.start = Some(vehicle.agent().kinematics());
        }
        match vehicle.poll() {
            Ok(Event::Waiting) => std::thread::sleep(Duration::from_millis(1)),
            Ok(Event::Sensed { z, .. }) => now.z = Some(z),
            Ok(Event::NoMeasurement { .. }) => now.z = None,
            Ok(Event::Fused {
                step,
                heard,
                report: fused,
                ..
            }) => {
                now.heard = heard;
                log_monitor(id, step, &fused, &vehicle.agent().health());
                let snapshot = c.report.snapshot_steps.contains(&(step + 1));
                now.seen = Some(observe(vehicle.agent(), &c, snapshot, &mut scratch));
            }
            Ok(Event::Advanced {
                step,
                u,
                agreed,
                written,
                position: after,
            }) => {
                let so_far = std::mem::take(&mut now);
                if step < steps {
                    let start = so_far.start.unwrap_or(vehicle.agent().kinematics());
                    let seen = so_far
                        .seen
                        .unwrap_or_else(|| observe(vehicle.agent(), &c, false, &mut scratch));
                    let (particles, weights) = seen.particles.unzip();
                    let line = StepLine {
                        vehicle: id,
                        step: step + 1,
                        position: [start.position[0], start.position[1]],
                        velocity: [start.velocity[0], start.velocity[1]],
                        after,
                        z: so_far.z,
                        control: u,
                        agreed,
                        written,
                        estimate: seen.estimate,
                        estimate_bits: seen.estimate.map(f32::to_bits),
                        entropy_nats: seen.entropy_nats,
                        p_in_d: seen.p_in_d,
                        consistent: seen.health.consistent,
                        stuck: seen.health.stuck,
                        suspect: seen.health.suspect,
                        widenings: u32::from(seen.health.widenings),
                        heard: so_far.heard,
                        rounds: vehicle.agent().planner().rounds(),
                        rejected: report::rejections_by_name(vehicle.rejected()),
                        plan_timeouts: vehicle.stats().plan_timeouts,
                        particles,
                        weights,
                    };
                    print(out, &Report::Step(line))?;
                    log_rejections(id, step, vehicle.rejected(), &mut rejected_before);
                    flown = flown.max(step + 1);
                    if flown >= steps && done_at.is_none() {
                        done_at = Some(Instant::now());
                    }
                }
            }
            Ok(Event::Rejoined { from, to }) => {
                now = StepSoFar::default();
                eprintln!("cosearch-vehicle {id}: rejoined the team at step {to} (was {from})");
                print(
                    out,
                    &Report::Rejoined {
                        vehicle: id,
                        from,
                        to,
                    },
                )?;
                if to >= steps && done_at.is_none() {
                    done_at = Some(Instant::now());
                }
            }
            Ok(Event::Failsafe { step, reason }) => {
                eprintln!("cosearch-vehicle {id}: step {step}: failsafe: {reason}");
                print(
                    out,
                    &Report::Failsafe {
                        vehicle: id,
                        step,
                        reason: reason.to_string(),
                    },
                )?;
            }
            Ok(Event::TeammateOut {
                id: teammate,
                step: left,
                position,
                landing,
                ..
            }) => {
                eprintln!(
                    "cosearch-vehicle {id}: step {step}: teammate {teammate} left in step {left}, \
                     {} from ({}, {})",
                    if landing { "landing" } else { "holding" },
                    position[0],
                    position[1]
                );
                print(
                    out,
                    &Report::TeammateOut {
                        vehicle: id,
                        teammate: usize::from(teammate),
                        step: left,
                        position,
                        landing,
                    },
                )?;
            }
            Ok(Event::Navigated {
                step,
                fresh,
                offset_m,
            }) => {
                if !fresh || offset_m != 0.0 {
                    eprintln!(
                        "cosearch-vehicle {id}: step {step}: navigation {} m from the model{}",
                        offset_m,
                        if fresh {
                            ""
                        } else {
                            " (no fix: flying the model)"
                        }
                    );
                }
            }
            Ok(Event::Requested { .. } | Event::Planning { .. }) => {}
            Err(VehicleError::Rejected(_)) => {}
            Err(VehicleError::ConfigMismatch(mismatched)) => {
                eprintln!(
                    "cosearch-vehicle {id}: step {step}: teammates {mismatched:#b} fly another \
                     configuration or mission; not flying"
                );
                print(
                    out,
                    &Report::NotFlying {
                        vehicle: id,
                        step,
                        mismatched,
                    },
                )?;
            }
            Err(e) => eprintln!("cosearch-vehicle {id}: step {step}: {e}"),
        }
    }
}

/// Logs what the consistency monitor did in `step`'s fusion, if anything.
fn log_monitor(id: usize, step: u32, fused: &FuseReport, health: &Health) {
    if fused.widened {
        eprintln!(
            "cosearch-vehicle {id}: step {step}: monitor: readings the filter could not predict; \
             widened it ({} times so far)",
            health.widenings
        );
    }
    if fused.stuck > 0 {
        eprintln!(
            "cosearch-vehicle {id}: step {step}: monitor: {} stuck readings not fused (vehicles {:#b})",
            fused.stuck, health.stuck
        );
    }
    if fused.set_aside > 0 {
        eprintln!(
            "cosearch-vehicle {id}: step {step}: monitor: {} readings of suspect vehicles {:#b} set aside",
            fused.set_aside, health.suspect
        );
    }
}

/// Logs the rejection counts at the end of `step` when they grew since `before`.
fn log_rejections(id: usize, step: u32, r: &Rejections, before: &mut u32) {
    if r.total() == *before {
        return;
    }
    *before = r.total();
    let counts: Vec<String> = r
        .iter()
        .filter(|&(_, n)| n > 0)
        .map(|(why, n)| format!("{} {n}", why.name()))
        .collect();
    eprintln!(
        "cosearch-vehicle {id}: step {step}: frames rejected so far: {}",
        counts.join(", ")
    );
}

/// The `cosearch-vehicle` program: `cosearch-vehicle CONFIG`. Returns the exit
/// status.
pub fn main_with_args(args: impl IntoIterator<Item = std::ffi::OsString>) -> i32 {
    let args: Vec<_> = args.into_iter().skip(1).collect();
    match args.as_slice() {
        [a] if a == "-h" || a == "--help" => {
            println!("usage: cosearch-vehicle CONFIG.toml\n\n{}", USAGE);
            0
        }
        [path] => match run(Path::new(path), &mut io::stdout().lock()) {
            Ok(()) => 0,
            Err(e) => {
                eprintln!("cosearch-vehicle: {e}");
                e.exit_code()
            }
        },
        _ => {
            eprintln!("usage: cosearch-vehicle CONFIG.toml");
            2
        }
    }
}

/// What `--help` says after the usage line.
const USAGE: &str = "Flies one vehicle of a cosearch team: its radio on UDP, its bearing sensor\n\
on a TCP stream, its autopilot on MAVLink 2 over UDP, one JSON report line per step on stdout.\n\
docs/usage.md, \"A team of processes\", describes the configuration file.";
