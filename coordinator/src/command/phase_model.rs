//! `crawler phase-model FILE`: the weak-coupling phase model of a chain's edges
//! (docs/dynamics.md, "The phase model"): the single segment's adjoint, the interaction
//! functions of the edges' signals, the locked states they predict, and the lags and
//! periods simulated at each edge scale, for segments coupled by the edges alone and for
//! the topology's own chain (which also shares masses). Writes `phase_model.json`,
//! `phase_model.csv`, `interaction.csv` and `figures/phase_model.svg`.

use std::path::PathBuf;

use anyhow::anyhow;
use rayon::prelude::*;

use segment::solver::{DenseLu, Flow, Options, Rodas, SignTracker};

use super::{check_open, config, failed, CommandError};
use crate::dynamics::orbits;
use crate::dynamics::phase;
use crate::dynamics::phase_model::{
    lag_distance, Comparison, Isolated, LockedState, Measured, PhaseModel, SAMPLES,
};
use crate::dynamics::Family;
use crate::sweep::{self, Target};
use crate::topology::{self, Topology};

/// Arguments of `crawler phase-model`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The topology file (a chain of identical segments with edges).
    file: PathBuf,
    /// Output directory (default out/<topology name>-phase-model).
    #[arg(long)]
    out: Option<PathBuf>,
    /// The edges' common scales to simulate at (comma-separated, each > 0).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "0.001,0.003,0.01,0.03,0.1,0.3,1"
    )]
    scales: Vec<f64>,
    /// Length of every simulation (time units); the lags are measured over its last
    /// quarter.
    #[arg(long, default_value_t = 3000.0)]
    t_end: f64,
    /// Relative tolerance of the single segment's orbit and adjoint (the absolute one is
    /// 1e-5 of it). The interaction functions converge to 2.5e-4 of their largest value
    /// at 1e-10 (against 1e-11).
    #[arg(long, default_value_t = 1e-10)]
    rtol: f64,
    /// How long the search for the single segment's orbit may integrate.
    #[arg(long, default_value_t = 20_000.0)]
    settle: f64,
    /// Quasi-random starting phases for the search of locked states.
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u32).range(0..=100_000))]
    starts: u32,
    /// Which systems to simulate at each scale.
    #[arg(long, value_delimiter = ',', default_value = "isolated,chain")]
    systems: Vec<System>,
}

/// A system `crawler phase-model` simulates.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum System {
    /// Segments with their own masses, coupled by the edges alone.
    Isolated,
    /// The topology's chain (shared masses and the edges).
    Chain,
}

