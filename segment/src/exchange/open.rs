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
use serde::{Deserialize, Serialize};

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

/// What a segment respawned by fail-over in an open run starts its steering from, in
/// place of the steer messages it took before it died (the coordinator keeps them): every
/// pulse sent so far, in the order sent, the clearance of the last message, and the next
/// message number. The segment sets its stimuli to its own plus these (a checkpoint's
/// stimuli are a prefix of them) and takes only the messages from `next_seq` on.
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct SteerResume {
    /// The number of the next steer message.
    pub next_seq: u64,
    /// The clearance of the last message sent (`f64::INFINITY`: no more pulses).
    #[serde(with = "until_text")]
    pub until: f64,
    /// Every pulse sent so far, in the order sent.
    pub pulses: Vec<Stimulus>,
}

/// `until` as JSON (which has no infinity): a number, or `"inf"` / `"-inf"`.
mod until_text {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    #[derive(Serialize, Deserialize)]
    #[serde(untagged)]
    enum Until {
        Finite(f64),
        Text(String),
    }

    pub fn serialize<S: Serializer>(until: &f64, s: S) -> Result<S::Ok, S::Error> {
        match *until {
            u if u == f64::INFINITY => Until::Text("inf".into()),
            u if u == f64::NEG_INFINITY => Until::Text("-inf".into()),
            u => Until::Finite(u),
        }
        .serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        match Until::deserialize(d)? {
            Until::Finite(u) => Ok(u),
            Until::Text(t) if t == "inf" => Ok(f64::INFINITY),
            Until::Text(t) if t == "-inf" => Ok(f64::NEG_INFINITY),
            Until::Text(t) => Err(serde::de::Error::custom(format!("not a clearance: {t}"))),
        }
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

    /// JSON has no infinity: a steer resumption's clearance survives the config file as
    /// text, and anything else is refused.
    #[test]
    fn a_steer_resumption_round_trips_through_json_with_any_clearance() {
        for until in [f64::INFINITY, f64::NEG_INFINITY, 12.34, 0.0] {
            let r = SteerResume {
                next_seq: 7,
                until,
                pulses: vec![Stimulus::default()],
            };
            let text = serde_json::to_string(&r).unwrap();
            assert_eq!(
                serde_json::from_str::<SteerResume>(&text).unwrap(),
                r,
                "{text}"
            );
        }
        let bad = r#"{"next_seq":1,"until":"soon","pulses":[]}"#;
        let e = serde_json::from_str::<SteerResume>(bad)
            .unwrap_err()
            .to_string();
        assert!(e.contains("not a clearance: soon"), "{e}");
    }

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
