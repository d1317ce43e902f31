//! The anisotropic friction law of the paper,
//!
//! ```text
//! sigma(u) = ( tanh(pi_eps u + nf) - tanh(nf) ) / ( 1 + tanh(nf) ),   ff(u) = pi_f sigma(u)
//! ```
//!
//! `sigma(0) = 0`; `sigma -> -1` for fast backward sliding and only
//! `(1 - tanh nf) / (1 + tanh nf)` (about 0.05 for `nf = 1.5`) for fast forward sliding.

use super::params::Params;

/// Friction of one mass, with the constants of `sigma` precomputed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Friction {
    /// Force scale `pi_f`.
    pub pi_f: f64,
    /// Sharpness `pi_eps`.
    pub pi_eps: f64,
    /// Offset `nf`.
    pub nf: f64,
    tanh_nf: f64,
    inv_norm: f64,
}

impl Friction {
    /// The friction law of a segment's parameters.
    pub fn new(p: &Params) -> Self {
        let tanh_nf = p.nf.tanh();
        Friction {
            pi_f: p.pi_f,
            pi_eps: p.pi_eps,
            nf: p.nf,
            tanh_nf,
            inv_norm: 1.0 / (1.0 + tanh_nf),
        }
    }

    /// The normalised law `sigma(u)`.
    #[inline]
    pub fn sigma(&self, u: f64) -> f64 {
        ((self.pi_eps * u + self.nf).tanh() - self.tanh_nf) * self.inv_norm
    }

    /// The friction force `pi_f sigma(u)` and its derivative with respect to `u`.
    #[inline]
    pub fn force_and_slope(&self, u: f64) -> (f64, f64) {
        let th = (self.pi_eps * u + self.nf).tanh();
        let f = self.pi_f * (th - self.tanh_nf) * self.inv_norm;
        let df = self.pi_f * self.pi_eps * (1.0 - th * th) * self.inv_norm;
        (f, df)
    }

    /// The friction force `pi_f sigma(u)`.
    #[inline]
    pub fn force(&self, u: f64) -> f64 {
        self.pi_f * self.sigma(u)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sigma_limits_match_the_paper() {
        let f = Friction::new(&Params::PAPER_FIG2);
        assert_eq!(f.sigma(0.0), 0.0);
        assert!((f.sigma(-1.0) + 1.0).abs() < 1e-12);
        let forward = (1.0 - 1.5f64.tanh()) / (1.0 + 1.5f64.tanh());
        assert!((f.sigma(1.0) - forward).abs() < 1e-12);
        assert!((forward - 0.0498).abs() < 1e-4, "forward limit {forward}");
    }

    #[test]
    fn slope_matches_central_difference() {
        let f = Friction::new(&Params::PAPER_FIG2);
        for &u in &[-3e-4, -1e-4, 0.0, 5e-5, 2e-4] {
            let h = 1e-9;
            let fd = (f.force(u + h) - f.force(u - h)) / (2.0 * h);
            let (_, df) = f.force_and_slope(u);
            assert!(
                (fd - df).abs() <= 1e-6 * df.abs().max(1.0),
                "u={u}: {fd} vs {df}"
            );
        }
    }
}
