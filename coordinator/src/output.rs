//! The output directory of a run (docs/interface.md): `summary.json`, `trajectory.csv`,
//! `events.csv`. Numbers are written in Rust's shortest round-trip form, so equal results
//! give byte-identical files.

use std::fmt::Write as _;
use std::fs;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

use serde::Serialize;

use segment::solver::Stats;

use crate::analysis::Metrics;
pub use crate::format::{num, shown};
use crate::run::RunResult;
use crate::topology::Topology;

/// The final state, in the trajectory's order.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FinalState {
    /// Time reached.
    pub t: f64,
    /// Positions `x_0..x_N`.
    pub x: Vec<f64>,
    /// Velocities `v_0..v_N`.
    pub v: Vec<f64>,
    /// Voltages `V_1..V_N`.
    pub voltage: Vec<f64>,
}

/// Cost counters and wall time.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StatsOut {
    /// Accepted steps.
    pub steps: u64,
    /// Rejected steps.
    pub rejected_steps: u64,
    /// Right-hand-side evaluations.
    pub rhs_evals: u64,
    /// Jacobian evaluations.
    pub jacobian_evals: u64,
    /// LU factorisations.
    pub factorizations: u64,
    /// Wall-clock seconds of the integration.
    pub wall_seconds: f64,
}

impl StatsOut {
    fn new(s: &Stats, wall_seconds: f64) -> Self {
        StatsOut {
            steps: s.steps,
            rejected_steps: s.rejected,
            rhs_evals: s.rhs_evals,
            jacobian_evals: s.jacobian_evals,
            factorizations: s.factorizations,
            wall_seconds,
        }
    }
}

/// The closed forms of docs/model.md section 1 and docs/dynamics.md for one segment's
/// parameters (segment 1's in a summary).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ClosedForm {
    /// Fold of the slow manifold `sqrt(pi_l / (3 pi_c))`.
    pub v_fold: f64,
    /// Landing voltage after the jump, `V_switch+`.
    pub v_switch_plus: f64,
    /// Switching strain `s_switch`; `None` without strain feedback (`pi_s = 0`).
    pub s_switch: Option<f64>,
    /// The onset of relaxation oscillation of the single segment.
    pub onset: OnsetForm,
}

/// The single segment's onset: singular limit `pi_s pi_v = pi_l / 3`, solved for each of
/// the three groups, and the exact Hopf gain of the 4-state model.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct OnsetForm {
    /// `pi_l / 3`: the loop gain `pi_s pi_v` at the onset (singular limit).
    pub gain: f64,
    /// `3 pi_s pi_v / pi_l - 1`: > 0 oscillates, < 0 rests (singular limit); `None`
    /// without bistability (`pi_l <= 0`).
    pub margin: Option<f64>,
    /// `pi_l / (3 pi_v)`: the onset in `pi_s` at this `pi_v`, `pi_l`.
    pub pi_s: Option<f64>,
    /// `pi_l / (3 pi_s)`: the onset in `pi_v` at this `pi_s`, `pi_l`.
    pub pi_v: Option<f64>,
    /// `3 pi_s pi_v`: the onset in `pi_l` at this `pi_s`, `pi_v`.
    pub pi_l: f64,
    /// The loop gain `pi_s pi_v` of the Hopf bifurcation of the outer-branch equilibria
    /// (exact, 4-state model).
    pub hopf_gain: Option<f64>,
}

impl ClosedForm {
    /// The closed forms of `p`.
    pub fn of(p: &segment::model::Params) -> Self {
        let solve = |num: f64, den: f64| (den != 0.0).then(|| num / den);
        ClosedForm {
            v_fold: p.v_fold(),
            v_switch_plus: p.v_landing(),
            s_switch: p.s_switch(),
            onset: OnsetForm {
                gain: p.onset_gain(),
                margin: (p.pi_l > 0.0).then(|| p.onset_margin()),
                pi_s: solve(p.onset_gain(), p.pi_v),
                pi_v: solve(p.onset_gain(), p.pi_s),
                pi_l: 3.0 * p.pi_s * p.pi_v,
                hopf_gain: p.hopf_gain(),
            },
        }
    }
}

