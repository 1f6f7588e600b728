//! The simulated radio: every frame sealed by its sender and opened by each
//! receiver with core's [`seal`](cosearch_core::seal), as on a vehicle, under the
//! scenario's impairments (loss, bursts of loss, one-way outages, duplication,
//! delay and reordering of planning frames, all on a schedule of phases) and
//! hostile frames (forged with another key, genuine ones replayed a step later).
//!
//! [`Channel`] makes every impairment decision and builds the hostile frames; the
//! in-process [`Radio`] and the multi-process team's [`Relay`](crate::relay::Relay)
//! both use it, so the two radios impair frames alike.
//!
//! Draws: each kind of decision has a random stream of its own, seeded from the
//! world seed ([`LOSS_STREAM`], [`HOSTILE_STREAM`], [`BURST_STREAM`],
//! [`DELAY_STREAM`]). The loss stream gives one draw per frame offered to a
//! receiver, in the order the world has always made them; duplication and hostile
//! frames draw from the hostile stream; bursts and delays from streams added with
//! them. So turning an impairment on never moves a draw of another. Rejections are
//! counted per receiver and reason, and taken by the world once per step.
//!
//! Invariant: a frame reaches an agent only if its receiver's opener took it, so a
//! rejected frame changes no agent.

use crate::scenario::{RadioSpec, MAX_TEAM};
use cosearch_core::msg::{Measurement, Message, ProposalWire};
use cosearch_core::rng::stream_seed;
use cosearch_core::seal::{max_sealed_len, Opener, Reject, Rejections, Sealer, TeamKey};
use cosearch_core::Rng;
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// The simulated team's key: the radio is inside one program, so it guards
/// nothing; a real team reads its own from a file.
pub const SIM_KEY: [u8; 32] = *b"cosearch simulated team key....!";
/// The forger's key: any key but the team's.
const FORGER_KEY: [u8; 32] = [0xA5; 32];

/// Stream index of the loss draws (far from any vehicle's): one per frame
/// offered to a receiver.
pub const LOSS_STREAM: u64 = 0x5241_4449;
/// Stream index of the duplication and hostile-frame draws.
pub const HOSTILE_STREAM: u64 = 0x484F_5354;
/// Stream index of the bursts' state changes: one per frame offered on a link
/// while bursts are on.
pub const BURST_STREAM: u64 = 0x4255_5253;
/// Stream index of the jitter draws: one per copy of a frame, when there is
/// jitter.
pub const DELAY_STREAM: u64 = 0x4A49_5454;

/// Genuine frames a step's replays pick from, at most.
const MAX_REMEMBERED: usize = 1 << 16;

/// Rejections as JSON: every reason by name, zeros included (the vehicle
/// process reports them alike).
pub use cosearch_firmware::process::report::rejections_by_name as rejections_json;

/// A step's hostile frames, each with its receiver.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct HostileFrames {
    /// Frames sealed with another key.
    pub forged: Vec<(usize, Vec<u8>)>,
    /// Genuine frames of the step before, sent again.
    pub replayed: Vec<(usize, Vec<u8>)>,
}

/// The impairments of a radio for a team of `n`: every decision on a frame
/// offered on a directed link (lost, how many copies, how late), and the
/// hostile frames of each step. It sees bytes, never opens them.
pub struct Channel {
    spec: RadioSpec,
    n: usize,
    loss: Rng,
    hostile: Rng,
    burst: Rng,
    delay: Rng,
    /// Whether each directed link (`from * n + to`) is in its bad state.
    bad: Vec<bool>,
    forger: Sealer,
    /// Genuine frames of the previous step, for the replays.
    last_step: Vec<Vec<u8>>,
    this_step: Vec<Vec<u8>>,
    buf: Vec<u8>,
}

impl Channel {
    /// The channel of `spec` for a team of `n`, its draws seeded from `seed`;
    /// forged frames carry the configuration `digest` (it is never read: their
    /// tag fails first).
    pub fn new(spec: &RadioSpec, n: usize, seed: u64, digest: u32) -> Self {
        let draws = |stream| Rng::new(stream_seed(seed, stream));
        Self {
            spec: spec.clone(),
            n,
            loss: draws(LOSS_STREAM),
            hostile: draws(HOSTILE_STREAM),
            burst: draws(BURST_STREAM),
            delay: draws(DELAY_STREAM),
            bad: vec![false; n * n],
            forger: Sealer::new(TeamKey::new(&FORGER_KEY), 0, digest),
            last_step: Vec::new(),
            this_step: Vec::new(),
            buf: vec![0u8; max_sealed_len(MAX_TEAM)],
        }
    }

