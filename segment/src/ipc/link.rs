//! The generic transport: [`Outbox`] (publisher + wake-ups), [`Inbox`] (subscriber),
//! [`Waker`] (the own wake-up listener) and [`Peers`] (the lockstep receive of one segment).
//!
//! Everything is generic over the iceoryx2 service type `S`, so the same code runs with
//! `ipc::Service` between processes and with `local::Service` between threads of one process.

use std::cell::Cell;
use std::fmt::Debug;
use std::path::{Path, PathBuf};
use std::sync::Once;
use std::time::{Duration, Instant};

use iceoryx2::node::{NodeCreationFailure, NodeListFailure, NodeView};
use iceoryx2::port::backpressure_strategy::BackpressureStrategy;
use iceoryx2::port::listener::{Listener, ListenerCreateError, ListenerWaitError};
use iceoryx2::port::notifier::{Notifier, NotifierCreateError, NotifierNotifyError};
use iceoryx2::port::publisher::{Publisher, PublisherCreateError};
use iceoryx2::port::subscriber::{Subscriber, SubscriberCreateError};
use iceoryx2::port::{BackpressureAction, BackpressureInfo, ReceiveError, SendError};
use iceoryx2::prelude::{
    set_log_level, set_log_level_from_env_or, CallbackProgression, Config, FileName, LogLevel,
    Node, NodeBuilder, NodeName, NodeState, PortFactory as _, SemanticString as _,
    SemanticStringError, ServiceName, SignalHandlingMode, ZeroCopySend,
};
use iceoryx2::service::builder::event::EventOpenOrCreateError;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError;
use iceoryx2::service::port_factory::{event, publish_subscribe};
use iceoryx2::service::Service;

use super::names::{self, Kind, RunId};

/// Samples a subscriber can hold (and a late subscriber gets replayed as history). In
/// lockstep a source is at most about one step ahead of its receiver, so at most 2 of its
/// messages are ever unread; 8 leaves room for telemetry readers that lag a little.
pub const BUFFER: usize = 8;

/// Receive buffer of a telemetry subscriber (the coordinator), per segment.
pub const TELEMETRY_BUFFER: usize = 256;

/// How long a telemetry send waits for room in the coordinator's buffer before failing.
pub const TELEMETRY_PATIENCE: Duration = Duration::from_secs(30);
/// The longest single blocking wait inside [`Peers::recv_step`]. Every wait returns at
/// least this often and the inboxes are polled after every return, so a lost wake-up
/// (IPC-NOTES pitfall 1) costs at most this much.
pub const WAIT_SLICE: Duration = Duration::from_millis(5);
/// How often a waiting [`Peers::recv_step`] checks whether a node of the run has died, once
/// it has waited this long.
pub const LIVENESS_PERIOD: Duration = Duration::from_millis(200);
/// The most receivers (subscribers) one data service supports.
pub const MAX_RECEIVERS: usize = 16;
/// The most segment processes of one run: every segment subscribes to the coordinator's
/// control service (the start signal), which is sized for this many.
pub const MAX_RUN_SEGMENTS: usize = 1024;
/// The most notifiers one segment's wake-up service supports (one per source and kind; a
/// coordinator collecting telemetry has one per segment).
pub const MAX_WAKE_NOTIFIERS: usize = 64;
/// The most listeners one segment's wake-up service supports: one per [`Peers`] of the
/// segment (e.g. boundary and control).
pub const MAX_WAKE_LISTENERS: usize = 4;
/// Poll period while waiting for connections ([`Outbox::wait_for_subscribers`]).
const CONNECT_POLL: Duration = Duration::from_millis(1);

/// A message with a step counter (STYLE "Messages": a step counter in every message).
pub trait Stepped {
    /// The communication step the message belongs to.
    fn step(&self) -> u64;
}

/// How [`Peers::recv_step`] waits for missing messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum WaitStrategy {
    /// Spin on `receive()` with `std::hint::spin_loop()`: about 1 us per hop, but only while
    /// every participant has a core of its own. With more busy participants than cores the
    /// lockstep collapses (measured on 2 cores: a line of 2 runs 600k-930k steps/s, of 4
    /// about 230, of 8 about 115).
    BusyPoll,
    /// Sleep on the segment's wake-up listener in slices of [`WAIT_SLICE`], polling the
    /// inboxes after every return. Degrades gracefully with load (measured on 2 cores:
    /// 21k-31k steps/s for lines of 2 to 8); a wake-up across cores costs some 40-50 us on
    /// the project's VMs, within one core a few us (a line of 2 pinned to one core: 103k).
    Blocking,
}

impl WaitStrategy {
    /// [`BusyPoll`](Self::BusyPoll) only if `processes <= cores`, otherwise
    /// [`Blocking`](Self::Blocking). `processes` counts every participant that waits this
    /// way (a coordinator that busy-waits too counts).
    pub fn choose(processes: usize, cores: usize) -> Self {
        if processes <= cores {
            WaitStrategy::BusyPoll
        } else {
            WaitStrategy::Blocking
        }
    }

    /// [`choose`](Self::choose) with the cores available to this process.
    pub fn for_this_machine(processes: usize) -> Self {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        Self::choose(processes, cores)
    }
}

