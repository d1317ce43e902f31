//! Periodic orbits by single shooting on the stiff solver.
//!
//! Unknowns: the orbit's state `z0` on the section `S_1 = 0` (its `S_1` component fixed
//! at 0, so it is not an unknown), `ln T`, and the scaled parameter. The section lies
//! where the orbit moves slowly on an outer branch of the voltage (segment 1's strain
//! crosses zero half-way between two switches), not on a fast jump, where the middle
//! branch repels at rate `pi_l` and sensitivities are not resolved. Equations:
//! `phi_T(z0) - z0 = 0`. The flow `phi` is an adaptive Rodas integration at the shooting
//! tolerance; its derivatives (the monodromy matrix `M = d phi_T / d z0` and
//! `d phi_T / d p`) are central differences of *replays* of that integration's step
//! sequence from perturbed starts ([`segment::solver::Rodas::step_fixed`]): with the
//! steps frozen the end state is a smooth function of the start, so the differences
//! are accurate to the roundoff of the replay, not to the tolerance of the step control.
//! The Floquet multipliers are the eigenvalues of `M`; one of them is 1 (the phase
//! direction), the others decide stability.

use nalgebra::{Complex as C64, DMatrix, DVector};
use serde::Serialize;

use segment::solver::{DenseLu, Flow, OdeSystem, Options, Rodas, SignTracker};

use super::arclength::{self, Problem, Steps};
use super::equilibria::{eigenvalues, Bifurcation};
use super::{sorted_by, Complex, Family, Reduced};

/// The shooting integrations' tolerances.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tolerance {
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute tolerance.
    pub atol: f64,
}

/// One periodic orbit of a branch.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Orbit {
    /// The parameter.
    pub value: f64,
    /// The period.
    pub period: f64,
    /// The state on the section `S_1 = 0` (upward), reduced coordinates.
    pub state: Vec<f64>,
    /// Floquet multipliers, largest modulus first.
    pub multipliers: Vec<Complex>,
    /// The multiplier nearest 1 (the phase direction; 1 for an exact orbit).
    pub trivial_multiplier: Complex,
    /// Nontrivial multipliers outside the unit circle.
    pub unstable: usize,
    /// All nontrivial multipliers inside the unit circle.
    pub stable: bool,
    /// max |V_i| over the orbit and the segments.
    pub max_abs_voltage: f64,
    /// max |S_i| over the orbit and the segments.
    pub max_abs_strain: f64,
    /// Centre-of-mass displacement per period divided by the period.
    pub crawl_speed: f64,
}

/// An adaptive integration over one period.
#[derive(Clone, Debug)]
pub(crate) struct Flowed {
    pub(crate) end: Vec<f64>,
    pub(crate) steps: Vec<f64>,
    max_v: f64,
    max_s: f64,
    displacement: f64,
}

/// The solver options of the shooting integrations.
pub(crate) fn options(tol: Tolerance) -> Options {
    Options {
        rtol: tol.rtol,
        atol: tol.atol,
        h_init: 1e-6,
        max_steps: 5_000_000,
        ..Options::default()
    }
}

/// Integrate `sys` from `z0` over `[0, t]`, keeping the step sequence, the amplitudes and
/// the centre-of-mass displacement (3-point Gauss on the dense output of every step).
pub(crate) fn flow(sys: &Reduced, z0: &[f64], t: f64, tol: Tolerance) -> Result<Flowed, String> {
    let n = sys.segments();
    let mut solver = Rodas::new(sys.dim(), options(tol), DenseLu::new(sys.dim()));
    let mut y = z0.to_vec();
    let mut time = 0.0;
    let mut out = Flowed {
        end: Vec::new(),
        steps: Vec::new(),
        max_v: 0.0,
        max_s: 0.0,
        displacement: 0.0,
    };
    let gauss = [
        (0.5 - 0.5 * (0.6f64).sqrt(), 5.0 / 18.0),
        (0.5, 8.0 / 18.0),
        (0.5 + 0.5 * (0.6f64).sqrt(), 5.0 / 18.0),
    ];
    solver
        .integrate(sys, &mut time, &mut y, t, |step| {
            let h = step.t1 - step.t0;
            out.steps.push(h);
            for (x, w) in gauss {
                let tt = step.t0 + x * h;
                let v_com: f64 =
                    (0..=n).map(|j| step.eval(sys.velocity(j), tt)).sum::<f64>() / (n + 1) as f64;
                out.displacement += w * h * v_com;
            }
            for k in 0..=4 {
                let tt = step.t0 + h * k as f64 / 4.0;
                for i in 1..=n {
                    out.max_v = out.max_v.max(step.eval(sys.voltage(i), tt).abs());
                    out.max_s = out.max_s.max(step.eval(sys.strain(i), tt).abs());
                }
            }
            Flow::Continue
        })
        .map_err(|e| format!("the shooting integration failed: {e}"))?;
    out.end = y;
    Ok(out)
}

