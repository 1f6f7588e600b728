//! What the tests that run the `cosearch` binary share.

use std::path::PathBuf;
use std::process::{Command, Output};

/// Runs `cosearch` with `args`.
pub fn cosearch(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_cosearch"))
        .args(args)
        .output()
        .expect("binary runs")
}

/// [`cosearch`], which must succeed (its stderr is the failure message).
pub fn cosearch_ok(args: &[&str]) -> Output {
    let out = cosearch(args);
    assert!(
        out.status.success(),
        "cosearch {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// An empty folder of the system's temporary folder, for this test process
/// (`suite` and `name` tell the tests apart).
pub fn temp_dir(suite: &str, name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cosearch-{suite}-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}
