//! A distributed run open to other programs (`crawler run --open`, docs/interface.md "The
//! open interface"): the coordinator's side of the state stream and of the external
//! inputs.
//!
//! Every pass of the collect loop ([`Opening::pass`]):
//! 1. takes the inputs other programs sent, checks each ([`ExternalInput::check`]: a
//!    segment that exists, a finite current, a step not before the clearance granted so
//!    far and before the run's end) and keeps the accepted ones, in arrival order; a
//!    refused one is logged with its reason and never reaches a segment;
//! 2. moves the clearance to [`Opening::lead`] steps ahead of the slowest segment once the
//!    slowest has moved on, sending the accepted pulses with it ([`Steer`]);
//! 3. publishes the trajectory rows every segment has completed on the state stream.
//!
//! A segment integrates up to `t1` only once the clearance is past `t1`, and an input is
//! accepted only for a step at or after the clearance: so no accepted pulse starts inside
//! an interval some segment has already integrated, and replaying the accepted inputs
//! from the start (`--inputs inputs.csv`) gives the same bits.

use segment::exchange::{Hub, StateHeader, Steer, SteerResume, STEER_PULSES};
use segment::inputs::{ExternalInput, MAX_INPUTS};
use segment::model::Stimulus;
use serde::Serialize;

use crate::assemble::Assembler;
use crate::topology::{CosimScheme, Topology};

/// How far (in time units) the clearance runs ahead of the slowest segment: the segments
/// never wait for it while the coordinator keeps up, and an input must be stamped at
/// least this far after the newest row a program has seen.
pub const LEAD: f64 = 2.0;

/// Refused inputs kept for summary.json (the count is always exact).
const REFUSALS_KEPT: usize = 100;

/// What a run open to other programs did with them (summary.json `inputs`, and the rows
/// of `inputs.csv`).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct OpenRecord {
    /// The clearance's lead in steps.
    pub lead_steps: u64,
    /// The accepted inputs, in the order accepted (`inputs.csv`).
    #[serde(skip)]
    pub applied: Vec<ExternalInput>,
    /// How many were accepted.
    pub accepted: usize,
    /// How many were refused.
    pub refused: usize,
    /// The first refusals: the input and why.
    pub refusals: Vec<Refused>,
    /// Rows published on the state stream.
    pub rows_published: u64,
}

/// One refused input.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Refused {
    /// The step it was stamped with.
    pub step: u64,
    /// Its length in steps.
    pub steps: u64,
    /// Its segment.
    pub segment: u64,
    /// Its current (as text: it may be NaN).
    pub current: String,
    /// Why it was refused.
    pub reason: String,
}

/// The coordinator's state of an open run.
pub struct Opening {
    segments: usize,
    steps: u64,
    h: f64,
    t_end: f64,
    lead: u64,
    /// The clearance granted so far, in steps (inputs before it are refused).
    granted: u64,
    seq: u64,
    /// Accepted, not yet sent.
    pending: Vec<Stimulus>,
    /// Sent, in the order sent, and the clearance of the last message (fail-over hands
    /// them to a respawned segment: [`Opening::resume`]).
    sent: Vec<Stimulus>,
    until: f64,
    record: OpenRecord,
}

impl Opening {
    /// For `topo` (of `steps` communication steps).
    pub fn new(topo: &Topology, steps: u64) -> Self {
        let t = topo.time();
        let mut lead = (LEAD / t.h).ceil() as u64;
        if topo.time().scheme == CosimScheme::Overlap {
            // A window is cleared whole before its first sweep.
            lead = lead.max(4 * (t.overlap.window / t.h).ceil() as u64);
        }
        let lead = lead.max(2);
        Opening {
            segments: topo.segments(),
            steps,
            h: t.h,
            t_end: t.t_end,
            lead,
            granted: 0,
            seq: 0,
            pending: Vec::new(),
            sent: Vec::new(),
            until: f64::NEG_INFINITY,
            record: OpenRecord {
                lead_steps: lead,
                ..OpenRecord::default()
            },
        }
    }

    /// The clearance's lead in steps.
    pub fn lead(&self) -> u64 {
        self.lead
    }

