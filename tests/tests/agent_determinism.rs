//! Determinism of a team driven through the `Agent` API, with every message sent over
//! the wire format (`Message::encode` -> bytes -> `Message::decode`).
//!
//! Three agents (N = 300 particles, Q = 64 bins, paper sensor and dynamics), all
//! seeded alike, fly a few steps toward a target at (30, 30): each step they sense,
//! broadcast their measurement and a heartbeat (heard by each agent in its own
//! shuffled order), fuse, plan (Algorithm 1, `Single`
//! and `Pairwise`) by exchanging proposals until all agree, and act.
//!
//! Asserted, for both strategies:
//! - after every step, all agents' filters are bit-identical (every state component
//!   and log-weight compared as bits), and the run resampled at least once, so the
//!   filters' random streams were exercised, not just the deterministic update;
//! - every agent fused every measurement of every step;
//! - every frame decodes to the message that was encoded (floats compared by bits)
//!   and fits `max_frame_len`;
//! - the same run twice gives the same bits, and the same run with messages passed
//!   in memory (no codec) and heard in other orders gives the same bits as over the
//!   wire: the codec is lossless and fusion does not depend on arrival order;
//! - seeded differently, agents' filters differ (the comparison can fail).

use cosearch_config::{paper, paper_agent_config};
use cosearch_core::agent::{Agent, AgentConfig, Strategy};
use cosearch_core::info::DEFAULT_WORK;
use cosearch_core::msg::{max_frame_len, Heartbeat, Message};
use cosearch_core::{BearingSensor, ParticleFilter, Rng, Sensor, State};
use nalgebra::Vector2;

const N: usize = 300;
const V: usize = 4;
const Q: usize = 64;
const TEAM: usize = 3;
const STEPS: u32 = 4;

type TestAgent<const MEMO: usize> = Agent<BearingSensor, N, V, Q, Q, DEFAULT_WORK, MEMO>;

/// A filter's exact bits: states and weights.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Bits {
    states: Vec<[u32; 2]>,
    weights: Vec<u32>,
}

impl Bits {
    fn of(f: &ParticleFilter<N>) -> Self {
        Self {
            states: f
                .states()
                .iter()
                .map(|s| [s[0].to_bits(), s[1].to_bits()])
                .collect(),
            weights: f.weights().iter().map(|w| w.to_bits()).collect(),
        }
    }
}

/// Everything a run produced, step by step.
#[derive(Debug, Clone, PartialEq)]
struct Trace {
    /// Per step, per agent: the filter after fusing.
    filters: Vec<Vec<Bits>>,
    /// Per step, per agent: the state after acting.
    kinematics: Vec<Vec<[u32; 4]>>,
    /// Whether any agent resampled during the run.
    resampled: bool,
    /// Frames sent.
    frames: usize,
}

/// Vehicle `id` of the paper's team, small, every vehicle's filter on one `seed`.
fn config(id: u8, strategy: Strategy, seed: u64) -> AgentConfig {
    AgentConfig {
        particles: N,
        bins: Q,
        pair_bins: Q,
        seed,
        ..paper_agent_config(id.into(), TEAM, strategy, seed).unwrap()
    }
}

/// The radio: over the wire, encode then decode (checking both); else pass through.
fn transmit(m: &Message<V>, wire: bool) -> Message<V> {
    if !wire {
        return m.clone();
    }
    let mut buf = [0u8; max_frame_len(V)];
    let frame = m
        .encode(&mut buf)
        .expect("every message fits max_frame_len");
    assert!(frame.len() <= max_frame_len(V));
    let back = Message::<V>::decode(frame).expect("a frame we encoded decodes");
    assert_eq!(
        cosearch_tests::message_bits(&back),
        cosearch_tests::message_bits(m),
        "codec round trip"
    );
    back
}

/// Flies `STEPS` steps over a perfect broadcast (measurements and heartbeats reach
/// each agent in an order shuffled by `order_seed`); returns the trace.
fn fly(strategy: Strategy, seeds: [u64; TEAM], wire: bool, order_seed: u64) -> Trace {
    fly_with_memo::<{ cosearch_core::agent::DEFAULT_MEMO }>(strategy, seeds, wire, order_seed)
}

