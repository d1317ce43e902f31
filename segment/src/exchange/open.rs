//! The messages of a run opened to other programs (`crawler run --open`,
//! docs/interface.md "The open interface"), transport-independent:
//!
//! - [`Steer`] (coordinator -> every segment): the external pulses it accepted and the
//!   clearance ([`crate::inputs`]): a segment integrates up to `t1` only once every pulse
//!   starting before `t1` has reached it.
//! - [`StateHeader`] (coordinator -> any program): the header of one row of the state
//!   stream; the row itself is the run's trajectory row, as `trajectory.csv` has it.
//!
//! Both are plain `#[repr(C)]` values of `u64` and `f64` fields (and `Stimulus`, of the
//! same), copied whole.

use crate::model::Stimulus;

/// Pulses one [`Steer`] message carries.
pub const STEER_PULSES: usize = 8;

/// Coordinator -> segment: accepted external pulses (in the order accepted) and the new
/// clearance, which covers them (a pulse is sent no later than the clearance past its
/// start).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Steer {
    /// Message number, from 0.
    pub seq: u64,
    /// Every pulse starting before this time has been sent (`f64::INFINITY`: no more
    /// pulses will come).
    pub until: f64,
    /// Valid entries of `pulses`.
    pub n: u64,
    /// The pulses.
    pub pulses: [Stimulus; STEER_PULSES],
}

impl Steer {
    /// The valid pulses.
    pub fn pulses(&self) -> &[Stimulus] {
        &self.pulses[..(self.n as usize).min(STEER_PULSES)]
    }
}

/// The header of one row of the state stream. The row (the message's payload) is the
/// trajectory row at `t`, the columns of `trajectory.csv`:
/// `t, x_0, ..., x_N, v_0, ..., v_N, V_1, ..., V_N` (`3 + 3N` numbers, `f64`).
///
/// The layout is part of the open interface (docs/interface.md): 48 bytes, `row` at offset
/// 0, `t` at 8, `segments` at 16, `earliest_step` at 24, `steps` at 32 (`u64` but `t` and
/// `h`, `f64`), `h` at 40.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct StateHeader {
    /// The row's index in `trajectory.csv` (0 at t = 0).
    pub row: u64,
    /// Its time.
    pub t: f64,
    /// Number of segments N.
    pub segments: u64,
    /// The earliest communication step an input sent now can be stamped with (inputs for
    /// earlier steps are refused: the segments may have integrated them). Stamp later
    /// still: the run moves on while the input travels.
    pub earliest_step: u64,
    /// The run's number of communication steps.
    pub steps: u64,
    /// The communication step `h` (an input at step `k` starts at `t = k h`).
    pub h: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_header_layout_is_the_documented_one() {
        assert_eq!(std::mem::size_of::<StateHeader>(), 48);
        let offsets = [
            std::mem::offset_of!(StateHeader, row),
            std::mem::offset_of!(StateHeader, t),
            std::mem::offset_of!(StateHeader, segments),
            std::mem::offset_of!(StateHeader, earliest_step),
            std::mem::offset_of!(StateHeader, steps),
            std::mem::offset_of!(StateHeader, h),
        ];
        assert_eq!(offsets, [0, 8, 16, 24, 32, 40]);
    }

    #[test]
    fn only_the_valid_pulses_are_read() {
        let mut s = Steer {
            n: 2,
            ..Steer::default()
        };
        s.pulses[1].current = 0.5;
        s.pulses[2].current = 9.0;
        assert_eq!(s.pulses().len(), 2);
        assert_eq!(s.pulses()[1].current, 0.5);
        s.n = 99;
        assert_eq!(s.pulses().len(), STEER_PULSES);
    }
}
