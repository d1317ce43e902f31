//! One segment's own stiff subsystem over one communication interval (docs/model.md
//! section 3; the scheme: docs/cosim.md).
//!
//! Segment `i` owns its head mass `i` and its voltage `V_i` (segment 1 also owns mass 0).
//! Over `[t_k, t_k + h]` it integrates
//!
//! ```text
//! x_i' = v_i
//! v_i' = F_i - F_(i+1) - pi_f sigma(v_i)          F_i = -S_i/2 - zeta_i W_i + pi_v,i V_i
//! V_i' = -pi_c V_i^3 + pi_l V_i - pi_s S_i + C_i + I_i
//! ```
//!
//! with `S_i = x_i - x_(i-1)`, `W_i = v_i - v_(i-1)` and
//! `F_(i+1) = -(x_(i+1) - x_i)/2 - zeta_(i+1) (v_(i+1) - v_i) + pi_v,(i+1) V_(i+1)`. What
//! belongs to other segments (`x, v` of mass `i-1`; `x, v, V` of segment `i+1`; the signals
//! of the in-edges) is *held* over the interval at the values the neighbours published at
//! `t_k` (a Jacobi scheme), while the spring-damper forces are computed from the segment's
//! own live state, which keeps that part of the coupling implicit. [`Hold::Linear`]
//! extrapolates every held value from the neighbour's last two publications instead of
//! holding it constant (still deterministic). The local integration is adaptive (RODAS
//! with error control inside the interval), ends exactly on `t_k + h`, stops at the edges
//! of the segment's own stimulus pulses, and allocates nothing after construction.
//!
//! Because every input of a step is fixed by the published messages, running all segments
//! in one process or one per process gives bit-identical results.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::energy::{self, IntervalEnergy, Power};
use crate::model::{fhn, Edge, Fault, Friction, Params, Signal, Stimulus};
use crate::solver::{
    DenseStep, FixedLu, Flow, JacobianWriter, Method, OdeSystem, Options, Rodas, SignTracker,
    SolveError, Stats,
};

/// Switch events one interval can report.
pub const MAX_EVENTS: usize = 4;
/// Trajectory samples one interval can report.
pub const MAX_SAMPLES: usize = 8;
/// Interior points of every local step at which the extrema are sampled.
pub const EXTREMA_SAMPLES: usize = 8;

/// How the neighbours' values are held over an interval.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Hold {
    /// Constant at the value published at `t_k` (zero-order hold).
    Zoh,
    /// Extrapolated linearly from the values published at `t_(k-1)` and `t_k` (the
    /// default: more accurate than the zero-order hold at the same `h`, and its smooth
    /// inputs need fewer local steps; measured in the README's hold table).
    #[default]
    Linear,
    /// Continuous in value: from where the previous interval's held input ended, linearly
    /// to the value extrapolated from `t_(k-1)` and `t_k` for `t_(k+1)` (the linear hold
    /// jumps by about `h^2 x''` at every communication point; this one does not).
    Continuous,
}

impl Hold {
    /// The name used in topology files.
    pub fn name(self) -> &'static str {
        match self {
            Hold::Zoh => "zoh",
            Hold::Linear => "linear",
            Hold::Continuous => "continuous",
        }
    }
}

/// What one segment needs to know to run: its own part of the topology.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SegmentSpec {
    /// This segment's id, `1..=segments`.
    pub id: usize,
    /// Number of segments N.
    pub segments: usize,
    /// This segment's parameters.
    pub params: Params,
    /// The parameters of segment `id + 1` (its force acts on this segment's head mass).
    pub ahead_params: Option<Params>,
    /// The edges into this segment, in topology order.
    pub edges_in: Vec<Edge>,
    /// This segment's stimulus pulses.
    pub stimuli: Vec<Stimulus>,
    /// Initial voltage.
    pub v0: f64,
    /// End time.
    pub t_end: f64,
    /// Communication step.
    pub h: f64,
    /// Trajectory sampling interval.
    pub sample_every: f64,
    /// Relative tolerance of the local integration.
    pub rtol: f64,
    /// Absolute tolerance of the local integration.
    pub atol: f64,
    /// The Rosenbrock method of the local integration.
    pub method: Method,
    /// How neighbours' values are held.
    pub hold: Hold,
    /// The injected faults that act on this segment's subsystem (`crate::model::fault`):
    /// its own, those of segment `id + 1` (whose force acts on the head mass) and those
    /// of its in-edges' sources (a failed sensor silences its out-edges).
    #[serde(default)]
    pub faults: Vec<Fault>,
}

impl SegmentSpec {
    /// Number of communication steps: `ceil(t_end / h)`; the last interval may be shorter.
    pub fn steps(&self) -> u64 {
        let k = (self.t_end / self.h).ceil();
        // t_end / h can land a hair above an integer through rounding.
        if ((k - 1.0) * self.h - self.t_end).abs() <= 1e-9 * self.t_end {
            (k - 1.0) as u64
        } else {
            k as u64
        }
    }

    /// The time of communication point `k`.
    pub fn time_of(&self, k: u64) -> f64 {
        if k >= self.steps() {
            self.t_end
        } else {
            k as f64 * self.h
        }
    }

    /// The ids of the segments whose boundary messages this segment needs, ascending: its
    /// neighbours, the sources of its in-edges, and for a strain edge from `j` also the
    /// owner of mass `j - 1` (the strain `S_j = x_j - x_(j-1)` is formed by the receiver
    /// from the positions published at `t_k`).
    pub fn sources(&self) -> Vec<usize> {
        let mut s: Vec<usize> = Vec::new();
        for e in &self.edges_in {
            s.push(e.from);
            if e.signal == Signal::Strain {
                s.push(owner_of_mass(e.from - 1));
            }
        }
        if self.id > 1 {
            s.push(self.id - 1);
        }
        if self.id < self.segments {
            s.push(self.id + 1);
        }
        s.sort_unstable();
        s.dedup();
        s.retain(|&j| j != self.id);
        s
    }
}

/// The segment that owns mass `j`: segment `max(j, 1)`.
pub fn owner_of_mass(j: usize) -> usize {
    j.max(1)
}

