//! The integrator's step allocates nothing: all scratch is allocated in `Rodas::new`.
//! A counting global allocator watches a whole integration of the paper case.

#![allow(clippy::needless_range_loop)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use segment::model::{Chain, Params};
use segment::solver::{DenseLu, FixedLu, Flow, LinearSolver, OdeSystem, Options, Rodas};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations_during_integration<L: LinearSolver>(chain: &Chain, lin: L) -> usize {
    let mut y = chain.layout().initial_state(&vec![2.0; chain.segments()]);
    let mut s = Rodas::new(chain.dim(), Options::default(), lin);
    let mut t = 0.0;
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    s.integrate(chain, &mut t, &mut y, 60.0, |_| Flow::Continue)
        .unwrap();
    let after = ALLOCATIONS.load(Ordering::SeqCst);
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
