//! The weak-coupling phase model of a chain (docs/dynamics.md, "The phase model").
//!
//! Every segment is taken to be the single segment's oscillator, with phase `theta_i`
//! in time units (`theta = 0` on the section `S_1 = 0` upwards, period `T`). An edge
//! `j -> i` of gain `kappa` adds `kappa g_j` to `V_i'`; to first order in the coupling,
//! averaged over a period,
//!
//! ```text
//! theta_i' = 1 + sum over edges j -> i of kappa H_signal(theta_j - theta_i)
//! H(psi) = (1/T) int_0^T Z_V(t) g(t + psi) dt
//! ```
//!
//! with `Z_V` the adjoint's voltage component ([`super::phase`]) and `g` the signal along
//! the orbit: `S` (strain), `V` (voltage), `V(t + psi) - V(t)` (diffusive). A locked state
//! has every `theta_i' = 1 + delta`: the lags do not depend on the edges' common scale
//! `s`, the period is `T / (1 + s delta)` and the rates of approach are `s` times the
//! eigenvalues at `s = 1`.
//!
//! The mechanical coupling of the chain (two segments share a mass) is not part of the
//! model: it is no small perturbation of the single segment. [`Isolated`] is the system
//! the model describes exactly in the limit `s -> 0`: segments with their own two
//! masses each, coupled by the edges alone.

use nalgebra::DMatrix;
use rayon::prelude::*;
use serde::Serialize;

use segment::model::{Edge, Signal};
use segment::solver::{JacobianWriter, OdeSystem};

use super::phase::AdjointOrbit;
use super::{Complex, Reduced};

/// Samples of each interaction function over one period (interpolated by cubic
/// Hermite pieces with central-difference slopes).
pub const SAMPLES: usize = 1024;
/// One interaction function `H(psi)`, periodic with the orbit's period.
#[derive(Clone, Debug, Serialize)]
pub struct Interaction {
    /// `strain`, `voltage` or `diffusive`.
    pub signal: &'static str,
    /// `H(k T / SAMPLES)`, `k = 0..SAMPLES`, from the quadrature on the orbit's grid.
    pub samples: Vec<f64>,
    #[serde(skip)]
    period: f64,
    /// `(H, H')` at the samples, the slopes by central differences.
    #[serde(skip)]
    table: Vec<(f64, f64)>,
}

impl Interaction {
    /// The interaction function of `signal` on the adjoint orbit `orbit` of the single
    /// segment `unit`.
    pub fn new(grid: &Grid, signal: Signal) -> Interaction {
        let period = grid.period;
        let samples = (0..SAMPLES)
            .into_par_iter()
            .map(|k| quadrature(grid, signal, period * k as f64 / SAMPLES as f64))
            .collect::<Vec<_>>();
        // Slopes by central differences (Catmull-Rom): fourth-order accurate where H is
        // smooth, and only local overshoot at the voltage signal's near-jumps, where a
        // Fourier series would ring over the whole period.
        let dt = period / SAMPLES as f64;
        let table = (0..SAMPLES)
            .map(|k| {
                let next = samples[(k + 1) % SAMPLES];
                let prev = samples[(k + SAMPLES - 1) % SAMPLES];
                (samples[k], (next - prev) / (2.0 * dt))
            })
            .collect();
        Interaction {
            signal: signal.name(),
            samples,
            period,
            table,
        }
    }

    /// `H(psi)` and `H'(psi)`, any real `psi` (time units).
    pub fn eval(&self, psi: f64) -> (f64, f64) {
        let u = (psi / self.period).rem_euclid(1.0) * SAMPLES as f64;
        let k = (u.floor() as usize).min(SAMPLES - 1);
        let x = u - k as f64;
        let (h0, d0) = self.table[k];
        let (h1, d1) = self.table[(k + 1) % SAMPLES];
        let dt = self.period / SAMPLES as f64;
        let (m0, m1) = (d0 * dt, d1 * dt);
        let x2 = x * x;
        let x3 = x2 * x;
        let h = (2.0 * x3 - 3.0 * x2 + 1.0) * h0
            + (x3 - 2.0 * x2 + x) * m0
            + (-2.0 * x3 + 3.0 * x2) * h1
            + (x3 - x2) * m1;
        let dh = ((6.0 * x2 - 6.0 * x) * h0
            + (3.0 * x2 - 4.0 * x + 1.0) * m0
            + (-6.0 * x2 + 6.0 * x) * h1
            + (3.0 * x2 - 2.0 * x) * m1)
            / dt;
        (h, dh)
    }
}

