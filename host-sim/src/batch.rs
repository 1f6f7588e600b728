//! Monte Carlo over seeds: `cosearch batch`, `merge` and `compare`.
//!
//! Run r of a batch with base seed S has world seed `run_seed(S, r)` and a target
//! drawn uniformly in the scenario's `[random_lo, random_hi]` from that seed, so the
//! same (S, r) gives the same mission in any batch, shard or comparison. A shard
//! `I/K` takes the runs with `r mod K = I`; `merge` concatenates shard outputs,
//! orders them by run and computes the same summary an unsharded batch gives.

use crate::input::InputError;
use crate::scenario::Scenario;
use crate::summary::{MeanCi, MissionSummary};
use crate::world;
use cosearch_core::Rng;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Most runs one `batch` or one preset of a `compare` does.
pub const MAX_RUNS: u64 = 1_000_000;

/// `--runs` must be in `1..=MAX_RUNS`.
pub fn check_runs(runs: u64) -> Result<(), InputError> {
    if runs == 0 || runs > MAX_RUNS {
        return Err(InputError(format!(
            "--runs must be in 1..={MAX_RUNS}, got {runs}"
        )));
    }
    Ok(())
}

/// World seed of run `r` of a batch with base seed `base`.
pub fn run_seed(base: u64, r: u64) -> u64 {
    base.wrapping_mul(0x2545_F491_4F6C_DD1D)
        .wrapping_add(r.wrapping_mul(0x9E37_79B9_7F4A_7C15))
        ^ 0xC0FF_EE00
}

/// The target of a run, uniform in the scenario's random box.
pub fn run_target(s: &Scenario, seed: u64) -> [f32; 2] {
    let mut rng = Rng::new(seed ^ 0x7A5C_E7A5_7A5C_E7A5);
    let (lo, hi) = (s.target.random_lo, s.target.random_hi);
    let draw = |rng: &mut Rng, a: usize| {
        if hi[a] > lo[a] {
            rng.uniform_in(lo[a], hi[a])
        } else {
            lo[a]
        }
    };
    let x = draw(&mut rng, 0);
    let y = draw(&mut rng, 1);
    [x, y]
}

/// One run of a batch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// Run index r.
    pub run: u64,
    /// Its summary.
    pub summary: MissionSummary,
}

/// The batch summary (`summary.json` of `cosearch batch` and `merge`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BatchSummary {
    /// Scenario name.
    pub scenario: String,
    /// Base seed.
    pub seed: u64,
    /// Runs summarized.
    pub runs: usize,
    /// Final error, metres.
    pub final_error_m: MeanCi,
    /// Final P(D).
    pub p_in_d_final: MeanCi,
    /// Mean P(D) per step.
    pub p_in_d: Vec<f64>,
    /// Mean error per step, metres.
    pub error_m: Vec<f64>,
    /// Fraction of runs with P(D) >= threshold at some step.
    pub localized_fraction: f64,
    /// Time to localize over the runs that did.
    pub time_to_localize: MeanCi,
    /// Seconds to the first step within 1 m of the target (the runs'
    /// `time_to_1m_s`), over the runs that reach 1 m only.
    #[serde(default)]
    pub time_to_1m_s: MeanCi,
    /// Fraction of all runs that reach 1 m at some step.
    #[serde(default)]
    pub reached_1m_fraction: f64,
    /// Fraction of all runs within 1 m by 60, 120 and 240 s of flight (a
    /// run's `time_to_1m_s` at most that many seconds; a run that never
    /// reaches 1 m counts as not within).
    #[serde(default)]
    pub within_1m_by_s: WithinBy,
    /// Fraction of runs that reported P(D) >= threshold with the target
    /// outside D at some step.
    #[serde(default)]
    pub wrongly_localized_fraction: f64,
    /// Fraction of runs whose last step reported P(D) >= threshold with the
    /// target outside D.
    #[serde(default)]
    pub wrongly_localized_at_end_fraction: f64,
    /// Fraction of runs in which the lead's consistency monitor widened its
    /// filter, set a sender's readings aside or found one stuck.
    #[serde(default)]
    pub monitor_acted_fraction: f64,
    /// Smallest separation over all runs, metres.
    pub min_separation_m: f64,
}

