//! The co-simulation scheme of MODEL.md section 3 with all segments in this process: at
//! every communication point `t_k` each segment publishes its boundary state, then each
//! integrates its own subsystem over `[t_k, t_(k+1)]` with its neighbours' values held
//! (Jacobi: every segment uses the step-`k` boundaries). The segments call the very same
//! `segment::local::LocalSegment::step` as the segment processes of `crawler run`.

use std::time::Instant;

use segment::local::{Boundary, IntervalReport, LocalSegment, SegmentSpec, MAX_SAMPLES};

use super::RunResult;
use crate::assemble::Assembler;
use crate::interrupt::{self, Signal};
use crate::topology::Topology;

/// Why a topology cannot run in the lockstep scheme (a configuration error), if it cannot.
pub fn check(topo: &Topology) -> Result<(), String> {
    let per_step = (MAX_SAMPLES - 1) as f64;
    if topo.time().h > per_step * topo.time().sample_every {
        return Err(format!(
            "{}: [time] h = {} is too long for sample_every = {}: a communication step holds at most {} trajectory samples (h <= {} * sample_every)",
            topo.source(),
            topo.time().h,
            topo.time().sample_every,
            MAX_SAMPLES - 1,
            MAX_SAMPLES - 1
        ));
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
            method: topo.solver().method.tableau().name.to_string(),
            hold: topo.time().hold,
        })
        .collect()
}

/// Run the lockstep scheme in this process.
pub fn simulate(topo: &Topology, keep_trajectory: bool) -> RunResult {
    let start = Instant::now();
    let mut segments: Vec<LocalSegment> = specs(topo).into_iter().map(LocalSegment::new).collect();
    let steps = segments[0].spec().steps();
    let mut asm = Assembler::new(
        topo.v0(),
        topo.time().t_end,
        topo.time().sample_every,
        keep_trajectory,
    );
    let mut bounds: Vec<Boundary> = segments.iter().map(LocalSegment::boundary).collect();
    let mut inputs: Vec<Boundary> = Vec::new();
    let mut report = IntervalReport::default();
    let mut failure = None;
    let mut interrupted = None;
    'run: for _ in 0..steps {
        if let Some(signal) = interrupt::requested() {
            let t = crate::output::shown(segments[0].spec().time_of(asm.completed_steps()));
            failure = Some(format!("{} at t = {t}", interrupt::stopped_by(signal)));
            interrupted = Some(signal);
            break 'run;
        }
        for seg in segments.iter_mut() {
            inputs.clear();
            inputs.extend(seg.sources().iter().map(|&j| bounds[j - 1]));
            let result = seg.step(&inputs, &mut report);
            asm.push(&report);
            if let Err(e) = result {
                failure = Some(format!("the lockstep run failed: {e}"));
                break 'run;
            }
        }
        for (b, seg) in bounds.iter_mut().zip(&segments) {
            *b = seg.boundary();
        }
    }
    finish(
        topo,
        "lockstep",
        asm,
        Stopped {
            failure,
            interrupted,
        },
        start.elapsed().as_secs_f64(),
    )
}

/// Why a lockstep run ended before `t_end` (both `None`: it completed).
#[derive(Clone, Debug, Default)]
pub struct Stopped {
    /// What went wrong, or that it was interrupted.
    pub failure: Option<String>,
    /// The signal that interrupted it.
    pub interrupted: Option<Signal>,
}

/// The run result of an assembled lockstep run (in-process or distributed).
pub fn finish(
    topo: &Topology,
    method: &'static str,
    asm: Assembler,
    stopped: Stopped,
    wall_seconds: f64,
) -> RunResult {
    let spec = &specs(topo)[0];
    let done = asm.completed_steps();
    let t = spec.time_of(done);
    let y0 = segment::model::Layout {
        segments: topo.segments(),
    }
    .initial_state(topo.v0());
    let state = asm.state(&y0);
    let stats = asm.stats();
    RunResult {
        method,
        linear_solver: "per segment: fixed-size LU (4 x 4; 6 x 6 for segment 1)".into(),
        record: asm.finish(t),
        t,
        state,
        stats,
        wall_seconds,
        failure: stopped.failure,
        interrupted: stopped.interrupted,
    }
}
