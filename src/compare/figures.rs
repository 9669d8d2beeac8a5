//! The comparison's figures, drawn with plotters as SVG and PNG from one drawing routine,
//! and the maps of every dataset.
//!
//! Text is DejaVu Sans (the `dejavu` crate), registered with plotters' `ab_glyph` font
//! table, so a machine without system fonts draws the same PNGs; the SVGs name the
//! family `sans-serif` and leave drawing the text to the viewer.
//!
//! - [`figures_plot`]: Sack & Burgard's Fig. 3 as bars: a panel per metric (segments,
//!   runtime on a log axis, error per point), a row per dataset, a bar per method;
//! - [`sweep_plot`]: error per point against the number of segments, a panel per dataset,
//!   a line per swept method, each point labelled with the swept setting's value;
//! - [`side_by_side`]: the methods' PNG maps of one dataset at one scale, under titles;
//! - [`map_svg`]: one method's map as SVG, in metres with y up: the segments coloured by
//!   orientation over the points reduced to one per [`SVG_POINT_CELL_M`] cell (at most
//!   [`MAX_SVG_POINTS`] of those cells, every k-th, so the file stays below about
//!   100 kB), lines kept thin at any zoom.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use image::RgbImage;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::{CompareOptions, Comparison, MethodMaps, RunFigures};
use crate::error::{Error, Result};
use crate::extract::Method;
use crate::geom::Point2;
use crate::point_map::PointMap;
use crate::render::RenderConfig;
use crate::segment::Segment;

/// Width of the bar chart and of the sweep figure, pixels (SVG user units alike).
pub const FIGURE_WIDTH_PX: u32 = 1500;

/// Most points drawn in one SVG map.
pub const MAX_SVG_POINTS: usize = 6_000;

/// An SVG map draws one point per cell of this size, metres (the points of a wall seen
/// a thousand times are one dot, not a thousand).
pub const SVG_POINT_CELL_M: f64 = 0.1;

/// The font family every figure's text is drawn in.
const FAMILY: &str = "sans-serif";

/// Method colours (Tableau-like, dark enough on white), by the method's column.
const METHOD_COLOURS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 170, 190),
    RGBColor(227, 119, 194),
    RGBColor(140, 86, 75),
];

/// The colour of the method in column `i`.
fn method_colour(i: usize) -> RGBColor {
    METHOD_COLOURS[i % METHOD_COLOURS.len()]
}

/// Registers DejaVu Sans as plotters' `sans-serif` (once per process).
fn ensure_font() -> Result<()> {
    static OK: OnceLock<bool> = OnceLock::new();
    let ok = *OK.get_or_init(|| {
        plotters::style::register_font(FAMILY, FontStyle::Normal, dejavu::sans::regular()).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(Error::Image(
            "the bundled DejaVu Sans font did not load".into(),
        ))
    }
}

/// Text of `px` pixels per em. (Plotters draws a font of size `s` at `s / 1.24` pixels
/// per em in both backends.)
fn font(px: f64) -> TextStyle<'static> {
    TextStyle::from((FAMILY, px * 1.24).into_font())
}

type DrawResult<DB> =
    std::result::Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

fn plot_err(e: impl std::fmt::Display) -> Error {
    Error::Image(format!("plot: {e}"))
}

/// A figure that draws itself on any plotters backend.
trait Plot {
    /// Width and height, pixels.
    fn size(&self) -> (u32, u32);
    /// Draws the figure on `root` (of [`Self::size`]).
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB>;
}

/// A figure as SVG text and as PNG bytes.
#[derive(Debug, Clone)]
pub struct Figure {
    /// The SVG document.
    pub svg: String,
    /// The PNG file's bytes.
    pub png: Vec<u8>,
}

