//! Turns the segments' interval reports (`segment::local::IntervalReport`) into the same
//! [`Record`] a coupled run produces, so that `--method lockstep` and `crawler run` write
//! the same files with the same measures.
//!
//! Reports may arrive in any order across segments (in order per segment). Everything is
//! assembled in a fixed order — samples into fixed columns, sums over masses in mass order,
//! events sorted by time — so the in-process lockstep and the distributed run, which feed
//! the same reports in different orders, give bit-identical outputs.
//!
//! Differences from the coupled recorder: the extrema of an interval are credited to every
//! period of segment 1 the interval overlaps; `x_com` at segment 1's upward switches is
//! the cubic Hermite interpolant of `x_com, v_com` at the ends of the interval.

use std::collections::BTreeMap;

use segment::energy::{IntervalEnergy, Power};
use segment::local::{IntervalReport, OwnState};
use segment::model::Layout;
use segment::solver::Stats;

use crate::analysis::{Bin, Direction, Event, Record, Tail};
use crate::energy::{EnergyRecord, Snapshot};

/// Collects interval reports of all segments.
#[derive(Clone, Debug)]
pub struct Assembler {
    layout: Layout,
    keep_rows: bool,
    /// Trajectory rows so far (grown as samples arrive, so a long run does not reserve
    /// its whole trajectory up front).
    rows: Vec<f64>,
    /// How many rows the run has in all, and their spacing.
    n_rows: usize,
    sample_every: f64,
    events: Vec<Event>,
    /// Segment 1's upward switches so far: `(t, interval index k)`.
    seg1_up: Vec<(f64, u64)>,
    bins: Vec<Bin>,
    /// The voltages at the communication points of the last half of the run.
    tail: Tail,
    /// Last step of segment 1 whose report was taken in.
    seg1_done: Option<u64>,
    /// Reports of other segments waiting for segment 1's report of their step.
    waiting: Vec<IntervalReport>,
    /// Owned states at `t_(k+1)` and energy reports of interval `k` until all segments
    /// have reported step `k`.
    ends: BTreeMap<u64, Vec<Option<(OwnState, IntervalEnergy)>>>,
    /// `(t_k, x_com, v_com)` at the last two communication points formed, `k = com_len - 2`
    /// (index 0) and `com_len - 1` (index 1; at the start point 0 = rest). A switch of
    /// segment 1 in interval `k` needs points `k` and `k + 1`, and it is taken in before
    /// point `k + 2` can exist, so memory stays flat however long the run.
    com: [(f64, f64, f64); 2],
    /// Communication points formed so far (point 0 is the initial state).
    com_len: u64,
    /// `x_com` at each of `seg1_up`, once its interval's end point is formed.
    seg1_x: Vec<Option<f64>>,
    /// The energy integrals to the last point formed ([`Tally`]).
    energy: Tally,
    /// The energy snapshot at each of `seg1_up`, formed with its `x_com`.
    seg1_energy: Vec<Option<Snapshot>>,
    last: Vec<Option<IntervalReport>>,
    /// The largest `sweep_change` taken in, with its `(step, segment)` (the earliest
    /// step, then the lowest segment, among equals: independent of arrival order).
    worst_sweep: Option<(f64, u64, u64)>,
    /// The last communication point formed: its time and every segment's owned state.
    latest: Option<(f64, Vec<OwnState>)>,
}

impl Assembler {
    /// An assembler for `n` segments starting at rest with voltages `v0`, writing
    /// trajectory rows every `sample_every` up to `t_end` when `keep_rows`.
    pub fn new(v0: &[f64], t_end: f64, sample_every: f64, keep_rows: bool) -> Self {
        let n = v0.len();
        let layout = Layout { segments: n };
        let columns = 1 + 2 * (n + 1) + n;
        let n_rows = (t_end / sample_every * (1.0 + 1e-12)).floor() as usize + 1;
        let mut rows = Vec::new();
        if keep_rows {
            rows = vec![0.0; columns];
            for (i, &v) in v0.iter().enumerate() {
                rows[1 + 2 * (n + 1) + i] = v;
            }
        }
        let mut bin0 = Bin::new(n);
        for (i, &v) in v0.iter().enumerate() {
            bin0.max_v[i] = v.abs();
        }
        Assembler {
            layout,
            keep_rows,
            rows,
            n_rows,
            sample_every,
            events: Vec::new(),
            seg1_up: Vec::new(),
            bins: vec![bin0],
            tail: Tail::new(n, t_end),
            seg1_done: None,
            waiting: Vec::new(),
            ends: BTreeMap::new(),
            com: [(0.0, 0.0, 0.0); 2],
            com_len: 1,
            seg1_x: Vec::new(),
            energy: Tally::new(n),
            seg1_energy: Vec::new(),
            last: vec![None; n],
            worst_sweep: None,
            latest: None,
        }
    }

