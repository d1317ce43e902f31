//! The co-simulation scheme of docs/cosim.md with all segments in this process: at every
//! communication point `t_k` each segment publishes its boundary state, then each
//! integrates its own subsystem over `[t_k, t_(k+1)]` with its neighbours' values held
//! (Jacobi: every segment uses the step-`k` boundaries). The rounds are
//! `segment::exchange::in_process::InProcess`, driven by the same segment loop as the
//! segment processes of `crawler run`.

use std::time::Instant;

use segment::exchange::in_process::InProcess;
use segment::exchange::SegmentLoopError;
use segment::local::IntervalReport;
use segment::local::{SegmentSpec, MAX_SAMPLES};
use segment::overlap::{
    self, ChainSpec, Extrapolation, Overlap, OverlapConfig, OverlapError, Waveform,
};

use super::{Coupling, Reached, RunResult, Runner, SchemeCounters, Stop, SweepChange};
use crate::assemble::Assembler;
use crate::interrupt;
use crate::topology::{CosimScheme, Topology};

/// A topology the lockstep scheme cannot run (a configuration error).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LockstepCheckError {
    /// A communication step holds too many trajectory samples.
    #[error(
        "{file}: [time] h = {h} is too long for sample_every = {sample_every}: a communication step holds at most {most} trajectory samples (h <= {most} * sample_every)",
        most = MAX_SAMPLES - 1
    )]
    StepTooLong {
        /// The topology's file.
        file: String,
        /// Its communication step.
        h: f64,
        /// Its sampling interval.
        sample_every: f64,
    },
    /// The overlap scheme does not represent edge delays.
    #[error(
        "{file}: edge {edge}: delay = {delay}: the overlap scheme does not take edge delays; set [time] scheme = \"jacobi\" (delays of at least h) or use crawler simulate (the coupled solver takes any delay)"
    )]
    DelayNeedsJacobi {
        /// The topology's file.
        file: String,
        /// The edge (1-based, in file order).
        edge: usize,
        /// Its delay.
        delay: f64,
    },
    /// The Jacobi scheme reads a delayed signal from published values only.
    #[error(
        "{file}: edge {edge}: delay = {delay} is below the communication step h = {h}: the Jacobi scheme delivers a neighbour's signal at t - delay from what it published, which needs delay >= h (use a smaller h, or crawler simulate)"
    )]
    DelayBelowStep {
        /// The topology's file.
        file: String,
        /// The edge (1-based, in file order).
        edge: usize,
        /// Its delay.
        delay: f64,
        /// The communication step.
        h: f64,
    },
}

/// Whether a topology can run in the lockstep scheme.
pub fn check(topo: &Topology) -> Result<(), LockstepCheckError> {
    let per_step = (MAX_SAMPLES - 1) as f64;
    let t = topo.time();
    if t.h > per_step * t.sample_every {
        return Err(LockstepCheckError::StepTooLong {
            file: topo.source().clone(),
            h: t.h,
            sample_every: t.sample_every,
        });
    }
    let delayed = topo
        .edges()
        .iter()
        .enumerate()
        .filter(|(_, e)| e.delay > 0.0);
    for (k, e) in delayed {
        let file = topo.source().clone();
        let (edge, delay) = (k + 1, e.delay);
        if t.scheme == CosimScheme::Overlap {
            return Err(LockstepCheckError::DelayNeedsJacobi { file, edge, delay });
        }
        // A delay a rounding below h reads the newest point: fine.
        if delay < t.h * (1.0 - 1e-12) {
            return Err(LockstepCheckError::DelayBelowStep {
                file,
                edge,
                delay,
                h: t.h,
            });
        }
    }
    Ok(())
}

/// The spec of every segment of a topology (index `i - 1`).
pub fn specs(topo: &Topology) -> Vec<SegmentSpec> {
    let n = topo.segments();
    (1..=n)
        .map(|i| SegmentSpec {
            id: i,
            segments: n,
            params: topo.params()[i - 1],
            ahead_params: (i < n).then(|| topo.params()[i]),
            edges_in: topo.edges().iter().filter(|e| e.to == i).copied().collect(),
            stimuli: topo
                .stimuli()
                .iter()
                .filter(|s| s.segment == i)
                .copied()
                .collect(),
            v0: topo.v0()[i - 1],
            t_end: topo.time().t_end,
            h: topo.time().h,
            sample_every: topo.time().sample_every,
            rtol: topo.solver().rtol,
            atol: topo.solver().atol,
            method: topo.solver().method,
            hold: topo.time().hold,
            faults: topo
                .faults()
                .iter()
                .filter(|f| {
                    f.segment == i
                        || f.segment == i + 1
                        || topo
                            .edges()
                            .iter()
                            .any(|e| e.to == i && e.from == f.segment)
                })
                .copied()
                .collect(),
        })
        .collect()
}