impl std::fmt::Display for WaitStrategy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            WaitStrategy::BusyPoll => "busy-poll",
            WaitStrategy::Blocking => "blocking",
        })
    }
}

/// Failures while setting up nodes and ports.
#[derive(Debug, thiserror::Error)]
pub enum LinkCreateError {
    /// The node name is not a valid iceoryx2 node name.
    #[error("{name:?} is not a valid node name")]
    NodeName {
        /// The rejected name.
        name: String,
        /// Why iceoryx2 rejected it.
        #[source]
        source: SemanticStringError,
    },
    /// The node could not be created.
    #[error("could not create node {name:?} of run {run}")]
    Node {
        /// The run.
        run: RunId,
        /// The node name.
        name: String,
        /// The iceoryx2 failure.
        #[source]
        source: NodeCreationFailure,
    },
    /// `Kind::Wake` was given where a data service is needed.
    #[error("segment {segment}: {kind} is the wake-up event service, not a data service")]
    NotADataKind {
        /// The segment setting up the port.
        segment: u32,
        /// The kind given.
        kind: Kind,
    },
    /// A publish-subscribe service could not be opened or created.
    #[error("segment {segment}: could not open or create the data service {service}")]
    DataService {
        /// The segment setting up the port.
        segment: u32,
        /// The service name.
        service: String,
        /// The iceoryx2 failure.
        #[source]
        source: PublishSubscribeOpenOrCreateError,
    },
    /// An event service could not be opened or created.
    #[error("segment {segment}: could not open or create the wake-up service {service}")]
    WakeService {
        /// The segment setting up the port.
        segment: u32,
        /// The service name.
        service: String,
        /// The iceoryx2 failure.
        #[source]
        source: EventOpenOrCreateError,
    },
    /// The publisher could not be created.
    #[error("segment {segment}: could not create the publisher on {service}")]
    Publisher {
        /// The segment setting up the port.
        segment: u32,
        /// The service name.
        service: String,
        /// The iceoryx2 failure.
        #[source]
        source: PublisherCreateError,
    },
    /// A subscriber could not be created.
    #[error("segment {segment}: could not create a subscriber on {service}")]
    Subscriber {
        /// The segment setting up the port.
        segment: u32,
        /// The service name.
        service: String,
        /// The iceoryx2 failure.
        #[source]
        source: SubscriberCreateError,
    },
    /// A notifier could not be created.
    #[error("segment {segment}: could not create a notifier on {service}")]
    Notifier {
        /// The segment setting up the port.
        segment: u32,
        /// The service name.
        service: String,
        /// The iceoryx2 failure.
        #[source]
        source: NotifierCreateError,
    },
    /// The wake-up listener could not be created.
    #[error("segment {segment}: could not create the listener on {service}")]
    Listener {
        /// The segment setting up the port.
        segment: u32,
        /// The service name.
        service: String,
        /// The iceoryx2 failure.
        #[source]
        source: ListenerCreateError,
    },
}

/// Failures while exchanging messages.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// Setting up the link failed.
    #[error(transparent)]
    Create(#[from] LinkCreateError),
    /// Not every expected message arrived before the deadline.
    #[error(
        "segment {segment} waited {waited:?} for the step-{step} messages of segments {waited_for:?} and gave up"
    )]
    Timeout {
        /// The waiting segment.
        segment: u32,
        /// The step waited for.
        step: u64,
        /// The sources whose step-`step` message is missing, in source order.
        waited_for: Vec<u32>,
        /// How long the segment waited.
        waited: Duration,
    },
    /// A node of the run died (its process was killed) while this segment was waiting.
    #[error("segment {segment} waiting for step {step}: node(s) {dead:?} of the run died")]
    PeerDied {
        /// The waiting segment.
        segment: u32,
        /// The step waited for.
        step: u64,
        /// The names of the dead nodes (their stale resources have been removed).
        dead: Vec<String>,
    },
    /// The publisher of a source this segment was connected to is gone (the source exited,
    /// or died and was cleaned up by another survivor) while its message is missing.
    #[error(
        "segment {segment} waiting for step {step}: the publishers of segments {sources:?} are gone"
    )]
    PeerGone {
        /// The waiting segment.
        segment: u32,
        /// The step waited for.
        step: u64,
        /// The sources whose publisher disappeared.
        sources: Vec<u32>,
    },
    /// A source's message for a later step arrived while the awaited one is missing. Messages
    /// of one source arrive in order, so the awaited one was lost (a receiver that lagged
    /// more than [`BUFFER`] steps) or never sent.
    #[error(
        "segment {segment} waited for step {step} of segment {source_segment} but received step {found}: step {step} was lost"
    )]
    StepSkipped {
        /// The waiting segment.
        segment: u32,
        /// The source.
        source_segment: u32,
        /// The step waited for.
        step: u64,
        /// The step received instead.
        found: u64,
    },
    /// A message arrived with content that failed the caller's check.
    #[error("segment {segment}: the step-{step} message of segment {source_segment} is corrupt: {detail}")]
    Corrupt {
        /// The receiving segment.
        segment: u32,
        /// The source.
        source_segment: u32,
        /// The step.
        step: u64,
        /// What is wrong.
        detail: String,
    },
    /// Not every expected port connected before the deadline.
    #[error(
        "segment {segment}: {service} has {found} {what} after {waited:?}, expected at least {expected}"
    )]
    ConnectTimeout {
        /// The waiting segment.
        segment: u32,
        /// The service name.
        service: String,
        /// "subscribers" or "publishers".
        what: &'static str,
        /// How many were expected.
        expected: usize,
        /// How many were connected at the deadline.
        found: usize,
        /// How long the segment waited.
        waited: Duration,
    },
    /// Publishing failed.
    #[error("segment {segment}: could not publish step {step} on {service}")]
    Send {
        /// The publishing segment.
        segment: u32,
        /// The service name.
        service: String,
        /// The step.
        step: u64,
        /// The iceoryx2 failure.
        #[source]
        source: SendError,
    },
    /// Waking a receiver failed.
    #[error("segment {segment}: could not wake segment {receiver} after step {step} on {service}")]
    Notify {
        /// The publishing segment.
        segment: u32,
        /// The receiver to wake.
        receiver: u32,
        /// The wake-up service name.
        service: String,
        /// The step just published.
        step: u64,
        /// The iceoryx2 failure.
        #[source]
        source: NotifierNotifyError,
    },
    /// Receiving failed.
    #[error("segment {segment}: could not receive from {service}")]
    Receive {
        /// The receiving segment.
        segment: u32,
        /// The service name.
        service: String,
        /// The iceoryx2 failure.
        #[source]
        source: ReceiveError,
    },
    /// Waiting on the wake-up listener failed.
    #[error("segment {segment}: waiting on {service} failed")]
    Wait {
        /// The waiting segment.
        segment: u32,
        /// The wake-up service name.
        service: String,
        /// The iceoryx2 failure.
        #[source]
        source: ListenerWaitError,
    },
    /// Listing the run's nodes (the liveness check) failed.
    #[error("segment {segment} waiting for step {step}: could not list the nodes of the run")]
    NodeList {
        /// The waiting segment.
        segment: u32,
        /// The step waited for.
        step: u64,
        /// The iceoryx2 failure.
        #[source]
        source: NodeListFailure,
    },
}

