//! The paper's pictures of a mission, as PNG and SVG:
//!
//! - `trajectories`: vehicle paths with measurement rays, particles shaded by weight,
//!   target and estimate (Figs. 3-6 a);
//! - `timeseries`: entropy, MMSE error and P(D) against time (Figs. 3-6 b-d);
//! - `snapshots`: the field at steps 1, 3, 5 and 10 (Figs. 7-8).
//!
//! Their text is drawn with DejaVu Sans, built into the binary from
//! `host-sim/assets/fonts/` (license beside it) and registered with plotters once,
//! by [`register_fonts`]: no system font library or installed font is needed.

use crate::world::{Snapshot, Trace};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

type Res = Result<(), String>;

/// DejaVu Sans 2.37 (Bitstream Vera and Arev licenses, `assets/fonts/LICENSE`).
const SANS: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");

/// plotters draws text of size `s` with an em of `s / SIZE_PER_EM` pixels (its
/// `ttf` text and the SVG backend's `font-size` do).
const SIZE_PER_EM: f64 = 1.24;

/// The built-in font could not be registered with plotters.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FontError;

impl std::fmt::Display for FontError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("the built-in font DejaVuSans.ttf is not a usable TrueType font")
    }
}

impl std::error::Error for FontError {}

/// Registers the built-in DejaVu Sans as plotters' `sans-serif`, the family every
/// figure (and plotters' defaults) name. The first call registers, later calls
/// return its result; every figure writer of this crate calls it first.
pub fn register_fonts() -> Result<(), FontError> {
    static FONT: OnceLock<Option<Vec<u8>>> = OnceLock::new();
    static REGISTERED: OnceLock<Result<(), FontError>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            let bytes = FONT
                .get_or_init(|| with_plotters_em(SANS))
                .as_deref()
                .ok_or(FontError)?;
            plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
                .map_err(|_| FontError)
        })
        .clone()
}

/// `font` with its ascent raised so that ascent - descent is `SIZE_PER_EM` em.
/// plotters' `ab_glyph` text scales a size to ascent - descent (1.16 em for DejaVu
/// Sans), its `ttf` text to `SIZE_PER_EM` em; with this, text keeps its size and
/// width, and the layout its pixels. Not mended here: plotters 0.3.7 draws an
/// `ab_glyph` glyph without the whole pixels of its left side bearing, and its
/// baseline size / 2 below the text's top, not 0.76 em (1-2 px higher).
/// `None` if a table is missing or out of bounds.
fn with_plotters_em(font: &[u8]) -> Option<Vec<u8>> {
    let be16 = |at: usize| Some(u16::from_be_bytes([*font.get(at)?, *font.get(at + 1)?]));
    let be32 = |at: usize| Some((u32::from(be16(at)?) << 16) | u32::from(be16(at + 2)?));
    let table = |tag: &[u8; 4]| {
        (0..usize::from(be16(4)?)).find_map(|i| {
            let record = 12 + 16 * i;
            if font.get(record..record + 4)? == tag {
                usize::try_from(be32(record + 8)?).ok()
            } else {
                None
            }
        })
    };
    let units_per_em = f64::from(be16(table(b"head")? + 18)?);
    // ab_glyph (ttf-parser) reads OS/2's typographic metrics if its fsSelection
    // has USE_TYPO_METRICS (bit 7), else hhea's.
    let ascent_at = match table(b"OS/2") {
        Some(os2) if be16(os2 + 62)? & 0x80 != 0 => os2 + 68,
        _ => table(b"hhea")? + 4,
    };
    let descent = i64::from(be16(ascent_at + 2)? as i16);
    let ascent = i16::try_from((SIZE_PER_EM * units_per_em).round() as i64 + descent).ok()?;
    let mut out = font.to_vec();
    out.get_mut(ascent_at..ascent_at + 2)?
        .copy_from_slice(&ascent.to_be_bytes());
    Some(out)
}

/// Colours of up to eight vehicles.
const VEHICLE: [RGBColor; 8] = [
    RGBColor(230, 159, 0),
    RGBColor(0, 114, 178),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(213, 94, 0),
    RGBColor(86, 180, 233),
    RGBColor(240, 228, 66),
    RGBColor(0, 0, 0),
];

/// Length of a drawn measurement ray, metres.
const RAY: f32 = 12.0;

