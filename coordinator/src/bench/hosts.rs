//! `crawler bench hosts` (cargo feature `hosts`): the same run on one host and on two,
//! side by side in one invocation. The second "host" is a `crawler host` agent this
//! benchmark starts on a free loopback port: a machine of its own would not share the
//! cores, so on a small machine this measures the link's cost plus the agent's share of
//! the cores.
//!
//! For each chain, the second half of its segments runs on the agent. Reported: the
//! median wall time of whole runs (start-up included) and the stepping rounds per second
//! of each, their ratio, the neighbour-update latency of each (the two-host figure mixes
//! updates within a host and across), and the extra cost per round across the link:
//! (stepping time on two hosts - on one) / rounds.
//!
//! With `--pin` each host gets a core of its own, as separate machines would have: the
//! agent (and the segments it spawns) on one core, this process (its segments, relay and
//! zenoh threads, and the whole one-host run) on another. The one-host run then has one
//! core, as each of the two hosts has.

use std::io::{BufRead as _, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Instant;

use serde::Serialize;

use crate::hosts::{HostSpec, HostsFile};
use crate::remote::{Hosted, Remote};
use crate::run::distributed::{self, DistributedInfo};
use crate::topology::Topology;

/// One chain, on one host and on two.
#[derive(Debug, Clone, Serialize)]
pub struct Point {
    /// The topology.
    pub topology: String,
    /// Its segments.
    pub segments: usize,
    /// The segments on the second host.
    pub remote_segments: Vec<usize>,
    /// Integrated time.
    pub t_end: f64,
    /// Rounds per segment (`coupling.rounds`).
    pub rounds: u64,
    /// Whole runs timed per placement.
    pub repeats: usize,
    /// Median wall seconds of the whole run, one host.
    pub one_host_seconds: f64,
    /// The same, two hosts.
    pub two_host_seconds: f64,
    /// `two_host_seconds / one_host_seconds`.
    pub ratio: f64,
    /// Rounds per second while stepping (start signal to last report), one host.
    pub one_host_rounds_per_s: f64,
    /// The same, two hosts.
    pub two_host_rounds_per_s: f64,
    /// Extra microseconds per round on two hosts: (stepping time two hosts - one) / rounds.
    pub extra_us_per_round: f64,
    /// Median seconds of a whole run outside its stepping (wall - `stepping_seconds`:
    /// connecting to the agents, launching, the start barrier, the tear-down), one host.
    pub one_host_outside_seconds: f64,
    /// The same, two hosts.
    pub two_host_outside_seconds: f64,
    /// Median neighbour-update latency, one host (microseconds).
    pub one_host_latency_p50_us: Option<f64>,
    /// The same, two hosts.
    pub two_host_latency_p50_us: Option<f64>,
    /// Whether every two-host run gave the one-host run's gait, bit for bit.
    pub identical: bool,
    /// The cores of `--pin` (this process's, the agent's), or `None`.
    pub pinned: Option<(usize, usize)>,
    /// The zenoh config of both hosts' sessions (`--zenoh-config`), or `None`: zenoh's
    /// defaults with the project's settings.
    pub zenoh_config: Option<String>,
    /// The CPU latency both hosts asked the kernel for (`--cpu-latency`, microseconds;
    /// one request of the machine's, held through the one-host runs too), or `None`.
    pub cpu_latency_us: Option<u32>,
}

/// A `crawler host` child on a free loopback port, killed on drop.
struct Agent {
    endpoint: String,
    child: Child,
}

impl Agent {
    /// On `core` alone, if given (its children inherit it).
    fn start(
        exe: &Path,
        name: &str,
        core: Option<usize>,
        zenoh_config: Option<&Path>,
        cpu_latency: Option<u32>,
    ) -> anyhow::Result<Agent> {
        let port = std::net::TcpListener::bind("127.0.0.1:0")?
            .local_addr()?
            .port();
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let mut command = Command::new(exe);
        command
            .args(["host", "--listen", &endpoint, "--name", name])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::null());
        if let Some(file) = zenoh_config {
            command.arg("--zenoh-config").arg(file);
        }
        if let Some(us) = cpu_latency {
            command.arg("--cpu-latency").arg(us.to_string());
        }
        if let Some(core) = core {
            use std::os::unix::process::CommandExt as _;
            // SAFETY: between fork and exec only sched_setaffinity(2) runs, which is
            // async-signal-safe.
            unsafe {
                command.pre_exec(move || pin_to(core));
            }
        }
        let mut child = command.spawn()?;
        let mut line = String::new();
        if let Some(out) = child.stdout.take() {
            BufReader::new(out).read_line(&mut line)?;
        }
        anyhow::ensure!(
            line.contains("listening"),
            "the agent did not start: {line:?}"
        );
        Ok(Agent { endpoint, child })
    }
}

