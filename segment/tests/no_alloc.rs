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