/// Run the co-simulation in this process: the scheme of `[time] scheme` (`jacobi`, or
/// `overlap`: [`simulate_overlap`]).
pub fn simulate(topo: &Topology, keep_trajectory: bool) -> RunResult {
    if topo.time().scheme == CosimScheme::Overlap {
        return simulate_overlap(topo, keep_trajectory);
    }
    let start = Instant::now();
    let mut chain = InProcess::new(specs(topo));
    let steps = chain.segment(1).spec().steps();
    let mut asm = Assembler::new(
        topo.v0(),
        topo.time().t_end,
        topo.time().sample_every,
        keep_trajectory,
    );
    let mut stop = None;
    for _ in 0..steps {
        if let Some(signal) = interrupt::requested() {
            let t = chain.segment(1).spec().time_of(asm.completed_steps());
            stop = Some(Stop::Interrupted {
                signal,
                at: Reached::Time(crate::format::shown(t)),
            });
            break;
        }
        if let Err(e) = chain.round(|report| asm.push(report)) {
            let t = chain.segment(1).spec().time_of(asm.completed_steps());
            stop = Some(match e {
                SegmentLoopError::Step(source) => Stop::Step { t, source },
                SegmentLoopError::Port(e) => Stop::Exchange(e),
            });
            break;
        }
    }
    finish(
        topo,
        Runner::Lockstep,
        asm,
        stop,
        start.elapsed().as_secs_f64(),
    )
}

/// The run result of an assembled lockstep run (in-process or distributed).
pub fn finish(
    topo: &Topology,
    runner: Runner,
    asm: Assembler,
    stop: Option<Stop>,
    wall_seconds: f64,
) -> RunResult {
    let specs = specs(topo);
    let done = asm.completed_steps();
    let t = specs[0].time_of(done);
    let y0 = segment::model::Layout {
        segments: topo.segments(),
    }
    .initial_state(topo.v0());
    let state = asm.state(&y0);
    let stats = asm.stats();
    let (coupling, linear_solver) = match topo.time().scheme {
        CosimScheme::Jacobi => (
            jacobi_coupling(topo, &specs, &asm),
            "per segment: fixed-size LU (4 x 4; 6 x 6 for segment 1)".to_string(),
        ),
        CosimScheme::Overlap => (
            overlap_coupling(topo, &asm),
            format!(
                "per segment: dense LU of its sub-chain (own segment and {} ghost(s) per side)",
                topo.time().overlap.ghosts
            ),
        ),
    };
    RunResult {
        runner,
        linear_solver,
        record: asm.finish(t),
        t,
        state,
        stats,
        wall_seconds,
        stop,
        coupling: Some(coupling),
    }
}

/// The Jacobi scheme's exchange: one boundary message per step and source.
fn jacobi_coupling(topo: &Topology, specs: &[SegmentSpec], asm: &Assembler) -> Coupling {
    let reported = asm.reported_steps();
    let message_bytes = std::mem::size_of::<segment::local::Boundary>() as u64;
    let messages: u64 = specs
        .iter()
        .zip(&reported)
        .map(|(s, &k)| k * s.sources().len() as u64)
        .sum();
    Coupling {
        scheme: "jacobi",
        rounds: reported.iter().copied().max().unwrap_or(0),
        messages,
        bytes: messages * message_bytes,
        message_bytes,
        counters: SchemeCounters::Jacobi {
            hold: topo.time().hold,
            h: topo.time().h,
        },
    }
}

/// The overlap scheme's exchange, from what every segment's last report says it published:
/// each waveform goes to every segment that takes it ([`overlap_receivers`]).
fn overlap_coupling(topo: &Topology, asm: &Assembler) -> Coupling {
    let o = topo.time().overlap;
    let waves = asm.wave_counters();
    let receivers = overlap_receivers(&chain_spec(topo), &overlap_config(topo));
    let (mut messages, mut bytes, mut nodes, mut published) = (0, 0, 0, 0);
    for (w, to) in waves.iter().zip(&receivers) {
        let to = to.len() as u64;
        messages += to * w.published;
        bytes += to * w.bytes;
        nodes += w.nodes;
        published += w.published;
    }
    let rounds = waves.iter().map(|w| w.published).max().unwrap_or(0);
    Coupling {
        scheme: "overlap",
        rounds,
        messages,
        bytes,
        message_bytes: waves.iter().map(|w| w.largest).max().unwrap_or(0),
        counters: SchemeCounters::Overlap {
            window: o.window,
            sweeps: o.sweeps,
            ghosts: o.ghosts,
            windows: rounds / o.sweeps as u64,
            mean_nodes: nodes as f64 / published.max(1) as f64,
            relaxed: waves.iter().map(|w| w.relaxed).sum(),
            largest_sweep_change: asm.worst_sweep_change().map(|(change, step, segment)| {
                SweepChange {
                    change,
                    segment,
                    t: window_start(topo, step),
                }
            }),
        },
    }
}

/// The start of the window that holds report step `step` (steps of `h`) of the overlap
/// scheme, as the scheme computes it.
fn window_start(topo: &Topology, step: u64) -> f64 {
    let o = overlap_config(topo);
    (step / o.reports as u64) as f64 * o.window
}

