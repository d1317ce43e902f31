//! The relay of a multi-host run (cargo feature `hosts`): it carries the run's services
//! between the iceoryx2 domains of its hosts over zenoh. Every host of a run (the
//! coordinator's and every `crawler host` agent's) runs one relay.
//!
//! The segments do not know they are distributed: a segment publishes and subscribes in
//! its host's domain exactly as in a one-host run, and the relay mirrors the services that
//! cross hosts. The only differences for a segment are its domain
//! ([`super::housekeeping::config_on`]) and how many subscribers it waits for before the
//! start (the relay counts as one, [`super::process::ProcessConfig::subscribers`]).
//!
//! # What is relayed
//! Only the data services of [`RelayPlan::services`]: round messages of segments with
//! receivers on other hosts, telemetry (and, in a run with fail-over, checkpoints) of the
//! segments not on the coordinator's host, and the coordinator's start signal. Each goes
//! on a zenoh key of its own ([`channel_key`]) as the bytes of its `#[repr(C)]` message
//! (a checkpoint: its bytes). Event services are not relayed: wake-ups stay in their
//! domain.
//! - Out (the owner is on this host): the relay's thread subscribes to the service here
//!   and puts what arrives on zenoh. A segment whose receiver is on another host notifies
//!   that receiver's wake-up service in its own domain, where nobody but the relay listens
//!   ([`RelayPlan::wake_out`]); the relay wakes up and sends the message at once.
//!   Telemetry, checkpoints and the start signal wake nobody and go out within [`TICK`].
//! - In (the owner is elsewhere): a zenoh subscriber whose callback, on zenoh's receiving
//!   thread, publishes the message into this domain with the service's own QoS and
//!   history, then notifies the wake-up services of its receivers here
//!   ([`RelayPlan::wake_in`]), so a woken segment always finds its message. No thread of
//!   the relay stands between the network and the receiving segment.
//!
//! (Until 2026-12-18 the relay was iceoryx2's own link: `iceoryx2-link` with the tunnel
//! backend and the zenoh carrier. It discovers and bridges every service by itself; this
//! relay knows its services from the plan. Measured on the same runs, the link's relay
//! threads took 210 ms of CPU each in a 0.8 s stepping of chain4_direct split 2+2, this
//! relay 75-97 ms, and a crossing message went through one thread less: BENCHMARKS.md,
//! "Several hosts".)
//!
//! # Readiness
//! [`Relay::bridged`] says when every planned service exists here and its zenoh side is
//! declared. A run starts only after every host's relay is bridged and every host has seen
//! every other's declarations (the coordinator's start barrier), because zenoh does not
//! keep samples for subscribers that are not known yet.

use std::fmt::Debug;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::{
    ipc, ipc_threadsafe, CallbackProgression, Node, SignalHandlingMode, WaitSetBuilder,
    ZeroCopySend,
};
use serde::{Deserialize, Serialize};
use zenoh::sample::Locality;
use zenoh::Wait as _;

use super::checkpoint::{CheckpointInbox, CheckpointOutbox};
use super::error::LinkCreateError;
use super::housekeeping;
use super::names::{self, Kind, RunId};
use super::ports::{open_wake, Inbox, Outbox};
use super::wire::{Boundary, Start, TelemetryBatch, WaveMessage};
use crate::exchange::Stepped;

/// The longest the relay sleeps: telemetry and the start signal wake nobody, so they go
/// out at most this late.
pub const TICK: Duration = Duration::from_millis(1);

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
    /// The sources on other hosts of round messages to segments of this host, each with
    /// its receivers here (woken when its message arrived).
    pub wake_in: Vec<(u32, Vec<u32>)>,
    /// The largest message the run's zenoh sessions carry (`None`: no limit; zenoh's
    /// `lowlatency` transport has one). Only a checkpoint can be larger: the relay then
    /// stops with an error naming the setting, rather than sending what the receiver's
    /// link would drop.
    pub max_message: Option<usize>,
}

/// The largest fixed-size message a relay carries: every host's zenoh sessions carry it,
/// whatever their transport (zenoh's `lowlatency` one takes up to 60,000 bytes of payload).
pub const MAX_FIXED_MESSAGE: usize = 60_000;
const _: () = assert!(std::mem::size_of::<Boundary>() <= MAX_FIXED_MESSAGE);
const _: () = assert!(std::mem::size_of::<WaveMessage>() <= MAX_FIXED_MESSAGE);
const _: () = assert!(std::mem::size_of::<TelemetryBatch>() <= MAX_FIXED_MESSAGE);
const _: () = assert!(std::mem::size_of::<Start>() <= MAX_FIXED_MESSAGE);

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

