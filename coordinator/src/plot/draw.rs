//! Figure primitives over plotters' SVG backend: a line chart with its legend beside the
//! plot (never over the data), and a cell map (heatmap, kymograph) with a colour bar.
//!
//! Every range is made finite and non-degenerate here, so plotters never sees a NaN or an
//! empty axis; non-finite data points break a line instead of being drawn.

use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::coord::Shift;
use plotters::element::{Drawable, PointCollection};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters_backend::{BackendCoord, DrawingErrorKind};

use super::PlotError;

/// The drawing area of a figure.
pub type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;
/// What plotters' drawing calls return.
pub type DrawResult<T = ()> = Result<T, DrawingAreaErrorKind<std::io::Error>>;

const FONT: &str = "sans-serif";
/// Width of the legend column right of a line chart, pixels.
const LEGEND_W: u32 = 250;
/// Width of the colour-bar column right of a cell map, pixels.
const BAR_W: u32 = 150;
/// Size of a figure, pixels.
pub const SIZE: (u32, u32) = (1100, 620);

/// Fill of a cell without a value.
pub const MISSING: RGBColor = RGBColor(190, 190, 190);
/// The closed-form fold levels (`+-V_fold`, `+-s_switch`, the folds of the limit cycle).
pub const REF_FOLD: RGBColor = RGBColor(30, 30, 30);
/// The closed-form landing levels (`+-V_switch+`, the slow manifold).
pub const REF_LAND: RGBColor = RGBColor(96, 96, 96);

/// tab10: distinct colours for up to ten series.
const TAB10: [(u8, u8, u8); 10] = [
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
    (188, 189, 34),
    (23, 190, 207),
];

/// viridis at five anchors, interpolated linearly. (plotters 0.3.7's `colormaps` feature
/// has a `ViridisRGB`, but with eight anchors and an end of (254, 232, 37), so its colours
/// differ from these, and it panics on NaN; it has no blue-white-red map for
/// [`diverging`]. The hand-written maps stay.)
const VIRIDIS: [(u8, u8, u8); 5] = [
    (68, 1, 84),
    (59, 82, 139),
    (33, 145, 140),
    (94, 201, 98),
    (253, 231, 37),
];

/// Colour `k` of `n` series: tab10 for up to ten, else a viridis gradient (tail to head).
pub fn palette(k: usize, n: usize) -> RGBColor {
    if n <= TAB10.len() {
        let (r, g, b) = TAB10[k % TAB10.len()];
        RGBColor(r, g, b)
    } else {
        viridis(0.9 * k as f64 / (n - 1).max(1) as f64)
    }
}

fn lerp(a: (u8, u8, u8), b: (u8, u8, u8), t: f64) -> RGBColor {
    let f = |x: u8, y: u8| (x as f64 + (y as f64 - x as f64) * t).round() as u8;
    RGBColor(f(a.0, b.0), f(a.1, b.1), f(a.2, b.2))
}

/// viridis at `t` in [0, 1] (clamped).
pub fn viridis(t: f64) -> RGBColor {
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let s = t * (VIRIDIS.len() - 1) as f64;
    let k = (s.floor() as usize).min(VIRIDIS.len() - 2);
    lerp(VIRIDIS[k], VIRIDIS[k + 1], s - k as f64)
}

/// Blue - white - red at `t` in [-1, 1] (clamped); white at 0.
pub fn diverging(t: f64) -> RGBColor {
    const BLUE: (u8, u8, u8) = (59, 76, 192);
    const WHITE_: (u8, u8, u8) = (255, 255, 255);
    const RED: (u8, u8, u8) = (180, 4, 38);
    let t = if t.is_finite() {
        t.clamp(-1.0, 1.0)
    } else {
        0.0
    };
    if t < 0.0 {
        lerp(WHITE_, BLUE, -t)
    } else {
        lerp(WHITE_, RED, t)
    }
}

