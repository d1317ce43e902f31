//! The seam between a segment and whatever carries its messages.
//!
//! A segment of the co-simulation (docs/cosim.md) needs four things from the outside world,
//! whatever the transport: publish my boundary for step `k`, give me my sources' step-`k`
//! boundaries, take my interval report, and tell me when someone I depend on has died.
//! [`SegmentPort`] is exactly that; [`run_segment`] (with its halves [`publish`] and
//! [`advance`]) is the one segment loop that drives any port, calling the same
//! [`LocalSegment::step`] every runner calls.
//!
//! The overlap scheme (docs/overlap.md) drives the same kind of port with waveform
//! messages instead of boundaries ([`SegmentPort<WaveMessage>`], [`run_overlap_segment`]):
//! one round per sweep.
//!
//! Ports:
//! - [`in_process::InProcess`]: all segments of a chain in one process (the in-process
//!   lockstep); boundaries are handed over in memory.
//! - `crate::ipc` (cargo feature `ipc`, on by default): one process per segment over
//!   shared memory; its receive side matches steps with [`StepMatcher`].
//!
//! The coordinator's end of a distributed run is [`Hub`]: it starts the segments and drains
//! their telemetry, with the transport's own timestamps ([`Stamps`]) beside each report.
//!
//! Nothing here knows a transport: this module builds with `--no-default-features`.

pub mod in_process;
pub mod matcher;
pub mod open;
pub mod run_id;
pub mod wave;

pub use matcher::{
    ExchangeError, Feed, StepMatcher, Stepped, WaitClock, LIVENESS_PERIOD, MAX_TICK, WAIT_SLICE,
};
pub use open::{StateHeader, Steer, SteerResume, STEER_PULSES};
pub use run_id::{RunId, RunIdError};
pub use wave::{WaveMessage, WaveTooLong, WAVE_NODES};

use crate::inputs::ExternalInput;
use crate::local::{Boundary, IntervalReport, LocalSegment, StepError};
use crate::model::Stimulus;
use crate::overlap::{OverlapConfig, OverlapError, OverlapSegment, Wave};

/// What a segment process of the overlap scheme runs beyond its own spec: the scheme's
/// settings and the file (written once per run by the coordinator) holding the whole
/// chain's [`ChainSpec`](crate::overlap::ChainSpec) as JSON.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OverlapJob {
    /// The scheme's settings.
    pub config: OverlapConfig,
    /// The chain's spec file.
    pub chain_file: String,
}

/// One segment's connection to its neighbours and to whoever assembles the run. `M` is
/// the message of a round: the Jacobi scheme's [`Boundary`] (the default) or the overlap
/// scheme's [`WaveMessage`].
pub trait SegmentPort<M = Boundary> {
    /// What can go wrong on this transport.
    type Error: std::error::Error + Send + Sync + 'static;

    /// Publish my message (it carries its step `k`) to every segment that needs it.
    fn publish(&mut self, message: &M) -> Result<(), Self::Error>;

    /// The step-`k` messages of my sources, in the order of the segment's sources
    /// ([`LocalSegment::sources`], [`OverlapSegment::sources`]). Waits, bounded, for
    /// missing ones; an error says who is missing, died or left.
    fn inputs(&mut self, k: u64) -> Result<&[M], Self::Error>;

    /// The newest messages of my sources that have arrived, whatever their step (a
    /// free-running segment at step `k`, [`run_segment_paced`]), waiting only for a
    /// source that has sent nothing yet. The default, for a port whose messages are always
    /// all there (in process), is [`inputs`](Self::inputs).
    fn newest(&mut self, k: u64) -> Result<&[M], Self::Error> {
        self.inputs(k)
    }

    /// Hand over the report of the interval just integrated (telemetry). A port may hold
    /// reports back to send several at once, until [`flush`](Self::flush).
    fn report(&mut self, report: &IntervalReport) -> Result<(), Self::Error>;

    /// Send the reports held back. The segment loops call it after every window of the
    /// overlap scheme and when they end (also on an error); a port also flushes on its
    /// own before it waits for anything but its neighbours. The default holds nothing.
    fn flush(&mut self) -> Result<(), Self::Error> {
        Ok(())
    }