/// The service type of the relay's publishers on the receiving side: they publish from
/// zenoh's callback threads, so their ports must be shareable between threads. The same
/// shared-memory services as `ipc::Service` (only the ports' local locking differs).
type Threaded = ipc_threadsafe::Service;

/// The zenoh key that carries a relayed service of `run`.
pub fn channel_key(run: &RunId, kind: RelayedKind, owner: u32) -> String {
    format!(
        "crawler/run/{run}/relay/{}/{owner}",
        Kind::from(kind).as_str()
    )
}

/// A message's bytes as they travel: the plain `#[repr(C)]` value itself.
fn bytes_of<T: Copy + ZeroCopySend>(value: &T) -> &[u8] {
    // SAFETY: `T` is a shared-memory message type (`ZeroCopySend`, `Copy`: plain data
    // without pointers), so its `size_of::<T>()` bytes are the whole value; they are read
    // as they lie in memory, as iceoryx2 itself copies them into shared memory.
    unsafe {
        std::slice::from_raw_parts((value as *const T).cast::<u8>(), std::mem::size_of::<T>())
    }
}

/// The message whose bytes `bytes_of` gave on the other host, if the length is right.
fn from_bytes<T: Copy + ZeroCopySend>(bytes: &[u8]) -> Option<T> {
    if bytes.len() != std::mem::size_of::<T>() {
        return None;
    }
    let mut value = std::mem::MaybeUninit::<T>::uninit();
    // SAFETY: exactly `size_of::<T>()` bytes are copied into the value; they are the bytes
    // of a `T` of the same build (agents refuse a coordinator of another version) on a host
    // of the same byte order, the peers an agent trusts (docs/hosts.md).
    unsafe {
        std::ptr::copy_nonoverlapping(bytes.as_ptr(), value.as_mut_ptr().cast::<u8>(), bytes.len());
        Some(value.assume_init())
    }
}

/// A service this host sends: reads what its owner published here and puts it on zenoh;
/// returns how many messages it sent.
type Forward = Box<dyn FnMut() -> Result<usize, String>>;

/// Put `bytes` on `publisher`'s key (a copy).
fn put(publisher: &zenoh::pubsub::Publisher<'static>, bytes: &[u8]) -> Result<(), String> {
    publisher
        .put(bytes.to_vec())
        .wait()
        .map_err(|e| format!("{}: zenoh put: {e}", publisher.key_expr()))
}

fn sender<T: Copy + ZeroCopySend + Debug + 'static>(
    node: &Node<ipc::Service>,
    run: &RunId,
    (kind, owner): (RelayedKind, u32),
    publisher: zenoh::pubsub::Publisher<'static>,
) -> Result<Forward, LinkCreateError> {
    // Subscribed as the coordinator (0) to the owner's service.
    let inbox = Inbox::<ipc::Service, T>::create(node, run, kind.into(), 0, owner)?;
    Ok(Box::new(move || {
        let mut sent = 0;
        while let Some(message) = inbox.try_recv().map_err(|e| e.to_string())? {
            put(&publisher, bytes_of(&message))?;
            sent += 1;
        }
        Ok(sent)
    }))
}

fn checkpoint_sender(
    node: &Node<ipc::Service>,
    run: &RunId,
    owner: u32,
    publisher: zenoh::pubsub::Publisher<'static>,
    max_message: Option<usize>,
) -> Result<Forward, LinkCreateError> {
    let inbox = CheckpointInbox::create(node, run, owner)?;
    Ok(Box::new(move || {
        let (mut sent, mut failed) = (0, None);
        inbox
            .drain(&mut |bytes| {
                if let Some(max) = max_message.filter(|&max| bytes.len() > max) {
                    failed.get_or_insert(format!(
                        "a checkpoint of segment {owner} has {} bytes, more than zenoh's \
                         lowlatency transport carries ({max}): run without \
                         `transport.unicast.lowlatency` in the hosts' zenoh configs",
                        bytes.len()
                    ));
                } else if let Err(e) = put(&publisher, bytes) {
                    failed.get_or_insert(e);
                }
                sent += 1;
            })
            .map_err(|e| e.to_string())?;
        failed.map_or(Ok(sent), Err)
    }))
}

/// Where the zenoh callbacks of the receiving side report a failure to the relay's thread.
type Failure = Arc<Mutex<Option<String>>>;

fn report(failure: &Failure, what: String) {
    if let Ok(mut f) = failure.lock() {
        f.get_or_insert(what);
    }
}

