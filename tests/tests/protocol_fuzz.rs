//! A protocol fuzzer: teams of 3-4 core agents over an in-memory sealed radio,
//! driven by generated sequences of impairments, resets and hostile frames, with
//! the protocol's three promises checked after every step.
//!
//! # The harness
//!
//! Every case is built from one seed (printed on failure; `COSEARCH_FUZZ_SEED`
//! replays it, shrinks it and prints the smallest failing event sequence). Agents
//! have the paper's parameters (`paper_agent_config`), small: N = 128 particles,
//! Q = 32 bins. Each step follows `host-sim/src/world.rs`: every vehicle senses
//! (truth plus the paper's noise), seals its measurement and broadcasts it; due
//! frames are opened (`seal::Opener`) and given to the agent; the agents fuse;
//! then Algorithm 1 runs over the radio in planner ticks until every live vehicle
//! is settled (`Agent::is_planned`) or the cap of `world.rs`; then every vehicle
//! flies `Agent::control` (braking without a confirmed flyable plan). Routing
//! follows the runtime (`firmware/src/runtime/routing.rs`): a proposal of this
//! step heard before planning is held until the plan begins, a measurement heard
//! after fusion is held for the next step; everything else goes to the agent,
//! which must refuse it if it is not of use (its refusals are checked below).
//! A vehicle blind to a silent teammate (`Agent::query`) broadcasts its query
//! with its measurement; the sightings that answer it, and any they prompt, go
//! out at once, before fusion (the runtime's collection waits for them).
//!
//! Counters come from a clock as on a vehicle (`SealConfig::epoch` plus the
//! clock): the first frame of a sealer is `COUNTS_PER_TICK` times the tick, so a
//! restarted vehicle resumes above what it sent before.
//!
//! The physical vehicles are tracked apart from the agents' models: a live
//! vehicle flies its control; a dead one, and one whose computer is restarting,
//! brakes to rest (an autopilot without setpoints) and stays there.
//!
//! # Events (per step, drawn from the seed)
//!
//! - independent loss on every link; a burst (one directed link loses every
//!   frame for a run of ticks); one-way link cuts and partitions, starting and
//!   healing (they persist until healed);
//! - delay and reordering of planning frames (a base delay plus a jitter draw
//!   per copy, so copies overtake each other), and frames carried across steps
//!   (a copy arrives one to three steps late, at that step's measurement
//!   phase); duplication (a second copy of a frame);
//! - a vehicle reset: a fresh agent at step 0 for that id (configured afresh,
//!   its own state from the plant), with a fresh sealer and opener, listening;
//!   it rejoins (`Agent::rejoin`) by the runtime's rule
//!   (`firmware/src/runtime/routing.rs`, `rejoin_target`): authenticated frames of
//!   steps two or more ahead of its own, from a quorum of half its teammates
//!   rounded up, at or after the team's step. The harness rejoins only to the
//!   team's current step (a lockstep harness cannot run a vehicle one step behind
//!   its team) and the vehicle then senses and plans that step;
//! - a vehicle that dies for good;
//! - a vehicle that leaves the mission for good (its runtime's failsafe): it
//!   broadcasts its out notice (`msg::Out`, its state then) at every
//!   later step's measurement phase, hears nothing, and brakes to rest; a
//!   reset restarts it as it would a live one (fresh, it does not know it
//!   left, and rejoins while teammates that heard its notice hold it out);
//! - hostile frames, at the measurement phase or a planning tick: forged with
//!   another key (genuine frames re-sealed, and a done plan of all-out controls);
//!   replays of recorded genuine frames of earlier steps; frames of an earlier
//!   flight (the team key, another mission's digest, counters from the earlier
//!   clock); a teammate's frame of this flight sealed with another digest;
//!   byte-mutated, truncated and extended genuine frames; the receiver's own
//!   frames sent back; frames a teammate sealed that name the receiver as their
//!   sender; frames a teammate sealed with absurd steps (u32::MAX, beyond
//!   `MAX_REJOIN_STEPS` ahead, a past step's proposal or heartbeat); frames
//!   sealed with the team key by an id outside the team; and, genuine, a
//!   teammate's earlier message sealed again (a retransmission, new counter).
//!
//! # Checked after every step
//!
//! - **Separation**: for every pair of vehicles, live, dead or restarting, the
//!   closest approach over the step's flight (each moves in a straight line
//!   within a step: `segment_separation`, as `planner_safety.rs` measures it) is
//!   at least d_min - eps (2 m - 0.05 m, the planner's tolerance). Dead and
//!   restarting vehicles count: core plans around a silent teammate's stopping
//!   disc, which holds it braking to rest (`Planner::presume_failed`), and every
//!   plan is checked with any of its vehicles braking instead.
//! - **Liveness**: let S be a set of live vehicles whose links among themselves
//!   were perfect this step (every frame offered on them arrived at once: none
//!   lost, delayed or carried; duplicates and hostile frames allowed), every
//!   other vehicle silent to S (no member's opener took a message of it of
//!   this step or the one before, by any path, replays included: dead,
//!   restarting, cut off or lost; a vehicle out of the mission may send its
//!   notices, and one that restarted after leaving may be heard if every
//!   member of S holds it out, `Agent::teammates_out`), no member held out by
//!   another, and S a quorum of the team (more than half, or exactly half
//!   with vehicle 0: `planner::has_quorum`; a vehicle out counts as a member
//!   not in S). Once S has
//!   been that set for `LIVENESS_STEPS` steps in a row, every vehicle of S must
//!   fly an agreed plan: confirmed (`Planner::is_confirmed`) and flyable by it
//!   (`Proposal::flyable_by`, in flight), and not braking for a configuration
//!   mismatch. `LIVENESS_STEPS` = `LOST_AFTER` = 2: a vehicle outside S was heard
//!   at the step before the stretch at the latest, so it is presumed failed by
//!   every member of S from the stretch's second step on (age `LOST_AFTER`; the
//!   start states every agent is given count as heard at step 0, so no step
//!   before `LOST_AFTER` is held to it);
//!   members of S hear each other's measurements of every step of the stretch,
//!   so no plan lacks a state; a restarted vehicle joining S starts a new
//!   stretch. Two exemptions: a member that stood down for a silent teammate
//!   (`Agent::is_standing_down`, `Agent::blind_to`) that no member of S has
//!   witnessed since its restart (`Agent::unwitnessed`): nobody in S can tell
//!   where that teammate may be, so S brakes (a witness in S that fails to
//!   answer still fails the case); and a member whose braking path passes
//!   through a silent teammate's reach box (`Planner::is_pinned`), which
//!   brakes alone while the rest of S flies.
//! - **No state changed by a rejected frame**: for every frame an opener
//!   rejects, the opener's key, digest and replay windows are as before (its
//!   `Debug`, rejection counts aside), its counts grew by that one reason, and
//!   its mismatch mask changed only for an authenticated frame of another
//!   digest, by the sender's bit (seal.rs's documented exception: a frame newer
//!   than all accepted from that sender). For every
//!   message an agent refuses (`Err` with `AgentError::rejection`), the agent is
//!   bit for bit as before: its whole `Debug` (step, own and team states,
//!   particles and weights, the random stream, inbox, fused record, planner,
//!   memo) is compared with a clone taken before the call, so its next outputs
//!   (encoded messages included) are those of the clone. An agent error that is
//!   not a frame rejection fails the case. Frames that must be rejected (forged,
//!   mutated, another digest, echoes, a sender naming the receiver, absurd steps,
//!   replays of a frame this opener already took) fail the case if accepted.
//!
//! # Running
//!
//! `cargo test --release -p cosearch-tests --test protocol_fuzz` runs
//! `DEFAULT_CASES` cases per strategy; `COSEARCH_FUZZ_CASES=2000` runs more
//! (per strategy), `COSEARCH_FUZZ_BASE=<n>` another series of seeds, and
//! `COSEARCH_FUZZ_SEED=<seed>` replays one case (decimal or 0x hex), with
//! `COSEARCH_FUZZ_TRACE=1` printing every step of the shrunk case. Run with
//! `--nocapture` to see the tallies. Every case must pass: the constants
//! `NAV_FIX_AFTER_REJOIN` (true: the runtime's behaviour) and
//! `EXEMPT_CONFIG_MISMATCH_FROM_LIVENESS` (false) name the seeds that fail
//! without what they model.
//! `the_checks_catch_planted_faults` shows that each check can fail.

use cosearch_config::{paper, paper_agent_config};
use cosearch_core::agent::{Agent, AgentConfig, Strategy, MAX_REJOIN_STEPS};
use cosearch_core::msg::{Heartbeat, Measurement, Message, Out, ProposalWire};
use cosearch_core::planner::LOST_AFTER;
use cosearch_core::rng::stream_seed;
use cosearch_core::seal::{
    max_sealed_len, Opener, Reject, Rejections, Sealer, TeamKey, HEADER_LEN, TAG_LEN,
};
use cosearch_core::vehicle::{segment_separation, Dynamics, Kinematics};
use cosearch_core::{BearingSensor, Rng, Sensor, State};
use nalgebra::Vector2;
use std::collections::{BTreeMap, HashSet};
use std::fmt::Write as _;

// ---------------------------------------------------------------------------
// Parameters

/// Team capacity.
const V: usize = 4;
/// Particles.
const N: usize = 128;
/// MI bins (single and pair grids).
const Q: usize = 32;
/// MI memo slots.
const MEMO: usize = 128;
/// MI work floats: enough for every term on N particles and Q bins.
const WORK: usize = cosearch_tests::full_work(N, Q);

type FuzzAgent = Agent<BearingSensor, N, V, Q, Q, WORK, MEMO>;