    /// Called before every step: an error when whoever runs the chain is gone. The default
    /// has nothing to check.
    fn check(&mut self, _k: u64) -> Result<(), Self::Error> {
        Ok(())
    }

    /// Called before integrating up to `t1`: hand every external pulse that has arrived to
    /// `take`, and return only once every pulse starting before `t1` has
    /// ([`crate::inputs::Clearance`]); waits, bounded, for the clearance. The default (a
    /// run closed to other programs) has none.
    fn steer(&mut self, _t1: f64, _take: &mut dyn FnMut(Stimulus)) -> Result<(), Self::Error> {
        Ok(())
    }

    /// A run with fail-over: whether the segment loop should hand over a checkpoint after
    /// every window ([`checkpoint`](Self::checkpoint)). The default: no.
    fn wants_checkpoints(&self) -> bool {
        false
    }

    /// Take the segment's checkpoint (`overlap::Checkpoint` bytes after `window` windows,
    /// or `local::JacobiCheckpoint` bytes after `window` communication steps).
    fn checkpoint(&mut self, _bytes: &[u8], _window: u64) -> Result<(), Self::Error> {
        Ok(())
    }
}

/// Why a segment's loop stopped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SegmentLoopError<E: std::error::Error + 'static> {
    /// The transport failed (or a peer died, or the coordinator is gone).
    #[error(transparent)]
    Port(E),
    /// The local integration failed; its report was handed over first.
    #[error(transparent)]
    Step(#[from] StepError),
}

/// The first half of a communication step: publish the boundary for step
/// [`LocalSegment::next_step`].
pub fn publish<P: SegmentPort>(seg: &LocalSegment, port: &mut P) -> Result<(), P::Error> {
    port.publish(&seg.boundary())
}

/// The second half: take the step-`k` inputs (a free-running segment: the newest that
/// have arrived, [`SegmentPort::newest`]), integrate the interval, hand over its report
/// (also when the integration failed: it holds what was reached).
pub fn advance<P: SegmentPort>(
    seg: &mut LocalSegment,
    port: &mut P,
    report: &mut IntervalReport,
) -> Result<(), SegmentLoopError<P::Error>> {
    let k = seg.next_step();
    let t1 = seg.spec().time_of(k + 1);
    port.steer(t1, &mut |pulse| seg.add_stimulus(pulse))
        .map_err(SegmentLoopError::Port)?;
    let inputs = if seg.is_free() {
        port.newest(k)
    } else {
        port.inputs(k)
    };
    let inputs = inputs.map_err(SegmentLoopError::Port)?;
    let result = seg.step(inputs, report);
    port.report(report).map_err(SegmentLoopError::Port)?;
    result.map_err(SegmentLoopError::Step)
}

/// One segment's whole run: for every remaining step, check, publish, advance; then
/// flush the telemetry (also when a step failed: its report goes out).
pub fn run_segment<P: SegmentPort>(
    seg: &mut LocalSegment,
    port: &mut P,
) -> Result<(), SegmentLoopError<P::Error>> {
    let mut report = IntervalReport::default();
    let mut checkpoint = Vec::new();
    let mut steps = || {
        for k in seg.next_step()..seg.spec().steps() {
            port.check(k).map_err(SegmentLoopError::Port)?;
            publish(seg, port).map_err(SegmentLoopError::Port)?;
            advance(seg, port, &mut report)?;
            checkpoint_if_due(seg, port, &mut checkpoint)?;
        }
        Ok(())
    };
    let result = steps();
    let flushed = port.flush().map_err(SegmentLoopError::Port);
    result.and(flushed)
}

/// Fail-over: a checkpoint every [`CHECKPOINT_EVERY`] steps, after their telemetry (a
/// checkpoint never runs ahead of the reports it implies), written into `buffer`.
fn checkpoint_if_due<P: SegmentPort>(
    seg: &LocalSegment,
    port: &mut P,
    buffer: &mut Vec<u8>,
) -> Result<(), SegmentLoopError<P::Error>> {
    if port.wants_checkpoints() && seg.next_step().is_multiple_of(CHECKPOINT_EVERY) {
        port.flush().map_err(SegmentLoopError::Port)?;
        seg.checkpoint_into(buffer);
        port.checkpoint(buffer, seg.next_step())
            .map_err(SegmentLoopError::Port)?;
    }
    Ok(())
}

