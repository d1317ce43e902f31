//! The fully coupled chain ODE of docs/model.md section 2, integrated by one adaptive
//! Rosenbrock solver with the analytic Jacobian. External stimuli are piecewise constant:
//! the integration is split at every pulse edge, so no step straddles one.
//!
//! Delayed edges (docs/model.md section 7) make it a delay equation: the delayed inputs
//! are read from the continuous output of the steps taken ([`History`]), the steps are
//! kept at most the smallest delay so that only finished steps are read, and the pieces
//! also end at the first multiples of every delay, where the history's derivatives jump.

use std::cell::RefCell;
use std::time::Instant;

use segment::model::{Chain, Delayed, Fault, Health, Stimulus};
use segment::solver::{
    BandedLu, DenseLu, DenseStep, FixedLu, Flow, History, LinearSolver, OdeSystem, Options, Rodas,
};

use super::{Reached, RunResult, Runner, Stop};
use crate::analysis::Recorder;
use crate::interrupt;
use crate::topology::Topology;

/// The chain ODE of a topology (parameters and edges; currents start at zero).
pub fn chain_of(topo: &Topology) -> Chain {
    Chain::new(topo.params().clone(), topo.edges().clone())
}

/// The solver options of a topology (with delays: steps at most the smallest delay).
pub fn options_of(topo: &Topology) -> Options {
    let mut opts = Options {
        rtol: topo.solver().rtol,
        atol: topo.solver().atol,
        method: topo.solver().method.tableau(),
        ..Options::default()
    };
    if let Some(smallest) = smallest_delay(topo) {
        // A step clipped to a piece's end may exceed h_max by 0.01 %.
        opts.h_max = opts.h_max.min(smallest / 1.0001);
    }
    opts
}

/// The smallest positive edge delay of a topology.
pub fn smallest_delay(topo: &Topology) -> Option<f64> {
    topo.edges()
        .iter()
        .map(|e| e.delay)
        .filter(|&d| d > 0.0)
        .min_by(f64::total_cmp)
}

/// How many multiples of each delay end a piece: the history is constant before 0, so its
/// derivatives jump at 0 and the solution's at `delay`, `2 delay`, ..., each one order
/// smoother than the last.
const DELAY_MULTIPLES: u32 = 3;

/// Add the first [`DELAY_MULTIPLES`] multiples of every edge delay inside `(0, t_end)` to
/// the sorted piece ends `ends`.
fn cut_at_delays(topo: &Topology, t_end: f64, ends: &mut Vec<f64>) {
    for e in topo.edges().iter().filter(|e| e.delay > 0.0) {
        for m in 1..=DELAY_MULTIPLES {
            let at = f64::from(m) * e.delay;
            if at < t_end {
                ends.push(at);
            }
        }
    }
    ends.sort_by(f64::total_cmp);
    ends.dedup();
}

/// The times in `(0, t_end)` at which some stimulus switches on or off, sorted, unique,
/// followed by `t_end`.
pub fn piece_ends(stimuli: &[Stimulus], t_end: f64) -> Vec<f64> {
    let mut ends: Vec<f64> = stimuli
        .iter()
        .flat_map(|s| [s.start, s.end])
        .filter(|&t| t > 0.0 && t < t_end)
        .collect();
    ends.push(t_end);
    ends.sort_by(f64::total_cmp);
    ends.dedup();
    ends
}

/// The external current of every segment (index `i - 1`) on the piece containing `t`.
pub fn currents_at(stimuli: &[Stimulus], segments: usize, t: f64, out: &mut [f64]) {
    out[..segments].fill(0.0);
    for s in stimuli {
        if s.start <= t && t < s.end {
            out[s.segment - 1] += s.current;
        }
    }
}

/// Integrate a topology with the coupled solver. `keep_trajectory = false` records events
/// and metrics only (sweeps).
///
/// The linear algebra follows the Jacobian's structure: a fixed-size LU for one segment,
/// a banded LU while the coupling edges keep the band narrow, a dense LU when they do not
/// (see [`LinearAlgebra::choose`]; the choice is reported in the summary).
pub fn simulate(topo: &Topology, keep_trajectory: bool) -> RunResult {
    let chain = chain_of(topo);
    let algebra = LinearAlgebra::choose(&chain);
    simulate_using(topo, algebra, keep_trajectory)
}

/// [`simulate`] with a given factorisation (tests compare them).
pub fn simulate_using(topo: &Topology, algebra: LinearAlgebra, keep_trajectory: bool) -> RunResult {
    let chain = chain_of(topo);
    let n = chain.dim();
    match algebra {
        LinearAlgebra::Fixed5 => {
            simulate_with(topo, chain, FixedLu::<5>::default(), keep_trajectory)
        }
        LinearAlgebra::Banded { kl, ku } => {
            simulate_with(topo, chain, BandedLu::new(n, kl, ku), keep_trajectory)
        }
        LinearAlgebra::Dense => simulate_with(topo, chain, DenseLu::new(n), keep_trajectory),
    }
}