/// The overlap scheme with `accept_tol`: the stop for `report` if its window's last sweep
/// changed its waveform by more than that (the same error the in-process scheme stops
/// with), else `None`.
pub fn not_converged(topo: &Topology, report: &IntervalReport) -> Option<Stop> {
    let tol = topo.time().overlap.accept_tol?;
    (topo.time().scheme == CosimScheme::Overlap && report.sweep_change > tol).then(|| {
        Stop::Overlap(OverlapError::NotConverged {
            segment: report.segment as usize,
            t: window_start(topo, report.step),
            change: report.sweep_change,
            tol,
        })
    })
}

/// The segments that take segment `i`'s waveforms (index `i - 1`), in ascending order.
pub fn overlap_receivers(spec: &ChainSpec, cfg: &OverlapConfig) -> Vec<Vec<u32>> {
    receivers(spec.params.len(), |i| overlap::sources_of(spec, cfg, i))
}

/// The segments that take segment `j`'s messages (index `j - 1`), in ascending order, when
/// segment `i` of `n` takes those of `sources(i)`.
pub fn receivers(n: usize, sources: impl Fn(usize) -> Vec<usize>) -> Vec<Vec<u32>> {
    let mut r = vec![Vec::new(); n];
    for i in 1..=n {
        for j in sources(i) {
            r[j - 1].push(i as u32);
        }
    }
    r
}

/// What the overlap scheme needs of a topology: every segment's parameters, the edges and
/// stimuli, the initial voltages, the times and the local solver's settings.
pub fn chain_spec(topo: &Topology) -> ChainSpec {
    let t = topo.time();
    ChainSpec {
        params: topo.params().clone(),
        edges: topo.edges().clone(),
        stimuli: topo.stimuli().clone(),
        faults: topo.faults().clone(),
        v0: topo.v0().clone(),
        t_end: t.t_end,
        sample_every: t.sample_every,
        rtol: topo.solver().rtol,
        atol: topo.solver().atol,
        method: topo.solver().method,
    }
}

/// The overlap scheme's settings of a topology (docs/overlap.md): windows of `window`,
/// `sweeps` rounds each, `ghosts` ghost segments per side, adaptive waveforms
/// (`waveform_tol`, at most `waveform_nodes` nodes), the first sweep continuing the
/// previous window's waveforms (cubic for positions, tangent for velocities and voltages),
/// telemetry reports of `h`.
pub fn overlap_config(topo: &Topology) -> OverlapConfig {
    let t = topo.time();
    let o = t.overlap;
    OverlapConfig {
        window: o.window,
        sweeps: o.sweeps,
        residual_tol: None,
        max_sweeps: o.sweeps,
        accept_tol: o.accept_tol,
        overlap: o.ghosts,
        waveform: Waveform::Adaptive {
            tol: o.waveform_tol,
            max_nodes: o.waveform_nodes,
        },
        extrapolation: Extrapolation::Mixed,
        reports: (o.window / t.h).round().max(1.0) as usize,
    }
}

thread_local! {
    /// Set while [`on_this_thread`] runs.
    static ONE_THREAD: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Run `f` with the overlap scheme's windows on the calling thread alone: a sweep's
/// points already keep every thread of the pool busy, and the scheme's own threads would
/// wait for cores there.
pub fn on_this_thread<R>(f: impl FnOnce() -> R) -> R {
    struct Restore(bool);
    impl Drop for Restore {
        fn drop(&mut self) {
            ONE_THREAD.set(self.0);
        }
    }
    let _restore = Restore(ONE_THREAD.replace(true));
    f()
}

/// The overlapping waveform relaxation of docs/overlap.md in this process (`[time] scheme
/// = "overlap"`, [`overlap_config`]), its windows on as many threads as the
/// current rayon pool has (`Overlap::run_windows`). Its telemetry (reports of `h`) goes to the same
/// [`Assembler`] as the Jacobi scheme's, and [`finish`] reads the exchange counters off it,
/// as for a distributed run.
pub fn simulate_overlap(topo: &Topology, keep_trajectory: bool) -> RunResult {
    let start = Instant::now();
    let t = topo.time();
    let mut asm = Assembler::new(topo.v0(), t.t_end, t.sample_every, keep_trajectory);
    let mut stop = None;
    match Overlap::new(chain_spec(topo), overlap_config(topo)) {
        Err(e) => stop = Some(Stop::Overlap(e)),
        Ok(mut run) => {
            // The windows on as many threads as the pool this runs in has (the `--jobs`
            // of simulate), unless a sweep's points keep them busy: same bits.
            run.set_parallel(rayon::current_num_threads() > 1 && !ONE_THREAD.get());
            let mut interrupted = None;
            let proceed = |_| {
                interrupted = interrupt::requested();
                interrupted.is_none()
            };
            if let Err(e) = run.run_windows(proceed, |r| asm.push(r)) {
                stop = Some(Stop::Overlap(e));
            } else if let Some(signal) = interrupted {
                stop = Some(Stop::Interrupted {
                    signal,
                    at: Reached::Time(crate::format::shown(run.time_of(run.windows_done()))),
                });
            }
        }
    }
    finish(
        topo,
        Runner::Lockstep,
        asm,
        stop,
        start.elapsed().as_secs_f64(),
    )
}
