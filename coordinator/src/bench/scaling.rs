//! `crawler bench scaling`: cost of the coupled solver per segment-period as the chain
//! grows (N = 1, 4, 16, 64, 256), for two families: `wave`, the coupling of the bundled
//! travelling-wave chains (neighbour strain edges `i -> i+1` of gain `-g` and `i+1 -> i` of
//! gain `+g`), and `mechanical`, no edges (the shared masses alone lock the segments nearly
//! in phase). Both start from alternating voltages +-2. A segment-period is one upward
//! switch of one segment. Besides the coupled solver, the co-simulation schemes in one
//! process can be measured the same way ([`Scheme`]: `jacobi`, `overlap`), which is where a
//! per-segment (multirate) scheme should keep the cost per segment-period flat.

use std::time::Instant;

use serde::Serialize;

use segment::model::{Edge, Params, Signal};

use crate::run::{coupled, lockstep};
use crate::topology::{CosimScheme, Draft, SolverSpec, TimeSpec, Topology};

/// Which way a chain is integrated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Scheme {
    /// The coupled solver.
    Coupled,
    /// The lockstep co-simulation, boundary values every `h` (`[time] scheme = "jacobi"`).
    Jacobi,
    /// The overlapping waveform relaxation (`[time] scheme = "overlap"`).
    Overlap,
}

impl Scheme {
    /// The name in tables and JSON.
    pub fn name(self) -> &'static str {
        match self {
            Scheme::Coupled => "coupled",
            Scheme::Jacobi => "jacobi",
            Scheme::Overlap => "overlap",
        }
    }
}

/// One chain size of one family.
#[derive(Debug, Clone, Serialize)]
pub struct Point {
    /// How it was integrated.
    pub scheme: Scheme,
    /// `wave` or `mechanical`.
    pub family: &'static str,
    /// Number of segments.
    pub segments: usize,
    /// Integrated time.
    pub t_end: f64,
    /// Threads of the rayon pool it ran in (the overlap scheme's threads; the others use
    /// one).
    pub threads: usize,
    /// Runs measured; the wall seconds are their median.
    pub repeats: usize,
    /// Wall seconds of the run (the median of `repeats`).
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
        delay: 0.0,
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
        faults: Vec::new(),
        solver: SolverSpec::default(),
        dimensional: None,
    }
}

