//! The multi-process team's radio relay, sans-IO: the caller (a UDP server)
//! hands it every datagram a vehicle sent, with the sender and the time, and
//! asks it which datagrams are due to which vehicle; the relay owns no socket
//! and reads no clock.
//!
//! Every impairment decision is the [`Channel`]'s, the one the in-process
//! [`Radio`](crate::radio::Radio) makes its decisions with: loss, bursts of
//! loss, one-way outages and partitions, duplication, delay and jitter
//! (`delay_ms`, `jitter_ms`), and hostile frames (forged with another key,
//! genuine ones replayed a step later), all on the scenario's schedule
//! ([`RadioSpec::at`], [`RadioSpec::is_out`]).
//!
//! Steps: the schedule (outages, phases) is read at each frame's own step,
//! as in the in-process radio. The relay reads it from the message inside the
//! sealed frame, which is authenticated but not encrypted: anyone on the air
//! can read it. A frame whose message does not decode is read at the relay's
//! step, the latest step of a genuine frame so far. The relay enters a step
//! when a genuine frame of a later step is offered: it ends the step before on
//! the channel (that step's genuine frames become the ones replays pick from)
//! and queues the new step's hostile frames, due at once. Steps no frame
//! named are skipped: they have no hostile frames. `now_ms`, the caller's
//! millisecond clock, only times the delays.
//!
//! Invariants:
//! - The relay sees bytes and never opens them; it hands out only frames a
//!   team member offered and the channel's hostile frames.
//! - A genuine frame goes only to the other vehicles of the team, never back
//!   to its sender; each copy is handed out once, by the first [`Relay::due`]
//!   at or after its due time, which is its offer time plus the channel's
//!   delay and jitter of that step.
//! - `delivered` plus the genuine copies still queued is `offered - lost +
//!   duplicated` ([`RelayStats`]); every frame [`Relay::due`] returns is
//!   counted once in `delivered`, `forged` or `replayed`.
//! - The relay's step never goes back: a frame of an earlier step is read at
//!   its own step but enters none.
//! - Deterministic: the same spec, seed and sequence of calls give the same
//!   frames, in the same order.
//! - An offer from outside the team counts in `dropped_unknown` and changes
//!   nothing else: no draw, no step, no frame.

use crate::radio::{Channel, DelayQueue};
use crate::scenario::{RadioSpec, MAX_TEAM};
use cosearch_core::msg::Message;
use cosearch_core::seal::{HEADER_LEN, TAG_LEN};

/// The sender a sealed frame names in clear (its byte 1), if the frame is at
/// least a sealed header long. Unauthenticated: the relay routes by it, and
/// every receiver's opener checks it.
pub fn sender_of(frame: &[u8]) -> Option<usize> {
    if frame.len() >= HEADER_LEN {
        frame.get(1).map(|&b| usize::from(b))
    } else {
        None
    }
}

/// The step of the message inside a sealed frame, if it decodes (read in
/// clear: the relay holds no key).
pub fn step_of(frame: &[u8]) -> Option<u32> {
    let end = frame.len().checked_sub(TAG_LEN)?;
    let message = frame.get(HEADER_LEN..end)?;
    Message::<MAX_TEAM>::decode(message).ok().map(|m| m.step())
}

/// What the relay has done so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct RelayStats {
    /// Genuine frames offered to a receiver: each datagram from a team
    /// member counts once per other vehicle.
    pub offered: u64,
    /// Copies of genuine frames handed out by [`Relay::due`].
    pub delivered: u64,
    /// Offers that arrive nowhere (loss, a bad spell, an outage).
    pub lost: u64,
    /// Offers that arrive twice (each counts one extra copy).
    pub duplicated: u64,
    /// Forged frames handed out, one per receiver.
    pub forged: u64,
    /// Replayed frames handed out, one per receiver.
    pub replayed: u64,
    /// Datagrams from a vehicle outside the team, ignored.
    pub dropped_unknown: u64,
}