/// Cases per strategy in the test command.
const DEFAULT_CASES: u64 = 64;
/// First seed of the default series (`COSEARCH_FUZZ_BASE` overrides it).
const DEFAULT_BASE: u64 = 0x00C0_5EA2;

/// Steps in a row S must have been the clean set before it must fly (see the
/// module docs): a vehicle silent from a stretch's first step is presumed failed
/// by its second.
const LIVENESS_STEPS: u32 = LOST_AFTER;

/// Counter units per planner tick: a sealer's first counter is the tick times
/// this (the runtime's 100 per ms), so a restarted sender resumes above what it
/// sent (no sender seals this many frames a tick).
const COUNTS_PER_TICK: u64 = 1000;
/// The flight's clock at its first tick; the earlier flight's frames carry
/// counters below it.
const FLIGHT_EPOCH_TICK: u64 = 1 << 24;

/// Whether a vehicle brakes while its opener's mismatch mask is set, as the
/// runtime does (`firmware/src/runtime/phases.rs`: `ConfigMismatch`).
const RUNTIME_BRAKES_ON_CONFIG_MISMATCH: bool = true;

/// Fixed: an authenticated frame of another configuration (a replayed frame of
/// an earlier flight needs no key) set the receiver's mismatch bit for the
/// sender it names, and the runtime brakes while a bit is set; now only a frame
/// newer than all accepted from that sender sets it (core-nostd/src/seal.rs).
/// A vehicle braking only for `OtherDigest` frames (the team key, another
/// configuration: a misconfigured teammate, whose frames must ground it) or
/// for senders its opener never accepted a frame from (an earlier flight's
/// frame cannot be told from a misconfigured teammate's first ones without a
/// clock: a known limit, `0xe2025a9b3d3abb3`) is always exempt; false holds
/// every other mismatch braking to liveness, as
/// the seeds that found the replay case show
/// (`COSEARCH_FUZZ_SEED=0xcb5dcaa68a97e7ac`, Pairwise; `0xdb80fa93bf56237`,
/// Single); true would exempt every vehicle that brakes for its mask.
const EXEMPT_CONFIG_MISMATCH_FROM_LIVENESS: bool = false;

/// Whether a rejoining vehicle takes its navigation fix, as the runtime does
/// (the step after a rejoin starts from the autopilot's fix); the harness's
/// fix is the plant's state. False flies a vehicle
/// without one: `Agent::rejoin` then brakes the model through every step
/// skipped since the agent's step (0 for a restarted computer), whereas the
/// state set at boot is only as old as the restart, so a vehicle that restarts
/// while moving plans from a state at rest while its plant still moves, and
/// collides (e.g. `COSEARCH_FUZZ_SEED=0x580c4c39da73e0f`, Pairwise: one
/// restart, vehicles 1.39 m apart; `0xae0bc5b875f239db`, Single).
const NAV_FIX_AFTER_REJOIN: bool = true;

/// The team key.
const KEY: [u8; 32] = *b"cosearch protocol fuzzer key...!";
/// The forger's key.
const FORGER_KEY: [u8; 32] = [0x5A; 32];

fn dynamics() -> Dynamics {
    paper::PARAMS.dynamics().unwrap()
}

fn sensor() -> BearingSensor {
    paper::PARAMS.sensor().unwrap()
}

fn d_min() -> f32 {
    paper::PARAMS.planner.d_min
}

fn eps() -> f32 {
    paper::PARAMS.planner.eps
}

/// Vehicle `id`'s configuration, small.
fn agent_config(id: usize, team: usize, strategy: Strategy, mission: u64) -> AgentConfig {
    AgentConfig {
        particles: N,
        bins: Q,
        pair_bins: Q,
        ..paper_agent_config(id, team, strategy, mission).unwrap()
    }
}

fn bit(i: usize) -> u32 {
    1 << i
}

/// Core's `planner::has_quorum` (private there): more than half the team, or
/// exactly half with vehicle 0.
fn has_quorum(n: usize, members: u32) -> bool {
    let live = members.count_ones() as usize;
    2 * live > n || (2 * live == n && members & 1 == 1)
}

// ---------------------------------------------------------------------------
// Cases

/// A hostile frame's kind.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Hostile {
    /// A genuine frame of this flight re-sealed with another key.
    Forged { pick: u32 },
    /// A done plan of all-out controls claiming `claim`, sealed with another key.
    ForgedPlan { claim: u8 },
    /// A recorded genuine frame of an earlier step, sent again.
    Replay { pick: u32 },
    /// A frame of an earlier flight (another mission's digest).
    EarlierFlight { pick: u32 },
    /// A frame of teammate `from` sealed now with another configuration's digest.
    OtherDigest { from: u8 },
    /// A genuine frame with bits flipped at a byte, truncated, or extended.
    Mutated { pick: u32, byte: u16, how: u8 },
    /// One of the receiver's own genuine frames sent back.
    Echo { pick: u32 },
    /// A frame teammate `from` sealed whose message names the receiver.
    ClaimsReceiver { from: u8 },
    /// A frame teammate `from` sealed with an absurd step.
    AbsurdStep { from: u8, kind: u8 },
    /// A frame sealed with the team key by an id outside the team.
    Outsider { id: u8 },
    /// A recorded message of a live teammate sealed again by it (a new counter:
    /// a retransmission), genuine.
    Resend { pick: u32 },
}

/// One event of a step.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Event {
    /// Every frame on every link lost with this probability, this step.
    Loss(f32),
    /// Link `from -> to` loses every frame for `len` ticks from `start` (tick 0:
    /// the measurement phase), this step.
    Burst {
        from: u8,
        to: u8,
        start: u8,
        len: u8,
    },
    /// Link `from -> to` cut until healed.
    Cut { from: u8, to: u8 },
    /// Link `from -> to` healed.
    Heal { from: u8, to: u8 },
    /// Every link between `side` (a mask) and the rest cut until healed.
    Partition { side: u8 },
    /// Every link healed.
    HealAll,
    /// Planning frames late by `base` ticks plus a jitter draw in `0..=jitter`.
    Delay { base: u8, jitter: u8 },
    /// Each copy of a frame carried, with probability `p`, 1 to `steps` steps later.
    Carry { p: f32, steps: u8 },
    /// Each copy of a frame duplicated with probability `p`.
    Duplicate(f32),
    /// Vehicle `id`'s computer restarts (a fresh agent, listening).
    Reset(u8),
    /// Vehicle `id` dies for good.
    Die(u8),
    /// Vehicle `id` leaves the mission for good and says so.
    Out(u8),
    /// A hostile frame to `to`, at tick `at` (0: the measurement phase).
    Hostile { to: u8, at: u8, what: Hostile },
}

/// A generated case: everything a run depends on.
#[derive(Debug, Clone)]
struct Case {
    seed: u64,
    team: usize,
    strategy: Strategy,
    target: [f32; 2],
    steps: Vec<Vec<Event>>,
}

impl Case {
    fn generate(seed: u64, strategy: Strategy) -> Self {
        let mut r = Rng::new(stream_seed(seed, 0xCA5E));
        let team = 3 + r.below(2) as usize;
        let len = 8 + r.below(5) as usize;
        let target = [r.uniform_in(10.0, 38.0), r.uniform_in(10.0, 38.0)];
        let id = |r: &mut Rng| r.below(team as u32) as u8;
        let link = |r: &mut Rng| {
            let from = r.below(team as u32) as u8;
            let to = (from + 1 + r.below(team as u32 - 1) as u8) % team as u8;
            (from, to)
        };
        let prob = |r: &mut Rng, lo: f32, hi: f32| {
            // Rounded to two decimals, so printed cases replay exactly.
            (r.uniform_in(lo, hi) * 100.0).round() / 100.0
        };
        let mut steps = Vec::with_capacity(len);
        let mut deaths = 0;
        // Departures draw from their own stream: the other events of a seed
        // are those they were before departures existed.
        let mut leave = Rng::new(stream_seed(seed, 0x0B7));
        // Stretches of chaos (1-4 steps) and calm (2-4 steps) in turn: a calm
        // stretch begins with every link healed, or with a clean two-way
        // partition, or with one vehicle's every outgoing link cut, and has no
        // impairments but duplication.
        let mut calm = r.uniform() < 0.5;
        let mut left = 0;
        for t in 0..len {
            let mut ev = Vec::new();
            if left == 0 {
                calm = !calm;
                left = if calm { 2 + r.below(3) } else { 1 + r.below(4) };
                if calm {
                    ev.push(Event::HealAll);
                    match r.below(10) {
                        0..=5 => {}
                        6..=7 => ev.push(Event::Partition {
                            side: (1 + r.below((1 << team) - 2)) as u8,
                        }),
                        _ => {
                            let k = id(&mut r);
                            for to in (0..team as u8).filter(|&to| to != k) {
                                ev.push(Event::Cut { from: k, to });
                            }
                        }
                    }
                }
            }
            left -= 1;
            if !calm {
                for _ in 0..1 + r.below(3) {
                    ev.push(match r.below(9) {
                        0 => Event::Loss(prob(&mut r, 0.05, 0.7)),
                        1 => {
                            let (from, to) = link(&mut r);
                            Event::Burst {
                                from,
                                to,
                                start: r.below(12) as u8,
                                len: 1 + r.below(30) as u8,
                            }
                        }
                        2 | 3 => {
                            let (from, to) = link(&mut r);
                            Event::Cut { from, to }
                        }
                        4 => {
                            let (from, to) = link(&mut r);
                            Event::Heal { from, to }
                        }
                        5 => Event::Partition {
                            side: (1 + r.below((1 << team) - 2)) as u8,
                        },
                        6 => Event::Delay {
                            base: r.below(4) as u8,
                            jitter: r.below(8) as u8,
                        },
                        7 => Event::Carry {
                            p: prob(&mut r, 0.1, 0.6),
                            steps: 1 + r.below(3) as u8,
                        },
                        _ => Event::Duplicate(prob(&mut r, 0.2, 1.0)),
                    });
                }
            }
            if r.uniform() < 0.25 {
                ev.push(Event::Duplicate(prob(&mut r, 0.2, 1.0)));
            }
            if t >= 1 && r.uniform() < 0.12 {
                ev.push(Event::Reset(id(&mut r)));
            }
            if t >= 1 && deaths + 2 < team && r.uniform() < 0.06 {
                deaths += 1;
                ev.push(Event::Die(id(&mut r)));
            }
            if t >= 1 && leave.uniform() < 0.06 {
                ev.push(Event::Out(leave.below(team as u32) as u8));
            }
            if r.uniform() < 0.7 {
                for _ in 0..1 + r.below(4) {
                    let what = match r.below(12) {
                        0 => Hostile::Forged { pick: r.next_u32() },
                        1 => Hostile::ForgedPlan { claim: id(&mut r) },
                        2 | 3 => Hostile::Replay { pick: r.next_u32() },
                        4 => Hostile::EarlierFlight { pick: r.next_u32() },
                        5 => Hostile::OtherDigest { from: id(&mut r) },
                        6 => Hostile::Mutated {
                            pick: r.next_u32(),
                            byte: r.below(200) as u16,
                            how: r.below(256) as u8,
                        },
                        7 => Hostile::Echo { pick: r.next_u32() },
                        8 => Hostile::ClaimsReceiver { from: id(&mut r) },
                        9 => Hostile::Outsider {
                            id: team as u8 + r.below(256 - team as u32) as u8,
                        },
                        10 => Hostile::Resend { pick: r.next_u32() },
                        _ => Hostile::AbsurdStep {
                            from: id(&mut r),
                            kind: r.below(6) as u8,
                        },
                    };
                    ev.push(Event::Hostile {
                        to: id(&mut r),
                        at: r.below(16) as u8,
                        what,
                    });
                }
            }
            steps.push(ev);
        }
        Self {
            seed,
            team,
            strategy,
            target,
            steps,
        }
    }