/// Writes all figures of `trace` into `dir`; returns the files written.
pub fn write_all(
    trace: &Trace,
    field: [[f32; 2]; 2],
    d_side: f32,
    dir: &Path,
) -> Result<Vec<PathBuf>, String> {
    let mut files = Vec::new();
    let last = trace.steps.len() as u32;
    let snap = trace.snapshots.iter().rev().find(|s| s.step <= last);
    files.extend(both(
        dir,
        "trajectories",
        (800, 800),
        TrajectoryFig {
            trace,
            field,
            snapshot: snap,
            upto: last,
        },
    )?);
    files.extend(both(
        dir,
        "timeseries",
        (900, 900),
        SeriesFig { trace, d_side },
    )?);
    files.extend(both(
        dir,
        "snapshots",
        (1000, 1000),
        SnapshotsFig { trace, field },
    )?);
    Ok(files)
}

/// Draws the field at step `upto`: the paths so far, rays, particles, target, estimate.
fn field_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    trace: &Trace,
    field: [[f32; 2]; 2],
    snapshot: Option<&Snapshot>,
    upto: u32,
    caption: &str,
) -> Res {
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    let [[x0, y0], [x1, y1]] = field;
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 18))
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(35)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(e)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("x [m]")
        .y_desc("y [m]")
        .draw()
        .map_err(e)?;
    if let Some(s) = snapshot {
        let wmax = s
            .weights
            .iter()
            .copied()
            .fold(0.0f32, f32::max)
            .max(f32::MIN_POSITIVE);
        chart
            .draw_series(s.particles.iter().zip(&s.weights).map(|(p, &w)| {
                let shade = 0.1 + 0.9 * f64::from(w / wmax);
                Circle::new((p[0], p[1]), 2, RGBColor(70, 90, 140).mix(shade).filled())
            }))
            .map_err(e)?;
    }
    let steps: Vec<_> = trace.steps.iter().filter(|s| s.step <= upto).collect();
    for st in &steps {
        for (m, z) in st.measurements.iter().filter_map(|m| Some((m, m.z?))) {
            let end = (m.from[0] + RAY * z.cos(), m.from[1] + RAY * z.sin());
            chart
                .draw_series(LineSeries::new(
                    [(m.from[0], m.from[1]), end],
                    RGBColor(150, 150, 150).stroke_width(1),
                ))
                .map_err(e)?;
        }
    }
    let n = trace.starts.len();
    for i in 0..n {
        let mut path: Vec<(f32, f32)> = steps
            .iter()
            .map(|s| (s.positions[i][0], s.positions[i][1]))
            .collect();
        if path.is_empty() {
            path.push((trace.starts[i][0], trace.starts[i][1]));
        }
        let c = VEHICLE[i % VEHICLE.len()];
        chart
            .draw_series(LineSeries::new(path.clone(), c.stroke_width(2)))
            .map_err(e)?
            .label(format!("vehicle {i}"))
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 15, y)], c.stroke_width(2)));
        chart
            .draw_series(path.iter().map(|&p| Circle::new(p, 3, RED.filled())))
            .map_err(e)?;
    }
    let t = trace.target;
    chart
        .draw_series(std::iter::once(Rectangle::new(
            [(t[0] - 0.6, t[1] - 0.6), (t[0] + 0.6, t[1] + 0.6)],
            RED.stroke_width(2),
        )))
        .map_err(e)?
        .label("target")
        .legend(|(x, y)| Rectangle::new([(x, y - 4), (x + 8, y + 4)], RED.stroke_width(2)));
    if let Some(st) = steps.last() {
        chart
            .draw_series(std::iter::once(Cross::new(
                (st.estimate[0], st.estimate[1]),
                7,
                BLUE.stroke_width(3),
            )))
            .map_err(e)?
            .label("estimate")
            .legend(|(x, y)| Cross::new((x + 4, y), 5, BLUE.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(e)?;
    Ok(())
}

struct TrajectoryFig<'a> {
    trace: &'a Trace,
    field: [[f32; 2]; 2],
    snapshot: Option<&'a Snapshot>,
    upto: u32,
}

struct SeriesFig<'a> {
    trace: &'a Trace,
    d_side: f32,
}

struct SnapshotsFig<'a> {
    trace: &'a Trace,
    field: [[f32; 2]; 2],
}

/// A figure drawable on any plotters backend.
trait Figure {
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Res;
}