impl Figure {
    /// Writes `<stem>.svg` and `<stem>.png` into `dir`, each atomically.
    pub fn write(&self, dir: &Path, stem: &str) -> Result<[PathBuf; 2]> {
        let (svg, png) = (
            dir.join(format!("{stem}.svg")),
            dir.join(format!("{stem}.png")),
        );
        crate::output::write_atomic(&svg, self.svg.as_bytes())?;
        crate::output::write_atomic(&png, &self.png)?;
        Ok([svg, png])
    }
}

/// Draws `plot` twice: into an SVG string and into an RGB buffer encoded as PNG.
fn render_figure(plot: &impl Plot) -> Result<Figure> {
    ensure_font()?;
    let (w, h) = plot.size();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
        plot.draw(&root).map_err(plot_err)?;
        root.present().map_err(plot_err)?;
    }
    let mut buf = vec![255u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        plot.draw(&root).map_err(plot_err)?;
        root.present().map_err(plot_err)?;
    }
    let img = RgbImage::from_raw(w, h, buf).ok_or_else(|| plot_err("buffer size"))?;
    Ok(Figure {
        svg,
        png: crate::output::encode_png(&img)?,
    })
}

/// A row of coloured boxes with the methods' names (and a note after each) at `(x, y)`.
fn draw_legend<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    (x, y): (i32, i32),
    entries: &[(usize, String)],
) -> DrawResult<DB> {
    let style = font(18.0).pos(Pos::new(HPos::Left, VPos::Center));
    let mut x = x;
    for (colour, text) in entries {
        let c = method_colour(*colour);
        root.draw(&Rectangle::new([(x, y - 8), (x + 16, y + 8)], c.filled()))?;
        root.draw(&Text::new(text.clone(), (x + 24, y), style.clone()))?;
        let (tw, _) = root.estimate_text_size(text, &style)?;
        x += 24 + tw as i32 + 36;
    }
    Ok(())
}

/// A 1-2-5 step of about `range / 5`.
pub(crate) fn nice_step(range: f64) -> f64 {
    if !(range.is_finite() && range > 0.0) {
        return 1.0;
    }
    let raw = range / 5.0;
    let e = raw.log10().floor();
    let base = 10f64.powf(e);
    let f = raw / base;
    let m = if f <= 1.0 {
        1.0
    } else if f <= 2.0 {
        2.0
    } else if f <= 5.0 {
        5.0
    } else {
        10.0
    };
    m * base
}

/// A tick label: few digits, no trailing zeros.
pub(crate) fn tick_label(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    let s = if a >= 100.0 {
        format!("{v:.0}")
    } else if a >= 1.0 {
        format!("{v:.1}")
    } else if a >= 0.01 {
        format!("{v:.3}")
    } else {
        format!("{v:.0e}")
    };
    if s.contains('.') && !s.contains('e') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// The label of a tick at `v` on a log10 axis: the power of ten at whole exponents,
/// nothing between them.
fn log_tick_label(v: f64) -> String {
    if (v - v.round()).abs() < 1e-6 {
        tick_label(10f64.powi(v.round() as i32))
    } else {
        String::new()
    }
}

/// A tick label on a linear axis spanning `span`: as many decimals as a tenth of the
/// span needs, no trailing zeros.
pub(crate) fn range_label(v: f64, span: f64) -> String {
    let decimals = if span > 0.0 && span.is_finite() {
        (-(span / 10.0).log10()).ceil().clamp(0.0, 6.0) as usize
    } else {
        2
    };
    let s = format!("{v:.decimals$}");
    let s = if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    };
    if s == "-0" { "0".into() } else { s }
}

/// `v` rounded to two significant digits.
fn two_digits(v: f64) -> f64 {
    if !(v.is_finite() && v > 0.0) {
        return v;
    }
    let p = 10f64.powf(v.log10().floor() - 1.0);
    (v / p).round() * p
}

/// The range of the finite `values`, widened by `pad` of its span on each side (a span of
/// at least 10 % of the largest magnitude, so equal values get a range); `default` when
/// there are none.
fn padded(values: impl Iterator<Item = f64>, pad: f64, default: (f64, f64)) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if lo > hi {
        return default;
    }
    let span = (hi - lo).max(0.1 * hi.abs().max(lo.abs())).max(1e-9);
    (lo - pad * span, hi + pad * span)
}

