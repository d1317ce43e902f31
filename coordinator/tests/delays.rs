//! Delayed edges in the coupled solver (docs/model.md section 7): the delay equation
//! against an independent fixed-step solution, the limit of a vanishing delay, and
//! convergence under tolerance refinement.

use coordinator::run::coupled;
use coordinator::run::RunResult;
use coordinator::topology::{self, Topology};
use segment::model::{Chain, Layout, Signal};
use segment::solver::OdeSystem;

fn bundled(name: &str) -> Topology {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../topologies")
        .join(name);
    topology::load(&p).unwrap_or_else(|e| panic!("{e}"))
}

/// `base` with every edge delayed by `delay`, run to `t_end` at `rtol`.
fn delayed(base: &Topology, delay: f64, t_end: f64, rtol: f64) -> Topology {
    base.modify(|d| {
        for e in &mut d.edges {
            e.delay = delay;
        }
        d.time.t_end = t_end;
        d.solver.rtol = rtol;
        d.solver.atol = rtol * 1e-3;
    })
    .unwrap()
}

fn run(t: &Topology) -> RunResult {
    let r = coupled::simulate(t, false);
    assert!(r.complete(), "{:?}", r.stop);
    r
}

/// The classical Runge-Kutta method with a fixed step `h = delay / m` on the chain without
/// its edges, adding the delayed strain inputs from its own grid values (the midpoint
/// stages take the mean of the two neighbouring grid values): independent of the
/// project's solver, its history and its delayed-edge code.
fn fixed_step_reference(topo: &Topology, delay: f64, m: usize) -> Vec<f64> {
    let bare = Chain::new(topo.params().clone(), Vec::new());
    let l: Layout = bare.layout();
    let n = bare.dim();
    let h = delay / m as f64;
    let steps = (topo.time().t_end / h).round() as usize;
    let y0 = l.initial_state(topo.v0());
    // Grid values of every segment's strain, from t = 0 on.
    let strains = |y: &[f64]| -> Vec<f64> { (1..=l.segments).map(|i| l.strain(y, i)).collect() };
    let mut grid: Vec<Vec<f64>> = vec![strains(&y0)];
    let edges = topo.edges().clone();
    assert!(edges.iter().all(|e| e.signal == Signal::Strain));
    // The delayed strains at grid index `k` (time k h - delay), `half`: half a step later.
    let delayed_at = |grid: &Vec<Vec<f64>>, k: isize, half: bool, seg: usize| -> f64 {
        let at = |j: isize| grid[j.max(0) as usize][seg - 1];
        let j = k - m as isize;
        if half {
            0.5 * (at(j) + at(j + 1))
        } else {
            at(j)
        }
    };
    let f = |grid: &Vec<Vec<f64>>, y: &[f64], k: isize, half: bool, dy: &mut [f64]| {
        bare.rhs(y, dy);
        for e in &edges {
            dy[l.voltage(e.to)] += e.gain * delayed_at(grid, k, half, e.from);
        }
    };
    let mut y = y0;
    let (mut k1, mut k2, mut k3, mut k4) = (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let mut tmp = vec![0.0; n];
    for k in 0..steps as isize {
        f(&grid, &y, k, false, &mut k1);
        for i in 0..n {
            tmp[i] = y[i] + 0.5 * h * k1[i];
        }
        f(&grid, &tmp, k, true, &mut k2);
        for i in 0..n {
            tmp[i] = y[i] + 0.5 * h * k2[i];
        }
        f(&grid, &tmp, k, true, &mut k3);
        for i in 0..n {
            tmp[i] = y[i] + h * k3[i];
        }
        f(&grid, &tmp, k + 1, false, &mut k4);
        for i in 0..n {
            y[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        grid.push(strains(&y));
    }
    y
}

#[test]
fn the_delay_equation_matches_an_independent_fixed_step_solution() {
    let delay = 0.5;
    let topo = delayed(&bundled("chain4_direct.toml"), delay, 12.0, 1e-10);
    let r = run(&topo);
    let reference = fixed_step_reference(&topo, delay, 50_000);
    let err = r
        .state
        .iter()
        .zip(&reference)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    eprintln!("max state difference at t = 12: {err:.3e}");
    assert!(err < 1e-7, "max state difference {err:e}");
    // And the delay matters: the undelayed chain is far from it.
    let plain = run(&delayed(&bundled("chain4_direct.toml"), 0.0, 12.0, 1e-10));
    let apart = plain
        .state
        .iter()
        .zip(&reference)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(
        apart > 1e-2,
        "the delay changed the state by only {apart:e}"
    );
}

#[test]
fn a_vanishing_delay_tends_to_the_undelayed_chain_linearly() {
    let base = bundled("chain4_direct.toml");
    let period = |delay: f64| {
        let t = delayed(&base, delay, 150.0, 1e-9);
        run(&t).metrics(&t).period.expect("oscillates")
    };
    let t0 = period(0.0);
    let d: Vec<f64> = [4e-3, 2e-3, 1e-3]
        .iter()
        .map(|&tau| period(tau) - t0)
        .collect();
    eprintln!("period shifts {d:?} from {t0}");
    for w in d.windows(2) {
        let ratio = w[0] / w[1];
        assert!(
            (1.8..2.2).contains(&ratio),
            "shifts {d:?}: not linear in the delay"
        );
    }
}

#[test]
fn delayed_runs_converge_under_tolerance_refinement() {
    let base = bundled("chain4_direct.toml");
    let state = |rtol: f64| run(&delayed(&base, 0.7, 60.0, rtol)).state;
    let reference = state(1e-11);
    let errors: Vec<f64> = [1e-5, 1e-7, 1e-9]
        .iter()
        .map(|&rtol| {
            state(rtol)
                .iter()
                .zip(&reference)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max)
        })
        .collect();
    eprintln!("max state errors at rtol 1e-5, 1e-7, 1e-9: {errors:?}");
    for w in errors.windows(2) {
        assert!(
            w[1] < 0.2 * w[0],
            "errors {errors:?} do not shrink with the tolerance"
        );
    }
}

#[test]
fn the_jacobi_scheme_delivers_the_delay_to_a_fraction_of_its_step() {
    // The Jacobi scheme (linear hold) against the coupled solver's delay equation: its
    // period error stays within the scheme's accuracy (about 1e-4 here, like the undelayed
    // chain's), and well below what one communication step more delay would change.
    let base = bundled("chain4_direct.toml");
    let at = |h: f64, delay: f64| -> Topology {
        delayed(&base, delay, 160.0, 1e-9)
            .modify(|d| {
                d.time.h = h;
                d.time.scheme = coordinator::topology::CosimScheme::Jacobi;
            })
            .unwrap()
    };
    let coupled_period = |h: f64, delay: f64| {
        let t = at(h, delay);
        run(&t).metrics(&t).period.unwrap()
    };
    for h in [0.02, 0.01] {
        let t = at(h, 0.5);
        coordinator::run::lockstep::check(&t).unwrap();
        let r = coordinator::run::lockstep::simulate(&t, false);
        assert!(r.complete(), "{:?}", r.stop);
        let jacobi = r.metrics(&t).period.unwrap();
        let exact = coupled_period(h, 0.5);
        let one_step_more = (coupled_period(h, 0.5 + h) - exact).abs();
        let err = (jacobi - exact).abs();
        eprintln!(
            "h = {h}: period error {err:.3e}; one step more delay moves it {one_step_more:.3e}"
        );
        assert!(
            err < 1e-3 * exact,
            "h = {h}: period {jacobi} against {exact}"
        );
        assert!(
            err < 0.25 * one_step_more,
            "h = {h}: the delay is off by a step or more"
        );
    }
}
