//! Every segment of a chain in one process: the in-process lockstep.
//!
//! Each round publishes every segment's step-`k` boundary into memory, then advances every
//! segment with those boundaries as inputs (Jacobi), through the same [`publish`] /
//! [`advance`] as a segment process. So a chain run here and one run with one process per
//! segment compute exactly the same numbers.

use super::{advance, publish, ExchangeError, SegmentLoopError, SegmentPort};
use crate::local::{Boundary, IntervalReport, LocalSegment, SegmentSpec};

/// All segments of a chain and the boundaries they exchange.
#[derive(Debug, Clone)]
pub struct InProcess {
    segments: Vec<LocalSegment>,
    sources: Vec<Vec<usize>>,
    bounds: Vec<Boundary>,
    inputs: Vec<Boundary>,
    report: IntervalReport,
}

/// One segment's port onto the in-memory boundaries.
struct Port<'a, S> {
    me: usize,
    sources: &'a [usize],
    bounds: &'a mut [Boundary],
    inputs: &'a mut Vec<Boundary>,
    sink: &'a mut S,
}

impl<S: FnMut(&IntervalReport)> SegmentPort for Port<'_, S> {
    type Error = ExchangeError;

    fn publish(&mut self, boundary: &Boundary) -> Result<(), ExchangeError> {
        self.bounds[self.me - 1] = *boundary;
        Ok(())
    }

    fn inputs(&mut self, k: u64) -> Result<&[Boundary], ExchangeError> {
        self.inputs.clear();
        for &j in self.sources {
            let b = self.bounds[j - 1];
            if b.step != k {
                return Err(ExchangeError::StepSkipped {
                    segment: self.me as u32,
                    source_segment: j as u32,
                    step: k,
                    found: b.step,
                });
            }
            self.inputs.push(b);
        }
        Ok(self.inputs)
    }

    fn report(&mut self, report: &IntervalReport) -> Result<(), ExchangeError> {
        (self.sink)(report);
        Ok(())
    }
}

impl InProcess {
    /// The chain of these segments (ids 1..=N in order).
    pub fn new(specs: Vec<SegmentSpec>) -> Self {
        let segments: Vec<LocalSegment> = specs.into_iter().map(LocalSegment::new).collect();
        let sources = segments.iter().map(|s| s.sources().to_vec()).collect();
        let bounds = segments.iter().map(LocalSegment::boundary).collect();
        InProcess {
            segments,
            sources,
            bounds,
            inputs: Vec::new(),
            report: IntervalReport::default(),
        }
    }

    /// The segment with id `i` (1-based).
    pub fn segment(&self, i: usize) -> &LocalSegment {
        &self.segments[i - 1]
    }

    /// Steps done (the same for every segment between rounds).
    pub fn steps_done(&self) -> u64 {
        self.segments.first().map_or(0, LocalSegment::next_step)
    }

    /// One communication step of every segment; every interval report goes to `sink` in
    /// segment order. Stops at the first segment that fails (its report is in `sink`).
    pub fn round(
        &mut self,
        mut sink: impl FnMut(&IntervalReport),
    ) -> Result<(), SegmentLoopError<ExchangeError>> {
        // Jacobi: every segment publishes its step-k boundary before any segment advances.
        for advancing in [false, true] {
            for (i, seg) in self.segments.iter_mut().enumerate() {
                let mut port = Port {
                    me: i + 1,
                    sources: &self.sources[i],
                    bounds: &mut self.bounds,
                    inputs: &mut self.inputs,
                    sink: &mut sink,
                };
                if advancing {
                    advance(seg, &mut port, &mut self.report)?;
                } else {
                    publish(seg, &mut port).map_err(SegmentLoopError::Port)?;
                }
            }
        }
        Ok(())
    }
}
