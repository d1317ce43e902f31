//! The messages on the wire: the core's plain `#[repr(C)]` types, declared shared-memory
//! safe here (the only place that knows iceoryx2), and the transport's own messages.
//!
//! - [`Boundary`] (segment -> its receivers, every communication point): the owned state.
//! - [`Telemetry`]: the core's [`IntervalReport`] with the transport's timestamps beside
//!   it, sent (segment -> coordinator) in a [`TelemetryBatch`] of up to
//!   [`TELEMETRY_BATCH`] consecutive reports (an overlap window's, or a Jacobi segment's
//!   last steps): one message instead of one per report, which matters most where
//!   telemetry crosses hosts (every message is a frame of the link).
//! - [`Start`] (coordinator -> segments, once).
//! - [`WaveMessage`] (segment -> the segments taking its waveform, every sweep of the
//!   overlap scheme, docs/overlap.md), the seam's type (`crate::exchange::wave`).
//!
//! All are `Copy`, `#[repr(C)]`, built of `u64`, `f64` and `bool` fields and arrays of such
//! structs (no pointers, no `Drop`); they are copied into and out of shared memory whole,
//! by the same binary on both sides.

use iceoryx2::prelude::ZeroCopySend;

pub use crate::exchange::wave::{WaveMessage, WaveTooLong, WAVE_NODES};
use crate::exchange::{Stamps, Stepped};
pub use crate::local::{Boundary, IntervalReport};

// SAFETY: #[repr(C)] structs of u64/f64 fields only, no pointers, no Drop.
unsafe impl ZeroCopySend for Boundary {}

impl Stepped for Boundary {
    fn step(&self) -> u64 {
        self.step
    }
}

/// Segment -> coordinator, every interval: the report, and when its step's boundary was
/// published and its inputs were complete (wall clock, ns since the Unix epoch: one clock
/// for every process of the machine, so the coordinator can subtract one segment's times
/// from another's).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Telemetry {
    /// The interval's report.
    pub report: IntervalReport,
    /// When the segment published its step-`k` boundary.
    pub published_ns: u64,
    /// When its last step-`k` input had arrived.
    pub inputs_ns: u64,
}

impl Telemetry {
    /// The timestamps, as the transport-independent [`Stamps`].
    pub fn stamps(&self) -> Stamps {
        Stamps {
            published_ns: self.published_ns,
            inputs_ns: self.inputs_ns,
        }
    }
}

// SAFETY: #[repr(C)], fields of u64/f64/bool and arrays of #[repr(C)] structs of such
// fields; no pointers, no Drop. Always written whole, by a copy of a valid value.
unsafe impl ZeroCopySend for Telemetry {}

impl Stepped for Telemetry {
    fn step(&self) -> u64 {
        self.report.step
    }
}

/// The most reports one [`TelemetryBatch`] carries (an overlap window has 10 at the
/// default settings).
pub const TELEMETRY_BATCH: usize = 16;

/// Segment -> coordinator: consecutive reports of one segment, in step order.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct TelemetryBatch {
    /// Valid entries of `items`, `1..=TELEMETRY_BATCH` when sent.
    pub n: u64,
    /// The reports.
    pub items: [Telemetry; TELEMETRY_BATCH],
}

impl TelemetryBatch {
    /// The valid reports.
    pub fn reports(&self) -> &[Telemetry] {
        &self.items[..(self.n as usize).min(TELEMETRY_BATCH)]
    }

    /// Whether it holds [`TELEMETRY_BATCH`] reports.
    pub fn is_full(&self) -> bool {
        self.n as usize >= TELEMETRY_BATCH
    }

    /// Append `t` (the caller sends a full batch first).
    pub fn push(&mut self, t: Telemetry) {
        debug_assert!(!self.is_full());
        self.items[self.n as usize] = t;
        self.n += 1;
    }
}

// SAFETY: #[repr(C)], a u64 and an array of `Telemetry` (itself ZeroCopySend); no
// pointers, no Drop.
unsafe impl ZeroCopySend for TelemetryBatch {}

impl Stepped for TelemetryBatch {
    /// The step of its first report.
    fn step(&self) -> u64 {
        self.items[0].report.step
    }
}

/// The segment id the coordinator uses for its own services (segments are 1..=N).
pub const COORDINATOR: u32 = 0;

/// Coordinator -> segments: start stepping (sent once every segment's telemetry publisher
/// is connected to the coordinator, so no telemetry can be dropped before the coordinator
/// listens); in a multi-host run, how far the coordinator took in every segment's
/// telemetry (an acknowledgement); and, in a run with fail-over, finish ([`FINISH_STEP`]):
/// every segment has reported its last step, so the segments waiting after theirs may
/// exit.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Start {
    /// 0: start; [`FINISH_STEP`]: finish; else: the steps of every segment the
    /// coordinator has taken in (also a start, for a segment that missed the first).
    pub step: u64,
    /// When segments that run free (`crawler run --clock wall`) take their step 0: Unix
    /// time in ns, shortly after the signal, one epoch for all.
    pub epoch_ns: u64,
}

// SAFETY: #[repr(C)], two u64 fields.
unsafe impl ZeroCopySend for Start {}

/// [`Start::step`] of the finish signal.
pub const FINISH_STEP: u64 = u64::MAX;

impl Stepped for Start {
    fn step(&self) -> u64 {
        self.step
    }
}

// SAFETY: #[repr(C)], u64 and f64 fields and arrays of them only; no pointers, no Drop.
unsafe impl ZeroCopySend for WaveMessage {}

pub use crate::exchange::{StateHeader, Steer};
pub use crate::inputs::ExternalInput;

// SAFETY: #[repr(C)], u64 and f64 fields and an array of #[repr(C)] structs of u64 (usize)
// and f64 fields; no pointers, no Drop.
unsafe impl ZeroCopySend for Steer {}

impl Stepped for Steer {
    fn step(&self) -> u64 {
        self.seq
    }
}

/// The type name other programs give the state stream's header (iceoryx2 compares type
/// names when a program opens a service; the default would be this crate's module path).
pub const STATE_HEADER_TYPE: &str = "crawler::StateHeader";
/// The type name other programs give an external input.
pub const EXTERNAL_INPUT_TYPE: &str = "crawler::ExternalInput";

// SAFETY: #[repr(C)], u64 and f64 fields only; no pointers, no Drop.
unsafe impl ZeroCopySend for StateHeader {
    unsafe fn type_name() -> &'static str {
        STATE_HEADER_TYPE
    }
}

// SAFETY: #[repr(C)], u64 and f64 fields only; no pointers, no Drop. Written by other
// programs: every bit pattern is a valid value, and the coordinator checks each one
// (`ExternalInput::check`) before it acts on it.
unsafe impl ZeroCopySend for ExternalInput {
    unsafe fn type_name() -> &'static str {
        EXTERNAL_INPUT_TYPE
    }
}
