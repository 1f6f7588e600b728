//! `cosearch team`: a mission flown by one vehicle process per vehicle on
//! loopback, around the world server ([`crate::server`]) running in this
//! process, in real time divided by a time scale; its outputs are `run`'s
//! (`trace.json`, `summary.json`, the figures) built from the vehicles' report
//! lines, plus `team.json` (processes, restarts, the relay's counts, the
//! closest pass of any two plants, dead ones included).
//!
//! Faults with real processes: `--kill V@K` sends SIGKILL to vehicle V's
//! process once it reported step K; `--restart V@K` starts it again (same
//! configuration file; it reads its plant's state from the world and rejoins
//! its team's step) once a teammate reported step K.
//!
//! Bit for bit: on a perfect radio the vehicles fuse the same measurements and
//! agree the same plans as `cosearch run`, so the estimates are the same bits,
//! as long as no runtime deadline fires (a late bearing reply, a
//! collection or a plan that times out flies another step). The deadlines are
//! generous ([`crate::server`]'s team timing); the trace records each
//! vehicle's plan timeouts, and `team.json` counts them.
//!
//! Invariants: a step's record holds the vehicles that reported it (alive);
//! the lead is the lowest alive id; separation is read from the world's
//! plants after the same step; every child process is waited for or killed
//! before returning.

use crate::scenario::Scenario;
use crate::server::{TeamTiming, WorldReport, WorldSetup};
use crate::world::{MeasurementRecord, Snapshot, StepRecord, Trace};
use cosearch_core::AnySensor;
use cosearch_firmware::process::report::{Report, StepLine};
use nalgebra::Vector2;
use serde::Serialize;
use std::collections::BTreeMap;
use std::ffi::OsString;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// A vehicle and a step: `V@K`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct At {
    /// The vehicle.
    pub vehicle: usize,
    /// The step (from 1).
    pub step: u32,
}

impl At {
    /// Parses `V@K`.
    pub fn parse(s: &str) -> Result<Self, String> {
        let (v, k) = s
            .split_once('@')
            .ok_or_else(|| format!("{s:?}: want VEHICLE@STEP"))?;
        Ok(Self {
            vehicle: v
                .trim()
                .parse()
                .map_err(|_| format!("{s:?}: bad vehicle"))?,
            step: k.trim().parse().map_err(|_| format!("{s:?}: bad step"))?,
        })
    }
}

/// How a team is flown.
#[derive(Debug, Clone)]
pub struct TeamOptions {
    /// The step period is `dt / time_scale`.
    pub time_scale: f32,
    /// Processes killed (SIGKILL) once they reported the step.
    pub kills: Vec<At>,
    /// Processes started again once a teammate reported the step.
    pub restarts: Vec<At>,
    /// The vehicle program and its leading arguments (the configuration file
    /// is appended).
    pub vehicle: Vec<OsString>,
}

/// One vehicle's processes.
#[derive(Debug, Clone, Default, Serialize)]
pub struct VehicleRecord {
    /// The vehicle.
    pub id: usize,
    /// Processes started.
    pub processes: u32,
    /// Each process's exit status (`null`: killed by a signal).
    pub exit_codes: Vec<Option<i32>>,
    /// Steps reported.
    pub steps_reported: u32,
    /// Rejoins: (from, to) steps, from 0.
    pub rejoins: Vec<(u32, u32)>,
    /// Steps it refused to fly for a configuration mismatch.
    pub not_flying: u32,
    /// Steps flown without an agreed plan (its last process's count).
    pub plan_timeouts: u32,
    /// Failsafes: (step, reason).
    pub failsafes: Vec<(u32, String)>,
    /// Teammates it heard leave the mission: (teammate, the step it left).
    pub teammates_out: Vec<(usize, u32)>,
}