/// Sets the iceoryx2 log level from `IOX2_LOG_LEVEL`, defaulting to `Warn`; only the first
/// call has an effect. [`node`] calls it, so it runs before the first config use.
///
/// The "No config file was loaded" message of iceoryx2 0.10 is itself a warning, so `Warn`
/// alone does not hide it. This module gives every node its own [`config`], but iceoryx2
/// still falls back to `Config::global_config()` when its dead-node cleanup (run on node
/// creation, node drop and service open) meets a node that is just exiting (its details are
/// already gone). So the global config is resolved here once, with logging muted.
pub fn init_logging() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        set_log_level(LogLevel::Fatal);
        let _ = Config::global_config();
        set_log_level_from_env_or(LogLevel::Warn);
    });
}

/// The iceoryx2 config of a run: the built-in defaults (no config file is read, so every
/// process of the run agrees without depending on the machine) with the file prefix
/// [`names::file_prefix`], which isolates the run's files and makes `Node::list` see only
/// the run's own nodes.
pub fn config(run: &RunId) -> Config {
    let mut config = Config::default();
    // "crawler." + at most 32 bytes of [A-Za-z0-9_-] + ".": a valid file name.
    config.global.prefix = FileName::new(names::file_prefix(run).as_bytes())
        .expect("a validated run id always gives a valid file prefix");
    config
}

/// Creates a node of `run` named `name` with the run's [`config`].
///
/// The node registers no signal handler (the segment process owns signal policy). On
/// creation it removes the stale resources of dead nodes of the same run.
///
/// # Cleanup
/// With `ipc::Service`, a node and its ports create files under `/dev/shm` (data segments
/// `*.data`, service state `*.dynamic`, event state `*.event_mgmt`, connections
/// `*.connection`) and under `/tmp/iceoryx2/` (`services/*.service`,
/// `nodes/*.node_monitor*`, `nodes/<id>/*` and the `*.event` sockets), all starting with the
/// run's file prefix. Dropping every port and node removes all of them except ONE file,
/// `/dev/shm/<prefix><hash>_node.0_10_0.global_mgmt` (16 bytes, mode 0666: the node-id
/// counter shared by all nodes of the prefix). [`leftovers`] lists what remains;
/// [`cleanup`] removes it once the run is over. `local::Service` creates no files.
pub fn node<S: Service>(run: &RunId, name: &str) -> Result<Node<S>, LinkCreateError> {
    init_logging();
    let node_name = NodeName::new(name).map_err(|source| LinkCreateError::NodeName {
        name: name.to_owned(),
        source,
    })?;
    NodeBuilder::new()
        .name(&node_name)
        .config(&config(run))
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<S>()
        .map_err(|source| LinkCreateError::Node {
            run: run.clone(),
            name: name.to_owned(),
            source,
        })
}

