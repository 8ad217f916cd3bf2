//! Stacked line-plot figures sharing one time axis, written as SVG and PNG.

use crate::solve::metrics::extent;
use plotters::coord::ranged1d::ValueFormatter;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

/// One curve.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// Points (x, y).
    pub points: Vec<(f64, f64)>,
    /// Colour as RGB.
    pub color: (u8, u8, u8),
}

/// One panel: curves sharing a y axis.
#[derive(Clone, Debug)]
pub struct Panel {
    /// Y-axis label with unit, e.g. `"e [m]"`.
    pub y_label: String,
    /// Curves.
    pub series: Vec<Series>,
    /// Fixed y range (points outside are clipped); `None`: fitted to the data.
    pub y_range: Option<(f64, f64)>,
}

/// Panels stacked vertically over a common x axis.
#[derive(Clone, Debug)]
pub struct Figure {
    /// Title above the first panel.
    pub title: String,
    /// X-axis label with unit.
    pub x_label: String,
    /// Panels from top to bottom.
    pub panels: Vec<Panel>,
}

/// Plotting failed (an I/O or backend error).
#[derive(Debug, thiserror::Error)]
#[error("cannot draw {path}: {message}")]
pub struct PlotError {
    /// Target file.
    pub path: String,
    /// Backend message.
    pub message: String,
}

/// Blue, orange, green, red, purple, brown, pink, grey.
pub const PALETTE: [(u8, u8, u8); 8] = [
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
];

/// Keeps at most about `2 * buckets` points while preserving each bucket's extremes, so that a
/// 60 000-sample run plots as fast and looks the same as the full data.
pub fn decimate(points: &[(f64, f64)], buckets: usize) -> Vec<(f64, f64)> {
    if points.len() <= 2 * buckets || buckets == 0 {
        return points.to_vec();
    }
    let per = points.len().div_ceil(buckets);
    let mut out = Vec::with_capacity(2 * buckets + 2);
    for chunk in points.chunks(per) {
        let (mut lo, mut hi) = (0, 0);
        for (i, p) in chunk.iter().enumerate() {
            if p.1 < chunk[lo].1 {
                lo = i;
            }
            if p.1 > chunk[hi].1 {
                hi = i;
            }
        }
        let (a, b) = if lo <= hi { (lo, hi) } else { (hi, lo) };
        out.push(chunk[a]);
        if b != a {
            out.push(chunk[b]);
        }
    }
    out
}

const SIZE: (u32, u32) = (1200, 1400);

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // Bundled so that PNG text renders identically on any machine, with no system fonts.
        let bytes: &'static [u8] = include_bytes!("../../../../assets/fonts/DejaVuSans.ttf");
        // The bundled file is a valid TrueType font; should it ever fail, text is simply omitted.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, bytes);
    });
}

/// Writes the figure as SVG.
pub fn write_svg(fig: &Figure, path: &Path) -> Result<(), PlotError> {
    register_font();
    let root = SVGBackend::new(path, SIZE).into_drawing_area();
    draw(fig, root, 2).map_err(|message| PlotError {
        path: path.display().to_string(),
        message,
    })
}

/// Writes the figure as PNG.
pub fn write_png(fig: &Figure, path: &Path) -> Result<(), PlotError> {
    register_font();
    // One pixel wide: plotters' bitmap backend draws wider lines as polygons that break up on
    // steep, spiky data (the observer error at dead-zone crossings).
    write_bitmap(path, SIZE, |root| draw(fig, root, 1))
}

/// Paints a `size` [px] bitmap with `paint` and writes it to `path` as an 8-bit RGB PNG. Encoded
/// here rather than by plotters' `BitMapBackend::new(path)`, whose encoder tries all five PNG
/// filters on every row and keeps the best: that search was three quarters of the PNG's time.
/// One fixed filter (Sub) and fast deflate cost a fraction and suit flat plot backgrounds.
fn write_bitmap(
    path: &Path,
    size: (u32, u32),
    paint: impl FnOnce(DrawingArea<BitMapBackend<'_>, Shift>) -> Result<(), String>,
) -> Result<(), PlotError> {
    let fail = |message: String| PlotError {
        path: path.display().to_string(),
        message,
    };
    let mut rgb = vec![0u8; 3 * size.0 as usize * size.1 as usize];
    paint(BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area()).map_err(fail)?;
    let file = std::fs::File::create(path).map_err(|e| fail(e.to_string()))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), size.0, size.1);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_compression(png::Compression::Fast);
    enc.set_filter(png::FilterType::Sub);
    enc.set_adaptive_filter(png::AdaptiveFilterType::NonAdaptive);
    enc.write_header()
        .and_then(|mut w| w.write_image_data(&rgb).and_then(|()| w.finish()))
        .map_err(|e| fail(e.to_string()))
}

