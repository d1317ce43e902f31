//! Parameters of one segment: the eight dimensionless groups of the paper's Table 1, and
//! their derivation from dimensional (SI) parameters.
//!
//! Scales (docs/model.md section 1): `l* = l0`, `t* = sqrt(m / (2k))`,
//! `V* = 100 sqrt(c / (t* alpha))`. With that choice of `V*` the cubic group
//! `pi_c = alpha V*^2 t* / c` is always `1e4`.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// The factor in `V* = VSTAR_FACTOR * sqrt(c / (t* alpha))`.
pub const VSTAR_FACTOR: f64 = 100.0;

/// Dimensionless parameters of one segment (Table 1 of the paper).
///
/// Defaults are the paper's Fig. 2 case.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Params {
    /// Damping ratio `b / sqrt(2 m k)`. Default 4.7.
    pub zeta: f64,
    /// Friction force scale `f_max / (2 k l*)`. Default 2.5.
    pub pi_f: f64,
    /// Actuator gain `k_v V* / (2 k l*)`. Default 0.5.
    pub pi_v: f64,
    /// Friction sharpness `l* / (t* eps_f)`. Default 4.7e3.
    pub pi_eps: f64,
    /// Friction asymmetry offset (dimensionless already). Default 1.5.
    pub nf: f64,
    /// FHN cubic gain `alpha V*^2 t* / c`. Default 1e4.
    pub pi_c: f64,
    /// FHN linear (positive feedback) gain `beta t* / c`. Default 2e4.
    pub pi_l: f64,
    /// Proprioceptive strain feedback gain `gamma l* t* / (c V*)`. Default 2e4.
    pub pi_s: f64,
}

impl Default for Params {
    fn default() -> Self {
        Self::PAPER_FIG2
    }
}

impl Params {
    /// The paper's Fig. 2 parameter set.
    pub const PAPER_FIG2: Params = Params {
        zeta: 4.7,
        pi_f: 2.5,
        pi_v: 0.5,
        pi_eps: 4.7e3,
        nf: 1.5,
        pi_c: 1.0e4,
        pi_l: 2.0e4,
        pi_s: 2.0e4,
    };

    /// Fold of the slow manifold, `V_switch- = sqrt(pi_l / (3 pi_c))` (singular limit).
    pub fn v_fold(&self) -> f64 {
        (self.pi_l / (3.0 * self.pi_c)).sqrt()
    }

    /// Landing voltage after the fast jump, `V_switch+ = 2 sqrt(pi_l / (3 pi_c))`.
    pub fn v_landing(&self) -> f64 {
        2.0 * self.v_fold()
    }

    /// Strain at which the voltage jumps,
    /// `s_switch = 2 pi_l^(3/2) / (3 sqrt(3) pi_c^(1/2) pi_s)`; `None` without strain
    /// feedback (`pi_s = 0`: no strain makes the voltage jump).
    pub fn s_switch(&self) -> Option<f64> {
        (self.pi_s != 0.0).then(|| self.fold_current() / self.pi_s)
    }

    /// `pi_s s_switch = 2 pi_l^(3/2) / (3 sqrt(3) pi_c^(1/2))`: the feedback current
    /// `pi_s s` at which the cubic folds.
    fn fold_current(&self) -> f64 {
        2.0 * self.pi_l.powf(1.5) / (3.0 * 3f64.sqrt() * self.pi_c.sqrt())
    }

    /// The slope `sigma'(0) = pi_eps (1 - tanh nf)` of the friction law at rest.
    pub fn friction_slope_at_rest(&self) -> f64 {
        self.pi_eps * (1.0 - self.nf.tanh())
    }

    /// The single segment's onset of relaxation oscillation in the singular limit
    /// (docs/dynamics.md): the loop gain `pi_s pi_v` at which the outer-branch
    /// equilibria `s = 2 pi_v V`, `V^2 = (pi_l - 2 pi_s pi_v) / pi_c` reach the folds
    /// `(+-s_switch, +-V_fold)`: `pi_s pi_v = pi_l / 3`. Below it the segment rests on an outer branch; above it
    /// the equilibria lie on the repelling middle branch and the segment oscillates.
    pub fn onset_gain(&self) -> f64 {
        self.pi_l / 3.0
    }

