//! Mechanical power and energy of the chain (docs/model.md section 5), integrated on the
//! solver's dense output.
//!
//! In the dimensionless chain every mass is 1. Segment `i`'s actuator pushes its head mass
//! `i` with `+pi_v V_i` and its tail mass `i-1` with `-pi_v V_i`; the damper and the spring
//! act alike with `-zeta_i W_i` and `-S_i/2`. So
//!
//! ```text
//! P_act,i  = pi_v,i V_i W_i                      (actuator power, either sign)
//! D_damp,i = zeta_i W_i^2 >= 0                   (damper dissipation)
//! D_fric,j = pi_f sigma(v_j) v_j >= 0            (friction dissipation of mass j)
//! E        = sum_j v_j^2 / 2 + sum_i S_i^2 / 4   (kinetic + spring energy)
//! dE/dt    = sum_i (P_act,i - D_damp,i) - sum_j D_fric,j
//! ```
//!
//! The integrals are taken by Gauss-Legendre quadrature ([`integrate`], 4 nodes) on the
//! dense output of every accepted step, never by adding quadrature states to the ODE: the
//! solver's steps, and so every other output, do not change.

use crate::model::{Chain, Layout, Params};
use crate::solver::DenseStep;

/// The power terms of one segment at one instant, or their integrals over a time span
/// (work and dissipated energy). The friction term is that of the masses the segment owns
/// (mass `i`; segment 1 also mass 0: docs/model.md section 3).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Power {
    /// Actuator power `pi_v V_i W_i` (net: either sign).
    pub actuator: f64,
    /// Its positive part `max(pi_v V_i W_i, 0)`.
    pub positive: f64,
    /// Damper dissipation `zeta_i W_i^2`.
    pub damper: f64,
    /// Friction dissipation `pi_f sigma(v_j) v_j`, summed over the owned masses.
    pub friction: f64,
}

impl Power {
    /// The power terms of a segment with parameters `p`, voltage `voltage`, strain rate
    /// `w`, and `friction` the friction dissipation of its owned masses.
    #[inline]
    pub fn of(p: &Params, voltage: f64, w: f64, friction: f64) -> Power {
        let actuator = p.pi_v * voltage * w;
        Power {
            actuator,
            positive: actuator.max(0.0),
            damper: p.zeta * w * w,
            friction,
        }
    }

    /// The rate of change of the stored energy this segment accounts for:
    /// `actuator - damper - friction`.
    #[inline]
    pub fn net(&self) -> f64 {
        self.actuator - self.damper - self.friction
    }

    /// `self + k * other`, term by term.
    #[inline]
    pub fn plus(self, k: f64, other: Power) -> Power {
        Power {
            actuator: self.actuator + k * other.actuator,
            positive: self.positive + k * other.positive,
            damper: self.damper + k * other.damper,
            friction: self.friction + k * other.friction,
        }
    }
}

/// What a segment reports of one communication interval `[t0, t1]`: the integrals of its
/// power terms over the interval and the power terms at both ends (from the interval's own
/// integration), so that whoever assembles the run can interpolate the integrals inside
/// the interval (a cubic Hermite in time).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct IntervalEnergy {
    /// The integrals over the interval.
    pub integral: Power,
    /// The power terms at `t0`.
    pub start: Power,
    /// The power terms at `t1`.
    pub end: Power,
}

/// Gauss-Legendre nodes on `[-1, 1]` (4 points: exact for polynomials of degree 7).
const NODES: [f64; 4] = [
    -0.861_136_311_594_052_6,
    -0.339_981_043_584_856_3,
    0.339_981_043_584_856_3,
    0.861_136_311_594_052_6,
];
/// Their weights.
const WEIGHTS: [f64; 4] = [
    0.347_854_845_137_453_86,
    0.652_145_154_862_546_1,
    0.652_145_154_862_546_1,
    0.347_854_845_137_453_86,
];