impl Figure for TrajectoryFig<'_> {
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Res {
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let caption = format!(
            "{}: trajectories, measurements and particles",
            self.trace.scenario
        );
        field_panel(
            &root,
            self.trace,
            self.field,
            self.snapshot,
            self.upto,
            &caption,
        )?;
        root.present().map_err(|e| e.to_string())
    }
}

impl Figure for SeriesFig<'_> {
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Res {
        let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
        root.fill(&WHITE).map_err(e)?;
        let panels = root.split_evenly((3, 1));
        let steps = &self.trace.steps;
        let t_max = steps.len().max(1) as f32;
        let series: [(&str, Vec<(f32, f32)>); 3] = [
            (
                "(b) entropy [nats]",
                steps
                    .iter()
                    .map(|s| (s.step as f32, s.entropy_nats))
                    .collect(),
            ),
            (
                "(c) MMSE error [m]",
                steps.iter().map(|s| (s.step as f32, s.error_m)).collect(),
            ),
            (
                "(d) P(target in D)",
                steps.iter().map(|s| (s.step as f32, s.p_in_d)).collect(),
            ),
        ];
        for (k, (area, (label, pts))) in panels.iter().zip(series).enumerate() {
            let (mut lo, mut hi) = pts
                .iter()
                .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), p| {
                    (a.min(p.1), b.max(p.1))
                });
            if k == 2 {
                (lo, hi) = (0.0, 1.0);
            }
            if !(lo.is_finite() && hi.is_finite()) || hi <= lo {
                (lo, hi) = (lo.min(0.0), lo.max(0.0) + 1.0);
            }
            let pad = 0.05 * (hi - lo);
            let caption = if k == 2 {
                format!(
                    "{label}, D = {s} m x {s} m square at the estimate",
                    s = self.d_side
                )
            } else {
                label.to_string()
            };
            let mut chart = ChartBuilder::on(area)
                .caption(caption, ("sans-serif", 16))
                .margin(8)
                .x_label_area_size(28)
                .y_label_area_size(45)
                .build_cartesian_2d(0.5f32..t_max + 0.5, (lo - pad)..(hi + pad))
                .map_err(e)?;
            chart.configure_mesh().x_desc("step").draw().map_err(e)?;
            chart
                .draw_series(LineSeries::new(pts.clone(), BLUE.stroke_width(2)))
                .map_err(e)?;
            chart
                .draw_series(pts.iter().map(|&p| Circle::new(p, 3, BLUE.filled())))
                .map_err(e)?;
        }
        root.present().map_err(e)
    }
}

impl Figure for SnapshotsFig<'_> {
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Res {
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let panels = root.split_evenly((2, 2));
        for (area, (k, snap)) in panels.iter().zip(self.trace.snapshots.iter().enumerate()) {
            let letter = ["a", "b", "c", "d"][k.min(3)];
            let caption = format!("({letter}) step {}", snap.step);
            field_panel(
                area,
                self.trace,
                self.field,
                Some(snap),
                snap.step,
                &caption,
            )?;
        }
        root.present().map_err(|e| e.to_string())
    }
}

fn both(
    dir: &Path,
    stem: &str,
    size: (u32, u32),
    fig: impl Figure,
) -> Result<Vec<PathBuf>, String> {
    register_fonts().map_err(|e| e.to_string())?;
    let png = dir.join(format!("{stem}.png"));
    let svg = dir.join(format!("{stem}.svg"));
    fig.draw(BitMapBackend::new(&png, size).into_drawing_area())?;
    fig.draw(SVGBackend::new(&svg, size).into_drawing_area())?;
    Ok(vec![png, svg])
}

/// Localization rate and final P(D) against fault level, for `cosearch faults`:
/// `faults.png` and `faults.svg`.
pub fn write_faults(rows: &[crate::batch::FaultRow], dir: &Path) -> Result<Vec<PathBuf>, String> {
    both(dir, "faults", (800, 500), FaultsFig { rows })
}

/// Localization rate and final P(D) against the fault level (levelled rows only).
struct FaultsFig<'a> {
    rows: &'a [crate::batch::FaultRow],
}

