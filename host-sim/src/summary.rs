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

impl MissionSummary {
    /// Summarizes a trace by the localization criterion `loc`.
    pub fn of(trace: &Trace, loc: &LocalizationSpec) -> Self {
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
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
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
