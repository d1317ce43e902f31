//! The coordinator's end of a multi-host run: what every host's relay carries ([`plan`]),
//! and the agents it talks to ([`Remote`]).

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Instant;

use zenoh::Wait as _;

use segment::exchange::RunId;
use segment::ipc::process::ProcessConfig;
use segment::ipc::relay::{Relay, RelayPlan, RelayedKind};

use super::protocol::{Exited, Hello, Reply, RespawnRequest, StartRequest, Status, StopRequest};
use super::Barrier;
use super::{
    agent_key, heartbeat_key, status_key, zenoh_config, Role, LEASE, QUERY_TIMEOUT, STATUS_PERIOD,
};
use crate::hosts::HostsFile;
use crate::run::distributed::{Death, Elsewhere, HostInfo, Launched, Placement};

/// What one host (the coordinator's or an agent's) does in a run.
#[derive(Clone, Debug, PartialEq)]
pub struct HostPlan {
    /// Index into the hosts file's hosts; `None`: the coordinator's host.
    pub host: Option<usize>,
    /// Its segments (1-based ids, ascending).
    pub segments: Vec<usize>,
    /// What its relay carries.
    pub relay: RelayPlan,
    /// For each of its segments: how many subscribers its round messages have on this
    /// host (its receivers here, plus one for the relay when some are elsewhere).
    pub subscribers: Vec<usize>,
}

/// The plan of every host of `run` (the coordinator's first, then the hosts file's in its
/// order): `receivers[i - 1]` are the receivers of segment `i`'s round messages of kind
/// `round`.
pub fn plan(
    run: &str,
    hosts: &HostsFile,
    round: RelayedKind,
    receivers: &[Vec<u32>],
    failover: bool,
) -> Vec<HostPlan> {
    let n = receivers.len();
    let where_is = |segment: usize| hosts.host_of(segment);
    let mut plans = Vec::new();
    for host in std::iter::once(None).chain((0..hosts.hosts.len()).map(Some)) {
        let here = |segment: usize| where_is(segment) == host;
        let segments: Vec<usize> = (1..=n).filter(|&i| here(i)).collect();
        let mut services = Vec::new();
        let mut wake_out = Vec::new();
        let mut wake_in = Vec::new();
        for i in 1..=n {
            let out = &receivers[i - 1];
            let remote_receivers: Vec<u32> =
                out.iter().copied().filter(|&j| !here(j as usize)).collect();
            if here(i) && !remote_receivers.is_empty() {
                services.push((round, i as u32));
                wake_out.extend(remote_receivers);
            }
            let local_receivers: Vec<u32> =
                out.iter().copied().filter(|&j| here(j as usize)).collect();
            if !here(i) && !local_receivers.is_empty() {
                services.push((round, i as u32));
                wake_in.push((i as u32, local_receivers));
            }
        }
        let remote_segments = (1..=n).any(|i| !here(i));
        if host.is_some() || remote_segments {
            for i in 1..=n {
                // Telemetry crosses between a segment's host and the coordinator's.
                if here(i) != host.is_none() {
                    services.push((RelayedKind::Telemetry, i as u32));
                    if failover {
                        // So do its checkpoints: the coordinator keeps them.
                        services.push((RelayedKind::Checkpoint, i as u32));
                    }
                }
            }
            services.push((RelayedKind::Control, 0));
        }
        wake_out.sort_unstable();
        wake_out.dedup();
        let subscribers = segments
            .iter()
            .map(|&i| {
                let out = &receivers[i - 1];
                let local = out.iter().filter(|&&j| here(j as usize)).count();
                local + usize::from(local < out.len())
            })
            .collect();
        plans.push(HostPlan {
            host,
            segments,
            relay: RelayPlan {
                run: run.to_string(),
                host: host.map(|h| hosts.hosts[h].name.clone()),
                services,
                wake_out,
                wake_in,
                max_message: None,
            },
            subscribers,
        });
    }
    plans
}