fn draw<DB: DrawingBackend>(
    fig: &Figure,
    root: DrawingArea<DB, Shift>,
    width: u32,
) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(err)?;
    let (title_area, body) = root.split_vertically(40);
    title_area
        .titled(&fig.title, ("sans-serif", 24))
        .map_err(err)?;
    let areas = body.split_evenly((fig.panels.len().max(1), 1));
    let (x0, x1) = extent(
        fig.panels
            .iter()
            .flat_map(|p| p.series.iter().flat_map(|s| s.points.iter().map(|q| q.0))),
    );
    let (x0, x1) = if x0.is_finite() && x1 > x0 {
        // A hair of room at the right end, so that a round last tick (60 s for samples ending
        // at 59.999 s) is drawn.
        (x0, x1 + 2e-3 * (x1 - x0))
    } else {
        (0.0, 1.0)
    };
    for (panel, area) in fig.panels.iter().zip(areas.iter()) {
        let (mut y0, mut y1) = extent(
            panel
                .series
                .iter()
                .flat_map(|s| s.points.iter().map(|q| q.1))
                .filter(|y| y.is_finite()),
        );
        if !(y0.is_finite() && y1.is_finite()) {
            (y0, y1) = (-1.0, 1.0);
        }
        if let Some((lo, hi)) = panel.y_range {
            (y0, y1) = (lo, hi);
        }
        let pad = if y1 > y0 {
            0.05 * (y1 - y0)
        } else {
            y0.abs().max(1e-12) * 0.1
        };
        let mut chart = ChartBuilder::on(area)
            .margin(12)
            .x_label_area_size(42)
            .y_label_area_size(95)
            .build_cartesian_2d(x0..x1, (y0 - pad)..(y1 + pad))
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc(fig.x_label.as_str())
            .y_desc(panel.y_label.as_str())
            .y_label_formatter(&|v| format_tick(*v))
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 16))
            .draw()
            .map_err(err)?;
        for s in &panel.series {
            let color = RGBColor(s.color.0, s.color.1, s.color.2);
            // A non-finite y (a diverged point) breaks the line into segments.
            let segments: Vec<&[(f64, f64)]> = s
                .points
                .split(|p| !p.1.is_finite())
                .filter(|seg| !seg.is_empty())
                .collect();
            let (ylo, yhi) = (y0 - pad, y1 + pad);
            for (k, seg) in segments.iter().enumerate() {
                // Clipped to a fixed range (plotters would draw outside the panel).
                let pts = seg.iter().map(|&(x, y)| (x, y.clamp(ylo, yhi)));
                let drawn = chart
                    .draw_series(LineSeries::new(pts, color.stroke_width(width)))
                    .map_err(err)?;
                if k == 0 {
                    drawn.label(s.label.as_str()).legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                    });
                }
            }
        }
        if !panel.series.is_empty() {
            legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        }
    }
    root.present().map_err(err)?;
    Ok(())
}

fn format_tick(v: f64) -> String {
    if v.abs() < 1e-15 {
        "0".into()
    } else if v.abs() >= 1e-2 && v.abs() < 1e4 {
        format!("{v:.3}")
            .trim_end_matches('0')
            .trim_end_matches('.')
            .to_string()
    } else {
        format!("{v:.2e}")
    }
}

/// Values on a grid: `z[j][i]` at `(x[i], y[j])`.
#[derive(Clone, Debug, PartialEq)]
pub struct Grid2 {
    /// X centres.
    pub x: Vec<f64>,
    /// Y centres.
    pub y: Vec<f64>,
    /// Values.
    pub z: Vec<Vec<f64>>,
    /// The x grid is log-spaced (drawn on a log axis).
    pub log_x: bool,
    /// The y grid is log-spaced.
    pub log_y: bool,
}

/// How a heatmap colours its cells.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum HeatScale {
    /// Sampled-data margin max |z|: blue inside the unit circle, red outside, boundary drawn.
    Stability,
    /// A positive metric on a log colour scale; NaN cells (diverged) grey.
    LogValue,
}

