//! The consistency monitor on the faults it is for (`Scenario::monitor_cases`:
//! every sensor stuck from step 2, one sensor off by 0.3 rad, a prior 18 m
//! from the target), each flown on the same seeds against the single run's
//! target (30, 30) with the monitor off and on, as the presets fly them.
//!
//! Asserted over the runs of each case: a stuck team and a wrong prior, with
//! the monitor off, end confidently wrong (P(D) >= 0.9 at the last step with
//! the target outside D) in most runs, so the cases test something; with it
//! on, at most one run does, the monitor saw the fault in every run (all four
//! sensors stuck, a widening), and after a wrong prior most runs still
//! localize the target. A biased sensor: with the monitor on, fewer runs end
//! confidently wrong than with it off, and the monitor acted in every run
//! (which sender it sets aside is not always the biased one: see
//! docs/ARCHITECTURE.md, "The consistency monitor"). A quiet monitor changes
//! nothing: a fault-free mission flies the same bits with it on and off, and
//! it never acts there.

use cosearch_sim::batch::{run_seed, run_target};
use cosearch_sim::scenario::Scenario;
use cosearch_sim::summary::MissionSummary;
use cosearch_sim::world::run_mission;

const RUNS: u64 = 6;

fn smaller(mut s: Scenario) -> Scenario {
    s.filter.particles = 300;
    s.mi.bins = 64;
    s.mi.pair_bins = 32;
    s
}

/// The summaries of `RUNS` seeds of `s` with the monitor `on` or off.
fn fly(s: &Scenario, on: bool) -> Vec<MissionSummary> {
    let mut s = s.clone();
    s.filter.monitor = on;
    (0..RUNS)
        .map(|r| {
            let seed = run_seed(s.seed, r);
            let t = run_mission(&s, seed, s.target.position).expect("mission");
            MissionSummary::of(&t, &s.localization, s.dt)
        })
        .collect()
}

fn count(runs: &[MissionSummary], it: impl Fn(&MissionSummary) -> bool) -> usize {
    runs.iter().filter(|r| it(r)).count()
}

#[test]
fn the_monitor_keeps_a_faulty_team_from_claiming_a_wrong_target() {
    let cases = Scenario::monitor_cases().expect("cases");
    assert_eq!(cases.len(), 3);
    let most = |k: usize| 2 * k > RUNS as usize;
    for (name, s) in cases {
        let off = fly(&s, false);
        let on = fly(&s, true);
        let wrong_off = count(&off, |r| r.wrongly_localized_at_end);
        let wrong_on = count(&on, |r| r.wrongly_localized_at_end);
        let localized_on = count(&on, |r| r.time_to_localize.is_some());
        eprintln!(
            "{name}: confidently wrong in {wrong_off} of {RUNS} runs with the monitor off, \
             {wrong_on} with it on; localized {} / {localized_on}",
            count(&off, |r| r.time_to_localize.is_some()),
        );
        let acted = |r: &MissionSummary| {
            r.widenings > 0 || !r.stuck_vehicles.is_empty() || !r.suspect_vehicles.is_empty()
        };
        assert_eq!(count(&off, acted), 0, "{name}: the monitor was off");
        if name.contains("stuck") || name.contains("prior") {
            assert!(most(wrong_off), "{name}: the fault must matter");
            assert!(wrong_on <= 1, "{name}: {wrong_on} runs confidently wrong");
            let saw = |r: &MissionSummary| {
                if name.contains("stuck") {
                    r.stuck_vehicles == [0, 1, 2, 3]
                } else {
                    r.widenings > 0
                }
            };
            assert_eq!(
                count(&on, saw),
                RUNS as usize,
                "{name}: the monitor missed it"
            );
            if name.contains("prior") {
                assert!(
                    most(localized_on),
                    "{name}: recovered in {localized_on} runs"
                );
            }
        } else {
            assert!(
                wrong_on < wrong_off,
                "{name}: {wrong_on} against {wrong_off}"
            );
            assert_eq!(
                count(&on, acted),
                RUNS as usize,
                "{name}: the monitor missed it"
            );
        }
    }
}

#[test]
fn a_quiet_monitor_flies_the_same_bits_and_never_acts_without_faults() {
    for preset in ["paper-2-single", "paper-4-pairwise"] {
        let mut s = smaller(Scenario::preset(preset).expect("preset"));
        for r in 0..RUNS {
            let seed = run_seed(s.seed, r);
            let target = run_target(&s, seed);
            // Batch targets here, the single run's in the faults above.
            s.filter.monitor = true;
            let on = run_mission(&s, seed, target).expect("mission");
            s.filter.monitor = false;
            let off = run_mission(&s, seed, target).expect("mission");
            assert!(on.steps.iter().all(|st| st.consistent
                && st.stuck.is_empty()
                && st.suspect.is_empty()
                && st.widenings == 0));
            assert_eq!(on, off, "{preset} seed {seed}");
        }
    }
}
