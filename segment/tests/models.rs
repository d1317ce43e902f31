//! Reference problems with trusted solutions, integrated by both Rosenbrock methods and
//! checked by one generic routine: the global error at the end and at dense-output points
//! must stay within a small multiple of the tolerance and fall as the tolerance falls.

#![allow(clippy::needless_range_loop)]

use segment::solver::{
    DenseLu, Flow, JacobianWriter, OdeSystem, Options, Rodas, Tableau, RODAS4, RODAS5P,
};

/// A problem with its exact solution.
trait Reference: OdeSystem {
    fn name(&self) -> &'static str;
    fn y0(&self) -> Vec<f64>;
    fn t_end(&self) -> f64;
    fn exact(&self, t: f64) -> Vec<f64>;
    /// The dense output must stay within this multiple of the tolerance; `None` where the
    /// continuous output is known to lose order (only its convergence is checked then).
    fn dense_factor(&self) -> Option<f64> {
        Some(50.0)
    }
}

/// A stiff linear system `y' = A y` with eigenvalues -1 and -1e4 (and a rotation).
struct StiffLinear;

impl OdeSystem for StiffLinear {
    fn dim(&self) -> usize {
        3
    }
    fn rhs(&self, y: &[f64], dy: &mut [f64]) {
        dy[0] = -y[0];
        dy[1] = -1e4 * (y[1] - y[0]) - y[0];
        dy[2] = -y[2] * 0.5 + 2.0 * y[0];
    }
    fn jacobian<J: JacobianWriter>(&self, _y: &[f64], jac: &mut J) {
        jac.add(0, 0, -1.0);
        jac.add(1, 1, -1e4);
        jac.add(1, 0, 1e4 - 1.0);
        jac.add(2, 2, -0.5);
        jac.add(2, 0, 2.0);
    }
}

impl Reference for StiffLinear {
    fn name(&self) -> &'static str {
        "stiff linear"
    }
    fn y0(&self) -> Vec<f64> {
        vec![1.0, 2.0, 0.0]
    }
    fn t_end(&self) -> f64 {
        5.0
    }
    fn exact(&self, t: f64) -> Vec<f64> {
        // y0 = e^-t; y1 = e^-t + (y1(0) - 1) e^{-1e4 t}; y2 solves y2' = -y2/2 + 2 e^-t.
        let e = (-t).exp();
        vec![
            e,
            e + (2.0 - 1.0) * (-1e4 * t).exp(),
            -4.0 * e + 4.0 * (-0.5 * t).exp(),
        ]
    }
}

/// Prothero-Robinson `y' = -lambda (y - g(t)) + g'(t)`, `g = sin t`, made autonomous with
/// `t` as a state: stiff, with the smooth exact solution `y = sin t`.
struct ProtheroRobinson;

impl OdeSystem for ProtheroRobinson {
    fn dim(&self) -> usize {
        2
    }
    fn rhs(&self, y: &[f64], dy: &mut [f64]) {
        dy[0] = -1e5 * (y[0] - y[1].sin()) + y[1].cos();
        dy[1] = 1.0;
    }
    fn jacobian<J: JacobianWriter>(&self, y: &[f64], jac: &mut J) {
        jac.add(0, 0, -1e5);
        jac.add(0, 1, 1e5 * y[1].cos() - y[1].sin());
    }
}

impl Reference for ProtheroRobinson {
    fn name(&self) -> &'static str {
        "Prothero-Robinson"
    }
    fn y0(&self) -> Vec<f64> {
        vec![0.0, 0.0]
    }
    fn t_end(&self) -> f64 {
        10.0
    }
    fn exact(&self, t: f64) -> Vec<f64> {
        vec![t.sin(), t]
    }
    /// With `h lambda` in the thousands the Rosenbrock continuous output loses order on
    /// this problem (the step solution does not): only its convergence is checked.
    fn dense_factor(&self) -> Option<f64> {
        None
    }
}

/// Max abs error at the end and at the midpoint of every step (dense output).
fn errors<P: Reference>(p: &P, method: &'static Tableau, rtol: f64) -> (f64, f64, u64) {
    let opts = Options {
        rtol,
        atol: rtol,
        method,
        ..Options::default()
    };
    let mut s = Rodas::new(p.dim(), opts, DenseLu::new(p.dim()));
    let mut y = p.y0();
    let mut t = 0.0;
    let mut dense_err = 0.0f64;
    let mut mid = vec![0.0; p.dim()];
    s.integrate(p, &mut t, &mut y, p.t_end(), |st| {
        let tm = 0.5 * (st.t0 + st.t1);
        st.eval_into(tm, &mut mid);
        for (a, b) in mid.iter().zip(p.exact(tm)) {
            dense_err = dense_err.max((a - b).abs());
        }
        Flow::Continue
    })
    .unwrap();
    assert_eq!(t, p.t_end(), "{}: must end exactly on t_end", p.name());
    let end_err = y
        .iter()
        .zip(p.exact(t))
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    (end_err, dense_err, s.stats().steps)
}

fn check<P: Reference>(p: &P) {
    for method in [&RODAS4, &RODAS5P] {
        let mut previous = f64::INFINITY;
        let mut previous_dense = f64::INFINITY;
        for rtol in [1e-4, 1e-6, 1e-8] {
            let (end, dense, steps) = errors(p, method, rtol);
            println!(
                "{} {} rtol {rtol:e}: end {end:.2e} dense {dense:.2e} steps {steps}",
                p.name(),
                method.name
            );
            assert!(
                end <= 50.0 * rtol,
                "{} {} rtol {rtol:e}: end error {end:e}",
                p.name(),
                method.name
            );
            if let Some(f) = p.dense_factor() {
                assert!(
                    dense <= f * rtol,
                    "{} {} rtol {rtol:e}: dense error {dense:e}",
                    p.name(),
                    method.name
                );
            }
            assert!(
                dense < previous_dense,
                "{} {}: dense error must fall",
                p.name(),
                method.name
            );
            previous_dense = dense;
            assert!(
                end < previous,
                "{} {}: error must fall with the tolerance",
                p.name(),
                method.name
            );
            previous = end.max(1e-15);
        }
    }
}

#[test]
fn stiff_linear_system_converges() {
    check(&StiffLinear);
}

#[test]
fn prothero_robinson_converges() {
    check(&ProtheroRobinson);
}