/// Why the agents of a hosts file cannot take a run (a configuration error: nothing was
/// started).
#[derive(Debug, thiserror::Error)]
pub enum RemoteError {
    /// The coordinator's zenoh session could not be configured or opened.
    #[error("{source_file}: {detail}")]
    Session {
        /// The hosts file.
        source_file: String,
        /// What failed.
        detail: String,
    },
    /// No agent answered at a host's endpoint (or none that this session's TLS settings
    /// let it talk to).
    #[error("{at}: host {host:?}: no `crawler host` agent answers at {endpoint} (within {} s): is it started, is the endpoint reachable, and do both ends' TLS settings match?", QUERY_TIMEOUT.as_secs())]
    Unreachable {
        /// The host's `connect` value in the hosts file
        /// ([`HostsFile::connect_location`]).
        at: String,
        /// The host.
        host: String,
        /// Its endpoint.
        endpoint: String,
    },
    /// An agent answered, but it is not the one the hosts file names, or not usable.
    #[error("{at}: host {host:?} at {endpoint}: {detail}")]
    Refused {
        /// The host's `connect` value in the hosts file
        /// ([`HostsFile::connect_location`]).
        at: String,
        /// The host.
        host: String,
        /// Its endpoint.
        endpoint: String,
        /// Why.
        detail: String,
    },
}

/// One agent of a run, as the coordinator sees it.
struct Agent {
    name: String,
    endpoint: String,
    /// Its `connect` value in the hosts file, for errors.
    at: String,
    segments: Vec<usize>,
    /// The last status and when it came.
    status: Arc<Mutex<Option<(Instant, Status)>>>,
    _subscriber: Option<zenoh::pubsub::Subscriber<()>>,
    pids: Vec<(usize, u32)>,
    started: Option<Instant>,
    stopped: bool,
    /// What it was asked to run (to ask again when it rejoins).
    request: Option<StartRequest>,
    /// The CPU latency it asks for during a run (its `hello`).
    cpu_latency_us: Option<u32>,
}

/// The coordinator's connection to the agents of a hosts file.
pub struct Remote {
    source: String,
    session: zenoh::Session,
    agents: Vec<Agent>,
    heartbeat: Option<(Arc<AtomicBool>, JoinHandle<()>)>,
    run: Option<String>,
    /// Whether a lost host's agent answers again, being asked ([`Remote::returned`]).
    probe: Mutex<Option<(String, JoinHandle<bool>)>>,
    /// The largest message the session carries ([`super::payload_limit`]).
    max_message: Option<usize>,
}

impl std::fmt::Debug for Remote {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Remote")
            .field("source", &self.source)
            .field(
                "hosts",
                &self.agents.iter().map(|a| &a.name).collect::<Vec<_>>(),
            )
            .finish()
    }
}

impl Remote {
    /// Open the coordinator's session to every host of `hosts` and make sure an idle agent
    /// of the right name and version answers on each. From here on the process ignores
    /// SIGPIPE, until [`sessions_closed`].
    pub fn connect(hosts: &HostsFile) -> Result<Remote, RemoteError> {
        let source = hosts.source.clone();
        let endpoints: Vec<String> = hosts.hosts.iter().map(|h| h.connect.clone()).collect();
        let session_error = |detail: String| RemoteError::Session {
            source_file: source.clone(),
            detail,
        };
        let config = zenoh_config(Role::Coordinator, &endpoints, hosts.zenoh_config.as_deref())
            .map_err(session_error)?;
        let max_message = super::payload_limit(&config);
        // The session writes to sockets its peers may close at any moment (an agent that
        // requires mutual TLS closes the connection of a coordinator whose certificate it
        // rejects right after the handshake, while zenoh writes its first message): like
        // the agent and the segment processes, a coordinator with a session must get EPIPE
        // from such a write, not die of SIGPIPE (which `cli::main` set to its default
        // action so that a closed stdout ends the command quietly; [`sessions_closed`]
        // sets it back).
        // SAFETY: signal(2) setting SIGPIPE to SIG_IGN has no preconditions.
        unsafe {
            libc::signal(libc::SIGPIPE, libc::SIG_IGN);
        }
        let session = zenoh::open(config)
            .wait()
            .map_err(|e| session_error(format!("cannot open the zenoh session: {e}")))?;
        let mut agents = Vec::new();
        for (k, h) in hosts.hosts.iter().enumerate() {
            let at = hosts.connect_location(k);
            let hello = hello(&session, &h.name).ok_or_else(|| RemoteError::Unreachable {
                at: at.clone(),
                host: h.name.clone(),
                endpoint: h.connect.clone(),
            })?;
            let refused = |detail: String| RemoteError::Refused {
                at: at.clone(),
                host: h.name.clone(),
                endpoint: h.connect.clone(),
                detail,
            };
            if hello.version != env!("CARGO_PKG_VERSION") {
                return Err(refused(format!(
                    "the agent runs version {}, this coordinator {}",
                    hello.version,
                    env!("CARGO_PKG_VERSION")
                )));
            }
            if let Some(run) = hello.busy_with {
                return Err(refused(format!("the agent is busy with run {run}")));
            }
            agents.push(Agent {
                name: h.name.clone(),
                endpoint: h.connect.clone(),
                at,
                segments: h.segments.clone(),
                status: Arc::new(Mutex::new(None)),
                _subscriber: None,
                pids: Vec::new(),
                started: None,
                stopped: false,
                request: None,
                cpu_latency_us: hello.cpu_latency_us,
            });
        }
        Ok(Remote {
            source,
            session,
            agents,
            heartbeat: None,
            run: None,
            probe: Mutex::new(None),
            max_message,
        })
    }

