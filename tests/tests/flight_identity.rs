//! The host simulator and the flight missions fly the same mission from the same
//! seed: host-sim's world running the `paper-N-<strategy>` preset for the flight
//! mission's steps gives, step by step, the same estimate bits as
//! `cosearch_firmware::mission::fly` run natively. `scripts/firmware-missions.sh`
//! (in the test command) shows the native mission gives the same bits as the
//! Cortex-M4F image, the armv7 and the PXA255 builds under QEMU, so all five agree.
//!
//! `cosearch run --preset paper-4-pairwise` flies the flight images' seed, steps
//! and target, so it is the mission they fly.
//!
//! Both sides draw each agent's and each sensor's stream from core's
//! `rng::stream`, the bearing crosses the flight sensor's serial line bit for bit,
//! and fusion and Algorithm 1 do not depend on when a frame arrives.

use cosearch_config::paper;
use cosearch_core::agent::Strategy;
use cosearch_firmware::mission;
use cosearch_sim::scenario::{Scenario, StrategyName};
use cosearch_sim::world::run_mission;

/// Step estimates of the flight mission, as bits.
fn flight(team: usize, strategy: Strategy, seed: u64) -> Vec<[u32; 2]> {
    let mut agents: Vec<_> = (0..team)
        .map(|id| mission::build(id, team, strategy, seed).expect("agent"))
        .collect();
    let bus = mission::MissionBus::new();
    let mut bits = Vec::new();
    mission::fly(&mut agents, &bus, seed, paper::TARGET, |r| {
        bits.push(r.estimate.map(f32::to_bits));
    })
    .expect("the flight mission flies");
    bits
}

/// Step estimates of host-sim's world, as bits.
fn host(team: usize, strategy: StrategyName, seed: u64) -> Vec<[u32; 2]> {
    let name = format!("paper-{team}-{}", strategy.name());
    let mut s = Scenario::preset(&name).expect("preset");
    s.steps = paper::STEPS;
    let trace = run_mission(&s, seed, paper::TARGET).expect("host mission");
    trace
        .steps
        .iter()
        .map(|st| st.estimate.map(f32::to_bits))
        .collect()
}

#[test]
fn cosearch_run_flies_the_flight_images_seed() {
    let s = Scenario::preset("paper-4-pairwise").expect("preset");
    assert_eq!(s.seed, mission::SEED);
    assert_eq!(s.steps, paper::STEPS);
    assert_eq!(s.target.position, paper::TARGET);
}

#[test]
fn host_sim_flies_the_flight_mission_bit_for_bit() {
    for (team, core, sim, seed) in [
        (4, Strategy::Pairwise, StrategyName::Pairwise, mission::SEED),
        (4, Strategy::Pairwise, StrategyName::Pairwise, 1),
        (4, Strategy::Pairwise, StrategyName::Pairwise, 7),
        (2, Strategy::Single, StrategyName::Single, 3),
    ] {
        let (f, h) = (flight(team, core, seed), host(team, sim, seed));
        assert_eq!(f.len(), paper::STEPS as usize);
        assert_eq!(f, h, "{team} vehicles {sim:?}, seed {seed}");
    }
}