/// Communication steps between two checkpoints of a Jacobi segment with fail-over. A
/// respawned segment repeats the steps after its checkpoint with its sources' messages of
/// those steps, which their services keep as history (`ipc::BOUNDARY_HISTORY`, twice
/// this): a source is at most one step ahead of the segment that died, so it needs at most
/// this many plus 2 (one checkpoint more when segments restart together). As many steps as
/// a telemetry batch (`ipc::wire::TELEMETRY_BATCH`): the flush before a checkpoint is then
/// the batch's own, and fail-over adds one message every 16 steps.
pub const CHECKPOINT_EVERY: u64 = 16;

/// One segment's whole run free, paced by the wall clock (`crawler run --clock wall
/// --rate R`): step `k` starts at `start + t_k / rate` (at once when it is late), takes the
/// newest inputs that have arrived ([`SegmentPort::newest`]: of any step; the first step
/// waits for every source's first message) and holds them ([`LocalSegment::run_free`]).
pub fn run_segment_paced<P: SegmentPort>(
    seg: &mut LocalSegment,
    port: &mut P,
    rate: f64,
    start: std::time::Instant,
) -> Result<(), SegmentLoopError<P::Error>> {
    seg.run_free();
    let mut report = IntervalReport::default();
    let mut checkpoint = Vec::new();
    let mut steps = || {
        for k in seg.next_step()..seg.spec().steps() {
            let tick = start + std::time::Duration::from_secs_f64(seg.spec().time_of(k) / rate);
            if let Some(ahead) = tick.checked_duration_since(std::time::Instant::now()) {
                std::thread::sleep(ahead);
            }
            port.check(k).map_err(SegmentLoopError::Port)?;
            publish(seg, port).map_err(SegmentLoopError::Port)?;
            advance(seg, port, &mut report)?;
            // A respawned segment continues from its checkpoint, late: it steps at once
            // until it has caught up with the clock.
            checkpoint_if_due(seg, port, &mut checkpoint)?;
        }
        Ok(())
    };
    let result = steps();
    let flushed = port.flush().map_err(SegmentLoopError::Port);
    result.and(flushed)
}

/// Why an overlap segment's loop stopped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OverlapLoopError<E: std::error::Error + 'static> {
    /// The transport failed (or a peer died, or the coordinator is gone).
    #[error(transparent)]
    Port(E),
    /// The local integration failed.
    #[error(transparent)]
    Overlap(#[from] OverlapError),
    /// The waveform does not fit a message (the topology check caps its nodes first).
    #[error("segment {segment}: {source}")]
    TooLong {
        /// Segment id.
        segment: usize,
        /// How long it was.
        #[source]
        source: WaveTooLong,
    },
}