/// Whole decades `[lo, hi]` (log10) around positive `values`; `hi > lo`.
fn decades(values: impl Iterator<Item = f64>, default: (f64, f64)) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite() && *v > 0.0) {
        lo = lo.min(v.log10().floor());
        hi = hi.max(v.log10().ceil());
    }
    if lo > hi {
        return default;
    }
    (lo, hi.max(lo + 1.0))
}

/// One panel of the bar chart.
struct Metric {
    /// Panel title.
    title: &'static str,
    /// Axis label, with the unit.
    axis: &'static str,
    /// Log axis.
    log: bool,
    /// `values[dataset][method]`.
    values: Vec<Vec<Option<f64>>>,
}

/// The bar chart: a panel per metric, a row per dataset, a bar per method.
struct BarChart {
    datasets: Vec<String>,
    methods: Vec<Method>,
    metrics: Vec<Metric>,
}

const BAR_PX: u32 = 14;
const LEGEND_PX: u32 = 50;
const AXIS_PX: u32 = 70;
const CAPTION_PX: u32 = 40;

impl BarChart {
    fn row_px(&self) -> u32 {
        self.methods.len().max(1) as u32 * BAR_PX + 14
    }
}

impl Plot for BarChart {
    fn size(&self) -> (u32, u32) {
        let rows = self.datasets.len().max(1) as u32;
        (
            FIGURE_WIDTH_PX,
            LEGEND_PX + CAPTION_PX + rows * self.row_px() + AXIS_PX + 20,
        )
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        root.fill(&WHITE)?;
        let entries: Vec<(usize, String)> = self
            .methods
            .iter()
            .enumerate()
            .map(|(i, m)| (i, m.to_string()))
            .collect();
        // The dataset names' column: as wide as the longest name.
        let name_style = font(16.0).pos(Pos::new(HPos::Right, VPos::Center));
        let mut label_px = 120u32;
        for d in &self.datasets {
            label_px = label_px.max(root.estimate_text_size(d, &name_style)?.0 + 24);
        }
        let label_px = label_px.min(FIGURE_WIDTH_PX / 3);
        draw_legend(root, (label_px as i32, 25), &entries)?;
        let (_, body) = root.split_vertically(LEGEND_PX);
        let (labels, plots) = body.split_horizontally(label_px);
        let n = self.datasets.len().max(1) as f64;
        let nm = self.methods.len().max(1) as f64;
        let panels = plots.split_evenly((1, self.metrics.len().max(1)));
        for (pi, (metric, area)) in self.metrics.iter().zip(&panels).enumerate() {
            let vals = metric.values.iter().flatten().flatten().copied();
            let (lo, hi) = if metric.log {
                decades(vals, (-3.0, 1.0))
            } else {
                let vmax = vals.filter(|v| v.is_finite()).fold(0.0, f64::max);
                let step = nice_step(vmax.max(1e-9));
                (0.0, (vmax / step).ceil().max(1.0) * step)
            };
            let mut chart = ChartBuilder::on(area)
                .caption(metric.title, font(22.0))
                .margin_left(20)
                .margin_right(40)
                .x_label_area_size(AXIS_PX)
                .build_cartesian_2d(lo..hi, 0.0..n)?;
            let linear_label = |v: &f64| range_label(*v, hi - lo);
            let log_label = |v: &f64| log_tick_label(*v);
            let mut mesh = chart.configure_mesh();
            mesh.disable_y_mesh()
                .y_labels(0)
                .x_desc(metric.axis)
                .label_style(font(16.0))
                .axis_desc_style(font(18.0));
            if metric.log {
                mesh.x_labels((hi - lo) as usize + 1)
                    .x_label_formatter(&log_label);
            } else {
                mesh.x_labels(6).x_label_formatter(&linear_label);
            }
            mesh.draw()?;
            // Row k from the top spans y in [n - k - 1, n - k]; bar j of it a strip.
            let bar_h = 0.8 / nm;
            for (k, row) in metric.values.iter().enumerate() {
                let top = n - k as f64 - 0.1;
                for (j, v) in row.iter().enumerate() {
                    let (y1, y0) = (top - j as f64 * bar_h, top - (j + 1) as f64 * bar_h);
                    let c = method_colour(j);
                    match v {
                        Some(v) if v.is_finite() && (!metric.log || *v > 0.0) => {
                            let x = if metric.log { v.log10() } else { *v };
                            chart.draw_series(std::iter::once(Rectangle::new(
                                [(lo, y0), (x.clamp(lo, hi), y1)],
                                c.filled(),
                            )))?;
                        }
                        _ => {
                            chart.draw_series(std::iter::once(Text::new(
                                "failed",
                                (lo, (y0 + y1) / 2.0),
                                font(14.0).color(&c).pos(Pos::new(HPos::Left, VPos::Center)),
                            )))?;
                        }
                    }
                }
            }
            if pi == 0 {
                // Dataset names left of the first panel, at the rows' heights.
                let (_, oy) = labels.get_base_pixel();
                for (k, name) in self.datasets.iter().enumerate() {
                    let (_, py) = chart.backend_coord(&(lo, n - k as f64 - 0.5));
                    labels.draw(&Text::new(
                        name.clone(),
                        (label_px as i32 - 12, py - oy),
                        name_style.clone(),
                    ))?;
                }
            }
        }
        Ok(())
    }
}