/// Replay `steps` from `z0` on `sys`: the end state.
fn replay(sys: &Reduced, z0: &[f64], steps: &[f64], tol: Tolerance) -> Result<Vec<f64>, String> {
    let mut solver = Rodas::new(sys.dim(), options(tol), DenseLu::new(sys.dim()));
    let mut y = z0.to_vec();
    let mut t = 0.0;
    for &h in steps {
        solver
            .step_fixed(sys, t, &mut y, h)
            .map_err(|e| format!("a replay of the shooting integration failed: {e}"))?;
        t += h;
    }
    Ok(y)
}

/// Replay `steps` from `z0` with the derivative of every step: the end state and
/// `d end / d z0`. Each step is the Rodas4 step of [`Rodas::step_fixed`] written out with
/// its tangent: for a direction `eta`, stage `s` solves
/// `W dk_s = J(Y_s) dY_s + (1/h) sum_j c_sj dk_j + J'(y)[eta] k_s`, `W = I/(h gamma) - J(y)`,
/// `dY_s = eta + sum_j a_sj dk_j` (the last term from `W`'s own dependence on `y`, the
/// second derivative [`Reduced::second`]).
fn replay_with_tangent(
    sys: &Reduced,
    z0: &[f64],
    steps: &[f64],
) -> Result<(Vec<f64>, DMatrix<f64>), String> {
    let n = z0.len();
    let mut y = DVector::from_column_slice(z0);
    let mut phi = DMatrix::<f64>::identity(n, n);
    for &h in steps {
        tangent_step(sys, &mut y, &mut phi, h)?;
    }
    Ok((y.iter().copied().collect(), phi))
}

/// One Rodas4 step of size `h` from `y` with its tangent: `y` becomes the new state and
/// `phi` becomes `(d y_new / d y) phi` (see [`replay_with_tangent`]).
pub(crate) fn tangent_step(
    sys: &Reduced,
    y: &mut DVector<f64>,
    phi: &mut DMatrix<f64>,
    h: f64,
) -> Result<(), String> {
    let tab = &segment::solver::RODAS4;
    let n = y.len();
    let stages = tab.a.len();
    let mut k: Vec<DVector<f64>> = Vec::with_capacity(stages);
    let mut dk: Vec<DMatrix<f64>> = Vec::with_capacity(stages);
    let hinv = 1.0 / h;
    let j0 = sys.jacobian_at(y.as_slice());
    let w = DMatrix::<f64>::identity(n, n) * (1.0 / (h * tab.gamma)) - &j0;
    let lu = w.lu();
    let mut last_y = y.clone();
    let mut last_dy = phi.clone();
    for s in 0..stages {
        let (r, mut dr) = if s == 0 {
            (sys.rhs_at(y.as_slice()), &j0 * &*phi)
        } else {
            let mut ys = y.clone();
            let mut dys = phi.clone();
            for (j, &a) in tab.a[s].iter().enumerate() {
                ys.axpy(a, &k[j], 1.0);
                dys += &dk[j] * a;
            }
            let js = sys.jacobian_at(ys.as_slice());
            let mut r = sys.rhs_at(ys.as_slice());
            let mut dr = &js * &dys;
            for (j, &c) in tab.c[s].iter().enumerate() {
                r.axpy(c * hinv, &k[j], 1.0);
                dr += &dk[j] * (c * hinv);
            }
            last_y = ys;
            last_dy = dys;
            (r, dr)
        };
        let ks = lu
            .solve(&r)
            .ok_or("a singular iteration matrix in a replay")?;
        let kv: Vec<f64> = ks.iter().copied().collect();
        for c in 0..phi.ncols() {
            let eta: Vec<f64> = phi.column(c).iter().copied().collect();
            let mut extra = vec![0.0; n];
            sys.second(y.as_slice(), &eta, &kv, &mut extra);
            for (row, e) in extra.into_iter().enumerate() {
                dr[(row, c)] += e;
            }
        }
        dk.push(
            lu.solve(&dr)
                .ok_or("a singular iteration matrix in a replay")?,
        );
        k.push(ks);
    }
    *y = last_y + &k[stages - 1];
    *phi = last_dy + &dk[stages - 1];
    if !y.iter().all(|x| x.is_finite()) {
        return Err("a replay of the shooting integration diverged".into());
    }
    Ok(())
}