/// Fractions of a batch's runs within 1 m of the target by a time of flight
/// (`within_1m_by_s`), keyed by the seconds in JSON: `{"60": .., "120": .., "240": ..}`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct WithinBy {
    /// By 60 s.
    #[serde(rename = "60")]
    pub s60: f64,
    /// By 120 s.
    #[serde(rename = "120")]
    pub s120: f64,
    /// By 240 s.
    #[serde(rename = "240")]
    pub s240: f64,
}

impl WithinBy {
    /// Of runs whose times to 1 m are `times` (`None`: never), over all of them.
    pub fn of(times: &[Option<f32>]) -> Self {
        let by = |limit: f32| {
            // k * dt rounded in f32 may land a hair past a limit it equals
            // exactly (200 * 0.3 s is 60.000004 s): such a run is on time.
            let within = times
                .iter()
                .filter(|t| t.is_some_and(|t| t <= limit * (1.0 + 1e-6)))
                .count();
            within as f64 / times.len().max(1) as f64
        };
        Self {
            s60: by(60.0),
            s120: by(120.0),
            s240: by(240.0),
        }
    }
}

/// The files a batch directory holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BatchFile {
    /// Scenario (so `merge` can check the shards agree).
    pub scenario: Scenario,
    /// Base seed.
    pub seed: u64,
    /// Every run, by index.
    pub runs: Vec<RunRecord>,
}

impl BatchSummary {
    /// Summarizes runs (in any order; they are sorted by index first).
    pub fn of(name: &str, seed: u64, runs: &[RunRecord]) -> Self {
        let mut runs: Vec<&RunRecord> = runs.iter().collect();
        runs.sort_by_key(|r| r.run);
        let f = |x: f32| f64::from(x);
        let finals: Vec<f64> = runs.iter().map(|r| f(r.summary.final_error_m)).collect();
        let p_final: Vec<f64> = runs
            .iter()
            .map(|r| r.summary.p_in_d.last().map_or(0.0, |&p| f(p)))
            .collect();
        let steps = runs
            .iter()
            .map(|r| r.summary.p_in_d.len())
            .max()
            .unwrap_or(0);
        let mean_at = |k: usize, get: &dyn Fn(&MissionSummary) -> &Vec<f32>| {
            let xs: Vec<f64> = runs
                .iter()
                .filter_map(|r| get(&r.summary).get(k).map(|&v| f(v)))
                .collect();
            xs.iter().sum::<f64>() / xs.len().max(1) as f64
        };
        let localized: Vec<f64> = runs
            .iter()
            .filter_map(|r| r.summary.time_to_localize.map(f64::from))
            .collect();
        let to_1m: Vec<Option<f32>> = runs.iter().map(|r| r.summary.time_to_1m_s).collect();
        let reached_1m: Vec<f64> = to_1m.iter().flatten().map(|&t| f(t)).collect();
        Self {
            scenario: name.to_owned(),
            seed,
            runs: runs.len(),
            final_error_m: MeanCi::of(&finals),
            p_in_d_final: MeanCi::of(&p_final),
            p_in_d: (0..steps).map(|k| mean_at(k, &|s| &s.p_in_d)).collect(),
            error_m: (0..steps).map(|k| mean_at(k, &|s| &s.error_m)).collect(),
            localized_fraction: localized.len() as f64 / runs.len().max(1) as f64,
            time_to_localize: MeanCi::of(&localized),
            time_to_1m_s: MeanCi::of(&reached_1m),
            reached_1m_fraction: reached_1m.len() as f64 / runs.len().max(1) as f64,
            within_1m_by_s: WithinBy::of(&to_1m),
            wrongly_localized_fraction: share(&runs, |s| s.wrongly_localized),
            wrongly_localized_at_end_fraction: share(&runs, |s| s.wrongly_localized_at_end),
            monitor_acted_fraction: share(&runs, |s| {
                s.widenings > 0 || !s.suspect_vehicles.is_empty() || !s.stuck_vehicles.is_empty()
            }),
            min_separation_m: runs
                .iter()
                .map(|r| f(r.summary.min_separation_m))
                .fold(f64::INFINITY, f64::min),
        }
    }
}