/// What a segment publishes at every communication point `t_k`: the state it owns.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct Boundary {
    /// Communication step `k`.
    pub step: u64,
    /// Publishing segment.
    pub segment: u64,
    /// `t_k`.
    pub t: f64,
    /// The owned state at `t_k`.
    pub state: OwnState,
}

/// The state a segment owns: head mass, voltage, and (segment 1 only) mass 0.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct OwnState {
    /// Position of the head mass `i`.
    pub x: f64,
    /// Velocity of the head mass.
    pub v: f64,
    /// Voltage `V_i`.
    pub voltage: f64,
    /// Position of mass 0 (segment 1 only, else 0).
    pub x_tail: f64,
    /// Velocity of mass 0 (segment 1 only, else 0).
    pub v_tail: f64,
}

/// A switch (sign change of `V_i`) inside an interval.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct SwitchEvent {
    /// Switch time.
    pub t: f64,
    /// Up (negative to positive) or down.
    pub up: bool,
}

/// A trajectory sample of the owned state.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct OwnSample {
    /// Sample index `s` (time `s * sample_every`).
    pub index: u64,
    /// The owned state there.
    pub state: OwnState,
}

/// Everything one segment reports about one interval (telemetry).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct IntervalReport {
    /// Communication step `k` of the interval `[t_k, t_(k+1)]`.
    pub step: u64,
    /// Reporting segment.
    pub segment: u64,
    /// The local solver failed in this interval (the report holds what it reached).
    pub failed: bool,
    /// Number of valid `events`.
    pub n_events: u64,
    /// Number of valid `samples`.
    pub n_samples: u64,
    /// Start of the interval.
    pub t0: f64,
    /// End of the interval.
    pub t1: f64,
    /// Owned state at `t1`.
    pub end: OwnState,
    /// max |V_i| over the interval.
    pub max_abs_voltage: f64,
    /// max |S_i| over the interval (with the held tail position for `i > 1`).
    pub max_abs_strain: f64,
    /// Switches inside the interval, in time order.
    pub events: [SwitchEvent; MAX_EVENTS],
    /// Trajectory samples with times in `(t0, t1]`.
    pub samples: [OwnSample; MAX_SAMPLES],
    /// Cumulative accepted steps of the local solver.
    pub steps: u64,
    /// Cumulative rejected steps.
    pub rejected: u64,
    /// Cumulative right-hand-side evaluations.
    pub rhs_evals: u64,
    /// Cumulative Jacobian evaluations.
    pub jacobian_evals: u64,
    /// Cumulative waveforms this segment published (schemes that exchange waveforms;
    /// zero in the Jacobi scheme, whose exchange follows from the steps).
    pub waves: WaveCounters,
    /// The overlap scheme: how much the window's last sweep changed this segment's
    /// waveform (relative to `max(1, |y|)`; 0 with one sweep and in the Jacobi scheme).
    pub sweep_change: f64,
    /// The segment's power terms integrated over the interval, and at its ends
    /// (`crate::energy`): its actuator and damper (with the strain rate the segment
    /// integrates: the held tail velocity for `i > 1` in the Jacobi scheme) and the friction
    /// of the masses it owns.
    pub energy: IntervalEnergy,
    /// A free-running segment (`crawler run --clock wall`): how many steps the oldest
    /// input it used was behind the interval's step (0 in lockstep).
    pub stale_steps: u64,
}

impl IntervalReport {
    /// Record a switch event; `false` (nothing recorded) when the report holds
    /// [`MAX_EVENTS`] already.
    pub fn push_event(&mut self, event: SwitchEvent) -> bool {
        let n = self.n_events as usize;
        if n >= MAX_EVENTS {
            return false;
        }
        self.events[n] = event;
        self.n_events += 1;
        true
    }
}

/// What a segment of the overlap scheme published so far (cumulative, per segment): read
/// off its last report by whoever assembles the run, in one process or many, so both
/// count alike.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct WaveCounters {
    /// Waveforms published (one per sweep: the segment's rounds).
    pub published: u64,
    /// Their nodes.
    pub nodes: u64,
    /// Their size as messages (docs/overlap.md: header plus nodes), summed.
    pub bytes: u64,
    /// The largest one, in bytes.
    pub largest: u64,
    /// Those whose node tolerance had to be relaxed to fit the node cap.
    pub relaxed: u64,
}

/// Why a local step failed.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum StepError {
    /// The local stiff solver failed.
    #[error("segment {segment}: the local solver failed in step {step}: {source}")]
    Solver {
        /// Segment id.
        segment: usize,
        /// Communication step.
        step: u64,
        /// What the solver said.
        #[source]
        source: SolveError,
    },
    /// A neighbour's message was not for this step.
    #[error("segment {segment}: expected the step-{step} message of segment {source_id}, got step {got}")]
    WrongStep {
        /// Segment id.
        segment: usize,
        /// Expected step.
        step: u64,
        /// The source segment.
        source_id: usize,
        /// The step received.
        got: u64,
    },
    /// More switches or samples in one interval than a report holds.
    #[error("segment {segment}: more than {max} {what} in the interval of step {step} (reduce h)")]
    Overflow {
        /// Segment id.
        segment: usize,
        /// Communication step.
        step: u64,
        /// `switch events` or `samples`.
        what: &'static str,
        /// The capacity.
        max: usize,
    },
    /// All steps are done.
    #[error("segment {segment}: the run is already complete")]
    Finished {
        /// Segment id.
        segment: usize,
    },
}

/// A delayed in-edge's past (docs/model.md section 7): the signal its source published at
/// communication points `m`, in a ring of the last `len` of them; before `t = 0` the
/// signal is the one published at step 0. Over interval `k` the edge delivers the
/// published signal at `t - delay`, linearly interpolated between communication points,
/// held (zero-order hold: its value at `t_k - delay`) or as the line from its value at
/// `t_k - delay` to its value at `t_(k+1) - delay` (the linear and continuous holds; it
/// is then continuous across intervals). This needs `delay >= h`: only published values.
#[derive(Clone, Debug)]
struct DelayLine {
    /// Index into `edges_in`.
    edge: usize,
    samples: Vec<f64>,
}

impl DelayLine {
    fn new(edge: usize, delay: f64, h: f64) -> Self {
        let len = (delay / h).ceil() as usize + 3;
        DelayLine {
            edge,
            samples: vec![0.0; len],
        }
    }