/// A service this host receives: a zenoh subscriber whose callback hands every message's
/// bytes to `deliver` (which publishes it into this host's domain, and wakes its local
/// receivers) from zenoh's own thread: no thread of the relay between the network and the
/// receiving segment. A failure goes to `failure`.
fn subscribe(
    session: &zenoh::Session,
    key: String,
    failure: Failure,
    deliver: impl Fn(&[u8]) -> Result<(), String> + Send + Sync + 'static,
) -> Result<zenoh::pubsub::Subscriber<()>, String> {
    session
        .declare_subscriber(key.clone())
        .allowed_origin(Locality::Remote)
        .callback(move |sample| {
            if let Err(e) = deliver(&sample.payload().to_bytes()) {
                report(&failure, format!("{key}: {e}"));
            }
        })
        .wait()
        .map_err(|e| e.to_string())
}

/// [`subscribe`] for a fixed-size message: published by the relay's outbox of the service
/// here, which wakes `wake`.
fn receiver<T: Copy + ZeroCopySend + Debug + Stepped + Send + 'static>(
    session: &zenoh::Session,
    key: String,
    node: &Node<Threaded>,
    run: &RunId,
    (kind, owner): (RelayedKind, u32),
    wake: &[u32],
    failure: Failure,
) -> Result<zenoh::pubsub::Subscriber<()>, String> {
    let outbox = Outbox::<Threaded, T>::create(node, run, kind.into(), owner, wake)
        .map_err(|e| e.to_string())?;
    let outbox = Mutex::new(outbox);
    subscribe(session, key, failure, move |bytes| {
        let message =
            from_bytes::<T>(bytes).ok_or_else(|| format!("a message of {} bytes", bytes.len()))?;
        let outbox = outbox.lock().map_err(|_| "poisoned".to_string())?;
        outbox.publish(&message).map_err(|e| e.to_string())
    })
}

