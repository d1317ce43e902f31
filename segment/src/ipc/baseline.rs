//! The bare neighbour lockstep, for benchmarks: participants `0..P` on a line, each
//! exchanging one 64-byte message per step with its neighbours `i - 1` and `i + 1`.
//!
//! Step k of participant i: publish its step-k message, wait for the step-k messages of its
//! neighbours, check them. No physics: what it measures is the transport alone.

use std::time::{Duration, Instant};

use iceoryx2::prelude::ZeroCopySend;
use iceoryx2::service::Service;

use super::link::{self, Outbox, Peers, Stepped, WaitStrategy};
use super::names::{Kind, RunId};

/// How long a participant waits for its neighbours to connect.
pub const CONNECT_DEADLINE: Duration = Duration::from_secs(20);
/// How long a participant waits for one step's messages (generous: the machine may stall
/// for a few 100 ms, IPC-NOTES pitfall 8).
pub const STEP_DEADLINE: Duration = Duration::from_secs(20);

/// The 64-byte baseline message. `data[j]` is a function of (sender, step, j), so a receiver
/// can check every byte it got.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
pub struct LineMessage {
    /// The communication step.
    pub step: u64,
    /// The sending participant.
    pub from: u32,
    /// Always 0 (explicit padding).
    pub reserved: u32,
    /// `data[j] = pattern(from, step, j)`.
    pub data: [u64; 6],
}

const _: () = assert!(std::mem::size_of::<LineMessage>() == 64);

impl LineMessage {
    /// The message participant `from` sends at `step`.
    pub fn new(from: u32, step: u64) -> Self {
        let mut data = [0; 6];
        for (j, d) in data.iter_mut().enumerate() {
            *d = Self::pattern(from, step, j);
        }
        Self {
            step,
            from,
            reserved: 0,
            data,
        }
    }

    /// The content of `data[j]`: distinct for every sender, step and index.
    pub fn pattern(from: u32, step: u64, j: usize) -> u64 {
        (u64::from(from) << 48) ^ step.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ (j as u64 + 1)
    }

    /// Whether this is exactly the message `from` sends at `step`.
    pub fn is(&self, from: u32, step: u64) -> bool {
        *self == Self::new(from, step)
    }
}

impl Stepped for LineMessage {
    fn step(&self) -> u64 {
        self.step
    }
}

/// The line neighbours of participant `id` among `processes`: `id - 1` (if any), then
/// `id + 1` (if any).
pub fn line_neighbours(id: u32, processes: u32) -> Vec<u32> {
    let mut n = Vec::with_capacity(2);
    if id > 0 {
        n.push(id - 1);
    }
    if id + 1 < processes {
        n.push(id + 1);
    }
    n
}

/// Runs participant `id` of a line of `processes` for `steps` steps and returns the time
/// from the start barrier to the end of the last step.
///
/// The start barrier: the participant's outbox sees all its neighbours' subscribers and its
/// inboxes see all its neighbours' publishers (bounded by [`CONNECT_DEADLINE`]). Every
/// received message is checked against [`LineMessage::new`]; a mismatch is
/// [`LinkError::Corrupt`](link::LinkError::Corrupt).
pub fn line_participant<S: Service>(
    run: &RunId,
    id: u32,
    processes: u32,
    steps: u64,
    strategy: WaitStrategy,
) -> Result<Duration, link::LinkError> {
    let neighbours = line_neighbours(id, processes);
    let node = link::node::<S>(run, &format!("line-{id}"))?;
    let mut peers = Peers::<S, LineMessage>::create(&node, run, Kind::Boundary, id, &neighbours)?;
    let outbox = Outbox::<S, LineMessage>::create(&node, run, Kind::Boundary, id, &neighbours)?;
    outbox.wait_for_subscribers(neighbours.len(), CONNECT_DEADLINE)?;
    peers.wait_for_publishers(CONNECT_DEADLINE)?;

    let start = Instant::now();
    for k in 0..steps {
        outbox.publish(&LineMessage::new(id, k))?;
        let received = peers.recv_step(k, STEP_DEADLINE, strategy)?;
        for (message, &from) in received.iter().zip(&neighbours) {
            if !message.is(from, k) {
                return Err(link::LinkError::Corrupt {
                    segment: id,
                    source_segment: from,
                    step: k,
                    detail: format!("expected {:?}, got {message:?}", LineMessage::new(from, k)),
                });
            }
        }
    }
    Ok(start.elapsed())
}

/// Failures of [`run_line_in_threads`].
#[derive(Debug, thiserror::Error)]
pub enum BaselineError {
    /// A participant failed.
    #[error("participant {id} of the line failed")]
    Participant {
        /// The participant.
        id: u32,
        /// Its failure.
        #[source]
        source: link::LinkError,
    },
    /// A participant's thread panicked.
    #[error("the thread of participant {id} panicked")]
    Panicked {
        /// The participant.
        id: u32,
    },
    /// The run's leftovers could not be removed.
    #[error("could not clean up after the run")]
    Cleanup(#[source] link::CleanupError),
}

/// Runs a line of `processes` participants as threads of this process (each with its own
/// node, like separate processes) for `steps` steps on a fresh run id, cleans up, and
/// returns steps per second of the slowest participant.
pub fn run_line_in_threads<S: Service + 'static>(
    processes: u32,
    steps: u64,
    strategy: WaitStrategy,
) -> Result<f64, BaselineError> {
    let run = RunId::unique();
    let handles: Vec<_> = (0..processes)
        .map(|id| {
            let run = run.clone();
            std::thread::spawn(move || line_participant::<S>(&run, id, processes, steps, strategy))
        })
        .collect();
    let mut slowest = Duration::ZERO;
    let mut errors = Vec::new();
    for (id, handle) in (0..processes).zip(handles) {
        match handle.join() {
            Ok(Ok(elapsed)) => slowest = slowest.max(elapsed),
            Ok(Err(source)) => errors.push(BaselineError::Participant { id, source }),
            Err(_) => errors.push(BaselineError::Panicked { id }),
        }
    }
    link::cleanup::<S>(&run).map_err(BaselineError::Cleanup)?;
    // When one participant fails its neighbours time out waiting for it: report the cause.
    let is_consequence = |e: &BaselineError| {
        matches!(
            e,
            BaselineError::Participant {
                source: link::LinkError::Timeout { .. } | link::LinkError::PeerDied { .. },
                ..
            }
        )
    };
    if let Some(i) = errors
        .iter()
        .position(|e| !is_consequence(e))
        .or((!errors.is_empty()).then_some(0))
    {
        return Err(errors.swap_remove(i));
    }
    Ok(steps as f64 / slowest.as_secs_f64().max(f64::MIN_POSITIVE))
}