/// The shooting problem of a family.
pub struct Shooting<'a> {
    family: &'a Family,
    scale: f64,
    n: usize,
    section: usize,
    tol: Tolerance,
    /// The last evaluation: unknowns, flow, monodromy matrix.
    last: Option<(DVector<f64>, Flowed, DMatrix<f64>)>,
}

impl<'a> Shooting<'a> {
    /// The problem of `family` with the parameter scaled by `scale`.
    pub fn new(family: &'a Family, scale: f64, tol: Tolerance) -> Self {
        let n = 3 * family.base().segments() + 1;
        // The section S_1 = 0: index of S_1 in the reduced state.
        let section = 0;
        Shooting {
            family,
            scale,
            n,
            section,
            tol,
            last: None,
        }
    }

    fn system(&self, p: f64) -> Result<Reduced, String> {
        self.family.system_at(p)
    }

    /// The state `z0` of the unknowns `u` (with `S_1 = 0`).
    fn state(&self, u: &DVector<f64>) -> Vec<f64> {
        let mut z = Vec::with_capacity(self.n);
        for k in 0..self.n {
            match k.cmp(&self.section) {
                std::cmp::Ordering::Less => z.push(u[k]),
                std::cmp::Ordering::Equal => z.push(0.0),
                std::cmp::Ordering::Greater => z.push(u[k - 1]),
            }
        }
        z
    }

    /// The unknowns of state `z0` (its `S_1` dropped), period `t` and parameter `p`.
    pub fn unknowns(&self, z0: &[f64], t: f64, p: f64) -> DVector<f64> {
        let mut u: Vec<f64> = z0
            .iter()
            .enumerate()
            .filter(|&(k, _)| k != self.section)
            .map(|(_, &x)| x)
            .collect();
        u.push(t.ln());
        u.push(p / self.scale);
        DVector::from_vec(u)
    }

    /// The system, start state, flow over one period and residual `phi_T(z0) - z0` of
    /// the unknowns `u`.
    fn flow_at(
        &self,
        u: &DVector<f64>,
    ) -> Result<(Reduced, Vec<f64>, Flowed, DVector<f64>), String> {
        let n = self.n;
        let t = u[n - 1].exp();
        if !(t.is_finite() && t > 0.0) {
            return Err("the period left the positive numbers".into());
        }
        let sys = self.system(u[n] * self.scale)?;
        let z0 = self.state(u);
        let f = flow(&sys, &z0, t, self.tol)?;
        let g = DVector::from_iterator(n, f.end.iter().zip(&z0).map(|(a, b)| a - b));
        Ok((sys, z0, f, g))
    }

    /// The orbit at the unknowns `u` (evaluated last).
    fn orbit(&mut self, u: &DVector<f64>) -> Result<Orbit, String> {
        if self.last.as_ref().is_none_or(|(v, _, _)| v != u) {
            self.eval(u)?;
        }
        let (_, f, m) = self.last.as_ref().expect("evaluated");
        let n = self.n;
        let period = u[n - 1].exp();
        let mu = eigenvalues(m);
        let trivial = mu
            .iter()
            .copied()
            .min_by(|a, b| {
                (a - C64::new(1.0, 0.0))
                    .norm()
                    .total_cmp(&(b - C64::new(1.0, 0.0)).norm())
            })
            .unwrap_or(C64::new(f64::NAN, 0.0));
        let multipliers = sorted_by(mu, |c| c.norm());
        let trivial = [trivial.re, trivial.im];
        let unstable = nontrivial(&multipliers, trivial)
            .filter(|m| m[0].hypot(m[1]) > 1.0)
            .count();
        Ok(Orbit {
            value: u[n] * self.scale,
            period,
            state: self.state(u),
            multipliers,
            trivial_multiplier: trivial,
            unstable,
            stable: unstable == 0,
            max_abs_voltage: f.max_v,
            max_abs_strain: f.max_s,
            crawl_speed: f.displacement / period,
        })
    }
}