    /// The coordinator's zenoh session (its relay runs on it).
    pub fn session(&self) -> &zenoh::Session {
        &self.session
    }

    /// The hosts file.
    pub fn source(&self) -> &str {
        &self.source
    }

    /// Start the heartbeat of `run`, then ask every agent to start its part
    /// (`requests[k]` for the hosts file's k-th host).
    pub fn start(&mut self, run: &str, requests: Vec<StartRequest>) -> anyhow::Result<()> {
        self.run = Some(run.to_string());
        let stop = Arc::new(AtomicBool::new(false));
        let publisher = self
            .session
            .declare_publisher(heartbeat_key(run))
            .wait()
            .map_err(|e| anyhow::anyhow!("cannot publish the heartbeat: {e}"))?;
        let thread = {
            let stop = stop.clone();
            std::thread::spawn(move || {
                while !stop.load(Ordering::Acquire) {
                    let _ = publisher.put(Vec::<u8>::new()).wait();
                    // Unparked by `stop`, which then need not wait out the period.
                    std::thread::park_timeout(STATUS_PERIOD);
                }
            })
        };
        self.heartbeat = Some((stop, thread));
        for (agent, request) in self.agents.iter_mut().zip(requests) {
            let status = agent.status.clone();
            let subscriber = self
                .session
                .declare_subscriber(status_key(run, &agent.name))
                .callback(move |sample| {
                    if let Ok(s) = serde_json::from_slice::<Status>(&sample.payload().to_bytes()) {
                        *status.lock().expect("status lock") = Some((Instant::now(), s));
                    }
                })
                .wait()
                .map_err(|e| anyhow::anyhow!("cannot subscribe to host {}: {e}", agent.name))?;
            agent._subscriber = Some(subscriber);
            agent.request = Some(request.clone());
            let reply: Reply = query(
                &self.session,
                &agent_key(&agent.name, "start"),
                &request,
                self.max_message,
            )
            .map_err(|e| {
                anyhow::anyhow!(
                    "host {:?} at {} with segments {:?}: the start was not answered: {e}",
                    agent.name,
                    agent.endpoint,
                    agent.segments
                )
            })?;
            match reply {
                Reply::Done { pids, .. } => agent.pids = pids,
                Reply::Refused(why) => {
                    return Err(RemoteError::Refused {
                        at: agent.at.clone(),
                        host: agent.name.clone(),
                        endpoint: agent.endpoint.clone(),
                        detail: format!("refused the run: {why}"),
                    }
                    .into())
                }
            }
            agent.started = Some(Instant::now());
        }
        Ok(())
    }

    /// Send the query `what` (`hello`, `start`, `stop`) with `request` to the `k`-th host
    /// of the hosts file and parse its answer (what `start` and `stop` do; tests use it to
    /// send what a coordinator never would).
    pub fn ask<Q: serde::Serialize, R: serde::de::DeserializeOwned>(
        &self,
        k: usize,
        what: &str,
        request: &Q,
    ) -> anyhow::Result<R> {
        query(
            &self.session,
            &agent_key(&self.agents[k].name, what),
            request,
            self.max_message,
        )
    }

    /// (segment, pid) of every remote segment process.
    pub fn pids(&self) -> Vec<(usize, u32)> {
        self.agents.iter().flat_map(|a| a.pids.clone()).collect()
    }

    /// `f` of the agent's last status and when it came (`None`: none yet), under its lock:
    /// the watch loop asks every pass, so nothing is cloned.
    fn with_last<R>(agent: &Agent, f: impl FnOnce(Option<&(Instant, Status)>) -> R) -> R {
        f(agent.status.lock().expect("status lock").as_ref())
    }