    fn record(&mut self, k: u64, value: f64) {
        let len = self.samples.len() as u64;
        self.samples[(k % len) as usize] = value;
    }

    /// The signal at time `t` (at most the newest point `k`, at most `len - 2` points
    /// back), interpolated between the points at `m h`.
    fn at(&self, t: f64, h: f64, k: u64) -> f64 {
        let len = self.samples.len() as u64;
        let sample = |m: u64| self.samples[(m % len) as usize];
        if t <= 0.0 {
            return sample(0);
        }
        let x = t / h;
        let m = (x.floor() as u64).min(k);
        if m == k {
            return sample(k);
        }
        let frac = x - m as f64;
        sample(m) + frac * (sample(m + 1) - sample(m))
    }
}

/// A held input: `value + slope * tau`, `tau = t - t_k`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
struct Held {
    value: f64,
    slope: f64,
}

impl Held {
    #[inline]
    fn at(self, tau: f64) -> f64 {
        self.value + self.slope * tau
    }
}

/// The local ODE of one segment, with its held inputs for the current interval.
///
/// State: `[x, v, V, tau]` for `i > 1`, `[x0, v0, x1, v1, V, tau]` for `i = 1`, where
/// `tau = t - t_k` makes the extrapolated inputs autonomous.
#[derive(Clone, Debug)]
struct LocalSystem {
    first: bool,
    p: Params,
    ahead: Option<Params>,
    fric_head: Friction,
    fric_tail: Friction,
    tail_x: Held,
    tail_v: Held,
    ahead_x: Held,
    ahead_v: Held,
    ahead_volt: Held,
    /// Coupling input independent of the own voltage.
    coupling: Held,
    /// Sum of the diffusive gains: `C_i = coupling - diffusive * V_i`.
    diffusive: f64,
    current: f64,
    /// The FHN circuit works (a controller fault: `V' = -V`).
    controller: bool,
}

impl LocalSystem {
    fn dim(&self) -> usize {
        if self.first {
            6
        } else {
            4
        }
    }
    #[inline]
    fn idx(&self) -> (usize, usize, usize, usize) {
        // (x_head, v_head, V, tau)
        if self.first {
            (2, 3, 4, 5)
        } else {
            (0, 1, 2, 3)
        }
    }
    /// Position and velocity of the tail mass: live (segment 1) or held.
    #[inline]
    fn tail(&self, y: &[f64]) -> (f64, f64) {
        if self.first {
            (y[0], y[1])
        } else {
            let tau = y[self.idx().3];
            (self.tail_x.at(tau), self.tail_v.at(tau))
        }
    }

    /// Strain with the live head and the live (segment 1) or held tail.
    #[inline]
    fn strain(&self, y: &[f64]) -> f64 {
        y[self.idx().0] - self.tail(y).0
    }

    /// The segment's power terms in state `y` (`crate::energy`): strain rate with the live
    /// or held tail velocity, friction of the owned masses.
    fn power(&self, y: &[f64]) -> Power {
        let (_, vh, iv, _) = self.idx();
        let vt = self.tail(y).1;
        let mut friction = self.fric_head.force(y[vh]) * y[vh];
        if self.first {
            friction += self.fric_tail.force(y[1]) * y[1];
        }
        Power::of(&self.p, y[iv], y[vh] - vt, friction)
    }
}

impl OdeSystem for LocalSystem {
    fn dim(&self) -> usize {
        LocalSystem::dim(self)
    }

    fn rhs(&self, y: &[f64], dy: &mut [f64]) {
        let (xh, vh, iv, it) = self.idx();
        let tau = y[it];
        let (xt, vt) = self.tail(y);
        let p = &self.p;
        let s = y[xh] - xt;
        let w = y[vh] - vt;
        let volt = y[iv];
        let own = -0.5 * s - p.zeta * w + p.pi_v * volt;
        let ahead = match &self.ahead {
            Some(q) => {
                let sa = self.ahead_x.at(tau) - y[xh];
                let wa = self.ahead_v.at(tau) - y[vh];
                -0.5 * sa - q.zeta * wa + q.pi_v * self.ahead_volt.at(tau)
            }
            None => 0.0,
        };
        dy[xh] = y[vh];
        dy[vh] = own - ahead - self.fric_head.force(y[vh]);
        if self.first {
            dy[0] = y[1];
            dy[1] = -own - self.fric_tail.force(y[1]);
        }
        dy[iv] = if self.controller {
            fhn::current(p, volt, s) + self.coupling.at(tau) - self.diffusive * volt + self.current
        } else {
            -volt
        };
        dy[it] = 1.0;
    }

    fn jacobian<J: JacobianWriter>(&self, y: &[f64], jac: &mut J) {
        let (xh, vh, iv, it) = self.idx();
        let p = &self.p;
        // d own force / d (x_head, v_head, V, tau); the tail enters live or through tau.
        let mut d_own_tau = 0.0;
        if self.first {
            jac.add(0, 1, 1.0);
            let (_, slope) = self.fric_tail.force_and_slope(y[1]);
            // v0' = -own - fric(v0): own = -(x1 - x0)/2 - zeta (v1 - v0) + pi_v V.
            jac.add(1, 0, -0.5);
            jac.add(1, 1, -p.zeta - slope);
            jac.add(1, xh, 0.5);
            jac.add(1, vh, p.zeta);
            jac.add(1, iv, -p.pi_v);
            jac.add(vh, 0, 0.5);
            jac.add(vh, 1, p.zeta);
            if self.controller {
                jac.add(iv, 0, p.pi_s);
            }
        } else {
            d_own_tau = 0.5 * self.tail_x.slope + p.zeta * self.tail_v.slope;
            if self.controller {
                jac.add(iv, it, p.pi_s * self.tail_x.slope);
            }
        }
        let (_, slope) = self.fric_head.force_and_slope(y[vh]);
        jac.add(xh, vh, 1.0);
        let (mut d_x, mut d_v, mut d_tau) = (-0.5, -p.zeta, d_own_tau);
        if let Some(q) = &self.ahead {
            d_x -= 0.5;
            d_v -= q.zeta;
            d_tau -= -0.5 * self.ahead_x.slope - q.zeta * self.ahead_v.slope
                + q.pi_v * self.ahead_volt.slope;
        }
        jac.add(vh, xh, d_x);
        jac.add(vh, vh, d_v - slope);
        jac.add(vh, iv, p.pi_v);
        jac.add(vh, it, d_tau);
        if self.controller {
            jac.add(iv, iv, fhn::d_current_dv(p, y[iv]) - self.diffusive);
            jac.add(iv, xh, -p.pi_s);
            jac.add(iv, it, self.coupling.slope);
        } else {
            jac.add(iv, iv, -1.0);
        }
    }
}

