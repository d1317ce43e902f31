//! `crawler bench scaling`: the cost per segment-period as chains grow, of the coupled
//! solver and (`--schemes`) of the co-simulation schemes in one process.

use super::{bad, check_chains, check_sizes, check_t_end, print};
use crate::bench;
use crate::command::CommandError;

/// Arguments of `crawler bench scaling`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
    /// Chain sizes, each 1 to 4096.
    #[arg(long, value_delimiter = ',', default_values_t = [1, 4, 16, 64, 256])]
    sizes: Vec<usize>,
    /// Neighbour strain gain of the `wave` family.
    #[arg(long, default_value_t = 20000.0, allow_negative_numbers = true)]
    gain: f64,
    /// Integrated time, positive and at least the step h = 0.01.
    #[arg(long, default_value_t = 100.0)]
    t_end: f64,
    /// How the chains are integrated: the coupled solver, and the co-simulation schemes
    /// in one process (jacobi, overlap).
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = [bench::scaling::Scheme::Coupled])]
    schemes: Vec<bench::scaling::Scheme>,
}

/// Check, run, print.
pub fn run(args: Args) -> Result<(), CommandError> {
    check_sizes("--sizes", &args.sizes)?;
    check_t_end(Some(args.t_end))?;
    if !args.gain.is_finite() {
        return Err(bad(
            "--gain",
            format!("must be a finite number, found {}", args.gain),
        ));
    }
    check_chains("scaling", &args.sizes, args.gain, args.t_end)?;
    let r = bench::Points {
        bench: "scaling",
        points: bench::scaling::run_schemes(&args.schemes, &args.sizes, args.gain, args.t_end),
    };
    print(args.json, &r, || bench::scaling::table(&r.points));
    Ok(())
}
