//! Figures of the paper: the friction law (Fig. 1a) and the limit cycle on the slow
//! manifold in three dimensions (Fig. 3a).

use std::path::{Path, PathBuf};

use plotters::prelude::*;

use super::draw::{palette, render, LineChart, Series, REF_FOLD, REF_LAND, SIZE};
use super::PlotError;

/// `sigma(u) = (tanh(pi_eps u + nf) - tanh nf) / (1 + tanh nf)` against the velocity, on
/// `|u| <= 6 / pi_eps` where it turns from one asymptote to the other, with both asymptotes.
pub fn friction_law(
    out: &Path,
    topology: &str,
    (pi_f, pi_eps, nf): (f64, f64, f64),
) -> Result<PathBuf, PlotError> {
    let sigma = |u: f64| ((pi_eps * u + nf).tanh() - nf.tanh()) / (1.0 + nf.tanh());
    let span = 6.0 / pi_eps;
    let m = 400;
    let pts: Vec<(f64, f64)> = (0..=m)
        .map(|k| {
            let u = -span + 2.0 * span * k as f64 / m as f64;
            (u, sigma(u))
        })
        .collect();
    let forward = (1.0 - nf.tanh()) / (1.0 + nf.tanh());
    let mut chart = LineChart {
        title: format!("{topology}: the friction law sigma(u) of segment 1 (paper Fig. 1a)"),
        x_label: "velocity u (units of l*/t*)".into(),
        y_label: "sigma(u) (friction force / pi_f)".into(),
        notes: vec![
            format!("pi_eps = {pi_eps}, nf = {nf}; force = pi_f sigma(u), pi_f = {pi_f}"),
            "backward sliding (u < 0) costs up to the full force,".into(),
            format!("forward sliding only up to {forward:.4} of it"),
        ],
        ..LineChart::default()
    };
    chart.series.push(Series::line(
        Some("sigma(u)".into()),
        palette(0, 1).to_rgba(),
        2,
        pts,
    ));
    chart.series.push(Series::hline(
        Some("-1 (backward limit)".into()),
        REF_FOLD,
        6,
        -1.0,
        (-span, span),
    ));
    chart.series.push(Series::hline(
        Some(format!("forward limit {forward:.4}")),
        REF_LAND,
        6,
        forward,
        (-span, span),
    ));
    render(&out.join("friction_law.svg"), |a| chart.draw(a))
}

/// The orbit `(S, W, V)` in 3-D over the slow manifold `S = s_switch (3u - u^3) / 2`,
/// `u = V / V_fold` (independent of `W`), drawn as a mesh; the folds as lines.
pub fn limit_cycle_3d(
    path: &Path,
    title: &str,
    orbit: &[(f64, f64, f64)],
    manifold: Option<(f64, f64, Option<f64>)>,
    note: &str,
) -> Result<PathBuf, PlotError> {
    let finite: Vec<(f64, f64, f64)> = orbit
        .iter()
        .copied()
        .filter(|p| p.0.is_finite() && p.1.is_finite() && p.2.is_finite())
        .collect();
    let ext = |f: fn(&(f64, f64, f64)) -> f64| {
        let (lo, hi) = finite
            .iter()
            .map(f)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                (a.min(x), b.max(x))
            });
        if lo < hi {
            (lo, hi)
        } else if lo.is_finite() {
            (lo - 1.0, lo + 1.0)
        } else {
            (-1.0, 1.0)
        }
    };
    let (mut sx, wx, mut vx) = (ext(|p| p.0), ext(|p| p.1), ext(|p| p.2));
    if let Some((vf, s, vl)) = manifold {
        let vl = vl.unwrap_or(2.0 * vf).max(vf);
        sx = (sx.0.min(-s.abs()), sx.1.max(s.abs()));
        vx = (vx.0.min(-vl), vx.1.max(vl));
    }
    let pad = |(a, b): (f64, f64)| {
        let d = 0.05 * (b - a);
        a - d..b + d
    };
    let (sr, wr, vr) = (pad(sx), pad(wx), pad(vx));
    render(path, |root| {
        root.fill(&WHITE)?;
        let (plot, side) = root.split_horizontally(SIZE.0 - 300);
        let mut chart = ChartBuilder::on(&plot)
            .caption(title, ("sans-serif", 20))
            .margin(20)
            .build_cartesian_3d(sr.clone(), vr.clone(), wr.clone())?;
        chart.with_projection(|mut p| {
            p.yaw = 0.7;
            p.pitch = 0.35;
            p.scale = 0.85;
            p.into_matrix()
        });
        chart
            .configure_axes()
            .light_grid_style(BLACK.mix(0.08))
            .max_light_lines(3)
            .draw()?;
        if let Some((vf, s, _)) = manifold {
            let m = 40;
            let v_at = |k: usize| vr.start + (vr.end - vr.start) * k as f64 / m as f64;
            let s_of = |v: f64| {
                let u = v / vf;
                0.5 * s * (3.0 * u - u * u * u)
            };
            for j in 0..=6 {
                let w = wr.start + (wr.end - wr.start) * j as f64 / 6.0;
                let line: Vec<(f64, f64, f64)> = (0..=m)
                    .map(|k| (s_of(v_at(k)), v_at(k), w))
                    .filter(|p| sr.contains(&p.0))
                    .collect();
                chart.draw_series(LineSeries::new(line, REF_LAND.mix(0.5)))?;
            }
            for v in [vf, -vf] {
                chart.draw_series(LineSeries::new(
                    vec![(s_of(v), v, wr.start), (s_of(v), v, wr.end)],
                    REF_FOLD.stroke_width(2),
                ))?;
            }
        }
        chart.draw_series(LineSeries::new(
            finite.iter().map(|&(s, w, v)| (s, v, w)),
            palette(0, 1).stroke_width(2),
        ))?;
        let lines = [
            "axes: S_1 (strain), V_1 (voltage, vertical),".to_string(),
            "W_1 = v_1 - v_0 (strain rate, depth)".to_string(),
            "blue: segment 1's orbit".to_string(),
            "grey: the slow manifold S = s_switch (3u - u^3)/2,".to_string(),
            "u = V / V_fold (closed form; any W)".to_string(),
            "black: its folds V = +-V_fold".to_string(),
            note.to_string(),
        ];
        for (k, l) in lines.iter().enumerate() {
            side.draw(&Text::new(
                l.clone(),
                (5, 60 + 22 * k as i32),
                ("sans-serif", 14),
            ))?;
        }
        Ok(())
    })
}
