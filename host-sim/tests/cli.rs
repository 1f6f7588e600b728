//! The `cosearch` binary end to end: output shapes, and that bad input gives a
//! message on stderr, exit code 2 and nothing on stdout.

use std::path::PathBuf;
use std::process::Output;

mod common;
use common::{cosearch, cosearch_ok};

fn temp_dir(name: &str) -> PathBuf {
    common::temp_dir("cli", name)
}

fn particles(dir: &std::path::Path) -> String {
    let path = dir.join("p.csv");
    cosearch_ok(&[
        "filter",
        "--steps",
        "3",
        "--particles-out",
        path.to_str().unwrap(),
    ]);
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
    let out = cosearch_ok(&[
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
        cosearch_ok(&[
            "mi-map",
            "--particles",
            &p,
            "--grid",
            "20",
            "--out",
            out_path.to_str().unwrap(),
        ]);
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
    let show = cosearch_ok(&["presets", "--show", "paper-2-single"]);
    let toml = String::from_utf8_lossy(&show.stdout)
        .replace("particles = 1000", "particles = 200")
        .replace("bins = 256", "bins = 64")
        .replace("steps = 10", "steps = 3");
    let scen = dir.join("small.toml");
    std::fs::write(&scen, toml).unwrap();
    let scen = scen.to_str().unwrap();

    let out = dir.join("run");
    cosearch_ok(&[
        "run",
        "--scenario",
        scen,
        "--seed",
        "4",
        "--out",
        out.to_str().unwrap(),
    ]);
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
        cosearch_ok(&[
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
        shards.push(d);
    }
    let whole = dir.join("whole");
    cosearch_ok(&[
        "batch",
        "--scenario",
        scen,
        "--runs",
        "4",
        "--out",
        whole.to_str().unwrap(),
    ]);
    let merged = cosearch_ok(&[
        "merge",
        shards[0].to_str().unwrap(),
        shards[1].to_str().unwrap(),
    ]);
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
    cosearch_ok(&[
        "compare",
        "--presets",
        "paper-2-stay,paper-2-to-estimate",
        "--runs",
        "2",
        "--out",
        cmp.to_str().unwrap(),
    ]);
    let table = std::fs::read_to_string(cmp.join("compare.md")).unwrap();
    assert!(table.contains("| paper-2-stay |") && table.contains("| paper-2-to-estimate |"));
    assert!(cmp.join("compare.json").exists() && cmp.join("compare.png").exists());

    let faults = dir.join("faults");
    cosearch_ok(&[
        "faults",
        "--runs",
        "1",
        "--levels",
        "1",
        "--out",
        faults.to_str().unwrap(),
    ]);
    let table = std::fs::read_to_string(faults.join("faults.md")).unwrap();
    assert!(
        table.contains("| 1 | 50% | 20% / 10% / 10% | 1 |"),
        "{table}"
    );
    assert!(table.contains("| faults-4-pairwise (+ a failure, a stuck sensor) | 25% |"));
    assert!(faults.join("faults.json").exists() && faults.join("faults.png").exists());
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
    let out = cosearch_ok(&[
        "bench",
        "--budget-ms",
        "0",
        "--json",
        "--markdown",
        md.to_str().unwrap(),
    ]);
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
        ("planning step, per vehicle", "pairwise"),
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

/// One scenario file per bad field value: the paper-2-single preset with one line
/// replaced (each replacement must match, so the table cannot go stale silently).
fn bad_scenarios(dir: &std::path::Path) -> Vec<(String, String)> {
    let base = String::from_utf8_lossy(&cosearch(&["presets", "--show", "paper-2-single"]).stdout)
        .to_string();
    let edits: &[(&str, &str)] = &[
        ("steps = 10", "steps = 0"),
        ("steps = 10", "steps = 10001"),
        ("steps = 10", "steps = -1"),
        ("steps = 10", "steps = 1.5"),
        ("steps = 10", "steps = \"ten\""),
        ("steps = 10", "steps = 10\nwind = 3"),
        ("dt = 1.0", "dt = nan"),
        ("dt = 1.0", "dt = inf"),
        ("dt = 1.0", "dt = -1.0"),
        ("dt = 1.0", "dt = 0.0"),
        ("dt = 1.0", "dt = 1e-40"),
        ("dt = 1.0", "dt = 0.01"),
        ("lo = [0.0, 0.0]", "lo = [nan, 0.0]"),
        ("hi = [40.0, 40.0]", "hi = [inf, 40.0]"),
        ("hi = [40.0, 40.0]", "hi = [0.0, 40.0]"),
        ("lo = [0.0, 0.0]\nhi = [40.0, 40.0]", "lo = [-3e38, 0.0]\nhi = [3e38, 40.0]"),
        ("hi = [40.0, 40.0]", "hi = [3e38, 3e38]"),
        (
            "kind = \"uniform\"",
            "kind = \"gaussian\"\nmean = [50.0, 20.0]\nstd = [1.0, 1.0]",
        ),
        (
            "kind = \"uniform\"",
            "kind = \"gaussian\"\nmean = [20.0, 20.0]\nstd = [-1.0, 1.0]",
        ),
        (
            "kind = \"uniform\"",
            "kind = \"gaussian\"\nmean = [20.0, 20.0]\nstd = [nan, 1.0]",
        ),
        ("kind = \"uniform\"", "kind = \"cauchy\""),
        ("position = [30.0, 30.0]", "position = [nan, 30.0]"),
        ("position = [30.0, 30.0]", "position = [50.0, 30.0]"),
        ("random_lo = [10.0, 10.0]", "random_lo = [36.0, 10.0]"),
        ("random_hi = [35.0, 35.0]", "random_hi = [35.0, inf]"),
        ("starts = [[5.0, 5.0], [9.0, 5.0]]", "starts = []"),
        ("starts = [[5.0, 5.0], [9.0, 5.0]]", "starts = [[1.0, 1.0], [2.0, 2.0], [3.0, 3.0], [4.0, 4.0], [5.0, 5.0], [6.0, 6.0], [7.0, 7.0], [8.0, 8.0], [9.0, 9.0]]"),
        ("starts = [[5.0, 5.0], [9.0, 5.0]]", "starts = [[5.0, 5.0], [50.0, 5.0]]"),
        ("starts = [[5.0, 5.0], [9.0, 5.0]]", "starts = [[5.0, 5.0], [nan, 5.0]]"),
        ("sigma = 0.1", "sigma = nan"),
        ("sigma = 0.1", "sigma = -0.1"),
        ("sigma = 0.1", "sigma = 0.0"),
        ("sigma = 0.1", "sigma = 1e30"),
        ("sigma = 0.1", "sigma = 1e-30"),
        ("outlier = 0.0", "outlier = 0.5"),
        ("model = \"bounded\"", "model = \"laser\""),
        (
            "model = \"bounded\"\nsigma = 0.1\noutlier = 0.0",
            "model = \"wrapped\"\nsigma = 0.1\noutlier = 1.0",
        ),
        ("u_max = 1.0", "u_max = nan"),
        ("u_max = 1.0", "u_max = -1.0"),
        ("u_max = 1.0", "u_max = 0.0"),
        ("v_max = 4.0", "v_max = inf"),
        ("v_max = 4.0", "v_max = 1e30"),
        ("particles = 1000", "particles = 0"),
        ("particles = 1000", "particles = 5000"),
        ("resampler = \"residual\"", "resampler = \"best\""),
        ("neff_fraction = 0.5", "neff_fraction = nan"),
        ("neff_fraction = 0.5", "neff_fraction = 0.0"),
        ("neff_fraction = 0.5", "neff_fraction = 1.5"),
        ("roughening = 0.7", "roughening = -1.0"),
        ("roughening = 0.7", "roughening = inf"),
        ("monitor = true", "monitor = 1"),
        ("stuck = []", "stuck = []\nbias = [{ vehicle = 5, radians = 0.1 }]"),
        ("stuck = []", "stuck = []\nbias = [{ vehicle = 0, radians = nan }]"),
        ("stuck = []", "stuck = []\nbias = [{ vehicle = 0, radians = 4.0 }]"),
        ("stuck = []", "stuck = []\n\n[wrong_prior]\noffset = [1.0, 1.0]\nstd = 0.0"),
        ("stuck = []", "stuck = []\n\n[wrong_prior]\noffset = [inf, 1.0]\nstd = 1.0"),
        ("entropy_cell = 1.0", "entropy_cell = 0.0"),
        ("entropy_cell = 1.0", "entropy_cell = 1e-30"),
        ("entropy_cell = 1.0", "entropy_cell = nan"),
        ("bins = 256", "bins = 3"),
        ("bins = 256", "bins = 513"),
        ("pair_bins = 64", "pair_bins = 0"),
        ("method = \"fast\"", "method = \"slow\""),
        ("strategy = \"single\"", "strategy = \"telepathy\""),
        ("d_min = 2.0", "d_min = nan"),
        ("d_min = 2.0", "d_min = -2.0"),
        ("d_min = 2.0", "d_min = 1e30"),
        ("gamma = 2.0", "gamma = 1.0"),
        ("gamma = 2.0", "gamma = nan"),
        ("gamma = 2.0", "gamma = 1e30"),
        ("beta0 = 1.0", "beta0 = 0.0"),
        ("beta0 = 1.0", "beta0 = inf"),
        ("alpha = 0.5", "alpha = 1.0"),
        ("alpha = 0.5", "alpha = 0.0"),
        ("alpha = 0.5", "alpha = nan"),
        ("eps = 0.05", "eps = nan"),
        ("eps = 0.05", "eps = 0.0"),
        ("settle = 0.001", "settle = -1.0"),
        ("round_cap = 10", "round_cap = 0"),
        ("round_cap = 10", "round_cap = 256"),
        ("timeout_ticks = 3", "timeout_ticks = 0"),
        ("timeout_ticks = 3", "timeout_ticks = 1001"),
        ("coarse = 4", "coarse = 1"),
        ("coarse = 4", "coarse = 34"),
        ("max_evals = 48", "max_evals = 0"),
        ("max_evals = 48", "max_evals = 100001"),
        ("sweeps = 2", "sweeps = 0"),
        ("sweeps = 2", "sweeps = 17"),
        ("d_side = 2.0", "d_side = nan"),
        ("d_side = 2.0", "d_side = 0.0"),
        ("p_threshold = 0.9", "p_threshold = 0.0"),
        ("p_threshold = 0.9", "p_threshold = 1.5"),
        ("p_threshold = 0.9", "p_threshold = nan"),
        ("loss = 0.0", "loss = nan"),
        ("loss = 0.0", "loss = -0.1"),
        ("loss = 0.0", "loss = 1.5"),
        ("delay_steps = 0", "delay_steps = 5"),
        ("delay_steps = 0", "delay_steps = -1"),
        (
            "delay_steps = 0",
            "delay_steps = 0\noutages = [{ from = 5, to = 0, start_step = 1 }]",
        ),
        (
            "delay_steps = 0",
            "delay_steps = 0\noutages = [{ from = 1, to = 1, start_step = 1 }]",
        ),
        (
            "delay_steps = 0",
            "delay_steps = 0\noutages = [{ from = 1, to = 0, start_step = 3, end_step = 3 }]",
        ),
        (
            "delay_steps = 0",
            "delay_steps = 0\noutages = [{ from = 1, to = 0, start_step = 1, both = true }]",
        ),
        ("delay_steps = 0", "delay_steps = 0\nduplicate = nan"),
        ("delay_steps = 0", "delay_steps = 0\nduplicate = 1.5"),
        ("delay_steps = 0", "delay_steps = 0\nforged_per_step = 1001"),
        ("delay_steps = 0", "delay_steps = 0\nreplayed_per_step = -1"),
        (
            "failures = []",
            "failures = [{ vehicle = 5, at_step = 1 }]",
        ),
    ];
    edits
        .iter()
        .enumerate()
        .map(|(k, (from, to))| {
            assert!(base.contains(from), "preset lacks {from:?}");
            let path = dir.join(format!("bad{k}.toml"));
            std::fs::write(&path, base.replacen(from, to, 1)).unwrap();
            (format!("{from} -> {to}"), path.to_str().unwrap().to_owned())
        })
        .collect()
}

/// Every command-line input path with a bad value (NaN, inf, negative, out of
/// range, unparsable, unknown preset, unreadable or malformed file, bad TOML
/// field): exit code 2, a message on stderr that is not a panic, nothing on stdout,
/// and no output directory.
#[test]
fn every_bad_value_is_a_usage_error_table() {
    let dir = temp_dir("table");
    let p = particles(&dir);
    let file = |name: &str, bytes: &[u8]| {
        let path = dir.join(name);
        std::fs::write(&path, bytes).unwrap();
        path.to_str().unwrap().to_owned()
    };
    let csv_files = [
        file("neg.csv", b"x,y,weight\n1,2,-1\n"),
        file("nan.csv", b"x,y,weight\nnan,2,1\n"),
        file("infw.csv", b"x,y,weight\n1,2,inf\n"),
        file("overw.csv", b"x,y,weight\n1,2,1e39\n"),
        file("hdr.csv", b"a,b,c\n1,2,3\n"),
        file("empty.csv", b""),
        file("norows.csv", b"x,y,weight\n"),
        file("zeros.csv", b"x,y,weight\n1,2,0\n3,4,0\n"),
        file("cols.csv", b"x,y,weight\n1,2,3,4\n"),
        file("text.csv", b"x,y,weight\n1,two,3\n"),
        file("binary.csv", b"\xff\xfe\x00x,y\n"),
        file("wide.csv", b"x,y,weight\n-3e38,0,1\n3e38,1,1\n"),
    ];
    let out = dir.join("never");
    let out_s = out.to_str().unwrap().to_owned();
    let png = dir.join("never.png").to_str().unwrap().to_owned();
    let d = dir.to_str().unwrap().to_owned();
    let non_utf8 = file("latin1.toml", b"name = \"caf\xe9\"\n");
    let malformed = file("malformed.toml", b"steps = [10\n");
    let empty_toml = file("empty.toml", b"");
    let bad_runs = dir.join("badruns");
    std::fs::create_dir_all(&bad_runs).unwrap();
    std::fs::write(bad_runs.join("runs.json"), "{\"runs\": [").unwrap();
    let bad_runs = bad_runs.to_str().unwrap().to_owned();

    let mut cases: Vec<(String, Vec<String>)> = Vec::new();
    let mut add = |why: &str, args: &[&str]| {
        cases.push((why.to_owned(), args.iter().map(|s| s.to_string()).collect()));
    };
    // filter
    for v in ["0", "5000", "-1", "abc", "1.5"] {
        add("filter --particles", &["filter", "--particles", v]);
    }
    for v in ["18446744073709551615", "100001", "-1", "x"] {
        add("filter --steps", &["filter", "--steps", v]);
    }
    for v in [
        "nan,1",
        "inf,1",
        "1",
        "1,2,3",
        "1e30,1e30",
        "-1,5",
        "41,5",
        "a,b",
        "",
    ] {
        add(
            "filter --target",
            &["filter", "--steps", "1", &format!("--target={v}")],
        );
    }
    for v in ["nan", "inf", "-1", "0", "1e30", "1e-30", "1e-45", "abc"] {
        add(
            "filter --sigma",
            &["filter", "--steps", "1", &format!("--sigma={v}")],
        );
    }
    for v in ["nan", "0", "-2", "inf", "-inf"] {
        add(
            "filter --d-side",
            &["filter", "--steps", "1", &format!("--d-side={v}")],
        );
    }
    for v in ["nan", "0", "-1", "1e-30", "inf"] {
        add(
            "filter --cell",
            &["filter", "--steps", "1", &format!("--cell={v}")],
        );
    }
    add("filter --seed", &["filter", "--seed=-1"]);
    add(
        "filter --particles-out",
        &[
            "filter",
            "--steps",
            "1",
            "--particles-out",
            "/nonexistent/dir/p.csv",
        ],
    );
    add("unknown option", &["filter", "--bogus"]);
    add("unknown command", &["fly"]);
    // mi
    let mi = |extra: &[&str]| {
        let mut v = vec!["mi", "--particles", p.as_str(), "--at", "1,1"];
        v.extend_from_slice(extra);
        v.into_iter().map(str::to_owned).collect::<Vec<String>>()
    };
    let mut add_owned = |why: &str, args: Vec<String>| cases.push((why.to_owned(), args));
    for v in ["nan", "inf", "-1", "0", "1e30", "1e-40", "abc"] {
        add_owned("mi --sigma", mi(&[&format!("--sigma={v}")]));
    }
    for v in ["0", "3", "1025", "-3", "abc"] {
        add_owned("mi --bins", mi(&[&format!("--bins={v}")]));
    }
    add_owned("mi --outlier bounded", mi(&["--outlier", "0.1"]));
    for v in ["nan", "1", "-0.1", "inf", "1.5"] {
        add_owned(
            "mi --outlier",
            mi(&["--sensor", "wrapped", &format!("--outlier={v}")]),
        );
    }
    for v in ["nan,1", "1", "1,2,3", "abc,1", "inf,inf", ""] {
        add_owned("mi --at", mi(&[&format!("--at={v}")]));
    }
    for v in ["1,1", "1,1:2", "nan,1:2,2", "1,1:2,2:3,3", "1,1:inf,2"] {
        add_owned("mi --pair", mi(&[&format!("--pair={v}")]));
    }
    add_owned("mi --sensor", mi(&["--sensor", "laser"]));
    add_owned("mi --method", mi(&["--method", "slow"]));
    let mut add = |why: &str, args: &[&str]| {
        cases.push((why.to_owned(), args.iter().map(|s| s.to_string()).collect()));
    };
    add("mi without --at", &["mi", "--particles", &p]);
    add("mi without --particles", &["mi", "--at", "1,1"]);
    add(
        "mi missing file",
        &["mi", "--particles", "/nonexistent.csv", "--at", "1,1"],
    );
    add("mi directory", &["mi", "--particles", &d, "--at", "1,1"]);
    for f in &csv_files {
        add(
            "mi bad particle file",
            &["mi", "--particles", f, "--at", "1,1"],
        );
    }
    // mi-map
    for v in [
        "nan,0,40,40",
        "0,0,40",
        "40,40,0,0",
        "-3e38,0,3e38,40",
        "0,0,0,40",
        "0,0,inf,40",
    ] {
        add(
            "mi-map --field",
            &[
                "mi-map",
                "--particles",
                &p,
                "--out",
                &png,
                &format!("--field={v}"),
            ],
        );
    }
    for v in ["0", "1", "401", "-1", "x"] {
        add(
            "mi-map --grid",
            &[
                "mi-map",
                "--particles",
                &p,
                "--out",
                &png,
                &format!("--grid={v}"),
            ],
        );
    }
    for o in ["m.jpg", "m"] {
        let path = dir.join(o);
        add(
            "mi-map --out extension",
            &[
                "mi-map",
                "--particles",
                &p,
                "--out",
                path.to_str().unwrap(),
                "--grid",
                "2",
            ],
        );
    }
    add(
        "mi-map --sigma",
        &["mi-map", "--particles", &p, "--out", &png, "--sigma=1e30"],
    );
    add(
        "mi-map bad file",
        &["mi-map", "--particles", &csv_files[0], "--out", &png],
    );
    // presets
    add("presets --show", &["presets", "--show", "nope"]);
    add("presets --show empty", &["presets", "--show", ""]);
    // run
    add(
        "run unknown preset",
        &["run", "--preset", "paper-9-single", "--out", &out_s],
    );
    add(
        "run missing file",
        &["run", "--scenario", "/nonexistent.toml", "--out", &out_s],
    );
    add("run directory", &["run", "--scenario", &d, "--out", &out_s]);
    add(
        "run non-UTF-8 file",
        &["run", "--scenario", &non_utf8, "--out", &out_s],
    );
    add(
        "run malformed TOML",
        &["run", "--scenario", &malformed, "--out", &out_s],
    );
    add(
        "run empty TOML",
        &["run", "--scenario", &empty_toml, "--out", &out_s],
    );
    add(
        "run preset and scenario",
        &[
            "run",
            "--preset",
            "paper-2-single",
            "--scenario",
            &malformed,
            "--out",
            &out_s,
        ],
    );
    add("run neither", &["run", "--out", &out_s]);
    add(
        "run --seed",
        &[
            "run",
            "--preset",
            "paper-2-single",
            "--seed=-1",
            "--out",
            &out_s,
        ],
    );
    add("run without --out", &["run", "--preset", "paper-2-single"]);
    // batch, merge, compare, bench
    for v in ["0", "-1", "18446744073709551615", "1000001", "abc"] {
        add(
            "batch --runs",
            &[
                "batch",
                "--preset",
                "paper-2-single",
                &format!("--runs={v}"),
                "--out",
                &out_s,
            ],
        );
    }
    for v in ["2/2", "0/0", "a/b", "1", "-1/2"] {
        add(
            "batch --shard",
            &[
                "batch",
                "--preset",
                "paper-2-single",
                "--runs",
                "2",
                &format!("--shard={v}"),
                "--out",
                &out_s,
            ],
        );
    }
    add(
        "batch --jobs",
        &[
            "batch",
            "--preset",
            "paper-2-single",
            "--runs",
            "2",
            "--jobs=-1",
            "--out",
            &out_s,
        ],
    );
    add(
        "batch bad scenario",
        &[
            "batch",
            "--scenario",
            &malformed,
            "--runs",
            "2",
            "--out",
            &out_s,
        ],
    );
    add("merge missing", &["merge", "/nonexistent-dir"]);
    add("merge malformed", &["merge", &bad_runs]);
    add("merge nothing", &["merge"]);
    for v in ["nope", "paper-2-stay,", "paper-2-stay,paper-9-x"] {
        add(
            "compare --presets",
            &["compare", "--presets", v, "--runs", "1", "--out", &out_s],
        );
    }
    for v in ["0", "1000001", "-1"] {
        add(
            "compare --runs",
            &[
                "compare",
                "--presets",
                "paper-2-stay",
                &format!("--runs={v}"),
                "--out",
                &out_s,
            ],
        );
    }
    for v in ["0", "1000001", "-1", "x"] {
        add(
            "faults --runs",
            &["faults", &format!("--runs={v}"), "--out", &out_s],
        );
    }
    for v in ["nan", "-0.5", "1.5", "inf", "0.5,x", ""] {
        add(
            "faults --levels",
            &[
                "faults",
                "--runs",
                "1",
                &format!("--levels={v}"),
                "--out",
                &out_s,
            ],
        );
    }
    add(
        "bench --plot without --sweep",
        &["bench", "--budget-ms", "0", "--plot", &out_s],
    );
    add("bench --budget-ms", &["bench", "--budget-ms=-1"]);
    // every bad scenario field, through run and batch
    for (why, path) in bad_scenarios(&dir) {
        add(
            &format!("run {why}"),
            &["run", "--scenario", &path, "--out", &out_s],
        );
        // batch and compare share the loader; batch also checks before any run.
        if why.contains("sigma = 1e30") || why.contains("v_max = 1e30") {
            add(
                &format!("batch {why}"),
                &["batch", "--scenario", &path, "--runs", "1", "--out", &out_s],
            );
        }
    }

    let mut failures = Vec::new();
    for (why, args) in &cases {
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = cosearch(&refs);
        let err = String::from_utf8_lossy(&o.stderr);
        let ok = o.status.code() == Some(2)
            && !err.trim().is_empty()
            && !err.contains("panicked")
            && o.stdout.is_empty()
            && !out.exists()
            && !std::path::Path::new(&png).exists();
        if !ok {
            failures.push(format!(
                "{why}: {args:?}\n  exit {:?}, stderr {:?}, stdout {:?}",
                o.status.code(),
                err,
                String::from_utf8_lossy(&o.stdout)
                    .chars()
                    .take(200)
                    .collect::<String>()
            ));
            let _ = std::fs::remove_dir_all(&out);
            let _ = std::fs::remove_file(&png);
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} cases were not clean usage errors:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}

/// The messages name the option at fault, also for values that parse as numbers
/// but cannot be used (huge, tiny, NaN, out of range).
#[test]
fn bad_values_are_named_in_the_message() {
    let dir = temp_dir("named");
    let p = particles(&dir);
    assert_usage_error(
        &cosearch(&["mi", "--particles", &p, "--at", "1,1", "--sigma=1e30"]),
        "sigma",
    );
    assert_usage_error(
        &cosearch(&["filter", "--steps", "18446744073709551615"]),
        "--steps",
    );
    for (arg, needle) in [
        ("--sigma=1e30", "--sigma"),
        ("--target=1e30,5", "--target"),
        ("--cell=1e-30", "--cell"),
        ("--d-side=nan", "--d-side"),
    ] {
        assert_usage_error(&cosearch(&["filter", "--steps", "1", arg]), needle);
    }
    let png = dir.join("m.png");
    assert_usage_error(
        &cosearch(&[
            "mi-map",
            "--particles",
            &p,
            "--out",
            png.to_str().unwrap(),
            "--field=-3e38,0,3e38,40",
        ]),
        "--field",
    );
    let wide = dir.join("wide.csv");
    std::fs::write(&wide, "x,y,weight\n-3e38,0,1\n3e38,1,1\n").unwrap();
    assert_usage_error(
        &cosearch(&["mi", "--particles", wide.to_str().unwrap(), "--at", "1,1"]),
        "wide.csv",
    );
    let base = String::from_utf8_lossy(&cosearch(&["presets", "--show", "paper-2-single"]).stdout)
        .to_string();
    let scen = dir.join("s.toml");
    for (from, to, needle) in [
        ("sigma = 0.1", "sigma = 1e30", "sensor.sigma"),
        ("v_max = 4.0", "v_max = 1e30", "dynamics.v_max"),
        (
            "entropy_cell = 1.0",
            "entropy_cell = 1e-30",
            "localization.entropy_cell",
        ),
        ("gamma = 2.0", "gamma = 1e30", "planner.gamma"),
        (
            "lo = [0.0, 0.0]\nhi = [40.0, 40.0]",
            "lo = [-3e38, 0.0]\nhi = [3e38, 40.0]",
            "field",
        ),
    ] {
        std::fs::write(&scen, base.replacen(from, to, 1)).unwrap();
        let out = dir.join("out");
        assert_usage_error(
            &cosearch(&[
                "run",
                "--scenario",
                scen.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ]),
            needle,
        );
        assert!(!out.exists());
    }
}

/// Legitimate extremes stay accepted: a particle file far from the origin (where
/// 1 m of padding is below f32 resolution) and a huge but finite candidate position.
#[test]
fn far_but_finite_input_is_accepted() {
    let dir = temp_dir("far");
    let far = dir.join("far.csv");
    std::fs::write(&far, "x,y,weight\n1e30,1e30,1\n").unwrap();
    let out = cosearch_ok(&[
        "mi",
        "--particles",
        far.to_str().unwrap(),
        "--at",
        "0,0",
        "--at=3e38,-3e38",
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for s in v["single"].as_array().unwrap() {
        assert!(s["mi_nats"].as_f64().unwrap().is_finite(), "{s}");
    }
}