/// The local integrator: a fixed-size RODAS for the 4- or 6-dimensional subsystem.
#[derive(Clone, Debug)]
enum LocalSolver {
    Head(Box<Rodas<FixedLu<4>>>),
    First(Box<Rodas<FixedLu<6>>>),
}

/// Online bookkeeping of one interval.
#[derive(Clone, Debug)]
struct Probe {
    tracker: SignTracker,
    next_sample: u64,
    sample_every: f64,
    t_end: f64,
    overflow: Option<&'static str>,
}

/// Everything that decides a Jacobi segment's future between two communication steps
/// (fail-over, docs/transport.md): restored into a segment made from the same spec, it
/// continues with the very bits of the one checkpointed. Its first two fields are those
/// of the overlap scheme's checkpoint (segment, progress), so the coordinator reads both
/// alike.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JacobiCheckpoint {
    /// The segment (1-based).
    pub segment: u64,
    /// Communication steps done.
    pub steps: u64,
    solver: crate::solver::Controller,
    y: Vec<f64>,
    previous: Vec<Boundary>,
    previous_own: Boundary,
    delay_lines: Vec<Vec<f64>>,
    /// `tail_x, tail_v, ahead_x, ahead_v, ahead_volt`, then the instantaneous coupling.
    held: [Held; 6],
    apart: Vec<Held>,
    tracker: SignTracker,
    next_sample: u64,
    stimuli: Vec<Stimulus>,
}

/// [`JacobiCheckpoint`]'s fields borrowed from a running segment: the same bytes,
/// written into a reused buffer ([`LocalSegment::checkpoint_into`]).
#[derive(Serialize)]
struct CheckpointRef<'a> {
    segment: u64,
    steps: u64,
    solver: crate::solver::Controller,
    y: &'a [f64],
    previous: &'a [Boundary],
    previous_own: Boundary,
    delay_lines: LinesRef<'a>,
    held: [Held; 6],
    apart: ApartRef<'a>,
    tracker: SignTracker,
    next_sample: u64,
    stimuli: &'a [Stimulus],
}

/// The delay lines' samples, as a sequence of sequences.
struct LinesRef<'a>(&'a [DelayLine]);

impl Serialize for LinesRef<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.0.iter().map(|l| &l.samples))
    }
}

/// The held edges' values, as a sequence.
struct ApartRef<'a>(&'a [(usize, Held)]);

impl Serialize for ApartRef<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.0.iter().map(|a| &a.1))
    }
}

impl JacobiCheckpoint {
    /// The checkpoint as bytes (postcard: lossless, every `f64` its 8 bytes).
    pub fn to_bytes(&self) -> Vec<u8> {
        postcard::to_allocvec(self).expect("a checkpoint always serialises")
    }

    /// A checkpoint from [`to_bytes`](Self::to_bytes).
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, postcard::Error> {
        postcard::from_bytes(bytes)
    }
}

/// One segment of the co-simulation, stepping one communication interval at a time.
#[derive(Clone, Debug)]
pub struct LocalSegment {
    spec: SegmentSpec,
    sources: Vec<usize>,
    sys: LocalSystem,
    solver: LocalSolver,
    y: Vec<f64>,
    y_tmp: Vec<f64>,
    k: u64,
    /// The inputs of the previous step (for linear extrapolation), in `sources` order.
    previous: Vec<Boundary>,
    /// This segment's own boundary of the previous step.
    previous_own: Boundary,
    /// One per delayed in-edge: the signal its source published at every communication
    /// point a delay can reach.
    delay_lines: Vec<DelayLine>,
    /// The held coupling of the instantaneous edges from sources without sensor faults
    /// (the continuous hold continues from it; `sys.coupling` adds the other edges).
    instant: Held,
    /// The in-edges held one by one (index into `edges_in`, ascending): the delayed ones
    /// and those whose source has a sensor fault, each weighted per piece.
    apart: Vec<(usize, Held)>,
    /// The diffusive gains of the edges not held apart.
    diffusive_together: f64,
    /// Free-running ([`LocalSegment::run_free`]): inputs of any step, held constant.
    free: bool,
    probe: Probe,
    pieces: Vec<f64>,
}

impl LocalSegment {
    /// A segment at rest with voltage `spec.v0` at `t = 0`.
    pub fn new(spec: SegmentSpec) -> Self {
        let first = spec.id == 1;
        // Edges whose source's sensor can fail are weighted per piece of time.
        let silenced = |e: &Edge| {
            spec.faults
                .iter()
                .any(|f| f.segment == e.from && f.kind == crate::model::FaultKind::Sensor)
        };
        let apart: Vec<(usize, Held)> = spec
            .edges_in
            .iter()
            .enumerate()
            .filter(|(_, e)| e.delay > 0.0 || silenced(e))
            .map(|(k, _)| (k, Held::default()))
            .collect();
        let diffusive_together: f64 = spec
            .edges_in
            .iter()
            .enumerate()
            .filter(|(k, e)| e.signal == Signal::Diffusive && !apart.iter().any(|a| a.0 == *k))
            .map(|(_, e)| e.gain)
            .sum();
        let sys = LocalSystem {
            first,
            p: spec.params,
            ahead: spec.ahead_params,
            fric_head: Friction::new(&spec.params),
            fric_tail: Friction::new(&spec.params),
            tail_x: Held::default(),
            tail_v: Held::default(),
            ahead_x: Held::default(),
            ahead_v: Held::default(),
            ahead_volt: Held::default(),
            coupling: Held::default(),
            diffusive: diffusive_together,
            current: 0.0,
            controller: true,
        };
        let opts = Options {
            rtol: spec.rtol,
            atol: spec.atol,
            method: spec.method.tableau(),
            ..Options::default()
        };
        let n = sys.dim();
        let solver = if first {
            LocalSolver::First(Box::new(Rodas::new(n, opts, FixedLu::default())))
        } else {
            LocalSolver::Head(Box::new(Rodas::new(n, opts, FixedLu::default())))
        };
        let mut y = vec![0.0; n];
        let (_, _, iv, _) = sys.idx();
        y[iv] = spec.v0;
        let sources = spec.sources();
        let probe = Probe {
            tracker: SignTracker::new(spec.v0),
            next_sample: 1,
            sample_every: spec.sample_every,
            t_end: spec.t_end,
            overflow: None,
        };
        let delay_lines = spec
            .edges_in
            .iter()
            .enumerate()
            .filter(|(_, e)| e.delay > 0.0)
            .map(|(k, e)| DelayLine::new(k, e.delay, spec.h))
            .collect();
        LocalSegment {
            previous: vec![Boundary::default(); sources.len()],
            previous_own: Boundary::default(),
            delay_lines,
            instant: Held::default(),
            apart,
            diffusive_together,
            free: false,
            sources,
            sys,
            solver,
            y_tmp: y.clone(),
            y,
            k: 0,
            probe,
            pieces: Vec::with_capacity(2 * (spec.stimuli.len() + spec.faults.len()) + 1),
            spec,
        }
    }