/// One overlap segment's whole run (docs/overlap.md): for every window, `sweeps` rounds of
/// check, sweep, publish the own waveform as round `window * sweeps + sweep - 1`, take the
/// sources' waveforms of that round; then accept the window and hand over its reports. The
/// in-process [`Overlap`](crate::overlap::Overlap) computes the same bits (tested).
pub fn run_overlap_segment<P: SegmentPort<WaveMessage>>(
    seg: &mut OverlapSegment,
    port: &mut P,
) -> Result<(), OverlapLoopError<P::Error>> {
    let id = seg.id();
    let sources = seg.sources().to_vec();
    let sweeps = seg.sweeps() as u64;
    let mut wave = Wave::with_capacity(WAVE_NODES);
    // Round numbers go on from the windows already done (a segment restored from a
    // checkpoint).
    let mut step = seg.windows_done() * sweeps;
    let mut checkpoint = Vec::new();
    for _ in seg.windows_done()..seg.windows() {
        let t1 = seg.window_end();
        port.steer(t1, &mut |pulse| seg.add_stimulus(pulse))
            .map_err(OverlapLoopError::Port)?;
        for _ in 0..sweeps {
            port.check(step).map_err(OverlapLoopError::Port)?;
            let message = WaveMessage::pack(step, id, seg.sweep()?).map_err(|source| {
                OverlapLoopError::TooLong {
                    segment: id,
                    source,
                }
            })?;
            port.publish(&message).map_err(OverlapLoopError::Port)?;
            let inputs = port.inputs(step).map_err(OverlapLoopError::Port)?;
            for (&j, m) in sources.iter().zip(inputs) {
                m.unpack_into(&mut wave);
                seg.take(j, &wave);
            }
            step += 1;
        }
        for report in seg.accept() {
            port.report(report).map_err(OverlapLoopError::Port)?;
        }
        port.flush().map_err(OverlapLoopError::Port)?;
        // After the telemetry: a checkpoint never runs ahead of the reports it implies.
        if port.wants_checkpoints() {
            seg.checkpoint_into(&mut checkpoint);
            port.checkpoint(&checkpoint, seg.windows_done())
                .map_err(OverlapLoopError::Port)?;
        }
    }
    Ok(())
}

/// Timestamps a transport puts beside a report, for measuring it inside a running chain
/// (not part of the results).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Stamps {
    /// Wall clock (ns since the Unix epoch) when the segment published its step-`k`
    /// boundary.
    pub published_ns: u64,
    /// Wall clock (ns since the Unix epoch) when its last step-`k` input had arrived.
    pub inputs_ns: u64,
}

/// The coordinator's end of a distributed run's transport.
pub trait Hub {
    /// What can go wrong on this transport.
    type Error: std::error::Error + Send + Sync + 'static;

    /// The segments (ids) whose telemetry is not connected yet; connects the ones that are.
    fn unconnected(&mut self) -> Result<Vec<usize>, Self::Error>;

    /// In a multi-host run, the start signal has this many subscribers on the
    /// coordinator's host (its segments there, plus the relay); by default, one per
    /// segment.
    fn expect_start_subscribers(&mut self, _subscribers: usize) {}

    /// Whether every segment subscribed to the start signal (the coordinator checks this
    /// while it watches its children, so a segment that dies before it subscribed is
    /// respawned or reported instead of making [`start`](Self::start) wait). By default,
    /// yes.
    fn start_ready(&mut self) -> Result<bool, Self::Error> {
        Ok(true)
    }

    /// Tell every segment to start stepping (once all are connected). Called again while
    /// some segment has reported nothing: a repeat must be harmless to the segments that
    /// started, and reaches one that missed the first.
    fn start(&mut self) -> Result<(), Self::Error>;

    /// A multi-host run: tell the segments that every segment's telemetry up to `step`
    /// steps has been taken in (segments on other hosts wait for it before they run too
    /// far ahead of the coordinator). A repeat is harmless.
    fn acknowledge(&mut self, step: u64) -> Result<(), Self::Error>;

    /// A run with fail-over, once every segment reported its last step: tell the segments
    /// waiting after theirs to exit. A repeat is harmless.
    fn finish(&mut self) -> Result<(), Self::Error>;

    /// Hand every report that has arrived, in arrival order per segment, to `sink`; returns
    /// how many there were. Never blocks.
    fn drain(
        &mut self,
        sink: &mut dyn FnMut(&IntervalReport, Stamps),
    ) -> Result<usize, Self::Error>;

    /// A run open to other programs (`crawler run --open`): create its open services (the
    /// state stream, the input service, the segments' steer service), to which `first` is
    /// sent with the start. Segments configured as open wait for it.
    fn open_services(&mut self, first: Steer) -> Result<(), Self::Error>;

    /// Hand every external input that has arrived to `sink`; returns how many. Never
    /// blocks.
    fn external_inputs(
        &mut self,
        sink: &mut dyn FnMut(ExternalInput),
    ) -> Result<usize, Self::Error>;

    /// Send `message` to every segment (lossless, in order).
    fn steer(&mut self, message: &Steer) -> Result<(), Self::Error>;

