//! The messages on the wire: the core's plain `#[repr(C)]` types, declared shared-memory
//! safe here (the only place that knows iceoryx2), and the transport's own messages.
//!
//! - [`Boundary`] (segment -> its receivers, every communication point): the owned state.
//! - [`Telemetry`] (segment -> coordinator, every interval): the core's [`IntervalReport`]
//!   with the transport's timestamps beside it.
//! - [`Start`] (coordinator -> segments, once).
//! - [`WaveMessage`] (segment -> the segments taking its waveform, every sweep of the
//!   overlap scheme): not yet sent by the segment process (docs/overlap.md).
//!
//! All are `Copy`, `#[repr(C)]`, built of `u64`, `f64` and `bool` fields and arrays of such
//! structs (no pointers, no `Drop`); they are copied into and out of shared memory whole,
//! by the same binary on both sides.

use iceoryx2::prelude::ZeroCopySend;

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

/// The segment id the coordinator uses for its own services (segments are 1..=N).
pub const COORDINATOR: u32 = 0;

/// Coordinator -> segments: start stepping (sent once every segment's telemetry publisher
/// is connected to the coordinator, so no telemetry can be dropped before the coordinator
/// listens).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Start {
    /// Always 0.
    pub step: u64,
}

// SAFETY: #[repr(C)], one u64 field.
unsafe impl ZeroCopySend for Start {}

impl Stepped for Start {
    fn step(&self) -> u64 {
        self.step
    }
}

/// The most nodes a [`WaveMessage`] carries (the overlap scheme's default cap,
/// `[time] waveform_nodes`).
pub const WAVE_NODES: usize = 32;

/// Segment -> the segments that take its waveform, every sweep of the overlap scheme
/// (docs/overlap.md): the nodes of its published waveform over one window. Fixed size
/// (2,816 bytes of nodes plus a 24-byte header: 2,840), so it travels as one shared-memory
/// sample.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WaveMessage {
    /// `window * sweeps + sweep - 1`: the step the receivers match.
    pub step: u64,
    /// The publishing segment.
    pub segment: u64,
    /// Valid nodes, `1..=WAVE_NODES`.
    pub nodes: u64,
    /// Node times.
    pub times: [f64; WAVE_NODES],
    /// Owned components at the nodes.
    pub values: [[f64; crate::overlap::COMPONENTS]; WAVE_NODES],
    /// Their time derivatives.
    pub slopes: [[f64; crate::overlap::COMPONENTS]; WAVE_NODES],
}

impl Default for WaveMessage {
    fn default() -> Self {
        WaveMessage {
            step: 0,
            segment: 0,
            nodes: 0,
            times: [0.0; WAVE_NODES],
            values: [[0.0; crate::overlap::COMPONENTS]; WAVE_NODES],
            slopes: [[0.0; crate::overlap::COMPONENTS]; WAVE_NODES],
        }
    }
}

/// A waveform with more nodes than a [`WaveMessage`] holds.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("a waveform of {nodes} nodes does not fit a message of {WAVE_NODES}")]
pub struct WaveTooLong {
    /// Its nodes.
    pub nodes: usize,
}

impl WaveMessage {
    /// Segment `segment`'s waveform `wave` for `step` (at most [`WAVE_NODES`] nodes).
    pub fn pack(
        step: u64,
        segment: usize,
        wave: &crate::overlap::Wave,
    ) -> Result<Self, WaveTooLong> {
        let n = wave.times.len();
        if n > WAVE_NODES {
            return Err(WaveTooLong { nodes: n });
        }
        let mut m = WaveMessage {
            step,
            segment: segment as u64,
            nodes: n as u64,
            ..WaveMessage::default()
        };
        m.times[..n].copy_from_slice(&wave.times);
        m.values[..n].copy_from_slice(&wave.values);
        m.slopes[..n].copy_from_slice(&wave.slopes);
        Ok(m)
    }

    /// The waveform, into `out` (its storage reused).
    pub fn unpack_into(&self, out: &mut crate::overlap::Wave) {
        let n = (self.nodes as usize).min(WAVE_NODES);
        out.times.clear();
        out.times.extend_from_slice(&self.times[..n]);
        out.values.clear();
        out.values.extend_from_slice(&self.values[..n]);
        out.slopes.clear();
        out.slopes.extend_from_slice(&self.slopes[..n]);
    }
}

// SAFETY: #[repr(C)], u64 and f64 fields and arrays of them only; no pointers, no Drop.
unsafe impl ZeroCopySend for WaveMessage {}

impl Stepped for WaveMessage {
    fn step(&self) -> u64 {
        self.step
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::overlap::Wave;

    #[test]
    fn a_waveform_travels_whole_and_a_longer_one_is_refused() {
        let wave = Wave {
            times: vec![0.0, 0.03, 0.1],
            values: vec![
                [1.0, 2.0, 3.0, 4.0, 5.0],
                [1.5, 2.5, -3.0, 0.0, 0.0],
                [f64::MIN_POSITIVE; 5],
            ],
            slopes: vec![[0.1; 5], [-7.0; 5], [1e300; 5]],
        };
        let m = WaveMessage::pack(41, 3, &wave).unwrap();
        assert_eq!((m.step, m.segment, m.nodes), (41, 3, 3));
        let mut back = Wave::default();
        m.unpack_into(&mut back);
        assert_eq!(back, wave);
        assert_eq!(
            std::mem::size_of::<WaveMessage>(),
            24 + WAVE_NODES * (8 + 2 * 8 * 5)
        );
        let long = Wave {
            times: vec![0.0; WAVE_NODES + 1],
            values: vec![[0.0; 5]; WAVE_NODES + 1],
            slopes: vec![[0.0; 5]; WAVE_NODES + 1],
        };
        assert_eq!(
            WaveMessage::pack(0, 1, &long),
            Err(WaveTooLong {
                nodes: WAVE_NODES + 1
            })
        );
    }
}