/// [`subscribe`] for checkpoints (bytes of any length).
fn checkpoint_receiver(
    session: &zenoh::Session,
    key: String,
    node: &Node<Threaded>,
    run: &RunId,
    owner: u32,
    failure: Failure,
) -> Result<zenoh::pubsub::Subscriber<()>, String> {
    let outbox =
        CheckpointOutbox::<Threaded>::create(node, run, owner).map_err(|e| e.to_string())?;
    let outbox = Mutex::new(outbox);
    subscribe(session, key, failure, move |bytes| {
        let outbox = outbox.lock().map_err(|_| "poisoned".to_string())?;
        outbox.publish(bytes, 0).map_err(|e| e.to_string())
    })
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
    let node = housekeeping::node_on::<ipc::Service>(&run, host, "relay")
        .map_err(|e| create("create its node")(&e))?;
    let threaded = housekeeping::node_on::<Threaded>(&run, host, "relay-in")
        .map_err(|e| create("create its node")(&e))?;
    let failure: Failure = Arc::new(Mutex::new(None));

    // Which way each service goes: round messages of a source with receivers here come in,
    // the others go out; telemetry and checkpoints go to the coordinator's host, the start
    // signal comes from it.
    let incoming = |kind: RelayedKind, owner: u32| match kind {
        RelayedKind::Boundary | RelayedKind::Wave => {
            plan.wake_in.iter().any(|(source, _)| *source == owner)
        }
        RelayedKind::Telemetry | RelayedKind::Checkpoint => plan.host.is_none(),
        RelayedKind::Control => plan.host.is_some(),
    };
    let mut rounds: Vec<Forward> = Vec::new();
    let mut others: Vec<Forward> = Vec::new();
    let mut subscribers = Vec::new();
    for &(kind, owner) in &plan.services {
        let key = channel_key(&run, kind, owner);
        let service = (kind, owner);
        if incoming(kind, owner) {
            let wake: &[u32] = plan
                .wake_in
                .iter()
                .find(|(source, _)| *source == owner)
                .map_or(&[], |(_, receivers)| receivers.as_slice());
            let f = failure.clone();
            let declared = match kind {
                RelayedKind::Boundary => {
                    receiver::<Boundary>(&session, key, &threaded, &run, service, wake, f)
                }
                RelayedKind::Wave => {
                    receiver::<WaveMessage>(&session, key, &threaded, &run, service, wake, f)
                }
                RelayedKind::Telemetry => {
                    receiver::<TelemetryBatch>(&session, key, &threaded, &run, service, wake, f)
                }
                RelayedKind::Control => {
                    receiver::<Start>(&session, key, &threaded, &run, service, wake, f)
                }
                RelayedKind::Checkpoint => {
                    checkpoint_receiver(&session, key, &threaded, &run, owner, f)
                }
            }
            .map_err(|e| create("receive a relayed service")(&e))?;
            subscribers.push(declared);
        } else {
            let publisher = session
                .declare_publisher(key)
                .allowed_destination(Locality::Remote)
                .wait()
                .map_err(|e| create("publish on zenoh")(&e))?;
            let send = match kind {
                RelayedKind::Boundary => sender::<Boundary>(&node, &run, service, publisher),
                RelayedKind::Wave => sender::<WaveMessage>(&node, &run, service, publisher),
                RelayedKind::Telemetry => sender::<TelemetryBatch>(&node, &run, service, publisher),
                RelayedKind::Control => sender::<Start>(&node, &run, service, publisher),
                RelayedKind::Checkpoint => {
                    checkpoint_sender(&node, &run, owner, publisher, plan.max_message)
                }
            }
            .map_err(|e| create("subscribe to a relayed service")(&e))?;
            match kind {
                RelayedKind::Boundary | RelayedKind::Wave => rounds.push(send),
                _ => others.push(send),
            }
        }
    }
    let mut outgoing: Vec<Listener<ipc::Service>> = Vec::new();
    for &j in &plan.wake_out {
        let (_, service) =
            open_wake(&node, &run, j, 0).map_err(|e| create("open a wake-up service")(&e))?;
        outgoing.push(
            service
                .listener_builder()
                .create()
                .map_err(|e| create("listen to a wake-up service")(&e))?,
        );
    }
    // The process owns its signal policy (the coordinator's and the agent's Ctrl-C
    // handling), as every node of this crate does.
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| create("create its wait set")(&e))?;
    let mut guards = Vec::new();
    for l in &outgoing {
        guards.push(
            waitset
                .attach_notification(l)
                .map_err(|e| create("wait for outgoing wake-ups")(&e))?,
        );
    }
    // Every service exists here with the run's QoS, its zenoh side is declared and the
    // wake-ups are heard: what the start barrier waits for (zenoh delivers a session's
    // declarations in order).
    bridged.store(true, Ordering::Release);
    let _ = up.send(());

    let failed = |detail: String| RelayError::Failed {
        host: host_name.clone(),
        detail,
    };
    let mut last_others = Instant::now();
    while !stop.load(Ordering::Acquire) {
        if outgoing.is_empty() {
            std::thread::sleep(TICK);
        } else {
            waitset
                .wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, TICK)
                .map_err(|e| failed(e.to_string()))?;
            for l in &outgoing {
                l.try_wait(|_| {}).map_err(|e| failed(e.to_string()))?;
            }
        }
        for send in &mut rounds {
            send().map_err(&failed)?;
        }
        if last_others.elapsed() >= TICK {
            for send in &mut others {
                send().map_err(&failed)?;
            }
            last_others = Instant::now();
        }
        if let Some(e) = failure.lock().ok().and_then(|mut f| f.take()) {
            return Err(failed(e));
        }
    }
    // What is still here goes out before the ports close (the last telemetry).
    for send in rounds.iter_mut().chain(others.iter_mut()) {
        let _ = send();
    }
    drop(guards);
    drop(subscribers);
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

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;

    #[test]
    fn a_message_travels_as_its_bytes_and_a_wrong_length_is_refused() {
        let start = Start {
            step: 1234,
            epoch_ns: 5678,
        };
        let bytes = bytes_of(&start);
        assert_eq!(bytes.len(), 16);
        assert_eq!(&bytes[..8], &1234u64.to_ne_bytes());
        assert_eq!(from_bytes::<Start>(bytes), Some(start));
        assert_eq!(from_bytes::<Start>(&bytes[..15]), None);
        assert_eq!(from_bytes::<Start>(&[bytes, &[0]].concat()), None);
    }

    #[test]
    fn every_relayed_service_has_a_key_of_its_run_kind_and_owner() {
        let run = RunId::new("r1").unwrap();
        let keys: HashSet<String> = [
            (RelayedKind::Wave, 1),
            (RelayedKind::Wave, 2),
            (RelayedKind::Boundary, 1),
            (RelayedKind::Telemetry, 1),
            (RelayedKind::Checkpoint, 1),
            (RelayedKind::Control, 0),
        ]
        .iter()
        .map(|&(kind, owner)| channel_key(&run, kind, owner))
        .collect();
        assert_eq!(keys.len(), 6);
        assert!(keys.contains("crawler/run/r1/relay/wave/2"), "{keys:?}");
        let other = RunId::new("r2").unwrap();
        assert!(!keys.contains(&channel_key(&other, RelayedKind::Wave, 2)));
    }
}
