//! The iceoryx2 ports: [`Outbox`] (publisher + wake-ups), [`Inbox`] (subscriber),
//! [`Waker`] (the own wake-up listener) and [`Peers`] (the step-matched receive of one
//! segment, a [`Feed`] for the transport-independent [`StepMatcher`]).
//!
//! Everything is generic over the iceoryx2 service type `S`, so the same code runs with
//! `ipc::Service` between processes and with `local::Service` between threads of one process.

use std::cell::Cell;
use std::fmt::Debug;
use std::time::{Duration, Instant};

use iceoryx2::node::NodeView;
use iceoryx2::port::backpressure_strategy::BackpressureStrategy;
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::{
    BackpressureAction, BackpressureInfo, DegradationAction, DegradationCause, DegradationInfo,
    ReceiveError,
};
use iceoryx2::prelude::{
    CallbackProgression, Config, Node, NodeState, PortFactory as _, ServiceName, ZeroCopySend,
};
use iceoryx2::service::builder::event::EventOpenOrCreateError;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError;
use iceoryx2::service::port_factory::{event, publish_subscribe};
use iceoryx2::service::Service;

use super::error::{LinkCreateError, LinkError};
use super::housekeeping::retry_transient;
use super::names::{self, Kind, RunId};
use crate::exchange::{ExchangeError, Feed, StepMatcher, Stepped, CHECKPOINT_EVERY};

/// Samples a subscriber can hold (and a late subscriber gets replayed as history). In
/// lockstep a source is at most about one step ahead of its receiver, so at most 2 of its
/// messages are ever unread; 8 leaves room for telemetry readers that lag a little.
pub const BUFFER: usize = 8;

/// Samples a boundary subscriber can hold and a late one gets replayed (the Jacobi
/// scheme's round messages). A Jacobi segment respawned by fail-over repeats the steps
/// after its checkpoint with its sources' messages of those steps, from this history: a
/// checkpoint comes every [`CHECKPOINT_EVERY`] steps, and a source is at most one step
/// ahead of the segment that died, so at most that many plus 2 are needed; segments
/// restarted together may go back one checkpoint more (twice that plus 2). A source on
/// another host repeats its last message up to [`MAX_REPUBLISH`] times while it waits
/// (see [`Peers::survive_peers`]), each repeat a place in the history; 6 more are margin.
pub const BOUNDARY_HISTORY: usize = 2 * CHECKPOINT_EVERY as usize + 8 + MAX_REPUBLISH;
const _: () = assert!(BOUNDARY_HISTORY >= 2 * CHECKPOINT_EVERY as usize + 2 + MAX_REPUBLISH);

/// Samples a waveform subscriber can hold and a late one gets replayed (the overlap
/// scheme's round messages): [`BUFFER`], and room for the repeats of a source on another
/// host ([`MAX_REPUBLISH`]).
pub const WAVE_HISTORY: usize = BUFFER + MAX_REPUBLISH;

/// How often, at most, a waiting segment of a multi-host run with fail-over repeats its
/// last round message during one wait ([`Peers::survive_peers`]).
pub const MAX_REPUBLISH: usize = 6;

/// Receive buffer of a telemetry subscriber (the coordinator), per segment, in batches
/// (`wire::TelemetryBatch`: up to 16 reports each, an overlap window's 10 at the default
/// settings).
pub const TELEMETRY_BUFFER: usize = 32;

/// Receive buffer of a segment's steer subscriber (a run open to other programs): the
/// coordinator sends a clearance about every half lead, so a few are ever unread.
pub const STEER_BUFFER: usize = 64;

/// Whether a data service of `kind` is lossless (a full receiver buffer makes the sender
/// wait) rather than keeping the newest messages.
fn lossless(kind: Kind) -> bool {
    matches!(kind, Kind::Telemetry | Kind::Steer)
}

/// The receive buffer of a subscriber of `kind`.
fn buffer_of(kind: Kind) -> usize {
    match kind {
        Kind::Telemetry => TELEMETRY_BUFFER,
        Kind::Steer => STEER_BUFFER,
        Kind::Boundary => BOUNDARY_HISTORY,
        Kind::Wave => WAVE_HISTORY,
        _ => BUFFER,
    }
}

/// The history a data service of `kind` keeps for late subscribers.
fn history_of(kind: Kind) -> usize {
    match kind {
        Kind::Boundary => BOUNDARY_HISTORY,
        Kind::Wave => WAVE_HISTORY,
        _ => BUFFER,
    }
}

/// How long a telemetry send waits for room in the coordinator's buffer before failing.
pub const TELEMETRY_PATIENCE: Duration = Duration::from_secs(30);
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