    /// The radio's description.
    pub fn spec(&self) -> &RadioSpec {
        &self.spec
    }

    /// How many copies of a frame of step `t` offered on the link from `from`
    /// to `to` arrive: 0 (lost: the loss of the link's state, or an outage), 1,
    /// or 2 (duplicated). Draws one loss draw always, one burst draw while bursts
    /// are on, and one duplication draw for a frame that got through when
    /// duplication is on.
    pub fn offer(&mut self, from: usize, to: usize, t: u32) -> usize {
        let now = self.spec.at(t);
        let draw = self.loss.uniform();
        let link = self.bad.get_mut(from * self.n + to);
        let loss = match (now.burst, link) {
            (Some(b), Some(bad)) => {
                let u = self.burst.uniform();
                *bad = if *bad { u >= b.leave } else { u < b.enter };
                if *bad {
                    b.loss_bad
                } else {
                    now.loss
                }
            }
            (_, link) => {
                if let Some(bad) = link {
                    *bad = false;
                }
                now.loss
            }
        };
        if draw < loss || self.spec.is_out(from, to, t) {
            0
        } else if now.duplicate > 0.0 && self.hostile.uniform() < now.duplicate {
            2
        } else {
            1
        }
    }

    /// `base` plus a uniform draw in `0..=jitter` (no draw without jitter).
    fn late(&mut self, base: u32, jitter: u32) -> u64 {
        let extra = if jitter > 0 {
            self.delay.below(jitter.saturating_add(1))
        } else {
            0
        };
        u64::from(base) + u64::from(extra)
    }

    /// How many planner ticks late one copy of a planning frame of step `t`
    /// arrives, beyond the next tick.
    pub fn plan_delay_ticks(&mut self, t: u32) -> u64 {
        let now = self.spec.at(t);
        self.late(now.plan_delay_ticks, now.plan_jitter_ticks)
    }

    /// How many milliseconds late one copy of a frame of step `t` arrives
    /// through the relay.
    pub fn delay_ms(&mut self, t: u32) -> u64 {
        let now = self.spec.at(t);
        self.late(now.delay_ms, now.jitter_ms)
    }

    /// Keeps a genuine frame of this step for the next step's replays.
    pub fn remember(&mut self, frame: &[u8]) {
        if self.this_step.len() < MAX_REMEMBERED {
            self.this_step.push(frame.to_vec());
        }
    }

    /// Ends a step: its frames become the ones the next step's replays pick
    /// from.
    pub fn end_step(&mut self) {
        self.last_step = std::mem::take(&mut self.this_step);
    }

    /// The hostile frames of step `t`: `forged_per_step` frames sealed with
    /// another key (a done plan of all-out controls and a measurement of a past
    /// step, alternately, each claiming a team member, to every other member),
    /// and `replayed_per_step` genuine frames of the previous step, each to
    /// every receiver.
    pub fn hostile(&mut self, t: u32) -> Result<HostileFrames, String> {
        let mut out = HostileFrames::default();
        if self.n == 0 {
            return Ok(out);
        }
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
                out.forged.push((to, frame.clone()));
            }
        }
        if !self.last_step.is_empty() {
            for _ in 0..self.spec.replayed_per_step {
                let pick = self.hostile.next_u32() as usize % self.last_step.len();
                let frame = &self.last_step[pick];
                for to in 0..self.n {
                    out.replayed.push((to, frame.clone()));
                }
            }
        }
        Ok(out)
    }
}

/// Items due at a time, taken in due-time order, ties in the order pushed.
pub struct DelayQueue<T> {
    heap: BinaryHeap<Pending<T>>,
    pushed: u64,
}

struct Pending<T> {
    due: u64,
    seq: u64,
    item: T,
}

impl<T> PartialEq for Pending<T> {
    fn eq(&self, other: &Self) -> bool {
        (self.due, self.seq) == (other.due, other.seq)
    }
}

impl<T> Eq for Pending<T> {}

