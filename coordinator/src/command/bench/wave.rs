//! `crawler bench wave`: the gait of every bundled chain across coupling gains, coupled
//! and distributed.

use std::path::PathBuf;

use super::{bad, check_t_end, exe, print};
use crate::bench;
use crate::command::{config, failed, CommandError};

/// Arguments of `crawler bench wave`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
    /// Factors on every edge gain, each finite.
    #[arg(long, value_delimiter = ',', default_values_t = [0.8, 1.0, 1.2])]
    gains: Vec<f64>,
    /// Integrated time, positive and at least the step h = 0.01 (default: the
    /// topologies' own).
    #[arg(long)]
    t_end: Option<f64>,
    /// Directory of the chain topologies.
    #[arg(long, default_value = "topologies")]
    topologies: PathBuf,
    /// Only the coupled measurement (no processes).
    #[arg(long)]
    coupled_only: bool,
}

/// Check, run, print.
pub fn run(args: Args) -> Result<(), CommandError> {
    check_t_end(args.t_end)?;
    if let Some(g) = args.gains.iter().find(|g| !g.is_finite()) {
        return Err(bad(
            "--gains",
            format!("every factor must be a finite number, found {g}"),
        ));
    }
    let chains = bench::wave::bundled_chains(&args.topologies).map_err(config)?;
    bench::wave::check(&chains, &args.gains, args.t_end).map_err(|e| {
        config(e.context("bench wave: a --gains factor or --t-end gives an invalid topology"))
    })?;
    let exe = exe()?;
    let exe = (!args.coupled_only).then_some(exe.as_path());
    let r = bench::Points {
        bench: "wave",
        points: bench::wave::run(&chains, &args.gains, args.t_end, exe).map_err(failed)?,
    };
    print(args.json, &r, || bench::wave::table(&r.points));
    Ok(())
}