/// A connection to a port that cannot be established is an error of the send or receive
/// that found it. iceoryx2 0.10 only warns by default and tries again only when the
/// service's ports change, so a message sent once, like the start signal, would be lost
/// without a trace and the run would stall.
fn fail_on_degradation(_: DegradationCause, _: &DegradationInfo) -> DegradationAction {
    DegradationAction::DegradeAndFail
}

/// How [`Peers::recv_step`] waits for missing messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum WaitStrategy {
    /// Spin on `receive()` with `std::hint::spin_loop()`: the lowest latency, but only while
    /// every participant has a core of its own; with more busy participants than cores the
    /// lockstep collapses (BENCHMARKS.md, "Wait strategies").
    BusyPoll,
    /// Sleep on the segment's wake-up listener in slices of
    /// [`WAIT_SLICE`](crate::exchange::WAIT_SLICE), polling the inboxes after every return.
    /// Degrades gracefully with load; each hop costs a cross-core wake-up
    /// (BENCHMARKS.md, "Wait strategies").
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

impl std::str::FromStr for WaitStrategy {
    type Err = String;

    /// `busy-poll` or `blocking`, as [`Display`](std::fmt::Display) writes them.
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "busy-poll" => Ok(WaitStrategy::BusyPoll),
            "blocking" => Ok(WaitStrategy::Blocking),
            other => Err(format!("unknown strategy {other}")),
        }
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

pub(super) type PubSub<S, T> = publish_subscribe::PortFactory<S, T, ()>;