impl Figure for FaultsFig<'_> {
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Res {
        let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
        root.fill(&WHITE).map_err(e)?;
        let mut chart = ChartBuilder::on(&root)
            .caption("paper-4-pairwise against fault level", ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(45)
            .build_cartesian_2d(-0.05f64..1.05, 0.0f64..1.05)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc("fault level (radio loss 50%, missing 20%, NaN 10%, inf 10% at 1)")
            .draw()
            .map_err(e)?;
        type Of = fn(&crate::batch::BatchSummary) -> f64;
        let series: [(&str, Of); 2] = [
            ("localized fraction", |b| b.localized_fraction),
            ("mean final P(D)", |b| b.p_in_d_final.mean.unwrap_or(0.0)),
        ];
        for (k, (label, y)) in series.into_iter().enumerate() {
            let c = VEHICLE[k % VEHICLE.len()];
            let pts: Vec<(f64, f64)> = self
                .rows
                .iter()
                .filter_map(|r| r.level.map(|l| (f64::from(l), y(&r.summary))))
                .collect();
            chart
                .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))
                .map_err(e)?
                .label(label)
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 15, y)], c.stroke_width(2)));
            chart
                .draw_series(pts.iter().map(|&p| Circle::new(p, 4, c.filled())))
                .map_err(e)?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(e)?;
        root.present().map_err(e)
    }
}

/// P(D) and error against time, one line per strategy, for `cosearch compare`.
pub fn write_compare(
    rows: &[crate::batch::CompareRow],
    dir: &Path,
) -> Result<Vec<PathBuf>, String> {
    both(dir, "compare", (900, 800), CompareFig { rows })
}

struct CompareFig<'a> {
    rows: &'a [crate::batch::CompareRow],
}

impl Figure for CompareFig<'_> {
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Res {
        let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
        root.fill(&WHITE).map_err(e)?;
        let panels = root.split_evenly((2, 1));
        let steps = self
            .rows
            .iter()
            .map(|r| r.summary.p_in_d.len())
            .max()
            .unwrap_or(1)
            .max(1);
        let err_max = self
            .rows
            .iter()
            .flat_map(|r| r.summary.error_m.iter().copied())
            .fold(1.0f64, f64::max);
        for (k, area) in panels.iter().enumerate() {
            let (title, hi) = if k == 0 {
                ("mean P(target in D)", 1.0)
            } else {
                ("mean MMSE error [m]", err_max * 1.05)
            };
            let mut chart = ChartBuilder::on(area)
                .caption(title, ("sans-serif", 18))
                .margin(10)
                .x_label_area_size(30)
                .y_label_area_size(45)
                .build_cartesian_2d(0.5f64..steps as f64 + 0.5, 0.0f64..hi)
                .map_err(e)?;
            chart.configure_mesh().x_desc("step").draw().map_err(e)?;
            for (i, r) in self.rows.iter().enumerate() {
                let ys = if k == 0 {
                    &r.summary.p_in_d
                } else {
                    &r.summary.error_m
                };
                let c = VEHICLE[i % VEHICLE.len()];
                chart
                    .draw_series(LineSeries::new(
                        ys.iter().enumerate().map(|(t, &y)| (t as f64 + 1.0, y)),
                        c.stroke_width(2),
                    ))
                    .map_err(e)?
                    .label(r.preset.clone())
                    .legend(move |(x, y)| {
                        PathElement::new([(x, y), (x + 15, y)], c.stroke_width(2))
                    });
            }
            chart
                .configure_series_labels()
                .position(if k == 0 {
                    SeriesLabelPosition::UpperLeft
                } else {
                    SeriesLabelPosition::UpperRight
                })
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .draw()
                .map_err(e)?;
        }
        root.present().map_err(e)
    }
}

/// Cost against N (Q = 256) and against Q (N = 1000), log-log, for the fast and
/// direct single MI and the bearings-only floor, from a `cosearch bench --sweep`
/// report: `stem.png` and `stem.svg` in `dir`.
pub fn write_bench(
    report: &cosearch_bench::report::Report,
    dir: &Path,
    stem: &str,
) -> Result<Vec<PathBuf>, String> {
    both(dir, stem, (900, 420), BenchFig { report })
}

struct BenchFig<'a> {
    report: &'a cosearch_bench::report::Report,
}

