//! The chain of N segments (docs/model.md section 2); N = 1 is the paper's single segment.
//!
//! Masses `j = 0..=N` at positions `x_j` with velocities `v_j`; segment `i = 1..=N` joins
//! tail mass `i-1` and head mass `i`, with strain `S_i = x_i - x_(i-1)` and strain rate
//! `W_i = v_i - v_(i-1)`:
//!
//! ```text
//! x_j' = v_j
//! v_j' = [j >= 1]   ( -S_j/2     - zeta W_j     + pi_v V_j )
//!      + [j <= N-1] (  S_(j+1)/2 + zeta W_(j+1) - pi_v V_(j+1) )
//!      - pi_f sigma(v_j)
//! V_i' = -pi_c V_i^3 + pi_l V_i - pi_s S_i + C_i + I_i
//! ```
//!
//! `C_i` sums the coupling edges into segment `i` in the order given; `I_i` is the external
//! current, piecewise constant in time, set by the driver for each piece
//! ([`Chain::set_currents`]), so the right-hand side itself is autonomous.
//!
//! The state is stored interleaved so that the Jacobian is banded: `[x_0, v_0]` then
//! `[x_i, v_i, V_i]` for `i = 1..=N` (dimension `3N + 2`; see [`Layout`]).

use std::cell::RefCell;

use serde::{Deserialize, Serialize};

use super::fault::Health;
use super::fhn;
use super::friction::Friction;
use super::params::Params;
use crate::solver::{History, JacobianWriter, OdeSystem};

/// The signal an edge carries into its target segment.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Signal {
    /// `C_to += gain * S_from`.
    Strain,
    /// `C_to += gain * V_from`.
    Voltage,
    /// `C_to += gain * (V_from - V_to)`.
    Diffusive,
}

impl Signal {
    /// The name used in topology files.
    pub fn name(self) -> &'static str {
        match self {
            Signal::Strain => "strain",
            Signal::Voltage => "voltage",
            Signal::Diffusive => "diffusive",
        }
    }
}

/// A CPG coupling edge into segment `to` (ids are 1-based, tail to head).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Edge {
    /// Source segment id.
    pub from: usize,
    /// Target segment id.
    pub to: usize,
    /// What is carried.
    pub signal: Signal,
    /// The gain `kappa`.
    pub gain: f64,
    /// The transmission delay `tau >= 0` (time units): the edge carries its source's
    /// signal at `t - tau` (docs/model.md section 7). Zero: instantaneous.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub delay: f64,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

impl Edge {
    /// An undelayed edge `from -> to` carrying `signal` with gain `gain`.
    pub fn new(from: usize, to: usize, signal: Signal, gain: f64) -> Edge {
        Edge {
            from,
            to,
            signal,
            gain,
            delay: 0.0,
        }
    }

    /// The neighbour strain coupling of the bundled `chain*_direct` topologies over `n`
    /// segments: segment i feels its head neighbour's strain with gain `-gain` and its
    /// tail neighbour's with `+gain` (edges i+1 -> i and i -> i+1, in that order).
    pub fn direct_wave(n: usize, gain: f64) -> Vec<Edge> {
        let strain = |from, to, gain| Edge::new(from, to, Signal::Strain, gain);
        (1..n)
            .flat_map(|i| [strain(i + 1, i, -gain), strain(i, i + 1, gain)])
            .collect()
    }
}

/// How close (relative to the times) a pulse edge may lie to an interval's end and still
/// count as on it ([`Stimulus::pieces`]).
pub const EDGE_SLACK: f64 = 1e-12;

/// A pulse of external current `current` into segment `segment` on `[start, end)`.
/// (`#[repr(C)]`: the coordinator hands accepted external inputs to the segment processes
/// as these.)
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct Stimulus {
    /// Target segment id (1-based).
    pub segment: usize,
    /// Pulse start (dimensionless time).
    pub start: f64,
    /// Pulse end (dimensionless time).
    pub end: f64,
    /// Current added to `V'` while the pulse is on.
    pub current: f64,
}