/// The orbit's data the quadrature reads: at every grid point, the signal's value and
/// slope and `Z_V` and its slope (`Z' = -J^T Z`, the adjoint equation).
pub struct Grid {
    times: Vec<f64>,
    period: f64,
    strain: (Vec<f64>, Vec<f64>),
    voltage: (Vec<f64>, Vec<f64>),
    zv: (Vec<f64>, Vec<f64>),
}

impl Grid {
    /// The grid of the adjoint orbit `orbit` of the single segment `unit`.
    pub fn new(unit: &Reduced, orbit: &AdjointOrbit) -> Grid {
        let (s, v) = (unit.strain(1), unit.voltage(1));
        let k = orbit.times.len();
        let mut g = Grid {
            times: orbit.times.clone(),
            period: *orbit.times.last().expect("a grid"),
            strain: (Vec::with_capacity(k), Vec::with_capacity(k)),
            voltage: (Vec::with_capacity(k), Vec::with_capacity(k)),
            zv: (Vec::with_capacity(k), Vec::with_capacity(k)),
        };
        for (z, adj) in orbit.states.iter().zip(&orbit.adjoint) {
            let f = unit.rhs_at(z.as_slice());
            let jac = unit.jacobian_at(z.as_slice());
            g.strain.0.push(z[s]);
            g.strain.1.push(f[s]);
            g.voltage.0.push(z[v]);
            g.voltage.1.push(f[v]);
            g.zv.0.push(adj[v]);
            g.zv.1.push(-(jac.column(v).dot(adj)));
        }
        g
    }
}

/// The cubic Hermite interpolant of `(value, slope)` on step `k` of `t`, at `x` in [0, 1].
fn hermite(t: &[f64], (value, slope): &(Vec<f64>, Vec<f64>), k: usize, x: f64) -> f64 {
    let h = t[k + 1] - t[k];
    let x2 = x * x;
    let x3 = x2 * x;
    (2.0 * x3 - 3.0 * x2 + 1.0) * value[k]
        + (x3 - 2.0 * x2 + x) * h * slope[k]
        + (-2.0 * x3 + 3.0 * x2) * value[k + 1]
        + (x3 - x2) * h * slope[k + 1]
}

/// `H(psi)` by 4-point Gauss-Legendre quadrature on every step of the orbit's grid, with
/// `Z_V` and the signal at `t + psi` from their cubic Hermite interpolants (values and
/// slopes at the grid points): fourth order in the grid's steps.
pub fn quadrature(grid: &Grid, signal: Signal, psi: f64) -> f64 {
    const NODES: [(f64, f64); 4] = [
        (0.069_431_844_202_973_71, 0.173_927_422_568_726_93),
        (0.330_009_478_207_571_87, 0.326_072_577_431_273_07),
        (0.669_990_521_792_428_1, 0.326_072_577_431_273_07),
        (0.930_568_155_797_026_3, 0.173_927_422_568_726_93),
    ];
    let t = &grid.times;
    let period = grid.period;
    let data = match signal {
        Signal::Strain => &grid.strain,
        Signal::Voltage | Signal::Diffusive => &grid.voltage,
    };
    let own = matches!(signal, Signal::Diffusive);
    let shift = psi.rem_euclid(period);
    // The step holding t + shift moves forwards with t: one pointer, wrapped once.
    let mut j = (t.partition_point(|&x| x <= shift).max(1) - 1).min(t.len() - 2);
    let mut sum = 0.0;
    for k in 0..t.len() - 1 {
        let h = t[k + 1] - t[k];
        for (x, w) in NODES {
            let tt = t[k] + x * h;
            let mut q = tt + shift;
            if q >= period {
                q -= period;
                if t[j] > q {
                    j = 0;
                }
            }
            while j + 2 < t.len() && t[j + 1] <= q {
                j += 1;
            }
            let g = hermite(t, data, j, (q - t[j]) / (t[j + 1] - t[j]))
                - if own { hermite(t, data, k, x) } else { 0.0 };
            sum += w * h * hermite(t, &grid.zv, k, x) * g;
        }
    }
    sum / period
}

/// The phase model of a chain's edges.
#[derive(Clone, Debug)]
pub struct PhaseModel {
    /// The single segment's period.
    pub period: f64,
    /// Segments.
    pub segments: usize,
    /// `(from, to, interaction, gain)` per edge, 0-based segments.
    edges: Vec<(usize, usize, usize, f64)>,
    /// The interaction functions the edges use.
    pub interactions: Vec<Interaction>,
}

