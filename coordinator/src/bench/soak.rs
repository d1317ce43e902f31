//! `crawler bench soak`: a long distributed run of a chain of 8, watched from outside.
//!
//! The soak writes the bundled `chain8_direct` topology with `t_end = steps * h` (one
//! million communication steps by default) and a coarse `sample_every` (at most
//! [`TRAJECTORY_ROWS`] + 1 trajectory rows), starts `crawler run TOPOLOGY --out DIR --quiet`
//! as a child process and samples, every `sample_ms`, from /proc and /dev/shm:
//!
//! - for the coordinator and each of its segment processes (its children, found by the
//!   parent pid in `/proc/*/stat`): `VmRSS` and `VmHWM` of `/proc/<pid>/status` (KiB) and
//!   the number of entries of `/proc/<pid>/fd`;
//! - for the run: the number and total size of its files in /dev/shm (names start with
//!   `crawler.<run id>.`; the run id is read off the segments' `--config` path,
//!   `.../crawler-run-<run id>/segment-<i>.json`).
//!
//! The segment processes are looked for every 10 ms until all 8 are there (time `up`);
//! then sampling starts. Only samples of the stepping phase count: `up` to
//! `up + stepping_seconds` (the coordinator's time from the start signal to the last
//! telemetry report, read from the run's summary.json afterwards; stepping starts after
//! the segments connect, so this interval ends at or before the last step and the
//! segments' tear-down stays out, as do the coordinator's analysis and writing). The first
//! [`WARMUP_FRACTION`] of it (at least [`WARMUP_MIN_SECONDS`], at most half) is a warm-up
//! left out (connection, first allocations).
//! "Start" is the first sample after the warm-up, "end" the last one in the phase.
//! Progress at a sample is estimated from wall time: the measured rate
//! (`steps / stepping_seconds`) times the seconds since `up`; the RSS slope is the
//! least-squares line of RSS against it.
//!
//! The coordinator's memory grows by design with what it records: every switch event, a
//! period bin per period of segment 1, and the trajectory rows as their samples arrive
//! (nothing per communication step: the centre of mass at segment 1's switches is
//! interpolated as soon as the switch's interval is complete). [`Recording`] gives that
//! expected growth, computed from the run's own outputs, and the coordinator is judged on
//! its growth beyond it. The segment processes hold nothing that grows with the run.
//!
//! Every process's `RssShmem` also creeps up: a page of the run's shared-memory files
//! counts once the process first touches it, most likely the telemetry ring's deeper
//! slots, reached only when the coordinator falls behind for a moment (BENCHMARKS.md,
//! "Soak", has the measured sizes). That is
//! bounded by the run's /dev/shm files, whose number and size must not grow
//! (`shm_flat`), so the RSS verdict leaves it out:
//! `unexplained = ΔVmRSS - ΔRssShmem - expected` must stay within
//! `max(FLAT_KIB, FLAT_FRACTION * start)`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde::Serialize;

use segment::energy::Power;

use super::Machine;
use crate::analysis::{Bin, Event};
use crate::energy::Snapshot;
use crate::run::lockstep;
use crate::topology::{self, Topology};

/// The chain of the soak (its `[time]` table is replaced).
const CHAIN8: &str = include_str!("../../../topologies/chain8_direct.toml");

/// Segments of the soak chain.
pub const SEGMENTS: usize = 8;

/// Default number of communication steps.
pub const DEFAULT_STEPS: u64 = 1_000_000;

/// The recorded trajectory has at most this many rows after the initial one.
pub const TRAJECTORY_ROWS: f64 = 2000.0;

/// The first fraction of the stepping phase left out of start, end, max and slope (but
/// at least [`WARMUP_MIN_SECONDS`]).
pub const WARMUP_FRACTION: f64 = 0.05;

/// The shortest warm-up, seconds (the segments take up to a few tenths of a second to
/// connect on a loaded machine); never more than half the stepping phase.
pub const WARMUP_MIN_SECONDS: f64 = 1.0;

/// How long the segment processes may take to appear.
const SPAWN_TIMEOUT: Duration = Duration::from_secs(60);

/// RSS growth (start to end) a process may show and still count as flat: the larger of
/// this many KiB and [`FLAT_FRACTION`] of its start RSS.
pub const FLAT_KIB: f64 = 1024.0;

/// See [`FLAT_KIB`].
pub const FLAT_FRACTION: f64 = 0.02;