/// Which runs to do: all of `0..runs`, or shard `index` of `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// This shard, in `0..count`.
    pub index: u64,
    /// Number of shards.
    pub count: u64,
}

impl Shard {
    /// Parses `I/K` with `I < K`.
    pub fn parse(s: &str) -> Result<Self, String> {
        let (i, k) = s
            .split_once('/')
            .ok_or_else(|| format!("expected I/K, got {s:?}"))?;
        let index: u64 = i
            .trim()
            .parse()
            .map_err(|_| format!("{i:?} is not a shard index"))?;
        let count: u64 = k
            .trim()
            .parse()
            .map_err(|_| format!("{k:?} is not a shard count"))?;
        if count == 0 || index >= count {
            return Err(format!("shard {index}/{count}: need 0 <= I < K"));
        }
        Ok(Self { index, count })
    }
}

/// Runs the batch (in parallel over `jobs` threads, with a progress bar on a
/// terminal). Results are ordered by run index whatever the thread timing.
pub fn run_batch(
    s: &Scenario,
    seed: u64,
    runs: u64,
    shard: Option<Shard>,
    jobs: usize,
) -> Result<BatchFile, InputError> {
    use rayon::prelude::*;
    let shard = shard.unwrap_or(Shard { index: 0, count: 1 });
    let todo: Vec<u64> = (0..runs)
        .filter(|r| r % shard.count == shard.index)
        .collect();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.max(1))
        // Agents are large; give workers room beyond the 2 MiB default.
        .stack_size(64 << 20)
        .build()
        .map_err(|e| InputError(format!("--jobs: {e}")))?;
    let bar = indicatif::ProgressBar::new(todo.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} runs, {elapsed} elapsed, eta {eta}",
        )
        .expect("static template"),
    );
    let results: Vec<Result<RunRecord, InputError>> = pool.install(|| {
        todo.par_iter()
            .map(|&r| {
                let sr = run_seed(seed, r);
                let trace = world::run_mission(s, sr, run_target(s, sr))
                    .map_err(|e| InputError(format!("run {r}: {e}")))?;
                bar.inc(1);
                Ok(RunRecord {
                    run: r,
                    summary: MissionSummary::of(&trace, &s.localization, s.dt),
                })
            })
            .collect()
    });
    bar.finish_and_clear();
    let mut runs = results.into_iter().collect::<Result<Vec<_>, _>>()?;
    runs.sort_by_key(|r| r.run);
    Ok(BatchFile {
        scenario: s.clone(),
        seed,
        runs,
    })
}

/// Writes `runs.json` and `summary.json` into `dir`.
pub fn write_batch(file: &BatchFile, dir: &Path) -> Result<BatchSummary, InputError> {
    let io = |e: std::io::Error| InputError(format!("{}: {e}", dir.display()));
    std::fs::create_dir_all(dir).map_err(io)?;
    let summary = BatchSummary::of(&file.scenario.name, file.seed, &file.runs);
    std::fs::write(
        dir.join("runs.json"),
        serde_json::to_string(file).expect("serializes"),
    )
    .map_err(io)?;
    std::fs::write(
        dir.join("summary.json"),
        serde_json::to_string_pretty(&summary).expect("serializes") + "\n",
    )
    .map_err(io)?;
    Ok(summary)
}

