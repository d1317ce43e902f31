//! The phase response of a periodic orbit (docs/dynamics.md, "Phase response").
//!
//! - **Adjoint**: the gradient `Z(t)` of the asymptotic phase along the orbit, in time
//!   units (`Z . f = 1`). With `A_k` the exact tangent of step `k` of the shooting
//!   integration ([`super::orbits`]), `M = A_(K-1) ... A_0`, `Z(0)` is the left
//!   eigenvector of `M` for the multiplier 1 and `Z(t_k) = A_k^T Z(t_(k+1))`, backwards
//!   from `Z(T) = Z(0)`.
//! - **Direct**: kick one component of the state at `t_k` by `+-eps`, integrate several
//!   periods, and measure how much earlier the orbit crosses the section: the phase
//!   advance over `eps` (central, so second-order terms cancel).
//!
//! A current pulse of charge `q` into segment `i` moves `V_i` by `q`: the phase response
//! to current is `Z_(V_i)`. A strain kick (the head mass moved by `eps`) moves `S_i`: the
//! response to strain is `Z_(S_i)`.

use nalgebra::{DMatrix, DVector};
use serde::Serialize;

use segment::solver::{DenseLu, Flow, OdeSystem, Rodas, SignTracker};

use super::orbits::{flow, options, tangent_step, Tolerance};
use super::Reduced;

/// One phase of the response curve.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PrcPoint {
    /// Time since the section crossing.
    pub t: f64,
    /// `t / T`.
    pub phase: f64,
    /// The adjoint `Z(t)` (all components of the reduced state).
    pub adjoint: Vec<f64>,
    /// Direct phase advance per unit kick of `V_1` (when measured at this phase).
    pub direct_voltage: Option<f64>,
    /// Direct phase advance per unit kick of `S_1`.
    pub direct_strain: Option<f64>,
}

/// The phase response of one orbit.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Prc {
    /// The period.
    pub period: f64,
    /// Index of `V_1` and `S_1` in the reduced state.
    pub voltage_index: usize,
    /// Index of `S_1`.
    pub strain_index: usize,
    /// The curve, at the sampled phases.
    pub points: Vec<PrcPoint>,
    /// The largest `|Z . f - 1|` before renormalisation over the backward sweep (0 for
    /// the exact adjoint of the discrete flow).
    pub normalization_drift: f64,
    /// The kick of the direct method.
    pub kick: f64,
}

/// The orbit `(z0, period)` on the step grid of its shooting integration, with the
/// adjoint at every grid point.
#[derive(Clone, Debug)]
pub struct AdjointOrbit {
    /// The grid times, `0 = t_0 < ... < t_K = T`.
    pub times: Vec<f64>,
    /// The state at every grid time.
    pub states: Vec<DVector<f64>>,
    /// `Z(t_k)`, normalised to `Z . f = 1`.
    pub adjoint: Vec<DVector<f64>>,
    /// The largest `|Z . f - 1|` before renormalisation.
    pub drift: f64,
}

/// The adjoint of the orbit `(z0, period)` of `sys` (see the module's text).
pub fn adjoint_orbit(
    sys: &Reduced,
    z0: &[f64],
    period: f64,
    tol: Tolerance,
) -> Result<AdjointOrbit, String> {
    let n = z0.len();
    let f = flow(sys, z0, period, tol)?;
    // Forward: states and step tangents.
    let mut states = Vec::with_capacity(f.steps.len() + 1);
    let mut tangents = Vec::with_capacity(f.steps.len());
    let mut y = DVector::from_column_slice(z0);
    let mut m = DMatrix::<f64>::identity(n, n);
    states.push(y.clone());
    for &h in &f.steps {
        let mut a = DMatrix::<f64>::identity(n, n);
        tangent_step(sys, &mut y, &mut a, h)?;
        m = &a * &m;
        tangents.push(a);
        states.push(y.clone());
    }
    // Z(0): the left null vector of M - I (its smallest singular direction).
    let svd = (m.transpose() - DMatrix::<f64>::identity(n, n)).svd(false, true);
    let v_t = svd.v_t.ok_or("no singular vectors")?;
    let k_min = svd
        .singular_values
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))
        .map(|(k, _)| k)
        .ok_or("an empty spectrum")?;
    let mut z = v_t.row(k_min).transpose();
    let f0 = sys.rhs_at(z0);
    z /= z.dot(&f0);
    // Backward: Z(t_k) = A_k^T Z(t_(k+1)), renormalised to Z . f = 1.
    let kk = f.steps.len();
    let mut adjoint = vec![DVector::zeros(n); kk + 1];
    adjoint[kk] = z.clone();
    let mut drift: f64 = 0.0;
    for k in (0..kk).rev() {
        let mut zk = tangents[k].transpose() * &adjoint[k + 1];
        let dot = zk.dot(&sys.rhs_at(states[k].as_slice()));
        drift = drift.max((dot - 1.0).abs());
        zk /= dot;
        adjoint[k] = zk;
    }
    let times: Vec<f64> = std::iter::once(0.0)
        .chain(f.steps.iter().scan(0.0, |t, h| {
            *t += h;
            Some(*t)
        }))
        .collect();
    Ok(AdjointOrbit {
        times,
        states,
        adjoint,
        drift,
    })
}