/// Which factorisation the coupled solver uses for a chain.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LinearAlgebra {
    /// One segment: a 5 x 5 LU on the stack.
    Fixed5,
    /// A banded LU with `kl` sub- and `ku` super-diagonals.
    Banded {
        /// Sub-diagonals.
        kl: usize,
        /// Super-diagonals.
        ku: usize,
    },
    /// A dense LU (edges between distant segments make the band too wide).
    Dense,
}

impl LinearAlgebra {
    /// The cheaper of banded (`n kl (2 kl + ku)` per factorisation) and dense (`n^3 / 3`)
    /// for the chain's Jacobian bandwidth.
    pub fn choose(chain: &Chain) -> Self {
        if chain.segments() == 1 {
            return LinearAlgebra::Fixed5;
        }
        let n = chain.dim();
        let (kl, ku) = chain.bandwidth();
        if 3 * kl * (2 * kl + ku) < n * n {
            LinearAlgebra::Banded { kl, ku }
        } else {
            LinearAlgebra::Dense
        }
    }
}

fn simulate_with<L: LinearSolver>(
    topo: &Topology,
    mut chain: Chain,
    lin: L,
    keep_trajectory: bool,
) -> RunResult {
    let layout = chain.layout();
    let mut y = layout.initial_state(topo.v0());
    let t_end = topo.time().t_end;
    let sample = keep_trajectory.then_some(topo.time().sample_every);
    let mut recorder = Recorder::new(&chain, &y, t_end, sample);
    let mut solver = Rodas::new(chain.dim(), options_of(topo), lin);
    let mut currents = vec![0.0; topo.segments()];
    let mut health = vec![Health::OK; topo.segments()];
    let mut t = 0.0;
    let mut stop = None;
    let start = Instant::now();
    let mut ends = piece_ends(topo.stimuli(), t_end);
    Fault::cut(topo.faults().iter(), 0.0, t_end, &mut ends);
    cut_at_delays(topo, t_end, &mut ends);
    let history = chain
        .delay_range()
        .map(|(_, longest)| RefCell::new(History::new(0.0, &y, longest)));
    for end in ends {
        let mid = 0.5 * (t + end);
        currents_at(topo.stimuli(), topo.segments(), mid, &mut currents);
        chain.set_currents(&currents);
        if !topo.faults().is_empty() {
            Fault::fill(topo.faults().iter(), mid, &mut health);
            chain.set_health(&health);
        }
        let mut observe = |step: &DenseStep<'_>| {
            recorder.on_step(step);
            match interrupt::requested() {
                None => Flow::Continue,
                Some(_) => Flow::Stop,
            }
        };
        let res = match &history {
            None => solver.integrate(&chain, &mut t, &mut y, end, observe),
            Some(history) => {
                let sys = Delayed {
                    chain: &chain,
                    history,
                };
                solver.integrate(&sys, &mut t, &mut y, end, |step| {
                    history.borrow_mut().push(step);
                    observe(step)
                })
            }
        };
        match res {
            Err(source) => {
                stop = Some(Stop::Solver { t, source });
                break;
            }
            Ok(Flow::Stop) => {
                let signal = interrupt::requested().expect("only an interrupt stops");
                stop = Some(Stop::Interrupted {
                    signal,
                    at: Reached::Time(t),
                });
                break;
            }
            Ok(Flow::Continue) => {}
        }
    }
    RunResult {
        runner: Runner::Coupled,
        linear_solver: solver.linear_solver().describe(),
        record: recorder.finish(),
        t,
        state: y,
        stats: solver.stats(),
        wall_seconds: start.elapsed().as_secs_f64(),
        stop,
        coupling: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pulse(segment: usize, start: f64, end: f64) -> Stimulus {
        Stimulus {
            segment,
            start,
            end,
            current: 1.0,
        }
    }

    #[test]
    fn pieces_end_at_every_pulse_edge_inside_the_run() {
        let s = [pulse(1, 0.0, 2.0), pulse(2, 1.5, 3.0), pulse(1, 5.0, 20.0)];
        assert_eq!(piece_ends(&s, 10.0), vec![1.5, 2.0, 3.0, 5.0, 10.0]);
        let mut c = [0.0; 2];
        currents_at(&s, 2, 1.75, &mut c);
        assert_eq!(c, [1.0, 1.0]);
        currents_at(&s, 2, 2.0, &mut c);
        assert_eq!(c, [0.0, 1.0], "windows are half-open");
    }
}