/// A number for a tick or a legend: four significant digits, exponent form when large or
/// small.
pub fn fmt_num(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    if !v.is_finite() {
        return format!("{v}");
    }
    let a = v.abs();
    if !(1e-3..1e6).contains(&a) {
        let s = format!("{v:.3e}");
        // 1.000e4 -> 1e4, 2.500e-4 -> 2.5e-4
        match s.split_once('e') {
            Some((m, e)) if m.contains('.') => {
                format!("{}e{e}", m.trim_end_matches('0').trim_end_matches('.'))
            }
            _ => s,
        }
    } else {
        let decimals = (3 - a.log10().floor() as i32).max(0) as usize;
        let s = format!("{v:.decimals$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    }
}

/// A tick label on an axis spanning `span`: values within rounding error of 0 are "0".
fn tick(v: f64, span: f64) -> String {
    if v.abs() <= 1e-9 * span.abs() {
        "0".into()
    } else {
        fmt_num(v)
    }
}

/// Whether `v > 0` is 1, 2 or 5 times a power of ten: the labelled ticks of a logarithmic
/// axis spanning a decade or more (plotters puts a tick at every multiple, whose labels
/// would overlap).
fn one_two_five(v: f64) -> bool {
    if !(v > 0.0 && v.is_finite()) {
        return false;
    }
    let m = v / 10f64.powf(v.log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .iter()
        .any(|&k| (m - k).abs() <= 1e-6 * k)
}

/// The finite extent of `values`, if any.
pub fn extent(values: impl IntoIterator<Item = f64>) -> Option<(f64, f64)> {
    values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// The range of a logarithmic axis over the positive extent `e`: widened by a factor 1.2
/// on both sides, a factor 2 around a single value, `[0.1, 10]` without any.
fn log_extent(e: Option<(f64, f64)>) -> (f64, f64) {
    match e {
        Some((lo, hi)) if hi > lo => (lo / 1.2, hi * 1.2),
        Some((lo, _)) => (lo / 2.0, lo * 2.0),
        None => (0.1, 10.0),
    }
}

/// `(lo, hi)` widened by `frac` of its width on both sides; a degenerate, missing or
/// non-finite extent becomes a small finite interval around it.
pub fn padded(e: Option<(f64, f64)>, frac: f64) -> (f64, f64) {
    let Some((lo, hi)) = e else {
        return (-1.0, 1.0);
    };
    let scale = lo.abs().max(hi.abs());
    let w = hi - lo;
    if !w.is_finite() || !scale.is_finite() {
        return (-1.0, 1.0);
    }
    if w <= 1e-9 * scale || w == 0.0 {
        let mid = 0.5 * (lo + hi);
        let d = if scale > 0.0 { 0.05 * scale } else { 1.0 };
        return (mid - d, mid + d);
    }
    (lo - frac * w, hi + frac * w)
}

/// At most `2 * buckets` points of a sampled curve: the minimum and maximum of each bucket,
/// in time order, so fast jumps survive. A bucket with a non-finite value gets a NaN point
/// (a break in the line).
pub fn decimate(t: &[f64], y: &[f64], buckets: usize) -> Vec<(f64, f64)> {
    let n = t.len().min(y.len());
    if n <= 2 * buckets.max(1) {
        return (0..n).map(|k| (t[k], y[k])).collect();
    }
    let size = n.div_ceil(buckets.max(1));
    let mut out = Vec::with_capacity(2 * buckets + 2);
    let mut start = 0;
    while start < n {
        let end = (start + size).min(n);
        let (mut kmin, mut kmax) = (None::<usize>, None::<usize>);
        let mut broken = false;
        for k in start..end {
            if !(y[k].is_finite() && t[k].is_finite()) {
                broken = true;
                continue;
            }
            if kmin.is_none_or(|m| y[k] < y[m]) {
                kmin = Some(k);
            }
            if kmax.is_none_or(|m| y[k] > y[m]) {
                kmax = Some(k);
            }
        }
        if let (Some(a), Some(b)) = (kmin, kmax) {
            let (a, b) = (a.min(b), a.max(b));
            out.push((t[a], y[a]));
            if b != a {
                out.push((t[b], y[b]));
            }
        }
        if broken {
            out.push((f64::NAN, f64::NAN));
        }
        start = end;
    }
    out
}

/// A marker shape.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Marker {
    /// Filled circle.
    Dot,
    /// Hollow circle.
    Ring,
    /// Filled triangle pointing up.
    Up,
    /// Filled triangle pointing down.
    Down,
    /// Diagonal cross.
    Cross,
    /// Filled diamond.
    Diamond,
}

/// A marker of `size` (half-width, pixels) at `at`, as one element.
struct MarkerElement<C> {
    at: C,
    shape: Marker,
    size: i32,
    color: RGBAColor,
}

fn marker<C>(at: C, shape: Marker, size: i32, color: RGBAColor) -> MarkerElement<C> {
    MarkerElement {
        at,
        shape,
        size,
        color,
    }
}

impl<'a, C> PointCollection<'a, C> for &'a MarkerElement<C> {
    type Point = &'a C;
    type IntoIter = std::iter::Once<&'a C>;
    fn point_iter(self) -> Self::IntoIter {
        std::iter::once(&self.at)
    }
}

impl<C, DB: DrawingBackend> Drawable<DB> for MarkerElement<C> {
    fn draw<I: Iterator<Item = BackendCoord>>(
        &self,
        mut pos: I,
        backend: &mut DB,
        _: (u32, u32),
    ) -> Result<(), DrawingErrorKind<DB::ErrorType>> {
        let Some((x, y)) = pos.next() else {
            return Ok(());
        };
        let s = self.size;
        let filled = self.color.filled();
        let line = self.color.stroke_width(2);
        match self.shape {
            Marker::Dot => backend.draw_circle((x, y), s.unsigned_abs(), &filled, true),
            Marker::Ring => backend.draw_circle((x, y), s.unsigned_abs(), &line, false),
            Marker::Up => {
                backend.fill_polygon(vec![(x - s, y + s), (x + s, y + s), (x, y - s)], &filled)
            }
            Marker::Down => {
                backend.fill_polygon(vec![(x - s, y - s), (x + s, y - s), (x, y + s)], &filled)
            }
            Marker::Cross => {
                backend.draw_line((x - s, y - s), (x + s, y + s), &line)?;
                backend.draw_line((x - s, y + s), (x + s, y - s), &line)
            }
            Marker::Diamond => backend.fill_polygon(
                vec![(x, y - s), (x + s, y), (x, y + s), (x - s, y)],
                &filled,
            ),
        }
    }
}

/// How a series is drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Stroke {
    /// A solid line of this width.
    Solid(u32),
    /// A dashed line: width, dash and gap lengths in pixels.
    Dashed(u32, i32, i32),
    /// Markers of this shape and half-width, unconnected.
    Markers(Marker, i32),
}

/// One data series of a line chart.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend text; `None` keeps it out of the legend.
    pub label: Option<String>,
    /// Colour (with opacity).
    pub color: RGBAColor,
    /// Line or markers.
    pub stroke: Stroke,
    /// The data; a non-finite point breaks a line.
    pub points: Vec<(f64, f64)>,
}

