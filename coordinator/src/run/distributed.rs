//! `crawler run`: the lockstep scheme with one OS process per segment.
//!
//! The coordinator writes each segment's config, opens its end of the run's transport (a
//! [`Transport`] of `segment::exchange`; the shared-memory one by default), spawns the
//! segment processes (the `crawler` binary's hidden `segment` subcommand), and assembles
//! their interval reports with the same [`Assembler`] as the in-process lockstep — which is
//! why both give byte-identical outputs. A run is a [`Session`]: its fields are dropped in
//! clean-up order (segment processes killed, transport closed and its files removed, the
//! run's directory removed), whichever way the run ends.
//!
//! How a run ends early, and what it reports (the outputs hold every step that every
//! segment completed, marked `complete: false`), as a [`Stop`]:
//! - a segment process dies: named with its pid, exit status and the step it reached;
//! - no segment reports progress for [`Options::stall_timeout`]: the stopped (`SIGSTOP`)
//!   segments, or else the ones furthest behind, are named; the segments' own input
//!   deadline is longer ([`segment_step_timeout`]), so the coordinator speaks first;
//! - SIGINT / SIGTERM ([`crate::interrupt`]): stopped where it is.
//!
//! Before it starts, a run removes the files of dead earlier runs; a given run id that a
//! live run is using is refused.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use serde::Serialize;

use segment::exchange::{Hub, OverlapJob, RunId, RunIdInUse, Setup, Transport, WaitClock};
use segment::ipc::Shm;
use segment::local::SegmentSpec;

use super::failover::{Failover, Restart};
use super::lockstep::{self, LockstepCheckError};
use super::neighbour_latency::{LatencySummary, NeighbourLatency};
use super::open::{OpenRecord, Opening};
use super::{Laggard, Reached, RunResult, Runner, Stop};
use crate::assemble::Assembler;
use crate::interrupt;
use crate::launch::Children;
use crate::topology::{CosimScheme, Topology};

/// How long the segments may take to connect.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(30);
/// How often the start signal is repeated while some segment has reported nothing.
const START_REPEAT: Duration = Duration::from_millis(50);

/// How often the coordinator asks whether a lost host's agent is back (fail-over).
const REJOIN_EVERY: Duration = Duration::from_millis(250);

/// A multi-host run: the coordinator acknowledges the telemetry it took in whenever every
/// segment's advanced this many steps (a fraction of the segments' lead,
/// `segment::ipc::process::TELEMETRY_LEAD` batches), and at least this often.
const ACK_EVERY: u64 = 160;
const ACK_REPEAT: Duration = Duration::from_millis(100);

/// How long the segment processes have to exit after the last report.
const EXIT_WAIT: Duration = Duration::from_secs(10);

/// How often the finish signal is repeated while the segments exit (a run with
/// fail-over: they wait for it after their last step).
const FINISH_REPEAT: Duration = Duration::from_millis(50);

/// What [`Session::rejoin`] did.
enum Rejoin {
    /// The host's agent does not answer (yet).
    Waiting,
    /// Its segments run again there, from their checkpoints.
    Done,
    /// Fail-over cannot bring them back (it is off, or they died too often there).
    GaveUp,
}

/// The default of [`Options::stall_timeout`]: generous, since a shared machine stalls a
/// process for 100 ms now and then, and a run on a loaded laptop for seconds.
pub const STALL_TIMEOUT: Duration = Duration::from_secs(10);

/// How long a segment waits for its inputs before it gives up by itself: twice the
/// coordinator's stall deadline plus 5 s, so that the coordinator, which can name the
/// stalled segment, always notices first.
pub fn segment_step_timeout(stall: Duration) -> Duration {
    2 * stall + Duration::from_secs(5)
}

/// The transport `crawler run` uses: one process per segment on this machine, over shared
/// memory.
pub fn default_transport() -> Shm {
    Shm
}

/// `--max-restarts` by default.
pub const DEFAULT_MAX_RESTARTS: u32 = 3;

/// How a distributed run is carried out.
#[derive(Clone, Debug)]
pub struct Options {
    /// Record the trajectory (false: events and metrics only).
    pub keep_trajectory: bool,
    /// Draw a progress bar on stderr.
    pub progress: bool,
    /// How long no segment may report progress before the run is declared stalled.
    pub stall_timeout: Duration,
    /// The run id (default: a fresh [`RunId::unique`]). A given id that a live run uses is
    /// refused; a dead run's files under it are removed first.
    pub run_id: Option<RunId>,
    /// `crawler run --live`: where the collect loop publishes the run's newest state.
    pub live: Option<std::sync::Arc<crate::live::Feed>>,
    /// `crawler run --open`: open the run to other programs (the state stream and the
    /// input service, [`super::open`]).
    pub open: bool,
    /// `crawler run --max-restarts N`: fail-over ([`super::failover`]): a dead segment
    /// process is respawned from its checkpoint, at most this many times at one
    /// checkpoint (0: a dead segment ends the run). One host only, not with `open` or
    /// `wall_rate`.
    pub max_restarts: u32,
    /// `crawler run --clock wall --rate R`: the segments run free at `R` time units per
    /// wall second ([`super::clock`]; the Jacobi scheme on one host).
    pub wall_rate: Option<f64>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            keep_trajectory: true,
            progress: false,
            stall_timeout: STALL_TIMEOUT,
            run_id: None,
            live: None,
            open: false,
            max_restarts: DEFAULT_MAX_RESTARTS,
            wall_rate: None,
        }
    }
}

impl Options {
    /// Events and metrics only, no trajectory (benchmarks).
    pub fn metrics_only() -> Self {
        Options {
            keep_trajectory: false,
            ..Default::default()
        }
    }
}

/// A topology `crawler run` cannot run (a configuration error).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DistributedCheckError {
    /// The lockstep scheme cannot run it.
    #[error(transparent)]
    Lockstep(#[from] LockstepCheckError),
    /// More segments than the transport supports.
    #[error("{file}: segments = {segments}: `crawler run` starts at most {most} segment processes (use `crawler simulate` for larger chains)")]
    TooManySegments {
        /// The topology's file.
        file: String,
        /// Its segments.
        segments: usize,
        /// The transport's limit.
        most: usize,
    },
}