    /// Take in one report.
    pub fn push(&mut self, r: &IntervalReport) {
        let i = r.segment as usize;
        let worse = match self.worst_sweep {
            None => true,
            Some((c, step, seg)) => {
                r.sweep_change > c || (r.sweep_change == c && (r.step, r.segment) < (step, seg))
            }
        };
        if worse && r.sweep_change > 0.0 {
            self.worst_sweep = Some((r.sweep_change, r.step, r.segment));
        }
        self.last[i - 1] = Some(*r);
        self.collect_end(r);
        if i == 1 {
            self.take(r);
            self.seg1_done = Some(r.step);
            let mut waiting = std::mem::take(&mut self.waiting);
            waiting.retain(|w| {
                if Some(w.step) <= self.seg1_done {
                    self.take(w);
                    false
                } else {
                    true
                }
            });
            self.waiting = waiting;
        } else if self.seg1_done.is_some_and(|d| r.step <= d) {
            self.take(r);
        } else {
            self.waiting.push(*r);
        }
    }

    /// Events, extrema and samples of a report whose step segment 1 has reported.
    fn take(&mut self, r: &IntervalReport) {
        let n = self.layout.segments;
        let i = r.segment as usize;
        for e in &r.events[..r.n_events as usize] {
            let direction = if e.up { Direction::Up } else { Direction::Down };
            self.events.push(Event {
                segment: i,
                t: e.t,
                direction,
            });
            if i == 1 && direction == Direction::Up {
                self.seg1_up.push((e.t, r.step));
                // Interval `step` ends at point `step + 1`: formed already, or later.
                let x = (self.com_len > r.step + 1).then(|| self.x_com_at(e.t, r.step));
                self.seg1_energy.push(x.map(|x| self.energy.at(e.t, x)));
                self.seg1_x.push(x);
                self.bins.push(Bin::new(n));
            }
        }
        self.tail.take(r.t1, i, r.end.voltage);
        // Credit the interval's extrema to every period of segment 1 it overlaps.
        let first = self.seg1_up.partition_point(|&(t, _)| t <= r.t0);
        let last = self.seg1_up.partition_point(|&(t, _)| t <= r.t1);
        for b in &mut self.bins[first..=last] {
            b.max_v[i - 1] = b.max_v[i - 1].max(r.max_abs_voltage);
            b.max_s[i - 1] = b.max_s[i - 1].max(r.max_abs_strain);
        }
        if self.keep_rows {
            let columns = 1 + 2 * (n + 1) + n;
            for s in &r.samples[..r.n_samples as usize] {
                if s.index as usize >= self.n_rows {
                    continue;
                }
                let row = s.index as usize * columns;
                while row + columns > self.rows.len() {
                    let next = self.rows.len() / columns;
                    self.rows.push(next as f64 * self.sample_every);
                    self.rows.extend(std::iter::repeat_n(0.0, columns - 1));
                }
                let o = &s.state;
                self.rows[row + 1 + i] = o.x;
                self.rows[row + 1 + (n + 1) + i] = o.v;
                self.rows[row + 1 + 2 * (n + 1) + i - 1] = o.voltage;
                if i == 1 {
                    self.rows[row + 1] = o.x_tail;
                    self.rows[row + 1 + (n + 1)] = o.v_tail;
                }
            }
        }
    }