/// Reads shard directories and combines them; they must share scenario and seed
/// and hold disjoint runs.
pub fn merge(dirs: &[&Path]) -> Result<BatchFile, InputError> {
    let mut merged: Option<BatchFile> = None;
    for dir in dirs {
        let path = dir.join("runs.json");
        let text = std::fs::read_to_string(&path)
            .map_err(|e| InputError(format!("{}: {e}", path.display())))?;
        let file: BatchFile = serde_json::from_str(&text)
            .map_err(|e| InputError(format!("{}: {e}", path.display())))?;
        match &mut merged {
            None => merged = Some(file),
            Some(m) => {
                if m.scenario != file.scenario || m.seed != file.seed {
                    return Err(InputError(format!(
                        "{}: another scenario or seed than the first shard",
                        dir.display()
                    )));
                }
                m.runs.extend(file.runs);
            }
        }
    }
    let mut m = merged.ok_or_else(|| InputError("merge: give at least one directory".into()))?;
    m.runs.sort_by_key(|r| r.run);
    if let Some(w) = m.runs.windows(2).find(|w| w[0].run == w[1].run) {
        return Err(InputError(format!(
            "merge: run {} appears in two shards",
            w[0].run
        )));
    }
    Ok(m)
}

/// One row of a comparison.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CompareRow {
    /// Preset.
    pub preset: String,
    /// Its batch summary.
    pub summary: BatchSummary,
}

/// The comparison as a Markdown table.
pub fn compare_markdown(rows: &[CompareRow]) -> String {
    let mut s = String::from(
        "| strategy | runs | final error [m] | final P(D) | localized | time to localize | time to 1 m [s] | within 1 m by 60 s | min separation [m] |\n\
         | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n",
    );
    for r in rows {
        let b = &r.summary;
        s += &format!(
            "| {} | {} | {} | {} | {:.0}% | {} | {} | {:.0}% | {:.2} |\n",
            r.preset,
            b.runs,
            ci(&b.final_error_m, 2),
            ci(&b.p_in_d_final, 3),
            100.0 * b.localized_fraction,
            ci(&b.time_to_localize, 1),
            ci(&b.time_to_1m_s, 1),
            100.0 * b.within_1m_by_s.s60,
            b.min_separation_m
        );
    }
    s
}

/// `mean ± ci95` to `digits` decimals, the mean alone, or "-".
fn ci(m: &MeanCi, digits: usize) -> String {
    match (m.mean, m.ci95) {
        (Some(a), Some(b)) => format!("{a:.digits$} ± {b:.digits$}"),
        (Some(a), None) => format!("{a:.digits$}"),
        _ => "-".into(),
    }
}

/// The fraction of `runs` whose summary has `it`.
fn share(runs: &[&RunRecord], it: impl Fn(&MissionSummary) -> bool) -> f64 {
    runs.iter().filter(|r| it(&r.summary)).count() as f64 / runs.len().max(1) as f64
}

/// One row of the consistency monitor's table in `cosearch faults`: a fault
/// the monitor is for, flown with the monitor off or on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MonitorRow {
    /// The fault, in words.
    pub fault: String,
    /// Whether the monitor was on.
    pub monitor: bool,
    /// The batch summary.
    pub summary: BatchSummary,
}

/// The monitor's table as Markdown: each fault before (monitor off) and
/// after (on).
pub fn monitor_markdown(rows: &[MonitorRow]) -> String {
    let mut s = String::from(
        "| fault | monitor | runs | localized | P(D) >= 0.9 with the target outside D: at some step | at the end | final error [m] | monitor acted |\n\
         | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |\n",
    );
    for r in rows {
        let b = &r.summary;
        s += &format!(
            "| {} | {} | {} | {:.0}% | {:.0}% | {:.0}% | {} | {:.0}% |\n",
            r.fault,
            if r.monitor { "on" } else { "off" },
            b.runs,
            100.0 * b.localized_fraction,
            100.0 * b.wrongly_localized_fraction,
            100.0 * b.wrongly_localized_at_end_fraction,
            ci(&b.final_error_m, 2),
            100.0 * b.monitor_acted_fraction,
        );
    }
    s
}