/// The most segment processes one `crawler run` starts (the default transport's limit).
pub fn max_segments() -> usize {
    default_transport().max_segments()
}

/// Whether `crawler run` can run `topo` (the one place that checks the segment limit).
pub fn check(topo: &Topology) -> Result<(), DistributedCheckError> {
    lockstep::check(topo)?;
    check_size(topo.source(), topo.segments())
}

/// Whether a chain of `segments` fits one distributed run.
pub fn check_size(source: &str, segments: usize) -> Result<(), DistributedCheckError> {
    let most = max_segments();
    if segments > most {
        return Err(DistributedCheckError::TooManySegments {
            file: source.to_string(),
            segments,
            most,
        });
    }
    Ok(())
}

/// Refuse `run` if a live run uses it.
pub fn check_run_id(run: &RunId) -> Result<(), RunIdInUse> {
    default_transport().check_run_id(run)
}

/// What a distributed run reports beyond the common summary.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DistributedInfo {
    /// The run id (service names and shared-memory file prefix).
    pub run_id: String,
    /// `busy-poll` or `blocking`.
    pub wait_strategy: String,
    /// Process ids of the segment processes.
    pub pids: Vec<u32>,
    /// Files of the run still in shared memory after clean-up (should be empty).
    pub leftovers: Vec<String>,
    /// Seconds from the start signal to the last telemetry report.
    pub stepping_seconds: f64,
    /// Seconds before the start signal: configs written, ports created, the segments (and
    /// the other hosts' parts) launched and connected.
    pub setup_seconds: f64,
    /// Seconds after the last telemetry report: the segments' exit, the other hosts'
    /// parts stopped, the run's files removed.
    pub teardown_seconds: f64,
    /// The stall deadline in seconds.
    pub stall_timeout_seconds: f64,
    /// Dead earlier runs whose files this run removed before it started (with the files
    /// of a dead run under its own, given, id, if any).
    pub stale_runs_removed: Vec<String>,
    /// Latency of the neighbour updates inside the running chain (`None` for one
    /// segment): from a source's publish of its step-k boundary to the receiver having
    /// all its step-k inputs.
    pub neighbour_latency: Option<LatencySummary>,
    /// The other hosts of a multi-host run (`crawler run --hosts`).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub hosts: Vec<HostInfo>,
    /// A run open to other programs (`crawler run --open`): what it did with their inputs.
    #[serde(skip)]
    pub open: Option<OpenRecord>,
    /// Whether fail-over was on (`--max-restarts` > 0, one host), and every restart
    /// ([`super::failover`]).
    pub failover: bool,
    /// See `failover`.
    pub restarts: Vec<Restart>,
    /// A free run (`--clock wall`): its rate, the delays the segments saw, the drift from
    /// the lockstep run ([`super::clock`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub clock: Option<super::clock::ClockInfo>,
    /// The CPU latency this host asked the kernel for during the run (`--cpu-latency`,
    /// microseconds), if any.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cpu_latency_us: Option<u32>,
}

/// Where the segments of a run go when some run on other hosts (`crawler run --hosts`;
/// implemented over zenoh by `crate::remote`, cargo feature `hosts`).
pub trait Placement {
    /// Take over the segments placed on other hosts: start the coordinator's side of the
    /// crossing (its relay) and every other host's part. `configs` are every segment's
    /// process config (JSON, as [`Transport::segment_config`] wrote it), `chain` the
    /// overlap scheme's chain file text. Returns the other hosts, and the configs of the
    /// segments this host runs (adjusted for the crossing), by segment id.
    fn launch(
        self: Box<Self>,
        run: &RunId,
        configs: Vec<String>,
        chain: Option<String>,
        receivers: &[Vec<u32>],
        overlap: bool,
        failover: bool,
    ) -> anyhow::Result<Launched>;
}

/// What [`Placement::launch`] gives back: the other hosts, and the configs of the segments
/// this host runs, by segment id.
pub type Launched = (Box<dyn Elsewhere>, Vec<(usize, String)>);

/// The other hosts of a running multi-host run, as the coordinator's session sees them.
pub trait Elsewhere {
    /// Whether every host is ready for the start signal (the start barrier).
    fn ready(&mut self) -> anyhow::Result<bool>;
    /// A remote segment that exited with a failure, or a host that gave up (the host
    /// named in the status).
    fn failed(&self) -> Option<Death>;
    /// Fail-over: start remote segment `id` again from `checkpoint` (its bytes; `None`:
    /// from the start) on its host, killing its process first if it still runs. Returns
    /// the new pid. (Open runs, whose segments would need their steering, run on one
    /// host.)
    fn respawn(&mut self, id: usize, checkpoint: Option<Vec<u8>>) -> anyhow::Result<u32>;
    /// A host not heard of within its lease: (host, its segments, seconds since).
    fn lost(&self) -> Option<(String, Vec<usize>, f64)>;
    /// Whether lost `host`'s agent answers again (restarted), idle.
    fn returned(&self, host: &str) -> bool;
    /// Whether `host` passed the start barrier (its relay bridged everything, and it sees
    /// every other participant).
    fn synced(&self, host: &str) -> bool;
    /// Fail-over of lost `host` whose agent answers again: start its segments there anew,
    /// from `resume` (segment, checkpoint bytes; the others from the start). Returns
    /// (segment, pid) of the new processes.
    fn rejoin(
        &mut self,
        host: &str,
        resume: Vec<(usize, Vec<u8>)>,
    ) -> anyhow::Result<Vec<(usize, u32)>>;
    /// Remote segments that are stopped (SIGSTOP).
    fn stopped(&self) -> Vec<usize>;
    /// Whether every remote segment exited successfully.
    fn all_succeeded(&self) -> bool;
    /// (segment, pid) of the remote segment processes.
    fn pids(&self) -> Vec<(usize, u32)>;
    /// What the summary says of the hosts.
    fn info(&self) -> Vec<HostInfo>;
    /// End every host's part (kill, remove files); the files the hosts still report.
    /// `pump` reads this host's hub meanwhile: what the relay still delivers to it must
    /// not block the relay's end ([`segment::ipc::relay::Relay::stop_pumping`]).
    fn stop(&mut self, pump: &mut dyn FnMut()) -> Vec<String>;
}

