//! `crawler bench lockstep`: lockstep steps per second, distributed, in-process and of the
//! bare transport.

use super::{check_chains, check_sizes, check_t_end, exe, print};
use crate::bench;
use crate::command::{config, failed, CommandError};

/// Arguments of `crawler bench lockstep`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
    /// Chain sizes, each 1 to 1024 (the most segment processes of a run).
    #[arg(long, value_delimiter = ',', default_values_t = [1, 2, 4, 8, 16])]
    sizes: Vec<usize>,
    /// Integrated time, positive and at least the step h = 0.01 (steps = t_end / h).
    #[arg(long, default_value_t = 20.0)]
    t_end: f64,
}

/// Check, run, print.
pub fn run(args: Args) -> Result<(), CommandError> {
    check_sizes("--sizes", &args.sizes)?;
    for &n in &args.sizes {
        crate::run::distributed::check_size("--sizes", n).map_err(config)?;
    }
    check_t_end(Some(args.t_end))?;
    check_chains("lockstep", &args.sizes, 20000.0, args.t_end)?;
    let exe = exe()?;
    let r = bench::Points {
        bench: "lockstep",
        points: bench::lockstep::run(&exe, &args.sizes, args.t_end).map_err(failed)?,
    };
    print(args.json, &r, || bench::lockstep::table(&r.points));
    Ok(())
}