/// Check the topology, build the model, simulate, write, report.
pub fn run(args: Args) -> Result<(), CommandError> {
    let topo = topology::load(&args.file).map_err(config)?;
    let tol = super::continuation::shooting(args.rtol, args.settle)?;
    check_open(
        "--t-end",
        args.t_end,
        (0.0, f64::INFINITY),
        "a positive finite number",
    )?;
    if args.scales.is_empty() {
        return Err(config(anyhow!("--scales: give at least one scale")));
    }
    for s in &args.scales {
        check_open(
            "--scales",
            *s,
            (0.0, f64::INFINITY),
            "positive finite numbers",
        )?;
    }
    let source = args.file.display().to_string();
    applicable(&topo).map_err(|e| config(anyhow!("{source}: {e}")))?;
    let name = topo.name().clone();
    let dir = super::continuation::out_dir(&args.out, &name, "phase-model")?;
    let start = std::time::Instant::now();
    let unit = topo
        .modify(|d| {
            d.segments = 1;
            d.params.truncate(1);
            d.v0.truncate(1);
            d.edges.clear();
        })
        .map_err(|e| {
            config(anyhow!(
                "{source}: the single segment: {}",
                e.messages().join("; ")
            ))
        })?;
    let family = Family::new(unit, "edges.scale").map_err(|e| config(anyhow!(e)))?;
    let (z0, period) = orbits::orbit_at(&family, 1.0, args.settle, tol)
        .map_err(|e| failed(anyhow!("{source}: the single segment: {e}")))?;
    let sys = family.system_at(1.0).map_err(|e| failed(anyhow!("{e}")))?;
    let orbit = phase::adjoint_orbit(&sys, &z0, period, tol)
        .map_err(|e| failed(anyhow!("{source}: the adjoint: {e}")))?;
    let model = PhaseModel::new(&sys, &orbit, topo.segments(), topo.edges());
    let search = model.locked_states(args.starts as usize);
    let states = &search.states;
    let model_seconds = start.elapsed().as_secs_f64();
    let comparison: Vec<Comparison> = args
        .scales
        .par_iter()
        .map(|&s| {
            let wanted = |w: System| args.systems.contains(&w);
            let (isolated, chain) = rayon::join(
                || wanted(System::Isolated).then(|| isolated_run(&family, &topo, s, args.t_end)),
                || wanted(System::Chain).then(|| chain_run(&topo, s, args.t_end)),
            );
            Comparison {
                scale: s,
                isolated: judged(isolated, states, period, s),
                chain: judged(chain, states, period, s),
            }
        })
        .collect();
    let complete = comparison
        .iter()
        .all(|c| c.isolated.complete && c.chain.complete);
    let wall = start.elapsed().as_secs_f64();
    let json = serde_json::json!({
        "topology": name,
        "source": topo.source(),
        "complete": complete,
        "unit": {
            "period": period,
            "rtol": args.rtol,
            "grid_points": orbit.times.len(),
            "adjoint_drift": orbit.drift,
        },
        "interactions": model.interactions,
        "samples_per_period": SAMPLES,
        "starts": args.starts,
        "locked_states": states,
        "unsettled_starts": search.unsettled,
        "t_end": args.t_end,
        "measured_over": [0.75 * args.t_end, args.t_end],
        "comparison": comparison,
        "model_seconds": model_seconds,
        "wall_seconds": wall,
    });
    super::continuation::write_files(
        &dir,
        &[
            (
                "phase_model.json",
                super::continuation::json_text(&json).as_bytes(),
            ),
            (
                "phase_model.csv",
                csv(&comparison, topo.segments()).as_bytes(),
            ),
            ("interaction.csv", interaction_csv(&model).as_bytes()),
        ],
    )?;
    crate::plot::continuation::phase_model_figure(
        &dir.join("figures/phase_model.svg"),
        &name,
        &model,
        states,
        &comparison,
    )
    .map_err(failed)?;
    report(&name, period, &search, &comparison, model_seconds, wall);
    println!(
        "wrote {}/{{phase_model.json,phase_model.csv,interaction.csv,figures/phase_model.svg}}",
        dir.display()
    );
    if complete {
        Ok(())
    } else {
        Err(failed(anyhow!(
            "some simulations did not reach t_end (see phase_model.json, complete: false)"
        )))
    }
}

/// Why the phase model does not apply to `topo`, when it does not.
fn applicable(topo: &Topology) -> Result<(), String> {
    if topo.segments() < 2 {
        return Err("the phase model needs at least two segments".into());
    }
    if topo.edges().is_empty() {
        return Err("the phase model is of the edges, and there are none".into());
    }
    let first = &topo.params()[0];
    for (i, p) in topo.params().iter().enumerate().skip(1) {
        if p != first {
            return Err(format!(
                "segment {}: the phase model needs identical segments (one oscillator), \
                 and its groups differ from segment 1's",
                i + 1
            ));
        }
    }
    if let Some(k) = topo.edges().iter().position(|e| e.delay > 0.0) {
        return Err(format!(
            "edge {}: the phase model takes undelayed edges (a delay would enter as a phase \
             shift of the period's scale; sweep it with crawler sweep instead)",
            k + 1
        ));
    }
    if !topo.stimuli().is_empty() {
        return Err(
            "[[stimulus]] 1: the phase model is of the autonomous chain; \
                    remove the stimuli"
                .into(),
        );
    }
    if !topo.faults().is_empty() {
        return Err(
            "[[fault]] 1: the phase model is of the healthy chain; remove the faults".into(),
        );
    }
    Ok(())
}

/// Up-switch times per segment, or why the run stopped.
type Switches = Result<Vec<Vec<f64>>, (Vec<Vec<f64>>, String)>;