impl<T> PartialOrd for Pending<T> {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl<T> Ord for Pending<T> {
    /// Reversed, so the max-heap's top is the earliest due, first pushed.
    fn cmp(&self, other: &Self) -> Ordering {
        (other.due, other.seq).cmp(&(self.due, self.seq))
    }
}

impl<T> Default for DelayQueue<T> {
    fn default() -> Self {
        Self {
            heap: BinaryHeap::new(),
            pushed: 0,
        }
    }
}

impl<T> DelayQueue<T> {
    /// An empty queue.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds `item`, due at `due`.
    pub fn push(&mut self, due: u64, item: T) {
        self.heap.push(Pending {
            due,
            seq: self.pushed,
            item,
        });
        self.pushed += 1;
    }

    /// Takes every item due at or before `now`, in due-time order, ties in the
    /// order pushed.
    pub fn pop_due(&mut self, now: u64) -> Vec<T> {
        let mut out = Vec::new();
        while self.heap.peek().is_some_and(|p| p.due <= now) {
            if let Some(p) = self.heap.pop() {
                out.push(p.item);
            }
        }
        out
    }

    /// When the earliest item is due.
    pub fn next_due(&self) -> Option<u64> {
        self.heap.peek().map(|p| p.due)
    }

    /// Items waiting.
    pub fn len(&self) -> usize {
        self.heap.len()
    }

    /// Whether none waits.
    pub fn is_empty(&self) -> bool {
        self.heap.is_empty()
    }

    /// Drops every item.
    pub fn clear(&mut self) {
        self.heap.clear();
    }
}

/// One radio for a team of `n`.
pub struct Radio {
    channel: Channel,
    sealers: Vec<Sealer>,
    openers: Vec<Opener<MAX_TEAM>>,
    digests: Vec<u32>,
    buf: Vec<u8>,
}

impl Radio {
    /// The radio of `spec` for a team of `n` whose configuration digest is
    /// `digest`, its draws seeded from the world seed `seed`.
    pub fn new(spec: &RadioSpec, n: usize, digest: u32, seed: u64) -> Self {
        Self::with_digests(spec, &vec![digest; n], seed)
    }

    /// The radio of `spec` for a team whose vehicle i seals and opens with
    /// configuration digest `digests[i]` (a misconfigured vehicle's differs);
    /// forged frames carry vehicle 0's.
    pub fn with_digests(spec: &RadioSpec, digests: &[u32], seed: u64) -> Self {
        let key = TeamKey::new(&SIM_KEY);
        let n = digests.len();
        let first = digests.first().copied().unwrap_or(0);
        Self {
            channel: Channel::new(spec, n, seed, first),
            sealers: (0..n)
                .map(|i| Sealer::new(key.clone(), i as u8, digests[i]))
                .collect(),
            openers: (0..n)
                .map(|i| Opener::new(key.clone(), i as u8, n, digests[i]))
                .collect(),
            digests: digests.to_vec(),
            buf: vec![0u8; max_sealed_len(MAX_TEAM)],
        }
    }

    /// Vehicle `i`'s computer restarted: its receiver forgets every sender's
    /// replay window and its mismatch record (its rejection counts stay, for
    /// the mission's report); its sender's counter goes on, as a vehicle's
    /// clock-based counter does.
    pub fn restart(&mut self, i: usize) {
        if let (Some(o), Some(&d)) = (self.openers.get_mut(i), self.digests.get(i)) {
            o.reset(d);
        }
    }

    /// The teammates whose latest authenticated frame at receiver `to` had
    /// another configuration (`Opener::mismatched`): while any is set, the
    /// runtime brakes instead of flying.
    pub fn mismatched(&self, to: usize) -> u32 {
        self.openers.get(to).map_or(0, |o| o.mismatched())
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
        self.channel.remember(&frame);
        Ok(frame)
    }

    /// How many copies of a frame of step `t` from `from` reach `to`
    /// ([`Channel::offer`]).
    pub fn offer(&mut self, from: usize, to: usize, t: u32) -> usize {
        self.channel.offer(from, to, t)
    }

    /// How many ticks late a copy of a planning frame of step `t` arrives
    /// ([`Channel::plan_delay_ticks`]).
    pub fn plan_delay_ticks(&mut self, t: u32) -> u64 {
        self.channel.plan_delay_ticks(t)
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

    /// The hostile frames of step `t` for every receiver, forged ones first
    /// ([`Channel::hostile`]).
    pub fn hostile(&mut self, t: u32) -> Result<Vec<(usize, Vec<u8>)>, String> {
        let h = self.channel.hostile(t)?;
        Ok(h.forged.into_iter().chain(h.replayed).collect())
    }

    /// Ends a step: its frames become the ones the next step's replays pick from.
    pub fn end_step(&mut self) {
        self.channel.end_step();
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