/// Every file of `run` still on disk: the entries of `/dev/shm` and of the config's root
/// directory (`/tmp/iceoryx2/` and its `nodes/`, `nodes/<id>/` and `services/`
/// subdirectories) whose name starts with the run's file prefix, sorted.
///
/// After a clean run (all ports and nodes dropped) this is exactly the one `*.global_mgmt`
/// file in `/dev/shm`, see [`node`].
pub fn leftovers(run: &RunId) -> Vec<PathBuf> {
    let prefix = names::file_prefix(run);
    let root = PathBuf::from(config(run).global.root_path().to_string());
    let mut found = Vec::new();
    collect_prefixed(Path::new("/dev/shm"), &prefix, 0, &mut found);
    collect_prefixed(&root, &prefix, 2, &mut found);
    found.sort();
    found
}

/// The entries of `dir` (and of its subdirectories, `depth` levels down) whose name starts
/// with `prefix`.
pub(super) fn collect_prefixed(dir: &Path, prefix: &str, depth: usize, found: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        if entry.file_name().to_string_lossy().starts_with(prefix) {
            found.push(path);
        } else if depth > 0 && entry.file_type().is_ok_and(|t| t.is_dir()) {
            collect_prefixed(&path, prefix, depth - 1, found);
        }
    }
}

/// Failures of [`cleanup`].
#[derive(Debug, thiserror::Error)]
pub enum CleanupError {
    /// The node that removes dead nodes' resources could not be created.
    #[error("could not create the cleanup node")]
    Node(#[source] LinkCreateError),
    /// A leftover file could not be removed.
    #[error("could not remove {path}")]
    Remove {
        /// The file.
        path: PathBuf,
        /// The I/O failure.
        #[source]
        source: std::io::Error,
    },
}

/// Removes what a finished run left behind and returns the removed paths. Call it only
/// when no node of the run is alive any more (e.g. after all segment processes exited).
///
/// First a throw-away node of the run is created and dropped: creating it removes the
/// stale resources of dead (killed) nodes of the run. Then the run's `*.global_mgmt`
/// segment in `/dev/shm` is unlinked; it holds only the counter iceoryx2 uses to make node
/// ids unique and is recreated on demand.
pub fn cleanup<S: Service>(run: &RunId) -> Result<Vec<PathBuf>, CleanupError> {
    drop(node::<S>(run, "cleanup").map_err(CleanupError::Node)?);
    let mut removed = Vec::new();
    for path in leftovers(run) {
        let is_mgmt =
            path.starts_with("/dev/shm") && path.extension().is_some_and(|e| e == "global_mgmt");
        if is_mgmt {
            std::fs::remove_file(&path).map_err(|source| CleanupError::Remove {
                path: path.clone(),
                source,
            })?;
            removed.push(path);
        }
    }
    Ok(removed)
}

type PubSub<S, T> = publish_subscribe::PortFactory<S, T, ()>;

/// Opens (or creates) the data service of (`kind`, `owner`) with the QoS every participant
/// uses (one place, so openers always agree with the creator).
fn open_data<S: Service, T>(
    node: &Node<S>,
    run: &RunId,
    kind: Kind,
    owner: u32,
    me: u32,
) -> Result<(ServiceName, PubSub<S, T>), LinkCreateError>
where
    T: Copy + ZeroCopySend + Debug + 'static,
{
    if !kind.is_data() {
        return Err(LinkCreateError::NotADataKind { segment: me, kind });
    }
    let name = names::service(run, kind, owner);
    // The control service reaches every segment of the run; the others a few neighbours.
    let receivers = if kind == Kind::Control {
        MAX_RUN_SEGMENTS
    } else {
        MAX_RECEIVERS
    };
    let factory = retry_transient(
        || {
            node.service_builder(&name)
                .publish_subscribe::<T>()
                .max_publishers(1)
                .max_subscribers(receivers)
                .max_nodes(receivers + 4)
                .subscriber_max_buffer_size(if kind == Kind::Telemetry {
                    TELEMETRY_BUFFER
                } else {
                    BUFFER
                })
                .history_size(BUFFER)
                .subscriber_max_borrowed_samples(2)
                // Telemetry is lossless (backpressure); boundary messages of a lockstep never
                // pile up beyond two per source.
                .enable_safe_overflow(kind != Kind::Telemetry)
                .open_or_create()
        },
        |e| {
            use iceoryx2::service::builder::publish_subscribe::{
                PublishSubscribeCreateError as C, PublishSubscribeOpenError as O,
            };
            use PublishSubscribeOpenOrCreateError as E;
            matches!(
                e,
                E::SystemInFlux
                    | E::PublishSubscribeOpenError(
                        O::HangsInCreation
                            | O::DoesNotExist
                            | O::IsMarkedForDestruction
                            | O::ServiceInCorruptedState
                            | O::InternalFailure
                            | O::Interrupt
                    )
                    | E::PublishSubscribeCreateError(
                        C::IsBeingCreatedByAnotherInstance
                            | C::HangsInCreation
                            | C::AlreadyExists
                            | C::ServiceInCorruptedState
                            | C::InternalFailure
                            | C::Interrupt
                    )
            )
        },
    )
    .map_err(|source| LinkCreateError::DataService {
        segment: me,
        service: name.to_string(),
        source,
    })?;
    Ok((name, factory))
}

/// The longest one pass of a wait loop may count: a process stopped in between (SIGSTOP,
/// Ctrl-Z) resumes with its deadlines where they were, not expired by the pause.
pub const MAX_TICK: Duration = Duration::from_millis(20);

/// Time spent waiting, counted pass by pass with at most [`MAX_TICK`] a pass, so the time
/// a process spends stopped does not count against its deadlines.
#[derive(Debug, Clone, Copy)]
pub struct WaitClock {
    last: Instant,
    waited: Duration,
}

impl Default for WaitClock {
    fn default() -> Self {
        Self::new()
    }
}

impl WaitClock {
    /// A clock at zero.
    pub fn new() -> Self {
        WaitClock {
            last: Instant::now(),
            waited: Duration::ZERO,
        }
    }

