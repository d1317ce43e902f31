//! `crawler bench solver`: the coupled solver on the paper's Fig. 2 case over
//! `t in [0, 100]`: median wall time of one solve, cost counters, and the max state
//! error at `t = 100` against the project's own tight-tolerance solution.

use std::fmt::Write as _;

use anyhow::Context as _;
use serde::Serialize;

use segment::model::{Chain, Params};
use segment::solver::{
    FixedLu, Flow, OdeSystem, Options, Rodas, SolveError, Stats, Tableau, RODAS4, RODAS5P,
};

use super::{median, time_runs};

/// End of the benchmark interval.
pub const T_END: f64 = 100.0;
/// Tolerances of the reference solution.
pub const REFERENCE: (f64, f64) = (1e-11, 1e-14);

/// The paper case solved once: final state and counters.
///
/// # Panics
/// If the solver fails, which it does not for the paper's groups (the criterion benches
/// call this); [`try_solve`] reports the failure instead.
pub fn solve_paper(params: &Params, v0: f64, opts: Options) -> (Vec<f64>, Stats) {
    try_solve(params, v0, opts).expect("the paper case integrates")
}

/// One segment with `params` from `V(0) = v0` over `[0, T_END]`: final state and counters,
/// or why the solver stopped (a `--topology` whose groups or initial voltage it cannot
/// integrate).
pub fn try_solve(params: &Params, v0: f64, opts: Options) -> Result<(Vec<f64>, Stats), SolveError> {
    let chain = Chain::new(vec![*params], Vec::new());
    let mut y = chain.layout().initial_state(&[v0]);
    let mut s = Rodas::new(chain.dim(), opts, FixedLu::<5>::default());
    let mut t = 0.0;
    s.integrate(&chain, &mut t, &mut y, T_END, |_| Flow::Continue)?;
    Ok((y, s.stats()))
}

/// One measured configuration.
#[derive(Debug, Clone, Serialize)]
pub struct Point {
    /// Rosenbrock method.
    pub method: &'static str,
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute tolerance.
    pub atol: f64,
    /// Median wall time of one solve over [0, 100].
    pub median_seconds: f64,
    /// Timed runs.
    pub runs: usize,
    /// Accepted steps.
    pub steps: u64,
    /// Rejected steps.
    pub rejected: u64,
    /// Right-hand-side evaluations.
    pub rhs_evals: u64,
    /// Jacobian evaluations.
    pub jacobian_evals: u64,
    /// Max abs state difference at t = 100 from the reference.
    pub max_state_error: f64,
}

/// The benchmark's JSON object.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// `solver`.
    pub bench: &'static str,
    /// What was solved.
    pub problem: &'static str,
    /// The configuration of the topology's tolerances.
    #[serde(flatten)]
    pub main: Point,
    /// The reference solution's settings and cost.
    pub reference: Point,
    /// Work-precision sweep over tolerances for both methods.
    pub work_precision: Vec<Point>,
    /// Chains (travelling-wave coupling), when asked for.
    pub chains: Vec<ChainPoint>,
}

fn measure(
    params: &Params,
    v0: f64,
    method: &'static Tableau,
    rtol: f64,
    atol: f64,
    reference: &[f64],
    min_seconds: f64,
) -> anyhow::Result<Point> {
    let opts = Options {
        rtol,
        atol,
        method,
        ..Options::default()
    };
    let (y, stats) = try_solve(params, v0, opts).with_context(|| {
        format!(
            "the solver failed at rtol {rtol:e}, atol {atol:e} ({})",
            method.name
        )
    })?;
    // The same deterministic solve as above, so it succeeds again.
    let times = time_runs(5, min_seconds, || {
        let _ = std::hint::black_box(try_solve(params, v0, opts));
    });
    Ok(Point {
        method: method.name,
        rtol,
        atol,
        median_seconds: median(&times),
        runs: times.len(),
        steps: stats.steps,
        rejected: stats.rejected,
        rhs_evals: stats.rhs_evals,
        jacobian_evals: stats.jacobian_evals,
        max_state_error: y
            .iter()
            .zip(reference)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max),
    })
}

