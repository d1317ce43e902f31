//! `crawler bench latency`: round trips of the 64-byte segment message to a child
//! process over four transports, then of messages of 64 B to 64 KiB over three.

use super::{bad, exe, print};
use crate::bench;
use crate::command::{failed, CommandError};

/// Arguments of `crawler bench latency`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
    /// Measured round trips per transport, 1 to 10000000 (a tenth as many warm-up round
    /// trips come first).
    #[arg(long, default_value_t = 20_000)]
    round_trips: usize,
    /// Message sizes in bytes of the payload sweep (shared-memory loans against Unix
    /// datagrams and TCP), each 1 to 65536; `--payloads ''` skips it.
    #[arg(long, value_delimiter = ',', default_values_t = bench::latency::PAYLOADS)]
    payloads: Vec<usize>,
}

/// Check, run, print.
pub fn run(args: Args) -> Result<(), CommandError> {
    let most = bench::latency::MAX_ROUND_TRIPS;
    if !(1..=most).contains(&args.round_trips) {
        return Err(bad(
            "--round-trips",
            format!("must be in 1..={most}, found {}", args.round_trips),
        ));
    }
    let limit = segment::ipc::latency::MAX_PAYLOAD;
    if let Some(n) = args.payloads.iter().find(|&&n| !(1..=limit).contains(&n)) {
        return Err(bad(
            "--payloads",
            format!("a message has 1 to {limit} bytes, found {n}"),
        ));
    }
    let exe = exe()?;
    let r = bench::latency::run(
        &exe,
        args.round_trips,
        args.round_trips / 10,
        &args.payloads,
    )
    .map_err(failed)?;
    print(args.json, &r, || bench::latency::table(&r));
    Ok(())
}