/// Opens (or creates) the data service of (`kind`, `owner`) with the QoS every participant
/// uses (one place, so openers always agree with the creator).
pub(super) fn open_data<S: Service, T>(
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
    // The control and steer services reach every segment of the run; the others a few
    // neighbours.
    let receivers = if matches!(kind, Kind::Control | Kind::Steer) {
        MAX_RUN_SEGMENTS
    } else {
        MAX_RECEIVERS
    };
    let factory = retry_transient(
        || {
            node.service_builder(&name)
                .publish_subscribe::<T>()
                // The owner (or, on the other hosts of a multi-host run, the relay that
                // publishes what the owner sent: `relay`), and a respawned owner while the
                // port of the one that died is not removed yet.
                .max_publishers(3)
                .max_subscribers(receivers)
                .max_nodes(receivers + 4)
                .subscriber_max_buffer_size(buffer_of(kind))
                .history_size(history_of(kind))
                .subscriber_max_borrowed_samples(2)
                // Telemetry and steering are lossless (backpressure); boundary messages of a
                // lockstep never pile up beyond two per source.
                .enable_safe_overflow(!lossless(kind))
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

/// Opens (or creates) the wake-up event service of segment `owner`.
pub(super) fn open_wake<S: Service>(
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
/// QoS: the owner's publisher (and a relay's, in a multi-host run), up to [`MAX_RECEIVERS`] subscribers,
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
    /// The last message published (for [`Outbox::republish`]).
    last: std::cell::Cell<Option<T>>,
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
        let mut builder = factory
            .publisher_builder()
            .max_loaned_samples(1)
            .set_degradation_handler(fail_on_degradation);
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
        } else if kind == Kind::Steer {
            // The coordinator's steering of the segments must not be lost either: a segment
            // that does not read (it stalled) fails the send after the patience.
            builder = builder
                .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
                .set_backpressure_handler(move |info: &BackpressureInfo| {
                    if info.elapsed_time > TELEMETRY_PATIENCE {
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
            last: std::cell::Cell::new(None),
        })
    }

    /// Publishes `message` (a copy into shared memory), then notifies every receiver.
    ///
    /// Allocates one small object per message inside iceoryx2 0.10 (the loaned sample's
    /// shared state); nothing else.
    pub fn publish(&self, message: &T) -> Result<(), LinkError> {
        self.last.set(Some(*message));
        self.send(message)
    }

    /// Publish the last message again (nothing before the first): receivers drop a step
    /// they have, and a subscriber that came since gets the history first. Used across
    /// hosts, where a receiver respawned on another host gets this segment's history from
    /// the relay's publisher there, which hands it over only when it sends
    /// ([`Peers::survive_peers`]).
    pub fn republish(&self) -> Result<(), LinkError> {
        match self.last.get() {
            Some(message) => self.send(&message),
            None => Ok(()),
        }
    }

    fn send(&self, message: &T) -> Result<(), LinkError> {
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

    /// Connect to the subscribers that came since the last publish, handing each its
    /// history (iceoryx2 delivers a new subscriber's history only when the publisher
    /// updates its connections: on a publish, or here).
    pub fn update_connections(&self) -> Result<(), LinkError> {
        use iceoryx2::port::update_connections::UpdateConnections as _;
        self.publisher
            .update_connections()
            .map_err(|e| LinkError::Receive {
                segment: self.segment,
                service: self.name.to_string(),
                source: ReceiveError::ConnectionFailure(e),
            })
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

pub(super) fn wait_for_count(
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
            .set_degradation_handler(fail_on_degradation)
            .buffer_size(buffer_of(kind))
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
    /// A wake-up can be lost or late (docs/transport.md pitfall 1): callers must poll their inboxes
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
/// listener, and the step-matched receive [`recv_step`](Self::recv_step).
pub struct Peers<S: Service, T: Copy + ZeroCopySend + Debug + 'static> {
    matcher: StepMatcher<T>,
    feed: PeersFeed<S, T>,
}

/// What [`Peers`] hands the [`StepMatcher`]: the inboxes, the wake-up listener, the wait
/// strategy and the run's config (for the liveness check).
struct PeersFeed<S: Service, T: Copy + ZeroCopySend + Debug + 'static> {
    segment: u32,
    inboxes: Vec<Inbox<S, T>>,
    waker: Waker<S>,
    strategy: WaitStrategy,
    config: Config,
    /// The pid this process's parent must have (see [`Peers::watch_parent`]).
    parent: Option<u32>,
    /// A run with fail-over: a dead or vanished source is being respawned by the
    /// coordinator, so the liveness check only cleans up after it and hands a respawned
    /// source the history of this segment's own messages (see [`Peers::survive_peers`]).
    survive: Option<Survive<S, T>>,
}

/// What the liveness check of a run with fail-over does besides cleaning up.
struct Survive<S: Service, T: Copy + ZeroCopySend + Debug + 'static> {
    /// This segment's outbox of the same messages.
    own: std::rc::Rc<Outbox<S, T>>,
    /// Some receivers may be on other hosts: repeat the last message now and then.
    across_hosts: bool,
    /// The step waited for, and how many liveness checks that wait has had.
    checks: (u64, u32),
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
            matcher: StepMatcher::new(segment, sources),
            feed: PeersFeed {
                segment,
                inboxes,
                waker,
                strategy: WaitStrategy::Blocking,
                config: node.config().clone(),
                parent: None,
                survive: None,
            },
        })
    }

    /// A run with fail-over (the coordinator respawns a segment process that dies): a wait
    /// whose source died or left goes on, until its deadline, for the respawned source,
    /// instead of failing with `PeerDied` / `PeerGone`; and every liveness check of a wait
    /// updates the connections of `own` (this segment's outbox of the same messages), so
    /// a respawned receiver gets the history of what this segment sent while it waits.
    ///
    /// `across_hosts` (a multi-host run): a receiver respawned on another host gets this
    /// segment's history from the relay's publisher on its host, which hands it over only
    /// when it sends. So a wait also publishes the last message again
    /// ([`Outbox::republish`]) at its 1st, 2nd, 4th, ... 32nd liveness check (0.2 s to
    /// 6.4 s), at most [`MAX_REPUBLISH`] times; receivers drop the repeats, and the
    /// histories have room for them.
    /// Across hosts a receiver also tolerates a later step seen before the one it needs
    /// ([`StepMatcher::tolerate_repeats`]): a source restarted with a rejoining host
    /// sends its messages again after its last one may have reached the host's new relay.
    pub fn survive_peers(&mut self, own: std::rc::Rc<Outbox<S, T>>, across_hosts: bool) {
        if across_hosts {
            self.matcher.tolerate_repeats();
        }
        self.feed.survive = Some(Survive {
            own,
            across_hosts,
            checks: (u64::MAX, 0),
        });
    }

    /// From now on a wait that lasts fails once this process's parent is no longer
    /// `pid` (the process that started it died and it was re-parented): in a multi-host
    /// run the sources of a segment whose agent died are not processes its liveness check
    /// can see.
    pub fn watch_parent(&mut self, pid: u32) {
        self.feed.parent = Some(pid);
    }

    /// One liveness check outside a wait (a segment of a run with fail-over waiting after
    /// its last step, `k`, for the finish signal): cleans up after dead nodes, hands a
    /// respawned receiver this segment's history ([`survive_peers`](Self::survive_peers)),
    /// and fails once the parent is gone ([`watch_parent`](Self::watch_parent)).
    pub fn check_liveness(&mut self, k: u64) -> Result<(), LinkError> {
        let waits_for_none = vec![false; self.feed.inboxes.len()];
        self.feed.check_liveness(k, &waits_for_none)
    }

    /// The source segments, in result order.
    pub fn sources(&self) -> &[u32] {
        self.matcher.sources()
    }

    /// Waits (polling every millisecond) until every source's publisher is connected, and
    /// connects each subscriber to it ([`Inbox::connect`]).
    pub fn wait_for_publishers(&self, deadline: Duration) -> Result<(), LinkError> {
        let start = Instant::now();
        for inbox in &self.feed.inboxes {
            let left = deadline.saturating_sub(start.elapsed());
            wait_for_count(left, || inbox.publishers(), 1).map_err(|(found, _)| {
                LinkError::ConnectTimeout {
                    segment: self.feed.segment,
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

    /// Returns the step-`k` message of every source, in source order: the transport-
    /// independent [`StepMatcher::recv_step`] over this segment's inboxes.
    ///
    /// `Blocking` sleeps on the wake-up listener; `BusyPoll` spins. The liveness check of
    /// a long wait lists the run's nodes (`Node::list` under the run's prefix: only this
    /// run's nodes, a directory listing and a few small file reads); a killed one gives
    /// [`ExchangeError::PeerDied`] after its stale resources were removed, a vanished
    /// source publisher [`ExchangeError::PeerGone`].
    ///
    /// Allocates nothing while no wait lasts [`LIVENESS_PERIOD`](crate::exchange::LIVENESS_PERIOD)
    /// (tested in `tests/ipc_no_alloc.rs`); the liveness check and the errors allocate.
    pub fn recv_step(
        &mut self,
        k: u64,
        deadline: Duration,
        strategy: WaitStrategy,
    ) -> Result<&[T], LinkError> {
        self.receive(k, deadline, strategy, Receive::Step)
    }

    /// The step-`k` messages ([`recv_step`](Self::recv_step)) or, for a free-running
    /// segment, the newest that have arrived ([`StepMatcher::newest`]).
    pub fn receive(
        &mut self,
        k: u64,
        deadline: Duration,
        strategy: WaitStrategy,
        how: Receive,
    ) -> Result<&[T], LinkError> {
        self.feed.strategy = strategy;
        match how {
            Receive::Step => self.matcher.recv_step(&mut self.feed, k, deadline),
            Receive::Newest => self.matcher.newest(&mut self.feed, k, deadline),
        }
    }
}

/// Which messages [`Peers::receive`] takes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Receive {
    /// Every source's message of the step asked for (lockstep).
    Step,
    /// Every source's newest, whatever its step (`crawler run --clock wall`).
    Newest,
}

impl<S: Service, T: Copy + ZeroCopySend + Debug + Stepped + 'static> Feed<T> for PeersFeed<S, T> {
    type Error = LinkError;

    fn try_recv(&mut self, i: usize) -> Result<Option<T>, LinkError> {
        self.inboxes[i].try_recv()
    }

    fn wait(&mut self, slice: Duration) -> Result<(), LinkError> {
        match self.strategy {
            WaitStrategy::BusyPoll => std::hint::spin_loop(),
            WaitStrategy::Blocking => {
                self.waker.wait(slice)?;
            }
        }
        Ok(())
    }

    /// Lists the run's nodes: a node that is dead and still has its details file was
    /// killed (a node exiting cleanly removes its details before it releases its monitor,
    /// and shows as dead for a moment in between: not reported); its stale resources are
    /// removed and it is reported as [`ExchangeError::PeerDied`]. Then a missing source
    /// whose publisher was connected and is gone gives [`ExchangeError::PeerGone`].
    fn check_liveness(&mut self, k: u64, missing: &[bool]) -> Result<(), LinkError> {
        if let Some(pid) = self.parent {
            if std::os::unix::process::parent_id() != pid {
                return Err(LinkError::ParentGone {
                    segment: self.segment,
                    step: k,
                    pid,
                });
            }
        }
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
        if let Some(s) = &mut self.survive {
            if s.across_hosts {
                if s.checks.0 != k {
                    s.checks = (k, 0);
                }
                s.checks.1 += 1;
                let n = s.checks.1;
                if n.is_power_of_two() && n.trailing_zeros() < MAX_REPUBLISH as u32 {
                    return s.own.republish();
                }
            }
            return s.own.update_connections();
        }
        if !dead.is_empty() {
            return Err(ExchangeError::PeerDied {
                segment: self.segment,
                step: k,
                dead,
            }
            .into());
        }
        let gone: Vec<u32> = self
            .inboxes
            .iter()
            .zip(missing)
            .filter(|(inbox, &missing)| missing && inbox.was_connected() && inbox.publishers() == 0)
            .map(|(inbox, _)| inbox.source)
            .collect();
        if !gone.is_empty() {
            return Err(ExchangeError::PeerGone {
                segment: self.segment,
                step: k,
                sources: gone,
            }
            .into());
        }
        Ok(())
    }
}
