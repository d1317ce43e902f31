//! Topology files: the TOML description of a crawler (INTERFACE.md, "Topology file (TOML)").
//!
//! A chain of `N` segments (ids `1..=N`, tail to head), each with the eight dimensionless
//! groups of the paper's Table 1 ("Excitable crawling", Arbelaiz, Franci, Leonard, Sepulchre,
//! Bamieh), CPG coupling edges, external current pulses, and the time and solver settings.
//!
//! Reading happens in two stages:
//!
//! 1. A strict raw serde type (`deny_unknown_fields` on every table) parsed by the `toml`
//!    crate. Syntax errors, wrong types, unknown keys, unknown signal or method names and
//!    missing required keys stop here, with toml's own line/column message and snippet
//!    ([`TopologyError::Parse`]).
//! 2. One validation pass into the checked [`Topology`]. It collects *every* problem of the
//!    file, each naming its item (`edge 3`, `stimulus 2`, `[time] t_end`) and, from the
//!    [`toml::Spanned`] byte spans, its line and column ([`TopologyError::Invalid`]).
//!
//! Parameters of segment `i` are built in layers: [`Params::PAPER_FIG2`], then `[params]`
//! (or the groups derived from `[dimensional]` by [`Dimensional::to_groups`]), then the
//! `[[segment]]` entry with `id = i`, if any.

use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};

use segment::local::Hold;
use segment::model::{ConvertError, Dimensional, Edge, Params, Scales, Signal, Stimulus};
use serde::{Deserialize, Serialize};
use thiserror::Error;
use toml::Spanned;

/// The largest number of segments a topology may declare.
pub const MAX_SEGMENTS: usize = 4096;

/// The `source` of a topology parsed from a string without a file.
pub const STRING_SOURCE: &str = "<string>";

/// The `name` of a topology parsed from a string without a `name` key.
pub const STRING_NAME: &str = "topology";

// ---------------------------------------------------------------------------------------
// Checked types
// ---------------------------------------------------------------------------------------

/// A validated topology: every id is in range, every number is finite and in its domain.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Topology {
    /// The `name` key; default: the file stem (or `"topology"` for strings).
    pub name: String,
    /// The file path as given (or `"<string>"`), used in error messages.
    pub source: String,
    /// Number of segments `N`, `1..=MAX_SEGMENTS`.
    pub segments: usize,
    /// `[time]`.
    pub time: TimeSpec,
    /// The groups of each segment, index `i - 1`: [`Params::PAPER_FIG2`], overridden by
    /// `[params]` or `[dimensional]`, overridden by the segment's `[[segment]]` entry.
    pub params: Vec<Params>,
    /// Initial voltage of each segment, index `i - 1`; default 0.
    pub v0: Vec<f64>,
    /// `[[edge]]`, in file order (1-based segment ids).
    pub edges: Vec<Edge>,
    /// `[[stimulus]]`, in file order (1-based segment ids); pulses on one segment never
    /// overlap.
    pub stimuli: Vec<Stimulus>,
    /// `[solver]`.
    pub solver: SolverSpec,
    /// The SI values, scales and derived groups; `Some` when the file had `[dimensional]`.
    pub dimensional: Option<DimensionalSpec>,
}

/// The `[time]` table (dimensionless time).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct TimeSpec {
    /// End of the simulation, `> 0`. Default 200.
    pub t_end: f64,
    /// Communication step of the lockstep scheme, `0 < h <= t_end`. Default 0.01.
    pub h: f64,
    /// Sampling interval of `trajectory.csv`, `> 0`. Default 0.05.
    pub sample_every: f64,
    /// How the lockstep scheme holds neighbours' values over a communication step:
    /// `"zoh"` (constant), `"linear"` (extrapolated) or `"continuous"` (extrapolated
    /// without a jump at the communication points). Default `"linear"`.
    pub hold: Hold,
}

impl Default for TimeSpec {
    fn default() -> Self {
        TimeSpec {
            t_end: 200.0,
            h: 0.01,
            sample_every: 0.05,
            hold: Hold::Linear,
        }
    }
}

/// The `[solver]` table: tolerances and method of the stiff integrators.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SolverSpec {
    /// Relative tolerance, in `(0, 1)`. Default 1e-6.
    pub rtol: f64,
    /// Absolute tolerance, `> 0`. Default 1e-9.
    pub atol: f64,
    /// The Rosenbrock method. Default [`Method::Rodas4`].
    pub method: Method,
}

impl Default for SolverSpec {
    fn default() -> Self {
        SolverSpec {
            rtol: 1e-6,
            atol: 1e-9,
            method: Method::Rodas4,
        }
    }
}

pub use segment::solver::Method;

/// A `[dimensional]` table: SI values, the scales they define and the groups they give.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct DimensionalSpec {
    /// The SI values as written.
    pub values: Dimensional,
    /// `l*`, `t*`, `V*`.
    pub scales: Scales,
    /// The eight groups derived from `values` (before any `[[segment]]` override).
    pub groups: Params,
}