/// Sack & Burgard's Fig. 3 as bars: segments, runtime (log axis), error per point.
pub fn figures_plot(cmp: &Comparison) -> Result<Figure> {
    let get = |f: &dyn Fn(&RunFigures) -> f64| -> Vec<Vec<Option<f64>>> {
        cmp.datasets
            .iter()
            .map(|d| {
                cmp.methods
                    .iter()
                    .map(|m| {
                        d.runs
                            .iter()
                            .find(|r| r.method == *m)
                            .and_then(|r| r.figures.as_ref())
                            .map(f)
                    })
                    .collect()
            })
            .collect()
    };
    render_figure(&BarChart {
        datasets: cmp.datasets.iter().map(|d| d.name.clone()).collect(),
        methods: cmp.methods.clone(),
        metrics: vec![
            Metric {
                title: "Segments",
                axis: "segments (count)",
                log: false,
                values: get(&|f| f.segments as f64),
            },
            Metric {
                title: "Runtime",
                axis: "extraction + merge (s, log axis)",
                log: true,
                values: get(&|f| f.runtime_s),
            },
            Metric {
                title: "Error per point",
                axis: "mean distance to the map (cm)",
                log: false,
                values: get(&|f| f.error.mean_m * 100.0),
            },
        ],
    })
}

/// One swept method on one dataset: `(segments, error cm, setting value)` per run.
struct SweepLine {
    colour: usize,
    points: Vec<(f64, f64, f64)>,
}

/// The label of one or more nearby sweep points.
struct PointLabel {
    /// Where the first point is drawn, pixels.
    px: (i32, i32),
    /// Its data coordinates.
    at: (f64, f64),
    /// The swept values, comma-separated.
    text: String,
}

/// The pixel box `[x0, y0, x1, y1]` of a label of size `size` drawn at offset `off` from
/// its point `at`, anchored at its bottom left.
fn label_box(at: (i32, i32), off: (i32, i32), size: (i32, i32)) -> [i32; 4] {
    let (x, y) = (at.0 + off.0, at.1 + off.1);
    [x, y - size.1, x + size.0, y]
}

