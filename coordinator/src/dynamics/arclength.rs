//! Pseudo-arclength continuation of the zeros of `F: R^(m) -> R^(m-1)` (the last unknown
//! is the scaled parameter): tangent, Newton corrector on the hyperplane orthogonal to the
//! tangent, and step control (grow after easy corrections, halve after failed ones).

use nalgebra::{DMatrix, DVector};

/// A continuation problem: `m` unknowns, `m - 1` equations.
pub trait Problem {
    /// The residual `F(u)` and its Jacobian (`m - 1` rows, `m` columns).
    fn eval(&mut self, u: &DVector<f64>) -> Result<(DVector<f64>, DMatrix<f64>), String>;

    /// The residual alone (for chord iterations, when it is much cheaper).
    fn residual(&mut self, u: &DVector<f64>) -> Result<DVector<f64>, String> {
        Ok(self.eval(u)?.0)
    }
}

/// Step sizes and Newton settings.
#[derive(Clone, Copy, Debug)]
pub struct Steps {
    /// First step (in the scaled unknowns).
    pub initial: f64,
    /// Smallest step before the branch is given up.
    pub min: f64,
    /// Largest step.
    pub max: f64,
    /// Newton stops when the update's max-norm is below this.
    pub tol: f64,
    /// Newton iterations allowed per correction.
    pub max_iter: usize,
}

/// The unit tangent of the branch at a point with Jacobian `jac`, oriented along `prev`
/// (`[J; prev^T] t = [0; 1]`).
pub fn tangent(jac: &DMatrix<f64>, prev: &DVector<f64>) -> Option<DVector<f64>> {
    let m = jac.ncols();
    let mut a = DMatrix::zeros(m, m);
    a.view_mut((0, 0), (m - 1, m)).copy_from(jac);
    a.row_mut(m - 1).copy_from(&prev.transpose());
    let mut rhs = DVector::zeros(m);
    rhs[m - 1] = 1.0;
    let t = a.lu().solve(&rhs)?;
    let norm = t.norm();
    (norm.is_finite() && norm > 0.0).then(|| t / norm)
}

/// Newton's method on `F(u) = 0`, `t . (u - pred) = 0` from `pred`. Returns the point, its
/// Jacobian and the iterations used. With `chord`, every iteration uses that Jacobian
/// (the one of a nearby point) and only residuals are evaluated until convergence.
pub fn correct<P: Problem>(
    problem: &mut P,
    pred: &DVector<f64>,
    t: &DVector<f64>,
    steps: &Steps,
    chord: Option<&DMatrix<f64>>,
) -> Result<(DVector<f64>, DMatrix<f64>, usize), String> {
    let m = pred.len();
    let mut u = pred.clone();
    let extended = |jac: &DMatrix<f64>| {
        let mut a = DMatrix::zeros(m, m);
        a.view_mut((0, 0), (m - 1, m)).copy_from(jac);
        a.row_mut(m - 1).copy_from(&t.transpose());
        a.lu()
    };
    let fixed = chord.map(extended);
    for it in 1..=steps.max_iter {
        let (f, lu) = match &fixed {
            Some(_) => (problem.residual(&u)?, None),
            None => {
                let (f, jac) = problem.eval(&u)?;
                (f, Some(extended(&jac)))
            }
        };
        let mut r = DVector::zeros(m);
        r.rows_mut(0, m - 1).copy_from(&f);
        r[m - 1] = t.dot(&(&u - pred));
        let solver = lu.as_ref().or(fixed.as_ref()).expect("one of the two");
        let du = solver
            .solve(&r)
            .ok_or_else(|| "singular corrector matrix".to_string())?;
        u -= &du;
        if !u.iter().all(|x| x.is_finite()) {
            return Err("the corrector diverged".into());
        }
        if du.amax() < steps.tol {
            let (f, jac) = problem.eval(&u)?;
            if chord.is_some() && f.amax() > 1e3 * steps.tol {
                return Err("the chord iteration stalled".into());
            }
            return Ok((u, jac, it));
        }
    }
    Err(format!(
        "the corrector did not converge in {} iterations",
        steps.max_iter
    ))
}

/// One continuation step from `u` along `t` with step `ds`, shortened on failure; the
/// step to try next. `Err` when even `steps.min` fails (with the last reason).
pub fn advance<P: Problem>(
    problem: &mut P,
    u: &DVector<f64>,
    t: &DVector<f64>,
    ds: &mut f64,
    steps: &Steps,
    chord: Option<&DMatrix<f64>>,
) -> Result<(DVector<f64>, DMatrix<f64>), String> {
    loop {
        let pred = u + t * *ds;
        match correct(problem, &pred, t, steps, chord) {
            Ok((v, jac, iters)) => {
                if iters <= 4 {
                    *ds = (*ds * 1.5).min(steps.max);
                } else if iters >= steps.max_iter - 1 {
                    *ds = (*ds * 0.6).max(steps.min);
                }
                return Ok((v, jac));
            }
            Err(why) => {
                if *ds <= steps.min {
                    return Err(why);
                }
                *ds = (*ds * 0.5).max(steps.min);
            }
        }
    }
}

/// Locate a change of `test` between two points of a branch by bisection on the secant
/// between them, each trial corrected back onto the branch. `test` sees the corrected
/// point and its Jacobian; `flips` says whether its value differs from the one at `a`.
pub fn bisect<P, T>(
    problem: &mut P,
    a: &DVector<f64>,
    b: &DVector<f64>,
    steps: &Steps,
    iterations: usize,
    mut flips: T,
) -> Result<(DVector<f64>, DMatrix<f64>), String>
where
    P: Problem,
    T: FnMut(&DVector<f64>, &DMatrix<f64>) -> bool,
{
    let secant = b - a;
    let t = &secant / secant.norm();
    let (mut lo, mut hi) = (0.0, 1.0);
    let mut best = None;
    for _ in 0..iterations {
        let mid = 0.5 * (lo + hi);
        let pred = a + &secant * mid;
        let (u, jac, _) = correct(problem, &pred, &t, steps, None)?;
        if flips(&u, &jac) {
            hi = mid;
        } else {
            lo = mid;
        }
        best = Some((u, jac));
    }
    best.ok_or_else(|| "no bisection step".into())
}
