//! The co-simulation scheme (docs/cosim.md) in one process against the coupled ODE.
//!
//! With one segment there are no neighbours, so the scheme differs from the coupled solver
//! only by the forced step ends at every communication point: the period must agree to
//! the solver tolerance. With neighbours, holding their values over a step of length h is
//! an approximation whose error must fall with h.

use coordinator::run::{coupled, lockstep};
use coordinator::topology::{self, Topology};
use segment::local::Hold;

/// A bundled topology with the Jacobi scheme (the scheme of these tests).
fn bundled(name: &str) -> Topology {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../topologies")
        .join(name);
    topology::load(&p)
        .and_then(|t| t.modify(|d| d.time.scheme = topology::CosimScheme::Jacobi))
        .unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn one_segment_lockstep_reproduces_the_coupled_solution() {
    let t = bundled("single.toml");
    let c = coupled::simulate(&t, false);
    let l = lockstep::simulate(&t, false);
    assert!(c.complete() && l.complete(), "{:?} {:?}", c.stop, l.stop);
    let (mc, ml) = (c.record.metrics(None), l.record.metrics(None));
    let (pc, pl) = (mc.period.unwrap(), ml.period.unwrap());
    println!(
        "period coupled {pc}, lockstep {pl} ({:e} relative)",
        (pl / pc - 1.0).abs()
    );
    assert!((pl / pc - 1.0).abs() < 1e-6, "{pc} vs {pl}");
    assert_eq!(c.record.events().len(), l.record.events().len());
    let (cs, ls) = (mc.crawl_speed.unwrap(), ml.crawl_speed.unwrap());
    assert!((ls / cs - 1.0).abs() < 1e-6, "crawl speed {cs} vs {ls}");
}

#[test]
fn lockstep_runs_are_deterministic() {
    let t = bundled("chain4_direct.toml");
    let short = t.modify(|d| d.time.t_end = 40.0).unwrap();
    let a = lockstep::simulate(&short, true);
    let b = lockstep::simulate(&short, true);
    assert_eq!(a.record, b.record);
    assert_eq!(a.state, b.state);
}

/// Error in period and crawl speed against the coupled solution for h = 0.02, 0.01,
/// 0.005 (linear hold): least-squares order >= 1, and <= 0.1% at the default h = 0.01.
#[test]
fn lockstep_converges_to_the_coupled_solution_as_h_falls() {
    let base = bundled("chain4_direct.toml");
    let reference = coupled::simulate(&base, false).record.metrics(None);
    let (p_ref, c_ref) = (reference.period.unwrap(), reference.crawl_speed.unwrap());
    let hs = [0.02, 0.01, 0.005];
    let mut period_err = Vec::new();
    let mut crawl_err = Vec::new();
    for h in hs {
        let t = base
            .modify(|d| {
                d.time.h = h;
                d.time.hold = Hold::Linear;
            })
            .unwrap();
        let r = lockstep::simulate(&t, false);
        assert!(r.complete(), "{:?}", r.stop);
        let m = r.record.metrics(None);
        period_err.push((m.period.unwrap() / p_ref - 1.0).abs());
        crawl_err.push((m.crawl_speed.unwrap() / c_ref - 1.0).abs());
    }
    let order = |e: &[f64]| -> f64 {
        let xs: Vec<f64> = hs.iter().map(|h: &f64| h.ln()).collect();
        let ys: Vec<f64> = e.iter().map(|e| e.ln()).collect();
        let (mx, my) = (xs.iter().sum::<f64>() / 3.0, ys.iter().sum::<f64>() / 3.0);
        let num: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum();
        let den: f64 = xs.iter().map(|x| (x - mx) * (x - mx)).sum();
        num / den
    };
    let (op, oc) = (order(&period_err), order(&crawl_err));
    println!("h {hs:?}: period errors {period_err:?} (order {op:.2}), crawl speed errors {crawl_err:?} (order {oc:.2})");
    assert!(op >= 1.0, "period error order {op}: {period_err:?}");
    assert!(oc >= 1.0, "crawl speed error order {oc}: {crawl_err:?}");
    assert!(
        period_err[1] <= 1e-3 && crawl_err[1] <= 1e-3,
        "at h = 0.01: {period_err:?} {crawl_err:?}"
    );
}

/// The continuous hold (no jump of the held inputs at communication points) keeps the
/// linear hold's accuracy class at h = 0.01 and removes most rejected local steps: the
/// jumps of the linear hold (about h^2 x'' per point) kick the stiff friction modes off
/// their slow manifold at every point. Cost counters are deterministic.
#[test]
fn continuous_hold_rejects_fewer_steps_at_the_same_accuracy() {
    let base = bundled("chain4_direct.toml");
    let reference = coupled::simulate(&base, false).record.metrics(None);
    let (p_ref, c_ref) = (reference.period.unwrap(), reference.crawl_speed.unwrap());
    let run = |hold: Hold| {
        let t = base.modify(|d| d.time.hold = hold).unwrap();
        let r = lockstep::simulate(&t, false);
        assert!(r.complete(), "{hold:?}: {:?}", r.stop);
        let m = r.record.metrics(None);
        let errors = (
            (m.period.unwrap() / p_ref - 1.0).abs(),
            (m.crawl_speed.unwrap() / c_ref - 1.0).abs(),
        );
        (errors, r.stats.steps, r.stats.rejected)
    };
    let (lin_err, lin_steps, lin_rej) = run(Hold::Linear);
    let (con_err, con_steps, con_rej) = run(Hold::Continuous);
    println!(
        "linear: errors {lin_err:?}, {lin_steps} steps + {lin_rej} rejected; \
         continuous: errors {con_err:?}, {con_steps} steps + {con_rej} rejected"
    );
    assert!(
        con_err.0 <= 1e-3 && con_err.1 <= 1e-3,
        "continuous hold at h = 0.01: {con_err:?}"
    );
    assert!(
        (con_steps + con_rej) as f64 <= 0.8 * (lin_steps + lin_rej) as f64,
        "attempts: continuous {} vs linear {}",
        con_steps + con_rej,
        lin_steps + lin_rej
    );
    assert!(
        (con_rej as f64) <= 0.25 * lin_rej as f64,
        "rejected: continuous {con_rej} vs linear {lin_rej}"
    );
}

/// Faults in the Jacobi scheme (docs/model.md section 6): a failed sensor (its own
/// feedback and its out-edges silenced, in its neighbours' subsystems) and a weakened
/// actuator (in its own subsystem and its tail neighbour's, whose head mass it pushes),
/// each starting and ending between communication points. The wave in every phase has
/// the coupled solver's period and crawl speed to the scheme's accuracy, and halving h
/// brings the faulted phase's period closer.
#[test]
fn jacobi_faults_between_communication_points_match_the_coupled_solver() {
    use coordinator::analysis::faults::analyse;
    use segment::model::{Fault, FaultKind};
    let cases = [
        (FaultKind::Sensor, 3, 100.003, 170.0071),
        (FaultKind::Actuator { factor: 0.3 }, 5, 90.0047, 200.0),
    ];
    for (kind, segment, at, until) in cases {
        let with = |h: f64| {
            bundled("chain8_fault.toml")
                .modify(|d| {
                    d.time.t_end = 260.0;
                    d.time.h = h;
                    d.faults = vec![Fault {
                        segment,
                        kind,
                        at,
                        until,
                    }];
                })
                .unwrap()
        };
        let phases = |r: &coordinator::run::RunResult, t: &Topology| {
            assert!(r.complete(), "{kind:?}: {:?}", r.stop);
            analyse(&r.record, t.faults(), r.t).unwrap().phases
        };
        let t = with(0.01);
        let c = phases(&coupled::simulate(&t, false), &t);
        let l = phases(&lockstep::simulate(&t, false), &t);
        assert_eq!(c.len(), 3, "{kind:?}: {c:?}");
        for (a, b) in c.iter().zip(&l) {
            assert_eq!(a.span, b.span);
            let rel = |x: Option<f64>, y: Option<f64>| (y.unwrap() / x.unwrap() - 1.0).abs();
            let (dp, dc) = (rel(a.period, b.period), rel(a.crawl_speed, b.crawl_speed));
            println!(
                "{kind:?} {:?}: period {dp:.2e}, crawl speed {dc:.2e}",
                a.span
            );
            assert!(dp < 1e-3, "{kind:?} {:?}: period off by {dp:e}", a.span);
            assert!(
                dc < 5e-3,
                "{kind:?} {:?}: crawl speed off by {dc:e}",
                a.span
            );
        }
        let t = with(0.005);
        let finer = phases(&lockstep::simulate(&t, false), &t);
        let err = |p: &[coordinator::analysis::faults::Phase]| {
            (p[1].period.unwrap() / c[1].period.unwrap() - 1.0).abs()
        };
        assert!(
            err(&finer) < err(&l),
            "{kind:?}: h = 0.005 {:e}, h = 0.01 {:e}",
            err(&finer),
            err(&l)
        );
    }
}