/// Where a queued frame came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Genuine,
    Forged,
    Replayed,
}

/// A frame on its way to a receiver.
struct Queued {
    to: usize,
    frame: Vec<u8>,
    kind: Kind,
}

/// The radio relay of a team of `n`: a [`Channel`] and the frames in flight.
pub struct Relay {
    channel: Channel,
    n: usize,
    /// The step entered last; `None` before the first call.
    step: Option<u32>,
    queue: DelayQueue<Queued>,
    stats: RelayStats,
}

impl Relay {
    /// The relay of `spec` for a team of `n` (at most
    /// [`MAX_TEAM`](crate::scenario::MAX_TEAM); past that, forged frames
    /// cannot be sealed and no hostile frames are made), its draws seeded from
    /// `seed` as the in-process radio's are from the world seed; `digest` is
    /// the team's configuration digest (forged frames carry it).
    pub fn new(spec: &RadioSpec, n: usize, seed: u64, digest: u32) -> Self {
        Self {
            channel: Channel::new(spec, n, seed, digest),
            n,
            step: None,
            queue: DelayQueue::new(),
            stats: RelayStats::default(),
        }
    }

    /// A datagram from vehicle `from` (the relay learns `from` from the sealed
    /// frame's clear sender byte, byte 1 ([`sender_of`]); the caller passes
    /// it) at `now_ms`: offered to every other vehicle through the
    /// [`Channel`] at the frame's step ([`step_of`]; the relay's when it does
    /// not decode), each copy queued for `now_ms` plus the channel's delay and
    /// jitter at that step. A frame of a later step than the relay's enters
    /// it first. Genuine frames are remembered for the next step's replays.
    /// `from >= n` is counted in `dropped_unknown` and changes nothing else.
    pub fn offer(&mut self, from: usize, frame: &[u8], now_ms: u64) {
        if from >= self.n {
            self.stats.dropped_unknown += 1;
            return;
        }
        let t = match step_of(frame) {
            Some(t) => {
                self.enter(t, now_ms);
                t
            }
            None => self.step.unwrap_or(0),
        };
        self.channel.remember(frame);
        for to in (0..self.n).filter(|&to| to != from) {
            let copies = self.channel.offer(from, to, t);
            self.stats.offered += 1;
            if copies == 0 {
                self.stats.lost += 1;
            }
            self.stats.duplicated += copies.saturating_sub(1) as u64;
            for _ in 0..copies {
                let due = now_ms.saturating_add(self.channel.delay_ms(t));
                self.queue.push(
                    due,
                    Queued {
                        to,
                        frame: frame.to_vec(),
                        kind: Kind::Genuine,
                    },
                );
            }
        }
    }

    /// Every (receiver, frame) due at or before `now_ms`, in due order, ties
    /// in offer order (a step's hostile frames: forged, then replayed).
    pub fn due(&mut self, now_ms: u64) -> Vec<(usize, Vec<u8>)> {
        let out = self.queue.pop_due(now_ms);
        for q in &out {
            let count = match q.kind {
                Kind::Genuine => &mut self.stats.delivered,
                Kind::Forged => &mut self.stats.forged,
                Kind::Replayed => &mut self.stats.replayed,
            };
            *count += 1;
        }
        out.into_iter().map(|q| (q.to, q.frame)).collect()
    }

    /// When the next queued frame is due, if any. A step's hostile frames are
    /// queued only once a frame of that step is offered.
    pub fn next_due_ms(&self) -> Option<u64> {
        self.queue.next_due()
    }

    /// What the relay has done so far.
    pub fn stats(&self) -> RelayStats {
        self.stats
    }