/// RK4 steps (each a tenth of the local rate's time) a start may take to settle.
pub const SEARCH_STEPS: usize = 50_000;

/// What the search for locked states found.
#[derive(Clone, Debug, Serialize)]
pub struct Search {
    /// The locked states, most often reached first.
    pub states: Vec<LockedState>,
    /// Starts whose phases still drifted apart after [`SEARCH_STEPS`] steps (or whose
    /// end Newton's method did not polish): not in any basin. On the bundled chains
    /// these are mostly clusters (pairs locked among themselves) running at different
    /// rates, not slow approaches.
    pub unsettled: usize,
}

/// A phase-locked state of the model.
#[derive(Clone, Debug, Serialize)]
pub struct LockedState {
    /// Lag of segment i+1 behind segment i in periods, `[-0.5, 0.5)` (the convention of
    /// summary.json `phase_lags`: `(theta_i - theta_(i+1)) / T`).
    pub lags: Vec<f64>,
    /// The pattern word of the lags (as sweeps name it).
    pub pattern: String,
    /// `delta`: every phase runs at `1 + s delta`, so the period is `T / (1 + s delta)`.
    pub frequency_shift: f64,
    /// The period at scale 1 (`T / (1 + delta)`).
    pub period_at_scale_1: f64,
    /// The nontrivial eigenvalues of the phase equations at scale 1 (per time unit),
    /// largest real part first.
    pub eigenvalues: Vec<Complex>,
    /// Every nontrivial eigenvalue has a negative real part.
    pub stable: bool,
    /// How many of the starting phases the averaged equations carried here.
    pub basin: usize,
    /// `max |theta_i' - theta_1'|` at the state after Newton's method.
    pub residual: f64,
}

impl PhaseModel {
    /// The model of `edges` (none delayed) on `segments` identical units whose adjoint
    /// orbit is `orbit`.
    pub fn new(unit: &Reduced, orbit: &AdjointOrbit, segments: usize, edges: &[Edge]) -> Self {
        let grid = Grid::new(unit, orbit);
        let mut interactions: Vec<Interaction> = Vec::new();
        let mut out = Vec::with_capacity(edges.len());
        for e in edges {
            let k = match interactions
                .iter()
                .position(|h| h.signal == e.signal.name())
            {
                Some(k) => k,
                None => {
                    interactions.push(Interaction::new(&grid, e.signal));
                    interactions.len() - 1
                }
            };
            out.push((e.from - 1, e.to - 1, k, e.gain));
        }
        PhaseModel {
            period: *orbit.times.last().expect("a grid"),
            segments,
            edges: out,
            interactions,
        }
    }

    /// The interaction function of `signal`, when an edge uses it.
    pub fn interaction(&self, signal: Signal) -> Option<&Interaction> {
        self.interactions.iter().find(|h| h.signal == signal.name())
    }

    /// `theta_i' - 1` at scale 1, for phases `theta` (time units).
    pub fn rates(&self, theta: &[f64], out: &mut [f64]) {
        out.fill(0.0);
        for &(j, i, k, gain) in &self.edges {
            out[i] += gain * self.interactions[k].eval(theta[j] - theta[i]).0;
        }
    }

    /// `d rates_i / d theta_k` at scale 1.
    pub fn jacobian(&self, theta: &[f64]) -> DMatrix<f64> {
        let n = self.segments;
        let mut jac = DMatrix::zeros(n, n);
        for &(j, i, k, gain) in &self.edges {
            let d = gain * self.interactions[k].eval(theta[j] - theta[i]).1;
            jac[(i, j)] += d;
            jac[(i, i)] -= d;
        }
        jac
    }

    /// The largest rate of the phase equations, `sum |kappa| max |H'|` into one segment:
    /// the time scale the searches integrate on.
    fn rate_scale(&self) -> f64 {
        let slope: Vec<f64> = self
            .interactions
            .iter()
            .map(|h| h.table.iter().map(|p| p.1.abs()).fold(0.0, f64::max))
            .collect();
        let mut into = vec![0.0; self.segments];
        for &(_, i, k, gain) in &self.edges {
            into[i] += gain.abs() * slope[k];
        }
        into.into_iter().fold(f64::MIN_POSITIVE, f64::max)
    }

