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
                let amp: Vec<(f64, f64, bool)> = e
                    .points
                    .iter()
                    .map(|p| (p.value, p.max_abs_strain(), p.stable))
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

/// The phase response figure of `crawler prc`: `Z_(V_1)` (top) and `Z_(S_1)` (bottom)
/// against the phase, the adjoint as a line and the direct measurements as dots.
pub fn prc_figure(
    path: &Path,
    topology: &str,
    p: &crate::dynamics::phase::Prc,
) -> Result<PathBuf, PlotError> {
    let panel =
        |what: &str, index: usize, direct: fn(&crate::dynamics::phase::PrcPoint) -> Option<f64>| {
            let mut chart = LineChart {
                title: format!(
                    "{topology}: phase response to {what} (period {:.4})",
                    p.period
                ),
                x_label: "phase t / T (0: S_1 = 0 upwards)".into(),
                y_label: "phase advance per unit kick (time units)".into(),
                notes: vec![format!("direct: kicks of +-{} (central)", p.kick)],
                ..LineChart::default()
            };
            let line: Vec<(f64, f64)> = p
                .points
                .iter()
                .map(|q| (q.phase, q.adjoint[index]))
                .collect();
            chart.series.push(Series::line(
                Some("adjoint".into()),
                palette(0, 2).to_rgba(),
                2,
                line,
            ));
            let dots: Vec<(f64, f64)> = p
                .points
                .iter()
                .filter_map(|q| direct(q).map(|d| (q.phase, d)))
                .collect();
            chart.series.push(Series::markers(
                Some("direct".into()),
                palette(1, 2).to_rgba(),
                Marker::Dot,
                4,
                dots,
            ));
            chart
        };
    let v = panel("a current pulse (V_1 kick)", p.voltage_index, |q| {
        q.direct_voltage
    });
    let s = panel("a strain kick (S_1)", p.strain_index, |q| q.direct_strain);
    render_sized(path, (SIZE.0, 2 * SIZE.1), |root| {
        let panels = root.split_evenly((2, 1));
        v.draw(&panels[0])?;
        s.draw(&panels[1])
    })
}

/// The figure of `crawler phase-model`: the simulated lags against the edges' scale
/// (dots: segments coupled by the edges alone; triangles: the chain), the model's stable
/// locked lags as dashed lines (top); the interaction functions (bottom).
pub fn phase_model_figure(
    path: &Path,
    topology: &str,
    model: &crate::dynamics::phase_model::PhaseModel,
    states: &[crate::dynamics::phase_model::LockedState],
    rows: &[crate::dynamics::phase_model::Comparison],
) -> Result<PathBuf, PlotError> {
    let n = model.segments;
    let lags = n.saturating_sub(1);
    let mut top = LineChart {
        title: format!("{topology}: phase lags, simulated and predicted by the phase model"),
        x_label: "edges' common scale s".into(),
        y_label: "lag of segment i+1 behind i (periods)".into(),
        log_x: true,
        y_range: Some((-0.5, 0.5)),
        notes: vec![
            "dots: edges alone (isolated segments)".into(),
            "triangles: the chain (shared masses and edges)".into(),
            "dashed: the model's stable locked states".into(),
        ],
        ..LineChart::default()
    };
    let scales: Vec<f64> = rows.iter().map(|r| r.scale).collect();
    let x = (
        scales.iter().copied().fold(f64::INFINITY, f64::min),
        scales.iter().copied().fold(0.0, f64::max),
    );
    for k in 0..lags {
        let colour = palette(k, lags.max(1));
        let pick = |m: &crate::dynamics::phase_model::Measured| m.lags.get(k).copied().flatten();
        let dots: Vec<(f64, f64)> = rows
            .iter()
            .filter_map(|r| pick(&r.isolated).map(|l| (r.scale, l)))
            .collect();
        let tris: Vec<(f64, f64)> = rows
            .iter()
            .filter_map(|r| pick(&r.chain).map(|l| (r.scale, l)))
            .collect();
        top.series.push(Series::markers(
            Some(format!("lag {}", k + 1)),
            colour.to_rgba(),
            Marker::Dot,
            4,
            dots,
        ));
        top.series
            .push(Series::markers(None, colour.to_rgba(), Marker::Up, 5, tris));
        for s in states.iter().filter(|s| s.stable) {
            top.series
                .push(Series::hline(None, colour, 6, s.lags[k], x));
        }
    }
    let mut bottom = LineChart {
        title: format!(
            "interaction functions H(psi) of the single segment (period {:.4})",
            model.period
        ),
        x_label: "psi / T".into(),
        y_label: "H (per unit gain)".into(),
        ..LineChart::default()
    };
    let m = model.interactions.len();
    for (k, h) in model.interactions.iter().enumerate() {
        let line: Vec<(f64, f64)> = h
            .samples
            .iter()
            .enumerate()
            .map(|(j, v)| (j as f64 / h.samples.len() as f64, *v))
            .collect();
        bottom.series.push(Series::line(
            Some(h.signal.to_string()),
            palette(k, m.max(1)).to_rgba(),
            2,
            line,
        ));
    }
    render_sized(path, (SIZE.0, 2 * SIZE.1), |root| {
        let panels = root.split_evenly((2, 1));
        top.draw(&panels[0])?;
        bottom.draw(&panels[1])
    })
}
