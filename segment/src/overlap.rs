//! A prototype of overlapping waveform relaxation (issue 12): every segment of a chain in
//! one process, exchanging *waveforms over windows* instead of boundary values every `h`.
//!
//! # The extended subsystem
//!
//! Segment `i` of an N-chain integrates the sub-chain of segments `a..=b`,
//! `a = max(1, i-w)`, `b = min(N, i+w)` (`w` = [`OverlapConfig::overlap`] ghost segments
//! per side, 1 by default), with masses `a-1..=b` (docs/model.md section 2, built as a
//! [`Chain`] of `b - a + 1` segments plus boundary terms):
//!
//! - mass `a-1` is integrated only when `a = 1` (mass 0); otherwise its `x, v` are inputs
//!   (the waveforms of its owner, segment `a-1`);
//! - the force of segment `b+1` on mass `b` uses input waveforms of `x, v, V` of segment
//!   `b+1` with mass `b`'s live `x_b, v_b` (as the lockstep's `F_(i+1)`, docs/cosim.md);
//! - coupling edges into `a..=b` from segments outside it take the source's signal from
//!   input waveforms (a strain `S_j = x_j - x_(j-1)` uses the live position of any mass the
//!   subsystem integrates and the owner's waveform of any other; voltages are waveforms;
//!   the `-kappa V_to` of a diffusive edge is live).
//!
//! Only the own block (`x_i, v_i, V_i`, and `x_0, v_0` for segment 1) is kept; the
//! neighbours' blocks are ghosts, restarted at every window start from the owners'
//! accepted states there (the last node of the owner's final waveform of the previous
//! window, so no extra message). The clock `tau = t - T` is a state, as in the lockstep.
//!
//! # Windows and sweeps (Jacobi)
//!
//! Time is cut into windows `[T, T + H]`. In sweep `k = 1..=K` every segment integrates its
//! extended subsystem over the window from the same start state and solver state, with the
//! inputs taken from the sweep-`k-1` waveforms of its sources (sweep 1: the previous
//! window's final waveforms *extrapolated* over the window, [`Extrapolation`]), and
//! publishes its own waveform for sweep `k`. A round is one such publication: `K` rounds
//! per window (more with the optional convergence control,
//! [`OverlapConfig::residual_tol`]). The accepted own state at `T + H` is the last
//! sweep's. Every input of a sweep is published data, so a distributed version computes
//! the same bits.
//!
//! # Waveforms
//!
//! What a segment publishes for one window: its owned components at nodes with their time
//! derivatives (the right-hand side of the extended subsystem at the node), read as a
//! piecewise cubic Hermite: evenly spaced nodes, every solver step end, or the step ends
//! thinned to an interpolation tolerance under a node cap ([`Waveform`]; sizes in
//! [`Wave::message_bytes`]). Stimulus pulses cut a window into pieces at their edges
//! (every segment knows the chain's pulses, so its ghosts get theirs). Measurements:
//! docs/overlap.md.

use std::cell::RefCell;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicU8, AtomicUsize, Ordering};
use std::sync::{Mutex, PoisonError, RwLock};
use std::time::Instant;

use crossbeam_utils::Backoff;

use crate::energy::{self, Power};
use crate::local::{IntervalReport, OwnSample, OwnState, SwitchEvent, WaveCounters, MAX_SAMPLES};
use crate::model::{Chain, Edge, Fault, Health, Layout, Params, Signal, Stimulus};
use crate::solver::{
    DenseLu, DenseStep, Flow, JacobianWriter, Method, OdeSystem, Options, Rodas, SignTracker,
    SolveError, Stats,
};

/// Components of a published waveform: head `x`, head `v`, `V`, and for segment 1 `x_0`,
/// `v_0`.
pub const COMPONENTS: usize = 5;
const X: usize = 0;
const V: usize = 1;
const VOLT: usize = 2;
const X_TAIL: usize = 3;
const V_TAIL: usize = 4;

/// Nodes a waveform's storage is allocated for up front (inputs: at most the node cap of a
/// message; an own waveform before thinning: one node per accepted step of the window), so
/// the windows of a run allocate nothing once under way.
const WAVE_ROOM: usize = 256;

/// Interior points of every local step at which the extrema are sampled (as the lockstep).
const EXTREMA_SAMPLES: usize = 8;

/// How a window's waveform is represented in a message.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Waveform {
    /// Values and derivatives at `pieces + 1` evenly spaced nodes (fixed size).
    Hermite {
        /// Number of Hermite pieces per window.
        pieces: usize,
    },
    /// Values and derivatives at the window start and every accepted step end of the
    /// publisher's last integration (variable size; a diagnostic upper bound of accuracy).
    Steps,
    /// A subset of the step ends, chosen greedily so that the Hermite pieces between
    /// them reproduce every dropped step end and every step's dense-output midpoint to
    /// `tol` (absolute, every component); at most `max_nodes` nodes (bounded size): when
    /// more would be needed the tolerance is relaxed 4x at a time until they fit.
    Adaptive {
        /// Absolute interpolation tolerance.
        tol: f64,
        /// Largest number of nodes in a message.
        max_nodes: usize,
    },
}

/// How sweep 1 continues the previous window's final waveform over the new window.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Extrapolation {
    /// Constant at the value at `T`.
    Hold,
    /// `y(T) + y'(T) tau`.
    Tangent,
    /// The cubic Hermite through the previous window's two ends (value and derivative at
    /// `T - H` and `T`), evaluated beyond `T`.
    WindowCubic,
    /// The waveform's last Hermite piece, evaluated beyond `T`.
    LastPiece,
    /// `y(T) + y'(T) tau + y'' tau^2 / 2` with `y''` the mean over the previous window,
    /// `(y'(T) - y'(T - H)) / H`.
    Quadratic,
    /// [`Extrapolation::Quadratic`] for positions, [`Extrapolation::Tangent`] for
    /// velocities and voltages.
    MixedQuadratic,
    /// [`Extrapolation::WindowCubic`] for positions (smooth: their derivative is the
    /// velocity), [`Extrapolation::Tangent`] for velocities (kinks at stick-slip) and
    /// voltages (jumps), where a cubic through a kink or a jump overshoots.
    Mixed,
}

/// The scheme's settings.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OverlapConfig {
    /// Window length `H`.
    pub window: f64,
    /// Sweeps per window `K >= 1` (the least number with a convergence control).
    pub sweeps: usize,
    /// Convergence control: after sweep `k >= sweeps`, another sweep follows while some
    /// segment's waveform changed by more than this (any owned component, at its nodes,
    /// relative to `max(1, |y|)`) in sweep `k`, up to `max_sweeps`. `None`: always `sweeps` sweeps. (In one
    /// process the decision uses every segment's change; a distributed version needs the
    /// same decision everywhere, e.g. a flag in the waveform message reduced over the chain.)
    pub residual_tol: Option<f64>,
    /// The most sweeps per window with a convergence control.
    pub max_sweeps: usize,
    /// Acceptance: a window whose last sweep changed some segment's waveform by more than
    /// this (relative to `max(1, |y|)`, at the new nodes) is not accepted
    /// ([`OverlapError::NotConverged`] in one process; a distributed run sees it in the
    /// reports' [`IntervalReport::sweep_change`]). `None`: every window is accepted.
    #[serde(default)]
    pub accept_tol: Option<f64>,
    /// Ghost segments on each side of the own one (1: the sub-chain `i-1..=i+1` of the
    /// module docs; `w`: `i-w..=i+w`, inputs from segments `w + 1` away).
    pub overlap: usize,
    /// Waveform representation.
    pub waveform: Waveform,
    /// First-sweep extrapolation.
    pub extrapolation: Extrapolation,
    /// Telemetry reports per window and segment (sub-intervals of `H / reports`): the
    /// gait measures interpolate `x_com` over a report's interval, so reports of about the
    /// lockstep's `h` keep that part identical in accuracy. Not a round: telemetry only.
    pub reports: usize,
}

impl OverlapConfig {
    /// The measured choice of docs/overlap.md, what a topology's `[time]` defaults give:
    /// windows of 0.1, 2 sweeps, one ghost per side, adaptive waveforms (1e-4, at most 32
    /// nodes), the `mixed` first guess, 10 reports per window (`h = 0.01`).
    pub fn chosen() -> Self {
        OverlapConfig {
            window: 0.1,
            sweeps: 2,
            residual_tol: None,
            max_sweeps: 2,
            accept_tol: None,
            overlap: 1,
            waveform: Waveform::Adaptive {
                tol: 1e-4,
                max_nodes: 32,
            },
            extrapolation: Extrapolation::Mixed,
            reports: 10,
        }
    }
}

impl Default for OverlapConfig {
    /// [`OverlapConfig::chosen`].
    fn default() -> Self {
        OverlapConfig::chosen()
    }
}

/// The chain to run: what the scheme needs of a topology.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ChainSpec {
    /// Per-segment parameters (index `i - 1`).
    pub params: Vec<Params>,
    /// Coupling edges.
    pub edges: Vec<Edge>,
    /// Stimuli.
    pub stimuli: Vec<Stimulus>,
    /// Injected faults (`crate::model::fault`).
    #[serde(default)]
    pub faults: Vec<Fault>,
    /// Initial voltages.
    pub v0: Vec<f64>,
    /// End time.
    pub t_end: f64,
    /// Trajectory sampling interval.
    pub sample_every: f64,
    /// Local relative tolerance.
    pub rtol: f64,
    /// Local absolute tolerance.
    pub atol: f64,
    /// Rosenbrock method.
    pub method: Method,
}

/// Why the scheme cannot run or stopped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OverlapError {
    /// A setting is out of range.
    #[error("bad overlap setting: {0}")]
    Config(&'static str),
    /// A local integration failed.
    #[error("segment {segment}: local solver failed in window {window}, sweep {sweep}: {source}")]
    Solver {
        /// Segment id.
        segment: usize,
        /// Window index.
        window: u64,
        /// Sweep (1-based).
        sweep: usize,
        /// What failed.
        #[source]
        source: SolveError,
    },
    /// A window's last sweep still changed a segment's waveform by more than
    /// [`OverlapConfig::accept_tol`].
    #[error("segment {segment}: the window at t = {t} did not converge: its last sweep changed the waveform by {change:.3e} (accept_tol {tol:e})")]
    NotConverged {
        /// Segment id.
        segment: usize,
        /// The window's start.
        t: f64,
        /// The change of the last sweep.
        change: f64,
        /// The tolerance.
        tol: f64,
    },
    /// A report interval got more events or samples than a report holds.
    #[error("segment {segment}: more than the report's {what} in window {window}")]
    Overflow {
        /// Segment id.
        segment: usize,
        /// Window.
        window: u64,
        /// What overflowed.
        what: &'static str,
    },
}

/// One segment's published waveform for one window (and sweep). `clone_from` reuses the
/// target's storage.
#[derive(Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Wave {
    /// Node times (ascending; the first is the window start).
    pub times: Vec<f64>,
    /// Owned components at the nodes.
    pub values: Vec<[f64; COMPONENTS]>,
    /// Their time derivatives.
    pub slopes: Vec<[f64; COMPONENTS]>,
}

impl Clone for Wave {
    fn clone(&self) -> Self {
        Wave {
            times: self.times.clone(),
            values: self.values.clone(),
            slopes: self.slopes.clone(),
        }
    }

    fn clone_from(&mut self, src: &Self) {
        self.times.clone_from(&src.times);
        self.values.clone_from(&src.values);
        self.slopes.clone_from(&src.slopes);
    }
}

impl Wave {
    /// An empty waveform with room for `nodes` nodes.
    pub fn with_capacity(nodes: usize) -> Self {
        Wave {
            times: Vec::with_capacity(nodes),
            values: Vec::with_capacity(nodes),
            slopes: Vec::with_capacity(nodes),
        }
    }

    /// Room for `nodes` more nodes.
    fn reserve(&mut self, nodes: usize) {
        self.times.reserve(nodes);
        self.values.reserve(nodes);
        self.slopes.reserve(nodes);
    }

    fn clear(&mut self) {
        self.times.clear();
        self.values.clear();
        self.slopes.clear();
    }
    fn push(&mut self, t: f64, y: [f64; COMPONENTS], d: [f64; COMPONENTS]) {
        self.times.push(t);
        self.values.push(y);
        self.slopes.push(d);
    }
    /// The size of this waveform as a message of a segment with `components` owned
    /// components: a 32-byte header (segment, window, sweep, node count) plus, per node,
    /// value and derivative of every component, and the node time unless the nodes are
    /// evenly spaced.
    pub fn message_bytes(&self, components: usize, even: bool) -> usize {
        let per_node = 16 * components + if even { 0 } else { 8 };
        32 + self.times.len() * per_node
    }
}

/// An input of an extended subsystem over the current window: one component of one
/// source's waveform, as a polynomial in `t - t_ref` or a piecewise cubic Hermite. The
/// Hermite storage stays when a track becomes a polynomial, so that refilling it in later
/// sweeps allocates nothing.
#[derive(Debug, Default)]
struct Track {
    /// `Some((t_ref, c))`: the polynomial; `None`: the Hermite pieces.
    poly: Option<(f64, [f64; 4])>,
    times: Vec<f64>,
    y: Vec<f64>,
    d: Vec<f64>,
}

impl Clone for Track {
    fn clone(&self) -> Self {
        Track {
            poly: self.poly,
            times: self.times.clone(),
            y: self.y.clone(),
            d: self.d.clone(),
        }
    }

    fn clone_from(&mut self, src: &Self) {
        self.poly = src.poly;
        self.times.clone_from(&src.times);
        self.y.clone_from(&src.y);
        self.d.clone_from(&src.d);
    }
}

impl Track {
    /// The polynomial `c` in `t - t_ref`.
    fn polynomial(t_ref: f64, c: [f64; 4]) -> Track {
        Track {
            poly: Some((t_ref, c)),
            ..Track::default()
        }
    }

    #[inline]
    fn eval(&self, t: f64) -> (f64, f64) {
        match self.poly {
            Some((t_ref, c)) => {
                let u = t - t_ref;
                (
                    c[0] + u * (c[1] + u * (c[2] + u * c[3])),
                    c[1] + u * (2.0 * c[2] + 3.0 * u * c[3]),
                )
            }
            None => {
                let (times, y, d) = (&self.times, &self.y, &self.d);
                let n = times.len();
                let k = times.partition_point(|&x| x <= t).clamp(1, n - 1);
                hermite(t, times[k - 1], y[k - 1], d[k - 1], times[k], y[k], d[k])
            }
        }
    }