    /// Count the time since the previous call (at most [`MAX_TICK`]) and return the total.
    pub fn waited(&mut self) -> Duration {
        let now = Instant::now();
        self.waited += (now - self.last).min(MAX_TICK);
        self.last = now;
        self.waited
    }

    /// Back to zero.
    pub fn reset(&mut self) {
        *self = Self::new();
    }
}

/// How long opening a service retries failures that another process's concurrent creation
/// or removal of the same service can cause (iceoryx2 reports e.g. `HangsInCreation` when
/// the creator is descheduled mid-creation, which happens on a loaded 2-core machine).
pub const OPEN_RETRY: Duration = Duration::from_secs(5);

/// `open()` until it succeeds, fails for good, or [`OPEN_RETRY`] has passed.
fn retry_transient<R, E>(
    mut open: impl FnMut() -> Result<R, E>,
    transient: impl Fn(&E) -> bool,
) -> Result<R, E> {
    let start = Instant::now();
    loop {
        match open() {
            Err(e) if transient(&e) && start.elapsed() < OPEN_RETRY => {
                std::thread::sleep(Duration::from_millis(2));
            }
            result => return result,
        }
    }
}

/// Opens (or creates) the wake-up event service of segment `owner`.
fn open_wake<S: Service>(
    node: &Node<S>,
    run: &RunId,
    owner: u32,
    me: u32,
) -> Result<(ServiceName, event::PortFactory<S>), LinkCreateError> {
    let name = names::service(run, Kind::Wake, owner);
    let factory = retry_transient(
        || {
            node.service_builder(&name)
                .event()
                .max_notifiers(MAX_WAKE_NOTIFIERS)
                .max_listeners(MAX_WAKE_LISTENERS)
                .max_nodes(MAX_WAKE_NOTIFIERS + 4)
                .open_or_create()
        },
        |e| {
            use iceoryx2::service::builder::event::{EventCreateError as C, EventOpenError as O};
            use EventOpenOrCreateError as E;
            matches!(
                e,
                E::SystemInFlux
                    | E::EventOpenError(
                        O::HangsInCreation
                            | O::DoesNotExist
                            | O::ServiceInCorruptedState
                            | O::InternalFailure
                            | O::Interrupt
                    )
                    | E::EventCreateError(
                        C::IsBeingCreatedByAnotherInstance
                            | C::AlreadyExists
                            | C::ServiceInCorruptedState
                            | C::InternalFailure
                            | C::Interrupt
                    )
            )
        },
    )
    .map_err(|source| LinkCreateError::WakeService {
        segment: me,
        service: name.to_string(),
        source,
    })?;
    Ok((name, factory))
}

/// The sending end of one segment's data service of one kind: publishes, then wakes every
/// receiver.
///
/// QoS: one publisher per service (a second one for the same segment and kind in the same
/// run fails with `ExceedsMaxSupportedPublishers`), up to [`MAX_RECEIVERS`] subscribers,
/// [`BUFFER`] samples per subscriber and as history, safe overflow (a full subscriber
/// buffer drops its oldest sample instead of blocking the sender; in lockstep it never
/// fills). After the outbox is dropped, a subscriber that was connected
/// ([`Inbox::connect`]) still receives everything sent; one that never connected does not.
pub struct Outbox<S: Service, T: Copy + ZeroCopySend + Debug + 'static> {
    segment: u32,
    name: ServiceName,
    factory: PubSub<S, T>,
    publisher: Publisher<S, T, ()>,
    wakers: Vec<(u32, ServiceName, Notifier<S>)>,
}

