//! The checked [`Topology`]: valid by construction. Its fields are private; it is read
//! through accessors named like them and changed only through a [`Draft`], which is
//! checked again ([`Draft::check`], [`Topology::modify`]) by the same rules as a file.

use segment::local::Hold;
use segment::model::{Dimensional, Edge, Fault, Params, Scales, Stimulus};
use serde::Serialize;

use super::error::{Problem, TopologyError};
use super::rules;

/// A validated topology: every id is in range, every number is finite and in its domain.
///
/// Built by [`super::load`] / [`super::parse`] or by [`Draft::check`]; there is no other
/// way to make or change one, so a `Topology` always satisfies every rule.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(transparent)]
pub struct Topology(pub(super) Draft);

impl Topology {
    /// The `name` key; default: the file stem (or `"topology"` for strings).
    pub fn name(&self) -> &String {
        &self.0.name
    }

    /// The file path as given (or `"<string>"`), used in error messages.
    pub fn source(&self) -> &String {
        &self.0.source
    }

    /// Number of segments `N`, `1..=MAX_SEGMENTS`.
    pub fn segments(&self) -> usize {
        self.0.segments
    }

    /// `[time]`.
    pub fn time(&self) -> &TimeSpec {
        &self.0.time
    }

    /// The groups of each segment, index `i - 1`: [`Params::PAPER_FIG2`], overridden by
    /// `[params]` or `[dimensional]`, overridden by the segment's `[[segment]]` entry.
    pub fn params(&self) -> &Vec<Params> {
        &self.0.params
    }

    /// Initial voltage of each segment, index `i - 1`; default 0.
    pub fn v0(&self) -> &Vec<f64> {
        &self.0.v0
    }

    /// `[[edge]]`, in file order (1-based segment ids).
    pub fn edges(&self) -> &Vec<Edge> {
        &self.0.edges
    }

    /// `[[stimulus]]`, in file order (1-based segment ids); pulses on one segment never
    /// overlap.
    pub fn stimuli(&self) -> &Vec<Stimulus> {
        &self.0.stimuli
    }

    /// `[[fault]]`, in file order (1-based segment ids; `until` infinite when not given):
    /// injected faults (docs/model.md section 6).
    pub fn faults(&self) -> &Vec<Fault> {
        &self.0.faults
    }

    /// `[solver]`.
    pub fn solver(&self) -> &SolverSpec {
        &self.0.solver
    }

    /// The SI values, scales and derived groups; `Some` when the file had `[dimensional]`.
    pub fn dimensional(&self) -> Option<&DimensionalSpec> {
        self.0.dimensional.as_ref()
    }

    /// An editable copy of this topology.
    pub fn draft(&self) -> Draft {
        self.clone().into_draft()
    }

    /// This topology as an editable [`Draft`].
    pub fn into_draft(self) -> Draft {
        self.0
    }

    /// This topology with external inputs (`--inputs inputs.csv`, checked by the caller
    /// with [`ExternalInput::check`](segment::inputs::ExternalInput::check)): their pulses
    /// follow the topology's stimuli, in the order given. Unlike `[[stimulus]]` pulses
    /// they may overlap (their currents sum), as the inputs of a run open to other
    /// programs may.
    pub fn with_inputs(&self, inputs: &[segment::inputs::ExternalInput]) -> Topology {
        let mut t = self.clone();
        let (h, t_end) = (t.0.time.h, t.0.time.t_end);
        t.0.stimuli
            .extend(inputs.iter().map(|i| i.stimulus(h, t_end)));
        t
    }

    /// This topology changed by `change`, checked again: `Err(Invalid)` names the item of
    /// every rule the change breaks (`edge 2: gain: must be a finite number, found inf`).
    /// A change that sets the scheme fixes it (`scheme_auto` off).
    pub fn modify(&self, change: impl FnOnce(&mut Draft)) -> Result<Topology, TopologyError> {
        let mut draft = self.draft();
        let scheme = draft.time.scheme;
        change(&mut draft);
        if draft.time.scheme != scheme {
            draft.time.scheme_auto = false;
        }
        draft.check()
    }
}