    /// Enters step `t` if it is past the current one: the step before is
    /// ended and this one's hostile frames queued, due at `now_ms`.
    fn enter(&mut self, t: u32, now_ms: u64) {
        if self.step.is_some_and(|current| t <= current) {
            return;
        }
        if self.step.is_some() {
            self.channel.end_step();
        }
        self.step = Some(t);
        // Only a team past MAX_TEAM fails here: it has no hostile frames.
        if let Ok(h) = self.channel.hostile(t) {
            let forged = h.forged.into_iter().map(|f| (f, Kind::Forged));
            let replayed = h.replayed.into_iter().map(|f| (f, Kind::Replayed));
            for ((to, frame), kind) in forged.chain(replayed) {
                self.queue.push(now_ms, Queued { to, frame, kind });
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::radio::SIM_KEY;
    use crate::scenario::{Burst, Outage, Phase};
    use cosearch_core::msg::Heartbeat;
    use cosearch_core::seal::{Opener, Reject, TeamKey, SEAL_VERSION};
    use std::collections::{BTreeMap, BTreeSet};

    const N: usize = 4;
    const DIGEST: u32 = 0xC0FF_EE00;
    const STEP_MS: u64 = 100;

    /// A frame of `from` at `step` that no other (from, k) shares: `k` in the
    /// digest field, a heartbeat of `step` as its message, a dummy tag.
    fn frame_at(from: usize, k: u32, step: u32) -> Vec<u8> {
        let mut f = vec![SEAL_VERSION, from as u8];
        f.extend_from_slice(&k.to_le_bytes());
        f.extend_from_slice(&[0; 6]);
        let msg = Message::<MAX_TEAM>::Heartbeat(Heartbeat {
            vehicle: from as u8,
            step,
        });
        let mut buf = [0u8; 64];
        f.extend_from_slice(msg.encode(&mut buf).unwrap());
        f.extend_from_slice(&[0xEE; TAG_LEN]);
        f
    }

    /// [`frame_at`] step 0.
    fn frame(from: usize, k: u32) -> Vec<u8> {
        frame_at(from, k, 0)
    }

    fn relay(spec: &RadioSpec) -> Relay {
        Relay::new(spec, N, 7, DIGEST)
    }

    /// `0.99` two-sided binomial interval of `trials` draws at `p`, as
    /// (low, high) counts (normal approximation).
    fn binomial_99(trials: u64, p: f64) -> (f64, f64) {
        let (n, sd) = (trials as f64, (trials as f64 * p * (1.0 - p)).sqrt());
        (n * p - 2.576 * sd, n * p + 2.576 * sd)
    }

    /// Copies each receiver got of each `(from, k)` frame.
    fn copies(got: &[(usize, Vec<u8>)]) -> BTreeMap<(usize, Vec<u8>), u32> {
        let mut m = BTreeMap::new();
        for g in got {
            *m.entry(g.clone()).or_insert(0) += 1;
        }
        m
    }

    #[test]
    fn step_of_reads_the_message_in_clear() {
        assert_eq!(step_of(&frame_at(2, 5, 17)), Some(17));
        let f = frame_at(2, 5, 17);
        assert_eq!(step_of(&f[..f.len() - 1]), None);
        assert_eq!(step_of(&f[..HEADER_LEN]), None);
        assert_eq!(step_of(&[]), None);
    }

    #[test]
    fn sender_of_reads_byte_1_of_a_header() {
        assert_eq!(sender_of(&frame(3, 9)), Some(3));
        assert_eq!(sender_of(&[SEAL_VERSION, 2]), None);
        assert_eq!(sender_of(&[]), None);
        let mut short = frame(1, 0);
        short.truncate(HEADER_LEN - 1);
        assert_eq!(sender_of(&short), None);
        short.push(0);
        assert_eq!(sender_of(&short), Some(1));
    }

    #[test]
    fn a_perfect_radio_delivers_every_frame_once_to_every_other_vehicle_in_order() {
        let mut r = relay(&RadioSpec::default());
        let mut sent = Vec::new();
        let mut got = Vec::new();
        for k in 0..200u32 {
            let from = (k as usize * 7 + 3) % N;
            let now = u64::from(k) * 13;
            r.offer(from, &frame(from, k), now);
            sent.push((from, frame(from, k)));
            if k % 5 == 0 {
                got.extend(r.due(now));
            }
        }
        got.extend(r.due(u64::MAX));
        assert_eq!(r.next_due_ms(), None);
        let want: Vec<(usize, Vec<u8>)> = sent
            .iter()
            .flat_map(|(from, f)| {
                (0..N)
                    .filter(move |to| to != from)
                    .map(move |to| (to, f.clone()))
            })
            .collect();
        assert_eq!(got, want);
        let s = r.stats();
        assert_eq!(
            s,
            RelayStats {
                offered: 600,
                delivered: 600,
                ..RelayStats::default()
            }
        );
    }

    #[test]
    fn the_loss_share_is_within_a_binomial_99_percent_interval() {
        let p = 0.3;
        let mut r = relay(&RadioSpec {
            loss: p,
            ..RadioSpec::default()
        });
        for k in 0..10_000u32 {
            let from = k as usize % N;
            r.offer(from, &frame(from, k), u64::from(k));
        }
        let got = r.due(u64::MAX);
        let s = r.stats();
        assert_eq!(s.offered, 30_000);
        assert_eq!(s.delivered, s.offered - s.lost);
        assert_eq!(got.len() as u64, s.delivered);
        let (lo, hi) = binomial_99(s.offered, f64::from(p));
        let lost = s.lost as f64;
        assert!(lo <= lost && lost <= hi, "{lost} lost, want {lo}..{hi}");
    }

    #[test]
    fn an_outage_drops_exactly_its_direction_during_its_steps() {
        let mut r = relay(&RadioSpec {
            outages: vec![Outage {
                from: 1,
                to: 2,
                start_step: 2,
                end_step: Some(4),
            }],
            ..RadioSpec::default()
        });
        let mut want = Vec::new();
        let mut k = 0;
        for t in 0..6u64 {
            for ms in [0, 40, 99] {
                for from in 0..N {
                    let f = frame_at(from, k, t as u32);
                    k += 1;
                    r.offer(from, &f, t * STEP_MS + ms);
                    for to in (0..N).filter(|&to| to != from) {
                        let out = from == 1 && to == 2 && (2..4).contains(&t);
                        if !out {
                            want.push((to, f.clone()));
                        }
                    }
                }
            }
        }
        assert_eq!(r.due(u64::MAX), want);
        // Steps 2 and 3, three frames each, on the one link.
        assert_eq!(r.stats().lost, 6);
    }

    #[test]
    fn a_phase_is_read_at_the_frames_step() {
        let mut r = relay(&RadioSpec {
            phases: vec![Phase {
                start_step: 2,
                end_step: Some(3),
                loss: Some(1.0),
                ..Phase::default()
            }],
            ..RadioSpec::default()
        });
        let mut lost_at = BTreeSet::new();
        for now in (0..500u64).step_by(10) {
            let step = (now / STEP_MS) as u32;
            r.offer(0, &frame_at(0, now as u32, step), now);
            if r.due(now).is_empty() {
                lost_at.insert(now);
            }
        }
        assert_eq!(lost_at, (200..300).step_by(10).collect());
    }

    #[test]
    fn delay_shifts_every_due_time_by_delay_ms() {
        let mut r = relay(&RadioSpec {
            delay_ms: 250,
            ..RadioSpec::default()
        });
        r.offer(2, &frame(2, 0), 1000);
        r.offer(0, &frame(0, 1), 1010);
        assert_eq!(r.next_due_ms(), Some(1250));
        assert!(r.due(1249).is_empty());
        let first = r.due(1250);
        assert_eq!(first.len(), N - 1);
        assert!(first.iter().all(|(_, f)| *f == frame(2, 0)));
        assert_eq!(r.next_due_ms(), Some(1260));
        assert!(r.due(1259).is_empty());
        assert_eq!(r.due(1260).len(), N - 1);
        assert_eq!(r.next_due_ms(), None);
    }

    #[test]
    fn jitter_reorders_within_its_bound() {
        let (delay, jitter) = (20u64, 50u64);
        let mut r = relay(&RadioSpec {
            delay_ms: delay as u32,
            jitter_ms: jitter as u32,
            ..RadioSpec::default()
        });
        let mut arrived = Vec::new();
        for now in 0..400u64 {
            if now < 200 {
                r.offer(0, &frame(0, now as u32), now);
            }
            for (to, f) in r.due(now) {
                let sent = u64::from(u32::from_le_bytes([f[2], f[3], f[4], f[5]]));
                assert_eq!(step_of(&f), Some(0));
                assert!(
                    (sent + delay..=sent + delay + jitter).contains(&now),
                    "sent {sent}, due {now}"
                );
                arrived.push((to, sent));
            }
        }
        assert_eq!(arrived.len(), 200 * (N - 1));
        for to in 1..N {
            let order: Vec<u64> = arrived.iter().filter(|a| a.0 == to).map(|a| a.1).collect();
            assert!(
                order.windows(2).any(|w| w[1] < w[0]),
                "receiver {to} got every frame in order"
            );
        }
    }

    #[test]
    fn duplication_gives_two_copies_at_its_rate() {
        let p = 0.4;
        let mut r = relay(&RadioSpec {
            loss: 0.2,
            duplicate: p,
            ..RadioSpec::default()
        });
        for k in 0..5_000u32 {
            let from = k as usize % N;
            r.offer(from, &frame(from, k), u64::from(k));
        }
        let got = copies(&r.due(u64::MAX));
        assert!(got.values().all(|&c| c == 1 || c == 2));
        let through = got.len() as u64;
        let twice = got.values().filter(|&&c| c == 2).count() as u64;
        let s = r.stats();
        assert_eq!(through, s.offered - s.lost);
        assert_eq!(twice, s.duplicated);
        assert_eq!(s.delivered, through + twice);
        let (lo, hi) = binomial_99(through, f64::from(p));
        let tw = twice as f64;
        assert!(
            lo <= tw && tw <= hi,
            "{tw} of {through} twice, want {lo}..{hi}"
        );
    }

    /// Lengths of the runs of `true` in `xs`, but the last run if `xs` ends in one.
    fn runs(xs: &[bool], of: bool) -> Vec<usize> {
        let mut out = Vec::new();
        let mut len = 0;
        for &x in xs {
            if x == of {
                len += 1;
            } else if len > 0 {
                out.push(len);
                len = 0;
            }
        }
        out
    }

    /// Mean and standard error of the mean.
    fn mean_se(xs: &[usize]) -> (f64, f64) {
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<usize>() as f64 / n;
        let var = xs.iter().map(|&x| (x as f64 - mean).powi(2)).sum::<f64>() / (n - 1.0);
        (mean, (var / n).sqrt())
    }

    #[test]
    fn bursts_give_bad_spells_of_mean_length_one_over_leave() {
        let b = Burst {
            enter: 0.05,
            leave: 0.3,
            loss_bad: 1.0,
        };
        let mut r = relay(&RadioSpec {
            burst: Some(b),
            ..RadioSpec::default()
        });
        let frames = 20_000u32;
        for k in 0..frames {
            let from = k as usize % N;
            r.offer(from, &frame(from, k), 0);
        }
        let got: BTreeSet<(usize, Vec<u8>)> = r.due(0).into_iter().collect();
        let (mut bad, mut good) = (Vec::new(), Vec::new());
        for from in 0..N {
            for to in (0..N).filter(|&to| to != from) {
                let lost: Vec<bool> = (0..frames)
                    .filter(|&k| k as usize % N == from)
                    .map(|k| !got.contains(&(to, frame(from, k))))
                    .collect();
                bad.extend(runs(&lost, true));
                good.extend(runs(&lost, false));
            }
        }
        for (spells, p, what) in [(&bad, b.leave, "bad"), (&good, b.enter, "good")] {
            let (mean, se) = mean_se(spells);
            let want = 1.0 / f64::from(p);
            assert!(
                (mean - want).abs() <= 4.0 * se,
                "{what} spells: mean {mean:.3} over {}, want {want:.3} +- {:.3}",
                spells.len(),
                4.0 * se
            );
        }
    }

    #[test]
    fn forged_and_replayed_frames_appear_when_a_step_begins() {
        let spec = RadioSpec {
            forged_per_step: 2,
            replayed_per_step: 3,
            ..RadioSpec::default()
        };
        let mut r = relay(&spec);
        let (forged_n, replayed_n) = (2 * (N - 1), 3 * N);
        assert!(r.due(0).is_empty(), "no step before a frame names one");
        // Step 0: forged frames only (no step before to replay), ahead of the
        // genuine ones.
        let step0: Vec<Vec<u8>> = (0..5).map(|k| frame_at(k % N, k as u32, 0)).collect();
        for (k, f) in step0.iter().enumerate() {
            r.offer(k % N, f, 10 + k as u64);
        }
        let first = r.due(99);
        assert_eq!(first.len(), forged_n + step0.len() * (N - 1));
        for (to, f) in &first[..forged_n] {
            let mut opener = Opener::<MAX_TEAM>::new(TeamKey::new(&SIM_KEY), *to as u8, N, DIGEST);
            assert_eq!(opener.open(f).err(), Some(Reject::Tag));
        }
        // Step 1: forged, then replays of step 0's frames, each to everyone.
        let one = frame_at(0, 100, 1);
        r.offer(0, &one, 100);
        let second = r.due(100);
        assert_eq!(second.len(), forged_n + replayed_n + (N - 1));
        let (forged, rest) = second.split_at(forged_n);
        let (replayed, genuine) = rest.split_at(replayed_n);
        assert!(forged.iter().all(|(_, f)| !step0.contains(f) && *f != one));
        for each in replayed.chunks(N) {
            assert!(step0.contains(&each[0].1));
            let to: Vec<usize> = each.iter().map(|g| g.0).collect();
            assert_eq!(to, (0..N).collect::<Vec<_>>());
            assert!(each.iter().all(|g| g.1 == each[0].1));
        }
        assert!(genuine.iter().all(|(_, f)| *f == one));
        // Skipping to step 4: the replays pick from step 1's one frame.
        r.offer(1, &frame_at(1, 200, 4), 450);
        let fourth = r.due(450);
        assert_eq!(fourth.len(), forged_n + replayed_n + (N - 1));
        assert!(fourth[forged_n..forged_n + replayed_n]
            .iter()
            .all(|(_, f)| *f == one));
        // A frame of an earlier step enters none.
        r.offer(2, &frame_at(2, 300, 2), 460);
        assert_eq!(r.due(460).len(), N - 1);
        let s = r.stats();
        assert_eq!(
            (s.forged, s.replayed),
            (3 * forged_n as u64, 2 * replayed_n as u64)
        );
    }

    #[test]
    fn an_unknown_sender_changes_nothing_else() {
        let spec = RadioSpec {
            loss: 0.5,
            jitter_ms: 30,
            forged_per_step: 1,
            replayed_per_step: 1,
            ..RadioSpec::default()
        };
        let (mut a, mut b) = (relay(&spec), relay(&spec));
        a.offer(N, &frame_at(N, 0, 3), 350);
        a.offer(N + 7, &frame(1, 0), 0);
        assert_eq!(a.next_due_ms(), None);
        for k in 0..300u32 {
            let now = u64::from(k) * 3;
            let from = k as usize % N;
            let f = frame_at(from, k, k / 40);
            a.offer(from, &f, now);
            b.offer(from, &f, now);
            assert_eq!(a.due(now), b.due(now), "at {now} ms");
        }
        assert_eq!(a.due(u64::MAX), b.due(u64::MAX));
        let mut want = b.stats();
        want.dropped_unknown = 2;
        assert_eq!(a.stats(), want);
    }
}
