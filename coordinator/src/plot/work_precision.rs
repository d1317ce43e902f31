//! The work-precision figure of `crawler bench schemes`: two log-log panels, an error
//! against the rounds per segment (top) and against the wall seconds (bottom), one colour
//! per method and one line style (and marker) per topology.

use std::path::{Path, PathBuf};

use plotters::prelude::*;

use super::draw::{palette, render_sized, LineChart, Marker, Series, Stroke, SIZE};
use super::PlotError;

/// One point of a [`Curve`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CurvePoint {
    /// Rounds per segment; `None` for the coupled solver (left out of the rounds panel).
    pub rounds: Option<f64>,
    /// Wall seconds.
    pub wall_seconds: f64,
    /// The error (positive: the panels are logarithmic).
    pub error: f64,
}

/// One method on one topology across its refinement settings.
#[derive(Clone, Debug, PartialEq)]
pub struct Curve {
    /// The method (legend text; one colour each).
    pub method: String,
    /// The topology (one line style and marker each).
    pub topology: String,
    /// The points, coarse to fine.
    pub points: Vec<CurvePoint>,
}

/// Line style and marker of the `k`-th topology, and their description.
fn style(k: usize) -> (Stroke, Marker, String) {
    const MARKERS: [(Marker, &str); 6] = [
        (Marker::Dot, "dots"),
        (Marker::Diamond, "diamonds"),
        (Marker::Up, "triangles"),
        (Marker::Down, "inverted triangles"),
        (Marker::Ring, "rings"),
        (Marker::Cross, "crosses"),
    ];
    let (stroke, line) = match k % 3 {
        0 => (Stroke::Solid(2), "solid"),
        1 => (Stroke::Dashed(2, 9, 5), "dashed"),
        _ => (Stroke::Dashed(2, 3, 3), "dotted"),
    };
    let (marker, shape) = MARKERS[k % MARKERS.len()];
    (stroke, marker, format!("{line} line, {shape}"))
}

/// In order of first appearance.
fn distinct<'a>(names: impl Iterator<Item = &'a String>) -> Vec<&'a String> {
    let mut out: Vec<&String> = Vec::new();
    for n in names {
        if !out.contains(&n) {
            out.push(n);
        }
    }
    out
}

/// Draw the figure into `path` (SVG): `title` over both panels' titles, `y_label` the
/// error's name, `notes` under the legends.
pub fn work_precision(
    path: &Path,
    title: &str,
    y_label: &str,
    curves: &[Curve],
    notes: &[String],
) -> Result<PathBuf, PlotError> {
    let methods = distinct(curves.iter().map(|c| &c.method));
    let topologies = distinct(curves.iter().map(|c| &c.topology));
    let mut style_notes: Vec<String> = topologies
        .iter()
        .enumerate()
        .map(|(k, t)| format!("{}: {t}", style(k).2))
        .collect();
    style_notes.extend(notes.iter().cloned());
    let panel = |x_label: &str, x: &dyn Fn(&CurvePoint) -> Option<f64>, extra: &[String]| {
        let mut chart = LineChart {
            title: format!("{title}: error vs {x_label}"),
            x_label: x_label.to_string(),
            y_label: y_label.to_string(),
            log_x: true,
            log_y: true,
            notes: style_notes.iter().chain(extra).cloned().collect(),
            ..LineChart::default()
        };
        let mut labelled: Vec<&String> = Vec::new();
        for c in curves {
            let m = methods.iter().position(|&m| m == &c.method).unwrap_or(0);
            let t = topologies
                .iter()
                .position(|&t| t == &c.topology)
                .unwrap_or(0);
            let colour = palette(m, methods.len()).to_rgba();
            let (stroke, marker, _) = style(t);
            let points: Vec<(f64, f64)> = c
                .points
                .iter()
                .filter_map(|p| x(p).map(|x| (x, p.error)))
                .filter(|&(x, y)| x > 0.0 && y > 0.0)
                .collect();
            if points.is_empty() {
                continue;
            }
            let label = (!labelled.contains(&&c.method)).then(|| c.method.clone());
            labelled.push(&c.method);
            chart.series.push(Series {
                label,
                color: colour,
                stroke,
                points: points.clone(),
            });
            chart
                .series
                .push(Series::markers(None, colour, marker, 4, points));
        }
        chart
    };
    let by_rounds = panel(
        "rounds per segment",
        &|p| p.rounds,
        &["no rounds for the coupled solver (one solver for the whole chain)".to_string()],
    );
    let by_wall = panel("wall seconds", &|p| Some(p.wall_seconds), &[]);
    render_sized(path, (SIZE.0, 2 * SIZE.1), |root| {
        let panels = root.split_evenly((2, 1));
        by_rounds.draw(&panels[0])?;
        by_wall.draw(&panels[1])
    })
}