/// One fault level of `cosearch faults`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FaultRow {
    /// The level ([`Scenario::at_fault_level`]); `None` for the faults preset.
    pub level: Option<f32>,
    /// Radio loss probability.
    pub radio_loss: f32,
    /// Sensor faults.
    pub faults: crate::scenario::SensorFaults,
    /// The batch summary.
    pub summary: BatchSummary,
}

/// The fault sweep as a Markdown table.
pub fn faults_markdown(rows: &[FaultRow]) -> String {
    let mut s = String::from(
        "| fault level | radio loss | missing / NaN / inf readings | runs | final P(D) | localized | min separation [m] |\n\
         | --- | ---: | ---: | ---: | ---: | ---: | ---: |\n",
    );
    let pct = |p: f32| {
        let s = format!("{:.1}", 100.0 * p);
        format!("{}%", s.strip_suffix(".0").unwrap_or(&s))
    };
    for r in rows {
        let b = &r.summary;
        let level = match r.level {
            Some(l) => format!("{l}"),
            None => format!("{} (+ a failure, a stuck sensor)", b.scenario),
        };
        let p = ci(&b.p_in_d_final, 3);
        s += &format!(
            "| {level} | {} | {} / {} / {} | {} | {p} | {:.0}% | {:.3} |\n",
            pct(r.radio_loss),
            pct(r.faults.dropout),
            pct(r.faults.nan),
            pct(r.faults.inf),
            b.runs,
            100.0 * b.localized_fraction,
            b.min_separation_m
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> Scenario {
        crate::scenario::small_preset("paper-2-single", 200, 3)
    }

    #[test]
    fn merged_shards_equal_one_batch() {
        let s = tiny();
        let whole = run_batch(&s, 11, 6, None, 2).unwrap();
        let dir = std::env::temp_dir().join(format!("cosearch-merge-{}", std::process::id()));
        let mut dirs = Vec::new();
        for i in 0..3 {
            let part = run_batch(&s, 11, 6, Some(Shard { index: i, count: 3 }), 1).unwrap();
            assert_eq!(part.runs.len(), 2);
            let d = dir.join(format!("shard{i}"));
            write_batch(&part, &d).unwrap();
            dirs.push(d);
        }
        let refs: Vec<&Path> = dirs.iter().map(|d| d.as_path()).collect();
        let merged = merge(&refs).unwrap();
        assert_eq!(merged, whole);
        assert_eq!(
            BatchSummary::of("x", 11, &merged.runs),
            BatchSummary::of("x", 11, &whole.runs)
        );
        // The same shard twice is refused.
        let twice = [refs[0], refs[0]];
        assert!(merge(&twice).unwrap_err().0.contains("two shards"));
    }

    /// Runs whose errors first drop to 1 m at the given steps (`None`:
    /// never) of a `steps`-step mission of steps `dt` long.
    fn reaching(at: &[Option<u32>], steps: u32, dt: f32) -> Vec<RunRecord> {
        use crate::summary::synthetic::{trace, LOC};
        at.iter()
            .enumerate()
            .map(|(r, k)| {
                let errors: Vec<f32> = (1..=steps)
                    .map(|i| if k.is_some_and(|k| i >= k) { 0.5 } else { 4.0 })
                    .collect();
                RunRecord {
                    run: r as u64,
                    summary: MissionSummary::of(&trace(&errors, &[]), &LOC, dt),
                }
            })
            .collect()
    }

    #[test]
    fn within_1m_fractions_are_over_all_runs() {
        // dt 10 s: within 1 m at 30 s, at 100 s, never.
        let runs = reaching(&[Some(3), Some(10), None], 30, 10.0);
        let t: Vec<Option<f32>> = runs.iter().map(|r| r.summary.time_to_1m_s).collect();
        assert_eq!(t, [Some(30.0), Some(100.0), None]);
        let b = BatchSummary::of("x", 1, &runs);
        let w = b.within_1m_by_s;
        assert_eq!((w.s60, w.s120, w.s240), (1.0 / 3.0, 2.0 / 3.0, 2.0 / 3.0));
        assert_eq!(b.reached_1m_fraction, 2.0 / 3.0);
        // The mean is over the runs that got there.
        assert_eq!(b.time_to_1m_s, MeanCi::of(&[30.0, 100.0]));
        assert_eq!(b.time_to_1m_s.mean, Some(65.0));
        // In JSON, keyed by the seconds in rising order.
        let json = serde_json::to_string(&b).unwrap();
        let w = format!(
            "\"within_1m_by_s\":{{\"60\":{},\"120\":{},\"240\":{}}}",
            1.0f64 / 3.0,
            2.0f64 / 3.0,
            2.0f64 / 3.0
        );
        assert!(json.contains(&w), "{json}");
        // A run on a limit counts, k * dt rounding included (200 * 0.3 s).
        let runs = reaching(&[Some(200), Some(201), Some(400), Some(800)], 800, 0.3);
        assert!(runs[0].summary.time_to_1m_s.unwrap() > 60.0);
        let w = BatchSummary::of("x", 1, &runs).within_1m_by_s;
        assert_eq!((w.s60, w.s120, w.s240), (0.25, 0.75, 1.0));
        // No run gets there: no mean, nothing within.
        let b = BatchSummary::of("x", 1, &reaching(&[None, None], 5, 1.0));
        assert_eq!(b.time_to_1m_s, MeanCi::default());
        assert_eq!(b.within_1m_by_s, WithinBy::default());
        assert_eq!(b.reached_1m_fraction, 0.0);
    }

    /// Batch summaries written before the fields still read.
    #[test]
    fn old_batch_summaries_deserialize() {
        let b = BatchSummary::of("x", 1, &reaching(&[Some(1)], 3, 1.0));
        let mut json = serde_json::to_value(&b).unwrap();
        let obj = json.as_object_mut().unwrap();
        for key in ["time_to_1m_s", "reached_1m_fraction", "within_1m_by_s"] {
            assert!(obj.remove(key).is_some(), "{key}");
        }
        let old: BatchSummary = serde_json::from_value(json).unwrap();
        assert_eq!(old.time_to_1m_s, MeanCi::default());
        assert_eq!(old.within_1m_by_s, WithinBy::default());
    }

    #[test]
    fn the_compare_table_has_the_time_to_1m() {
        let rows = [CompareRow {
            preset: "p".into(),
            summary: BatchSummary::of("p", 1, &reaching(&[Some(3), Some(10), None], 30, 10.0)),
        }];
        let table = compare_markdown(&rows);
        let lines: Vec<&str> = table.lines().collect();
        assert!(lines[0].contains("| time to 1 m [s] | within 1 m by 60 s |"));
        let cols = |l: &str| l.matches('|').count();
        assert!(lines.iter().all(|l| cols(l) == cols(lines[0])), "{table}");
        // 65 ± 1.96 * 49.5 / sqrt(2) s; one run of three by 60 s.
        assert!(lines[2].contains("| 65.0 ± 68.6 | 33% |"), "{table}");
    }

    #[test]
    fn shards_parse_and_targets_stay_in_the_box() {
        assert_eq!(Shard::parse("1/4").unwrap(), Shard { index: 1, count: 4 });
        for bad in ["4/4", "1", "a/2", "0/0"] {
            assert!(Shard::parse(bad).is_err(), "{bad}");
        }
        let s = tiny();
        for r in 0..100 {
            let t = run_target(&s, run_seed(1, r));
            assert!((10.0..=35.0).contains(&t[0]) && (10.0..=35.0).contains(&t[1]));
        }
    }
}
