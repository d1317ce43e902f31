//! `crawler host --listen ENDPOINT [--name NAME]`: the agent a user starts on every machine
//! of a multi-host run (by hand, over ssh, or as a systemd service).
//!
//! The agent listens on its endpoint (loopback unless told otherwise) and answers four
//! queries under `crawler/host/<name>/`: `hello` (who it is, whether it is busy), `start`
//! (a run's segment configs: it starts their relay and processes), `respawn` (fail-over:
//! one segment again, from a checkpoint the coordinator kept) and `stop`. It runs one
//! run at a time and refuses another coordinator's while one is active; a stop for a run
//! it does not run is refused too. While a run is active it publishes its status every
//! [`STATUS_PERIOD`], and it ends the run by itself (kills its segments, removes the run's
//! files) when the coordinator's heartbeat stops for [`LEASE`].

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use zenoh::query::Query;
use zenoh::Wait as _;

use segment::exchange::RunId;
use segment::ipc::relay::{self, Relay};

use super::placement::agent_run_dir;
use super::protocol::{Exited, Hello, Reply, RespawnRequest, StartRequest, Status, StopRequest};
use super::{agent_key, heartbeat_key, status_key, zenoh_config, Barrier, Role};
use super::{LEASE, STATUS_PERIOD};
use crate::launch::Children;

/// Where an agent listens unless told otherwise.
pub const DEFAULT_LISTEN: &str = "tcp/127.0.0.1:7447";

/// One run's part on this host.
struct Active {
    run: RunId,
    request: StartRequest,
    children: Children,
    relay: Relay,
    barrier: Option<Barrier>,
    synced: bool,
    status: zenoh::pubsub::Publisher<'static>,
    last_status: Instant,
    /// What the last status said in short (segments exited, synced): a change is
    /// published at once, not at the next period, so the coordinator does not wait for
    /// it at the start barrier or at the end of the run.
    published: (usize, bool),
    coordinator_seen: Arc<Mutex<Instant>>,
    _heartbeat: zenoh::pubsub::Subscriber<()>,
    error: Option<String>,
    dir: PathBuf,
    /// `--cpu-latency`, held while the run is active.
    _cpu_latency: Option<crate::cpu_latency::CpuLatency>,
}

/// Every agent of host `name` on this machine holds a shared lock on one file for its
/// lifetime: an agent that starts and gets the lock exclusively is the only one, so the
/// runs left in the host's domains are dead ones, which it may sweep. Another agent of the
/// same name (two on one machine, as the tests have) may be running or starting a run
/// whose nodes do not all exist yet: its files are not swept.
struct HostLock(std::fs::File);

impl HostLock {
    /// Open the host's lock file and try to lock it exclusively: the lock, and whether
    /// that worked.
    fn take(name: &str) -> std::io::Result<(HostLock, bool)> {
        use std::os::fd::AsRawFd as _;
        let file = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(std::env::temp_dir().join(format!("crawler-host-{name}.lock")))?;
        // SAFETY: flock(2) on the open file's descriptor.
        let alone = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } == 0;
        Ok((HostLock(file), alone))
    }

    /// After the sweep (if any): hold the lock shared, as every agent of the name does,
    /// waiting while another agent that is sweeping holds it exclusively.
    fn share(&self) -> std::io::Result<()> {
        use std::os::fd::AsRawFd as _;
        // SAFETY: as above.
        if unsafe { libc::flock(self.0.as_raw_fd(), libc::LOCK_SH) } == 0 {
            Ok(())
        } else {
            Err(std::io::Error::last_os_error())
        }
    }
}

/// Why an agent could not serve.
#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    /// Bad arguments or an endpoint it cannot listen on (exit code 2).
    #[error("{0}")]
    Config(String),
    /// Anything else (exit code 1).
    #[error("{0}")]
    Failed(String),
}

