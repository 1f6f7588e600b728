//! `cosearch team`: a mission flown by real vehicle processes on loopback.
//!
//! - On a perfect radio the processes' estimates, positions, controls and
//!   bearings are `cosearch run`'s bit for bit, for 2 and 4 vehicles, as long as
//!   no runtime deadline fired (checked: no plan timeouts).
//! - A vehicle killed with SIGKILL mid-mission is flown around (the rest keep
//!   flying every step, at least d_min - eps apart, and from its braking plant),
//!   and once restarted it rejoins its team's step and reports the steps after.
//! - Through the relay, forged and replayed frames are all rejected and counted,
//!   and the mission is `run`'s bit for bit; a radio scheduled to lose, burst,
//!   duplicate and partition keeps the vehicles at least d_min - eps apart,
//!   and every one flies its last step.
//! - A missing or short key stops a vehicle at start with exit status 2 and a
//!   message naming the key file.

use serde_json::Value;
use std::path::{Path, PathBuf};

/// The paper's d_min - eps.
const SAFE_M: f64 = 2.0 - 0.05;

mod common;
use common::{cosearch, cosearch_ok};

fn temp_dir(name: &str) -> PathBuf {
    common::temp_dir("team", name)
}

/// One team at a time: the identity holds while no deadline fires, and a
/// loaded host (several teams of processes on two cores) makes one likelier.
static ONE_TEAM: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn one_team() -> std::sync::MutexGuard<'static, ()> {
    ONE_TEAM.lock().unwrap_or_else(|e| e.into_inner())
}

fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn scenario(name: &str) -> String {
    format!(
        "{}/../docs/scenarios/{name}.toml",
        env!("CARGO_MANIFEST_DIR")
    )
}

/// Flies `cosearch team` on a preset, or on a scenario file when `preset`
/// ends in `.toml`.
fn team(preset: &str, extra: &[&str], dir: &Path) -> (Value, Value) {
    let out = dir.to_str().unwrap();
    let kind = if preset.ends_with(".toml") {
        "--scenario"
    } else {
        "--preset"
    };
    let mut args = vec!["team", kind, preset, "--out", out];
    args.extend_from_slice(extra);
    cosearch_ok(&args);
    (json(&dir.join("trace.json")), json(&dir.join("team.json")))
}

