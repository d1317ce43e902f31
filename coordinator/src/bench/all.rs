//! `crawler bench all`: every benchmark in one run, with the machine described, as JSON
//! and as Markdown tables (the source of BENCHMARKS.md).

use std::fmt::Write as _;
use std::path::Path;

use serde::Serialize;

use super::{latency, lockstep, scaling, solver, wave};
use crate::topology::Topology;

/// The machine the figures come from.
#[derive(Debug, Clone, Serialize)]
pub struct Machine {
    /// CPU model (from /proc/cpuinfo).
    pub cpu: String,
    /// Cores available to this process.
    pub cores: usize,
    /// Kernel release.
    pub kernel: String,
}

impl Machine {
    /// Read it off this machine.
    pub fn here() -> Self {
        let cpu = std::fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|s| {
                s.lines()
                    .find(|l| l.starts_with("model name"))
                    .and_then(|l| l.split(':').nth(1))
                    .map(|m| m.trim().to_string())
            })
            .unwrap_or_else(|| "unknown".into());
        let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease")
            .map(|s| s.trim().to_string())
            .unwrap_or_else(|_| "unknown".into());
        Machine {
            cpu,
            cores: crate::run::distributed::cores(),
            kernel,
        }
    }
}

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
}

/// Run every benchmark (`smoke`: a few short runs of each); `chains` are the topologies
/// of `wave` ([`wave::bundled_chains`], at least one).
pub fn run(exe: &Path, chains: &[Topology], smoke: bool) -> anyhow::Result<AllReport> {
    anyhow::ensure!(
        !chains.is_empty(),
        "bench all: no chain topology for `wave`"
    );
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
        latency::run(exe, 200, 20)?
    } else {
        latency::run(exe, 20000, 2000)?
    };
    Ok(AllReport {
        bench: "all",
        smoke,
        machine: Machine::here(),
        solver,
        scaling,
        lockstep,
        wave,
        latency,
    })
}

fn o(v: Option<f64>, d: usize) -> String {
    v.map_or("-".into(), |v| format!("{v:.d$}"))
}

/// The Markdown tables of a report.
pub fn markdown(r: &AllReport) -> String {
    let mut s = String::new();
    let m = &r.machine;
    let _ = writeln!(
        s,
        "Machine: {} ({} cores), Linux {}.\n",
        m.cpu, m.cores, m.kernel
    );
    let _ = writeln!(s, "### Solver: the paper case over t in [0, 100]\n");
    let _ = writeln!(
        s,
        "| method | rtol | atol | median ms | steps | RHS evals | max state error |"
    );
    let _ = writeln!(s, "| --- | --- | --- | --- | --- | --- | --- |");
    for p in std::iter::once(&r.solver.main).chain(&r.solver.work_precision) {
        let _ = writeln!(
            s,
            "| {} | {:.0e} | {:.0e} | {:.3} | {} | {} | {:.1e} |",
            p.method,
            p.rtol,
            p.atol,
            p.median_seconds * 1e3,
            p.steps,
            p.rhs_evals,
            p.max_state_error
        );
    }
    let _ = writeln!(
        s,
        "\n### Solver: chains (wave coupling), t in [0, 100], default tolerances\n"
    );
    let _ = writeln!(
        s,
        "| N | median ms | steps | RHS evals | max state error (vs rtol 1e-9) | linear solver |"
    );
    let _ = writeln!(s, "| --- | --- | --- | --- | --- | --- |");
    for c in &r.solver.chains {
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
    let _ = writeln!(s, "\n### Coupled solver scaling: cost per segment-period\n");
    let _ = writeln!(
        s,
        "| N | family | steps | steps per segment-period | us per step | ms per segment-period |"
    );
    let _ = writeln!(s, "| --- | --- | --- | --- | --- | --- |");
    for p in &r.scaling {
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
    let _ = writeln!(s, "\n### Lockstep steps per second\n");
    let _ = writeln!(
        s,
        "| N | waits | distributed | in-process | bare iceoryx2 | distributed / bare cost | neighbour update p50 / p99 (us) |"
    );
    let _ = writeln!(s, "| --- | --- | --- | --- | --- | --- | --- |");
    for p in &r.lockstep {
        let _ = writeln!(
            s,
            "| {} | {} | {:.0} | {:.0} | {:.0} | {:.2} | {} |",
            p.segments,
            p.wait_strategy,
            p.distributed_steps_per_s,
            p.in_process_steps_per_s,
            p.bare_ipc_steps_per_s,
            p.distributed_over_bare,
            super::lockstep::latency_cell(p)
        );
    }
    let _ = writeln!(
        s,
        "\n### Round-trip latency, 64-byte segment message, two processes\n"
    );
    let _ = writeln!(
        s,
        "| transport | p50 us | p99 us | p99.9 us | max us | round trips |"
    );
    let _ = writeln!(s, "| --- | --- | --- | --- | --- | --- |");
    for (name, t) in &r.latency.transports {
        let _ = writeln!(
            s,
            "| {name} | {:.2} | {:.2} | {:.1} | {:.0} | {} |",
            t.p50_us, t.p99_us, t.p999_us, t.max_us, t.round_trips
        );
    }
    let _ = writeln!(
        s,
        "\n### Waves: bundled chains across gain factors (coupled / distributed)\n"
    );
    let _ = writeln!(s, "| topology | gain factor | period | crawl speed | wave speed | lags | wall s coupled | wall s distributed |");
    let _ = writeln!(s, "| --- | --- | --- | --- | --- | --- | --- | --- |");
    for p in &r.wave {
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
