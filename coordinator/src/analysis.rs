//! Gait measures (docs/model.md section 4), computed online from the solver's dense output.
//!
//! - Switch events: sign changes of every `V_i`, located by root-finding on the dense
//!   output of the step in which they happen.
//! - Window: from segment 1's 4th upward switch to its last upward switch (whole periods;
//!   the first 3 periods are transient).
//! - Period: mean time between successive upward switches of a segment inside the window.
//! - Crawl speed: displacement of `x_com = mean_j x_j` over the window divided by its
//!   length; stride = displacement per period.
//! - max |V_i|, max |S_i| over the window: the dense output is sampled at
//!   [`SAMPLES_PER_STEP`] points of every step and at every upward switch of segment 1, so
//!   that each sample is credited to the right period.
//! - Phase lag of segment i+1 behind i: `(t_up(i+1) - t_up(i)) / period` wrapped to
//!   `[-0.5, 0.5)` (circular mean over the window); wave speed: `1 / mean time lag`,
//!   positive when the wave runs tail to head.

use serde::Serialize;

pub mod faults;

use segment::model::{Chain, Layout};
use segment::solver::{DenseStep, SignTracker};

use crate::energy::{EnergyMeasures, EnergyRecord, Meter};

/// Interior points of every step at which the extrema are sampled.
pub const SAMPLES_PER_STEP: usize = 8;

/// Direction of a switch.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Direction {
    /// `V` goes from negative to positive.
    Up,
    /// `V` goes from positive to negative.
    Down,
}

impl Direction {
    /// `up` or `down`.
    pub fn name(self) -> &'static str {
        match self {
            Direction::Up => "up",
            Direction::Down => "down",
        }
    }
}

/// A switch of segment `segment` (1-based) at time `t`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Event {
    /// Segment id.
    pub segment: usize,
    /// Switch time.
    pub t: f64,
    /// Direction of the switch.
    pub direction: Direction,
}

/// Extrema of one period of segment 1 (between two of its upward switches), per segment.
#[derive(Clone, Debug, PartialEq)]
pub struct Bin {
    /// max |V_i|, index `i - 1`.
    pub max_v: Vec<f64>,
    /// max |S_i|, index `i - 1`.
    pub max_s: Vec<f64>,
}

impl Bin {
    /// Zero extrema for `n` segments.
    pub fn new(n: usize) -> Self {
        Bin {
            max_v: vec![0.0; n],
            max_s: vec![0.0; n],
        }
    }
}

/// What a run recorded: events, per-period extrema, trajectory rows; the gait measures
/// are computed from it. Built online from a coupled run ([`Recorder`]) or from the
/// segments' interval reports (`crate::assemble`).
#[derive(Clone, Debug, PartialEq)]
pub struct Record {
    layout: Layout,
    /// Trajectory rows `t, x0..xN, v0..vN, V1..VN`, flattened.
    rows: Vec<f64>,
    events: Vec<Event>,
    /// `(t, x_com)` at every upward switch of segment 1.
    seg1_up: Vec<(f64, f64)>,
    /// Bin `b` holds the extrema between segment 1's `b`-th and `b+1`-th upward switch.
    bins: Vec<Bin>,
    /// The voltages' extremes over the last half of the run.
    tail: Tail,
    /// Energy snapshots (docs/model.md section 5).
    energy: EnergyRecord,
}

impl Record {
    /// A record from its parts (events in time order; `bins.len() == seg1_up.len() + 1`).
    pub fn from_parts(
        layout: Layout,
        rows: Vec<f64>,
        events: Vec<Event>,
        seg1_up: Vec<(f64, f64)>,
        bins: Vec<Bin>,
        tail: Tail,
    ) -> Self {
        debug_assert_eq!(bins.len(), seg1_up.len() + 1);
        Record {
            layout,
            rows,
            events,
            seg1_up,
            bins,
            tail,
            energy: EnergyRecord::empty(layout.segments),
        }
    }

    /// The record with its energy snapshots (one per upward switch of segment 1).
    pub fn with_energy(mut self, energy: EnergyRecord) -> Self {
        debug_assert_eq!(energy.at_up.len(), self.seg1_up.len());
        self.energy = energy;
        self
    }

