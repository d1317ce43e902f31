//! The seam between a segment and whatever carries its messages.
//!
//! A segment of the co-simulation (docs/cosim.md) needs four things from the outside world,
//! whatever the transport: publish my boundary for step `k`, give me my sources' step-`k`
//! boundaries, take my interval report, and tell me when someone I depend on has died.
//! [`SegmentPort`] is exactly that; [`run_segment`] (with its halves [`publish`] and
//! [`advance`]) is the one segment loop that drives any port, calling the same
//! [`LocalSegment::step`] every runner calls.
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
pub mod run_id;

pub use matcher::{
    ExchangeError, Feed, StepMatcher, Stepped, WaitClock, LIVENESS_PERIOD, MAX_TICK, WAIT_SLICE,
};
pub use run_id::{RunId, RunIdError};

use crate::local::{Boundary, IntervalReport, LocalSegment, StepError};

/// One segment's connection to its neighbours and to whoever assembles the run.
pub trait SegmentPort {
    /// What can go wrong on this transport.
    type Error: std::error::Error + Send + Sync + 'static;

    /// Publish my boundary (it carries its step `k`) to every segment that needs it.
    fn publish(&mut self, boundary: &Boundary) -> Result<(), Self::Error>;

    /// The step-`k` boundaries of my sources, in the order of
    /// [`LocalSegment::sources`]. Waits, bounded, for missing ones; an error says who is
    /// missing, died or left.
    fn inputs(&mut self, k: u64) -> Result<&[Boundary], Self::Error>;

    /// Hand over the report of the interval just integrated (telemetry).
    fn report(&mut self, report: &IntervalReport) -> Result<(), Self::Error>;

    /// Called before every step: an error when whoever runs the chain is gone. The default
    /// has nothing to check.
    fn check(&mut self, _k: u64) -> Result<(), Self::Error> {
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

/// The second half: take the step-`k` inputs, integrate the interval, hand over its report
/// (also when the integration failed: it holds what was reached).
pub fn advance<P: SegmentPort>(
    seg: &mut LocalSegment,
    port: &mut P,
    report: &mut IntervalReport,
) -> Result<(), SegmentLoopError<P::Error>> {
    let k = seg.next_step();
    let inputs = port.inputs(k).map_err(SegmentLoopError::Port)?;
    let result = seg.step(inputs, report);
    port.report(report).map_err(SegmentLoopError::Port)?;
    result.map_err(SegmentLoopError::Step)
}

/// One segment's whole run: for every remaining step, check, publish, advance.
pub fn run_segment<P: SegmentPort>(
    seg: &mut LocalSegment,
    port: &mut P,
) -> Result<(), SegmentLoopError<P::Error>> {
    let mut report = IntervalReport::default();
    for k in seg.next_step()..seg.spec().steps() {
        port.check(k).map_err(SegmentLoopError::Port)?;
        publish(seg, port).map_err(SegmentLoopError::Port)?;
        advance(seg, port, &mut report)?;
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

    /// Tell every segment to start stepping (once all are connected).
    fn start(&mut self) -> Result<(), Self::Error>;

    /// Hand every report that has arrived, in arrival order per segment, to `sink`; returns
    /// how many there were. Never blocks.
    fn drain(
        &mut self,
        sink: &mut dyn FnMut(&IntervalReport, Stamps),
    ) -> Result<usize, Self::Error>;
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
    /// `receivers` are the segments that need its boundary.
    fn segment_config(
        &self,
        run: &RunId,
        spec: &crate::local::SegmentSpec,
        receivers: Vec<u32>,
        processes: usize,
        step_timeout: std::time::Duration,
    ) -> Result<String, Self::Error>;

    /// Open the coordinator's end of `run` with `segments` segments. Dropping it closes
    /// the run's transport and removes what it left behind.
    fn hub(&self, run: &RunId, segments: usize) -> Result<Self::Hub, Self::Error>;

    /// What of `run` is still on disk (after its hub was dropped: should be nothing).
    fn leftovers(&self, run: &RunId) -> Vec<String>;
}