    /// Component `c` of `w` read inside its window.
    #[cfg(test)]
    fn inside(w: &Wave, c: usize) -> Track {
        let mut t = Track::default();
        t.set_inside(w, c);
        t
    }

    /// Component `c` of `w` continued beyond its last node.
    fn beyond(w: &Wave, c: usize, e: Extrapolation) -> Track {
        let (t_ref, c) = Track::extrapolated(w, c, e);
        Track::polynomial(t_ref, c)
    }

    /// This track becomes [`Track::inside`] (its storage reused).
    fn set_inside(&mut self, w: &Wave, c: usize) {
        self.poly = None;
        self.times.clone_from(&w.times);
        self.y.clear();
        self.y.extend(w.values.iter().map(|v| v[c]));
        self.d.clear();
        self.d.extend(w.slopes.iter().map(|v| v[c]));
    }

    /// This track becomes [`Track::beyond`] (its Hermite storage kept for later).
    fn set_beyond(&mut self, w: &Wave, c: usize, e: Extrapolation) {
        self.poly = Some(Track::extrapolated(w, c, e));
    }

    /// The polynomial continuing component `c` of `w` beyond its last node: `(t_ref, c)`.
    fn extrapolated(w: &Wave, c: usize, e: Extrapolation) -> (f64, [f64; 4]) {
        let n = w.times.len();
        let (t1, y1, d1) = (w.times[n - 1], w.values[n - 1][c], w.slopes[n - 1][c]);
        let e = match e {
            _ if n < 2 => Extrapolation::Hold,
            Extrapolation::Mixed if c == X || c == X_TAIL => Extrapolation::WindowCubic,
            Extrapolation::Mixed => Extrapolation::Tangent,
            Extrapolation::MixedQuadratic if c == X || c == X_TAIL => Extrapolation::Quadratic,
            Extrapolation::MixedQuadratic => Extrapolation::Tangent,
            e => e,
        };
        let c = match e {
            Extrapolation::Hold => [y1, 0.0, 0.0, 0.0],
            Extrapolation::Tangent | Extrapolation::Mixed | Extrapolation::MixedQuadratic => {
                [y1, d1, 0.0, 0.0]
            }
            Extrapolation::Quadratic => {
                let (t0, d0) = (w.times[0], w.slopes[0][c]);
                [y1, d1, 0.5 * (d1 - d0) / (t1 - t0), 0.0]
            }
            Extrapolation::WindowCubic | Extrapolation::LastPiece => {
                let j = if e == Extrapolation::WindowCubic {
                    0
                } else {
                    n - 2
                };
                let (t0, y0, d0) = (w.times[j], w.values[j][c], w.slopes[j][c]);
                let h = t1 - t0;
                // Second and third derivative of the Hermite cubic at its right end.
                let p2 = (6.0 * y0 + 2.0 * h * d0 - 6.0 * y1 + 4.0 * h * d1) / (h * h);
                let p3 = (12.0 * y0 + 6.0 * h * d0 - 12.0 * y1 + 6.0 * h * d1) / (h * h * h);
                [y1, d1, p2 / 2.0, p3 / 6.0]
            }
        };
        (t1, c)
    }
}

/// Value and derivative at `t` of the cubic Hermite through `(t0, y0, d0)`, `(t1, y1, d1)`.
#[inline]
fn hermite(t: f64, t0: f64, y0: f64, d0: f64, t1: f64, y1: f64, d1: f64) -> (f64, f64) {
    let h = t1 - t0;
    let s = (t - t0) / h;
    let (s2, s3) = (s * s, s * s * s);
    let value = (2.0 * s3 - 3.0 * s2 + 1.0) * y0
        + (s3 - 2.0 * s2 + s) * h * d0
        + (-2.0 * s3 + 3.0 * s2) * y1
        + (s3 - s2) * h * d1;
    let slope = ((6.0 * s2 - 6.0 * s) * y0
        + (3.0 * s2 - 4.0 * s + 1.0) * h * d0
        + (-6.0 * s2 + 6.0 * s) * y1
        + (3.0 * s2 - 2.0 * s) * h * d1)
        / h;
    (value, slope)
}

/// Where a mass position comes from in an extended subsystem.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Pos {
    /// A live state (compact index).
    Live(usize),
    /// An input track.
    Input(usize),
}

/// A coupling edge into the sub-chain from a segment outside it.
#[derive(Clone, Copy, Debug, PartialEq)]
struct OuterEdge {
    /// Compact index of the target's voltage.
    row: usize,
    signal: Signal,
    gain: f64,
    /// The gain as given (`gain` is it with the current piece's faults applied), and the
    /// edge's global source and target.
    base_gain: f64,
    from: usize,
    to: usize,
    /// Strain: head and tail positions of the source.
    head: Pos,
    tail: Pos,
    /// Voltage / diffusive: the source voltage track.
    volt: usize,
}

/// The inputs of an extended subsystem: `(source segment, component)`.
type Channel = (usize, usize);

/// The index of channel `c` in `channels`, added if new.
fn channel(channels: &mut Vec<Channel>, c: Channel) -> usize {
    match channels.iter().position(|&x| x == c) {
        Some(p) => p,
        None => {
            channels.push(c);
            channels.len() - 1
        }
    }
}

/// The extended subsystem of one segment (module docs).
#[derive(Clone, Debug)]
struct ExtSystem {
    chain: Chain,
    /// Segments `a..=b` (global ids).
    a: usize,
    /// Local segments `b - a + 1`.
    nl: usize,
    /// Offset of the compact state in the chain's layout: 0 when mass `a-1` is live
    /// (`a = 1`), 2 when it is an input.
    off: usize,
    /// Tracks of `x_(a-1)`, `v_(a-1)` when `off == 2`.
    tail: Option<[usize; 2]>,
    /// Parameters of segment `b+1` (its force gain with the current piece's faults) and
    /// the tracks of its `x, v, V`.
    ahead: Option<(Params, [usize; 3])>,
    /// `pi_v` of segment `b+1` as given.
    ahead_pi_v: f64,
    outer: Vec<OuterEdge>,
    channels: Vec<Channel>,
    tracks: Vec<Track>,
    /// Window start (`tau = 0`).
    t_start: f64,
    scratch: RefCell<(Vec<f64>, Vec<f64>)>,
}

impl ExtSystem {
    /// Every segment's health in the next piece (global, index `i - 1`): the sub-chain's
    /// segments in its chain, the force gain of segment `b+1`, and the edges from outside
    /// (a failed sensor sends nothing, a failed controller takes nothing).
    fn set_health(&mut self, health: &[Health]) {
        let b = self.a + self.nl - 1;
        self.chain.set_health(&health[self.a - 1..b]);
        if let Some((q, _)) = &mut self.ahead {
            q.pi_v = self.ahead_pi_v * health[b].actuator;
        }
        for e in &mut self.outer {
            let into = if health[e.to - 1].controller {
                1.0
            } else {
                0.0
            };
            e.gain = e.base_gain * health[e.from - 1].sensing() * into;
        }
    }

    /// The segments whose waveforms this subsystem reads, sorted.
    fn sources(&self) -> Vec<usize> {
        let mut s: Vec<usize> = self.channels.iter().map(|&(j, _)| j).collect();
        s.sort_unstable();
        s.dedup();
        s
    }

    /// [`sources`](Self::sources) and the other segments of the sub-chain of segment `i`
    /// (their accepted states restart its ghosts), sorted.
    fn all_sources(&self, i: usize) -> Vec<usize> {
        let (a, b) = (self.a, self.a + self.nl - 1);
        let mut s = self.sources();
        s.extend((a..=b).filter(|&j| j != i));
        s.sort_unstable();
        s.dedup();
        s
    }

    /// The extended subsystem of segment `i` of a chain with `params` and `edges`.
    fn new(i: usize, overlap: usize, params: &[Params], edges: &[Edge]) -> Self {
        let n = params.len();
        let a = i.saturating_sub(overlap).max(1);
        let b = (i + overlap).min(n);
        let nl = b - a + 1;
        let inside = |j: usize| (a..=b).contains(&j);
        let local_edges: Vec<Edge> = edges
            .iter()
            .filter(|e| inside(e.from) && inside(e.to))
            .map(|e| Edge {
                from: e.from - a + 1,
                to: e.to - a + 1,
                ..*e
            })
            .collect();
        let chain = Chain::new(params[a - 1..b].to_vec(), local_edges);
        let off = if a == 1 { 0 } else { 2 };
        let mut channels: Vec<Channel> = Vec::new();
        let tail = (a > 1).then(|| {
            [
                channel(&mut channels, (a - 1, X)),
                channel(&mut channels, (a - 1, V)),
            ]
        });
        let ahead = (b < n).then(|| {
            (
                params[b],
                [
                    channel(&mut channels, (b + 1, X)),
                    channel(&mut channels, (b + 1, V)),
                    channel(&mut channels, (b + 1, VOLT)),
                ],
            )
        });
        let l = Layout { segments: nl };
        // Mass m (global): live in the subsystem or an input.
        let position = |channels: &mut Vec<Channel>, m: usize| -> Pos {
            if inside(m) || (m + 1 == a && off == 0) {
                Pos::Live(l.x(m + 1 - a) - off)
            } else if m == 0 {
                Pos::Input(channel(channels, (1, X_TAIL)))
            } else {
                Pos::Input(channel(channels, (m, X)))
            }
        };
        let mut outer = Vec::new();
        for e in edges.iter().filter(|e| inside(e.to) && !inside(e.from)) {
            let row = l.voltage(e.to - a + 1) - off;
            let (head, tail, volt) = match e.signal {
                Signal::Strain => (
                    position(&mut channels, e.from),
                    position(&mut channels, e.from - 1),
                    0,
                ),
                Signal::Voltage | Signal::Diffusive => (
                    Pos::Live(0),
                    Pos::Live(0),
                    channel(&mut channels, (e.from, VOLT)),
                ),
            };
            outer.push(OuterEdge {
                row,
                signal: e.signal,
                gain: e.gain,
                base_gain: e.gain,
                from: e.from,
                to: e.to,
                head,
                tail,
                volt,
            });
        }
        let full = l.dim();
        // Room for a full waveform in every track, so later sweeps fill them in place.
        let tracks = (0..channels.len())
            .map(|_| Track {
                times: Vec::with_capacity(WAVE_ROOM),
                y: Vec::with_capacity(WAVE_ROOM),
                d: Vec::with_capacity(WAVE_ROOM),
                ..Track::polynomial(0.0, [0.0; 4])
            })
            .collect();
        ExtSystem {
            chain,
            a,
            nl,
            off,
            tail,
            ahead_pi_v: ahead.map_or(0.0, |(q, _)| q.pi_v),
            ahead,
            outer,
            channels,
            tracks,
            t_start: 0.0,
            scratch: RefCell::new((vec![0.0; full], vec![0.0; full])),
        }
    }

    fn layout(&self) -> Layout {
        Layout { segments: self.nl }
    }

    /// Index of `tau`.
    fn tau(&self) -> usize {
        self.layout().dim() - self.off
    }

    /// Compact index of the chain-layout index `k` (`k >= off`).
    fn at(&self, k: usize) -> usize {
        k - self.off
    }

    /// Compact indices of segment `j`'s `x, v, V` (global id, `a..=b`).
    fn block(&self, j: usize) -> [usize; 3] {
        let (l, jl) = (self.layout(), j + 1 - self.a);
        [self.at(l.x(jl)), self.at(l.v(jl)), self.at(l.voltage(jl))]
    }

    /// The owned components of segment `i` in the compact state `y`.
    fn own(&self, i: usize, y: &[f64]) -> [f64; COMPONENTS] {
        let [x, v, volt] = self.block(i);
        let mut o = [y[x], y[v], y[volt], 0.0, 0.0];
        if i == 1 {
            o[X_TAIL] = y[0];
            o[V_TAIL] = y[1];
        }
        o
    }

    /// Segment `i`'s power terms in the compact state `y` (`crate::energy`): its strain
    /// rate with the live tail mass `i-1` (live in every extended subsystem), the friction
    /// of the masses it owns.
    fn power(&self, i: usize, y: &[f64]) -> Power {
        let (l, il) = (self.layout(), i + 1 - self.a);
        let (vh, vt) = (y[self.at(l.v(il))], y[self.at(l.v(il - 1))]);
        let mut friction = self.chain.friction(il).force(vh) * vh;
        if i == 1 {
            friction += self.chain.friction(0).force(vt) * vt;
        }
        Power::of(
            self.chain.params(il),
            y[self.at(l.voltage(il))],
            vh - vt,
            friction,
        )
    }

    #[inline]
    fn input(&self, k: usize, t: f64) -> (f64, f64) {
        self.tracks[k].eval(t)
    }

    #[inline]
    fn pos(&self, p: Pos, y: &[f64], t: f64) -> (f64, f64) {
        match p {
            Pos::Live(k) => (y[k], 0.0),
            Pos::Input(k) => self.input(k, t),
        }
    }
}

impl OdeSystem for ExtSystem {
    fn dim(&self) -> usize {
        self.tau() + 1
    }

    fn rhs(&self, y: &[f64], dy: &mut [f64]) {
        let l = self.layout();
        let it = self.tau();
        let t = self.t_start + y[it];
        let mut scratch = self.scratch.borrow_mut();
        let (full, dfull) = &mut *scratch;
        full[self.off..].copy_from_slice(&y[..it]);
        if let Some([cx, cv]) = self.tail {
            full[0] = self.input(cx, t).0;
            full[1] = self.input(cv, t).0;
        }
        self.chain.rhs(full, dfull);
        if let Some((q, [cx, cv, cvolt])) = &self.ahead {
            let (xa, va, volta) = (
                self.input(*cx, t).0,
                self.input(*cv, t).0,
                self.input(*cvolt, t).0,
            );
            let (xb, vb) = (full[l.x(self.nl)], full[l.v(self.nl)]);
            let force = -0.5 * (xa - xb) - q.zeta * (va - vb) + q.pi_v * volta;
            dfull[l.v(self.nl)] -= force;
        }
        dy[..it].copy_from_slice(&dfull[self.off..]);
        for e in &self.outer {
            dy[e.row] += match e.signal {
                Signal::Strain => e.gain * (self.pos(e.head, y, t).0 - self.pos(e.tail, y, t).0),
                Signal::Voltage => e.gain * self.input(e.volt, t).0,
                Signal::Diffusive => e.gain * (self.input(e.volt, t).0 - y[e.row]),
            };
        }
        dy[it] = 1.0;
    }

