//! Branches of equilibria: Newton from seeds, pseudo-arclength continuation, eigenvalues,
//! and the bifurcations where they change (folds, branch points, Hopf points with the
//! first Lyapunov coefficient).

use nalgebra::linalg::{balancing, Schur};
use nalgebra::{Complex as C64, DMatrix, DVector, Dyn};
use serde::Serialize;

use segment::solver::OdeSystem;

use super::arclength::{self, Problem, Steps};
use super::{sorted_by, Complex, Family, Reduced};

/// One point of a branch of equilibria.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Equilibrium {
    /// The parameter.
    pub value: f64,
    /// The reduced state `(S_1..S_N, v_0..v_N, V_1..V_N)`.
    pub state: Vec<f64>,
    /// Eigenvalues of the Jacobian, largest real part first.
    pub eigenvalues: Vec<Complex>,
    /// Eigenvalues with positive real part.
    pub unstable: usize,
    /// All eigenvalues in the open left half plane.
    pub stable: bool,
}

impl Equilibrium {
    /// max |S_i| at this equilibrium.
    pub fn max_abs_strain(&self) -> f64 {
        max_abs(&self.state[..(self.state.len() - 1) / 3])
    }

    /// max |V_i| at this equilibrium.
    pub fn max_abs_voltage(&self) -> f64 {
        max_abs(&self.state[2 * (self.state.len() - 1) / 3 + 1..])
    }
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

/// A detected bifurcation.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Bifurcation {
    /// `fold`, `branch_point`, `hopf` (equilibria); `fold_of_cycles`,
    /// `period_doubling`, `torus`, `branch_end` (periodic orbits).
    pub kind: &'static str,
    /// The parameter where it was located.
    pub value: f64,
    /// The branch it lies on (index into `branches`).
    pub branch: usize,
    /// What shows it, kind by kind (eigenvalues, Lyapunov coefficient, multipliers, fits).
    pub evidence: serde_json::Value,
}

/// The equilibrium problem `f(z; p) = 0` in unknowns `(z, p / scale)`.
pub struct EqProblem<'a> {
    family: &'a Family,
    scale: f64,
    n: usize,
}

impl<'a> EqProblem<'a> {
    /// The problem of `family`; the parameter is scaled by `scale` in the unknowns.
    pub fn new(family: &'a Family, scale: f64) -> Self {
        let n = 3 * family.base().segments() + 1;
        EqProblem { family, scale, n }
    }

    fn system(&self, p: f64) -> Result<Reduced, String> {
        self.family.system_at(p)
    }
}

impl Problem for EqProblem<'_> {
    fn eval(&mut self, u: &DVector<f64>) -> Result<(DVector<f64>, DMatrix<f64>), String> {
        let n = self.n;
        let p = u[n] * self.scale;
        let z: Vec<f64> = u.rows(0, n).iter().copied().collect();
        let sys = self.system(p)?;
        let f = sys.rhs_at(&z);
        let mut jac = DMatrix::zeros(n, n + 1);
        jac.view_mut((0, 0), (n, n)).copy_from(&sys.jacobian_at(&z));
        let dp = 1e-6 * self.scale;
        let (fp, fm) = (
            self.system(p + dp)?.rhs_at(&z),
            self.system(p - dp)?.rhs_at(&z),
        );
        jac.set_column(n, &((fp - fm) * (self.scale / (2.0 * dp))));
        Ok((f, jac))
    }
}

/// Newton's method for an equilibrium of `sys` from `z`.
pub fn newton(sys: &Reduced, z: &[f64]) -> Option<Vec<f64>> {
    let mut z = DVector::from_column_slice(z);
    for _ in 0..50 {
        let f = sys.rhs_at(z.as_slice());
        let dz = sys.jacobian_at(z.as_slice()).lu().solve(&f)?;
        z -= &dz;
        if !z.iter().all(|x| x.is_finite()) {
            return None;
        }
        if dz.amax() < 1e-12 * z.amax().max(1.0) {
            let f = sys.rhs_at(z.as_slice());
            return (f.amax() < 1e-8).then(|| z.iter().copied().collect());
        }
    }
    None
}