    /// The first steer message, sent with the start: the clearance of the first lead.
    pub fn first(&mut self) -> Steer {
        self.granted = self.lead.min(self.steps);
        self.message(Vec::new())
    }

    /// One pass of the collect loop (module docs); `done` is the steps every segment has
    /// reported.
    pub fn pass<H: Hub>(&mut self, hub: &mut H, done: u64, asm: &Assembler) -> anyhow::Result<()>
    where
        H::Error: 'static,
    {
        let mut arrived = Vec::new();
        hub.external_inputs(&mut |input| arrived.push(input))?;
        for input in arrived {
            self.consider(input);
        }
        let next = done.saturating_add(self.lead).min(self.steps);
        let moved = next > self.granted;
        if moved
            && (!self.pending.is_empty()
                || next >= self.granted + self.lead / 2
                || next == self.steps)
        {
            // The pulses go no later than the clearance past their start: every batch
            // but the last keeps the old clearance.
            let pending = std::mem::take(&mut self.pending);
            let batches: Vec<&[Stimulus]> = pending.chunks(STEER_PULSES).collect();
            let last = batches.len().saturating_sub(1);
            for (i, batch) in batches.iter().enumerate() {
                if i == last {
                    self.granted = next;
                }
                let m = self.message(batch.to_vec());
                hub.steer(&m)?;
            }
            if batches.is_empty() {
                self.granted = next;
                let m = self.message(Vec::new());
                hub.steer(&m)?;
            }
        }
        self.publish_rows(hub, asm)?;
        Ok(())
    }

    /// Publish the rows every segment has completed since the last pass.
    pub fn publish_rows<H: Hub>(&mut self, hub: &mut H, asm: &Assembler) -> anyhow::Result<()>
    where
        H::Error: 'static,
    {
        let from = self.record.rows_published as usize;
        for (i, row) in asm.complete_rows().enumerate().skip(from) {
            let header = StateHeader {
                row: i as u64,
                t: row[0],
                segments: self.segments as u64,
                earliest_step: self.granted,
                steps: self.steps,
                h: self.h,
            };
            hub.publish_state(&header, row)?;
            self.record.rows_published += 1;
        }
        Ok(())
    }

    /// The steering a segment respawned now starts from: every pulse sent so far, the
    /// last clearance and the next message's number. (Messages made are sent in the same
    /// pass, and the first one with the start.)
    pub fn resume(&self) -> SteerResume {
        SteerResume {
            next_seq: self.seq,
            until: self.until,
            pulses: self.sent.clone(),
        }
    }

    /// What was done, for the outputs.
    pub fn finish(self) -> OpenRecord {
        self.record
    }

    fn consider(&mut self, input: ExternalInput) {
        let checked = if self.record.accepted >= MAX_INPUTS {
            Err(segment::inputs::Refusal::TooMany)
        } else {
            input.check(self.segments, self.steps, self.granted)
        };
        match checked {
            Ok(()) => {
                self.pending.push(input.stimulus(self.h, self.t_end));
                self.record.applied.push(input);
                self.record.accepted += 1;
            }
            Err(why) => {
                eprintln!(
                    "crawler: input refused (segment {}, step {}, {} steps, current {}): {why}",
                    input.segment, input.step, input.steps, input.current
                );
                self.record.refused += 1;
                if self.record.refusals.len() < REFUSALS_KEPT {
                    self.record.refusals.push(Refused {
                        step: input.step,
                        steps: input.steps,
                        segment: input.segment,
                        current: input.current.to_string(),
                        reason: why.to_string(),
                    });
                }
            }
        }
    }

    /// The next steer message with the clearance granted and `pulses`.
    fn message(&mut self, pulses: Vec<Stimulus>) -> Steer {
        let until = if self.granted >= self.steps {
            f64::INFINITY
        } else {
            self.granted as f64 * self.h
        };
        let mut m = Steer {
            seq: self.seq,
            until,
            n: pulses.len() as u64,
            ..Steer::default()
        };
        m.pulses[..pulses.len()].copy_from_slice(&pulses);
        self.seq += 1;
        self.sent.extend_from_slice(&pulses);
        self.until = until;
        m
    }
}
