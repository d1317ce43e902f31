//! `crawler run`: the lockstep scheme with one OS process per segment, over iceoryx2.
//!
//! The coordinator writes each segment's `ProcessConfig`, subscribes to every segment's
//! telemetry, spawns the segment processes (the `crawler` binary's hidden `segment`
//! subcommand), and assembles their interval reports with the same [`Assembler`] as the
//! in-process lockstep — which is why both give byte-identical outputs. It waits only in
//! bounded slices, watches its children, and after the run removes what iceoryx2 left in
//! shared memory.
//!
//! How a run ends early, and what it reports (the outputs hold every step that every
//! segment completed, marked `complete: false`):
//! - a segment process dies: named with its pid, exit status and the step it reached;
//! - no segment reports progress for [`Options::stall_timeout`]: the stopped (`SIGSTOP`)
//!   segments, or else the ones furthest behind, are named; the segments' own input
//!   deadline is longer ([`segment_step_timeout`]), so the coordinator speaks first;
//! - SIGINT / SIGTERM ([`crate::interrupt`]): stopped where it is.
//!
//! Before it starts, a run removes the files of dead earlier runs
//! ([`segment::ipc::stale::sweep`]); a given run id that a live run is using is refused.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use iceoryx2::prelude::ipc;
use serde::Serialize;

use segment::ipc::link::{self, Inbox, Outbox, WaitStrategy};
use segment::ipc::process::{ProcessConfig, Strategy};
use segment::ipc::stale::{self, RunState};
use segment::ipc::wire::{IntervalReport, Start, COORDINATOR};
use segment::ipc::{Kind, RunId};

use super::lockstep::{self, Stopped};
use super::neighbour_latency::{LatencySummary, NeighbourLatency};
use super::RunResult;
use crate::assemble::Assembler;
use crate::interrupt;
use crate::launch::Children;
use crate::topology::Topology;

/// How long the segments may take to connect.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(30);
/// The default of [`Options::stall_timeout`]: generous, since a shared machine stalls a
/// process for 100 ms now and then, and a run on a loaded laptop for seconds.
pub const STALL_TIMEOUT: Duration = Duration::from_secs(10);

/// How long a segment waits for its inputs before it gives up by itself: twice the
/// coordinator's stall deadline plus 5 s, so that the coordinator, which can name the
/// stalled segment, always notices first.
pub fn segment_step_timeout(stall: Duration) -> Duration {
    2 * stall + Duration::from_secs(5)
}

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
}

