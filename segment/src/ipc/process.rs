//! The segment process: one segment of a distributed run.
//!
//! It reads its [`ProcessConfig`] (written by the coordinator), joins the run's services,
//! waits until its receivers and its sources are connected and the coordinator says start,
//! then runs the generic segment loop [`exchange::run_segment`] over a [`ShmPort`]: for
//! every communication step `k` it publishes its step-`k` [`Boundary`], waits (bounded)
//! for the step-`k` boundaries of its sources, advances its own subsystem with the very
//! same `LocalSegment::step` the in-process lockstep calls, and sends the interval's
//! telemetry to the coordinator. With an [`OverlapJob`] it runs the overlap scheme's loop
//! [`exchange::run_overlap_segment`] instead, over a port of [`WaveMessage`]s: one round
//! per sweep.

use std::path::Path;
use std::time::Duration;

use iceoryx2::prelude::{ipc, Node};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::checkpoint::CheckpointOutbox;
use super::error::{LinkCreateError, LinkError};
use super::housekeeping;
use super::names::{Kind, RunId, RunIdError};
use super::ports::{Inbox, Outbox, Peers, Receive, WaitStrategy};
use super::wire::{
    Boundary, IntervalReport, Start, Steer, Telemetry, TelemetryBatch, WaveMessage, COORDINATOR,
    FINISH_STEP,
};
use crate::exchange::{
    self, OverlapJob, OverlapLoopError, SegmentLoopError, SegmentPort, SteerResume, Stepped,
};
use crate::inputs::Clearance;
use crate::local::{LocalSegment, SegmentSpec, StepError};
use crate::model::Stimulus;
use crate::overlap::{ChainSpec, Checkpoint, OverlapError, OverlapSegment};

/// How often a segment checks that its coordinator is alive.
pub const COORDINATOR_CHECK: Duration = Duration::from_millis(100);

/// Fault injection for the reliability tests: `SEGMENT:STEP` in this environment variable
/// (inherited from `crawler run`) makes the first process of segment `SEGMENT` abort just
/// before it reports step `STEP`, after it published the round messages of that step's
/// window (a respawned process ignores it).
pub const FAULT_ENV: &str = "CRAWLER_FAULT_ABORT_AT";

/// The step of `SEGMENT:STEP` when `SEGMENT` is `id` ([`FAULT_ENV`]).
fn abort_step(value: &str, id: usize) -> Option<u64> {
    let (segment, step) = value.split_once(':')?;
    (segment.trim().parse::<usize>().ok()? == id).then_some(())?;
    step.trim().parse().ok()
}

/// Telemetry batches a segment on another host than the coordinator's may have sent
/// beyond the ones the coordinator has taken in (its acknowledgements on the start
/// service: [`Hub::acknowledge`](crate::exchange::Hub::acknowledge)). The link's carrier
/// drops arrivals beyond 64 frames a service that its relay has not taken yet, and a
/// segment that ran far ahead of a coordinator kept off the cores sent a burst that did
/// so. Half of it, so the acknowledgements' lag fits too.
pub const TELEMETRY_LEAD: usize = 32;

/// How often a segment waiting for the coordinator's acknowledgement looks for it.
const ACK_POLL: Duration = Duration::from_micros(200);

/// How often a segment waiting after its last step for the finish signal looks for it.
const LINGER_POLL: Duration = Duration::from_millis(2);

/// How often a segment waiting for the finish signal runs a liveness check
/// ([`Peers::check_liveness`]): a respawned receiver waits at most this long for its
/// history.
const LINGER_CHECK: Duration = Duration::from_millis(20);

// A Jacobi checkpoint follows a full telemetry batch, so its flush sends nothing more.
const _: () = assert!(super::wire::TELEMETRY_BATCH as u64 == exchange::CHECKPOINT_EVERY);

/// The longest a segment holds a report back to send it with later ones.
pub const TELEMETRY_HOLD: Duration = Duration::from_millis(50);

