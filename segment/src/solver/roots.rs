//! Locating a sign change of a scalar function on a bracket (used on the dense output to
//! find the switch times of the voltages exactly, not at the nearest sample).

/// A root of `f` in `[a, b]` where `fa = f(a)` and `fb = f(b)` have opposite signs (or one
/// is zero), to an absolute tolerance `tol` in the argument.
///
/// Anderson-Bjoerck regula falsi with a bisection safeguard: superlinear on the smooth
/// cubic pieces of the dense output, never slower than bisection.
pub fn find_root<F: Fn(f64) -> f64>(f: F, mut a: f64, mut b: f64, tol: f64) -> f64 {
    let mut fa = f(a);
    let mut fb = f(b);
    if fa == 0.0 {
        return a;
    }
    if fb == 0.0 {
        return b;
    }
    debug_assert!(fa.signum() != fb.signum(), "no sign change in [{a}, {b}]");
    let mut side = 0i8;
    for iter in 0..200 {
        if (b - a).abs() <= tol {
            break;
        }
        // Every fourth iteration bisects, which bounds the worst case.
        let c = if iter % 4 == 3 {
            0.5 * (a + b)
        } else {
            let c = (a * fb - b * fa) / (fb - fa);
            if c > a.min(b) && c < a.max(b) {
                c
            } else {
                0.5 * (a + b)
            }
        };
        let fc = f(c);
        if fc == 0.0 {
            return c;
        }
        if fc.signum() == fb.signum() {
            // The root is in [a, c]: move b; if b moved last time too, scale fa down.
            let m = 1.0 - fc / fb;
            b = c;
            fb = fc;
            if side == 1 {
                fa *= if m > 0.0 { m } else { 0.5 };
            }
            side = 1;
        } else {
            let m = 1.0 - fc / fa;
            a = c;
            fa = fc;
            if side == -1 {
                fb *= if m > 0.0 { m } else { 0.5 };
            }
            side = -1;
        }
    }
    // The end with the smaller residual.
    if fa.abs() < fb.abs() {
        a
    } else {
        b
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_roots_of_steep_and_flat_cubics() {
        type Case = (fn(f64) -> f64, f64, f64, f64);
        let cases: [Case; 3] = [
            (|x| x * x * x - 0.3, 0.0, 1.0, 0.3f64.cbrt()),
            (|x| (x - 0.7) * 1e6, 0.0, 1.0, 0.7),
            (|x| -(x - 0.25).powi(3), 0.0, 1.0, 0.25),
        ];
        for (f, a, b, root) in cases {
            let r = find_root(f, a, b, 1e-15);
            assert!((r - root).abs() < 1e-5, "{r} vs {root}");
            assert!(f(r).abs() <= 1e-9, "residual {}", f(r));
        }
    }
}

/// Tracks the sign of one component across accepted steps and reports its crossings.
///
/// A component that starts at exactly 0 has no sign yet: leaving 0 is not a crossing.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SignTracker {
    sign: f64,
}

impl SignTracker {
    /// A tracker for a component whose value is `v` now.
    pub fn new(v: f64) -> Self {
        SignTracker {
            sign: sign_of(v, 0.0),
        }
    }

    /// If component `k` changes sign over `step`, the crossing time (found on the dense
    /// output) and whether it goes up (negative to positive).
    pub fn crossing(&mut self, step: &super::DenseStep<'_>, k: usize) -> Option<(f64, bool)> {
        let old = self.sign;
        let new = sign_of(step.y1[k], old);
        self.sign = new;
        if old == 0.0 || new == old {
            return None;
        }
        let tol = (step.t1 - step.t0) * 1e-13;
        let t = find_root(|t| step.eval(k, t), step.t0, step.t1, tol);
        Some((t, new > 0.0))
    }
}

/// `+1` or `-1` by the sign of `v`; `keep` when `v` is exactly zero.
fn sign_of(v: f64, keep: f64) -> f64 {
    if v > 0.0 {
        1.0
    } else if v < 0.0 {
        -1.0
    } else {
        keep
    }
}