    /// Whether host `name` passed the start barrier (its last status says so).
    pub fn host_synced(&self, name: &str) -> bool {
        self.agents
            .iter()
            .any(|a| a.name == name && Self::with_last(a, |l| l.is_some_and(|(_, s)| s.synced)))
    }

    /// Whether every agent passed the start barrier.
    pub fn synced(&self) -> bool {
        self.agents
            .iter()
            .all(|a| Self::with_last(a, |l| l.is_some_and(|(_, s)| s.synced)))
    }

    /// A host not heard of for [`LEASE`] since it started: (name, segments, seconds since
    /// its last status).
    pub fn lost(&self) -> Option<(String, Vec<usize>, f64)> {
        self.agents.iter().find_map(|a| {
            let since = Self::with_last(a, |l| l.map(|(t, _)| *t)).or(a.started)?;
            (since.elapsed() > LEASE).then(|| {
                (
                    a.name.clone(),
                    a.segments.clone(),
                    since.elapsed().as_secs_f64(),
                )
            })
        })
    }

    /// The first remote segment that exited with a failure, or a host that gave up:
    /// (host, how the segment ended, or the host's error).
    pub fn failed(&self) -> Option<(String, Result<Exited, String>)> {
        self.agents.iter().find_map(|a| {
            Self::with_last(a, |l| {
                let (_, s) = l?;
                // A respawned segment's earlier process is not news.
                let current = |e: &Exited| a.pids.contains(&(e.segment, e.pid));
                if let Some(e) = s.exited.iter().find(|e| !e.success && current(e)) {
                    return Some((a.name.clone(), Ok(e.clone())));
                }
                s.error.clone().map(|e| (a.name.clone(), Err(e)))
            })
        })
    }

    /// Whether an agent answers as host `name` again, idle (quickly: a lost host's agent
    /// restarted, or not yet).
    ///
    /// Asked from a thread of its own, so that the run's loop never waits: a query to a
    /// stopped agent (SIGSTOP) can block on the full connection to it. `false` until that
    /// thread's answer is in; then the next call asks again.
    pub fn returned(&self, name: &str) -> bool {
        let mut probe = self.probe.lock().expect("probe lock");
        if let Some((host, thread)) = probe.take() {
            if !thread.is_finished() && host == name {
                *probe = Some((host, thread));
                return false;
            }
            if host == name && thread.join().unwrap_or(false) {
                return true;
            }
        }
        let (session, key) = (self.session.clone(), agent_key(name, "hello"));
        let thread = std::thread::spawn(move || {
            let hello: anyhow::Result<Hello> =
                query_within(&session, &key, &(), REJOIN_QUERY_TIMEOUT, None);
            hello.is_ok_and(|h| h.busy_with.is_none() && h.version == env!("CARGO_PKG_VERSION"))
        });
        *probe = Some((name.to_string(), thread));
        false
    }

    /// Fail-over of lost host `name` whose agent answers again: start its part of the run
    /// anew, its segments from `resume` (segment, checkpoint bytes); the segments' new
    /// pids.
    pub fn rejoin(
        &mut self,
        name: &str,
        resume: Vec<(usize, Vec<u8>)>,
    ) -> anyhow::Result<Vec<(usize, u32)>> {
        let (session, limit) = (self.session.clone(), self.max_message);
        let agent = self
            .agents
            .iter_mut()
            .find(|a| a.name == name)
            .ok_or_else(|| anyhow::anyhow!("no host {name:?}"))?;
        let mut request = agent
            .request
            .clone()
            .ok_or_else(|| anyhow::anyhow!("host {name:?} never started"))?;
        request.resume = resume;
        let reply: Reply =
            query(&session, &agent_key(name, "start"), &request, limit).map_err(|e| {
                anyhow::anyhow!(
                    "host {name:?} at {}: the restart of its segments was not answered: {e}",
                    agent.endpoint
                )
            })?;
        match reply {
            Reply::Done { pids, .. } => {
                *agent.status.lock().expect("status lock") = None;
                agent.started = Some(Instant::now());
                agent.pids = pids.clone();
                Ok(pids)
            }
            Reply::Refused(why) => {
                anyhow::bail!("host {name:?} refused to restart its segments: {why}")
            }
        }
    }

