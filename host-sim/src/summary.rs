//! Mission and batch summaries: the numbers a reader compares strategies by.

use crate::radio::rejections_json;
use crate::scenario::LocalizationSpec;
use crate::world::Trace;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// One mission's summary (`summary.json` of `cosearch run`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MissionSummary {
    /// Scenario name.
    pub scenario: String,
    /// World seed.
    pub seed: u64,
    /// True target.
    pub target: [f32; 2],
    /// Estimate error after the last step, metres.
    pub final_error_m: f32,
    /// Estimate error per step.
    pub error_m: Vec<f32>,
    /// P(theta in D) per step.
    pub p_in_d: Vec<f32>,
    /// Posterior entropy per step, nats.
    pub entropy_nats: Vec<f32>,
    /// First step with P(D) >= the threshold, or null.
    pub time_to_localize: Option<u32>,
    /// Seconds flown until the first step in which some vehicle's sensor
    /// returned a signal (the trace's `signal`), or null when none did.
    /// Step k (from 1) counts as k * dt: its readings are fused and recorded
    /// at the end of its dt.
    #[serde(default)]
    pub time_to_first_signal_s: Option<f32>,
    /// Seconds flown until the first step whose estimate error (`error_m`) is
    /// at most [`ONE_METRE`], or null when none is. Step k (from 1) counts as
    /// k * dt, as for `time_to_first_signal_s`.
    #[serde(default)]
    pub time_to_1m_s: Option<f32>,
    /// Whether some step reported P(D) >= the threshold while the target lay
    /// outside D: localized, confidently and wrongly.
    #[serde(default)]
    pub wrongly_localized: bool,
    /// Whether the last step reported P(D) >= the threshold with the target
    /// outside D.
    #[serde(default)]
    pub wrongly_localized_at_end: bool,
    /// Smallest separation among live vehicles over the mission, metres.
    pub min_separation_m: f32,
    /// Algorithm-1 rounds per step.
    pub planner_rounds: Vec<u8>,
    /// Frames the vehicles rejected over the mission, by reason (every reason,
    /// zeros included).
    #[serde(default)]
    pub rejected_frames: BTreeMap<String, u32>,
    /// Steps the lead's consistency monitor found its estimate inconsistent.
    #[serde(default)]
    pub inconsistent_steps: u32,
    /// Times the lead's monitor widened its filter.
    #[serde(default)]
    pub widenings: u16,
    /// Vehicles the lead found stuck at some step.
    #[serde(default)]
    pub stuck_vehicles: Vec<usize>,
    /// Vehicles whose readings the lead set aside at some step.
    #[serde(default)]
    pub suspect_vehicles: Vec<usize>,
}

/// The estimate error that counts as "within 1 m" (`time_to_1m_s`), metres.
pub const ONE_METRE: f32 = 1.0;

/// Seconds flown by the end of step `step` (from 1) of length `dt`: `step * dt`.
fn flown_s(step: u32, dt: f32) -> f32 {
    step as f32 * dt
}

