//! `crawler bench solver|scaling|lockstep|wave|latency|schemes|soak|all [flags]`: benchmarks.
//!
//! One subcommand per benchmark, each with its own flags (a flag another benchmark has
//! is an unknown argument here: clap's usage error, exit code 2). Every value is checked
//! before anything runs (chain sizes, end time, gains, round trips, soak steps, the
//! output directory, the topologies of `wave`, `schemes` and `all`, the files `schemes`
//! writes): a bad one is a configuration
//! error (exit code 2) naming the flag.
//!
//! Each module here owns one subcommand's arguments, their checks, and what it prints;
//! the measurements, their JSON objects and their tables are in [`crate::bench`].

pub mod all;
#[cfg(feature = "hosts")]
pub mod hosts;
pub mod latency;
pub mod lockstep;
pub mod scaling;
pub mod schemes;
pub mod soak;
pub mod solver;
pub mod wave;

use std::path::PathBuf;

use serde::Serialize;

use super::{config, CommandError};
use crate::bench;
use crate::topology::MAX_SEGMENTS;

/// Arguments of `crawler bench`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Which benchmark.
    #[command(subcommand)]
    kind: Kind,
}

/// Which benchmark, with its own flags.
#[derive(Debug, clap::Subcommand)]
enum Kind {
    /// The coupled stiff solver on the paper's case over t in [0, 100].
    Solver(solver::Args),
    /// The coupled solver's cost per segment-period for N = 1, 4, 16, 64, 256.
    Scaling(scaling::Args),
    /// Lockstep steps per second: distributed, in-process, and the bare transport baseline.
    Lockstep(lockstep::Args),
    /// The gait of every bundled chain across coupling gains, coupled and distributed.
    Wave(wave::Args),
    /// Round-trip latency of a 64-byte message to a child process: shared memory busy-poll,
    /// shared memory blocking, Unix datagram, TCP loopback.
    Latency(latency::Args),
    /// The coupled solver and the co-simulation schemes (jacobi, overlap; in one process
    /// and one process per segment) side by side, and their work-precision.
    Schemes(schemes::Args),
    /// A long distributed chain of 8 (1e6 steps by default) with RSS, open files and
    /// shared memory of every process sampled from outside.
    Soak(soak::Args),
    /// Every benchmark but soak; writes BENCHMARKS.md-style tables and JSON into --out.
    All(all::Args),
    /// The same runs on one host and on two (a local `crawler host` agent): wall time,
    /// rounds per second, the extra cost per round across the link (feature `hosts`).
    #[cfg(feature = "hosts")]
    Hosts(hosts::Args),
}

/// Run the chosen benchmark and print its figures.
pub fn run(args: Args) -> Result<(), CommandError> {
    match args.kind {
        Kind::Solver(a) => solver::run(a),
        Kind::Scaling(a) => scaling::run(a),
        Kind::Lockstep(a) => lockstep::run(a),
        Kind::Wave(a) => wave::run(a),
        Kind::Latency(a) => latency::run(a),
        Kind::Schemes(a) => schemes::run(a),
        Kind::Soak(a) => soak::run(a),
        Kind::All(a) => all::run(a),
        #[cfg(feature = "hosts")]
        Kind::Hosts(a) => hosts::run(a),
    }
}

/// A configuration error naming the flag.
fn bad(flag: &str, message: String) -> CommandError {
    config(anyhow::anyhow!("{flag}: {message}"))
}

/// Every chain size of `flag` has 1 to [`MAX_SEGMENTS`] segments.
fn check_sizes(flag: &str, sizes: &[usize]) -> Result<(), CommandError> {
    match sizes.iter().find(|n| !(1..=MAX_SEGMENTS).contains(n)) {
        Some(n) => Err(bad(
            flag,
            format!("a chain has 1 to {MAX_SEGMENTS} segments, found {n}"),
        )),
        None => Ok(()),
    }
}

/// `--t-end`, when given, is a positive finite number.
fn check_t_end(t_end: Option<f64>) -> Result<(), CommandError> {
    match t_end {
        Some(t) if !(t.is_finite() && t > 0.0) => Err(bad(
            "--t-end",
            format!("must be a positive finite number, found {t}"),
        )),
        _ => Ok(()),
    }
}

/// Every chain `bench kind` would build (`gain`: its neighbour gain) must be a valid
/// topology: `--t-end` at least the step h, a gain that does not overflow.
fn check_chains(kind: &str, sizes: &[usize], gain: f64, t_end: f64) -> Result<(), CommandError> {
    for &n in sizes {
        let problems = bench::scaling::chain(n, Some(gain), t_end).problems();
        if !problems.is_empty() {
            return Err(config(anyhow::anyhow!(
                "bench {kind}: the {n}-segment chain over --t-end {t_end} is not a valid \
                 topology: {}",
                problems.join("; ")
            )));
        }
    }
    Ok(())
}

/// This executable (the benchmarks that start processes start it again).
fn exe() -> Result<PathBuf, CommandError> {
    std::env::current_exe().map_err(|e| super::failed(anyhow::Error::new(e)))
}

/// Print one JSON object (`json`) or the table.
fn print(json: bool, report: &impl Serialize, table: impl FnOnce() -> String) {
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(report).expect("plain data serialises")
        );
    } else {
        print!("{}", table());
    }
}