    /// `3 pi_s pi_v / pi_l - 1`: positive where the singular-limit onset condition says
    /// the single segment oscillates, negative where it rests.
    pub fn onset_margin(&self) -> f64 {
        3.0 * self.pi_s * self.pi_v / self.pi_l - 1.0
    }

    /// The loop gain `P = pi_s pi_v` at the Hopf bifurcation of the single segment's
    /// outer-branch equilibria, exact for the 4-state model (docs/dynamics.md): at the
    /// equilibrium the linearisation splits into `v_com' = -pi_f sigma'(0) v_com` and a
    /// cubic in `(V, s, v_s)` with `a = pi_l - 3 pi_c V^2 = 6 P - 2 pi_l` and
    /// `D = 2 zeta + pi_f sigma'(0)`; Routh-Hurwitz puts a pair on the imaginary axis
    /// where `D a^2 - D^2 a + D - 2 P = 0`, the root next to `pi_l / 3`. `None` when that
    /// root does not exist or lies outside `(0, pi_l / 2)` (where the equilibria exist).
    pub fn hopf_gain(&self) -> Option<f64> {
        let d = 2.0 * self.zeta + self.pi_f * self.friction_slope_at_rest();
        let l = self.pi_l;
        // 36 D P^2 - (24 D l + 6 D^2 + 2) P + (4 D l^2 + 2 D^2 l + D) = 0.
        let (qa, qb, qc) = (
            36.0 * d,
            -(24.0 * d * l + 6.0 * d * d + 2.0),
            4.0 * d * l * l + 2.0 * d * d * l + d,
        );
        let disc = qb * qb - 4.0 * qa * qc;
        if !(d > 0.0 && l > 0.0 && disc >= 0.0) {
            return None;
        }
        // The two roots, computed without cancellation; keep the one nearer pi_l / 3.
        let q = -0.5 * (qb + qb.signum() * disc.sqrt());
        let roots = [q / qa, qc / q];
        let p = roots
            .into_iter()
            .min_by(|x, y| (x - l / 3.0).abs().total_cmp(&(y - l / 3.0).abs()))?;
        (p > 0.0 && p < 0.5 * l).then_some(p)
    }
}

/// One of the eight dimensionless groups of [`Params`]: the one place where the groups
/// are named (the keys of `[params]` and `[[segment]]`, the sweep keys `params.<group>`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Group {
    /// `zeta`, the damping ratio.
    Zeta,
    /// `pi_f`, the friction force scale.
    PiF,
    /// `pi_v`, the actuator gain.
    PiV,
    /// `pi_eps`, the friction sharpness.
    PiEps,
    /// `nf`, the friction asymmetry offset.
    Nf,
    /// `pi_c`, the FHN cubic gain.
    PiC,
    /// `pi_l`, the FHN linear gain.
    PiL,
    /// `pi_s`, the proprioceptive strain feedback gain.
    PiS,
}

impl Group {
    /// Every group, in the order of the fields of [`Params`].
    pub const ALL: [Group; 8] = [
        Group::Zeta,
        Group::PiF,
        Group::PiV,
        Group::PiEps,
        Group::Nf,
        Group::PiC,
        Group::PiL,
        Group::PiS,
    ];

    /// The names of [`Group::ALL`], in the same order (`NAMES[g as usize] == g.name()`).
    pub const NAMES: [&'static str; 8] = [
        "zeta", "pi_f", "pi_v", "pi_eps", "nf", "pi_c", "pi_l", "pi_s",
    ];

    /// The name used in topology and sweep files (`"pi_eps"`).
    pub const fn name(self) -> &'static str {
        Group::NAMES[self as usize]
    }

    /// The group named `name` (one of [`Group::NAMES`]).
    pub fn from_name(name: &str) -> Option<Group> {
        Group::ALL.into_iter().find(|g| g.name() == name)
    }

    /// The value of this group in `p`.
    pub fn get(self, p: &Params) -> f64 {
        let mut copy = *p;
        *self.field(&mut copy)
    }

    /// Set this group of `p` to `x`.
    pub fn set(self, p: &mut Params, x: f64) {
        *self.field(p) = x;
    }

    fn field(self, p: &mut Params) -> &mut f64 {
        match self {
            Group::Zeta => &mut p.zeta,
            Group::PiF => &mut p.pi_f,
            Group::PiV => &mut p.pi_v,
            Group::PiEps => &mut p.pi_eps,
            Group::Nf => &mut p.nf,
            Group::PiC => &mut p.pi_c,
            Group::PiL => &mut p.pi_l,
            Group::PiS => &mut p.pi_s,
        }
    }
}