    fn events(&self) -> usize {
        self.steps.iter().map(Vec::len).sum()
    }

    /// The case as text: one line per step.
    fn describe(&self) -> String {
        let mut s = format!(
            "seed {:#x}, team {}, {:?}, target {:?}, {} steps:\n",
            self.seed,
            self.team,
            self.strategy,
            self.target,
            self.steps.len()
        );
        for (t, ev) in self.steps.iter().enumerate() {
            let _ = writeln!(s, "  step {t}: {ev:?}");
        }
        s
    }
}

// ---------------------------------------------------------------------------
// Failures

/// Which promise a case broke.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Kind {
    Separation,
    Liveness,
    /// A rejected frame changed an opener or an agent.
    RejectedChanged,
    /// A frame that must be rejected was accepted.
    Accepted,
    /// An agent call failed other than by rejecting a frame, or a panic.
    Error,
}

#[derive(Debug, Clone)]
struct Failure {
    kind: Kind,
    step: usize,
    message: String,
}

// ---------------------------------------------------------------------------
// The team

#[derive(Debug, Clone, Copy, PartialEq)]
enum Status {
    Live,
    /// Restarted and listening: the latest step a teammate was heard at, when
    /// two or more steps ahead of the fresh agent (the runtime's `ahead`).
    Down {
        ahead: [u32; V],
    },
    Dead,
    /// Left the mission (the runtime's failsafe): sends its notice, hears
    /// nothing, brakes to rest.
    Out,
}

struct Vehicle {
    agent: Box<FuzzAgent>,
    sealer: Sealer,
    opener: Opener<V>,
    /// (sender, counter) of every frame this opener took.
    taken: HashSet<(u8, u64)>,
    status: Status,
    /// Restarts so far.
    incarnation: u32,
    /// The plant: where the vehicle really is.
    truth: Kinematics,
    /// Sensor noise.
    noise: Rng,
    /// Messages held for a later phase (the runtime's hold queue).
    held: Vec<Message<V>>,
    /// Whether it flew an agreed plan this step.
    flew_plan: bool,
    /// Whether it held a flyable confirmed plan but braked for its opener's
    /// mismatch mask.
    braked_for_mismatch: bool,
    /// Whether its planner pinned it to braking this step
    /// (`Planner::is_pinned`).
    pinned: bool,
    /// This step: the teammates it stood down for (`Agent::is_standing_down`,
    /// `Agent::blind_to`), and those it had not witnessed since its restart
    /// (`Agent::unwitnessed`).
    blind: u32,
    unwitnessed: u32,
    /// Senders (bit per id) of the `OtherDigest` frames sent to it: frames with
    /// the team key of another configuration, a misconfigured teammate, for
    /// which braking is the runtime's designed answer.
    keyed_mismatch: u32,
    /// Senders (bit per id) its current opener has accepted a frame from.
    accepted: u32,
    /// Its out notice, once it left the mission.
    notice: Option<Message<V>>,
}

/// A genuine frame of this flight, as sealed.
#[derive(Clone)]
struct Recorded {
    step: u32,
    from: u8,
    /// The sender's restarts before it sealed this.
    incarnation: u32,
    msg: Message<V>,
    counter: u64,
    bytes: Vec<u8>,
}

/// A frame on its way to `to`.
#[derive(Clone)]
struct Frame {
    to: usize,
    bytes: Vec<u8>,
    /// What the receiver must do with it.
    expect: Expect,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Expect {
    /// Genuine (or a replay): anything.
    Any,
    /// Must be rejected (by the opener or the agent).
    Reject,
    /// A replay: rejected if the receiver's opener took it already.
    Replay { from: u8, counter: u64 },
    /// A proposal or heartbeat of step `step`: rejected unless the receiver's
    /// agent is at that step (a restarted one is at step 0 until it rejoins).
    Past { step: u32 },
}

/// The radio's state of one step.
#[derive(Debug, Clone, Copy, Default)]
struct StepRadio {
    loss: f32,
    duplicate: f32,
    delay: (u8, u8),
    carry: (f32, u8),
}

/// Tallies over the cases.
#[derive(Debug, Default, Clone)]
struct Tally {
    cases: u64,
    steps: u64,
    liveness_checked: u64,
    /// Vehicle-steps of clean sets exempt from liveness
    /// ([`EXEMPT_CONFIG_MISMATCH_FROM_LIVENESS`], and the steps below).
    exempt: u64,
    /// Clean steps braked because no member of S had witnessed a silent
    /// teammate since its restart.
    unknowable: u64,
    /// Vehicle-steps of clean sets exempt for a pin
    /// (`Planner::is_pinned`).
    pinned: u64,
    flew_plan: u64,
    vehicle_steps: u64,
    rejections: Rejections,
    agent_rejections: u64,
    resets: u64,
    rejoins: u64,
    deaths: u64,
    /// Vehicles that left the mission, and their notices offered.
    departures: u64,
    notices: u64,
    /// Vehicles that restarted after leaving.
    returns: u64,

    /// Queries a blind vehicle broadcast with its measurement, and the
    /// vehicle-steps it stood down.
    queries: u64,
    stand_downs: u64,
    hostile: u64,
    closest: f32,
    model_drift: f32,
}

struct Team<'c> {
    case: &'c Case,
    n: usize,
    vehicles: Vec<Vehicle>,
    dynamics: Dynamics,
    digest: u32,
    key: TeamKey,
    /// Directed cuts, `cut[from][to]`.
    cut: [[bool; V]; V],
    radio: StepRadio,
    /// Bursts of this step: (from, to, first tick, ticks).
    bursts: Vec<(usize, usize, u64, u64)>,
    /// Links (`[from][to]`) on which a frame offered this step was lost,
    /// delayed or carried to a later step.
    impaired: [[bool; V]; V],
    /// Links (`[from][to]`) on which `to`'s opener took a message of this step
    /// or the one before this step: `from` is not silent to `to` (its state of
    /// that step keeps it from being presumed failed).
    heard: [[bool; V]; V],
    draws: Rng,
    tick: u64,
    step: u32,
    history: Vec<Recorded>,
    earlier_flight: Vec<Vec<u8>>,
    /// Frames carried to a later step, by the step they arrive at.
    carried: BTreeMap<u32, Vec<Frame>>,
    /// The clean set of the last step and for how many steps in a row.
    clean: Option<(u32, u32)>,
    tally: Tally,
    trace: bool,
    sabotage: Sabotage,
    buf: Vec<u8>,
}

/// A fault planted in the harness, to show that each check can fail.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Sabotage {
    None,
    /// An agent's refusal is followed by a change of the agent.
    ChangeOnRefusal,
    /// An opener's rejection is followed by the opener forgetting its windows.
    ChangeOnOpenerReject,
    /// Frames that must be rejected bypass the opener.
    SkipOpener,
    /// Every live vehicle flies at the team's centre at full control.
    FlyAtEachOther,
    /// Every live vehicle brakes.
    AlwaysBrake,
}

/// The whole `Debug` text of `x` (compared whole, not hashed).
fn debug_of<T: std::fmt::Debug>(x: &T) -> String {
    format!("{x:?}")
}

/// An opener's state without its rejection counts and mismatch mask.
fn opener_core(o: &Opener<V>) -> String {
    let s = debug_of(o);
    match s.find(", rejected:") {
        Some(i) => s[..i].to_owned(),
        None => s,
    }
}