/// Everything a segment process needs, handed over as a JSON file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProcessConfig {
    /// The run id (isolates concurrent runs).
    pub run: String,
    /// This segment's part of the topology.
    pub spec: SegmentSpec,
    /// The overlap scheme's settings and chain (absent: the Jacobi scheme of `spec`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub overlap: Option<OverlapJob>,
    /// The segments that need this segment's messages.
    pub receivers: Vec<u32>,
    /// The host of a multi-host run this segment runs on: its iceoryx2 domain
    /// ([`housekeeping::config_on`]). Absent: the coordinator's host.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub host: Option<String>,
    /// How many subscribers its round messages have in its own domain before it starts:
    /// the receivers on its host, plus one for the relay when some are on other hosts.
    /// Absent: every receiver (a one-host run).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub subscribers: Option<usize>,
    /// `busy-poll` or `blocking`.
    pub strategy: Strategy,
    /// How long to wait for all connections.
    pub connect_timeout_ms: u64,
    /// How long one step may wait for its inputs.
    pub step_timeout_ms: u64,
    /// The coordinator's process id: a segment whose parent is no longer this process
    /// (the coordinator died and the segment was re-parented) stops.
    pub coordinator_pid: u32,
    /// A run open to other programs: take external pulses from the coordinator's steer
    /// service and integrate only as far as their clearance (`crate::inputs`).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub open: bool,
    /// A run with fail-over: publish a checkpoint after every window (overlap scheme) or
    /// every `exchange::CHECKPOINT_EVERY` steps (Jacobi), and wait for a source that died
    /// (the coordinator respawns it) instead of failing.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub failover: bool,
    /// A respawned segment: the checkpoint file (`overlap::Checkpoint` or
    /// `local::JacobiCheckpoint` bytes) to continue from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resume: Option<String>,
    /// A respawned segment of an open run: the steering it starts from (every pulse sent
    /// so far, the clearance, the next message), in place of the messages it took before.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resume_steer: Option<SteerResume>,
    /// Run free, paced by the wall clock at this many time units per second
    /// (`crawler run --clock wall --rate R`; the Jacobi scheme only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wall_rate: Option<f64>,
}

/// The wait strategy, as written in the config.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Strategy {
    /// Spin on receive (only while processes <= cores).
    BusyPoll,
    /// Sleep on the wake-up listener in short bounded slices.
    Blocking,
}

impl From<Strategy> for WaitStrategy {
    fn from(s: Strategy) -> Self {
        match s {
            Strategy::BusyPoll => WaitStrategy::BusyPoll,
            Strategy::Blocking => WaitStrategy::Blocking,
        }
    }
}

impl From<WaitStrategy> for Strategy {
    fn from(s: WaitStrategy) -> Self {
        match s {
            WaitStrategy::BusyPoll => Strategy::BusyPoll,
            WaitStrategy::Blocking => Strategy::Blocking,
        }
    }
}