impl std::fmt::Display for Group {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Dimensional parameters of one segment, SI units (docs/model.md section 1).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Dimensional {
    /// Mass of each of the two masses, kg.
    pub m: f64,
    /// Rest length of the segment (the length scale `l*`), m.
    pub l0: f64,
    /// Spring stiffness, N/m.
    pub k: f64,
    /// Damper coefficient, N s/m.
    pub b: f64,
    /// Maximum friction force, N.
    pub f_max: f64,
    /// Actuator gain (force per volt), N/V.
    pub k_v: f64,
    /// Membrane capacitance of the FHN circuit, F.
    pub c: f64,
    /// Cubic conductance coefficient, A/V^3.
    pub alpha: f64,
    /// Linear (negative) conductance, A/V.
    pub beta: f64,
    /// Strain feedback transconductance, A/m.
    pub gamma: f64,
    /// Friction velocity scale, m/s.
    pub eps_f: f64,
    /// Friction asymmetry offset, dimensionless.
    pub nf: f64,
}

/// The characteristic scales `l*`, `t*`, `V*`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Scales {
    /// Length scale `l* = l0`, m.
    pub l_star: f64,
    /// Time scale `t* = sqrt(m / (2k))`, s.
    pub t_star: f64,
    /// Voltage scale `V* = 100 sqrt(c / (t* alpha))`, V.
    pub v_star: f64,
}

/// Why dimensional parameters could not be converted.
#[derive(Debug, Error, PartialEq)]
pub enum ConvertError {
    /// A parameter that must be positive and finite was not.
    #[error("{name} must be a positive finite number, found {value}")]
    NotPositive {
        /// The parameter's name.
        name: &'static str,
        /// The value found.
        value: f64,
    },
    /// A parameter that must be finite was not.
    #[error("{name} must be a finite number, found {value}")]
    NotFinite {
        /// The parameter's name.
        name: &'static str,
        /// The value found.
        value: f64,
    },
    /// The groups cannot come from any dimensional set with the given scales.
    #[error("pi_c must be {expected} when V* = 100 sqrt(c / (t* alpha)), found {found}")]
    PiCFixed {
        /// The value the scale choice forces.
        expected: f64,
        /// The value found.
        found: f64,
    },
}

fn positive(name: &'static str, value: f64) -> Result<f64, ConvertError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(ConvertError::NotPositive { name, value })
    }
}

fn finite(name: &'static str, value: f64) -> Result<f64, ConvertError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(ConvertError::NotFinite { name, value })
    }
}

impl Dimensional {
    /// The characteristic scales of this parameter set.
    pub fn scales(&self) -> Result<Scales, ConvertError> {
        let m = positive("m", self.m)?;
        let k = positive("k", self.k)?;
        let l0 = positive("l0", self.l0)?;
        let c = positive("c", self.c)?;
        let alpha = positive("alpha", self.alpha)?;
        let t_star = (m / (2.0 * k)).sqrt();
        let v_star = VSTAR_FACTOR * (c / (t_star * alpha)).sqrt();
        Ok(Scales {
            l_star: l0,
            t_star,
            v_star,
        })
    }

