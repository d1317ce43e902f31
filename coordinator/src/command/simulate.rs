//! `crawler simulate TOPOLOGY [--out DIR] [--method coupled]`: integrate in this process.

use std::path::PathBuf;

use anyhow::Context as _;

use super::{config, failed, CommandError};
use crate::output::{self, Summary};
use crate::run::{self, RunResult, Scheme};
use crate::topology::{self, Topology};

/// Arguments of `crawler simulate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The topology file.
    topology: PathBuf,
    /// Output directory (default out/<topology name>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Integration scheme.
    #[arg(long, value_enum, default_value = "coupled")]
    method: Scheme,
    /// Threads of `--method lockstep` with `[time] scheme = "overlap"` (the segments of a
    /// sweep integrate in parallel), 1 to 1024 (default or 0: one per core). The outputs
    /// do not depend on it.
    #[arg(long, value_parser = clap::value_parser!(u16).range(0..=1024))]
    jobs: Option<u16>,
    /// External inputs to apply (`inputs.csv` of a `crawler run --open`, docs/interface.md):
    /// with `--method lockstep`, the run that recorded them, byte for byte.
    #[arg(long, value_name = "inputs.csv")]
    inputs: Option<PathBuf>,
}

/// Load, integrate, write, report. A run that fails part-way still writes what it
/// computed (marked `complete: false`) and exits with code 1.
pub fn run(args: Args) -> Result<(), CommandError> {
    let topo = topology::load(&args.topology).map_err(config)?;
    let (topo, replay) = super::replay(topo, args.inputs.as_deref())?;
    if args.method == Scheme::Lockstep {
        run::lockstep::check(&topo).map_err(config)?;
    }
    let dir = args.out.unwrap_or_else(|| output::default_dir(&topo));
    super::check_out_dir("--out", &dir)?;
    crate::interrupt::install()
        .context("cannot install the Ctrl-C handler")
        .map_err(failed)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(usize::from(args.jobs.unwrap_or(0)))
        .build()
        .context("cannot start the worker threads")
        .map_err(failed)?;
    let result = pool.install(|| args.method.simulate(&topo, true));
    let mut summary = Summary::new(&topo, &result);
    summary.inputs = replay.write(&dir, None)?;
    finish(&topo, &dir, &summary, &result)
}

/// Write the outputs, print the report, and turn an incomplete run into exit code 1.
pub fn finish(
    topo: &Topology,
    dir: &std::path::Path,
    summary: &Summary,
    result: &RunResult,
) -> Result<(), CommandError> {
    output::write_run(dir, summary, result)
        .with_context(|| format!("cannot write the outputs to {}", dir.display()))
        .map_err(failed)?;
    print!("{}", report(topo, summary, result));
    println!(
        "wrote {}/{{summary.json,trajectory.csv,events.csv}}",
        dir.display()
    );
    match &result.stop {
        None => Ok(()),
        Some(why) => Err(failed(anyhow::anyhow!(
            "{why}; the outputs hold what was computed up to t = {} (complete: false)",
            crate::format::shown(result.t)
        ))),
    }
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "-".to_string(), |v| format!("{v:.digits$}"))
}