impl<'c> Team<'c> {
    fn new(case: &'c Case, trace: bool, sabotage: Sabotage) -> Self {
        let n = case.team;
        let key = TeamKey::new(&KEY);
        let digest = paper::PARAMS.team_digest(n, case.strategy, case.seed);
        let dynamics = dynamics();
        let mut vehicles: Vec<Vehicle> = (0..n)
            .map(|i| {
                let config = agent_config(i, n, case.strategy, case.seed);
                let agent = Box::new(FuzzAgent::new(&config, sensor()).unwrap());
                Vehicle {
                    truth: agent.kinematics(),
                    agent,
                    sealer: Sealer::new(key.clone(), i as u8, digest),
                    opener: Opener::new(key.clone(), i as u8, n, digest),
                    taken: HashSet::new(),
                    status: Status::Live,
                    incarnation: 0,
                    noise: Rng::new(stream_seed(case.seed, 0x5E00 + i as u64)),
                    held: Vec::new(),
                    flew_plan: false,
                    braked_for_mismatch: false,
                    pinned: false,
                    blind: 0,
                    unwitnessed: 0,
                    keyed_mismatch: 0,
                    accepted: 0,
                    notice: None,
                }
            })
            .collect();
        for i in 0..n {
            for j in (0..n).filter(|&j| j != i) {
                let start = vehicles[j].truth;
                vehicles[i].agent.set_peer(j, start).unwrap();
            }
        }
        let mut team = Self {
            case,
            n,
            vehicles,
            dynamics,
            digest,
            key,
            cut: [[false; V]; V],
            radio: StepRadio::default(),
            bursts: Vec::new(),
            impaired: [[false; V]; V],
            heard: [[false; V]; V],
            draws: Rng::new(stream_seed(case.seed, 0xD4A3)),
            tick: FLIGHT_EPOCH_TICK,
            step: 0,
            history: Vec::new(),
            earlier_flight: Vec::new(),
            carried: BTreeMap::new(),
            clean: None,
            tally: Tally {
                closest: f32::INFINITY,
                ..Tally::default()
            },
            trace,
            sabotage,
            buf: vec![0u8; max_sealed_len(V)],
        };
        team.earlier_flight = team.seal_earlier_flight();
        team
    }

    /// Genuine frames of an earlier flight of this team: the same key, another
    /// mission's digest, counters from that flight's clock (below this one's).
    fn seal_earlier_flight(&mut self) -> Vec<Vec<u8>> {
        let n = self.n;
        let old = paper::PARAMS.team_digest(n, self.case.strategy, self.case.seed ^ 0xF11E);
        let mut out = Vec::new();
        for i in 0..n {
            let mut s = Sealer::new(self.key.clone(), i as u8, old);
            let start = paper::STARTS[i];
            for step in 0..12u32 {
                let m = Message::<V>::Measurement(Measurement {
                    vehicle: i as u8,
                    step,
                    position: start,
                    velocity: [0.0, 0.0],
                    z: 0.5,
                });
                out.push(s.seal(&m, 5_000, &mut self.buf).unwrap().to_vec());
                let p = all_out_plan(i as u8, step, n);
                out.push(s.seal(&p, 5_000, &mut self.buf).unwrap().to_vec());
            }
        }
        out
    }

    fn log(&self, s: impl FnOnce() -> String) {
        if self.trace {
            eprintln!("[step {}] {}", self.step, s());
        }
    }

    fn fail(&self, kind: Kind, message: String) -> Failure {
        Failure {
            kind,
            step: self.step as usize,
            message,
        }
    }

    fn is_live(&self, i: usize) -> bool {
        self.vehicles[i].status == Status::Live
    }

    /// The live vehicles' ids.
    fn live(&self) -> Vec<usize> {
        (0..self.n).filter(|&i| self.is_live(i)).collect()
    }

    fn is_dead(&self, i: usize) -> bool {
        self.vehicles[i].status == Status::Dead
    }

    /// Whether vehicle `i` takes frames: not dead, not out of the mission.
    fn listens(&self, i: usize) -> bool {
        !matches!(self.vehicles[i].status, Status::Dead | Status::Out)
    }

    /// Seals `msg` as vehicle `from` and records it.
    fn seal(&mut self, from: usize, msg: &Message<V>) -> Vec<u8> {
        let floor = self.tick * COUNTS_PER_TICK;
        let v = &mut self.vehicles[from];
        let bytes = v.sealer.seal(msg, floor, &mut self.buf).unwrap().to_vec();
        self.history.push(Recorded {
            step: self.step,
            from: from as u8,
            msg: msg.clone(),
            counter: v.sealer.counter().unwrap(),
            incarnation: v.incarnation,
            bytes: bytes.clone(),
        });
        bytes
    }

    /// Whether link `from -> to` loses everything at `tick` of this step (0: the
    /// measurement phase, then planning ticks from 1).
    fn blocked(&self, from: usize, to: usize, tick: u64) -> bool {
        self.cut[from][to]
            || self.bursts.iter().any(|&(f, t, start, len)| {
                f == from && t == to && (start..start + len).contains(&tick)
            })
    }

    /// The copies of a frame from `from` that reach `to` at step tick `tick`: each
    /// with its extra delay in ticks, or `Err(steps)` when carried to a later step.
    fn offer(&mut self, from: usize, to: usize, tick: u64) -> Vec<Result<u64, u32>> {
        if !self.listens(to) {
            return Vec::new();
        }
        let copies = self.draw_copies(from, to, tick);
        if copies.is_empty() || copies.iter().any(|c| *c != Ok(0)) {
            self.impaired[from][to] = true;
        }
        copies
    }

    /// [`Self::offer`]'s draws.
    fn draw_copies(&mut self, from: usize, to: usize, tick: u64) -> Vec<Result<u64, u32>> {
        let lost = self.draws.uniform() < self.radio.loss;
        if self.blocked(from, to, tick) || lost {
            return Vec::new();
        }
        let copies = if self.draws.uniform() < self.radio.duplicate {
            2
        } else {
            1
        };
        (0..copies)
            .map(|_| {
                let (p, steps) = self.radio.carry;
                if p > 0.0 && self.draws.uniform() < p {
                    return Err(1 + self.draws.below(u32::from(steps.max(1))));
                }
                let (base, jitter) = self.radio.delay;
                let extra = if jitter > 0 {
                    self.draws.below(u32::from(jitter) + 1)
                } else {
                    0
                };
                Ok(u64::from(base) + u64::from(extra))
            })
            .collect()
    }

    fn carry(&mut self, steps: u32, frame: Frame) {
        self.carried
            .entry(self.step + steps)
            .or_default()
            .push(frame);
    }

    // ---- receiving

    /// Opens `frame` at its receiver and routes it (the runtime's routing).
    /// `planning`: whether the receiver's plan of this step has begun.
    fn deliver(&mut self, frame: Frame, planning: bool) -> Result<Vec<Message<V>>, Failure> {
        let to = frame.to;
        if !self.listens(to) {
            return Ok(Vec::new());
        }
        let must_reject = match frame.expect {
            Expect::Any => false,
            Expect::Reject => true,
            Expect::Replay { from, counter } => self.vehicles[to].taken.contains(&(from, counter)),
            Expect::Past { step } => self.vehicles[to].agent.step() != step,
        };
        let opened = if self.sabotage == Sabotage::SkipOpener && must_reject {
            // Sabotage: the frame's message as if the opener had taken it.
            let b = &frame.bytes;
            let body = b.get(HEADER_LEN..b.len().saturating_sub(TAG_LEN));
            match body.map(Message::<V>::decode) {
                Some(Ok(m)) => Some((m, u64::MAX)),
                _ => None,
            }
        } else {
            self.open_checked(to, &frame.bytes)?
        };
        let Some((msg, counter)) = opened else {
            return Ok(Vec::new());
        };
        if let Expect::Replay { from, counter: c } = frame.expect {
            if must_reject {
                return Err(self.fail(
                    Kind::Accepted,
                    format!("vehicle {to}'s opener took counter {c} of vehicle {from} twice"),
                ));
            }
        }
        self.vehicles[to].taken.insert((msg.sender(), counter));
        if msg.step().saturating_add(LOST_AFTER - 1) >= self.step {
            if let Some(h) = self.heard.get_mut(usize::from(msg.sender())) {
                h[to] = true;
            }
        }
        let agent_step = self.vehicles[to].agent.step();
        let from = usize::from(msg.sender());
        let v = &mut self.vehicles[to];
        if let Status::Down { ahead } = &mut v.status {
            // The runtime records a teammate two or more steps ahead and
            // refuses the frame (`route`).
            if msg.step() > agent_step.saturating_add(1) {
                let plausible = msg.step() - agent_step <= MAX_REJOIN_STEPS;
                if plausible && from < V {
                    ahead[from] = ahead[from].max(msg.step());
                }
                v.opener.record(Reject::Step);
                self.tally.rejections.record(Reject::Step);
                return Ok(Vec::new());
            }
        }
        // Held for later: a proposal of this step before the plan began, a
        // measurement of this step or earlier after fusion.
        let live = self.is_live(to);
        let hold = live
            && match &msg {
                Message::Proposal(p) => p.step == agent_step && !planning,
                Message::Measurement(m) => m.step <= agent_step && planning,
                Message::Heartbeat(_)
                | Message::Query(_)
                | Message::Sightings(_)
                | Message::Out(_) => false,
            };
        if hold {
            self.vehicles[to].held.push(msg);
            return Ok(Vec::new());
        }
        let out = self.give(to, &msg, must_reject)?;
        Ok(out.into_iter().collect())
    }

