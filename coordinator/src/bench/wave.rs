//! `crawler bench wave`: the gait of every bundled chain topology across coupling gains
//! (every edge gain scaled by a factor), measured by the coupled solver and by the
//! distributed run, with the wall time each needed.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use anyhow::Context as _;
use serde::Serialize;

use crate::run::{coupled, distributed};
use crate::topology::{self, Draft, Topology};

/// The gait of one topology at one gain factor by one method.
#[derive(Debug, Clone, Serialize)]
pub struct Gait {
    /// `coupled` or `distributed`.
    pub method: &'static str,
    /// Whether the run completed.
    pub complete: bool,
    /// Whether it oscillates.
    pub oscillating: bool,
    /// Period of segment 1.
    pub period: Option<f64>,
    /// Crawl speed.
    pub crawl_speed: Option<f64>,
    /// Stride.
    pub stride: Option<f64>,
    /// Phase lags.
    pub phase_lags: Vec<Option<f64>>,
    /// Wave speed.
    pub wave_speed: Option<f64>,
    /// Wall seconds of the whole run.
    pub wall_seconds: f64,
}

/// One topology at one gain factor.
#[derive(Debug, Clone, Serialize)]
pub struct Point {
    /// Topology name.
    pub topology: String,
    /// Number of segments.
    pub segments: usize,
    /// Factor on every edge gain.
    pub gain_scale: f64,
    /// Simulated time.
    pub t_end: f64,
    /// The coupled solver's measurement.
    pub coupled: Gait,
    /// The distributed run's measurement.
    pub distributed: Option<Gait>,
}

fn gait(method: &'static str, t: &Topology, r: &crate::run::RunResult, wall: f64) -> Gait {
    let m = r.metrics(t);
    Gait {
        method,
        complete: r.complete(),
        oscillating: m.oscillating,
        period: m.period,
        crawl_speed: m.crawl_speed,
        stride: m.stride,
        phase_lags: m.phase_lags,
        wave_speed: m.wave_speed,
        wall_seconds: wall,
    }
}

/// The bundled chain topologies (more than one segment) in `dir`, sorted by name; an
/// error names the directory or the file, and a directory without any chain is one.
pub fn bundled_chains(dir: &Path) -> anyhow::Result<Vec<Topology>> {
    let mut out = Vec::new();
    let entries = std::fs::read_dir(dir)
        .with_context(|| format!("cannot list the topologies directory {}", dir.display()))?;
    for e in entries {
        let p = e
            .with_context(|| format!("cannot list the topologies directory {}", dir.display()))?
            .path();
        if p.extension().is_some_and(|x| x == "toml") {
            let t = topology::load(&p)?;
            if t.segments() > 1 {
                out.push(t);
            }
        }
    }
    anyhow::ensure!(
        !out.is_empty(),
        "{}: no chain topology (a *.toml file with segments > 1) to measure",
        dir.display()
    );
    out.sort_by(|a, b| a.name().cmp(b.name()));
    Ok(out)
}

/// `base` with every edge gain scaled by `gain` and, when given, the end time `t_end`.
pub fn variant(base: &Topology, gain: f64, t_end: Option<f64>) -> Draft {
    let mut t = base.draft();
    for e in &mut t.edges {
        e.gain *= gain;
    }
    if let Some(te) = t_end {
        t.time.t_end = te;
    }
    t
}

/// Check that every variant [`run`] would measure is a valid topology (a gain factor of
/// NaN, or one that overflows a gain, or a `t_end` below the step `h`, is not), before
/// anything runs.
pub fn check(topologies: &[Topology], gains: &[f64], t_end: Option<f64>) -> anyhow::Result<()> {
    anyhow::ensure!(!gains.is_empty(), "no gain factor to measure");
    for base in topologies {
        for &g in gains {
            let problems = variant(base, g, t_end).problems();
            anyhow::ensure!(
                problems.is_empty(),
                "{} at gain factor {g:?}{}: {}",
                base.source(),
                t_end.map_or(String::new(), |t| format!(" and t_end {t:?}")),
                problems.join("; ")
            );
        }
    }
    Ok(())
}

/// Measure every topology at every factor; `t_end` overrides the topologies' end time;
/// `exe` (the crawler binary) enables the distributed measurement. [`check`] them first.
pub fn run(
    topologies: &[Topology],
    gains: &[f64],
    t_end: Option<f64>,
    exe: Option<&Path>,
) -> anyhow::Result<Vec<Point>> {
    let mut out = Vec::new();
    for base in topologies {
        for &g in gains {
            let t = variant(base, g, t_end).check()?;
            let start = Instant::now();
            let c = coupled::simulate(&t, false);
            let coupled = gait("coupled", &t, &c, start.elapsed().as_secs_f64());
            let distributed = match exe {
                Some(exe) => {
                    let start = Instant::now();
                    let (d, _) = distributed::run(&t, exe, &distributed::Options::metrics_only())?;
                    Some(gait("distributed", &t, &d, start.elapsed().as_secs_f64()))
                }
                None => None,
            };
            out.push(Point {
                topology: t.name().clone(),
                segments: t.segments(),
                gain_scale: g,
                t_end: t.time().t_end,
                coupled,
                distributed,
            });
        }
    }
    Ok(out)
}

/// The JSON object of `bench wave`: one point per topology and gain factor.
pub type Report = super::Points<Point>;

/// The terminal table (one line per point).
pub fn table(points: &[Point]) -> String {
    let mut s = String::new();
    for p in points {
        let _ = writeln!(
            s,
            "{:<20} x{:<4} coupled: period {:?} crawl {:?} wave {:?} ({:.2} s){}",
            p.topology,
            p.gain_scale,
            p.coupled.period,
            p.coupled.crawl_speed,
            p.coupled.wave_speed,
            p.coupled.wall_seconds,
            p.distributed.as_ref().map_or(String::new(), |d| format!(
                "; distributed: period {:?} ({:.2} s)",
                d.period, d.wall_seconds
            ))
        );
    }
    s
}

fn o(v: Option<f64>, d: usize) -> String {
    v.map_or("-".into(), |v| format!("{v:.d$}"))
}

/// The Markdown table (BENCHMARKS.md).
pub fn markdown(points: &[Point]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "### Waves: bundled chains across gain factors (coupled / distributed)\n"
    );
    let _ = writeln!(s, "| topology | gain factor | period | crawl speed | wave speed | lags | wall s coupled | wall s distributed |");
    let _ = writeln!(s, "| --- | --- | --- | --- | --- | --- | --- | --- |");
    for p in points {
        let lags: Vec<String> = p.coupled.phase_lags.iter().map(|l| o(*l, 3)).collect();
        let d = p.distributed.as_ref();
        let _ = writeln!(
            s,
            "| {} | {} | {} / {} | {} / {} | {} / {} | {} | {:.2} | {} |",
            p.topology,
            p.gain_scale,
            o(p.coupled.period, 4),
            o(d.and_then(|d| d.period), 4),
            o(p.coupled.crawl_speed, 4),
            o(d.and_then(|d| d.crawl_speed), 4),
            o(p.coupled.wave_speed, 3),
            o(d.and_then(|d| d.wave_speed), 3),
            lags.join(" "),
            p.coupled.wall_seconds,
            d.map_or("-".into(), |d| format!("{:.2}", d.wall_seconds))
        );
    }
    s
}
