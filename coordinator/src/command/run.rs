//! `crawler run TOPOLOGY [--out DIR]`: one OS process per segment over shared memory.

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
    /// Seconds without progress from any segment after which the run is declared stalled
    /// (the stopped or slowest segments are named and the run stops).
    #[arg(long, value_name = "SECONDS", default_value_t = run::distributed::STALL_TIMEOUT.as_secs_f64(), value_parser = positive_seconds)]
    stall_timeout: f64,
    /// Run id (ASCII letters, digits, '-', '_'; at most 32 bytes) instead of a fresh one:
    /// it names the run's services and shared-memory files. Refused while a live run uses
    /// it; files a dead run left under it are removed first.
    #[arg(long, value_name = "ID", value_parser = run_id)]
    run_id: Option<segment::exchange::RunId>,
    /// A hosts file placing segments on other machines, each running `crawler host`
    /// (cargo feature `hosts`); unplaced segments run on this machine.
    #[arg(long, value_name = "HOSTS.toml")]
    hosts: Option<PathBuf>,
    /// Serve a live view of the run at ADDR (PORT, HOST:PORT or [IPV6]:PORT; without a
    /// value 127.0.0.1 on a free port): the page of `crawler view`, fed while the run
    /// goes. The address is printed on stderr; loopback unless another is given.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "")]
    live: Option<String>,
    /// Open the run to other programs on this machine (docs/interface.md, "The open
    /// interface"): the state stream, and the input service through which they inject
    /// current pulses stamped with a step. Accepted inputs go to DIR/inputs.csv, which
    /// `--inputs` replays byte for byte; malformed or late ones are refused and logged.
    #[arg(long)]
    open: bool,
    /// External inputs to apply from the start (an `inputs.csv`).
    #[arg(long, value_name = "inputs.csv")]
    inputs: Option<PathBuf>,
    /// Fail-over: a segment process that dies is respawned from its last checkpoint and the
    /// run goes on with the same results, unless it dies more than N times at the same
    /// checkpoint (0: a dead segment ends the run). The overlap scheme on one host, not
    /// with --open.
    #[arg(long, value_name = "N", default_value_t = run::distributed::DEFAULT_MAX_RESTARTS, value_parser = clap::value_parser!(u32).range(0..=1000))]
    max_restarts: u32,
    /// `step` (default): every segment waits for its neighbours' boundaries of each step,
    /// deterministic. `wall`: the Jacobi scheme run free, paced to the wall clock at --rate
    /// time units per second, each segment using the newest neighbour data that has
    /// arrived (held constant) instead of waiting: NOT deterministic; summary.json
    /// distributed.clock reports the delays seen and the drift from the lockstep run.
    #[arg(long, value_enum, default_value = "step")]
    clock: Clock,
    /// With --clock wall: simulated time units per wall-clock second.
    #[arg(long, value_name = "R", value_parser = positive_rate)]
    rate: Option<f64>,
    #[command(flatten)]
    cpu: crate::cpu_latency::Args,
}

/// `crawler run --clock`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum Clock {
    /// Lockstep: each step waits for its inputs.
    Step,
    /// Free running, paced by the wall clock.
    Wall,
}

fn positive_rate(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 && v <= 1e9 => Ok(v),
        Ok(v) => Err(format!(
            "{v} is not a rate in (0, 1e9] time units per second"
        )),
        Err(e) => Err(format!("{s:?} is not a number: {e}")),
    }
}

fn positive_seconds(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 && v <= 86_400.0 => Ok(v),
        Ok(v) => Err(format!("{v} is not a duration in (0, 86400] seconds")),
        Err(e) => Err(format!("{s:?} is not a number of seconds: {e}")),
    }
}

fn run_id(s: &str) -> Result<segment::exchange::RunId, String> {
    segment::exchange::RunId::new(s).map_err(|e| e.to_string())
}