/// Writes a stability map as a heatmap (log axes): stable cells in blue, darker with more margin,
/// unstable cells in red, and the stability boundary (max |z| = 1) drawn in black.
pub fn write_heatmap(
    map: &crate::analysis::robust::StabilityMap,
    title: &str,
    x_label: &str,
    y_label: &str,
    path: &Path,
    png: bool,
) -> Result<(), PlotError> {
    let g = Grid2 {
        x: map.x.clone(),
        y: map.y.clone(),
        z: map.margin.clone(),
        log_x: true,
        log_y: true,
    };
    write_grid(&g, HeatScale::Stability, title, x_label, y_label, path, png)
}

/// Writes any [`Grid2`] as a heatmap with the given colour scale and a colour bar: log axes for
/// log grids, linear ones otherwise.
pub fn write_grid(
    map: &Grid2,
    scale: HeatScale,
    title: &str,
    x_label: &str,
    y_label: &str,
    path: &Path,
    png: bool,
) -> Result<(), PlotError> {
    register_font();
    let size = (900, 760);
    if png {
        return write_bitmap(path, size, |root| {
            draw_heatmap(map, scale, title, x_label, y_label, root)
        });
    }
    let res = {
        let root = SVGBackend::new(path, size).into_drawing_area();
        draw_heatmap(map, scale, title, x_label, y_label, root)
    };
    res.map_err(|message| PlotError {
        path: path.display().to_string(),
        message,
    })
}

/// Cell edges around the centres `v`: geometric midpoints on log axes, arithmetic ones otherwise;
/// the outer cells as wide as their neighbours.
fn cell_edges(v: &[f64], log: bool) -> Vec<f64> {
    let mid = |a: f64, b: f64| if log { (a * b).sqrt() } else { 0.5 * (a + b) };
    let mut e = Vec::with_capacity(v.len() + 1);
    let (first, last) = (v[0], v[v.len() - 1]);
    if v.len() > 1 {
        let (m0, m1) = (mid(v[0], v[1]), mid(v[v.len() - 2], last));
        e.push(if log {
            first * first / m0
        } else {
            2.0 * first - m0
        });
        for w in v.windows(2) {
            e.push(mid(w[0], w[1]));
        }
        e.push(if log {
            last * last / m1
        } else {
            2.0 * last - m1
        });
    } else if log {
        e.extend([first / 2.0, first * 2.0]);
    } else {
        let half = if first == 0.0 { 0.5 } else { 0.5 * first.abs() };
        e.extend([first - half, first + half]);
    }
    e
}

#[allow(clippy::too_many_arguments)]
fn draw_heatmap<DB: DrawingBackend>(
    map: &Grid2,
    scale: HeatScale,
    title: &str,
    x_label: &str,
    y_label: &str,
    root: DrawingArea<DB, Shift>,
) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(err)?;
    let (log_x, log_y) = (
        map.log_x && map.x.iter().all(|v| *v > 0.0),
        map.log_y && map.y.iter().all(|v| *v > 0.0),
    );
    let xe = cell_edges(&map.x, log_x);
    let ye = cell_edges(&map.y, log_y);
    let (xr, yr) = (xe[0]..xe[xe.len() - 1], ye[0]..ye[ye.len() - 1]);
    // The positive finite values span the log colour scale.
    let value_range = extent(
        map.z
            .iter()
            .flatten()
            .copied()
            .filter(|v| v.is_finite() && *v > 0.0),
    );
    let (main, bar) = root.split_horizontally(root.dim_in_pixel().0 as i32 - 150);
    let mut builder = ChartBuilder::on(&main);
    builder
        .caption(title, ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(80);
    let cells = Cells {
        map,
        scale,
        value_range,
        x_label,
        y_label,
        xe: &xe,
        ye: &ye,
    };
    match (log_x, log_y) {
        (true, true) => cells.paint(
            builder
                .build_cartesian_2d(xr.log_scale(), yr.log_scale())
                .map_err(err)?,
        )?,
        (true, false) => cells.paint(
            builder
                .build_cartesian_2d(xr.log_scale(), yr)
                .map_err(err)?,
        )?,
        (false, true) => cells.paint(
            builder
                .build_cartesian_2d(xr, yr.log_scale())
                .map_err(err)?,
        )?,
        (false, false) => cells.paint(builder.build_cartesian_2d(xr, yr).map_err(err)?)?,
    }
    colour_bar(&bar, scale, value_range)?;
    root.present().map_err(err)?;
    Ok(())
}

