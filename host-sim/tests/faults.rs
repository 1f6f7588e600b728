//! The `faults-4-pairwise` preset (25% radio loss, a vehicle failing at step 7, a
//! stuck sensor, missing, NaN and infinite readings) and a 50% radio loss, on a
//! small batch (fewer particles, coarser grids than the preset).
//!
//! Asserted: no run panics or errs; no NaN or infinity appears in any trace's
//! state, estimate, entropy, error or P(D); every fault kind is injected; and the
//! smallest separation of live vehicles at the end of every step of every run is
//! at least d_min - eps. The same holds for `paper-4-pairwise` (small) with one
//! one-way link cut from a step on, over 300 runs.

use cosearch_sim::batch::{run_seed, run_target};
use cosearch_sim::scenario::{Outage, Scenario, FAULTS_PRESET};
use cosearch_sim::world::{run_mission, SensorFault, Trace};

const RUNS: u64 = 8;

fn smaller(mut s: Scenario) -> Scenario {
    s.filter.particles = 300;
    s.mi.bins = 64;
    s.mi.pair_bins = 32;
    s
}

fn finite(xs: &[[f32; 2]]) -> bool {
    xs.iter().flatten().all(|x| x.is_finite())
}

/// Checks one trace; returns the fault kinds it saw.
fn check(s: &Scenario, t: &Trace) -> Vec<SensorFault> {
    let floor = s.planner.d_min - s.planner.eps;
    let mut seen = Vec::new();
    for st in &t.steps {
        let at = format!("{} seed {} step {}", s.name, t.seed, st.step);
        assert!(
            finite(&st.positions) && finite(&st.velocities),
            "{at}: state"
        );
        assert!(finite(&st.controls), "{at}: controls");
        assert!(finite(&[st.estimate]), "{at}: estimate");
        assert!(
            st.entropy_nats.is_finite() && st.error_m.is_finite(),
            "{at}"
        );
        assert!((0.0..=1.0).contains(&st.p_in_d), "{at}: P(D) {}", st.p_in_d);
        assert!(
            st.min_separation_m >= floor,
            "{at}: live vehicles {} m apart",
            st.min_separation_m
        );
        for m in &st.measurements {
            assert!(m.z.is_none_or(f32::is_finite), "{at}: a recorded bearing");
            seen.extend(m.fault);
        }
    }
    seen
}

#[test]
fn the_faults_preset_keeps_every_run_finite_and_apart() {
    let s = smaller(Scenario::preset(FAULTS_PRESET).unwrap());
    let mut seen = Vec::new();
    let mut localized = 0;
    for r in 0..RUNS {
        let seed = run_seed(s.seed, r);
        let t = run_mission(&s, seed, run_target(&s, seed)).unwrap();
        seen.extend(check(&s, &t));
        let last = t.steps.last().unwrap();
        assert!(!last.alive[3], "vehicle 3 failed at step 7");
        localized += usize::from(last.p_in_d >= s.localization.p_threshold);
    }
    for kind in [
        SensorFault::Dropout,
        SensorFault::Nan,
        SensorFault::Inf,
        SensorFault::Stuck,
    ] {
        assert!(seen.contains(&kind), "no {kind:?} injected");
    }
    eprintln!("{FAULTS_PRESET} (smaller): localized in {localized} of {RUNS} runs");
}

#[test]
fn half_the_radio_lost_keeps_every_run_apart() {
    let mut s = smaller(Scenario::preset("paper-4-pairwise").unwrap());
    s.radio.loss = 0.5;
    for r in 0..RUNS {
        let seed = run_seed(s.seed, r);
        let t = run_mission(&s, seed, run_target(&s, seed)).unwrap();
        check(&s, &t);
    }
}

/// Every frame from vehicle 1 to vehicle 0 lost from step `cut` on, all else
/// perfect: vehicle 0 presumes 1 failed and plans around its last state; the
/// others hear 1 and must not confirm that plan, so 0 never flies it.
#[test]
fn a_one_way_link_keeps_every_run_apart() {
    let base = smaller(Scenario::preset("paper-4-pairwise").unwrap());
    let floor = base.planner.d_min - base.planner.eps;
    let mut closest = f32::INFINITY;
    for cut in 2..=6 {
        let mut s = base.clone();
        s.radio.outages.push(Outage {
            from: 1,
            to: 0,
            start_step: cut,
            end_step: None,
        });
        for seed in 1..=60 {
            let t = run_mission(&s, seed, run_target(&s, seed)).unwrap();
            check(&s, &t);
            for st in &t.steps {
                closest = closest.min(st.min_separation_m);
            }
        }
    }
    eprintln!("one-way link 1 -> 0 from steps 2-6, seeds 1-60: closest {closest:.3} m");
    assert!(closest >= floor);
}
