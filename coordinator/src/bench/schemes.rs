//! `crawler bench schemes`: the co-simulation schemes against the coupled solver on the
//! same topologies, in one invocation (issue 12).
//!
//! 1. **Side by side** at the default settings: the coupled solver (`crawler simulate`,
//!    the topology's own tolerances), the Jacobi scheme (`[time] scheme = "jacobi"`, the
//!    topology's `h`) and the overlap scheme (`"overlap"`, the topology's overlap settings:
//!    the defaults for the bundled chains), each co-simulation in one process
//!    (`simulate --method lockstep`) and one process per segment (`crawler run`). Wall
//!    time is the median of `repeat` whole runs timed in this process (a `run` with its
//!    segment processes' start-up), next to the runner's own `wall_seconds`; the ratio of
//!    each to the coupled solver's.
//! 2. **Work-precision**: each method across four settings of its refinement knob
//!    ([`Method::settings`]: `h` of the Jacobi scheme, the window of the overlap scheme at
//!    2 sweeps, `rtol` of the coupled solver with `atol = 1e-3 rtol`), and the measured
//!    convergence order of each co-simulation ([`order`]).
//!
//! Every error is against a reference coupled run at rtol 1e-9 / atol 1e-12 of the same
//! topology and end time: relative errors of the period and the crawl speed, and the
//! largest absolute phase-lag difference (in periods, wrapped into half a period). The
//! co-simulations' local solvers keep the topology's tolerances. A run that stops early
//! is reported (`complete: false`, `stop`), not an error of the benchmark.

use std::io::IsTerminal as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context as _;
use serde::Serialize;

use super::scaling::Scheme;
use super::{median, Machine, Table};
use crate::plot::{self, Curve, CurvePoint, PlotError};
use crate::run::{coupled, distributed, lockstep, Coupling, RunResult, Runner};
use crate::topology::{CosimScheme, Draft, OverlapSpec, Topology};

/// The topologies of the benchmark by default (bundled names).
pub const TOPOLOGIES: [&str; 2] = ["chain4_direct", "chain8_direct"];
/// The default end time.
pub const T_END: f64 = 400.0;
/// The default number of timed runs of each measurement.
pub const REPEAT: usize = 3;
/// The most timed runs of each measurement.
pub const MAX_REPEAT: usize = 100;
/// The communication steps `h` of the Jacobi scheme's work-precision, coarse to fine.
pub const JACOBI_H: [f64; 4] = [0.04, 0.02, 0.01, 0.005];
/// The windows of the overlap scheme's work-precision, coarse to fine.
pub const OVERLAP_WINDOW: [f64; 4] = [0.4, 0.2, 0.1, 0.05];
/// The sweeps per window of the overlap scheme's work-precision.
pub const OVERLAP_SWEEPS: usize = 2;
/// The relative tolerances of the coupled solver's work-precision, coarse to fine.
pub const COUPLED_RTOL: [f64; 4] = [1e-4, 1e-5, 1e-6, 1e-7];
/// `atol / rtol` of the coupled solver's work-precision (the topologies' 1e-6 / 1e-9).
pub const ATOL_PER_RTOL: f64 = 1e-3;
/// The reference run's relative tolerance.
pub const REFERENCE_RTOL: f64 = 1e-9;
/// The reference run's absolute tolerance.
pub const REFERENCE_ATOL: f64 = 1e-12;
/// Errors below this are taken as this in the figure and the fitted orders (logarithms).
pub const ERROR_FLOOR: f64 = 1e-12;

/// One way of integrating a topology: a scheme and a runner.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Method {
    /// The coupled solver or a co-simulation scheme.
    pub scheme: Scheme,
    /// Which runner.
    pub runner: Runner,
}