#[test]
fn a_team_of_processes_flies_runs_mission_bit_for_bit() {
    let _one = one_team();
    for preset in ["paper-2-pairwise", "paper-4-pairwise"] {
        let dir = temp_dir(preset);
        let (trace, team) = team(preset, &[], &dir.join("team"));
        let run = dir.join("run");
        cosearch_ok(&["run", "--preset", preset, "--out", run.to_str().unwrap()]);
        let reference = json(&run.join("trace.json"));
        for v in team["vehicles"].as_array().unwrap() {
            assert_eq!(v["plan_timeouts"], 0, "{preset}: a deadline fired: {v}");
            assert_eq!(v["exit_codes"], serde_json::json!([0]), "{preset}: {v}");
        }
        let (a, b) = (
            trace["steps"].as_array().unwrap(),
            reference["steps"].as_array().unwrap(),
        );
        assert_eq!(a.len(), b.len(), "{preset}");
        // serde_json writes each f32 as its shortest decimal: equal text is
        // equal bits.
        for (x, y) in a.iter().zip(b) {
            for key in [
                "estimate",
                "positions",
                "velocities",
                "controls",
                "measurements",
            ] {
                assert_eq!(x[key], y[key], "{preset} step {}: {key}", x["step"]);
            }
            assert_eq!(x["min_separation_m"], y["min_separation_m"], "{preset}");
        }
        assert_eq!(trace["snapshots"], reference["snapshots"], "{preset}");
        for f in ["summary.json", "trajectories.png", "timeseries.png"] {
            assert!(dir.join("team").join(f).is_file(), "{preset}: {f}");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn a_killed_vehicle_is_flown_around_and_rejoins_when_restarted() {
    let _one = one_team();
    let dir = temp_dir("kill");
    let (trace, team) = team(
        "paper-4-pairwise",
        &["--kill", "1@3", "--restart", "1@6"],
        &dir,
    );
    let steps = trace["steps"].as_array().unwrap();
    assert_eq!(steps.len(), 10, "every step was flown by someone");
    for s in steps {
        let alive = s["alive"].as_array().unwrap();
        for i in [0, 2, 3] {
            assert_eq!(
                alive[i], true,
                "vehicle {i} kept flying: step {}",
                s["step"]
            );
        }
        let sep = s["min_separation_m"].as_f64().unwrap();
        assert!(sep >= SAFE_M, "step {}: {sep} m", s["step"]);
    }
    let v1 = &team["vehicles"][1];
    assert_eq!(v1["processes"], 2, "{v1}");
    assert_eq!(v1["exit_codes"][0], Value::Null, "killed by a signal: {v1}");
    assert_eq!(v1["exit_codes"][1], 0, "{v1}");
    let rejoins = v1["rejoins"].as_array().unwrap();
    assert_eq!(rejoins.len(), 1, "{v1}");
    let to = rejoins[0][1].as_u64().unwrap();
    assert!((6..10).contains(&to), "rejoined the team's step: {v1}");
    // Back on the team: it reports the steps after its rejoin.
    for s in &steps[to as usize..] {
        assert_eq!(s["alive"][1], true, "step {}", s["step"]);
    }
    let all = team["min_separation_all_m"].as_f64().unwrap();
    assert!(all >= SAFE_M, "the dead vehicle's plant too: {all} m");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn hostile_frames_through_the_relay_are_rejected_and_change_nothing() {
    let _one = one_team();
    let dir = temp_dir("hostile");
    let file = scenario("radio-hostile");
    let (trace, team) = team(&file, &[], &dir.join("team"));
    let run = dir.join("run");
    cosearch_ok(&["run", "--scenario", &file, "--out", run.to_str().unwrap()]);
    let reference = json(&run.join("trace.json"));
    for v in team["vehicles"].as_array().unwrap() {
        assert_eq!(v["plan_timeouts"], 0, "a deadline fired: {v}");
    }
    for (x, y) in trace["steps"]
        .as_array()
        .unwrap()
        .iter()
        .zip(reference["steps"].as_array().unwrap())
    {
        assert_eq!(x["estimate"], y["estimate"], "step {}", x["step"]);
        assert_eq!(x["controls"], y["controls"], "step {}", x["step"]);
    }
    let summary = json(&dir.join("team/summary.json"));
    for why in ["bad_tag", "replay"] {
        let n = summary["rejected_frames"][why].as_u64().unwrap();
        assert!(n > 0, "{why}: {summary}");
    }
    let relay = &team["world"]["relay"];
    assert!(relay["forged"].as_u64().unwrap() > 0, "{relay}");
    assert!(relay["replayed"].as_u64().unwrap() > 0, "{relay}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_scheduled_lossy_radio_keeps_the_processes_apart() {
    let _one = one_team();
    let dir = temp_dir("scheduled");
    let (trace, team) = team(&scenario("radio-scheduled"), &[], &dir);
    let steps = trace["steps"].as_array().unwrap();
    assert_eq!(steps.len(), 10);
    // A vehicle that waits out a deadline can fall two steps behind and
    // rejoin its team, skipping steps; every one flies the last step.
    for s in steps {
        let sep = s["min_separation_m"].as_f64().unwrap();
        assert!(sep >= SAFE_M, "step {}: {sep} m", s["step"]);
    }
    let last = &steps[9]["alive"];
    assert!(last.as_array().unwrap().iter().all(|a| a == true), "{last}");
    let all = team["min_separation_all_m"].as_f64().unwrap();
    assert!(all >= SAFE_M, "{all} m");
    let relay = &team["world"]["relay"];
    assert!(relay["lost"].as_u64().unwrap() > 0, "{relay}");
    assert!(relay["duplicated"].as_u64().unwrap() > 0, "{relay}");
    for v in team["vehicles"].as_array().unwrap() {
        assert_eq!(v["exit_codes"], serde_json::json!([0]), "{v}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Each vehicle's autopilot lags its setpoints, is pushed by gusts and
/// reports its position with 25 cm of error (docs/scenarios/autopilot-tracking.toml,
/// flown at twice real time so every step fits its period); the planner's
/// margins for those errors keep the true positions 2 m apart at every
/// instant, and no failsafe fires.
#[test]
fn tracking_autopilots_with_navigation_error_stay_apart() {
    let _one = one_team();
    let dir = temp_dir("tracking");
    let (trace, team) = team(
        &scenario("autopilot-tracking"),
        &["--time-scale", "2"],
        &dir,
    );
    assert_eq!(trace["steps"].as_array().unwrap().len(), 10);
    let all = team["min_separation_all_m"].as_f64().unwrap();
    assert!(all >= SAFE_M, "after a step: {all} m");
    // The plants move continuously here: the closest pass at any instant is
    // the physical one.
    let any = team["closest_pass_m"].as_f64().unwrap();
    assert!(any >= SAFE_M, "at any instant: {any} m");
    for v in team["vehicles"].as_array().unwrap() {
        assert_eq!(v["failsafes"], serde_json::json!([]), "{v}");
        assert_eq!(v["exit_codes"], serde_json::json!([0]), "{v}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_missing_or_short_key_stops_a_vehicle_at_start() {
    let _one = one_team();
    let dir = temp_dir("key");
    team("paper-2-single", &[], &dir);
    let config = dir.join("team/vehicle-0.toml");
    let key = dir.join("team/team.key");
    for (text, says) in [
        (None, "team key"),
        (Some("00ff\n"), "64 hex digits"),
        (Some(&*"zz".repeat(32)), "hex digits only"),
    ] {
        match text {
            None => std::fs::remove_file(&key).unwrap(),
            Some(t) => std::fs::write(&key, t).unwrap(),
        }
        let out = cosearch(&["vehicle", config.to_str().unwrap()]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{stderr}");
        assert!(stderr.contains(says), "{stderr}");
        assert!(stderr.contains("team.key"), "names the file: {stderr}");
        assert!(out.stdout.is_empty());
    }
    let _ = std::fs::remove_dir_all(&dir);
}