/// What one process showed over the measured window.
#[derive(Debug, Clone, Serialize)]
pub struct ProcessReport {
    /// `coordinator` or `segment <id>`.
    pub name: String,
    /// Process id.
    pub pid: u32,
    /// Samples in the measured window.
    pub samples: usize,
    /// VmRSS (KiB) at the first sample after the warm-up.
    pub rss_start_kib: u64,
    /// VmRSS (KiB) at the last sample of the stepping phase.
    pub rss_end_kib: u64,
    /// Largest VmRSS (KiB) in the window.
    pub rss_max_kib: u64,
    /// VmHWM (KiB, the kernel's peak RSS of the process so far) at its last sample, which
    /// for the coordinator may come after the stepping phase. The kernel's RSS counters
    /// are approximate: this can read a little below a VmRSS sampled earlier.
    pub rss_peak_kib: u64,
    /// VmRSS at start and end split as /proc does: `RssAnon` (heap, stacks), `RssFile`
    /// (mapped files: the binary, libraries) and `RssShmem` (touched shared memory: the
    /// the transport's data segments), KiB.
    pub rss_split_kib: RssSplit,
    /// Least-squares slope of VmRSS against the estimated progress, KiB per million steps.
    pub rss_slope_kib_per_million_steps: f64,
    /// Growth expected by design between start and end (the coordinator's recording;
    /// zero for segments), KiB.
    pub expected_growth_kib: f64,
    /// `RssShmem` end minus start: first touches of pages of the run's fixed-size
    /// shared-memory files, KiB.
    pub shmem_growth_kib: f64,
    /// `rss_end_kib - rss_start_kib - shmem_growth_kib - expected_growth_kib`.
    pub unexplained_growth_kib: f64,
    /// `unexplained_growth_kib <= max(FLAT_KIB, FLAT_FRACTION * rss_start_kib)` and
    /// `RssShmem` at the end no larger than the run's /dev/shm files.
    pub rss_flat: bool,
    /// Open file descriptors at start.
    pub fds_start: u64,
    /// Open file descriptors at end.
    pub fds_end: u64,
    /// Most open file descriptors in the window.
    pub fds_max: u64,
    /// `fds_end <= fds_start`.
    pub fds_flat: bool,
}

/// `[start, end]` of each part of VmRSS, KiB.
#[derive(Debug, Clone, Serialize)]
pub struct RssSplit {
    /// `RssAnon`.
    pub anon: [u64; 2],
    /// `RssFile`.
    pub file: [u64; 2],
    /// `RssShmem`.
    pub shmem: [u64; 2],
}

/// The run's files in /dev/shm over the window.
#[derive(Debug, Clone, Serialize)]
pub struct ShmReport {
    /// The file name prefix counted (`crawler.<run id>.`).
    pub prefix: String,
    /// Files at start.
    pub files_start: u64,
    /// Files at end.
    pub files_end: u64,
    /// Most files in the window.
    pub files_max: u64,
    /// Total size (bytes) at start.
    pub bytes_start: u64,
    /// Total size at end.
    pub bytes_end: u64,
    /// Largest total size in the window.
    pub bytes_max: u64,
    /// Files of the run left after `crawler run` exited.
    pub files_after_exit: u64,
}

/// What the coordinator records by design, and the memory it is expected to take.
#[derive(Debug, Clone, Serialize)]
pub struct Recording {
    /// Rows of trajectory.csv (header excluded).
    pub trajectory_rows: u64,
    /// Size of trajectory.csv, bytes.
    pub trajectory_bytes: u64,
    /// Rows of events.csv (switch events).
    pub events: u64,
    /// Size of events.csv, bytes.
    pub events_bytes: u64,
    /// Periods of segment 1 (its upward switches).
    pub periods: u64,
    /// Bytes of the coordinator's in-memory trajectory (grown as samples arrive).
    pub trajectory_memory_bytes: u64,
    /// Expected growth of the coordinator over the whole stepping phase, KiB: trajectory
    /// rows, events and period bins.
    pub expected_growth_kib: f64,
    /// The same per million steps.
    pub expected_growth_kib_per_million_steps: f64,
}

