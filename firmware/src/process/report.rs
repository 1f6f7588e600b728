//! What a vehicle process prints: one JSON object per line on stdout, a step
//! report after every step it flew and a line for each rejoin, each step it
//! refused to fly, its failsafe and each teammate that left the mission.
//!
//! Invariants: a line is written whole and flushed before the next poll; the
//! estimate's bits are carried exactly (`estimate_bits`), so a reader compares
//! them without a decimal round trip; the rejection counts only grow.

use cosearch_core::seal::Rejections;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Rejections by reason name, every reason, zeros included: the shape of
/// `rejected` here and of `rejected_frames` in the simulator's outputs.
pub fn rejections_by_name(r: &Rejections) -> BTreeMap<String, u32> {
    r.iter()
        .map(|(why, n)| (why.name().to_owned(), n))
        .collect()
}

fn yes() -> bool {
    true
}

fn is_zero(n: &u32) -> bool {
    *n == 0
}

/// One step as this vehicle saw and flew it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepLine {
    /// The vehicle.
    pub vehicle: usize,
    /// Step, from 1.
    pub step: u32,
    /// Where it measured from (its state at the step's start).
    pub position: [f32; 2],
    /// Its velocity then.
    pub velocity: [f32; 2],
    /// Position after the step (the model's: where its segment ends), m.
    pub after: [f32; 2],
    /// The bearing it measured, radians (`None`: no valid reading).
    pub z: Option<f32>,
    /// The control it flew.
    pub control: [f32; 2],
    /// Whether the team agreed on it.
    pub agreed: bool,
    /// Whether the setpoint reached the plant.
    pub written: bool,
    /// MMSE estimate after the step's fusion.
    pub estimate: [f32; 2],
    /// `estimate` as f32 bits.
    pub estimate_bits: [u32; 2],
    /// Histogram entropy of the posterior, nats.
    pub entropy_nats: f32,
    /// P(target within D), D centred on the estimate: 0 while the consistency
    /// monitor finds the estimate inconsistent.
    pub p_in_d: f32,
    /// Whether the consistency monitor trusts the estimate.
    #[serde(default = "yes")]
    pub consistent: bool,
    /// Teammates (and self) whose latest reading was stuck, bit per id.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub stuck: u32,
    /// Vehicles whose readings are set aside, bit per id.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub suspect: u32,
    /// Times the monitor widened the filter so far.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub widenings: u32,
    /// Teammates heard this step.
    pub heard: u8,
    /// Algorithm-1 rounds this vehicle took part in.
    pub rounds: u8,
    /// Frames rejected since the start, by reason (every reason).
    pub rejected: BTreeMap<String, u32>,
    /// Steps flown without an agreed plan, since the start.
    pub plan_timeouts: u32,
    /// Particle positions after the fusion, on a snapshot step.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub particles: Option<Vec<[f32; 2]>>,
    /// Their normalized weights.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weights: Option<Vec<f32>>,
}

/// One line of a vehicle's output.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "kebab-case")]
pub enum Report {
    /// A step flown.
    Step(StepLine),
    /// The vehicle heard its team steps ahead and jumped to their step.
    Rejoined {
        /// The vehicle.
        vehicle: usize,
        /// The step it left (from 0).
        from: u32,
        /// The team's step, now its own (from 0).
        to: u32,
    },
    /// Teammates fly another configuration: this vehicle brakes instead of
    /// flying the step.
    NotFlying {
        /// The vehicle.
        vehicle: usize,
        /// The step (from 0).
        step: u32,
        /// The teammates (bit per id) whose frames carry another digest.
        mismatched: u32,
    },
    /// A failsafe took the vehicle out of the mission: it holds or lands.
    Failsafe {
        /// The vehicle.
        vehicle: usize,
        /// The step it left (from 0).
        step: u32,
        /// Why, in words.
        reason: String,
    },
    /// A teammate said it left the mission: this vehicle plans around it.
    TeammateOut {
        /// The vehicle.
        vehicle: usize,
        /// The teammate.
        teammate: usize,
        /// The step the teammate left in (from 0).
        step: u32,
        /// Its position at that step's start.
        position: [f32; 2],
        /// Whether it lands.
        landing: bool,
    },
}

impl Report {
    /// The line, without its newline.
    pub fn to_line(&self) -> String {
        // A report holds only numbers, strings and maps of them: it serializes.
        serde_json::to_string(self).unwrap_or_default()
    }

    /// A line as printed, or `None` for any other text.
    pub fn parse(line: &str) -> Option<Self> {
        serde_json::from_str(line).ok()
    }
}