/// The segments coupled by the edges alone at scale `s`.
fn isolated_run(unit: &Family, topo: &Topology, s: f64, t_end: f64) -> Switches {
    let unit = match unit.system_at(1.0) {
        Ok(u) => u,
        Err(e) => return Err((Vec::new(), e)),
    };
    let sys = Isolated::new(unit, topo.segments(), topo.edges(), s);
    let n = topo.segments();
    let solver_spec = topo.solver();
    let opts = Options {
        rtol: solver_spec.rtol,
        atol: solver_spec.atol,
        max_steps: u64::MAX,
        method: solver_spec.method.tableau(),
        ..Options::default()
    };
    let dim = segment::solver::OdeSystem::dim(&sys);
    let mut solver = Rodas::new(dim, opts, DenseLu::new(dim));
    let mut y = sys.initial_state(topo.v0());
    let mut trackers: Vec<SignTracker> = (1..=n)
        .map(|i| SignTracker::new(y[sys.voltage(i)]))
        .collect();
    let mut ups = vec![Vec::new(); n];
    let mut t = 0.0;
    let result = solver.integrate(&sys, &mut t, &mut y, t_end, |step| {
        for i in 1..=n {
            if let Some((tc, true)) = trackers[i - 1].crossing(step, sys.voltage(i)) {
                ups[i - 1].push(tc);
            }
        }
        if crate::interrupt::requested().is_some() {
            Flow::Stop
        } else {
            Flow::Continue
        }
    });
    match result {
        Err(e) => Err((ups, format!("the solver failed at t = {t}: {e}"))),
        Ok(_) if t < t_end => Err((ups, format!("interrupted at t = {t}"))),
        Ok(_) => Ok(ups),
    }
}

/// The topology's chain with its edges scaled by `s`.
fn chain_run(topo: &Topology, s: f64, t_end: f64) -> Switches {
    let t = match topo.modify(|d| {
        sweep::apply(d, &Target::EdgeScale, s);
        d.time.t_end = t_end;
    }) {
        Ok(t) => t,
        Err(e) => return Err((Vec::new(), e.messages().join("; "))),
    };
    let r = crate::run::coupled::simulate(&t, false);
    let ups: Vec<Vec<f64>> = r
        .metrics(&t)
        .per_segment
        .into_iter()
        .map(|p| p.up_switches)
        .collect();
    match &r.stop {
        None => Ok(ups),
        Some(stop) => Err((ups, stop.to_string())),
    }
}

/// The measures of the last quarter of a run, against the model's stable states.
fn judged(run: Option<Switches>, states: &[LockedState], period: f64, s: f64) -> Measured {
    let Some(run) = run else {
        return Measured {
            pattern: "not simulated".into(),
            complete: true,
            ..Measured::default()
        };
    };
    let (ups, reason) = match run {
        Ok(u) => (u, None),
        Err((u, why)) => (u, Some(why)),
    };
    let mut m = late(&ups);
    m.simulated = true;
    m.complete = reason.is_none();
    m.reason = reason;
    if m.locked {
        if let Some(lags) = m.lags.iter().copied().collect::<Option<Vec<f64>>>() {
            let nearest = states
                .iter()
                .enumerate()
                .filter(|(_, st)| st.stable)
                .map(|(k, st)| (k, lag_distance(&st.lags, &lags)))
                .min_by(|a, b| a.1.total_cmp(&b.1));
            if let Some((k, d)) = nearest {
                let predicted = period / (1.0 + s * states[k].frequency_shift);
                m.nearest_state = Some(k);
                m.lag_error = Some(d);
                m.predicted_period = Some(predicted);
                m.period_error = m.period.map(|p| (p - predicted) / predicted);
            }
        }
    }
    m
}

/// Period, lags and locking over the last quarter of the switches' span.
fn late(ups: &[Vec<f64>]) -> Measured {
    let end = ups
        .iter()
        .flat_map(|u| u.last().copied())
        .fold(0.0, f64::max);
    let from = 0.75 * end;
    let inside = |u: &[f64]| -> Vec<f64> { u.iter().copied().filter(|&t| t >= from).collect() };
    let period_of = |u: &[f64]| -> Option<f64> {
        let w = inside(u);
        (w.len() >= 3).then(|| (w[w.len() - 1] - w[0]) / (w.len() - 1) as f64)
    };
    let periods: Vec<Option<f64>> = ups.iter().map(|u| period_of(u)).collect();
    let Some(p0) = periods.first().copied().flatten() else {
        return Measured {
            lags: vec![None; ups.len().saturating_sub(1)],
            pattern: "not oscillating".into(),
            ..Measured::default()
        };
    };
    let locked = periods
        .iter()
        .all(|p| p.is_some_and(|p| (p - p0).abs() <= 1e-3 * p0));
    let lags: Vec<Option<f64>> = (1..ups.len())
        .map(|i| {
            let p = periods[i - 1]?;
            crate::analysis::circular_lag(inside(&ups[i - 1]).into_iter(), &ups[i], p)
        })
        .collect();
    let pattern = if locked {
        sweep::lag_pattern(lags.iter().copied())
    } else {
        "unlocked".into()
    };
    Measured {
        period: Some(p0),
        lags,
        locked,
        pattern,
        ..Measured::default()
    }
}

