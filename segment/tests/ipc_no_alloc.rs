//! The lockstep fast path allocates (almost) nothing: `recv_step` with the messages
//! already queued allocates nothing, and publishing (copy into shared memory, wake the
//! receivers) allocates only what iceoryx2 0.10 itself allocates per loan (one small `Arc`
//! for the loaned sample's shared state, `ChunkMutSharedState::new`). A counting global
//! allocator watches 200 steps of two segments after a warm-up.
#![cfg(feature = "ipc")]

use std::time::Duration;

use iceoryx2::prelude::*;
use iceoryx2::service::Service;
use segment::ipc::baseline::LineMessage;
use segment::ipc::housekeeping as link;
use segment::ipc::names::{Kind, RunId};
use segment::ipc::{Outbox, Peers, WaitStrategy};

mod common;

fn allocations() -> usize {
    common::allocations()
}

/// Returns (allocations while publishing, allocations while receiving, messages published).
fn allocations_during_steps<S: Service>(strategy: WaitStrategy) -> (usize, usize, usize) {
    let run = RunId::unique();
    let counts = {
        let node0 = link::node::<S>(&run, "seg-0").unwrap();
        let node1 = link::node::<S>(&run, "seg-1").unwrap();
        let mut peers0 =
            Peers::<S, LineMessage>::create(&node0, &run, Kind::Boundary, 0, &[1]).unwrap();
        let mut peers1 =
            Peers::<S, LineMessage>::create(&node1, &run, Kind::Boundary, 1, &[0]).unwrap();
        let out0 = Outbox::<S, LineMessage>::create(&node0, &run, Kind::Boundary, 0, &[1]).unwrap();
        let out1 = Outbox::<S, LineMessage>::create(&node1, &run, Kind::Boundary, 1, &[0]).unwrap();
        let deadline = Duration::from_secs(20);
        let (mut publishing, mut receiving, mut published) = (0, 0, 0);
        for k in 0..210 {
            let a = allocations();
            out0.publish(&LineMessage::new(0, k)).unwrap();
            out1.publish(&LineMessage::new(1, k)).unwrap();
            let b = allocations();
            let ok0 = peers0.recv_step(k, deadline, strategy).unwrap()[0].is(1, k);
            let ok1 = peers1.recv_step(k, deadline, strategy).unwrap()[0].is(0, k);
            let c = allocations();
            assert!(ok0 && ok1, "step {k}");
            if k >= 10 {
                publishing += b - a;
                receiving += c - b;
                published += 2;
            }
        }
        (publishing, receiving, published)
    };
    link::cleanup::<S>(&run).unwrap();
    counts
}

#[test]
fn lockstep_fast_path_allocates_nothing_of_its_own() {
    for strategy in [WaitStrategy::Blocking, WaitStrategy::BusyPoll] {
        for (name, (publishing, receiving, published)) in [
            (
                "local",
                allocations_during_steps::<local::Service>(strategy),
            ),
            ("ipc", allocations_during_steps::<ipc::Service>(strategy)),
        ] {
            assert_eq!(receiving, 0, "{name}, {strategy}: recv_step allocated");
            assert!(
                publishing <= published,
                "{name}, {strategy}: {publishing} allocations for {published} messages"
            );
        }
    }
}