/// Why a segment process stopped.
#[derive(Debug, Error)]
pub enum ProcessError {
    /// The config file could not be read.
    #[error("cannot read the segment config {path}")]
    Read {
        /// The file.
        path: String,
        /// The I/O failure.
        #[source]
        source: std::io::Error,
    },
    /// The config file is not valid.
    #[error("invalid segment config {path}")]
    Parse {
        /// The file.
        path: String,
        /// The JSON error.
        #[source]
        source: serde_json::Error,
    },
    /// The run id is not valid.
    #[error("invalid run id")]
    RunId(#[from] RunIdError),
    /// A port or service could not be created.
    #[error("segment {segment}: cannot join the run")]
    Create {
        /// Segment id.
        segment: usize,
        /// What failed.
        #[source]
        source: LinkCreateError,
    },
    /// Sending, receiving or waiting failed.
    #[error("segment {segment}: communication failed")]
    Link {
        /// Segment id.
        segment: usize,
        /// What failed.
        #[source]
        source: LinkError,
    },
    /// The local integration failed.
    #[error(transparent)]
    Step(#[from] StepError),
    /// The overlap scheme's local integration failed, or its chain cannot run.
    #[error(transparent)]
    Overlap(#[from] OverlapError),
    /// A waveform did not fit its message.
    #[error("segment {segment}: {source}")]
    WaveTooLong {
        /// Segment id.
        segment: usize,
        /// How long it was.
        #[source]
        source: exchange::WaveTooLong,
    },
    /// The coordinator died (this process was re-parented).
    #[error("segment {segment}: the coordinator (pid {pid}) is gone; stopping at step {step}")]
    CoordinatorGone {
        /// Segment id.
        segment: usize,
        /// The coordinator's pid.
        pid: u32,
        /// Steps done.
        step: u64,
    },
    /// A run open to other programs: the coordinator did not clear the next interval in
    /// time.
    #[error("segment {segment}: no clearance to integrate up to t = {t1} from the coordinator within {waited:?}")]
    NoClearance {
        /// Segment id.
        segment: usize,
        /// Where it needed to integrate to.
        t1: f64,
        /// How long it waited.
        waited: Duration,
    },
    /// A run open to other programs: a steer message is missing (the service is lossless
    /// and in order, so only a respawned segment whose history did not reach back could
    /// see this).
    #[error("segment {segment}: steer message {expected} is missing (got {got} next)")]
    SteerGap {
        /// Segment id.
        segment: usize,
        /// The message it needed.
        expected: u64,
        /// The message that came.
        got: u64,
    },
    /// The checkpoint to resume from cannot be read or is not this segment's.
    #[error("segment {segment}: cannot resume from {path}: {why}")]
    Resume {
        /// Segment id.
        segment: usize,
        /// The checkpoint file.
        path: String,
        /// What is wrong.
        why: String,
    },
    /// The coordinator did not say start in time.
    #[error("segment {segment}: no start from the coordinator within {waited:?}")]
    NoStart {
        /// Segment id.
        segment: usize,
        /// How long it waited.
        waited: Duration,
    },
    /// A segment on another host than the coordinator's: the coordinator did not take in
    /// its telemetry up to `step` in time ([`TELEMETRY_LEAD`]).
    #[error("segment {segment}: the coordinator took in no telemetry up to step {step} within {waited:?}")]
    NoAck {
        /// Segment id.
        segment: usize,
        /// The steps it waited to be taken in.
        step: u64,
        /// How long it waited.
        waited: Duration,
    },
}

/// Read a config file.
pub fn read_config(path: &Path) -> Result<ProcessConfig, ProcessError> {
    read_json(path)
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, ProcessError> {
    let text = std::fs::read_to_string(path).map_err(|source| ProcessError::Read {
        path: path.display().to_string(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|source| ProcessError::Parse {
        path: path.display().to_string(),
        source,
    })
}

/// Run one segment to the end of the run. When the coordinator died, the segment also
/// removes what dead nodes of the run left in shared memory (the last one out leaves
/// nothing).
pub fn run(cfg: &ProcessConfig) -> Result<(), ProcessError> {
    let result = run_inner(cfg);
    // Orphaned (whatever error surfaced first, e.g. a neighbour that stopped first):
    // nobody else will clean up, so every orphan tries.
    if result.is_err() && std::os::unix::process::parent_id() != cfg.coordinator_pid {
        if let Ok(run) = RunId::new(&cfg.run) {
            let _ = housekeeping::cleanup_on::<ipc::Service>(&run, cfg.host.as_deref());
        }
    }
    result
}

/// A segment process's [`SegmentPort`] over iceoryx2: its outbox of round messages `M`
/// (boundaries or waveforms), the peers it receives them from, its telemetry outbox, and
/// the coordinator liveness check.
pub struct ShmPort<M: Message = Boundary> {
    segment: usize,
    outbox: std::rc::Rc<Outbox<ipc::Service, M>>,
    peers: Peers<ipc::Service, M>,
    telemetry: Outbox<ipc::Service, TelemetryBatch>,
    /// Reports not sent yet, and when the first of them was held back.
    batch: Box<TelemetryBatch>,
    batch_since: std::time::Instant,
    strategy: WaitStrategy,
    deadline: Duration,
    coordinator_pid: u32,
    last_check: std::time::Instant,
    stamps: Telemetry,
    /// A run open to other programs: the steer inbox, the clearance so far and the number
    /// of the next message to take (a respawned segment skips those it was given).
    steer: Option<(Inbox<ipc::Service, Steer>, Clearance, u64)>,
    /// A run with fail-over: where the checkpoints go.
    checkpoints: Option<CheckpointOutbox>,
    /// The start signal's inbox, which also brings the finish signal.
    start: Inbox<ipc::Service, Start>,
    /// The free runs' common epoch (Unix ns, [`Start::epoch_ns`]).
    epoch_ns: u64,
    /// Fault injection for the reliability tests ([`FAULT_ENV`]): abort before reporting
    /// this step.
    abort_at: Option<u64>,
    /// On another host than the coordinator's (lockstep): the step counts reached by the
    /// last [`TELEMETRY_LEAD`] batches sent, oldest first.
    unacked: Option<std::collections::VecDeque<u64>>,
    /// The most steps the coordinator acknowledged having taken in.
    acked: u64,
    /// The finish signal came (while waiting for an acknowledgement).
    finished: bool,
    // Ports before the node: a port keeps the node's resources alive.
    _node: Node<ipc::Service>,
}

/// What a round carries over shared memory.
pub trait Message:
    Copy + std::fmt::Debug + iceoryx2::prelude::ZeroCopySend + Stepped + 'static
{
}
impl Message for Boundary {}
impl Message for WaveMessage {}

impl<M: Message> SegmentPort<M> for ShmPort<M> {
    type Error = ProcessError;

    fn publish(&mut self, message: &M) -> Result<(), ProcessError> {
        self.outbox.publish(message).map_err(|e| self.comm(e))?;
        self.stamps.published_ns = wall_ns();
        Ok(())
    }

    fn inputs(&mut self, k: u64) -> Result<&[M], ProcessError> {
        self.receive(k, Receive::Step)
    }

    fn newest(&mut self, k: u64) -> Result<&[M], ProcessError> {
        self.receive(k, Receive::Newest)
    }

    /// Held back until [`TELEMETRY_BATCH`](super::wire::TELEMETRY_BATCH) reports or
    /// [`TELEMETRY_HOLD`] have gathered (or the loop flushes).
    fn report(&mut self, report: &IntervalReport) -> Result<(), ProcessError> {
        if self.abort_at == Some(report.step) {
            std::process::abort();
        }
        self.stamps.report = *report;
        if self.batch.n == 0 {
            self.batch_since = std::time::Instant::now();
        }
        self.batch.push(self.stamps);
        if self.batch.is_full() || self.batch_since.elapsed() > TELEMETRY_HOLD {
            self.flush()?;
        }
        Ok(())
    }

    /// On another host than the coordinator's, a batch is sent only once the coordinator
    /// acknowledged the one [`TELEMETRY_LEAD`] batches before it.
    fn flush(&mut self) -> Result<(), ProcessError> {
        if self.batch.n == 0 {
            return Ok(());
        }
        let upto = self.batch.reports().last().map_or(0, |t| t.report.step + 1);
        let due = match &mut self.unacked {
            Some(q) if q.len() == TELEMETRY_LEAD => q.pop_front(),
            _ => None,
        };
        if let Some(step) = due {
            self.await_ack(step)?;
        }
        if let Some(q) = &mut self.unacked {
            q.push_back(upto);
        }
        let sent = self.telemetry.publish(&self.batch);
        self.batch.n = 0;
        sent.map_err(|e| self.comm(e))
    }

    /// Take the pulses that arrived; wait (polling, bounded by the step deadline) for a
    /// clearance up to `t1`. The coordinator grants a lead of time units ahead of the
    /// slowest segment, so the fast path, no receive at all, is the common one.
    fn steer(&mut self, t1: f64, take: &mut dyn FnMut(Stimulus)) -> Result<(), ProcessError> {
        match &self.steer {
            None => return Ok(()),
            Some((_, clear, _)) if clear.covers(t1) => return Ok(()),
            Some(_) => {}
        }
        // The coordinator clears as far as the reports it has: send them first.
        self.flush()?;
        let Some((inbox, clear, next)) = &mut self.steer else {
            return Ok(());
        };
        let segment = self.segment;
        let began = std::time::Instant::now();
        loop {
            while let Some(m) = inbox
                .try_recv()
                .map_err(|source| ProcessError::Link { segment, source })?
            {
                // A respawned segment's history replays messages it was given already.
                if m.seq < *next {
                    continue;
                }
                if m.seq > *next {
                    return Err(ProcessError::SteerGap {
                        segment,
                        expected: *next,
                        got: m.seq,
                    });
                }
                *next += 1;
                for &pulse in m.pulses() {
                    take(pulse);
                }
                clear.until = m.until;
            }
            if clear.covers(t1) {
                return Ok(());
            }
            if began.elapsed() > self.deadline {
                return Err(ProcessError::NoClearance {
                    segment,
                    t1,
                    waited: began.elapsed(),
                });
            }
            if std::os::unix::process::parent_id() != self.coordinator_pid {
                return Err(ProcessError::CoordinatorGone {
                    segment,
                    pid: self.coordinator_pid,
                    step: 0,
                });
            }
            std::thread::sleep(Duration::from_micros(100));
        }
    }

    fn wants_checkpoints(&self) -> bool {
        self.checkpoints.is_some()
    }

    fn checkpoint(&mut self, bytes: &[u8], window: u64) -> Result<(), ProcessError> {
        match &self.checkpoints {
            Some(out) => out.publish(bytes, window).map_err(|e| self.comm(e)),
            None => Ok(()),
        }
    }

    /// Every [`COORDINATOR_CHECK`]: is the coordinator still this process's parent?
    fn check(&mut self, k: u64) -> Result<(), ProcessError> {
        if self.last_check.elapsed() > COORDINATOR_CHECK {
            self.last_check = std::time::Instant::now();
            if std::os::unix::process::parent_id() != self.coordinator_pid {
                return Err(ProcessError::CoordinatorGone {
                    segment: self.segment,
                    pid: self.coordinator_pid,
                    step: k,
                });
            }
        }
        Ok(())
    }
}

impl<M: Message> ShmPort<M> {
    /// A run with fail-over, after the last step: wait for the coordinator's finish signal
    /// (every segment reported its last step) before exiting. A neighbour respawned
    /// meanwhile from a checkpoint before this segment's end repeats its last windows with
    /// this segment's messages of them: only a publisher that is still there hands them
    /// over as history (and each [`LINGER_CHECK`] hands them to a receiver that came). A
    /// segment that exited instead left that neighbour waiting for its deadline. Gives up
    /// (and exits) after the step deadline, or with an error once its parent is gone.
    fn linger(&mut self, cfg: &ProcessConfig) -> Result<(), ProcessError> {
        if !cfg.failover || self.finished {
            return Ok(());
        }
        let began = std::time::Instant::now();
        let mut checked = began;
        loop {
            self.take_signals()?;
            if self.finished {
                return Ok(());
            }
            if began.elapsed() > self.deadline {
                return Ok(());
            }
            if checked.elapsed() >= LINGER_CHECK {
                checked = std::time::Instant::now();
                let k = cfg.spec.steps();
                self.peers.check_liveness(k).map_err(|e| self.comm(e))?;
            }
            std::thread::sleep(LINGER_POLL);
        }
    }

    /// Take in what came on the start service since the start: acknowledgements (the most
    /// steps taken in, `acked`) and the finish signal, which acknowledges
    /// everything.
    fn take_signals(&mut self) -> Result<(), ProcessError> {
        while let Some(signal) = self.start.try_recv().map_err(|e| self.comm(e))? {
            if signal.step == FINISH_STEP {
                self.finished = true;
                self.acked = u64::MAX;
            } else {
                self.acked = self.acked.max(signal.step);
            }
        }
        Ok(())
    }

    /// Wait until the coordinator acknowledged having taken in `step` steps of every
    /// segment (bounded by the step deadline; the coordinator's liveness is checked).
    fn await_ack(&mut self, step: u64) -> Result<(), ProcessError> {
        let began = std::time::Instant::now();
        loop {
            self.take_signals()?;
            if self.acked >= step {
                return Ok(());
            }
            if began.elapsed() > self.deadline {
                return Err(ProcessError::NoAck {
                    segment: self.segment,
                    step,
                    waited: began.elapsed(),
                });
            }
            self.check(step)?;
            std::thread::sleep(ACK_POLL);
        }
    }

    fn receive(&mut self, k: u64, how: Receive) -> Result<&[M], ProcessError> {
        let segment = self.segment;
        let inputs = self
            .peers
            .receive(k, self.deadline, self.strategy, how)
            .map_err(|source| ProcessError::Link { segment, source })?;
        self.stamps.inputs_ns = wall_ns();
        Ok(inputs)
    }

    fn comm(&self, source: LinkError) -> ProcessError {
        ProcessError::Link {
            segment: self.segment,
            source,
        }
    }
}

fn run_inner(cfg: &ProcessConfig) -> Result<(), ProcessError> {
    housekeeping::init_logging();
    let id = cfg.spec.id;
    match &cfg.overlap {
        None => {
            let mut seg = LocalSegment::new(cfg.spec.clone());
            if let Some(path) = &cfg.resume {
                resume(id, path, |bytes| {
                    let c = crate::local::JacobiCheckpoint::from_bytes(bytes)
                        .map_err(|e| e.to_string())?;
                    seg.restore(&c).map_err(str::to_string)
                })?;
            }
            if let Some(r) = &cfg.resume_steer {
                seg.replace_stimuli(cfg.spec.stimuli.clone());
                for &pulse in &r.pulses {
                    seg.add_stimulus(pulse);
                }
            }
            let sources: Vec<u32> = seg.sources().iter().map(|&s| s as u32).collect();
            let mut port = connect::<Boundary>(cfg, Kind::Boundary, &sources)?;
            let result = match cfg.wall_rate {
                None => exchange::run_segment(&mut seg, &mut port),
                Some(rate) => {
                    let start = epoch_instant(port.epoch_ns, wall_ns());
                    exchange::run_segment_paced(&mut seg, &mut port, rate, start)
                }
            };
            result.map_err(|e| match e {
                SegmentLoopError::Port(e) => e,
                SegmentLoopError::Step(e) => ProcessError::Step(e),
            })?;
            port.linger(cfg)
        }
        Some(job) => {
            let chain: ChainSpec = read_json(Path::new(&job.chain_file))?;
            let stimuli = chain.stimuli.clone();
            let mut seg = OverlapSegment::new(chain, job.config, id)?;
            if let Some(path) = &cfg.resume {
                resume(id, path, |bytes| {
                    let c = Checkpoint::from_bytes(bytes).map_err(|e| e.to_string())?;
                    seg.restore(&c).map_err(|e| e.to_string())
                })?;
            }
            if let Some(r) = &cfg.resume_steer {
                seg.replace_stimuli(stimuli);
                for &pulse in &r.pulses {
                    seg.add_stimulus(pulse);
                }
            }
            let sources: Vec<u32> = seg.sources().iter().map(|&s| s as u32).collect();
            let mut port = connect::<WaveMessage>(cfg, Kind::Wave, &sources)?;
            exchange::run_overlap_segment(&mut seg, &mut port).map_err(|e| match e {
                OverlapLoopError::Port(e) => e,
                OverlapLoopError::Overlap(e) => ProcessError::Overlap(e),
                OverlapLoopError::TooLong { segment, source } => {
                    ProcessError::WaveTooLong { segment, source }
                }
            })?;
            port.linger(cfg)
        }
    }
}

/// A respawned segment `id` continues from the checkpoint file `path`: `restore` parses
/// its bytes and restores the segment from them; either failure is located.
fn resume(
    id: usize,
    path: &str,
    restore: impl FnOnce(&[u8]) -> Result<(), String>,
) -> Result<(), ProcessError> {
    let why = |why: String| ProcessError::Resume {
        segment: id,
        path: path.to_string(),
        why,
    };
    let bytes = std::fs::read(path).map_err(|e| why(e.to_string()))?;
    restore(&bytes).map_err(why)
}

/// Join the run: the round messages' outbox and peers (`kind`, from `sources`), the
/// telemetry outbox; wait for every connection and the start signal.
fn connect<M: Message>(
    cfg: &ProcessConfig,
    kind: Kind,
    sources: &[u32],
) -> Result<ShmPort<M>, ProcessError> {
    let run = RunId::new(&cfg.run)?;
    let id = cfg.spec.id;
    let me = id as u32;
    let create = |source| ProcessError::Create {
        segment: id,
        source,
    };
    let comm = |source| ProcessError::Link {
        segment: id,
        source,
    };
    let node =
        housekeeping::node_on::<ipc::Service>(&run, cfg.host.as_deref(), &format!("segment-{id}"))
            .map_err(create)?;
    let mut peers =
        Peers::<ipc::Service, M>::create(&node, &run, kind, me, sources).map_err(create)?;
    peers.watch_parent(cfg.coordinator_pid);
    let outbox = std::rc::Rc::new(
        Outbox::<ipc::Service, M>::create(&node, &run, kind, me, &cfg.receivers).map_err(create)?,
    );
    if cfg.failover {
        // A multi-host run (its configs say how many subscribers to wait for).
        peers.survive_peers(outbox.clone(), cfg.subscribers.is_some());
    }
    // Telemetry wakes nobody: the coordinator drains it in short sleeps, so a step costs
    // no extra wake-up of a third process (waking it every step made a 4-chain much
    // slower than the bare transport: BENCHMARKS.md).
    let telemetry =
        Outbox::<ipc::Service, TelemetryBatch>::create(&node, &run, Kind::Telemetry, me, &[])
            .map_err(create)?;
    let start = Inbox::<ipc::Service, Start>::create(&node, &run, Kind::Control, me, COORDINATOR)
        .map_err(create)?;
    let checkpoints = if cfg.failover {
        Some(CheckpointOutbox::create(&node, &run, me).map_err(create)?)
    } else {
        None
    };
    let steer = if cfg.open {
        let inbox = Inbox::<ipc::Service, Steer>::create(&node, &run, Kind::Steer, me, COORDINATOR)
            .map_err(create)?;
        let (clear, next) = match &cfg.resume_steer {
            Some(r) => (Clearance { until: r.until }, r.next_seq),
            None => (Clearance::none(), 0),
        };
        Some((inbox, clear, next))
    } else {
        None
    };
    let connect = Duration::from_millis(cfg.connect_timeout_ms);
    outbox
        .wait_for_subscribers(cfg.subscribers.unwrap_or(cfg.receivers.len()), connect)
        .map_err(comm)?;
    telemetry.wait_for_subscribers(1, connect).map_err(comm)?;
    if let Some(c) = &checkpoints {
        c.wait_for_coordinator(connect).map_err(comm)?;
    }
    peers.wait_for_publishers(connect).map_err(comm)?;
    // The start signal (replayed from the service's history if it came first).
    let began = std::time::Instant::now();
    let signal = loop {
        if let Some(signal) = start.try_recv().map_err(comm)? {
            break signal;
        }
        if began.elapsed() > connect {
            return Err(ProcessError::NoStart {
                segment: id,
                waited: began.elapsed(),
            });
        }
        std::thread::sleep(Duration::from_micros(200));
    };
    // `start` stays subscribed until the run ends (in the port), as the coordinator expects.
    Ok(ShmPort {
        segment: id,
        outbox,
        peers,
        telemetry,
        strategy: WaitStrategy::from(cfg.strategy),
        deadline: Duration::from_millis(cfg.step_timeout_ms),
        coordinator_pid: cfg.coordinator_pid,
        last_check: std::time::Instant::now(),
        stamps: Telemetry::default(),
        batch: Box::default(),
        batch_since: std::time::Instant::now(),
        steer,
        checkpoints,
        start,
        epoch_ns: signal.epoch_ns,
        abort_at: if cfg.resume.is_none() {
            std::env::var(FAULT_ENV)
                .ok()
                .and_then(|v| abort_step(&v, id))
        } else {
            None
        },
        unacked: (cfg.host.is_some() && cfg.wall_rate.is_none())
            .then(|| std::collections::VecDeque::with_capacity(TELEMETRY_LEAD)),
        acked: 0,
        finished: false,
        _node: node,
    })
}

/// The common epoch `epoch_ns` as this process's instant, the wall clock reading
/// `now_ns`: ahead of now at the run's start, behind it for a segment respawned (or
/// started late) in a free run, which then steps at once until it has caught up.
fn epoch_instant(epoch_ns: u64, now_ns: u64) -> std::time::Instant {
    let now = std::time::Instant::now();
    if epoch_ns >= now_ns {
        now + Duration::from_nanos(epoch_ns - now_ns)
    } else {
        let behind = Duration::from_nanos(now_ns - epoch_ns);
        now.checked_sub(behind).unwrap_or(now)
    }
}

/// The wall clock in ns since the Unix epoch (one clock for every process of the machine,
/// so the coordinator can subtract one segment's times from another's).
fn wall_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `CRAWLER_FAULT_ABORT_AT` names one segment and one step; anything else arms
    /// nothing.
    #[test]
    fn the_fault_variable_names_one_segment_and_step() {
        assert_eq!(abort_step("2:190", 2), Some(190));
        assert_eq!(abort_step(" 2 : 190 ", 2), Some(190));
        assert_eq!(abort_step("2:190", 3), None);
        assert_eq!(abort_step("2", 2), None);
        assert_eq!(abort_step("x:190", 2), None);
        assert_eq!(abort_step("2:-1", 2), None);
    }

    /// A free run's epoch in the past (a respawned segment) lies behind now, so the
    /// segment is late and catches up, rather than pacing itself from its own start.
    #[test]
    fn a_past_epoch_is_behind_now_and_a_future_one_ahead() {
        let now_ns = wall_ns();
        let before = std::time::Instant::now();
        let ahead = epoch_instant(now_ns + 1_500_000_000, now_ns);
        let behind = epoch_instant(now_ns - 2_000_000_000, now_ns);
        let after = std::time::Instant::now();
        let s = |d: Duration| d.as_secs_f64();
        assert!(
            s(ahead - before) >= 1.5 && s(ahead - after) <= 1.5,
            "{ahead:?}"
        );
        assert!(
            s(before - behind) <= 2.0 && s(after - behind) >= 2.0,
            "{behind:?}"
        );
    }
}