impl Drop for Agent {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The cores this process may run on (sched_getaffinity(2)), in order.
pub fn allowed_cores() -> std::io::Result<Vec<usize>> {
    // SAFETY: a zeroed cpu_set_t is a valid empty set; sched_getaffinity writes at most
    // its size.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Err(std::io::Error::last_os_error());
        }
        Ok((0..libc::CPU_SETSIZE as usize)
            .filter(|&c| libc::CPU_ISSET(c, &set))
            .collect())
    }
}

/// Run the calling thread (and what it spawns from now on) on `core` alone.
fn pin_to(core: usize) -> std::io::Result<()> {
    set_affinity(&[core])
}

fn set_affinity(cores: &[usize]) -> std::io::Result<()> {
    // SAFETY: as in `allowed_cores`; CPU_SET is given core numbers below CPU_SETSIZE.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        for &c in cores {
            libc::CPU_SET(c, &mut set);
        }
        if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    Ok(())
}

/// Puts the calling thread's cores back when dropped.
struct Pinned(Vec<usize>);

impl Drop for Pinned {
    fn drop(&mut self) {
        let _ = set_affinity(&self.0);
    }
}

/// Measure each topology (at `t_end`) `repeats` times on one host and on two; with
/// `cores` (this process's, the agent's) each host on its core alone; with `zenoh_config`
/// both hosts' zenoh sessions on that config; with `cpu` (`--cpu-latency`) that CPU latency
/// requested of the kernel by both hosts, for every run.
pub fn run(
    exe: &Path,
    topologies: &[Topology],
    t_end: f64,
    repeats: usize,
    cores: Option<(usize, usize)>,
    zenoh_config: Option<&Path>,
    cpu: crate::cpu_latency::Args,
) -> anyhow::Result<Vec<Point>> {
    let cpu_latency = cpu.cpu_latency;
    let agent = Agent::start(
        exe,
        "bench-b",
        cores.map(|c| c.1),
        zenoh_config,
        cpu_latency,
    )?;
    // The agent asks only while it runs segments; this process for the whole benchmark,
    // so that the one-host runs have it too.
    let _cpu_latency = cpu.request().map_err(anyhow::Error::msg)?;
    // This thread runs every timed run: its segments, its relay and zenoh's threads (made
    // by the first multi-host run) inherit its core.
    let _restore = match cores {
        Some((own, _)) => {
            let before = allowed_cores()?;
            pin_to(own)?;
            Some(Pinned(before))
        }
        None => None,
    };
    let mut out = Vec::new();
    for base in topologies {
        let t = base.modify(|d| d.time.t_end = t_end)?;
        let n = t.segments();
        let remote: Vec<usize> = (n / 2 + 1..=n).collect();
        let hosts = HostsFile {
            source: "bench hosts".into(),
            hosts: vec![HostSpec {
                name: "bench-b".into(),
                connect: agent.endpoint.clone(),
                segments: remote.clone(),
                connect_at: None,
            }],
            zenoh_config: zenoh_config.map(Path::to_path_buf),
        };
        let opts = distributed::Options::metrics_only();
        let timed = |placed: bool| -> anyhow::Result<(f64, DistributedInfo, String, u64)> {
            let start = Instant::now();
            let (r, info) = if placed {
                let remote = Remote::connect(&hosts)?;
                let placed = distributed::run_placed(
                    &t,
                    exe,
                    &opts,
                    Box::new(Hosted::new(hosts.clone(), remote)),
                );
                crate::remote::sessions_closed();
                placed?
            } else {
                distributed::run(&t, exe, &opts)?
            };
            let wall = start.elapsed().as_secs_f64();
            anyhow::ensure!(
                r.stop.is_none(),
                "{}: the run stopped: {:?}",
                t.name(),
                r.stop
            );
            let gait = format!("{:?}", super::schemes::Gait::of(&r));
            let rounds = r.coupling.as_ref().map_or(0, |c| c.rounds);
            Ok((wall, info, gait, rounds))
        };
        let mut one = Vec::new();
        let mut two = Vec::new();
        for _ in 0..repeats {
            one.push(timed(false)?);
            two.push(timed(true)?);
        }
        let rounds = one[0].3;
        let wall = |v: &[(f64, DistributedInfo, String, u64)]| {
            super::median(&v.iter().map(|x| x.0).collect::<Vec<_>>())
        };
        let stepping = |v: &[(f64, DistributedInfo, String, u64)]| {
            super::median(&v.iter().map(|x| x.1.stepping_seconds).collect::<Vec<_>>())
        };
        let latency = |v: &[(f64, DistributedInfo, String, u64)]| {
            let xs: Vec<f64> = v
                .iter()
                .filter_map(|x| x.1.neighbour_latency.as_ref().map(|l| l.p50_us))
                .collect();
            (!xs.is_empty()).then(|| super::median(&xs))
        };
        let (s1, s2) = (stepping(&one), stepping(&two));
        let outside = |v: &[(f64, DistributedInfo, String, u64)]| {
            super::median(
                &v.iter()
                    .map(|x| x.0 - x.1.stepping_seconds)
                    .collect::<Vec<_>>(),
            )
        };
        out.push(Point {
            topology: t.name().clone(),
            segments: n,
            remote_segments: remote,
            t_end,
            rounds,
            repeats,
            one_host_seconds: wall(&one),
            two_host_seconds: wall(&two),
            ratio: wall(&two) / wall(&one),
            one_host_rounds_per_s: rounds as f64 / s1,
            two_host_rounds_per_s: rounds as f64 / s2,
            extra_us_per_round: (s2 - s1) / rounds.max(1) as f64 * 1e6,
            one_host_outside_seconds: outside(&one),
            two_host_outside_seconds: outside(&two),
            one_host_latency_p50_us: latency(&one),
            two_host_latency_p50_us: latency(&two),
            identical: two.iter().all(|x| x.2 == one[0].2 && x.3 == rounds),
            pinned: cores,
            zenoh_config: zenoh_config.map(|p| p.display().to_string()),
            cpu_latency_us: cpu_latency,
        });
    }
    Ok(out)
}