    fn jacobian<J: JacobianWriter>(&self, y: &[f64], jac: &mut J) {
        let l = self.layout();
        let it = self.tau();
        let t = self.t_start + y[it];
        {
            let mut scratch = self.scratch.borrow_mut();
            let (full, _) = &mut *scratch;
            full[self.off..].copy_from_slice(&y[..it]);
            let mut dtail = [0.0; 2];
            if let Some([cx, cv]) = self.tail {
                let (x, dx) = self.input(cx, t);
                let (v, dv) = self.input(cv, t);
                full[0] = x;
                full[1] = v;
                dtail = [dx, dv];
            }
            let mut mapped = Mapped {
                inner: jac,
                off: self.off,
                tau: it,
                dtail,
            };
            self.chain.jacobian(full, &mut mapped);
        }
        if let Some((q, [cx, cv, cvolt])) = &self.ahead {
            let row = self.at(l.v(self.nl));
            let (dx, dv, dvolt) = (
                self.input(*cx, t).1,
                self.input(*cv, t).1,
                self.input(*cvolt, t).1,
            );
            // -F_(b+1) = (x_a - x_b)/2 + zeta (v_a - v_b) - pi_v V_a.
            jac.add(row, self.at(l.x(self.nl)), -0.5);
            jac.add(row, self.at(l.v(self.nl)), -q.zeta);
            jac.add(row, it, 0.5 * dx + q.zeta * dv - q.pi_v * dvolt);
        }
        for e in &self.outer {
            match e.signal {
                Signal::Strain => {
                    for (p, sign) in [(e.head, 1.0), (e.tail, -1.0)] {
                        match p {
                            Pos::Live(k) => jac.add(e.row, k, sign * e.gain),
                            Pos::Input(k) => jac.add(e.row, it, sign * e.gain * self.input(k, t).1),
                        }
                    }
                }
                Signal::Voltage => jac.add(e.row, it, e.gain * self.input(e.volt, t).1),
                Signal::Diffusive => {
                    jac.add(e.row, it, e.gain * self.input(e.volt, t).1);
                    jac.add(e.row, e.row, -e.gain);
                }
            }
        }
    }
}

/// Maps the chain's Jacobian onto the compact state: rows of an input mass are dropped,
/// its columns go to the `tau` column times the input's derivative.
struct Mapped<'a, J> {
    inner: &'a mut J,
    off: usize,
    tau: usize,
    dtail: [f64; 2],
}

impl<J: JacobianWriter> JacobianWriter for Mapped<'_, J> {
    #[inline]
    fn add(&mut self, row: usize, col: usize, value: f64) {
        if row < self.off {
            return;
        }
        if col < self.off {
            self.inner
                .add(row - self.off, self.tau, value * self.dtail[col]);
        } else {
            self.inner.add(row - self.off, col - self.off, value);
        }
    }
}

/// One segment of the scheme.
#[derive(Clone, Debug)]
struct Member {
    id: usize,
    sys: ExtSystem,
    solver: Rodas<DenseLu>,
    y: Vec<f64>,
    scratch: Vec<f64>,
    dy: Vec<f64>,
    tracker: SignTracker,
    next_sample: u64,
    stats: Stats,
    /// Dense-output midpoints of the accepted steps (checks for [`Waveform::Adaptive`]).
    checks: Vec<(f64, [f64; COMPONENTS])>,
    /// What it published so far (counted where the waveform is made, so one process and
    /// many count alike).
    waves: WaveCounters,
    /// Piece ends of the current window (stimulus edges and its end).
    cuts: Vec<f64>,
    /// External currents of the sub-chain's segments in the current piece.
    currents: Vec<f64>,
    /// Every segment's health in the current piece (`crate::model::fault`).
    health: Vec<Health>,
    /// Storage of the telemetry intervals' ends and of the thinning's kept nodes.
    report_ends: Vec<f64>,
    keep: Vec<usize>,
}

impl Member {
    /// Segment `i`'s member: its extended subsystem and solver, at rest.
    fn new(i: usize, spec: &ChainSpec, cfg: &OverlapConfig) -> Member {
        let opts = Options {
            rtol: spec.rtol,
            atol: spec.atol,
            method: spec.method.tableau(),
            ..Options::default()
        };
        let sys = ExtSystem::new(i, cfg.overlap, &spec.params, &spec.edges);
        let d = sys.dim();
        Member {
            id: i,
            solver: Rodas::new(d, opts, DenseLu::new(d)),
            y: vec![0.0; d],
            scratch: vec![0.0; d],
            dy: vec![0.0; d],
            tracker: SignTracker::new(spec.v0[i - 1]),
            next_sample: 1,
            stats: Stats::default(),
            checks: Vec::with_capacity(WAVE_ROOM),
            waves: WaveCounters::default(),
            cuts: Vec::with_capacity(8),
            currents: vec![0.0; sys.nl],
            health: vec![Health::OK; spec.params.len()],
            report_ends: Vec::with_capacity(cfg.reports),
            keep: Vec::with_capacity(WAVE_ROOM),
            sys,
        }
    }
}

/// Every segment of a chain running the overlapping waveform relaxation in one process.
#[derive(Clone, Debug)]
pub struct Overlap {
    spec: ChainSpec,
    cfg: OverlapConfig,
    members: Vec<Member>,
    /// Accepted owned states at the current window start.
    states: Vec<[f64; COMPONENTS]>,
    /// Final waveforms of the previous window (sweep 1's inputs, extrapolated).
    previous: Vec<Wave>,
    /// The last sweep's waveforms.
    current: Vec<Wave>,
    next: Vec<Wave>,
    window: u64,
    windows: u64,
    rounds: u64,
    /// How many segments take each segment's waveforms as inputs (index `i - 1`).
    receivers: Vec<u64>,
    /// Integrate the segments of a sweep on several threads.
    parallel: bool,
    /// Storage of [`Overlap::window`]: the window-start solvers, the reports.
    saved: Vec<Rodas<DenseLu>>,
    reports: Vec<Vec<IntervalReport>>,
    /// For each member, the members whose waveforms it reads or that read its own, and
    /// itself (0-based): what its next sweep waits for on several threads.
    deps: Vec<Vec<usize>>,
}

impl Overlap {
    /// The scheme for `spec` with settings `cfg`, at rest with voltages `spec.v0`.
    pub fn new(spec: ChainSpec, cfg: OverlapConfig) -> Result<Self, OverlapError> {
        validate(&cfg)?;
        let n = spec.params.len();
        let members: Vec<Member> = (1..=n).map(|i| Member::new(i, &spec, &cfg)).collect();
        let (states, previous) = at_rest(&spec.v0);
        let windows = windows(spec.t_end, cfg.window);
        let mut receivers = vec![0u64; n];
        let mut deps: Vec<Vec<usize>> = (0..n).map(|k| vec![k]).collect();
        for m in &members {
            for j in m.sys.all_sources(m.id) {
                receivers[j - 1] += 1;
                deps[m.id - 1].push(j - 1);
                deps[j - 1].push(m.id - 1);
            }
        }
        for d in &mut deps {
            d.sort_unstable();
            d.dedup();
        }
        Ok(Overlap {
            receivers,
            parallel: false,
            saved: Vec::new(),
            reports: Vec::new(),
            deps,
            members,
            states,
            previous,
            current: vec![Wave::default(); n],
            next: vec![Wave::default(); n],
            window: 0,
            windows,
            rounds: 0,
            spec,
            cfg,
        })
    }

    /// Number of windows of the run.
    pub fn windows(&self) -> u64 {
        self.windows
    }

    /// Integrate the segments of every sweep on as many threads as the current rayon pool
    /// has (`true`) or one after the other (`false`, the default): the same bits either
    /// way (the sweeps are Jacobi).
    pub fn set_parallel(&mut self, parallel: bool) {
        self.parallel = parallel;
    }

    /// Windows done.
    pub fn windows_done(&self) -> u64 {
        self.window
    }

    /// Rounds per segment so far (one per sweep).
    pub fn rounds(&self) -> u64 {
        self.rounds
    }

    /// The largest waveform message so far, in bytes (for segment 1, which owns 5
    /// components, or another segment, whichever is larger).
    pub fn largest_message(&self) -> usize {
        self.members
            .iter()
            .map(|m| m.waves.largest as usize)
            .max()
            .unwrap_or(0)
    }

    /// The start time of window `w`.
    pub fn time_of(&self, w: u64) -> f64 {
        window_start(w, self.windows, self.cfg.window, self.spec.t_end)
    }

    /// The accepted owned state of segment `i` (1-based) at the current window start.
    pub fn own_state(&self, i: usize) -> OwnState {
        to_own(&self.states[i - 1])
    }

    /// Waveform messages delivered between segments so far (one per published waveform and
    /// segment that takes it as input) and their bytes.
    pub fn delivered(&self) -> (u64, u64) {
        self.members
            .iter()
            .zip(&self.receivers)
            .fold((0, 0), |(m, b), (member, &to)| {
                (m + to * member.waves.published, b + to * member.waves.bytes)
            })
    }

    /// The mean number of nodes of a published waveform.
    pub fn mean_nodes(&self) -> f64 {
        let (nodes, waves) = self.members.iter().fold((0, 0), |(n, w), m| {
            (n + m.waves.nodes, w + m.waves.published)
        });
        nodes as f64 / waves.max(1) as f64
    }

    /// Waveforms (segment-sweeps) that needed a relaxed tolerance to fit the node cap.
    pub fn relaxed(&self) -> u64 {
        self.members.iter().map(|m| m.waves.relaxed).sum()
    }

    /// Sum of the local solvers' counters.
    pub fn stats(&self) -> Stats {
        let mut s = Stats::default();
        for m in &self.members {
            s += m.stats;
        }
        s
    }

    /// Run one window: at least `K` sweeps of every segment (more while the convergence
    /// control asks for them), then accept the last. The telemetry of the last sweep goes
    /// to `sink`, `reports` intervals per segment, segment by segment (each segment's in
    /// time order).
    pub fn window(&mut self, sink: impl FnMut(&IntervalReport)) -> Result<(), OverlapError> {
        let next = self.window + 1;
        self.run_windows(|w| w < next, sink)
    }

    /// Run windows while `proceed(windows done)` says so, up to the last, as
    /// [`Overlap::window`] does one by one. With [`Overlap::set_parallel`], on as many
    /// threads as the current rayon pool has, started once for all these windows (the
    /// private `run_on_threads` says how they share the work).
    pub fn run_windows(
        &mut self,
        mut proceed: impl FnMut(u64) -> bool,
        mut sink: impl FnMut(&IntervalReport),
    ) -> Result<(), OverlapError> {
        let threads = if self.parallel {
            rayon::current_num_threads().min(self.members.len())
        } else {
            1
        };
        if threads > 1 {
            return self.run_on_threads(threads, proceed, sink);
        }
        while self.window < self.windows && proceed(self.window) {
            self.window_in_order(false, &mut sink)?;
        }
        Ok(())
    }

    /// The window-start solvers and the report storage, made on first use.
    fn storage(&mut self) -> (Vec<Rodas<DenseLu>>, Vec<Vec<IntervalReport>>) {
        let n = self.members.len();
        let (mut saved, mut reports) = (
            std::mem::take(&mut self.saved),
            std::mem::take(&mut self.reports),
        );
        if saved.len() != n {
            saved = self.members.iter().map(|m| m.solver.clone()).collect();
            reports = vec![Vec::with_capacity(self.cfg.reports); n];
        }
        (saved, reports)
    }

    /// What ends a window, after its sweeps: the acceptance check, the accepted states,
    /// the waveforms kept for the next window's extrapolation (swapped in by the caller),
    /// the telemetry.
    fn accept(
        &mut self,
        t0: f64,
        ends: Vec<[f64; COMPONENTS]>,
        reports: &[Vec<IntervalReport>],
        sink: &mut impl FnMut(&IntervalReport),
    ) -> Result<(), OverlapError> {
        converged(&self.cfg, t0, reports.iter().flatten())?;
        self.states = ends;
        for r in reports.iter().flatten() {
            sink(r);
        }
        self.window += 1;
        Ok(())
    }

    /// [`Overlap::window`] with the segments of every sweep integrated in ascending or
    /// (`reversed`) descending order: Jacobi, so the numbers do not depend on it (tests
    /// check; the reports come segment by segment).
    fn window_in_order(
        &mut self,
        reversed: bool,
        mut sink: impl FnMut(&IntervalReport),
    ) -> Result<(), OverlapError> {
        let w = self.window;
        let (t0, t1) = (self.time_of(w), self.time_of(w + 1));
        // Where every sweep of the window starts, and the telemetry of its last sweep:
        // storage kept from window to window.
        let (mut saved, mut reports) = self.storage();
        for (s, m) in saved.iter_mut().zip(&self.members) {
            s.clone_from(&m.solver);
        }
        let probes: Vec<(SignTracker, u64)> = self
            .members
            .iter()
            .map(|m| (m.tracker, m.next_sample))
            .collect();
        let ctx = SweepContext {
            spec: &self.spec,
            cfg: &self.cfg,
            window: (w, t0, t1),
        };
        let n = self.members.len();
        let mut ends = vec![[0.0; COMPONENTS]; n];
        let mut sweep = 0;
        let result = loop {
            sweep += 1;
            let mut residual: f64 = 0.0;
            let mut failure = None;
            for pos in 0..n {
                let idx = if reversed { n - 1 - pos } else { pos };
                let (m, out, r) = (
                    &mut self.members[idx],
                    &mut self.next[idx],
                    &mut reports[idx],
                );
                let inputs: &[Wave] = if sweep == 1 {
                    &self.previous
                } else {
                    &self.current
                };
                let start = (&saved[idx], probes[idx]);
                match sweep_member(&ctx, sweep, idx, m, start, &self.states, out, r, inputs) {
                    Ok((end, change)) => {
                        ends[idx] = end;
                        residual = residual.max(change);
                    }
                    Err(e) => {
                        failure = Some(e);
                        break;
                    }
                }
            }
            if let Some(e) = failure {
                break Err(e);
            }
            std::mem::swap(&mut self.current, &mut self.next);
            self.rounds += 1;
            if ctx.last(sweep, residual) {
                break Ok(());
            }
        };
        result?;
        // The last sweep's waveforms are in `current`.
        std::mem::swap(&mut self.previous, &mut self.current);
        self.accept(t0, ends, &reports, &mut sink)?;
        (self.saved, self.reports) = (saved, reports);
        Ok(())
    }