impl Series {
    /// A solid line.
    pub fn line(label: Option<String>, color: RGBAColor, width: u32, p: Vec<(f64, f64)>) -> Self {
        Series {
            label,
            color,
            stroke: Stroke::Solid(width),
            points: p,
        }
    }

    /// A horizontal dashed line at `y` across `x`.
    pub fn hline(label: Option<String>, color: RGBColor, dash: i32, y: f64, x: (f64, f64)) -> Self {
        Series {
            label,
            color: color.to_rgba(),
            stroke: Stroke::Dashed(1, dash, dash.max(4) * 2 / 3),
            points: vec![(x.0, y), (x.1, y)],
        }
    }

    /// Markers.
    pub fn markers(
        label: Option<String>,
        color: RGBAColor,
        m: Marker,
        size: i32,
        p: Vec<(f64, f64)>,
    ) -> Self {
        Series {
            label,
            color,
            stroke: Stroke::Markers(m, size),
            points: p,
        }
    }
}

/// Tick labels of a categorical axis: value `k` (an integer) is labelled `labels[k]`.
fn category(labels: &[String], v: f64) -> String {
    let k = v.round();
    if (v - k).abs() < 1e-6 && k >= 0.0 && (k as usize) < labels.len() {
        labels[k as usize].clone()
    } else {
        String::new()
    }
}