/// The five methods, in table order.
pub const METHODS: [Method; 5] = [
    Method {
        scheme: Scheme::Coupled,
        runner: Runner::Coupled,
    },
    Method {
        scheme: Scheme::Jacobi,
        runner: Runner::Lockstep,
    },
    Method {
        scheme: Scheme::Jacobi,
        runner: Runner::Distributed,
    },
    Method {
        scheme: Scheme::Overlap,
        runner: Runner::Lockstep,
    },
    Method {
        scheme: Scheme::Overlap,
        runner: Runner::Distributed,
    },
];

impl Method {
    /// The command it stands for, with its scheme: `simulate (coupled)`,
    /// `lockstep (jacobi)`, `run (overlap)`.
    pub fn name(self) -> String {
        let command = match self.runner {
            Runner::Coupled => "simulate",
            Runner::Lockstep => "lockstep",
            Runner::Distributed => "run",
        };
        format!("{command} ({})", self.scheme.name())
    }

    /// The refinement knob: `rtol`, `h` or `window`.
    pub fn knob(self) -> &'static str {
        match self.scheme {
            Scheme::Coupled => "rtol",
            Scheme::Jacobi => "h",
            Scheme::Overlap => "window",
        }
    }

    /// The knob's settings of the work-precision, coarse to fine.
    pub fn settings(self) -> [f64; 4] {
        match self.scheme {
            Scheme::Coupled => COUPLED_RTOL,
            Scheme::Jacobi => JACOBI_H,
            Scheme::Overlap => OVERLAP_WINDOW,
        }
    }

    /// The knob's value in force in `topo`.
    fn setting_of(self, topo: &Topology) -> f64 {
        match self.scheme {
            Scheme::Coupled => topo.solver().rtol,
            Scheme::Jacobi => topo.time().h,
            Scheme::Overlap => topo.time().overlap.window,
        }
    }

    /// `base` over `t_end`, integrated this way with its knob at `setting` (`None`: the
    /// topology's own settings).
    pub fn variant(self, base: &Topology, setting: Option<f64>, t_end: f64) -> Draft {
        let mut d = base.draft();
        d.time.t_end = t_end;
        // The scheme is this method's, not decided from the times.
        d.time.scheme_auto = false;
        match self.scheme {
            Scheme::Coupled => {
                if let Some(rtol) = setting {
                    d.solver.rtol = rtol;
                    d.solver.atol = rtol * ATOL_PER_RTOL;
                }
            }
            Scheme::Jacobi => {
                d.time.scheme = CosimScheme::Jacobi;
                if let Some(h) = setting {
                    d.time.h = h;
                }
            }
            Scheme::Overlap => {
                d.time.scheme = CosimScheme::Overlap;
                if let Some(window) = setting {
                    d.time.overlap = OverlapSpec {
                        window,
                        sweeps: OVERLAP_SWEEPS,
                        ..OverlapSpec::default()
                    };
                }
            }
        }
        d
    }

    /// [`Method::variant`] checked, and refused unless it kept the scheme it was given (a
    /// topology whose scheme follows its times would otherwise measure another scheme
    /// under this one's name).
    pub fn topology(
        self,
        base: &Topology,
        setting: Option<f64>,
        t_end: f64,
    ) -> anyhow::Result<Topology> {
        let topo = self.variant(base, setting, t_end).check()?;
        let want = match self.scheme {
            Scheme::Coupled => None,
            Scheme::Jacobi => Some(CosimScheme::Jacobi),
            Scheme::Overlap => Some(CosimScheme::Overlap),
        };
        if let Some(want) = want {
            anyhow::ensure!(
                topo.time().scheme == want,
                "{}: {} would run [time] scheme = {:?} instead of {:?}",
                base.source(),
                self.name(),
                topo.time().scheme.name(),
                want.name()
            );
        }
        Ok(topo)
    }
}

/// The reference run of `base` over `t_end`.
pub fn reference_variant(base: &Topology, t_end: f64) -> Draft {
    let mut d = base.draft();
    d.time.t_end = t_end;
    d.solver.rtol = REFERENCE_RTOL;
    d.solver.atol = REFERENCE_ATOL;
    d
}