/// The offset of a label from its point: the first of right-above, right-below,
/// left-above, left-below and then farther above or below that overlaps no box of
/// `placed` and stays inside `bounds`; else the one that overlaps least.
fn place_label(
    at: (i32, i32),
    size: (i32, i32),
    placed: &[[i32; 4]],
    bounds: [i32; 4],
) -> (i32, i32) {
    let (w, h) = size;
    let candidates = [
        (6, -4),
        (6, h + 4),
        (-6 - w, -4),
        (-6 - w, h + 4),
        (6, -h - 8),
        (6, 2 * h + 8),
        (-6 - w, -h - 8),
        (-6 - w, 2 * h + 8),
    ];
    let overlap = |a: &[i32; 4], b: &[i32; 4]| {
        let dx = (a[2].min(b[2]) - a[0].max(b[0])).max(0);
        let dy = (a[3].min(b[3]) - a[1].max(b[1])).max(0);
        i64::from(dx) * i64::from(dy)
    };
    let cost = |off: (i32, i32)| {
        let b = label_box(at, off, size);
        let inside = [
            bounds[0].max(b[0]),
            bounds[1].max(b[1]),
            bounds[2].min(b[2]),
            bounds[3].min(b[3]),
        ];
        let outside = i64::from(w) * i64::from(h)
            - i64::from((inside[2] - inside[0]).max(0)) * i64::from((inside[3] - inside[1]).max(0));
        placed.iter().map(|p| overlap(p, &b)).sum::<i64>() + outside
    };
    candidates
        .iter()
        .copied()
        .min_by_key(|&off| cost(off))
        .unwrap_or((6, -4))
}

/// Error versus number of segments: a panel per dataset, a line per method.
struct SweepChart {
    /// Legend entries: the method's colour and what was swept.
    legend: Vec<(usize, String)>,
    /// Per dataset: its name and lines.
    panels: Vec<(String, Vec<SweepLine>)>,
}

impl SweepChart {
    fn cols(&self) -> u32 {
        3u32.min(self.panels.len().max(1) as u32)
    }
    fn panel_px(&self) -> (u32, u32) {
        let cols = self.cols();
        (FIGURE_WIDTH_PX / cols, if cols == 1 { 640 } else { 460 })
    }
}