/// Seeds for the equilibria of a chain: the origin, the uniform outer-branch states
/// `V_i = +-sqrt(max(pi_l - 2 pi_s pi_v, 0) / pi_c)`, `S_i = 2 pi_v V_i` (the force
/// balance of a chain at rest), and the topology's own initial voltages.
pub fn seeds(sys: &Reduced, v0: &[f64]) -> Vec<Vec<f64>> {
    let n = sys.segments();
    let dim = sys.dim();
    let mut out = vec![vec![0.0; dim]];
    for sign in [1.0, -1.0] {
        let mut z = vec![0.0; dim];
        for i in 1..=n {
            let p = sys.chain().params(i);
            let v = sign * ((p.pi_l - 2.0 * p.pi_s * p.pi_v).max(0.0) / p.pi_c).sqrt();
            z[sys.voltage(i)] = v;
            z[sys.strain(i)] = 2.0 * p.pi_v * v;
        }
        out.push(z);
    }
    let mut z = vec![0.0; dim];
    for i in 1..=n {
        z[sys.voltage(i)] = v0[i - 1];
        let p = sys.chain().params(i);
        z[sys.strain(i)] = 2.0 * p.pi_v * v0[i - 1];
    }
    out.push(z);
    out
}

/// The distinct equilibria Newton finds from [`seeds`].
pub fn find(sys: &Reduced, v0: &[f64]) -> Vec<Vec<f64>> {
    let mut found: Vec<Vec<f64>> = Vec::new();
    for s in seeds(sys, v0) {
        if let Some(z) = newton(sys, &s) {
            let new = found.iter().all(|f| super::distance(f, &z) > 1e-7);
            if new {
                found.push(z);
            }
        }
    }
    found
}

/// Eigenvalues of `jac` (a square matrix).
///
/// nalgebra's Francis QR (`complex_eigenvalues`) iterates without a cap, and it deflates
/// only when a subdiagonal entry falls below `eps` times the neighbouring diagonal entries:
/// relative to them, so eigenvalues at 0 (the paper's parameters sit on the pitchfork of
/// the rest state, pi_s pi_v = pi_l / 2) are hard to split off. On chain4_direct's rest
/// states it ran for seconds per matrix: 795 s for 26 continuation points. Here the
/// matrix is balanced (a diagonal similarity: the same eigenvalues, rows and columns of
/// comparable size) and shifted by its largest entry sigma, so the deflation test is
/// relative to |m|, as LAPACK's is. The iterations are capped; a capped failure is
/// retried from the Hessenberg forms of fixed Householder reflections of the matrix
/// (orthogonal similarities), then with the deflation tolerance loosened to 1e-13 and
/// 1e-11 of |m| (chain4_direct's rest states need 1e-13).
pub fn eigenvalues(jac: &DMatrix<f64>) -> Vec<C64<f64>> {
    let n = jac.nrows();
    let mut m = jac.clone();
    balancing::balance_parlett_reinsch(&mut m);
    let sigma = m.amax().max(f64::MIN_POSITIVE);
    // The shifted start of attempt k: m itself, or H m H for the k-th reflection H.
    let start = |k: usize| -> DMatrix<f64> {
        let shift = DMatrix::identity(n, n) * sigma;
        if k == 0 {
            return &m + shift;
        }
        let u = DVector::from_fn(n, |i, _| 1.0 + ((i * k) % 7) as f64);
        let h = DMatrix::identity(n, n) - (&u * u.transpose()) * (2.0 / u.norm_squared());
        &h * &m * &h + shift
    };
    let unshift = |s: Schur<f64, Dyn>| -> Vec<C64<f64>> {
        s.complex_eigenvalues()
            .iter()
            .map(|e| C64::new(e.re - sigma, e.im))
            .collect()
    };
    let cap = 100 * n.max(1);
    for eps in [f64::EPSILON, 1e-13, 1e-11] {
        for k in 0..=4 {
            if let Some(s) = Schur::try_new(start(k), eps, cap) {
                return unshift(s);
            }
        }
    }
    // Every capped attempt failed: the uncapped iteration.
    unshift(Schur::new(start(0)))
}