/// Validate, spawn the segments, gather their telemetry, write, report.
pub fn run(args: Args) -> Result<(), CommandError> {
    let topo = topology::load(&args.topology).map_err(config)?;
    let (topo, replay) = super::replay(topo, args.inputs.as_deref())?;
    run::distributed::check(&topo).map_err(config)?;
    let wall_rate = match (args.clock, args.rate) {
        (Clock::Step, None) => None,
        (Clock::Step, Some(_)) => {
            return Err(config(anyhow::anyhow!(
                "--rate paces a free run: it needs --clock wall"
            )))
        }
        (Clock::Wall, None) => {
            return Err(config(anyhow::anyhow!(
                "--clock wall needs --rate R (time units per wall-clock second)"
            )))
        }
        (Clock::Wall, Some(r)) => Some(r),
    };
    let topo = match wall_rate {
        None => topo,
        Some(_) if args.open || args.hosts.is_some() => {
            return Err(config(anyhow::anyhow!(
                "--clock wall runs on one host and is not open to other programs (no --open, \
                 no --hosts)"
            )))
        }
        Some(_) => run::clock::free_topology(&topo).map_err(config)?,
    };
    if args.open && args.hosts.is_some() {
        return Err(config(anyhow::anyhow!(
            "--open with --hosts: a run open to other programs runs on one host (its input \
             service and state stream live on the coordinator's host)"
        )));
    }
    if let Some(id) = &args.run_id {
        run::distributed::check_run_id(id).map_err(config)?;
    }
    let dir = args.out.unwrap_or_else(|| output::default_dir(&topo));
    super::check_out_dir("--out", &dir)?;
    let placement = match &args.hosts {
        Some(path) => Some(placement(path, topo.segments())?),
        None => None,
    };
    // The live server listens before anything starts: an address in use is a
    // configuration error.
    let live = match &args.live {
        Some(addr) => Some(start_live(&topo, addr)?),
        None => None,
    };
    // Held until the run's outputs are written.
    let _cpu_latency = args.cpu.request().map_err(|e| config(anyhow::anyhow!(e)))?;
    let exe = std::env::current_exe()
        .context("cannot find the crawler executable to spawn the segment processes")
        .map_err(failed)?;
    crate::interrupt::install()
        .context("cannot install the Ctrl-C handler")
        .map_err(failed)?;
    let opts = run::distributed::Options {
        keep_trajectory: true,
        progress: !args.quiet && std::io::IsTerminal::is_terminal(&std::io::stderr()),
        stall_timeout: std::time::Duration::from_secs_f64(args.stall_timeout),
        run_id: args.run_id,
        live: live.as_ref().map(crate::live::Live::feed),
        open: args.open,
        max_restarts: args.max_restarts,
        wall_rate,
    };
    let launched = match placement {
        None => run::distributed::run(&topo, &exe, &opts),
        Some(p) => {
            let placed = run::distributed::run_placed(&topo, &exe, &opts, p);
            #[cfg(feature = "hosts")]
            crate::remote::sessions_closed();
            placed
        }
    };
    let (result, mut info) = match launched {
        Ok(run) => run,
        // An agent that refuses the run refuses before anything was computed.
        Err(e) if refused(&e) => return Err(config(e)),
        // A segment process or a host that failed while the run was launched: the
        // outputs say so (nothing computed, complete: false), as for a stop later.
        Err(e) => {
            let result = run::distributed::not_set_up(&topo, &e);
            let mut summary = Summary::new(&topo, &result);
            summary.inputs = replay.write(&dir, None)?;
            end_live(live, &topo, &result);
            return simulate::finish(&topo, &dir, &summary, &result);
        }
    };
    end_live(live, &topo, &result);
    let mut summary = Summary::new(&topo, &result);
    println!(
        "{} segment processes, {} waits, run id {}",
        topo.segments(),
        info.wait_strategy,
        info.run_id
    );
    if let Some(l) = &info.neighbour_latency {
        println!(
            "neighbour updates inside the chain: p50 {:.1} us, p99 {:.1} us, max {:.0} us ({} measured)",
            l.p50_us, l.p99_us, l.max_us, l.samples
        );
    }
    if !info.stale_runs_removed.is_empty() {
        println!(
            "removed the shared-memory files of {} dead earlier run(s): {}",
            info.stale_runs_removed.len(),
            info.stale_runs_removed.join(", ")
        );
    }
    if let Some(clock) = &mut info.clock {
        if result.stop.is_none() {
            clock.drift = run::clock::drift(&topo, &result.metrics(&topo));
        }
        let d = &clock.delay;
        println!(
            "free run at {} time units/s (achieved {:.1}), NOT deterministic: inputs of their own step in {:.1} % of intervals; delay seen mean {:.4}, p99 {:.4}, max {:.4} time units",
            clock.rate,
            clock.achieved_rate,
            100.0 * d.fresh_fraction,
            d.mean,
            d.p99,
            d.max
        );
        if clock.achieved_rate < 0.95 * clock.rate {
            println!(
                "the segments could not keep this pace (achieved {:.1} of {} time units/s): each ran as fast as it could, and their delays grew",
                clock.achieved_rate, clock.rate
            );
        }
        if let Some(dr) = &clock.drift {
            println!(
                "drift from the lockstep run (zero-order hold): period {:+.2e}, crawl speed {}, phase lags up to {}",
                dr.period,
                dr.crawl_speed.map_or("-".into(), |c| format!("{c:+.2e}")),
                dr.phase_lag.map_or("-".into(), |l| format!("{l:.2e} periods"))
            );
        }
    }
    summary.inputs = replay.write(&dir, info.open.take())?;
    info.cpu_latency_us = args.cpu.cpu_latency;
    summary.distributed = Some(info);
    simulate::finish(&topo, &dir, &summary, &result)
}