impl MissionSummary {
    /// Summarizes a trace by the localization criterion `loc`, its steps `dt`
    /// seconds long (the scenario's `dt`).
    pub fn of(trace: &Trace, loc: &LocalizationSpec, dt: f32) -> Self {
        let steps = &trace.steps;
        let p_threshold = loc.p_threshold;
        let h = 0.5 * loc.d_side;
        let outside = |e: [f32; 2]| (0..2).any(|a| (e[a] - trace.target[a]).abs() > h);
        Self {
            scenario: trace.scenario.clone(),
            seed: trace.seed,
            target: trace.target,
            final_error_m: steps.last().map_or(f32::NAN, |s| s.error_m),
            error_m: steps.iter().map(|s| s.error_m).collect(),
            p_in_d: steps.iter().map(|s| s.p_in_d).collect(),
            entropy_nats: steps.iter().map(|s| s.entropy_nats).collect(),
            time_to_localize: steps
                .iter()
                .find(|s| s.p_in_d >= p_threshold)
                .map(|s| s.step),
            time_to_first_signal_s: steps.iter().find(|s| s.signal).map(|s| flown_s(s.step, dt)),
            time_to_1m_s: steps
                .iter()
                .find(|s| s.error_m <= ONE_METRE)
                .map(|s| flown_s(s.step, dt)),
            wrongly_localized: steps
                .iter()
                .any(|s| s.p_in_d >= p_threshold && outside(s.estimate)),
            wrongly_localized_at_end: steps
                .last()
                .is_some_and(|s| s.p_in_d >= p_threshold && outside(s.estimate)),
            min_separation_m: steps
                .iter()
                .map(|s| s.min_separation_m)
                .fold(f32::MAX, f32::min),
            planner_rounds: steps.iter().map(|s| s.planner_rounds).collect(),
            rejected_frames: {
                let mut all = rejections_json(&Default::default());
                for (why, n) in steps.iter().flat_map(|s| &s.rejected_frames) {
                    *all.entry(why.clone()).or_default() += n;
                }
                all
            },
            inconsistent_steps: steps.iter().filter(|s| !s.consistent).count() as u32,
            widenings: steps.iter().map(|s| s.widenings).max().unwrap_or(0),
            stuck_vehicles: union(steps.iter().map(|s| &s.stuck)),
            suspect_vehicles: union(steps.iter().map(|s| &s.suspect)),
        }
    }
}

/// The sorted union of the id lists.
fn union<'a>(lists: impl Iterator<Item = &'a Vec<usize>>) -> Vec<usize> {
    let set: std::collections::BTreeSet<usize> = lists.flatten().copied().collect();
    set.into_iter().collect()
}

/// Mean and 95% confidence half-width (normal approximation, 1.96 standard errors).
/// The default is that of no samples.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct MeanCi {
    /// Sample mean (null in JSON when there are no samples).
    pub mean: Option<f64>,
    /// 1.96 s / sqrt(n) (null for fewer than 2 samples).
    pub ci95: Option<f64>,
}

impl MeanCi {
    /// Of the given samples.
    pub fn of(xs: &[f64]) -> Self {
        let n = xs.len() as f64;
        if xs.is_empty() {
            return Self {
                mean: None,
                ci95: None,
            };
        }
        let mean = xs.iter().sum::<f64>() / n;
        let ci95 = (xs.len() > 1).then(|| {
            let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
            1.96 * (var / n).sqrt()
        });
        Self {
            mean: Some(mean),
            ci95,
        }
    }
}

/// Synthetic traces for the summaries' tests.
#[cfg(test)]
pub(crate) mod synthetic {
    use crate::scenario::{LocalizationSpec, StrategyName};
    use crate::world::{StepRecord, Trace};

    /// The paper's localization criterion.
    pub(crate) const LOC: LocalizationSpec = LocalizationSpec {
        d_side: 1.0,
        p_threshold: 0.9,
        entropy_cell: 0.5,
    };

