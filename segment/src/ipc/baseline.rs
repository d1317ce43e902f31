//! The bare neighbour lockstep, for benchmarks: participants `0..P` on a line, each
//! exchanging one 64-byte message per step with its neighbours `i - 1` and `i + 1`.
//!
//! Step k of participant i: publish its step-k message, wait for the step-k messages of its
//! neighbours, check them. No physics: what it measures is the transport alone.

use std::time::{Duration, Instant};

use iceoryx2::prelude::ZeroCopySend;
use iceoryx2::service::Service;

use super::error::LinkError;
use super::housekeeping::{self, CleanupError};
use super::names::{Kind, RunId};
use super::ports::{Outbox, Peers, WaitStrategy};
use crate::exchange::{ExchangeError, Stepped};

/// How long a participant waits for its neighbours to connect.
pub const CONNECT_DEADLINE: Duration = Duration::from_secs(20);
/// How long a participant waits for one step's messages (generous: the machine may stall
/// for a few 100 ms, docs/transport.md).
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
/// [`ExchangeError::Corrupt`].
pub fn line_participant<S: Service>(
    run: &RunId,
    id: u32,
    processes: u32,
    steps: u64,
    strategy: WaitStrategy,
) -> Result<Duration, LinkError> {
    let neighbours = line_neighbours(id, processes);
    let node = housekeeping::node::<S>(run, &format!("line-{id}"))?;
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
                return Err(ExchangeError::Corrupt {
                    segment: id,
                    source_segment: from,
                    step: k,
                    detail: format!("expected {:?}, got {message:?}", LineMessage::new(from, k)),
                }
                .into());
            }
        }
    }
    Ok(start.elapsed())
}

/// [`line_participant`] as a separate process (`ipc::Service`), with the transport's
/// logging set up: what the hidden `crawler baseline` subcommand runs.
pub fn line_process(
    run: &RunId,
    id: u32,
    processes: u32,
    steps: u64,
    strategy: WaitStrategy,
) -> Result<Duration, LinkError> {
    housekeeping::init_logging();
    line_participant::<iceoryx2::prelude::ipc::Service>(run, id, processes, steps, strategy)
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
        source: LinkError,
    },
    /// A participant's thread panicked.
    #[error("the thread of participant {id} panicked")]
    Panicked {
        /// The participant.
        id: u32,
    },
    /// The run's leftovers could not be removed.
    #[error("could not clean up after the run")]
    Cleanup(#[source] CleanupError),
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
    housekeeping::cleanup::<S>(&run).map_err(BaselineError::Cleanup)?;
    // When one participant fails its neighbours time out waiting for it: report the cause.
    let is_consequence = |e: &BaselineError| {
        matches!(
            e,
            BaselineError::Participant {
                source: LinkError::Exchange(
                    ExchangeError::Timeout { .. } | ExchangeError::PeerDied { .. },
                ),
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

/// Failures of [`line_of_processes`].
#[derive(Debug, thiserror::Error)]
pub enum LineProcessesError {
    /// A participant could not be started or waited for.
    #[error("cannot run a baseline participant")]
    Spawn(#[from] std::io::Error),
    /// A participant failed.
    #[error("a baseline participant failed: {0}")]
    Participant(String),
    /// A participant printed something that is not its stepping time.
    #[error("a baseline participant printed {0:?}, not its stepping time in seconds")]
    Output(String),
}

/// The bare line of `processes` participants for `steps` steps as child processes
/// (`exe baseline --run R --id I --processes P --steps K --strategy S`, which calls
/// [`line_process`]), with the wait strategy a run of `processes + 1` processes would use
/// (the coordinator counts too). Returns the steps per second of the slowest participant
/// and the strategy.
pub fn line_of_processes(
    exe: &std::path::Path,
    processes: usize,
    steps: u64,
) -> Result<(f64, WaitStrategy), LineProcessesError> {
    let strategy = WaitStrategy::choose(processes + 1, super::hub::cores());
    let run = RunId::unique();
    let children: Vec<_> = (0..processes)
        .map(|id| {
            std::process::Command::new(exe)
                .arg("baseline")
                .args(["--run", run.as_str()])
                .args(["--id", &id.to_string()])
                .args(["--processes", &processes.to_string()])
                .args(["--steps", &steps.to_string()])
                .args(["--strategy", &strategy.to_string()])
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn()
        })
        .collect::<Result<_, _>>()?;
    let mut slowest = 0.0f64;
    let mut failure = None;
    for c in children {
        let out = c.wait_with_output()?;
        if !out.status.success() {
            failure.get_or_insert_with(|| {
                LineProcessesError::Participant(String::from_utf8_lossy(&out.stderr).into_owned())
            });
            continue;
        }
        let text = String::from_utf8_lossy(&out.stdout).trim().to_string();
        match text.parse::<f64>() {
            Ok(secs) => slowest = slowest.max(secs),
            Err(_) => {
                failure.get_or_insert(LineProcessesError::Output(text));
            }
        }
    }
    let _ = housekeeping::cleanup::<iceoryx2::prelude::ipc::Service>(&run);
    match failure {
        Some(e) => Err(e),
        None => Ok((steps as f64 / slowest, strategy)),
    }
}
