//! `crawler bench soak`: a long distributed chain of 8 sampled from outside.

use super::{bad, exe, print};
use crate::bench;
use crate::command::{failed, CommandError};

/// Arguments of `crawler bench soak`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
    /// Communication steps, at least 1.
    #[arg(long, default_value_t = bench::soak::DEFAULT_STEPS)]
    steps: u64,
    /// Milliseconds between the samples, at least 1.
    #[arg(long, default_value_t = 1000)]
    sample_ms: u64,
}

/// Check, run, print.
pub fn run(args: Args) -> Result<(), CommandError> {
    for (flag, n) in [("--steps", args.steps), ("--sample-ms", args.sample_ms)] {
        if n == 0 {
            return Err(bad(flag, "must be at least 1, found 0".into()));
        }
    }
    let exe = exe()?;
    let r = bench::soak::run(&exe, args.steps, args.sample_ms).map_err(failed)?;
    print(args.json, &r, || bench::soak::table(&r));
    Ok(())
}