impl<S: Service, T: Copy + ZeroCopySend + Debug + Stepped + 'static> Outbox<S, T> {
    /// Publishes on (`kind`, `segment`) and wakes the wake-up services of `receivers` after
    /// every message.
    pub fn create(
        node: &Node<S>,
        run: &RunId,
        kind: Kind,
        segment: u32,
        receivers: &[u32],
    ) -> Result<Self, LinkCreateError> {
        let (name, factory) = open_data::<S, T>(node, run, kind, segment, segment)?;
        let mut builder = factory.publisher_builder().max_loaned_samples(1);
        if kind == Kind::Telemetry {
            // Telemetry must not be lost: a full receiver buffer makes the sender wait (a
            // slow coordinator slows the run down), but never longer than
            // TELEMETRY_PATIENCE, after which the send fails instead of hanging. Telemetry
            // goes to the process that started this one: once that is gone (this process
            // was re-parented) nobody will drain the buffer, so the send fails at once.
            let parent = std::os::unix::process::parent_id();
            builder = builder
                .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
                .set_backpressure_handler(move |info: &BackpressureInfo| {
                    if info.elapsed_time > TELEMETRY_PATIENCE
                        || std::os::unix::process::parent_id() != parent
                    {
                        BackpressureAction::DiscardDataAndFail
                    } else {
                        std::thread::sleep(Duration::from_micros(50));
                        BackpressureAction::Retry
                    }
                });
        }
        let publisher = builder
            .create()
            .map_err(|source| LinkCreateError::Publisher {
                segment,
                service: name.to_string(),
                source,
            })?;
        let mut wakers = Vec::with_capacity(receivers.len());
        for &receiver in receivers {
            let (wake_name, wake) = open_wake(node, run, receiver, segment)?;
            let notifier =
                wake.notifier_builder()
                    .create()
                    .map_err(|source| LinkCreateError::Notifier {
                        segment,
                        service: wake_name.to_string(),
                        source,
                    })?;
            wakers.push((receiver, wake_name, notifier));
        }
        Ok(Self {
            segment,
            name,
            factory,
            publisher,
            wakers,
        })
    }

    /// Publishes `message` (a copy into shared memory), then notifies every receiver.
    ///
    /// Allocates one small object per message inside iceoryx2 0.10 (the loaned sample's
    /// shared state); nothing else.
    pub fn publish(&self, message: &T) -> Result<(), LinkError> {
        let step = message.step();
        self.publisher
            .send_copy(*message)
            .map_err(|source| LinkError::Send {
                segment: self.segment,
                service: self.name.to_string(),
                step,
                source,
            })?;
        for (receiver, wake_name, notifier) in &self.wakers {
            notifier.notify().map_err(|source| LinkError::Notify {
                segment: self.segment,
                receiver: *receiver,
                service: wake_name.to_string(),
                step,
                source,
            })?;
        }
        Ok(())
    }

    /// The number of subscribers connected to this outbox's service.
    pub fn subscribers(&self) -> usize {
        self.factory.dynamic_config().number_of_subscribers()
    }

    /// Waits (polling every millisecond) until at least `expected` subscribers are connected.
    pub fn wait_for_subscribers(
        &self,
        expected: usize,
        deadline: Duration,
    ) -> Result<(), LinkError> {
        wait_for_count(deadline, || self.subscribers(), expected).map_err(|(found, waited)| {
            LinkError::ConnectTimeout {
                segment: self.segment,
                service: self.name.to_string(),
                what: "subscribers",
                expected,
                found,
                waited,
            }
        })
    }

    /// The publishing segment.
    pub fn segment(&self) -> u32 {
        self.segment
    }

    /// The receivers woken after every message, in the order given at creation.
    pub fn receivers(&self) -> Vec<u32> {
        self.wakers.iter().map(|(r, _, _)| *r).collect()
    }
}

fn wait_for_count(
    deadline: Duration,
    count: impl Fn() -> usize,
    expected: usize,
) -> Result<(), (usize, Duration)> {
    let start = Instant::now();
    loop {
        let found = count();
        if found >= expected {
            return Ok(());
        }
        let waited = start.elapsed();
        if waited >= deadline {
            return Err((found, waited));
        }
        std::thread::sleep(CONNECT_POLL);
    }
}

/// The receiving end of one source's data service of one kind.
pub struct Inbox<S: Service, T: Copy + ZeroCopySend + Debug + 'static> {
    segment: u32,
    source: u32,
    name: ServiceName,
    factory: PubSub<S, T>,
    subscriber: Subscriber<S, T, ()>,
    /// Whether a publisher was ever seen connected.
    connected: Cell<bool>,
}

impl<S: Service, T: Copy + ZeroCopySend + Debug + 'static> Inbox<S, T> {
    /// Subscribes segment `segment` to (`kind`, `source`). Up to [`BUFFER`] messages the
    /// source published before this subscriber connected are replayed on connection.
    pub fn create(
        node: &Node<S>,
        run: &RunId,
        kind: Kind,
        segment: u32,
        source: u32,
    ) -> Result<Self, LinkCreateError> {
        let (name, factory) = open_data::<S, T>(node, run, kind, source, segment)?;
        let subscriber = factory
            .subscriber_builder()
            .buffer_size(if kind == Kind::Telemetry {
                TELEMETRY_BUFFER
            } else {
                BUFFER
            })
            .create()
            .map_err(|e| LinkCreateError::Subscriber {
                segment,
                service: name.to_string(),
                source: e,
            })?;
        Ok(Self {
            segment,
            source,
            name,
            factory,
            subscriber,
            connected: Cell::new(false),
        })
    }

    /// The next queued message, copied out of shared memory, or `None`.
    pub fn try_recv(&self) -> Result<Option<T>, LinkError> {
        match self.subscriber.receive() {
            Ok(sample) => Ok(sample.map(|s| *s.payload())),
            Err(source) => Err(LinkError::Receive {
                segment: self.segment,
                service: self.name.to_string(),
                source,
            }),
        }
    }

    /// The number of publishers connected to this inbox's service (0 or 1).
    pub fn publishers(&self) -> usize {
        let n = self.factory.dynamic_config().number_of_publishers();
        if n > 0 {
            self.connected.set(true);
        }
        n
    }

    /// Connects the subscriber to the publishers now registered with the service, without
    /// receiving anything. A subscriber connects on creation and on every receive; one that
    /// is not yet connected when the source drops its publisher loses what the source sent
    /// (iceoryx2 0.10 removes the publisher's data segment with it), while a connected one
    /// can still receive everything that was sent.
    pub fn connect(&self) -> Result<(), LinkError> {
        self.subscriber
            .has_samples()
            .map(|_| ())
            .map_err(|e| LinkError::Receive {
                segment: self.segment,
                service: self.name.to_string(),
                source: ReceiveError::ConnectionFailure(e),
            })
    }

    /// Whether [`publishers`](Self::publishers) ever saw the source's publisher (so 0 now
    /// means it left, not that it has not started yet).
    pub fn was_connected(&self) -> bool {
        self.connected.get()
    }

    /// The source segment.
    pub fn source(&self) -> u32 {
        self.source
    }
}

