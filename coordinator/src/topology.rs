//! TEMPORARY stub (replaced by the full parser from the topology branch).
#![allow(missing_docs)]
use segment::model::{Dimensional, Edge, Params, Scales, Stimulus};
use serde::{Deserialize, Serialize};
use std::path::Path;

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Topology {
    pub name: String,
    pub source: String,
    pub segments: usize,
    pub time: TimeSpec,
    pub params: Vec<Params>,
    pub v0: Vec<f64>,
    pub edges: Vec<Edge>,
    pub stimuli: Vec<Stimulus>,
    pub solver: SolverSpec,
    pub dimensional: Option<DimensionalSpec>,
}
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TimeSpec {
    pub t_end: f64,
    pub h: f64,
    pub sample_every: f64,
}
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SolverSpec {
    pub rtol: f64,
    pub atol: f64,
    pub method: Method,
}
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    Rodas4,
    Rodas5p,
}
impl Method {
    pub fn tableau(&self) -> &'static segment::solver::Tableau {
        match self {
            Method::Rodas4 => &segment::solver::RODAS4,
            Method::Rodas5p => &segment::solver::RODAS5P,
        }
    }
}
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DimensionalSpec {
    pub values: Dimensional,
    pub scales: Scales,
    pub groups: Params,
}

#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct TopologyError(String);

#[derive(Deserialize)]
struct Raw {
    name: Option<String>,
    segments: usize,
    time: Option<RawTime>,
    solver: Option<RawSolver>,
    segment: Option<Vec<RawSeg>>,
}
#[derive(Deserialize)]
struct RawTime {
    t_end: f64,
    h: f64,
    sample_every: f64,
}
#[derive(Deserialize)]
struct RawSolver {
    rtol: f64,
    atol: f64,
}
#[derive(Deserialize)]
struct RawSeg {
    id: usize,
    v0: f64,
}

pub fn load(path: &Path) -> Result<Topology, TopologyError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| TopologyError(format!("{}: {e}", path.display())))?;
    parse(&text, &path.display().to_string())
}
pub fn parse(text: &str, source: &str) -> Result<Topology, TopologyError> {
    let r: Raw = toml::from_str(text).map_err(|e| TopologyError(format!("{source}: {e}")))?;
    let n = r.segments;
    let mut v0 = vec![0.0; n];
    for s in r.segment.unwrap_or_default() {
        v0[s.id - 1] = s.v0;
    }
    let t = r.time.unwrap_or(RawTime {
        t_end: 200.0,
        h: 0.01,
        sample_every: 0.05,
    });
    let s = r.solver.unwrap_or(RawSolver {
        rtol: 1e-6,
        atol: 1e-9,
    });
    Ok(Topology {
        name: r.name.unwrap_or("topology".into()),
        source: source.into(),
        segments: n,
        time: TimeSpec {
            t_end: t.t_end,
            h: t.h,
            sample_every: t.sample_every,
        },
        params: vec![Params::PAPER_FIG2; n],
        v0,
        edges: vec![],
        stimuli: vec![],
        solver: SolverSpec {
            rtol: s.rtol,
            atol: s.atol,
            method: Method::Rodas4,
        },
        dimensional: None,
    })
}
pub fn load_dimensional(path: &Path) -> Result<DimensionalSpec, TopologyError> {
    Err(TopologyError(format!("{}: stub", path.display())))
}
