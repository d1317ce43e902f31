//! Injected faults (a topology's `[[fault]]` tables, docs/model.md section 6): a part of a
//! segment fails at a time and, optionally, recovers.
//!
//! - `controller`: the segment's FHN circuit fails: its voltage decays, `V_i' = -V_i`
//!   (no current, feedback or coupling input), so its actuator fades and its body stays in
//!   the chain as a passive spring-damper;
//! - `sensor`: its proprioception fails: its own strain feedback and every edge it is the
//!   source of deliver zero;
//! - `actuator`: its force gain `pi_v` drops by `factor`.
//!
//! A fault acts on `[at, until)`. Like stimuli, faults are piecewise constant in time: the
//! right-hand side stays autonomous within a piece ([`Health`] set per piece), and every
//! runner cuts its pieces at the fault edges ([`Fault::cut`]).

use serde::{Deserialize, Serialize};

/// What fails.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum FaultKind {
    /// The FHN circuit: `V' = -V`.
    Controller,
    /// Strain feedback and out-edges deliver zero.
    Sensor,
    /// The force gain is multiplied by `factor` (>= 0).
    Actuator {
        /// The remaining fraction of `pi_v`.
        factor: f64,
    },
}

/// One injected fault of segment `segment` (1-based) on `[at, until)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Fault {
    /// The segment.
    pub segment: usize,
    /// What fails.
    #[serde(flatten)]
    pub kind: FaultKind,
    /// When it fails.
    pub at: f64,
    /// When it recovers (`f64::INFINITY`: never).
    pub until: f64,
}

/// A segment's health in one piece of time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Health {
    /// Its FHN circuit works.
    pub controller: bool,
    /// Its strain feedback and out-edges work.
    pub sensor: bool,
    /// The factor on its force gain.
    pub actuator: f64,
}

impl Health {
    /// Nothing failed.
    pub const OK: Health = Health {
        controller: true,
        sensor: true,
        actuator: 1.0,
    };

    /// The factor on the signals the segment sends (0 when its sensor failed).
    pub fn sensing(&self) -> f64 {
        if self.sensor {
            1.0
        } else {
            0.0
        }
    }
}

impl Default for Health {
    fn default() -> Self {
        Health::OK
    }
}

impl Fault {
    /// Whether the fault acts at `t`.
    pub fn acts_at(&self, t: f64) -> bool {
        self.at <= t && t < self.until
    }

    /// The health of segment `segment` at `t` under `faults` (several faults of one
    /// segment combine; actuator factors multiply).
    pub fn health_at<'a>(
        faults: impl Iterator<Item = &'a Fault>,
        segment: usize,
        t: f64,
    ) -> Health {
        let mut h = Health::OK;
        for f in faults.filter(|f| f.segment == segment && f.acts_at(t)) {
            match f.kind {
                FaultKind::Controller => h.controller = false,
                FaultKind::Sensor => h.sensor = false,
                FaultKind::Actuator { factor } => h.actuator *= factor,
            }
        }
        h
    }

    /// Every segment's health at `t`, into `out` (index `i - 1`).
    pub fn fill<'a>(faults: impl Iterator<Item = &'a Fault> + Clone, t: f64, out: &mut [Health]) {
        for (k, h) in out.iter_mut().enumerate() {
            *h = Fault::health_at(faults.clone(), k + 1, t);
        }
    }

    /// Add the fault edges inside `[t0, t1]` to the piece ends `out` (as
    /// `Stimulus::pieces` made them: ascending, distinct, ending with `t1`), keeping them
    /// ascending and distinct; edges within `EDGE_SLACK` of `t0` or `t1` count as on them.
    pub fn cut<'a>(faults: impl Iterator<Item = &'a Fault>, t0: f64, t1: f64, out: &mut Vec<f64>) {
        let slack = super::chain::EDGE_SLACK * t0.abs().max(t1.abs()).max(1.0);
        let before = out.len();
        for f in faults {
            for e in [f.at, f.until] {
                if e > t0 + slack && e < t1 - slack {
                    out.push(e);
                }
            }
        }
        if out.len() > before {
            out.sort_by(f64::total_cmp);
            out.dedup();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn health_combines_the_faults_acting_at_a_time() {
        let faults = [
            Fault {
                segment: 2,
                kind: FaultKind::Controller,
                at: 1.0,
                until: 3.0,
            },
            Fault {
                segment: 2,
                kind: FaultKind::Actuator { factor: 0.5 },
                at: 2.0,
                until: f64::INFINITY,
            },
            Fault {
                segment: 2,
                kind: FaultKind::Actuator { factor: 0.5 },
                at: 2.5,
                until: 4.0,
            },
        ];
        assert_eq!(Fault::health_at(faults.iter(), 2, 0.5), Health::OK);
        assert_eq!(Fault::health_at(faults.iter(), 1, 2.0), Health::OK);
        let h = Fault::health_at(faults.iter(), 2, 2.75);
        assert!(!h.controller && h.sensor && h.actuator == 0.25);
        let h = Fault::health_at(faults.iter(), 2, 3.0);
        assert!(h.controller && h.actuator == 0.25, "until is exclusive");
        let mut out = vec![2.2, 10.0];
        Fault::cut(faults.iter(), 0.0, 10.0, &mut out);
        assert_eq!(out, vec![1.0, 2.0, 2.2, 2.5, 3.0, 4.0, 10.0]);
    }
}