    /// The locked states the averaged equations reach from `starts` quasi-random phase
    /// vectors (and from the synchronous and the alternating state), each polished by
    /// Newton's method, with their stability. Starts whose phases still drift after
    /// [`SEARCH_STEPS`] steps are counted as unsettled.
    pub fn locked_states(&self, starts: usize) -> Search {
        let n = self.segments;
        let t = self.period;
        let rate = self.rate_scale();
        let dt = 0.1 / rate;
        let mut initial: Vec<Vec<f64>> = vec![
            vec![0.0; n],
            (0..n).map(|i| 0.5 * t * (i % 2) as f64).collect(),
        ];
        // The R_d low-discrepancy sequence in n - 1 dimensions (theta_1 = 0).
        let d = n.saturating_sub(1).max(1);
        let mut g = 2.0f64;
        for _ in 0..50 {
            g = (1.0 + g).powf(1.0 / (d as f64 + 1.0));
        }
        let alpha: Vec<f64> = (1..=d).map(|j| g.powi(-(j as i32)).fract()).collect();
        for k in 1..=starts {
            let mut th = vec![0.0; n];
            for i in 1..n {
                th[i] = t * (0.5 + k as f64 * alpha[i - 1]).fract();
            }
            initial.push(th);
        }
        // Each start on its own (in parallel), merged in the starts' order.
        let reached: Vec<Option<LockedState>> = initial
            .into_par_iter()
            .map(|start| {
                let mut rates = vec![0.0; n];
                let mut th = start;
                // RK4 on the averaged equations until the phases stop moving apart.
                for step in 0..SEARCH_STEPS {
                    // A tenth of the local rate's time (the largest row sum of the
                    // Jacobian), at most a hundredth of a period's drift, at most 1000
                    // times the global step.
                    let local = self
                        .jacobian(&th)
                        .row_iter()
                        .map(|r| r.abs().sum())
                        .fold(0.0, f64::max);
                    self.rates(&th, &mut rates);
                    let drift = rates
                        .iter()
                        .map(|r| (r - rates[0]).abs())
                        .fold(0.0, f64::max);
                    let h = (0.1 / local.max(1e-3 * rate))
                        .min(0.01 * t / drift.max(f64::MIN_POSITIVE))
                        .min(1000.0 * dt);
                    th = rk4(self, &th, h);
                    if step % 100 == 99 {
                        self.rates(&th, &mut rates);
                        let spread = rates
                            .iter()
                            .map(|r| (r - rates[0]).abs())
                            .fold(0.0, f64::max);
                        if spread < 1e-7 * rate * t {
                            return self.newton(&th).map(|th| self.state_at(&th));
                        }
                        let first = th[0];
                        th.iter_mut().for_each(|x| *x -= first);
                    }
                }
                None
            })
            .collect();
        let mut found: Vec<LockedState> = Vec::new();
        let mut unsettled = 0;
        for state in reached {
            let Some(state) = state else {
                unsettled += 1;
                continue;
            };
            match found
                .iter_mut()
                .find(|s| lag_distance(&s.lags, &state.lags) < 1e-6)
            {
                Some(s) => s.basin += 1,
                None => found.push(state),
            }
        }
        found.sort_by_key(|s| std::cmp::Reverse(s.basin));
        Search {
            states: found,
            unsettled,
        }
    }

    /// Newton's method on `theta_i' = theta_1'` (`theta_1` held), from `theta`.
    fn newton(&self, theta: &[f64]) -> Option<Vec<f64>> {
        let n = self.segments;
        let mut th = theta.to_vec();
        let first = th[0];
        th.iter_mut().for_each(|x| *x -= first);
        if n == 1 {
            return Some(th);
        }
        let scale = self.rate_scale() * self.period;
        let mut r = vec![0.0; n];
        for _ in 0..30 {
            self.rates(&th, &mut r);
            let f = nalgebra::DVector::from_fn(n - 1, |i, _| r[i + 1] - r[0]);
            if f.amax() < 1e-13 * scale {
                return Some(th);
            }
            let j = self.jacobian(&th);
            let jf = DMatrix::from_fn(n - 1, n - 1, |i, k| j[(i + 1, k + 1)] - j[(0, k + 1)]);
            let dx = jf.lu().solve(&f)?;
            for i in 1..n {
                th[i] -= dx[i - 1];
            }
        }
        self.rates(&th, &mut r);
        let worst = r.iter().map(|x| (x - r[0]).abs()).fold(0.0, f64::max);
        (worst < 1e-9 * scale).then_some(th)
    }

