//! In-place factorisation of the Rosenbrock iteration matrix `E = fac I - J`
//! (`fac = 1 / (h gamma)`), allocated once and reused for every step.
//!
//! nalgebra's `LU` allocates its permutation for dynamically sized matrices on every
//! factorisation; the step of the integrator must not allocate, so the factorisations
//! here work on storage owned by the solver (their results are checked against nalgebra in
//! the tests).

use super::JacobianWriter;

/// The iteration matrix was singular to working precision.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Singular;

/// A linear solver for `(fac I - J) x = b` that owns the Jacobian storage.
pub trait LinearSolver {
    /// The Jacobian storage the system writes into.
    type Jacobian: JacobianWriter;
    /// Zero the Jacobian storage and hand it out for filling.
    fn jacobian_mut(&mut self) -> &mut Self::Jacobian;
    /// Factor `fac I - J` with the Jacobian as last filled.
    fn factor(&mut self, fac: f64) -> Result<(), Singular>;
    /// Solve in place with the last factorisation.
    fn solve(&self, b: &mut [f64]);
    /// A short description for reports (`dense`, `banded (kl = 5, ku = 4)`, ...).
    fn describe(&self) -> String;
}

/// Dense LU with partial pivoting (row-major, for small systems). `clone_from` reuses the
/// target's storage.
#[derive(Debug)]
pub struct DenseLu {
    n: usize,
    jac: super::DenseMatrix,
    lu: Vec<f64>,
    piv: Vec<usize>,
}

impl Clone for DenseLu {
    fn clone(&self) -> Self {
        DenseLu {
            n: self.n,
            jac: self.jac.clone(),
            lu: self.lu.clone(),
            piv: self.piv.clone(),
        }
    }

    fn clone_from(&mut self, src: &Self) {
        self.n = src.n;
        self.jac.clone_from(&src.jac);
        self.lu.clone_from(&src.lu);
        self.piv.clone_from(&src.piv);
    }
}

impl DenseLu {
    /// Storage for an `n x n` system.
    pub fn new(n: usize) -> Self {
        DenseLu {
            n,
            jac: super::DenseMatrix::zeros(n),
            lu: vec![0.0; n * n],
            piv: vec![0; n],
        }
    }
}

impl LinearSolver for DenseLu {
    type Jacobian = super::DenseMatrix;

    fn jacobian_mut(&mut self) -> &mut Self::Jacobian {
        self.jac.data.fill(0.0);
        &mut self.jac
    }

    fn factor(&mut self, fac: f64) -> Result<(), Singular> {
        let n = self.n;
        let a = &mut self.lu;
        for (dst, &src) in a.iter_mut().zip(&self.jac.data) {
            *dst = -src;
        }
        for i in 0..n {
            a[i * n + i] += fac;
        }
        for k in 0..n {
            let mut p = k;
            let mut best = a[k * n + k].abs();
            for r in k + 1..n {
                let v = a[r * n + k].abs();
                if v > best {
                    best = v;
                    p = r;
                }
            }
            if best == 0.0 || !best.is_finite() {
                return Err(Singular);
            }
            self.piv[k] = p;
            if p != k {
                for c in 0..n {
                    a.swap(k * n + c, p * n + c);
                }
            }
            let inv = 1.0 / a[k * n + k];
            for r in k + 1..n {
                let m = a[r * n + k] * inv;
                a[r * n + k] = m;
                if m != 0.0 {
                    for c in k + 1..n {
                        a[r * n + c] -= m * a[k * n + c];
                    }
                }
            }
        }
        Ok(())
    }

    fn solve(&self, b: &mut [f64]) {
        let n = self.n;
        let a = &self.lu;
        for k in 0..n {
            b.swap(k, self.piv[k]);
        }
        for r in 1..n {
            let mut s = b[r];
            for c in 0..r {
                s -= a[r * n + c] * b[c];
            }
            b[r] = s;
        }
        for r in (0..n).rev() {
            let mut s = b[r];
            for c in r + 1..n {
                s -= a[r * n + c] * b[c];
            }
            b[r] = s / a[r * n + r];
        }
    }

    fn describe(&self) -> String {
        format!("dense LU ({0} x {0})", self.n)
    }
}

