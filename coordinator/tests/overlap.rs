//! The overlap prototype (`segment::overlap`, docs/overlap.md) through the lockstep's
//! `Assembler`: on a short chain4_direct run its gait measures are closer to the coupled
//! solver's than the default lockstep's, with a fifth of the rounds.

use coordinator::analysis::Metrics;
use coordinator::assemble::Assembler;
use coordinator::run::{coupled, lockstep};
use coordinator::topology::{self, Topology};
use segment::overlap::{Overlap, OverlapConfig};

fn bundled(name: &str) -> Topology {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../topologies")
        .join(name);
    topology::load(&p).unwrap_or_else(|e| panic!("{e}"))
}

/// The overlap scheme's gait measures and rounds per segment.
fn overlap(topo: &Topology, cfg: OverlapConfig) -> (Metrics, u64) {
    let spec = lockstep::chain_spec(topo);
    let mut run = Overlap::new(spec, cfg).unwrap();
    let mut asm = Assembler::new(
        topo.v0(),
        topo.time().t_end,
        topo.time().sample_every,
        false,
    );
    for _ in 0..run.windows() {
        run.window(|r| asm.push(r)).unwrap();
    }
    (asm.finish(topo.time().t_end).metrics(None), run.rounds())
}

#[test]
fn overlap_beats_the_lockstep_with_a_fifth_of_the_rounds() {
    let topo = bundled("chain4_direct.toml")
        .modify(|t| t.time.t_end = 120.0)
        .unwrap();
    let c = coupled::simulate(&topo, false).record.metrics(None);
    let jacobi = topo
        .modify(|t| t.time.scheme = topology::CosimScheme::Jacobi)
        .unwrap();
    let l = lockstep::simulate(&jacobi, false).record.metrics(None);
    let cfg = OverlapConfig::chosen();
    let (o, rounds) = overlap(&topo, cfg);
    assert_eq!(rounds, 2400);
    let err = |m: &Metrics| {
        let lags = m
            .phase_lags
            .iter()
            .zip(&c.phase_lags)
            .map(|(a, b)| (a.unwrap() - b.unwrap()).abs())
            .fold(0.0, f64::max);
        [
            (m.period.unwrap() / c.period.unwrap() - 1.0).abs(),
            (m.crawl_speed.unwrap() / c.crawl_speed.unwrap() - 1.0).abs(),
            lags,
        ]
    };
    let (eo, el) = (err(&o), err(&l));
    println!("overlap {eo:?}, lockstep {el:?} (period, crawl speed, lags)");
    for k in 0..3 {
        assert!(
            eo[k] < el[k],
            "measure {k}: overlap {eo:?} vs lockstep {el:?}"
        );
    }
    assert!(eo[0] < 1e-5 && eo[1] < 1e-5 && eo[2] < 1e-4, "{eo:?}");
}