impl Problem for Shooting<'_> {
    fn residual(&mut self, u: &DVector<f64>) -> Result<DVector<f64>, String> {
        Ok(self.flow_at(u)?.3)
    }

    fn eval(&mut self, u: &DVector<f64>) -> Result<(DVector<f64>, DMatrix<f64>), String> {
        let n = self.n;
        let (t, p) = (u[n - 1].exp(), u[n] * self.scale);
        let (sys, z0, f, g) = self.flow_at(u)?;
        // The monodromy matrix: the exact derivative of the replayed step sequence.
        let (_, m) = replay_with_tangent(&sys, &z0, &f.steps)?;
        // Small enough that the switches of the perturbed replays stay inside the steps
        // the base integration took for them.
        let dp = 1e-8 * self.scale;
        let (ep, em) = (
            replay(&self.system(p + dp)?, &z0, &f.steps, self.tol)?,
            replay(&self.system(p - dp)?, &z0, &f.steps, self.tol)?,
        );
        let mut dz_end = vec![0.0; n];
        sys.rhs(&f.end, &mut dz_end);
        let mut jac = DMatrix::zeros(n, n + 1);
        for r in 0..n {
            let mut c = 0;
            for k in 0..n {
                if k == self.section {
                    continue;
                }
                jac[(r, c)] = m[(r, k)] - if r == k { 1.0 } else { 0.0 };
                c += 1;
            }
            // d/d(ln T) phi_T = T f(phi_T).
            jac[(r, n - 1)] = t * dz_end[r];
            jac[(r, n)] = (ep[r] - em[r]) / (2.0 * dp) * self.scale;
        }
        self.last = Some((u.clone(), f, m));
        Ok((g, jac))
    }
}

/// A periodic orbit to start from at `p`: integrate from the topology's initial state
/// until segment 1's upward crossings of `S_1 = 0` repeat with one period (to 1e-4
/// relative), for at most `t_max`; the state at the last crossing and the last period.
pub fn initial(
    family: &Family,
    p: f64,
    t_max: f64,
    tol: Tolerance,
) -> Result<(Vec<f64>, f64), String> {
    let topo = family
        .topology_at(p)
        .map_err(|e| format!("{} = {p}: {}", family.key(), e.messages().join("; ")))?;
    let sys = Family::system_of(&topo);
    let layout = sys.chain().layout();
    let y0 = layout.initial_state(topo.v0());
    let mut z = sys.reduce(&y0);
    let section = sys.strain(1);
    let mut tracker = SignTracker::new(z[section]);
    let mut solver = Rodas::new(sys.dim(), options(tol), DenseLu::new(sys.dim()));
    let mut t = 0.0;
    let mut ups: Vec<(f64, Vec<f64>)> = Vec::new();
    let mut found = None;
    solver
        .integrate(&sys, &mut t, &mut z, t_max, |step| {
            if let Some((tc, true)) = tracker.crossing(step, section) {
                let mut s = vec![0.0; step.y0.len()];
                step.eval_into(tc, &mut s);
                s[section] = 0.0;
                ups.push((tc, s));
                let k = ups.len();
                if k >= 4 {
                    let (t1, t2, t3) = (ups[k - 3].0, ups[k - 2].0, ups[k - 1].0);
                    let (a, b) = (t2 - t1, t3 - t2);
                    if (a - b).abs() <= 1e-4 * b {
                        found = Some((ups[k - 1].1.clone(), b));
                        return Flow::Stop;
                    }
                }
            }
            Flow::Continue
        })
        .map_err(|e| format!("the search for a periodic orbit failed: {e}"))?;
    found.ok_or_else(|| {
        format!(
            "no periodic orbit at {} = {p}: segment 1's strain crossed zero upwards {} times \
             in t <= {t_max} without settling on one period",
            family.key(),
            ups.len()
        )
    })
}

/// The periodic orbit of `family` at `p`, converged by shooting from the orbit a
/// simulation settles on: its state on the section `S_1 = 0` and its period.
pub fn orbit_at(
    family: &Family,
    p: f64,
    t_max: f64,
    tol: Tolerance,
) -> Result<(Vec<f64>, f64), String> {
    let (z0, period) = initial(family, p, t_max, tol)?;
    let scale = p.abs().max(1e-12);
    let mut problem = Shooting::new(family, scale, tol);
    let guess = problem.unknowns(&z0, period, p);
    let m = guess.len();
    let mut along_p = DVector::zeros(m);
    along_p[m - 1] = 1.0;
    let steps = Steps {
        initial: 0.0,
        min: 0.0,
        max: 0.0,
        tol: (100.0 * tol.rtol).max(1e-10),
        max_iter: 12,
    };
    let (u, _, _) =
        arclength::correct(&mut problem, &guess, &along_p, &steps, None).map_err(|why| {
            format!(
                "the orbit at {} = {p} did not converge: {why}",
                family.key()
            )
        })?;
    Ok((problem.state(&u), u[m - 2].exp()))
}