/// Serve on `listen` as host `name` (default: the hostname) until SIGINT or SIGTERM.
pub fn serve(
    listen: &str,
    name: Option<String>,
    zenoh_file: Option<&Path>,
    cpu: crate::cpu_latency::Args,
) -> Result<(), AgentError> {
    let config = AgentError::Config;
    crate::hosts::check_endpoint(listen).map_err(|e| config(format!("--listen {listen}: {e}")))?;
    // Asked for while a run is active, from `begin`; a request this agent cannot make is
    // its configuration error, not a run's.
    cpu.check().map_err(config)?;
    let name = name.unwrap_or_else(hostname);
    crate::hosts::check_host_name(&name).map_err(|e| config(format!("--name {name}: {e}")))?;
    let zconfig = zenoh_config(Role::Agent, &[listen.to_string()], zenoh_file).map_err(config)?;
    let failed = AgentError::Failed;
    let exe = std::env::current_exe()
        .map_err(|e| failed(format!("cannot find the crawler executable: {e}")))?;
    let session = zenoh::open(zconfig)
        .wait()
        .map_err(|e| config(format!("--listen {listen}: {e}")))?;
    // After zenoh's start-up, which sets signal dispositions of its own.
    crate::interrupt::install()
        .map_err(|e| failed(format!("cannot install the signal handler: {e}")))?;
    let declare = |what: &str| {
        session
            .declare_queryable(agent_key(&name, what))
            .wait()
            .map_err(|e| failed(format!("cannot declare {what}: {e}")))
    };
    let hello_q = declare("hello")?;
    let start_q = declare("start")?;
    let stop_q = declare("stop")?;
    let respawn_q = declare("respawn")?;
    // What agents or segments killed here left in this host's domains, unless another
    // agent of this name runs on this machine (its runs share the domains).
    let (lock, alone) = HostLock::take(&name)
        .map_err(|e| failed(format!("cannot lock the agents of host {name}: {e}")))?;
    let swept = if alone {
        let swept = segment::ipc::stale::sweep_host(&name);
        for run in &swept {
            let _ = std::fs::remove_dir_all(agent_run_dir(&name, run.as_str()));
        }
        swept
    } else {
        Vec::new()
    };
    lock.share()
        .map_err(|e| failed(format!("cannot lock the agents of host {name}: {e}")))?;
    println!("crawler host {name} listening on {listen}");
    if !swept.is_empty() {
        // On stderr: whoever started the agent may read only its first line of stdout
        // (the tests do) and close the pipe.
        let ids: Vec<&str> = swept.iter().map(|r| r.as_str()).collect();
        eprintln!(
            "removed the files of {} dead earlier run(s) of host {name}: {}",
            ids.len(),
            ids.join(", ")
        );
    }
    let mut active: Option<Active> = None;
    loop {
        if let Some(signal) = crate::interrupt::requested() {
            if let Some(mut a) = active.take() {
                // Say why before going, so the coordinator need not wait for the lease.
                a.error = Some(format!("the agent of host {name} was stopped by {signal}"));
                a.last_status = Instant::now() - STATUS_PERIOD;
                tend(&session, &mut a);
                end(a);
            }
            return Ok(());
        }
        while let Ok(Some(q)) = hello_q.try_recv() {
            let hello = Hello {
                name: name.clone(),
                busy_with: active.as_ref().map(|a| a.run.as_str().to_string()),
                version: env!("CARGO_PKG_VERSION").to_string(),
                cpu_latency_us: cpu.cpu_latency,
            };
            answer(&q, &name, &hello);
        }
        while let Ok(Some(q)) = start_q.try_recv() {
            let reply = match (&active, parse::<StartRequest>(&q)) {
                (Some(a), _) => {
                    Reply::Refused(format!("host {name} is busy with run {}", a.run.as_str()))
                }
                (None, Err(e)) => Reply::Refused(e),
                (None, Ok(request)) => match begin(&session, &exe, &name, cpu, request) {
                    Ok(a) => {
                        let pids = a
                            .request
                            .segments
                            .iter()
                            .map(|c| c.spec.id)
                            .zip(a.children.pids())
                            .collect();
                        active = Some(a);
                        Reply::Done {
                            pids,
                            leftovers: Vec::new(),
                        }
                    }
                    Err(e) => Reply::Refused(format!("{e:#}")),
                },
            };
            answer(&q, &name, &reply);
        }
        while let Ok(Some(q)) = respawn_q.try_recv() {
            let reply = match (&mut active, parse::<RespawnRequest>(&q)) {
                (_, Err(e)) => Reply::Refused(e),
                (Some(a), Ok(r)) if r.run == a.run.as_str() => match respawn(&exe, &name, a, r) {
                    Ok(pid) => Reply::Done {
                        pids: vec![pid],
                        leftovers: Vec::new(),
                    },
                    Err(e) => Reply::Refused(format!("{e:#}")),
                },
                (a, Ok(r)) => Reply::Refused(match a {
                    Some(a) => format!(
                        "host {name} runs {}, not the run {} of the respawn",
                        a.run.as_str(),
                        r.run
                    ),
                    None => format!("host {name} runs nothing (asked to respawn in {})", r.run),
                }),
            };
            answer(&q, &name, &reply);
        }
        while let Ok(Some(q)) = stop_q.try_recv() {
            let reply = match (parse::<StopRequest>(&q), active.take()) {
                (Ok(r), Some(a)) if r.run == a.run.as_str() => Reply::Done {
                    pids: Vec::new(),
                    leftovers: end(a),
                },
                (request, a) => {
                    let asked = request.map(|r| r.run).unwrap_or_default();
                    let reason = match &a {
                        Some(a) => format!(
                            "host {name} runs {}, not the run {asked} to stop",
                            a.run.as_str()
                        ),
                        None => format!("host {name} runs nothing (asked to stop {asked})"),
                    };
                    active = a;
                    Reply::Refused(reason)
                }
            };
            answer(&q, &name, &reply);
        }
        if let Some(a) = &mut active {
            if tend(&session, a) {
                // The coordinator is gone: nobody will stop this run.
                let a = active.take().expect("active");
                eprintln!(
                    "crawler host {name}: run {} ended: its coordinator was not heard of for {} s",
                    a.run.as_str(),
                    LEASE.as_secs()
                );
                end(a);
            }
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// Start a run's part: write the configs, start the relay, spawn the segments.
fn begin(
    session: &zenoh::Session,
    exe: &Path,
    name: &str,
    cpu: crate::cpu_latency::Args,
    mut request: StartRequest,
) -> anyhow::Result<Active> {
    anyhow::ensure!(
        request.host == name,
        "this agent is host {name}, the run addressed host {}",
        request.host
    );
    let run = RunId::new(&request.run)?;
    for c in &request.segments {
        anyhow::ensure!(
            c.run == request.run,
            "segment {} belongs to run {}, not to the run {} being started",
            c.spec.id,
            c.run,
            request.run
        );
    }
    anyhow::ensure!(
        request.relay.run == request.run && request.relay.host.as_deref() == Some(name),
        "the relay plan is not this host's part of run {}",
        request.run
    );
    let dir = agent_run_dir(name, run.as_str());
    std::fs::create_dir_all(&dir)?;
    let chain_file = dir.join("chain.json");
    if let Some(chain) = &request.chain {
        std::fs::write(&chain_file, chain)?;
    }
    let mut paths = Vec::new();
    for c in &mut request.segments {
        c.host = Some(name.to_string());
        c.coordinator_pid = std::process::id();
        if let Some(job) = &mut c.overlap {
            job.chain_file = chain_file.display().to_string();
        }
        // A host rejoining a run after its agent restarted: from the checkpoints.
        if let Some((_, bytes)) = request.resume.iter().find(|(id, _)| *id == c.spec.id) {
            c.resume = Some(write_checkpoint(&dir, c.spec.id, bytes)?);
        }
        let p = dir.join(format!("segment-{}.json", c.spec.id));
        std::fs::write(&p, serde_json::to_string(c)?)?;
        paths.push(p);
    }
    let cpu_latency = cpu.request().map_err(|e| anyhow::anyhow!(e))?;
    // What an earlier agent's segments of this run left (a host rejoining a run).
    let _ = relay::clean_domain(&run, Some(name));
    let relay = Relay::start(request.relay.clone(), session.clone())?;
    let ids: Vec<usize> = request.segments.iter().map(|c| c.spec.id).collect();
    let children = Children::spawn(exe, &dir, ids.iter().copied(), |id| {
        let k = ids
            .iter()
            .position(|&i| i == id)
            .expect("a planned segment");
        crate::launch::segment_args(&paths[k])
    })?;
    let status = session
        .declare_publisher(status_key(run.as_str(), name))
        .wait()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let seen = Arc::new(Mutex::new(Instant::now()));
    let heartbeat = {
        let seen = seen.clone();
        session
            .declare_subscriber(heartbeat_key(run.as_str()))
            .callback(move |_| *seen.lock().expect("heartbeat lock") = Instant::now())
            .wait()
            .map_err(|e| anyhow::anyhow!("{e}"))?
    };
    Ok(Active {
        run,
        request,
        children,
        relay,
        barrier: None,
        synced: false,
        status,
        last_status: Instant::now() - STATUS_PERIOD,
        published: (0, false),
        coordinator_seen: seen,
        _heartbeat: heartbeat,
        error: None,
        dir,
        _cpu_latency: cpu_latency,
    })
}

/// Fail-over: start segment `r.segment` again from its checkpoint (its process killed
/// first if it still runs, what the dead one left in the domain removed); its pid.
fn respawn(
    exe: &Path,
    name: &str,
    a: &mut Active,
    r: RespawnRequest,
) -> anyhow::Result<(usize, u32)> {
    let id = r.segment;
    let mut config = a
        .request
        .segments
        .iter()
        .find(|c| c.spec.id == id)
        .cloned()
        .ok_or_else(|| anyhow::anyhow!("segment {id} does not run on host {name}"))?;
    a.children.kill_one(id);
    // The port of the process that died would hold a place of the respawned one's.
    let _ = relay::clean_domain(&a.run, Some(name));
    config.resume = match &r.checkpoint {
        Some(bytes) => Some(write_checkpoint(&a.dir, id, bytes)?),
        None => None,
    };
    let path = a.dir.join(format!("segment-{id}.json"));
    std::fs::write(&path, serde_json::to_string(&config)?)?;
    let pid = a
        .children
        .respawn(id, exe, crate::launch::segment_args(path))?;
    Ok((id, pid))
}

/// Write segment `id`'s checkpoint `bytes` into the run's directory `dir`; its path (a
/// config's `resume`).
fn write_checkpoint(dir: &Path, id: usize, bytes: &[u8]) -> std::io::Result<String> {
    let path = dir.join(format!("segment-{id}.checkpoint"));
    std::fs::write(&path, bytes)?;
    Ok(path.display().to_string())
}

/// Advance the start barrier and publish the status when due; true when the coordinator
/// is lost.
fn tend(session: &zenoh::Session, a: &mut Active) -> bool {
    if a.barrier.is_none() && a.relay.bridged() {
        match Barrier::declare(session, a.run.as_str(), a.relay_host(), &a.request.peers) {
            Ok(b) => a.barrier = Some(b),
            Err(e) => a.error = Some(format!("cannot declare the start barrier: {e}")),
        }
    }
    if !a.synced && a.barrier.as_ref().is_some_and(Barrier::passed) {
        a.synced = true;
    }
    if !a.relay.running() && a.error.is_none() {
        a.error = Some("its relay stopped".into());
    }
    let now = (a.children.exited_count(), a.synced);
    if a.last_status.elapsed() >= STATUS_PERIOD || now != a.published {
        a.last_status = Instant::now();
        a.published = now;
        let exited = a
            .children
            .exited()
            .into_iter()
            .map(|(segment, pid, status, stderr)| Exited {
                segment,
                pid,
                signal: std::os::unix::process::ExitStatusExt::signal(&status),
                success: status.success(),
                status: status.to_string(),
                stderr,
            })
            .collect();
        let status = Status {
            run: a.run.as_str().to_string(),
            synced: a.synced,
            exited,
            stopped: a.children.stopped(),
            error: a.error.clone(),
        };
        if let Ok(bytes) = serde_json::to_vec(&status) {
            let _ = a.status.put(bytes).wait();
        }
    }
    a.coordinator_seen.lock().expect("heartbeat lock").elapsed() > LEASE
}

impl Active {
    fn relay_host(&self) -> Option<&str> {
        self.request.relay.host.as_deref()
    }
}

/// End a run's part: kill its segments, stop its relay, remove its files; returns the
/// run's files still on this host.
fn end(mut a: Active) -> Vec<String> {
    a.children.kill_all();
    let _ = a.relay.stop();
    let _ = std::fs::remove_dir_all(&a.dir);
    relay::clean_domain(&a.run, a.request.relay.host.as_deref())
}

fn parse<T: serde::de::DeserializeOwned>(q: &Query) -> Result<T, String> {
    let bytes = q
        .payload()
        .map(|p| p.to_bytes().into_owned())
        .unwrap_or_default();
    serde_json::from_slice(&bytes).map_err(|e| format!("malformed request: {e}"))
}

fn answer<T: serde::Serialize>(q: &Query, name: &str, reply: &T) {
    if let Ok(bytes) = serde_json::to_vec(reply) {
        if let Err(e) = q.reply(q.key_expr().clone(), bytes).wait() {
            eprintln!("crawler host {name}: cannot answer {}: {e}", q.key_expr());
        }
    }
}

fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|_| "host".into())
}