fn point(value: f64, z: &[f64], jac: &DMatrix<f64>) -> Equilibrium {
    let ev = eigenvalues(jac);
    let unstable = ev.iter().filter(|e| e.re > 0.0).count();
    Equilibrium {
        value,
        state: z.to_vec(),
        stable: ev.iter().all(|e| e.re < 0.0),
        unstable,
        eigenvalues: sorted_by(ev, |c| c.re),
    }
}

/// A branch of equilibria and why it ended.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EqBranch {
    /// The points in continuation order.
    pub points: Vec<Equilibrium>,
    /// Why the branch ended.
    pub end: String,
}

/// Continue the equilibrium `z0` at `from` towards `to`; bifurcations found on the way
/// are pushed to `found` with branch index `index`.
pub fn continue_branch(
    family: &Family,
    z0: &[f64],
    from: f64,
    to: f64,
    max_points: usize,
    index: usize,
    found: &mut Vec<Bifurcation>,
) -> EqBranch {
    let scale = from.abs().max(to.abs()).max(1e-12);
    let n = z0.len();
    let mut problem = EqProblem::new(family, scale);
    let steps = Steps {
        initial: 0.01 * (to - from).abs() / scale,
        min: 1e-9,
        max: 0.05 * (to - from).abs() / scale,
        tol: 1e-10,
        max_iter: 12,
    };
    let (lo, hi) = (from.min(to), from.max(to));
    let mut u = DVector::from_iterator(n + 1, z0.iter().copied().chain([from / scale]));
    let mut points = Vec::new();
    let (_, mut jac) = match problem.eval(&u) {
        Ok(x) => x,
        Err(why) => return EqBranch { points, end: why },
    };
    let mut prev = DVector::zeros(n + 1);
    prev[n] = (to - from).signum();
    let Some(mut t) = arclength::tangent(&jac, &prev) else {
        return EqBranch {
            points,
            end: "no tangent at the first point".into(),
        };
    };
    let jz = |j: &DMatrix<f64>| j.view((0, 0), (n, n)).into_owned();
    points.push(point(from, z0, &jz(&jac)));
    let mut ds = steps.initial;
    let end = loop {
        if points.len() >= max_points {
            break format!("stopped after {max_points} points (--max-points)");
        }
        let (v, vjac) = match arclength::advance(&mut problem, &u, &t, &mut ds, &steps, None) {
            Ok(x) => x,
            Err(why) => {
                break format!(
                    "cannot continue beyond {} = {}: {why}",
                    family.key(),
                    u[n] * scale
                )
            }
        };
        let Some(vt) = arclength::tangent(&vjac, &t) else {
            break "no tangent (singular extended Jacobian)".into();
        };
        let p = v[n] * scale;
        let unstable_of =
            |j: &DMatrix<f64>| eigenvalues(&jz(j)).iter().filter(|e| e.re > 0.0).count();
        let (ca, cb) = (unstable_of(&jac), unstable_of(&vjac));
        let mut branch_point = false;
        if ca != cb {
            // Located where the count of unstable eigenvalues changes; the eigenvalues
            // nearest the imaginary axis there say which bifurcation it is.
            if let Ok((w, wjac)) = arclength::bisect(&mut problem, &u, &v, &steps, 40, |_, j| {
                unstable_of(j) != ca
            }) {
                let ev = eigenvalues(&jz(&wjac));
                let nearest = ev
                    .iter()
                    .copied()
                    .min_by(|x, y| x.re.abs().total_cmp(&y.re.abs()))
                    .expect("a nonempty spectrum");
                let scale_ev = ev.iter().map(|e| e.norm()).fold(0.0, f64::max).max(1.0);
                // A pair whose frequency is not resolved against the spectrum is a real
                // pair meeting (a Bogdanov-Takens-like degeneracy), not a Hopf point.
                if nearest.im.abs() > 1e-7 * scale_ev {
                    found.push(hopf(&problem, &w, &jz(&wjac), index, scale, n, (ca, cb)));
                } else {
                    let fold = t[n].signum() != vt[n].signum();
                    branch_point = !fold;
                    found.push(Bifurcation {
                        kind: if fold { "fold" } else { "branch_point" },
                        value: w[n] * scale,
                        branch: index,
                        evidence: serde_json::json!({
                            "state": w.rows(0, n).iter().collect::<Vec<_>>(),
                            "eigenvalue_nearest_zero": [nearest.re, nearest.im],
                            "unstable_before": ca,
                            "unstable_after": cb,
                        }),
                    });
                }
            }
        }
        if p < lo || p > hi {
            // The last step left the range: end on its edge.
            let edge = if p < lo { lo } else { hi };
            if let Ok(sys) = problem.system(edge) {
                let guess: Vec<f64> = v.rows(0, n).iter().copied().collect();
                if let Some(z) = newton(&sys, &guess) {
                    let j = sys.jacobian_at(&z);
                    points.push(point(edge, &z, &j));
                }
            }
            break "reached the end of the range".into();
        }
        let z: Vec<f64> = v.rows(0, n).iter().copied().collect();
        points.push(point(p, &z, &jz(&vjac)));
        if branch_point {
            break format!(
                "a branch point at {} = {p}: the branches through it are followed from their \
                 own seeds",
                family.key()
            );
        }
        u = v;
        jac = vjac;
        t = vt;
    };
    EqBranch { points, end }
}

