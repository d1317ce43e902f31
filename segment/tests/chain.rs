//! The chain ODE against the paper: with N = 1 the chain is the paper's 4-state closed loop
//! `(V, v_com, s, v_s)` (docs/model.md sections 1 and 2), and the analytic Jacobian of any
//! chain matches central finite differences.

#![allow(clippy::needless_range_loop)]

use std::cell::RefCell;

use proptest::prelude::*;
use segment::model::{paper_rhs, Chain, Delayed, Edge, Layout, Params, Signal};
use segment::solver::{
    DenseMatrix, FixedLu, Flow, History, JacobianWriter, OdeSystem, Options, Rodas,
};

/// The paper's 4-state system as an ODE (Jacobian by central differences: only used at
/// tight tolerance for comparison).
struct Paper(Params);

impl OdeSystem for Paper {
    fn dim(&self) -> usize {
        4
    }
    fn rhs(&self, y: &[f64], dy: &mut [f64]) {
        dy.copy_from_slice(&paper_rhs(&self.0, [y[0], y[1], y[2], y[3]]));
    }
    fn jacobian<J: JacobianWriter>(&self, y: &[f64], jac: &mut J) {
        for c in 0..4 {
            let h = 1e-7 * y[c].abs().max(1e-3);
            let (mut a, mut b) = ([y[0], y[1], y[2], y[3]], [y[0], y[1], y[2], y[3]]);
            a[c] += h;
            b[c] -= h;
            let (fa, fb) = (paper_rhs(&self.0, a), paper_rhs(&self.0, b));
            for r in 0..4 {
                jac.add(r, c, (fa[r] - fb[r]) / (2.0 * h));
            }
        }
    }
}

fn to_paper(l: Layout, y: &[f64]) -> [f64; 4] {
    let (v0, v1) = (y[l.v(0)], y[l.v(1)]);
    [y[l.voltage(1)], 0.5 * (v0 + v1), l.strain(y, 1), v1 - v0]
}

#[test]
fn one_segment_chain_has_the_papers_vector_field() {
    let p = Params::PAPER_FIG2;
    let chain = Chain::new(vec![p], vec![]);
    let l = chain.layout();
    let mut y = l.initial_state(&[2.0]);
    let mut solver = Rodas::new(chain.dim(), Options::default(), FixedLu::<5>::default());
    let mut t = 0.0;
    let mut checked = 0;
    let mut dy = vec![0.0; chain.dim()];
    solver
        .integrate(&chain, &mut t, &mut y, 60.0, |st| {
            chain.rhs(st.y1, &mut dy);
            let mapped = to_paper(l, &dy);
            let state = to_paper(l, st.y1);
            let expected = paper_rhs(&p, state);
            // V' is a sum of terms of size ~1e4: compare relative to the terms, not the sum.
            let (v, s) = (state[0].abs(), state[2].abs());
            let v_terms = p.pi_c * v * v * v + p.pi_l * v + p.pi_s * s;
            for k in 0..4 {
                let scale = if k == 0 { v_terms } else { 1.0 }
                    .max(expected[k].abs())
                    .max(1.0);
                assert!(
                    (mapped[k] - expected[k]).abs() <= 1e-12 * scale,
                    "t = {}: component {k}: chain {} vs paper {}",
                    st.t1,
                    mapped[k],
                    expected[k]
                );
            }
            checked += 1;
            Flow::Continue
        })
        .unwrap();
    assert!(checked > 100);
}

