//! The chain ODE in relative coordinates.
//!
//! State `z = (S_1..S_N, v_0..v_N, V_1..V_N)`, dimension `3N + 1`: the positions `x_j`
//! are replaced by the strains `S_i = x_i - x_(i-1)`. The chain's right-hand side depends
//! on positions only through the strains, so `z` evolves on its own:
//! `S_i' = v_i - v_(i-1)`, and `v_j'`, `V_i'` are the chain's. With `N = 1` this is the
//! paper's 4-state system (`s = S_1`, `v_com = (v_0 + v_1) / 2`, `v_s = v_1 - v_0`).

use std::cell::RefCell;

use nalgebra::{DMatrix, DVector};

use segment::model::{Chain, Friction, Layout};
use segment::solver::{DenseMatrix, JacobianWriter, OdeSystem};

/// The chain in relative coordinates, with the second and third derivatives of its
/// right-hand side (the cubic and the friction law are its only nonlinear terms).
#[derive(Debug)]
pub struct Reduced {
    chain: Chain,
    friction: Vec<Friction>,
    scratch: RefCell<(Vec<f64>, Vec<f64>, DenseMatrix)>,
}

impl Clone for Reduced {
    fn clone(&self) -> Self {
        Reduced::new(self.chain.clone())
    }
}

impl Reduced {
    /// The reduced system of `chain` (its currents as set).
    pub fn new(chain: Chain) -> Self {
        let l = chain.layout();
        let n = l.segments;
        let friction = (0..=n)
            .map(|j| Friction::new(chain.params(j.max(1))))
            .collect();
        Reduced {
            friction,
            scratch: RefCell::new((
                vec![0.0; l.dim()],
                vec![0.0; l.dim()],
                DenseMatrix::zeros(l.dim()),
            )),
            chain,
        }
    }

    /// The chain.
    pub fn chain(&self) -> &Chain {
        &self.chain
    }

    /// Number of segments N.
    pub fn segments(&self) -> usize {
        self.chain.segments()
    }

    /// Index of `S_i` (1-based `i`).
    pub fn strain(&self, i: usize) -> usize {
        i - 1
    }

    /// Index of `v_j` (`j = 0..=N`).
    pub fn velocity(&self, j: usize) -> usize {
        self.segments() + j
    }

    /// Index of `V_i` (1-based `i`).
    pub fn voltage(&self, i: usize) -> usize {
        2 * self.segments() + i
    }

    /// The reduced state of the chain state `y`.
    pub fn reduce(&self, y: &[f64]) -> Vec<f64> {
        let l = self.chain.layout();
        let n = l.segments;
        let mut z = vec![0.0; 3 * n + 1];
        for i in 1..=n {
            z[self.strain(i)] = l.strain(y, i);
            z[self.voltage(i)] = y[l.voltage(i)];
        }
        for j in 0..=n {
            z[self.velocity(j)] = y[l.v(j)];
        }
        z
    }

    /// The chain state of `z` with the tail mass at `x_0` (`y` of the chain's layout).
    pub fn expand(&self, z: &[f64], x0: f64, y: &mut [f64]) {
        let l = self.chain.layout();
        expand_into(l, z, x0, y);
    }

    /// The second derivative of the right-hand side at `z` in directions `a`, `b`
    /// (complex: the directions of a Hopf point's eigenvectors), added into `out`.
    pub fn second<T: Scalar>(&self, z: &[f64], a: &[T], b: &[T], out: &mut [T]) {
        let n = self.segments();
        for i in 1..=n {
            let k = self.voltage(i);
            let c = -6.0 * self.chain.params(i).pi_c * z[k];
            out[k] += a[k] * b[k] * c;
        }
        for j in 0..=n {
            let k = self.velocity(j);
            let [_, d2, _] = self.friction_derivatives(j, z[k]);
            out[k] += a[k] * b[k] * (-d2);
        }
    }

    /// The third derivative of the right-hand side at `z` in directions `a`, `b`, `c`,
    /// added into `out`.
    pub fn third<T: Scalar>(&self, z: &[f64], a: &[T], b: &[T], c: &[T], out: &mut [T]) {
        let n = self.segments();
        for i in 1..=n {
            let k = self.voltage(i);
            let coef = -6.0 * self.chain.params(i).pi_c;
            out[k] += a[k] * b[k] * c[k] * coef;
        }
        for j in 0..=n {
            let k = self.velocity(j);
            let [_, _, d3] = self.friction_derivatives(j, z[k]);
            out[k] += a[k] * b[k] * c[k] * (-d3);
        }
    }

