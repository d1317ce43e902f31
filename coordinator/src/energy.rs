//! Energy measures (docs/model.md section 5): actuator work, damper and friction
//! dissipation, stored energy, and the cost of transport, over the whole run and over the
//! gait window of docs/model.md section 4.
//!
//! A run records [`Snapshot`]s — each segment's power terms integrated from `t = 0`, the
//! stored energy and `x_com` — at its start, at its end and at every upward switch of
//! segment 1; a span's [`Ledger`] is the difference of two snapshots.
//!
//! - Coupled run ([`Meter`]): 4-point Gauss-Legendre quadrature on the dense output of
//!   every accepted step (the step up to a switch of segment 1 once more, for its
//!   snapshot); the stored energy at a switch from the dense output there.
//! - Lockstep and distributed runs ([`crate::assemble::Tally`]): every segment integrates
//!   the terms it owns over its own local steps and reports them per interval
//!   (`segment::energy::IntervalEnergy`); the sums over segments are formed in segment
//!   order once every segment has reported an interval. Inside an interval (at a switch of
//!   segment 1) the integrals are the cubic Hermite interpolant of their values and rates
//!   (the reported powers) at the interval's ends, and so is the stored energy (its values
//!   from the assembled states, its rates the summed net powers), as `x_com` is.

use serde::Serialize;

use segment::energy::{self, chain_power, Power};
use segment::model::Chain;
use segment::solver::DenseStep;

/// Each segment's power terms integrated from `t = 0` to `t`, with the stored energy and
/// the centre of mass there.
#[derive(Clone, Debug, PartialEq)]
pub struct Snapshot {
    /// The time.
    pub t: f64,
    /// Integrals since `t = 0`, per segment (index `i - 1`).
    pub integrals: Vec<Power>,
    /// Kinetic + spring energy at `t`.
    pub stored: f64,
    /// `x_com` at `t`.
    pub x_com: f64,
}

impl Snapshot {
    /// Nothing integrated yet, at `t = 0`, with stored energy `stored` and `x_com`.
    pub fn start(n: usize, stored: f64, x_com: f64) -> Self {
        Snapshot {
            t: 0.0,
            integrals: vec![Power::default(); n],
            stored,
            x_com,
        }
    }
}

/// What a run recorded of its energy: snapshots at its start, its end, and every upward
/// switch of segment 1 (in the order of the record's switches).
#[derive(Clone, Debug, PartialEq)]
pub struct EnergyRecord {
    /// At `t = 0`.
    pub start: Snapshot,
    /// Where the recorded run ends.
    pub end: Snapshot,
    /// At segment 1's upward switches.
    pub at_up: Vec<Snapshot>,
}

impl EnergyRecord {
    /// The record of a run of `n` segments that computed nothing (at rest at `t = 0`).
    pub fn empty(n: usize) -> Self {
        EnergyRecord {
            start: Snapshot::start(n, 0.0, 0.0),
            end: Snapshot::start(n, 0.0, 0.0),
            at_up: Vec::new(),
        }
    }

    /// The measures: the run's ledger, the window's (segment 1's 4th to last upward
    /// switch, as the gait measures; `None` below 5 upward switches) and the cost of
    /// transport over it.
    pub fn measures(&self) -> EnergyMeasures {
        let m = self.at_up.len();
        let window = (m >= 5).then(|| Ledger::between(&self.at_up[3], &self.at_up[m - 1]));
        let masses = (self.start.integrals.len() + 1) as f64;
        let cost_of_transport = window.as_ref().and_then(|w| {
            let cot = w.positive_actuator_work / (masses * w.displacement.abs());
            (w.displacement != 0.0 && cot.is_finite()).then_some(cot)
        });
        EnergyMeasures {
            cost_of_transport,
            energy: Energy {
                run: Ledger::between(&self.start, &self.end),
                window,
            },
        }
    }
}

/// What summary.json and a sweep row report of the energy.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EnergyMeasures {
    /// Positive actuator work over the window per unit mass (`N + 1`) per unit distance
    /// crawled by the centre of mass; `None` without a window or without displacement.
    pub cost_of_transport: Option<f64>,
    /// The ledgers.
    pub energy: Energy,
}

/// The energy ledgers of a run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Energy {
    /// From `t = 0` to where the run got.
    pub run: Ledger,
    /// Over the gait window.
    pub window: Option<Ledger>,
}