/// The listener on a segment's own wake-up service.
///
/// Every source and kind notifies the same service, and every [`Peers`] of the segment has
/// its own listener on it. A wait may thus consume a wake-up meant for another kind; that
/// is harmless because every wait polls its inboxes before and after sleeping.
pub struct Waker<S: Service> {
    segment: u32,
    name: ServiceName,
    listener: Listener<S>,
}

impl<S: Service> Waker<S> {
    /// Listens on the wake-up service of `segment`.
    pub fn create(node: &Node<S>, run: &RunId, segment: u32) -> Result<Self, LinkCreateError> {
        let (name, factory) = open_wake(node, run, segment, segment)?;
        let listener =
            factory
                .listener_builder()
                .create()
                .map_err(|source| LinkCreateError::Listener {
                    segment,
                    service: name.to_string(),
                    source,
                })?;
        Ok(Self {
            segment,
            name,
            listener,
        })
    }

    /// Blocks until a wake-up arrives or `timeout` passes, and consumes every pending
    /// wake-up. Returns how many notifications were consumed (0 on timeout). A signal
    /// interrupting the wait counts as a spurious wake-up (returns 0).
    ///
    /// A wake-up can be lost or late (IPC-NOTES pitfall 1): callers must poll their inboxes
    /// after every return and keep `timeout` short.
    pub fn wait(&self, timeout: Duration) -> Result<u64, LinkError> {
        match self.listener.timed_wait(|_| {}, timeout) {
            Ok(n) => Ok(n),
            Err(ListenerWaitError::InterruptSignal) => Ok(0),
            Err(source) => Err(LinkError::Wait {
                segment: self.segment,
                service: self.name.to_string(),
                source,
            }),
        }
    }
}

/// One segment's receiving side of one kind: the inboxes of all its sources, its wake-up
/// listener, and the lockstep receive [`recv_step`](Self::recv_step).
pub struct Peers<S: Service, T: Copy + ZeroCopySend + Debug + 'static> {
    segment: u32,
    sources: Vec<u32>,
    inboxes: Vec<Inbox<S, T>>,
    waker: Waker<S>,
    /// A message of a later step, received while looking for an earlier one.
    pending: Vec<Option<T>>,
    /// The step-k message of each source, filled during one `recv_step`.
    slots: Vec<Option<T>>,
    out: Vec<T>,
    config: Config,
}