    /// [`Overlap::run_windows`] on `threads` threads: the caller's and `threads - 1` more
    /// (scoped, for as long as these windows go on), the same bits as one. The members of
    /// a sweep are independent (Jacobi): each is integrated by whichever thread claims it.
    /// A window's threads never wait at the end of a sweep with a fixed number of sweeps:
    /// a member's sweep `s` starts as soon as the members it reads from and that read from
    /// it (`deps`, itself included) have finished sweep `s - 1`; with the convergence
    /// control the thread that finishes a sweep's last member decides for all whether
    /// another follows. Between windows the caller accepts, sends the telemetry and starts
    /// the next while the others wait for it, awake (spinning, then yielding, then
    /// sleeping in short naps after a millisecond). A rayon fork-join per sweep (the way
    /// until 2026-12-17) put the other worker to sleep between sweeps, and its wake-up
    /// across cores cost a sizable part of each sweep (docs/overlap.md).
    fn run_on_threads(
        &mut self,
        threads: usize,
        mut proceed: impl FnMut(u64) -> bool,
        mut sink: impl FnMut(&IntervalReport),
    ) -> Result<(), OverlapError> {
        let n = self.members.len();
        let (mut saved, mut reports) = self.storage();
        let lift = |v: &mut Vec<Wave>| -> Vec<RwLock<Wave>> {
            let mut v = std::mem::take(v);
            v.resize_with(n, Wave::default);
            v.into_iter().map(RwLock::new).collect()
        };
        let waves = [
            lift(&mut self.previous),
            lift(&mut self.current),
            lift(&mut self.next),
        ];
        let k_max = self.cfg.max_sweeps.max(self.cfg.sweeps);
        let crew = Crew {
            spec: &self.spec,
            cfg: &self.cfg,
            deps: &self.deps,
            slots: self
                .members
                .iter_mut()
                .zip(reports.iter_mut())
                .zip(saved.iter_mut())
                .map(|((member, reports), saved)| {
                    Mutex::new(Slot {
                        member,
                        reports,
                        saved,
                        probe: (SignTracker::new(0.0), 0),
                        end: [0.0; COMPONENTS],
                        change: 0.0,
                        error: None,
                    })
                })
                .collect(),
            states: RwLock::new(std::mem::take(&mut self.states)),
            waves,
            job: Mutex::new(Job::default()),
            published: AtomicU64::new(0),
            busy: AtomicUsize::new(0),
            closed: AtomicBool::new(false),
            progress: (0..k_max).map(|_| SweepProgress::default()).collect(),
            finished: (0..n).map(|_| AtomicUsize::new(0)).collect(),
            failed: AtomicUsize::new(usize::MAX),
            broken: AtomicBool::new(false),
        };
        // Which of the three waveform buffers holds the previous window's final waveforms.
        let mut prev = 0;
        let (window, windows, rounds) = (&mut self.window, self.windows, &mut self.rounds);
        let (cfg, t_end) = (&self.cfg, self.spec.t_end);
        let time_of = |w: u64| window_start(w, windows, cfg.window, t_end);
        let result = std::thread::scope(|scope| {
            for _ in 1..threads {
                scope.spawn(|| crew.helper());
            }
            let mut drive = || -> Result<(), OverlapError> {
                while *window < windows && proceed(*window) {
                    let w = *window;
                    let job = Job {
                        window: (w, time_of(w), time_of(w + 1)),
                        prev,
                    };
                    crew.reset(job, threads - 1);
                    let sweeps = crew.work(true);
                    crew.wait(|| crew.busy.load(Ordering::Acquire) == 0);
                    // A failed sweep is not a round (as in turn).
                    let (ends, last) = crew.outcome(job, sweeps).map_err(|(sweep, e)| {
                        *rounds += sweep as u64 - 1;
                        e
                    })?;
                    *rounds += sweeps as u64;
                    prev = last;
                    // Accept (as `Overlap::accept`, on the crew's copies).
                    let slots: Vec<_> = crew.slots.iter().map(Crew::guard).collect();
                    let all = slots.iter().flat_map(|s| s.reports.iter());
                    converged(crew.cfg, job.window.1, all)?;
                    *crew.states.write().unwrap_or_else(PoisonError::into_inner) = ends;
                    for r in slots.iter().flat_map(|s| s.reports.iter()) {
                        sink(r);
                    }
                    *window += 1;
                }
                Ok(())
            };
            // The helpers end with the windows, also when this thread panics (and they
            // stop waiting for it then).
            let _close = OnDrop(|| crew.closed.store(true, Ordering::Release));
            let _broken = crew.on_panic();
            drive()
        });
        let Crew { states, waves, .. } = crew;
        self.states = states.into_inner().unwrap_or_else(PoisonError::into_inner);
        let mut waves = waves.map(|v| {
            v.into_iter()
                .map(|w| w.into_inner().unwrap_or_else(PoisonError::into_inner))
                .collect::<Vec<Wave>>()
        });
        self.previous = std::mem::take(&mut waves[prev]);
        self.current = std::mem::take(&mut waves[(prev + 1) % 3]);
        self.next = std::mem::take(&mut waves[(prev + 2) % 3]);
        (self.saved, self.reports) = (saved, reports);
        result
    }
}

/// The start of window `w` of `windows` windows of length `window` (`t_end` from the
/// last on).
fn window_start(w: u64, windows: u64, window: f64, t_end: f64) -> f64 {
    if w >= windows {
        t_end
    } else {
        w as f64 * window
    }
}

/// [`OverlapConfig::accept_tol`] over a window's last-sweep `reports` (the window starts
/// at `t0`): the first report whose sweep changed its waveform by more is the error.
fn converged<'r>(
    cfg: &OverlapConfig,
    t0: f64,
    mut reports: impl Iterator<Item = &'r IntervalReport>,
) -> Result<(), OverlapError> {
    let Some(tol) = cfg.accept_tol else {
        return Ok(());
    };
    match reports.find(|r| r.sweep_change > tol) {
        Some(r) => Err(OverlapError::NotConverged {
            segment: r.segment as usize,
            t: t0,
            change: r.sweep_change,
            tol,
        }),
        None => Ok(()),
    }
}

/// What every member's sweep of one window reads besides its own state: the chain, the
/// settings, the window (index, start, end).
struct SweepContext<'a> {
    spec: &'a ChainSpec,
    cfg: &'a OverlapConfig,
    window: (u64, f64, f64),
}

impl SweepContext<'_> {
    /// The fewest and the most sweeps of the window.
    fn sweeps(&self) -> (usize, usize) {
        let k_min = self.cfg.sweeps;
        (k_min, self.cfg.max_sweeps.max(k_min))
    }

    /// Telemetry only from sweeps that may be the last one.
    fn observed(&self, sweep: usize) -> bool {
        sweep >= self.sweeps().0
    }

    /// Whether sweep `sweep` is the last: all converged (or no control) and at least the
    /// fewest sweeps, or the most.
    fn last(&self, sweep: usize, residual: f64) -> bool {
        let (k_min, k_max) = self.sweeps();
        let converged = self.cfg.residual_tol.is_none_or(|tol| residual <= tol);
        sweep >= k_max || (sweep >= k_min && converged)
    }
}

/// One member's sweep: its end state and (with the convergence control) how much its
/// waveform changed.
type Swept = Result<([f64; COMPONENTS], f64), OverlapError>;

/// Member `idx`'s sweep `sweep` of the window: from `start` (its solver and telemetry
/// probe at the window start) and the accepted `states` there, reading `inputs` (the
/// previous window's final waveforms for sweep 1, extrapolated; the sweep before's
/// otherwise; its own among them), writing `out`.
#[allow(clippy::too_many_arguments)]
fn sweep_member<I: WaveSource + ?Sized>(
    ctx: &SweepContext<'_>,
    sweep: usize,
    idx: usize,
    member: &mut Member,
    (saved, probe): (&Rodas<DenseLu>, (SignTracker, u64)),
    states: &[[f64; COMPONENTS]],
    out: &mut Wave,
    reports: &mut Vec<IntervalReport>,
    inputs: &I,
) -> Swept {
    let cfg = ctx.cfg;
    let observed = ctx.observed(sweep);
    let check = cfg.residual_tol.is_some() && observed && sweep < ctx.sweeps().1;
    member.solver.clone_from(saved);
    (member.tracker, member.next_sample) = probe;
    reports.clear();
    let end = run_member(
        member,
        ctx.spec,
        cfg,
        states,
        inputs,
        sweep,
        ctx.window,
        out,
        observed.then_some(&mut *reports),
    )?;
    let comps = if member.id == 1 { 5 } else { 3 };
    if observed && sweep >= 2 {
        let c = inputs.with(idx, |old| wave_change(out, old, comps));
        for r in reports.iter_mut() {
            r.sweep_change = c;
        }
    }
    let mut residual = 0.0;
    if check {
        // What this sweep changed in the segment's waveform (a number each segment can
        // publish with it).
        residual = inputs.with(idx, |old| {
            let old = if sweep == 1 {
                Extrapolated(old, cfg.extrapolation)
            } else {
                Extrapolated(old, Extrapolation::Hold)
            };
            change(out, old, sweep == 1, comps)
        });
    }
    Ok((end, residual))
}

/// Runs its closure when dropped.
struct OnDrop<F: FnMut()>(F);

impl<F: FnMut()> Drop for OnDrop<F> {
    fn drop(&mut self) {
        (self.0)();
    }
}

/// Wait for `ready`: spin, then yield, then (after a millisecond) nap 50 us at a time.
/// Panics when `broken` is set (another thread panicked: what it owed may never come).
fn wait(ready: impl Fn() -> bool, broken: &AtomicBool) {
    let backoff = Backoff::new();
    let mut idle = None;
    while !ready() {
        assert!(
            !broken.load(Ordering::Acquire),
            "another thread of the overlap scheme panicked"
        );
        if !backoff.is_completed() {
            backoff.snooze();
            continue;
        }
        let since = *idle.get_or_insert_with(Instant::now);
        if since.elapsed() < std::time::Duration::from_millis(1) {
            std::thread::yield_now();
        } else {
            std::thread::sleep(std::time::Duration::from_micros(50));
        }
    }
}

/// A member's slot while windows run on several threads: whoever claims the member in a
/// sweep locks it, integrates, and leaves its results here.
struct Slot<'a> {
    member: &'a mut Member,
    reports: &'a mut Vec<IntervalReport>,
    /// Its solver and telemetry probe at the window start.
    saved: &'a mut Rodas<DenseLu>,
    probe: (SignTracker, u64),
    /// Its last sweep's end state and change.
    end: [f64; COMPONENTS],
    change: f64,
    /// Its first failure in the window, with the sweep.
    error: Option<(usize, OverlapError)>,
}

/// A sweep's progress on several threads: how many members are claimed (the first thread
/// takes them from the chain's tail, the others from its head, so a thread keeps much the
/// same members from sweep to sweep and the split moves to where the work is), how many
/// are done, and (with the convergence control) the verdict of the thread that finished
/// the last one.
#[derive(Default)]
struct SweepProgress {
    claimed: AtomicUsize,
    front: AtomicUsize,
    back: AtomicUsize,
    done: AtomicUsize,
    verdict: AtomicU8,
}

const PENDING: u8 = 0;
const ANOTHER: u8 = 1;
const LAST: u8 = 2;

/// A window as the crew's threads see it: index, start, end, and which of the three
/// waveform buffers holds the previous window's final waveforms (sweep 1's inputs).
#[derive(Clone, Copy, Debug, Default)]
struct Job {
    window: (u64, f64, f64),
    prev: usize,
}

impl Job {
    /// The buffer sweep `sweep` writes (the other two of three, alternating) and the one it
    /// reads.
    fn buffers(&self, sweep: usize) -> (usize, usize) {
        let (a, b) = ((self.prev + 1) % 3, (self.prev + 2) % 3);
        let out = if sweep % 2 == 1 { a } else { b };
        let input = match sweep {
            1 => self.prev,
            _ if sweep % 2 == 1 => b,
            _ => a,
        };
        (out, input)
    }
}

/// A member's failure and the sweep it failed in.
type SweepFailure = (usize, OverlapError);

/// The threads of [`Overlap::run_on_threads`] and what they share.
struct Crew<'a> {
    spec: &'a ChainSpec,
    cfg: &'a OverlapConfig,
    deps: &'a [Vec<usize>],
    slots: Vec<Mutex<Slot<'a>>>,
    /// Accepted owned states at the current window start.
    states: RwLock<Vec<[f64; COMPONENTS]>>,
    waves: [Vec<RwLock<Wave>>; 3],
    /// The current window, and how many windows have been published.
    job: Mutex<Job>,
    published: AtomicU64,
    /// Helpers not yet done with the current window.
    busy: AtomicUsize,
    closed: AtomicBool,
    progress: Vec<SweepProgress>,
    /// Sweeps each member has finished in the current window.
    finished: Vec<AtomicUsize>,
    /// The first sweep of the current window that failed somewhere.
    failed: AtomicUsize,
    /// A thread of the crew panicked.
    broken: AtomicBool,
}

impl<'a> Crew<'a> {
    fn guard<'s>(slot: &'s Mutex<Slot<'a>>) -> std::sync::MutexGuard<'s, Slot<'a>> {
        slot.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Publish window `job` to `helpers` threads (none of which is inside a window).
    fn reset(&self, job: Job, helpers: usize) {
        for p in &self.progress {
            for a in [&p.claimed, &p.front, &p.back, &p.done] {
                a.store(0, Ordering::Relaxed);
            }
            p.verdict.store(PENDING, Ordering::Relaxed);
        }
        for f in &self.finished {
            f.store(0, Ordering::Relaxed);
        }
        self.failed.store(usize::MAX, Ordering::Relaxed);
        for slot in &self.slots {
            Self::guard(slot).error = None;
        }
        *self.job.lock().unwrap_or_else(PoisonError::into_inner) = job;
        self.busy.store(helpers, Ordering::Relaxed);
        self.published.fetch_add(1, Ordering::Release);
    }

    /// [`wait`] for `ready` unless a thread of the crew panicked.
    fn wait(&self, ready: impl Fn() -> bool) {
        wait(ready, &self.broken);
    }