    /// Publish one row of the state stream (never blocks: a reader that falls behind loses
    /// its oldest rows, not the run its pace).
    fn publish_state(&mut self, header: &StateHeader, row: &[f64]) -> Result<(), Self::Error>;

    /// A run with fail-over: listen for the segments' checkpoints (before they start, so
    /// none is missed).
    fn enable_checkpoints(&mut self) -> Result<(), Self::Error>;

    /// A run with fail-over: every checkpoint that arrived since the last call, as
    /// `(segment, bytes)`, each segment's oldest first.
    fn checkpoints(&mut self, sink: &mut dyn FnMut(usize, &[u8])) -> Result<(), Self::Error>;
}

/// A run id that a live run uses cannot be given to a new one.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("run id {run} is in use by a live run (nodes: {})", nodes.join(", "))]
pub struct RunIdInUse {
    /// The id.
    pub run: RunId,
    /// Its live participants (or why their state could not be read).
    pub nodes: Vec<String>,
}

/// What every segment process of a run is told alike ([`Transport::segment_config`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Setup {
    /// Processes of the run, the coordinator included (the wait strategy depends on it).
    pub processes: usize,
    /// How long one step may wait for its inputs.
    pub step_timeout: std::time::Duration,
    /// The run is open to other programs: the segment takes external pulses and waits for
    /// their clearance ([`Hub::open_services`]).
    pub open: bool,
    /// The run has fail-over (overlap scheme only): the segment checkpoints every window
    /// and waits for sources that died ([`Hub::checkpoints`], [`Transport::resumed`]).
    pub failover: bool,
    /// Run free, paced by the wall clock at this many time units per second (the Jacobi
    /// scheme: [`run_segment_paced`]).
    pub wall_rate: Option<f64>,
}

/// What the coordinator needs of a transport to run a chain with one process per segment.
pub trait Transport {
    /// The coordinator's end of one run.
    type Hub: Hub;
    /// Failures of set-up and housekeeping.
    type Error: std::error::Error + Send + Sync + 'static;

    /// The most segment processes one run may have.
    fn max_segments(&self) -> usize;

    /// Refuse a run id that a live run uses.
    fn check_run_id(&self, run: &RunId) -> Result<(), RunIdInUse>;

    /// Before a run: remove what dead earlier runs left behind (and, when `given`, what a
    /// dead run left under `run` itself). Returns the ids of the runs cleaned.
    fn sweep(&self, run: &RunId, given: bool) -> Result<Vec<RunId>, Self::Error>;

    /// How the segments of a run of `processes` processes (coordinator included) will
    /// wait, for reports (e.g. `blocking`).
    fn wait_mode(&self, processes: usize) -> String;

    /// The text of segment `spec.id`'s config file (read by the segment process);
    /// `receivers` are the segments that need its messages; `overlap` says it runs the
    /// overlap scheme (otherwise the Jacobi scheme of `spec`).
    fn segment_config(
        &self,
        run: &RunId,
        spec: &crate::local::SegmentSpec,
        overlap: Option<&OverlapJob>,
        receivers: Vec<u32>,
        setup: Setup,
    ) -> Result<String, Self::Error>;

    /// Open the coordinator's end of `run` with `segments` segments. Dropping it closes
    /// the run's transport and removes what it left behind.
    fn hub(&self, run: &RunId, segments: usize) -> Result<Self::Hub, Self::Error>;

    /// What of `run` is still on disk (after its hub was dropped: should be nothing).
    fn leftovers(&self, run: &RunId) -> Vec<String>;

    /// Where other programs find a run open to them: its services and what a program needs
    /// to join the transport's domain (one line, for the terminal).
    fn describe_open(&self, run: &RunId) -> String;

    /// The config text of a segment respawned from `checkpoint` (a file; `None`: from the
    /// start), from the text [`segment_config`](Self::segment_config) gave it; in an open
    /// run, with the steering it starts from.
    fn resumed(
        &self,
        config: &str,
        checkpoint: Option<&std::path::Path>,
        steer: Option<&SteerResume>,
    ) -> Result<String, Self::Error>;
}