impl<S: Service, T: Copy + ZeroCopySend + Debug + Stepped + 'static> Peers<S, T> {
    /// Creates the wake-up listener of `segment`, then one inbox per source (in the given
    /// order, which is the order of [`recv_step`](Self::recv_step)'s result). The listener
    /// comes first so a source that sees the subscriber can already wake it.
    pub fn create(
        node: &Node<S>,
        run: &RunId,
        kind: Kind,
        segment: u32,
        sources: &[u32],
    ) -> Result<Self, LinkCreateError> {
        let waker = Waker::create(node, run, segment)?;
        let inboxes = sources
            .iter()
            .map(|&source| Inbox::create(node, run, kind, segment, source))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            segment,
            sources: sources.to_vec(),
            inboxes,
            waker,
            pending: vec![None; sources.len()],
            slots: vec![None; sources.len()],
            out: Vec::with_capacity(sources.len()),
            config: node.config().clone(),
        })
    }

    /// The source segments, in result order.
    pub fn sources(&self) -> &[u32] {
        &self.sources
    }

    /// Waits (polling every millisecond) until every source's publisher is connected, and
    /// connects each subscriber to it ([`Inbox::connect`]).
    pub fn wait_for_publishers(&self, deadline: Duration) -> Result<(), LinkError> {
        let start = Instant::now();
        for inbox in &self.inboxes {
            let left = deadline.saturating_sub(start.elapsed());
            wait_for_count(left, || inbox.publishers(), 1).map_err(|(found, _)| {
                LinkError::ConnectTimeout {
                    segment: self.segment,
                    service: inbox.name.to_string(),
                    what: "publishers",
                    expected: 1,
                    found,
                    waited: start.elapsed(),
                }
            })?;
            inbox.connect()?;
        }
        Ok(())
    }

    /// Returns the step-`k` message of every source, in source order.
    ///
    /// Messages of earlier steps are dropped. A source's messages arrive in order, so once
    /// its step-`k` message is in hand its later ones stay queued for the next call; a
    /// later-step message seen while step `k` is still missing is kept for a later call and
    /// reported as [`LinkError::StepSkipped`] (step `k` can no longer arrive).
    ///
    /// Waiting never blocks unboundedly: `Blocking` sleeps on the wake-up listener in slices
    /// of at most [`WAIT_SLICE`] and polls every missing inbox after each return, timeouts
    /// included; `BusyPoll` spins. Once the wait has lasted [`LIVENESS_PERIOD`], and every
    /// period after that, the run's nodes are listed (`Node::list` under the run's prefix:
    /// only this run's nodes, a directory listing and a few small file reads); a killed one
    /// gives [`LinkError::PeerDied`] after its stale resources were removed, a vanished
    /// source publisher [`LinkError::PeerGone`]. After `deadline`: [`LinkError::Timeout`].
    ///
    /// Allocates nothing while no wait lasts [`LIVENESS_PERIOD`] (tested in
    /// `tests/ipc_no_alloc.rs`); the liveness check and the errors allocate.
    pub fn recv_step(
        &mut self,
        k: u64,
        deadline: Duration,
        strategy: WaitStrategy,
    ) -> Result<&[T], LinkError> {
        for slot in &mut self.slots {
            *slot = None;
        }
        for i in 0..self.pending.len() {
            if let Some(message) = self.pending[i] {
                match message.step().cmp(&k) {
                    std::cmp::Ordering::Less => self.pending[i] = None,
                    std::cmp::Ordering::Equal => {
                        self.slots[i] = Some(message);
                        self.pending[i] = None;
                    }
                    std::cmp::Ordering::Greater => return Err(self.skipped(i, k, message)),
                }
            }
        }

        let mut clock = WaitClock::new();
        let mut next_liveness_check = LIVENESS_PERIOD;
        while self.poll(k)? > 0 {
            let waited = clock.waited();
            if waited >= deadline {
                return Err(LinkError::Timeout {
                    segment: self.segment,
                    step: k,
                    waited_for: self.missing(),
                    waited,
                });
            }
            if waited >= next_liveness_check {
                self.check_liveness(k)?;
                next_liveness_check = waited + LIVENESS_PERIOD;
            }
            match strategy {
                WaitStrategy::BusyPoll => std::hint::spin_loop(),
                WaitStrategy::Blocking => {
                    self.waker.wait(WAIT_SLICE.min(deadline - waited))?;
                }
            }
        }

        self.out.clear();
        self.out.extend(self.slots.iter().flatten());
        Ok(&self.out)
    }

    /// Receives from every inbox still missing its step-`k` message; returns how many are
    /// still missing.
    fn poll(&mut self, k: u64) -> Result<usize, LinkError> {
        let mut missing = 0;
        for i in 0..self.inboxes.len() {
            if self.slots[i].is_some() {
                continue;
            }
            while let Some(message) = self.inboxes[i].try_recv()? {
                match message.step().cmp(&k) {
                    std::cmp::Ordering::Less => continue,
                    std::cmp::Ordering::Equal => {
                        self.slots[i] = Some(message);
                        break;
                    }
                    std::cmp::Ordering::Greater => {
                        self.pending[i] = Some(message);
                        return Err(self.skipped(i, k, message));
                    }
                }
            }
            if self.slots[i].is_none() {
                missing += 1;
            }
        }
        Ok(missing)
    }

    fn skipped(&self, i: usize, k: u64, message: T) -> LinkError {
        LinkError::StepSkipped {
            segment: self.segment,
            source_segment: self.sources[i],
            step: k,
            found: message.step(),
        }
    }

    fn missing(&self) -> Vec<u32> {
        self.sources
            .iter()
            .zip(&self.slots)
            .filter(|(_, slot)| slot.is_none())
            .map(|(source, _)| *source)
            .collect()
    }

    /// The liveness check of a long wait. Lists the run's nodes: a node that is dead and
    /// still has its details file was killed (a node exiting cleanly removes its details
    /// before it releases its monitor, and shows as dead for a moment in between: not
    /// reported); its stale resources are removed and it is reported as
    /// [`LinkError::PeerDied`]. Then a missing source whose publisher was connected and is
    /// gone gives [`LinkError::PeerGone`].
    fn check_liveness(&self, k: u64) -> Result<(), LinkError> {
        let mut dead = Vec::new();
        Node::<S>::list(&self.config, |state| {
            if let NodeState::Dead(view) = state {
                if let Some(details) = view.details() {
                    dead.push(details.name().as_str().to_owned());
                    // Best effort: another survivor may be cleaning up the same node.
                    let _ = view.try_remove_stale_resources();
                }
            }
            CallbackProgression::Continue
        })
        .map_err(|source| LinkError::NodeList {
            segment: self.segment,
            step: k,
            source,
        })?;
        if !dead.is_empty() {
            return Err(LinkError::PeerDied {
                segment: self.segment,
                step: k,
                dead,
            });
        }
        let gone: Vec<u32> = self
            .inboxes
            .iter()
            .zip(&self.slots)
            .filter(|(inbox, slot)| {
                slot.is_none() && inbox.was_connected() && inbox.publishers() == 0
            })
            .map(|(inbox, _)| inbox.source)
            .collect();
        if !gone.is_empty() {
            return Err(LinkError::PeerGone {
                segment: self.segment,
                step: k,
                sources: gone,
            });
        }
        Ok(())
    }
}