    /// The energy measures (docs/model.md section 5) of what was recorded.
    pub fn energy(&self) -> EnergyMeasures {
        self.energy.measures()
    }

    /// Number of columns of a trajectory row.
    pub fn columns(&self) -> usize {
        1 + 2 * (self.layout.segments + 1) + self.layout.segments
    }

    /// The switch events, in time order.
    pub fn events(&self) -> &[Event] {
        &self.events
    }

    /// Trajectory rows (flattened, [`Record::columns`] per row).
    pub fn rows(&self) -> &[f64] {
        &self.rows
    }

    /// The layout recorded.
    pub fn layout(&self) -> Layout {
        self.layout
    }

    /// The gait measures of what was recorded, with the [`Regime`] when the run's end is
    /// known (`None`: a point that was not run).
    pub fn metrics(&self, settling: Option<&Settling>) -> Metrics {
        let mut m = metrics(self);
        m.regime = settling.map(|s| regime(self, s));
        m.oscillating = m.regime == Some(Regime::Relaxation);
        m
    }
}

/// What a run settled into (docs/model.md section 4, "Regime").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Regime {
    /// A relaxation oscillation: in segment 1's last complete period every segment
    /// switched up and down and reached its outer branches (`max |V_i| >= 1.5 V_fold`),
    /// and the run ended within two periods of that period's end.
    Relaxation,
    /// A sustained oscillation that never reaches the outer branches: not at rest, every
    /// voltage turning back at least twice in each of the last two quarters of the run,
    /// its range over the last quarter at least 90 % of the range over the quarter
    /// before, and `max |V_i| < 1.5 V_fold` over the last half.
    SmallOscillation,
    /// An equilibrium: the right-hand side at the final state is below [`REST_RESIDUAL`].
    Rest,
    /// None of the above yet: the run ended before it settled (too short for the
    /// period, or still converging).
    Transient,
}

impl Regime {
    /// The name in summary.json and sweep.csv.
    pub fn name(self) -> &'static str {
        match self {
            Regime::Relaxation => "relaxation",
            Regime::SmallOscillation => "small_oscillation",
            Regime::Rest => "rest",
            Regime::Transient => "transient",
        }
    }

    /// The regime named `name` (as [`Regime::name`] writes it).
    pub fn from_name(name: &str) -> Option<Regime> {
        [
            Regime::Relaxation,
            Regime::SmallOscillation,
            Regime::Rest,
            Regime::Transient,
        ]
        .into_iter()
        .find(|r| r.name() == name)
    }
}

/// A final state is at rest when every component of the chain ODE's right-hand side is
/// below this (velocities, accelerations and `V_i' / pi_c_i`).
pub const REST_RESIDUAL: f64 = 1e-6;

/// What classifying a run needs beyond its record.
#[derive(Clone, Debug, PartialEq)]
pub struct Settling {
    /// The time reached.
    pub t: f64,
    /// `V_fold` of every segment (0 without bistability, `pi_l <= 0`).
    pub v_fold: Vec<f64>,
    /// The right-hand side at the final state, as [`REST_RESIDUAL`] measures it.
    pub residual: f64,
}

fn regime(r: &Record, s: &Settling) -> Regime {
    let n = r.layout.segments;
    if s.residual < REST_RESIDUAL {
        return Regime::Rest;
    }
    let m = r.seg1_up.len();
    if m >= 2 {
        let (a, b) = (r.seg1_up[m - 2].0, r.seg1_up[m - 1].0);
        let eps = 1e-9 * b.abs().max(1.0);
        let switched = |i: usize, d: Direction| {
            r.events
                .iter()
                .any(|e| e.segment == i && e.direction == d && e.t >= a - eps && e.t <= b + eps)
        };
        let bin = &r.bins[m - 1];
        let relaxing = (1..=n).all(|i| {
            let vf = s.v_fold[i - 1];
            vf > 0.0
                && bin.max_v[i - 1] >= 1.5 * vf
                && switched(i, Direction::Up)
                && switched(i, Direction::Down)
        });
        if relaxing && s.t - b <= 2.0 * (b - a) {
            return Regime::Relaxation;
        }
    }
    let sustained_small = (1..=n).all(|i| {
        let vf = s.v_fold[i - 1];
        match (r.tail.range(0, i), r.tail.range(1, i), r.tail.max_abs(i)) {
            (Some(third), Some(last), Some(big)) => {
                r.tail.oscillates(i)
                    && last > 0.0
                    && last >= 0.9 * third
                    && (vf <= 0.0 || big < 1.5 * vf)
            }
            _ => false,
        }
    });
    if sustained_small {
        Regime::SmallOscillation
    } else {
        Regime::Transient
    }
}

