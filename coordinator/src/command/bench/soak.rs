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
    /// Kill (SIGKILL) a segment process every SECONDS of the run; fail-over respawns it
    /// (the samples follow each segment to its new process).
    #[arg(long, value_name = "SECONDS")]
    kill_every: Option<f64>,
}

/// Check, run, print.
pub fn run(args: Args) -> Result<(), CommandError> {
    for (flag, n) in [("--steps", args.steps), ("--sample-ms", args.sample_ms)] {
        if n == 0 {
            return Err(bad(flag, "must be at least 1, found 0".into()));
        }
    }
    if let Some(k) = args.kill_every {
        if !(k.is_finite() && k > 0.0) {
            return Err(bad(
                "--kill-every",
                format!("must be a positive number of seconds, found {k}"),
            ));
        }
    }
    let exe = exe()?;
    let r = bench::soak::run(&exe, args.steps, args.sample_ms, args.kill_every).map_err(failed)?;
    print(args.json, &r, || bench::soak::table(&r));
    Ok(())
}
