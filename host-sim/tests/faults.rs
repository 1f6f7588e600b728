//! The `faults-4-pairwise` preset (25% radio loss, a vehicle failing at step 7, a
//! stuck sensor, missing, NaN and infinite readings) and a 50% radio loss, on a
//! small batch (fewer particles, coarser grids than the preset).
//!
//! Asserted: no run panics or errs; no NaN or infinity appears in any trace's
//! state, estimate, entropy, error or P(D); every fault kind is injected; and the
//! smallest separation of live vehicles at the end of every step of every run is
//! at least d_min - eps. The same holds for `paper-4-pairwise` (small) with one
//! one-way link cut from a step on, over 300 runs; and forged, replayed and
//! duplicated frames on a perfect radio are all rejected, by reason, leaving every
//! mission bit for bit as without them. The separation also holds under bursts
//! of loss, late and reordered planning frames, and impairments on a schedule
//! of phases (the documented `radio-bursts`, `radio-plan-delay` and
//! `radio-scheduled` scenarios, small, and harsher variants of each).

use cosearch_sim::batch::{run_seed, run_target};
use cosearch_sim::scenario::{
    Burst, Failure, Outage, Phase, RadioSpec, Restart, Scenario, FAULTS_PRESET,
};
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

/// Flies `s` on each seed (checking every trace) and returns the smallest
/// separation of live vehicles seen.
fn closest_over(s: &Scenario, seeds: std::ops::RangeInclusive<u64>) -> f32 {
    let mut closest = f32::INFINITY;
    for seed in seeds {
        let t = run_mission(s, seed, run_target(s, seed)).unwrap();
        check(s, &t);
        closest = t
            .steps
            .iter()
            .map(|st| st.min_separation_m)
            .fold(closest, f32::min);
    }
    closest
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
        closest = closest.min(closest_over(&s, 1..=60));
    }
    eprintln!("one-way link 1 -> 0 from steps 2-6, seeds 1-60: closest {closest:.3} m");
    assert!(closest >= floor);
}

/// A perfect radio carrying, every step, 8 frames forged with another key (done
/// plans flying everyone at full speed, measurements of a past step), 8 genuine
/// frames of the previous step replayed, and half of all frames twice: every one
/// is rejected, and the missions fly bit for bit as without them.
#[test]
fn forged_replayed_and_duplicated_frames_change_nothing() {
    let clean = smaller(Scenario::preset("paper-4-pairwise").unwrap());
    let mut hostile = clean.clone();
    hostile.radio.forged_per_step = 8;
    hostile.radio.replayed_per_step = 8;
    hostile.radio.duplicate = 0.5;
    for seed in 1..=10 {
        let target = run_target(&clean, seed);
        let want = run_mission(&clean, seed, target).unwrap();
        let mut got = run_mission(&hostile, seed, target).unwrap();
        let mut rejected = std::collections::BTreeMap::<String, u32>::new();
        for st in &mut got.steps {
            for (why, n) in std::mem::take(&mut st.rejected_frames) {
                *rejected.entry(why).or_default() += n;
            }
        }
        assert!(want.steps.iter().all(|s| s.rejected_frames.is_empty()));
        assert_eq!(got.steps, want.steps, "seed {seed}");
        let count = |why: &str| rejected.get(why).copied().unwrap_or(0);
        // Forged: 8 a step, each to the 3 vehicles it does not claim to be.
        assert_eq!(
            count("bad_tag"),
            8 * 3 * clean.steps,
            "seed {seed}: {rejected:?}"
        );
        assert!(
            count("replay") > 0 && count("own_id") > 0,
            "seed {seed}: {rejected:?}"
        );
        let known = ["bad_tag", "replay", "own_id", "implausible_step"];
        assert!(
            rejected.keys().all(|k| known.contains(&k.as_str())),
            "{rejected:?}"
        );
    }
}