/// The integral over `[a, b]` (inside the step) of the power `power(y)` of the dense
/// output `y(t)` of `step`, by 4-point Gauss-Legendre quadrature; `scratch` holds a state.
/// `power` fills the terms of every segment it accounts for into its slice; the integrals
/// are added to `into` (same length). Zero-length spans add nothing.
pub fn integrate(
    step: &DenseStep<'_>,
    (a, b): (f64, f64),
    scratch: &mut [f64],
    node: &mut [Power],
    mut power: impl FnMut(&[f64], &mut [Power]),
    into: &mut [Power],
) {
    if b <= a {
        return;
    }
    let (mid, half) = (0.5 * (a + b), 0.5 * (b - a));
    for (x, w) in NODES.iter().zip(WEIGHTS) {
        step.eval_into(mid + half * x, scratch);
        power(scratch, node);
        for (acc, p) in into.iter_mut().zip(node.iter()) {
            *acc = acc.plus(half * w, *p);
        }
    }
}

/// The power terms of every segment of `chain` in state `y` (index `i - 1`).
pub fn chain_power(chain: &Chain, y: &[f64], out: &mut [Power]) {
    let l = chain.layout();
    let fric = |j: usize| {
        let v = y[l.v(j)];
        chain.friction(j).force(v) * v
    };
    for (k, o) in out.iter_mut().enumerate() {
        let i = k + 1;
        let w = y[l.v(i)] - y[l.v(i - 1)];
        let owned = if i == 1 { fric(0) + fric(1) } else { fric(i) };
        *o = Power::of(chain.params(i), y[l.voltage(i)], w, owned);
    }
}

/// The stored mechanical energy of state `y`: kinetic `sum_j v_j^2 / 2` plus spring
/// `sum_i S_i^2 / 4`.
pub fn stored(l: Layout, y: &[f64]) -> f64 {
    let kinetic: f64 = (0..=l.segments).map(|j| 0.5 * y[l.v(j)] * y[l.v(j)]).sum();
    let spring: f64 = (1..=l.segments)
        .map(|i| 0.25 * l.strain(y, i) * l.strain(y, i))
        .sum();
    kinetic + spring
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Friction;
    use crate::solver::OdeSystem;

    #[test]
    fn gauss_legendre_is_exact_to_degree_seven() {
        // x^k on [-1, 1]: 2 / (k + 1) for even k, 0 for odd k.
        for k in 0..=9 {
            let q: f64 = NODES.iter().zip(WEIGHTS).map(|(x, w)| w * x.powi(k)).sum();
            let exact = if k % 2 == 0 {
                2.0 / (k + 1) as f64
            } else {
                0.0
            };
            if k <= 7 {
                assert!((q - exact).abs() < 1e-15, "x^{k}: {q} vs {exact}");
            } else if k == 8 {
                assert!((q - exact).abs() > 1e-6, "degree 8 is not exact");
            }
        }
    }

    /// The stored energy's rate of change along the chain's right-hand side equals the net
    /// power, in arbitrary states (the balance of docs/model.md section 5 holds pointwise).
    #[test]
    fn stored_energy_changes_at_the_net_power() {
        let mut params = vec![Params::PAPER_FIG2; 3];
        params[1].zeta = 2.0;
        params[1].pi_v = 0.8;
        params[2].pi_f = 1.3;
        params[2].nf = 0.7;
        let chain = Chain::new(params, Vec::new());
        let l = chain.layout();
        let y: Vec<f64> = (0..l.dim())
            .map(|k| {
                [
                    0.31, -2e-4, 0.8, 3e-4, -1.1, 0.05, 1e-4, 1.4, -0.2, 0.9, -0.6,
                ][k]
            })
            .collect();
        let mut dy = vec![0.0; l.dim()];
        chain.rhs(&y, &mut dy);
        // dE/dt = grad E . y' by central differences along y'.
        let eps = 1e-7;
        let shifted = |s: f64| -> Vec<f64> { y.iter().zip(&dy).map(|(a, b)| a + s * b).collect() };
        let de = (stored(l, &shifted(eps)) - stored(l, &shifted(-eps))) / (2.0 * eps);
        let mut p = vec![Power::default(); 3];
        chain_power(&chain, &y, &mut p);
        let net: f64 = p.iter().map(Power::net).sum();
        assert!(
            (de - net).abs() < 1e-6 * net.abs().max(1.0),
            "{de} vs {net}"
        );
        // Friction dissipates, whatever the sign of the velocity.
        for v in [-1.0, -1e-4, 0.0, 2e-4, 1.0] {
            assert!(Friction::new(&Params::PAPER_FIG2).force(v) * v >= 0.0);
        }
    }
}
