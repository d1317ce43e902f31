//! The relay of a multi-host run (cargo feature `hosts`): it carries the run's services
//! between the iceoryx2 domains of its hosts over zenoh, with iceoryx2's own link
//! (`iceoryx2-link` with the tunnel backend and the zenoh carrier). Every host of a run
//! (the coordinator's and every `crawler host` agent's) runs one relay in a thread.
//!
//! The segments do not know they are distributed: a segment publishes and subscribes in
//! its host's domain exactly as in a one-host run, and the relay mirrors the services that
//! cross hosts. The only differences for a segment are its domain
//! ([`super::housekeeping::config_on`]) and how many subscribers it waits for before the
//! start (the relay counts as one, [`super::process::ProcessConfig::subscribers`]).
//!
//! # What is relayed
//! Only the data services of [`RelayPlan::services`] (the link's name filter): round
//! messages of segments with receivers on other hosts, telemetry (and, in a run with
//! fail-over, checkpoints) of the segments not on the coordinator's host, and the
//! coordinator's start signal. Event services are not
//! relayed: wake-ups stay in their domain.
//! - Out: a segment whose receiver is on another host notifies that receiver's wake-up
//!   service in its own domain, where nobody but the relay listens
//!   ([`RelayPlan::wake_out`]); the relay wakes up and sends the sample at once.
//! - In: when the carrier brought something, the relay publishes it into the domain and
//!   then notifies the wake-up services of the local segments with remote sources
//!   ([`RelayPlan::wake_in`]), so a woken segment always finds its sample.
//! - Everything else (telemetry, the start signal) goes out within [`TICK`].
//!
//! # Readiness
//! [`Relay::bridged`] says when every planned service has a bridge on this host: the
//! service exists here and its zenoh channel is declared. A run starts only after every
//! host's relay is bridged and every host has seen every other's declarations (the
//! coordinator's start barrier), because zenoh does not keep samples for subscribers that
//! are not known yet.

use std::collections::HashSet;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::{
    ipc, CallbackProgression, ServiceName, SignalHandlingMode, WaitSetBuilder,
};
use iceoryx2::service::messaging_pattern::MessagingPattern;
use iceoryx2::service::service_hash::ServiceHash;
use iceoryx2::service::Service;
use iceoryx2_integrations_zenoh_link_carrier::ZenohCarrier;
use iceoryx2_link::Link;
use iceoryx2_link_tunnel::Tunnel;
use serde::{Deserialize, Serialize};

use super::error::LinkCreateError;
use super::housekeeping;
use super::names::{self, Kind, RunId};
use super::ports::{open_data, open_wake, PubSub};
use super::wire::{Boundary, Start, TelemetryBatch, WaveMessage};

/// The longest the relay sleeps: telemetry and the start signal wake nobody, so they go
/// out at most this late.
pub const TICK: Duration = Duration::from_millis(1);
/// How often the relay looks for new services while some planned one is not bridged yet.
/// Once every planned service is bridged it stops looking: a discovery cycle takes
/// 60-125 ms on the 2-core machine (it scans the domain), no sample moves meanwhile, and
/// the zenoh carrier's inbox of an incoming service holds only 64 frames (drops beyond,
/// with a warning): with a discovery every 100 ms, a chain4 split 2+2 over two agents lost
/// telemetry in about half its runs. A run's services exist from its start to its end.
const DISCOVER_EARLY: Duration = Duration::from_millis(5);

/// What one host's relay carries: which of the run's services, and which wake-ups.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RelayPlan {
    /// The run.
    pub run: String,
    /// The host (its domain); `None`: the coordinator's host.
    pub host: Option<String>,
    /// The data services to bridge, as (kind, owner segment; 0 is the coordinator).
    pub services: Vec<(RelayedKind, u32)>,
    /// Segments on other hosts that segments of this host send round messages to.
    pub wake_out: Vec<u32>,
    /// Segments of this host that receive round messages from other hosts.
    pub wake_in: Vec<u32>,
}

