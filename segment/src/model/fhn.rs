//! The FitzHugh-Nagumo "flip-flop" of one segment (dimensionless, docs/model.md section 1):
//!
//! ```text
//! V' = -pi_c V^3 + pi_l V - pi_s s + C + I
//! ```
//!
//! With `s` frozen the circuit is bistable (two stable branches of the cubic); the strain
//! feedback `-pi_s s` pushes it across the folds, which turns it into a relaxation
//! oscillator through the body.

use super::params::Params;

/// The intrinsic FHN current `-pi_c V^3 + pi_l V - pi_s s` (without coupling or stimulus).
#[inline]
pub fn current(p: &Params, v: f64, s: f64) -> f64 {
    (-p.pi_c * v * v + p.pi_l) * v - p.pi_s * s
}

/// Derivative of [`current`] with respect to `V`: `-3 pi_c V^2 + pi_l`.
#[inline]
pub fn d_current_dv(p: &Params, v: f64) -> f64 {
    -3.0 * p.pi_c * v * v + p.pi_l
}

/// The voltage of the slow manifold's middle and outer branches at strain `s` are the
/// real roots of `pi_c V^3 - pi_l V + pi_s s = 0`; this returns the outer root on the
/// side of `sign` (`+1` or `-1`), found by Newton's method from `sign * 2 V_fold`.
pub fn outer_branch(p: &Params, s: f64, sign: f64) -> f64 {
    let mut v = sign * p.v_landing();
    for _ in 0..60 {
        let f = p.pi_c * v * v * v - p.pi_l * v + p.pi_s * s;
        let df = 3.0 * p.pi_c * v * v - p.pi_l;
        let dv = f / df;
        v -= dv;
        if dv.abs() < 1e-15 * v.abs().max(1.0) {
            break;
        }
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fold_and_landing_are_where_the_closed_forms_say() {
        let p = Params::PAPER_FIG2;
        // At the fold the current and its V-derivative vanish together.
        let (vf, sf) = (p.v_fold(), p.s_switch().expect("strain feedback"));
        assert!(current(&p, -vf, -sf).abs() < 1e-9);
        assert!(d_current_dv(&p, vf).abs() < 1e-9);
        // Jumping from the lower fold lands on the upper branch at V_switch+.
        let landing = outer_branch(&p, -sf, 1.0);
        assert!((landing - p.v_landing()).abs() < 1e-9, "{landing}");
    }
}
