//! Checkpoints of a run with fail-over: every segment process publishes its segment's
//! checkpoint (`overlap::Checkpoint` after every window, or `local::JacobiCheckpoint`
//! every `exchange::CHECKPOINT_EVERY` steps, as bytes) on
//! `crawler/<run>/checkpoint/<segment>`, a publish-subscribe service of `[u8]` whose only
//! subscriber is the coordinator. Safe overflow: the coordinator keeps the newest few,
//! and a segment never waits for it to read.

use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{ipc, AllocationStrategy, Node, PortFactory as _, ServiceName};
use iceoryx2::service::port_factory::publish_subscribe;
use iceoryx2::service::Service;

use super::error::{LinkCreateError, LinkError};
use super::names::{self, Kind, RunId};
use super::wire::COORDINATOR;

/// Room for a checkpoint at first (the publisher grows its samples when one is larger).
pub const INITIAL_BYTES: usize = 16 * 1024;
/// Checkpoints the coordinator can hold unread per segment (it reads them every pass of
/// its loop and keeps the newest few).
const BUFFER: usize = 16;

type Factory<S> = publish_subscribe::PortFactory<S, [u8], ()>;

fn service<S: Service>(
    node: &Node<S>,
    run: &RunId,
    segment: u32,
) -> Result<(ServiceName, Factory<S>), LinkCreateError> {
    let name = names::service(run, Kind::Checkpoint, segment);
    let factory = super::housekeeping::retry_transient(
        || {
            node.service_builder(&name)
                .publish_subscribe::<[u8]>()
                // The segment (or, on the coordinator's host of a multi-host run, the relay
                // that publishes the checkpoints of a segment elsewhere), and a respawned
                // segment while the port of the one that died is not removed yet.
                .max_publishers(3)
                .max_subscribers(3)
                .max_nodes(8)
                .subscriber_max_buffer_size(BUFFER)
                .history_size(1)
                .enable_safe_overflow(true)
                .open_or_create()
        },
        |_| true,
    )
    .map_err(|source| LinkCreateError::DataService {
        segment,
        service: name.to_string(),
        source,
    })?;
    Ok((name, factory))
}

/// A segment's end: publishes its checkpoints (and the relay's on the coordinator's host
/// of a multi-host run: those of a segment elsewhere).
pub struct CheckpointOutbox<S: Service = ipc::Service> {
    segment: u32,
    name: ServiceName,
    factory: Factory<S>,
    publisher: Publisher<S, [u8], ()>,
}

impl<S: Service> CheckpointOutbox<S> {
    /// The checkpoint publisher of `segment` in `run`.
    pub fn create(node: &Node<S>, run: &RunId, segment: u32) -> Result<Self, LinkCreateError> {
        let (name, factory) = service(node, run, segment)?;
        let publisher = factory
            .publisher_builder()
            .initial_max_slice_len(INITIAL_BYTES)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .max_loaned_samples(1)
            .create()
            .map_err(|source| LinkCreateError::Publisher {
                segment,
                service: name.to_string(),
                source,
            })?;
        Ok(CheckpointOutbox {
            segment,
            name,
            factory,
            publisher,
        })
    }

    /// Wait (polling every millisecond, at most `deadline`) for the coordinator's
    /// subscriber, so that no checkpoint is sent before it listens.
    pub fn wait_for_coordinator(&self, deadline: std::time::Duration) -> Result<(), LinkError> {
        let count = || self.factory.dynamic_config().number_of_subscribers();
        super::ports::wait_for_count(deadline, count, 1).map_err(|(found, waited)| {
            LinkError::ConnectTimeout {
                segment: self.segment,
                service: self.name.to_string(),
                what: "subscribers",
                expected: 1,
                found,
                waited,
            }
        })
    }

    /// Publish `bytes` (the checkpoint after window `window`).
    pub fn publish(&self, bytes: &[u8], window: u64) -> Result<(), LinkError> {
        let send = |source| LinkError::Send {
            segment: self.segment,
            service: self.name.to_string(),
            step: window,
            source,
        };
        let sample = self
            .publisher
            .loan_slice_uninit(bytes.len())
            .map_err(|e| send(e.into()))?;
        sample.write_from_slice(bytes).send().map_err(send)?;
        Ok(())
    }
}

/// The coordinator's end: the newest checkpoint of one segment.
pub struct CheckpointInbox {
    segment: u32,
    name: ServiceName,
    subscriber: Subscriber<ipc::Service, [u8], ()>,
}

impl CheckpointInbox {
    /// Subscribe to `segment`'s checkpoints in `run`.
    pub fn create(
        node: &Node<ipc::Service>,
        run: &RunId,
        segment: u32,
    ) -> Result<Self, LinkCreateError> {
        let (name, factory) = service(node, run, segment)?;
        let subscriber = factory
            .subscriber_builder()
            .buffer_size(BUFFER)
            .create()
            .map_err(|source| LinkCreateError::Subscriber {
                segment: COORDINATOR,
                service: name.to_string(),
                source,
            })?;
        Ok(CheckpointInbox {
            segment,
            name,
            subscriber,
        })
    }

    /// Every checkpoint that arrived since the last call, oldest first, to `sink`.
    pub fn drain(&self, sink: &mut dyn FnMut(&[u8])) -> Result<(), LinkError> {
        loop {
            match self.subscriber.receive() {
                Ok(Some(sample)) => sink(sample.payload()),
                Ok(None) => return Ok(()),
                Err(source) => {
                    return Err(LinkError::Receive {
                        segment: self.segment,
                        service: self.name.to_string(),
                        source,
                    })
                }
            }
        }
    }
}