/// The data kinds a relay carries.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RelayedKind {
    /// Boundaries of the Jacobi scheme.
    Boundary,
    /// Waveforms of the overlap scheme.
    Wave,
    /// A segment's reports to the coordinator.
    Telemetry,
    /// The coordinator's start signal.
    Control,
    /// A segment's checkpoints (a run with fail-over), to the coordinator.
    Checkpoint,
}

impl From<RelayedKind> for Kind {
    fn from(k: RelayedKind) -> Kind {
        match k {
            RelayedKind::Boundary => Kind::Boundary,
            RelayedKind::Wave => Kind::Wave,
            RelayedKind::Telemetry => Kind::Telemetry,
            RelayedKind::Control => Kind::Control,
            RelayedKind::Checkpoint => Kind::Checkpoint,
        }
    }
}

/// Why a relay could not start or stopped.
#[derive(Debug, thiserror::Error)]
pub enum RelayError {
    /// The plan's run id is not valid.
    #[error("relay: invalid run id")]
    RunId(#[from] names::RunIdError),
    /// A port, node, service or the zenoh carrier could not be created.
    #[error("relay of host {host}: cannot {what}: {detail}")]
    Create {
        /// The host (`coordinator` for the coordinator's).
        host: String,
        /// What failed.
        what: &'static str,
        /// The failure.
        detail: String,
    },
    /// The relay's thread failed while running.
    #[error("relay of host {host} failed: {detail}")]
    Failed {
        /// The host.
        host: String,
        /// The failure.
        detail: String,
    },
}

/// A running relay; [`Relay::stop`] ends it (dropping it does too).
#[derive(Debug)]
pub struct Relay {
    host: String,
    stop: Arc<AtomicBool>,
    bridged: Arc<AtomicBool>,
    thread: Option<JoinHandle<Result<(), RelayError>>>,
}

impl Relay {
    /// Start the relay of `plan` on `session` (the host's zenoh session); returns once its
    /// ports exist.
    pub fn start(plan: RelayPlan, session: zenoh::Session) -> Result<Relay, RelayError> {
        let host = plan.host.clone().unwrap_or_else(|| "coordinator".into());
        let stop = Arc::new(AtomicBool::new(false));
        let bridged = Arc::new(AtomicBool::new(false));
        let (tx, rx) = mpsc::channel();
        let thread = {
            let (stop, bridged) = (stop.clone(), bridged.clone());
            std::thread::Builder::new()
                .name(format!("relay-{host}"))
                .spawn(move || relay_thread(plan, session, stop, bridged, tx))
                .map_err(|e| RelayError::Create {
                    host: host.clone(),
                    what: "start its thread",
                    detail: e.to_string(),
                })?
        };
        match rx.recv() {
            Ok(()) => Ok(Relay {
                host,
                stop,
                bridged,
                thread: Some(thread),
            }),
            // The thread ended before it was up: its error says why.
            Err(_) => Err(thread
                .join()
                .unwrap_or_else(|_| {
                    Err(RelayError::Failed {
                        host: host.clone(),
                        detail: "its thread panicked".into(),
                    })
                })
                .err()
                .unwrap_or(RelayError::Failed {
                    host,
                    detail: "it ended before it started".into(),
                })),
        }
    }

    /// Whether every planned service is bridged on this host.
    pub fn bridged(&self) -> bool {
        self.bridged.load(Ordering::Acquire)
    }

    /// Whether the thread still runs.
    pub fn running(&self) -> bool {
        self.thread.as_ref().is_some_and(|t| !t.is_finished())
    }

    /// Stop the relay and wait for its thread; its ports and node are gone afterwards
    /// (see [`stop_pumping`](Self::stop_pumping)).
    pub fn stop(mut self) -> Result<(), RelayError> {
        self.shut(&mut || {})
    }

    /// Stop the relay and wait for its thread, at most [`STOP_WAIT`], calling `pump`
    /// meanwhile. A relay delivering into an inbox of this host that nobody reads any
    /// more (the coordinator's telemetry after its run stopped) blocks while that inbox is
    /// full; `pump` reads it, so the relay can end. A thread still running after
    /// [`STOP_WAIT`] is left behind, and the error says so.
    pub fn stop_pumping(mut self, pump: &mut dyn FnMut()) -> Result<(), RelayError> {
        self.shut(pump)
    }