    /// Fail-over: ask the host of `request.segment` to respawn it; its new pid.
    pub fn respawn(&mut self, request: &RespawnRequest) -> anyhow::Result<u32> {
        let id = request.segment;
        let agent = self
            .agents
            .iter_mut()
            .find(|a| a.segments.contains(&id))
            .ok_or_else(|| anyhow::anyhow!("segment {id} is on no host"))?;
        let reply: Reply = query(
            &self.session,
            &agent_key(&agent.name, "respawn"),
            request,
            self.max_message,
        )
        .map_err(|e| {
            anyhow::anyhow!(
                "host {:?} at {}: the respawn of segment {id} was not answered: {e}",
                agent.name,
                agent.endpoint
            )
        })?;
        match reply {
            Reply::Done { pids, .. } => {
                let &(_, pid) = pids
                    .iter()
                    .find(|(s, _)| *s == id)
                    .ok_or_else(|| anyhow::anyhow!("host {:?} sent no pid", agent.name))?;
                for p in agent.pids.iter_mut().filter(|(s, _)| *s == id) {
                    p.1 = pid;
                }
                Ok(pid)
            }
            Reply::Refused(why) => anyhow::bail!(
                "host {:?} refused to respawn segment {id}: {why}",
                agent.name
            ),
        }
    }

    /// The remote segments that are stopped (SIGSTOP).
    pub fn stopped(&self) -> Vec<usize> {
        self.agents
            .iter()
            .flat_map(|a| Self::with_last(a, |l| l.map(|(_, s)| s.stopped.clone())))
            .flatten()
            .collect()
    }

    /// Whether every remote segment exited successfully.
    pub fn all_succeeded(&self) -> bool {
        self.agents.iter().all(|a| {
            Self::with_last(a, |l| {
                l.is_some_and(|(_, s)| {
                    a.segments
                        .iter()
                        .all(|id| s.exited.iter().any(|e| e.segment == *id && e.success))
                })
            })
        })
    }

    /// Ask every agent still heard of to end its part of the run (kill what runs, remove
    /// the run's files), and stop the heartbeat. Returns the files the hosts report left.
    pub fn stop(&mut self) -> Vec<String> {
        let mut leftovers = Vec::new();
        let lost = self.lost().map(|(name, ..)| name);
        if let Some(run) = self.run.clone() {
            for agent in &mut self.agents {
                if agent.stopped || agent.started.is_none() || lost.as_ref() == Some(&agent.name) {
                    continue;
                }
                agent.stopped = true;
                let request = StopRequest { run: run.clone() };
                if let Ok(Reply::Done { leftovers: l, .. }) = query(
                    &self.session,
                    &agent_key(&agent.name, "stop"),
                    &request,
                    None,
                ) {
                    leftovers.extend(l.into_iter().map(|f| format!("{}:{f}", agent.name)));
                }
            }
        }
        if let Some((stop, thread)) = self.heartbeat.take() {
            stop.store(true, Ordering::Release);
            thread.thread().unpark();
            let _ = thread.join();
        }
        leftovers
    }
}

impl Drop for Remote {
    fn drop(&mut self) {
        self.stop();
    }
}

