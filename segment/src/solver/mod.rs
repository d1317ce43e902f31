//! Stiff integrators for the crawler's ODEs.
//!
//! - [`rodas`]: the adaptive Rosenbrock method RODAS (Hairer & Wanner, *Solving ODEs II*,
//!   section IV.7): order 4 with an embedded order-3 error estimate, L-stable and stiffly
//!   accurate, with a continuous (dense) output of order 3.
//! - [`linalg`]: the in-place factorisations of `I/(h gamma) - J` it needs.
//! - [`roots`]: locating sign changes of a component on the dense output.
//!
//! - [`history`]: the continuous output of the steps taken so far, for delay equations.
//!
//! Inputs that switch (stimuli, faults) are piecewise constant and the driver integrates
//! piece by piece, stopping exactly at every piece edge. A system may still depend on
//! time smoothly ([`OdeSystem::time_dependent`]: the delayed terms of a delay equation,
//! read from a [`History`]); the solver then uses the non-autonomous form of its method.

pub mod history;
pub mod linalg;
pub mod rodas;
pub mod roots;

pub use history::History;
pub use linalg::{BandMatrix, BandedLu, DenseLu, FixedLu, LinearSolver};
pub use rodas::{
    Controller, DenseStep, Flow, NonAutonomous, Options, Rodas, SolveError, Stats, Tableau, RODAS4,
    RODAS5P,
};
pub use roots::{find_root, SignTracker};

/// A stiff Rosenbrock method, named in topology files and segment configs as `"rodas4"` or
/// `"rodas5p"`.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// RODAS, order 4(3) (Hairer & Wanner).
    #[default]
    Rodas4,
    /// Rodas5P, order 5(4) (Steinebach).
    Rodas5p,
}

impl Method {
    /// Every method, in the order of the docs.
    pub const ALL: [Method; 2] = [Method::Rodas4, Method::Rodas5p];

    /// The coefficients of the method.
    pub fn tableau(&self) -> &'static Tableau {
        match self {
            Method::Rodas4 => &RODAS4,
            Method::Rodas5p => &RODAS5P,
        }
    }

    /// The name used in topology files (the tableau's name).
    pub fn name(&self) -> &'static str {
        self.tableau().name
    }
}

/// Receives the nonzero entries of a Jacobian. Entries are *added*: the solver zeroes the
/// storage before asking the system to fill it.
pub trait JacobianWriter {
    /// Add `value` to entry (`row`, `col`).
    fn add(&mut self, row: usize, col: usize, value: f64);
}

/// An autonomous ODE `y' = f(y)` with an analytic Jacobian.
pub trait OdeSystem {
    /// State dimension.
    fn dim(&self) -> usize;
    /// Evaluate `f(y)` into `dy` (no allocation).
    fn rhs(&self, y: &[f64], dy: &mut [f64]);
    /// Add the nonzero entries of `df/dy` at `y` into `jac`.
    fn jacobian<J: JacobianWriter>(&self, y: &[f64], jac: &mut J);
    /// Whether `f` depends on time explicitly (a delay equation's history terms): then
    /// the solver evaluates [`rhs_at`](Self::rhs_at) at its stage times and adds the
    /// `df/dt` term of a non-autonomous Rosenbrock method ([`dfdt`](Self::dfdt)).
    fn time_dependent(&self) -> bool {
        false
    }
    /// `f(t, y)` into `dy`; an autonomous system ignores `t`.
    fn rhs_at(&self, _t: f64, y: &[f64], dy: &mut [f64]) {
        self.rhs(y, dy);
    }
    /// `df/dt` at `(t, y)` into `out` (called only when [`time_dependent`](Self::time_dependent)).
    fn dfdt(&self, _t: f64, _y: &[f64], out: &mut [f64]) {
        out.fill(0.0);
    }
}

/// A dense row-major matrix used as a [`JacobianWriter`] (tests, finite-difference checks).
#[derive(Debug, PartialEq)]
pub struct DenseMatrix {
    /// Number of rows and columns.
    pub n: usize,
    /// Row-major entries.
    pub data: Vec<f64>,
}

impl Clone for DenseMatrix {
    fn clone(&self) -> Self {
        DenseMatrix {
            n: self.n,
            data: self.data.clone(),
        }
    }

    /// Reuses the target's storage.
    fn clone_from(&mut self, src: &Self) {
        self.n = src.n;
        self.data.clone_from(&src.data);
    }
}

impl DenseMatrix {
    /// An `n x n` zero matrix.
    pub fn zeros(n: usize) -> Self {
        DenseMatrix {
            n,
            data: vec![0.0; n * n],
        }
    }
    /// Entry (`row`, `col`).
    pub fn get(&self, row: usize, col: usize) -> f64 {
        self.data[row * self.n + col]
    }
}

/// `sys`'s analytic Jacobian at `y` and its central finite-difference estimate (step
/// `1e-7 max(|y_c|, 1e-2)` in component `c`), for checking one against the other.
pub fn jacobian_and_fd<S: OdeSystem>(sys: &S, y: &[f64]) -> (DenseMatrix, DenseMatrix) {
    jacobian_and_fd_at(sys, 0.0, y)
}

/// [`jacobian_and_fd`] of a time-dependent system at time `t`.
pub fn jacobian_and_fd_at<S: OdeSystem>(sys: &S, t: f64, y: &[f64]) -> (DenseMatrix, DenseMatrix) {
    let n = sys.dim();
    let mut an = DenseMatrix::zeros(n);
    sys.jacobian(y, &mut an);
    let mut fd = DenseMatrix::zeros(n);
    let (mut fp, mut fm) = (vec![0.0; n], vec![0.0; n]);
    for c in 0..n {
        let h = 1e-7 * y[c].abs().max(1e-2);
        let (mut yp, mut ym) = (y.to_vec(), y.to_vec());
        yp[c] += h;
        ym[c] -= h;
        sys.rhs_at(t, &yp, &mut fp);
        sys.rhs_at(t, &ym, &mut fm);
        for r in 0..n {
            fd.add(r, c, (fp[r] - fm[r]) / (2.0 * h));
        }
    }
    (an, fd)
}

impl JacobianWriter for DenseMatrix {
    fn add(&mut self, row: usize, col: usize, value: f64) {
        self.data[row * self.n + col] += value;
    }
}