/// A line chart: data series on linear (or logarithmic x) axes, legend and notes beside.
#[derive(Clone, Debug, Default)]
pub struct LineChart {
    /// Title above plot and legend.
    pub title: String,
    /// x-axis label.
    pub x_label: String,
    /// y-axis label.
    pub y_label: String,
    /// Drawn in order (later on top).
    pub series: Vec<Series>,
    /// Logarithmic x axis (the x range must then be positive).
    pub log_x: bool,
    /// Logarithmic y axis (only the positive y values set its range).
    pub log_y: bool,
    /// Categorical x axis: point `k` is labelled `x_categories[k]`.
    pub x_categories: Option<Vec<String>>,
    /// Fixed x range; default: the data's, padded by 3 %.
    pub x_range: Option<(f64, f64)>,
    /// Fixed y range; default: the data's, padded by 5 %.
    pub y_range: Option<(f64, f64)>,
    /// Lines of text under the legend.
    pub notes: Vec<String>,
}

impl LineChart {
    fn data_extent(&self, pick: impl Fn(&(f64, f64)) -> f64) -> Option<(f64, f64)> {
        extent(self.series.iter().flat_map(|s| s.points.iter().map(&pick)))
    }

    /// The extent of the positive values of one coordinate (a logarithmic axis).
    fn data_extent_positive(&self, pick: impl Fn(&(f64, f64)) -> f64) -> Option<(f64, f64)> {
        extent(
            self.series
                .iter()
                .flat_map(|s| s.points.iter().map(&pick))
                .filter(|&v| v > 0.0),
        )
    }

    /// Draw into `root` (the whole figure).
    pub fn draw(&self, root: &Area) -> DrawResult {
        root.fill(&WHITE)?;
        let body = root.titled(&self.title, (FONT, 22))?;
        let (w, _) = body.dim_in_pixel();
        let (main, side) = body.split_horizontally(w.saturating_sub(LEGEND_W));

        let (x0, x1) = match (self.x_range, &self.x_categories) {
            (Some(r), _) => padded(Some(r), 0.0),
            (None, Some(c)) => (-0.5, c.len().max(1) as f64 - 0.5),
            (None, None) if self.log_x => log_extent(self.data_extent_positive(|p| p.0)),
            (None, None) => padded(self.data_extent(|p| p.0), 0.03),
        };
        let (y0, y1) = match self.y_range {
            Some(r) => padded(Some(r), 0.0),
            None if self.log_y => log_extent(self.data_extent_positive(|p| p.1)),
            None => padded(self.data_extent(|p| p.1), 0.05),
        };
        let log_x = self.log_x && x0 > 0.0 && x1 > x0;
        let log_y = self.log_y && y0 > 0.0 && y1 > y0;
        let log = (log_x, log_y);
        match log {
            (true, true) => self.draw_in(&main, (x0..x1).log_scale(), (y0..y1).log_scale(), log)?,
            (true, false) => self.draw_in(&main, (x0..x1).log_scale(), y0..y1, log)?,
            (false, true) => self.draw_in(&main, x0..x1, (y0..y1).log_scale(), log)?,
            (false, false) => self.draw_in(&main, x0..x1, y0..y1, log)?,
        }
        draw_legend(&side, &self.series, &self.notes)
    }

