//! Every segment of a chain in one process: the in-process lockstep.
//!
//! Each round publishes every segment's step-`k` boundary into memory, then advances every
//! segment with those boundaries as inputs (Jacobi), through the same [`publish`] /
//! [`advance`] as a segment process. So a chain run here and one run with one process per
//! segment compute exactly the same numbers.

use super::{advance, publish, ExchangeError, SegmentLoopError, SegmentPort};
use crate::local::{Boundary, IntervalReport, LocalSegment, SegmentSpec};

/// One segment and what it needs in a round.
#[derive(Debug, Clone)]
struct Slot {
    seg: LocalSegment,
    sources: Vec<usize>,
    inputs: Vec<Boundary>,
    /// What it published this round.
    published: Boundary,
    /// Its report of this round's interval.
    report: IntervalReport,
    /// The result of this round's advance.
    failed: Option<SegmentLoopError<ExchangeError>>,
}

/// All segments of a chain and the boundaries they exchange.
#[derive(Debug, Clone)]
pub struct InProcess {
    slots: Vec<Slot>,
    bounds: Vec<Boundary>,
    scratch: IntervalReport,
}

/// One segment's port onto the in-memory boundaries: publishing writes its own slot,
/// inputs are read from the boundaries every segment published this round.
struct Port<'a> {
    me: usize,
    sources: &'a [usize],
    bounds: &'a [Boundary],
    inputs: &'a mut Vec<Boundary>,
    published: &'a mut Boundary,
    report: &'a mut IntervalReport,
}

impl SegmentPort for Port<'_> {
    type Error = ExchangeError;

    fn publish(&mut self, boundary: &Boundary) -> Result<(), ExchangeError> {
        *self.published = *boundary;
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
        *self.report = *report;
        Ok(())
    }
}

impl Slot {
    fn port<'a>(
        &'a mut self,
        me: usize,
        bounds: &'a [Boundary],
    ) -> (&'a mut LocalSegment, Port<'a>) {
        let Slot {
            seg,
            sources,
            inputs,
            published,
            report,
            ..
        } = self;
        (
            seg,
            Port {
                me,
                sources,
                bounds,
                inputs,
                published,
                report,
            },
        )
    }

    /// The advance phase of one segment.
    fn advance(&mut self, me: usize, bounds: &[Boundary], scratch: &mut IntervalReport) {
        let (seg, mut port) = self.port(me, bounds);
        let result = advance(seg, &mut port, scratch);
        self.failed = result.err();
    }
}

impl InProcess {
    /// The chain of these segments (ids 1..=N in order).
    pub fn new(specs: Vec<SegmentSpec>) -> Self {
        let slots: Vec<Slot> = specs
            .into_iter()
            .map(|spec| {
                let seg = LocalSegment::new(spec);
                Slot {
                    sources: seg.sources().to_vec(),
                    published: seg.boundary(),
                    seg,
                    inputs: Vec::new(),
                    report: IntervalReport::default(),
                    failed: None,
                }
            })
            .collect();
        let bounds = slots.iter().map(|s| s.published).collect();
        InProcess {
            slots,
            bounds,
            scratch: IntervalReport::default(),
        }
    }

    /// The segment with id `i` (1-based).
    pub fn segment(&self, i: usize) -> &LocalSegment {
        &self.slots[i - 1].seg
    }

    /// Steps done (the same for every segment between rounds).
    pub fn steps_done(&self) -> u64 {
        self.slots.first().map_or(0, |s| s.seg.next_step())
    }

    /// One communication step of every segment; every interval report goes to `sink` in
    /// segment order. Stops at the first segment that fails (its report is in `sink`, the
    /// later segments' are not).
    pub fn round(
        &mut self,
        mut sink: impl FnMut(&IntervalReport),
    ) -> Result<(), SegmentLoopError<ExchangeError>> {
        // Jacobi: every segment publishes its step-k boundary before any segment advances.
        for (i, slot) in self.slots.iter_mut().enumerate() {
            let (seg, mut port) = slot.port(i + 1, &self.bounds);
            publish(seg, &mut port).map_err(SegmentLoopError::Port)?;
        }
        for (b, slot) in self.bounds.iter_mut().zip(&self.slots) {
            *b = slot.published;
        }
        for (i, slot) in self.slots.iter_mut().enumerate() {
            slot.advance(i + 1, &self.bounds, &mut self.scratch);
        }
        for slot in &mut self.slots {
            // A port error comes before the report (only the inputs can fail here).
            if !matches!(slot.failed, Some(SegmentLoopError::Port(_))) {
                sink(&slot.report);
            }
            if let Some(e) = slot.failed.take() {
                return Err(e);
            }
        }
        Ok(())
    }
}
