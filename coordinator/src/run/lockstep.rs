//! The co-simulation scheme of docs/cosim.md with all segments in this process: at every
//! communication point `t_k` each segment publishes its boundary state, then each
//! integrates its own subsystem over `[t_k, t_(k+1)]` with its neighbours' values held
//! (Jacobi: every segment uses the step-`k` boundaries). The rounds are
//! `segment::exchange::in_process::InProcess`, driven by the same segment loop as the
//! segment processes of `crawler run`.

use std::time::Instant;

use segment::exchange::in_process::InProcess;
use segment::exchange::SegmentLoopError;
use segment::local::{SegmentSpec, MAX_SAMPLES};

use super::{Coupling, Reached, RunResult, Runner, Stop};
use crate::assemble::Assembler;
use crate::interrupt;
use crate::topology::Topology;

/// A topology the lockstep scheme cannot run (a configuration error).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "{file}: [time] h = {h} is too long for sample_every = {sample_every}: a communication step holds at most {most} trajectory samples (h <= {most} * sample_every)",
    most = MAX_SAMPLES - 1
)]
pub struct LockstepCheckError {
    /// The topology's file.
    pub file: String,
    /// Its communication step.
    pub h: f64,
    /// Its sampling interval.
    pub sample_every: f64,
}

/// Whether a topology can run in the lockstep scheme.
pub fn check(topo: &Topology) -> Result<(), LockstepCheckError> {
    let per_step = (MAX_SAMPLES - 1) as f64;
    if topo.time().h > per_step * topo.time().sample_every {
        return Err(LockstepCheckError {
            file: topo.source().clone(),
            h: topo.time().h,
            sample_every: topo.time().sample_every,
        });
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
        })
        .collect()
}

/// Run the lockstep scheme in this process.
pub fn simulate(topo: &Topology, keep_trajectory: bool) -> RunResult {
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
    let reported = asm.reported_steps();
    let message_bytes = std::mem::size_of::<segment::local::Boundary>() as u64;
    let messages: u64 = specs
        .iter()
        .zip(&reported)
        .map(|(s, &k)| k * s.sources().len() as u64)
        .sum();
    let coupling = Coupling {
        scheme: "jacobi",
        hold: topo.time().hold,
        h: topo.time().h,
        rounds: reported.iter().copied().max().unwrap_or(0),
        messages,
        bytes: messages * message_bytes,
        message_bytes,
    };
    RunResult {
        runner,
        linear_solver: "per segment: fixed-size LU (4 x 4; 6 x 6 for segment 1)".into(),
        record: asm.finish(t),
        t,
        state,
        stats,
        wall_seconds,
        stop,
        coupling: Some(coupling),
    }
}