    /// Draw on the axes `x_spec`, `y_spec`; `log`: whether each is logarithmic.
    fn draw_in<X, Y>(&self, area: &Area, x_spec: X, y_spec: Y, log: (bool, bool)) -> DrawResult
    where
        X: AsRangedCoord<Value = f64>,
        X::CoordDescType: ValueFormatter<f64>,
        Y: AsRangedCoord<Value = f64>,
        Y::CoordDescType: ValueFormatter<f64>,
    {
        let mut chart = ChartBuilder::on(area)
            .margin(12)
            .x_label_area_size(52)
            .y_label_area_size(78)
            .build_cartesian_2d(x_spec, y_spec)?;
        let cats = self.x_categories.clone().unwrap_or_default();
        let (xr, yr) = (chart.x_range(), chart.y_range());
        let (x_span, y_span) = (xr.end - xr.start, yr.end - yr.start);
        let (x_sparse, y_sparse) = (
            log.0 && xr.end >= 10.0 * xr.start,
            log.1 && yr.end >= 10.0 * yr.start,
        );
        let x_fmt = |v: &f64| {
            if self.x_categories.is_some() {
                category(&cats, *v)
            } else if x_sparse && !one_two_five(*v) {
                String::new()
            } else {
                tick(*v, x_span)
            }
        };
        let y_fmt = |v: &f64| {
            if y_sparse && !one_two_five(*v) {
                String::new()
            } else {
                tick(*v, y_span)
            }
        };
        let mut mesh = chart.configure_mesh();
        mesh.x_desc(self.x_label.as_str())
            .y_desc(self.y_label.as_str())
            .axis_desc_style((FONT, 18))
            .label_style((FONT, 14))
            .bold_line_style(BLACK.mix(0.10))
            .light_line_style(BLACK.mix(0.03))
            .x_label_formatter(&x_fmt)
            .y_label_formatter(&y_fmt);
        if let Some(c) = &self.x_categories {
            mesh.x_labels(c.len().clamp(1, 15));
        }
        // A logarithmic axis gets a tick at every multiple of each power of ten (plotters
        // thins them to the label count); the 1-2-5 ones are labelled.
        if x_sparse {
            mesh.x_labels(40);
        }
        if y_sparse {
            mesh.y_labels(40);
        }
        mesh.draw()?;

        for s in &self.series {
            match s.stroke {
                Stroke::Solid(w) => {
                    for run in finite_runs(&s.points) {
                        if let [p] = run[..] {
                            // A lone sample: a dot, since a line of one point is invisible.
                            chart.draw_series([marker(p, Marker::Dot, 2 + w as i32, s.color)])?;
                        } else {
                            chart.draw_series(LineSeries::new(run, s.color.stroke_width(w)))?;
                        }
                    }
                }
                Stroke::Dashed(w, dash, gap) => {
                    for run in finite_runs(&s.points) {
                        chart.draw_series(DashedLineSeries::new(
                            run,
                            dash,
                            gap,
                            s.color.stroke_width(w),
                        ))?;
                    }
                }
                Stroke::Markers(m, size) => {
                    chart.draw_series(
                        s.points
                            .iter()
                            .filter(|p| p.0.is_finite() && p.1.is_finite())
                            .map(|&p| marker(p, m, size, s.color)),
                    )?;
                }
            }
        }
        Ok(())
    }
}

/// The maximal runs of finite points.
fn finite_runs(points: &[(f64, f64)]) -> Vec<Vec<(f64, f64)>> {
    points
        .split(|p| !(p.0.is_finite() && p.1.is_finite()))
        .filter(|r| !r.is_empty())
        .map(<[_]>::to_vec)
        .collect()
}

/// `text` cut to `width` characters, the cut marked by an ellipsis.
fn truncate(text: &str, width: usize) -> String {
    if text.chars().count() <= width {
        text.to_string()
    } else {
        let mut s: String = text.chars().take(width.saturating_sub(1)).collect();
        s.push('…');
        s
    }
}

/// Split `text` into lines of at most `width` characters at spaces.
fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut lines = Vec::new();
    let mut line = String::new();
    for word in text.split_whitespace() {
        if !line.is_empty() && line.chars().count() + 1 + word.chars().count() > width {
            lines.push(std::mem::take(&mut line));
        }
        if !line.is_empty() {
            line.push(' ');
        }
        line.push_str(word);
    }
    if !line.is_empty() {
        lines.push(line);
    }
    lines
}