    /// The spec this segment runs.
    pub fn spec(&self) -> &SegmentSpec {
        &self.spec
    }

    /// The ids of the segments whose step-k boundaries [`LocalSegment::step`] takes, in
    /// the order it takes them.
    pub fn sources(&self) -> &[usize] {
        &self.sources
    }

    /// An external pulse that arrived during the run (`crate::inputs`): kept if it drives
    /// this segment (the others' currents do not enter its subsystem). It must start at or
    /// after the end of every interval integrated so far, which the clearance guarantees.
    pub fn add_stimulus(&mut self, pulse: Stimulus) {
        if pulse.segment == self.spec.id {
            self.spec.stimuli.push(pulse);
        }
    }

    /// Replace the stimuli (a segment respawned in an open run: its own, then every pulse
    /// sent so far through [`add_stimulus`](Self::add_stimulus)).
    pub fn replace_stimuli(&mut self, stimuli: Vec<Stimulus>) {
        self.spec.stimuli = stimuli;
    }

    /// Run free, as a controller paced by a wall clock does (`crawler run --clock wall`):
    /// [`step`](Self::step) then takes its sources' newest boundaries whatever their step
    /// and holds them constant over the interval (a zero-order hold of the newest data),
    /// reporting how stale the oldest one was. Not deterministic across runs: what is
    /// newest depends on the scheduler.
    pub fn run_free(&mut self) {
        self.free = true;
    }

    /// Whether the segment runs free ([`run_free`](Self::run_free)).
    pub fn is_free(&self) -> bool {
        self.free
    }

    /// The next communication step to run (all steps done when it equals `spec.steps()`).
    pub fn next_step(&self) -> u64 {
        self.k
    }

    /// The owned state now.
    pub fn own_state(&self) -> OwnState {
        own_state(&self.sys, &self.y)
    }

    /// The boundary message for the current communication point `t_k`.
    pub fn boundary(&self) -> Boundary {
        Boundary {
            step: self.k,
            segment: self.spec.id as u64,
            t: self.spec.time_of(self.k),
            state: self.own_state(),
        }
    }