/// The soak's result.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// `soak`.
    pub bench: &'static str,
    /// The machine.
    pub machine: Machine,
    /// `/proc/loadavg` (1, 5, 15 minutes) before the run.
    pub load_average_start: [f64; 3],
    /// `/proc/loadavg` after the run.
    pub load_average_end: [f64; 3],
    /// The topology the soak's is derived from.
    pub topology: String,
    /// Segment processes.
    pub segments: usize,
    /// Communication steps.
    pub steps: u64,
    /// Communication step.
    pub h: f64,
    /// `steps * h`.
    pub t_end: f64,
    /// The trajectory's sampling interval.
    pub sample_every: f64,
    /// Milliseconds between samples.
    pub sample_ms: u64,
    /// Seconds after the segments appeared left out as warm-up.
    pub warmup_seconds: f64,
    /// Samples taken in all (every phase).
    pub samples_total: usize,
    /// Samples in the measured window.
    pub samples: usize,
    /// Seconds (since the spawn) of the first and last sample of the window.
    pub window_seconds: [f64; 2],
    /// Seconds from spawning `crawler run` to its exit.
    pub wall_seconds: f64,
    /// Seconds from the start signal to the last telemetry report (summary.json).
    pub stepping_seconds: f64,
    /// `steps / stepping_seconds`.
    pub steps_per_s: f64,
    /// `busy-poll` or `blocking`.
    pub wait_strategy: String,
    /// The run id.
    pub run_id: String,
    /// summary.json's `complete`.
    pub complete: bool,
    /// The coordinator first, then segments 1..=8.
    pub processes: Vec<ProcessReport>,
    /// The run's shared-memory files.
    pub shm: ShmReport,
    /// The coordinator's recording (expected growth).
    pub recording: Recording,
    /// Every process `rss_flat`.
    pub rss_flat: bool,
    /// Every process `fds_flat`.
    pub fds_flat: bool,
    /// The run's /dev/shm files neither more nor larger at the end than at the start, and
    /// none left after exit.
    pub shm_flat: bool,
    /// `--kill-every SECONDS`: a segment process killed this often (none: no kills).
    pub kill_every_seconds: Option<f64>,
    /// Segment processes killed.
    pub kills: u64,
    /// Restarts summary.json lists (fail-over).
    pub restarts: usize,
}

/// The soak topology: chain8_direct with `t_end = steps * h` and `sample_every` giving at
/// most [`TRAJECTORY_ROWS`] rows after the first (never below `h`). Returns its text and
/// the parsed topology.
pub fn topology(steps: u64) -> anyhow::Result<(String, Topology)> {
    anyhow::ensure!(steps >= 1, "a soak needs at least one step");
    let base = topology::parse(CHAIN8, "chain8_direct.toml")?;
    let h = base.time().h;
    let t_end = steps as f64 * h;
    let sample_every = (t_end / TRAJECTORY_ROWS).max(h);
    let time = format!("[time]\nt_end = {t_end:?}\nh = {h:?}\nsample_every = {sample_every:?}\n");
    let start = CHAIN8
        .find("[time]")
        .ok_or_else(|| anyhow::anyhow!("chain8_direct.toml has no [time] table"))?;
    let end = CHAIN8[start..]
        .find("\n[")
        .map_or(CHAIN8.len(), |e| start + e + 1);
    let text = format!(
        "# Written by `crawler bench soak`: chain8_direct.toml with its [time] table replaced.\n{}{time}\n{}",
        &CHAIN8[..start],
        &CHAIN8[end..]
    )
    .replace("name = \"chain8_direct\"", "name = \"soak\"");
    let topo = topology::parse(&text, "soak.toml")?;
    lockstep::check(&topo).map_err(|e| anyhow::anyhow!(e))?;
    let got = lockstep::specs(&topo)[0].steps();
    anyhow::ensure!(
        got == steps,
        "the soak topology has {got} steps, not {steps}"
    );
    Ok((text, topo))
}

/// One process at one sample.
#[derive(Debug, Clone, Copy)]
struct Proc {
    pid: u32,
    rss_kib: u64,
    hwm_kib: u64,
    /// `RssAnon`, `RssFile`, `RssShmem`.
    split: [u64; 3],
    fds: u64,
}

/// One sample of everything.
#[derive(Debug, Clone)]
struct Tick {
    /// Seconds since the spawn.
    t: f64,
    /// Coordinator, then segments 1..=N (`None`: not alive).
    procs: Vec<Option<Proc>>,
    shm_files: u64,
    shm_bytes: u64,
}

impl Tick {
    fn all_up(&self) -> bool {
        self.procs.iter().all(Option::is_some)
    }
}

/// Parent pid and state letter of `/proc/<pid>/stat`.
fn stat(pid: u32) -> Option<(u32, char)> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the parenthesised command name: state, ppid, ...
    let (_, rest) = s.rsplit_once(") ")?;
    let mut f = rest.split_whitespace();
    let state = f.next()?.chars().next()?;
    let ppid = f.next()?.parse().ok()?;
    Some((ppid, state))
}

/// Children of `pid` (scanning /proc/*/stat for the parent pid).
fn children(pid: u32) -> Vec<u32> {
    let mut out = Vec::new();
    let Ok(dir) = std::fs::read_dir("/proc") else {
        return out;
    };
    for e in dir.flatten() {
        let Ok(p) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        if stat(p).is_some_and(|(ppid, _)| ppid == pid) {
            out.push(p);
        }
    }
    out.sort_unstable();
    out
}

/// Segment id and run id of a segment process (see [`parse_segment_cmdline`]).
fn segment_of(pid: u32) -> Option<(usize, String)> {
    parse_segment_cmdline(&std::fs::read_to_string(format!("/proc/{pid}/cmdline")).ok()?)
}

