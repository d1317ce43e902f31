//! `crawler bench lockstep`: communication steps per second of the lockstep scheme for
//! N = 1, 2, 4, 8, 16 segments, side by side in one run:
//!
//! - `distributed`: `crawler run`'s machinery (one process per segment, shared memory), timed
//!   from the start signal to the last telemetry report;
//! - `in_process`: the same scheme and segments in this process (`--method lockstep`);
//! - `bare_ipc`: the transport alone — a line of N processes exchanging a 64-byte message
//!   with their neighbours every step (no physics, no telemetry), with the same wait
//!   strategy.
//!
//! The chains are the travelling-wave coupling of `bench scaling`. The distributed runs
//! also give the latency of a neighbour update inside the running chain
//! ([`crate::run::neighbour_latency`]).

use std::path::Path;
use std::time::Instant;

use serde::Serialize;

use crate::run::{distributed, lockstep};

/// One chain size.
#[derive(Debug, Clone, Serialize)]
pub struct Point {
    /// Number of segments (processes).
    pub segments: usize,
    /// Communication steps of each run.
    pub steps: u64,
    /// `busy-poll` or `blocking`.
    pub wait_strategy: String,
    /// Steps per second, one process per segment.
    pub distributed_steps_per_s: f64,
    /// Steps per second, all segments in this process.
    pub in_process_steps_per_s: f64,
    /// Steps per second of the bare neighbour lockstep.
    pub bare_ipc_steps_per_s: f64,
    /// Distributed per-step cost over bare per-step cost.
    pub distributed_over_bare: f64,
    /// Median latency of a neighbour update inside the distributed chain, microseconds:
    /// from a source publishing its step-k boundary to the receiver holding all its
    /// step-k inputs (`None` for one segment).
    pub neighbour_latency_p50_us: Option<f64>,
    /// Its 99th percentile.
    pub neighbour_latency_p99_us: Option<f64>,
}

/// `p50 / p99` of a point's neighbour-update latency in microseconds, `-` without one.
pub fn latency_cell(p: &Point) -> String {
    match (p.neighbour_latency_p50_us, p.neighbour_latency_p99_us) {
        (Some(a), Some(b)) => format!("{a:.1} / {b:.1}"),
        _ => "-".into(),
    }
}

/// Run the bare line of `processes` participants for `steps` steps as child processes
/// (`exe baseline ...`); steps per second of the slowest.
pub fn bare_line(exe: &Path, processes: usize, steps: u64) -> anyhow::Result<f64> {
    Ok(segment::ipc::baseline::line_of_processes(exe, processes, steps)?.0)
}

/// Measure every size in `sizes` over `t_end` (steps = t_end / 0.01); every chain must
/// be a valid topology (sizes in `1..=MAX_SEGMENTS`, `t_end >= 0.01`).
pub fn run(exe: &Path, sizes: &[usize], t_end: f64) -> anyhow::Result<Vec<Point>> {
    let mut out = Vec::new();
    for &n in sizes {
        let topo = super::scaling::chain(n, Some(20000.0), t_end);
        let problems = topo.problems();
        anyhow::ensure!(
            problems.is_empty(),
            "bench lockstep: a chain of {n} segments over t_end {t_end}: {}",
            problems.join("; ")
        );
        let topo = topo.check()?;
        let steps = lockstep::specs(&topo)[0].steps();
        let start = Instant::now();
        let local = lockstep::simulate(&topo, false);
        let in_process = steps as f64 / start.elapsed().as_secs_f64();
        anyhow::ensure!(local.complete(), "in-process run failed: {:?}", local.stop);
        let (dist, info) = distributed::run(&topo, exe, &distributed::Options::metrics_only())?;
        anyhow::ensure!(dist.complete(), "distributed run failed: {:?}", dist.stop);
        let distributed_steps_per_s = steps as f64 / info.stepping_seconds;
        let bare = bare_line(exe, n, steps)?;
        out.push(Point {
            segments: n,
            steps,
            wait_strategy: info.wait_strategy,
            distributed_steps_per_s,
            in_process_steps_per_s: in_process,
            bare_ipc_steps_per_s: bare,
            distributed_over_bare: bare / distributed_steps_per_s,
            neighbour_latency_p50_us: info.neighbour_latency.as_ref().map(|l| l.p50_us),
            neighbour_latency_p99_us: info.neighbour_latency.as_ref().map(|l| l.p99_us),
        });
    }
    Ok(out)
}

/// The JSON object of `bench lockstep`: one point per chain size.
pub type Report = super::Points<Point>;

/// The measured points as one table.
pub fn rows(points: &[Point]) -> super::Table {
    let mut t = super::Table::new(&[
        "N",
        "steps",
        "waits",
        "distributed steps/s",
        "in-process steps/s",
        "bare transport steps/s",
        "distributed / bare cost",
        "neighbour update p50 / p99 (us)",
    ]);
    for p in points {
        t.row(vec![
            p.segments.to_string(),
            p.steps.to_string(),
            p.wait_strategy.clone(),
            format!("{:.0}", p.distributed_steps_per_s),
            format!("{:.0}", p.in_process_steps_per_s),
            format!("{:.0}", p.bare_ipc_steps_per_s),
            format!("{:.2}", p.distributed_over_bare),
            latency_cell(p),
        ]);
    }
    t
}

/// The terminal table.
pub fn table(points: &[Point]) -> String {
    rows(points).text()
}

/// The Markdown table (BENCHMARKS.md).
pub fn markdown(points: &[Point]) -> String {
    format!(
        "### Lockstep steps per second\n\n{}",
        rows(points).markdown()
    )
}