impl BenchFig<'_> {
    /// `(x, seconds)` of `op`/`variant` along N (Q = 256) or along Q (N = 1000).
    fn series(&self, op: &str, variant: &str, along_n: bool) -> Vec<(f64, f64)> {
        let mut v: Vec<(f64, f64)> = self
            .report
            .entries
            .iter()
            .filter(|e| e.op == op && e.variant == variant)
            .filter(|e| {
                if along_n {
                    e.q == 256 || e.q == 0
                } else {
                    e.n == 1000
                }
            })
            .map(|e| ((if along_n { e.n } else { e.q }) as f64, e.seconds))
            .collect();
        if !along_n {
            // Entries without a grid (the bearings floor) span the swept grids.
            if let Some(&(_, floor)) = v.iter().find(|p| p.0 == 0.0) {
                let qs = self
                    .report
                    .entries
                    .iter()
                    .filter(|e| e.q > 0)
                    .map(|e| e.q as f64);
                let (lo, hi) = qs.fold((f64::MAX, 0.0f64), |(a, b), q| (a.min(q), b.max(q)));
                v = vec![(lo, floor), (hi, floor)];
            }
        }
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
        v.dedup_by(|a, b| a.0 == b.0);
        v
    }
}

impl Figure for BenchFig<'_> {
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Res {
        let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
        root.fill(&WHITE).map_err(e)?;
        let panels = root.split_evenly((1, 2));
        let lines = [
            ("single MI", "direct", "direct single MI, O(N Q)"),
            ("single MI", "fast", "fast single MI, O(N + Q R)"),
            ("bearings only", "", "N bearings (the floor)"),
        ];
        for (k, area) in panels.iter().enumerate() {
            let along_n = k == 0;
            let all: Vec<(f64, f64)> = lines
                .iter()
                .flat_map(|(op, var, _)| self.series(op, var, along_n))
                .collect();
            if all.is_empty() {
                return Err("the report has no sweep: run `cosearch bench --sweep`".into());
            }
            let (x0, x1) = all
                .iter()
                .fold((f64::MAX, 0.0f64), |(a, b), p| (a.min(p.0), b.max(p.0)));
            let (y0, y1) = all
                .iter()
                .fold((f64::MAX, 0.0f64), |(a, b), p| (a.min(p.1), b.max(p.1)));
            let mut chart = ChartBuilder::on(area)
                .caption(
                    if along_n {
                        "cost against N (Q = 256)"
                    } else {
                        "cost against Q (N = 1000)"
                    },
                    ("sans-serif", 18),
                )
                .margin(10)
                .x_label_area_size(30)
                .y_label_area_size(55)
                .build_cartesian_2d(
                    (x0 / 1.3..x1 * 1.3).log_scale(),
                    (y0 / 2.0..y1 * 2.0).log_scale(),
                )
                .map_err(e)?;
            chart
                .configure_mesh()
                .x_desc(if along_n { "particles N" } else { "bins Q" })
                .x_labels(4)
                .x_label_formatter(&|v| format!("{v:.0}"))
                .y_desc("seconds per call")
                .y_label_formatter(&|v| format!("{v:.0e}"))
                .draw()
                .map_err(e)?;
            for (i, (op, var, label)) in lines.iter().enumerate() {
                let c = VEHICLE[i % VEHICLE.len()];
                let pts = self.series(op, var, along_n);
                chart
                    .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))
                    .map_err(e)?
                    .label(*label)
                    .legend(move |(x, y)| {
                        PathElement::new([(x, y), (x + 15, y)], c.stroke_width(2))
                    });
                chart
                    .draw_series(pts.iter().map(|&p| Circle::new(p, 3, c.filled())))
                    .map_err(e)?;
            }
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperLeft)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .draw()
                .map_err(e)?;
        }
        root.present().map_err(e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_built_in_font_registers_once_at_plotters_text_size() {
        assert_eq!(register_fonts(), Ok(()));
        assert_eq!(register_fonts(), Ok(()));
        // A DejaVu Sans digit advances 1303 of 2048 units: at size 248 an em is
        // 200 px, as with plotters' `ttf` text (unpatched ab_glyph: 1355 px).
        let font: FontDesc<'_> = ("sans-serif", 248.0).into();
        assert_eq!(font.box_size("0000000000").ok(), Some((1272, 200)));
    }

    #[test]
    fn a_truncated_font_is_refused() {
        assert_eq!(with_plotters_em(&[]), None);
        assert_eq!(with_plotters_em(&SANS[..100]), None);
        assert!(with_plotters_em(SANS).is_some());
    }
}