#[allow(clippy::too_many_arguments)]
fn hopf(
    problem: &EqProblem<'_>,
    w: &DVector<f64>,
    a: &DMatrix<f64>,
    index: usize,
    scale: f64,
    n: usize,
    counts: (usize, usize),
) -> Bifurcation {
    let value = w[n] * scale;
    let z: Vec<f64> = w.rows(0, n).iter().copied().collect();
    let ev = eigenvalues(a);
    // The complex pair nearest the imaginary axis.
    let pair = ev
        .iter()
        .filter(|e| e.im > 0.0)
        .min_by(|x, y| x.re.abs().total_cmp(&y.re.abs()))
        .copied();
    let (l1, mode) = match (pair, problem.system(value)) {
        (Some(pair), Ok(sys)) => (
            first_lyapunov(
                a,
                pair.im,
                |x, y| {
                    let mut out = vec![C64::new(0.0, 0.0); n];
                    sys.second(&z, x, y, &mut out);
                    out
                },
                |x, y, v| {
                    let mut out = vec![C64::new(0.0, 0.0); n];
                    sys.third(&z, x, y, v, &mut out);
                    out
                },
            ),
            hopf_mode(a, pair.im, &sys),
        ),
        _ => (None, None),
    };
    let criticality = match l1 {
        Some(l) if l < 0.0 => "supercritical",
        Some(l) if l > 0.0 => "subcritical",
        _ => "undetermined",
    };
    Bifurcation {
        kind: "hopf",
        value,
        branch: index,
        evidence: serde_json::json!({
            "state": z,
            "eigenvalue": pair.map(|c| [c.re, c.im]),
            "omega": pair.map(|c| c.im),
            "period_at_onset": pair.map(|c| 2.0 * std::f64::consts::PI / c.im),
            "first_lyapunov_coefficient": l1,
            "criticality": criticality,
            "unstable_before": counts.0,
            "unstable_after": counts.1,
            "mode": mode,
        }),
    }
}

/// How far (in cycles) a lag may be from 0 or 1/2 and still count as in phase or in
/// anti-phase.
const LOCKED_PATTERN: f64 = 0.02;

/// A segment whose voltage amplitude in a Hopf mode is below this fraction of the largest
/// takes no part in the pattern.
const QUIET_SEGMENT: f64 = 1e-2;