/// The JSON object of `bench hosts`.
pub type Report = super::Points<Point>;

fn rows(points: &[Point]) -> super::Table {
    let mut t = super::Table::new(&[
        "topology",
        "on host 2",
        "rounds",
        "one host s",
        "two hosts s",
        "ratio",
        "rounds/s one / two",
        "extra us per round",
        "outside stepping s one / two",
        "neighbour p50 us one / two",
        "same gait",
    ]);
    let us = |x: Option<f64>| x.map_or("-".into(), |v| format!("{v:.1}"));
    for p in points {
        t.row(vec![
            p.topology.clone(),
            format!("{:?}", p.remote_segments),
            p.rounds.to_string(),
            format!("{:.3}", p.one_host_seconds),
            format!("{:.3}", p.two_host_seconds),
            format!("{:.2}", p.ratio),
            format!(
                "{:.0} / {:.0}",
                p.one_host_rounds_per_s, p.two_host_rounds_per_s
            ),
            format!("{:.1}", p.extra_us_per_round),
            format!(
                "{:.3} / {:.3}",
                p.one_host_outside_seconds, p.two_host_outside_seconds
            ),
            format!(
                "{} / {}",
                us(p.one_host_latency_p50_us),
                us(p.two_host_latency_p50_us)
            ),
            if p.identical { "yes" } else { "NO" }.into(),
        ]);
    }
    t
}

/// The terminal table.
pub fn table(points: &[Point]) -> String {
    let mut text = rows(points).text();
    if let Some((own, agent)) = points.first().and_then(|p| p.pinned) {
        text.push_str(&format!(
            "each host on a core of its own: this process and the one-host run on core {own}, the agent on core {agent}\n"
        ));
    }
    if let Some(file) = points.first().and_then(|p| p.zenoh_config.as_deref()) {
        text.push_str(&format!("both hosts' zenoh sessions on {file}\n"));
    }
    if let Some(us) = points.first().and_then(|p| p.cpu_latency_us) {
        text.push_str(&format!(
            "CPU latency of at most {us} us requested of the kernel (--cpu-latency) for every run\n"
        ));
    }
    text
}