    /// The locked state at phases `theta` (a zero of the phase differences' equations).
    fn state_at(&self, theta: &[f64]) -> LockedState {
        let n = self.segments;
        let t = self.period;
        let mut r = vec![0.0; n];
        self.rates(theta, &mut r);
        let residual = r.iter().map(|x| (x - r[0]).abs()).fold(0.0, f64::max);
        let delta = r.iter().sum::<f64>() / n as f64;
        let lags: Vec<f64> = (1..n)
            .map(|i| crate::analysis::wrap_half((theta[i - 1] - theta[i]) / t))
            .collect();
        let mut eig: Vec<nalgebra::Complex<f64>> = self
            .jacobian(theta)
            .complex_eigenvalues()
            .iter()
            .copied()
            .collect();
        // The translation mode (every phase moved alike) has eigenvalue 0.
        if let Some(k) = eig
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.norm().total_cmp(&b.1.norm()))
            .map(|(k, _)| k)
        {
            eig.remove(k);
        }
        let floor = 1e-9 * self.rate_scale();
        let stable = eig.iter().all(|e| e.re < -floor);
        let eigenvalues = super::sorted_by(eig, |c| c.re);
        LockedState {
            pattern: crate::sweep::lag_pattern(lags.iter().map(|&l| Some(l))),
            lags,
            frequency_shift: delta,
            period_at_scale_1: t / (1.0 + delta),
            eigenvalues,
            stable,
            basin: 1,
            residual,
        }
    }
}

/// One classical Runge-Kutta step of the averaged phase equations.
fn rk4(m: &PhaseModel, th: &[f64], dt: f64) -> Vec<f64> {
    let n = th.len();
    let mut k = [vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]];
    let shifted =
        |k: &[f64], c: f64| -> Vec<f64> { th.iter().zip(k).map(|(x, d)| x + c * dt * d).collect() };
    m.rates(th, &mut k[0]);
    let y = shifted(&k[0], 0.5);
    m.rates(&y, &mut k[1]);
    let y = shifted(&k[1], 0.5);
    m.rates(&y, &mut k[2]);
    let y = shifted(&k[2], 1.0);
    m.rates(&y, &mut k[3]);
    (0..n)
        .map(|i| th[i] + dt / 6.0 * (k[0][i] + 2.0 * k[1][i] + 2.0 * k[2][i] + k[3][i]))
        .collect()
}

/// The largest circular distance (in periods) between two lag vectors.
pub fn lag_distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| crate::analysis::wrap_half(x - y).abs())
        .fold(0.0, f64::max)
}

/// What one simulation shows over its last quarter.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Measured {
    /// Segment 1's mean period.
    pub period: Option<f64>,
    /// Lags of segment i+1 behind segment i (periods, `[-0.5, 0.5)`).
    pub lags: Vec<Option<f64>>,
    /// Every segment has segment 1's period within 1e-3.
    pub locked: bool,
    /// The pattern word (`unlocked`, `not oscillating`, or the lags' word).
    pub pattern: String,
    /// The nearest stable locked state of the model (index into `locked_states`).
    pub nearest_state: Option<usize>,
    /// Its largest lag difference (periods).
    pub lag_error: Option<f64>,
    /// The model's period for that state at this scale, `T / (1 + s delta)`.
    pub predicted_period: Option<f64>,
    /// `(period - predicted) / predicted`.
    pub period_error: Option<f64>,
    /// Whether this system was simulated (`--systems`).
    pub simulated: bool,
    /// The simulation reached `t_end`.
    pub complete: bool,
    /// Why not, when it did not.
    pub reason: Option<String>,
}

/// One scale of the comparison.
#[derive(Clone, Debug, Serialize)]
pub struct Comparison {
    /// The edges' common scale.
    pub scale: f64,
    /// Segments coupled by the edges alone (the model's own system).
    pub isolated: Measured,
    /// The topology's chain (shared masses and the edges).
    pub chain: Measured,
}

/// Segments that do not share masses: `N` copies of the single segment in relative
/// coordinates (`S, v_0, v_1, V` each), coupled by the edges alone (scaled by `scale`).
/// The system the phase model describes.
#[derive(Clone, Debug)]
pub struct Isolated {
    unit: Reduced,
    segments: usize,
    edges: Vec<Edge>,
    scale: f64,
}

/// The state size of one isolated segment.
pub const UNIT: usize = 4;

impl Isolated {
    /// `segments` copies of `unit` (one segment, no edges) coupled by `edges` times
    /// `scale`.
    pub fn new(unit: Reduced, segments: usize, edges: &[Edge], scale: f64) -> Self {
        Isolated {
            unit,
            segments,
            edges: edges.to_vec(),
            scale,
        }
    }

