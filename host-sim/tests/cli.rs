//! The `cosearch` binary end to end: output shapes, and that bad input gives a
//! message on stderr, exit code 2 and nothing on stdout.

use std::path::PathBuf;
use std::process::{Command, Output};

fn cosearch(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_cosearch"))
        .args(args)
        .output()
        .expect("binary runs")
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cosearch-cli-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn particles(dir: &std::path::Path) -> String {
    let path = dir.join("p.csv");
    let out = cosearch(&[
        "filter",
        "--steps",
        "3",
        "--particles-out",
        path.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    path.to_str().unwrap().to_owned()
}

fn assert_usage_error(out: &Output, needle: &str) {
    assert_eq!(
        out.status.code(),
        Some(2),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        out.stdout.is_empty(),
        "stdout: {}",
        String::from_utf8_lossy(&out.stdout)
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(needle), "stderr lacks {needle:?}: {err}");
}

#[test]
fn mi_json_has_the_documented_shape() {
    let dir = temp_dir("json");
    let p = particles(&dir);
    let out = cosearch(&[
        "mi",
        "--particles",
        &p,
        "--at",
        "5,5",
        "--at",
        "35,20",
        "--pair",
        "5,5:35,20",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let single = v["single"].as_array().unwrap();
    assert_eq!(single.len(), 2);
    assert_eq!(single[0]["at"], serde_json::json!([5.0, 5.0]));
    for s in single {
        let (m, h, c) = (
            s["mi_nats"].as_f64().unwrap(),
            s["h_z"].as_f64().unwrap(),
            s["h_z_given_theta"].as_f64().unwrap(),
        );
        assert!(m >= 0.0 && (m - (h - c).max(0.0)).abs() < 1e-6);
    }
    let pair = v["pair"].as_array().unwrap();
    assert_eq!(pair[0]["at"], serde_json::json!([[5.0, 5.0], [35.0, 20.0]]));
    // Two vantage points never carry less information than either alone.
    let pm = pair[0]["mi_nats"].as_f64().unwrap();
    assert!(
        pm + 1e-3
            >= single[0]["mi_nats"]
                .as_f64()
                .unwrap()
                .max(single[1]["mi_nats"].as_f64().unwrap())
    );

    // fast and direct agree (the accuracy tests bound this tightly; here the CLI wiring).
    let direct = cosearch(&[
        "mi",
        "--particles",
        &p,
        "--at",
        "5,5",
        "--json",
        "--method",
        "direct",
    ]);
    let d: serde_json::Value = serde_json::from_slice(&direct.stdout).unwrap();
    assert!(
        (d["single"][0]["mi_nats"].as_f64().unwrap() - single[0]["mi_nats"].as_f64().unwrap())
            .abs()
            < 2e-3
    );
}

#[test]
fn bad_input_is_a_usage_error() {
    let dir = temp_dir("bad");
    let p = particles(&dir);
    let bad_csv = dir.join("bad.csv");
    std::fs::write(&bad_csv, "x,y,weight\n1,2,0.5\n3,4,-1\n").unwrap();
    let bad = bad_csv.to_str().unwrap();
    assert_usage_error(
        &cosearch(&["mi", "--particles", bad, "--at", "1,1"]),
        "bad.csv:3",
    );
    assert_usage_error(
        &cosearch(&["mi", "--particles", "/nonexistent.csv", "--at", "1,1"]),
        "nonexistent",
    );
    assert_usage_error(
        &cosearch(&["mi", "--particles", &p, "--at", "1,nan"]),
        "not a finite number",
    );
    assert_usage_error(
        &cosearch(&["mi", "--particles", &p, "--at", "1,1", "--sigma=-1"]),
        "sigma",
    );
    assert_usage_error(
        &cosearch(&["mi", "--particles", &p, "--at", "1,1", "--bins", "2"]),
        "--bins",
    );
    assert_usage_error(
        &cosearch(&["mi", "--particles", &p, "--at", "1,1", "--outlier", "0.1"]),
        "wrapped only",
    );
    assert_usage_error(
        &cosearch(&[
            "mi",
            "--particles",
            &p,
            "--at",
            "1,1",
            "--sensor",
            "wrapped",
            "--outlier",
            "1.5",
        ]),
        "outlier",
    );
    assert_usage_error(&cosearch(&["mi", "--particles", &p]), "--at");
    assert_usage_error(
        &cosearch(&["mi", "--particles", &p, "--pair", "1,1"]),
        "X1,Y1:X2,Y2",
    );
    let png = dir.join("m.jpg");
    assert_usage_error(
        &cosearch(&["mi-map", "--particles", &p, "--out", png.to_str().unwrap()]),
        ".png or .svg",
    );
    assert!(!png.exists());
    assert_usage_error(&cosearch(&["filter", "--particles", "0"]), "particle count");
}

#[test]
fn mi_map_writes_png_and_svg() {
    let dir = temp_dir("map");
    let p = particles(&dir);
    for ext in ["png", "svg"] {
        let out_path = dir.join(format!("map.{ext}"));
        let out = cosearch(&[
            "mi-map",
            "--particles",
            &p,
            "--grid",
            "20",
            "--out",
            out_path.to_str().unwrap(),
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let bytes = std::fs::read(&out_path).unwrap();
        assert!(bytes.len() > 1000);
        if ext == "png" {
            assert_eq!(&bytes[..4], b"\x89PNG");
        } else {
            assert!(String::from_utf8_lossy(&bytes).contains("<svg"));
        }
    }
}

#[test]
fn presets_run_batch_merge_and_compare() {
    let dir = temp_dir("mission");
    let list = cosearch(&["presets"]);
    let names = String::from_utf8_lossy(&list.stdout);
    for want in [
        "paper-2-single",
        "paper-4-pairwise",
        "paper-3-joint",
        "paper-4-lawnmower",
    ] {
        assert!(
            names.lines().any(|l| l == want),
            "{want} missing from {names}"
        );
    }
    // A custom scenario from a preset, made small so the test is quick.
    let show = cosearch(&["presets", "--show", "paper-2-single"]);
    assert!(show.status.success());
    let toml = String::from_utf8_lossy(&show.stdout)
        .replace("particles = 1000", "particles = 200")
        .replace("bins = 256", "bins = 64")
        .replace("steps = 10", "steps = 3");
    let scen = dir.join("small.toml");
    std::fs::write(&scen, toml).unwrap();
    let scen = scen.to_str().unwrap();

    let out = dir.join("run");
    let r = cosearch(&[
        "run",
        "--scenario",
        scen,
        "--seed",
        "4",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for key in [
        "final_error_m",
        "error_m",
        "p_in_d",
        "entropy_nats",
        "time_to_localize",
        "min_separation_m",
        "planner_rounds",
    ] {
        assert!(summary.get(key).is_some(), "summary lacks {key}");
    }
    assert_eq!(summary["p_in_d"].as_array().unwrap().len(), 3);
    for f in [
        "trace.json",
        "trajectories.png",
        "trajectories.svg",
        "timeseries.png",
        "timeseries.svg",
        "snapshots.png",
        "snapshots.svg",
    ] {
        assert!(out.join(f).exists(), "{f} not written");
    }

    let mut shards = Vec::new();
    for i in 0..2 {
        let d = dir.join(format!("shard{i}"));
        let shard = format!("{i}/2");
        let b = cosearch(&[
            "batch",
            "--scenario",
            scen,
            "--runs",
            "4",
            "--shard",
            &shard,
            "--jobs",
            "1",
            "--out",
            d.to_str().unwrap(),
        ]);
        assert!(b.status.success(), "{}", String::from_utf8_lossy(&b.stderr));
        shards.push(d);
    }
    let whole = dir.join("whole");
    let b = cosearch(&[
        "batch",
        "--scenario",
        scen,
        "--runs",
        "4",
        "--out",
        whole.to_str().unwrap(),
    ]);
    assert!(b.status.success());
    let merged = cosearch(&[
        "merge",
        shards[0].to_str().unwrap(),
        shards[1].to_str().unwrap(),
    ]);
    assert!(merged.status.success());
    let whole_summary = std::fs::read_to_string(whole.join("summary.json")).unwrap();
    assert_eq!(
        String::from_utf8_lossy(&merged.stdout),
        whole_summary,
        "merged shards equal one batch"
    );
    let s: serde_json::Value = serde_json::from_str(&whole_summary).unwrap();
    for key in [
        "runs",
        "final_error_m",
        "p_in_d_final",
        "p_in_d",
        "localized_fraction",
        "time_to_localize",
        "min_separation_m",
    ] {
        assert!(s.get(key).is_some(), "batch summary lacks {key}");
    }
    assert_eq!(s["runs"], 4);
    assert!(s["final_error_m"]["mean"].is_number() && s["final_error_m"]["ci95"].is_number());

    let cmp = dir.join("cmp");
    let c = cosearch(&[
        "compare",
        "--presets",
        "paper-2-stay,paper-2-to-estimate",
        "--runs",
        "2",
        "--out",
        cmp.to_str().unwrap(),
    ]);
    assert!(c.status.success(), "{}", String::from_utf8_lossy(&c.stderr));
    let table = std::fs::read_to_string(cmp.join("compare.md")).unwrap();
    assert!(table.contains("| paper-2-stay |") && table.contains("| paper-2-to-estimate |"));
    assert!(cmp.join("compare.json").exists() && cmp.join("compare.png").exists());
}

#[test]
fn bad_scenarios_are_usage_errors_and_write_nothing() {
    let dir = temp_dir("badscen");
    let bad = dir.join("bad.toml");
    let base = String::from_utf8_lossy(&cosearch(&["presets", "--show", "paper-2-single"]).stdout)
        .to_string();
    for (edit, needle) in [
        (base.replace("steps = 10", "steps = 10\nwind = 3"), "wind"),
        (base.replace("d_min = 2.0", "d_min = -2.0"), "planner.d_min"),
        ("not toml at all [".to_string(), "scenario"),
    ] {
        std::fs::write(&bad, edit).unwrap();
        let out = dir.join("out");
        assert_usage_error(
            &cosearch(&[
                "run",
                "--scenario",
                bad.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ]),
            needle,
        );
        assert!(!out.exists(), "nothing written for {needle}");
    }
    assert_usage_error(
        &cosearch(&["run", "--preset", "paper-9-single", "--out", "/tmp/never"]),
        "unknown preset",
    );
    assert_usage_error(&cosearch(&["presets", "--show", "nope"]), "unknown preset");
    assert_usage_error(
        &cosearch(&[
            "batch",
            "--preset",
            "paper-2-single",
            "--runs",
            "2",
            "--shard",
            "2/2",
            "--out",
            "/tmp/never",
        ]),
        "shard",
    );
    assert_usage_error(&cosearch(&["merge", "/nonexistent-dir"]), "runs.json");
}

#[test]
fn bench_reports_every_op_and_the_paths_agree() {
    let dir = temp_dir("bench");
    let md = dir.join("BENCHMARKS.md");
    let out = cosearch(&[
        "bench",
        "--budget-ms",
        "0",
        "--json",
        "--markdown",
        md.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON report");
    let entries = r["entries"].as_array().expect("entries");
    for (op, variant) in [
        ("single MI", "fast"),
        ("single MI", "direct"),
        ("bearings only", ""),
        ("pair MI", "fast"),
        ("pair MI", "direct"),
        ("filter update + resample", ""),
        ("planning step", "single"),
        ("planning step", "pairwise"),
        ("team step", "pairwise"),
    ] {
        let e = entries
            .iter()
            .find(|e| e["op"] == op && e["variant"] == variant)
            .unwrap_or_else(|| panic!("no {op} {variant}"));
        assert!(e["calls"].as_u64().unwrap() >= 3, "{e}");
        let s = e["seconds"].as_f64().unwrap();
        assert!(s.is_finite() && s >= 0.0, "{e}");
    }
    // Fast and direct are the same quantity on the same grid: the benchmark cloud's
    // values agree within the accuracy tests' budgets (single Q = 256, pair 64 bins).
    let a = &r["agreement"];
    let diff = |x: &str, y: &str| (a[x].as_f64().unwrap() - a[y].as_f64().unwrap()).abs();
    assert!(diff("single_fast", "single_direct") < 1e-3, "{a}");
    assert!(diff("pair_fast", "pair_direct") < 3e-2, "{a}");
    assert!(
        a["pair_fast"].as_f64().unwrap() > a["single_fast"].as_f64().unwrap(),
        "{a}"
    );
    let text = std::fs::read_to_string(&md).expect("markdown written");
    assert!(text.contains("| single MI | fast | 1000 | 256 |"), "{text}");
    assert!(text.contains("direct / fast"), "{text}");
}

#[test]
fn bench_rejects_a_plot_without_a_sweep() {
    let dir = temp_dir("bench-plot");
    let out = cosearch(&["bench", "--budget-ms", "0", "--plot", dir.to_str().unwrap()]);
    assert_usage_error(&out, "--sweep");
}
