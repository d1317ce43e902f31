//! External inputs: current pulses that another program injects into a running chain
//! (`crawler run --open`, docs/interface.md "The open interface"), or that a file replays
//! (`--inputs inputs.csv`).
//!
//! An input is stamped with the communication step at which it starts and lasts a whole
//! number of steps, so where it acts does not depend on when it arrived: the chain sees
//! the same piecewise-constant current, the pulse [`ExternalInput::stimulus`], whether the
//! input came over shared memory while the run went or from a file before it started. The
//! coordinator accepts an input only for a step that no segment may have integrated yet
//! ([`Clearance`]), so a run with external inputs stays deterministic and is reproduced
//! byte for byte by replaying the inputs it recorded.
//!
//! External pulses add to the topology's stimuli and to each other (currents sum where
//! they overlap), in the order they were accepted.

use crate::model::Stimulus;

/// One external input: `current` into `segment` for `steps` communication steps from step
/// `step` on (the times `[step * h, (step + steps) * h)`, cut at `t_end`).
///
/// The layout is part of the open interface (docs/interface.md): 32 bytes, `step` at
/// offset 0, `steps` at 8, `segment` at 16 (`u64`), `current` at 24 (`f64`).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct ExternalInput {
    /// The communication step at which the pulse starts.
    pub step: u64,
    /// How many steps it lasts (at least 1).
    pub steps: u64,
    /// The segment it drives, `1..=N`.
    pub segment: u64,
    /// The current added to `V'` while it lasts.
    pub current: f64,
}

/// The most external inputs one run accepts (each is a pulse every step's right-hand side
/// looks at).
pub const MAX_INPUTS: usize = 4096;

/// Why an external input was refused. A refused input never reaches a segment.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Refusal {
    /// No such segment.
    #[error("segment {segment} does not exist (the chain has segments 1 to {segments})")]
    UnknownSegment {
        /// The segment asked for.
        segment: u64,
        /// How many there are.
        segments: usize,
    },
    /// The current is NaN or infinite.
    #[error("the current {current} is not finite")]
    NotFinite {
        /// What was sent.
        current: f64,
    },
    /// A pulse of no steps.
    #[error("a pulse must last at least one step (steps = 0)")]
    Empty,
    /// The step may already have been integrated.
    #[error("step {step} is in the past: the segments may already have integrated it (the earliest step accepted now is {earliest})")]
    Past {
        /// The step asked for.
        step: u64,
        /// The earliest step accepted when it arrived.
        earliest: u64,
    },
    /// The step is at or after the run's end.
    #[error("step {step} is not before the run's end (it has {steps} steps)")]
    AfterEnd {
        /// The step asked for.
        step: u64,
        /// The run's number of steps.
        steps: u64,
    },
    /// The run holds [`MAX_INPUTS`] inputs already.
    #[error("the run accepts at most {MAX_INPUTS} inputs")]
    TooMany,
}

impl ExternalInput {
    /// The pulse this input adds to the chain's stimuli: `[step * h, (step + steps) * h)`,
    /// its end cut at `t_end`. Every runner and the segment processes use this one
    /// conversion, so a pulse that arrived during a run and one read from a file are the
    /// same bits.
    pub fn stimulus(&self, h: f64, t_end: f64) -> Stimulus {
        Stimulus {
            segment: self.segment as usize,
            start: self.step as f64 * h,
            end: (self.step.saturating_add(self.steps) as f64 * h).min(t_end),
            current: self.current,
        }
    }

    /// Check this input against a chain of `segments` segments and `steps` communication
    /// steps, when no step before `earliest` can be accepted any more (0 for a file read
    /// before the run).
    pub fn check(&self, segments: usize, steps: u64, earliest: u64) -> Result<(), Refusal> {
        if self.segment == 0 || self.segment > segments as u64 {
            return Err(Refusal::UnknownSegment {
                segment: self.segment,
                segments,
            });
        }
        if !self.current.is_finite() {
            return Err(Refusal::NotFinite {
                current: self.current,
            });
        }
        if self.steps == 0 {
            return Err(Refusal::Empty);
        }
        if self.step >= steps {
            return Err(Refusal::AfterEnd {
                step: self.step,
                steps,
            });
        }
        if self.step < earliest {
            return Err(Refusal::Past {
                step: self.step,
                earliest,
            });
        }
        Ok(())
    }
}