    /// First, second and third derivative of the friction force `pi_f sigma(v)` of mass
    /// `j` at velocity `v`.
    fn friction_derivatives(&self, j: usize, v: f64) -> [f64; 3] {
        let f = &self.friction[j];
        let t = (f.pi_eps * v + f.nf).tanh();
        let norm = f.pi_f / (1.0 + f.nf.tanh());
        let sech2 = 1.0 - t * t;
        let e = f.pi_eps;
        [
            norm * e * sech2,
            norm * e * e * (-2.0 * t * sech2),
            norm * e * e * e * sech2 * (6.0 * t * t - 2.0),
        ]
    }
}

fn expand_into(l: Layout, z: &[f64], x0: f64, y: &mut [f64]) {
    let n = l.segments;
    let mut x = x0;
    y[l.x(0)] = x0;
    y[l.v(0)] = z[n];
    for i in 1..=n {
        x += z[i - 1];
        y[l.x(i)] = x;
        y[l.v(i)] = z[n + i];
        y[l.voltage(i)] = z[2 * n + i];
    }
}

/// Real or complex numbers, for the multilinear forms.
pub trait Scalar:
    Copy + std::ops::Mul<Output = Self> + std::ops::Mul<f64, Output = Self> + std::ops::AddAssign
{
}

impl Scalar for f64 {}
impl Scalar for nalgebra::Complex<f64> {}

impl OdeSystem for Reduced {
    fn dim(&self) -> usize {
        3 * self.segments() + 1
    }

    fn rhs(&self, z: &[f64], dz: &mut [f64]) {
        let l = self.chain.layout();
        let n = l.segments;
        let mut s = self.scratch.borrow_mut();
        let (y, dy, _) = &mut *s;
        expand_into(l, z, 0.0, y);
        self.chain.rhs(y, dy);
        for i in 1..=n {
            dz[i - 1] = dy[l.x(i)] - dy[l.x(i - 1)];
            dz[2 * n + i] = dy[l.voltage(i)];
        }
        for j in 0..=n {
            dz[n + j] = dy[l.v(j)];
        }
    }

    fn jacobian<J: JacobianWriter>(&self, z: &[f64], jac: &mut J) {
        let l = self.chain.layout();
        let n = l.segments;
        let mut s = self.scratch.borrow_mut();
        let (y, _, full) = &mut *s;
        expand_into(l, z, 0.0, y);
        full.data.fill(0.0);
        self.chain.jacobian(y, full);
        // Rows: S_i' = x_i' - x_(i-1)'; v_j' and V_i' as they are. Columns: d/dS_k sums
        // d/dx_m over the masses m >= k ahead of it (x_m = x_0 + S_1 + ... + S_m), one
        // running sum from the head backwards.
        for r in 0..=3 * n {
            let (plus, minus) = if r < n {
                (l.x(r + 1), Some(l.x(r)))
            } else if r <= 2 * n {
                (l.v(r - n), None)
            } else {
                (l.voltage(r - 2 * n), None)
            };
            let d = |col: usize| full.get(plus, col) - minus.map_or(0.0, |m| full.get(m, col));
            let mut add = |c: usize, v: f64| {
                if v != 0.0 {
                    jac.add(r, c, v);
                }
            };
            let mut suffix = 0.0;
            for k in (0..n).rev() {
                suffix += d(l.x(k + 1));
                add(k, suffix);
            }
            for j in 0..=n {
                add(n + j, d(l.v(j)));
            }
            for i in 1..=n {
                add(2 * n + i, d(l.voltage(i)));
            }
        }
    }
}

impl Reduced {
    /// The right-hand side at `z` as a vector.
    pub fn rhs_at(&self, z: &[f64]) -> DVector<f64> {
        let mut dz = vec![0.0; self.dim()];
        self.rhs(z, &mut dz);
        DVector::from_vec(dz)
    }