    fn shut(&mut self, pump: &mut dyn FnMut()) -> Result<(), RelayError> {
        self.stop.store(true, Ordering::Release);
        let Some(t) = self.thread.take() else {
            return Ok(());
        };
        let began = Instant::now();
        while !t.is_finished() {
            if began.elapsed() > STOP_WAIT {
                return Err(RelayError::Failed {
                    host: self.host.clone(),
                    detail: format!(
                        "its thread did not stop within {} s (left behind)",
                        STOP_WAIT.as_secs()
                    ),
                });
            }
            pump();
            std::thread::sleep(Duration::from_millis(1));
        }
        t.join().unwrap_or_else(|_| {
            Err(RelayError::Failed {
                host: self.host.clone(),
                detail: "its thread panicked".into(),
            })
        })
    }
}

/// How long stopping a relay waits for its thread ([`Relay::stop_pumping`]).
pub const STOP_WAIT: Duration = Duration::from_secs(5);

impl Drop for Relay {
    fn drop(&mut self) {
        let _ = self.shut(&mut || {});
    }
}

/// A relayed service kept open by the relay (so it exists with the run's QoS).
#[allow(dead_code)] // held for its lifetime only
enum Held {
    Boundary(PubSub<ipc::Service, Boundary>),
    Wave(PubSub<ipc::Service, WaveMessage>),
    Telemetry(PubSub<ipc::Service, TelemetryBatch>),
    Control(PubSub<ipc::Service, Start>),
    Checkpoint(super::checkpoint::CheckpointService),
}

/// The hash iceoryx2 gives the publish-subscribe service `name` (what the link's bridges
/// are keyed by).
fn pubsub_hash(name: &ServiceName) -> ServiceHash {
    ServiceHash::new::<<ipc::Service as Service>::ServiceNameHasher>(
        name,
        MessagingPattern::PublishSubscribe,
    )
}

fn relay_thread(
    plan: RelayPlan,
    session: zenoh::Session,
    stop: Arc<AtomicBool>,
    bridged: Arc<AtomicBool>,
    up: mpsc::Sender<()>,
) -> Result<(), RelayError> {
    let host_name = plan.host.clone().unwrap_or_else(|| "coordinator".into());
    let create = |what: &'static str| {
        let host = host_name.clone();
        move |e: &dyn std::fmt::Display| RelayError::Create {
            host,
            what,
            detail: e.to_string(),
        }
    };
    let run = RunId::new(&plan.run)?;
    let host = plan.host.as_deref();
    let config = housekeeping::config_on(&run, host);
    let names: Vec<ServiceName> = plan
        .services
        .iter()
        .map(|&(kind, owner)| names::service(&run, kind.into(), owner))
        .collect();
    let hashes: Vec<ServiceHash> = names.iter().map(pubsub_hash).collect();
    let admitted: HashSet<String> = names.iter().map(|n| n.as_str().to_string()).collect();