/// The team split in two from step 3 (one side alone, two and two, healing at
/// step 6): at most one side has a quorum and flies, around the discs the
/// other side's vehicles can reach when last heard; the other side brakes.
#[test]
fn partitions_keep_every_run_apart() {
    let base = smaller(Scenario::preset("paper-4-pairwise").unwrap());
    let floor = base.planner.d_min - base.planner.eps;
    let mut closest = f32::INFINITY;
    let splits: [(&[usize], Option<u32>); 5] = [
        (&[0], None),
        (&[3], None),
        (&[0, 1], None),
        (&[1, 2], None),
        (&[0], Some(6)),
    ];
    for (side, end_step) in splits {
        let mut s = base.clone();
        for from in 0..4 {
            for to in (0..4).filter(|&to| side.contains(&from) != side.contains(&to)) {
                s.radio.outages.push(Outage {
                    from,
                    to,
                    start_step: 3,
                    end_step,
                });
            }
        }
        closest = closest.min(closest_over(&s, 1..=40));
    }
    eprintln!("partitions, 5 shapes, seeds 1-40: closest {closest:.3} m");
    assert!(closest >= floor);
}

/// The scenario files of docs/results.md's radio table load and validate, and
/// each differs from the perfect radio's in its radio, failures, restarts and
/// misconfigured vehicles only.
#[test]
fn the_documented_radio_scenarios_are_valid() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/scenarios");
    let read = |name: &str| {
        let text = std::fs::read_to_string(dir.join(name)).unwrap();
        let s = Scenario::from_toml(&text).unwrap_or_else(|e| panic!("{name}: {e}"));
        s.validate().unwrap_or_else(|e| panic!("{name}: {e}"));
        s
    };
    let perfect = read("radio-perfect.toml");
    let mut count = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let name = entry.unwrap().file_name().into_string().unwrap();
        if let Some(_row) = name.strip_prefix("radio-") {
            let mut s = read(&name);
            s.radio = perfect.radio.clone();
            s.name = perfect.name.clone();
            s.failures.clear();
            s.restarts.clear();
            s.misconfigured.clear();
            assert_eq!(s, perfect, "{name} differs beyond its radio and vehicles");
            count += 1;
        }
    }
    assert_eq!(count, 17);
}

/// A documented radio scenario, smaller.
fn documented(name: &str) -> Scenario {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../docs/scenarios")
        .join(name);
    let text = std::fs::read_to_string(&path).unwrap();
    smaller(Scenario::from_toml(&text).unwrap_or_else(|e| panic!("{name}: {e}")))
}

/// Flies each scenario on `seeds`, checking every trace, and asserts the
/// smallest separation seen; prints it with `what`. Each scenario's radio must
/// change its first seed's mission, so the impairment is really flown.
fn all_apart(what: &str, scenarios: &[Scenario], seeds: std::ops::RangeInclusive<u64>) {
    let mut closest = f32::INFINITY;
    for (k, s) in scenarios.iter().enumerate() {
        let mut perfect = s.clone();
        perfect.radio = RadioSpec::default();
        let seed = *seeds.start();
        let fly = |s: &Scenario| run_mission(s, seed, run_target(s, seed)).unwrap().steps;
        assert_ne!(
            fly(s),
            fly(&perfect),
            "{what} [{k}]: flies as a perfect radio"
        );
        closest = closest.min(closest_over(s, seeds.clone()));
    }
    let floor = scenarios[0].planner.d_min - scenarios[0].planner.eps;
    eprintln!(
        "{what}, {} scenarios, seeds {}-{}: closest {closest:.3} m",
        scenarios.len(),
        seeds.start(),
        seeds.end()
    );
    assert!(closest >= floor, "{what}: {closest} m");
}

/// Bursts of loss on every directed link (Gilbert-Elliott): the documented
/// spells (enter 0.05, leave 0.3), long ones that lose most frames, and
/// partial ones over a lossy good state.
#[test]
fn bursts_of_loss_keep_every_run_apart() {
    let base = documented("radio-bursts.toml");
    let bursts = [
        (0.0, 0.05, 0.3, 1.0),
        (0.0, 0.2, 0.1, 1.0),
        (0.1, 0.1, 0.5, 0.8),
    ];
    let scenarios: Vec<Scenario> = bursts
        .into_iter()
        .map(|(loss, enter, leave, loss_bad)| {
            let mut s = base.clone();
            s.radio.loss = loss;
            s.radio.burst = Some(Burst {
                enter,
                leave,
                loss_bad,
            });
            s
        })
        .collect();
    all_apart("bursts", &scenarios, 1..=30);
}