    /// A one-vehicle trace whose step k+1 has estimate error `errors[k]` and
    /// a signal as `signal[k]` says (true past its end).
    pub(crate) fn trace(errors: &[f32], signal: &[bool]) -> Trace {
        let steps = errors
            .iter()
            .enumerate()
            .map(|(k, &e)| StepRecord {
                step: k as u32 + 1,
                positions: vec![[0.0, 0.0]],
                velocities: vec![[0.0, 0.0]],
                controls: vec![[0.0, 0.0]],
                alive: vec![true],
                measurements: Vec::new(),
                signal: signal.get(k).copied().unwrap_or(true),
                estimate: [10.0 + e, 10.0],
                entropy_nats: 1.0,
                error_m: e,
                p_in_d: 0.0,
                consistent: true,
                stuck: Vec::new(),
                suspect: Vec::new(),
                widenings: 0,
                planner_rounds: 0,
                min_separation_m: f32::MAX,
                rejected_frames: Default::default(),
            })
            .collect();
        Trace {
            scenario: "synthetic".into(),
            strategy: StrategyName::Single,
            seed: 0,
            target: [10.0, 10.0],
            starts: vec![[0.0, 0.0]],
            steps,
            snapshots: Vec::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::synthetic::{trace, LOC};
    use super::*;

    #[test]
    fn time_to_1m_is_the_first_step_within_1m_times_dt() {
        let dt = 2.5;
        // Error first at most 1 m at step 4 (index 3); later steps do not matter.
        let t = trace(&[5.0, 3.0, 1.2, 0.9, 1.5, 0.4], &[]);
        let m = MissionSummary::of(&t, &LOC, dt);
        assert_eq!(m.time_to_1m_s, Some(4.0 * dt));
        assert_eq!(m.time_to_1m_s, Some(10.0));
        // Exactly 1 m counts; at step 1 that is one dt of flight.
        let m = MissionSummary::of(&trace(&[1.0, 0.5], &[]), &LOC, 0.1);
        assert_eq!(m.time_to_1m_s, Some(0.1));
        for k in 1..=40u32 {
            let mut errors = vec![7.0; 40];
            errors[k as usize - 1] = 0.25;
            let m = MissionSummary::of(&trace(&errors, &[]), &LOC, 0.3);
            assert_eq!(m.time_to_1m_s, Some(k as f32 * 0.3), "step {k}");
        }
    }

    #[test]
    fn never_within_1m_gives_null() {
        let m = MissionSummary::of(&trace(&[5.0, 1.01, f32::NAN, 2.0], &[]), &LOC, 1.0);
        assert_eq!(m.time_to_1m_s, None);
        let json = serde_json::to_value(&m).unwrap();
        assert!(json["time_to_1m_s"].is_null(), "{json}");
        let empty = MissionSummary::of(&trace(&[], &[]), &LOC, 1.0);
        assert_eq!(
            (empty.time_to_1m_s, empty.time_to_first_signal_s),
            (None, None)
        );
    }

    #[test]
    fn first_signal_time_skips_steps_without_signal() {
        let errors = [9.0; 6];
        let t = trace(&errors, &[false, false, true, false, true, true]);
        let m = MissionSummary::of(&t, &LOC, 0.5);
        assert_eq!(m.time_to_first_signal_s, Some(3.0 * 0.5));
        // A signal at step 1: one dt.
        let m = MissionSummary::of(&trace(&errors, &[]), &LOC, 0.5);
        assert_eq!(m.time_to_first_signal_s, Some(0.5));
        // No signal ever.
        let m = MissionSummary::of(&trace(&errors, &[false; 6]), &LOC, 0.5);
        assert_eq!(m.time_to_first_signal_s, None);
        assert!(serde_json::to_value(&m).unwrap()["time_to_first_signal_s"].is_null());
    }

    /// Summaries and traces written before the fields still read: no times,
    /// and every old step had a signal.
    #[test]
    fn old_summaries_and_steps_deserialize() {
        let m = MissionSummary::of(&trace(&[0.5], &[]), &LOC, 1.0);
        let mut json = serde_json::to_value(&m).unwrap();
        let obj = json.as_object_mut().unwrap();
        assert!(obj.remove("time_to_first_signal_s").is_some());
        assert!(obj.remove("time_to_1m_s").is_some());
        let old: MissionSummary = serde_json::from_value(json).unwrap();
        assert_eq!((old.time_to_first_signal_s, old.time_to_1m_s), (None, None));

        let t = trace(&[0.5], &[false]);
        let mut step = serde_json::to_value(&t.steps[0]).unwrap();
        assert_eq!(step["signal"], false);
        step.as_object_mut().unwrap().remove("signal");
        let old: crate::world::StepRecord = serde_json::from_value(step).unwrap();
        assert!(old.signal);
    }
}