/// Run the benchmark at the given tolerances and method (the topology's), plus a
/// work-precision sweep when `sweep` is set. Fails when the solver cannot integrate the
/// given groups and initial voltage (a valid topology can still be one it cannot, e.g.
/// `v0 = 1e300`, whose cube overflows).
pub fn run(
    params: &Params,
    v0: f64,
    method: &'static Tableau,
    rtol: f64,
    atol: f64,
    sweep: bool,
) -> anyhow::Result<Report> {
    let ref_opts = Options {
        rtol: REFERENCE.0,
        atol: REFERENCE.1,
        ..Options::default()
    };
    let (reference, ref_stats) = try_solve(params, v0, ref_opts).with_context(|| {
        format!(
            "the reference solve (rtol {:e}, atol {:e}) failed",
            REFERENCE.0, REFERENCE.1
        )
    })?;
    let main = measure(params, v0, method, rtol, atol, &reference, 1.0)?;
    let mut work_precision = Vec::new();
    if sweep {
        for m in [&RODAS4, &RODAS5P] {
            for k in 4..=8 {
                let rtol = 10f64.powi(-k);
                work_precision.push(measure(params, v0, m, rtol, rtol * 1e-3, &reference, 0.3)?);
            }
        }
    }
    Ok(Report {
        bench: "solver",
        problem: "paper Fig. 2 case (single segment, V(0) = 2), t in [0, 100]",
        main,
        reference: Point {
            method: RODAS4.name,
            rtol: REFERENCE.0,
            atol: REFERENCE.1,
            median_seconds: f64::NAN,
            runs: 1,
            steps: ref_stats.steps,
            rejected: ref_stats.rejected,
            rhs_evals: ref_stats.rhs_evals,
            jacobian_evals: ref_stats.jacobian_evals,
            max_state_error: 0.0,
        },
        work_precision,
        chains: Vec::new(),
    })
}

/// The coupled solver on a chain of `n` segments (the travelling-wave coupling of
/// `bench scaling`) over t in [0, T_END].
#[derive(Debug, Clone, Serialize)]
pub struct ChainPoint {
    /// Segments.
    pub segments: usize,
    /// Median wall time of one solve.
    pub median_seconds: f64,
    /// Timed runs.
    pub runs: usize,
    /// Accepted steps.
    pub steps: u64,
    /// Right-hand-side evaluations.
    pub rhs_evals: u64,
    /// Max abs state difference at t = 100 from a rtol 1e-9 solution.
    pub max_state_error: f64,
    /// The factorisation used.
    pub linear_solver: String,
}

/// Measure chains of the given sizes at default tolerances.
pub fn chains(sizes: &[usize]) -> Vec<ChainPoint> {
    sizes
        .iter()
        .map(|&n| {
            let topo = super::scaling::chain(n, Some(20000.0), T_END)
                .check()
                .expect("a valid chain");
            let fine = topo
                .modify(|fine| {
                    fine.solver.rtol = 1e-9;
                    fine.solver.atol = 1e-12;
                })
                .expect("valid tolerances");
            let reference = crate::run::coupled::simulate(&fine, false).state;
            let r = crate::run::coupled::simulate(&topo, false);
            let times = time_runs(3, 0.5, || {
                std::hint::black_box(crate::run::coupled::simulate(&topo, false));
            });
            ChainPoint {
                segments: n,
                median_seconds: median(&times),
                runs: times.len(),
                steps: r.stats.steps,
                rhs_evals: r.stats.rhs_evals,
                max_state_error: r
                    .state
                    .iter()
                    .zip(&reference)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max),
                linear_solver: r.linear_solver,
            }
        })
        .collect()
}

/// The tolerance runs of a report (the main one, then the work-precision sweep) as one
/// table.
pub fn rows(r: &Report) -> super::Table {
    let mut t = super::Table::new(&[
        "method",
        "rtol",
        "atol",
        "median ms",
        "steps",
        "rejected",
        "RHS evals",
        "max state error",
    ]);
    for p in std::iter::once(&r.main).chain(&r.work_precision) {
        t.row(vec![
            p.method.to_string(),
            format!("{:.0e}", p.rtol),
            format!("{:.0e}", p.atol),
            format!("{:.4}", p.median_seconds * 1e3),
            p.steps.to_string(),
            p.rejected.to_string(),
            p.rhs_evals.to_string(),
            format!("{:.2e}", p.max_state_error),
        ]);
    }
    t
}

/// The terminal table of a report.
pub fn table(r: &Report) -> String {
    format!(
        "{}\n{}reference: {} rtol {:e} atol {:e}, {} steps\n",
        r.problem,
        rows(r).text(),
        r.reference.method,
        r.reference.rtol,
        r.reference.atol,
        r.reference.steps
    )
}

/// The Markdown tables of a report (BENCHMARKS.md): the tolerances, then the chains.
pub fn markdown(r: &Report) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "### Solver: the paper case over t in [0, 100]\n");
    s += &rows(r).markdown();
    let _ = writeln!(
        s,
        "\n### Solver: chains (wave coupling), t in [0, 100], default tolerances\n"
    );
    let _ = writeln!(
        s,
        "| N | median ms | steps | RHS evals | max state error (vs rtol 1e-9) | linear solver |"
    );
    let _ = writeln!(s, "| --- | --- | --- | --- | --- | --- |");
    for c in &r.chains {
        let _ = writeln!(
            s,
            "| {} | {:.1} | {} | {} | {:.1e} | {} |",
            c.segments,
            c.median_seconds * 1e3,
            c.steps,
            c.rhs_evals,
            c.max_state_error,
            c.linear_solver
        );
    }
    s
}
