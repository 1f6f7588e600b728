//! `cosearch mi-map`: a heat map of single-vehicle MI over the field, with the
//! particles drawn on it (darker = heavier), as PNG or SVG by the file extension.

use crate::input::InputError;
use crate::mi_cmd::Evaluator;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// The evaluated map: `values[row][col]` at cell centres, row 0 at the bottom.
#[derive(Debug, Clone)]
pub struct MiMap {
    /// Field corners `[x0, y0, x1, y1]`.
    pub field: [f32; 4],
    /// Cells per axis.
    pub cells: usize,
    /// MI in nats per cell, row-major from the bottom-left.
    pub values: Vec<f32>,
}

impl MiMap {
    /// Centre of cell `(col, row)`.
    pub fn center(&self, col: usize, row: usize) -> [f32; 2] {
        let [x0, y0, x1, y1] = self.field;
        let (dx, dy) = ((x1 - x0) / self.cells as f32, (y1 - y0) / self.cells as f32);
        [x0 + (col as f32 + 0.5) * dx, y0 + (row as f32 + 0.5) * dy]
    }

    /// Largest value and where it is.
    pub fn argmax(&self) -> ([f32; 2], f32) {
        let (k, v) =
            self.values
                .iter()
                .copied()
                .enumerate()
                .fold(
                    (0, f32::NEG_INFINITY),
                    |acc, (k, v)| if v > acc.1 { (k, v) } else { acc },
                );
        (self.center(k % self.cells, k / self.cells), v)
    }
}

/// Evaluates single-vehicle MI at every cell centre of an `cells x cells` grid.
pub fn evaluate(ev: &mut Evaluator, field: [f32; 4], cells: usize) -> Result<MiMap, InputError> {
    let [x0, y0, x1, y1] = field;
    if !(x1 > x0 && y1 > y0) {
        return Err(InputError("--field: need X0 < X1 and Y0 < Y1".into()));
    }
    if !((x1 - x0).is_finite() && (y1 - y0).is_finite()) {
        return Err(InputError(
            "--field: the width X1 - X0 and height Y1 - Y0 must be finite in f32".into(),
        ));
    }
    if !(2..=400).contains(&cells) {
        return Err(InputError(
            "--grid: cells per axis must be in 2..=400".into(),
        ));
    }
    let mut map = MiMap {
        field,
        cells,
        values: Vec::with_capacity(cells * cells),
    };
    for row in 0..cells {
        for col in 0..cells {
            let at = map.center(col, row);
            map.values.push(ev.single(at)?.mi_nats);
        }
    }
    Ok(map)
}

/// Draws the map and the particles to `out` (`.png` or `.svg`).
pub fn draw(map: &MiMap, ev: &Evaluator, out: &Path) -> Result<(), InputError> {
    let size = (820, 700);
    let result = match out.extension().and_then(|e| e.to_str()) {
        Some("svg") => draw_on(SVGBackend::new(out, size).into_drawing_area(), map, ev),
        Some("png") => draw_on(BitMapBackend::new(out, size).into_drawing_area(), map, ev),
        _ => {
            return Err(InputError(format!(
                "--out {}: extension must be .png or .svg",
                out.display()
            )))
        }
    };
    result.map_err(|e| InputError(format!("drawing {}: {e}", out.display())))
}

fn draw_on<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    map: &MiMap,
    ev: &Evaluator,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    crate::figures::register_fonts().map_err(|e| e.to_string())?;
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let (plot_area, bar_area) = root.split_horizontally(700);
    let [x0, y0, x1, y1] = map.field;
    let max = map.values.iter().copied().fold(0.0f32, f32::max).max(1e-6);
    let mut chart = ChartBuilder::on(&plot_area)
        .caption("single-vehicle MI I(z; theta) [nats]", ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(40)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(e)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 15))
        .x_desc("x [m]")
        .y_desc("y [m]")
        .draw()
        .map_err(e)?;
    let (dx, dy) = ((x1 - x0) / map.cells as f32, (y1 - y0) / map.cells as f32);
    chart
        .draw_series(map.values.iter().enumerate().map(|(k, &v)| {
            let [cx, cy] = map.center(k % map.cells, k / map.cells);
            let color = ViridisRGB::get_color_normalized(v, 0.0, max);
            Rectangle::new(
                [
                    (cx - 0.5 * dx, cy - 0.5 * dy),
                    (cx + 0.5 * dx, cy + 0.5 * dy),
                ],
                color.filled(),
            )
        }))
        .map_err(e)?;
    let wmax = ev
        .filter
        .weights()
        .iter()
        .fold(0.0f32, |m, &w| m.max(w))
        .max(f32::MIN_POSITIVE);
    chart
        .draw_series(
            ev.filter
                .states()
                .iter()
                .zip(ev.filter.weights())
                .filter(|(s, _)| s[0] >= x0 && s[0] <= x1 && s[1] >= y0 && s[1] <= y1)
                .map(|(s, w)| {
                    let shade = 0.15 + 0.85 * f64::from(w / wmax);
                    Circle::new((s[0], s[1]), 2, BLACK.mix(shade).filled())
                }),
        )
        .map_err(e)?;
    let (best, v) = map.argmax();
    chart
        .draw_series(std::iter::once(Cross::new(
            (best[0], best[1]),
            8,
            RED.stroke_width(3),
        )))
        .map_err(e)?
        .label(format!(
            "max {v:.3} nats at ({:.1}, {:.1})",
            best[0], best[1]
        ))
        .legend(|(x, y)| Cross::new((x, y), 6, RED.stroke_width(2)));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .label_font(("sans-serif", 15))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(e)?;

    // Colour bar.
    let mut bar = ChartBuilder::on(&bar_area)
        .margin_top(40)
        .margin_bottom(45)
        .margin_right(10)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0f32..1.0, 0.0f32..max)
        .map_err(e)?;
    bar.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 15))
        .y_desc("nats")
        .draw()
        .map_err(e)?;
    let steps = 100;
    bar.draw_series((0..steps).map(|i| {
        let (a, b) = (
            max * i as f32 / steps as f32,
            max * (i + 1) as f32 / steps as f32,
        );
        Rectangle::new(
            [(0.0, a), (1.0, b)],
            ViridisRGB::get_color_normalized(a, 0.0, max).filled(),
        )
    }))
    .map_err(e)?;
    root.present().map_err(e)?;
    Ok(())
}