/// Listen for live pages (`--live`) and say where.
fn start_live(topo: &topology::Topology, addr: &str) -> Result<crate::live::Live, CommandError> {
    let addr = crate::live::parse_addr(addr).map_err(config)?;
    let page = crate::plot::live_page(
        topo.name(),
        topo.segments(),
        topo.time().t_end,
        topo.params()[0].s_switch(),
    );
    let live = crate::live::Live::start(addr, page).map_err(config)?;
    let reach = if live.loopback() {
        "this machine only"
    } else {
        "reachable from the network: anyone who can connect sees the run"
    };
    eprintln!("live view: {} ({reach})", live.url());
    Ok(live)
}

/// The run's last state and how it ended, to the live pages; then stop serving.
fn end_live(live: Option<crate::live::Live>, topo: &topology::Topology, result: &run::RunResult) {
    let Some(live) = live else {
        return;
    };
    let n = topo.segments();
    let layout = segment::model::Layout { segments: n };
    let x: Vec<f64> = (0..=n).map(|j| result.state[layout.x(j)]).collect();
    let voltages: Vec<f64> = (1..=n).map(|i| result.state[layout.voltage(i)]).collect();
    // Progress in steps of h, as the run's reports come.
    let h = topo.time().h;
    let (done, steps) = (
        (result.t / h).round() as u64,
        (topo.time().t_end / h).round() as u64,
    );
    let mut end = crate::live::frame(result.t, &x, &voltages, (done, steps), None, &vec![0; n]);
    end["end"] = true.into();
    end["complete"] = result.stop.is_none().into();
    end["reason"] = result.stop.as_ref().map(ToString::to_string).into();
    live.finish(&end);
}

/// Load and check `--hosts`, and reach every agent it names: any failure is a
/// configuration error, before anything starts.
#[cfg(feature = "hosts")]
fn placement(
    path: &std::path::Path,
    segments: usize,
) -> Result<Box<dyn run::distributed::Placement>, CommandError> {
    let hosts = crate::hosts::load(path, segments).map_err(config)?;
    let remote = crate::remote::Remote::connect(&hosts).map_err(config)?;
    Ok(Box::new(crate::remote::Hosted::new(hosts, remote)))
}

/// Whether a host refused the run (a configuration error, like a busy agent at `hello`).
#[cfg(feature = "hosts")]
fn refused(e: &anyhow::Error) -> bool {
    e.downcast_ref::<crate::remote::RemoteError>().is_some()
}

#[cfg(not(feature = "hosts"))]
fn refused(_: &anyhow::Error) -> bool {
    false
}

/// Without the `hosts` feature, `--hosts` is checked and then refused.
#[cfg(not(feature = "hosts"))]
fn placement(
    path: &std::path::Path,
    segments: usize,
) -> Result<Box<dyn run::distributed::Placement>, CommandError> {
    crate::hosts::load(path, segments).map_err(config)?;
    Err(config(anyhow::anyhow!(
        "--hosts {}: this crawler was built without multi-host runs; build it with `--features hosts`",
        path.display()
    )))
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
    let run = segment::exchange::RunId::new(&a.run).map_err(config)?;
    let strategy = a
        .strategy
        .parse()
        .map_err(|e: String| config(anyhow::anyhow!(e)))?;
    let elapsed = segment::ipc::baseline::line_process(&run, a.id, a.processes, a.steps, strategy)
        .map_err(failed)?;
    println!("{}", elapsed.as_secs_f64());
    Ok(())
}
