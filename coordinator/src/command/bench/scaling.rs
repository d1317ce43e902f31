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
    /// Thread counts to run every point with (rayon pools of that size; the overlap scheme
    /// integrates its segments on them), each 1 to 1024; a speed-up table follows.
    /// Default: the machine's cores, as one pool.
    #[arg(long, value_delimiter = ',')]
    threads: Vec<usize>,
    /// Runs of every point (and thread count), alternating; the wall seconds are their
    /// median. 1 to 100.
    #[arg(long, default_value_t = 1)]
    repeats: usize,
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
    if let Some(t) = args.threads.iter().find(|t| !(1..=1024).contains(*t)) {
        return Err(bad(
            "--threads",
            format!("each thread count must be 1 to 1024, found {t}"),
        ));
    }
    if !(1..=100).contains(&args.repeats) {
        return Err(bad(
            "--repeats",
            format!("must be 1 to 100, found {}", args.repeats),
        ));
    }
    check_chains("scaling", &args.sizes, args.gain, args.t_end)?;
    let threads = if args.threads.is_empty() {
        vec![rayon::current_num_threads()]
    } else {
        args.threads.clone()
    };
    let points = bench::scaling::run_on_threads(
        &args.schemes,
        &args.sizes,
        args.gain,
        args.t_end,
        &threads,
        args.repeats,
    )
    .map_err(|e| crate::command::failed(anyhow::anyhow!("cannot start the worker threads: {e}")))?;
    let r = bench::Points {
        bench: "scaling",
        points,
    };
    print(args.json, &r, || {
        let mut text = bench::scaling::table(&r.points);
        if threads.len() > 1 {
            text.push('\n');
            text.push_str(&bench::scaling::speedups(&r.points).text());
        }
        text
    });
    Ok(())
}