/// `team.json`.
#[derive(Debug, Clone, Serialize)]
pub struct TeamFile {
    /// Scenario.
    pub scenario: String,
    /// Seed.
    pub seed: u64,
    /// Time scale.
    pub time_scale: f32,
    /// Step period, ms of wall time.
    pub step_ms: u64,
    /// Wall time of the mission, seconds.
    pub wall_s: f64,
    /// Kills asked for.
    pub kills: Vec<String>,
    /// Restarts asked for.
    pub restarts: Vec<String>,
    /// Per vehicle.
    pub vehicles: Vec<VehicleRecord>,
    /// The closest pass of any two plants after a step, metres, those of dead
    /// processes included (braking through the steps they missed); the
    /// trace's is among live vehicles.
    pub min_separation_all_m: f32,
    /// The closest pass of any two plants at any instant, metres. A perfect
    /// autopilot's plant jumps to each setpoint, and teammates' setpoints are
    /// not sent at the same instants, so this reads pairs of positions no
    /// plan put side by side; it is the physical figure with a tracking
    /// autopilot.
    pub closest_pass_m: f32,
    /// What the world saw.
    pub world: WorldReport,
}

/// A team mission's outputs.
pub struct TeamRun {
    /// The trace, as `run` writes it.
    pub trace: Trace,
    /// `team.json`.
    pub team: TeamFile,
}

/// A vehicle's running process and what it printed.
struct Running {
    child: Child,
    reader: std::thread::JoinHandle<()>,
}

/// Everything the vehicles printed, by vehicle, in order.
type Lines = Arc<Mutex<Vec<Vec<Report>>>>;

fn spawn(
    program: &[OsString],
    file: &Path,
    log: &Path,
    id: usize,
    lines: &Lines,
    latest: &Arc<Vec<AtomicU32>>,
) -> Result<Running, String> {
    let (exe, args) = program.split_first().ok_or("no vehicle program given")?;
    let log_file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(log)
        .map_err(|e| format!("{}: {e}", log.display()))?;
    let mut child = Command::new(exe)
        .args(args)
        .arg(file)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(log_file)
        .spawn()
        .map_err(|e| format!("{}: {e}", exe.to_string_lossy()))?;
    let stdout = child.stdout.take().ok_or("no stdout")?;
    let (lines, latest) = (lines.clone(), latest.clone());
    let reader = std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            let Some(r) = Report::parse(&line) else {
                continue;
            };
            if let Report::Step(s) = &r {
                latest[id].fetch_max(s.step, Ordering::Relaxed);
            }
            if let Ok(mut all) = lines.lock() {
                all[id].push(r);
            }
        }
    });
    Ok(Running { child, reader })
}

