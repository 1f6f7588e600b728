//! Range-only missions (`presets/range.toml`): "no return" is negative
//! information and no signal, and a team finds the target with it.
//!
//! Asserted on six seeded missions of `range-2-pairwise` and of
//! `range-2-lawnmower` against random targets (the batch's draws), 60 steps
//! of 1 s: a step has a signal exactly when some vehicle's reading is a
//! return (below the maximum range), and the summary's time to the first
//! signal is that step's; every pairwise run gets within 1 m of the target;
//! the pairwise team gets there sooner on average than the lawnmower
//! (summed over the runs, a run that never does counted at 60 s); the
//! vehicles keep their separation.

use cosearch_sim::batch::{run_seed, run_target};
use cosearch_sim::scenario::Scenario;
use cosearch_sim::summary::MissionSummary;
use cosearch_sim::world::run_mission;

const RUNS: u64 = 6;
const STEPS: u32 = 60;

fn fly(preset: &str) -> Vec<MissionSummary> {
    let mut s = Scenario::preset(preset).expect("preset");
    s.steps = STEPS;
    let max_range = s.sensor.range.expect("a range sensor").max_range;
    (0..RUNS)
        .map(|r| {
            let seed = run_seed(s.seed, r);
            let target = run_target(&s, seed);
            let t = run_mission(&s, seed, target).expect("mission");
            for st in &t.steps {
                let any_return = st
                    .measurements
                    .iter()
                    .any(|m| m.z.is_some_and(|z| z < max_range));
                assert_eq!(
                    st.signal, any_return,
                    "{preset} seed {seed} step {}",
                    st.step
                );
                assert!(
                    st.min_separation_m >= s.planner.d_min - 1e-3,
                    "{preset}: {st:?}"
                );
            }
            let first = t
                .steps
                .iter()
                .find(|st| st.signal)
                .map(|st| st.step as f32 * s.dt);
            let summary = MissionSummary::of(&t, &s.localization, s.dt);
            assert_eq!(summary.time_to_first_signal_s, first);
            summary
        })
        .collect()
}

#[test]
fn a_range_team_finds_the_target_and_no_return_is_no_signal() {
    let pairwise = fly("range-2-pairwise");
    let lawnmower = fly("range-2-lawnmower");
    let time = |runs: &[MissionSummary]| -> f32 {
        runs.iter()
            .map(|r| r.time_to_1m_s.unwrap_or(STEPS as f32))
            .sum()
    };
    eprintln!(
        "time to 1 m, summed over {RUNS} runs: pairwise {} s, lawnmower {} s",
        time(&pairwise),
        time(&lawnmower)
    );
    for r in &pairwise {
        assert!(r.time_to_1m_s.is_some(), "{r:?}");
    }
    assert!(time(&pairwise) < time(&lawnmower));
}