    /// A guard that marks the crew broken when its thread panics.
    fn on_panic(&self) -> OnDrop<impl FnMut() + '_> {
        let broken = &self.broken;
        OnDrop(move || {
            if std::thread::panicking() {
                broken.store(true, Ordering::Release);
            }
        })
    }

    /// A helper thread: every published window's work, until closed.
    fn helper(&self) {
        let _broken = self.on_panic();
        let mut seen = 0;
        loop {
            self.wait(|| {
                self.closed.load(Ordering::Acquire)
                    || self.published.load(Ordering::Acquire) != seen
            });
            if self.closed.load(Ordering::Acquire) {
                return;
            }
            seen = self.published.load(Ordering::Acquire);
            self.work(false);
            self.busy.fetch_sub(1, Ordering::Release);
        }
    }

    /// One thread's part of the current window; every thread returns the same number of
    /// sweeps.
    fn work(&self, from_tail: bool) -> usize {
        let job = *self.job.lock().unwrap_or_else(PoisonError::into_inner);
        let ctx = SweepContext {
            spec: self.spec,
            cfg: self.cfg,
            window: job.window,
        };
        let n = self.slots.len();
        let dataflow = self.cfg.residual_tol.is_none();
        let mut sweep = 0;
        loop {
            sweep += 1;
            let p = &self.progress[sweep - 1];
            let (out, input) = job.buffers(sweep);
            while p.claimed.fetch_add(1, Ordering::Relaxed) < n {
                let idx = if from_tail {
                    p.front.fetch_add(1, Ordering::Relaxed)
                } else {
                    n - 1 - p.back.fetch_add(1, Ordering::Relaxed)
                };
                if dataflow {
                    self.wait(|| {
                        self.deps[idx]
                            .iter()
                            .all(|&j| self.finished[j].load(Ordering::Acquire) + 1 >= sweep)
                    });
                }
                let mut slot = Self::guard(&self.slots[idx]);
                let slot = &mut *slot;
                if sweep <= self.failed.load(Ordering::Acquire) {
                    if sweep == 1 {
                        slot.saved.clone_from(&slot.member.solver);
                        slot.probe = (slot.member.tracker, slot.member.next_sample);
                    }
                    let states = self.states.read().unwrap_or_else(PoisonError::into_inner);
                    let mut wave = self.waves[out][idx]
                        .write()
                        .unwrap_or_else(PoisonError::into_inner);
                    let start = (&*slot.saved, slot.probe);
                    let (m, r) = (&mut *slot.member, &mut *slot.reports);
                    let inputs = &self.waves[input][..];
                    match sweep_member(&ctx, sweep, idx, m, start, &states, &mut wave, r, inputs) {
                        Ok((end, change)) => (slot.end, slot.change) = (end, change),
                        Err(e) => {
                            self.failed.fetch_min(sweep, Ordering::AcqRel);
                            slot.error.get_or_insert((sweep, e));
                        }
                    }
                }
                self.finished[idx].store(sweep, Ordering::Release);
                let count = p.done.fetch_add(1, Ordering::AcqRel) + 1;
                if !dataflow && count == n {
                    // The last member of the sweep is done: decide for everyone.
                    let mut residual = slot.change;
                    for k in (0..n).filter(|&k| k != idx) {
                        residual = residual.max(Self::guard(&self.slots[k]).change);
                    }
                    let failed = self.failed.load(Ordering::Acquire) <= sweep;
                    let last = failed || ctx.last(sweep, residual);
                    p.verdict
                        .store(if last { LAST } else { ANOTHER }, Ordering::Release);
                }
            }
            let last = if dataflow {
                ctx.last(sweep, 0.0)
            } else {
                self.wait(|| p.verdict.load(Ordering::Acquire) != PENDING);
                p.verdict.load(Ordering::Acquire) == LAST
            };
            if last {
                return sweep;
            }
        }
    }

    /// After a window's `sweeps` (every thread done): the accepted states and the buffer
    /// holding the final waveforms, or the failure the members in turn meet first (the
    /// earliest sweep's, the lowest segment's in it) with its sweep.
    fn outcome(
        &self,
        job: Job,
        sweeps: usize,
    ) -> Result<(Vec<[f64; COMPONENTS]>, usize), SweepFailure> {
        let mut ends = Vec::with_capacity(self.slots.len());
        let mut first: Option<(usize, OverlapError)> = None;
        for slot in &self.slots {
            let mut slot = Self::guard(slot);
            ends.push(slot.end);
            if let Some((sweep, e)) = slot.error.take() {
                if first.as_ref().is_none_or(|(s, _)| sweep < *s) {
                    first = Some((sweep, e));
                }
            }
        }
        match first {
            Some(failure) => Err(failure),
            None => Ok((ends, job.buffers(sweeps).0)),
        }
    }
}

/// Read access to the waveforms a sweep takes as inputs, by member index.
trait WaveSource {
    fn with<R>(&self, idx: usize, f: impl FnOnce(&Wave) -> R) -> R;
}

impl WaveSource for [Wave] {
    fn with<R>(&self, idx: usize, f: impl FnOnce(&Wave) -> R) -> R {
        f(&self[idx])
    }
}

impl WaveSource for [RwLock<Wave>] {
    fn with<R>(&self, idx: usize, f: impl FnOnce(&Wave) -> R) -> R {
        f(&self[idx].read().unwrap_or_else(PoisonError::into_inner))
    }
}

/// One segment of the scheme on its own, as a segment process would run it: it sees only
/// published data, the waveforms of its sources (the segments at the outer edge of its
/// sub-chain and its ghosts, whose final waveform's last node is their accepted state at
/// the window's end). Fixed sweeps per window (no convergence control). Driven per window:
/// [`sweep`](Self::sweep), then [`take`](Self::take) every source's waveform of that sweep,
/// `sweeps` times, then [`accept`](Self::accept).
#[derive(Clone, Debug)]
pub struct OverlapSegment {
    spec: ChainSpec,
    cfg: OverlapConfig,
    member: Member,
    sources: Vec<usize>,
    states: Vec<[f64; COMPONENTS]>,
    previous: Vec<Wave>,
    current: Vec<Wave>,
    incoming: Vec<Wave>,
    own: Wave,
    /// The own waveform of the sweep before (for the last sweep's change).
    before: Wave,
    end: [f64; COMPONENTS],
    /// The solver and telemetry state at the window's start (every sweep restarts there).
    saved: (Rodas<DenseLu>, SignTracker, u64),
    reports: Vec<IntervalReport>,
    window: u64,
    windows: u64,
    sweep: usize,
}

impl OverlapSegment {
    /// Segment `i` (1-based) of `spec` with settings `cfg` (`residual_tol` must be `None`).
    pub fn new(spec: ChainSpec, cfg: OverlapConfig, i: usize) -> Result<Self, OverlapError> {
        validate(&cfg)?;
        if cfg.residual_tol.is_some() {
            return Err(OverlapError::Config(
                "one segment on its own runs a fixed number of sweeps",
            ));
        }
        let n = spec.params.len();
        if !(1..=n).contains(&i) {
            return Err(OverlapError::Config("no such segment"));
        }
        let member = Member::new(i, &spec, &cfg);
        let saved = (member.solver.clone(), member.tracker, member.next_sample);
        let sources = member.sys.all_sources(i);
        let (states, mut previous) = at_rest(&spec.v0);
        let windows = windows(spec.t_end, cfg.window);
        // The three buffers of every source's waveform rotate (previous, current,
        // incoming): room for a full one in each, so no window allocates.
        let (mut current, mut incoming) = (vec![Wave::default(); n], vec![Wave::default(); n]);
        for &j in &sources {
            for w in [
                &mut previous[j - 1],
                &mut current[j - 1],
                &mut incoming[j - 1],
            ] {
                w.reserve(WAVE_ROOM);
            }
        }
        Ok(OverlapSegment {
            member,
            sources,
            states,
            previous,
            current,
            incoming,
            own: Wave::with_capacity(WAVE_ROOM),
            before: Wave::with_capacity(WAVE_ROOM),
            end: [0.0; COMPONENTS],
            saved,
            reports: Vec::with_capacity(cfg.reports),
            window: 0,
            windows,
            sweep: 0,
            spec,
            cfg,
        })
    }

    /// The segments whose waveforms this one needs after every sweep, sorted
    /// ([`sources_of`]).
    pub fn sources(&self) -> &[usize] {
        &self.sources
    }

    /// This segment's id (1-based).
    pub fn id(&self) -> usize {
        self.member.id
    }

    /// Sweeps (rounds) per window.
    pub fn sweeps(&self) -> usize {
        self.cfg.sweeps
    }

    /// Number of windows of the run.
    pub fn windows(&self) -> u64 {
        self.windows
    }

    /// Windows accepted so far.
    pub fn windows_done(&self) -> u64 {
        self.window
    }

    /// The end of the current window (where its sweeps integrate to).
    pub fn window_end(&self) -> f64 {
        window_start(
            self.window + 1,
            self.windows,
            self.cfg.window,
            self.spec.t_end,
        )
    }

    /// An external pulse that arrived during the run (`crate::inputs`): every segment
    /// keeps every pulse, as it knows the chain's stimuli (its ghosts' pulses too). It must
    /// start at or after the end of every window accepted or begun, which the clearance
    /// guarantees.
    pub fn add_stimulus(&mut self, pulse: Stimulus) {
        self.spec.stimuli.push(pulse);
    }

    /// Replace the stimuli (a segment respawned in an open run: the chain's, then every
    /// pulse sent so far through [`add_stimulus`](Self::add_stimulus)).
    pub fn replace_stimuli(&mut self, stimuli: Vec<Stimulus>) {
        self.spec.stimuli = stimuli;
    }

    /// The next sweep of the current window: integrate the sub-chain from the window's
    /// start with the inputs held and return this segment's waveform to publish.
    pub fn sweep(&mut self) -> Result<&Wave, OverlapError> {
        let w = self.window;
        let t0 = w as f64 * self.cfg.window;
        let t1 = self.window_end();
        let m = &mut self.member;
        if self.sweep == 0 {
            // The window's first sweep: save where every sweep of it starts.
            self.saved.0.clone_from(&m.solver);
            (self.saved.1, self.saved.2) = (m.tracker, m.next_sample);
        } else {
            m.solver.clone_from(&self.saved.0);
            (m.tracker, m.next_sample) = (self.saved.1, self.saved.2);
        }
        self.sweep += 1;
        if self.sweep > 1 {
            std::mem::swap(&mut self.current, &mut self.incoming);
        }
        let last = self.sweep == self.cfg.sweeps;
        self.reports.clear();
        if last && self.sweep >= 2 {
            self.before.clone_from(&self.own);
        }
        let inputs: &[Wave] = if self.sweep == 1 {
            &self.previous
        } else {
            &self.current
        };
        self.end = run_member(
            m,
            &self.spec,
            &self.cfg,
            &self.states,
            inputs,
            self.sweep,
            (w, t0, t1),
            &mut self.own,
            last.then_some(&mut self.reports),
        )?;
        if last && self.sweep >= 2 {
            let comps = if m.id == 1 { COMPONENTS } else { 3 };
            let c = wave_change(&self.own, &self.before, comps);
            for r in &mut self.reports {
                r.sweep_change = c;
            }
        }
        Ok(&self.own)
    }

    /// Source `j`'s waveform of the sweep just done.
    pub fn take(&mut self, j: usize, wave: &Wave) {
        self.incoming[j - 1].clone_from(wave);
    }

    /// After the last sweep and its [`take`](Self::take)s: accept the window and return
    /// its telemetry (reports of about `h`).
    pub fn accept(&mut self) -> &[IntervalReport] {
        let i = self.member.id;
        std::mem::swap(&mut self.current, &mut self.incoming);
        self.states[i - 1] = self.end;
        for &j in &self.sources {
            if let Some(last) = self.current[j - 1].values.last() {
                self.states[j - 1] = *last;
            }
        }
        std::mem::swap(&mut self.previous, &mut self.current);
        self.sweep = 0;
        self.window += 1;
        &self.reports
    }
}

/// Everything that determines an [`OverlapSegment`]'s future between two windows (after
/// [`OverlapSegment::accept`]): the windows done, its solver's counters and step-size
/// controller, its switch tracker and sample counter, its cost counters, the accepted
/// states of the chain, the last window's waveforms of its sources (the next window's
/// first guess) and its stimuli (with the pulses that arrived during the run). A segment
/// restored from it ([`OverlapSegment::restore`]) computes the same bits as the one that
/// wrote it (tested); fail-over respawns a dead segment process from it.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Checkpoint {
    /// The segment (1-based).
    pub segment: u64,
    /// Windows accepted.
    pub window: u64,
    solver: crate::solver::Controller,
    tracker: SignTracker,
    next_sample: u64,
    stats: Stats,
    waves: WaveCounters,
    states: Vec<[f64; COMPONENTS]>,
    previous: Vec<(usize, Wave)>,
    stimuli: Vec<Stimulus>,
}

impl Checkpoint {
    /// The checkpoint as bytes (postcard: lossless, every `f64` its 8 bytes).
    pub fn to_bytes(&self) -> Vec<u8> {
        postcard::to_allocvec(self).expect("a checkpoint always serialises")
    }

    /// A checkpoint from [`to_bytes`](Self::to_bytes).
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, postcard::Error> {
        postcard::from_bytes(bytes)
    }

    /// The windows done of the checkpoint `bytes`, read from its first two fields alone.
    pub fn window_of(bytes: &[u8]) -> Option<u64> {
        postcard::take_from_bytes::<(u64, u64)>(bytes)
            .ok()
            .map(|((_, w), _)| w)
    }
}

/// One window of `segs` (every segment of a chain, in id order) in this process, as their
/// segment processes would run it: `sweeps` times every segment sweeps, then takes its
/// sources' waveforms (through `waves`, one per segment, reused); then every segment
/// accepts the window and hands its reports to `sink`. For tests and benchmarks of the
/// segment loop without a transport.
pub fn window_in_turn(
    segs: &mut [OverlapSegment],
    waves: &mut [Wave],
    mut sink: impl FnMut(&[IntervalReport]),
) -> Result<(), OverlapError> {
    let sweeps = segs.first().map_or(0, OverlapSegment::sweeps);
    for _ in 0..sweeps {
        for (s, w) in segs.iter_mut().zip(waves.iter_mut()) {
            w.clone_from(s.sweep()?);
        }
        for s in segs.iter_mut() {
            for k in 0..s.sources().len() {
                let j = s.sources()[k];
                s.take(j, &waves[j - 1]);
            }
        }
    }
    for s in segs.iter_mut() {
        sink(s.accept());
    }
    Ok(())
}

/// A [`Checkpoint`] borrowed from its segment, serialised as one (no allocation).
#[derive(serde::Serialize)]
struct CheckpointRef<'a> {
    segment: u64,
    window: u64,
    solver: crate::solver::Controller,
    tracker: SignTracker,
    next_sample: u64,
    stats: Stats,
    waves: WaveCounters,
    states: &'a [[f64; COMPONENTS]],
    previous: PreviousRef<'a>,
    stimuli: &'a [Stimulus],
}

/// The sources' waveforms of a checkpoint, as `(source, waveform)` pairs.
struct PreviousRef<'a>(&'a [usize], &'a [Wave]);

impl serde::Serialize for PreviousRef<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.0.iter().map(|&j| (j, &self.1[j - 1])))
    }
}