    /// Every SI value by name, with whether it must be positive (otherwise it must only be
    /// finite), in field order.
    pub fn entries(&self) -> [(&'static str, f64, bool); 12] {
        [
            ("m", self.m, true),
            ("l0", self.l0, true),
            ("k", self.k, true),
            ("b", self.b, false),
            ("f_max", self.f_max, false),
            ("k_v", self.k_v, false),
            ("c", self.c, true),
            ("alpha", self.alpha, true),
            ("beta", self.beta, false),
            ("gamma", self.gamma, false),
            ("eps_f", self.eps_f, true),
            ("nf", self.nf, false),
        ]
    }

    /// Every SI value outside its domain, in field order (all of them, in one pass;
    /// [`Dimensional::to_groups`] fails with the first).
    pub fn problems(&self) -> Vec<ConvertError> {
        self.entries()
            .into_iter()
            .filter_map(|(name, value, must_be_positive)| {
                let checked = if must_be_positive {
                    positive(name, value)
                } else {
                    finite(name, value)
                };
                checked.err()
            })
            .collect()
    }

    /// The eight dimensionless groups and the scales used to form them.
    pub fn to_groups(&self) -> Result<(Params, Scales), ConvertError> {
        if let Some(e) = self.problems().into_iter().next() {
            return Err(e);
        }
        let sc = self.scales()?;
        let (m, k, c) = (self.m, self.k, self.c);
        let (b, f_max, k_v, beta, gamma, eps_f, nf) = (
            self.b, self.f_max, self.k_v, self.beta, self.gamma, self.eps_f, self.nf,
        );
        let Scales {
            l_star,
            t_star,
            v_star,
        } = sc;
        let p = Params {
            zeta: b / (2.0 * m * k).sqrt(),
            pi_f: f_max / (2.0 * k * l_star),
            pi_v: k_v * v_star / (2.0 * k * l_star),
            pi_eps: l_star / (t_star * eps_f),
            nf,
            pi_c: self.alpha * v_star * v_star * t_star / c,
            pi_l: beta * t_star / c,
            pi_s: gamma * l_star * t_star / (c * v_star),
        };
        Ok((p, sc))
    }

    /// The dimensional set with mass `m`, stiffness `k`, rest length `l0`, capacitance `c`
    /// and cubic coefficient `alpha` that has the groups `p` (the inverse of
    /// [`Dimensional::to_groups`]). `p.pi_c` must be the `1e4` the scale choice forces.
    pub fn from_groups(
        p: &Params,
        m: f64,
        k: f64,
        l0: f64,
        c: f64,
        alpha: f64,
    ) -> Result<Dimensional, ConvertError> {
        let mut d = Dimensional {
            m,
            l0,
            k,
            b: 0.0,
            f_max: 0.0,
            k_v: 0.0,
            c,
            alpha,
            beta: 0.0,
            gamma: 0.0,
            eps_f: 1.0,
            nf: p.nf,
        };
        let Scales {
            l_star,
            t_star,
            v_star,
        } = d.scales()?;
        let forced = VSTAR_FACTOR * VSTAR_FACTOR;
        if ((p.pi_c - forced) / forced).abs() > 1e-12 {
            return Err(ConvertError::PiCFixed {
                expected: forced,
                found: p.pi_c,
            });
        }
        d.b = p.zeta * (2.0 * m * k).sqrt();
        d.f_max = p.pi_f * 2.0 * k * l_star;
        d.k_v = p.pi_v * 2.0 * k * l_star / v_star;
        d.eps_f = l_star / (t_star * positive("pi_eps", p.pi_eps)?);
        d.beta = p.pi_l * c / t_star;
        d.gamma = p.pi_s * c * v_star / (l_star * t_star);
        Ok(d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper's orders of magnitude: V* ~ 0.1 V, l0 ~ 0.1 m, c ~ 1e-6 F, t* ~ 0.1 s,
    /// alpha ~ 10, beta, gamma ~ 0.1 give pi_l, pi_c, pi_s ~ 1e4.
    #[test]
    fn paper_orders_of_magnitude_give_groups_near_1e4() {
        let d = Dimensional {
            m: 0.2,
            l0: 0.1,
            k: 10.0,
            b: 9.4,
            f_max: 5.0,
            k_v: 10.0,
            c: 1e-6,
            alpha: 10.0,
            beta: 0.1,
            gamma: 0.1,
            eps_f: 0.1 / (0.1 * 4700.0),
            nf: 1.5,
        };
        let (p, sc) = d.to_groups().unwrap();
        assert!((sc.t_star - 0.1).abs() < 1e-15, "t* = {}", sc.t_star);
        assert!((sc.v_star - 0.1).abs() < 1e-15, "V* = {}", sc.v_star);
        for (name, v) in [("pi_l", p.pi_l), ("pi_c", p.pi_c), ("pi_s", p.pi_s)] {
            assert!((v / 1e4 - 1.0).abs() < 1e-12, "{name} = {v}, expected 1e4");
        }
        assert!((p.zeta - 4.7).abs() < 1e-12, "zeta = {}", p.zeta);
        assert!((p.pi_f - 2.5).abs() < 1e-12, "pi_f = {}", p.pi_f);
        assert!((p.pi_v - 0.5).abs() < 1e-12, "pi_v = {}", p.pi_v);
        assert!((p.pi_eps - 4700.0).abs() < 1e-9, "pi_eps = {}", p.pi_eps);
    }

    #[test]
    fn groups_round_trip_through_dimensional() {
        let p = Params::PAPER_FIG2;
        let d = Dimensional::from_groups(&p, 0.3, 7.0, 0.05, 2e-6, 3.0).unwrap();
        let (q, _) = d.to_groups().unwrap();
        for g in Group::ALL {
            let (a, b) = (g.get(&p), g.get(&q));
            assert!((a - b).abs() <= 1e-12 * a.abs(), "{g}: {a} -> {b}");
        }
        let d2 = Dimensional::from_groups(&q, 0.3, 7.0, 0.05, 2e-6, 3.0).unwrap();
        for (a, b) in [
            (d.b, d2.b),
            (d.k_v, d2.k_v),
            (d.gamma, d2.gamma),
            (d.eps_f, d2.eps_f),
        ] {
            assert!((a - b).abs() <= 1e-12 * a.abs(), "{a} vs {b}");
        }
    }

    #[test]
    fn closed_forms_of_the_paper_case() {
        let p = Params::PAPER_FIG2;
        assert!((p.v_fold() - 0.816_496_580_927_726).abs() < 1e-12);
        assert!((p.v_landing() - 1.632_993_161_855_452).abs() < 1e-12);
        assert!((p.s_switch().unwrap() - 0.544_331_053_951_817).abs() < 1e-12);
    }

    #[test]
    fn bad_dimensional_values_are_named() {
        let mut d = Dimensional::from_groups(&Params::PAPER_FIG2, 1.0, 1.0, 1.0, 1.0, 1.0).unwrap();
        d.m = -1.0;
        assert_eq!(
            d.to_groups().unwrap_err(),
            ConvertError::NotPositive {
                name: "m",
                value: -1.0
            }
        );
    }

    #[test]
    fn every_bad_dimensional_value_is_named_in_one_pass() {
        let mut d = Dimensional::from_groups(&Params::PAPER_FIG2, 1.0, 1.0, 1.0, 1.0, 1.0).unwrap();
        (d.m, d.b, d.eps_f) = (0.0, f64::INFINITY, -1.0);
        assert_eq!(
            d.problems(),
            vec![
                ConvertError::NotPositive {
                    name: "m",
                    value: 0.0
                },
                ConvertError::NotFinite {
                    name: "b",
                    value: f64::INFINITY
                },
                ConvertError::NotPositive {
                    name: "eps_f",
                    value: -1.0
                },
            ]
        );
        assert_eq!(d.to_groups().unwrap_err(), d.problems()[0]);
    }

    #[test]
    fn groups_are_named_once_and_address_their_fields() {
        let mut p = Params::PAPER_FIG2;
        for (i, g) in Group::ALL.into_iter().enumerate() {
            assert_eq!(g.name(), Group::NAMES[i]);
            assert_eq!(Group::from_name(g.name()), Some(g));
            g.set(&mut p, i as f64);
        }
        assert_eq!(Group::from_name("pi_x"), None);
        let want = Params {
            zeta: 0.0,
            pi_f: 1.0,
            pi_v: 2.0,
            pi_eps: 3.0,
            nf: 4.0,
            pi_c: 5.0,
            pi_l: 6.0,
            pi_s: 7.0,
        };
        assert_eq!(p, want);
        for (i, g) in Group::ALL.into_iter().enumerate() {
            assert_eq!(g.get(&p), i as f64, "{g}");
        }
        // The serde names are the file names.
        let json = serde_json::to_string(&Group::ALL).unwrap();
        let names: Vec<String> = Group::NAMES.iter().map(|n| format!("{n:?}")).collect();
        assert_eq!(json, format!("[{}]", names.join(",")));
    }
}