/// A segment process that ended with a failure (on this host or another), or a host that
/// gave up the run.
#[derive(Clone, Debug, PartialEq)]
pub struct Death {
    /// The segment (a host that gave up: its first).
    pub segment: usize,
    /// How it ended (`signal: 9 (SIGKILL)`, `exit status: 1`; on another host with `on
    /// host "b"`).
    pub status: String,
    /// The signal that ended it, if one did.
    pub signal: Option<i32>,
    /// The end of its stderr (or why the host gave up).
    pub stderr: String,
    /// A segment process died (fail-over may respawn it), not a host.
    pub process: bool,
}

impl Death {
    fn local((segment, status, stderr): (usize, std::process::ExitStatus, String)) -> Death {
        Death {
            segment,
            status: status.to_string(),
            signal: std::os::unix::process::ExitStatusExt::signal(&status),
            stderr,
            process: true,
        }
    }
}

/// One host of a multi-host run, in `summary.json` `distributed.hosts`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct HostInfo {
    /// Its name.
    pub name: String,
    /// Its endpoint.
    pub endpoint: String,
    /// Its segments.
    pub segments: Vec<usize>,
    /// The CPU latency its agent asks the kernel for during a run (`crawler host
    /// --cpu-latency`, microseconds), if any.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cpu_latency_us: Option<u32>,
}

/// Run `topo` with one process per segment over the default transport, spawning
/// `exe segment --config FILE`.
pub fn run(
    topo: &Topology,
    exe: &Path,
    opts: &Options,
) -> anyhow::Result<(RunResult, DistributedInfo)> {
    run_over(&default_transport(), topo, exe, opts)
}

/// The result of a run whose launch failed with `e` (a segment process or a host that
/// failed before the start): nothing computed, stopped with [`Stop::Setup`].
pub fn not_set_up(topo: &Topology, e: &anyhow::Error) -> RunResult {
    let t = topo.time();
    let asm = Assembler::new(topo.v0(), t.t_end, t.sample_every, false);
    lockstep::finish(
        topo,
        Runner::Distributed,
        asm,
        Some(Stop::Setup(format!("{e:#}"))),
        0.0,
    )
}

/// [`run`] with some segments on other hosts.
pub fn run_placed(
    topo: &Topology,
    exe: &Path,
    opts: &Options,
    placement: Box<dyn Placement>,
) -> anyhow::Result<(RunResult, DistributedInfo)> {
    run_with(&default_transport(), topo, exe, opts, Some(placement))
}

/// Run `topo` with one process per segment over `transport`.
pub fn run_over<T: Transport>(
    transport: &T,
    topo: &Topology,
    exe: &Path,
    opts: &Options,
) -> anyhow::Result<(RunResult, DistributedInfo)> {
    run_with(transport, topo, exe, opts, None)
}

fn run_with<T: Transport>(
    transport: &T,
    topo: &Topology,
    exe: &Path,
    opts: &Options,
    placement: Option<Box<dyn Placement>>,
) -> anyhow::Result<(RunResult, DistributedInfo)> {
    check(topo)?;
    let given = opts.run_id.is_some();
    let run = opts.run_id.clone().unwrap_or_else(RunId::unique);
    if given {
        transport.check_run_id(&run)?;
    }
    let removed = transport
        .sweep(&run, given)?
        .iter()
        .map(|r| r.as_str().to_string())
        .collect();
    remove_dead_run_dirs();
    let session = Session::open(transport, topo, exe, opts, run, placement)?;
    let (result, mut info) = session.collect(topo, opts)?;
    info.stale_runs_removed = removed;
    Ok((result, info))
}

/// The directory of a run's segment configs and stderr files, removed on drop.
struct RunDir(PathBuf);

impl RunDir {
    fn create(run: &RunId) -> std::io::Result<Self> {
        let dir = std::env::temp_dir().join(format!("crawler-run-{}", run.as_str()));
        std::fs::create_dir_all(&dir)?;
        Ok(RunDir(dir))
    }
}

impl Drop for RunDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// One distributed run in progress. Fields drop in declaration order, which is the
/// clean-up order: the segment processes are killed, then the transport's end closes
/// (removing what the run left in shared memory), then the run's directory goes.
struct Session<'t, T: Transport> {
    children: Children,
    elsewhere: Option<Box<dyn Elsewhere>>,
    hub: T::Hub,
    dir: RunDir,
    transport: &'t T,
    run: RunId,
    specs: Vec<SegmentSpec>,
    steps: u64,
    pids: Vec<u32>,
    started: Instant,
    /// Set when a signal came before the segments started.
    /// What stopped the run before its segments started (an interrupt, a segment that
    /// died, a host lost): the outputs say so, with nothing computed.
    stopped_at_start: Option<Stop>,
    /// Seconds from `started` to the start signal.
    setup_seconds: f64,
    /// A run open to other programs.
    opening: Option<Opening>,
    /// A run with fail-over.
    failover: Option<Failover>,
    /// What a checkpoint counts: windows (overlap scheme) or communication steps (Jacobi).
    checkpoint_unit: &'static str,
    /// Every segment's config text (index `i - 1`), for respawns.
    configs: Vec<String>,
    /// A free run: the staleness of every report.
    staleness: Option<super::clock::Staleness>,
    /// The executable the segments run.
    exe: PathBuf,
}

