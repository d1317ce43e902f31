//! `crawler host [--listen ENDPOINT] [--name NAME] [--zenoh-config FILE] [--cpu-latency US]`:
//! the agent of multi-host runs (cargo feature `hosts`; docs/hosts.md).

use std::path::PathBuf;

use super::{config, failed, CommandError};
use crate::remote::agent::{self, AgentError, DEFAULT_LISTEN};

/// Arguments of `crawler host`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The zenoh endpoint to listen on: loopback by default (only this machine can
    /// connect); e.g. tcp/0.0.0.0:7447 for every network, tls/HOST:PORT with a TLS
    /// config (docs/hosts.md says what an agent trusts).
    #[arg(long, value_name = "ENDPOINT", default_value = DEFAULT_LISTEN)]
    listen: String,
    /// The host's name in hosts files (default: this machine's hostname).
    #[arg(long)]
    name: Option<String>,
    /// A zenoh JSON5 config file (e.g. TLS or mutual TLS settings); the endpoint, mode and
    /// scouting are set on top of it.
    #[arg(long, value_name = "FILE")]
    zenoh_config: Option<PathBuf>,
    // Requested only while a run's segments run here.
    #[command(flatten)]
    cpu: crate::cpu_latency::Args,
}

/// Serve until SIGINT or SIGTERM.
pub fn run(args: Args) -> Result<(), CommandError> {
    agent::serve(
        &args.listen,
        args.name,
        args.zenoh_config.as_deref(),
        args.cpu,
    )
    .map_err(|e| match e {
        AgentError::Config(m) => config(anyhow::anyhow!(m)),
        AgentError::Failed(m) => failed(anyhow::anyhow!(m)),
    })
}
