//! `crawler bench hosts`: the same runs on one host and on two (cargo feature `hosts`).

use std::path::PathBuf;

use super::{check_t_end, exe, print};
use crate::bench;
use crate::command::{config, failed, CommandError};

/// Arguments of `crawler bench hosts`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
    /// Integrated time of every run, positive and at least the step h = 0.01.
    #[arg(long, default_value_t = 100.0)]
    t_end: f64,
    /// Whole runs timed per placement, 1 to 20.
    #[arg(long, default_value_t = 3)]
    repeats: usize,
    /// Directory of the topologies (chain4_direct and chain8_direct are run).
    #[arg(long, default_value = "topologies")]
    topologies: PathBuf,
    /// Each host on a core of its own, as separate machines would be: the agent and its
    /// segments on the second core this process may use, this process and its segments
    /// (and the whole one-host run) on the first. Linux; needs two cores.
    #[arg(long)]
    pin: bool,
    /// A zenoh JSON5 config for both hosts' sessions (the agent's `--zenoh-config` and the
    /// hosts file's `zenoh_config`), e.g. examples/zenoh/lowlatency.json5.
    #[arg(long, value_name = "FILE")]
    zenoh_config: Option<PathBuf>,
    // Both hosts, for every run (the one-host runs too).
    #[command(flatten)]
    cpu: crate::cpu_latency::Args,
}

/// Check, run, print.
pub fn run(args: Args) -> Result<(), CommandError> {
    check_t_end(Some(args.t_end))?;
    if !(1..=20).contains(&args.repeats) {
        return Err(config(anyhow::anyhow!(
            "--repeats {}: must be 1 to 20",
            args.repeats
        )));
    }
    let topologies = ["chain4_direct", "chain8_direct"]
        .iter()
        .map(|n| crate::topology::load(&args.topologies.join(format!("{n}.toml"))))
        .collect::<Result<Vec<_>, _>>()
        .map_err(config)?;
    let cores = if args.pin {
        let allowed = bench::hosts::allowed_cores().map_err(failed)?;
        match allowed[..] {
            [a, b, ..] => Some((a, b)),
            _ => {
                return Err(config(anyhow::anyhow!(
                    "--pin: needs two cores, this process may use {}",
                    allowed.len()
                )))
            }
        }
    } else {
        None
    };
    if let Some(file) = &args.zenoh_config {
        zenoh::Config::from_file(file).map_err(|e| {
            config(anyhow::anyhow!(
                "--zenoh-config {}: not a zenoh config: {e}",
                file.display()
            ))
        })?;
    }
    args.cpu.check().map_err(|e| config(anyhow::anyhow!(e)))?;
    let exe = exe()?;
    let r = bench::Points {
        bench: "hosts",
        points: bench::hosts::run(
            &exe,
            &topologies,
            args.t_end,
            args.repeats,
            cores,
            args.zenoh_config.as_deref(),
            args.cpu,
        )
        .map_err(failed)?,
    };
    print(args.json, &r, || bench::hosts::table(&r.points));
    Ok(())
}