    /// Opens a frame at `to`: `Ok(None)` if the opener rejected it, after
    /// checking that the rejection changed nothing it may not.
    fn open_checked(
        &mut self,
        to: usize,
        bytes: &[u8],
    ) -> Result<Option<(Message<V>, u64)>, Failure> {
        let o = &mut self.vehicles[to].opener;
        let before = o.clone();
        match o.open(bytes) {
            Ok(x) => {
                self.vehicles[to].accepted |= bit(usize::from(x.0.sender()));
                Ok(Some(x))
            }
            Err(why) => {
                self.tally.rejections.record(why);
                if self.sabotage == Sabotage::ChangeOnOpenerReject && self.step >= 1 {
                    self.vehicles[to].opener.reset(self.digest);
                }
                let after = &self.vehicles[to].opener;
                let mut counts = *before.rejected();
                counts.record(why);
                // Another digest may set its sender's bit (only when newer than
                // all accepted from it, which liveness holds it to); nothing
                // else moves the mask.
                let mask = before.mismatched();
                let may = if why == Reject::Config {
                    mask | bit(usize::from(bytes[1]).min(31))
                } else {
                    mask
                };
                if opener_core(&before) != opener_core(after)
                    || *after.rejected() != counts
                    || (after.mismatched() != mask && after.mismatched() != may)
                {
                    return Err(self.fail(
                        Kind::RejectedChanged,
                        format!(
                            "vehicle {to}'s opener changed on a frame it rejected ({why}):\n  before {before:?}\n  after  {after:?}"
                        ),
                    ));
                }
                self.log(|| format!("vehicle {to} opener rejected: {why}"));
                Ok(None)
            }
        }
    }

    /// Gives `msg` to vehicle `to`'s agent; a refusal must change nothing.
    fn give(
        &mut self,
        to: usize,
        msg: &Message<V>,
        must_reject: bool,
    ) -> Result<Option<Message<V>>, Failure> {
        let tick = self.tick;
        let before = self.vehicles[to].agent.clone();
        match self.vehicles[to].agent.receive(msg, tick) {
            Ok(out) => {
                if must_reject {
                    return Err(self.fail(
                        Kind::Accepted,
                        format!("vehicle {to} took a frame it must reject: {msg:?}"),
                    ));
                }
                Ok(out)
            }
            Err(e) => {
                let Some(why) = e.rejection() else {
                    return Err(self.fail(
                        Kind::Error,
                        format!("vehicle {to} refused {msg:?} with {e:?}, not a frame rejection"),
                    ));
                };
                self.tally.agent_rejections += 1;
                self.tally.rejections.record(why);
                if self.sabotage == Sabotage::ChangeOnRefusal {
                    self.vehicles[to].agent.fuse();
                    let k = self.vehicles[to].agent.kinematics();
                    let nudged = Kinematics {
                        velocity: k.velocity * 0.5 + Vector2::new(0.25, 0.0),
                        ..k
                    };
                    let _ = self.vehicles[to].agent.set_kinematics(nudged);
                }
                let after = &self.vehicles[to].agent;
                if debug_of(&before) != debug_of(after) {
                    return Err(self.fail(
                        Kind::RejectedChanged,
                        format!(
                            "vehicle {to}'s agent changed on a message it refused ({e:?}): {msg:?}"
                        ),
                    ));
                }
                self.vehicles[to].opener.record(why);
                self.log(|| format!("vehicle {to} agent refused ({why}): {msg:?}"));
                Ok(None)
            }
        }
    }

    // ---- hostile frames

    /// The hostile frame of `what` for `to`, or `None` if there is nothing to
    /// build it from yet.
    fn hostile(&mut self, to: usize, what: Hostile) -> Option<Frame> {
        let n = self.n;
        let t = self.step;
        let pick =
            |xs: &[Recorded], k: u32| (!xs.is_empty()).then(|| xs[k as usize % xs.len()].clone());
        let frame = |bytes, expect| Some(Frame { to, bytes, expect });
        match what {
            Hostile::Forged { pick: k } => {
                let r = pick(&self.history, k)?;
                let mut s = Sealer::new(TeamKey::new(&FORGER_KEY), r.from, self.digest);
                let bytes = s.seal(&r.msg, r.counter, &mut self.buf).unwrap().to_vec();
                frame(bytes, Expect::Reject)
            }
            Hostile::ForgedPlan { claim } => {
                let mut s = Sealer::new(TeamKey::new(&FORGER_KEY), claim, self.digest);
                let p = all_out_plan(claim, t, n);
                let floor = (self.tick + 1) * COUNTS_PER_TICK;
                frame(
                    s.seal(&p, floor, &mut self.buf).unwrap().to_vec(),
                    Expect::Reject,
                )
            }
            Hostile::Replay { pick: k } => {
                let older: Vec<Recorded> = self
                    .history
                    .iter()
                    .filter(|r| r.step < t && usize::from(r.from) != to)
                    .cloned()
                    .collect();
                let r = pick(&older, k)?;
                frame(
                    r.bytes,
                    Expect::Replay {
                        from: r.from,
                        counter: r.counter,
                    },
                )
            }
            Hostile::EarlierFlight { pick: k } => {
                let xs = &self.earlier_flight;
                let bytes = xs[k as usize % xs.len()].clone();
                frame(bytes, Expect::Reject)
            }
            Hostile::OtherDigest { from } => {
                let other = paper::PARAMS.team_digest(n, Strategy::Pairwise, self.case.seed ^ 0xD1);
                let mut s = Sealer::new(
                    self.key.clone(),
                    from,
                    other ^ self.digest ^ other.rotate_left(1),
                );
                let m = Message::<V>::Heartbeat(Heartbeat {
                    vehicle: from,
                    step: t,
                });
                let floor = (self.tick + 1) * COUNTS_PER_TICK;
                frame(
                    s.seal(&m, floor, &mut self.buf).unwrap().to_vec(),
                    Expect::Reject,
                )
            }
            Hostile::Mutated { pick: k, byte, how } => {
                let r = pick(&self.history, k)?;
                let mut b = r.bytes;
                let at = usize::from(byte) % b.len();
                match how % 8 {
                    0 => b.truncate(at),
                    1 => b.push(how),
                    _ => b[at] ^= how.max(1),
                }
                frame(b, Expect::Reject)
            }
            Hostile::Echo { pick: k } => {
                let own: Vec<Recorded> = self
                    .history
                    .iter()
                    .filter(|r| usize::from(r.from) == to)
                    .cloned()
                    .collect();
                let r = pick(&own, k)?;
                frame(r.bytes, Expect::Reject)
            }
            Hostile::ClaimsReceiver { from } => {
                let from = usize::from(from);
                if from == to {
                    return None;
                }
                let m = Message::Heartbeat(Heartbeat {
                    vehicle: to as u8,
                    step: t,
                });
                let bytes = self.seal_unrecorded(from, &m);
                frame(bytes, Expect::Reject)
            }
            Hostile::Outsider { id } => {
                let mut s = Sealer::new(self.key.clone(), id, self.digest);
                let m = Message::<V>::Heartbeat(Heartbeat {
                    vehicle: id.min(V as u8 - 1),
                    step: t,
                });
                let floor = (self.tick + 1) * COUNTS_PER_TICK;
                frame(
                    s.seal(&m, floor, &mut self.buf).unwrap().to_vec(),
                    Expect::Reject,
                )
            }
            Hostile::Resend { pick: k } => {
                let mine: Vec<Recorded> = self
                    .history
                    .iter()
                    .filter(|r| {
                        let from = usize::from(r.from);
                        from != to
                            && self.is_live(from)
                            && r.incarnation == self.vehicles[from].incarnation
                    })
                    .cloned()
                    .collect();
                let r = pick(&mine, k)?;
                let bytes = self.seal(usize::from(r.from), &r.msg);
                frame(bytes, Expect::Any)
            }
            Hostile::AbsurdStep { from, kind } => {
                let from = usize::from(from);
                if from == to {
                    return None;
                }
                let f = from as u8;
                let far = t.saturating_add(MAX_REJOIN_STEPS + 1);
                let (m, expect) = match kind {
                    0 => (measurement(f, u32::MAX), Expect::Reject),
                    1 => (all_out_plan(f, u32::MAX, n), Expect::Reject),
                    2 => (
                        Message::Heartbeat(Heartbeat {
                            vehicle: f,
                            step: u32::MAX,
                        }),
                        Expect::Reject,
                    ),
                    3 => (measurement(f, far), Expect::Reject),
                    // A past step's proposal or heartbeat (none before step 1).
                    4 if t >= 1 => (all_out_plan(f, t - 1, n), Expect::Past { step: t - 1 }),
                    5 if t >= 1 => (
                        Message::Heartbeat(Heartbeat {
                            vehicle: f,
                            step: t - 1,
                        }),
                        Expect::Past { step: t - 1 },
                    ),
                    _ => (all_out_plan(f, far, n), Expect::Reject),
                };
                let bytes = self.seal_unrecorded(from, &m);
                frame(bytes, expect)
            }
        }
    }

    /// Seals `msg` with vehicle `from`'s sealer, not kept for replays (a frame
    /// no genuine vehicle would send).
    fn seal_unrecorded(&mut self, from: usize, msg: &Message<V>) -> Vec<u8> {
        let floor = self.tick * COUNTS_PER_TICK;
        self.vehicles[from]
            .sealer
            .seal(msg, floor, &mut self.buf)
            .unwrap()
            .to_vec()
    }

    // ---- one step