/// The human-readable summary printed on stdout.
pub fn report(topo: &Topology, s: &Summary, run: &RunResult) -> String {
    use std::fmt::Write as _;
    let m = &s.metrics;
    let mut o = String::new();
    let _ = writeln!(
        o,
        "{}: {} segment{}, {} ({} rtol {:e} atol {:e}, {}), t in [0, {}]",
        topo.name(),
        topo.segments(),
        if topo.segments() == 1 { "" } else { "s" },
        s.method,
        s.solver.method,
        s.solver.rtol,
        s.solver.atol,
        s.solver.linear,
        topo.time().t_end
    );
    let regime = m
        .regime
        .map_or("not classified", crate::analysis::Regime::name);
    match m.window {
        Some([a, b]) => {
            let periods = m.period.map_or(0.0, |p| ((b - a) / p).round());
            let _ = writeln!(
                o,
                "  regime: {regime}; window [{a:.4}, {b:.4}] ({periods} periods after a 3-period transient)"
            );
        }
        None => {
            let _ = writeln!(
                o,
                "  regime: {regime}; no window (segment 1 switched up {} times; a window needs 5)",
                m.per_segment[0].up_switches.len()
            );
        }
    }
    let _ = writeln!(
        o,
        "  period {}   crawl speed {}   stride {}",
        opt(m.period, 6),
        opt(m.crawl_speed, 6),
        opt(m.stride, 6)
    );
    let _ = writeln!(
        o,
        "  max |V| {} (closed form V_switch+ {:.6})   max |S| {} (closed form s_switch {})",
        opt(m.max_abs_voltage, 6),
        s.closed_form.v_switch_plus,
        opt(m.max_abs_strain, 6),
        crate::format::fixed_or_none(s.closed_form.s_switch, 6)
    );
    if let Some(w) = &s.energy.energy.window {
        let _ = writeln!(
            o,
            "  energy over the window: actuator work {:.6} (positive {:.6}), damper {:.6}, friction {:.6}; cost of transport {}",
            w.actuator_work,
            w.positive_actuator_work,
            w.damper_dissipation,
            w.friction_dissipation,
            opt(s.energy.cost_of_transport, 6)
        );
    }
    if topo.segments() > 1 {
        let _ = writeln!(
            o,
            "  wave speed {}   locked {}",
            opt(m.wave_speed, 4),
            m.locked.map_or("-", |l| if l { "yes" } else { "no" })
        );
        let _ = writeln!(
            o,
            "  {:>4} {:>10} {:>4} {:>9} {:>9} {:>9}",
            "seg", "period", "ups", "max|V|", "max|S|", "lag"
        );
        for (k, p) in m.per_segment.iter().enumerate() {
            let lag = m.phase_lags.get(k).copied().flatten();
            let _ = writeln!(
                o,
                "  {:>4} {:>10} {:>4} {:>9} {:>9} {:>9}",
                p.id,
                opt(p.period, 5),
                p.up_switches.len(),
                opt(p.max_abs_voltage, 4),
                opt(p.max_abs_strain, 4),
                opt(lag, 4)
            );
        }
    }
    let st = &run.stats;
    let _ = writeln!(
        o,
        "  {} steps ({} rejected), {} rhs evals, {} jacobians, {:.3} ms",
        st.steps,
        st.rejected,
        st.rhs_evals,
        st.jacobian_evals,
        run.wall_seconds * 1e3
    );
    if let Some(c) = &s.coupling {
        let how = match &c.counters {
            crate::run::SchemeCounters::Jacobi { hold, h } => {
                format!("{} hold, h {h}", hold.name())
            }
            crate::run::SchemeCounters::Overlap {
                window,
                sweeps,
                ghosts,
                mean_nodes,
                ..
            } => format!(
                "window {window}, {sweeps} sweeps, {ghosts} ghost(s) per side, {mean_nodes:.1} nodes per waveform"
            ),
        };
        let _ = writeln!(
            o,
            "  coupling: {} ({how}): {} rounds per segment, {} messages of at most {} bytes ({:.1} MB)",
            c.scheme,
            c.rounds,
            c.messages,
            c.message_bytes,
            c.bytes as f64 / 1e6
        );
    }
    if let Some(fa) = &s.fault_analysis {
        let _ = writeln!(
            o,
            "  faults: the wave in each phase (periods of segment 1, lags in periods)"
        );
        let _ = writeln!(
            o,
            "       t0       t1  faults     period  crawl speed  locked  lags"
        );
        for ph in &fa.phases {
            let faults: Vec<String> = ph.faults.iter().map(ToString::to_string).collect();
            let lags: Vec<String> = ph.phase_lags.iter().map(|l| opt(*l, 3)).collect();
            let _ = writeln!(
                o,
                "  {:>7.1}  {:>7.1}  {:>6}  {:>9}  {:>11}  {:>6}  {}",
                ph.span[0],
                ph.span[1],
                if faults.is_empty() {
                    "-".to_string()
                } else {
                    faults.join(",")
                },
                opt(ph.period, 5),
                opt(ph.crawl_speed, 5),
                ph.locked.map_or("-", |l| if l { "yes" } else { "no" }),
                lags.join(" ")
            );
        }
        let _ = writeln!(
            o,
            "  re-locked after the last fault edge: {}",
            fa.relocked_at
                .map_or_else(|| "no".to_string(), |t| format!("at t = {t:.1}"))
        );
    }
    if !run.complete() {
        let _ = writeln!(
            o,
            "  INCOMPLETE: stopped at t = {}",
            crate::format::shown(run.t)
        );
    }
    o
}