impl Plot for SweepChart {
    fn size(&self) -> (u32, u32) {
        let rows = (self.panels.len() as u32).div_ceil(self.cols()).max(1);
        let legend_h = 34 * self.legend.len().max(1) as u32 + 16;
        (FIGURE_WIDTH_PX, legend_h + rows * self.panel_px().1)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        root.fill(&WHITE)?;
        for (i, e) in self.legend.iter().enumerate() {
            draw_legend(root, (20, 24 + 34 * i as i32), std::slice::from_ref(e))?;
        }
        let legend_h = 34 * self.legend.len().max(1) as u32 + 16;
        let (_, body) = root.split_vertically(legend_h);
        let rows = (self.panels.len() as u32).div_ceil(self.cols()).max(1);
        let areas = body.split_evenly((rows as usize, self.cols() as usize));
        for ((name, lines), area) in self.panels.iter().zip(&areas) {
            let all = || lines.iter().flat_map(|l| l.points.iter());
            // Tight ranges: log10 of the segment counts, and the errors.
            let (xlo, xhi) = padded(all().map(|p| p.0.log10()), 0.05, (0.0, 3.0));
            let (ylo, yhi) = padded(all().map(|p| p.1), 0.1, (0.0, 1.0));
            let ylo = ylo.max(0.0);
            let mut chart = ChartBuilder::on(area)
                .caption(name, font(20.0))
                .margin(12)
                .margin_right(40)
                .x_label_area_size(58)
                .y_label_area_size(70)
                .build_cartesian_2d(xlo..xhi, ylo..yhi)?;
            chart
                .configure_mesh()
                .x_labels(6)
                .x_label_formatter(&|v| tick_label(two_digits(10f64.powf(*v))))
                .y_labels(6)
                .y_label_formatter(&|v| range_label(*v, yhi - ylo))
                .x_desc("segments (count, log axis)")
                .y_desc("error per point (cm)")
                .label_style(font(15.0))
                .axis_desc_style(font(16.0))
                .draw()?;
            if all().next().is_none() {
                chart.draw_series(std::iter::once(Text::new(
                    "no successful runs",
                    ((xlo + xhi) / 2.0, (ylo + yhi) / 2.0),
                    font(16.0).pos(Pos::new(HPos::Center, VPos::Center)),
                )))?;
                continue;
            }
            // Lines and points first, then every label of the panel, each placed where
            // it overlaps no label placed before it (and stays in the plot).
            let mut placed: Vec<[i32; 4]> = Vec::new();
            let plot = chart.plotting_area().get_pixel_range();
            let bounds = [plot.0.start, plot.1.start, plot.0.end, plot.1.end];
            let mut texts = Vec::new();
            for line in lines {
                let c = method_colour(line.colour);
                let pts: Vec<(f64, f64, f64)> = line
                    .points
                    .iter()
                    .map(|&(s, e, v)| (s.log10(), e, v))
                    .collect();
                chart.draw_series(LineSeries::new(
                    pts.iter().map(|p| (p.0, p.1)),
                    c.stroke_width(2),
                ))?;
                chart.draw_series(
                    pts.iter()
                        .map(|&(x, y, _)| Circle::new((x, y), 4, c.filled())),
                )?;
                // One label per place: runs within a few pixels of each other (often
                // the same map) share one.
                let mut labels: Vec<PointLabel> = Vec::new();
                for &(x, y, v) in &pts {
                    let px = chart.backend_coord(&(x, y));
                    let near = |l: &&mut PointLabel| {
                        (l.px.0 - px.0).abs() <= 12 && (l.px.1 - px.1).abs() <= 12
                    };
                    match labels.iter_mut().find(near) {
                        Some(l) => l.text = format!("{}, {v}", l.text),
                        None => labels.push(PointLabel {
                            px,
                            at: (x, y),
                            text: format!("{v}"),
                        }),
                    }
                }
                texts.extend(labels.into_iter().map(|l| (l, c)));
            }
            for (l, c) in texts {
                let style = font(14.0).color(&c).pos(Pos::new(HPos::Left, VPos::Bottom));
                let (w, h) = area.estimate_text_size(&l.text, &style)?;
                let off = place_label(l.px, (w as i32, h as i32), &placed, bounds);
                placed.push(label_box(l.px, off, (w as i32, h as i32)));
                chart.draw_series(std::iter::once(
                    EmptyElement::at(l.at) + Text::new(l.text, off, style),
                ))?;
            }
        }
        Ok(())
    }
}

/// Error per point against the number of segments, a panel per dataset with sweeps;
/// each point is labelled with the swept setting's value.
pub fn sweep_plot(cmp: &Comparison) -> Result<Figure> {
    let colour = |m: Method| cmp.methods.iter().position(|x| *x == m).unwrap_or(0);
    let mut legend: Vec<(usize, String)> = Vec::new();
    for s in cmp.datasets.iter().flat_map(|d| d.sweeps.iter()) {
        let e = (
            colour(s.method),
            format!("{}: point labels are {}", s.method, s.path),
        );
        if !legend.contains(&e) {
            legend.push(e);
        }
    }
    let panels = cmp
        .datasets
        .iter()
        .filter(|d| !d.sweeps.is_empty())
        .map(|d| {
            let lines = d
                .sweeps
                .iter()
                .map(|s| SweepLine {
                    colour: colour(s.method),
                    points: s
                        .points
                        .iter()
                        .filter_map(|p| {
                            Some((p.segments? as f64, p.error_mean_m? * 100.0, p.value))
                        })
                        .filter(|(s, e, _)| *s > 0.0 && e.is_finite())
                        .collect(),
                })
                .collect();
            (d.name.clone(), lines)
        })
        .collect();
    render_figure(&SweepChart { legend, panels })
}