/// The oscillation a Hopf point starts: the eigenvector `q` of `a` for `i omega` (the
/// right singular vector of `a - i omega I` of least singular value). Near the Hopf point
/// the orbit is `z* + eps Re(q e^(i omega t))`, so segment `i`'s voltage has amplitude
/// `|q_V_i|` (written relative to the largest) and phase `arg q_V_i`; segment `i+1` lags
/// segment `i` by `(arg q_V_i - arg q_V_(i+1)) / 2 pi` cycles (wrapped to `[-0.5, 0.5)`,
/// positive when `i+1` peaks after `i`: the sign convention of the gait's `phase_lags`).
/// The pattern, over the segments whose amplitude is at least [`QUIET_SEGMENT`] of the
/// largest (`active`): `localized` (one segment), `synchronous` (every lag between active
/// neighbours within [`LOCKED_PATTERN`] of 0), `anti-phase` (of 1/2), `travelling
/// tail-to-head` or `head-to-tail` (every lag of one sign and none near 0), or `mixed`.
/// `residual` is `|a q - i omega q| / (|a| |q|)`. `None` for one segment or when the
/// vector cannot be found.
pub fn hopf_mode(a: &DMatrix<f64>, omega: f64, sys: &Reduced) -> Option<serde_json::Value> {
    let n = a.nrows();
    let segments = sys.segments();
    if segments < 2 {
        return None;
    }
    let ac = a.map(|x| C64::new(x, 0.0));
    let iw = C64::new(0.0, omega);
    let svd = (&ac - DMatrix::<C64<f64>>::identity(n, n) * iw).svd(false, true);
    let v_t = svd.v_t?;
    let k = svd
        .singular_values
        .iter()
        .enumerate()
        .min_by(|x, y| x.1.total_cmp(y.1))?
        .0;
    // The right singular vector is the conjugate of row k of V^H.
    let q = DVector::<C64<f64>>::from_fn(n, |j, _| v_t[(k, j)].conj());
    let residual = (&ac * &q - &q * iw).norm() / (a.norm().max(f64::MIN_POSITIVE) * q.norm());
    let volts: Vec<C64<f64>> = (1..=segments).map(|i| q[sys.voltage(i)]).collect();
    let largest = volts.iter().map(|v| v.norm()).fold(0.0, f64::max);
    if largest.is_nan() || largest <= 0.0 {
        return None;
    }
    let active: Vec<usize> = (0..segments)
        .filter(|&i| volts[i].norm() >= QUIET_SEGMENT * largest)
        .collect();
    let tau = std::f64::consts::TAU;
    let wrap = |x: f64| x - (x + 0.5).floor();
    let lag = |i: usize, j: usize| wrap((volts[i].arg() - volts[j].arg()) / tau);
    let lags: Vec<f64> = (1..segments).map(|i| lag(i - 1, i)).collect();
    let active_lags: Vec<f64> = active.windows(2).map(|w| lag(w[0], w[1])).collect();
    let near = |x: f64, c: f64| (x.abs() - c).abs() <= LOCKED_PATTERN;
    let pattern = if active.len() == 1 {
        "localized"
    } else if active_lags.iter().all(|&l| near(l, 0.0)) {
        "synchronous"
    } else if active_lags.iter().all(|&l| near(l, 0.5)) {
        "anti-phase"
    } else if active_lags.iter().all(|&l| l > LOCKED_PATTERN) {
        "travelling tail-to-head"
    } else if active_lags.iter().all(|&l| l < -LOCKED_PATTERN) {
        "travelling head-to-tail"
    } else {
        "mixed"
    };
    let first = active[0];
    Some(serde_json::json!({
        "voltage_amplitudes": volts.iter().map(|v| v.norm() / largest).collect::<Vec<_>>(),
        "voltage_phases": (0..segments).map(|i| lag(first, i)).collect::<Vec<_>>(),
        "lags": lags,
        "active": active.iter().map(|i| i + 1).collect::<Vec<_>>(),
        "pattern": pattern,
        "residual": residual,
    }))
}