    /// Keep the owned end state; once every segment has reported step `k`, form
    /// `x_com(t_(k+1))` and `v_com(t_(k+1))` in mass order.
    fn collect_end(&mut self, r: &IntervalReport) {
        let n = self.layout.segments;
        let slot = self.ends.entry(r.step).or_insert_with(|| vec![None; n]);
        slot[r.segment as usize - 1] = Some((r.end, r.energy));
        if slot.iter().all(Option::is_some) {
            let slot = self.ends.remove(&r.step).expect("just seen");
            let (states, energies): (Vec<OwnState>, Vec<IntervalEnergy>) =
                slot.into_iter().map(|s| s.expect("complete")).unzip();
            let (mut sx, mut sv) = (states[0].x_tail, states[0].v_tail);
            for s in &states {
                sx += s.x;
                sv += s.v;
            }
            let m = (n + 1) as f64;
            // Steps complete in order: every segment reports its steps in order, so when
            // all have reported step k + 1 they have all reported step k.
            debug_assert_eq!(self.com_len, r.step + 1);
            self.com = [self.com[1], (r.t1, sx / m, sv / m)];
            self.com_len += 1;
            self.energy.complete(r.t1, &energies, &states, sx / m);
            // Segment 1's switches in interval `step` waited for this point. Segment 1 may
            // have reported later intervals already (a free run lets it run ahead): skip
            // their switches.
            for j in (0..self.seg1_up.len()).rev() {
                let (t, k) = self.seg1_up[j];
                if k > r.step {
                    continue;
                }
                if k < r.step || self.seg1_x[j].is_some() {
                    break;
                }
                let x = self.x_com_at(t, k);
                self.seg1_x[j] = Some(x);
                self.seg1_energy[j] = Some(self.energy.at(t, x));
            }
            self.latest = Some((r.t1, states));
        }
    }

    /// The trajectory rows every segment has filled (those up to the last communication
    /// point formed; none without `keep_rows`), as `t, x_0..x_N, v_0..v_N, V_1..V_N`.
    pub fn complete_rows(&self) -> impl Iterator<Item = &[f64]> {
        let columns = 1 + 2 * (self.layout.segments + 1) + self.layout.segments;
        let t = self.latest.as_ref().map_or(0.0, |(t, _)| *t);
        let formed = if self.keep_rows && self.latest.is_some() {
            ((t / self.sample_every * (1.0 + 1e-12)).floor() as usize + 1)
                .min(self.rows.len() / columns)
                .min(self.n_rows)
        } else {
            0
        };
        self.rows[..formed * columns].chunks_exact(columns)
    }

    /// The last communication point every segment has reported: its time and the owned
    /// states in segment order (`None` before the first).
    pub fn latest(&self) -> Option<(f64, &[OwnState])> {
        self.latest.as_ref().map(|(t, s)| (*t, &s[..]))
    }

    /// `x_com` at `t` inside interval `k` (cubic Hermite on `x_com`, `v_com`); `k + 1` must
    /// be the last point formed.
    fn x_com_at(&self, t: f64, k: u64) -> f64 {
        debug_assert_eq!(self.com_len, k + 2);
        let [(t0, x0, v0), (t1, x1, v1)] = self.com;
        hermite(t, t0, x0, v0, t1, x1, v1)
    }

    /// The steps every segment has completed (the smallest over segments).
    pub fn completed_steps(&self) -> u64 {
        self.last
            .iter()
            // A failed interval is not completed.
            .map(|r| r.map_or(0, |r| r.step + u64::from(!r.failed)))
            .min()
            .unwrap_or(0)
    }

    /// The intervals each segment has reported (failed ones included), index `i - 1`.
    pub fn reported_steps(&self) -> Vec<u64> {
        self.last
            .iter()
            .map(|r| r.map_or(0, |r| r.step + 1))
            .collect()
    }

    /// Each segment's waveform counters, as its last report has them (index `i - 1`; zero
    /// for a segment that reported nothing, and in the Jacobi scheme).
    pub fn wave_counters(&self) -> Vec<segment::local::WaveCounters> {
        self.last
            .iter()
            .map(|r| r.map(|r| r.waves).unwrap_or_default())
            .collect()
    }

    /// The largest last-sweep change of a waveform in the reports so far (the overlap
    /// scheme): `(change, step, segment)`.
    pub fn worst_sweep_change(&self) -> Option<(f64, u64, u64)> {
        self.worst_sweep
    }

    /// Sum of the segments' solver counters.
    pub fn stats(&self) -> Stats {
        let mut s = Stats::default();
        for r in self.last.iter().flatten() {
            s.steps += r.steps;
            s.rejected += r.rejected;
            s.rhs_evals += r.rhs_evals;
            s.jacobian_evals += r.jacobian_evals;
        }
        s
    }

