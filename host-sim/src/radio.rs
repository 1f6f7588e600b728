//! The simulated radio: every frame sealed by its sender and opened by each
//! receiver with core's [`seal`](cosearch_core::seal), as on a vehicle, under the
//! scenario's impairments (loss, one-way outages, duplication) and hostile frames
//! (forged with another key, genuine ones replayed a step later).
//!
//! Draws: the loss draws come from the world's radio stream in the order the world
//! has always made them; duplication and hostile frames draw from a stream of their
//! own, so turning them on never moves a loss. Rejections are counted per receiver
//! and reason, and taken by the world once per step.
//!
//! Invariant: a frame reaches an agent only if its receiver's opener took it, so a
//! rejected frame changes no agent.

use crate::scenario::{RadioSpec, MAX_TEAM};
use cosearch_core::msg::{Measurement, Message, ProposalWire};
use cosearch_core::seal::{max_sealed_len, Opener, Reject, Rejections, Sealer, TeamKey};
use cosearch_core::Rng;
use std::collections::BTreeMap;

/// The simulated team's key: the radio is inside one program, so it guards
/// nothing; a real team reads its own from a file.
pub const SIM_KEY: [u8; 32] = *b"cosearch simulated team key....!";
/// The forger's key: any key but the team's.
const FORGER_KEY: [u8; 32] = [0xA5; 32];

/// Rejections as JSON: every reason by name, zeros included.
pub fn rejections_json(r: &Rejections) -> BTreeMap<String, u32> {
    r.iter()
        .map(|(why, n)| (why.name().to_owned(), n))
        .collect()
}

/// One radio for a team of `n`.
pub struct Radio {
    spec: RadioSpec,
    n: usize,
    sealers: Vec<Sealer>,
    openers: Vec<Opener<MAX_TEAM>>,
    forger: Sealer,
    hostile: Rng,
    /// Frames sealed in the previous step, for the replays.
    last_step: Vec<Vec<u8>>,
    this_step: Vec<Vec<u8>>,
    buf: Vec<u8>,
}

impl Radio {
    /// The radio of `spec` for a team of `n` whose configuration digest is
    /// `digest`, hostile draws from `hostile`.
    pub fn new(spec: &RadioSpec, n: usize, digest: u32, hostile: Rng) -> Self {
        let key = TeamKey::new(&SIM_KEY);
        Self {
            spec: spec.clone(),
            n,
            sealers: (0..n)
                .map(|i| Sealer::new(key.clone(), i as u8, digest))
                .collect(),
            openers: (0..n)
                .map(|i| Opener::new(key.clone(), i as u8, n, digest))
                .collect(),
            forger: Sealer::new(TeamKey::new(&FORGER_KEY), 0, digest),
            hostile,
            last_step: Vec::new(),
            this_step: Vec::new(),
            buf: vec![0u8; max_sealed_len(MAX_TEAM)],
        }
    }

    /// `msg` sealed by its sender.
    pub fn seal(&mut self, msg: &Message<MAX_TEAM>) -> Result<Vec<u8>, String> {
        let from = usize::from(msg.sender());
        let sealer = self
            .sealers
            .get_mut(from)
            .ok_or_else(|| format!("no vehicle {from} on the radio"))?;
        let frame = sealer
            .seal(msg, 0, &mut self.buf)
            .map_err(|e| e.to_string())?
            .to_vec();
        self.this_step.push(frame.clone());
        Ok(frame)
    }

    /// Whether the frame from `from` to `to` at step `t` gets through: `loss_draw`
    /// is the world's loss draw for it.
    pub fn passes(&self, from: usize, to: usize, t: u32, loss_draw: f32) -> bool {
        loss_draw >= self.spec.loss && !self.spec.is_out(from, to, t)
    }

    /// How many copies of a frame that passed arrive: two with probability
    /// `duplicate`.
    pub fn copies(&mut self) -> usize {
        if self.spec.duplicate > 0.0 && self.hostile.uniform() < self.spec.duplicate {
            2
        } else {
            1
        }
    }

    /// The frame as receiver `to` opens it; a rejection is counted there.
    pub fn open(&mut self, to: usize, frame: &[u8]) -> Option<Message<MAX_TEAM>> {
        self.openers.get_mut(to)?.open(frame).ok().map(|(m, _)| m)
    }

    /// Counts a rejection receiver `to` made after opening.
    pub fn record(&mut self, to: usize, why: Reject) {
        if let Some(o) = self.openers.get_mut(to) {
            o.record(why);
        }
    }

    /// The hostile frames of step `t` for every receiver: `forged_per_step`
    /// frames sealed with another key (a done plan of all-out controls and a
    /// measurement of a past step, alternately, each claiming a team member), and
    /// `replayed_per_step` genuine frames of the previous step sent again.
    pub fn hostile(&mut self, t: u32) -> Result<Vec<(usize, Vec<u8>)>, String> {
        let mut out = Vec::new();
        for k in 0..self.spec.forged_per_step {
            let claimed = (self.hostile.next_u32() as usize % self.n) as u8;
            let msg = if k % 2 == 0 {
                let all =
                    heapless::Vec::<[f32; 2], MAX_TEAM>::from_slice(&vec![[1.0f32, 1.0]; self.n])
                        .map_err(|_| "team too large".to_owned())?;
                Message::Proposal(ProposalWire {
                    from: claimed,
                    step: t,
                    round: 1,
                    beta: 1.0,
                    done: true,
                    controls: all.clone(),
                    reference: all,
                    state: [20.0, 20.0, 0.0, 0.0],
                    stale: 0,
                    lost: 0,
                })
            } else {
                Message::Measurement(Measurement {
                    vehicle: claimed,
                    step: t.saturating_sub(1),
                    position: [20.0, 20.0],
                    velocity: [0.0, 0.0],
                    z: 0.0,
                })
            };
            let frame = self
                .forger
                .seal(&msg, 0, &mut self.buf)
                .map_err(|e| e.to_string())?
                .to_vec();
            for to in (0..self.n).filter(|&to| to != usize::from(claimed)) {
                out.push((to, frame.clone()));
            }
        }
        if !self.last_step.is_empty() {
            for _ in 0..self.spec.replayed_per_step {
                let pick = self.hostile.next_u32() as usize % self.last_step.len();
                let frame = self.last_step[pick].clone();
                for to in 0..self.n {
                    out.push((to, frame.clone()));
                }
            }
        }
        Ok(out)
    }

    /// Ends a step: its frames become the ones the next step's replays pick from.
    pub fn end_step(&mut self) {
        self.last_step = std::mem::take(&mut self.this_step);
    }

    /// Every receiver's rejections so far, summed.
    pub fn rejected(&self) -> Rejections {
        let mut all = Rejections::default();
        for o in &self.openers {
            all.add(o.rejected());
        }
        all
    }
}