impl Stimulus {
    /// The piece ends of `[t0, t1]` for `pulses`: their edges inside, then `t1`,
    /// ascending and distinct, into `out` (cleared first; no allocation once it has room).
    ///
    /// An edge within [`EDGE_SLACK`] (relative) of `t0` or `t1` counts as on it, not
    /// inside: times built on two grids (a pulse at `k h`, a window ending at `w H`) can
    /// differ by a rounding, and a piece of `1e-14` would stop any solver.
    pub fn pieces<'a>(
        pulses: impl Iterator<Item = &'a Stimulus>,
        t0: f64,
        t1: f64,
        out: &mut Vec<f64>,
    ) {
        out.clear();
        let slack = EDGE_SLACK * t0.abs().max(t1.abs()).max(1.0);
        for s in pulses {
            for e in [s.start, s.end] {
                if e > t0 + slack && e < t1 - slack {
                    out.push(e);
                }
            }
        }
        out.push(t1);
        out.sort_by(f64::total_cmp);
        out.dedup();
    }

    /// The summed current of the `pulses` into `segment` at time `t`.
    pub fn current_at<'a>(
        pulses: impl Iterator<Item = &'a Stimulus>,
        segment: usize,
        t: f64,
    ) -> f64 {
        pulses
            .filter(|s| s.segment == segment && s.start <= t && t < s.end)
            .map(|s| s.current)
            .sum()
    }
}

/// Where each quantity lives in the interleaved state vector.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Layout {
    /// Number of segments N.
    pub segments: usize,
}

impl Layout {
    /// State dimension `3N + 2`.
    #[inline]
    pub fn dim(self) -> usize {
        3 * self.segments + 2
    }
    /// Index of `x_j`, `j = 0..=N`.
    #[inline]
    pub fn x(self, j: usize) -> usize {
        if j == 0 {
            0
        } else {
            3 * j - 1
        }
    }
    /// Index of `v_j`, `j = 0..=N`.
    #[inline]
    pub fn v(self, j: usize) -> usize {
        self.x(j) + 1
    }
    /// Index of `V_i`, `i = 1..=N`.
    #[inline]
    pub fn voltage(self, i: usize) -> usize {
        3 * i + 1
    }
    /// Strain `S_i` of segment `i` in state `y`.
    #[inline]
    pub fn strain(self, y: &[f64], i: usize) -> f64 {
        y[self.x(i)] - y[self.x(i - 1)]
    }
    /// Centre of mass `mean_j x_j` of state `y`.
    pub fn x_com(self, y: &[f64]) -> f64 {
        (0..=self.segments).map(|j| y[self.x(j)]).sum::<f64>() / (self.segments + 1) as f64
    }
    /// The rest state (all masses at 0, at rest) with the given initial voltages.
    pub fn initial_state(self, v0: &[f64]) -> Vec<f64> {
        let mut y = vec![0.0; self.dim()];
        for (i, &v) in v0.iter().enumerate() {
            y[self.voltage(i + 1)] = v;
        }
        y
    }
}

/// The N-segment chain as an ODE system.
#[derive(Clone, Debug)]
pub struct Chain {
    layout: Layout,
    /// Per-segment parameters, index `i - 1`.
    params: Vec<Params>,
    /// Friction of mass `j`, index `j` (the parameters of segment `max(j, 1)`).
    friction: Vec<Friction>,
    edges: Vec<Edge>,
    /// External current per segment for the current piece, index `i - 1`.
    currents: Vec<f64>,
    /// The parameters and edges as given: `params` and `edges` are these with the faults
    /// of the current piece applied ([`Chain::set_health`]).
    base: (Vec<Params>, Vec<Edge>),
    /// Whether segment `i`'s FHN circuit works in the current piece, index `i - 1`.
    controller: Vec<bool>,
}