    fn apply_events(&mut self, events: &[Event]) -> Vec<(u64, Frame)> {
        self.radio = StepRadio::default();
        self.bursts.clear();
        self.impaired = [[false; V]; V];
        self.heard = [[false; V]; V];
        let n = self.n;
        let mut hostile = Vec::new();
        for &e in events {
            match e {
                Event::Loss(p) => self.radio.loss = p,
                Event::Burst {
                    from,
                    to,
                    start,
                    len,
                } => self.bursts.push((
                    usize::from(from),
                    usize::from(to),
                    u64::from(start),
                    u64::from(len),
                )),
                Event::Cut { from, to } => self.cut[usize::from(from)][usize::from(to)] = true,
                Event::Heal { from, to } => self.cut[usize::from(from)][usize::from(to)] = false,
                Event::Partition { side } => {
                    for a in 0..n {
                        for b in 0..n {
                            if (side >> a & 1) != (side >> b & 1) {
                                self.cut[a][b] = true;
                            }
                        }
                    }
                }
                Event::HealAll => self.cut = [[false; V]; V],
                Event::Delay { base, jitter } => self.radio.delay = (base, jitter),
                Event::Carry { p, steps } => self.radio.carry = (p, steps),
                Event::Duplicate(p) => self.radio.duplicate = p,
                Event::Reset(id) => self.reset(usize::from(id)),
                Event::Die(id) => {
                    let i = usize::from(id);
                    if !self.is_dead(i) {
                        self.tally.deaths += 1;
                        self.vehicles[i].status = Status::Dead;
                        self.vehicles[i].held.clear();
                        self.log(|| format!("vehicle {i} dies"));
                    }
                }
                Event::Out(id) => {
                    let i = usize::from(id);
                    if self.is_live(i) {
                        self.tally.departures += 1;
                        let v = &mut self.vehicles[i];
                        v.status = Status::Out;
                        v.held.clear();
                        // It leaves at the step's start: its state then.
                        let (p, w) = (v.truth.position, v.truth.velocity);
                        v.notice = Some(Message::Out(Out {
                            vehicle: id,
                            step: v.agent.step(),
                            state: [p[0], p[1], w[0], w[1]],
                            landing: false,
                        }));
                        self.log(|| format!("vehicle {i} leaves the mission"));
                    }
                }
                Event::Hostile { to, at, what } => {
                    if let (Hostile::OtherDigest { from }, Some(v)) =
                        (what, self.vehicles.get_mut(usize::from(to)))
                    {
                        v.keyed_mismatch |= bit(usize::from(from));
                    }
                    if let Some(f) = self.hostile(usize::from(to), what) {
                        self.tally.hostile += 1;
                        hostile.push((u64::from(at), f));
                    }
                }
            }
        }
        hostile
    }

    /// Vehicle `i`'s computer restarts: a fresh agent at step 0, its own state
    /// from the plant, a fresh sealer and opener; it listens.
    fn reset(&mut self, i: usize) {
        // A vehicle out of the mission may restart too: fresh, it does not
        // know it left, and rejoins while teammates still hold it out.
        let out = self.vehicles[i].status == Status::Out;
        if !(self.is_live(i) || out) {
            return;
        }
        self.vehicles[i].notice = None;
        self.tally.returns += u64::from(out);
        self.tally.resets += 1;
        let config = agent_config(i, self.n, self.case.strategy, self.case.seed);
        let v = &mut self.vehicles[i];
        v.agent.init(&config).unwrap();
        v.agent.set_kinematics(v.truth).unwrap();
        v.sealer = Sealer::new(self.key.clone(), i as u8, self.digest);
        v.opener = Opener::new(self.key.clone(), i as u8, self.n, self.digest);
        v.accepted = 0;
        v.taken.clear();
        v.held.clear();
        v.status = Status::Down { ahead: [0; V] };
        v.incarnation += 1;
        self.log(|| format!("vehicle {i} restarts"));
    }

    /// The runtime's `rejoin_target`: the latest step a quorum of teammates
    /// (half of them, rounded up) were heard at, two or more steps ahead.
    fn rejoin_target(&self, i: usize) -> Option<u32> {
        let Status::Down { ahead } = self.vehicles[i].status else {
            return None;
        };
        let quorum = (self.n - 1).div_ceil(2).max(1);
        let target = ahead
            .iter()
            .copied()
            .filter(|&c| ahead.iter().filter(|&&a| a >= c).count() >= quorum)
            .max()?;
        (target > self.vehicles[i].agent.step().saturating_add(1)).then_some(target)
    }

    /// Senses with vehicle `i` and broadcasts its measurement, and its query
    /// while it is blind to a silent teammate, at tick 0.
    fn sense_and_send(&mut self, i: usize) -> Result<Vec<Frame>, Failure> {
        let target = State::<2>::from(self.case.target);
        let v = &mut self.vehicles[i];
        let z = v
            .agent
            .sensor()
            .sample(&v.truth.position, &target, &mut v.noise);
        let m = v
            .agent
            .sense(z)
            .map_err(|e| self.fail(Kind::Error, format!("vehicle {i} sense: {e:?}")))?;
        let query = self.vehicles[i].agent.query();
        self.tally.queries += u64::from(query.is_some());
        let mut now = Vec::new();
        for msg in std::iter::once(Message::Measurement(m)).chain(query) {
            let bytes = self.seal(i, &msg);
            now.extend(self.broadcast_now(i, &bytes));
        }
        Ok(now)
    }

    /// Vehicle `i`'s frame offered to every teammate at tick 0: the copies due
    /// now (the later ones carried).
    fn broadcast_now(&mut self, i: usize, bytes: &[u8]) -> Vec<Frame> {
        let mut now = Vec::new();
        for to in (0..self.n).filter(|&j| j != i) {
            for copy in self.offer(i, to, 0) {
                let f = Frame {
                    to,
                    bytes: bytes.to_vec(),
                    expect: Expect::Any,
                };
                match copy {
                    Ok(_) => now.push(f),
                    Err(steps) => self.carry(steps, f),
                }
            }
        }
        now
    }

    fn run_step(&mut self, events: &[Event]) -> Result<(), Failure> {
        let n = self.n;
        let mut hostile = self.apply_events(events);
        hostile.sort_by_key(|h| h.0);
        let mut hostile = std::collections::VecDeque::from(hostile);
        for v in &mut self.vehicles {
            v.flew_plan = false;
            v.braked_for_mismatch = false;
            v.pinned = false;
        }
        let before: Vec<Kinematics> = self.vehicles.iter().map(|v| v.truth).collect();

        // 1-2. Sense and share; frames carried from earlier steps arrive first,
        // then held messages, then this step's.
        let mut now: Vec<Frame> = self.carried.remove(&self.step).unwrap_or_default();
        for i in self.live() {
            let held = std::mem::take(&mut self.vehicles[i].held);
            for m in held {
                self.give(i, &m, false)?;
            }
        }
        for i in self.live() {
            now.extend(self.sense_and_send(i)?);
        }
        for i in 0..n {
            if let (Status::Out, Some(m)) =
                (self.vehicles[i].status, self.vehicles[i].notice.clone())
            {
                self.tally.notices += 1;
                let bytes = self.seal(i, &m);
                now.extend(self.broadcast_now(i, &bytes));
            }
        }
        while hostile.front().is_some_and(|h| h.0 == 0) {
            now.push(hostile.pop_front().unwrap().1);
        }
        // Answers to queries go out with the first planning tick.
        let mut answers: Vec<(usize, Vec<u8>)> = Vec::new();
        for f in now {
            let to = f.to;
            for out in self.deliver(f, false)? {
                answers.push((to, self.seal(to, &out)));
            }
        }
        // A restarted vehicle that heard its team's step from a quorum jumps to it.
        for i in 0..n {
            if self.rejoin_target(i) == Some(self.step) {
                let v = &mut self.vehicles[i];
                let from = v.agent.step();
                v.agent
                    .rejoin(self.step)
                    .map_err(|e| self.fail(Kind::Error, format!("vehicle {i} rejoin: {e:?}")))?;
                if NAV_FIX_AFTER_REJOIN {
                    let truth = self.vehicles[i].truth;
                    self.vehicles[i].agent.set_kinematics(truth).map_err(|e| {
                        self.fail(Kind::Error, format!("vehicle {i} set_kinematics: {e:?}"))
                    })?;
                }
                self.vehicles[i].status = Status::Live;
                self.tally.rejoins += 1;
                let (model, truth) = (self.vehicles[i].agent.kinematics(), self.vehicles[i].truth);
                self.log(|| {
                    format!(
                        "vehicle {i} rejoins from step {from}: model {model:?}, plant {truth:?}"
                    )
                });
                for f in self.sense_and_send(i)? {
                    let to = f.to;
                    for out in self.deliver(f, false)? {
                        answers.push((to, self.seal(to, &out)));
                    }
                }
            }
        }
        // Collection waits for the answers to queries (the runtime's
        // `all_heard`): answers, and the answers they prompt, go out at once.
        for _ in 0..2 {
            let mut next = Vec::new();
            for (from, bytes) in std::mem::take(&mut answers) {
                for f in self.broadcast_now(from, &bytes) {
                    let to = f.to;
                    for out in self.deliver(f, false)? {
                        next.push((to, self.seal(to, &out)));
                    }
                }
            }
            answers = next;
        }
        // 3. Fuse.
        for i in self.live() {
            self.vehicles[i].agent.fuse();
        }
        // 4. Plan.
        self.plan(&mut hostile, answers)?;
        // 5. Act.
        let brake = |d: &Dynamics, k: &Kinematics| d.control_box(k).clamp(d.braking_control(k));
        let centre = self
            .vehicles
            .iter()
            .map(|v| v.truth.position)
            .sum::<Vector2<f32>>()
            / n as f32;
        for i in 0..n {
            let d = self.dynamics;
            let v = &mut self.vehicles[i];
            if v.status == Status::Live {
                let mismatch = RUNTIME_BRAKES_ON_CONFIG_MISMATCH && v.opener.mismatched() != 0;
                let mut u = v
                    .agent
                    .control()
                    .filter(|u| !mismatch && u.iter().all(|c| c.is_finite()))
                    .unwrap_or_else(|| v.agent.braking_control());
                let mut agreed = v.agent.flies_agreed_plan();
                match self.sabotage {
                    Sabotage::AlwaysBrake => {
                        u = v.agent.braking_control();
                        agreed = false;
                    }
                    Sabotage::FlyAtEachOther => {
                        // Full control towards the centre of the team.
                        let c = centre - v.truth.position;
                        u = c.map(|x| x.signum() * d.u_max());
                    }
                    _ => {}
                }
                v.flew_plan = !mismatch && agreed;
                v.braked_for_mismatch = mismatch && agreed;
                v.pinned = v.agent.planner().is_pinned();
                self.tally.stand_downs += u64::from(v.agent.is_standing_down());
                v.blind = if v.agent.is_standing_down() {
                    v.agent.blind_to()
                } else {
                    0
                };
                v.unwitnessed = v.agent.unwitnessed();
                if self.trace {
                    let pl = v.agent.planner();
                    eprintln!(
                        "[step {}] vehicle {i} flies {u:?} (agreed {agreed}, mismatch {mismatch}) from {:?} (model {:?}); team view {:?}, out {:#b}; latest {:?}",
                        self.step,
                        v.truth,
                        v.agent.kinematics(),
                        pl.staleness(),
                        v.agent.teammates_out(),
                        pl.latest().map(|p| (p.from, p.round, p.done, p.stale, p.lost, &p.controls[..self.n])),
                    );
                }
                v.agent.advance(u);
                v.truth = d.step(&v.truth, u);
                let drift = (v.agent.kinematics().position - v.truth.position).norm();
                self.tally.model_drift = self.tally.model_drift.max(drift);
            } else {
                v.truth = d.step(&v.truth, brake(&d, &v.truth));
            }
        }
        self.check_separation(&before)?;
        self.check_liveness()?;
        Ok(())
    }