/// Pastes `src` into `dst` with its top-left corner at `(x, y)` (clipped).
fn paste(dst: &mut RgbImage, src: &RgbImage, x: u32, y: u32) {
    for (i, j, p) in src.enumerate_pixels() {
        let (u, v) = (x + i, y + j);
        if u < dst.width() && v < dst.height() {
            dst.put_pixel(u, v, *p);
        }
    }
}

/// The common extent of a dataset's points and every method's segments.
fn common_extent(map: &PointMap, maps: &MethodMaps) -> (Point2, Point2) {
    let all: Vec<Segment> = maps
        .iter()
        .filter_map(|(_, s)| s.as_ref())
        .flatten()
        .cloned()
        .collect();
    crate::render::extent(map, &all).unwrap_or((Point2::origin(), Point2::origin()))
}

/// The methods' maps of one dataset side by side at one scale, each under a title.
pub fn side_by_side(map: &PointMap, maps: &MethodMaps, opts: &CompareOptions) -> Result<RgbImage> {
    ensure_font()?;
    let base = &opts.config.render;
    let (lo, hi) = common_extent(map, maps);
    let avail = f64::from(opts.map_width_px.saturating_sub(2 * base.margin_px).max(50));
    let mpp = base
        .metres_per_pixel
        .max((hi.x - lo.x) / avail)
        .max((hi.y - lo.y) / (1.5 * avail));
    let rcfg = RenderConfig {
        metres_per_pixel: mpp,
        line_width_px: base.line_width_px.min(2.0),
        ..base.clone()
    };
    let title_h = 58u32;
    let gap = 12u32;
    let mut panels = Vec::new();
    for (method, segs) in maps {
        // Every panel gets the same extent: the points plus two corner markers.
        let mut m = PointMap {
            points: map.points.clone(),
            scans: Vec::new(),
        };
        m.points.push(lo);
        m.points.push(hi);
        let (img, sub) = match segs {
            Some(s) => (
                crate::render::render(&m, s, &rcfg)?,
                format!("{} segments", s.len()),
            ),
            None => (crate::render::render(&m, &[], &rcfg)?, "failed".to_string()),
        };
        panels.push((img, method.to_string(), sub));
    }
    let w: u32 = panels.iter().map(|(p, _, _)| p.width() + gap).sum::<u32>() + gap;
    let h: u32 = panels.iter().map(|(p, _, _)| p.height()).max().unwrap_or(1) + title_h;
    let mut out = RgbImage::from_pixel(w.max(1), h, image::Rgb([255, 255, 255]));
    let mut x = gap;
    for (p, _, _) in &panels {
        paste(&mut out, p, x, title_h);
        x += p.width() + gap;
    }
    let (w, h) = out.dimensions();
    let mut raw = out.into_raw();
    {
        let root = BitMapBackend::with_buffer(&mut raw, (w, h)).into_drawing_area();
        let mut x = gap as i32;
        for (p, title, sub) in &panels {
            root.draw(&Text::new(title.clone(), (x, 6), font(22.0)))
                .map_err(plot_err)?;
            root.draw(&Text::new(sub.clone(), (x, 34), font(16.0)))
                .map_err(plot_err)?;
            x += (p.width() + gap) as i32;
        }
        root.present().map_err(plot_err)?;
    }
    RgbImage::from_raw(w, h, raw).ok_or_else(|| plot_err("buffer size"))
}

