//! `crawler run`: the lockstep scheme with one OS process per segment, over iceoryx2.
//!
//! The coordinator writes each segment's `ProcessConfig`, subscribes to every segment's
//! telemetry, spawns the segment processes (the `crawler` binary's hidden `segment`
//! subcommand), and assembles their interval reports with the same [`Assembler`] as the
//! in-process lockstep — which is why both give byte-identical outputs. It waits only in
//! bounded slices, watches its children, and after the run removes what iceoryx2 left in
//! shared memory.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use iceoryx2::prelude::ipc;
use serde::Serialize;

use segment::ipc::link::{self, Inbox, Outbox, WaitStrategy};
use segment::ipc::process::{ProcessConfig, Strategy};
use segment::ipc::wire::{IntervalReport, Start, COORDINATOR};
use segment::ipc::{Kind, RunId};

use super::{lockstep, RunResult};
use crate::assemble::Assembler;
use crate::launch::Children;
use crate::topology::Topology;

/// How long the segments may take to connect.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(30);
/// How long one step may wait for its inputs (rides out scheduling hiccups).
pub const STEP_TIMEOUT: Duration = Duration::from_secs(20);
/// How long the coordinator waits without any telemetry before giving up.
pub const SILENCE_TIMEOUT: Duration = Duration::from_secs(60);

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
/// `progress` draws a progress bar on stderr.
pub fn run(
    topo: &Topology,
    exe: &Path,
    keep_trajectory: bool,
    progress: bool,
) -> anyhow::Result<(RunResult, DistributedInfo)> {
    link::init_logging();
    let run = RunId::unique();
    let dir = std::env::temp_dir().join(format!("crawler-run-{}", run.as_str()));
    std::fs::create_dir_all(&dir)?;
    let result = run_in(topo, exe, keep_trajectory, progress, &run, &dir);
    let _ = std::fs::remove_dir_all(&dir);
    result
}

fn run_in(
    topo: &Topology,
    exe: &Path,
    keep_trajectory: bool,
    progress: bool,
    run: &RunId,
    dir: &Path,
) -> anyhow::Result<(RunResult, DistributedInfo)> {
    let start = Instant::now();
    let n = topo.segments;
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
            step_timeout_ms: STEP_TIMEOUT.as_millis() as u64,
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
    let mut children = Children::spawn(exe, dir, 1..=n, |i| {
        vec![
            OsString::from("segment"),
            OsString::from("--config"),
            paths[i - 1].clone().into_os_string(),
        ]
    })?;
    let pids = children.pids();
    // Start barrier: every telemetry publisher present and connected to our subscriber
    // (a subscriber that has not connected when its buffer fills loses data).
    let began = Instant::now();
    for inbox in &inboxes {
        while inbox.publishers() == 0 {
            if let Some((id, status, stderr)) = children.failed() {
                anyhow::bail!(
                    "segment process {id} exited with {status} before the start: {stderr}"
                );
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
    starter.wait_for_subscribers(n, CONNECT_TIMEOUT)?;
    starter.publish(&Start { step: 0 })?;
    let stepping = Instant::now();

    let bar = progress.then(|| {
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
        &topo.v0,
        topo.time.t_end,
        topo.time.sample_every,
        keep_trajectory,
    );
    let mut received = vec![0u64; n];
    let mut failure: Option<String> = None;
    let mut last_news = Instant::now();
    'collect: while received.iter().any(|&r| r < steps) {
        let mut news = false;
        for (k, inbox) in inboxes.iter().enumerate() {
            while let Some(report) = inbox.try_recv()? {
                asm.push(&report);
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
            last_news = Instant::now();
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
                specs[0].time_of(step),
                if stderr.is_empty() {
                    String::new()
                } else {
                    format!(": {stderr}")
                }
            ));
            break 'collect;
        }
        if last_news.elapsed() > SILENCE_TIMEOUT {
            failure = Some(format!(
                "no telemetry for {} s (steps received per segment: {received:?})",
                SILENCE_TIMEOUT.as_secs()
            ));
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
        failure,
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
        },
    ))
}

/// Cores available to this process.
pub fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}
