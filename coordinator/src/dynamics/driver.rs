//! One continuation job: every branch of equilibria found from the seeds at both ends of
//! the range, the branch of periodic orbits from the orbit a simulation settles on, the
//! bifurcations on them, and what they say about the onset of oscillation.

use serde::Serialize;

use super::equilibria::{self, Bifurcation, EqBranch};
use super::orbits::{self, OrbitBranch, Tolerance};
use super::Family;

/// What to continue and how.
#[derive(Clone, Debug)]
pub struct Settings {
    /// Start of the range.
    pub from: f64,
    /// End of the range.
    pub to: f64,
    /// Points per branch at most.
    pub max_points: usize,
    /// Follow equilibria.
    pub equilibria: bool,
    /// Follow periodic orbits.
    pub orbits: bool,
    /// The shooting tolerances.
    pub tol: Tolerance,
    /// How long the search for a first periodic orbit may integrate.
    pub settle: f64,
}

/// A branch: equilibria or periodic orbits.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Branch {
    /// Equilibria.
    Equilibrium(EqBranch),
    /// Periodic orbits.
    Periodic(OrbitBranch),
}

/// The result of a continuation.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Continuation {
    /// The key continued.
    pub key: String,
    /// The range.
    pub from: f64,
    /// The range.
    pub to: f64,
    /// Every branch followed.
    pub branches: Vec<Branch>,
    /// Every bifurcation detected, in branch order.
    pub bifurcations: Vec<Bifurcation>,
    /// Why no periodic branch was followed, when none was.
    pub periodic_search: Option<String>,
}

/// Run the continuation of `family` over `s.from..s.to`.
pub fn run(family: &Family, s: &Settings) -> Continuation {
    let mut branches = Vec::new();
    let mut bifurcations = Vec::new();
    if s.equilibria {
        let v0 = family.base().v0().clone();
        let mut ends: Vec<(f64, Vec<f64>)> = Vec::new();
        for (start, stop) in [(s.from, s.to), (s.to, s.from)] {
            let Ok(sys) = family.system_at(start) else {
                continue;
            };
            for z in equilibria::find(&sys, &v0) {
                // A branch already followed through this point is not followed again.
                let seen = ends
                    .iter()
                    .any(|(p, w)| *p == start && super::distance(w, &z) < 1e-6);
                if seen {
                    continue;
                }
                let index = branches.len();
                let b = equilibria::continue_branch(
                    family,
                    &z,
                    start,
                    stop,
                    s.max_points,
                    index,
                    &mut bifurcations,
                );
                if let Some(last) = b.points.last() {
                    ends.push((last.value, last.state.clone()));
                }
                branches.push(Branch::Equilibrium(b));
            }
        }
    }
    let mut periodic_search = None;
    if s.orbits {
        let mut reasons = Vec::new();
        for (start, stop) in [(s.from, s.to), (s.to, s.from)] {
            match orbits::initial(family, start, s.settle, s.tol) {
                Ok((z0, period)) => {
                    let index = branches.len();
                    let b = orbits::continue_branch(
                        family,
                        &z0,
                        period,
                        start,
                        stop,
                        s.tol,
                        s.max_points,
                        index,
                        &mut bifurcations,
                    );
                    end_of_branch(&b, index, &mut bifurcations);
                    branches.push(Branch::Periodic(b));
                    reasons.clear();
                    break;
                }
                Err(why) => reasons.push(why),
            }
        }
        if !reasons.is_empty() {
            periodic_search = Some(reasons.join("; "));
        }
    }
    Continuation {
        key: family.key().to_string(),
        from: s.from,
        to: s.to,
        branches,
        bifurcations,
        periodic_search,
    }
}

/// A periodic branch that stopped inside the range ends at a bifurcation of its own: the
/// period there and the fitted period laws are the evidence of which one.
fn end_of_branch(b: &OrbitBranch, index: usize, out: &mut Vec<Bifurcation>) {
    if !b.end.starts_with("cannot continue") {
        return;
    }
    let Some(last) = b.points.last() else {
        return;
    };
    let laws = orbits::period_laws(&b.points, 12);
    // How much the period grew over the last tenth of the branch's parameter span.
    let first = &b.points[0];
    let span = (last.value - first.value).abs();
    let at_tenth = b
        .points
        .iter()
        .rev()
        .find(|o| (o.value - last.value).abs() >= 0.1 * span)
        .unwrap_or(first);
    out.push(Bifurcation {
        kind: "branch_end",
        value: last.value,
        branch: index,
        evidence: serde_json::json!({
            "why": b.end,
            "period": last.period,
            "max_abs_voltage": last.max_abs_voltage,
            "period_growth_over_last_tenth": last.period / at_tenth.period,
            "period_laws": laws,
            "multipliers": last.multipliers,
        }),
    });
}