impl<'t, T: Transport> Session<'t, T> {
    /// Write the configs, open the hub, spawn the segments, and pass the start barrier.
    fn open(
        transport: &'t T,
        topo: &Topology,
        exe: &Path,
        opts: &Options,
        run: RunId,
        placement: Option<Box<dyn Placement>>,
    ) -> anyhow::Result<Self> {
        let started = Instant::now();
        let n = topo.segments();
        let specs = lockstep::specs(topo);
        let steps = specs[0].steps();
        let dir = RunDir::create(&run)?;
        let step_timeout = segment_step_timeout(opts.stall_timeout);
        // A free run fails over too: its respawned segment continues from its checkpoint,
        // late, and its neighbours meanwhile go on with the newest inputs they have. So
        // does an open run: a respawned segment is handed the pulses sent so far. And a
        // multi-host run: the relays carry the checkpoints here, and an agent respawns.
        let failover = opts.max_restarts > 0;
        // The overlap scheme: the whole chain's spec once, for every segment to read.
        let (job, receivers, chain_text) = match topo.time().scheme {
            CosimScheme::Jacobi => (
                None,
                lockstep::receivers(n, |i| specs[i - 1].sources()),
                None,
            ),
            CosimScheme::Overlap => {
                let chain = lockstep::chain_spec(topo);
                let file = dir.0.join("chain.json");
                let text = serde_json::to_string(&chain)?;
                std::fs::write(&file, &text)?;
                let job = OverlapJob {
                    config: lockstep::overlap_config(topo),
                    chain_file: file.display().to_string(),
                };
                let receivers = lockstep::overlap_receivers(&chain, &job.config);
                (Some(job), receivers, Some(text))
            }
        };
        let mut configs = Vec::with_capacity(n);
        for (spec, receivers) in specs.iter().zip(receivers.iter()) {
            configs.push(transport.segment_config(
                &run,
                spec,
                job.as_ref(),
                receivers.clone(),
                Setup {
                    processes: n + 1,
                    step_timeout,
                    open: opts.open,
                    failover,
                    wall_rate: opts.wall_rate,
                },
            )?);
        }
        // The coordinator's ports first: whatever fails from here on drops them, and with
        // them the run's files on this host.
        let mut hub = transport.hub(&run, n)?;
        if failover {
            hub.enable_checkpoints()?;
        }
        let opening = if opts.open {
            let mut o = Opening::new(topo, steps);
            hub.open_services(o.first())?;
            eprintln!(
                "open to other programs: run id {run}; {} (docs/interface.md, \"The open interface\"); inputs from step {} on",
                transport.describe_open(&run),
                o.lead()
            );
            Some(o)
        } else {
            None
        };
        // The segments this host runs, and the other hosts' parts.
        let mut all_configs = configs.clone();
        let (elsewhere, local) = match placement {
            None => (
                None,
                configs
                    .into_iter()
                    .enumerate()
                    .map(|(i, c)| (i + 1, c))
                    .collect(),
            ),
            Some(p) => {
                let (e, local) = p.launch(
                    &run,
                    configs,
                    chain_text,
                    &receivers,
                    job.is_some(),
                    failover,
                )?;
                // The segments here respawn with the configs adjusted for the crossing.
                for (id, text) in &local {
                    all_configs[id - 1] = text.clone();
                }
                (Some(e), local)
            }
        };
        let mut paths: Vec<(usize, PathBuf)> = Vec::new();
        for (id, text) in &local {
            let p = dir.0.join(format!("segment-{id}.json"));
            std::fs::write(&p, text)?;
            paths.push((*id, p));
        }
        if elsewhere.is_some() {
            // The segments here, and the relay for all the others.
            hub.expect_start_subscribers(local.len() + 1);
        }
        crate::launch::forward_job_control()?;
        let children = Children::spawn(exe, &dir.0, paths.iter().map(|(id, _)| *id), |i| {
            let (_, path) = paths
                .iter()
                .find(|(id, _)| *id == i)
                .expect("a local segment");
            crate::launch::segment_args(path)
        })?;
        // Every segment's pid, by id.
        let mut pids = vec![0u32; n];
        for ((id, _), pid) in paths.iter().zip(children.pids()) {
            pids[id - 1] = pid;
        }
        if let Some(e) = &elsewhere {
            for (id, pid) in e.pids() {
                pids[id - 1] = pid;
            }
        }
        let mut session = Session {
            children,
            elsewhere,
            hub,
            dir,
            transport,
            run,
            specs,
            steps,
            pids,
            started,
            stopped_at_start: None,
            setup_seconds: 0.0,
            opening,
            failover: failover.then(|| Failover::new(n, opts.max_restarts)),
            checkpoint_unit: match topo.time().scheme {
                CosimScheme::Jacobi => "step",
                CosimScheme::Overlap => "window",
            },
            configs: all_configs,
            exe: exe.to_path_buf(),
            staleness: opts.wall_rate.map(|_| super::clock::Staleness::default()),
        };
        // On an error the session drops: nothing was computed, and nothing is left behind.
        session.stopped_at_start = session.start_barrier()?;
        session.setup_seconds = session.started.elapsed().as_secs_f64();
        Ok(session)
    }