fn measure(scheme: Scheme, family: &'static str, topo: &Topology) -> Point {
    let start = Instant::now();
    let r = match scheme {
        Scheme::Coupled => coupled::simulate(topo, false),
        Scheme::Jacobi => lockstep::simulate(topo, false),
        Scheme::Overlap => {
            let topo = topo
                .modify(|d| d.time.scheme = CosimScheme::Overlap)
                .expect("a chain of the defaults is valid with the overlap defaults");
            lockstep::simulate(&topo, false)
        }
    };
    let wall = start.elapsed().as_secs_f64();
    let ups = r
        .record
        .events()
        .iter()
        .filter(|e| e.direction == crate::analysis::Direction::Up)
        .count();
    Point {
        scheme,
        family,
        segments: topo.segments(),
        t_end: topo.time().t_end,
        threads: rayon::current_num_threads(),
        repeats: 1,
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
    run_schemes(&[Scheme::Coupled], sizes, gain, t_end)
}

/// [`run`] for every scheme of `schemes`, in that order.
pub fn run_schemes(schemes: &[Scheme], sizes: &[usize], gain: f64, t_end: f64) -> Vec<Point> {
    let mut out = Vec::new();
    for &scheme in schemes {
        for &n in sizes {
            for (family, topo) in families(n, gain, t_end) {
                out.push(measure(scheme, family, &topo));
            }
        }
    }
    out
}

/// The two families' chains of `n` segments.
fn families(n: usize, gain: f64, t_end: f64) -> [(&'static str, Topology); 2] {
    let checked = |chain: Draft| chain.check().expect("the command checks the chains");
    [
        ("wave", checked(chain(n, Some(gain), t_end))),
        ("mechanical", checked(chain(n, None, t_end))),
    ]
}

/// [`run_schemes`] in rayon pools of each of `threads` threads, every point `repeats`
/// times: the thread counts of one point in turn, then the next point, the whole round
/// `repeats` times (so a drift of the machine's speed touches every thread count alike).
/// Each point's wall seconds are the median of its runs (the counters are identical).
pub fn run_on_threads(
    schemes: &[Scheme],
    sizes: &[usize],
    gain: f64,
    t_end: f64,
    threads: &[usize],
    repeats: usize,
) -> Result<Vec<Point>, rayon::ThreadPoolBuildError> {
    let pools = threads
        .iter()
        .map(|&t| rayon::ThreadPoolBuilder::new().num_threads(t).build())
        .collect::<Result<Vec<_>, _>>()?;
    let mut points: Vec<Point> = Vec::new();
    let mut walls: Vec<Vec<f64>> = Vec::new();
    for round in 0..repeats.max(1) {
        let mut k = 0;
        for &scheme in schemes {
            for &n in sizes {
                for (family, topo) in families(n, gain, t_end) {
                    for pool in &pools {
                        let p = pool.install(|| measure(scheme, family, &topo));
                        if round == 0 {
                            walls.push(Vec::new());
                            points.push(p.clone());
                        }
                        walls[k].push(p.wall_seconds);
                        k += 1;
                    }
                }
            }
        }
    }
    for (p, w) in points.iter_mut().zip(&walls) {
        let wall = super::median(w);
        p.repeats = w.len();
        p.wall_seconds = wall;
        p.us_per_segment_period = wall * 1e6 / p.segment_periods.max(1) as f64;
        p.us_per_step = wall * 1e6 / p.steps.max(1) as f64;
    }
    Ok(points)
}

/// Speed-ups over the fewest threads: for every point measured on more threads, the wall
/// seconds of the same scheme, family and size on the fewest threads over its own.
pub fn speedups(points: &[Point]) -> super::Table {
    let mut t = super::Table::new(&["scheme", "N", "family", "threads", "speed-up"]);
    let fewest = points.iter().map(|p| p.threads).min().unwrap_or(1);
    for p in points.iter().filter(|p| p.threads > fewest) {
        let base = points.iter().find(|b| {
            b.threads == fewest
                && b.scheme == p.scheme
                && b.family == p.family
                && b.segments == p.segments
        });
        if let Some(b) = base {
            t.row(vec![
                p.scheme.name().to_string(),
                p.segments.to_string(),
                p.family.to_string(),
                format!("{} / {fewest}", p.threads),
                format!("{:.2}x", b.wall_seconds / p.wall_seconds),
            ]);
        }
    }
    t
}

/// The JSON object of `bench scaling`: one point per family and size.
pub type Report = super::Points<Point>;

/// The measured points as one table.
pub fn rows(points: &[Point]) -> super::Table {
    let mut t = super::Table::new(&[
        "scheme",
        "N",
        "family",
        "threads",
        "wall s",
        "steps",
        "segment-periods",
        "steps per segment-period",
        "us per step",
        "us/seg-per",
        "linear solver",
    ]);
    for p in points {
        t.row(vec![
            p.scheme.name().to_string(),
            p.segments.to_string(),
            p.family.to_string(),
            p.threads.to_string(),
            format!("{:.3}", p.wall_seconds),
            p.steps.to_string(),
            p.segment_periods.to_string(),
            format!("{:.0}", p.steps_per_segment_period),
            format!("{:.2}", p.us_per_step),
            format!("{:.1}", p.us_per_segment_period),
            p.linear_solver.clone(),
        ]);
    }
    t
}

/// The terminal table.
pub fn table(points: &[Point]) -> String {
    rows(points).text()
}

/// The Markdown table (BENCHMARKS.md).
pub fn markdown(points: &[Point]) -> String {
    format!(
        "### Coupled solver scaling: cost per segment-period\n\n{}",
        rows(points).markdown()
    )
}