/// The phase response of the orbit `(z0, period)` of `sys`: the adjoint at `samples`
/// phases, the direct method at every `direct_every`-th of them with kick `kick`.
pub fn prc(
    sys: &Reduced,
    z0: &[f64],
    period: f64,
    tol: Tolerance,
    samples: usize,
    direct_every: usize,
    kick: f64,
) -> Result<Prc, String> {
    let AdjointOrbit {
        times,
        states,
        adjoint,
        drift,
    } = adjoint_orbit(sys, z0, period, tol)?;
    let kk = times.len() - 1;
    let section = sys.strain(1);
    let voltage = sys.voltage(1);
    let mut points = Vec::with_capacity(samples);
    for j in 0..samples {
        let target = period * j as f64 / samples as f64;
        let k = times.partition_point(|&t| t < target).min(kk);
        let t = times[k];
        let direct = j % direct_every.max(1) == 0;
        let measure = |c: usize| -> Result<Option<f64>, String> {
            if !direct {
                return Ok(None);
            }
            let advance = |sign: f64| -> Result<f64, String> {
                let mut start: Vec<f64> = states[k].iter().copied().collect();
                start[c] += sign * kick;
                let cross = crossing_after(sys, &start, t, period, 4, section, tol)?;
                Ok(5.0 * period - cross)
            };
            Ok(Some((advance(1.0)? - advance(-1.0)?) / (2.0 * kick)))
        };
        points.push(PrcPoint {
            t,
            phase: t / period,
            adjoint: adjoint[k].iter().copied().collect(),
            direct_voltage: measure(voltage)?,
            direct_strain: measure(section)?,
        });
    }
    Ok(Prc {
        period,
        voltage_index: voltage,
        strain_index: section,
        points,
        normalization_drift: drift,
        kick,
    })
}

/// Start at `z` at time `t0` and integrate until `periods` whole periods after the next
/// section crossing would be due; the time of the upward crossing of `S_1 = 0` nearest
/// to `(periods + 1) T`, from the orbit's time origin.
fn crossing_after(
    sys: &Reduced,
    z: &[f64],
    t0: f64,
    period: f64,
    periods: usize,
    section: usize,
    tol: Tolerance,
) -> Result<f64, String> {
    let target = (periods as f64 + 1.0) * period;
    let mut solver = Rodas::new(sys.dim(), options(tol), DenseLu::new(sys.dim()));
    let mut y = z.to_vec();
    let mut t = t0;
    let mut tracker = SignTracker::new(y[section]);
    let mut best: Option<f64> = None;
    solver
        .integrate(sys, &mut t, &mut y, target + 0.5 * period, |step| {
            if let Some((tc, true)) = tracker.crossing(step, section) {
                if best.is_none_or(|b| (tc - target).abs() < (b - target).abs()) {
                    best = Some(tc);
                }
            }
            Flow::Continue
        })
        .map_err(|e| format!("a direct phase-response run failed: {e}"))?;
    best.ok_or_else(|| "a kicked orbit never crossed the section again".into())
}
