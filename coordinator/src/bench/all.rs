//! `crawler bench all`: every benchmark in one run, with the machine described, as JSON
//! and as Markdown tables (the source of BENCHMARKS.md).

use std::path::Path;

use serde::Serialize;

use super::{latency, lockstep, scaling, schemes, solver, wave, Machine};
use crate::topology::Topology;

/// Everything.
#[derive(Debug, Clone, Serialize)]
pub struct AllReport {
    /// `all`.
    pub bench: &'static str,
    /// Short runs (smoke mode).
    pub smoke: bool,
    /// The machine.
    pub machine: Machine,
    /// `bench solver`.
    pub solver: solver::Report,
    /// `bench scaling`.
    pub scaling: Vec<scaling::Point>,
    /// `bench lockstep`.
    pub lockstep: Vec<lockstep::Point>,
    /// `bench wave`.
    pub wave: Vec<wave::Point>,
    /// `bench latency`.
    pub latency: latency::Report,
    /// `bench schemes` (over [`SCHEMES_T_END`], or [`SCHEMES_SMOKE_T_END`] once).
    pub schemes: schemes::Report,
}

/// The end time of `bench schemes` in `bench all` (a quarter of the bundled chains' 400,
/// long enough for every gait measure of chain8_direct).
pub const SCHEMES_T_END: f64 = 100.0;
/// The same in smoke mode (the shortest whole number of windows giving chain4_direct
/// every gait measure), with one timed run of each measurement.
pub const SCHEMES_SMOKE_T_END: f64 = 80.0;

/// The topologies of `bench schemes` in `bench all`, out of the chains of `wave`: those of
/// [`schemes::TOPOLOGIES`] found (the first alone in smoke mode), else the first chain.
pub fn schemes_chains(chains: &[Topology], smoke: bool) -> Vec<Topology> {
    let mut out: Vec<Topology> = schemes::TOPOLOGIES
        .iter()
        .filter_map(|n| chains.iter().find(|c| c.name() == n).cloned())
        .collect();
    if out.is_empty() {
        out.extend(chains.first().cloned());
    }
    if smoke {
        out.truncate(1);
    }
    out
}

/// The end time and timed runs of `bench schemes` in `bench all`.
pub fn schemes_settings(smoke: bool) -> (f64, usize) {
    if smoke {
        (SCHEMES_SMOKE_T_END, 1)
    } else {
        (SCHEMES_T_END, schemes::REPEAT)
    }
}

/// Run every benchmark (`smoke`: a few short runs of each); `chains` are the topologies
/// of `wave` ([`wave::bundled_chains`], at least one), and give those of `schemes`
/// ([`schemes_chains`], checked with [`schemes::check`] first).
pub fn run(exe: &Path, chains: &[Topology], smoke: bool) -> anyhow::Result<AllReport> {
    anyhow::ensure!(
        !chains.is_empty(),
        "bench all: no chain topology for `wave`"
    );
    let (t_end, repeat) = schemes_settings(smoke);
    let scheme_chains = schemes_chains(chains, smoke);
    schemes::check(&scheme_chains, t_end)?;
    let p = segment::model::Params::PAPER_FIG2;
    let mut solver = solver::run(&p, 2.0, &segment::solver::RODAS4, 1e-6, 1e-9, !smoke)?;
    solver.chains = solver::chains(if smoke { &[8] } else { &[8, 64] });
    let scaling = if smoke {
        scaling::run(&[1, 4], 20000.0, 20.0)
    } else {
        scaling::run(&[1, 4, 16, 64, 256], 20000.0, 100.0)
    };
    let lockstep = if smoke {
        lockstep::run(exe, &[1, 2], 1.0)?
    } else {
        lockstep::run(exe, &[1, 2, 4, 8, 16], 100.0)?
    };
    let wave = if smoke {
        wave::run(&chains[..1], &[1.0], Some(100.0), Some(exe))?
    } else {
        wave::run(chains, &[0.8, 1.0, 1.2], None, Some(exe))?
    };
    let latency = if smoke {
        latency::run(exe, 200, 20, &latency::PAYLOADS)?
    } else {
        latency::run(exe, 20000, 2000, &latency::PAYLOADS)?
    };
    let schemes = schemes::run(&scheme_chains, t_end, repeat, exe)?;
    Ok(AllReport {
        bench: "all",
        smoke,
        machine: Machine::here(),
        solver,
        scaling,
        lockstep,
        wave,
        latency,
        schemes,
    })
}

/// The Markdown tables of a report (the source of BENCHMARKS.md): the machine, then each
/// benchmark's own tables.
pub fn markdown(r: &AllReport) -> String {
    let m = &r.machine;
    let mut s = format!(
        "Machine: {} ({} cores), Linux {}.\n\n",
        m.cpu, m.cores, m.kernel
    );
    s.push_str(&solver::markdown(&r.solver));
    s.push('\n');
    s.push_str(&scaling::markdown(&r.scaling));
    s.push('\n');
    s.push_str(&lockstep::markdown(&r.lockstep));
    s.push('\n');
    s.push_str(&latency::markdown(&r.latency));
    s.push('\n');
    s.push_str(&wave::markdown(&r.wave));
    s.push('\n');
    s.push_str(&schemes::markdown(&r.schemes));
    s
}
