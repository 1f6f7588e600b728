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