impl Topology {
    /// Every rule of the file validation that this topology breaks, each naming its item
    /// (`"edge 2: gain: must be a finite number, found inf"`); empty when it is valid.
    ///
    /// A loaded topology is always valid; this re-checks topologies built or changed in
    /// code (sweep points, benchmark chains, scaled gains) before a runner relies on them.
    /// It does not re-derive `dimensional`, which only records where the groups came from.
    pub fn problems(&self) -> Vec<String> {
        let mut out = Vec::new();
        if !usable_name(&self.name) {
            out.push(format!(
                "name: must be usable as a directory name (non-empty, no '/', '\\', '.' or \
                 '..'), found {:?}",
                self.name
            ));
        }
        let mut number = |what: String, x: f64, rule: Rule| {
            if !rule.holds(x) {
                out.push(format!(
                    "{what}: must be {}, found {}",
                    rule.expected(),
                    Num(x)
                ));
            }
        };
        let t = &self.time;
        number("[time] t_end".into(), t.t_end, Rule::Positive);
        number("[time] h".into(), t.h, Rule::Positive);
        number("[time] sample_every".into(), t.sample_every, Rule::Positive);
        number("[solver] rtol".into(), self.solver.rtol, Rule::OpenUnit);
        number("[solver] atol".into(), self.solver.atol, Rule::Positive);
        for (i, p) in self.params.iter().enumerate() {
            for name in Params::NAMES {
                let x = p.get(name).unwrap_or(f64::NAN);
                number(
                    format!("segment {}: {name}", i + 1),
                    x,
                    Rule::of_group(name),
                );
            }
        }
        for (i, &v) in self.v0.iter().enumerate() {
            number(format!("segment {}: v0", i + 1), v, Rule::Finite);
        }
        for (k, e) in self.edges.iter().enumerate() {
            number(format!("edge {}: gain", k + 1), e.gain, Rule::Finite);
        }
        for (k, s) in self.stimuli.iter().enumerate() {
            number(
                format!("stimulus {}: start", k + 1),
                s.start,
                Rule::NonNegative,
            );
            number(format!("stimulus {}: end", k + 1), s.end, Rule::Finite);
            number(
                format!("stimulus {}: current", k + 1),
                s.current,
                Rule::Finite,
            );
        }
        if Rule::Positive.holds(t.t_end) && Rule::Positive.holds(t.h) && t.h > t.t_end {
            out.push(format!(
                "[time] h: must not exceed t_end (h = {}, t_end = {})",
                Num(t.h),
                Num(t.t_end)
            ));
        }
        let n = self.segments;
        if !(1..=MAX_SEGMENTS).contains(&n) {
            out.push(format!(
                "segments: must be a positive integer (at least 1, at most {MAX_SEGMENTS}), \
                 found {n}"
            ));
        }
        for (what, len) in [("params", self.params.len()), ("v0", self.v0.len())] {
            if len != n {
                out.push(format!("{what}: {len} entries for {n} segments"));
            }
        }
        let exists = |id: usize| (1..=n).contains(&id);
        for (k, e) in self.edges.iter().enumerate() {
            let k = k + 1;
            for (end, id) in [("from", e.from), ("to", e.to)] {
                if !exists(id) {
                    out.push(format!(
                        "edge {k}: `{end}`: segment {id} does not exist (segments are 1..={n})"
                    ));
                }
            }
            if e.from == e.to {
                out.push(format!(
                    "edge {k}: from = to = {}: self-edges are not allowed",
                    e.from
                ));
            }
        }
        for (k, s) in self.stimuli.iter().enumerate() {
            let k = k + 1;
            if !exists(s.segment) {
                out.push(format!(
                    "stimulus {k}: segment: segment {} does not exist (segments are 1..={n})",
                    s.segment
                ));
            }
            if s.start.is_finite() && s.end.is_finite() && s.start >= s.end {
                out.push(format!(
                    "stimulus {k}: window [{}, {}) is empty or inverted (start must be < end)",
                    Num(s.start),
                    Num(s.end)
                ));
            }
            for (j, o) in self.stimuli[..k - 1].iter().enumerate() {
                if o.segment == s.segment && s.start < o.end && o.start < s.end {
                    out.push(format!(
                        "stimulus {k}: window [{}, {}) on segment {} overlaps stimulus {}'s \
                         window [{}, {})",
                        Num(s.start),
                        Num(s.end),
                        s.segment,
                        j + 1,
                        Num(o.start),
                        Num(o.end)
                    ));
                }
            }
        }
        out
    }
}

// ---------------------------------------------------------------------------------------
// Errors
// ---------------------------------------------------------------------------------------

/// Why a topology file could not be loaded.
#[derive(Debug, Error)]
pub enum TopologyError {
    /// The file could not be read.
    #[error("{}: cannot read the topology file: {error}", path.display())]
    Read {
        /// The path as given.
        path: PathBuf,
        /// The I/O error.
        #[source]
        error: std::io::Error,
    },
    /// The file is not valid TOML, has a value of the wrong type, an unknown key, or lacks
    /// a required key of a table. toml's message (line, column, snippet) is kept intact.
    #[error("{path}: {error}")]
    Parse {
        /// The source (file path as given, or `"<string>"`).
        path: String,
        /// toml's error, with its line, column and snippet.
        #[source]
        error: toml::de::Error,
    },
    /// The file parsed but its values break the rules; every problem found is listed.
    #[error("{path}: invalid topology, {}", ProblemList(.problems))]
    Invalid {
        /// The source (file path as given, or `"<string>"`).
        path: String,
        /// Every problem of the file, in file order.
        problems: Vec<Problem>,
    },
}

/// One validation problem, located where the file allows.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Problem {
    /// 1-based line of the offending value or item, when known.
    pub line: Option<usize>,
    /// 1-based column (in characters) of the offending value or item, when known.
    pub column: Option<usize>,
    /// What is wrong, naming the item, e.g. "edge 3: \`to\`: segment 7 does not exist
    /// (segments are 1..=4)".
    pub message: String,
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (self.line, self.column) {
            (Some(line), Some(column)) => write!(f, "line {line}, column {column}: ")?,
            (Some(line), None) => write!(f, "line {line}: ")?,
            _ => {}
        }
        f.write_str(&self.message)
    }
}

/// Display of a problem list: a count, then one problem per indented line.
struct ProblemList<'a>(&'a [Problem]);

impl fmt::Display for ProblemList<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let n = self.0.len();
        write!(f, "{n} problem{}:", if n == 1 { "" } else { "s" })?;
        for p in self.0 {
            write!(f, "\n  {p}")?;
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------
// Entry points
// ---------------------------------------------------------------------------------------

/// Read, parse and validate the topology file at `path`.
///
/// `source` is `path` as given; `name` defaults to the file stem.
pub fn load(path: &Path) -> Result<Topology, TopologyError> {
    let text = read(path)?;
    check(&text, &path.display().to_string(), &default_name(path))
}

/// Parse and validate a topology given as text; `source` names it in errors (a path, or
/// [`STRING_SOURCE`]). `name` defaults to [`STRING_NAME`].
pub fn parse(text: &str, source: &str) -> Result<Topology, TopologyError> {
    check(text, source, STRING_NAME)
}

/// The `[dimensional]` table of the file at `path`, converted to groups and scales (for
/// `crawler groups FILE`).
///
/// The whole file is parsed strictly (syntax, types, unknown keys), so a full topology
/// works as well as a file holding only `[dimensional]`; `segments` is not required and
/// the other tables are not validated. The file must have `[dimensional]` and not also
/// `[params]`.
pub fn load_dimensional(path: &Path) -> Result<DimensionalSpec, TopologyError> {
    let text = read(path)?;
    parse_dimensional(&text, &path.display().to_string())
}

/// [`load_dimensional`] for text; `source` names it in errors.
pub fn parse_dimensional(text: &str, source: &str) -> Result<DimensionalSpec, TopologyError> {
    let raw = parse_raw(text, source)?;
    let mut ck = Checker::new(text);
    ck.exclusive_params(&raw);
    let spec = match &raw.dimensional {
        Some(d) => ck.dimensional(d),
        None => {
            ck.report(
                None,
                "no [dimensional] table: give the SI values m, l0, k, b, f_max, k_v, c, alpha, \
                 beta, gamma, eps_f, nf"
                    .to_string(),
            );
            None
        }
    };
    ck.finish(source)?;
    // `finish` succeeded, so the conversion did.
    spec.ok_or_else(|| TopologyError::Invalid {
        path: source.to_string(),
        problems: vec![Problem {
            line: None,
            column: None,
            message: "[dimensional]: conversion failed".to_string(),
        }],
    })
}

fn read(path: &Path) -> Result<String, TopologyError> {
    std::fs::read_to_string(path).map_err(|error| TopologyError::Read {
        path: path.to_path_buf(),
        error,
    })
}

fn default_name(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| STRING_NAME.to_string())
}

fn parse_raw(text: &str, source: &str) -> Result<RawTopology, TopologyError> {
    toml::from_str(text).map_err(|error| TopologyError::Parse {
        path: source.to_string(),
        error,
    })
}

fn check(text: &str, source: &str, default_name: &str) -> Result<Topology, TopologyError> {
    let raw = parse_raw(text, source)?;
    let mut ck = Checker::new(text);
    let topology = ck.topology(raw, source, default_name);
    ck.finish(source)?;
    Ok(topology)
}

