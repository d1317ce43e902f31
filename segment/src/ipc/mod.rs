//! The shared-memory transport between segment processes (iceoryx2 0.10): the only module
//! of this crate that imports iceoryx2 (cargo feature `ipc`, on by default). It implements
//! the seam of [`crate::exchange`]: [`process::ShmPort`] is a segment's
//! [`SegmentPort`](crate::exchange::SegmentPort), [`Shm`] / [`ShmHub`] the coordinator's
//! [`Transport`](crate::exchange::Transport) / [`Hub`](crate::exchange::Hub).
//!
//! # What goes over the wire
//! Small fixed-size `#[repr(C)]`, `ZeroCopySend`, `Copy` messages, one type per direction,
//! each carrying its communication step ([`wire`]). A segment publishes each kind of
//! message on its own publish-subscribe service (`crawler/<run>/<kind>/<segment>`, see
//! [`names::service`]); every receiver subscribes to the services of its sources. Messages
//! are copied into shared memory on publish and out of it on receive, so no sample stays
//! borrowed. After each publish the sender notifies the `Wake` event service of every
//! receiver: one event service per segment, shared by all its sources and kinds, because an
//! iceoryx2 0.10 subscriber cannot block on its own (docs/transport.md pitfall 2).
//!
//! # Lockstep and the wait strategies
//! Segment i at step k publishes its step-k message and then waits, in
//! [`Peers::recv_step`] (the transport-independent
//! [`StepMatcher`](crate::exchange::StepMatcher) over its inboxes), for the step-k
//! messages of its sources; there is no global barrier. Two ways to wait
//! ([`WaitStrategy`]):
//! - `BusyPoll`: spin on `receive()`: the fastest hop, but only while every process has a
//!   core; with more processes than cores it collapses (docs/transport.md).
//! - `Blocking`: sleep on the own `Wake` listener with a short `timed_wait`
//!   ([`WAIT_SLICE`](crate::exchange::WAIT_SLICE)) in a loop, polling every missing inbox
//!   after every return, timeouts included, so a lost or late wake-up (pitfall 1) costs at
//!   most one slice.
//!
//! [`WaitStrategy::choose`] picks `BusyPoll` only if processes <= cores. Every wait is
//! bounded by a deadline; a wait that lasts longer than
//! [`LIVENESS_PERIOD`](crate::exchange::LIVENESS_PERIOD) lists the run's nodes and reports
//! a killed peer ([`ExchangeError::PeerDied`](crate::exchange::ExchangeError::PeerDied),
//! pitfall 4) or a source whose publisher vanished
//! ([`ExchangeError::PeerGone`](crate::exchange::ExchangeError::PeerGone)).
//!
//! # Isolation by run id
//! Every concurrent run has its own [`RunId`]: it appears in every service name and in the
//! iceoryx2 file prefix of the run's config ([`housekeeping::config`]), so runs with the
//! same segment ids never share a service or a file (pitfall 3), and `Node::list` sees only
//! the run's own nodes. [`housekeeping::leftovers`] lists a run's files on disk and
//! [`housekeeping::cleanup`] removes the one file iceoryx2 keeps after a clean exit
//! (pitfall 5).
//!
//! # Modules
//! - [`names`]: kinds, service names and the file prefix.
//! - [`ports`]: the ports over `S: iceoryx2::service::Service` (`ipc::Service` for
//!   processes, `local::Service` for threads of one process); [`error`]: their errors.
//! - [`housekeeping`]: config, nodes, a run's files and their removal; [`stale`]: the files
//!   of crashed earlier runs (liveness of a run, sweeping the dead).
//! - [`wire`]: the segment-to-segment, telemetry and control messages.
//! - [`process`]: the segment process (config, connection barrier, the segment loop).
//! - [`checkpoint`]: a run with fail-over: segments' checkpoints to the coordinator.
//! - [`hub`]: the coordinator's end (telemetry, start signal, clean-up); [`open`]: the
//!   services of a run open to other programs (the state stream, the input service).
//! - [`baseline`], [`latency`]: the bare transport baselines the benchmarks compare against
//!   (a neighbour lockstep without physics; round trips over this transport, Unix datagrams
//!   and TCP).

pub mod baseline;
pub mod checkpoint;
pub mod error;
pub mod housekeeping;
pub mod hub;
pub mod latency;
pub mod names;
pub mod open;
pub mod ports;
pub mod process;
#[cfg(feature = "hosts")]
pub mod relay;
pub mod stale;
pub mod wire;

pub use error::{LinkCreateError, LinkError};
pub use hub::{Shm, ShmHub};
pub use names::{Kind, RunId};
pub use ports::{Inbox, Outbox, Peers, WaitStrategy, Waker};