/// One method's map as an SVG document: the segments coloured by orientation over a
/// subsample of the points, in the box `lo`-`hi` (metres, y up), with a scale bar.
pub fn map_svg(
    title: &str,
    map: &PointMap,
    segments: &[Segment],
    (lo, hi): (Point2, Point2),
) -> String {
    let margin = 0.02 * (hi.x - lo.x).max(hi.y - lo.y).max(1.0);
    let (x0, y0) = (lo.x - margin, -(hi.y + margin));
    // A strip below the map holds the scale bar.
    let (w, h) = (hi.x - lo.x + 2.0 * margin, hi.y - lo.y + 5.0 * margin);
    // Displayed 1000 px across the longer side; the viewer zooms from there.
    let scale = 1000.0 / w.max(h);
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" viewBox="{x0:.2} {y0:.2} {w:.2} {h:.2}" width="{:.0}" height="{:.0}">"#,
        w * scale,
        h * scale
    );
    let _ = writeln!(s, "<title>{}</title>", xml_escape(title));
    let _ = writeln!(
        s,
        "<style>path,line{{vector-effect:non-scaling-stroke;stroke-linecap:round}}</style>"
    );
    let _ = writeln!(
        s,
        r#"<rect x="{x0:.2}" y="{y0:.2}" width="{w:.2}" height="{h:.2}" fill="white"/>"#
    );
    // One dot per occupied cell, in the points' order (the first point of each cell).
    let mut seen = std::collections::HashSet::new();
    let cells: Vec<(i64, i64)> = map
        .points
        .iter()
        .filter(|p| p.x.is_finite() && p.y.is_finite())
        .map(|p| {
            (
                (p.x / SVG_POINT_CELL_M).floor() as i64,
                (p.y / SVG_POINT_CELL_M).floor() as i64,
            )
        })
        .filter(|c| seen.insert(*c))
        .collect();
    let stride = cells.len().div_ceil(MAX_SVG_POINTS).max(1);
    s.push_str(r##"<path stroke="#9a9a9a" stroke-width="1.5" fill="none" d=""##);
    for &(cx, cy) in cells.iter().step_by(stride) {
        let (x, y) = (
            (cx as f64 + 0.5) * SVG_POINT_CELL_M,
            (cy as f64 + 0.5) * SVG_POINT_CELL_M,
        );
        let _ = write!(s, "M{x:.2} {:.2}h0", -y);
    }
    s.push_str("\"/>\n<g stroke-width=\"2\">\n");
    for seg in segments {
        let [r, g, b] = crate::render::orientation_colour(seg.line.alpha_rad);
        let _ = writeln!(
            s,
            "<line x1=\"{:.3}\" y1=\"{:.3}\" x2=\"{:.3}\" y2=\"{:.3}\" stroke=\"#{r:02x}{g:02x}{b:02x}\"/>",
            seg.start.x, -seg.start.y, seg.end.x, -seg.end.y
        );
    }
    s.push_str("</g>\n");
    // Scale bar: a 1-2-5 length near a fifth of the width, bottom left.
    let len = nice_step(w);
    let (bx, by) = (lo.x, -(lo.y - 2.5 * margin));
    let _ = writeln!(
        s,
        "<path stroke=\"black\" stroke-width=\"2\" d=\"M{bx:.2} {by:.2}h{len}\"/>\
         <text x=\"{:.2}\" y=\"{:.2}\" font-family=\"sans-serif\" font-size=\"{:.2}\">{} m</text>",
        bx + len + margin * 0.5,
        by + margin * 0.8,
        2.4 * margin,
        tick_label(len)
    );
    s.push_str("</svg>\n");
    s
}

/// One SVG map file of a dataset.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct MapSvg {
    /// The method.
    pub method: Method,
    /// The file, relative to the output folder.
    pub file: String,
}

/// Writes `<dataset>.<method>.svg` for every method that ran, all in one extent; returns
/// the files written.
pub fn write_map_svgs(
    name: &str,
    map: &PointMap,
    maps: &MethodMaps,
    out_dir: &Path,
) -> Result<Vec<MapSvg>> {
    let extent = common_extent(map, maps);
    let mut out = Vec::new();
    for (method, segs) in maps {
        let Some(segs) = segs else { continue };
        let file = format!("{name}.{method}.svg");
        let title = format!("{name}: {method}, {} segments", segs.len());
        let svg = map_svg(&title, map, segs, extent);
        crate::output::write_atomic(&out_dir.join(&file), svg.as_bytes())?;
        out.push(MapSvg {
            method: *method,
            file,
        });
    }
    Ok(out)
}

/// Escapes text for XML and HTML.
pub(crate) fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}