impl Chain {
    /// A chain with per-segment parameters `params` (length N >= 1) and coupling `edges`
    /// whose ids are in `1..=N` (checked by the topology validation, asserted here).
    pub fn new(params: Vec<Params>, edges: Vec<Edge>) -> Self {
        let n = params.len();
        assert!(n >= 1, "a chain has at least one segment");
        for e in &edges {
            assert!(
                (1..=n).contains(&e.from) && (1..=n).contains(&e.to),
                "edge {e:?} outside 1..={n}"
            );
        }
        let friction = (0..=n)
            .map(|j| Friction::new(&params[j.max(1) - 1]))
            .collect();
        Chain {
            layout: Layout { segments: n },
            base: (params.clone(), edges.clone()),
            params,
            friction,
            edges,
            currents: vec![0.0; n],
            controller: vec![true; n],
        }
    }

    /// Set every segment's health for the next piece of time (index `i - 1`;
    /// `crate::model::fault`): a failed actuator scales `pi_v`, a failed sensor zeroes the
    /// own strain feedback `pi_s` and the edges the segment is the source of, a failed
    /// controller turns its voltage equation into `V' = -V`.
    pub fn set_health(&mut self, health: &[Health]) {
        for (i, (p, h)) in self.params.iter_mut().zip(health).enumerate() {
            *p = self.base.0[i];
            p.pi_v *= h.actuator;
            p.pi_s *= h.sensing();
            self.controller[i] = h.controller;
        }
        for (e, b) in self.edges.iter_mut().zip(&self.base.1) {
            e.gain = b.gain * health[b.from - 1].sensing();
        }
    }

    /// The paper's single segment with its Fig. 2 parameters.
    pub fn paper() -> Self {
        Chain::new(vec![Params::PAPER_FIG2], Vec::new())
    }

    /// The state layout.
    pub fn layout(&self) -> Layout {
        self.layout
    }

    /// Number of segments N.
    pub fn segments(&self) -> usize {
        self.layout.segments
    }

    /// Parameters of segment `i` (1-based).
    pub fn params(&self, i: usize) -> &Params {
        &self.params[i - 1]
    }

    /// The friction law of mass `j` (`0..=N`; the parameters of segment `max(j, 1)`).
    pub fn friction(&self, j: usize) -> &Friction {
        &self.friction[j]
    }

    /// The coupling edges.
    pub fn edges(&self) -> &[Edge] {
        &self.edges
    }

    /// Set the external current of every segment for the next piece of time
    /// (index `i - 1`).
    pub fn set_currents(&mut self, currents: &[f64]) {
        self.currents.copy_from_slice(currents);
    }

    /// Lower and upper bandwidth of the Jacobian in the interleaved layout. Edges of gain
    /// zero add only structural zeros and do not widen the band.
    pub fn bandwidth(&self) -> (usize, usize) {
        let l = self.layout;
        // Local physics: v_j' reaches x_(j-1) .. V_(j+1); V_i' reaches x_(i-1).
        let (mut lo, mut hi) = (5usize, 4usize);
        for e in self
            .edges
            .iter()
            .filter(|e| e.gain != 0.0 && e.delay == 0.0)
        {
            let row = l.voltage(e.to);
            let cols = match e.signal {
                Signal::Strain => [l.x(e.from), l.x(e.from - 1)],
                Signal::Voltage | Signal::Diffusive => [l.voltage(e.from); 2],
            };
            for c in cols {
                if c < row {
                    lo = lo.max(row - c);
                } else {
                    hi = hi.max(c - row);
                }
            }
        }
        let d = l.dim() - 1;
        (lo.min(d), hi.min(d))
    }

    /// What edge `e` adds to `C_to` in state `y` (of a delayed edge: its part in the
    /// present state, `-gain V_to` of a diffusive one; the rest is [`Chain::add_delayed`]'s).
    #[inline]
    fn edge_input(&self, y: &[f64], e: &Edge) -> f64 {
        let l = self.layout;
        if e.delay > 0.0 {
            return match e.signal {
                Signal::Diffusive => -e.gain * y[l.voltage(e.to)],
                Signal::Strain | Signal::Voltage => 0.0,
            };
        }
        match e.signal {
            Signal::Strain => e.gain * l.strain(y, e.from),
            Signal::Voltage => e.gain * y[l.voltage(e.from)],
            Signal::Diffusive => e.gain * (y[l.voltage(e.from)] - y[l.voltage(e.to)]),
        }
    }