/// Segment id and run id from a segment process's NUL-separated command line
/// (`crawler segment --config <tmp>/crawler-run-<run>/segment-<id>.json`).
fn parse_segment_cmdline(cmd: &str) -> Option<(usize, String)> {
    let mut args = cmd.split('\0');
    args.find(|a| *a == "--config")?;
    let path = Path::new(args.next()?);
    let id = path
        .file_name()?
        .to_str()?
        .strip_prefix("segment-")?
        .strip_suffix(".json")?
        .parse()
        .ok()?;
    let run = path
        .parent()?
        .file_name()?
        .to_str()?
        .strip_prefix("crawler-run-")?
        .to_string();
    Some((id, run))
}

/// RSS, peak RSS and open files of `pid` if it is alive and its parent is `parent`
/// (a zombie has no VmRSS).
fn sample(pid: u32, parent: Option<u32>) -> Option<Proc> {
    let (ppid, state) = stat(pid)?;
    if state == 'Z' || parent.is_some_and(|p| p != ppid) {
        return None;
    }
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let kib = |key: &str| -> Option<u64> {
        status
            .lines()
            .find_map(|l| l.strip_prefix(key))?
            .split_whitespace()
            .next()?
            .parse()
            .ok()
    };
    let fds = std::fs::read_dir(format!("/proc/{pid}/fd")).ok()?.count() as u64;
    Some(Proc {
        pid,
        rss_kib: kib("VmRSS:")?,
        hwm_kib: kib("VmHWM:")?,
        split: [
            kib("RssAnon:").unwrap_or(0),
            kib("RssFile:").unwrap_or(0),
            kib("RssShmem:").unwrap_or(0),
        ],
        fds,
    })
}

/// Number and total size of the files in /dev/shm whose names start with `prefix`.
fn shm_usage(prefix: &str) -> (u64, u64) {
    let (mut files, mut bytes) = (0, 0);
    if let Ok(dir) = std::fs::read_dir("/dev/shm") {
        for e in dir.flatten() {
            if e.file_name().to_string_lossy().starts_with(prefix) {
                files += 1;
                bytes += e.metadata().map_or(0, |m| m.len());
            }
        }
    }
    (files, bytes)
}

/// `/proc/loadavg`'s three averages.
fn load_average() -> [f64; 3] {
    let s = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let mut v = s.split_whitespace().map(|x| x.parse().unwrap_or(f64::NAN));
    [
        v.next().unwrap_or(f64::NAN),
        v.next().unwrap_or(f64::NAN),
        v.next().unwrap_or(f64::NAN),
    ]
}

/// Least-squares slope of `y` against `x` (0 when `x` does not vary).
fn slope(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let sxx: f64 = x.iter().map(|a| (a - mx) * (a - mx)).sum();
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    if sxx > 0.0 {
        sxy / sxx
    } else {
        0.0
    }
}

/// Kills and reaps the child if the soak stops early.
struct Guard(Child);