/// A topology being built or changed in code (sweep points, benchmark chains, scaled
/// gains): the fields of [`Topology`], public and unchecked. [`Draft::check`] turns it into
/// a `Topology` when it satisfies every rule of a topology file.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Draft {
    /// See [`Topology::name`].
    pub name: String,
    /// See [`Topology::source`].
    pub source: String,
    /// See [`Topology::segments`].
    pub segments: usize,
    /// See [`Topology::time`].
    pub time: TimeSpec,
    /// See [`Topology::params`]; one entry per segment.
    pub params: Vec<Params>,
    /// See [`Topology::v0`]; one entry per segment.
    pub v0: Vec<f64>,
    /// See [`Topology::edges`].
    pub edges: Vec<Edge>,
    /// See [`Topology::stimuli`].
    pub stimuli: Vec<Stimulus>,
    /// See [`Topology::faults`].
    pub faults: Vec<Fault>,
    /// See [`Topology::solver`].
    pub solver: SolverSpec,
    /// See [`Topology::dimensional`]; only a record of where the groups came from, not
    /// re-derived.
    pub dimensional: Option<DimensionalSpec>,
}

impl Draft {
    /// Every rule of a topology file this draft breaks, each naming its item
    /// (`"edge 2: gain: must be a finite number, found inf"`); empty when it is valid.
    ///
    /// The rules and their messages are those of the file checker ([`super::rules`]);
    /// only the item names differ where the file has its own (`[params] pi_s` there,
    /// `segment 1: pi_s` here).
    pub fn problems(&self) -> Vec<String> {
        let mut out = Vec::new();
        if let Some(m) = rules::name(&self.name) {
            out.push(format!("name: {m}"));
        }
        let segments = i64::try_from(self.segments).unwrap_or(i64::MAX);
        if let Some(m) = rules::segments(segments) {
            out.push(format!("segments: {m}"));
        }
        let n = rules::valid_count(self.segments);
        for v in rules::time(&self.time) {
            out.push(format!("[time] {}", v.message));
        }
        if self.time.effective_scheme() == CosimScheme::Overlap {
            let (t, c) = (&self.time.overlap, rules::id);
            for v in rules::overlap(
                self.time.t_end,
                self.time.h,
                t,
                (c(t.sweeps), c(t.ghosts), c(t.waveform_nodes)),
            ) {
                out.push(format!("[time] {}", v.message));
            }
        }
        for v in rules::solver(&self.solver) {
            out.push(format!("[solver] {}", v.message));
        }
        for (what, len) in [("params", self.params.len()), ("v0", self.v0.len())] {
            if len != self.segments {
                out.push(format!(
                    "{what}: {len} entries for {} segments",
                    self.segments
                ));
            }
        }
        for (i, p) in self.params.iter().enumerate() {
            for m in rules::groups(p) {
                out.push(format!("segment {}: {m}", i + 1));
            }
        }
        for (i, &v) in self.v0.iter().enumerate() {
            if let Some(m) = rules::v0(v) {
                out.push(format!("segment {}: {m}", i + 1));
            }
        }
        for (k, e) in self.edges.iter().enumerate() {
            for v in rules::edge(rules::id(e.from), rules::id(e.to), e.gain, e.delay, n) {
                out.push(format!("edge {}: {}", k + 1, v.message));
            }
        }
        let pulses: Vec<rules::Pulse> = self.stimuli.iter().map(rules::Pulse::from).collect();
        for (i, v) in rules::stimuli(&pulses, n) {
            out.push(format!("stimulus {}: {}", i + 1, v.message));
        }
        let faults: Vec<rules::FaultItem> =
            self.faults.iter().map(rules::FaultItem::from).collect();
        for (i, v) in rules::faults(&faults, n) {
            out.push(format!("fault {}: {}", i + 1, v.message));
        }
        out
    }