/// Check that every run [`run`] would make is a valid topology that its runner can run
/// (the windows and steps fit `t_end`, the chain fits `crawler run`), before anything
/// runs. The error names the topology, the method and the setting.
pub fn check(topologies: &[Topology], t_end: f64) -> anyhow::Result<()> {
    anyhow::ensure!(!topologies.is_empty(), "no topology to measure");
    for base in topologies {
        let problems = reference_variant(base, t_end).problems();
        anyhow::ensure!(
            problems.is_empty(),
            "{}: the reference run over t_end {t_end}: {}",
            base.source(),
            problems.join("; ")
        );
        for m in METHODS {
            let settings = std::iter::once(None).chain(m.settings().map(Some));
            for s in settings {
                let what = || {
                    format!(
                        "{}: {}{} over t_end {t_end}",
                        base.source(),
                        m.name(),
                        s.map_or(" at the topology's settings".into(), |v| format!(
                            " at {} {v}",
                            m.knob()
                        ))
                    )
                };
                let topo = m.topology(base, s, t_end).with_context(what)?;
                if m.scheme != Scheme::Coupled {
                    distributed::check(&topo).with_context(what)?;
                }
            }
        }
    }
    Ok(())
}

/// The gait measures the errors are taken of.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Gait {
    /// Period of segment 1.
    pub period: Option<f64>,
    /// Crawl speed.
    pub crawl_speed: Option<f64>,
    /// Phase lags (periods).
    pub phase_lags: Vec<Option<f64>>,
}

impl Gait {
    pub(crate) fn of(r: &RunResult) -> Self {
        let m = r.record.metrics(None);
        Gait {
            period: m.period,
            crawl_speed: m.crawl_speed,
            phase_lags: m.phase_lags,
        }
    }
}

/// The errors of a run against the reference.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Errors {
    /// `|period - reference| / |reference|`.
    pub period_error: Option<f64>,
    /// `|crawl speed - reference| / |reference|`.
    pub crawl_speed_error: Option<f64>,
    /// The largest `|lag - reference lag|` over the segments, wrapped into half a period
    /// (`None` when a lag is missing, or for one segment).
    pub phase_lag_error: Option<f64>,
}

fn relative(x: Option<f64>, reference: Option<f64>) -> Option<f64> {
    let (x, r) = (x?, reference?);
    (r != 0.0).then(|| (x - r).abs() / r.abs())
}

impl Errors {
    /// `gait` against `reference`.
    pub fn of(gait: &Gait, reference: &Gait) -> Self {
        let lags: Option<Vec<f64>> = gait
            .phase_lags
            .iter()
            .zip(&reference.phase_lags)
            .map(|(a, b)| {
                let d = (*a)? - (*b)?;
                Some((d - d.round()).abs())
            })
            .collect();
        let phase_lag_error = lags
            .filter(|l| !l.is_empty() && gait.phase_lags.len() == reference.phase_lags.len())
            .map(|l| l.into_iter().fold(0.0, f64::max));
        Errors {
            period_error: relative(gait.period, reference.period),
            crawl_speed_error: relative(gait.crawl_speed, reference.crawl_speed),
            phase_lag_error,
        }
    }
}

/// The reference run of one topology.
#[derive(Debug, Clone, Serialize)]
pub struct Reference {
    /// Topology name.
    pub topology: String,
    /// Segments.
    pub segments: usize,
    /// Integrated time.
    pub t_end: f64,
    /// Its relative tolerance.
    pub rtol: f64,
    /// Its absolute tolerance.
    pub atol: f64,
    /// Whether it completed.
    pub complete: bool,
    /// Wall seconds (one run).
    pub wall_seconds: f64,
    /// Its gait.
    #[serde(flatten)]
    pub gait: Gait,
}