/// The signed extremes of every voltage over the third and the last quarter of a run
/// (`[t_end / 2, 3 t_end / 4)` and `[3 t_end / 4, t_end]`), from the states a runner
/// passes it: whether an oscillation is sustained or dying out, and how large it is.
#[derive(Clone, Debug, PartialEq)]
pub struct Tail {
    t_end: f64,
    /// `[min, max]` of `V_i` (index `i - 1`) in each span; `[inf, -inf]` before any.
    spans: [Vec<[f64; 2]>; 2],
    /// The last value taken of `V_i` and the sign of its last change.
    last: Vec<Option<(f64, i8)>>,
    /// Turning points of `V_i` (its change reversing sign) in each span.
    turns: [Vec<u32>; 2],
}

impl Tail {
    /// No states seen yet, for `n` segments and a run to `t_end`.
    pub fn new(n: usize, t_end: f64) -> Self {
        let empty = vec![[f64::INFINITY, f64::NEG_INFINITY]; n];
        Tail {
            t_end,
            spans: [empty.clone(), empty],
            last: vec![None; n],
            turns: [vec![0; n], vec![0; n]],
        }
    }

    /// Take in `V_i = v` at time `t` (segment `i`, 1-based; in time order per segment).
    pub fn take(&mut self, t: f64, i: usize, v: f64) {
        let span = if t >= 0.75 * self.t_end {
            Some(1)
        } else if t >= 0.5 * self.t_end {
            Some(0)
        } else {
            None
        };
        let dir = match self.last[i - 1] {
            Some((prev, d)) => {
                let now = if v > prev {
                    1
                } else if v < prev {
                    -1
                } else {
                    d
                };
                if let (Some(k), true) = (span, d != 0 && now != d) {
                    self.turns[k][i - 1] += 1;
                }
                now
            }
            None => 0,
        };
        self.last[i - 1] = Some((v, dir));
        let Some(span) = span else {
            return;
        };
        let e = &mut self.spans[span][i - 1];
        e[0] = e[0].min(v);
        e[1] = e[1].max(v);
    }

    /// Whether `V_i` turned at least twice in both spans.
    fn oscillates(&self, i: usize) -> bool {
        self.turns[0][i - 1] >= 2 && self.turns[1][i - 1] >= 2
    }

    /// Take in every voltage of the chain state `y` at `t`.
    pub fn take_state(&mut self, t: f64, l: Layout, y: &[f64]) {
        for i in 1..=l.segments {
            self.take(t, i, y[l.voltage(i)]);
        }
    }

    fn range(&self, span: usize, i: usize) -> Option<f64> {
        let [lo, hi] = self.spans[span][i - 1];
        (lo <= hi).then_some(hi - lo)
    }

    fn max_abs(&self, i: usize) -> Option<f64> {
        let (a, b) = (self.spans[0][i - 1], self.spans[1][i - 1]);
        let lo = a[0].min(b[0]);
        let hi = a[1].max(b[1]);
        (lo <= hi).then_some(lo.abs().max(hi.abs()))
    }
}

/// Collects events, per-period extrema and trajectory samples from accepted steps of the
/// coupled solver.
#[derive(Clone, Debug)]
pub struct Recorder {
    record: Record,
    energy: Meter,
    sample_every: Option<f64>,
    t_end: f64,
    next_sample: u64,
    trackers: Vec<SignTracker>,
    scratch: Vec<f64>,
    pending: Vec<(f64, usize, Direction)>,
}