    /// The state reached (interleaved layout): each segment's last reported end state, or
    /// the initial state `y0` for a segment that reported nothing.
    pub fn state(&self, y0: &[f64]) -> Vec<f64> {
        let l = self.layout;
        let mut y = y0.to_vec();
        for (k, r) in self.last.iter().enumerate() {
            if let Some(r) = r {
                let i = k + 1;
                y[l.x(i)] = r.end.x;
                y[l.v(i)] = r.end.v;
                y[l.voltage(i)] = r.end.voltage;
                if i == 1 {
                    y[l.x(0)] = r.end.x_tail;
                    y[l.v(0)] = r.end.v_tail;
                }
            }
        }
        y
    }

    /// The record of everything assembled. Rows after the completed steps are dropped;
    /// switches of segment 1 whose interval is not complete do not open a period.
    pub fn finish(mut self, t_reached: f64) -> Record {
        // Take what is still waiting (a run that stopped early).
        let waiting = std::mem::take(&mut self.waiting);
        for w in &waiting {
            self.take(w);
        }
        let complete = self.com_len - 1;
        let mut events = std::mem::take(&mut self.events);
        events.sort_by(|a, b| a.t.total_cmp(&b.t).then(a.segment.cmp(&b.segment)));
        let seg1_up: Vec<(f64, f64)> = self
            .seg1_up
            .iter()
            .zip(&self.seg1_x)
            .filter(|&(&(_, k), _)| k < complete)
            .map(|(&(t, _), x)| (t, x.expect("the end point of a completed interval")))
            .collect();
        let at_up: Vec<Snapshot> = self
            .seg1_energy
            .into_iter()
            .take(seg1_up.len())
            .map(|s| s.expect("formed with x_com"))
            .collect();
        let mut bins = self.bins;
        bins.truncate(seg1_up.len() + 1);
        let mut rows = self.rows;
        if self.keep_rows {
            let n = self.layout.segments;
            let columns = 1 + 2 * (n + 1) + n;
            let keep = rows
                .chunks(columns)
                .take_while(|r| r[0] <= t_reached * (1.0 + 1e-12))
                .count();
            rows.truncate(keep * columns);
        }
        Record::from_parts(self.layout, rows, events, seg1_up, bins, self.tail)
            .with_energy(self.energy.finish(at_up))
    }
}

/// The lockstep and distributed runs' energy, from the segments' interval reports: the
/// [`Snapshot`] at the last communication point every segment has reported, and the
/// interval before it.
#[derive(Clone, Debug)]
pub struct Tally {
    start: Snapshot,
    /// At the communication point before `now` (the start of `interval`).
    before: Snapshot,
    /// At the last communication point formed.
    now: Snapshot,
    /// The reports of the interval between them (index `i - 1`).
    interval: Vec<IntervalEnergy>,
}

impl Tally {
    /// A tally for `n` segments starting at rest (stored energy 0, `x_com = 0`).
    pub fn new(n: usize) -> Self {
        let start = Snapshot::start(n, 0.0, 0.0);
        Tally {
            before: start.clone(),
            now: start.clone(),
            start,
            interval: vec![IntervalEnergy::default(); n],
        }
    }

    /// Every segment has reported the interval ending at `t1`: its energy reports and the
    /// owned end states (index `i - 1`), and `x_com` there.
    pub fn complete(&mut self, t1: f64, reports: &[IntervalEnergy], ends: &[OwnState], x_com: f64) {
        std::mem::swap(&mut self.before, &mut self.now);
        self.now.t = t1;
        self.now.x_com = x_com;
        self.now.stored = stored_of(ends);
        for ((now, before), r) in self
            .now
            .integrals
            .iter_mut()
            .zip(&self.before.integrals)
            .zip(reports)
        {
            *now = before.plus(1.0, r.integral);
        }
        self.interval.copy_from_slice(reports);
    }