    /// The signal edge `e` carries from its source in state `y` (`S_from` or `V_from`).
    #[inline]
    fn source_signal(&self, e: &Edge, value: impl Fn(usize) -> f64) -> f64 {
        let l = self.layout;
        match e.signal {
            Signal::Strain => value(l.x(e.from)) - value(l.x(e.from - 1)),
            Signal::Voltage | Signal::Diffusive => value(l.voltage(e.from)),
        }
    }

    /// Whether some edge has a transmission delay.
    pub fn has_delays(&self) -> bool {
        self.base.1.iter().any(|e| e.delay > 0.0)
    }

    /// The smallest and largest positive edge delay (`None` without delays).
    pub fn delay_range(&self) -> Option<(f64, f64)> {
        let mut d = self.base.1.iter().map(|e| e.delay).filter(|&d| d > 0.0);
        let first = d.next()?;
        Some(d.fold((first, first), |(lo, hi), x| (lo.min(x), hi.max(x))))
    }

    /// Add the delayed edges' inputs at time `t`, `gain * signal_from(t - delay)` read from
    /// `history`, into `dy` (`slope`: their time derivatives instead). A failed controller
    /// takes no input.
    pub fn add_delayed(&self, t: f64, history: &History, dy: &mut [f64], slope: bool) {
        let l = self.layout;
        for e in self
            .edges
            .iter()
            .filter(|e| e.delay > 0.0 && self.controller[e.to - 1])
        {
            let past = history.locate(t - e.delay);
            let signal = self.source_signal(e, |i| {
                let (v, d) = past.at(i);
                if slope {
                    d
                } else {
                    v
                }
            });
            dy[l.voltage(e.to)] += e.gain * signal;
        }
    }

    /// The coupling input `C_i` of segment `i` (1-based) in state `y` (instantaneous
    /// edges only: a delayed edge's input needs the history).
    pub fn coupling(&self, y: &[f64], i: usize) -> f64 {
        self.edges
            .iter()
            .filter(|e| e.to == i)
            .map(|e| self.edge_input(y, e))
            .sum()
    }
}

impl OdeSystem for Chain {
    fn dim(&self) -> usize {
        self.layout.dim()
    }

    fn rhs(&self, y: &[f64], dy: &mut [f64]) {
        let l = self.layout;
        let n = l.segments;
        // Friction on every mass; positions move with their velocities.
        for j in 0..=n {
            dy[l.x(j)] = y[l.v(j)];
            dy[l.v(j)] = -self.friction[j].force(y[l.v(j)]);
        }
        for i in 1..=n {
            let p = &self.params[i - 1];
            let s = l.strain(y, i);
            let w = y[l.v(i)] - y[l.v(i - 1)];
            let v = y[l.voltage(i)];
            let force = -0.5 * s - p.zeta * w + p.pi_v * v;
            dy[l.v(i)] += force;
            dy[l.v(i - 1)] -= force;
            dy[l.voltage(i)] = fhn::current(p, v, s) + self.currents[i - 1];
        }
        for e in &self.edges {
            dy[l.voltage(e.to)] += self.edge_input(y, e);
        }
        for i in 1..=n {
            if !self.controller[i - 1] {
                dy[l.voltage(i)] = -y[l.voltage(i)];
            }
        }
    }

