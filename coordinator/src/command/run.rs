//! `crawler run TOPOLOGY [--out DIR]`: one OS process per segment over iceoryx2.

use std::path::PathBuf;

use anyhow::Context as _;

use super::{config, failed, simulate, CommandError};
use crate::output::{self, Summary};
use crate::run;
use crate::topology;

/// Arguments of `crawler run`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The topology file.
    topology: PathBuf,
    /// Output directory (default out/<topology name>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

/// Validate, spawn the segments, gather their telemetry, write, report.
pub fn run(args: Args) -> Result<(), CommandError> {
    let topo = topology::load(&args.topology).map_err(config)?;
    run::lockstep::check(&topo).map_err(|e| config(anyhow::anyhow!(e)))?;
    let exe = std::env::current_exe()
        .context("cannot find the crawler executable to spawn the segment processes")
        .map_err(failed)?;
    let progress = !args.quiet && std::io::IsTerminal::is_terminal(&std::io::stderr());
    let (result, info) = run::distributed::run(&topo, &exe, true, progress)
        .context("the distributed run could not be set up")
        .map_err(failed)?;
    let dir = args.out.unwrap_or_else(|| output::default_dir(&topo));
    let mut summary = Summary::new(&topo, &result);
    println!(
        "{} segment processes, {} waits, run id {}",
        topo.segments, info.wait_strategy, info.run_id
    );
    summary.distributed = Some(info);
    simulate::finish(&topo, &dir, &summary, &result)
}

/// Arguments of the hidden `crawler segment` (one segment process of a run).
#[derive(Debug, clap::Args)]
pub struct SegmentArgs {
    /// The segment's config file, written by `crawler run`.
    #[arg(long)]
    config: PathBuf,
}

/// Run one segment process.
pub fn segment(args: SegmentArgs) -> Result<(), CommandError> {
    let cfg = segment::ipc::process::read_config(&args.config).map_err(config)?;
    segment::ipc::process::run(&cfg).map_err(failed)
}

/// Arguments of the hidden `crawler baseline` (one participant of the bare transport
/// benchmark).
#[derive(Debug, clap::Args)]
pub struct BaselineArgs {
    /// Run id shared by the participants.
    #[arg(long)]
    run: String,
    /// This participant's id, `0..processes`.
    #[arg(long)]
    id: u32,
    /// Participants in the line.
    #[arg(long)]
    processes: u32,
    /// Steps to exchange.
    #[arg(long)]
    steps: u64,
    /// `busy-poll` or `blocking`.
    #[arg(long)]
    strategy: String,
}

/// Run one baseline participant; print its stepping time in seconds.
pub fn baseline(a: BaselineArgs) -> Result<(), CommandError> {
    use segment::ipc::link::WaitStrategy;
    segment::ipc::link::init_logging();
    let run = segment::ipc::RunId::new(&a.run).map_err(config)?;
    let strategy = match a.strategy.as_str() {
        "busy-poll" => WaitStrategy::BusyPoll,
        "blocking" => WaitStrategy::Blocking,
        other => return Err(config(anyhow::anyhow!("unknown strategy {other}"))),
    };
    let elapsed = segment::ipc::baseline::line_participant::<iceoryx2::prelude::ipc::Service>(
        &run,
        a.id,
        a.processes,
        a.steps,
        strategy,
    )
    .map_err(failed)?;
    println!("{}", elapsed.as_secs_f64());
    Ok(())
}