/// Grey of cells without a value (diverged): outside both colour maps.
const NO_VALUE: RGBColor = RGBColor(150, 150, 150);

fn rgb(c: colorous::Color) -> RGBColor {
    RGBColor(c.r, c.g, c.b)
}

/// The colour of a cell: viridis (perceptually uniform) on a log scale of the value for
/// [`HeatScale::LogValue`]; for [`HeatScale::Stability`], viridis over the decay per sample
/// `-ln |z|` (1e-4 to 1, log scale) inside the unit circle and a sequential red outside it.
fn cell_colour(scale: HeatScale, (vlo, vhi): (f64, f64), m: f64) -> RGBColor {
    match scale {
        HeatScale::LogValue => {
            if !(m.is_finite() && m > 0.0) {
                return NO_VALUE;
            }
            let k = if vhi > vlo {
                (m / vlo).ln() / (vhi / vlo).ln()
            } else {
                0.5
            };
            rgb(colorous::VIRIDIS.eval_continuous(k.clamp(0.0, 1.0)))
        }
        HeatScale::Stability => match stability_position(m) {
            Some(y) if y < 1.0 => rgb(colorous::VIRIDIS.eval_continuous(y)),
            Some(y) => rgb(colorous::REDS.eval_continuous(0.35 + 0.65 * (y - 1.0))),
            None => NO_VALUE,
        },
    }
}

/// Where |z| = m sits on the stability colour bar: [0, 1) inside the unit circle (0 for a decay
/// per sample of 1 or more, towards 1 as |z| -> 1), [1, 2] outside (2 for |z| >= e^2).
fn stability_position(m: f64) -> Option<f64> {
    if m.is_nan() {
        return None;
    }
    if m < 1.0 {
        let d = (-m.ln()).max(1e-4);
        Some((-d.log10() / 4.0).clamp(0.0, 0.999))
    } else {
        Some(1.0 + (m.ln() / 2.0).min(1.0))
    }
}

/// The inverse of [`stability_position`], for the colour bar's ticks.
fn stability_value(y: f64) -> f64 {
    if y < 1.0 {
        (-(10f64.powf(-4.0 * y))).exp()
    } else {
        (2.0 * (y - 1.0)).exp()
    }
}

/// A vertical colour bar beside a heatmap, with ticks in the value's own units.
fn colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    scale: HeatScale,
    range: (f64, f64),
) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let (lo, hi) = range;
    let (y0, y1, label) = match scale {
        HeatScale::Stability => (0.0, 2.0, "max |z|"),
        HeatScale::LogValue if lo.is_finite() && hi > lo => (lo.log10(), hi.log10(), "value (log)"),
        HeatScale::LogValue => (0.0, 1.0, "value"),
    };
    let mut chart = ChartBuilder::on(area)
        .margin_top(60)
        .margin_bottom(60)
        .margin_right(10)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..1.0, y0..y1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc(label)
        .y_labels(9)
        .y_label_formatter(&|y| match scale {
            HeatScale::Stability => format_tick(stability_value(*y)),
            HeatScale::LogValue => format_tick(10f64.powf(*y)),
        })
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 14))
        .draw()
        .map_err(err)?;
    let steps = 200;
    chart
        .draw_series((0..steps).map(|k| {
            let (a, b) = (
                y0 + (y1 - y0) * k as f64 / steps as f64,
                y0 + (y1 - y0) * (k + 1) as f64 / steps as f64,
            );
            let mid = 0.5 * (a + b);
            let colour = match scale {
                HeatScale::Stability => cell_colour(scale, range, stability_value(mid)),
                HeatScale::LogValue => cell_colour(scale, range, 10f64.powf(mid)),
            };
            Rectangle::new([(0.0, a), (1.0, b)], colour.filled())
        }))
        .map_err(err)?;
    if scale == HeatScale::Stability {
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(0.0, 1.0), (1.0, 1.0)],
                BLACK.stroke_width(3),
            )))
            .map_err(err)?;
    }
    if scale == HeatScale::LogValue {
        // The grey of diverged cells, shown below the bar.
        area.draw(&Rectangle::new([(20, 700), (50, 720)], NO_VALUE.filled()))
            .map_err(err)?;
        area.draw(&Text::new("diverged", (55, 703), ("sans-serif", 13)))
            .map_err(err)?;
    }
    Ok(())
}