impl Recorder {
    /// A recorder for `chain` starting at state `y0` at `t = 0`.
    /// `sample_every = None` keeps no trajectory (sweeps).
    pub fn new(chain: &Chain, y0: &[f64], t_end: f64, sample_every: Option<f64>) -> Self {
        let layout = chain.layout();
        let n = layout.segments;
        let mut r = Recorder {
            record: Record {
                layout,
                rows: Vec::new(),
                events: Vec::new(),
                seg1_up: Vec::new(),
                bins: vec![Bin::new(n)],
                tail: Tail::new(n, t_end),
                energy: EnergyRecord::empty(n),
            },
            energy: Meter::new(chain, y0),
            sample_every,
            t_end,
            next_sample: 0,
            trackers: (1..=n)
                .map(|i| SignTracker::new(y0[layout.voltage(i)]))
                .collect(),
            scratch: vec![0.0; layout.dim()],
            pending: Vec::new(),
        };
        r.credit(y0);
        if r.sample_every.is_some() {
            push_row(&mut r.record.rows, layout, 0.0, y0);
            r.next_sample = 1;
        }
        r
    }

    /// What was recorded so far.
    pub fn record(&self) -> &Record {
        &self.record
    }

    /// The finished record.
    pub fn finish(self) -> Record {
        self.record.with_energy(self.energy.finish())
    }

    /// Credit state `y` to the extrema of the current period.
    fn credit(&mut self, y: &[f64]) {
        let l = self.record.layout;
        let bin = self
            .record
            .bins
            .last_mut()
            .expect("there is always an open bin");
        for i in 1..=l.segments {
            let v = y[l.voltage(i)].abs();
            let s = l.strain(y, i).abs();
            if v > bin.max_v[i - 1] {
                bin.max_v[i - 1] = v;
            }
            if s > bin.max_s[i - 1] {
                bin.max_s[i - 1] = s;
            }
        }
    }

    /// Take in one accepted step.
    pub fn on_step(&mut self, step: &DenseStep<'_>) {
        let l = self.record.layout;
        let (t0, t1) = (step.t0, step.t1);
        // 1. Switch events of every segment in this step.
        self.pending.clear();
        for i in 1..=l.segments {
            if let Some((t, up)) = self.trackers[i - 1].crossing(step, l.voltage(i)) {
                let dir = if up { Direction::Up } else { Direction::Down };
                self.pending.push((t, i, dir));
            }
        }
        self.pending
            .sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        // 2. Extrema at interior samples and at segment 1's upward switches, in time order.
        let mut next_event = 0;
        for s in 1..=SAMPLES_PER_STEP {
            let ts = t0 + (t1 - t0) * s as f64 / SAMPLES_PER_STEP as f64;
            while next_event < self.pending.len() && self.pending[next_event].0 <= ts {
                let (te, seg, dir) = self.pending[next_event];
                next_event += 1;
                self.record.events.push(Event {
                    segment: seg,
                    t: te,
                    direction: dir,
                });
                if seg == 1 && dir == Direction::Up {
                    let mut y = std::mem::take(&mut self.scratch);
                    step.eval_into(te, &mut y);
                    self.credit(&y);
                    self.record.seg1_up.push((te, l.x_com(&y)));
                    self.record.bins.push(Bin::new(l.segments));
                    self.credit(&y);
                    self.scratch = y;
                }
            }
            if s == SAMPLES_PER_STEP {
                self.credit(step.y1);
                self.record.tail.take_state(t1, l, step.y1);
            } else {
                let mut y = std::mem::take(&mut self.scratch);
                step.eval_into(ts, &mut y);
                self.credit(&y);
                self.record.tail.take_state(ts, l, &y);
                self.scratch = y;
            }
        }
        // 3. Trajectory samples at multiples of sample_every in (t0, t1].
        if let Some(every) = self.sample_every {
            loop {
                let ts = self.next_sample as f64 * every;
                if ts > t1 || ts > self.t_end * (1.0 + 1e-12) {
                    break;
                }
                let mut y = std::mem::take(&mut self.scratch);
                if ts >= t1 {
                    y.copy_from_slice(step.y1);
                } else {
                    step.eval_into(ts, &mut y);
                }
                push_row(&mut self.record.rows, l, ts, &y);
                self.scratch = y;
                self.next_sample += 1;
            }
        }
        // 4. Energy integrals, with a snapshot at each of segment 1's upward switches.
        let ups = self
            .pending
            .iter()
            .filter(|e| e.1 == 1 && e.2 == Direction::Up);
        self.energy.on_step(step, ups.map(|e| e.0));
    }
}