impl Default for Options {
    fn default() -> Self {
        Options {
            keep_trajectory: true,
            progress: false,
            stall_timeout: STALL_TIMEOUT,
            run_id: None,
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

/// Why a run id cannot be used now.
#[derive(Debug, thiserror::Error)]
#[error("run id {run} is in use by a live run (nodes: {})", nodes.join(", "))]
pub struct RunIdInUse {
    /// The id.
    pub run: RunId,
    /// Its live nodes.
    pub nodes: Vec<String>,
}

/// Refuse `run` if a live run uses it.
pub fn check_run_id(run: &RunId) -> Result<(), RunIdInUse> {
    match stale::state::<ipc::Service>(run) {
        Ok(RunState::Live(nodes)) => Err(RunIdInUse {
            run: run.clone(),
            nodes,
        }),
        Ok(RunState::Dead) => Ok(()),
        Err(e) => Err(RunIdInUse {
            run: run.clone(),
            nodes: vec![e.to_string()],
        }),
    }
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
    /// The stall deadline in seconds.
    pub stall_timeout_seconds: f64,
    /// Dead earlier runs whose files this run removed before it started (with the files
    /// of a dead run under its own, given, id, if any).
    pub stale_runs_removed: Vec<String>,
    /// Latency of the neighbour updates inside the running chain (`None` for one
    /// segment): from a source's publish of its step-k boundary to the receiver having
    /// all its step-k inputs.
    pub neighbour_latency: Option<LatencySummary>,
}

/// The segments that need segment `i`'s boundary (index `i - 1`).
fn receivers(configs: &[segment::local::SegmentSpec]) -> Vec<Vec<u32>> {
    let n = configs.len();
    let mut r = vec![Vec::new(); n];
    for spec in configs {
        for src in spec.sources() {
            r[src - 1].push(spec.id as u32);
        }
    }
    r
}

/// Run `topo` with one process per segment, spawning `exe segment --config FILE`.
pub fn run(
    topo: &Topology,
    exe: &Path,
    opts: &Options,
) -> anyhow::Result<(RunResult, DistributedInfo)> {
    link::init_logging();
    anyhow::ensure!(
        topo.segments() <= link::MAX_RUN_SEGMENTS,
        "a distributed run starts at most {} segment processes, not {}",
        link::MAX_RUN_SEGMENTS,
        topo.segments()
    );
    let run = opts.run_id.clone().unwrap_or_else(RunId::unique);
    let mut removed = Vec::new();
    if opts.run_id.is_some() {
        check_run_id(&run)?;
        if !link::leftovers(&run).is_empty() {
            stale::remove::<ipc::Service>(&run)?;
            removed.push(run.as_str().to_string());
        }
    }
    removed.extend(
        stale::sweep::<ipc::Service>(&run)
            .iter()
            .map(|r| r.as_str().to_string()),
    );
    remove_dead_run_dirs();
    let dir = run_dir(&run);
    std::fs::create_dir_all(&dir)?;
    let result = run_in(topo, exe, opts, &run, &dir);
    let _ = std::fs::remove_dir_all(&dir);
    result.map(|(r, mut info)| {
        info.stale_runs_removed = removed;
        (r, info)
    })
}

fn run_in(
    topo: &Topology,
    exe: &Path,
    opts: &Options,
    run: &RunId,
    dir: &Path,
) -> anyhow::Result<(RunResult, DistributedInfo)> {
    let start = Instant::now();
    let stall = opts.stall_timeout;
    let n = topo.segments();
    let specs = lockstep::specs(topo);
    let steps = specs[0].steps();
    let strategy = WaitStrategy::choose(n + 1, cores());
    let recv = receivers(&specs);
    let mut paths: Vec<PathBuf> = Vec::new();
    for (spec, receivers) in specs.iter().zip(recv) {
        let cfg = ProcessConfig {
            run: run.as_str().to_string(),
            spec: spec.clone(),
            receivers,
            strategy: Strategy::from(strategy),
            connect_timeout_ms: CONNECT_TIMEOUT.as_millis() as u64,
            step_timeout_ms: segment_step_timeout(stall).as_millis() as u64,
            coordinator_pid: std::process::id(),
        };
        let p = dir.join(format!("segment-{}.json", spec.id));
        std::fs::write(&p, serde_json::to_string(&cfg)?)?;
        paths.push(p);
    }

    let node = link::node::<ipc::Service>(run, "coordinator")?;
    let inboxes: Vec<Inbox<ipc::Service, IntervalReport>> = (1..=n)
        .map(|i| Inbox::create(&node, run, Kind::Telemetry, COORDINATOR, i as u32))
        .collect::<Result<_, _>>()?;
    let ids: Vec<u32> = (1..=n as u32).collect();
    let starter =
        Outbox::<ipc::Service, Start>::create(&node, run, Kind::Control, COORDINATOR, &ids)?;
    crate::launch::forward_job_control()?;
    let mut children = Children::spawn(exe, dir, 1..=n, |i| {
        vec![
            OsString::from("segment"),
            OsString::from("--config"),
            paths[i - 1].clone().into_os_string(),
        ]
    })?;
    let pids = children.pids();
    let interrupted_at_start = match start_barrier(&inboxes, &starter, &mut children) {
        Ok(signal) => signal,
        Err(e) => {
            // Nothing was computed: stop the segments and leave no files behind.
            children.kill_all();
            drop(starter);
            drop(inboxes);
            drop(node);
            let _ = link::cleanup::<ipc::Service>(run);
            return Err(e);
        }
    };
    let stepping = Instant::now();

    let bar = opts.progress.then(|| {
        let b = indicatif::ProgressBar::new(steps);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} t {msg} [{bar:40}] {pos}/{len} steps ({per_sec}, eta {eta})",
            )
            .expect("a valid template")
            .progress_chars("=> "),
        );
        b
    });
    let mut asm = Assembler::new(
        topo.v0(),
        topo.time().t_end,
        topo.time().sample_every,
        opts.keep_trajectory,
    );
    let mut received = vec![0u64; n];
    let mut latency = NeighbourLatency::new(specs.iter().map(|s| s.sources()).collect());
    let mut failure: Option<String> = None;
    let mut interrupted = None;
    if let Some(signal) = interrupted_at_start {
        failure = Some(format!(
            "{} before the segments started",
            interrupt::stopped_by(signal)
        ));
        interrupted = Some(signal);
    }
    // Time without progress, not counting time this process spent stopped (Ctrl-Z).
    let mut silence = link::WaitClock::new();
    'collect: while failure.is_none() && received.iter().any(|&r| r < steps) {
        let mut news = false;
        for (k, inbox) in inboxes.iter().enumerate() {
            while let Some(report) = inbox.try_recv()? {
                asm.push(&report);
                latency.push(&report);
                received[k] = report.step + 1;
                news = true;
                if report.failed != 0 {
                    failure = Some(format!(
                        "segment {}: its local solver failed in step {} (t = {})",
                        k + 1,
                        report.step,
                        report.t0
                    ));
                }
            }
        }
        if let Some(b) = &bar {
            let done = asm.completed_steps();
            b.set_position(done);
            b.set_message(format!("{:.1}", specs[0].time_of(done)));
        }
        if news {
            silence.reset();
        }
        if failure.is_some() {
            break 'collect;
        }
        if let Some((id, status, stderr)) = children.failed() {
            // Drain what it sent before it died, then stop.
            for (k, inbox) in inboxes.iter().enumerate() {
                while let Some(report) = inbox.try_recv()? {
                    asm.push(&report);
                    received[k] = report.step + 1;
                }
            }
            let step = received[id - 1];
            failure = Some(format!(
                "segment process {id} (pid {}) died with {status} after {step} of {steps} steps (t = {}){}",
                pids[id - 1],
                crate::output::shown(specs[0].time_of(step)),
                if stderr.is_empty() {
                    String::new()
                } else {
                    format!(": {stderr}")
                }
            ));
            break 'collect;
        }
        if let Some(signal) = interrupt::requested() {
            failure = Some(format!(
                "{} after {} of {steps} steps (t = {})",
                interrupt::stopped_by(signal),
                asm.completed_steps(),
                crate::output::shown(specs[0].time_of(asm.completed_steps()))
            ));
            interrupted = Some(signal);
            break 'collect;
        }
        if silence.waited() > stall {
            failure = Some(stalled(&children, &pids, &received, stall, |k| {
                crate::output::shown(specs[0].time_of(k))
            }));
            break 'collect;
        }
        if !news {
            // Telemetry does not notify (a wake-up per step would cost the segments); the
            // receive buffers hold TELEMETRY_BUFFER reports, so short sleeps lose nothing.
            std::thread::sleep(Duration::from_micros(500));
        }
    }
    let stepping_seconds = stepping.elapsed().as_secs_f64();
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    if failure.is_none() && !children.wait_all(Duration::from_secs(10)) {
        failure = Some("segment processes did not exit after the last step".into());
    }
    if failure.is_none() && !children.all_succeeded() {
        if let Some((id, status, stderr)) = children.failed() {
            failure = Some(format!(
                "segment process {id} exited with {status}: {stderr}"
            ));
        }
    }
    children.kill_all();
    // Every port before the node: a port keeps the node's resources alive.
    drop(starter);
    drop(inboxes);
    drop(node);
    let _ = link::cleanup::<ipc::Service>(run);
    let leftovers = link::leftovers(run)
        .into_iter()
        .map(|p| p.display().to_string())
        .collect();
    let result = lockstep::finish(
        topo,
        "distributed",
        asm,
        Stopped {
            failure,
            interrupted,
        },
        start.elapsed().as_secs_f64(),
    );
    Ok((
        result,
        DistributedInfo {
            run_id: run.as_str().to_string(),
            wait_strategy: strategy.to_string(),
            pids,
            leftovers,
            stepping_seconds,
            stall_timeout_seconds: stall.as_secs_f64(),
            stale_runs_removed: Vec::new(),
            neighbour_latency: latency.summary(),
        },
    ))
}