#[test]
fn one_segment_chain_follows_the_papers_trajectory() {
    let p = Params::PAPER_FIG2;
    let opts = Options {
        rtol: 1e-12,
        atol: 1e-14,
        ..Options::default()
    };
    let chain = Chain::new(vec![p], vec![]);
    let l = chain.layout();
    let paper = Paper(p);
    let samples: Vec<f64> = (1..=80).map(|k| k as f64 * 0.5).collect();
    let run = |sys_is_chain: bool| -> Vec<[f64; 4]> {
        let mut out = Vec::new();
        let mut t = 0.0;
        let mut next = 0;
        if sys_is_chain {
            let mut y = l.initial_state(&[2.0]);
            let mut s = Rodas::new(chain.dim(), opts, FixedLu::<5>::default());
            let mut buf = vec![0.0; chain.dim()];
            s.integrate(&chain, &mut t, &mut y, 40.0, |st| {
                while next < samples.len() && samples[next] <= st.t1 {
                    st.eval_into(samples[next], &mut buf);
                    out.push(to_paper(l, &buf));
                    next += 1;
                }
                Flow::Continue
            })
            .unwrap();
        } else {
            let mut y = vec![2.0, 0.0, 0.0, 0.0];
            let mut s = Rodas::new(4, opts, FixedLu::<4>::default());
            let mut buf = vec![0.0; 4];
            s.integrate(&paper, &mut t, &mut y, 40.0, |st| {
                while next < samples.len() && samples[next] <= st.t1 {
                    st.eval_into(samples[next], &mut buf);
                    out.push([buf[0], buf[1], buf[2], buf[3]]);
                    next += 1;
                }
                Flow::Continue
            })
            .unwrap();
        }
        out
    };
    let (a, b) = (run(true), run(false));
    assert_eq!(a.len(), samples.len());
    assert_eq!(b.len(), samples.len());
    let mut worst = 0.0f64;
    for (k, (x, y)) in a.iter().zip(&b).enumerate() {
        for c in 0..4 {
            let d = (x[c] - y[c]).abs();
            worst = worst.max(d);
            assert!(
                d <= 1e-9,
                "t = {}: component {c}: chain {} vs paper {}",
                samples[k],
                x[c],
                y[c]
            );
        }
    }
    println!("max difference along the trajectory: {worst:e}");
}

fn fd_check(chain: &Chain, y: &[f64]) {
    fd_check_at(chain, 0.0, y, chain.segments());
}

fn fd_check_at<S: OdeSystem>(sys: &S, t: f64, y: &[f64], segments: usize) {
    let n = sys.dim();
    let (an, fd) = segment::solver::jacobian_and_fd_at(sys, t, y);
    for r in 0..n {
        let row_scale = (0..n).map(|c| an.get(r, c).abs()).fold(1.0, f64::max);
        for c in 0..n {
            let (a, f) = (an.get(r, c), fd.get(r, c));
            assert!(
                (a - f).abs() <= 1e-6 * row_scale,
                "N = {segments}: d f_{r} / d y_{c}: analytic {a} vs finite difference {f}"
            );
        }
    }
}

fn random_chain(n: usize, gains: &[f64]) -> Chain {
    let mut params = Vec::new();
    for i in 0..n {
        let mut p = Params::PAPER_FIG2;
        p.zeta *= 1.0 + 0.1 * i as f64;
        p.pi_s *= 1.0 - 0.02 * i as f64;
        params.push(p);
    }
    let signals = [Signal::Strain, Signal::Voltage, Signal::Diffusive];
    let mut edges = Vec::new();
    for i in 1..n {
        let g = gains[i % gains.len()];
        edges.push(Edge {
            from: i,
            to: i + 1,
            signal: signals[i % 3],
            gain: g,
            delay: 0.0,
        });
        edges.push(Edge {
            from: i + 1,
            to: i,
            signal: signals[(i + 1) % 3],
            gain: -g,
            delay: 0.0,
        });
    }
    Chain::new(params, edges)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn jacobian_matches_finite_differences_n1(
        x in prop::collection::vec(-1.0f64..1.0, 2),
        v in prop::collection::vec(-2e-3f64..2e-3, 2),
        volt in -2.0f64..2.0,
    ) {
        let chain = Chain::paper();
        let l = chain.layout();
        let mut y = vec![0.0; chain.dim()];
        for j in 0..2 { y[l.x(j)] = x[j]; y[l.v(j)] = v[j]; }
        y[l.voltage(1)] = volt;
        fd_check(&chain, &y);
    }

    #[test]
    fn jacobian_matches_finite_differences_n8(
        x in prop::collection::vec(-1.0f64..1.0, 9),
        v in prop::collection::vec(-2e-3f64..2e-3, 9),
        volt in prop::collection::vec(-2.0f64..2.0, 8),
        gains in prop::collection::vec(-3e3f64..3e3, 3),
    ) {
        let chain = random_chain(8, &gains);
        let l = chain.layout();
        let mut y = vec![0.0; chain.dim()];
        for j in 0..=8 { y[l.x(j)] = x[j]; y[l.v(j)] = v[j]; }
        for i in 1..=8 { y[l.voltage(i)] = volt[i - 1]; }
        fd_check(&chain, &y);
    }
}

