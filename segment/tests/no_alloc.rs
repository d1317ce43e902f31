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
