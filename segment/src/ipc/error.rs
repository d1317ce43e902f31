//! What can go wrong in the shared-memory transport: setting up ports
//! ([`LinkCreateError`]) and exchanging messages ([`LinkError`], which carries the
//! transport-independent [`ExchangeError`] of the step matching).

use std::time::Duration;

use iceoryx2::node::{NodeCreationFailure, NodeListFailure};
use iceoryx2::port::listener::{ListenerCreateError, ListenerWaitError};
use iceoryx2::port::notifier::{NotifierCreateError, NotifierNotifyError};
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::port::subscriber::SubscriberCreateError;
use iceoryx2::port::{ReceiveError, SendError};
use iceoryx2::prelude::SemanticStringError;
use iceoryx2::service::builder::event::EventOpenOrCreateError;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError;

use super::names::{Kind, RunId};
use crate::exchange::ExchangeError;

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
    /// The step-matched receive failed (a timeout, a dead or vanished peer, a lost step).
    #[error(transparent)]
    Exchange(#[from] ExchangeError),
    /// The process that started this one is gone (this process was re-parented).
    #[error("segment {segment}: the process that started it (pid {pid}) is gone; stopping in step {step}")]
    ParentGone {
        /// The waiting segment.
        segment: u32,
        /// The step it waited for.
        step: u64,
        /// The parent's pid.
        pid: u32,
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