    /// The snapshot at `t` inside the last interval completed, with `x_com` there.
    pub fn at(&self, t: f64, x_com: f64) -> Snapshot {
        let (t0, t1) = (self.before.t, self.now.t);
        let h = |f: fn(&Power) -> f64, r: &IntervalEnergy| {
            hermite(t, t0, 0.0, f(&r.start), t1, f(&r.integral), f(&r.end))
        };
        let integrals = self
            .before
            .integrals
            .iter()
            .zip(&self.interval)
            .map(|(b, r)| Power {
                actuator: b.actuator + h(|p| p.actuator, r),
                positive: b.positive + h(|p| p.positive, r),
                damper: b.damper + h(|p| p.damper, r),
                friction: b.friction + h(|p| p.friction, r),
            })
            .collect();
        let net = |f: fn(&IntervalEnergy) -> Power| -> f64 {
            self.interval.iter().map(|r| f(r).net()).sum()
        };
        let stored = hermite(
            t,
            t0,
            self.before.stored,
            net(|r| r.start),
            t1,
            self.now.stored,
            net(|r| r.end),
        );
        Snapshot {
            t,
            integrals,
            stored,
            x_com,
        }
    }

    /// The record, with the snapshots `at_up` taken at segment 1's upward switches.
    pub fn finish(self, at_up: Vec<Snapshot>) -> EnergyRecord {
        EnergyRecord {
            start: self.start,
            end: self.now,
            at_up,
        }
    }
}

/// The stored energy of the chain whose owned states are `ends` (index `i - 1`), summed
/// in mass order.
fn stored_of(ends: &[OwnState]) -> f64 {
    let n = ends.len();
    let l = Layout { segments: n };
    let mut y = vec![0.0; l.dim()];
    y[l.x(0)] = ends[0].x_tail;
    y[l.v(0)] = ends[0].v_tail;
    for (k, s) in ends.iter().enumerate() {
        y[l.x(k + 1)] = s.x;
        y[l.v(k + 1)] = s.v;
    }
    segment::energy::stored(l, &y)
}

/// The cubic Hermite interpolant through `(t0, x0, x0' = v0)` and `(t1, x1, v1)` at `t`.
fn hermite(t: f64, t0: f64, x0: f64, v0: f64, t1: f64, x1: f64, v1: f64) -> f64 {
    let h = t1 - t0;
    let s = (t - t0) / h;
    let (s2, s3) = (s * s, s * s * s);
    (2.0 * s3 - 3.0 * s2 + 1.0) * x0
        + (s3 - 2.0 * s2 + s) * h * v0
        + (-2.0 * s3 + 3.0 * s2) * x1
        + (s3 - s2) * h * v1
}

#[cfg(test)]
mod tests {
    use super::{hermite, Assembler};
    use segment::local::{IntervalReport, SwitchEvent};

    /// A free run (`crawler run --clock wall`) lets segment 1 report intervals far ahead
    /// of the others: its upward switches in later intervals must not keep an earlier
    /// one from getting its `x_com` when that interval completes.
    #[test]
    fn switches_of_a_segment_running_ahead_all_get_their_point() {
        let mut asm = Assembler::new(&[1.0, -1.0], 1.0, 0.05, false);
        let report = |segment: u64, step: u64, up_at: Option<f64>| {
            let mut r = IntervalReport {
                step,
                segment,
                t0: 0.1 * step as f64,
                t1: 0.1 * (step + 1) as f64,
                ..IntervalReport::default()
            };
            if let Some(t) = up_at {
                r.events[0] = SwitchEvent { t, up: true };
                r.n_events = 1;
            }
            r
        };
        for (step, up) in [(0, Some(0.05)), (1, None), (2, Some(0.25))] {
            asm.push(&report(1, step, up));
        }
        for step in 0..4 {
            asm.push(&report(2, step, None));
        }
        asm.push(&report(1, 3, None));
        let record = asm.finish(0.4);
        assert_eq!(record.events().len(), 2);
    }

    #[test]
    fn hermite_is_exact_on_cubics() {
        let f = |t: f64| 2.0 * t * t * t - t * t + 0.5 * t - 3.0;
        let df = |t: f64| 6.0 * t * t - 2.0 * t + 0.5;
        let (a, b) = (0.3, 0.8);
        for t in [0.3, 0.41, 0.55, 0.8] {
            let h = hermite(t, a, f(a), df(a), b, f(b), df(b));
            assert!((h - f(t)).abs() < 1e-13, "{t}: {h} vs {}", f(t));
        }
    }
}