/// One method at one setting on one topology.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// Topology name.
    pub topology: String,
    /// Segments.
    pub segments: usize,
    /// Integrated time.
    pub t_end: f64,
    /// `coupled`, `jacobi` or `overlap`.
    pub scheme: Scheme,
    /// `coupled`, `lockstep` or `distributed`.
    pub runner: Runner,
    /// [`Method::name`].
    pub method: String,
    /// `rtol`, `h` or `window` ([`Method::knob`]).
    pub knob: &'static str,
    /// Its value.
    pub setting: f64,
    /// The (local, for a co-simulation) solver's relative tolerance.
    pub rtol: f64,
    /// Its absolute tolerance.
    pub atol: f64,
    /// Whether every run completed.
    pub complete: bool,
    /// Why the last run stopped early, if it did.
    pub stop: Option<String>,
    /// Whether every timed run gave the same gait and rounds (bit for bit).
    pub repeats_agree: bool,
    /// Rounds per segment (`coupling.rounds`); `None` for the coupled solver.
    pub rounds: Option<u64>,
    /// Median wall seconds of the whole run, timed in this process.
    pub wall_seconds: f64,
    /// Every timed run's wall seconds.
    pub wall_seconds_runs: Vec<f64>,
    /// Median of the runner's own `wall_seconds` (the integration; for `run`, from
    /// writing the segments' configs and spawning their processes to the assembled result).
    pub run_wall_seconds: f64,
    /// `run` only: median of the seconds from the start signal to the last report (the
    /// stepping alone, without start-up and exit).
    pub stepping_seconds: Option<f64>,
    /// Accepted steps (all solvers).
    pub steps: u64,
    /// Its gait.
    #[serde(flatten)]
    pub gait: Gait,
    /// Its errors against the reference.
    #[serde(flatten)]
    pub errors: Errors,
    /// The coupling object of summary.json (co-simulations only).
    pub coupling: Option<Coupling>,
}

/// A [`Row`] of the side-by-side comparison.
#[derive(Debug, Clone, Serialize)]
pub struct Compared {
    /// The measurement.
    #[serde(flatten)]
    pub row: Row,
    /// Its wall seconds over the coupled solver's on the same topology.
    pub ratio_to_coupled: f64,
}

/// The measured convergence order of a co-simulation on one topology.
#[derive(Debug, Clone, Serialize)]
pub struct Order {
    /// Topology name.
    pub topology: String,
    /// `jacobi` or `overlap`.
    pub scheme: Scheme,
    /// `lockstep` or `distributed`.
    pub runner: Runner,
    /// [`Method::name`].
    pub method: String,
    /// Points of the fit.
    pub points: usize,
    /// `p` of period error ~ rounds^-p (least squares in log-log).
    pub period_order: Option<f64>,
    /// `p` of crawl-speed error ~ rounds^-p.
    pub crawl_speed_order: Option<f64>,
}

/// The JSON object of `bench schemes`.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// `schemes`.
    pub bench: &'static str,
    /// The machine.
    pub machine: Machine,
    /// Integrated time of every run.
    pub t_end: f64,
    /// Timed runs of each measurement.
    pub repeat: usize,
    /// The reference run of each topology.
    pub reference: Vec<Reference>,
    /// The five methods at their default settings, per topology.
    pub side_by_side: Vec<Compared>,
    /// Every method at every setting of its knob, per topology.
    pub work_precision: Vec<Row>,
    /// The co-simulations' measured orders, per topology.
    pub orders: Vec<Order>,
}