fn num(v: f64) -> String {
    let mut s = String::new();
    crate::output::num(&mut s, v);
    s
}

fn opt(v: Option<f64>) -> String {
    v.map(num).unwrap_or_default()
}

fn csv(rows: &[Comparison], n: usize) -> String {
    let mut header: Vec<String> = [
        "scale",
        "system",
        "complete",
        "locked",
        "pattern",
        "period",
        "predicted_period",
        "period_error",
        "nearest_state",
        "lag_error",
    ]
    .map(String::from)
    .to_vec();
    header.extend((1..n).map(|i| format!("lag_{i}")));
    let records = rows.iter().flat_map(|c| {
        [("isolated", &c.isolated), ("chain", &c.chain)]
            .into_iter()
            .filter(|(_, m)| m.simulated)
            .map(move |(system, m)| {
                let mut r = vec![
                    num(c.scale),
                    system.to_string(),
                    m.complete.to_string(),
                    m.locked.to_string(),
                    m.pattern.clone(),
                    opt(m.period),
                    opt(m.predicted_period),
                    opt(m.period_error),
                    m.nearest_state.map(|k| k.to_string()).unwrap_or_default(),
                    opt(m.lag_error),
                ];
                r.extend(m.lags.iter().map(|l| opt(*l)));
                r
            })
    });
    sweep::csv_text(header, records)
}

fn interaction_csv(model: &PhaseModel) -> String {
    let mut header = vec!["psi_over_period".to_string()];
    header.extend(model.interactions.iter().map(|h| format!("H_{}", h.signal)));
    let records = (0..SAMPLES).map(|k| {
        let mut r = vec![num(k as f64 / SAMPLES as f64)];
        r.extend(model.interactions.iter().map(|h| num(h.samples[k])));
        r
    });
    sweep::csv_text(header, records)
}

fn lags_text(lags: impl IntoIterator<Item = Option<f64>>) -> String {
    let parts: Vec<String> = lags
        .into_iter()
        .map(|l| l.map_or("-".into(), |l| format!("{l:+.4}")))
        .collect();
    format!("[{}]", parts.join(", "))
}

fn report(
    name: &str,
    period: f64,
    search: &crate::dynamics::phase_model::Search,
    rows: &[Comparison],
    model_seconds: f64,
    wall: f64,
) {
    println!(
        "{name}: the single segment's period {period:.6}; phase model in {model_seconds:.2} s"
    );
    if search.states.is_empty() {
        println!("the averaged phase equations reached no locked state from the starts");
    }
    if search.unsettled > 0 {
        println!(
            "  {} starts ended with their phases still drifting apart (no locked state)",
            search.unsettled
        );
    }
    for (k, s) in search.states.iter().enumerate() {
        println!(
            "  state {k}: lags {} ({}), {}, period at scale 1 {:.4}, reached from {} starts",
            lags_text(s.lags.iter().map(|&l| Some(l))),
            s.pattern,
            if s.stable { "stable" } else { "unstable" },
            s.period_at_scale_1,
            s.basin
        );
    }
    println!("  scale     system    pattern        period      lag error  period error  lags");
    for c in rows {
        for (system, m) in [("isolated", &c.isolated), ("chain", &c.chain)] {
            if !m.simulated {
                continue;
            }
            println!(
                "  {:<9} {:<9} {:<14} {:<11} {:<10} {:<13} {}{}",
                c.scale,
                system,
                m.pattern,
                m.period.map_or("-".into(), |p| format!("{p:.5}")),
                m.lag_error.map_or("-".into(), |e| format!("{e:.2e}")),
                m.period_error.map_or("-".into(), |e| format!("{e:+.2e}")),
                lags_text(m.lags.iter().copied()),
                m.reason
                    .as_ref()
                    .map_or(String::new(), |r| format!("  (incomplete: {r})"))
            );
        }
    }
    println!("({wall:.1} s; lags and periods over the last quarter of each run)");
}