    /// Algorithm 1 over the radio until every live vehicle is settled or the cap.
    fn plan(
        &mut self,
        hostile: &mut std::collections::VecDeque<(u64, Frame)>,
        answers: Vec<(usize, Vec<u8>)>,
    ) -> Result<(), Failure> {
        let n = self.n;
        let live = self.live();
        // Frames sent this tick, by sender.
        let mut air: Vec<(usize, Vec<u8>)> = answers;
        // (due tick, seq, frame)
        let mut in_flight: Vec<(u64, u64, Frame)> = Vec::new();
        let mut seq = 0u64;
        for &i in &live {
            let out = self.vehicles[i]
                .agent
                .plan(self.tick)
                .map_err(|e| self.fail(Kind::Error, format!("vehicle {i} plan: {e:?}")))?;
            if let Some(m) = out {
                air.push((i, self.seal(i, &m)));
            }
            let held = std::mem::take(&mut self.vehicles[i].held);
            for m in held {
                if let Some(out) = self.give(i, &m, false)? {
                    air.push((i, self.seal(i, &out)));
                }
            }
        }
        let p = &paper::PARAMS.planner;
        let (base, jitter) = self.radio.delay;
        let late = u64::from(base) + u64::from(jitter);
        let cap = u64::from(p.round_cap) * (n as u64 + 1) * (p.timeout_ticks + 1 + late) + 16;
        let start = self.tick;
        let settled = |t: &Self| {
            live.iter()
                .all(|&i| !t.is_live(i) || t.vehicles[i].agent.is_planned())
        };
        let mut step_tick = 0u64;
        while !settled(self) && self.tick - start < cap {
            self.tick += 1;
            step_tick += 1;
            for (from, bytes) in std::mem::take(&mut air) {
                for to in (0..n).filter(|&j| j != from) {
                    for copy in self.offer(from, to, step_tick) {
                        let f = Frame {
                            to,
                            bytes: bytes.clone(),
                            expect: Expect::Any,
                        };
                        match copy {
                            Ok(extra) => {
                                in_flight.push((step_tick + extra, seq, f));
                                seq += 1;
                            }
                            Err(steps) => self.carry(steps, f),
                        }
                    }
                }
            }
            in_flight.sort_by_key(|x| (x.0, x.1));
            let due = in_flight.partition_point(|x| x.0 <= step_tick);
            let mut now: Vec<Frame> = in_flight.drain(..due).map(|x| x.2).collect();
            while hostile.front().is_some_and(|h| h.0 <= step_tick) {
                now.push(hostile.pop_front().unwrap().1);
            }
            for f in now {
                let to = f.to;
                for out in self.deliver(f, true)? {
                    air.push((to, self.seal(to, &out)));
                }
            }
            for &i in &live {
                let out = self.vehicles[i]
                    .agent
                    .poll(self.tick)
                    .map_err(|e| self.fail(Kind::Error, format!("vehicle {i} poll: {e:?}")))?;
                if let Some(m) = out {
                    air.push((i, self.seal(i, &m)));
                }
            }
        }
        // Hostile frames not yet due arrive before the vehicles act.
        for (_, f) in std::mem::take(hostile) {
            self.deliver(f, true)?;
        }
        self.tick += 1;
        Ok(())
    }