impl Drop for Guard {
    fn drop(&mut self) {
        if matches!(self.0.try_wait(), Ok(None)) {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

/// The soak's scratch directory, removed on drop.
struct Scratch(PathBuf);

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Run the soak: `exe run` of the chain over `steps` steps, sampled every `sample_ms`;
/// with `kill_every`, a segment process is killed (SIGKILL) every that many seconds of
/// the run (segments 1, 6, 3, 8, 5, 2, 7, 4 in turn) and fail-over respawns it: the
/// samples follow each segment's current process.
pub fn run(
    exe: &Path,
    steps: u64,
    sample_ms: u64,
    kill_every: Option<f64>,
) -> anyhow::Result<Report> {
    anyhow::ensure!(sample_ms >= 1, "--sample-ms must be at least 1");
    let (text, topo) = topology(steps)?;
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    let scratch =
        Scratch(std::env::temp_dir().join(format!("crawler-soak-{}-{nanos}", std::process::id())));
    let dir = &scratch.0;
    std::fs::create_dir_all(dir)?;
    let topo_path = dir.join("soak.toml");
    std::fs::write(&topo_path, &text)?;
    let out = dir.join("out");
    let stderr_path = dir.join("run.stderr");

    let load_average_start = load_average();
    let spawned = Instant::now();
    let mut child = Guard(
        Command::new(exe)
            .arg("run")
            .arg(&topo_path)
            .arg("--out")
            .arg(&out)
            .arg("--quiet")
            .stdin(Stdio::null())
            .stdout(std::fs::File::create(dir.join("run.stdout"))?)
            .stderr(std::fs::File::create(&stderr_path)?)
            .spawn()?,
    );
    let coordinator = child.0.id();
    let failed = |status| {
        anyhow::anyhow!(
            "crawler run exited with {status}: {}",
            std::fs::read_to_string(&stderr_path)
                .unwrap_or_default()
                .trim()
        )
    };

    // Wait (polling every 10 ms) for all segment processes; learn the run id.
    let (pids, run_id) = loop {
        if let Some(status) = child.0.try_wait()? {
            return Err(failed(status));
        }
        let mut found: Vec<(usize, String, u32)> = children(coordinator)
            .into_iter()
            .filter_map(|p| segment_of(p).map(|(id, run)| (id, run, p)))
            .collect();
        if found.len() == SEGMENTS {
            found.sort();
            anyhow::ensure!(
                found.iter().enumerate().all(|(k, f)| f.0 == k + 1),
                "unexpected segment ids {:?}",
                found.iter().map(|f| f.0).collect::<Vec<_>>()
            );
            let run = found[0].1.clone();
            anyhow::ensure!(
                found.iter().all(|f| f.1 == run),
                "the segment processes belong to different runs"
            );
            break (found.into_iter().map(|f| f.2).collect::<Vec<u32>>(), run);
        }
        anyhow::ensure!(
            spawned.elapsed() < SPAWN_TIMEOUT,
            "the {SEGMENTS} segment processes did not appear within {} s ({} found)",
            SPAWN_TIMEOUT.as_secs(),
            found.len()
        );
        std::thread::sleep(Duration::from_millis(10));
    };
    let up = spawned.elapsed().as_secs_f64();
    let prefix = segment::ipc::names::file_prefix(&segment::ipc::RunId::new(&run_id)?);

    // Sample every `sample_ms` until the coordinator exits.
    let period = Duration::from_millis(sample_ms);
    let mut ticks: Vec<Tick> = Vec::new();
    let mut peak = [0u64; SEGMENTS + 1];
    let mut pids = pids;
    let (mut kills, mut next_kill) = (0u64, kill_every.map(|k| up + k));
    let status = loop {
        let t = spawned.elapsed().as_secs_f64();
        if kill_every.is_some() {
            // Follow every segment to its current process (respawned ones change pid).
            for p in children(coordinator) {
                if let Some((id, run)) = segment_of(p) {
                    if run == run_id
                        && (1..=SEGMENTS).contains(&id)
                        && sample(p, Some(coordinator)).is_some()
                    {
                        pids[id - 1] = p;
                    }
                }
            }
        }
        if let (Some(every), Some(at)) = (kill_every, next_kill) {
            if t >= at {
                let victim = (kills as usize * 5) % SEGMENTS;
                // SAFETY: kill(2) with a pid of this run's segment process.
                unsafe {
                    libc::kill(pids[victim] as i32, libc::SIGKILL);
                }
                kills += 1;
                next_kill = Some(at + every);
            }
        }
        let mut procs = vec![sample(coordinator, None)];
        procs.extend(pids.iter().map(|&p| sample(p, Some(coordinator))));
        for (pk, p) in peak.iter_mut().zip(&procs) {
            if let Some(p) = p {
                *pk = p.hwm_kib;
            }
        }
        let (shm_files, shm_bytes) = shm_usage(&prefix);
        ticks.push(Tick {
            t,
            procs,
            shm_files,
            shm_bytes,
        });
        let next = spawned + Duration::from_secs_f64(t) + period;
        let status = loop {
            if let Some(s) = child.0.try_wait()? {
                break Some(s);
            }
            let now = Instant::now();
            if now >= next {
                break None;
            }
            std::thread::sleep((next - now).min(Duration::from_millis(20)));
        };
        if let Some(s) = status {
            break s;
        }
    };
    let wall_seconds = spawned.elapsed().as_secs_f64();
    let load_average_end = load_average();
    if !status.success() {
        return Err(failed(status));
    }
    let (files_after_exit, _) = shm_usage(&prefix);

    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json"))?)?;
    let stepping_seconds = summary["distributed"]["stepping_seconds"]
        .as_f64()
        .ok_or_else(|| anyhow::anyhow!("summary.json has no distributed.stepping_seconds"))?;
    let wait_strategy = summary["distributed"]["wait_strategy"]
        .as_str()
        .unwrap_or("?")
        .to_string();
    anyhow::ensure!(
        summary["distributed"]["run_id"].as_str() == Some(run_id.as_str()),
        "summary.json names another run than the segments' config path ({run_id})"
    );
    let complete = summary["complete"].as_bool().unwrap_or(false);
    let restarts = summary["distributed"]["restarts"]
        .as_array()
        .map_or(0, Vec::len);
    let recording = recording(&out, &topo, steps)?;
    let rate = steps as f64 / stepping_seconds;

    // The window: the stepping phase after the warm-up, every segment alive. Stepping
    // starts after the segments connect, a little after they appear (`up`), so
    // `up + stepping_seconds` is at or before the last step, and the segments' tear-down
    // after it (ports closed, then exit) stays out.
    let warmup_seconds = (WARMUP_FRACTION * stepping_seconds)
        .max(WARMUP_MIN_SECONDS)
        .min(0.5 * stepping_seconds);
    let (from, to) = (up + warmup_seconds, up + stepping_seconds);
    let window: Vec<&Tick> = ticks
        .iter()
        .filter(|t| t.all_up() && from <= t.t && t.t <= to)
        .collect();
    anyhow::ensure!(
        window.len() >= 2,
        "only {} sample(s) in the stepping phase after the warm-up: use more --steps or a shorter --sample-ms",
        window.len()
    );
    let progress: Vec<f64> = window
        .iter()
        .map(|t| (rate * (t.t - up)).clamp(0.0, steps as f64) / 1e6)
        .collect();
    let (s0, s1) = (progress[0], progress[progress.len() - 1]);
    let coordinator_expected = recording.expected_growth_kib_per_million_steps * (s1 - s0);

    let processes: Vec<ProcessReport> = (0..=SEGMENTS)
        .map(|k| {
            let all: Vec<(f64, Proc)> = window
                .iter()
                .zip(&progress)
                .map(|(t, &x)| (x, t.procs[k].expect("all up")))
                .collect();
            // With kills, a segment's samples come from several processes: judge the last
            // one over its own life.
            let last = all[all.len() - 1].1.pid;
            let (progress, p): (Vec<f64>, Vec<Proc>) =
                all.into_iter().filter(|(_, q)| q.pid == last).unzip();
            let (a, b) = (p[0], p[p.len() - 1]);
            let rss: Vec<f64> = p.iter().map(|p| p.rss_kib as f64).collect();
            let expected = if k == 0 { coordinator_expected } else { 0.0 };
            let shmem = b.split[2] as f64 - a.split[2] as f64;
            let unexplained = b.rss_kib as f64 - a.rss_kib as f64 - shmem - expected;
            let shm_bound = window.iter().map(|t| t.shm_bytes).max().unwrap_or(0) / 1024;
            ProcessReport {
                name: if k == 0 {
                    "coordinator".into()
                } else {
                    format!("segment {k}")
                },
                pid: last,
                samples: p.len(),
                rss_start_kib: a.rss_kib,
                rss_end_kib: b.rss_kib,
                rss_max_kib: p.iter().map(|p| p.rss_kib).max().unwrap_or(0),
                rss_peak_kib: peak[k],
                rss_split_kib: RssSplit {
                    anon: [a.split[0], b.split[0]],
                    file: [a.split[1], b.split[1]],
                    shmem: [a.split[2], b.split[2]],
                },
                rss_slope_kib_per_million_steps: slope(&progress, &rss),
                expected_growth_kib: expected,
                shmem_growth_kib: shmem,
                unexplained_growth_kib: unexplained,
                rss_flat: unexplained <= FLAT_KIB.max(FLAT_FRACTION * a.rss_kib as f64)
                    && b.split[2] <= shm_bound,
                fds_start: a.fds,
                fds_end: b.fds,
                fds_max: p.iter().map(|p| p.fds).max().unwrap_or(0),
                fds_flat: if kill_every.is_some() {
                    // Respawns open and close files now and then (configs, checkpoints,
                    // stderr): no growth means the second half of the life holds no more
                    // open files, by median, than the first.
                    let median = |v: &[Proc]| {
                        let mut f: Vec<u64> = v.iter().map(|q| q.fds).collect();
                        f.sort_unstable();
                        f.get(f.len() / 2).copied().unwrap_or(0)
                    };
                    let (first, second) = p.split_at(p.len() / 2);
                    first.is_empty() || median(second) <= median(first)
                } else {
                    b.fds <= a.fds
                },
            }
        })
        .collect();
    let (w0, w1) = (window[0], window[window.len() - 1]);
    let shm = ShmReport {
        prefix,
        files_start: w0.shm_files,
        files_end: w1.shm_files,
        files_max: window.iter().map(|t| t.shm_files).max().unwrap_or(0),
        bytes_start: w0.shm_bytes,
        bytes_end: w1.shm_bytes,
        bytes_max: window.iter().map(|t| t.shm_bytes).max().unwrap_or(0),
        files_after_exit,
    };
    let shm_flat = if kill_every.is_some() {
        // A killed process's files stay until its respawn cleans them up, so the count
        // goes up and down with the kills: no growth means the second half of the window
        // never holds more than the first.
        let half = window.len() / 2;
        let most = |ts: &[&Tick], f: fn(&Tick) -> u64| ts.iter().map(|t| f(t)).max().unwrap_or(0);
        let (first, second) = window.split_at(half.max(1));
        most(second, |t| t.shm_files) <= most(first, |t| t.shm_files)
            && most(second, |t| t.shm_bytes) <= most(first, |t| t.shm_bytes)
            && shm.files_after_exit == 0
    } else {
        shm.files_end <= shm.files_start
            && shm.bytes_end <= shm.bytes_start
            && shm.files_after_exit == 0
    };
    Ok(Report {
        bench: "soak",
        machine: Machine::here(),
        load_average_start,
        load_average_end,
        topology: "chain8_direct".into(),
        segments: SEGMENTS,
        steps,
        h: topo.time().h,
        t_end: topo.time().t_end,
        sample_every: topo.time().sample_every,
        sample_ms,
        warmup_seconds,
        samples_total: ticks.len(),
        samples: window.len(),
        window_seconds: [w0.t, w1.t],
        wall_seconds,
        stepping_seconds,
        steps_per_s: rate,
        wait_strategy,
        run_id,
        complete,
        rss_flat: processes.iter().all(|p| p.rss_flat),
        fds_flat: processes.iter().all(|p| p.fds_flat),
        processes,
        shm,
        shm_flat,
        recording,
        kill_every_seconds: kill_every,
        kills,
        restarts,
    })
}

/// Lines of a file after its header, and its size.
fn rows(path: &Path) -> anyhow::Result<(u64, u64)> {
    let text = std::fs::read_to_string(path)?;
    Ok((
        text.lines().count().saturating_sub(1) as u64,
        text.len() as u64,
    ))
}

/// What the coordinator recorded (from the run's files) and the memory growth that
/// implies: the trajectory rows (doubles), per switch one [`Event`], per period of
/// segment 1 one `(t, k)`, one `x_com`, one [`Bin`] with its two heap vectors and one
/// energy [`Snapshot`] with its vector of N power terms (heap vectors counted with 16
/// bytes of allocator overhead each).
fn recording(out: &Path, topo: &Topology, steps: u64) -> anyhow::Result<Recording> {
    let (trajectory_rows, trajectory_bytes) = rows(&out.join("trajectory.csv"))?;
    let events_text = std::fs::read_to_string(out.join("events.csv"))?;
    let events = events_text.lines().count().saturating_sub(1) as u64;
    let periods = events_text
        .lines()
        .skip(1)
        .filter(|l| l.starts_with("1,") && l.ends_with(",up"))
        .count() as u64;
    let n = topo.segments();
    let columns = 1 + 2 * (n + 1) + n;
    let rows_alloc =
        (topo.time().t_end / topo.time().sample_every * (1.0 + 1e-12)).floor() as u64 + 1;
    let bin = std::mem::size_of::<Bin>() + 2 * (8 * n + 16);
    let snapshot = std::mem::size_of::<Option<Snapshot>>() + n * std::mem::size_of::<Power>() + 16;
    let bytes = (rows_alloc * columns as u64 * 8) as f64
        + events as f64 * std::mem::size_of::<Event>() as f64
        + periods as f64 * (std::mem::size_of::<(f64, u64)>() + 16 + bin + snapshot) as f64;
    let kib = bytes / 1024.0;
    Ok(Recording {
        trajectory_rows,
        trajectory_bytes,
        events,
        events_bytes: events_text.len() as u64,
        periods,
        trajectory_memory_bytes: rows_alloc * columns as u64 * 8,
        expected_growth_kib: kib,
        expected_growth_kib_per_million_steps: kib * 1e6 / steps as f64,
    })
}

/// The human-readable report.
pub fn table(r: &Report) -> String {
    let mut s = String::new();
    let la = |l: [f64; 3]| format!("{:.2} {:.2} {:.2}", l[0], l[1], l[2]);
    let _ = writeln!(
        s,
        "soak: {} ({} segment processes), {} steps of h = {} (t_end = {}), trajectory every {} ({} rows)",
        r.topology, r.segments, r.steps, r.h, r.t_end, r.sample_every, r.recording.trajectory_rows
    );
    let _ = writeln!(
        s,
        "{} ({} cores); load average {} before, {} after",
        r.machine.cpu,
        r.machine.cores,
        la(r.load_average_start),
        la(r.load_average_end)
    );
    let _ = writeln!(
        s,
        "wall {:.1} s, stepping {:.1} s, {:.0} steps/s, {} waits, run {}{}",
        r.wall_seconds,
        r.stepping_seconds,
        r.steps_per_s,
        r.wait_strategy,
        r.run_id,
        if r.complete { "" } else { " (INCOMPLETE)" }
    );
    if let Some(every) = r.kill_every_seconds {
        let _ = writeln!(
            s,
            "a segment process killed every {every} s: {} kills, {} restarts (fail-over)",
            r.kills, r.restarts
        );
    }
    let _ = writeln!(
        s,
        "sampled every {} ms: {} samples, {} in the window {:.1}-{:.1} s after the spawn (stepping phase after a {:.1} s warm-up)\n",
        r.sample_ms,
        r.samples_total,
        r.samples,
        r.window_seconds[0],
        r.window_seconds[1],
        r.warmup_seconds
    );
    let _ = writeln!(
        s,
        "{:<12} {:>7} {:>9} {:>9} {:>9} {:>9} {:>10} {:>8} {:>8} {:>8} {:>8}  {:>11}",
        "process",
        "pid",
        "RSS start",
        "RSS end",
        "RSS max",
        "peak",
        "KiB/Msteps",
        "anon +",
        "shmem +",
        "expected",
        "unexpl.",
        "fds s/e/max"
    );
    for p in &r.processes {
        let _ = writeln!(
            s,
            "{:<12} {:>7} {:>9} {:>9} {:>9} {:>9} {:>10.0} {:>8} {:>8.0} {:>8.0} {:>8.0}  {:>11}{}",
            p.name,
            p.pid,
            p.rss_start_kib,
            p.rss_end_kib,
            p.rss_max_kib,
            p.rss_peak_kib,
            p.rss_slope_kib_per_million_steps,
            p.rss_split_kib.anon[1] as i64 - p.rss_split_kib.anon[0] as i64,
            p.shmem_growth_kib,
            p.expected_growth_kib,
            p.unexplained_growth_kib,
            format!("{}/{}/{}", p.fds_start, p.fds_end, p.fds_max),
            match (p.rss_flat, p.fds_flat) {
                (true, true) => "",
                (false, true) => "  RSS GROWS",
                (true, false) => "  FDS GROW",
                (false, false) => "  RSS AND FDS GROW",
            }
        );
    }
    let _ = writeln!(
        s,
        "(KiB; `peak` is VmHWM; `anon +`, `shmem +`: growth of RssAnon and RssShmem, start to end)\n"
    );
    let m = &r.shm;
    let _ = writeln!(
        s,
        "/dev/shm/{}*: {} -> {} files (max {}), {} -> {} bytes (max {}); {} left after exit",
        m.prefix,
        m.files_start,
        m.files_end,
        m.files_max,
        m.bytes_start,
        m.bytes_end,
        m.bytes_max,
        m.files_after_exit
    );
    let c = &r.recording;
    let _ = writeln!(
        s,
        "coordinator recording (grows by design): {} trajectory rows ({} KiB), {} events, \
         {} periods: {:.0} KiB over the run ({:.0} KiB per million steps); outputs {} + {} bytes",
        c.trajectory_rows,
        c.trajectory_memory_bytes / 1024,
        c.events,
        c.periods,
        c.expected_growth_kib,
        c.expected_growth_kib_per_million_steps,
        c.trajectory_bytes,
        c.events_bytes
    );
    let _ = writeln!(
        s,
        "flat: unexplained = RSS growth - shmem growth - expected <= max({} KiB, {}% of start) \
         (shmem: first touches of the run's fixed-size shared memory); fds and shm files: no growth",
        FLAT_KIB,
        FLAT_FRACTION * 100.0
    );
    let _ = writeln!(
        s,
        "rss_flat {}, fds_flat {}, shm_flat {}",
        r.rss_flat, r.fds_flat, r.shm_flat
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_soak_topology_has_the_steps_and_few_rows() {
        for steps in [1, 300, 20_000, 1_000_000] {
            let (_, t) = topology(steps).unwrap();
            assert_eq!(t.segments(), SEGMENTS);
            assert_eq!(t.edges().len(), 14);
            assert_eq!(lockstep::specs(&t)[0].steps(), steps);
            assert!(t.time().t_end / t.time().sample_every <= TRAJECTORY_ROWS * (1.0 + 1e-12));
            assert!(t.time().sample_every >= t.time().h);
        }
        assert_eq!(topology(1_000_000).unwrap().1.time().sample_every, 5.0);
    }

    #[test]
    fn slope_of_a_line() {
        let x = [0.0, 1.0, 2.0, 3.0];
        let y = [1.0, 3.0, 5.0, 7.0];
        assert!((slope(&x, &y) - 2.0).abs() < 1e-12);
        assert_eq!(slope(&[1.0, 1.0], &[1.0, 2.0]), 0.0);
    }

    #[test]
    fn segment_ids_come_from_the_config_path() {
        let cmd = "/x/crawler\0segment\0--config\0/tmp/crawler-run-7e5b-62_0/segment-12.json\0";
        assert_eq!(
            parse_segment_cmdline(cmd),
            Some((12, "7e5b-62_0".to_string()))
        );
        assert_eq!(parse_segment_cmdline("/x/crawler\0run\0a.toml\0"), None);
        // This process is sampled, and it is no segment.
        assert_eq!(segment_of(std::process::id()), None);
        assert!(sample(std::process::id(), None).is_some_and(|p| p.rss_kib > 0 && p.fds > 0));
    }
}