/// Flies scenario `s` from seed `seed` with the target at `target` as a team of
/// processes; their configurations, key and logs go to `dir`.
pub fn fly(
    s: &Scenario,
    seed: u64,
    target: [f32; 2],
    options: &TeamOptions,
    dir: &Path,
) -> Result<TeamRun, String> {
    let n = s.team.starts.len();
    // The vehicle processes fly bearings: a range model is refused here, before
    // anything is written or started.
    let sensor = AnySensor::from(s.params().sensor().map_err(|e| e.to_string())?);
    for a in options.kills.iter().chain(&options.restarts) {
        if a.vehicle >= n {
            return Err(format!("vehicle {} is not on the team", a.vehicle));
        }
    }
    let timing = TeamTiming {
        time_scale: options.time_scale,
    };
    let setup = WorldSetup::new(s, seed, timing)?;
    let step_ms = setup.step_ms;
    let files = setup.write(dir)?;
    let logs: Vec<PathBuf> = (0..n)
        .map(|i| dir.join(format!("vehicle-{i}.log")))
        .collect();
    for l in &logs {
        let _ = std::fs::remove_file(l);
    }
    let stop = Arc::new(AtomicBool::new(false));
    let lines: Lines = Arc::new(Mutex::new(vec![Vec::new(); n]));
    let latest: Arc<Vec<AtomicU32>> = Arc::new((0..n).map(|_| AtomicU32::new(0)).collect());
    let started = Instant::now();
    let mut records: Vec<VehicleRecord> = (0..n)
        .map(|id| VehicleRecord {
            id,
            ..Default::default()
        })
        .collect();
    let world = std::thread::scope(|scope| -> Result<WorldReport, String> {
        let world_stop = stop.clone();
        let world = scope.spawn(move || setup.serve(s, seed, target, world_stop, false));
        let outcome = supervise(
            options,
            &files,
            &logs,
            &lines,
            &latest,
            &mut records,
            s.steps,
            step_ms,
        );
        stop.store(true, Ordering::Relaxed);
        let report = world
            .join()
            .map_err(|_| "the world server panicked".to_string())??;
        outcome.map(|()| report)
    })?;
    let wall_s = started.elapsed().as_secs_f64();
    let lines = std::mem::take(&mut *lines.lock().map_err(|_| "lines lock")?);
    for (r, ls) in records.iter_mut().zip(&lines) {
        for l in ls {
            match l {
                Report::Step(st) => {
                    r.steps_reported += 1;
                    r.plan_timeouts = st.plan_timeouts;
                }
                Report::Rejoined { from, to, .. } => r.rejoins.push((*from, *to)),
                Report::NotFlying { .. } => r.not_flying += 1,
                Report::Failsafe { step, reason, .. } => r.failsafes.push((*step, reason.clone())),
                Report::TeammateOut { teammate, step, .. } => {
                    r.teammates_out.push((*teammate, *step))
                }
            }
        }
    }
    let trace = build_trace(s, &sensor, seed, target, &lines);
    let team = TeamFile {
        scenario: s.name.clone(),
        seed,
        time_scale: options.time_scale,
        step_ms,
        wall_s,
        kills: options
            .kills
            .iter()
            .map(|a| format!("{}@{}", a.vehicle, a.step))
            .collect(),
        restarts: options
            .restarts
            .iter()
            .map(|a| format!("{}@{}", a.vehicle, a.step))
            .collect(),
        vehicles: records,
        min_separation_all_m: closest_after_steps(&lines, &world, s),
        closest_pass_m: closest_pass(&world),
        world,
    };
    Ok(TeamRun { trace, team })
}