    /// Index of `V_i` (1-based `i`).
    pub fn voltage(&self, i: usize) -> usize {
        UNIT * (i - 1) + self.unit.voltage(1)
    }

    /// The start of segment `i` (1-based) at rest with voltage `v0`, every segment.
    pub fn initial_state(&self, v0: &[f64]) -> Vec<f64> {
        let mut y = vec![0.0; UNIT * self.segments];
        for (i, v) in v0.iter().enumerate() {
            y[self.voltage(i + 1)] = *v;
        }
        y
    }

    fn signal(&self, y: &[f64], e: &Edge) -> f64 {
        let from = UNIT * (e.from - 1);
        match e.signal {
            Signal::Strain => y[from + self.unit.strain(1)],
            Signal::Voltage => y[self.voltage(e.from)],
            Signal::Diffusive => y[self.voltage(e.from)] - y[self.voltage(e.to)],
        }
    }
}

struct Offset<'a, J> {
    inner: &'a mut J,
    at: usize,
}

impl<J: JacobianWriter> JacobianWriter for Offset<'_, J> {
    fn add(&mut self, row: usize, col: usize, value: f64) {
        self.inner.add(self.at + row, self.at + col, value);
    }
}

impl OdeSystem for Isolated {
    fn dim(&self) -> usize {
        UNIT * self.segments
    }

    fn rhs(&self, y: &[f64], dy: &mut [f64]) {
        for i in 0..self.segments {
            let r = UNIT * i..UNIT * (i + 1);
            self.unit.rhs(&y[r.clone()], &mut dy[r]);
        }
        for e in &self.edges {
            dy[self.voltage(e.to)] += self.scale * e.gain * self.signal(y, e);
        }
    }

