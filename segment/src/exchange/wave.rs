//! The overlap scheme's message (docs/overlap.md): one segment's waveform over one window,
//! fixed size so that a shared-memory transport sends it as one sample.

use super::Stepped;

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