/// Dense LU with partial pivoting for a compile-time size `D` (the paper's single
/// segment has `D = 5`): the loops unroll and the storage lives inline.
#[derive(Clone, Debug)]
pub struct FixedLu<const D: usize> {
    jac: FixedMatrix<D>,
    lu: [[f64; D]; D],
    inv_diag: [f64; D],
    piv: [usize; D],
}

/// A `D x D` row-major matrix on the stack, as a [`JacobianWriter`].
#[derive(Clone, Debug, PartialEq)]
pub struct FixedMatrix<const D: usize>(pub [[f64; D]; D]);

impl<const D: usize> JacobianWriter for FixedMatrix<D> {
    #[inline]
    fn add(&mut self, row: usize, col: usize, value: f64) {
        self.0[row][col] += value;
    }
}

impl<const D: usize> Default for FixedLu<D> {
    fn default() -> Self {
        FixedLu {
            jac: FixedMatrix([[0.0; D]; D]),
            lu: [[0.0; D]; D],
            inv_diag: [0.0; D],
            piv: [0; D],
        }
    }
}

impl<const D: usize> LinearSolver for FixedLu<D> {
    type Jacobian = FixedMatrix<D>;

    fn jacobian_mut(&mut self) -> &mut Self::Jacobian {
        self.jac.0 = [[0.0; D]; D];
        &mut self.jac
    }

    fn factor(&mut self, fac: f64) -> Result<(), Singular> {
        let a = &mut self.lu;
        for r in 0..D {
            for c in 0..D {
                a[r][c] = -self.jac.0[r][c];
            }
            a[r][r] += fac;
        }
        for k in 0..D {
            let mut p = k;
            let mut best = a[k][k].abs();
            for (r, row) in a.iter().enumerate().skip(k + 1) {
                if row[k].abs() > best {
                    best = row[k].abs();
                    p = r;
                }
            }
            if best == 0.0 || !best.is_finite() {
                return Err(Singular);
            }
            self.piv[k] = p;
            a.swap(k, p);
            let pivot_row = a[k];
            let inv = 1.0 / pivot_row[k];
            self.inv_diag[k] = inv;
            for row in a.iter_mut().skip(k + 1) {
                let m = row[k] * inv;
                row[k] = m;
                for c in k + 1..D {
                    row[c] -= m * pivot_row[c];
                }
            }
        }
        Ok(())
    }

    fn solve(&self, b: &mut [f64]) {
        let b: &mut [f64; D] = b.try_into().expect("right-hand side of the solver's size");
        let a = &self.lu;
        for k in 0..D {
            b.swap(k, self.piv[k]);
        }
        for r in 1..D {
            let mut s = b[r];
            for c in 0..r {
                s -= a[r][c] * b[c];
            }
            b[r] = s;
        }
        for r in (0..D).rev() {
            let mut s = b[r];
            for c in r + 1..D {
                s -= a[r][c] * b[c];
            }
            b[r] = s * self.inv_diag[r];
        }
    }

    fn describe(&self) -> String {
        format!("fixed-size LU ({D} x {D})")
    }
}

/// A band matrix with `kl` sub- and `ku` super-diagonals, row-major: row `r` stores
/// columns `r - kl ..= r + ku` (as a [`JacobianWriter`]).
#[derive(Clone, Debug, PartialEq)]
pub struct BandMatrix {
    n: usize,
    kl: usize,
    ku: usize,
    data: Vec<f64>,
}

impl BandMatrix {
    /// An `n x n` zero band matrix.
    pub fn zeros(n: usize, kl: usize, ku: usize) -> Self {
        BandMatrix {
            n,
            kl,
            ku,
            data: vec![0.0; n * (kl + ku + 1)],
        }
    }
    /// Entry (`row`, `col`) (zero outside the band).
    pub fn get(&self, row: usize, col: usize) -> f64 {
        if col + self.kl < row || col > row + self.ku {
            0.0
        } else {
            self.data[row * (self.kl + self.ku + 1) + col + self.kl - row]
        }
    }
}