#[test]
fn delayed_chain_jacobian_and_time_derivative_match_finite_differences() {
    // Every edge delayed (0.3 or 0.7), integrated for 6 time units to fill the history.
    let base = random_chain(6, &[2e3, -1.5e3, 800.0]);
    let edges: Vec<Edge> = base
        .edges()
        .iter()
        .enumerate()
        .map(|(k, e)| Edge {
            delay: if k % 2 == 0 { 0.3 } else { 0.7 },
            ..*e
        })
        .collect();
    let params: Vec<Params> = (1..=6).map(|i| *base.params(i)).collect();
    let chain = Chain::new(params, edges);
    assert!(chain.has_delays());
    assert_eq!(chain.delay_range(), Some((0.3, 0.7)));
    let l = chain.layout();
    let mut v0 = vec![0.0; 6];
    v0[0] = 2.0;
    let mut y = l.initial_state(&v0);
    let history = RefCell::new(History::new(0.0, &y, 0.7));
    let sys = Delayed {
        chain: &chain,
        history: &history,
    };
    let opts = Options {
        rtol: 1e-8,
        atol: 1e-11,
        h_max: 0.29,
        ..Options::default()
    };
    let mut solver = Rodas::new(
        chain.dim(),
        opts,
        segment::solver::DenseLu::new(chain.dim()),
    );
    let mut t = 0.0;
    solver
        .integrate(&sys, &mut t, &mut y, 6.0, |s| {
            history.borrow_mut().push(s);
            Flow::Continue
        })
        .unwrap();
    fd_check_at(&sys, t, &y, 6);
    // df/dt against central differences in t (the state held fixed).
    let n = chain.dim();
    let mut ft = vec![0.0; n];
    sys.dfdt(t, &y, &mut ft);
    let (mut fp, mut fm) = (vec![0.0; n], vec![0.0; n]);
    let dt = 1e-6;
    sys.rhs_at(t + dt, &y, &mut fp);
    sys.rhs_at(t - dt, &y, &mut fm);
    let mut nonzero = 0;
    for r in 0..n {
        let fd = (fp[r] - fm[r]) / (2.0 * dt);
        assert!(
            (ft[r] - fd).abs() <= 1e-4 * fd.abs().max(1.0),
            "d f_{r} / dt: analytic {} vs finite difference {fd}",
            ft[r]
        );
        nonzero += usize::from(ft[r] != 0.0);
    }
    assert!(
        nonzero >= 5,
        "df/dt is nonzero in the voltage rows with delayed inputs"
    );
}

#[test]
fn bandwidth_covers_every_jacobian_entry() {
    let chain = random_chain(8, &[1.0, -2.0, 3.0]);
    let (lo, hi) = chain.bandwidth();
    let n = chain.dim();
    let y: Vec<f64> = (0..n).map(|k| 0.1 * k as f64 - 0.3).collect();
    let mut j = DenseMatrix::zeros(n);
    chain.jacobian(&y, &mut j);
    for r in 0..n {
        for c in 0..n {
            if j.get(r, c) != 0.0 {
                assert!(
                    c + lo >= r && c <= r + hi,
                    "entry ({r}, {c}) outside band ({lo}, {hi})"
                );
            }
        }
    }
}