/// Starts the processes, applies the kills and restarts, and waits for every
/// process to end (or kills them all after a deadline).
#[allow(clippy::too_many_arguments)]
fn supervise(
    options: &TeamOptions,
    files: &[PathBuf],
    logs: &[PathBuf],
    lines: &Lines,
    latest: &Arc<Vec<AtomicU32>>,
    records: &mut [VehicleRecord],
    steps: u32,
    step_ms: u64,
) -> Result<(), String> {
    let n = files.len();
    let mut running: Vec<Option<Running>> = Vec::new();
    for i in 0..n {
        running.push(Some(spawn(
            &options.vehicle,
            &files[i],
            &logs[i],
            i,
            lines,
            latest,
        )?));
        records[i].processes += 1;
    }
    let mut killed = vec![false; options.kills.len()];
    let mut restarted = vec![false; options.restarts.len()];
    // Generous: every step may wait out a collection, and the processes start.
    let deadline =
        Instant::now() + Duration::from_millis(u64::from(steps + 10) * (step_ms + 3_000) + 30_000);
    let finish = |r: &mut Option<Running>, rec: &mut VehicleRecord, kill: bool| {
        if let Some(mut p) = r.take() {
            if kill {
                let _ = p.child.kill();
            }
            let status = p.child.wait().ok();
            let _ = p.reader.join();
            rec.exit_codes.push(status.and_then(|s| s.code()));
        }
    };
    loop {
        let step_of = |i: usize| latest[i].load(Ordering::Relaxed);
        for (k, a) in options.kills.iter().enumerate() {
            if !killed[k] && step_of(a.vehicle) >= a.step && running[a.vehicle].is_some() {
                killed[k] = true;
                finish(&mut running[a.vehicle], &mut records[a.vehicle], true);
            }
        }
        for (k, a) in options.restarts.iter().enumerate() {
            let team_at = (0..n)
                .filter(|&i| i != a.vehicle)
                .map(step_of)
                .max()
                .unwrap_or(0);
            if !restarted[k] && running[a.vehicle].is_none() && team_at >= a.step {
                restarted[k] = true;
                let v = a.vehicle;
                running[v] = Some(spawn(
                    &options.vehicle,
                    &files[v],
                    &logs[v],
                    v,
                    lines,
                    latest,
                )?);
                records[v].processes += 1;
            }
        }
        for i in 0..n {
            let exited = running[i]
                .as_mut()
                .is_some_and(|p| matches!(p.child.try_wait(), Ok(Some(_))));
            if exited {
                finish(&mut running[i], &mut records[i], false);
            }
        }
        let pending = options
            .restarts
            .iter()
            .zip(&restarted)
            .any(|(a, &done)| !done && running[a.vehicle].is_none());
        if running.iter().all(Option::is_none) && !pending {
            return Ok(());
        }
        if Instant::now() >= deadline {
            for i in 0..n {
                finish(&mut running[i], &mut records[i], true);
            }
            return Err("the team did not finish before its deadline; see the vehicle logs".into());
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn distance(a: [f32; 2], b: [f32; 2]) -> f32 {
    (Vector2::from(a) - Vector2::from(b)).norm()
}

/// Where each plant was after each step (from 1): its vehicle's reports, and
/// the world's braking through the steps its process missed (each gap in a
/// vehicle's reports takes the next time its process was down).
fn after_steps(
    lines: &[Vec<Report>],
    world: &WorldReport,
    steps: u32,
) -> Vec<BTreeMap<u32, [f32; 2]>> {
    lines
        .iter()
        .enumerate()
        .map(|(i, ls)| {
            let mut after = BTreeMap::new();
            for l in ls {
                if let Report::Step(st) = l {
                    after.entry(st.step).or_insert(st.after);
                }
            }
            let mut episodes = world.braked.get(i).into_iter().flatten();
            let mut k = 1;
            while k <= steps {
                if after.contains_key(&k) || k == 1 {
                    k += 1;
                    continue;
                }
                // A gap from step k: the plant braked through it.
                let Some(episode) = episodes.next() else {
                    break;
                };
                for p in episode {
                    if k > steps || after.contains_key(&k) {
                        break;
                    }
                    after.insert(k, *p);
                    k += 1;
                }
                while k <= steps && !after.contains_key(&k) {
                    k += 1;
                }
            }
            after
        })
        .collect()
}

/// The closest pass of any two plants after the same step.
fn closest_after_steps(lines: &[Vec<Report>], world: &WorldReport, s: &Scenario) -> f32 {
    let after = after_steps(lines, world, s.steps);
    let mut min = f32::MAX;
    for k in 1..=s.steps {
        for (i, a) in after.iter().enumerate() {
            for b in after.iter().skip(i + 1) {
                if let (Some(p), Some(q)) = (a.get(&k), b.get(&k)) {
                    min = min.min(distance(*p, *q));
                }
            }
        }
    }
    min
}

/// The closest pass of any two plants at any instant: their positions
/// replayed in time order, every change of one checked against where the
/// others are then.
fn closest_pass(world: &WorldReport) -> f32 {
    let n = world.track.len();
    let mut events: Vec<(u64, usize, [f32; 2])> = world
        .track
        .iter()
        .enumerate()
        .flat_map(|(i, t)| t.iter().map(move |&(at, p)| (at, i, p)))
        .collect();
    events.sort_by_key(|e| e.0);
    let mut now: Vec<Option<[f32; 2]>> = vec![None; n];
    let mut min = f32::MAX;
    for (_, i, p) in events {
        now[i] = Some(p);
        for (j, q) in now.iter().enumerate() {
            if let Some(q) = q.filter(|_| j != i) {
                min = min.min(distance(p, q));
            }
        }
    }
    min
}

/// The trace `run` would write, from the vehicles' step reports.
fn build_trace(
    s: &Scenario,
    sensor: &AnySensor,
    seed: u64,
    target: [f32; 2],
    lines: &[Vec<Report>],
) -> Trace {
    let n = lines.len();
    // Each vehicle's first report of each step, and its cumulative rejections
    // at the step before (restarts count from zero again).
    let mut by_step: Vec<BTreeMap<u32, &StepLine>> = vec![BTreeMap::new(); n];
    let mut rejected_delta: Vec<BTreeMap<u32, BTreeMap<String, u32>>> = vec![BTreeMap::new(); n];
    for (i, ls) in lines.iter().enumerate() {
        let mut before: BTreeMap<String, u32> = BTreeMap::new();
        for l in ls {
            let Report::Step(st) = l else { continue };
            by_step[i].entry(st.step).or_insert(st);
            let restarted = st
                .rejected
                .iter()
                .any(|(why, &c)| c < before.get(why).copied().unwrap_or(0));
            if restarted {
                before.clear();
            }
            let delta: BTreeMap<String, u32> = st
                .rejected
                .iter()
                .map(|(why, &c)| {
                    (
                        why.clone(),
                        c - before.get(why).copied().unwrap_or(0).min(c),
                    )
                })
                .filter(|&(_, d)| d > 0)
                .collect();
            rejected_delta[i].insert(st.step, delta);
            before = st.rejected.clone();
        }
    }
    let mut trace = Trace::empty(s, seed, target);
    for k in 1..=s.steps {
        let here: Vec<Option<&StepLine>> = (0..n).map(|i| by_step[i].get(&k).copied()).collect();
        let alive: Vec<bool> = here.iter().map(Option::is_some).collect();
        let Some(lead) = here.iter().flatten().next() else {
            continue;
        };
        // A vehicle not reporting this step is drawn where it last reported.
        let fallback = |i: usize| {
            by_step[i]
                .range(..k)
                .next_back()
                .map_or(s.team.starts[i], |(_, l)| l.position)
        };
        let positions: Vec<[f32; 2]> = (0..n)
            .map(|i| here[i].map_or_else(|| fallback(i), |l| l.position))
            .collect();
        // Where the live vehicles' steps end, as `run` reads its separation.
        let mut min_sep = f32::INFINITY;
        for (i, a) in here.iter().enumerate() {
            for b in here.iter().skip(i + 1) {
                if let (Some(a), Some(b)) = (a, b) {
                    min_sep = min_sep.min(distance(a.after, b.after));
                }
            }
        }
        let mut rejected_frames: BTreeMap<String, u32> = BTreeMap::new();
        for d in rejected_delta.iter().filter_map(|r| r.get(&k)) {
            for (why, c) in d {
                *rejected_frames.entry(why.clone()).or_default() += c;
            }
        }
        let estimate = lead.estimate_bits.map(f32::from_bits);
        if let (Some(p), Some(w)) = (&lead.particles, &lead.weights) {
            trace.snapshots.push(Snapshot {
                step: k,
                particles: p.clone(),
                weights: w.clone(),
            });
        }
        let measurements: Vec<MeasurementRecord> = here
            .iter()
            .flatten()
            .map(|l| MeasurementRecord {
                vehicle: l.vehicle,
                from: l.position,
                z: l.z,
                fault: None,
            })
            .collect();
        trace.steps.push(StepRecord {
            step: k,
            positions,
            velocities: (0..n)
                .map(|i| here[i].map_or([0.0, 0.0], |l| l.velocity))
                .collect(),
            controls: (0..n)
                .map(|i| here[i].map_or([0.0, 0.0], |l| l.control))
                .collect(),
            alive,
            signal: crate::world::signal_in(&measurements, sensor),
            measurements,
            estimate,
            entropy_nats: lead.entropy_nats,
            error_m: distance(estimate, target),
            p_in_d: lead.p_in_d,
            consistent: lead.consistent,
            stuck: crate::world::ids(lead.stuck),
            suspect: crate::world::ids(lead.suspect),
            widenings: u16::try_from(lead.widenings).unwrap_or(u16::MAX),
            planner_rounds: here.iter().flatten().map(|l| l.rounds).max().unwrap_or(0),
            min_separation_m: if min_sep.is_finite() {
                min_sep
            } else {
                f32::MAX
            },
            rejected_frames,
        });
    }
    trace
}