    /// The Jacobian at `z` as a dense matrix.
    pub fn jacobian_at(&self, z: &[f64]) -> DMatrix<f64> {
        let n = self.dim();
        let mut m = DenseMatrix::zeros(n);
        self.jacobian(z, &mut m);
        DMatrix::from_row_slice(n, n, &m.data)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use segment::model::{paper_rhs, Params};
    use segment::solver::jacobian_and_fd;

    #[test]
    fn one_segment_is_the_papers_four_state_system() {
        let p = Params::PAPER_FIG2;
        let r = Reduced::new(Chain::new(vec![p], Vec::new()));
        // z = (S, v0, v1, V) against (V, v_com, s, v_s).
        let z = [0.3, -1e-4, 2e-4, 0.7];
        let mut dz = [0.0; 4];
        r.rhs(&z, &mut dz);
        let paper = paper_rhs(&p, [z[3], 0.5 * (z[1] + z[2]), z[0], z[2] - z[1]]);
        let mapped = [dz[3], 0.5 * (dz[1] + dz[2]), dz[0], dz[2] - dz[1]];
        for (a, b) in mapped.iter().zip(paper) {
            assert!(
                (a - b).abs() <= 1e-12 * b.abs().max(1.0),
                "{mapped:?} vs {paper:?}"
            );
        }
    }

    fn chain3() -> Reduced {
        use segment::model::{Edge, Signal};
        let mut p2 = Params::PAPER_FIG2;
        p2.zeta = 3.0;
        let edges = vec![
            Edge {
                from: 1,
                to: 2,
                signal: Signal::Strain,
                gain: 5e3,
                delay: 0.0,
            },
            Edge {
                from: 3,
                to: 2,
                signal: Signal::Diffusive,
                gain: 40.0,
                delay: 0.0,
            },
        ];
        Reduced::new(Chain::new(
            vec![Params::PAPER_FIG2, p2, Params::PAPER_FIG2],
            edges,
        ))
    }

    #[test]
    fn the_analytic_jacobian_matches_finite_differences() {
        let r = chain3();
        let z = [0.2, -0.1, 0.4, 1e-4, -2e-4, 3e-4, 1e-4, 0.9, -1.2, 0.3];
        let (an, fd) = jacobian_and_fd(&r, &z);
        for (a, f) in an.data.iter().zip(&fd.data) {
            assert!((a - f).abs() <= 1e-5 * f.abs().max(1.0), "{a} vs {f}");
        }
    }

    #[test]
    fn second_and_third_derivatives_match_finite_differences_of_the_jacobian() {
        let r = chain3();
        let z = [0.2, -0.1, 0.4, 1e-4, -2e-4, 3e-4, 1e-4, 0.9, -1.2, 0.3];
        let n = z.len();
        let a: Vec<f64> = (0..n).map(|k| 0.3 + 0.1 * k as f64).collect();
        let b: Vec<f64> = (0..n).map(|k| 1.0 - 0.07 * k as f64).collect();
        let jv = |z: &[f64], v: &[f64]| -> Vec<f64> {
            let mut m = DenseMatrix::zeros(n);
            r.jacobian(z, &mut m);
            (0..n)
                .map(|i| (0..n).map(|j| m.get(i, j) * v[j]).sum())
                .collect()
        };
        let shifted = |h: f64| -> Vec<f64> { z.iter().zip(&a).map(|(z, a)| z + h * a).collect() };
        // B(a, b) = d/dh J(z + h a) b; C(a, a, b) = d^2/dh^2 J(z + h a) b.
        let h = 1e-8;
        let (jp, jm, j0) = (jv(&shifted(h), &b), jv(&shifted(-h), &b), jv(&z, &b));
        let mut second = vec![0.0; n];
        r.second(&z, &a, &b, &mut second);
        let h3 = 2e-6;
        let (kp, km) = (jv(&shifted(h3), &b), jv(&shifted(-h3), &b));
        let mut third = vec![0.0; n];
        r.third(&z, &a, &a, &b, &mut third);
        for k in 0..n {
            let fd2 = (jp[k] - jm[k]) / (2.0 * h);
            assert!(
                (second[k] - fd2).abs() <= 1e-4 * fd2.abs().max(1.0),
                "B[{k}] {} vs {fd2}",
                second[k]
            );
            let fd3 = (kp[k] - 2.0 * j0[k] + km[k]) / (h3 * h3);
            assert!(
                (third[k] - fd3).abs() <= 1e-3 * fd3.abs().max(1.0),
                "C[{k}] {} vs {fd3}",
                third[k]
            );
        }
    }
}