    /// Advance over `[t_k, t_(k+1)]` given the step-`k` boundaries of [`LocalSegment::sources`]
    /// (same order), filling `report`. Deterministic: equal inputs give equal bits.
    pub fn step(
        &mut self,
        inputs: &[Boundary],
        report: &mut IntervalReport,
    ) -> Result<(), StepError> {
        let id = self.spec.id;
        let k = self.k;
        if k >= self.spec.steps() {
            return Err(StepError::Finished { segment: id });
        }
        let mut stale = 0;
        for (src, b) in self.sources.iter().zip(inputs) {
            stale = stale.max(k.saturating_sub(b.step));
            let step_ok = b.step == k || self.free;
            if !step_ok || b.segment != *src as u64 {
                return Err(StepError::WrongStep {
                    segment: id,
                    step: k,
                    source_id: *src,
                    got: b.step,
                });
            }
        }
        self.set_inputs(inputs);
        let (t0, t1) = (self.spec.time_of(k), self.spec.time_of(k + 1));
        *report = IntervalReport {
            step: k,
            segment: id as u64,
            t0,
            t1,
            stale_steps: stale,
            ..IntervalReport::default()
        };
        // Pieces: own stimulus edges and the edges of the faults that act on the
        // subsystem inside the interval.
        Stimulus::pieces(self.spec.stimuli.iter(), t0, t1, &mut self.pieces);
        Fault::cut(self.spec.faults.iter(), t0, t1, &mut self.pieces);
        let mut t = t0;
        let tau_index = self.sys.idx().3;
        self.y[tau_index] = 0.0;
        self.set_piece(0.5 * (t0 + self.pieces[0]));
        report.energy.start = self.sys.power(&self.y);
        let mut result = Ok(());
        for piece in 0..self.pieces.len() {
            let end = self.pieces[piece];
            let mid = 0.5 * (t + end);
            self.sys.current = Stimulus::current_at(self.spec.stimuli.iter(), id, mid);
            // The first piece's subsystem is set already (for the energy at t0).
            if piece > 0 {
                self.set_piece(mid);
            }
            let sys = &self.sys;
            let probe = &mut self.probe;
            let scratch = &mut self.y_tmp;
            let observer = |st: &DenseStep<'_>| {
                observe(sys, probe, scratch, st, t0, report);
                Flow::Continue
            };
            let r = match &mut self.solver {
                LocalSolver::Head(s) => s.integrate(sys, &mut t, &mut self.y, end, observer),
                LocalSolver::First(s) => s.integrate(sys, &mut t, &mut self.y, end, observer),
            };
            if let Err(source) = r {
                result = Err(StepError::Solver {
                    segment: id,
                    step: k,
                    source,
                });
                report.failed = true;
                break;
            }
        }
        let stats = self.stats();
        report.steps = stats.steps;
        report.rejected = stats.rejected;
        report.rhs_evals = stats.rhs_evals;
        report.jacobian_evals = stats.jacobian_evals;
        report.end = own_state(&self.sys, &self.y);
        report.energy.end = self.sys.power(&self.y);
        if result.is_ok() {
            if let Some(what) = self.probe.overflow.take() {
                result = Err(StepError::Overflow {
                    segment: id,
                    step: k,
                    what,
                    max: if what == "samples" {
                        MAX_SAMPLES
                    } else {
                        MAX_EVENTS
                    },
                });
                report.failed = true;
            }
        }
        self.previous.copy_from_slice(inputs);
        self.k += 1;
        result
    }

    /// The local solver's counters so far.
    pub fn stats(&self) -> Stats {
        match &self.solver {
            LocalSolver::Head(s) => s.stats(),
            LocalSolver::First(s) => s.stats(),
        }
    }

    /// Its checkpoint's bytes into `out` (cleared first; no allocation once `out` has
    /// grown to a checkpoint's size): those of [`checkpoint`](Self::checkpoint)'s
    /// [`JacobiCheckpoint::to_bytes`].
    pub fn checkpoint_into(&self, out: &mut Vec<u8>) {
        let sys = &self.sys;
        out.clear();
        let c = CheckpointRef {
            segment: self.spec.id as u64,
            steps: self.k,
            solver: match &self.solver {
                LocalSolver::Head(s) => s.controller(),
                LocalSolver::First(s) => s.controller(),
            },
            y: &self.y,
            previous: &self.previous,
            previous_own: self.previous_own,
            delay_lines: LinesRef(&self.delay_lines),
            held: [
                sys.tail_x,
                sys.tail_v,
                sys.ahead_x,
                sys.ahead_v,
                sys.ahead_volt,
                self.instant,
            ],
            apart: ApartRef(&self.apart),
            tracker: self.probe.tracker,
            next_sample: self.probe.next_sample,
            stimuli: &self.spec.stimuli,
        };
        let bytes = std::mem::take(out);
        *out = postcard::to_extend(&c, bytes).expect("a checkpoint always serialises");
    }

    /// Its checkpoint between two communication steps ([`JacobiCheckpoint`]).
    pub fn checkpoint(&self) -> JacobiCheckpoint {
        let mut bytes = Vec::new();
        self.checkpoint_into(&mut bytes);
        JacobiCheckpoint::from_bytes(&bytes).expect("a checkpoint reads back")
    }

    /// Continue from `c`, a checkpoint of this segment of this run (`Err` says why not).
    pub fn restore(&mut self, c: &JacobiCheckpoint) -> Result<(), &'static str> {
        let fits = c.segment == self.spec.id as u64
            && c.steps <= self.spec.steps()
            && c.y.len() == self.y.len()
            && c.previous.len() == self.previous.len()
            && c.apart.len() == self.apart.len()
            && c.delay_lines.len() == self.delay_lines.len()
            && c.delay_lines
                .iter()
                .zip(&self.delay_lines)
                .all(|(a, b)| a.len() == b.samples.len());
        if !fits {
            return Err("the checkpoint is not one of this segment of this run");
        }
        match &mut self.solver {
            LocalSolver::Head(s) => s.set_controller(c.solver),
            LocalSolver::First(s) => s.set_controller(c.solver),
        }
        self.y.clone_from(&c.y);
        self.previous.clone_from(&c.previous);
        self.previous_own = c.previous_own;
        for (line, samples) in self.delay_lines.iter_mut().zip(&c.delay_lines) {
            line.samples.clone_from(samples);
        }
        let [tx, tv, ax, av, avolt, instant] = c.held;
        let sys = &mut self.sys;
        (
            sys.tail_x,
            sys.tail_v,
            sys.ahead_x,
            sys.ahead_v,
            sys.ahead_volt,
        ) = (tx, tv, ax, av, avolt);
        self.instant = instant;
        for (slot, h) in self.apart.iter_mut().zip(&c.apart) {
            slot.1 = *h;
        }
        self.probe.tracker = c.tracker;
        self.probe.next_sample = c.next_sample;
        self.spec.stimuli.clone_from(&c.stimuli);
        self.k = c.steps;
        Ok(())
    }

    /// Set the held inputs of interval `k` from the step-`k` boundaries (and, for
    /// [`Hold::Linear`], the step-`k-1` ones).
    fn set_inputs(&mut self, inputs: &[Boundary]) {
        let hold = if self.k == 0 || self.free {
            Hold::Zoh
        } else {
            self.spec.hold
        };
        let h = self.spec.h;
        let held = |now: f64, before: f64, old: Held| match hold {
            Hold::Zoh => Held {
                value: now,
                slope: 0.0,
            },
            Hold::Linear => Held {
                value: now,
                slope: (now - before) / h,
            },
            Hold::Continuous => {
                let start = old.at(h);
                Held {
                    value: start,
                    slope: (2.0 * now - before - start) / h,
                }
            }
        };
        let own_now = self.boundary();
        let own_before = self.previous_own;
        let id = self.spec.id;
        let sources = &self.sources;
        // The boundaries of segment `j` now and one step before (own state for `j = id`).
        let of = |j: usize| -> (OwnState, OwnState) {
            if j == id {
                (own_now.state, own_before.state)
            } else {
                let p = sources
                    .iter()
                    .position(|&s| s == j)
                    .expect("every needed segment is a source");
                (inputs[p].state, self.previous[p].state)
            }
        };
        let position = |m: usize| -> (f64, f64) {
            let (now, before) = of(owner_of_mass(m));
            if m == 0 {
                (now.x_tail, before.x_tail)
            } else {
                (now.x, before.x)
            }
        };
        if id > 1 {
            let (now, before) = of(id - 1);
            self.sys.tail_x = held(now.x, before.x, self.sys.tail_x);
            self.sys.tail_v = held(now.v, before.v, self.sys.tail_v);
        }
        if id < self.spec.segments {
            let (now, before) = of(id + 1);
            self.sys.ahead_x = held(now.x, before.x, self.sys.ahead_x);
            self.sys.ahead_v = held(now.v, before.v, self.sys.ahead_v);
            self.sys.ahead_volt = held(now.voltage, before.voltage, self.sys.ahead_volt);
        }
        // The coupling is linear in its signals: the sum of the held signals (the
        // continuous hold holds the weighted sum itself).
        let mut c = Held::default();
        let (mut c_now, mut c_before) = (0.0, 0.0);
        let mut lines = self.delay_lines.iter_mut();
        for (n, e) in self.spec.edges_in.iter().enumerate() {
            let (now, before) = match e.signal {
                Signal::Strain => {
                    let (head, head_before) = position(e.from);
                    let (tail, tail_before) = position(e.from - 1);
                    (head - tail, head_before - tail_before)
                }
                Signal::Voltage | Signal::Diffusive => {
                    let (b, bb) = of(e.from);
                    (b.voltage, bb.voltage)
                }
            };
            if e.delay > 0.0 {
                lines
                    .next()
                    .expect("a delay line per delayed edge")
                    .record(self.k, now);
                continue;
            }
            if let Some(slot) = self.apart.iter_mut().find(|a| a.0 == n) {
                slot.1 = held(now, before, slot.1);
                continue;
            }
            if hold == Hold::Continuous {
                c_now += e.gain * now;
                c_before += e.gain * before;
            } else {
                let hv = held(now, before, Held::default());
                c.value += e.gain * hv.value;
                c.slope += e.gain * hv.slope;
            }
        }
        self.instant = if hold == Hold::Continuous {
            held(c_now, c_before, self.instant)
        } else {
            c
        };
        let (t0, t1) = (self.spec.time_of(self.k), self.spec.time_of(self.k + 1));
        for line in &self.delay_lines {
            let e = &self.spec.edges_in[line.edge];
            let from = line.at(t0 - e.delay, h, self.k);
            let slope = match hold {
                Hold::Zoh => 0.0,
                Hold::Linear | Hold::Continuous => {
                    (line.at(t1 - e.delay, h, self.k) - from) / (t1 - t0)
                }
            };
            let slot = self
                .apart
                .iter_mut()
                .find(|a| a.0 == line.edge)
                .expect("every delayed edge is held apart");
            slot.1 = Held { value: from, slope };
        }
        self.previous_own = own_now;
    }

    /// The subsystem in the piece of time around `t` (stimuli aside): the health of this
    /// segment, of segment `id + 1` and of the sources of the edges held apart, and the
    /// coupling from the instantaneous edges and the edges held apart, each weighted by
    /// its source's sensing. Without faults every factor is 1 (the same bits).
    fn set_piece(&mut self, t: f64) {
        let faults = &self.spec.faults;
        let own = Fault::health_at(faults.iter(), self.spec.id, t);
        self.sys.p = self.spec.params;
        self.sys.p.pi_v *= own.actuator;
        self.sys.p.pi_s *= own.sensing();
        self.sys.controller = own.controller;
        if let (Some(q), Some(base)) = (self.sys.ahead.as_mut(), self.spec.ahead_params) {
            *q = base;
            q.pi_v *= Fault::health_at(faults.iter(), self.spec.id + 1, t).actuator;
        }
        let mut c = self.instant;
        let mut diffusive = self.diffusive_together;
        for &(n, held) in &self.apart {
            let e = &self.spec.edges_in[n];
            let gain = e.gain * Fault::health_at(faults.iter(), e.from, t).sensing();
            c.value += gain * held.value;
            c.slope += gain * held.slope;
            if e.signal == Signal::Diffusive {
                diffusive += gain;
            }
        }
        self.sys.coupling = c;
        self.sys.diffusive = diffusive;
    }
}

