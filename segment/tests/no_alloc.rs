//! The integrator's step allocates nothing: all scratch is allocated in `Rodas::new`.
//! A counting global allocator watches a whole integration of the paper case.

#![allow(clippy::needless_range_loop)]

use segment::model::{Chain, Params};
use segment::solver::{DenseLu, FixedLu, Flow, LinearSolver, OdeSystem, Options, Rodas};

mod common;

fn allocations_during_integration<L: LinearSolver>(chain: &Chain, lin: L) -> usize {
    let mut y = chain.layout().initial_state(&vec![2.0; chain.segments()]);
    let mut s = Rodas::new(chain.dim(), Options::default(), lin);
    let mut t = 0.0;
    let before = common::allocations();
    s.integrate(chain, &mut t, &mut y, 60.0, |_| Flow::Continue)
        .unwrap();
    let after = common::allocations();
    assert!(s.stats().steps > 100);
    after - before
}

#[test]
fn integration_allocates_nothing() {
    let chain = Chain::paper();
    assert_eq!(
        allocations_during_integration(&chain, FixedLu::<5>::default()),
        0
    );
    let chain3 = Chain::new(vec![Params::PAPER_FIG2; 3], vec![]);
    assert_eq!(
        allocations_during_integration(&chain3, DenseLu::new(chain3.dim())),
        0
    );
}

/// The overlap scheme's segment (what a segment process runs, `exchange::run_overlap_segment`)
/// allocates nothing per window once under way: sweeps, waveforms taken in, windows
/// accepted, over a chain of 4 with neighbour strain edges, a stimulus pulse and a fault.
#[test]
fn an_overlap_segment_allocates_nothing_per_window() {
    use segment::model::{Edge, Fault, FaultKind, Stimulus};
    use segment::overlap::{window_in_turn, ChainSpec, OverlapConfig, OverlapSegment, Wave};
    use segment::solver::Method;
    let edges = Edge::direct_wave(4, 2e4);
    let spec = ChainSpec {
        params: vec![Params::PAPER_FIG2; 4],
        edges,
        stimuli: vec![Stimulus {
            segment: 2,
            start: 5.03,
            end: 5.57,
            current: 3.0e4,
        }],
        faults: vec![Fault {
            segment: 3,
            kind: FaultKind::Controller,
            at: 5.21,
            until: 6.44,
        }],
        v0: vec![2.0, 0.0, 0.0, 0.0],
        t_end: 8.0,
        sample_every: 0.05,
        rtol: 1e-6,
        atol: 1e-9,
        method: Method::Rodas4,
    };
    let cfg = OverlapConfig::chosen();
    let mut segs: Vec<OverlapSegment> = (1..=4)
        .map(|i| OverlapSegment::new(spec.clone(), cfg, i).unwrap())
        .collect();
    let mut waves: Vec<Wave> = (0..4).map(|_| Wave::with_capacity(256)).collect();
    let mut window = |segs: &mut Vec<OverlapSegment>| {
        let mut reports = 0;
        window_in_turn(segs, &mut waves, |r| reports += r.len()).unwrap();
        reports
    };
    for _ in 0..20 {
        window(&mut segs);
    }
    let before = common::allocations();
    let mut reports = 0;
    for _ in 20..80 {
        reports += window(&mut segs);
    }
    let after = common::allocations();
    assert_eq!(reports, 60 * 4 * 10);
    assert_eq!(
        after - before,
        0,
        "allocations in 60 windows (the pulse and the fault are in them)"
    );
}

/// Delayed edges allocate nothing once under way: the coupled solver's history recycles
/// the steps no delay reaches any more, and a Jacobi segment's delay lines are rings made
/// at construction (with faults acting: their pieces reuse the stimuli's buffer).
#[test]
fn delays_allocate_nothing_once_under_way() {
    use std::cell::RefCell;

    use segment::exchange::in_process::InProcess;
    use segment::local::{Hold, SegmentSpec};
    use segment::model::{Delayed, Edge, Fault, FaultKind};
    use segment::solver::{BandedLu, History, Method};
    let edges: Vec<Edge> = Edge::direct_wave(4, 2e4)
        .into_iter()
        .map(|e| Edge { delay: 0.5, ..e })
        .collect();
    let chain = Chain::new(vec![Params::PAPER_FIG2; 4], edges.clone());
    let v0 = [0.3, -1.2, -0.8, 1.5];
    let mut y = chain.layout().initial_state(&v0);
    let history = RefCell::new(History::new(0.0, &y, 0.5));
    let sys = Delayed {
        chain: &chain,
        history: &history,
    };
    let opts = Options {
        h_max: 0.49,
        ..Options::default()
    };
    let (kl, ku) = chain.bandwidth();
    let mut s = Rodas::new(chain.dim(), opts, BandedLu::new(chain.dim(), kl, ku));
    let mut t = 0.0;
    let mut go = |t: &mut f64, y: &mut Vec<f64>, end: f64| {
        s.integrate(&sys, t, y, end, |step| {
            history.borrow_mut().push(step);
            Flow::Continue
        })
        .unwrap();
    };
    go(&mut t, &mut y, 30.0);
    let before = common::allocations();
    go(&mut t, &mut y, 90.0);
    assert_eq!(common::allocations() - before, 0, "coupled, 60 time units");

    // With faults of every kind acting between the communication points, too (each
    // segment's own faults, its head neighbour's and its sources').
    let fault = |segment, kind, at, until| Fault {
        segment,
        kind,
        at,
        until,
    };
    let faults = vec![
        fault(2, FaultKind::Sensor, 12.003, 20.0071),
        fault(3, FaultKind::Controller, 15.0041, 25.0),
        fault(4, FaultKind::Actuator { factor: 0.5 }, 11.0, 28.0033),
    ];
    let specs: Vec<SegmentSpec> = (1..=4)
        .map(|i| SegmentSpec {
            id: i,
            segments: 4,
            params: Params::PAPER_FIG2,
            ahead_params: (i < 4).then_some(Params::PAPER_FIG2),
            edges_in: edges.iter().filter(|e| e.to == i).copied().collect(),
            stimuli: vec![],
            v0: v0[i - 1],
            t_end: 40.0,
            h: 0.01,
            sample_every: 0.05,
            rtol: 1e-6,
            atol: 1e-9,
            method: Method::Rodas4,
            hold: Hold::Linear,
            faults: faults.clone(),
        })
        .collect();
    let mut chain = InProcess::new(specs);
    for _ in 0..1000 {
        chain.round(|_| {}).unwrap();
    }
    let before = common::allocations();
    for _ in 1000..3000 {
        chain.round(|_| {}).unwrap();
    }
    assert_eq!(
        common::allocations() - before,
        0,
        "jacobi with faults, 2000 rounds"
    );
}