impl OverlapSegment {
    /// Its checkpoint as bytes into `out` (cleared first), as
    /// [`Checkpoint::to_bytes`] writes it; allocates nothing once `out` has room.
    pub fn checkpoint_into(&self, out: &mut Vec<u8>) {
        debug_assert_eq!(self.sweep, 0, "a checkpoint is taken between windows");
        let m = &self.member;
        out.clear();
        let c = CheckpointRef {
            segment: m.id as u64,
            window: self.window,
            solver: m.solver.controller(),
            tracker: m.tracker,
            next_sample: m.next_sample,
            stats: m.stats,
            waves: m.waves,
            states: &self.states,
            previous: PreviousRef(&self.sources, &self.previous),
            stimuli: &self.spec.stimuli,
        };
        let bytes = std::mem::take(out);
        *out = postcard::to_extend(&c, bytes).expect("a checkpoint always serialises");
    }

    /// Its [`Checkpoint`]; valid between windows (after `accept`, before the next sweep).
    pub fn checkpoint(&self) -> Checkpoint {
        debug_assert_eq!(self.sweep, 0, "a checkpoint is taken between windows");
        let m = &self.member;
        Checkpoint {
            segment: m.id as u64,
            window: self.window,
            solver: m.solver.controller(),
            tracker: m.tracker,
            next_sample: m.next_sample,
            stats: m.stats,
            waves: m.waves,
            states: self.states.clone(),
            previous: self
                .sources
                .iter()
                .map(|&j| (j, self.previous[j - 1].clone()))
                .collect(),
            stimuli: self.spec.stimuli.clone(),
        }
    }

    /// Continue from `c` (a checkpoint of this segment of the same chain and settings).
    pub fn restore(&mut self, c: &Checkpoint) -> Result<(), OverlapError> {
        let n = self.spec.params.len();
        if c.segment != self.member.id as u64
            || c.window > self.windows
            || c.states.len() != n
            || c.previous.iter().any(|(j, _)| !(1..=n).contains(j))
        {
            return Err(OverlapError::Config(
                "the checkpoint is not one of this segment of this chain",
            ));
        }
        let m = &mut self.member;
        m.solver.set_controller(c.solver);
        m.tracker = c.tracker;
        m.next_sample = c.next_sample;
        m.stats = c.stats;
        m.waves = c.waves;
        self.states.clone_from(&c.states);
        for (j, w) in &c.previous {
            self.previous[j - 1].clone_from(w);
        }
        self.spec.stimuli.clone_from(&c.stimuli);
        self.window = c.window;
        self.sweep = 0;
        Ok(())
    }
}

/// The segments whose waveforms segment `i` (1-based) of `spec` needs after every sweep,
/// sorted: the sources of its inputs and the other segments of its sub-chain (whose final
/// waveform's last node is their accepted state, where its ghosts restart). What a
/// coordinator needs to connect the segments of a distributed run.
pub fn sources_of(spec: &ChainSpec, cfg: &OverlapConfig, i: usize) -> Vec<usize> {
    ExtSystem::new(i, cfg.overlap, &spec.params, &spec.edges).all_sources(i)
}

/// The chain at rest with voltages `v0`: every segment's owned state, and as the
/// "previous window's" waveforms (what the first window's first sweep holds) one node each.
fn at_rest(v0: &[f64]) -> (Vec<[f64; COMPONENTS]>, Vec<Wave>) {
    let states: Vec<[f64; COMPONENTS]> = v0.iter().map(|&v| [0.0, 0.0, v, 0.0, 0.0]).collect();
    let waves = states
        .iter()
        .map(|s| Wave {
            times: vec![0.0],
            values: vec![*s],
            slopes: vec![[0.0; COMPONENTS]],
        })
        .collect();
    (states, waves)
}

/// Why `spec` and `cfg` cannot run, if they cannot.
fn validate(cfg: &OverlapConfig) -> Result<(), OverlapError> {
    if cfg.sweeps == 0
        || cfg.reports == 0
        || cfg.overlap == 0
        || cfg.window.is_nan()
        || cfg.window <= 0.0
    {
        return Err(OverlapError::Config(
            "need sweeps >= 1, reports >= 1, overlap >= 1, window > 0",
        ));
    }
    match cfg.waveform {
        Waveform::Hermite { pieces: 0 } => return Err(OverlapError::Config("need pieces >= 1")),
        Waveform::Adaptive { tol, max_nodes } if tol.is_nan() || tol <= 0.0 || max_nodes < 2 => {
            return Err(OverlapError::Config("need tol > 0 and max_nodes >= 2"))
        }
        _ => {}
    }
    Ok(())
}

/// A waveform to compare against: read inside its window, or extrapolated beyond it.
struct Extrapolated<'a>(&'a Wave, Extrapolation);

/// The largest change of the first `comps` components at the nodes of `new` against
/// `old` (extrapolated when `beyond`), relative to `max(1, |y|)` (positions grow with the
/// distance crawled, and the local solver's own error grows with them).
fn change(new: &Wave, old: Extrapolated<'_>, beyond: bool, comps: usize) -> f64 {
    if !beyond {
        return wave_change(new, old.0, comps);
    }
    let mut r: f64 = 0.0;
    for c in 0..comps {
        let track = Track::beyond(old.0, c, old.1);
        for (t, y) in new.times.iter().zip(&new.values) {
            r = r.max((track.eval(*t).0 - y[c]).abs() / y[c].abs().max(1.0));
        }
    }
    r
}

/// The largest change of the first `comps` components of `new` against `old` (both read
/// inside the window), at the nodes of `new`, relative to `max(1, |y|)`. Allocates
/// nothing.
fn wave_change(new: &Wave, old: &Wave, comps: usize) -> f64 {
    let n = old.times.len();
    let mut r: f64 = 0.0;
    for (t, y) in new.times.iter().zip(&new.values) {
        let k = old
            .times
            .partition_point(|&x| x <= *t)
            .clamp(1, n.max(2) - 1);
        for c in 0..comps {
            let was = if n < 2 {
                old.values.first().map_or(0.0, |v| v[c])
            } else {
                hermite(
                    *t,
                    old.times[k - 1],
                    old.values[k - 1][c],
                    old.slopes[k - 1][c],
                    old.times[k],
                    old.values[k][c],
                    old.slopes[k][c],
                )
                .0
            };
            r = r.max((was - y[c]).abs() / y[c].abs().max(1.0));
        }
    }
    r
}

fn diff(a: Stats, b: Stats) -> Stats {
    Stats {
        steps: a.steps - b.steps,
        rejected: a.rejected - b.rejected,
        rhs_evals: a.rhs_evals - b.rhs_evals,
        jacobian_evals: a.jacobian_evals - b.jacobian_evals,
        factorizations: a.factorizations - b.factorizations,
        solves: a.solves - b.solves,
    }
}

fn to_own(o: &[f64; COMPONENTS]) -> OwnState {
    OwnState {
        x: o[X],
        v: o[V],
        voltage: o[VOLT],
        x_tail: o[X_TAIL],
        v_tail: o[V_TAIL],
    }
}

/// Number of windows: `ceil(t_end / H)`, the last one possibly shorter (as
/// `SegmentSpec::steps`).
fn windows(t_end: f64, h: f64) -> u64 {
    let k = (t_end / h).ceil();
    if ((k - 1.0) * h - t_end).abs() <= 1e-9 * t_end {
        (k - 1.0) as u64
    } else {
        k as u64
    }
}

/// Telemetry of the last sweep of one segment in one window.
struct Probe<'a> {
    reports: &'a mut Vec<IntervalReport>,
    /// Index of this segment's first report of the window in `reports`.
    first: usize,
    /// Sub-interval ends.
    ends: Vec<f64>,
    overflow: Option<&'static str>,
}

impl Probe<'_> {
    /// The report whose interval holds `t` (`t` in `(t0, t1]`; `t0` itself goes to the first).
    fn at(&mut self, t: f64) -> &mut IntervalReport {
        let k = self
            .ends
            .partition_point(|&e| e < t)
            .min(self.ends.len() - 1);
        &mut self.reports[self.first + k]
    }
}

/// One sweep of one member over `[t0, t1]`; returns its owned state at `t1`.
#[allow(clippy::too_many_arguments)]
fn run_member<I: WaveSource + ?Sized>(
    m: &mut Member,
    spec: &ChainSpec,
    cfg: &OverlapConfig,
    states: &[[f64; COMPONENTS]],
    inputs: &I,
    sweep: usize,
    (w, t0, t1): (u64, f64, f64),
    out: &mut Wave,
    reports: Option<&mut Vec<IntervalReport>>,
) -> Result<[f64; COMPONENTS], OverlapError> {
    let i = m.id;
    let extrapolate = sweep == 1;
    // Inputs.
    for (k, &(src, comp)) in m.sys.channels.iter().enumerate() {
        let track = &mut m.sys.tracks[k];
        inputs.with(src - 1, |wave| {
            if extrapolate {
                track.set_beyond(wave, comp, cfg.extrapolation);
            } else {
                track.set_inside(wave, comp);
            }
        });
    }
    m.sys.t_start = t0;
    // Start state: own block and ghosts from the accepted states at t0.
    let (a, b) = (m.sys.a, m.sys.a + m.sys.nl - 1);
    for j in a..=b {
        let [x, v, volt] = m.sys.block(j);
        let s = &states[j - 1];
        m.y[x] = s[X];
        m.y[v] = s[V];
        m.y[volt] = s[VOLT];
    }
    if m.sys.off == 0 {
        m.y[0] = states[0][X_TAIL];
        m.y[1] = states[0][V_TAIL];
    }
    let it = m.sys.tau();
    m.y[it] = 0.0;
    // Waveform nodes.
    out.clear();
    m.sys.rhs(&m.y, &mut m.dy);
    out.push(t0, m.sys.own(i, &m.y), m.sys.own(i, &m.dy));
    let pieces = match cfg.waveform {
        Waveform::Hermite { pieces } => Some(pieces),
        Waveform::Steps | Waveform::Adaptive { .. } => None,
    };
    let adaptive = matches!(cfg.waveform, Waveform::Adaptive { .. });
    m.checks.clear();
    let node_time = |j: usize| -> f64 {
        let p = pieces.expect("even nodes");
        if j == p {
            t1
        } else {
            t0 + (t1 - t0) * j as f64 / p as f64
        }
    };
    let mut next_node = 1usize;
    // Telemetry.
    let spare_ends = &mut m.report_ends;
    let mut probe = reports.map(|reports| {
        let first = reports.len();
        let r = cfg.reports;
        let mut ends = std::mem::take(spare_ends);
        ends.clear();
        ends.extend((1..=r).map(|s| {
            if s == r {
                t1
            } else {
                t0 + (t1 - t0) * s as f64 / r as f64
            }
        }));
        for s in 0..r {
            reports.push(IntervalReport {
                step: w * r as u64 + s as u64,
                segment: i as u64,
                t0: if s == 0 { t0 } else { ends[s - 1] },
                t1: ends[s],
                ..IntervalReport::default()
            });
        }
        reports[first].energy.start = m.sys.power(i, &m.y);
        Probe {
            reports,
            first,
            ends,
            overflow: None,
        }
    });
    let volt_index = m.sys.block(i)[2];
    let strain = |sys: &ExtSystem, y: &[f64]| -> f64 {
        let l = sys.layout();
        let head = sys.at(l.x(i + 1 - sys.a));
        // The tail mass i-1 is live in every extended subsystem.
        let tail = sys.at(l.x(i - sys.a));
        y[head] - y[tail]
    };
    // Pieces: the stimulus edges of the sub-chain's segments inside the window (its
    // ghosts' pulses too: every segment knows the chain's stimuli); the right-hand side
    // is smooth within each piece, as in the coupled solver and the lockstep.
    let inside = spec.stimuli.iter().filter(|s| (a..=b).contains(&s.segment));
    Stimulus::pieces(inside, t0, t1, &mut m.cuts);
    // Faults anywhere change the sub-chain's inputs (edges, the force of segment b+1).
    Fault::cut(spec.faults.iter(), t0, t1, &mut m.cuts);
    let mut t = t0;
    for piece in 0..m.cuts.len() {
        let end = m.cuts[piece];
        let mid = 0.5 * (t + end);
        for (k, c) in m.currents.iter_mut().enumerate() {
            *c = Stimulus::current_at(spec.stimuli.iter(), a + k, mid);
        }
        m.sys.chain.set_currents(&m.currents);
        if !spec.faults.is_empty() {
            Fault::fill(spec.faults.iter(), mid, &mut m.health);
            m.sys.set_health(&m.health);
        }
        let sys = &m.sys;
        let checks = &mut m.checks;
        let scratch = &mut m.scratch;
        let dy = &mut m.dy;
        let tracker = &mut m.tracker;
        let next_sample = &mut m.next_sample;
        let sample_every = spec.sample_every;
        let t_end = spec.t_end;
        let observer = |st: &DenseStep<'_>| {
            // Waveform nodes in (st.t0, st.t1].
            match pieces {
                Some(p) => {
                    while next_node <= p && node_time(next_node) <= st.t1 {
                        let tn = node_time(next_node);
                        let y: &[f64] = if tn >= st.t1 {
                            st.y1
                        } else {
                            st.eval_into(tn, scratch);
                            scratch
                        };
                        sys.rhs(y, dy);
                        out.push(tn, sys.own(i, y), sys.own(i, dy));
                        next_node += 1;
                    }
                }
                None => {
                    if adaptive {
                        let tm = 0.5 * (st.t0 + st.t1);
                        st.eval_into(tm, scratch);
                        checks.push((tm, sys.own(i, scratch)));
                    }
                    sys.rhs(st.y1, dy);
                    out.push(st.t1, sys.own(i, st.y1), sys.own(i, dy));
                }
            }
            if let Some(probe) = probe.as_mut() {
                if let Some((t, up)) = tracker.crossing(st, volt_index) {
                    if !probe.at(t).push_event(SwitchEvent { t, up }) {
                        probe.overflow = Some("switch events");
                    }
                }
                for s in 1..=EXTREMA_SAMPLES {
                    let ts = st.t0 + (st.t1 - st.t0) * s as f64 / EXTREMA_SAMPLES as f64;
                    let y: &[f64] = if s == EXTREMA_SAMPLES {
                        st.y1
                    } else {
                        st.eval_into(ts, scratch);
                        scratch
                    };
                    let (volt, strain) = (y[volt_index].abs(), strain(sys, y).abs());
                    let r = probe.at(ts);
                    r.max_abs_voltage = r.max_abs_voltage.max(volt);
                    r.max_abs_strain = r.max_abs_strain.max(strain);
                }
                // The power integrals: the step's part in every report interval it spans.
                let mut lo = st.t0;
                while lo < st.t1 {
                    let last = probe.ends.len() - 1;
                    let k = probe.ends.partition_point(|&e| e <= lo).min(last);
                    let hi = probe.ends[k].min(st.t1);
                    if hi <= lo {
                        break;
                    }
                    let r = &mut probe.reports[probe.first + k];
                    let mut integral = [r.energy.integral];
                    energy::integrate(
                        st,
                        (lo, hi),
                        scratch,
                        &mut [Power::default()],
                        |y, p| p[0] = sys.power(i, y),
                        &mut integral,
                    );
                    r.energy.integral = integral[0];
                    lo = hi;
                }
                loop {
                    let ts = *next_sample as f64 * sample_every;
                    if ts > st.t1 || ts > t_end * (1.0 + 1e-12) {
                        break;
                    }
                    let y: &[f64] = if ts >= st.t1 {
                        st.y1
                    } else {
                        st.eval_into(ts, scratch);
                        scratch
                    };
                    let state = to_own(&sys.own(i, y));
                    let index = *next_sample;
                    let r = probe.at(ts);
                    let k = r.n_samples as usize;
                    if k < MAX_SAMPLES {
                        r.samples[k] = OwnSample { index, state };
                        r.n_samples += 1;
                    } else {
                        probe.overflow = Some("samples");
                    }
                    *next_sample += 1;
                }
                // End states of the report intervals.
                for k in 0..probe.ends.len() {
                    let e = probe.ends[k];
                    if e > st.t0 && e <= st.t1 {
                        let y: &[f64] = if e >= st.t1 {
                            st.y1
                        } else {
                            st.eval_into(e, scratch);
                            scratch
                        };
                        probe.reports[probe.first + k].end = to_own(&sys.own(i, y));
                        let p = sys.power(i, y);
                        probe.reports[probe.first + k].energy.end = p;
                        if k + 1 < probe.ends.len() {
                            probe.reports[probe.first + k + 1].energy.start = p;
                        }
                    }
                }
            }
            Flow::Continue
        };
        let before = m.solver.stats();
        let result = m.solver.integrate(sys, &mut t, &mut m.y, end, observer);
        m.stats += diff(m.solver.stats(), before);
        if let Err(source) = result {
            return Err(OverlapError::Solver {
                segment: i,
                window: w,
                sweep,
                source,
            });
        }
    }
    let end = m.sys.own(i, &m.y);
    if let Waveform::Adaptive { tol, max_nodes } = cfg.waveform {
        let comps = if i == 1 { COMPONENTS } else { 3 };
        if thin(out, &m.checks, &mut m.keep, comps, tol, max_nodes) {
            m.waves.relaxed += 1;
        }
    }
    let comps = if i == 1 { COMPONENTS } else { 3 };
    let bytes = out.message_bytes(comps, matches!(cfg.waveform, Waveform::Hermite { .. })) as u64;
    m.waves.published += 1;
    m.waves.nodes += out.times.len() as u64;
    m.waves.bytes += bytes;
    m.waves.largest = m.waves.largest.max(bytes);
    if let Some(mut probe) = probe {
        m.report_ends = std::mem::take(&mut probe.ends);
        if let Some(what) = probe.overflow {
            return Err(OverlapError::Overflow {
                segment: i,
                window: w,
                what,
            });
        }
        let stats = m.stats;
        for r in &mut probe.reports[probe.first..] {
            r.steps = stats.steps;
            r.rejected = stats.rejected;
            r.rhs_evals = stats.rhs_evals;
            r.jacobian_evals = stats.jacobian_evals;
            r.waves = m.waves;
        }
    }
    Ok(end)
}