/// A segment's view of which external inputs are final: every pulse that starts before
/// [`until`](Self::until) has been delivered to it. A segment integrates up to `t1` only
/// once `until >= t1`; the coordinator accepts an input only if its pulse starts at or
/// after every `until` it has granted. So no pulse can start inside an interval a segment
/// has integrated, and where a pulse acts does not depend on when it arrived.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Clearance {
    /// Pulses starting before this time are all delivered; `f64::INFINITY`: no more
    /// pulses will come.
    pub until: f64,
}

impl Clearance {
    /// Nothing cleared yet.
    pub fn none() -> Self {
        Clearance {
            until: f64::NEG_INFINITY,
        }
    }

    /// Whether the segment may integrate up to `t1`.
    pub fn covers(&self, t1: f64) -> bool {
        self.until >= t1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn input(step: u64, steps: u64, segment: u64, current: f64) -> ExternalInput {
        ExternalInput {
            step,
            steps,
            segment,
            current,
        }
    }

    #[test]
    fn the_layout_is_the_documented_one() {
        assert_eq!(std::mem::size_of::<ExternalInput>(), 32);
        assert_eq!(std::mem::offset_of!(ExternalInput, step), 0);
        assert_eq!(std::mem::offset_of!(ExternalInput, steps), 8);
        assert_eq!(std::mem::offset_of!(ExternalInput, segment), 16);
        assert_eq!(std::mem::offset_of!(ExternalInput, current), 24);
    }

    #[test]
    fn a_pulse_covers_whole_steps_cut_at_the_end() {
        let s = input(100, 50, 2, 0.5).stimulus(0.01, 400.0);
        assert_eq!((s.segment, s.start, s.end, s.current), (2, 1.0, 1.5, 0.5));
        let late = input(39_990, 100, 1, -1.0).stimulus(0.01, 400.0);
        assert_eq!(late.end, 400.0);
        assert_eq!(late.start, 39_990.0 * 0.01);
    }

    #[test]
    fn every_malformed_input_is_refused_with_its_reason() {
        let ok = input(10, 5, 4, 0.3);
        assert_eq!(ok.check(4, 1000, 10), Ok(()));
        let cases = [
            (input(10, 5, 0, 0.3), "segment 0 does not exist"),
            (input(10, 5, 5, 0.3), "segment 5 does not exist"),
            (input(10, 5, 1, f64::NAN), "not finite"),
            (input(10, 5, 1, f64::INFINITY), "not finite"),
            (input(10, 0, 1, 0.3), "at least one step"),
            (input(1000, 5, 1, 0.3), "not before the run's end"),
            (input(9, 5, 1, 0.3), "step 9 is in the past"),
        ];
        for (bad, reason) in cases {
            let e = bad.check(4, 1000, 10).unwrap_err().to_string();
            assert!(e.contains(reason), "{bad:?}: {e}");
        }
    }

    #[test]
    fn a_clearance_covers_up_to_its_time() {
        assert!(!Clearance::none().covers(0.0));
        let c = Clearance { until: 2.0 };
        assert!(c.covers(2.0) && !c.covers(2.0 + 1e-12));
        assert!(Clearance {
            until: f64::INFINITY
        }
        .covers(1e300));
    }
}

#[cfg(test)]
mod edge_tests {
    use super::*;

    #[test]
    fn a_pulse_a_rounding_from_a_window_end_makes_no_sliver_of_a_piece() {
        // Step 15910 at h = 0.01 is 159.1; window 1591 of H = 0.1 ends at
        // 159.10000000000002: the pulse starts on the window's end, not 2.8e-14 inside.
        let pulse = ExternalInput {
            step: 15910,
            steps: 400,
            segment: 2,
            current: -1.5,
        }
        .stimulus(0.01, 1200.0);
        let (t0, t1) = (1590.0 * 0.1, 1591.0 * 0.1);
        assert!(pulse.start < t1 && t1 - pulse.start < 1e-13);
        let mut out = Vec::new();
        Stimulus::pieces([pulse].iter(), t0, t1, &mut out);
        assert_eq!(out, vec![t1]);
        // An edge well inside still cuts.
        let inside = Stimulus {
            start: 159.05,
            ..pulse
        };
        Stimulus::pieces([inside].iter(), t0, t1, &mut out);
        assert_eq!(out, vec![159.05, t1]);
    }
}