impl JacobianWriter for BandMatrix {
    #[inline]
    fn add(&mut self, row: usize, col: usize, value: f64) {
        // A hard check: an entry outside the band would silently land in another row.
        assert!(
            col + self.kl >= row && col <= row + self.ku,
            "entry ({row}, {col}) outside the band ({}, {})",
            self.kl,
            self.ku
        );
        self.data[row * (self.kl + self.ku + 1) + col + self.kl - row] += value;
    }
}

/// Banded LU with partial pivoting (the scheme of LAPACK's `dgbtrf`/`dgbtrs`: row swaps
/// touch only the columns not yet eliminated, so the solve interleaves swaps and
/// elimination). Cost `O(n kl (kl + ku))` per factorisation, `O(n (2 kl + ku))` per solve.
#[derive(Clone, Debug)]
pub struct BandedLu {
    n: usize,
    kl: usize,
    ku: usize,
    /// Row `r` stores columns `r - kl ..= r + ku + kl` (room for the fill-in of pivoting).
    width: usize,
    jac: BandMatrix,
    lu: Vec<f64>,
    /// The multipliers of column `k` (rows `k + 1 ..= k + kl`), contiguous per column.
    lower: Vec<f64>,
    inv_diag: Vec<f64>,
    piv: Vec<usize>,
}

impl BandedLu {
    /// Storage for an `n x n` system with `kl` sub- and `ku` super-diagonals.
    pub fn new(n: usize, kl: usize, ku: usize) -> Self {
        let width = 2 * kl + ku + 1;
        BandedLu {
            n,
            kl,
            ku,
            width,
            jac: BandMatrix::zeros(n, kl, ku),
            lu: vec![0.0; n * width],
            lower: vec![0.0; n * kl],
            inv_diag: vec![0.0; n],
            piv: vec![0; n],
        }
    }

    #[inline]
    fn at(&self, r: usize, c: usize) -> usize {
        r * self.width + c + self.kl - r
    }
}

impl LinearSolver for BandedLu {
    type Jacobian = BandMatrix;

    fn jacobian_mut(&mut self) -> &mut Self::Jacobian {
        self.jac.data.fill(0.0);
        &mut self.jac
    }

    fn factor(&mut self, fac: f64) -> Result<(), Singular> {
        let (n, kl, ku) = (self.n, self.kl, self.ku);
        let jw = kl + ku + 1;
        self.lu.fill(0.0);
        for r in 0..n {
            let lo = r.saturating_sub(kl);
            let hi = (r + ku).min(n - 1);
            for c in lo..=hi {
                let dst = self.at(r, c);
                self.lu[dst] = -self.jac.data[r * jw + c + kl - r];
            }
            let d = self.at(r, r);
            self.lu[d] += fac;
        }
        for k in 0..n {
            let last_row = (k + kl).min(n - 1);
            let last_col = (k + ku + kl).min(n - 1);
            let mut p = k;
            let mut best = self.lu[self.at(k, k)].abs();
            for r in k + 1..=last_row {
                let v = self.lu[self.at(r, k)].abs();
                if v > best {
                    best = v;
                    p = r;
                }
            }
            if best == 0.0 || !best.is_finite() {
                return Err(Singular);
            }
            self.piv[k] = p;
            if p != k {
                for c in k..=last_col {
                    let (a, b) = (self.at(k, c), self.at(p, c));
                    self.lu.swap(a, b);
                }
            }
            let inv = 1.0 / self.lu[self.at(k, k)];
            self.inv_diag[k] = inv;
            let rk = self.at(k, 0);
            for r in k + 1..=last_row {
                let ir = self.at(r, k);
                let m = self.lu[ir] * inv;
                self.lu[ir] = m;
                self.lower[k * kl + (r - k - 1)] = m;
                if m != 0.0 {
                    // Row offsets are affine in the column: at(r, c) = at(r, 0) + c, and row
                    // k lies before row r in storage.
                    let rr = self.at(r, 0);
                    let (head, tail) = self.lu.split_at_mut(rr + k + 1);
                    let pivot_row = &head[rk + k + 1..=rk + last_col];
                    let row = &mut tail[..last_col - k];
                    for (a, p) in row.iter_mut().zip(pivot_row) {
                        *a -= m * p;
                    }
                }
            }
        }
        Ok(())
    }