// ---------------------------------------------------------------------------------------
// Raw types: exactly the schema, nothing checked beyond TOML types
// ---------------------------------------------------------------------------------------

/// A table of the schema, `T`, read only from a TOML table.
///
/// serde's derived struct visitors also accept an array, filling the fields in order, so
/// without this `time = [400.0, 0.01, 0.05, "zoh"]` would be read as a `[time]` table and
/// `edge = [[1, 2, "strain", 1.0]]` as an `[[edge]]`. An array is an error here
/// ("invalid type: sequence, expected the table ..."), located by toml like any other.
#[derive(Clone, Debug)]
pub(crate) struct Table<T>(pub(crate) T);

impl<T> std::ops::Deref for Table<T> {
    type Target = T;

    fn deref(&self) -> &T {
        &self.0
    }
}

impl<'de, T: Deserialize<'de>> Deserialize<'de> for Table<T> {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct Visitor<T>(std::marker::PhantomData<T>);

        impl<'de, T: Deserialize<'de>> serde::de::Visitor<'de> for Visitor<T> {
            type Value = T;

            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a table (`[name]` or `{ key = value, ... }`)")
            }

            fn visit_map<A: serde::de::MapAccess<'de>>(self, map: A) -> Result<T, A::Error> {
                T::deserialize(serde::de::value::MapAccessDeserializer::new(map))
            }
        }

        deserializer
            .deserialize_map(Visitor(std::marker::PhantomData))
            .map(Table)
    }
}

/// An array of tables of the schema (`[[edge]]`, ...), read only from a TOML array: a
/// single `[edge]` table is an error saying that `[[edge]]` was expected.
#[derive(Clone, Debug)]
pub(crate) struct Tables<T>(pub(crate) Vec<T>);

impl<T> Default for Tables<T> {
    fn default() -> Self {
        Tables(Vec::new())
    }
}

impl<T> std::ops::Deref for Tables<T> {
    type Target = Vec<T>;

    fn deref(&self) -> &Vec<T> {
        &self.0
    }
}