/// What a heatmap draws on its chart, whichever the axes.
struct Cells<'a> {
    map: &'a Grid2,
    scale: HeatScale,
    /// Smallest and largest positive finite value.
    value_range: (f64, f64),
    x_label: &'a str,
    y_label: &'a str,
    xe: &'a [f64],
    ye: &'a [f64],
}

impl Cells<'_> {
    fn paint<'c, DB: DrawingBackend + 'c, X, Y>(
        &self,
        mut chart: ChartContext<'c, DB, Cartesian2d<X, Y>>,
    ) -> Result<(), String>
    where
        X: Ranged<ValueType = f64> + ValueFormatter<f64>,
        Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
    {
        let (map, scale, xe, ye) = (self.map, self.scale, self.xe, self.ye);
        let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(self.x_label)
            .y_desc(self.y_label)
            .x_label_formatter(&|v| format_tick(*v))
            .y_label_formatter(&|v| format_tick(*v))
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 16))
            .draw()
            .map_err(err)?;
        let color = |m: f64| cell_colour(scale, self.value_range, m);
        for (j, row) in map.z.iter().enumerate() {
            for (i, &m) in row.iter().enumerate() {
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(xe[i], ye[j]), (xe[i + 1], ye[j + 1])],
                        color(m).filled(),
                    )))
                    .map_err(err)?;
            }
        }
        if scale == HeatScale::LogValue {
            return Ok(());
        }
        // Boundary: edges between a stable and an unstable cell.
        let stable = |i: usize, j: usize| map.z[j][i] < 1.0;
        let mut segs = Vec::new();
        for j in 0..map.y.len() {
            for i in 0..map.x.len() {
                if i + 1 < map.x.len() && stable(i, j) != stable(i + 1, j) {
                    segs.push(vec![(xe[i + 1], ye[j]), (xe[i + 1], ye[j + 1])]);
                }
                if j + 1 < map.y.len() && stable(i, j) != stable(i, j + 1) {
                    segs.push(vec![(xe[i], ye[j + 1]), (xe[i + 1], ye[j + 1])]);
                }
            }
        }
        chart
            .draw_series(
                segs.into_iter()
                    .map(|s| PathElement::new(s, BLACK.stroke_width(3))),
            )
            .map_err(err)?
            .label("stability boundary, max |z| = 1 (red: unstable, grey: not computable)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(3)));
        legend(&mut chart, SeriesLabelPosition::LowerRight)
    }
}

/// The series legend, boxed on a translucent white ground.
fn legend<'c, DB: DrawingBackend + 'c, CT: CoordTranslate>(
    chart: &mut ChartContext<'c, DB, CT>,
    position: SeriesLabelPosition,
) -> Result<(), String> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .position(position)
        .draw()
        .map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each centre lies inside its cell, cells tile the axis without gaps, and on a uniform grid
    /// every cell has the same width (linear) or the same ratio (log).
    #[test]
    fn cell_edges_tile_the_axis() {
        for (v, log) in [
            (vec![0.0, 0.5, 1.0, 1.5], false),
            (vec![-2.0, 0.0, 2.0], false),
            (vec![1.0, 10.0, 100.0], true),
            (vec![3.0], false),
            (vec![0.0], false),
            (vec![3.0], true),
        ] {
            let e = cell_edges(&v, log);
            assert_eq!(e.len(), v.len() + 1);
            for (i, c) in v.iter().enumerate() {
                assert!(e[i] < *c && *c < e[i + 1], "{v:?} {e:?}");
            }
            let widths: Vec<f64> = e
                .windows(2)
                .map(|w| if log { w[1] / w[0] } else { w[1] - w[0] })
                .collect();
            assert!(
                widths.iter().all(|w| (w - widths[0]).abs() < 1e-12),
                "{widths:?}"
            );
        }
    }

    /// Decimation keeps every bucket's minimum and maximum, so peaks survive.
    #[test]
    fn decimation_keeps_extremes() {
        let pts: Vec<(f64, f64)> = (0..10_000)
            .map(|i| {
                (
                    i as f64,
                    if i == 4321 {
                        9.0
                    } else {
                        (i as f64 * 0.01).sin()
                    },
                )
            })
            .collect();
        let d = decimate(&pts, 100);
        assert!(d.len() <= 202);
        assert!(d.iter().any(|p| p.1 == 9.0));
        let min = pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
        assert!(d.iter().any(|p| p.1 == min));
    }
}
