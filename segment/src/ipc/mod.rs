//! The shared-memory transport between segment processes (iceoryx2 0.10). The only module
//! of this crate that imports iceoryx2; `model` and `solver` never import it.
//!
//! # What goes over the wire
//! Small fixed-size `#[repr(C)]`, `ZeroCopySend`, `Copy` messages, one type per direction,
//! each carrying its communication step ([`link::Stepped`]). A segment publishes each kind
//! of message on its own publish-subscribe service (`crawler/<run>/<kind>/<segment>`, see
//! [`names::service`]); every receiver subscribes to the services of its sources. Messages
//! are copied into shared memory on publish and out of it on receive, so no sample stays
//! borrowed. After each publish the sender notifies the `Wake` event service of every
//! receiver: one event service per segment, shared by all its sources and kinds, because an
//! iceoryx2 0.10 subscriber cannot block on its own (IPC-NOTES pitfall 2).
//!
//! # Lockstep and the wait strategies
//! Segment i at step k publishes its step-k message and then waits, in
//! [`link::Peers::recv_step`], for the step-k messages of its sources; there is no global
//! barrier. Two ways to wait ([`link::WaitStrategy`]):
//! - `BusyPoll`: spin on `receive()`. About 1 us per hop, but only while every process has
//!   a core: with more processes than cores it collapses (IPC-NOTES).
//! - `Blocking`: sleep on the own `Wake` listener with a short `timed_wait`
//!   ([`link::WAIT_SLICE`]) in a loop, polling every missing inbox after every return,
//!   timeouts included, so a lost or late wake-up (pitfall 1) costs at most one slice.
//!
//! [`link::WaitStrategy::choose`] picks `BusyPoll` only if processes <= cores. Every wait is
//! bounded by a deadline; a wait that lasts longer than [`link::LIVENESS_PERIOD`] lists the
//! run's nodes and reports a killed peer ([`link::LinkError::PeerDied`], pitfall 4) or a
//! source whose publisher vanished ([`link::LinkError::PeerGone`]).
//!
//! # Isolation by run id
//! Every concurrent run has its own [`names::RunId`]: it appears in every service name and
//! in the iceoryx2 file prefix of the run's config ([`link::config`]), so runs with the same
//! segment ids never share a service or a file (pitfall 3), and `Node::list` sees only the
//! run's own nodes. [`link::leftovers`] lists a run's files on disk and [`link::cleanup`]
//! removes the one file iceoryx2 keeps after a clean exit (pitfall 5).
//!
//! # Modules
//! - [`names`]: run ids, kinds, service names and the file prefix.
//! - [`link`]: the generic transport over `S: iceoryx2::service::Service` (`ipc::Service`
//!   for processes, `local::Service` for threads of one process).
//! - [`baseline`]: the bare neighbour lockstep used to benchmark the transport.
//! - [`wire`]: the segment-to-segment and telemetry messages.
//! - [`process`]: the segment process (config, connection barrier, step loop).
//! - [`stale`]: the files of crashed earlier runs: liveness of a run, sweeping the dead.

pub mod baseline;
pub mod link;
pub mod names;
pub mod process;
pub mod stale;
pub mod wire;

pub use link::{Inbox, LinkCreateError, LinkError, Outbox, Peers, Stepped, WaitStrategy, Waker};
pub use names::{Kind, RunId};