/// Planning frames late and reordered: the documented 2 ticks + 0-4 ticks,
/// jitter alone, a fixed delay, and both far past the planner's timeouts.
/// (A frame at most 5 ticks late, with timeout_ticks 3, arrives before a
/// successor gives up on its sender, and missions fly as on a perfect radio;
/// these all go past that.)
#[test]
fn late_and_reordered_planning_frames_keep_every_run_apart() {
    let base = documented("radio-plan-delay.toml");
    let delays = [(2, 4), (0, 8), (6, 0), (5, 5)];
    let scenarios: Vec<Scenario> = delays
        .into_iter()
        .map(|(delay, jitter)| {
            let mut s = base.clone();
            s.radio.plan_delay_ticks = delay;
            s.radio.plan_jitter_ticks = jitter;
            s
        })
        .collect();
    all_apart("late planning frames", &scenarios, 1..=25);
}

/// Flight-computer restarts: the two documented rows (vehicle 1 down two
/// steps; vehicle 1 down a step after vehicle 3 died), the lead vehicle
/// restarting in place while vehicle 2 is cut off from it, two vehicles
/// restarting at once under 20% loss, and a restart after a death with the
/// link from the dead one's last witness lossy. Each restart must change its
/// first seed's mission, so it is really flown.
#[test]
fn restarts_keep_every_run_apart() {
    let restart = |vehicle, at_step, down_steps| Restart {
        vehicle,
        at_step,
        down_steps,
    };
    let mut lead = documented("radio-restart.toml");
    lead.restarts = vec![restart(0, 4, 0)];
    lead.radio.outages = vec![Outage {
        from: 2,
        to: 0,
        start_step: 3,
        end_step: None,
    }];
    let mut two = documented("radio-restart.toml");
    two.restarts = vec![restart(1, 4, 1), restart(2, 4, 1)];
    two.radio.loss = 0.2;
    let mut lossy = documented("radio-restart-after-death.toml");
    lossy.radio.loss = 0.3;
    lossy.failures = vec![Failure {
        vehicle: 2,
        at_step: 2,
    }];
    let scenarios = [
        documented("radio-restart.toml"),
        documented("radio-restart-after-death.toml"),
        lead,
        two,
        lossy,
    ];
    let mut closest = f32::INFINITY;
    for (k, s) in scenarios.iter().enumerate() {
        s.validate().unwrap();
        let mut plain = s.clone();
        plain.restarts.clear();
        let fly = |s: &Scenario| run_mission(s, 1, run_target(s, 1)).unwrap().steps;
        assert_ne!(fly(s), fly(&plain), "restarts [{k}]: flies as without one");
        closest = closest.min(closest_over(s, 1..=30));
    }
    eprintln!("restarts, 5 scenarios, seeds 1-30: closest {closest:.3} m");
    assert!(closest >= scenarios[0].planner.d_min - scenarios[0].planner.eps);
}

/// Impairments on a schedule: the documented one (clean, then loss, bursts
/// and duplication over steps 3-5, then vehicle 0 cut off over steps 6-7),
/// and everything at once: late planning frames in the lossy span and a
/// 2-2 split that heals.
#[test]
fn a_schedule_of_phases_keeps_every_run_apart() {
    let documented = documented("radio-scheduled.toml");
    let mut harsh = documented.clone();
    harsh.radio.outages.clear();
    for from in 0..4 {
        for to in (0..4).filter(|&to| (from < 2) != (to < 2)) {
            harsh.radio.outages.push(Outage {
                from,
                to,
                start_step: 5,
                end_step: Some(8),
            });
        }
    }
    harsh.radio.phases.push(Phase {
        start_step: 2,
        end_step: Some(7),
        plan_delay_ticks: Some(2),
        plan_jitter_ticks: Some(4),
        ..Phase::default()
    });
    harsh.radio.forged_per_step = 4;
    harsh.radio.replayed_per_step = 4;
    all_apart("scheduled", &[documented, harsh], 1..=40);
}
