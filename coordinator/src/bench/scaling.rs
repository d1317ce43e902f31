//! `crawler bench scaling`: cost of the coupled solver per segment-period as the chain
//! grows (N = 1, 4, 16, 64, 256), for two families: `wave`, the coupling of the bundled
//! travelling-wave chains (neighbour strain edges `i -> i+1` of gain `-g` and `i+1 -> i` of
//! gain `+g`), and `mechanical`, no edges (the shared masses alone lock the segments nearly
//! in phase). Both start from alternating voltages +-2. A segment-period is one upward
//! switch of one segment.

use std::fmt::Write as _;
use std::time::Instant;

use serde::Serialize;

use segment::model::{Edge, Params, Signal};

use crate::run::coupled;
use crate::topology::{Draft, SolverSpec, TimeSpec, Topology};

/// One chain size of one family.
#[derive(Debug, Clone, Serialize)]
pub struct Point {
    /// `wave` or `mechanical`.
    pub family: &'static str,
    /// Number of segments.
    pub segments: usize,
    /// Integrated time.
    pub t_end: f64,
    /// Wall seconds of the run.
    pub wall_seconds: f64,
    /// Accepted steps.
    pub steps: u64,
    /// Upward switches over all segments (segment-periods).
    pub segment_periods: usize,
    /// Microseconds per segment-period.
    pub us_per_segment_period: f64,
    /// Accepted steps per segment-period.
    pub steps_per_segment_period: f64,
    /// Microseconds per step.
    pub us_per_step: f64,
    /// The factorisation used.
    pub linear_solver: String,
}

/// A chain of `n` segments with the wave coupling of gain `g` (none when `None`),
/// started from alternating voltages +-2. It is valid ([`Draft::problems`], [`Draft::check`])
/// for `n` in `1..=MAX_SEGMENTS`, a finite gain and `t_end >= 0.01` (the default step `h`).
pub fn chain(n: usize, gain: Option<f64>, t_end: f64) -> Draft {
    let edge = |from, to, gain| Edge {
        from,
        to,
        signal: Signal::Strain,
        gain,
    };
    Draft {
        name: format!("chain{n}"),
        source: "<bench>".into(),
        segments: n,
        time: TimeSpec {
            t_end,
            ..TimeSpec::default()
        },
        params: vec![Params::PAPER_FIG2; n],
        v0: (0..n)
            .map(|i| if i % 2 == 0 { 2.0 } else { -2.0 })
            .collect(),
        edges: gain.map_or_else(Vec::new, |g| {
            (1..n)
                .flat_map(|i| [edge(i, i + 1, -g), edge(i + 1, i, g)])
                .collect()
        }),
        stimuli: Vec::new(),
        solver: SolverSpec::default(),
        dimensional: None,
    }
}

fn measure(family: &'static str, topo: &Topology) -> Point {
    let start = Instant::now();
    let r = coupled::simulate(topo, false);
    let wall = start.elapsed().as_secs_f64();
    let ups = r
        .record
        .events()
        .iter()
        .filter(|e| e.direction == crate::analysis::Direction::Up)
        .count();
    Point {
        family,
        segments: topo.segments(),
        t_end: topo.time().t_end,
        wall_seconds: wall,
        steps: r.stats.steps,
        segment_periods: ups,
        us_per_segment_period: wall * 1e6 / ups.max(1) as f64,
        steps_per_segment_period: r.stats.steps as f64 / ups.max(1) as f64,
        us_per_step: wall * 1e6 / r.stats.steps.max(1) as f64,
        linear_solver: r.linear_solver,
    }
}

/// Run both families for every size in `sizes` over `t_end`; every [`chain`] must be
/// valid (the command checks them first).
pub fn run(sizes: &[usize], gain: f64, t_end: f64) -> Vec<Point> {
    let mut out = Vec::new();
    for &n in sizes {
        let checked = |chain: Draft| chain.check().expect("the command checks the chains");
        out.push(measure("wave", &checked(chain(n, Some(gain), t_end))));
        out.push(measure("mechanical", &checked(chain(n, None, t_end))));
    }
    out
}

/// The JSON object of `bench scaling`.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// `scaling`.
    pub bench: &'static str,
    /// One per family and size.
    pub points: Vec<Point>,
}

/// The terminal table.
pub fn table(points: &[Point]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:>13} {:>5} {:>9} {:>9} {:>8} {:>12} {:>10} {:>9}  linear solver",
        "family", "N", "wall s", "steps", "seg-per", "us/seg-per", "steps/s-p", "us/step"
    );
    for p in points {
        let _ = writeln!(
            s,
            "{:>13} {:>5} {:>9.3} {:>9} {:>8} {:>12.1} {:>10.1} {:>9.2}  {}",
            p.family,
            p.segments,
            p.wall_seconds,
            p.steps,
            p.segment_periods,
            p.us_per_segment_period,
            p.steps_per_segment_period,
            p.us_per_step,
            p.linear_solver
        );
    }
    s
}

/// The Markdown table (BENCHMARKS.md).
pub fn markdown(points: &[Point]) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "### Coupled solver scaling: cost per segment-period\n");
    let _ = writeln!(
        s,
        "| N | family | steps | steps per segment-period | us per step | ms per segment-period |"
    );
    let _ = writeln!(s, "| --- | --- | --- | --- | --- | --- |");
    for p in points {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.0} | {:.2} | {:.2} |",
            p.segments,
            p.family,
            p.steps,
            p.steps_per_segment_period,
            p.us_per_step,
            p.us_per_segment_period / 1e3
        );
    }
    s
}