/// Solver settings used.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SolverOut {
    /// Rosenbrock method.
    pub method: &'static str,
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute tolerance.
    pub atol: f64,
    /// The factorisation of the iteration matrix.
    pub linear: String,
}

/// `summary.json`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Summary {
    /// Topology name.
    pub topology: String,
    /// The file it came from.
    pub source: String,
    /// Number of segments N.
    pub segments: usize,
    /// `coupled`, `lockstep` or `distributed`.
    pub method: crate::run::Runner,
    /// End time asked for.
    pub t_end: f64,
    /// Communication step of the lockstep scheme.
    pub h: f64,
    /// Trajectory sampling interval.
    pub sample_every: f64,
    /// The gait measures.
    #[serde(flatten)]
    pub metrics: Metrics,
    /// `cost_of_transport` and the `energy` ledgers (docs/model.md section 5).
    #[serde(flatten)]
    pub energy: crate::energy::EnergyMeasures,
    /// The state at the end.
    #[serde(rename = "final")]
    pub final_state: FinalState,
    /// Cost counters.
    pub stats: StatsOut,
    /// Solver settings.
    pub solver: SolverOut,
    /// Closed-form predictions for segment 1.
    pub closed_form: ClosedForm,
    /// The eight groups of every segment (index `i - 1`).
    pub params: Vec<segment::model::Params>,
    /// Whether the run reached `t_end`.
    pub complete: bool,
    /// Why it did not, when it did not.
    pub failure: Option<String>,
    /// How the segments exchanged their boundaries (lockstep and distributed runs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub coupling: Option<crate::run::Coupling>,
    /// Run id, wait strategy, processes and leftovers of a distributed run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub distributed: Option<crate::run::distributed::DistributedInfo>,
    /// External inputs (`--inputs`, `crawler run --open`): what was replayed and what
    /// other programs sent.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub inputs: Option<InputsOut>,
    /// A topology with `[[fault]]`: the faults and the wave before, during and after them
    /// (`crate::analysis::faults`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub faults: Option<Vec<segment::model::Fault>>,
    /// See `faults`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fault_analysis: Option<crate::analysis::faults::FaultAnalysis>,
    /// A topology with delayed edges: those edges (docs/model.md section 7).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub delayed_edges: Option<Vec<DelayedEdge>>,
}

/// summary.json `delayed_edges`: an edge with a transmission delay.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DelayedEdge {
    /// The edge's number in the topology (1-based, file order).
    pub edge: usize,
    /// The edge, its delay included.
    #[serde(flatten)]
    pub of: segment::model::Edge,
}

impl DelayedEdge {
    /// The delayed edges of `topo` (`None` without any).
    pub fn of(topo: &Topology) -> Option<Vec<DelayedEdge>> {
        let out: Vec<DelayedEdge> = topo
            .edges()
            .iter()
            .enumerate()
            .filter(|(_, e)| e.delay > 0.0)
            .map(|(k, e)| DelayedEdge {
                edge: k + 1,
                of: *e,
            })
            .collect();
        (!out.is_empty()).then_some(out)
    }
}

/// summary.json `inputs`.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct InputsOut {
    /// `--inputs FILE`: the file replayed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub replayed_from: Option<String>,
    /// How many inputs it held.
    pub replayed: usize,
    /// `crawler run --open`: what the run did with other programs' inputs.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub open: Option<crate::run::open::OpenRecord>,
}