impl<'de, T: Deserialize<'de>> Deserialize<'de> for Tables<T> {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct Visitor<T>(std::marker::PhantomData<T>);

        impl<'de, T: Deserialize<'de>> serde::de::Visitor<'de> for Visitor<T> {
            type Value = Vec<T>;

            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("an array of tables (`[[name]]`, one per item)")
            }

            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> Result<Vec<T>, A::Error> {
                let mut out = Vec::new();
                while let Some(item) = seq.next_element()? {
                    out.push(item);
                }
                Ok(out)
            }
        }

        deserializer
            .deserialize_seq(Visitor(std::marker::PhantomData))
            .map(Tables)
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTopology {
    name: Option<Spanned<String>>,
    segments: Option<Spanned<i64>>,
    time: Option<Table<RawTime>>,
    params: Option<Spanned<Table<RawParams>>>,
    dimensional: Option<Spanned<Table<RawDimensional>>>,
    #[serde(default)]
    segment: Tables<Spanned<Table<RawSegment>>>,
    #[serde(default)]
    edge: Tables<Spanned<Table<RawEdge>>>,
    #[serde(default)]
    stimulus: Tables<Spanned<Table<RawStimulus>>>,
    solver: Option<Table<RawSolver>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTime {
    t_end: Option<Spanned<f64>>,
    h: Option<Spanned<f64>>,
    sample_every: Option<Spanned<f64>>,
    hold: Option<Hold>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawParams {
    zeta: Option<Spanned<f64>>,
    pi_f: Option<Spanned<f64>>,
    pi_v: Option<Spanned<f64>>,
    pi_eps: Option<Spanned<f64>>,
    nf: Option<Spanned<f64>>,
    pi_c: Option<Spanned<f64>>,
    pi_l: Option<Spanned<f64>>,
    pi_s: Option<Spanned<f64>>,
}

impl RawParams {
    /// The given groups, in [`Params::NAMES`] order.
    fn groups(&self) -> [(&'static str, Option<&Spanned<f64>>); 8] {
        [
            ("zeta", self.zeta.as_ref()),
            ("pi_f", self.pi_f.as_ref()),
            ("pi_v", self.pi_v.as_ref()),
            ("pi_eps", self.pi_eps.as_ref()),
            ("nf", self.nf.as_ref()),
            ("pi_c", self.pi_c.as_ref()),
            ("pi_l", self.pi_l.as_ref()),
            ("pi_s", self.pi_s.as_ref()),
        ]
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDimensional {
    m: Spanned<f64>,
    l0: Spanned<f64>,
    k: Spanned<f64>,
    b: Spanned<f64>,
    f_max: Spanned<f64>,
    k_v: Spanned<f64>,
    c: Spanned<f64>,
    alpha: Spanned<f64>,
    beta: Spanned<f64>,
    gamma: Spanned<f64>,
    eps_f: Spanned<f64>,
    nf: Spanned<f64>,
}

impl RawDimensional {
    fn values(&self) -> Dimensional {
        Dimensional {
            m: *self.m.get_ref(),
            l0: *self.l0.get_ref(),
            k: *self.k.get_ref(),
            b: *self.b.get_ref(),
            f_max: *self.f_max.get_ref(),
            k_v: *self.k_v.get_ref(),
            c: *self.c.get_ref(),
            alpha: *self.alpha.get_ref(),
            beta: *self.beta.get_ref(),
            gamma: *self.gamma.get_ref(),
            eps_f: *self.eps_f.get_ref(),
            nf: *self.nf.get_ref(),
        }
    }

    fn span_of(&self, name: &str) -> Option<Range<usize>> {
        let v = match name {
            "m" => &self.m,
            "l0" => &self.l0,
            "k" => &self.k,
            "b" => &self.b,
            "f_max" => &self.f_max,
            "k_v" => &self.k_v,
            "c" => &self.c,
            "alpha" => &self.alpha,
            "beta" => &self.beta,
            "gamma" => &self.gamma,
            "eps_f" => &self.eps_f,
            "nf" => &self.nf,
            _ => return None,
        };
        Some(v.span())
    }
}

/// Mutable access to a field of [`Dimensional`] by its name.
fn dimensional_field<'a>(d: &'a mut Dimensional, name: &str) -> Option<&'a mut f64> {
    Some(match name {
        "m" => &mut d.m,
        "l0" => &mut d.l0,
        "k" => &mut d.k,
        "b" => &mut d.b,
        "f_max" => &mut d.f_max,
        "k_v" => &mut d.k_v,
        "c" => &mut d.c,
        "alpha" => &mut d.alpha,
        "beta" => &mut d.beta,
        "gamma" => &mut d.gamma,
        "eps_f" => &mut d.eps_f,
        "nf" => &mut d.nf,
        _ => return None,
    })
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSegment {
    id: Spanned<i64>,
    v0: Option<Spanned<f64>>,
    zeta: Option<Spanned<f64>>,
    pi_f: Option<Spanned<f64>>,
    pi_v: Option<Spanned<f64>>,
    pi_eps: Option<Spanned<f64>>,
    nf: Option<Spanned<f64>>,
    pi_c: Option<Spanned<f64>>,
    pi_l: Option<Spanned<f64>>,
    pi_s: Option<Spanned<f64>>,
}

impl RawSegment {
    /// The overridden groups, in [`Params::NAMES`] order.
    fn groups(&self) -> [(&'static str, Option<&Spanned<f64>>); 8] {
        [
            ("zeta", self.zeta.as_ref()),
            ("pi_f", self.pi_f.as_ref()),
            ("pi_v", self.pi_v.as_ref()),
            ("pi_eps", self.pi_eps.as_ref()),
            ("nf", self.nf.as_ref()),
            ("pi_c", self.pi_c.as_ref()),
            ("pi_l", self.pi_l.as_ref()),
            ("pi_s", self.pi_s.as_ref()),
        ]
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEdge {
    from: Spanned<i64>,
    to: Spanned<i64>,
    signal: Signal,
    gain: Spanned<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawStimulus {
    segment: Spanned<i64>,
    start: Spanned<f64>,
    end: Spanned<f64>,
    current: Spanned<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSolver {
    rtol: Option<Spanned<f64>>,
    atol: Option<Spanned<f64>>,
    method: Option<Method>,
}

// ---------------------------------------------------------------------------------------
// Validation
// ---------------------------------------------------------------------------------------

/// The domain a number must lie in.
#[derive(Clone, Copy)]
enum Rule {
    /// Any finite number.
    Finite,
    /// Finite and `> 0`.
    Positive,
    /// Finite and `>= 0`.
    NonNegative,
    /// In the open interval `(0, 1)`.
    OpenUnit,
}

impl Rule {
    fn holds(self, v: f64) -> bool {
        v.is_finite()
            && match self {
                Rule::Finite => true,
                Rule::Positive => v > 0.0,
                Rule::NonNegative => v >= 0.0,
                Rule::OpenUnit => v > 0.0 && v < 1.0,
            }
    }

    fn expected(self) -> &'static str {
        match self {
            Rule::Finite => "a finite number",
            Rule::Positive => "a positive finite number",
            Rule::NonNegative => "a finite number >= 0",
            Rule::OpenUnit => "a number in (0, 1)",
        }
    }

    /// The domain of a dimensionless group.
    fn of_group(name: &str) -> Rule {
        match name {
            "pi_eps" | "pi_c" => Rule::Positive,
            "zeta" | "pi_f" => Rule::NonNegative,
            _ => Rule::Finite,
        }
    }
}

/// 1-based line and column (in characters) of byte `offset` of `text` (also used by the
/// sweep files' messages).
pub(crate) fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let mut offset = offset.min(text.len());
    while !text.is_char_boundary(offset) {
        offset -= 1;
    }
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let column = before[line_start..].chars().count() + 1;
    (line, column)
}

/// The validation pass: collects problems while building the checked values.
struct Checker<'a> {
    text: &'a str,
    problems: Vec<Problem>,
}

impl<'a> Checker<'a> {
    fn new(text: &'a str) -> Self {
        Checker {
            text,
            problems: Vec::new(),
        }
    }

    fn report(&mut self, span: Option<Range<usize>>, message: String) {
        let (line, column) = match span {
            Some(s) => {
                let (l, c) = line_col(self.text, s.start);
                (Some(l), Some(c))
            }
            None => (None, None),
        };
        self.problems.push(Problem {
            line,
            column,
            message,
        });
    }

    /// `Err(Invalid)` with the problems in file order (unlocated ones first).
    fn finish(mut self, source: &str) -> Result<(), TopologyError> {
        if self.problems.is_empty() {
            return Ok(());
        }
        self.problems
            .sort_by_key(|p| (p.line.unwrap_or(0), p.column.unwrap_or(0)));
        Err(TopologyError::Invalid {
            path: source.to_string(),
            problems: self.problems,
        })
    }

    /// The value of `v`, reporting `what: must be ..., found ...` when it breaks `rule`.
    fn number(&mut self, what: &str, v: &Spanned<f64>, rule: Rule) -> f64 {
        let x = *v.get_ref();
        if !rule.holds(x) {
            self.report(
                Some(v.span()),
                format!("{what}: must be {}, found {}", rule.expected(), Num(x)),
            );
        }
        x
    }

    /// An optional number with a default.
    fn number_or(&mut self, what: &str, v: Option<&Spanned<f64>>, rule: Rule, default: f64) -> f64 {
        v.map_or(default, |v| self.number(what, v, rule))
    }

    /// A segment id in `1..=n` (`n` is `None` when `segments` itself is invalid).
    fn segment_id(&mut self, what: &str, v: &Spanned<i64>, n: Option<usize>) -> Option<usize> {
        let id = *v.get_ref();
        let ok = match n {
            Some(n) => id >= 1 && usize::try_from(id).is_ok_and(|i| i <= n),
            None => id >= 1,
        };
        if ok {
            usize::try_from(id).ok()
        } else {
            let message = match n {
                Some(n) => format!("{what}: segment {id} does not exist (segments are 1..={n})"),
                None => format!("{what}: segment ids start at 1, found {id}"),
            };
            self.report(Some(v.span()), message);
            None
        }
    }

    fn segments(&mut self, v: Option<&Spanned<i64>>) -> Option<usize> {
        let Some(v) = v else {
            self.report(
                None,
                "segments: required key is missing (the number of segments N, e.g. \
                 `segments = 4`)"
                    .to_string(),
            );
            return None;
        };
        let n = *v.get_ref();
        let problem = if n < 1 {
            Some(format!(
                "segments: must be a positive integer (at least 1, at most {MAX_SEGMENTS}), \
                 found {n}"
            ))
        } else if usize::try_from(n).map_or(true, |n| n > MAX_SEGMENTS) {
            Some(format!(
                "segments: must be at most {MAX_SEGMENTS}, found {n}"
            ))
        } else {
            None
        };
        match problem {
            Some(message) => {
                self.report(Some(v.span()), message);
                None
            }
            None => usize::try_from(n).ok(),
        }
    }

    fn name(&mut self, v: Option<&Spanned<String>>, default: &str) -> String {
        let Some(v) = v else {
            return default.to_string();
        };
        let name = v.get_ref();
        if !usable_name(name) {
            self.report(
                Some(v.span()),
                format!(
                    "name: must be usable as a directory name (non-empty, no '/', '\\', \
                     '.' or '..'), found {name:?}"
                ),
            );
        }
        name.clone()
    }

    fn time(&mut self, raw: Option<&RawTime>) -> TimeSpec {
        let d = TimeSpec::default();
        let Some(raw) = raw else {
            return d;
        };
        let t_end = self.number_or("[time] t_end", raw.t_end.as_ref(), Rule::Positive, d.t_end);
        let h = self.number_or("[time] h", raw.h.as_ref(), Rule::Positive, d.h);
        let sample_every = self.number_or(
            "[time] sample_every",
            raw.sample_every.as_ref(),
            Rule::Positive,
            d.sample_every,
        );
        if Rule::Positive.holds(t_end) && Rule::Positive.holds(h) && h > t_end {
            let span = raw.h.as_ref().or(raw.t_end.as_ref()).map(Spanned::span);
            self.report(
                span,
                format!(
                    "[time] h: must not exceed t_end (h = {}, t_end = {})",
                    Num(h),
                    Num(t_end)
                ),
            );
        }
        TimeSpec {
            t_end,
            h,
            sample_every,
            hold: raw.hold.unwrap_or(d.hold),
        }
    }

    fn solver(&mut self, raw: Option<&RawSolver>) -> SolverSpec {
        let d = SolverSpec::default();
        let Some(raw) = raw else {
            return d;
        };
        SolverSpec {
            rtol: self.number_or("[solver] rtol", raw.rtol.as_ref(), Rule::OpenUnit, d.rtol),
            atol: self.number_or("[solver] atol", raw.atol.as_ref(), Rule::Positive, d.atol),
            method: raw.method.unwrap_or(d.method),
        }
    }

    /// `[params]` and `[dimensional]` are mutually exclusive.
    fn exclusive_params(&mut self, raw: &RawTopology) {
        if let (Some(p), Some(d)) = (&raw.params, &raw.dimensional) {
            let (line, _) = line_col(self.text, p.span().start);
            self.report(
                Some(d.span()),
                format!(
                    "[dimensional]: the file has both [params] (line {line}) and \
                     [dimensional]; give the groups either dimensionless in [params] or in \
                     SI units in [dimensional], not both"
                ),
            );
        }
    }

    /// Convert `[dimensional]`, reporting every bad SI value and every bad derived group.
    fn dimensional(&mut self, raw: &Spanned<Table<RawDimensional>>) -> Option<DimensionalSpec> {
        let values = raw.get_ref().values();
        // `to_groups` stops at the first bad value: record it, patch it with a harmless
        // value and convert again, so that every bad value of the table is reported with
        // the segment crate's own rules.
        let mut trial = values;
        let mut failed = false;
        for _ in 0..=12 {
            match trial.to_groups() {
                Ok((groups, scales)) => {
                    if failed {
                        return None;
                    }
                    let mut ok = true;
                    // Extreme but valid SI values can still over- or underflow the scales
                    // (m = 1e-300 with k = 1e300 gives t* = 0): say which.
                    let d = &values;
                    for (scale, formula, x, unit, inputs) in [
                        (
                            "t*",
                            "sqrt(m / (2 k))",
                            scales.t_star,
                            "s",
                            format!("m = {}, k = {}", Num(d.m), Num(d.k)),
                        ),
                        (
                            "V*",
                            "100 sqrt(c / (t* alpha))",
                            scales.v_star,
                            "V",
                            format!(
                                "c = {}, alpha = {}, t* = {}",
                                Num(d.c),
                                Num(d.alpha),
                                Num(scales.t_star)
                            ),
                        ),
                    ] {
                        if !Rule::Positive.holds(x) {
                            ok = false;
                            self.report(
                                Some(raw.span()),
                                format!(
                                    "[dimensional]: the scale {scale} = {formula} = {} {unit} is \
                                     not a positive finite number ({inputs}): the SI values are \
                                     too far apart for floating point",
                                    Num(x)
                                ),
                            );
                        }
                    }
                    for name in Params::NAMES {
                        let rule = Rule::of_group(name);
                        let x = groups.get(name).unwrap_or(f64::NAN);
                        if !rule.holds(x) {
                            ok = false;
                            self.report(
                                Some(raw.span()),
                                format!(
                                    "[dimensional]: the derived group {name} must be {}, \
                                     found {}{}",
                                    rule.expected(),
                                    Num(x),
                                    derived_hint(name)
                                ),
                            );
                        }
                    }
                    return ok.then_some(DimensionalSpec {
                        values,
                        scales,
                        groups,
                    });
                }
                Err(e) => {
                    failed = true;
                    let name = match &e {
                        ConvertError::NotPositive { name, .. }
                        | ConvertError::NotFinite { name, .. } => Some(*name),
                        ConvertError::PiCFixed { .. } => None,
                    };
                    let span = name.and_then(|n| raw.get_ref().span_of(n));
                    self.report(
                        span.or(Some(raw.span())),
                        format!("[dimensional]: {e} (cannot form the dimensionless groups)"),
                    );
                    match name.and_then(|n| dimensional_field(&mut trial, n)) {
                        Some(field) => *field = 1.0,
                        None => return None,
                    }
                }
            }
        }
        None
    }

    /// The whole topology; meaningful only when no problem was reported.
    fn topology(&mut self, raw: RawTopology, source: &str, default_name: &str) -> Topology {
        let name = self.name(raw.name.as_ref(), default_name);
        let n = self.segments(raw.segments.as_ref());
        let time = self.time(raw.time.as_deref());
        let solver = self.solver(raw.solver.as_deref());

        // Base groups: [params] or [dimensional] over the paper's defaults.
        self.exclusive_params(&raw);
        let mut base = Params::PAPER_FIG2;
        if let Some(p) = &raw.params {
            for (key, v) in p.get_ref().groups() {
                if let (Some(v), Some(slot)) = (v, base.get_mut(key)) {
                    *slot = self.number(&format!("[params] {key}"), v, Rule::of_group(key));
                }
            }
        }
        let dimensional = raw.dimensional.as_ref().and_then(|d| self.dimensional(d));
        if let Some(d) = &dimensional {
            base = d.groups;
        }

        let count = n.unwrap_or(0);
        let mut params = vec![base; count];
        let mut v0 = vec![0.0; count];

        // [[segment]] overrides: entry k (1-based, file order) overrides segment `id`.
        let mut seen: Vec<Option<(usize, usize)>> = vec![None; count];
        for (k, entry) in raw.segment.iter().enumerate() {
            let k = k + 1;
            let e = entry.get_ref();
            let Some(id) = self.segment_id(&format!("[[segment]] entry {k}: id"), &e.id, n) else {
                continue;
            };
            let what = format!("segment {id} (the [[segment]] entry with id = {id})");
            let (line, _) = line_col(self.text, entry.span().start);
            if let Some(slot) = seen.get_mut(id - 1) {
                if let Some((first, first_line)) = *slot {
                    self.report(
                        Some(e.id.span()),
                        format!(
                            "[[segment]] entry {k}: id = {id} is listed twice (first in \
                             [[segment]] entry {first}, line {first_line}); merge the two \
                             entries"
                        ),
                    );
                    continue;
                }
                *slot = Some((k, line));
            }
            if let Some(v) = &e.v0 {
                let x = self.number(&format!("{what}: v0"), v, Rule::Finite);
                if let Some(slot) = v0.get_mut(id - 1) {
                    *slot = x;
                }
            }
            for (key, v) in e.groups() {
                let Some(v) = v else { continue };
                let x = self.number(&format!("{what}: {key}"), v, Rule::of_group(key));
                if let Some(slot) = params.get_mut(id - 1).and_then(|p| p.get_mut(key)) {
                    *slot = x;
                }
            }
        }

        // [[edge]]
        let mut edges = Vec::with_capacity(raw.edge.len());
        for (k, edge) in raw.edge.iter().enumerate() {
            let k = k + 1;
            let e = edge.get_ref();
            let from = self.segment_id(&format!("edge {k}: `from`"), &e.from, n);
            let to = self.segment_id(&format!("edge {k}: `to`"), &e.to, n);
            let gain = self.number(&format!("edge {k}: gain"), &e.gain, Rule::Finite);
            if let (Some(from), Some(to)) = (from, to) {
                if from == to {
                    self.report(
                        Some(edge.span()),
                        format!(
                            "edge {k}: from = to = {from}: self-edges are not allowed (an \
                             edge couples two different segments)"
                        ),
                    );
                }
                edges.push(Edge {
                    from,
                    to,
                    signal: e.signal,
                    gain,
                });
            }
        }

        // [[stimulus]]
        let mut stimuli: Vec<Stimulus> = Vec::with_capacity(raw.stimulus.len());
        // (item number, stimulus) of the well-formed pulses, for the overlap check.
        let mut windows: Vec<(usize, Stimulus)> = Vec::new();
        for (k, stimulus) in raw.stimulus.iter().enumerate() {
            let k = k + 1;
            let s = stimulus.get_ref();
            let segment = self.segment_id(&format!("stimulus {k}: segment"), &s.segment, n);
            let start = self.number(&format!("stimulus {k}: start"), &s.start, Rule::NonNegative);
            let end = self.number(&format!("stimulus {k}: end"), &s.end, Rule::Finite);
            let current = self.number(&format!("stimulus {k}: current"), &s.current, Rule::Finite);
            let Some(segment) = segment else { continue };
            let st = Stimulus {
                segment,
                start,
                end,
                current,
            };
            stimuli.push(st);
            if !(Rule::NonNegative.holds(start) && end.is_finite()) {
                continue;
            }
            if start >= end {
                let what = if start == end { "empty" } else { "inverted" };
                self.report(
                    Some(stimulus.span()),
                    format!(
                        "stimulus {k}: window [{}, {}) is {what} (start must be < end)",
                        Num(start),
                        Num(end)
                    ),
                );
                continue;
            }
            for (j, other) in &windows {
                if other.segment == segment && start < other.end && other.start < end {
                    self.report(
                        Some(stimulus.span()),
                        format!(
                            "stimulus {k}: window [{}, {}) on segment {segment} overlaps \
                             stimulus {j}'s window [{}, {}) (pulses on one segment must not \
                             overlap; merge them)",
                            Num(start),
                            Num(end),
                            Num(other.start),
                            Num(other.end)
                        ),
                    );
                }
            }
            windows.push((k, st));
        }

        Topology {
            name,
            source: source.to_string(),
            segments: count,
            time,
            params,
            v0,
            edges,
            stimuli,
            solver,
            dimensional,
        }
    }
}

/// Whether `name` can be a directory name (the default output directory is
/// `out/<name>`): non-empty, no path separator or NUL, not `.` or `..`.
fn usable_name(name: &str) -> bool {
    !(name.trim().is_empty() || name == "." || name == ".." || name.contains(['/', '\\', '\0']))
}

/// A number as written in messages: plain decimals for ordinary magnitudes, exponent
/// notation for very small or very large ones (Rust's `{}` would print 1e-20 in full).
struct Num(f64);

impl fmt::Display for Num {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let a = self.0.abs();
        if !a.is_finite() || a == 0.0 || (1e-4..1e15).contains(&a) {
            write!(f, "{}", self.0)
        } else {
            write!(f, "{:e}", self.0)
        }
    }
}

/// Which SI values a derived group that can leave its domain comes from.
fn derived_hint(name: &str) -> &'static str {
    match name {
        "zeta" => " (zeta = b / sqrt(2 m k): check b)",
        "pi_f" => " (pi_f = f_max / (2 k l0): check f_max)",
        _ => "",
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use segment::model::Signal;
    use std::error::Error as _;

    /// The example of INTERFACE.md, "Topology file (TOML)", verbatim.
    const INTERFACE_EXAMPLE: &str = r#"
name = "chain4"
segments = 4                 # N; segment ids are 1..=N, tail to head

[time]
t_end = 400.0                # dimensionless time
h = 0.01                     # communication step of the lockstep scheme
sample_every = 0.05          # trajectory.csv sampling interval

[params]                     # dimensionless groups for every segment; each key optional,
zeta = 4.7                   # defaulting to the paper's Fig. 2 value
pi_f = 2.5
pi_v = 0.5
pi_eps = 4700.0
nf = 1.5
pi_c = 1.0e4
pi_l = 2.0e4
pi_s = 2.0e4

# [dimensional]              # instead of [params]: m, l0, k, b, f_max, k_v, c, alpha, beta,
                             # gamma, eps_f, nf in SI units, converted with MODEL.md's scales

[[segment]]                  # optional per-segment overrides
id = 1
v0 = 2.0                     # initial voltage; default 0 (masses always start at rest)
pi_s = 1.9e4                 # any [params] key

[[edge]]                     # CPG coupling into segment `to`, applied in file order
from = 1
to = 2
signal = "strain"            # "strain" | "voltage" | "diffusive"
gain = -1000.0

[[stimulus]]                 # external current I_i(t): a pulse added to V_i'
segment = 1
start = 0.0
end = 0.5
current = 100.0

[solver]                     # tolerances of the stiff integrators
rtol = 1.0e-6
atol = 1.0e-9
"#;

    /// `{}` of the error followed by every source in its chain, one per line.
    fn full_message(err: &TopologyError) -> String {
        let mut msg = format!("{err}");
        let mut source = err.source();
        while let Some(s) = source {
            msg.push_str(&format!("\ncaused by: {s}"));
            source = s.source();
        }
        msg
    }

    fn close(a: f64, b: f64, rel: f64) -> bool {
        (a - b).abs() <= rel * a.abs().max(b.abs())
    }

    fn manifest_dir() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
    }

    fn toml_files(dir: &Path) -> Vec<PathBuf> {
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
            .unwrap_or_else(|e| panic!("cannot list {}: {e}", dir.display()))
            .map(|entry| entry.expect("directory entry").path())
            .filter(|p| p.extension().is_some_and(|e| e == "toml"))
            .collect();
        files.sort();
        files
    }

    #[test]
    fn interface_example_parses_to_the_expected_values() {
        let t = parse(INTERFACE_EXAMPLE, "INTERFACE.md").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(t.name, "chain4");
        assert_eq!(t.source, "INTERFACE.md");
        assert_eq!(t.segments, 4);
        assert_eq!(
            t.time,
            TimeSpec {
                t_end: 400.0,
                h: 0.01,
                sample_every: 0.05,
                hold: Hold::Linear,
            }
        );
        assert_eq!(t.params.len(), 4);
        let mut first = Params::PAPER_FIG2;
        first.pi_s = 1.9e4;
        assert_eq!(t.params[0], first, "segment 1 carries its pi_s override");
        for p in &t.params[1..] {
            assert_eq!(*p, Params::PAPER_FIG2);
        }
        assert_eq!(t.v0, vec![2.0, 0.0, 0.0, 0.0]);
        assert_eq!(
            t.edges,
            vec![Edge {
                from: 1,
                to: 2,
                signal: Signal::Strain,
                gain: -1000.0
            }]
        );
        assert_eq!(
            t.stimuli,
            vec![Stimulus {
                segment: 1,
                start: 0.0,
                end: 0.5,
                current: 100.0
            }]
        );
        assert_eq!(t.solver.rtol, 1e-6);
        assert_eq!(t.solver.atol, 1e-9);
        assert_eq!(t.solver.method, Method::Rodas4);
        assert_eq!(t.dimensional, None);
    }

    #[test]
    fn a_bare_file_gets_every_default() {
        let t = parse("segments = 1", STRING_SOURCE).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(t.name, STRING_NAME);
        assert_eq!(t.source, STRING_SOURCE);
        assert_eq!(t.segments, 1);
        assert_eq!(t.params, vec![Params::PAPER_FIG2]);
        assert_eq!(t.v0, vec![0.0]);
        assert_eq!(t.time.t_end, 200.0);
        assert_eq!(t.time.h, 0.01);
        assert_eq!(t.time.sample_every, 0.05);
        assert_eq!(t.solver.rtol, 1e-6);
        assert_eq!(t.solver.atol, 1e-9);
        assert_eq!(t.solver.method, Method::Rodas4);
        assert!(t.edges.is_empty() && t.stimuli.is_empty() && t.dimensional.is_none());
    }

    #[test]
    fn method_names_and_tableaus() {
        let t = parse(
            "segments = 2\n[solver]\nmethod = \"rodas5p\"\n",
            STRING_SOURCE,
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(t.solver.method, Method::Rodas5p);
        assert_eq!(t.solver.method.name(), "rodas5p");
        assert_eq!(
            t.solver.method.tableau().name,
            segment::solver::RODAS5P.name
        );
        assert_eq!(Method::Rodas4.tableau().name, segment::solver::RODAS4.name);
        assert!(std::ptr::eq(
            Method::Rodas4.tableau(),
            Method::Rodas4.tableau()
        ));
    }

    #[test]
    fn integers_are_accepted_for_floats() {
        let t = parse("segments = 1\n[time]\nt_end = 10\nh = 1\n", STRING_SOURCE)
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((t.time.t_end, t.time.h), (10.0, 1.0));
    }

    #[test]
    fn dimensional_paper_values_give_the_fig2_groups() {
        let text = "segments = 1\n\
                    [dimensional]\n\
                    m = 0.2\nl0 = 0.1\nk = 10\nb = 9.4\nf_max = 5\nk_v = 10\nc = 1e-6\n\
                    alpha = 10\nbeta = 0.2\ngamma = 0.2\neps_f = 2.127659574468085e-4\n\
                    nf = 1.5\n";
        let t = parse(text, STRING_SOURCE).unwrap_or_else(|e| panic!("{e}"));
        let d = t.dimensional.expect("[dimensional] was given");
        let paper = Params::PAPER_FIG2;
        for name in Params::NAMES {
            let (got, want) = (d.groups.get(name).unwrap(), paper.get(name).unwrap());
            assert!(close(got, want, 1e-9), "{name}: {got}, expected {want}");
            let seg = t.params[0].get(name).unwrap();
            assert_eq!(seg, got, "{name}: segment 1 uses the derived groups");
        }
        assert!(
            close(d.scales.t_star, 0.1, 1e-12),
            "t* = {}",
            d.scales.t_star
        );
        assert!(
            close(d.scales.v_star, 0.1, 1e-12),
            "V* = {}",
            d.scales.v_star
        );
        assert!(
            close(d.scales.l_star, 0.1, 1e-12),
            "l* = {}",
            d.scales.l_star
        );
        assert_eq!(d.values.b, 9.4);

        let only = parse_dimensional(text, STRING_SOURCE).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(only, d);
    }

    #[test]
    fn load_dimensional_needs_no_segments_but_needs_the_table() {
        let text = "[dimensional]\n\
                    m = 0.2\nl0 = 0.1\nk = 10\nb = 9.4\nf_max = 5\nk_v = 10\nc = 1e-6\n\
                    alpha = 10\nbeta = 0.2\ngamma = 0.2\neps_f = 2.127659574468085e-4\n\
                    nf = 1.5\n";
        parse_dimensional(text, "dim.toml").unwrap_or_else(|e| panic!("{e}"));

        let err = parse_dimensional("segments = 1\n", "x.toml").unwrap_err();
        let msg = full_message(&err);
        assert!(
            msg.contains("x.toml") && msg.contains("no [dimensional] table"),
            "{msg}"
        );

        let err = parse_dimensional("segments = 1\nbogus = 2\n", "y.toml").unwrap_err();
        assert!(matches!(err, TopologyError::Parse { .. }), "{err}");
    }

    #[test]
    fn load_names_the_file_and_defaults_the_name_to_the_stem() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("my_chain.toml");
        std::fs::write(&path, "segments = 3\n").expect("write");
        let t = load(&path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(t.name, "my_chain");
        assert_eq!(t.source, path.display().to_string());

        let missing = dir.path().join("absent.toml");
        let err = load(&missing).unwrap_err();
        assert!(matches!(err, TopologyError::Read { .. }));
        let msg = full_message(&err);
        assert!(msg.contains("absent.toml"), "{msg}");
    }

    #[test]
    fn validation_problems_are_located_and_listed_one_per_line() {
        let text = "segments = 2\n\n[time]\nt_end = -1.0\n\n[[edge]]\nfrom = 1\nto = 1\n\
                    signal = \"voltage\"\ngain = 2.0\n";
        let err = parse(text, "loc.toml").unwrap_err();
        let TopologyError::Invalid { path, problems } = &err else {
            panic!("expected Invalid, got {err}");
        };
        assert_eq!(path, "loc.toml");
        assert_eq!(problems.len(), 2, "{err}");
        assert_eq!((problems[0].line, problems[0].column), (Some(4), Some(9)));
        assert_eq!(
            problems[0].message,
            "[time] t_end: must be a positive finite number, found -1"
        );
        assert_eq!(problems[1].line, Some(6), "{err}");
        assert!(problems[1].message.starts_with("edge 1: "), "{err}");
        let shown = err.to_string();
        let lines: Vec<&str> = shown.lines().collect();
        assert_eq!(lines.len(), 3, "{shown}");
        assert_eq!(lines[0], "loc.toml: invalid topology, 2 problems:");
        assert_eq!(
            lines[1],
            "  line 4, column 9: [time] t_end: must be a positive finite number, found -1"
        );
    }

    #[test]
    fn numbers_in_messages_are_readable() {
        assert_eq!(Num(-1.0).to_string(), "-1");
        assert_eq!(Num(0.5).to_string(), "0.5");
        assert_eq!(Num(1e-9).to_string(), "1e-9");
        assert_eq!(Num(-2.5e300).to_string(), "-2.5e300");
        assert_eq!(Num(f64::NAN).to_string(), "NaN");
        assert_eq!(Num(f64::NEG_INFINITY).to_string(), "-inf");
    }

    #[test]
    fn line_col_counts_characters() {
        let text = "a = 1\nµµ = 2\n";
        assert_eq!(line_col(text, 0), (1, 1));
        assert_eq!(line_col(text, 6), (2, 1));
        // The byte after the two 2-byte characters is column 3.
        assert_eq!(line_col(text, 10), (2, 3));
        assert_eq!(line_col(text, 1000), (3, 1));
    }

    /// Every file in tests/data/bad fails, and its message names the file and contains each
    /// `# expect: ...` line of the file.
    #[test]
    fn malformed_corpus_is_rejected_with_located_messages() {
        let dir = manifest_dir().join("../tests/data/bad");
        let files = toml_files(&dir);
        assert!(files.len() >= 18, "only {} bad files", files.len());
        let mut failures = Vec::new();
        for file in &files {
            let text = std::fs::read_to_string(file).expect("readable");
            let expects: Vec<&str> = text
                .lines()
                .filter_map(|l| l.strip_prefix("# expect:"))
                .map(str::trim)
                .collect();
            let file_name = file.file_name().unwrap().to_string_lossy().into_owned();
            if expects.is_empty() {
                failures.push(format!("{file_name}: no `# expect:` line"));
                continue;
            }
            let msg = match load(file) {
                Ok(t) => {
                    failures.push(format!("{file_name}: was accepted: {t:?}"));
                    continue;
                }
                Err(e) => full_message(&e),
            };
            if !msg.contains(&file_name) {
                failures.push(format!(
                    "{file_name}: message does not name the file:\n{msg}"
                ));
            }
            for want in expects {
                if !msg.contains(want) {
                    failures.push(format!(
                        "{file_name}: message lacks {want:?}; the full message is:\n{msg}"
                    ));
                }
            }
        }
        assert!(failures.is_empty(), "\n{}", failures.join("\n\n"));
    }

    #[test]
    fn every_shipped_topology_parses() {
        let dir = manifest_dir().join("../topologies");
        let files = toml_files(&dir);
        assert!(!files.is_empty(), "no topologies in {}", dir.display());
        for file in &files {
            let t = load(file).unwrap_or_else(|e| panic!("{}", full_message(&e)));
            assert!(t.segments >= 1);
        }
    }

    #[test]
    fn both_single_files_describe_the_paper_case() {
        let dir = manifest_dir().join("../topologies");
        let load_ok =
            |name: &str| load(&dir.join(name)).unwrap_or_else(|e| panic!("{}", full_message(&e)));
        let single = load_ok("single.toml");
        let dimensional = load_ok("single_dimensional.toml");
        assert_eq!(single.name, "single");
        assert_eq!(single.params, vec![Params::PAPER_FIG2]);
        assert_eq!(single.v0, vec![2.0]);
        assert_eq!(dimensional.v0, single.v0);
        assert_eq!(dimensional.time, single.time);
        assert_eq!(dimensional.solver, single.solver);
        assert_eq!(dimensional.params.len(), 1);
        for name in Params::NAMES {
            let a = single.params[0].get(name).unwrap();
            let b = dimensional.params[0].get(name).unwrap();
            assert!(
                close(a, b, 1e-9),
                "{name}: single {a}, single_dimensional {b}"
            );
        }
        let d = load_dimensional(&dir.join("single_dimensional.toml"))
            .unwrap_or_else(|e| panic!("{}", full_message(&e)));
        assert_eq!(Some(d), dimensional.dimensional);
    }

    /// `problems` finds nothing in a loaded topology and names the item of every rule a
    /// topology changed in code breaks.
    #[test]
    fn problems_recheck_topologies_changed_in_code() {
        for file in toml_files(&manifest_dir().join("../topologies")) {
            let t = load(&file).unwrap_or_else(|e| panic!("{}", full_message(&e)));
            assert_eq!(t.problems(), Vec::<String>::new(), "{}", file.display());
        }
        let base = parse(INTERFACE_EXAMPLE, STRING_SOURCE).unwrap_or_else(|e| panic!("{e}"));
        /// An edit of a valid topology.
        type Change = fn(&mut Topology);
        let cases: [(&str, Change); 12] = [
            (
                "[time] t_end: must be a positive finite number, found -1",
                |t| t.time.t_end = -1.0,
            ),
            (
                "[time] h: must not exceed t_end (h = 500, t_end = 400)",
                |t| t.time.h = 500.0,
            ),
            (
                "[time] sample_every: must be a positive finite number, found NaN",
                |t| t.time.sample_every = f64::NAN,
            ),
            ("[solver] rtol: must be a number in (0, 1), found 1", |t| {
                t.solver.rtol = 1.0
            }),
            (
                "segment 3: pi_eps: must be a positive finite number, found 0",
                |t| t.params[2].pi_eps = 0.0,
            ),
            ("segment 2: v0: must be a finite number, found inf", |t| {
                t.v0[1] = f64::INFINITY
            }),
            ("edge 1: gain: must be a finite number, found -inf", |t| {
                t.edges[0].gain = f64::NEG_INFINITY
            }),
            (
                "edge 1: `to`: segment 9 does not exist (segments are 1..=4)",
                |t| t.edges[0].to = 9,
            ),
            ("edge 1: from = to = 2: self-edges are not allowed", |t| {
                t.edges[0].from = 2
            }),
            (
                "stimulus 2: window [0.25, 1) on segment 1 overlaps stimulus 1's",
                |t| {
                    let mut s = t.stimuli[0];
                    (s.start, s.end) = (0.25, 1.0);
                    t.stimuli.push(s);
                },
            ),
            ("v0: 3 entries for 4 segments", |t| {
                t.v0.pop();
            }),
            ("name: must be usable as a directory name", |t| {
                t.name = "a/b".into()
            }),
        ];
        for (want, change) in cases {
            let mut t = base.clone();
            change(&mut t);
            let problems = t.problems();
            assert!(
                problems.len() == 1 && problems[0].starts_with(want),
                "expected one problem starting with {want:?}, found {problems:?}"
            );
        }
        let mut empty = base.clone();
        (empty.segments, empty.params, empty.v0) = (0, Vec::new(), Vec::new());
        let problems = empty.problems();
        assert!(
            problems
                .iter()
                .any(|p| p.starts_with("segments: must be a positive integer")),
            "{problems:?}"
        );
    }

    /// SI values each fine on their own whose scales over- or underflow are reported with
    /// the scale, not only through the groups it spoils.
    #[test]
    fn degenerate_dimensional_scales_are_named() {
        let text = "[dimensional]
                    m = 1e-300
l0 = 0.1
k = 1e300
b = 9.4
f_max = 5
k_v = 10
c = 1e-6
                    alpha = 10
beta = 0.2
gamma = 0.2
eps_f = 2e-4
nf = 1.5
";
        let msg = full_message(&parse_dimensional(text, "tiny.toml").unwrap_err());
        for want in [
            "tiny.toml: invalid topology",
            "line 1, column 1: [dimensional]: the scale t* = sqrt(m / (2 k)) = 0 s is not a \
             positive finite number (m = 1e-300, k = 1e300)",
            "the scale V* = 100 sqrt(c / (t* alpha)) = inf V",
            "the derived group pi_eps must be a positive finite number, found inf",
        ] {
            assert!(msg.contains(want), "lacks {want:?}:\n{msg}");
        }
    }

    #[test]
    fn checked_topology_serializes_to_json() {
        let t = parse(INTERFACE_EXAMPLE, STRING_SOURCE).unwrap_or_else(|e| panic!("{e}"));
        let json = serde_json::to_value(&t).expect("serializable");
        assert_eq!(json["segments"], 4);
        assert_eq!(json["solver"]["method"], "rodas4");
        assert_eq!(json["edges"][0]["signal"], "strain");
    }
}