/// Append the trajectory row of state `y` at `t`.
fn push_row(rows: &mut Vec<f64>, l: Layout, t: f64, y: &[f64]) {
    rows.push(t);
    rows.extend((0..=l.segments).map(|j| y[l.x(j)]));
    rows.extend((0..=l.segments).map(|j| y[l.v(j)]));
    rows.extend((1..=l.segments).map(|i| y[l.voltage(i)]));
}

/// Per-segment measures.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SegmentMetrics {
    /// Segment id.
    pub id: usize,
    /// Mean period inside the window.
    pub period: Option<f64>,
    /// All upward switch times.
    pub up_switches: Vec<f64>,
    /// All downward switch times.
    pub down_switches: Vec<f64>,
    /// max |V_i| inside the window.
    pub max_abs_voltage: Option<f64>,
    /// max |S_i| inside the window.
    pub max_abs_strain: Option<f64>,
}

/// The gait measures of docs/model.md section 4.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Metrics {
    /// Whether the run settled into a relaxation oscillation (`regime` is `relaxation`).
    pub oscillating: bool,
    /// What the run settled into; `None` for a point that was not run.
    pub regime: Option<Regime>,
    /// The measuring window `[t0, t1]`.
    pub window: Option<[f64; 2]>,
    /// Period of segment 1.
    pub period: Option<f64>,
    /// Centre-of-mass speed over the window.
    pub crawl_speed: Option<f64>,
    /// Displacement per period.
    pub stride: Option<f64>,
    /// max |V_i| over segments, inside the window.
    pub max_abs_voltage: Option<f64>,
    /// max |S_i| over segments, inside the window.
    pub max_abs_strain: Option<f64>,
    /// Phase lag of segment i+1 behind segment i, in periods, `[-0.5, 0.5)`.
    pub phase_lags: Vec<Option<f64>>,
    /// Segment length over the mean time lag; positive tail to head.
    pub wave_speed: Option<f64>,
    /// All segments oscillate with one period (within 1e-3 relative).
    pub locked: Option<bool>,
    /// Per-segment measures.
    pub per_segment: Vec<SegmentMetrics>,
}

/// `x` wrapped into `[-0.5, 0.5)`.
pub(crate) fn wrap_half(x: f64) -> f64 {
    let w = x - x.round();
    if w >= 0.5 {
        w - 1.0
    } else if w < -0.5 {
        w + 1.0
    } else {
        w
    }
}

/// The circular mean of the offset of the nearest switch of `next` to each of `mine`, in
/// periods `p`, in `[-0.5, 0.5)`; `None` without switches.
pub(crate) fn circular_lag(mine: impl Iterator<Item = f64>, next: &[f64], p: f64) -> Option<f64> {
    let (mut sin, mut cos, mut count) = (0.0, 0.0, 0usize);
    for t in mine {
        let nearest = next
            .iter()
            .copied()
            .min_by(|a, b| (a - t).abs().total_cmp(&(b - t).abs()))?;
        let phase = 2.0 * std::f64::consts::PI * (nearest - t) / p;
        sin += phase.sin();
        cos += phase.cos();
        count += 1;
    }
    (count > 0).then(|| wrap_half(sin.atan2(cos) / (2.0 * std::f64::consts::PI)))
}