    /// Every segment's telemetry connected, then start. `Some(stop)` when interrupted
    /// first, or when a segment died or a host was lost first (the run's outputs then
    /// say so, as for a stop later).
    fn start_barrier(&mut self) -> anyhow::Result<Option<Stop>> {
        let steps = self.steps;
        let died = |segment: usize, pid: u32, status: String, stderr: String| {
            Some(Stop::SegmentDied {
                segment,
                pid,
                status: format!("{status} before the start"),
                step: 0,
                steps,
                t: 0.0,
                stderr,
            })
        };
        let interrupted = |signal| {
            Some(Stop::Interrupted {
                signal,
                at: Reached::Start,
            })
        };
        let began = Instant::now();
        loop {
            let missing = self.hub.unconnected()?;
            let others_ready = match &mut self.elsewhere {
                Some(e) => e.ready()?,
                None => true,
            };
            if missing.is_empty() && others_ready && self.hub.start_ready()? {
                break;
            }
            if let Some(d) = self.died() {
                if d.process && self.fail_over(&d, 0, 0.0)? {
                    continue;
                }
                return Ok(died(
                    d.segment,
                    self.pids[d.segment - 1],
                    d.status,
                    d.stderr,
                ));
            }
            if let Some(e) = &self.elsewhere {
                if let Some((host, segments, seconds)) = e.lost() {
                    return Ok(Some(Stop::HostLost {
                        host,
                        segments,
                        seconds,
                        step: 0,
                        steps,
                        t: 0.0,
                    }));
                }
            }
            if let Some(signal) = interrupt::requested() {
                return Ok(interrupted(signal));
            }
            if began.elapsed() > CONNECT_TIMEOUT {
                match missing.first() {
                    Some(id) => anyhow::bail!(
                        "segment {id} did not connect within {} s",
                        CONNECT_TIMEOUT.as_secs()
                    ),
                    None if !others_ready => anyhow::bail!(
                        "the hosts did not pass the start barrier within {} s",
                        CONNECT_TIMEOUT.as_secs()
                    ),
                    None => anyhow::bail!(
                        "the segments did not all subscribe to the start signal within {} s",
                        CONNECT_TIMEOUT.as_secs()
                    ),
                }
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        if let Some(signal) = interrupt::requested() {
            return Ok(interrupted(signal));
        }
        self.hub.start()?;
        Ok(None)
    }

    /// Gather the reports until the run completes or stops, then close the session.
    fn collect(
        mut self,
        topo: &Topology,
        opts: &Options,
    ) -> anyhow::Result<(RunResult, DistributedInfo)> {
        let stepping = Instant::now();
        let mut asm = Assembler::new(
            topo.v0(),
            topo.time().t_end,
            topo.time().sample_every,
            opts.keep_trajectory,
        );
        let mut latency = NeighbourLatency::new(self.specs.iter().map(|s| s.sources()).collect());
        let mut stop = match self.stopped_at_start.take() {
            Some(stop) => Some(stop),
            None => self.watch(topo, &mut asm, &mut latency, opts)?,
        };
        let stepping_seconds = stepping.elapsed().as_secs_f64();
        let stepped = Instant::now();
        if stop.is_none() && !self.finish(EXIT_WAIT)? {
            stop = Some(Stop::NoExit);
        }
        if stop.is_none() && !self.children.all_succeeded() {
            if let Some((id, status, stderr)) = self.children.failed() {
                if self.failover.is_some() {
                    // Every report is in: a segment that died on its way out (killed after
                    // its last step) leaves nothing to compute again.
                    eprintln!(
                        "crawler: segment process {id} {status} after its last step; the run is complete"
                    );
                } else {
                    stop = Some(Stop::SegmentExited {
                        segment: id,
                        status: status.to_string(),
                        stderr,
                    });
                }
            }
        }
        if let (None, Some(e)) = (&stop, &self.elsewhere) {
            let (waited, mut finished) = (Instant::now(), Instant::now());
            while !e.all_succeeded() && e.failed().is_none() && e.lost().is_none() {
                if waited.elapsed() > EXIT_WAIT {
                    break;
                }
                if self.failover.is_some() && finished.elapsed() >= FINISH_REPEAT {
                    finished = Instant::now();
                    self.hub.finish()?;
                }
                std::thread::sleep(Duration::from_millis(5));
            }
            if let Some(d) = e.failed() {
                if self.failover.is_some() && d.process {
                    eprintln!(
                        "crawler: segment process {} {} after its last step; the run is complete",
                        d.segment, d.status
                    );
                } else {
                    stop = Some(Stop::SegmentExited {
                        segment: d.segment,
                        status: d.status,
                        stderr: d.stderr,
                    });
                }
            } else if !e.all_succeeded() {
                stop = Some(Stop::NoExit);
            }
        }
        let hosts = self
            .elsewhere
            .as_ref()
            .map(|e| e.info())
            .unwrap_or_default();
        let Session {
            children,
            elsewhere,
            mut hub,
            dir,
            transport,
            run,
            pids,
            started,
            opening,
            failover,
            staleness,
            setup_seconds,
            ..
        } = self;
        drop(children);
        let mut remote_leftovers = Vec::new();
        if let Some(mut e) = elsewhere {
            // The run is over: what still arrives is read and dropped.
            let mut pump = || {
                let _ = hub.drain(&mut |_, _| {});
                if failover.is_some() {
                    let _ = hub.checkpoints(&mut |_, _| {});
                }
            };
            remote_leftovers = e.stop(&mut pump);
        }
        drop(hub);
        let mut leftovers = transport.leftovers(&run);
        leftovers.extend(remote_leftovers);
        drop(dir);
        let teardown_seconds = stepped.elapsed().as_secs_f64();
        let result = lockstep::finish(
            topo,
            Runner::Distributed,
            asm,
            stop,
            started.elapsed().as_secs_f64(),
        );
        let info = DistributedInfo {
            run_id: run.as_str().to_string(),
            wait_strategy: transport.wait_mode(topo.segments() + 1),
            pids,
            leftovers,
            stepping_seconds,
            setup_seconds,
            teardown_seconds,
            stall_timeout_seconds: opts.stall_timeout.as_secs_f64(),
            stale_runs_removed: Vec::new(),
            neighbour_latency: latency.summary(),
            hosts,
            open: opening.map(Opening::finish),
            failover: failover.is_some(),
            restarts: failover.map(Failover::finish).unwrap_or_default(),
            clock: staleness.map(|s| super::clock::ClockInfo {
                mode: "wall",
                rate: opts.wall_rate.unwrap_or_default(),
                deterministic: false,
                hold: "zoh",
                achieved_rate: topo.time().t_end / stepping_seconds,
                delay: s.stats(topo.time().h),
                drift: None,
            }),
            cpu_latency_us: None,
        };
        Ok((result, info))
    }

    /// The collect loop: drain telemetry into the assembler; return why the run stopped
    /// early, or `None` once every segment reported its last step.
    fn watch(
        &mut self,
        topo: &Topology,
        asm: &mut Assembler,
        latency: &mut NeighbourLatency,
        opts: &Options,
    ) -> anyhow::Result<Option<Stop>> {
        let n = self.specs.len();
        let steps = self.steps;
        let bar = opts.progress.then(|| progress_bar(steps));
        let mut received = vec![0u64; n];
        let mut failed: Option<Stop> = None;
        // The earliest window not accepted (docs/overlap.md), as `(step, segment)`: the
        // outputs end before it, as the in-process lockstep's do. Reports of earlier
        // windows may still be on their way from other segments (arrival order across
        // segments is free): they are taken in, and the run stops once every segment
        // has delivered every window before it.
        let mut refused: Option<(u64, u64)> = None;
        let mut refusal: Option<Stop> = None;
        let spec0 = self.specs[0].clone();
        let time_of = |k: u64| spec0.time_of(k);
        // Time without progress, not counting time this process spent stopped (Ctrl-Z).
        let mut silence = WaitClock::new();
        let mut acked = (0u64, Instant::now());
        let mut last_start = Instant::now();
        let mut last_rejoin = Instant::now();
        // Trajectory rows already sent to live pages.
        let mut live_rows = 0;
        let stop = loop {
            let failover = &self.failover;
            let staleness = &mut self.staleness;
            let news = self.hub.drain(&mut |report, stamps| {
                if refused.is_some_and(|(k, _)| report.step >= k) {
                    return;
                }
                // A segment's reports arrive in step order (one publisher, an in-order
                // transport): a report beyond the next one due means some were lost.
                let due = received[report.segment as usize - 1];
                if failover
                    .as_ref()
                    .is_some_and(|f| f.repeat(report.segment as usize, report.step, due))
                {
                    // A respawned segment repeats the windows after its checkpoint.
                    return;
                }
                if report.step != due {
                    if failed.is_none() {
                        failed = Some(Stop::TelemetryLost {
                            segment: report.segment as usize,
                            expected: due,
                            got: report.step,
                            t: time_of(due),
                        });
                    }
                    return;
                }
                if let Some(stop) = lockstep::not_converged(topo, report) {
                    // Not accepted: the outputs end before this window.
                    let key = (report.step, report.segment);
                    if refused.is_none_or(|r| key < r) {
                        refused = Some(key);
                        refusal = Some(stop);
                    }
                    return;
                }
                asm.push(report);
                latency.push(report, stamps);
                if let Some(s) = staleness.as_mut() {
                    s.push(report);
                }
                received[report.segment as usize - 1] = report.step + 1;
                if report.failed && failed.is_none() {
                    failed = Some(Stop::SegmentSolver {
                        segment: report.segment as usize,
                        step: report.step,
                        t: report.t0,
                    });
                }
            })?;
            if let Some(b) = &bar {
                let done = asm.completed_steps();
                b.set_position(done);
                b.set_message(format!("{:.1}", time_of(done)));
            }
            if let Some(feed) = opts.live.as_ref().filter(|f| f.due()) {
                live_frame(feed, asm, latency, &received, steps, &mut live_rows);
            }
            if let Some(o) = &mut self.opening {
                let done = received.iter().copied().min().unwrap_or(0);
                o.pass(&mut self.hub, done, asm)?;
            }
            if let Some(f) = &mut self.failover {
                f.pass(&mut self.hub, &received)?;
            }
            if self.elsewhere.is_some() {
                // Segments on other hosts run at most TELEMETRY_LEAD batches ahead of this.
                let done = received.iter().copied().min().unwrap_or(0);
                if done > 0 && (done >= acked.0 + ACK_EVERY || acked.1.elapsed() >= ACK_REPEAT) {
                    self.hub.acknowledge(done)?;
                    acked = (done, Instant::now());
                }
            }
            if news > 0 {
                silence.reset();
            }
            if failed.is_some() {
                break failed.take();
            }
            if let Some((k, _)) = refused {
                if received.iter().all(|&r| r >= k) {
                    break refusal.take();
                }
            }
            if received.iter().all(|&r| r >= steps) {
                break None;
            }
            if let Some(d) = self.died() {
                let id = d.segment;
                // Take in what it sent before it died, then respawn it or stop.
                let failover = &self.failover;
                let staleness = &mut self.staleness;
                self.hub.drain(&mut |report, stamps| {
                    let due = received[report.segment as usize - 1];
                    if failover
                        .as_ref()
                        .is_some_and(|f| f.repeat(report.segment as usize, report.step, due))
                    {
                        return;
                    }
                    asm.push(report);
                    latency.push(report, stamps);
                    if let Some(s) = staleness.as_mut() {
                        s.push(report);
                    }
                    received[report.segment as usize - 1] = report.step + 1;
                })?;
                let step = received[id - 1];
                if let Some(f) = &mut self.failover {
                    f.pass(&mut self.hub, &received)?;
                }
                if d.process && self.fail_over(&d, step, time_of(step))? {
                    silence.reset();
                    continue;
                }
                let restarts = self.failover.as_ref().map_or(0, |f| f.attempts(id));
                let status = if restarts > 0 {
                    format!(
                        "{} (after {restarts} restarts from the same checkpoint)",
                        d.status
                    )
                } else {
                    d.status
                };
                break Some(Stop::SegmentDied {
                    segment: id,
                    pid: self.pids[id - 1],
                    status,
                    step,
                    steps,
                    t: time_of(step),
                    stderr: d.stderr,
                });
            }
            if let Some((host, segments, seconds)) = self.elsewhere.as_ref().and_then(|e| e.lost())
            {
                // With fail-over a lost host's agent may come back (restarted): its
                // segments then start there again from their checkpoints. It is waited
                // for until it has been silent for the stall deadline.
                let rejoined = match &self.failover {
                    Some(_) if seconds <= opts.stall_timeout.as_secs_f64() => {
                        if last_rejoin.elapsed() >= REJOIN_EVERY {
                            last_rejoin = Instant::now();
                            self.rejoin(&host, &segments, seconds, &received)?
                        } else {
                            Rejoin::Waiting
                        }
                    }
                    _ => Rejoin::GaveUp,
                };
                match rejoined {
                    Rejoin::Done => {
                        silence.reset();
                        continue;
                    }
                    Rejoin::Waiting => {}
                    Rejoin::GaveUp => {
                        let step = segments
                            .iter()
                            .map(|&id| received[id - 1])
                            .min()
                            .unwrap_or(0);
                        break Some(Stop::HostLost {
                            host,
                            segments,
                            seconds,
                            step,
                            steps,
                            t: time_of(step),
                        });
                    }
                }
            }
            if let Some(signal) = interrupt::requested() {
                let done = asm.completed_steps();
                break Some(Stop::Interrupted {
                    signal,
                    at: Reached::Steps {
                        done,
                        steps,
                        t: time_of(done),
                    },
                });
            }
            if silence.waited() > opts.stall_timeout {
                break Some(self.stalled(&received, opts.stall_timeout));
            }
            let respawning = self.failover.as_ref().is_some_and(Failover::awaiting);
            if (received.contains(&0) || respawning) && last_start.elapsed() > START_REPEAT {
                // A segment that missed the start would stall the chain: say it again. A
                // repeat that fails (a subscriber that just died) is not the run's error:
                // the checks above name what went wrong on the next pass.
                let _ = self.hub.start();
                last_start = Instant::now();
            }
            if news == 0 {
                // Telemetry does not wake the coordinator (a wake-up per step would cost
                // the segments); the transport buffers reports, so short sleeps lose
                // nothing.
                std::thread::sleep(Duration::from_micros(500));
            }
        };
        if let Some(b) = &bar {
            b.finish_and_clear();
        }
        if let Some(feed) = &opts.live {
            // The rows since the last frame, also when the run stopped early.
            live_frame(feed, asm, latency, &received, steps, &mut live_rows);
        }
        if let Some(o) = &mut self.opening {
            o.publish_rows(&mut self.hub, asm)?;
        }
        Ok(stop)
    }

    /// After the last report: with fail-over, the finish signal, which the segments wait
    /// for after their last step (repeated every [`FINISH_REPEAT`] until they exited);
    /// then wait at most `timeout` for the children here to exit (`false`: some did not).
    fn finish(&mut self, timeout: Duration) -> anyhow::Result<bool> {
        let deadline = Instant::now() + timeout;
        loop {
            if self.failover.is_some() {
                self.hub.finish()?;
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if self.children.wait_all(left.min(FINISH_REPEAT)) {
                return Ok(true);
            }
            if Instant::now() >= deadline {
                return Ok(false);
            }
        }
    }

    /// Fail-over of segment `id`, which died with `status` after reporting `step` steps
    /// (time `t`): respawn it from its newest checkpoint and record the restart (`true`),
    /// or `false` without fail-over or when it died too often at that checkpoint.
    fn fail_over(&mut self, death: &Death, step: u64, t: f64) -> anyhow::Result<bool> {
        let (id, status) = (death.segment, &death.status);
        let seen = Instant::now();
        let Some((from_window, plan)) = self.failover.as_mut().and_then(|f| f.plan(id)) else {
            return Ok(false);
        };
        let old = self.pids[id - 1];
        let mut new_pid = old;
        for (j, checkpoint) in plan {
            if j != id {
                // Respawned from a later window than the dead one's: it would wait for
                // round messages the dead one will not send again. (An agent kills a
                // segment of its host itself before it respawns it.)
                self.children.kill_one(j);
            }
            let pid = match self.respawn(j, checkpoint) {
                Ok(pid) => pid,
                Err(e) => {
                    // The run stops as without fail-over, with what it computed.
                    eprintln!("crawler: cannot respawn segment {j}: {e:#}");
                    return Ok(false);
                }
            };
            if j == id {
                new_pid = pid;
            } else {
                eprintln!(
                    "crawler: segment process {j} restarted from {} {from_window} too (pid {pid}), with segment {id}",
                    self.checkpoint_unit
                );
            }
        }
        eprintln!(
            "crawler: segment process {id} (pid {old}) {status} at step {step} of {}; respawned from its checkpoint after {} {from_window} (pid {new_pid})",
            self.steps,
            self.checkpoint_unit
        );
        if let Some(f) = &mut self.failover {
            f.record(
                Restart {
                    segment: id,
                    pid: old,
                    signal: death.signal,
                    status: status.clone(),
                    step,
                    t,
                    from_window,
                    new_pid,
                    wall_seconds_lost: None,
                },
                seen,
            );
        }
        Ok(true)
    }

    /// Respawn segment `id` from `checkpoint` (its bytes; `None`: from the start): its
    /// config file rewritten to resume from it. Returns the new pid.
    fn respawn(&mut self, id: usize, checkpoint: Option<Vec<u8>>) -> anyhow::Result<u32> {
        if !self.children.has(id) {
            let e = self
                .elsewhere
                .as_mut()
                .ok_or_else(|| anyhow::anyhow!("segment {id} runs nowhere"))?;
            let pid = e.respawn(id, checkpoint)?;
            self.pids[id - 1] = pid;
            return Ok(pid);
        }
        // An open run's segment is handed the pulses sent so far, from the start too.
        let steer = self.opening.as_ref().map(Opening::resume);
        let path = match checkpoint {
            Some(bytes) => {
                let path = self.dir.0.join(format!("segment-{id}.checkpoint"));
                std::fs::write(&path, bytes)?;
                Some(path)
            }
            None => None,
        };
        let text =
            self.transport
                .resumed(&self.configs[id - 1], path.as_deref(), steer.as_ref())?;
        let config = self.dir.0.join(format!("segment-{id}.json"));
        std::fs::write(&config, text)?;
        let pid = self
            .children
            .respawn(id, &self.exe, crate::launch::segment_args(config))?;
        self.pids[id - 1] = pid;
        Ok(pid)
    }

    /// Fail-over of lost `host` (its `segments` died with its agent, not heard of for
    /// `seconds`): once an agent answers there again, start them there from their newest
    /// checkpoints, and once that host passed the start barrier, restart every other
    /// segment from the same window: the host's new relay has none of the round messages
    /// sent before it existed, so they are sent again (the same bits). Records a restart
    /// for each of the host's segments.
    fn rejoin(
        &mut self,
        host: &str,
        segments: &[usize],
        seconds: f64,
        received: &[u64],
    ) -> anyhow::Result<Rejoin> {
        let seen = Instant::now();
        if !self.elsewhere.as_ref().is_some_and(|e| e.returned(host)) {
            return Ok(Rejoin::Waiting);
        }
        let Some(f) = self.failover.as_mut() else {
            return Ok(Rejoin::GaveUp);
        };
        // Every segment of the host died, and every other one goes back with them: planned
        // one by one (the host's first), a later plan may take an earlier one further back
        // (segment, window, checkpoint).
        let mut from: Vec<(usize, u64, Option<Vec<u8>>)> = Vec::new();
        let n = self.specs.len();
        let order = segments
            .iter()
            .copied()
            .chain((1..=n).filter(|j| !segments.contains(j)));
        for id in order {
            let Some((window, plan)) = f.plan(id) else {
                return Ok(Rejoin::GaveUp);
            };
            for (j, checkpoint) in plan {
                from.retain(|(k, ..)| *k != j);
                from.push((j, window, checkpoint));
            }
        }
        // In segment order (a later plan may have moved an earlier segment to the end).
        from.sort_by_key(|(j, ..)| *j);
        let (theirs, others): (Vec<_>, Vec<_>) =
            from.into_iter().partition(|(j, ..)| segments.contains(j));
        // Those here stop now: nothing of theirs reaches the host's new relay before the
        // messages they will send again.
        for (j, ..) in &others {
            self.children.kill_one(*j);
        }
        let resume = theirs
            .iter()
            .filter_map(|(j, _, c)| c.clone().map(|c| (*j, c)))
            .collect();
        let e = self.elsewhere.as_mut().expect("a lost host is elsewhere");
        let pids = match e.rejoin(host, resume) {
            Ok(pids) => pids,
            Err(e) => {
                eprintln!("crawler: cannot restart the segments of host {host:?}: {e:#}");
                return Ok(Rejoin::GaveUp);
            }
        };
        // The others' messages must not go out before the host's relay takes them.
        let asked = Instant::now();
        while !e.synced(host) {
            if asked.elapsed() > CONNECT_TIMEOUT || e.failed().is_some() {
                eprintln!("crawler: host {host:?} did not pass the start barrier again");
                return Ok(Rejoin::GaveUp);
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        for (j, window, checkpoint) in others {
            let pid = match self.respawn(j, checkpoint) {
                Ok(pid) => pid,
                Err(e) => {
                    eprintln!("crawler: cannot respawn segment {j}: {e:#}");
                    return Ok(Rejoin::GaveUp);
                }
            };
            eprintln!(
                "crawler: segment process {j} restarted from {} {window} too (pid {pid}), with host {host:?}",
                self.checkpoint_unit
            );
        }
        let time_of = |k: u64| self.specs[0].time_of(k);
        for (j, window, _) in theirs {
            let new_pid = pids.iter().find(|(s, _)| *s == j).map_or(0, |p| p.1);
            let (old, step) = (self.pids[j - 1], received[j - 1]);
            let status = format!(
                "lost with host {host:?} (no status for {seconds:.1} s; its agent answered again)"
            );
            eprintln!(
                "crawler: segment process {j} (pid {old}) {status} at step {step} of {}; restarted there from its checkpoint after {} {window} (pid {new_pid})",
                self.steps, self.checkpoint_unit
            );
            self.pids[j - 1] = new_pid;
            if let Some(f) = &mut self.failover {
                f.record(
                    Restart {
                        segment: j,
                        pid: old,
                        signal: None,
                        status,
                        step,
                        t: time_of(step),
                        from_window: window,
                        new_pid,
                        wall_seconds_lost: None,
                    },
                    seen,
                );
            }
        }
        Ok(Rejoin::Done)
    }

    /// A segment process here or on another host that ended with a failure, or a host that
    /// gave up.
    fn died(&mut self) -> Option<Death> {
        if let Some(d) = self.children.failed() {
            return Some(Death::local(d));
        }
        self.elsewhere.as_ref().and_then(|e| e.failed())
    }

    /// The stopped segments (SIGSTOP), or else the ones that completed the fewest steps,
    /// with pid, step and time.
    fn stalled(&self, received: &[u64], stall: Duration) -> Stop {
        let mut stopped = self.children.stopped();
        if let Some(e) = &self.elsewhere {
            stopped.extend(e.stopped());
            stopped.sort_unstable();
        }
        let is_stopped = !stopped.is_empty();
        let culprits: Vec<usize> = if is_stopped {
            stopped
        } else {
            let least = received.iter().copied().min().unwrap_or(0);
            (1..=received.len())
                .filter(|&id| received[id - 1] == least)
                .collect()
        };
        Stop::Stalled {
            stall_seconds: stall.as_secs_f64(),
            stopped: is_stopped,
            laggards: culprits
                .iter()
                .map(|&id| Laggard {
                    segment: id,
                    pid: self.pids[id - 1],
                    step: received[id - 1],
                    t: self.specs[0].time_of(received[id - 1]),
                })
                .collect(),
            said: self.children.stderr_tails(),
        }
    }
}

fn progress_bar(steps: u64) -> indicatif::ProgressBar {
    let b = indicatif::ProgressBar::new(steps);
    b.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} t {msg} [{bar:40}] {pos}/{len} steps ({per_sec}, eta {eta})",
        )
        .expect("a valid template")
        .progress_chars("=> "),
    );
    b
}

/// Remove the run directories that coordinators killed before their clean-up left behind
/// (those of [`RunId::unique`] ids whose coordinator process is gone).
fn remove_dead_run_dirs() {
    let Ok(entries) = std::fs::read_dir(std::env::temp_dir()) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let Some(id) = name.strip_prefix("crawler-run-") else {
            continue;
        };
        let pid = RunId::new(id).ok().and_then(|r| r.coordinator_pid());
        if pid.is_some_and(|pid| !Path::new(&format!("/proc/{pid}")).exists()) {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
}

/// Cores available to this process.
pub fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Publish the run's newest state to a live page: the trajectory rows every segment has
/// filled since the last frame (`sent` of them went before), the last communication point,
/// the progress, latency and laggards.
fn live_frame(
    feed: &crate::live::Feed,
    asm: &Assembler,
    latency: &NeighbourLatency,
    received: &[u64],
    steps: u64,
    sent: &mut usize,
) {
    let Some((t, states)) = asm.latest() else {
        return;
    };
    let n = states.len();
    // Rows as `t, x_0..x_N, V_1..V_N` (the page draws no velocities).
    let rows: Vec<Vec<f64>> = asm
        .complete_rows()
        .skip(*sent)
        .map(|r| {
            let mut row = r[..n + 2].to_vec();
            row.extend_from_slice(&r[2 * (n + 1) + 1..]);
            row
        })
        .collect();
    *sent += rows.len();
    let x: Vec<f64> = std::iter::once(states[0].x_tail)
        .chain(states.iter().map(|s| s.x))
        .collect();
    let voltages: Vec<f64> = states.iter().map(|s| s.voltage).collect();
    let latency = latency.summary().map(|l| (l.p50_us, l.p99_us));
    let done = asm.completed_steps();
    let mut frame = crate::live::frame(t, &x, &voltages, (done, steps), latency, received);
    frame["rows"] = rows.into();
    feed.publish(&frame);
}