/// The first Lyapunov coefficient at a Hopf point (Kuznetsov, *Elements of Applied
/// Bifurcation Theory*, eq. (10.52) in n dimensions): `a` the Jacobian with eigenvalues
/// `+-i omega`, `b` and `c` the second and third derivatives of the right-hand side as
/// multilinear forms. Negative: supercritical (a stable cycle is born); positive:
/// subcritical.
pub fn first_lyapunov<B, Cf>(a: &DMatrix<f64>, omega: f64, b: B, c: Cf) -> Option<f64>
where
    B: Fn(&[C64<f64>], &[C64<f64>]) -> Vec<C64<f64>>,
    Cf: Fn(&[C64<f64>], &[C64<f64>], &[C64<f64>]) -> Vec<C64<f64>>,
{
    let n = a.nrows();
    let i = C64::new(0.0, 1.0);
    let ac: DMatrix<C64<f64>> = a.map(|x| C64::new(x, 0.0));
    let id = DMatrix::<C64<f64>>::identity(n, n);
    // Null vectors by inverse iteration: A q = i omega q, A^T p = -i omega p.
    let null = |m: DMatrix<C64<f64>>| -> Option<DVector<C64<f64>>> {
        let lu = m.lu();
        let mut x = DVector::from_fn(n, |k, _| C64::new(1.0 + 0.1 * k as f64, 0.3));
        for _ in 0..6 {
            x = lu.solve(&x)?;
            let norm = x.norm();
            if !(norm.is_finite() && norm > 0.0) {
                return None;
            }
            x /= C64::new(norm, 0.0);
        }
        Some(x)
    };
    // Shifted off the eigenvalue by a hair, so the factorisation of an exactly singular
    // matrix (an exact `omega`) does not fail; inverse iteration converges at once.
    let shift = C64::new(1e-10 * (1.0 + a.amax()), 0.0);
    let q = null(&ac - &id * (i * omega + shift))?;
    let p = null(ac.transpose() + &id * (i * omega - shift))?;
    // <p, q> = conj(p)^T q = 1.
    let pq = p.dotc(&q);
    let p = p / pq.conj();
    let qb: Vec<C64<f64>> = q.iter().map(|x| x.conj()).collect();
    let qv: Vec<C64<f64>> = q.iter().copied().collect();
    let dot = |v: &[C64<f64>]| p.dotc(&DVector::from_column_slice(v));
    let b_qqb = DVector::from_vec(b(&qv, &qb));
    let b_qq = DVector::from_vec(b(&qv, &qv));
    let h11 = ac.clone().lu().solve(&b_qqb)?;
    let h20 = (&id * (i * (2.0 * omega)) - &ac).lu().solve(&b_qq)?;
    let h11: Vec<C64<f64>> = h11.iter().copied().collect();
    let h20: Vec<C64<f64>> = h20.iter().copied().collect();
    let sum = dot(&c(&qv, &qv, &qb)) - dot(&b(&qv, &h11)) * 2.0 + dot(&b(&qb, &h20));
    let l1 = sum.re / (2.0 * omega);
    l1.is_finite().then_some(l1)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// chain4_direct's rest state at the paper's parameters (each segment on the pitchfork
    /// of its rest state; four eigenvalues near +pi_l): the Jacobian nalgebra's uncapped QR took
    /// seconds on. Checked against what does not come from the routine: the trace, and
    /// for every eigenvalue the smallest singular value of (J - lambda I) against |J|.
    #[test]
    fn eigenvalues_of_the_chain_rest_state_are_found_and_are_eigenvalues() {
        use segment::model::{Chain, Edge, Params};
        let edges = Edge::direct_wave(4, 2e4);
        let r = Reduced::new(Chain::new(vec![Params::PAPER_FIG2; 4], edges));
        let jac = r.jacobian_at(&[0.0; 13]);
        let ev = eigenvalues(&jac);
        assert_eq!(ev.len(), 13);
        let sum: C64<f64> = ev.iter().sum();
        assert!(
            (sum.re - jac.trace()).abs() <= 1e-9 * jac.amax(),
            "{sum} vs {}",
            jac.trace()
        );
        assert!(sum.im.abs() <= 1e-9 * jac.amax());
        let jc = jac.map(|x| C64::new(x, 0.0));
        for e in &ev {
            let shifted = &jc - DMatrix::<C64<f64>>::identity(13, 13) * *e;
            let smallest = shifted.singular_values().min();
            assert!(
                smallest <= 1e-9 * jac.amax(),
                "{e}: smallest singular value {smallest}"
            );
        }
        // Each segment on its own is on the pitchfork (a zero eigenvalue); coupled, four
        // eigenvalues stay near 0 (and four near +pi_l, one per voltage).
        assert_eq!(ev.iter().filter(|e| e.norm() < 1e-2).count(), 4, "{ev:?}");
        assert_eq!(
            ev.iter().filter(|e| (e.re - 2e4).abs() < 1.0).count(),
            4,
            "{ev:?}"
        );
    }

    /// The Hopf normal form `x' = -omega y + sigma r^2 x`, `y' = omega x + sigma r^2 y`
    /// (`r^2 = x^2 + y^2`), with and without the quadratic terms `f = x^2 + x y`,
    /// `g = y^2`, in the coordinates `xi = T^-1 (x, y)`. The planar formula of Guckenheimer
    /// and Holmes (eq. (3.4.11)) gives the radial coefficient
    /// `a = (1/16)(f_xxx + f_xyy + g_xxy + g_yyy) + (1/(16 omega))(f_xy (f_xx + f_yy)
    /// - g_xy (g_xx + g_yy) - f_xx g_xx + f_yy g_yy)` (`r' = a r^3`). Kuznetsov's `l1`
    /// normalises the eigenvector to `<q, q> = 1`, so `r^2 = 2 |z|^2` and `l1 = 2 a / omega`:
    /// exactly so for any rotation `T` (which keeps `<q, q>`), with the same sign for any
    /// invertible `T` (the sign decides super- or subcritical; the size scales with `q`).
    #[test]
    fn the_first_lyapunov_coefficient_of_the_normal_form() {
        let (omega, sigma) = (2.5, -0.7);
        let (c, s) = (0.7f64.cos(), 0.7f64.sin());
        let transforms = [
            (DMatrix::identity(2, 2), true),
            (DMatrix::from_row_slice(2, 2, &[c, -s, s, c]), true),
            (DMatrix::from_row_slice(2, 2, &[1.0, 0.4, -0.3, 2.0]), false),
        ];
        for (t, exact) in transforms {
            let ti = t.clone().try_inverse().unwrap();
            let a0 = DMatrix::from_row_slice(2, 2, &[0.0, -omega, omega, 0.0]);
            let a = &ti * &a0 * &t;
            let tc = t.map(|x| C64::new(x, 0.0));
            let tic = ti.map(|x| C64::new(x, 0.0));
            let to_x = |v: &[C64<f64>]| &tc * DVector::from_column_slice(v);
            // Third derivative of (sigma r^2 x, sigma r^2 y).
            let c = |u: &[C64<f64>], v: &[C64<f64>], w: &[C64<f64>]| -> Vec<C64<f64>> {
                let (u, v, w) = (to_x(u), to_x(v), to_x(w));
                let s = |a: usize, b: usize, c: usize| u[a] * v[b] * w[c];
                let c1 = (s(0, 0, 0) * 6.0 + (s(0, 1, 1) + s(1, 0, 1) + s(1, 1, 0)) * 2.0) * sigma;
                let c2 = (s(1, 1, 1) * 6.0 + (s(1, 0, 0) + s(0, 1, 0) + s(0, 0, 1)) * 2.0) * sigma;
                (&tic * DVector::from_vec(vec![c1, c2]))
                    .iter()
                    .copied()
                    .collect()
            };
            let zero = |_: &[C64<f64>], _: &[C64<f64>]| vec![C64::new(0.0, 0.0); 2];
            let bq = |u: &[C64<f64>], v: &[C64<f64>]| -> Vec<C64<f64>> {
                let (u, v) = (to_x(u), to_x(v));
                let b1 = u[0] * v[0] * 2.0 + u[0] * v[1] + u[1] * v[0];
                let b2 = u[1] * v[1] * 2.0;
                (&tic * DVector::from_vec(vec![b1, b2]))
                    .iter()
                    .copied()
                    .collect()
            };
            let cubic = first_lyapunov(&a, omega, zero, c).unwrap();
            let both = first_lyapunov(&a, omega, bq, c).unwrap();
            let want_cubic = 2.0 * sigma / omega;
            let want_both = 2.0 * (sigma + 2.0 / (16.0 * omega)) / omega;
            if exact {
                assert!(
                    (cubic - want_cubic).abs() < 1e-12,
                    "{cubic} vs {want_cubic}"
                );
                assert!((both - want_both).abs() < 1e-12, "{both} vs {want_both}");
            } else {
                assert_eq!(cubic.signum(), want_cubic.signum(), "{cubic}");
                assert_eq!(both.signum(), want_both.signum(), "{both}");
            }
        }
    }
}