    /// The checked topology, or `Err(Invalid)` (named by `source`) listing every
    /// [`Draft::problems`].
    pub fn check(mut self) -> Result<Topology, TopologyError> {
        self.time.scheme = self.time.effective_scheme();
        let problems = self.problems();
        if !problems.is_empty() {
            return Err(TopologyError::Invalid {
                path: self.source,
                problems: problems
                    .into_iter()
                    .map(|message| Problem {
                        line: None,
                        column: None,
                        message,
                    })
                    .collect(),
            });
        }
        Ok(Topology(self))
    }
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
    /// How the segments of `simulate --method lockstep` and `crawler run` exchange:
    /// `"overlap"` (overlapping waveform relaxation over windows, docs/overlap.md) or
    /// `"jacobi"` (boundary values every `h`, held as `hold` says). A file that names
    /// none gets [`CosimScheme::default_for`] its times (see `scheme_auto`).
    pub scheme: CosimScheme,
    /// The settings of `scheme = "overlap"` (the keys are refused with another scheme).
    pub overlap: OverlapSpec,
    /// The file named no scheme (and set no overlap key): `scheme` follows `t_end` and `h`
    /// when they change ([`Draft::check`], e.g. a sweep over `time.h`).
    #[serde(skip)]
    pub scheme_auto: bool,
}

impl TimeSpec {
    /// `scheme`, or when [`scheme_auto`](Self::scheme_auto) the default for `t_end` and
    /// `h` as they are now.
    pub fn effective_scheme(&self) -> CosimScheme {
        if self.scheme_auto {
            CosimScheme::default_for(self.t_end, self.h)
        } else {
            self.scheme
        }
    }
}

impl Default for TimeSpec {
    fn default() -> Self {
        TimeSpec {
            t_end: 200.0,
            h: 0.01,
            sample_every: 0.05,
            hold: Hold::Linear,
            scheme: CosimScheme::Jacobi,
            overlap: OverlapSpec::default(),
            scheme_auto: false,
        }
    }
}

/// `[time] scheme`: how the co-simulation's segments exchange.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CosimScheme {
    /// Boundary values every communication step `h` (docs/cosim.md).
    #[default]
    Jacobi,
    /// Overlapping waveform relaxation over windows (docs/overlap.md).
    Overlap,
}

impl CosimScheme {
    /// A topology file's scheme when it names none (and sets no overlap key): `overlap`
    /// when its default window fits (a whole number of steps `h`, a whole part of
    /// `t_end`), else `jacobi`, so files written for the Jacobi scheme still run.
    pub fn default_for(t_end: f64, h: f64) -> Self {
        let d = OverlapSpec::default();
        let counts = (d.sweeps as i64, d.ghosts as i64, d.waveform_nodes as i64);
        if super::rules::overlap(t_end, h, &d, counts).is_empty() {
            CosimScheme::Overlap
        } else {
            CosimScheme::Jacobi
        }
    }

    /// The name in topology files and summaries.
    pub fn name(self) -> &'static str {
        match self {
            CosimScheme::Jacobi => "jacobi",
            CosimScheme::Overlap => "overlap",
        }
    }
}

/// The settings of `[time] scheme = "overlap"` (docs/overlap.md); the defaults are the
/// measured choice there.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct OverlapSpec {
    /// Window length `H`, a whole number of communication steps `h`. Default 0.1.
    pub window: f64,
    /// Sweeps (rounds) per window, 1 to 16. Default 2.
    pub sweeps: usize,
    /// Ghost segments integrated on each side of a segment's own, 1 to 4. Default 1.
    pub ghosts: usize,
    /// Absolute tolerance of the published waveforms' Hermite pieces. Default 1e-4.
    pub waveform_tol: f64,
    /// The most nodes of one published waveform, 2 to 32 (the message). Default 32.
    pub waveform_nodes: usize,
    /// A window whose last sweep changed a segment's waveform by more than this
    /// (relative to `max(1, |y|)`) stops the run (exit 1, outputs kept). Default: none
    /// (docs/overlap.md: that change measures the sweep before the last one).
    pub accept_tol: Option<f64>,
}

impl Default for OverlapSpec {
    fn default() -> Self {
        OverlapSpec {
            window: 0.1,
            sweeps: 2,
            ghosts: 1,
            waveform_tol: 1e-4,
            waveform_nodes: 32,
            accept_tol: None,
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
