//! The separation guarantee with a real vehicle's errors on: the paper's
//! 4-vehicle pairwise mission flown by the flight runtime in real time (1 s
//! steps on a simulated clock), each autopilot a second-order tracking
//! controller with wind gusts and a noisy navigation solution
//! (`cosearch_firmware::sim::Tracking`), and the planner configured with
//! bounds on both errors (`planner.navigation_error_m`,
//! `planner.tracking_error_m`), so it keeps the planned positions
//! `d_min + 2 (navigation + tracking)` apart.
//!
//! Asserted over several seeds: the true positions of any two vehicles stay
//! `d_min` apart (less the planner's tolerance) at every millisecond, and the
//! errors the simulation produced stayed within the configured bounds (else
//! the test would prove nothing). The paper's missions seldom bring two
//! vehicles to the planned separation (3.5 m here): of the 12 seeds one
//! does (its closest true pass 3.47 m), the others pass 3.8 m or more apart.

use cosearch_config::paper;
use cosearch_core::agent::Strategy;
use cosearch_firmware::mission::{self, MissionAgent};
use cosearch_firmware::sim::{Tracking, TrackingConfig};
use cosearch_firmware::RuntimeConfig;

const TEAM: usize = 4;
const NAVIGATION_M: f32 = 0.25;
const TRACKING_M: f32 = 0.5;
const SEEDS: u64 = 12;

fn autopilot(seed: u64, id: usize) -> Tracking {
    let config = TrackingConfig {
        kp: 16.0,
        kd: 8.0,
        accel_max: 8.0,
        gust: 0.5,
        gust_ms: 500,
        nav_noise_m: NAVIGATION_M,
        publish_ms: 50,
    };
    Tracking::new(config, seed.wrapping_mul(31).wrapping_add(id as u64))
}

#[test]
fn vehicles_with_tracking_and_navigation_errors_stay_apart() {
    let mut params = paper::PARAMS;
    params.planner.navigation_error_m = NAVIGATION_M;
    params.planner.tracking_error_m = TRACKING_M;
    let sensor = params.sensor().unwrap();
    let mut worst = (0.0f32, 0.0f32);
    for seed in 1..=SEEDS {
        let mut agents: Vec<MissionAgent> = (0..TEAM)
            .map(|id| {
                let config = params
                    .agent_config(id, TEAM, Strategy::Pairwise, seed, paper::STARTS[id])
                    .unwrap();
                let mut a = MissionAgent::empty(sensor.clone());
                a.init(&config).unwrap();
                a
            })
            .collect();
        let runtime = RuntimeConfig {
            step_period_ms: 1000,
            nav_wait_ms: 100,
            ..RuntimeConfig::simulated(TEAM)
        };
        let bus = mission::MissionBus::new();
        let mut errors = Vec::new();
        let outcome = mission::fly_with(
            &mut agents,
            &bus,
            seed,
            paper::TARGET,
            runtime,
            |id| autopilot(seed, id),
            |_| {},
            |_, m: &Tracking| errors.push((m.worst_nav_m(), m.worst_tracking_m())),
        )
        .expect("the mission flies");
        for &(nav, track) in &errors {
            worst = (worst.0.max(nav), worst.1.max(track));
        }
        let floor = paper::PARAMS.planner.d_min - paper::PARAMS.planner.eps;
        assert!(
            outcome.closest_m >= floor,
            "seed {seed}: true positions {} m apart (errors {errors:?})",
            outcome.closest_m
        );
        eprintln!(
            "seed {seed}: closest {:.3} m, errors {errors:?}",
            outcome.closest_m
        );
    }
    assert!(worst.0 <= NAVIGATION_M, "navigation error {} m", worst.0);
    assert!(
        worst.1 <= NAVIGATION_M + TRACKING_M,
        "tracking error {} m beyond its bound",
        worst.1
    );
    // The errors were real, not zero: the bounds were exercised.
    assert!(
        worst.0 > 0.5 * NAVIGATION_M && worst.1 > NAVIGATION_M,
        "{worst:?}"
    );
}