/// Keep a subset of the nodes of `w` (always the first and the last) such that the
/// Hermite pieces between kept nodes reproduce every dropped node and every check point to
/// `tol` in the first `comps` components, with at most `max_nodes` nodes; relax `tol` 4x at
/// a time until they fit. Returns whether it had to relax.
fn thin(
    w: &mut Wave,
    checks: &[(f64, [f64; COMPONENTS])],
    keep: &mut Vec<usize>,
    comps: usize,
    tol: f64,
    max_nodes: usize,
) -> bool {
    let n = w.times.len();
    if n <= 2 {
        return false;
    }
    let fits = |s: usize, e: usize, tol: f64| -> bool {
        let (ts, te) = (w.times[s], w.times[e]);
        let ok = |t: f64, y: &[f64; COMPONENTS]| {
            (0..comps).all(|c| {
                let (v, _) = hermite(
                    t,
                    ts,
                    w.values[s][c],
                    w.slopes[s][c],
                    te,
                    w.values[e][c],
                    w.slopes[e][c],
                );
                (v - y[c]).abs() <= tol
            })
        };
        (s + 1..e).all(|j| ok(w.times[j], &w.values[j]))
            && checks
                .iter()
                .skip(checks.partition_point(|c| c.0 <= ts))
                .take_while(|c| c.0 < te)
                .all(|c| ok(c.0, &c.1))
    };
    let mut tol = tol;
    let mut relaxed = false;
    loop {
        keep.clear();
        keep.push(0);
        let mut s = 0;
        while s < n - 1 {
            let mut e = s + 1;
            while e + 1 < n && fits(s, e + 1, tol) {
                e += 1;
            }
            keep.push(e);
            s = e;
            if keep.len() > max_nodes {
                break;
            }
        }
        if keep.len() <= max_nodes {
            break;
        }
        tol *= 4.0;
        relaxed = true;
    }
    for (k, &j) in keep.iter().enumerate() {
        w.times[k] = w.times[j];
        w.values[k] = w.values[j];
        w.slopes[k] = w.slopes[j];
    }
    w.times.truncate(keep.len());
    w.values.truncate(keep.len());
    w.slopes.truncate(keep.len());
    relaxed
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::jacobian_and_fd;

    fn poly(c: [f64; 4]) -> Track {
        Track::polynomial(0.3, c)
    }

    fn check_jacobian(mut sys: ExtSystem) {
        for (k, tr) in sys.tracks.iter_mut().enumerate() {
            let f = k as f64;
            *tr = poly([0.1 + 0.2 * f, 0.3 - 0.1 * f, 0.5 * f, -0.2 + 0.05 * f]);
        }
        sys.t_start = 0.5;
        let n = sys.dim();
        let y: Vec<f64> = (0..n)
            .map(|k| [0.3, 2e-4, 0.8, -1e-4, 1.1, 0.04, 0.7, -0.5][k % 8])
            .collect();
        let (an, fdm) = jacobian_and_fd(&sys, &y);
        for c in 0..n {
            for r in 0..n {
                let fd = fdm.get(r, c);
                let row: f64 = (0..n).map(|cc| an.get(r, cc).abs()).fold(1.0, f64::max);
                assert!(
                    (fd - an.get(r, c)).abs() <= 1e-6 * row,
                    "a={} nl={}: d f{r}/d y{c}: analytic {} fd {fd}",
                    sys.a,
                    sys.nl,
                    an.get(r, c)
                );
            }
        }
    }

    fn params(n: usize) -> Vec<Params> {
        (0..n)
            .map(|k| {
                let mut p = Params::PAPER_FIG2;
                p.zeta += 0.3 * k as f64;
                p.pi_v += 0.05 * k as f64;
                p
            })
            .collect()
    }

    fn edge(from: usize, to: usize, signal: Signal, gain: f64) -> Edge {
        Edge::new(from, to, signal, gain)
    }

    #[test]
    fn extended_jacobian_matches_finite_differences() {
        let edges = vec![
            edge(1, 2, Signal::Strain, 2e4),
            edge(3, 2, Signal::Strain, -2e4),
            edge(2, 3, Signal::Strain, 1e3),
            edge(5, 3, Signal::Strain, 700.0),
            edge(1, 3, Signal::Strain, 500.0),
            edge(5, 2, Signal::Voltage, 300.0),
            edge(1, 4, Signal::Diffusive, 200.0),
            edge(6, 4, Signal::Diffusive, 90.0),
            edge(4, 2, Signal::Diffusive, 40.0),
        ];
        for (n, i) in [
            (1, 1),
            (2, 1),
            (2, 2),
            (4, 1),
            (4, 2),
            (6, 3),
            (6, 5),
            (6, 6),
        ] {
            let e: Vec<Edge> = edges
                .iter()
                .filter(|e| e.from <= n && e.to <= n)
                .copied()
                .collect();
            for overlap in [1, 2] {
                check_jacobian(ExtSystem::new(i, overlap, &params(n), &e));
            }
        }
    }

    /// With faults (a dead controller, a failed sensor, a weak actuator, inside and outside
    /// the sub-chain) the analytic Jacobian still matches: it covers the chain's
    /// (`Chain::set_health`) and the extended system's own terms.
    #[test]
    fn faulty_extended_jacobian_matches_finite_differences() {
        let edges = [
            edge(1, 2, Signal::Strain, 2e4),
            edge(3, 2, Signal::Strain, -2e4),
            edge(2, 3, Signal::Strain, 1e3),
            edge(5, 3, Signal::Strain, 700.0),
            edge(5, 2, Signal::Voltage, 300.0),
            edge(1, 4, Signal::Diffusive, 200.0),
            edge(4, 2, Signal::Diffusive, 40.0),
        ];
        let sick = |k: usize| -> Health {
            match k % 4 {
                0 => Health {
                    controller: false,
                    ..Health::OK
                },
                1 => Health {
                    sensor: false,
                    ..Health::OK
                },
                2 => Health {
                    actuator: 0.3,
                    ..Health::OK
                },
                _ => Health::OK,
            }
        };
        for (n, i) in [(2, 1), (4, 2), (6, 3), (6, 5)] {
            let e: Vec<Edge> = edges
                .iter()
                .filter(|e| e.from <= n && e.to <= n)
                .copied()
                .collect();
            for shift in 0..4 {
                let health: Vec<Health> = (0..n).map(|k| sick(k + shift)).collect();
                let mut sys = ExtSystem::new(i, 1, &params(n), &e);
                sys.set_health(&health);
                check_jacobian(sys);
            }
        }
    }

    #[test]
    fn extrapolations_reproduce_polynomials_they_are_exact_for() {
        // A cubic in t: the window cubic and the last piece continue it exactly.
        let f = |t: f64| 0.5 - 0.3 * t + 0.7 * t * t - 0.2 * t * t * t;
        let df = |t: f64| -0.3 + 1.4 * t - 0.6 * t * t;
        let mut w = Wave::default();
        for j in 0..=4 {
            let t = 1.0 + 0.025 * j as f64;
            w.push(t, [f(t); COMPONENTS], [df(t); COMPONENTS]);
        }
        for e in [Extrapolation::WindowCubic, Extrapolation::LastPiece] {
            let tr = Track::beyond(&w, 2, e);
            for t in [1.1, 1.15, 1.2] {
                let (v, d) = tr.eval(t);
                assert!(
                    (v - f(t)).abs() < 1e-12 && (d - df(t)).abs() < 1e-11,
                    "{e:?} {t}"
                );
            }
        }
        let tr = Track::inside(&w, 0);
        for t in [1.0, 1.01, 1.037, 1.1] {
            let (v, d) = tr.eval(t);
            assert!((v - f(t)).abs() < 1e-13 && (d - df(t)).abs() < 1e-12, "{t}");
        }
    }

    fn chain4(t_end: f64) -> ChainSpec {
        ChainSpec {
            params: vec![Params::PAPER_FIG2; 4],
            edges: crate::model::Edge::direct_wave(4, 2e4),
            stimuli: vec![],
            faults: vec![],
            v0: vec![0.3, -1.2, -0.8, 1.5],
            t_end,
            sample_every: 0.05,
            rtol: 1e-6,
            atol: 1e-9,
            method: Method::Rodas4,
        }
    }

    /// Windows of the four segments of `segs` in turn (as a segment process runs them):
    /// their reports, window by window, from window `from` to `to`.
    fn windows_in_turn(segs: &mut [OverlapSegment], from: u64, to: u64) -> Vec<IntervalReport> {
        let mut waves: Vec<Wave> = (0..segs.len()).map(|_| Wave::default()).collect();
        let mut reports = Vec::new();
        for _ in from..to {
            window_in_turn(segs, &mut waves, |r| reports.extend_from_slice(r)).unwrap();
        }
        reports
    }

    /// A segment replaced, between two windows, by a fresh one restored from its
    /// checkpoint (through bytes) computes the very bits of the one it replaces: the
    /// checkpoint holds everything its future depends on (fail-over).
    #[test]
    fn a_segment_restored_from_its_checkpoint_computes_the_same_bits() {
        let mut spec = chain4(12.0);
        spec.stimuli.push(Stimulus {
            segment: 3,
            start: 6.03,
            end: 6.6,
            current: 2e4,
        });
        let cfg = config(0.1, 2);
        let fresh = |spec: &ChainSpec| -> Vec<OverlapSegment> {
            (1..=4)
                .map(|i| OverlapSegment::new(spec.clone(), cfg, i).unwrap())
                .collect()
        };
        let mut a = fresh(&spec);
        let whole = windows_in_turn(&mut a, 0, 120);
        for (replaced, at) in [(1usize, 37u64), (2, 61), (4, 5)] {
            let mut b = fresh(&spec);
            let mut reports = windows_in_turn(&mut b, 0, at);
            let bytes = b[replaced - 1].checkpoint().to_bytes();
            let mut borrowed = Vec::new();
            b[replaced - 1].checkpoint_into(&mut borrowed);
            assert_eq!(
                borrowed, bytes,
                "the borrowed and the owned checkpoint differ"
            );
            let c = Checkpoint::from_bytes(&bytes).unwrap();
            assert_eq!(c.window, at);
            assert_eq!(Checkpoint::window_of(&bytes), Some(at));
            let mut restored = OverlapSegment::new(spec.clone(), cfg, replaced).unwrap();
            restored.restore(&c).unwrap();
            b[replaced - 1] = restored;
            reports.extend(windows_in_turn(&mut b, at, 120));
            assert!(
                reports == whole,
                "segment {replaced} restored at window {at} computed other bits"
            );
        }
        // A checkpoint of another segment is refused.
        let c = a[1].checkpoint();
        assert!(a[2].restore(&c).is_err());
    }

    fn config(window: f64, sweeps: usize) -> OverlapConfig {
        OverlapConfig {
            window,
            sweeps,
            max_sweeps: sweeps,
            reports: 2,
            ..OverlapConfig::chosen()
        }
    }

    fn run(spec: ChainSpec, cfg: OverlapConfig) -> (Overlap, Vec<IntervalReport>) {
        let mut o = Overlap::new(spec, cfg).unwrap();
        let mut reports = Vec::new();
        for _ in 0..o.windows() {
            o.window(|r| reports.push(*r)).unwrap();
        }
        (o, reports)
    }

    #[test]
    fn one_segment_equals_the_plain_local_integration() {
        use crate::local::{Hold, LocalSegment, SegmentSpec};
        let h = 0.1;
        let spec = ChainSpec {
            params: vec![Params::PAPER_FIG2],
            edges: vec![],
            stimuli: vec![],
            faults: vec![],
            v0: vec![2.0],
            t_end: 80.0,
            sample_every: 0.05,
            rtol: 1e-6,
            atol: 1e-9,
            method: Method::Rodas4,
        };
        let mut cfg = config(h, 3);
        cfg.reports = 1;
        let mut local = LocalSegment::new(SegmentSpec {
            id: 1,
            segments: 1,
            params: Params::PAPER_FIG2,
            ahead_params: None,
            edges_in: vec![],
            stimuli: vec![],
            v0: 2.0,
            t_end: 80.0,
            h,
            sample_every: 0.05,
            rtol: 1e-6,
            atol: 1e-9,
            method: Method::Rodas4,
            hold: Hold::Zoh,
            faults: vec![],
        });
        let mut o = Overlap::new(spec, cfg).unwrap();
        assert_eq!(o.windows(), local.spec().steps());
        let mut events = 0;
        for _ in 0..o.windows() {
            let mut mine = Vec::new();
            o.window(|r| mine.push(*r)).unwrap();
            let mut theirs = IntervalReport::default();
            local.step(&[], &mut theirs).unwrap();
            let r = &mine[0];
            // Same state, switches, samples and extrema up to rounding: the two use the
            // same equations, tolerances and step-size sequence, but the local segment
            // factorises with `FixedLu` (which multiplies by the inverse pivot) and the
            // extended subsystem with `DenseLu` (which divides), so the last bits differ.
            let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1.0);
            let same = |a: &OwnState, b: &OwnState| {
                close(a.x, b.x)
                    && close(a.v, b.v)
                    && close(a.voltage, b.voltage)
                    && close(a.x_tail, b.x_tail)
                    && close(a.v_tail, b.v_tail)
            };
            assert!(
                same(&r.end, &theirs.end),
                "window {}: {:?} vs {:?}",
                r.step,
                r.end,
                theirs.end
            );
            assert_eq!((r.t0, r.t1), (theirs.t0, theirs.t1));
            assert_eq!(r.n_events, theirs.n_events, "window {}", r.step);
            for (a, b) in r.events.iter().zip(&theirs.events) {
                assert!(
                    a.up == b.up && close(a.t, b.t),
                    "window {}: {a:?} vs {b:?}",
                    r.step
                );
            }
            assert_eq!(r.n_samples, theirs.n_samples);
            for (a, b) in r.samples.iter().zip(&theirs.samples) {
                assert!(
                    a.index == b.index && same(&a.state, &b.state),
                    "window {}: {a:?} vs {b:?}",
                    r.step
                );
            }
            assert!(close(r.max_abs_voltage, theirs.max_abs_voltage));
            assert!(close(r.max_abs_strain, theirs.max_abs_strain));
            events += r.n_events;
        }
        assert!(events >= 4, "the segment oscillates ({events} switches)");
        assert_eq!(o.rounds(), 3 * o.windows());
    }

    /// The segments on their own, each fed only its sources' published waveforms, compute
    /// exactly what the chain computes in one process (what a distributed run needs).
    #[test]
    fn segments_on_their_own_equal_the_chain_bit_for_bit() {
        for (spec, cfg) in [(chain4(6.0), config(0.1, 2)), (chain4(3.0), config(0.2, 3))] {
            let (_, whole) = run(spec.clone(), cfg);
            let n = spec.params.len();
            let mut segs: Vec<OverlapSegment> = (1..=n)
                .map(|i| OverlapSegment::new(spec.clone(), cfg, i).unwrap())
                .collect();
            assert_eq!(
                segs[1].sources(),
                &[1, 3, 4],
                "ghosts 1 and 3, outer edge 4"
            );
            let mut apart: Vec<IntervalReport> = Vec::new();
            for _ in 0..segs[0].windows() {
                for _ in 0..cfg.sweeps {
                    let waves: Vec<Wave> = segs
                        .iter_mut()
                        .map(|s| s.sweep().unwrap().clone())
                        .collect();
                    for s in &mut segs {
                        for j in s.sources().to_vec() {
                            s.take(j, &waves[j - 1]);
                        }
                    }
                }
                for s in &mut segs {
                    apart.extend_from_slice(s.accept());
                }
            }
            assert_eq!(apart.len(), whole.len());
            assert_eq!(format!("{apart:?}"), format!("{whole:?}"));
        }
        let mut residual = config(0.1, 2);
        residual.residual_tol = Some(1e-4);
        assert!(OverlapSegment::new(chain4(1.0), residual, 1).is_err());
    }

    #[test]
    fn a_chain_run_is_deterministic() {
        let (a, ra) = run(chain4(8.0), config(0.1, 2));
        let (b, rb) = run(chain4(8.0), config(0.1, 2));
        assert_eq!(ra.len(), rb.len());
        assert_eq!(ra.len(), 4 * 2 * 80);
        assert_eq!(format!("{ra:?}"), format!("{rb:?}"));
        for i in 1..=4 {
            assert_eq!(
                format!("{:?}", a.own_state(i)),
                format!("{:?}", b.own_state(i))
            );
        }
        assert_eq!(a.stats(), b.stats());
        assert_eq!(a.rounds(), 160);
    }

    #[test]
    fn the_sweeps_are_jacobi_the_order_and_threads_of_the_segments_do_not_matter() {
        let mut cfg = config(0.1, 2);
        cfg.residual_tol = Some(1e-4);
        cfg.max_sweeps = 4;
        let (_, forward) = run(chain4(6.0), cfg);
        let mut o = Overlap::new(chain4(6.0), cfg).unwrap();
        let mut backward = Vec::new();
        for _ in 0..o.windows() {
            o.window_in_order(true, |r| backward.push(*r)).unwrap();
        }
        backward.sort_by_key(|r| (r.step, r.segment));
        // On two threads (whatever the machine has): the same reports in the same order.
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        let mut o = Overlap::new(chain4(6.0), cfg).unwrap();
        o.set_parallel(true);
        let mut parallel = Vec::new();
        pool.install(|| {
            for _ in 0..o.windows() {
                o.window(|r| parallel.push(*r)).unwrap();
            }
        });
        assert_eq!(format!("{forward:?}"), format!("{parallel:?}"));
        let mut forward = forward;
        forward.sort_by_key(|r| (r.step, r.segment));
        assert_eq!(format!("{forward:?}"), format!("{backward:?}"));
    }

    fn chain(n: usize, t_end: f64) -> ChainSpec {
        let v0 = [0.3, -1.2, -0.8, 1.5];
        ChainSpec {
            params: vec![Params::PAPER_FIG2; n],
            edges: crate::model::Edge::direct_wave(n, 2e4),
            v0: (0..n).map(|k| v0[k % 4]).collect(),
            ..chain4(t_end)
        }
    }

    /// Every window of `spec` on `threads` threads (1: the members in turn), in two runs
    /// of windows (the first stopped after 7 windows, as an interrupt would): the reports,
    /// the accepted states, counters, or the first failure.
    fn on(threads: usize, spec: &ChainSpec, cfg: OverlapConfig) -> Result<String, String> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let mut o = Overlap::new(spec.clone(), cfg).unwrap();
        o.set_parallel(threads > 1);
        let mut reports = Vec::new();
        pool.install(|| {
            let mut asked = Vec::new();
            o.run_windows(
                |w| {
                    asked.push(w);
                    w < 7
                },
                |r| reports.push(*r),
            )
            .map_err(|e| e.to_string())?;
            if o.windows_done() == 7 {
                // Asked before every window run and once more.
                assert_eq!(asked, (0..=7).collect::<Vec<u64>>());
            }
            o.run_windows(|_| true, |r| reports.push(*r))
                .map_err(|e| e.to_string())?;
            assert_eq!(o.windows_done(), o.windows());
            Ok::<_, String>(())
        })?;
        let states: Vec<OwnState> = (1..=spec.params.len()).map(|i| o.own_state(i)).collect();
        let counters = (o.stats(), o.rounds(), o.delivered(), o.relaxed());
        Ok(format!("{reports:?} {states:?} {counters:?}"))
    }

    #[test]
    fn fixed_sweeps_on_threads_give_the_bits_of_the_members_in_turn() {
        // Even and odd numbers of sweeps (the last sweep's waveforms end in either
        // buffer), more threads than cores, and chains shorter and longer than a
        // sub-chain's reach (24: its ends far apart).
        for (n, sweeps) in [(8, 2), (5, 3), (2, 2), (24, 2)] {
            let spec = chain(n, 3.0);
            let cfg = config(0.1, sweeps);
            let alone = on(1, &spec, cfg).unwrap();
            for threads in [2, 3] {
                assert!(
                    on(threads, &spec, cfg).unwrap() == alone,
                    "{n} segments, {sweeps} sweeps, {threads} threads"
                );
            }
        }
    }

    #[test]
    fn a_wait_ends_in_a_panic_when_another_thread_of_the_crew_panicked() {
        // What a thread waits for may never come when its owner panicked: the waiter
        // panics too instead of hanging (and the scope passes the panic on).
        let broken = AtomicBool::new(false);
        std::thread::scope(|s| {
            let owner = s.spawn(|| {
                let _mark = OnDrop(|| {
                    if std::thread::panicking() {
                        broken.store(true, Ordering::Release);
                    }
                });
                panic!("a member's integration went wrong");
            });
            let waited = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                wait(|| false, &broken);
            }));
            assert!(waited.is_err());
            assert!(owner.join().is_err());
        });
    }

    #[test]
    fn a_failure_on_threads_is_the_one_met_in_turn() {
        // Segment 5's circuit is broken: its own integration and its neighbours' (whose
        // ghost it is) fail; the first met in turn is segment 4's, in sweep 1.
        let mut spec = chain(8, 3.0);
        spec.params[4].pi_c = f64::NAN;
        // Too many samples for one report: every segment fails in the sweep it reports.
        let mut crowded = chain(8, 3.0);
        crowded.sample_every = 1e-6;
        for (spec, expect) in [(&spec, "segment 4:"), (&crowded, "segment 1:")] {
            let alone = on(1, spec, config(0.1, 2)).unwrap_err();
            assert!(alone.starts_with(expect), "{alone}");
            for threads in [2, 3] {
                assert_eq!(on(threads, spec, config(0.1, 2)).unwrap_err(), alone);
            }
        }
    }

    /// The largest state error of `o` at `spec.t_end` against the coupled chain at tight
    /// tolerance (integrated in pieces at the stimulus edges, currents as the scheme's).
    fn error_against_coupled(o: &Overlap, spec: &ChainSpec) -> f64 {
        let mut chain = Chain::new(spec.params.clone(), spec.edges.clone());
        let l = chain.layout();
        let mut y = l.initial_state(&spec.v0);
        let opts = Options {
            rtol: 1e-10,
            atol: 1e-13,
            ..Options::default()
        };
        let mut solver = Rodas::new(l.dim(), opts, DenseLu::new(l.dim()));
        let (mut t, mut ends) = (0.0, Vec::new());
        Stimulus::pieces(spec.stimuli.iter(), 0.0, spec.t_end, &mut ends);
        let n = spec.params.len();
        for end in ends {
            let mid = 0.5 * (t + end);
            let currents: Vec<f64> = (1..=n)
                .map(|i| Stimulus::current_at(spec.stimuli.iter(), i, mid))
                .collect();
            chain.set_currents(&currents);
            solver
                .integrate(&chain, &mut t, &mut y, end, |_| Flow::Continue)
                .unwrap();
        }
        let mut worst: f64 = 0.0;
        for i in 1..=n {
            let s = o.own_state(i);
            worst = worst
                .max((s.x - y[l.x(i)]).abs())
                .max((s.v - y[l.v(i)]).abs())
                .max((s.voltage - y[l.voltage(i)]).abs());
        }
        let s = o.own_state(1);
        worst
            .max((s.x_tail - y[l.x(0)]).abs())
            .max((s.v_tail - y[l.v(0)]).abs())
    }

    #[test]
    fn a_short_chain_run_follows_the_coupled_solution() {
        // The coupled chain at tight tolerance against the scheme at H = 0.1, K = 2.
        let spec = chain4(10.0);
        let (o, _) = run(spec.clone(), config(0.1, 2));
        let worst = error_against_coupled(&o, &spec);
        assert!(worst < 1e-4, "max state error {worst:e} at t = 10");
    }

    #[test]
    fn a_pulse_inside_windows_follows_the_coupled_solution() {
        // A pulse on segment 3 whose edges fall inside windows (and inside the sub-chains
        // of segments 2..=4, whose ghosts must see it), against the coupled chain cut at
        // the same edges.
        let mut spec = chain4(6.0);
        spec.stimuli.push(Stimulus {
            segment: 3,
            start: 2.03,
            end: 2.57,
            current: 3.0e4,
        });
        let (with, _) = run(spec.clone(), config(0.1, 2));
        let (without, _) = run(chain4(6.0), config(0.1, 2));
        let (e, e0) = (
            error_against_coupled(&with, &spec),
            error_against_coupled(&without, &spec),
        );
        assert!(e < 1e-4, "max state error {e:e} at t = 6");
        assert!(e0 > 1e-2, "the pulse matters: {e0:e}");
    }

    #[test]
    fn thinning_keeps_the_ends_and_respects_the_cap() {
        let mut w = Wave::default();
        for j in 0..=50 {
            let t = j as f64 * 0.002;
            let y = (40.0 * t).sin();
            w.push(t, [y; COMPONENTS], [40.0 * (40.0 * t).cos(); COMPONENTS]);
        }
        let mut tight = w.clone();
        assert!(!thin(&mut tight, &[], &mut Vec::new(), 3, 1e-6, 50));
        assert!(tight.times.len() < 51 && tight.times.len() > 2);
        assert_eq!((tight.times[0], *tight.times.last().unwrap()), (0.0, 0.1));
        // Every dropped node is reproduced.
        let tr = Track::inside(&tight, 0);
        for (t, y) in w.times.iter().zip(&w.values) {
            assert!((tr.eval(*t).0 - y[0]).abs() <= 1e-6);
        }
        let mut capped = w.clone();
        assert!(thin(&mut capped, &[], &mut Vec::new(), 3, 1e-12, 4));
        assert!(capped.times.len() <= 4);
    }
}