/// The start barrier: every telemetry publisher present and connected to our subscriber
/// (a subscriber that has not connected when its buffer fills loses data), every segment
/// subscribed to the start signal, then start. `Some(signal)` when interrupted first.
fn start_barrier(
    inboxes: &[Inbox<ipc::Service, IntervalReport>],
    starter: &Outbox<ipc::Service, Start>,
    children: &mut Children,
) -> anyhow::Result<Option<interrupt::Signal>> {
    let began = Instant::now();
    for inbox in inboxes {
        while inbox.publishers() == 0 {
            if let Some((id, status, stderr)) = children.failed() {
                anyhow::bail!(
                    "segment process {id} exited with {status} before the start: {stderr}"
                );
            }
            if let Some(signal) = interrupt::requested() {
                return Ok(Some(signal));
            }
            if began.elapsed() > CONNECT_TIMEOUT {
                anyhow::bail!(
                    "segment {} did not connect within {} s",
                    inbox.source(),
                    CONNECT_TIMEOUT.as_secs()
                );
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        inbox.connect()?;
    }
    // A message reaches only subscribers that exist when it is sent: wait for all of them.
    starter.wait_for_subscribers(inboxes.len(), CONNECT_TIMEOUT)?;
    if let Some(signal) = interrupt::requested() {
        return Ok(Some(signal));
    }
    starter.publish(&Start { step: 0 })?;
    Ok(None)
}

/// The directory of a run's segment configs and stderr files.
fn run_dir(run: &RunId) -> PathBuf {
    std::env::temp_dir().join(format!("crawler-run-{}", run.as_str()))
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

/// The report of a stalled run: the stopped segments (SIGSTOP), or else the ones that
/// completed the fewest steps, with pid, step and time.
fn stalled(
    children: &Children,
    pids: &[u32],
    received: &[u64],
    stall: Duration,
    time_of: impl Fn(u64) -> f64,
) -> String {
    let stopped = children.stopped();
    let (culprits, why) = if stopped.is_empty() {
        let least = received.iter().copied().min().unwrap_or(0);
        let behind = (1..=received.len())
            .filter(|&id| received[id - 1] == least)
            .collect();
        (behind, "furthest behind")
    } else {
        (stopped, "stopped (SIGSTOP)")
    };
    let named: Vec<String> = culprits
        .iter()
        .map(|&id| {
            format!(
                "segment {id} (pid {}) at step {} (t = {})",
                pids[id - 1],
                received[id - 1],
                time_of(received[id - 1])
            )
        })
        .collect();
    format!(
        "the run stalled: no segment reported progress for {} s; {why}: {}",
        stall.as_secs_f64(),
        named.join(", ")
    )
}

/// Cores available to this process.
pub fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}
