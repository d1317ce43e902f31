//! The figure of `crawler continue`: the period of the periodic orbits (top) and the
//! amplitude `max |S_i|` of orbits and equilibria (bottom) against the parameter; stable
//! solid, unstable dashed; bifurcations marked.

use std::path::{Path, PathBuf};

use plotters::prelude::*;

use super::draw::{palette, render_sized, LineChart, Marker, Series, Stroke, SIZE};
use super::PlotError;
use crate::dynamics::driver::{Branch, Continuation};
use crate::dynamics::orbits::Orbit;

/// Runs of equal stability of `(x, y, stable)` points, as series of colour `colour`.
fn runs(label: String, colour: RGBAColor, points: &[(f64, f64, bool)]) -> Vec<Series> {
    let mut out: Vec<Series> = Vec::new();
    let mut labelled = false;
    let mut k = 0;
    while k < points.len() {
        let stable = points[k].2;
        let mut end = k;
        while end + 1 < points.len() && points[end + 1].2 == stable {
            end += 1;
        }
        // Each run includes the next point, so the line is unbroken across the change.
        let last = (end + 1).min(points.len() - 1);
        let p: Vec<(f64, f64)> = points[k..=last].iter().map(|&(x, y, _)| (x, y)).collect();
        out.push(Series {
            label: (!labelled).then(|| label.clone()),
            color: colour,
            stroke: if stable {
                Stroke::Solid(2)
            } else {
                Stroke::Dashed(2, 8, 5)
            },
            points: p,
        });
        labelled = true;
        k = end + 1;
    }
    out
}

/// Draw the figure of `c` (key `key`) into `path`.
pub fn figure(path: &Path, c: &Continuation, key: &str) -> Result<PathBuf, PlotError> {
    let n = c.branches.len();
    let mut period = LineChart {
        title: format!("periodic orbits: period against {key}"),
        x_label: key.to_string(),
        y_label: "period T".into(),
        notes: vec![
            "solid: stable, dashed: unstable".into(),
            "dots: bifurcations (continuation.json)".into(),
        ],
        ..LineChart::default()
    };
    let mut amplitude = LineChart {
        title: format!("amplitude max |S_i| against {key}"),
        x_label: key.to_string(),
        y_label: "max |S_i|".into(),
        notes: vec!["orbits: over the orbit; equilibria: the strain at rest".into()],
        ..LineChart::default()
    };
    for (i, b) in c.branches.iter().enumerate() {
        let colour = palette(i, n.max(1)).to_rgba();
        match b {
            Branch::Periodic(o) => {
                let along = |y: fn(&Orbit) -> f64| -> Vec<(f64, f64, bool)> {
                    o.points.iter().map(|p| (p.value, y(p), p.stable)).collect()
                };
                let label = format!("branch {i}: orbits");
                period
                    .series
                    .extend(runs(label.clone(), colour, &along(|p| p.period)));
                amplitude
                    .series
                    .extend(runs(label, colour, &along(|p| p.max_abs_strain)));
            }
            Branch::Equilibrium(e) => {
                let strains = |s: &[f64]| {
                    s[..(s.len() - 1) / 3]
                        .iter()
                        .fold(0.0f64, |m, v| m.max(v.abs()))
                };
                let amp: Vec<(f64, f64, bool)> = e
                    .points
                    .iter()
                    .map(|p| (p.value, strains(&p.state), p.stable))
                    .collect();
                amplitude
                    .series
                    .extend(runs(format!("branch {i}: equilibria"), colour, &amp));
            }
        }
    }
    let marks: Vec<(f64, f64)> = c
        .bifurcations
        .iter()
        .filter_map(|b| match &c.branches[b.branch] {
            Branch::Periodic(o) => o
                .points
                .iter()
                .min_by(|x, y| {
                    (x.value - b.value)
                        .abs()
                        .total_cmp(&(y.value - b.value).abs())
                })
                .map(|p| (b.value, p.period)),
            Branch::Equilibrium(_) => None,
        })
        .collect();
    if !marks.is_empty() {
        period.series.push(Series::markers(
            Some("bifurcation".into()),
            BLACK.to_rgba(),
            Marker::Dot,
            5,
            marks,
        ));
    }
    let amp_marks: Vec<(f64, f64)> = c
        .bifurcations
        .iter()
        .filter_map(|b| {
            let s = b.evidence.get("state")?.as_array()?;
            let n = (s.len() - 1) / 3;
            let m = s[..n]
                .iter()
                .filter_map(serde_json::Value::as_f64)
                .fold(0.0f64, |m, v| m.max(v.abs()));
            Some((b.value, m))
        })
        .collect();
    if !amp_marks.is_empty() {
        amplitude.series.push(Series::markers(
            Some("bifurcation of equilibria".into()),
            BLACK.to_rgba(),
            Marker::Dot,
            5,
            amp_marks,
        ));
    }
    render_sized(path, (SIZE.0, 2 * SIZE.1), |root| {
        let panels = root.split_evenly((2, 1));
        period.draw(&panels[0])?;
        amplitude.draw(&panels[1])
    })
}