fn own_state(sys: &LocalSystem, y: &[f64]) -> OwnState {
    let (xh, vh, iv, _) = sys.idx();
    let (x_tail, v_tail) = if sys.first { (y[0], y[1]) } else { (0.0, 0.0) };
    OwnState {
        x: y[xh],
        v: y[vh],
        voltage: y[iv],
        x_tail,
        v_tail,
    }
}

/// Events, extrema and samples of one accepted local step.
fn observe(
    sys: &LocalSystem,
    probe: &mut Probe,
    scratch: &mut [f64],
    st: &DenseStep<'_>,
    _t0: f64,
    report: &mut IntervalReport,
) {
    let (_, _, iv, _) = sys.idx();
    if let Some((t, up)) = probe.tracker.crossing(st, iv) {
        if !report.push_event(SwitchEvent { t, up }) {
            probe.overflow = Some("switch events");
        }
    }
    for s in 1..=EXTREMA_SAMPLES {
        let y: &[f64] = if s == EXTREMA_SAMPLES {
            st.y1
        } else {
            let ts = st.t0 + (st.t1 - st.t0) * s as f64 / EXTREMA_SAMPLES as f64;
            st.eval_into(ts, scratch);
            scratch
        };
        report.max_abs_voltage = report.max_abs_voltage.max(y[iv].abs());
        report.max_abs_strain = report.max_abs_strain.max(sys.strain(y).abs());
    }
    let mut integral = [report.energy.integral];
    energy::integrate(
        st,
        (st.t0, st.t1),
        scratch,
        &mut [Power::default()],
        |y, p| p[0] = sys.power(y),
        &mut integral,
    );
    report.energy.integral = integral[0];
    loop {
        let ts = probe.next_sample as f64 * probe.sample_every;
        if ts > st.t1 || ts > probe.t_end * (1.0 + 1e-12) {
            break;
        }
        let n = report.n_samples as usize;
        if n >= MAX_SAMPLES {
            probe.overflow = Some("samples");
            break;
        }
        let y: &[f64] = if ts >= st.t1 {
            st.y1
        } else {
            st.eval_into(ts, scratch);
            scratch
        };
        report.samples[n] = OwnSample {
            index: probe.next_sample,
            state: own_state(sys, y),
        };
        report.n_samples += 1;
        probe.next_sample += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::jacobian_and_fd;

    fn system(first: bool, ahead: bool) -> LocalSystem {
        let p = Params::PAPER_FIG2;
        let mut q = p;
        q.zeta = 3.0;
        q.pi_v = 0.7;
        LocalSystem {
            first,
            p,
            ahead: ahead.then_some(q),
            fric_head: Friction::new(&p),
            fric_tail: Friction::new(&p),
            tail_x: Held {
                value: 0.1,
                slope: 0.3,
            },
            tail_v: Held {
                value: 1e-4,
                slope: -0.2,
            },
            ahead_x: Held {
                value: 0.7,
                slope: 0.05,
            },
            ahead_v: Held {
                value: -2e-4,
                slope: 0.4,
            },
            ahead_volt: Held {
                value: 1.2,
                slope: -3.0,
            },
            coupling: Held {
                value: 500.0,
                slope: 80.0,
            },
            diffusive: 300.0,
            current: 20.0,
            controller: true,
        }
    }

    #[test]
    fn local_jacobian_matches_finite_differences() {
        let cases = [(true, true), (true, false), (false, true), (false, false)];
        for ((first, ahead), controller) in cases.into_iter().flat_map(|c| [(c, true), (c, false)])
        {
            // A controller fault leaves V' = -V.
            let mut sys = system(first, ahead);
            sys.controller = controller;
            let n = sys.dim();
            let y: Vec<f64> = (0..n)
                .map(|k| [0.3, 2e-4, 0.8, -1e-4, 1.1, 0.004][k % 6])
                .collect();
            let (an, fdm) = jacobian_and_fd(&sys, &y);
            for c in 0..n {
                for r in 0..n {
                    let fd = fdm.get(r, c);
                    let row: f64 = (0..n).map(|cc| an.get(r, cc).abs()).fold(1.0, f64::max);
                    assert!(
                        (fd - an.get(r, c)).abs() <= 1e-6 * row,
                        "first={first} ahead={ahead} controller={controller}: d f{r}/d y{c}: \
                         analytic {} fd {fd}",
                        an.get(r, c)
                    );
                }
            }
        }
    }

    #[test]
    fn steps_cover_t_end_exactly() {
        let mut spec = SegmentSpec {
            id: 1,
            segments: 1,
            params: Params::PAPER_FIG2,
            ahead_params: None,
            edges_in: vec![],
            stimuli: vec![],
            v0: 2.0,
            t_end: 1.0,
            h: 0.01,
            sample_every: 0.05,
            rtol: 1e-6,
            atol: 1e-9,
            method: Method::Rodas4,
            hold: Hold::Zoh,
            faults: vec![],
        };
        assert_eq!(spec.steps(), 100);
        assert_eq!(spec.time_of(100), 1.0);
        spec.t_end = 1.005;
        assert_eq!(spec.steps(), 101);
        assert_eq!(spec.time_of(101), 1.005);

        // The method is a named enum in the config a segment process reads: an unknown
        // one is refused, not run as some default.
        spec.method = Method::Rodas5p;
        let json = serde_json::to_string(&spec).unwrap();
        assert!(json.contains("\"method\":\"rodas5p\""), "{json}");
        assert_eq!(serde_json::from_str::<SegmentSpec>(&json).unwrap(), spec);
        let unknown = json.replace("rodas5p", "rodas9");
        let err = serde_json::from_str::<SegmentSpec>(&unknown).unwrap_err();
        assert!(err.to_string().contains("rodas9"), "{err}");
    }
}

#[cfg(test)]
mod checkpoint_tests {
    use super::*;
    use crate::model::{FaultKind, Signal};

    /// Three segments with every kind of state a checkpoint carries: a delayed edge (its
    /// delay line), a source whose sensor fails (an edge held apart), the continuous hold
    /// (held values carried from interval to interval).
    fn specs() -> Vec<SegmentSpec> {
        let mut edges = Edge::direct_wave(3, 2e4);
        edges[0].delay = 0.05;
        edges.push(Edge::new(2, 1, Signal::Diffusive, 40.0));
        let faults = vec![Fault {
            segment: 2,
            kind: FaultKind::Sensor,
            at: 0.3037,
            until: 0.52,
        }];
        let v0 = [0.3, -1.2, 1.5];
        (1..=3)
            .map(|i| SegmentSpec {
                id: i,
                segments: 3,
                params: Params::PAPER_FIG2,
                ahead_params: (i < 3).then_some(Params::PAPER_FIG2),
                edges_in: edges.iter().filter(|e| e.to == i).copied().collect(),
                stimuli: vec![],
                v0: v0[i - 1],
                t_end: 1.0,
                h: 0.01,
                sample_every: 0.05,
                rtol: 1e-6,
                atol: 1e-9,
                method: crate::solver::Method::Rodas4,
                hold: Hold::Continuous,
                faults: faults.clone(),
            })
            .collect()
    }

    /// Step every segment from its current step to `until`, as the lockstep does; the
    /// reports of every step.
    fn run(segs: &mut [LocalSegment], until: u64) -> Vec<IntervalReport> {
        let mut out = Vec::new();
        while segs[0].next_step() < until {
            let bounds: Vec<Boundary> = segs.iter().map(|s| s.boundary()).collect();
            for s in segs.iter_mut() {
                let inputs: Vec<Boundary> = s.sources().iter().map(|&j| bounds[j - 1]).collect();
                let mut r = IntervalReport::default();
                s.step(&inputs, &mut r).unwrap();
                out.push(r);
            }
        }
        out
    }

    /// A segment restored from a checkpoint into a fresh segment of the same spec goes on
    /// with the bits of the one that was not interrupted; the borrowed and the owned
    /// checkpoint are the same bytes; a checkpoint of another segment is refused.
    #[test]
    fn a_restored_segment_continues_with_the_same_bits() {
        let mut whole: Vec<LocalSegment> = specs().into_iter().map(LocalSegment::new).collect();
        let all = run(&mut whole, 100);
        let mut first: Vec<LocalSegment> = specs().into_iter().map(LocalSegment::new).collect();
        let before = run(&mut first, 37);
        assert_eq!(before[..], all[..before.len()]);
        let mut resumed: Vec<LocalSegment> = Vec::new();
        let mut bytes = Vec::new();
        for (s, spec) in first.iter().zip(specs()) {
            s.checkpoint_into(&mut bytes);
            assert_eq!(bytes, s.checkpoint().to_bytes());
            let c = JacobiCheckpoint::from_bytes(&bytes).unwrap();
            assert_eq!(c.steps, 37);
            let mut fresh = LocalSegment::new(spec);
            fresh.restore(&c).unwrap();
            resumed.push(fresh);
        }
        let after = run(&mut resumed, 100);
        assert_eq!(after[..], all[before.len()..]);
        for (a, b) in resumed.iter().zip(&whole) {
            assert_eq!(a.own_state(), b.own_state());
        }
        let other = first[0].checkpoint();
        let mut wrong = LocalSegment::new(specs().remove(1));
        assert!(wrong.restore(&other).is_err());
    }
}