/// The legend column: one row per labelled series (a sample of its stroke and the label),
/// then the notes, wrapped.
fn draw_legend(area: &Area, series: &[Series], notes: &[String]) -> DrawResult {
    const ROW: i32 = 24;
    let (_, h) = area.dim_in_pixel();
    let h = h as i32;
    let text = TextStyle::from((FONT, 15).into_font()).pos(Pos::new(HPos::Left, VPos::Center));
    let note_style = TextStyle::from((FONT, 13).into_font())
        .color(&RGBColor(70, 70, 70))
        .pos(Pos::new(HPos::Left, VPos::Center));
    let note_lines: Vec<String> = notes.iter().flat_map(|n| wrap(n, 34)).collect();
    let room = ((h - 40 - 20 * note_lines.len() as i32) / ROW).max(1) as usize;

    let labelled: Vec<&Series> = series.iter().filter(|s| s.label.is_some()).collect();
    let shown = if labelled.len() > room {
        room - 1
    } else {
        labelled.len()
    };
    let mut y = 28;
    for s in &labelled[..shown] {
        let (a, b) = ((8, y), (38, y));
        match s.stroke {
            Stroke::Solid(w) => {
                area.draw(&PathElement::new(
                    vec![a, b],
                    s.color.stroke_width(w.max(2)),
                ))?;
            }
            Stroke::Dashed(w, _, _) => {
                for k in 0..3 {
                    let x = 8 + 11 * k;
                    area.draw(&PathElement::new(
                        vec![(x, y), (x + 7, y)],
                        s.color.stroke_width(w.max(2)),
                    ))?;
                }
            }
            Stroke::Markers(m, size) => {
                area.draw(&marker((23, y), m, size, s.color))?;
            }
        }
        let label = s.label.as_deref().unwrap_or_default();
        area.draw(&Text::new(truncate(label, 28), (46, y), text.clone()))?;
        y += ROW;
    }
    if shown < labelled.len() {
        let more = format!("... and {} more", labelled.len() - shown);
        area.draw(&Text::new(more, (46, y), text.clone()))?;
        y += ROW;
    }
    y += 8;
    for line in note_lines {
        area.draw(&Text::new(line, (8, y), note_style.clone()))?;
        y += 20;
    }
    Ok(())
}

/// How a cell map turns values into colours.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ColourScale {
    /// Blue (-lim) - white (0) - red (+lim).
    Diverging {
        /// Half-range, > 0.
        lim: f64,
    },
    /// viridis from `lo` to `hi`.
    Sequential {
        /// Value of the darkest colour.
        lo: f64,
        /// Value of the lightest colour.
        hi: f64,
    },
}

impl ColourScale {
    /// Diverging and symmetric around 0 for `values` of both signs (or when `symmetric`),
    /// sequential over their extent otherwise.
    pub fn for_values(values: impl IntoIterator<Item = f64>, symmetric: bool) -> Self {
        let (lo, hi) = extent(values).unwrap_or((0.0, 0.0));
        if symmetric || (lo < 0.0 && hi > 0.0) {
            let lim = lo.abs().max(hi.abs());
            let lim = if lim > 0.0 && lim.is_finite() {
                lim
            } else {
                1.0
            };
            ColourScale::Diverging { lim }
        } else {
            let (lo, hi) = padded(Some((lo, hi)), 0.0);
            ColourScale::Sequential { lo, hi }
        }
    }

    /// The colour of `v`.
    pub fn colour(&self, v: f64) -> RGBColor {
        match *self {
            ColourScale::Diverging { lim } => diverging(v / lim),
            ColourScale::Sequential { lo, hi } => viridis((v - lo) / (hi - lo)),
        }
    }

    fn range(&self) -> (f64, f64) {
        match *self {
            ColourScale::Diverging { lim } => (-lim, lim),
            ColourScale::Sequential { lo, hi } => (lo, hi),
        }
    }
}

/// One rectangle of a cell map.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cell {
    /// x extent.
    pub x: (f64, f64),
    /// y extent.
    pub y: (f64, f64),
    /// The value; `None` is drawn grey.
    pub value: Option<f64>,
}

/// A map of coloured cells with a colour bar.
#[derive(Clone, Debug)]
pub struct CellMap {
    /// Title above the map and the bar.
    pub title: String,
    /// x-axis label.
    pub x_label: String,
    /// y-axis label.
    pub y_label: String,
    /// Label of the colour bar.
    pub bar_label: String,
    /// The cells.
    pub cells: Vec<Cell>,
    /// x range.
    pub x_range: (f64, f64),
    /// y range.
    pub y_range: (f64, f64),
    /// Categorical x axis (cell `k` centred at `k`).
    pub x_categories: Option<Vec<String>>,
    /// Categorical y axis (cell `k` centred at `k`).
    pub y_categories: Option<Vec<String>>,
    /// Value -> colour.
    pub scale: ColourScale,
}

