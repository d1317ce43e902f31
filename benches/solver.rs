//! Criterion benchmarks of the numerical core on the fixtures the tests use: the paper's
//! single segment over t in [0, 100] with both Rosenbrock methods, the chain's
//! right-hand side and Jacobian, and one communication interval of one segment.

use criterion::{black_box, criterion_group, criterion_main, Criterion};

use coordinator::bench::solver::solve_paper;
use segment::model::{Chain, Params};
use segment::solver::{DenseMatrix, OdeSystem, Options, RODAS4, RODAS5P};

fn paper_case(c: &mut Criterion) {
    let mut g = c.benchmark_group("paper_t100");
    for (name, method, rtol, atol) in [
        ("rodas4_rtol1e-6_atol1e-9", &RODAS4, 1e-6, 1e-9),
        ("rodas4_rtol1e-6_atol1e-6", &RODAS4, 1e-6, 1e-6),
        ("rodas5p_rtol1e-6_atol1e-9", &RODAS5P, 1e-6, 1e-9),
    ] {
        let opts = Options {
            rtol,
            atol,
            method,
            ..Options::default()
        };
        g.bench_function(name, |b| {
            b.iter(|| solve_paper(black_box(&Params::PAPER_FIG2), 2.0, opts))
        });
    }
    g.finish();
}

fn chain_terms(c: &mut Criterion) {
    let mut g = c.benchmark_group("chain");
    for n in [1usize, 8, 64] {
        let chain = Chain::new(vec![Params::PAPER_FIG2; n], vec![]);
        let y: Vec<f64> = (0..chain.dim()).map(|k| 1e-3 * (k as f64).sin()).collect();
        let mut dy = vec![0.0; chain.dim()];
        g.bench_function(format!("rhs_n{n}"), |b| {
            b.iter(|| chain.rhs(black_box(&y), &mut dy))
        });
        let mut j = DenseMatrix::zeros(chain.dim());
        g.bench_function(format!("jacobian_n{n}"), |b| {
            b.iter(|| chain.jacobian(black_box(&y), &mut j))
        });
    }
    g.finish();
}

/// One communication interval of one segment of the lockstep scheme (the work a segment
/// process does per step besides messaging): segment 2 of a 4-chain, inputs from a run.
fn segment_step(c: &mut Criterion) {
    use coordinator::run::lockstep;
    use segment::local::{Boundary, IntervalReport, LocalSegment};
    let topo = coordinator::bench::scaling::chain(4, Some(20000.0), 10.0)
        .check()
        .expect("a valid chain");
    let specs = lockstep::specs(&topo);
    // Advance the whole chain to t = 5 to get realistic inputs and step sizes.
    let mut segs: Vec<LocalSegment> = specs.into_iter().map(LocalSegment::new).collect();
    let mut bounds: Vec<Boundary> = segs.iter().map(LocalSegment::boundary).collect();
    let mut report = IntervalReport::default();
    for _ in 0..500 {
        for s in segs.iter_mut() {
            let inputs: Vec<Boundary> = s.sources().iter().map(|&j| bounds[j - 1]).collect();
            s.step(&inputs, &mut report).unwrap();
        }
        for (b, s) in bounds.iter_mut().zip(&segs) {
            *b = s.boundary();
        }
    }
    let seg = segs[1].clone();
    let inputs: Vec<Boundary> = seg.sources().iter().map(|&j| bounds[j - 1]).collect();
    c.bench_function("segment_step/chain4_segment2", |b| {
        b.iter_batched(
            || seg.clone(),
            |mut s| s.step(black_box(&inputs), &mut report).unwrap(),
            criterion::BatchSize::SmallInput,
        )
    });
}

/// Fail-over's cost per window: segment 2 of a 4-chain (overlap scheme at the default
/// settings) writing its checkpoint, against one window of the whole chain in one process
/// (2 sweeps of 4 segments, divided by 4 below: a segment's window).
fn checkpoint(c: &mut Criterion) {
    use coordinator::run::lockstep;
    use segment::overlap::{window_in_turn, OverlapSegment, Wave};
    let topo = coordinator::bench::scaling::chain(4, Some(20000.0), 100.0)
        .check()
        .expect("a valid chain");
    let spec = lockstep::chain_spec(&topo);
    let cfg = lockstep::overlap_config(&topo);
    let mut segs: Vec<OverlapSegment> = (1..=4)
        .map(|i| OverlapSegment::new(spec.clone(), cfg, i).unwrap())
        .collect();
    let mut waves: Vec<Wave> = (0..4).map(|_| Wave::default()).collect();
    let mut window = |segs: &mut Vec<OverlapSegment>| {
        window_in_turn(segs, &mut waves, |r| {
            black_box(r);
        })
        .unwrap();
    };
    // Into the travelling wave (t = 50).
    for _ in 0..500 {
        window(&mut segs);
    }
    let mut bytes = Vec::new();
    segs[1].checkpoint_into(&mut bytes);
    println!(
        "checkpoint of segment 2 of chain4 at t = 50: {} bytes",
        bytes.len()
    );
    c.bench_function("checkpoint/chain4_segment2", |b| {
        b.iter(|| segs[1].checkpoint_into(black_box(&mut bytes)))
    });
    c.bench_function("checkpoint/chain4_window_of_4_segments", |b| {
        b.iter_batched(
            || segs.clone(),
            |mut s| window(&mut s),
            criterion::BatchSize::SmallInput,
        )
    });
}

criterion_group!(benches, paper_case, chain_terms, segment_step, checkpoint);
criterion_main!(benches);
