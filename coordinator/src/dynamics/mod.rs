//! The dynamics toolkit behind `crawler continue` (docs/dynamics.md): equilibria and
//! periodic orbits of a topology's chain ODE followed as one parameter varies, with their
//! stability and the bifurcations between them.
//!
//! - [`Reduced`]: the chain in relative coordinates (strains, velocities, voltages). The
//!   chain is invariant under translation, so its equilibria and its crawling limit
//!   cycles are isolated only once the positions are replaced by the strains.
//! - [`Family`]: a topology and one key (as in sweep files) -> the ODE at a value.
//! - [`arclength`]: pseudo-arclength continuation (predictor, corrector, step control).
//! - [`equilibria`]: branches of equilibria, eigenvalues, folds, branch points, Hopf
//!   points with their first Lyapunov coefficient.
//! - [`orbits`]: periodic orbits by single shooting on the stiff solver, Floquet
//!   multipliers, folds of cycles, period doubling, and the period law near a branch end.
//!
//! Stimulus currents are not part of the continued system: the chain is autonomous here.

pub mod arclength;
pub mod driver;
pub mod equilibria;
pub mod orbits;
pub mod phase;
pub mod phase_model;
mod reduced;

pub use reduced::Reduced;

use segment::model::{Chain, Group};

use crate::sweep::{self, Target};
use crate::topology::{Topology, TopologyError};

/// A topology with one of its numbers left free: the chain ODE at each value.
#[derive(Clone, Debug)]
pub struct Family {
    base: Topology,
    key: String,
    target: Target,
}

impl Family {
    /// The family of `base` in key `key` (`params.pi_s`, `segment.2.pi_v`, `edge.1.gain`,
    /// `edges.scale`): `Err` says why the key names nothing continuable.
    pub fn new(base: Topology, key: &str) -> Result<Family, String> {
        let target = sweep::target(key, &base)?;
        let delayed = base.edges().iter().position(|e| e.delay > 0.0);
        if matches!(target, Target::EdgeDelay(_) | Target::EdgesDelay) || delayed.is_some() {
            let which = delayed.map_or_else(|| key.to_string(), |k| format!("edge {}", k + 1));
            return Err(format!(
                "{which}: continuation and phase responses work on the chain ODE, and an edge \
                 delay makes it a delay equation (sweep the delay with crawler sweep instead)"
            ));
        }
        match target {
            Target::Param(_)
            | Target::SegmentParam(..)
            | Target::EdgeGain(_)
            | Target::EdgeScale => {}
            _ => {
                return Err(format!(
                    "{key} does not change the ODE (initial values, stimuli and times are \
                     not parameters of the continued system); use params.<group>, \
                     segment.<id>.<group>, edge.<n>.gain or edges.scale"
                ))
            }
        }
        Ok(Family {
            base,
            key: key.to_string(),
            target,
        })
    }

    /// The key as given.
    pub fn key(&self) -> &str {
        &self.key
    }

    /// The base topology.
    pub fn base(&self) -> &Topology {
        &self.base
    }

    /// The group the key sets, when it sets one.
    pub fn group(&self) -> Option<Group> {
        match self.target {
            Target::Param(g) | Target::SegmentParam(_, g) => Some(g),
            _ => None,
        }
    }

    /// The key's value in the base topology (1 for `edges.scale`).
    pub fn base_value(&self) -> f64 {
        match self.target {
            Target::Param(g) => g.get(&self.base.params()[0]),
            Target::SegmentParam(i, g) => g.get(&self.base.params()[i - 1]),
            Target::EdgeGain(n) => self.base.edges()[n - 1].gain,
            _ => 1.0,
        }
    }

    /// The topology at value `p`, checked as a topology file is.
    pub fn topology_at(&self, p: f64) -> Result<Topology, TopologyError> {
        self.base.modify(|t| sweep::apply(t, &self.target, p))
    }

    /// The reduced chain ODE at value `p` (stimuli off); `Err` names the key, the value
    /// and the rules the topology there breaks.
    pub fn system_at(&self, p: f64) -> Result<Reduced, String> {
        self.topology_at(p)
            .map(|t| Self::system_of(&t))
            .map_err(|e| format!("{} = {p}: {}", self.key, e.messages().join("; ")))
    }

    /// The reduced chain ODE of topology `t` (stimuli off).
    pub fn system_of(t: &Topology) -> Reduced {
        Reduced::new(Chain::new(t.params().clone(), t.edges().clone()))
    }
}

/// The max-norm distance of two states.
pub(crate) fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// A complex number as the outputs write it: `[re, im]`.
pub type Complex = [f64; 2];

/// Sort eigenvalues or multipliers by `key`, largest first, as `[re, im]` pairs.
pub(crate) fn sorted_by(
    values: impl IntoIterator<Item = nalgebra::Complex<f64>>,
    key: impl Fn(&nalgebra::Complex<f64>) -> f64,
) -> Vec<Complex> {
    let mut v: Vec<nalgebra::Complex<f64>> = values.into_iter().collect();
    v.sort_by(|a, b| key(b).total_cmp(&key(a)).then(b.im.total_cmp(&a.im)));
    v.into_iter().map(|c| [c.re, c.im]).collect()
}
