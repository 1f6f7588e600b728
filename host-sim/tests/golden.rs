//! Golden replay: the seeded 4-vehicle pairwise mission (`cosearch run --preset
//! paper-4-pairwise --seed 1`) flies exactly as committed in
//! `tests/golden/paper-4-pairwise-seed1.jsonl`, every step bit for bit.
//!
//! One JSON line per step (positions, velocities, controls, measurements, estimate,
//! entropy, error, P(D), planner rounds, smallest separation). f32 values are
//! written in their shortest round-trip form, so equal text means equal bits. A
//! change of the flight fails with the first step and field that differ; when the
//! change is intended, re-bless the file with
//! `COSEARCH_BLESS=1 cargo test -p cosearch-sim --test golden` and commit it.

use cosearch_sim::scenario::Scenario;
use cosearch_sim::world;
use serde_json::Value;
use std::path::PathBuf;

const SEED: u64 = 1;

fn golden_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden/paper-4-pairwise-seed1.jsonl")
}

/// The first place where `a` and `b` differ, as a path and the two values.
fn first_difference(path: &str, a: &Value, b: &Value) -> Option<String> {
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            for (k, v) in x {
                let sub = format!("{path}.{k}");
                match y.get(k) {
                    Some(w) => {
                        if let Some(d) = first_difference(&sub, v, w) {
                            return Some(d);
                        }
                    }
                    None => return Some(format!("{sub}: only in the golden file")),
                }
            }
            y.keys()
                .find(|k| !x.contains_key(*k))
                .map(|k| format!("{path}.{k}: only in this run"))
        }
        (Value::Array(x), Value::Array(y)) => {
            for (i, (v, w)) in x.iter().zip(y).enumerate() {
                if let Some(d) = first_difference(&format!("{path}[{i}]"), v, w) {
                    return Some(d);
                }
            }
            (x.len() != y.len()).then(|| {
                format!(
                    "{path}: {} entries in the golden file, {} now",
                    x.len(),
                    y.len()
                )
            })
        }
        _ => (a != b).then(|| format!("{path}: golden {a}, now {b}")),
    }
}

#[test]
fn the_seeded_paper_mission_replays_bit_for_bit() {
    let s = Scenario::preset("paper-4-pairwise").expect("preset");
    let trace = world::run_mission(&s, SEED, s.target.position).expect("mission");
    let now: Vec<String> = trace
        .steps
        .iter()
        .map(|step| serde_json::to_string(step).expect("plain data serializes"))
        .collect();
    let path = golden_path();
    if std::env::var_os("COSEARCH_BLESS").is_some() {
        std::fs::write(&path, now.join("\n") + "\n").expect("golden file written");
        eprintln!("blessed {}", path.display());
        return;
    }
    let golden = std::fs::read_to_string(&path).expect("golden file present");
    let golden: Vec<&str> = golden.lines().collect();
    for (t, (g, n)) in golden.iter().zip(&now).enumerate() {
        if g != n {
            let parse = |s: &str| serde_json::from_str::<Value>(s).expect("a JSON line");
            let diff = first_difference("", &parse(g), &parse(n))
                .unwrap_or_else(|| "same values, different text".into());
            panic!(
                "step {} differs from {}: {diff} (if intended, re-bless: \
                 COSEARCH_BLESS=1 cargo test -p cosearch-sim --test golden)",
                t + 1,
                path.display()
            );
        }
    }
    assert_eq!(golden.len(), now.len(), "number of steps");
}

#[test]
fn a_difference_is_reported_where_it_is() {
    let a: Value = serde_json::json!({"step": 3, "positions": [[1.0, 2.0], [3.0, 4.0]]});
    let b: Value = serde_json::json!({"step": 3, "positions": [[1.0, 2.0], [3.0, 4.5]]});
    assert_eq!(
        first_difference("", &a, &b).as_deref(),
        Some(".positions[1][1]: golden 4.0, now 4.5")
    );
    assert_eq!(first_difference("", &a, &a), None);
}