/// The energy balance over a span `[t0, t1]`: work in, energy dissipated, stored energy
/// at both ends.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Ledger {
    /// The span `[t0, t1]`.
    pub span: [f64; 2],
    /// Actuator work `sum_i int pi_v V_i W_i dt` (net).
    pub actuator_work: f64,
    /// `sum_i int max(pi_v V_i W_i, 0) dt`.
    pub positive_actuator_work: f64,
    /// `sum_i int zeta_i W_i^2 dt`.
    pub damper_dissipation: f64,
    /// `sum_j int pi_f sigma(v_j) v_j dt`.
    pub friction_dissipation: f64,
    /// Kinetic + spring energy at `t0`.
    pub stored_start: f64,
    /// At `t1`.
    pub stored_end: f64,
    /// `actuator_work - damper_dissipation - friction_dissipation - (stored_end -
    /// stored_start)`: zero for the exact solution.
    pub balance_residual: f64,
    /// `x_com(t1) - x_com(t0)`.
    pub displacement: f64,
    /// Per segment (friction: of the masses the segment owns).
    pub per_segment: Vec<SegmentLedger>,
}

/// One segment's part of a [`Ledger`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SegmentLedger {
    /// Segment id.
    pub id: usize,
    /// Its actuator's net work.
    pub actuator_work: f64,
    /// Its actuator's positive work.
    pub positive_actuator_work: f64,
    /// Its damper's dissipation.
    pub damper_dissipation: f64,
    /// The friction dissipation of the masses it owns (mass `i`; segment 1 also mass 0).
    pub friction_dissipation: f64,
}

impl Ledger {
    /// The ledger of the span between two snapshots.
    pub fn between(a: &Snapshot, b: &Snapshot) -> Ledger {
        let per_segment: Vec<SegmentLedger> = a
            .integrals
            .iter()
            .zip(&b.integrals)
            .enumerate()
            .map(|(k, (pa, pb))| {
                let d = pb.plus(-1.0, *pa);
                SegmentLedger {
                    id: k + 1,
                    actuator_work: d.actuator,
                    positive_actuator_work: d.positive,
                    damper_dissipation: d.damper,
                    friction_dissipation: d.friction,
                }
            })
            .collect();
        let sum = |f: fn(&SegmentLedger) -> f64| per_segment.iter().map(f).sum::<f64>();
        let actuator_work = sum(|s| s.actuator_work);
        let damper_dissipation = sum(|s| s.damper_dissipation);
        let friction_dissipation = sum(|s| s.friction_dissipation);
        Ledger {
            span: [a.t, b.t],
            actuator_work,
            positive_actuator_work: sum(|s| s.positive_actuator_work),
            damper_dissipation,
            friction_dissipation,
            stored_start: a.stored,
            stored_end: b.stored,
            balance_residual: actuator_work
                - damper_dissipation
                - friction_dissipation
                - (b.stored - a.stored),
            displacement: b.x_com - a.x_com,
            per_segment,
        }
    }
}

/// The coupled run's energy, from the dense output of every accepted step.
#[derive(Clone, Debug)]
pub struct Meter {
    chain: Chain,
    y: Vec<f64>,
    node: Vec<Power>,
    part: Vec<Power>,
    record: EnergyRecord,
}

impl Meter {
    /// A meter for `chain` starting at state `y0` at `t = 0`.
    pub fn new(chain: &Chain, y0: &[f64]) -> Self {
        let (l, n) = (chain.layout(), chain.segments());
        let start = Snapshot::start(n, energy::stored(l, y0), l.x_com(y0));
        Meter {
            chain: chain.clone(),
            y: vec![0.0; l.dim()],
            node: vec![Power::default(); n],
            part: vec![Power::default(); n],
            record: EnergyRecord {
                end: start.clone(),
                start,
                at_up: Vec::new(),
            },
        }
    }

    /// Take in one accepted step with the times of segment 1's upward switches in it.
    pub fn on_step(&mut self, step: &DenseStep<'_>, seg1_up: impl Iterator<Item = f64>) {
        let chain = &self.chain;
        let l = chain.layout();
        let end = &mut self.record.end;
        for t in seg1_up {
            self.part.clone_from(&end.integrals);
            energy::integrate(
                step,
                (step.t0, t),
                &mut self.y,
                &mut self.node,
                |y, p| chain_power(chain, y, p),
                &mut self.part,
            );
            step.eval_into(t, &mut self.y);
            self.record.at_up.push(Snapshot {
                t,
                integrals: self.part.clone(),
                stored: energy::stored(l, &self.y),
                x_com: l.x_com(&self.y),
            });
        }
        energy::integrate(
            step,
            (step.t0, step.t1),
            &mut self.y,
            &mut self.node,
            |y, p| chain_power(chain, y, p),
            &mut end.integrals,
        );
        end.t = step.t1;
        end.stored = energy::stored(l, step.y1);
        end.x_com = l.x_com(step.y1);
    }

    /// What was recorded.
    pub fn finish(self) -> EnergyRecord {
        self.record
    }
}
