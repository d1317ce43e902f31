//! `crawler prc FILE [--out DIR]`: the phase response of the topology's periodic orbit,
//! adjoint and direct (docs/dynamics.md), written as `prc.json`, `prc.csv` and
//! `figures/prc.svg`.

use std::path::PathBuf;

use anyhow::anyhow;

use super::{check_open, config, failed, CommandError};
use crate::dynamics::orbits;
use crate::dynamics::phase;
use crate::dynamics::Family;
use crate::topology;

/// Arguments of `crawler prc`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The topology file.
    file: PathBuf,
    /// Output directory (default out/<topology name>-prc).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Phases sampled over one period.
    #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u32).range(2..=100_000))]
    points: u32,
    /// Measure the direct response at every K-th sampled phase.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    direct_every: u32,
    /// The kick of the direct method (V_1 and S_1).
    #[arg(long, default_value_t = 1e-4)]
    kick: f64,
    /// Relative tolerance of the integrations (the absolute one is 1e-5 of it).
    #[arg(long, default_value_t = 1e-9)]
    rtol: f64,
    /// How long the search for the orbit may integrate (time units).
    #[arg(long, default_value_t = 20_000.0)]
    settle: f64,
}

/// Find the orbit, compute its phase response, write, report.
pub fn run(args: Args) -> Result<(), CommandError> {
    let topo = topology::load(&args.file).map_err(config)?;
    let tol = super::continuation::shooting(args.rtol, args.settle)?;
    check_open("--kick", args.kick, (0.0, 0.1), "in (0, 0.1)")?;
    let name = topo.name().clone();
    let dir = super::continuation::out_dir(&args.out, &name, "prc")?;
    // A family in a key the orbit does not depend on: the base topology's own orbit.
    let family = Family::new(topo, "edges.scale").map_err(|e| config(anyhow!(e)))?;
    let start = std::time::Instant::now();
    let (z0, period) = orbits::orbit_at(&family, 1.0, args.settle, tol)
        .map_err(|e| failed(anyhow!("{}: {e}", args.file.display())))?;
    let sys = family.system_at(1.0).map_err(|e| failed(anyhow!("{e}")))?;
    let prc = phase::prc(
        &sys,
        &z0,
        period,
        tol,
        args.points as usize,
        args.direct_every as usize,
        args.kick,
    )
    .map_err(|e| failed(anyhow!("{}: {e}", args.file.display())))?;
    let wall = start.elapsed().as_secs_f64();
    let agreement = agreement(&prc);
    let json = serde_json::json!({
        "topology": name,
        "source": family.base().source(),
        "rtol": args.rtol,
        "prc": prc,
        "direct_vs_adjoint": agreement,
        "wall_seconds": wall,
    });
    super::continuation::write_files(
        &dir,
        &[
            ("prc.json", super::continuation::json_text(&json).as_bytes()),
            ("prc.csv", csv(&prc).as_bytes()),
        ],
    )?;
    crate::plot::continuation::prc_figure(&dir.join("figures/prc.svg"), &name, &prc)
        .map_err(failed)?;
    println!(
        "{name}: period {period}, phase response at {} phases ({wall:.2} s); direct vs adjoint: \
         largest difference {:.3e} (V_1), {:.3e} (S_1) of the curve's largest value",
        prc.points.len(),
        agreement[0],
        agreement[1]
    );
    println!(
        "wrote {}/{{prc.json,prc.csv,figures/prc.svg}}",
        dir.display()
    );
    Ok(())
}

/// The largest |direct - adjoint| over the measured phases, relative to the adjoint
/// curve's largest |value|, for `V_1` and `S_1`.
pub fn agreement(p: &phase::Prc) -> [f64; 2] {
    let mut out = [0.0; 2];
    for (slot, (index, pick)) in [
        (
            p.voltage_index,
            (|q: &phase::PrcPoint| q.direct_voltage) as fn(&phase::PrcPoint) -> Option<f64>,
        ),
        (p.strain_index, |q: &phase::PrcPoint| q.direct_strain),
    ]
    .into_iter()
    .enumerate()
    {
        let scale = p
            .points
            .iter()
            .map(|q| q.adjoint[index].abs())
            .fold(0.0, f64::max)
            .max(f64::MIN_POSITIVE);
        out[slot] = p
            .points
            .iter()
            .filter_map(|q| pick(q).map(|d| (d - q.adjoint[index]).abs()))
            .fold(0.0, f64::max)
            / scale;
    }
    out
}

fn csv(p: &phase::Prc) -> String {
    let mut w = crate::output::csv_writer();
    w.write_record([
        "phase",
        "t",
        "adjoint_voltage",
        "adjoint_strain",
        "direct_voltage",
        "direct_strain",
    ])
    .expect("in memory");
    let num = |v: f64| {
        let mut s = String::new();
        crate::output::num(&mut s, v);
        s
    };
    let opt = |v: Option<f64>| v.map(num).unwrap_or_default();
    for q in &p.points {
        w.write_record([
            num(q.phase),
            num(q.t),
            num(q.adjoint[p.voltage_index]),
            num(q.adjoint[p.strain_index]),
            opt(q.direct_voltage),
            opt(q.direct_strain),
        ])
        .expect("in memory");
    }
    String::from_utf8(w.into_inner().expect("in memory")).expect("UTF-8")
}