    // Every planned service exists here with the run's QoS before the link looks: the
    // link would otherwise mirror a service it finds only on another host with iceoryx2's
    // default settings (2-sample buffers, no history), which a segment cannot open and
    // which drops samples. A service that exists on both sides is bridged both ways.
    let services_node = housekeeping::node_on::<ipc::Service>(&run, host, "relay-services")
        .map_err(|e| create("create its services node")(&e))?;
    let hold = |kind: RelayedKind, owner: u32| -> Result<Held, LinkCreateError> {
        let (node, k) = (&services_node, kind.into());
        Ok(match kind {
            RelayedKind::Boundary => Held::Boundary(open_data(node, &run, k, owner, 0)?.1),
            RelayedKind::Wave => Held::Wave(open_data(node, &run, k, owner, 0)?.1),
            RelayedKind::Telemetry => Held::Telemetry(open_data(node, &run, k, owner, 0)?.1),
            RelayedKind::Control => Held::Control(open_data(node, &run, k, owner, 0)?.1),
            RelayedKind::Checkpoint => Held::Checkpoint(
                super::checkpoint::CheckpointService::hold(node, &run, owner)?,
            ),
        })
    };
    let services = plan
        .services
        .iter()
        .map(|&(kind, owner)| hold(kind, owner))
        .collect::<Result<Vec<Held>, _>>()
        .map_err(|e| create("create a relayed service")(&e))?;
    let node = housekeeping::node_on::<ipc::Service>(&run, host, "relay")
        .map_err(|e| create("create its node")(&e))?;
    let carrier = ZenohCarrier::open(session).map_err(|e| create("open the zenoh carrier")(&e))?;
    let mut link = Link::new(node, Tunnel::new(carrier, &config))
        .with_filter(move |name| admitted.contains(name.as_str()));
    let arrivals = link
        .listener()
        .map_err(|e| create("create the link's wake-up listener")(&e))?;
    // The wake-ups stay in this domain: their ports live on a node of their own.
    let wake_node = housekeeping::node_on::<ipc::Service>(&run, host, "relay-wake")
        .map_err(|e| create("create its wake-up node")(&e))?;
    let mut outgoing: Vec<Listener<ipc::Service>> = Vec::new();
    for &j in &plan.wake_out {
        let (_, service) =
            open_wake(&wake_node, &run, j, 0).map_err(|e| create("open a wake-up service")(&e))?;
        outgoing.push(
            service
                .listener_builder()
                .create()
                .map_err(|e| create("listen to a wake-up service")(&e))?,
        );
    }
    let mut incoming: Vec<Notifier<ipc::Service>> = Vec::new();
    for &j in &plan.wake_in {
        let (_, service) =
            open_wake(&wake_node, &run, j, 0).map_err(|e| create("open a wake-up service")(&e))?;
        incoming.push(
            service
                .notifier_builder()
                .create()
                .map_err(|e| create("notify a wake-up service")(&e))?,
        );
    }
    // The process owns its signal policy (the coordinator's and the agent's Ctrl-C
    // handling), as every node of this crate does.
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| create("create its wait set")(&e))?;
    let _arrivals_guard = waitset
        .attach_notification(&arrivals)
        .map_err(|e| create("wait for arrivals")(&e))?;
    let mut guards = Vec::new();
    for l in &outgoing {
        guards.push(
            waitset
                .attach_notification(l)
                .map_err(|e| create("wait for outgoing wake-ups")(&e))?,
        );
    }
    let _ = up.send(());

    let failed = |e: &dyn std::fmt::Display| RelayError::Failed {
        host: host_name.clone(),
        detail: e.to_string(),
    };
    let mut last_discovery: Option<Instant> = None;
    let mut all_bridged = false;
    while !stop.load(Ordering::Acquire) {
        waitset
            .wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, TICK)
            .map_err(|e| failed(&e))?;
        let arrived = arrivals.try_wait(|_| {}).map_err(|e| failed(&e))? > 0;
        for l in &outgoing {
            l.try_wait(|_| {}).map_err(|e| failed(&e))?;
        }
        let due = last_discovery.is_none_or(|t| t.elapsed() >= DISCOVER_EARLY) || arrived;
        if !all_bridged && due {
            // A failed cycle leaves the link usable (it retries on the next one).
            let _ = link.discover();
            last_discovery = Some(Instant::now());
            all_bridged = hashes.iter().all(|h| link.bridges().contains(h));
            bridged.store(all_bridged, Ordering::Release);
        }
        let _ = link.propagate();
        if arrived {
            for n in &incoming {
                n.notify().map_err(|e| failed(&e))?;
            }
        }
    }
    drop(link);
    drop(services);
    Ok(())
}

/// After a host's part of a run ended (its segments and relay are gone): remove what
/// dead nodes left in `run`'s domain on `host`; returns the run's files still there.
pub fn clean_domain(run: &RunId, host: Option<&str>) -> Vec<String> {
    let _ = housekeeping::cleanup_on::<ipc::Service>(run, host);
    housekeeping::leftovers_on(run, host)
        .into_iter()
        .map(|p| p.display().to_string())
        .collect()
}