/// Once every zenoh session of the process is closed (a placed run returned, its
/// [`Remote`] and relay dropped): SIGPIPE back to its default action, which
/// [`Remote::connect`] had set aside, so that a closed stdout ends the command quietly.
pub fn sessions_closed() {
    // SAFETY: signal(2) setting SIGPIPE to SIG_DFL has no preconditions.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

/// Ask the agent `name` who it is, retrying while the session is still connecting to it,
/// for at most [`QUERY_TIMEOUT`].
fn hello(session: &zenoh::Session, name: &str) -> Option<Hello> {
    let deadline = Instant::now() + QUERY_TIMEOUT;
    loop {
        if let Ok(h) = query(session, &agent_key(name, "hello"), &(), None) {
            return Some(h);
        }
        if Instant::now() >= deadline {
            return None;
        }
        std::thread::sleep(HELLO_RETRY);
    }
}

/// How long [`hello`] waits before it asks again: a query that no agent answers yet
/// (the session still connecting) returns at once, so this is most of the time a run's
/// connection takes.
const HELLO_RETRY: std::time::Duration = std::time::Duration::from_millis(5);

/// Send `request` (JSON) to the queryable `key` and parse the first reply.
pub(super) fn query<Q: serde::Serialize, R: serde::de::DeserializeOwned>(
    session: &zenoh::Session,
    key: &str,
    request: &Q,
    limit: Option<usize>,
) -> anyhow::Result<R> {
    query_within(session, key, request, QUERY_TIMEOUT, limit)
}

/// How long the coordinator waits for a lost host's agent to answer, each time it asks
/// whether it is back.
const REJOIN_QUERY_TIMEOUT: std::time::Duration = std::time::Duration::from_millis(200);

/// [`query`] with its own `timeout`.
fn query_within<Q: serde::Serialize, R: serde::de::DeserializeOwned>(
    session: &zenoh::Session,
    key: &str,
    request: &Q,
    timeout: std::time::Duration,
    limit: Option<usize>,
) -> anyhow::Result<R> {
    let payload = serde_json::to_vec(request)?;
    if let Some(max) = limit.filter(|&max| payload.len() > max) {
        anyhow::bail!(
            "{key}: the request has {} bytes, more than zenoh's lowlatency transport carries \
             ({max}): run without `transport.unicast.lowlatency` in the hosts' zenoh configs",
            payload.len()
        );
    }
    let replies = session
        .get(key)
        .payload(payload)
        .timeout(timeout)
        .wait()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let deadline = Instant::now() + timeout;
    if let Ok(Some(reply)) =
        replies.recv_timeout(deadline.saturating_duration_since(Instant::now()))
    {
        return match reply.result() {
            Ok(sample) => Ok(serde_json::from_slice(&sample.payload().to_bytes())?),
            Err(e) => anyhow::bail!("{}", String::from_utf8_lossy(&e.payload().to_bytes())),
        };
    }
    anyhow::bail!("no answer from {key}")
}

/// The directory an agent keeps a run's configs and stderr files in.
pub(super) fn agent_run_dir(host: &str, run: &str) -> PathBuf {
    std::env::temp_dir().join(format!("crawler-host-{host}-{run}"))
}

/// The placement of `crawler run --hosts`: the agents of a hosts file take the segments
/// it places on them.
pub struct Hosted {
    hosts: HostsFile,
    remote: Remote,
}

impl Hosted {
    /// The agents of `hosts`, connected ([`Remote::connect`]).
    pub fn new(hosts: HostsFile, remote: Remote) -> Hosted {
        Hosted { hosts, remote }
    }
}

impl Placement for Hosted {
    fn launch(
        self: Box<Self>,
        run: &RunId,
        configs: Vec<String>,
        chain: Option<String>,
        receivers: &[Vec<u32>],
        overlap: bool,
        failover: bool,
    ) -> anyhow::Result<Launched> {
        let Hosted { hosts, mut remote } = *self;
        let mut configs = configs
            .iter()
            .map(|c| serde_json::from_str::<ProcessConfig>(c))
            .collect::<Result<Vec<_>, _>>()?;
        let round = if overlap {
            RelayedKind::Wave
        } else {
            RelayedKind::Boundary
        };
        let mut plans = plan(run.as_str(), &hosts, round, receivers, failover);
        for p in &mut plans {
            p.relay.max_message = remote.max_message;
        }
        for p in &plans {
            for (&id, &subscribers) in p.segments.iter().zip(&p.subscribers) {
                configs[id - 1].subscribers = Some(subscribers);
            }
        }
        let participants: Vec<Option<String>> =
            plans.iter().map(|p| p.relay.host.clone()).collect();
        let others = |me: &Option<String>| -> Vec<Option<String>> {
            participants.iter().filter(|p| *p != me).cloned().collect()
        };
        let relay = Relay::start(plans[0].relay.clone(), remote.session().clone())?;
        let requests = plans[1..]
            .iter()
            .map(|p| StartRequest {
                run: run.as_str().to_string(),
                host: p.relay.host.clone().expect("a remote host"),
                segments: p
                    .segments
                    .iter()
                    .map(|&id| configs[id - 1].clone())
                    .collect(),
                chain: chain.clone(),
                relay: p.relay.clone(),
                peers: others(&p.relay.host),
                resume: Vec::new(),
            })
            .collect();
        remote.start(run.as_str(), requests)?;
        let local = plans[0]
            .segments
            .iter()
            .map(|&id| Ok((id, serde_json::to_string(&configs[id - 1])?)))
            .collect::<anyhow::Result<Vec<_>>>()?;
        let info = remote
            .agents
            .iter()
            .map(|a| HostInfo {
                name: a.name.clone(),
                endpoint: a.endpoint.clone(),
                segments: a.segments.clone(),
                cpu_latency_us: a.cpu_latency_us,
            })
            .collect();
        let running = HostsRun {
            run: run.as_str().to_string(),
            peers: others(&None),
            remote,
            relay: Some(relay),
            barrier: None,
            info,
        };
        Ok((Box::new(running), local))
    }
}

/// The other hosts of a running multi-host run, and the coordinator's relay.
struct HostsRun {
    run: String,
    peers: Vec<Option<String>>,
    remote: Remote,
    relay: Option<Relay>,
    barrier: Option<Barrier>,
    info: Vec<HostInfo>,
}

impl Elsewhere for HostsRun {
    fn ready(&mut self) -> anyhow::Result<bool> {
        let relay = self.relay.as_ref().expect("the relay runs until the stop");
        anyhow::ensure!(relay.running(), "the coordinator's relay stopped");
        if self.barrier.is_none() && relay.bridged() {
            self.barrier = Some(
                Barrier::declare(self.remote.session(), &self.run, None, &self.peers)
                    .map_err(|e| anyhow::anyhow!("cannot declare the start barrier: {e}"))?,
            );
        }
        Ok(self.barrier.as_ref().is_some_and(Barrier::passed) && self.remote.synced())
    }

    fn failed(&self) -> Option<Death> {
        match self.remote.failed()? {
            (host, Ok(e)) => Some(Death {
                segment: e.segment,
                status: format!("{} on host {host:?}", e.status),
                signal: e.signal,
                stderr: e.stderr,
                process: true,
            }),
            (host, Err(why)) => {
                let segment = self
                    .info
                    .iter()
                    .find(|h| h.name == host)
                    .and_then(|h| h.segments.first().copied())?;
                Some(Death {
                    segment,
                    status: format!("host {host:?} gave up the run"),
                    signal: None,
                    stderr: why,
                    process: false,
                })
            }
        }
    }

    fn returned(&self, host: &str) -> bool {
        self.remote.returned(host)
    }

    fn synced(&self, host: &str) -> bool {
        self.remote.host_synced(host)
    }

    fn rejoin(
        &mut self,
        host: &str,
        resume: Vec<(usize, Vec<u8>)>,
    ) -> anyhow::Result<Vec<(usize, u32)>> {
        self.remote.rejoin(host, resume)
    }

    fn respawn(&mut self, id: usize, checkpoint: Option<Vec<u8>>) -> anyhow::Result<u32> {
        self.remote.respawn(&RespawnRequest {
            run: self.run.clone(),
            segment: id,
            checkpoint,
        })
    }

    fn lost(&self) -> Option<(String, Vec<usize>, f64)> {
        self.remote.lost()
    }

    fn stopped(&self) -> Vec<usize> {
        self.remote.stopped()
    }

    fn all_succeeded(&self) -> bool {
        self.remote.all_succeeded()
    }

    fn pids(&self) -> Vec<(usize, u32)> {
        self.remote.pids()
    }

    fn info(&self) -> Vec<HostInfo> {
        self.info.clone()
    }

    fn stop(&mut self, pump: &mut dyn FnMut()) -> Vec<String> {
        let leftovers = self.remote.stop();
        self.barrier = None;
        if let Some(relay) = self.relay.take() {
            if let Err(e) = relay.stop_pumping(pump) {
                eprintln!("crawler: {e}");
            }
        }
        leftovers
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_request_larger_than_the_session_carries_is_refused_before_it_is_sent() {
        let config = zenoh_config(Role::Agent, &[], None).unwrap();
        let session = zenoh::open(config).wait().unwrap();
        let big = vec![7u8; 100];
        let err = query::<_, serde_json::Value>(&session, "crawler/host/x/start", &big, Some(64))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("more than zenoh's lowlatency transport carries (64)"),
            "{err}"
        );
        assert!(err.contains("crawler/host/x/start"), "{err}");
        // Without a limit the same request goes out (and, with nobody to answer, times
        // out rather than being refused).
        let err = query_within::<_, serde_json::Value>(
            &session,
            "crawler/host/x/start",
            &big,
            std::time::Duration::from_millis(50),
            None,
        )
        .unwrap_err()
        .to_string();
        assert!(!err.contains("lowlatency"), "{err}");
    }
}