impl CellMap {
    /// Draw into `root` (the whole figure).
    pub fn draw(&self, root: &Area) -> DrawResult {
        root.fill(&WHITE)?;
        let body = root.titled(&self.title, (FONT, 22))?;
        let (w, _) = body.dim_in_pixel();
        let (main, side) = body.split_horizontally(w.saturating_sub(BAR_W));

        let (x0, x1) = padded(Some(self.x_range), 0.0);
        let (y0, y1) = padded(Some(self.y_range), 0.0);
        let mut chart = ChartBuilder::on(&main)
            .margin(12)
            .x_label_area_size(52)
            .y_label_area_size(78)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        let xc = self.x_categories.clone().unwrap_or_default();
        let yc = self.y_categories.clone().unwrap_or_default();
        let x_fmt = |v: &f64| match &self.x_categories {
            Some(_) => category(&xc, *v),
            None => tick(*v, x1 - x0),
        };
        let y_fmt = |v: &f64| match &self.y_categories {
            Some(_) => category(&yc, *v),
            None => tick(*v, y1 - y0),
        };
        let mut mesh = chart.configure_mesh();
        mesh.disable_mesh()
            .x_desc(self.x_label.as_str())
            .y_desc(self.y_label.as_str())
            .axis_desc_style((FONT, 18))
            .label_style((FONT, 14))
            .x_label_formatter(&x_fmt)
            .y_label_formatter(&y_fmt);
        if let Some(c) = &self.x_categories {
            mesh.x_labels(c.len().clamp(1, 15));
        }
        if let Some(c) = &self.y_categories {
            mesh.y_labels(c.len().clamp(1, 15));
        }
        mesh.draw()?;
        chart.draw_series(self.cells.iter().map(|c| {
            let colour = match c.value {
                Some(v) if v.is_finite() => self.scale.colour(v),
                _ => MISSING,
            };
            Rectangle::new([(c.x.0, c.y.0), (c.x.1, c.y.1)], colour.filled())
        }))?;

        let missing = self
            .cells
            .iter()
            .any(|c| !c.value.is_some_and(f64::is_finite));
        colour_bar(&side, &self.scale, &self.bar_label, missing)
    }
}

/// The colour bar: the scale's range as a column of 100 colours, labelled; a grey swatch
/// "no value" below it when some cells have none.
fn colour_bar(area: &Area, scale: &ColourScale, label: &str, missing: bool) -> DrawResult {
    let (_, h) = area.dim_in_pixel();
    let (bar, swatch) = area.split_vertically(h.saturating_sub(if missing { 60 } else { 0 }));
    let (lo, hi) = scale.range();
    let mut chart = ChartBuilder::on(&bar)
        .margin_top(12)
        .margin_bottom(64)
        .margin_left(8)
        .set_label_area_size(LabelAreaPosition::Right, 90)
        .build_cartesian_2d(0.0..1.0, lo..hi)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc(label)
        .axis_desc_style((FONT, 16))
        .label_style((FONT, 13))
        .y_label_formatter(&|v: &f64| tick(*v, hi - lo))
        .draw()?;
    const STEPS: usize = 100;
    chart.draw_series((0..STEPS).map(|k| {
        let a = lo + (hi - lo) * k as f64 / STEPS as f64;
        let b = lo + (hi - lo) * (k + 1) as f64 / STEPS as f64;
        Rectangle::new([(0.0, a), (1.0, b)], scale.colour(0.5 * (a + b)).filled())
    }))?;
    if missing {
        swatch.draw(&Rectangle::new([(8, 8), (30, 30)], MISSING.filled()))?;
        let text = TextStyle::from((FONT, 14).into_font()).pos(Pos::new(HPos::Left, VPos::Center));
        swatch.draw(&Text::new("no value", (38, 19), text))?;
    }
    Ok(())
}

/// Draw a figure with `f` and write it to `path` as SVG.
pub fn render(path: &Path, f: impl FnOnce(&Area) -> DrawResult) -> Result<PathBuf, PlotError> {
    render_sized(path, SIZE, f)
}