impl Summary {
    /// The summary of a run of `topo`.
    pub fn new(topo: &Topology, run: &RunResult) -> Self {
        let l = run.record.layout();
        let y = &run.state;
        let p = &topo.params()[0];
        Summary {
            topology: topo.name().clone(),
            source: topo.source().clone(),
            segments: topo.segments(),
            method: run.runner,
            t_end: topo.time().t_end,
            h: topo.time().h,
            sample_every: topo.time().sample_every,
            metrics: run.metrics(topo),
            energy: run.record.energy(),
            final_state: FinalState {
                t: run.t,
                x: (0..=l.segments).map(|j| y[l.x(j)]).collect(),
                v: (0..=l.segments).map(|j| y[l.v(j)]).collect(),
                voltage: (1..=l.segments).map(|i| y[l.voltage(i)]).collect(),
            },
            stats: StatsOut::new(&run.stats, run.wall_seconds),
            solver: SolverOut {
                method: topo.solver().method.tableau().name,
                rtol: topo.solver().rtol,
                atol: topo.solver().atol,
                linear: run.linear_solver.clone(),
            },
            closed_form: ClosedForm::of(p),
            params: topo.params().clone(),
            complete: run.complete(),
            failure: run.stop.as_ref().map(ToString::to_string),
            coupling: run.coupling.clone(),
            distributed: None,
            inputs: None,
            faults: (!topo.faults().is_empty()).then(|| topo.faults().clone()),
            fault_analysis: crate::analysis::faults::analyse(&run.record, topo.faults(), run.t),
            delayed_edges: DelayedEdge::of(topo),
        }
    }
}

/// A CSV writer into memory (sweep.csv): LF line ends, a field quoted only where it must be
/// (a comma, a quote or a line break in it), so ordinary rows are plain `a,b,c` lines.
pub fn csv_writer() -> csv::Writer<Vec<u8>> {
    csv::WriterBuilder::new()
        .has_headers(false)
        .terminator(csv::Terminator::Any(b'\n'))
        .quote_style(csv::QuoteStyle::Necessary)
        .from_writer(Vec::new())
}

/// The records of a CSV text, header first, each with the 1-based line it starts on:
/// quoted fields (commas, quotes, line breaks inside), LF or CRLF line ends, fields as
/// written (not trimmed), rows of any length (the caller checks them against the header).
/// Blank lines are skipped.
pub fn read_csv(text: &str) -> Result<Vec<(usize, csv::StringRecord)>, csv::Error> {
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .from_reader(text.as_bytes());
    let mut out = Vec::new();
    for record in reader.records() {
        let record = record?;
        if record.iter().all(|f| f.trim().is_empty()) {
            continue;
        }
        // The reader's position is where the previous record ended: the line breaks of
        // blank lines (and a CRLF's LF) before this record come after it.
        let line = record.position().map_or(0, |p| {
            let skipped = text.as_bytes()[p.byte() as usize..]
                .iter()
                .take_while(|&&b| b == b'\n' || b == b'\r')
                .filter(|&&b| b == b'\n')
                .count();
            p.line() as usize + skipped
        });
        out.push((line, record));
    }
    Ok(out)
}

/// The default output directory of a topology, `out/<name>`.
pub fn default_dir(topo: &Topology) -> PathBuf {
    Path::new("out").join(topo.name())
}

fn create(dir: &Path, name: &str) -> io::Result<BufWriter<fs::File>> {
    Ok(BufWriter::new(fs::File::create(dir.join(name))?))
}

/// Write `summary.json`, `trajectory.csv` and `events.csv` of a run into `dir`.
pub fn write_run(dir: &Path, summary: &Summary, run: &RunResult) -> io::Result<()> {
    fs::create_dir_all(dir)?;
    let rec = &run.record;
    let n = rec.layout().segments;

    let mut w = create(dir, "trajectory.csv")?;
    let mut line = String::from("t");
    for j in 0..=n {
        let _ = write!(line, ",x{j}");
    }
    for j in 0..=n {
        let _ = write!(line, ",v{j}");
    }
    for i in 1..=n {
        let _ = write!(line, ",V{i}");
    }
    writeln!(w, "{line}")?;
    for row in rec.rows().chunks(rec.columns()) {
        line.clear();
        for (k, &v) in row.iter().enumerate() {
            if k > 0 {
                line.push(',');
            }
            num(&mut line, v);
        }
        writeln!(w, "{line}")?;
    }
    w.flush()?;

    let mut w = create(dir, "events.csv")?;
    writeln!(w, "segment,t,direction")?;
    for e in rec.events() {
        line.clear();
        num(&mut line, e.t);
        writeln!(w, "{},{line},{}", e.segment, e.direction.name())?;
    }
    w.flush()?;

    let mut w = create(dir, "summary.json")?;
    serde_json::to_writer_pretty(&mut w, summary).map_err(io::Error::other)?;
    writeln!(w)?;
    w.flush()
}