fn metrics(r: &Record) -> Metrics {
    let n = r.layout.segments;
    let ups_of = |i: usize| -> Vec<f64> {
        r.events
            .iter()
            .filter(|e| e.segment == i && e.direction == Direction::Up)
            .map(|e| e.t)
            .collect()
    };
    let downs_of = |i: usize| -> Vec<f64> {
        r.events
            .iter()
            .filter(|e| e.segment == i && e.direction == Direction::Down)
            .map(|e| e.t)
            .collect()
    };
    let m = r.seg1_up.len();
    let window = (m >= 5).then(|| [r.seg1_up[3].0, r.seg1_up[m - 1].0]);
    let in_window = |t: f64, w: [f64; 2]| {
        let eps = 1e-9 * w[1].abs().max(1.0);
        t >= w[0] - eps && t <= w[1] + eps
    };
    let ups: Vec<Vec<f64>> = (1..=n).map(ups_of).collect();
    let periods: Vec<Option<f64>> = ups
        .iter()
        .map(|u| {
            let w = window?;
            let inside: Vec<f64> = u.iter().copied().filter(|&t| in_window(t, w)).collect();
            (inside.len() >= 2)
                .then(|| (inside[inside.len() - 1] - inside[0]) / (inside.len() - 1) as f64)
        })
        .collect();
    // Bins 4..=m-1 (bin b starts at segment 1's b-th upward switch) make up the window.
    let window_bins = if m >= 5 { &r.bins[4..m] } else { &r.bins[0..0] };
    let max_in = |f: &dyn Fn(&Bin) -> f64| -> Option<f64> {
        (!window_bins.is_empty()).then(|| window_bins.iter().map(f).fold(0.0, f64::max))
    };
    let per_segment: Vec<SegmentMetrics> = (1..=n)
        .map(|i| SegmentMetrics {
            id: i,
            period: periods[i - 1],
            up_switches: ups[i - 1].clone(),
            down_switches: downs_of(i),
            max_abs_voltage: max_in(&|b: &Bin| b.max_v[i - 1]),
            max_abs_strain: max_in(&|b: &Bin| b.max_s[i - 1]),
        })
        .collect();
    let period = periods[0];
    let crawl_speed = window.map(|w| (r.seg1_up[m - 1].1 - r.seg1_up[3].1) / (w[1] - w[0]));
    let stride = crawl_speed.zip(period).map(|(c, p)| c * p);
    let phase_lags: Vec<Option<f64>> = (1..n)
        .map(|i| {
            let w = window?;
            let p = periods[i - 1]?;
            let next = &ups[i];
            if next.is_empty() {
                return None;
            }
            circular_lag(
                ups[i - 1].iter().copied().filter(|&t| in_window(t, w)),
                next,
                p,
            )
        })
        .collect();
    let wave_speed = {
        let lags: Option<Vec<f64>> = phase_lags
            .iter()
            .zip(&periods)
            .map(|(lag, p)| Some((*lag)? * (*p)?))
            .collect();
        match lags {
            Some(l) if !l.is_empty() => {
                let mean = l.iter().sum::<f64>() / l.len() as f64;
                (mean.abs() > 1e-9).then(|| 1.0 / mean)
            }
            _ => None,
        }
    };
    let locked = period.map(|p0| {
        periods
            .iter()
            .all(|p| p.is_some_and(|p| (p - p0).abs() <= 1e-3 * p0))
    });
    Metrics {
        oscillating: false,
        regime: None,
        window,
        period,
        crawl_speed,
        stride,
        max_abs_voltage: max_in(&|b: &Bin| b.max_v.iter().copied().fold(0.0, f64::max)),
        max_abs_strain: max_in(&|b: &Bin| b.max_s.iter().copied().fold(0.0, f64::max)),
        phase_lags,
        wave_speed,
        locked,
        per_segment,
    }
}

#[cfg(test)]
mod tests {
    use super::wrap_half;

    #[test]
    fn lags_wrap_into_the_half_open_interval() {
        assert_eq!(wrap_half(0.25), 0.25);
        assert_eq!(wrap_half(0.75), -0.25);
        assert_eq!(wrap_half(0.5), -0.5);
        assert_eq!(wrap_half(-0.5), -0.5);
        assert_eq!(wrap_half(1.1).to_bits(), (1.1f64 - 1.0).to_bits());
    }
}