    fn jacobian<J: JacobianWriter>(&self, y: &[f64], jac: &mut J) {
        let l = self.layout;
        let n = l.segments;
        for j in 0..=n {
            jac.add(l.x(j), l.v(j), 1.0);
            let (_, slope) = self.friction[j].force_and_slope(y[l.v(j)]);
            jac.add(l.v(j), l.v(j), -slope);
        }
        for i in 1..=n {
            let p = &self.params[i - 1];
            let (head, tail, vi) = (i, i - 1, l.voltage(i));
            // d force / d (x_head, x_tail, v_head, v_tail, V_i); the force acts +on the
            // head mass and -on the tail mass.
            let partials = [
                (l.x(head), -0.5),
                (l.x(tail), 0.5),
                (l.v(head), -p.zeta),
                (l.v(tail), p.zeta),
                (vi, p.pi_v),
            ];
            for (col, d) in partials {
                jac.add(l.v(head), col, d);
                jac.add(l.v(tail), col, -d);
            }
            if !self.controller[i - 1] {
                jac.add(vi, vi, -1.0);
                continue;
            }
            jac.add(vi, vi, fhn::d_current_dv(p, y[vi]));
            jac.add(vi, l.x(head), -p.pi_s);
            jac.add(vi, l.x(tail), p.pi_s);
        }
        // Zero-gain edges are structural zeros (outside the band they do not widen).
        for e in self
            .edges
            .iter()
            .filter(|e| e.gain != 0.0 && self.controller[e.to - 1])
        {
            let row = l.voltage(e.to);
            if e.delay > 0.0 {
                // The past does not depend on the present state; -gain V_to does.
                if e.signal == Signal::Diffusive {
                    jac.add(row, row, -e.gain);
                }
                continue;
            }
            match e.signal {
                Signal::Strain => {
                    jac.add(row, l.x(e.from), e.gain);
                    jac.add(row, l.x(e.from - 1), -e.gain);
                }
                Signal::Voltage => jac.add(row, l.voltage(e.from), e.gain),
                Signal::Diffusive => {
                    jac.add(row, l.voltage(e.from), e.gain);
                    jac.add(row, row, -e.gain);
                }
            }
        }
    }
}

/// A chain with delayed edges as the solver sees it: the chain's right-hand side plus the
/// delayed inputs read from the history of the integration (docs/model.md section 7).
/// The caller pushes every accepted step into `history` and keeps the solver's steps at
/// most the smallest delay, so that only finished steps are read.
pub struct Delayed<'a> {
    /// The chain.
    pub chain: &'a Chain,
    /// The integration's past.
    pub history: &'a RefCell<History>,
}

impl OdeSystem for Delayed<'_> {
    fn dim(&self) -> usize {
        self.chain.dim()
    }

    fn rhs(&self, _y: &[f64], _dy: &mut [f64]) {
        unreachable!("a delayed chain is time-dependent: the solver calls rhs_at")
    }

    fn rhs_at(&self, t: f64, y: &[f64], dy: &mut [f64]) {
        self.chain.rhs(y, dy);
        self.chain.add_delayed(t, &self.history.borrow(), dy, false);
    }

    fn jacobian<J: JacobianWriter>(&self, y: &[f64], jac: &mut J) {
        self.chain.jacobian(y, jac);
    }

    fn time_dependent(&self) -> bool {
        true
    }

    fn dfdt(&self, t: f64, _y: &[f64], out: &mut [f64]) {
        out.fill(0.0);
        self.chain.add_delayed(t, &self.history.borrow(), out, true);
    }
}

/// The paper's 4-state closed loop `(V, v_com, s, v_s)` of one segment (docs/model.md
/// section 1), written independently of [`Chain`] so that the two can be compared.
pub fn paper_rhs(p: &Params, state: [f64; 4]) -> [f64; 4] {
    let [v, v_com, s, v_s] = state;
    let f = Friction::new(p);
    let (back, front) = (f.sigma(v_com - v_s / 2.0), f.sigma(v_com + v_s / 2.0));
    [
        -p.pi_c * v * v * v + p.pi_l * v - p.pi_s * s,
        -(p.pi_f / 2.0) * (back + front),
        v_s,
        p.pi_f * (back - front) - s - 2.0 * p.zeta * v_s + 2.0 * p.pi_v * v,
    ]
}