    fn check_separation(&mut self, before: &[Kinematics]) -> Result<(), Failure> {
        let floor = d_min() - eps();
        for i in 0..self.n {
            for j in i + 1..self.n {
                let (a, b) = (&self.vehicles[i].truth, &self.vehicles[j].truth);
                let d = segment_separation(
                    before[i].position,
                    a.position,
                    before[j].position,
                    b.position,
                );
                self.tally.closest = self.tally.closest.min(d);
                if d < floor {
                    return Err(self.fail(
                        Kind::Separation,
                        format!(
                            "vehicles {i} ({:?}) and {j} ({:?}) {d:.3} m apart (floor {floor}): \
                             {:?} -> {:?} and {:?} -> {:?}",
                            self.vehicles[i].status,
                            self.vehicles[j].status,
                            before[i],
                            a,
                            before[j],
                            b
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    /// The clean set S of this step, if any (module docs).
    fn clean_set(&self) -> Option<u32> {
        let n = self.n;
        let live: Vec<usize> = (0..n).filter(|&i| self.is_live(i)).collect();
        (1u32..1 << n).find(|&s| {
            let inside = |i: usize| s & bit(i) != 0;
            // Held out of the mission by every member of S (it restarted
            // after leaving): planned around, never waited for.
            let out_to_s = |i: usize| {
                (0..n)
                    .filter(|&j| inside(j))
                    .all(|j| self.vehicles[j].agent.teammates_out() & bit(i) != 0)
            };
            live.iter().all(|&i| {
                inside(i) || !self.is_live(i) || out_to_s(i) || {
                    // A live vehicle outside S must be silent to S.
                    (0..n).filter(|&j| inside(j)).all(|j| !self.heard[i][j])
                }
            }) && (0..n).filter(|&i| inside(i)).all(|i| self.is_live(i))
                // No member is held out by another.
                && (0..n).filter(|&i| inside(i)).all(|i| {
                    (0..n)
                        .filter(|&j| inside(j))
                        .all(|j| self.vehicles[j].agent.teammates_out() & bit(i) == 0)
                })
                && (0..n).filter(|&i| inside(i)).all(|i| {
                    (0..n)
                        .filter(|&j| j != i && inside(j))
                        .all(|j| !self.impaired[i][j])
                })
                && has_quorum(n, s)
        })
    }

    fn check_liveness(&mut self) -> Result<(), Failure> {
        let s = self.clean_set();
        self.clean = match (s, self.clean) {
            (Some(s), Some((c, k))) if c == s => Some((s, k + 1)),
            (Some(s), _) => Some((s, 1)),
            (None, _) => None,
        };
        for i in self.live() {
            self.tally.vehicle_steps += 1;
            self.tally.flew_plan += u64::from(self.vehicles[i].flew_plan);
        }
        let Some((s, k)) = self.clean else {
            return Ok(());
        };
        // The start states set before step 0 count as heard at step 0.
        if k < LIVENESS_STEPS || self.step < LOST_AFTER {
            return Ok(());
        }
        self.tally.liveness_checked += 1;
        // A member that stood down for a silent teammate no member of S has
        // witnessed since its restart: nobody in S knows where that one may be,
        // so S brakes (and the others wait for the member standing down).
        let members = || (0..self.n).filter(move |&i| s & bit(i) != 0);
        let unknowable = members().any(|i| {
            let blind = self.vehicles[i].blind;
            (0..self.n).any(|k| {
                blind & bit(k) != 0
                    && members().all(|j| j == i || self.vehicles[j].unwitnessed & bit(k) != 0)
            })
        });
        if unknowable {
            self.tally.exempt += s.count_ones() as u64;
            self.tally.unknowable += 1;
            return Ok(());
        }
        for i in (0..self.n).filter(|&i| s & bit(i) != 0) {
            let v = &mut self.vehicles[i];
            // A bit no longer set needs no exemption later.
            v.keyed_mismatch &= v.opener.mismatched();
            // A sender never accepted: its first frames of another digest
            // cannot be told from an earlier flight's without a clock.
            let keyed = v.opener.mismatched() & !(v.keyed_mismatch | !v.accepted) == 0;
            if v.braked_for_mismatch && (keyed || EXEMPT_CONFIG_MISMATCH_FROM_LIVENESS) {
                self.tally.exempt += 1;
                continue;
            }
            if v.pinned {
                self.tally.exempt += 1;
                self.tally.pinned += 1;
                continue;
            }
            if !self.vehicles[i].flew_plan {
                let a = &self.vehicles[i].agent;
                return Err(self.fail(
                    Kind::Liveness,
                    format!(
                        "vehicle {i} braked in the {k}th clean step of team {s:#b}: settled {}, \
                         confirmed {}, latest {:?}, staleness {:?}, mismatch {:#b}",
                        a.is_planned(),
                        a.planner().is_confirmed(),
                        a.planner().latest(),
                        a.planner().staleness(),
                        self.vehicles[i].opener.mismatched()
                    ),
                ));
            }
        }
        Ok(())
    }
}

fn measurement(vehicle: u8, step: u32) -> Message<V> {
    Message::Measurement(Measurement {
        vehicle,
        step,
        position: [20.0, 20.0],
        velocity: [0.0, 0.0],
        z: 0.0,
    })
}

/// A done plan flying every vehicle at full control, from `from`.
fn all_out_plan(from: u8, step: u32, n: usize) -> Message<V> {
    Message::Proposal(ProposalWire {
        from,
        step,
        round: 1,
        beta: 1.0,
        done: true,
        controls: (0..n).map(|_| [1.0f32, 1.0]).collect(),
        reference: (0..n).map(|_| [1.0f32, 1.0]).collect(),
        state: [20.0, 20.0, 0.0, 0.0],
        stale: 0,
        lost: 0,
    })
}

// ---------------------------------------------------------------------------
// Running cases

/// Runs a case; `Err` at the first broken promise.
fn run(case: &Case, trace: bool) -> Result<Tally, Failure> {
    run_with(case, trace, Sabotage::None)
}

/// [`run`] with a planted fault.
fn run_with(case: &Case, trace: bool, sabotage: Sabotage) -> Result<Tally, Failure> {
    let out = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let mut team = Team::new(case, trace, sabotage);
        for events in &case.steps {
            team.run_step(events)?;
            team.tally.steps += 1;
            team.step += 1;
        }
        team.tally.cases = 1;
        Ok(team.tally)
    }));
    out.unwrap_or_else(|e| {
        let message = e
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| e.downcast_ref::<&str>().map(|s| (*s).to_owned()))
            .unwrap_or_default();
        Err(Failure {
            kind: Kind::Error,
            step: usize::MAX,
            message: format!("panic: {message}"),
        })
    })
}

/// The smallest case found that still fails with `kind`: later steps cut, then
/// events removed one at a time while it keeps failing so.
fn shrink(case: &Case, failure: &Failure) -> (Case, Failure) {
    let kind = failure.kind;
    let mut best = case.clone();
    let mut best_failure;
    if failure.step < best.steps.len() {
        best.steps.truncate(failure.step + 1);
    }
    let fails = |c: &Case| run(c, false).err().filter(|f| f.kind == kind);
    match fails(&best) {
        Some(f) => best_failure = f,
        None => return (case.clone(), failure.clone()),
    }
    loop {
        let mut progress = false;
        for t in (0..best.steps.len()).rev() {
            let mut k = 0;
            while k < best.steps[t].len() {
                let mut c = best.clone();
                c.steps[t].remove(k);
                if let Some(f) = fails(&c) {
                    best = c;
                    if f.step < best.steps.len() {
                        best.steps.truncate(f.step + 1);
                    }
                    best_failure = f;
                    progress = true;
                } else {
                    k += 1;
                }
                if t >= best.steps.len() {
                    break;
                }
            }
        }
        if !progress {
            break;
        }
    }
    (best, best_failure)
}

fn env_u64(name: &str) -> Option<u64> {
    let s = std::env::var(name).ok()?;
    let s = s.trim();
    let v = match s.strip_prefix("0x") {
        Some(hex) => u64::from_str_radix(hex, 16),
        None => s.parse(),
    };
    Some(v.unwrap_or_else(|_| panic!("{name}={s} is not a number")))
}

/// The seed of case `k` of the series starting at `base`.
fn case_seed(base: u64, k: u64) -> u64 {
    stream_seed(base, k)
}

/// Runs the fuzzer for `strategy`: the replayed case of `COSEARCH_FUZZ_SEED`,
/// or `COSEARCH_FUZZ_CASES` (else `DEFAULT_CASES`) cases of the series.
fn fuzz(strategy: Strategy, salt: u64) {
    // The word of the test's name that selects it.
    let filter = format!("{strategy:?}").to_lowercase();
    let started = std::time::Instant::now();
    let seeds: Vec<u64> = match env_u64("COSEARCH_FUZZ_SEED") {
        Some(seed) => vec![seed],
        None => {
            let cases = env_u64("COSEARCH_FUZZ_CASES").unwrap_or(DEFAULT_CASES);
            let base = env_u64("COSEARCH_FUZZ_BASE").unwrap_or(DEFAULT_BASE) ^ salt;
            (0..cases).map(|k| case_seed(base, k)).collect()
        }
    };
    // Traced: the shrunk case of a failure.
    let trace = std::env::var_os("COSEARCH_FUZZ_TRACE").is_some();
    let mut total = Tally {
        closest: f32::INFINITY,
        ..Tally::default()
    };
    for &seed in &seeds {
        let case = Case::generate(seed, strategy);
        match run(&case, false) {
            Ok(t) => {
                total.cases += t.cases;
                total.steps += t.steps;
                total.liveness_checked += t.liveness_checked;
                total.exempt += t.exempt;
                total.unknowable += t.unknowable;
                total.pinned += t.pinned;
                total.flew_plan += t.flew_plan;
                total.vehicle_steps += t.vehicle_steps;
                total.rejections.add(&t.rejections);
                total.agent_rejections += t.agent_rejections;
                total.resets += t.resets;
                total.rejoins += t.rejoins;
                total.deaths += t.deaths;
                total.departures += t.departures;
                total.notices += t.notices;
                total.returns += t.returns;
                total.queries += t.queries;
                total.stand_downs += t.stand_downs;
                total.hostile += t.hostile;
                total.closest = total.closest.min(t.closest);
                total.model_drift = total.model_drift.max(t.model_drift);
            }
            Err(f) => {
                let trace_small = trace;
                eprintln!(
                    "protocol_fuzz {strategy:?}: case {seed:#x} broke {:?} at step {}: {}\n{}",
                    f.kind,
                    f.step,
                    f.message,
                    case.describe()
                );
                let (small, sf) = shrink(&case, &f);
                if trace_small {
                    eprintln!("---- the shrunk case, traced:\n{}", small.describe());
                    let _ = run(&small, true);
                }
                panic!(
                    "protocol_fuzz {strategy:?}: case {seed:#x} broke {:?} (replay: \
                     COSEARCH_FUZZ_SEED={seed:#x} cargo test --release -p cosearch-tests \
                     --test protocol_fuzz {filter}); shrunk to {} of {} events, failing at \
                     step {}: {}\n{}",
                    f.kind,
                    small.events(),
                    case.events(),
                    sf.step,
                    sf.message,
                    small.describe()
                );
            }
        }
    }
    let reasons: Vec<String> = total
        .rejections
        .iter()
        .filter(|&(_, k)| k > 0)
        .map(|(r, k)| format!("{r} {k}"))
        .collect();
    eprintln!(
        "protocol_fuzz {strategy:?}: {} cases, {} steps in {:.1} s; closest pass {:.3} m; \
         liveness checked on {} steps ({} vehicle-steps exempt, {} of them pinned inside a lost teammate's reach; \
         {} steps blind to a teammate no one in S witnessed); \
         {} of {} vehicle-steps flew an agreed plan; \
         {} hostile frames; rejected: {} ({} by agents); {} resets, {} rejoins, {} deaths, {} departures ({} notices, {} restarted after), {} queries, \
         {} stand-downs; \
         largest model drift {:.3} m",
        total.cases,
        total.steps,
        started.elapsed().as_secs_f32(),
        total.closest,
        total.liveness_checked,
        total.exempt,
        total.pinned,
        total.unknowable,
        total.flew_plan,
        total.vehicle_steps,
        total.hostile,
        reasons.join(", "),
        total.agent_rejections,
        total.resets,
        total.rejoins,
        total.deaths,
        total.departures,
        total.notices,
        total.returns,
        total.queries,
        total.stand_downs,
        total.model_drift,
    );
    // The paths the series exists to exercise were exercised.
    if seeds.len() as u64 >= DEFAULT_CASES {
        assert!(
            total.departures > 0 && total.notices > 0,
            "no vehicle left the mission"
        );
    }
}

#[test]
fn the_single_strategy_keeps_its_promises_under_the_fuzzer() {
    fuzz(Strategy::Single, 0);
}

#[test]
fn the_pairwise_strategy_keeps_its_promises_under_the_fuzzer() {
    fuzz(Strategy::Pairwise, 0x9A12);
}

/// Each check can fail: a fault planted in the harness is caught, as the kind
/// of failure it must be, within a few cases of the default series.
#[test]
fn the_checks_catch_planted_faults() {
    for (sabotage, kind) in [
        (Sabotage::ChangeOnRefusal, Kind::RejectedChanged),
        (Sabotage::ChangeOnOpenerReject, Kind::RejectedChanged),
        (Sabotage::SkipOpener, Kind::Accepted),
        (Sabotage::FlyAtEachOther, Kind::Separation),
        (Sabotage::AlwaysBrake, Kind::Liveness),
    ] {
        let caught = (0..20).find_map(|k| {
            let case = Case::generate(case_seed(DEFAULT_BASE, k), Strategy::Single);
            run_with(&case, false, sabotage).err()
        });
        let f = caught.unwrap_or_else(|| panic!("{sabotage:?} was never caught"));
        assert_eq!(f.kind, kind, "{sabotage:?}: {}", f.message);
    }
}