    fn solve(&self, b: &mut [f64]) {
        let (n, kl, ku) = (self.n, self.kl, self.ku);
        for k in 0..n {
            b.swap(k, self.piv[k]);
            let bk = b[k];
            let end = (k + kl).min(n - 1);
            if bk != 0.0 && end > k {
                let l = &self.lower[k * kl..k * kl + (end - k)];
                for (x, m) in b[k + 1..=end].iter_mut().zip(l) {
                    *x -= m * bk;
                }
            }
        }
        for r in (0..n).rev() {
            let end = (r + ku + kl).min(n - 1);
            let base = self.at(r, 0);
            let u = &self.lu[base + r + 1..=base + end];
            let s: f64 = u.iter().zip(&b[r + 1..=end]).map(|(a, x)| a * x).sum();
            b[r] = (b[r] - s) * self.inv_diag[r];
        }
    }

    fn describe(&self) -> String {
        format!(
            "banded LU ({0} x {0}, kl = {1}, ku = {2})",
            self.n, self.kl, self.ku
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pseudo_random(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }

    #[test]
    fn dense_lu_solves_like_nalgebra() {
        let mut seed = 7;
        for n in [1usize, 2, 5, 11, 26] {
            let mut lu = DenseLu::new(n);
            let jac = lu.jacobian_mut();
            for r in 0..n {
                for c in 0..n {
                    jac.add(r, c, pseudo_random(&mut seed) * 10.0);
                }
            }
            let fac = 0.7;
            let mut e = nalgebra::DMatrix::<f64>::zeros(n, n);
            for r in 0..n {
                for c in 0..n {
                    e[(r, c)] = if r == c { fac } else { 0.0 } - lu.jac.get(r, c);
                }
            }
            let b: Vec<f64> = (0..n).map(|_| pseudo_random(&mut seed)).collect();
            let expected = e
                .lu()
                .solve(&nalgebra::DVector::from_vec(b.clone()))
                .unwrap();
            lu.factor(fac).unwrap();
            let mut x = b;
            lu.solve(&mut x);
            for i in 0..n {
                assert!(
                    (x[i] - expected[i]).abs() <= 1e-10 * expected[i].abs().max(1.0),
                    "n={n} i={i}: {} vs {}",
                    x[i],
                    expected[i]
                );
            }
        }
    }

    #[test]
    fn banded_lu_solves_like_dense_lu() {
        let mut seed = 11;
        for (n, kl, ku) in [
            (1usize, 0usize, 0usize),
            (5, 4, 4),
            (26, 5, 4),
            (40, 8, 3),
            (77, 2, 7),
        ] {
            let mut band = BandedLu::new(n, kl, ku);
            let mut dense = DenseLu::new(n);
            let (jb, jd) = (band.jacobian_mut(), dense.jacobian_mut());
            for r in 0..n {
                for c in r.saturating_sub(kl)..=(r + ku).min(n - 1) {
                    // Weak diagonal, so that partial pivoting really swaps rows.
                    let v = pseudo_random(&mut seed) * if r == c { 0.1 } else { 10.0 };
                    jb.add(r, c, v);
                    jd.add(r, c, v);
                }
            }
            let fac = 0.3;
            band.factor(fac).unwrap();
            dense.factor(fac).unwrap();
            let b: Vec<f64> = (0..n).map(|_| pseudo_random(&mut seed)).collect();
            let (mut xb, mut xd) = (b.clone(), b);
            band.solve(&mut xb);
            dense.solve(&mut xd);
            for i in 0..n {
                assert!(
                    (xb[i] - xd[i]).abs() <= 1e-9 * xd[i].abs().max(1.0),
                    "n={n} kl={kl} ku={ku} i={i}: banded {} vs dense {}",
                    xb[i],
                    xd[i]
                );
            }
        }
    }

    #[test]
    fn singular_matrix_is_reported() {
        let mut lu = DenseLu::new(2);
        let j = lu.jacobian_mut();
        j.add(0, 0, 1.0);
        j.add(1, 1, 1.0);
        assert_eq!(lu.factor(1.0), Err(Singular));
    }
}