/// `p` with `error ~ rounds^-p`: minus the least-squares slope of `ln max(error,
/// ERROR_FLOOR)` against `ln rounds`; `None` with fewer than two points, a missing error
/// or rounds, or rounds all equal.
pub fn order(points: &[(Option<u64>, Option<f64>)]) -> Option<f64> {
    let xy: Option<Vec<(f64, f64)>> = points
        .iter()
        .map(|&(r, e)| {
            let r = r.filter(|&r| r > 0)? as f64;
            Some((r.ln(), e?.max(ERROR_FLOOR).ln()))
        })
        .collect();
    let xy = xy.filter(|v| v.len() >= 2)?;
    let n = xy.len() as f64;
    let (mx, my) = (
        xy.iter().map(|p| p.0).sum::<f64>() / n,
        xy.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let sxx: f64 = xy.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = xy.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    (sxx > 0.0).then(|| -sxy / sxx)
}

/// One timed run.
struct Timed {
    result: RunResult,
    /// Wall seconds of the whole call.
    wall: f64,
    /// A distributed run's seconds from the start signal to the last report.
    stepping: Option<f64>,
}

/// Run `topo` once by `runner`.
fn once(topo: &Topology, runner: Runner, exe: &Path) -> anyhow::Result<Timed> {
    let start = Instant::now();
    let (result, stepping) = match runner {
        Runner::Coupled => (coupled::simulate(topo, false), None),
        Runner::Lockstep => (lockstep::simulate(topo, false), None),
        Runner::Distributed => {
            let (r, info) = distributed::run(topo, exe, &distributed::Options::metrics_only())?;
            (r, Some(info.stepping_seconds))
        }
    };
    Ok(Timed {
        result,
        wall: start.elapsed().as_secs_f64(),
        stepping,
    })
}

/// Measure `method` on `base` at `setting` (`None`: the topology's own) `repeat` times.
fn measure(
    base: &Topology,
    method: Method,
    setting: Option<f64>,
    t_end: f64,
    repeat: usize,
    exe: &Path,
    reference: &Gait,
) -> anyhow::Result<Row> {
    let topo = method.topology(base, setting, t_end)?;
    let mut walls = Vec::new();
    let mut own = Vec::new();
    let mut stepping = Vec::new();
    let mut seen: Vec<(Gait, Option<u64>)> = Vec::new();
    let mut complete = true;
    let mut last = None;
    for _ in 0..repeat.max(1) {
        let t = once(&topo, method.runner, exe)
            .with_context(|| format!("{}: {}", base.name(), method.name()))?;
        let r = t.result;
        walls.push(t.wall);
        own.push(r.wall_seconds);
        stepping.extend(t.stepping);
        complete &= r.complete();
        seen.push((Gait::of(&r), r.coupling.as_ref().map(|c| c.rounds)));
        last = Some(r);
    }
    let r = last.expect("at least one run");
    let (gait, rounds) = seen[0].clone();
    let row = Row {
        topology: base.name().clone(),
        segments: topo.segments(),
        t_end,
        scheme: method.scheme,
        runner: method.runner,
        method: method.name(),
        knob: method.knob(),
        setting: method.setting_of(&topo),
        rtol: topo.solver().rtol,
        atol: topo.solver().atol,
        complete,
        stop: r.stop.as_ref().map(ToString::to_string),
        repeats_agree: seen.iter().all(|s| s == &seen[0]),
        rounds,
        wall_seconds: median(&walls),
        wall_seconds_runs: walls,
        run_wall_seconds: median(&own),
        stepping_seconds: (!stepping.is_empty()).then(|| median(&stepping)),
        steps: r.stats.steps,
        errors: Errors::of(&gait, reference),
        gait,
        coupling: r.coupling,
    };
    if std::io::stderr().is_terminal() {
        eprintln!(
            "bench schemes: {} {} {} {}: {:.2} s",
            row.topology, row.method, row.knob, row.setting, row.wall_seconds
        );
    }
    Ok(row)
}

/// Measure every topology ([`check`] them first with the same `t_end`); `exe` is the
/// crawler binary (the segment processes of `run`).
pub fn run(
    topologies: &[Topology],
    t_end: f64,
    repeat: usize,
    exe: &Path,
) -> anyhow::Result<Report> {
    let mut report = Report {
        bench: "schemes",
        machine: Machine::here(),
        t_end,
        repeat,
        reference: Vec::new(),
        side_by_side: Vec::new(),
        work_precision: Vec::new(),
        orders: Vec::new(),
    };
    for base in topologies {
        let topo = reference_variant(base, t_end).check()?;
        let Timed {
            result: r, wall, ..
        } = once(&topo, Runner::Coupled, exe)?;
        let reference = Reference {
            topology: base.name().clone(),
            segments: topo.segments(),
            t_end,
            rtol: REFERENCE_RTOL,
            atol: REFERENCE_ATOL,
            complete: r.complete(),
            wall_seconds: wall,
            gait: Gait::of(&r),
        };
        let gait = reference.gait.clone();
        report.reference.push(reference);

        let mut coupled_wall = None;
        for m in METHODS {
            let row = measure(base, m, None, t_end, repeat, exe, &gait)?;
            let c = *coupled_wall.get_or_insert(row.wall_seconds);
            report.side_by_side.push(Compared {
                ratio_to_coupled: row.wall_seconds / c,
                row,
            });
        }
        for m in METHODS {
            let mut rows = Vec::new();
            for s in m.settings() {
                rows.push(measure(base, m, Some(s), t_end, repeat, exe, &gait)?);
            }
            if m.scheme != Scheme::Coupled {
                let fit = |e: fn(&Errors) -> Option<f64>| {
                    order(
                        &rows
                            .iter()
                            .map(|r| (r.rounds, e(&r.errors)))
                            .collect::<Vec<_>>(),
                    )
                };
                report.orders.push(Order {
                    topology: base.name().clone(),
                    scheme: m.scheme,
                    runner: m.runner,
                    method: m.name(),
                    points: rows.len(),
                    period_order: fit(|e| e.period_error),
                    crawl_speed_order: fit(|e| e.crawl_speed_error),
                });
            }
            report.work_precision.extend(rows);
        }
    }
    Ok(report)
}

fn e(v: Option<f64>) -> String {
    v.map_or("-".into(), |v| format!("{v:.1e}"))
}

fn num(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |v| format!("{v:.digits$}"))
}