/// [`render`] with a figure of `size` pixels (panels stacked in one figure).
pub fn render_sized(
    path: &Path,
    size: (u32, u32),
    f: impl FnOnce(&Area) -> DrawResult,
) -> Result<PathBuf, PlotError> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        let drawn = f(&root).and_then(|()| root.present());
        drawn.map_err(|e| PlotError::Draw {
            path: path.to_path_buf(),
            what: e.to_string(),
        })?;
    }
    fs::write(path, svg).map_err(|source| PlotError::Write {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(path.to_path_buf())
}

/// `[a, b]` for a title or note.
pub fn interval(a: f64, b: f64) -> String {
    let mut s = String::new();
    let _ = write!(s, "[{}, {}]", fmt_num(a), fmt_num(b));
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_axes_label_one_two_five() {
        for v in [1.0, 2.0, 5.0, 1e-4, 2e-4, 5e3, 10.0, 0.999_999_9] {
            assert!(one_two_five(v), "{v}");
        }
        for v in [3.0, 4e-4, 7e3, 0.0, -1.0, f64::NAN, 1.5] {
            assert!(!one_two_five(v), "{v}");
        }
    }

    #[test]
    fn numbers_are_short() {
        assert_eq!(fmt_num(0.0), "0");
        assert_eq!(fmt_num(0.8165), "0.8165");
        assert_eq!(fmt_num(0.816496580927726), "0.8165");
        assert_eq!(fmt_num(2.0), "2");
        assert_eq!(fmt_num(-12.5), "-12.5");
        assert_eq!(fmt_num(20000.0), "20000");
        assert_eq!(fmt_num(2e5), "200000");
        assert_eq!(fmt_num(2e6), "2e6");
        assert_eq!(fmt_num(2.5e-4), "2.5e-4");
        assert_eq!(fmt_num(f64::NAN), "NaN");
    }

    #[test]
    fn ranges_are_finite_and_wide() {
        assert_eq!(padded(None, 0.1), (-1.0, 1.0));
        assert_eq!(padded(Some((0.0, 0.0)), 0.1), (-1.0, 1.0));
        let (a, b) = padded(Some((5.0, 5.0)), 0.1);
        assert!(a < 5.0 && b > 5.0);
        assert_eq!(padded(Some((0.0, 10.0)), 0.1), (-1.0, 11.0));
        assert_eq!(padded(Some((-f64::MAX, f64::MAX)), 0.1), (-1.0, 1.0));
        assert_eq!(
            extent([f64::NAN, 2.0, -1.0, f64::INFINITY]),
            Some((-1.0, 2.0))
        );
    }

    #[test]
    fn decimation_keeps_the_extremes_and_breaks_at_nan() {
        let t: Vec<f64> = (0..10_000).map(|k| k as f64).collect();
        let mut y: Vec<f64> = t.iter().map(|&t| (t / 300.0).sin()).collect();
        y[5000] = 7.0;
        y[7000] = f64::NAN;
        let d = decimate(&t, &y, 100);
        assert!(d.len() <= 202, "{}", d.len());
        assert!(d.contains(&(5000.0, 7.0)));
        assert_eq!(d.iter().filter(|p| p.1.is_nan()).count(), 1);
        assert_eq!(decimate(&t[..50], &y[..50], 100).len(), 50);
    }

    #[test]
    fn colour_maps() {
        assert_eq!(diverging(0.0), RGBColor(255, 255, 255));
        assert_eq!(diverging(-1.0), RGBColor(59, 76, 192));
        assert_eq!(diverging(9.0), RGBColor(180, 4, 38));
        assert_eq!(viridis(0.0), RGBColor(68, 1, 84));
        assert_eq!(viridis(1.0), RGBColor(253, 231, 37));
        assert_eq!(
            ColourScale::for_values([-1.0, 3.0], false),
            ColourScale::Diverging { lim: 3.0 }
        );
        assert_eq!(
            ColourScale::for_values([1.0, 3.0], false),
            ColourScale::Sequential { lo: 1.0, hi: 3.0 }
        );
    }

    #[test]
    fn words_wrap_and_labels_truncate() {
        assert_eq!(wrap("a bb ccc dddd", 6), ["a bb", "ccc", "dddd"]);
        assert_eq!(truncate("abcdef", 6), "abcdef");
        assert_eq!(truncate("abcdefg", 6), "abcde…");
    }
}