/// A branch of periodic orbits and why it ended.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct OrbitBranch {
    /// The orbits in continuation order.
    pub points: Vec<Orbit>,
    /// Why the branch ended.
    pub end: String,
}

/// Counts that change at bifurcations of cycles: nontrivial real multipliers `> 1`,
/// real multipliers `< -1`, complex multipliers outside the unit circle.
fn multiplier_counts(o: &Orbit) -> (usize, usize, usize) {
    let (mut plus, mut minus, mut complex) = (0, 0, 0);
    for m in nontrivial(&o.multipliers, o.trivial_multiplier) {
        if m[0].hypot(m[1]) <= 1.0 {
            continue;
        }
        if m[1] != 0.0 {
            complex += 1;
        } else if m[0] > 0.0 {
            plus += 1;
        } else {
            minus += 1;
        }
    }
    (plus, minus, complex)
}

/// The multipliers without the trivial one (its first occurrence).
fn nontrivial(multipliers: &[Complex], trivial: Complex) -> impl Iterator<Item = &Complex> {
    let skip = multipliers.iter().position(|m| *m == trivial);
    multipliers
        .iter()
        .enumerate()
        .filter(move |&(k, _)| Some(k) != skip)
        .map(|(_, m)| m)
}

/// Continue periodic orbits of `family` from `from` towards `to`, starting from the
/// orbit `(z0, period)` at `from`.
#[allow(clippy::too_many_arguments)]
pub fn continue_branch(
    family: &Family,
    z0: &[f64],
    period: f64,
    from: f64,
    to: f64,
    tol: Tolerance,
    max_points: usize,
    index: usize,
    found: &mut Vec<Bifurcation>,
) -> OrbitBranch {
    let scale = from.abs().max(to.abs()).max(1e-12);
    let span = (to - from).abs() / scale;
    let mut problem = Shooting::new(family, scale, tol);
    let steps = Steps {
        initial: 0.02 * span,
        min: 1e-9 * span.max(1e-3),
        max: 0.15,
        tol: (100.0 * tol.rtol).max(1e-10),
        max_iter: 12,
    };
    let (lo, hi) = (from.min(to), from.max(to));
    let mut points: Vec<Orbit> = Vec::new();
    let guess = problem.unknowns(z0, period, from);
    let m = guess.len();
    let mut along_p = DVector::zeros(m);
    along_p[m - 1] = 1.0;
    // First correction at fixed p (the hyperplane orthogonal to the parameter axis).
    let (mut u, mut jac) = match arclength::correct(&mut problem, &guess, &along_p, &steps, None) {
        Ok((u, jac, _)) => (u, jac),
        Err(why) => {
            return OrbitBranch {
                points,
                end: format!(
                    "the first orbit at {} = {from} did not converge: {why}",
                    family.key()
                ),
            }
        }
    };
    let mut dir = DVector::zeros(m);
    dir[m - 1] = (to - from).signum();
    let Some(mut t) = arclength::tangent(&jac, &dir) else {
        return OrbitBranch {
            points,
            end: "no tangent at the first orbit".into(),
        };
    };
    match problem.orbit(&u) {
        Ok(o) => points.push(o),
        Err(why) => return OrbitBranch { points, end: why },
    }
    let mut ds = steps.initial;
    let end = loop {
        if points.len() >= max_points {
            break format!("stopped after {max_points} points (--max-points)");
        }
        let (v, vjac) = match arclength::advance(&mut problem, &u, &t, &mut ds, &steps, Some(&jac))
        {
            Ok(x) => x,
            Err(why) => {
                let last = points.last().expect("a first orbit");
                break format!(
                    "cannot continue beyond {} = {} (period {}): {why}",
                    family.key(),
                    last.value,
                    last.period
                );
            }
        };
        let Some(vt) = arclength::tangent(&vjac, &t) else {
            break "no tangent (singular extended Jacobian)".into();
        };
        let orbit = match problem.orbit(&v) {
            Ok(o) => o,
            Err(why) => break why,
        };
        let before = points.last().expect("a first orbit");
        let (ca, cb) = (multiplier_counts(before), multiplier_counts(&orbit));
        let fold = t[m - 1].signum() != vt[m - 1].signum();
        let mut events: Vec<(&'static str, usize)> = Vec::new();
        if fold {
            events.push(("fold_of_cycles", 0));
        } else if ca.0 != cb.0 {
            events.push(("branch_point_of_cycles", 0));
        }
        if ca.1 != cb.1 {
            events.push(("period_doubling", 1));
        }
        if ca.2 != cb.2 {
            events.push(("torus", 2));
        }
        for (kind, which) in events {
            let count = |o: &Orbit| {
                let c = multiplier_counts(o);
                [c.0, c.1, c.2][which]
            };
            let before_count = count(before);
            let at = if kind == "fold_of_cycles" {
                let sign = t[m - 1].signum();
                arclength::bisect(&mut problem, &u, &v, &steps, 20, |_, j| {
                    arclength::tangent(j, &t).is_some_and(|tt| tt[m - 1].signum() != sign)
                })
            } else {
                let mut probe = Shooting::new(family, scale, tol);
                arclength::bisect(&mut problem, &u, &v, &steps, 20, |w, _| {
                    probe
                        .orbit(w)
                        .map(|o| count(&o) != before_count)
                        .unwrap_or(false)
                })
            };
            if let Ok((w, _)) = at {
                if let Ok(o) = problem.orbit(&w) {
                    found.push(Bifurcation {
                        kind,
                        value: o.value,
                        branch: index,
                        evidence: serde_json::json!({
                            "period": o.period,
                            "multipliers": o.multipliers,
                            "trivial_multiplier": o.trivial_multiplier,
                        }),
                    });
                }
            }
        }
        if orbit.value < lo || orbit.value > hi {
            break "reached the end of the range".into();
        }
        points.push(orbit);
        u = v;
        jac = vjac;
        t = vt;
    };
    OrbitBranch { points, end }
}

/// Fits of the period near a branch end `p_c` (the last point's value, or beyond):
/// `T = a + b |p - p_c|^(-1/2)` (a saddle-node on the cycle) and
/// `T = a - b ln |p - p_c|` (a homoclinic orbit), each with its best `p_c` and RMS
/// relative residual, over the branch's last `count` points.
pub fn period_laws(points: &[Orbit], count: usize) -> Option<serde_json::Value> {
    if points.len() < 6 {
        return None;
    }
    let tail = &points[points.len().saturating_sub(count)..];
    let last = tail.last()?;
    let first = tail.first()?;
    let dir = (last.value - first.value).signum();
    let span = (last.value - first.value).abs();
    if span == 0.0 {
        return None;
    }
    type Law = fn(f64) -> f64;
    let laws: [(&str, Law); 2] = [
        ("inverse_square_root", |d| d.powf(-0.5)),
        ("logarithm", |d| -d.ln()),
    ];
    let fit = |g: Law, pc: f64| -> Option<(f64, f64, f64)> {
        // Least squares T = a + b g(|p - pc|).
        let xs: Vec<f64> = tail.iter().map(|o| g((pc - o.value).abs())).collect();
        let ys: Vec<f64> = tail.iter().map(|o| o.period).collect();
        let k = xs.len() as f64;
        let (mx, my) = (xs.iter().sum::<f64>() / k, ys.iter().sum::<f64>() / k);
        let sxx: f64 = xs.iter().map(|x| (x - mx) * (x - mx)).sum();
        let sxy: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum();
        if sxx.is_nan() || sxx <= 0.0 {
            return None;
        }
        let b = sxy / sxx;
        let a = my - b * mx;
        let rms = (xs
            .iter()
            .zip(&ys)
            .map(|(x, y)| ((a + b * x - y) / y).powi(2))
            .sum::<f64>()
            / k)
            .sqrt();
        Some((a, b, rms))
    };
    let mut out = serde_json::Map::new();
    for (name, g) in laws {
        // p_c beyond the last point, searched on a log grid of distances.
        let mut best: Option<(f64, f64, f64, f64)> = None;
        for e in 0..=120 {
            let d = span * 10f64.powf(-6.0 + 8.0 * e as f64 / 120.0);
            let pc = last.value + dir * d;
            if let Some((a, b, rms)) = fit(g, pc) {
                if best.is_none_or(|x| rms < x.3) {
                    best = Some((pc, a, b, rms));
                }
            }
        }
        if let Some((pc, a, b, rms)) = best {
            out.insert(
                name.into(),
                serde_json::json!({"p_c": pc, "a": a, "b": b, "rms_relative": rms}),
            );
        }
    }
    Some(serde_json::Value::Object(out))
}