fn rounds(r: Option<u64>) -> String {
    r.map_or("-".into(), |r| r.to_string())
}

fn setting(r: &Row) -> String {
    match r.scheme {
        Scheme::Coupled => format!("{} {:e}", r.knob, r.setting),
        _ => format!("{} {}", r.knob, r.setting),
    }
}

/// The reference runs.
pub fn reference_rows(r: &Report) -> Table {
    let mut t = Table::new(&[
        "topology",
        "reference",
        "period",
        "crawl speed",
        "phase lags",
        "wall s",
    ]);
    for x in &r.reference {
        let lags: Vec<String> = x.gait.phase_lags.iter().map(|l| num(*l, 4)).collect();
        t.row(vec![
            x.topology.clone(),
            format!("coupled, rtol {:e} / atol {:e}", x.rtol, x.atol),
            num(x.gait.period, 6),
            num(x.gait.crawl_speed, 6),
            lags.join(" "),
            format!("{:.2}", x.wall_seconds),
        ]);
    }
    t
}

/// One line per measurement: `ratio` adds the wall time over the coupled solver's.
fn points<'a>(rows: impl Iterator<Item = (&'a Row, Option<f64>)>, ratio: bool) -> Table {
    let mut header = vec![
        "topology",
        "method",
        "setting",
        "rounds/segment",
        "wall s (median)",
        "own wall s",
        "stepping s",
    ];
    if ratio {
        header.push("/ coupled");
    }
    header.extend(["period rel err", "crawl speed rel err", "max lag err"]);
    let mut t = Table::new(&header);
    for (x, r) in rows {
        let mut cells = vec![
            x.topology.clone(),
            x.method.clone() + if x.complete { "" } else { " (incomplete)" },
            setting(x),
            rounds(x.rounds),
            format!("{:.3}", x.wall_seconds),
            format!("{:.3}", x.run_wall_seconds),
            num(x.stepping_seconds, 3),
        ];
        if ratio {
            cells.push(num(r, 2));
        }
        cells.extend([
            e(x.errors.period_error),
            e(x.errors.crawl_speed_error),
            e(x.errors.phase_lag_error),
        ]);
        t.row(cells);
    }
    t
}