/// [`fly`] with agents whose MI memo holds `MEMO` entries.
fn fly_with_memo<const MEMO: usize>(
    strategy: Strategy,
    seeds: [u64; TEAM],
    wire: bool,
    order_seed: u64,
) -> Trace {
    let sensor = paper::PARAMS.sensor().unwrap();
    let mut agents: Vec<Box<TestAgent<MEMO>>> = (0..TEAM)
        .map(|i| {
            Box::new(
                TestAgent::<MEMO>::new(&config(i as u8, strategy, seeds[i]), sensor.clone())
                    .unwrap(),
            )
        })
        .collect();
    let target = State::<2>::new(30.0, 30.0);
    let mut world = Rng::new(99);
    let mut order = Rng::new(order_seed);
    let mut tick = 0u64;
    let mut trace = Trace {
        filters: Vec::new(),
        kinematics: Vec::new(),
        resampled: false,
        frames: 0,
    };
    let send = |m: &Message<V>, frames: &mut usize| {
        *frames += 1;
        transmit(m, wire)
    };
    for step in 0..STEPS {
        // Sense and share.
        let mut air: Vec<Message<V>> = Vec::new();
        for a in agents.iter_mut() {
            let z = a
                .sensor()
                .sample(&a.kinematics().position, &target, &mut world);
            air.push(send(
                &Message::Measurement(a.sense(z).unwrap()),
                &mut trace.frames,
            ));
            let beat = Message::Heartbeat(Heartbeat {
                vehicle: a.id() as u8,
                step,
            });
            air.push(send(&beat, &mut trace.frames));
        }
        // Fuse; each agent hears the others' messages in its own random order.
        let mut filters = Vec::new();
        for a in agents.iter_mut() {
            let mut heard: Vec<&Message<V>> = air
                .iter()
                .filter(|m| usize::from(m.sender()) != a.id())
                .collect();
            for k in (1..heard.len()).rev() {
                heard.swap(k, order.below(k as u32 + 1) as usize);
            }
            for m in heard {
                assert_eq!(a.receive(m, tick).unwrap(), None);
            }
            let report = a.fuse();
            assert_eq!(
                (report.fused, report.rejected),
                (TEAM as u8, 0),
                "step {step}: agent {} fuses every measurement",
                a.id()
            );
            trace.resampled |= report.resampled;
            filters.push(Bits::of(a.filter()));
        }
        trace.filters.push(filters);
        // Plan.
        let mut air: Vec<Message<V>> = Vec::new();
        for a in agents.iter_mut() {
            if let Some(m) = a.plan(tick).unwrap() {
                air.push(send(&m, &mut trace.frames));
            }
        }
        while !agents.iter().all(|a| a.is_planned()) {
            tick += 1;
            assert!(tick < 10_000, "planning never finished");
            for m in std::mem::take(&mut air) {
                for a in agents
                    .iter_mut()
                    .filter(|a| a.id() != usize::from(m.sender()))
                {
                    if let Some(out) = a.receive(&m, tick).unwrap() {
                        air.push(send(&out, &mut trace.frames));
                    }
                }
            }
            for a in agents.iter_mut() {
                if let Some(out) = a.poll(tick).unwrap() {
                    air.push(send(&out, &mut trace.frames));
                }
            }
        }
        // Act.
        let controls: Vec<Vector2<f32>> = agents.iter().map(|a| a.control().unwrap()).collect();
        let mut ks = Vec::new();
        for (a, u) in agents.iter_mut().zip(controls) {
            let k = a.advance(u);
            ks.push([
                k.position[0].to_bits(),
                k.position[1].to_bits(),
                k.velocity[0].to_bits(),
                k.velocity[1].to_bits(),
            ]);
        }
        trace.kinematics.push(ks);
        tick += 1;
    }
    trace
}

fn check_strategy(strategy: Strategy) {
    let trace = fly(strategy, [7; TEAM], true, 1);
    for (step, filters) in trace.filters.iter().enumerate() {
        for (i, f) in filters.iter().enumerate().skip(1) {
            assert!(
                *f == filters[0],
                "{strategy:?}, step {step}: agent {i}'s filter differs from agent 0's"
            );
        }
    }
    assert!(
        trace.resampled,
        "{strategy:?}: no agent resampled in {STEPS} steps; the test does not reach the RNG"
    );
    // The team moved (the plan did something) and stays reproducible.
    assert_ne!(trace.kinematics[0], trace.kinematics[STEPS as usize - 1]);
    let again = fly(strategy, [7; TEAM], true, 1);
    assert!(again == trace, "{strategy:?}: the same run twice differs");
    // In memory, and with the measurements arriving in other orders: same bits.
    let in_memory = fly(strategy, [7; TEAM], false, 2);
    assert!(
        in_memory.filters == trace.filters && in_memory.kinematics == trace.kinematics,
        "{strategy:?}: the run over the wire differs from the one in memory"
    );
    eprintln!(
        "{strategy:?}: {TEAM} agents, {STEPS} steps, {} frames over the wire, bit-identical",
        trace.frames
    );
}

#[test]
fn single_strategy_agents_seeded_alike_keep_bit_identical_filters() {
    check_strategy(Strategy::Single);
}

#[test]
fn pairwise_strategy_agents_seeded_alike_keep_bit_identical_filters() {
    check_strategy(Strategy::Pairwise);
}

#[test]
fn agents_seeded_differently_have_different_filters() {
    let trace = fly(Strategy::Single, [7, 8, 9], true, 1);
    for filters in &trace.filters {
        assert!(filters[0] != filters[1] && filters[1] != filters[2]);
    }
}

#[test]
fn the_mi_memo_changes_no_bit_even_when_it_overflows() {
    // An 8-entry memo evicts constantly; a 4096-entry one almost never: both must
    // fly exactly the run of the default memo (the memo only saves recomputation).
    for strategy in [Strategy::Single, Strategy::Pairwise] {
        let reference = fly(strategy, [7; TEAM], true, 1);
        let tiny = fly_with_memo::<8>(strategy, [7; TEAM], true, 1);
        let big = fly_with_memo::<4096>(strategy, [7; TEAM], true, 1);
        assert!(
            tiny == reference,
            "{strategy:?}: an 8-entry memo changed the run"
        );
        assert!(
            big == reference,
            "{strategy:?}: a 4096-entry memo changed the run"
        );
    }
}