    fn jacobian<J: JacobianWriter>(&self, y: &[f64], jac: &mut J) {
        for i in 0..self.segments {
            let at = UNIT * i;
            let mut w = Offset { inner: jac, at };
            self.unit.jacobian(&y[at..at + UNIT], &mut w);
        }
        for e in &self.edges {
            let k = self.scale * e.gain;
            let row = self.voltage(e.to);
            match e.signal {
                Signal::Strain => jac.add(row, UNIT * (e.from - 1) + self.unit.strain(1), k),
                Signal::Voltage => jac.add(row, self.voltage(e.from), k),
                Signal::Diffusive => {
                    jac.add(row, self.voltage(e.from), k);
                    jac.add(row, row, -k);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use std::sync::OnceLock;

    use segment::model::{Edge, Signal};
    use segment::solver::jacobian_and_fd;

    use super::*;
    use crate::dynamics::orbits::{self, Tolerance};
    use crate::dynamics::{phase, Family};

    const SINGLE: &str = "name = \"single\"\nsegments = 1\n[time]\nt_end = 10.0\n\
                          [[segment]]\nid = 1\nv0 = 2.0\n";

    fn tol(rtol: f64) -> Tolerance {
        Tolerance {
            rtol,
            atol: 1e-5 * rtol,
        }
    }

    fn family() -> Family {
        let t = crate::topology::parse(SINGLE, "single.toml").unwrap();
        Family::new(t, "edges.scale").unwrap()
    }

    /// The paper's segment: its reduced system's topology and its adjoint orbit.
    fn orbit_at(rtol: f64) -> AdjointOrbit {
        let f = family();
        let (z0, period) = orbits::orbit_at(&f, 1.0, 20_000.0, tol(rtol)).unwrap();
        let sys = f.system_at(1.0).unwrap();
        phase::adjoint_orbit(&sys, &z0, period, tol(rtol)).unwrap()
    }

    fn paper() -> &'static (AdjointOrbit, Grid) {
        static CELL: OnceLock<(AdjointOrbit, Grid)> = OnceLock::new();
        CELL.get_or_init(|| {
            let o = orbit_at(1e-9);
            let g = Grid::new(&family().system_at(1.0).unwrap(), &o);
            (o, g)
        })
    }

    fn edge(from: usize, to: usize, signal: Signal, gain: f64) -> Edge {
        Edge::new(from, to, signal, gain)
    }

    fn largest(v: &[f64]) -> f64 {
        v.iter().map(|x| x.abs()).fold(0.0, f64::max)
    }

    /// The orbit is symmetric, `(V, s, v_s)(t + T/2) = -(V, s, v_s)(t)`, and so is `Z`:
    /// the interaction functions of strain and voltage change sign half a period on, the
    /// diffusive one vanishes at 0 and is the voltage one less its value there.
    #[test]
    fn interaction_functions_have_the_orbit_symmetry() {
        let (_, grid) = paper();
        let s = Interaction::new(grid, Signal::Strain).samples;
        let v = Interaction::new(grid, Signal::Voltage).samples;
        let d = Interaction::new(grid, Signal::Diffusive).samples;
        let half = SAMPLES / 2;
        for h in [&s, &v] {
            let scale = largest(h);
            assert!(scale > 0.0);
            for k in 0..half {
                assert!(
                    (h[k] + h[k + half]).abs() < 1e-3 * scale,
                    "k {k}: {} vs {}",
                    h[k],
                    h[k + half]
                );
            }
        }
        assert!(d[0].abs() < 1e-12 * largest(&v), "{}", d[0]);
        for k in 0..SAMPLES {
            assert!((d[k] - (v[k] - v[0])).abs() < 1e-12 * largest(&v));
        }
    }

    /// Between the samples, the interpolant gives the quadrature's values to 2e-4 of the
    /// largest (the 2.5e-4 the orbit's tolerance leaves at rtol 1e-10), and its
    /// slope is the quadrature's central difference (to 2e-2 of the largest slope: the
    /// strain signal's function bends sharply near 0 and T / 2), wherever it is smooth on
    /// the samples' scale. The voltage signal's function nearly jumps (the adjoint's
    /// voltage component spikes at the fold, where the voltage is about to jump): there
    /// the interpolant stays within the neighbouring samples' range, widened by the
    /// local overshoot of a cubic.
    #[test]
    fn the_interpolant_matches_the_quadrature_between_samples() {
        let (_, grid) = paper();
        let mut smooth_checked = 0;
        let mut jumps = 0;
        for signal in [Signal::Strain, Signal::Voltage] {
            let h = Interaction::new(grid, signal);
            let s = &h.samples;
            let range = s.iter().copied().fold(f64::MIN, f64::max)
                - s.iter().copied().fold(f64::MAX, f64::min);
            let scale = largest(s);
            let slope = h.table.iter().map(|p| p.1.abs()).fold(0.0, f64::max);
            for k in (3..SAMPLES - 3)
                .step_by(37)
                .chain([SAMPLES / 2 - 1, SAMPLES / 2])
            {
                let psi = grid.period * (k as f64 + 0.37) / SAMPLES as f64;
                let (value, d) = h.eval(psi);
                let direct = quadrature(grid, signal, psi);
                let local = (k - 2..=k + 3).map(|j| s[j]);
                let (lo, hi) = local
                    .clone()
                    .fold((f64::MAX, f64::MIN), |(a, b), x| (a.min(x), b.max(x)));
                if hi - lo > 0.05 * range {
                    jumps += 1;
                    let pad = 0.25 * (hi - lo);
                    assert!(
                        value >= lo - pad && value <= hi + pad,
                        "{signal:?} psi {psi}: {value} outside [{lo}, {hi}]"
                    );
                    continue;
                }
                smooth_checked += 1;
                assert!(
                    (value - direct).abs() < 2e-4 * scale,
                    "{signal:?} psi {psi}: interpolant {value}, quadrature {direct}"
                );
                let e = 1e-4;
                let fd = (quadrature(grid, signal, psi + e) - quadrature(grid, signal, psi - e))
                    / (2.0 * e);
                assert!(
                    (d - fd).abs() < 2e-2 * slope,
                    "{signal:?} psi {psi}: interpolant slope {d}, difference {fd}"
                );
            }
        }
        assert!(
            smooth_checked >= 40,
            "{smooth_checked} smooth points checked"
        );
        assert!(
            jumps >= 1,
            "the voltage signal's near-jump at psi = T/2 was not met"
        );
    }

    /// The interaction function converges as the orbit's tolerance is refined: 1e-9 is
    /// within 5e-3 of 1e-10 (relative to the largest value), ten times closer than 1e-8.
    #[test]
    fn the_interaction_function_converges_with_the_orbit_tolerance() {
        let unit = family().system_at(1.0).unwrap();
        let h = |rtol: f64| {
            let o = orbit_at(rtol);
            Interaction::new(&Grid::new(&unit, &o), Signal::Strain).samples
        };
        let (coarse, fine) = (
            h(1e-8),
            &Interaction::new(&paper().1, Signal::Strain).samples,
        );
        let finest = h(1e-10);
        let gap = |a: &[f64]| {
            a.iter()
                .zip(&finest)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max)
                / largest(&finest)
        };
        let (g8, g9) = (gap(&coarse), gap(fine));
        assert!(g9 < 5e-3, "1e-9 against 1e-10: {g9}");
        assert!(g8 > 10.0 * g9, "1e-8: {g8}, 1e-9: {g9}");
    }

    fn chain_edges() -> Vec<Edge> {
        vec![
            edge(2, 1, Signal::Strain, -2e4),
            edge(1, 2, Signal::Strain, 2e4),
            edge(3, 2, Signal::Voltage, 300.0),
            edge(2, 3, Signal::Diffusive, 150.0),
            edge(1, 3, Signal::Strain, 5e3),
        ]
    }

    /// The phase equations' Jacobian is their derivative.
    #[test]
    fn the_phase_equations_jacobian_matches_finite_differences() {
        let (orbit, _) = paper();
        let unit = family().system_at(1.0).unwrap();
        let m = PhaseModel::new(&unit, orbit, 3, &chain_edges());
        let th = [0.3, 7.1, 19.4];
        let jac = m.jacobian(&th);
        let scale = jac.amax();
        for k in 0..3 {
            let e = 1e-5;
            let (mut a, mut b) = (th, th);
            a[k] += e;
            b[k] -= e;
            let (mut ra, mut rb) = ([0.0; 3], [0.0; 3]);
            m.rates(&a, &mut ra);
            m.rates(&b, &mut rb);
            for i in 0..3 {
                let fd = (ra[i] - rb[i]) / (2.0 * e);
                assert!(
                    (jac[(i, k)] - fd).abs() < 1e-4 * scale,
                    "d rate {i} / d theta {k}: {} vs {fd}",
                    jac[(i, k)]
                );
            }
        }
    }

    /// The isolated segments' Jacobian (every signal kind) is their derivative, and with
    /// no edges each block is the single segment.
    #[test]
    fn the_isolated_segments_jacobian_matches_finite_differences() {
        let unit = family().system_at(1.0).unwrap();
        let sys = Isolated::new(unit.clone(), 3, &chain_edges(), 0.7);
        let y: Vec<f64> = (0..12).map(|k| 0.1 * ((k * 7 % 5) as f64 - 2.0)).collect();
        let (a, fd) = jacobian_and_fd(&sys, &y);
        let scale = a.data.iter().map(|x| x.abs()).fold(0.0, f64::max);
        for (k, (x, f)) in a.data.iter().zip(&fd.data).enumerate() {
            assert!((x - f).abs() < 1e-6 * scale, "entry {k}: {x} vs {f}");
        }
        let free = Isolated::new(unit.clone(), 3, &[], 1.0);
        let mut dy = vec![0.0; 12];
        free.rhs(&y, &mut dy);
        for i in 0..3 {
            let one = unit.rhs_at(&y[UNIT * i..UNIT * (i + 1)]);
            assert_eq!(&dy[UNIT * i..UNIT * (i + 1)], one.as_slice());
        }
    }

    /// One edge 1 -> 2: the locked lag is where `kappa H(psi)` vanishes (segment 2 then
    /// runs at segment 1's rate), checked on the quadrature itself, and it is stable
    /// exactly when `kappa H'(psi) > 0` there.
    #[test]
    fn a_one_way_edge_locks_where_its_interaction_function_vanishes() {
        let (orbit, grid) = paper();
        let unit = family().system_at(1.0).unwrap();
        for gain in [2e4, -2e4] {
            let m = PhaseModel::new(&unit, orbit, 2, &[edge(1, 2, Signal::Strain, gain)]);
            let search = m.locked_states(16);
            assert_eq!(search.unsettled, 0);
            let states = search.states;
            let stable: Vec<&LockedState> = states.iter().filter(|s| s.stable).collect();
            assert_eq!(stable.len(), 1, "gain {gain}: {states:?}");
            let s = stable[0];
            assert_eq!(s.basin, 18, "every start reaches it: {states:?}");
            // theta_1 - theta_2 = lag T.
            let psi = s.lags[0] * grid.period;
            let h = quadrature(grid, Signal::Strain, psi);
            let e = 1e-4;
            let dh = (quadrature(grid, Signal::Strain, psi + e)
                - quadrature(grid, Signal::Strain, psi - e))
                / (2.0 * e);
            let scale = largest(&m.interactions[0].samples);
            assert!(h.abs() < 1e-5 * scale, "gain {gain}: H({psi}) = {h}");
            assert!(gain * dh > 0.0, "gain {gain}: H' = {dh}");
            assert!(s.frequency_shift.abs() < 1e-6, "{}", s.frequency_shift);
        }
    }
}