/// The side-by-side comparison.
pub fn side_by_side_rows(r: &Report) -> Table {
    points(
        r.side_by_side
            .iter()
            .map(|c| (&c.row, Some(c.ratio_to_coupled))),
        true,
    )
}

/// The work-precision points.
pub fn work_precision_rows(r: &Report) -> Table {
    points(r.work_precision.iter().map(|x| (x, None)), false)
}

/// The measured orders.
pub fn order_rows(r: &Report) -> Table {
    let mut t = Table::new(&[
        "topology",
        "method",
        "knob",
        "period order",
        "crawl speed order",
    ]);
    for o in &r.orders {
        let knob = METHODS
            .iter()
            .find(|m| m.scheme == o.scheme)
            .map_or("", |m| m.knob());
        t.row(vec![
            o.topology.clone(),
            o.method.clone(),
            knob.to_string(),
            num(o.period_order, 2),
            num(o.crawl_speed_order, 2),
        ]);
    }
    t
}

/// `run (overlap) / simulate (coupled)` per topology, the headline.
pub fn headline(r: &Report) -> String {
    let ratios: Vec<String> = r
        .side_by_side
        .iter()
        .filter(|c| c.row.scheme == Scheme::Overlap && c.row.runner == Runner::Distributed)
        .map(|c| format!("{} {:.2}", c.row.topology, c.ratio_to_coupled))
        .collect();
    format!(
        "run (overlap) / simulate (coupled), wall time: {}",
        ratios.join(", ")
    )
}

/// The terminal tables.
pub fn table(r: &Report) -> String {
    format!(
        "reference runs (t_end {}):\n{}\nside by side (median of {}):\n{}{}\n\nwork-precision:\n{}\n\
         orders (error ~ rounds^-p, least squares over the 4 points):\n{}",
        r.t_end,
        reference_rows(r).text(),
        r.repeat,
        side_by_side_rows(r).text(),
        headline(r),
        work_precision_rows(r).text(),
        order_rows(r).text()
    )
}

/// The Markdown tables (BENCHMARKS.md).
pub fn markdown(r: &Report) -> String {
    format!(
        "### Schemes side by side (t_end {}, wall times medians of {})\n\n\
         Reference runs (errors below are against these):\n\n{}\n{}\n{}.\n\n\
         ### Work-precision\n\n{}\n\
         Measured orders (error ~ rounds^-p, least-squares slope over the 4 points):\n\n{}",
        r.t_end,
        r.repeat,
        reference_rows(r).markdown(),
        side_by_side_rows(r).markdown(),
        headline(r),
        work_precision_rows(r).markdown(),
        order_rows(r).markdown()
    )
}

/// The work-precision figure: crawl-speed relative error (at least [`ERROR_FLOOR`])
/// against rounds per segment and against wall seconds, one curve per method and topology.
pub fn figure(r: &Report, path: &Path) -> Result<PathBuf, PlotError> {
    let mut curves: Vec<Curve> = Vec::new();
    for x in &r.work_precision {
        let point = CurvePoint {
            rounds: x.rounds.map(|n| n as f64),
            wall_seconds: x.wall_seconds,
            error: x
                .errors
                .crawl_speed_error
                .map_or(f64::NAN, |e| e.max(ERROR_FLOOR)),
        };
        match curves
            .iter_mut()
            .find(|c| c.method == x.method && c.topology == x.topology)
        {
            Some(c) => c.points.push(point),
            None => curves.push(Curve {
                method: x.method.clone(),
                topology: x.topology.clone(),
                points: vec![point],
            }),
        }
    }
    let notes = [
        format!(
            "error: crawl speed against coupled rtol {REFERENCE_RTOL:e} / atol {REFERENCE_ATOL:e}, \
             floored at {ERROR_FLOOR:e}"
        ),
        format!(
            "t_end {}; wall: median of {}; lockstep and run give the same results, so their \
             curves coincide against rounds",
            r.t_end, r.repeat
        ),
    ];
    plot::work_precision(
        path,
        "bench schemes",
        "crawl speed rel. error",
        &curves,
        &notes,
    )
}
