//! `BENCHMARKS.md` from a `cosearch bench` report: every figure in it comes from the
//! report, none is typed by hand.

use crate::report::{human, Entry, Report, SLICES};
use std::fmt::Write as _;

fn dash(v: usize) -> String {
    if v == 0 {
        "-".into()
    } else {
        v.to_string()
    }
}

fn row(out: &mut String, e: &Entry) {
    let _ = writeln!(
        out,
        "| {} | {} | {} | {} | {} | {} | {} |",
        e.op,
        if e.variant.is_empty() {
            "-"
        } else {
            &e.variant
        },
        dash(e.n),
        dash(e.q),
        dash(e.vehicles),
        e.calls,
        human(e.seconds)
    );
}

/// The table's order: by operation, then N, then Q (numerically); rows that tie keep
/// the report's order (fast before direct, vehicles ascending).
fn sorted(entries: &[Entry]) -> Vec<&Entry> {
    let mut rows: Vec<&Entry> = entries.iter().collect();
    rows.sort_by(|a, b| (&a.op, a.n, a.q).cmp(&(&b.op, b.n, b.q)));
    rows
}

/// The Markdown page: what is measured, on what and how to regenerate it, the
/// per-op table, the ratios against the targets and the MI agreement, and
/// the plot. `command` is the `cosearch bench` invocation that made `report`.
pub fn markdown(report: &Report, command: &str, commit: &str, plot: Option<&str>) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Benchmarks\n");
    let _ = writeln!(
        s,
        "What one call of each of core's operations costs: the MI paths, the particle \
         filter and the team's planning and full steps, in wall-clock time per call. \
         Measured on {} ({}), {} build, one thread, at commit {commit}.\n\n\
         Each op runs for its time budget in {} equal slices of at least one call; \
         the table gives the mean per call of the fastest slice, so a slow spell of a \
         shared machine does not count. \
         The fast single MI and its two bearings-only floors run their slices in turn. \
         The planning and team steps restore their agents from a template before every \
         call; that copy is timed on its own and subtracted. \
         The per-vehicle row counts only the vehicles' own calls. \
         The workloads are documented in `bench/src/lib.rs`; criterion versions of them \
         are in `bench/benches/core.rs` (`cargo bench -p cosearch-bench --features std`).\n\n\
         Regenerate with `bash scripts/benchmarks.sh` (it runs `{command}`); do not edit \
         this file by hand.\n",
        report.machine,
        report.clock,
        if cfg!(debug_assertions) {
            "debug (not release!)"
        } else {
            "release"
        },
        SLICES,
    );
    let _ = writeln!(s, "| op | variant | N | Q | vehicles | calls | per call |");
    let _ = writeln!(s, "| --- | --- | ---: | ---: | ---: | ---: | ---: |");
    for e in sorted(&report.entries) {
        row(&mut s, e);
    }
    let r = &report.ratios;
    let verdict = |ok: bool| if ok { "met" } else { "**missed**" };
    let _ = writeln!(s, "\n| ratio at N = 1000, Q = 256 | measured | target | |");
    let _ = writeln!(s, "| --- | ---: | ---: | --- |");
    let _ = writeln!(
        s,
        "| single MI, direct / fast | {:.0}x | >= 50x | {} |",
        r.single_direct_over_fast,
        verdict(r.single_direct_over_fast >= 50.0)
    );
    let _ = writeln!(
        s,
        "| single MI, fast / N bearings only | {:.2}x | <= 2x | {} |",
        r.single_fast_over_bearings,
        verdict(r.single_fast_over_bearings <= 2.0)
    );
    let _ = writeln!(
        s,
        "| single MI, fast / N bearings as the MI computes them (polynomial arctangent, \
         vectorized) | {:.2}x | none | the floor above is N exact `atan2f` bearings, \
         the sensor's h |",
        r.single_fast_over_mi_bearings,
    );
    let _ = writeln!(
        s,
        "| pair MI (64-bin grid), direct / fast | {:.0}x | >= 20x | {} |",
        r.pair_direct_over_fast,
        verdict(r.pair_direct_over_fast >= 20.0)
    );
    let planning = [
        (
            "planning step",
            "4-vehicle pairwise planning step, all rounds",
        ),
        (
            "planning step, per vehicle",
            "the same, per vehicle: the slowest vehicle's share of each tick, summed \
             (each vehicle on its own computer)",
        ),
    ];
    for (op, label) in planning {
        let found = report
            .entries
            .iter()
            .find(|e| e.op == op && e.variant == "pairwise" && e.vehicles == 4);
        if let Some(p) = found {
            let (t, ok) = (human(p.seconds), verdict(p.seconds <= 0.010));
            let _ = writeln!(s, "| {label} | {t} | <= 10 ms | {ok} |");
        }
    }
    let a = &report.agreement;
    let _ = writeln!(s, "\nMI on the benchmark cloud, fast against direct: {a}.");
    if let Some(p) = plot {
        let _ = writeln!(
            s,
            "\n![cost of the fast and direct single MI against N and Q, log-log]({p})\n\n\
             The direct path grows as N Q; the fast one as N plus a Q R convolution, a \
             constant factor above the bearings-only floor (the factor is in the ratio \
             table)."
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::{Agreement, Ratios};

    fn entry(op: &str, variant: &str, n: usize, q: usize, vehicles: usize) -> Entry {
        Entry {
            op: op.into(),
            variant: variant.into(),
            n,
            q,
            vehicles,
            calls: 3,
            seconds: 1e-3,
        }
    }

    #[test]
    fn rows_go_by_op_then_n_then_q_numerically() {
        // In the report's order (the sweep appends its sizes after the headline
        // ops); 1000 sorts before 256 as text, after it as a number.
        let entries = vec![
            entry("single MI", "fast", 1000, 256, 1),
            entry("single MI", "direct", 1000, 256, 1),
            entry("bearings only", "", 1000, 0, 1),
            entry("planning step", "single", 1000, 256, 2),
            entry("planning step", "pairwise", 1000, 256, 2),
            entry("filter update + resample", "", 256, 0, 0),
            entry("single MI", "fast", 256, 256, 1),
            entry("bearings only", "", 256, 0, 1),
            entry("filter update + resample", "", 4096, 0, 0),
            entry("single MI", "fast", 1000, 1024, 1),
            entry("single MI", "fast", 1000, 64, 1),
            entry("team step", "pairwise", 1000, 256, 4),
            entry("planning step, per vehicle", "pairwise", 1000, 256, 4),
        ];
        let report = Report {
            machine: "test machine".into(),
            clock: "wall clock".into(),
            entries,
            ratios: Ratios {
                single_direct_over_fast: 100.0,
                single_fast_over_bearings: 1.5,
                single_fast_over_mi_bearings: 3.0,
                pair_direct_over_fast: 30.0,
            },
            agreement: Agreement {
                single_fast: 0.5,
                single_direct: 0.5,
                pair_fast: 1.2,
                pair_direct: 1.2,
            },
        };
        let text = markdown(&report, "cosearch bench --sweep", "abc1234", None);
        let rows: Vec<(&str, &str, &str, &str)> = text
            .lines()
            .skip_while(|l| !l.starts_with("| --- | --- |"))
            .skip(1)
            .take_while(|l| l.starts_with("| "))
            .map(|l| {
                let c: Vec<&str> = l.split(" | ").collect();
                (c[0].trim_start_matches("| "), c[1], c[2], c[3])
            })
            .collect();
        assert_eq!(
            rows,
            [
                ("bearings only", "-", "256", "-"),
                ("bearings only", "-", "1000", "-"),
                ("filter update + resample", "-", "256", "-"),
                ("filter update + resample", "-", "4096", "-"),
                ("planning step", "single", "1000", "256"),
                ("planning step", "pairwise", "1000", "256"),
                ("planning step, per vehicle", "pairwise", "1000", "256"),
                ("single MI", "fast", "256", "256"),
                ("single MI", "fast", "1000", "64"),
                ("single MI", "fast", "1000", "256"),
                ("single MI", "direct", "1000", "256"),
                ("single MI", "fast", "1000", "1024"),
                ("team step", "pairwise", "1000", "256"),
            ]
        );
        // The header: what, on what, how to regenerate; the report's command in it.
        let header = text.split("| op |").next().unwrap();
        assert!(header.contains("on test machine (wall clock)"), "{header}");
        assert!(header.contains("at commit abc1234"), "{header}");
        assert!(
            header.contains("`bash scripts/benchmarks.sh` (it runs `cosearch bench --sweep`)"),
            "{header}"
        );
    }
}
