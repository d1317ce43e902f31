//! The runners: each integrates a topology and fills a [`crate::analysis::Recorder`].
//!
//! - [`coupled`]: the fully coupled chain ODE (docs/model.md section 2) with one adaptive
//!   stiff solver, in this process.
//! - [`lockstep`]: the co-simulation scheme of docs/cosim.md, every segment its own stiff
//!   subsystem between communication points, in this process.
//! - [`distributed`]: the same scheme with one OS process per segment over a transport of
//!   `segment::exchange`; [`neighbour_latency`] measures its neighbour updates from the
//!   telemetry.
//!
//! Every runner ends with a [`RunResult`]; one that stopped before `t_end` says why in a
//! typed [`Stop`].

pub mod clock;
pub mod coupled;
pub mod distributed;
pub mod failover;
pub mod lockstep;
pub mod neighbour_latency;
pub mod open;

use segment::local::StepError;
use segment::solver::{OdeSystem, SolveError, Stats};

use crate::analysis::{Metrics, Record, Settling};
use crate::format::shown;
use crate::interrupt::{stopped_by, Signal};
use crate::topology::Topology;

/// Which runner integrated a topology.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Runner {
    /// The fully coupled ODE with one adaptive stiff solver.
    Coupled,
    /// The co-simulation scheme in this process.
    Lockstep,
    /// The co-simulation scheme with one process per segment.
    Distributed,
}

impl Runner {
    /// The name in summaries and messages.
    pub fn name(self) -> &'static str {
        match self {
            Runner::Coupled => "coupled",
            Runner::Lockstep => "lockstep",
            Runner::Distributed => "distributed",
        }
    }
}

impl std::fmt::Display for Runner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// How a topology is integrated in this process (`simulate --method`, a sweep's
/// `method`).
#[derive(
    Clone,
    Copy,
    Debug,
    Default,
    PartialEq,
    Eq,
    Hash,
    serde::Serialize,
    serde::Deserialize,
    clap::ValueEnum,
)]
#[serde(rename_all = "lowercase")]
pub enum Scheme {
    /// The fully coupled ODE with one adaptive stiff solver.
    #[default]
    Coupled,
    /// The co-simulation scheme (each segment its own stiff solver between communication
    /// points of step h), in this process.
    Lockstep,
}

impl Scheme {
    /// Integrate `topo` this way (`keep_trajectory`: record trajectory rows too).
    pub fn simulate(self, topo: &crate::topology::Topology, keep_trajectory: bool) -> RunResult {
        match self {
            Scheme::Coupled => coupled::simulate(topo, keep_trajectory),
            Scheme::Lockstep => lockstep::simulate(topo, keep_trajectory),
        }
    }
}

/// A segment named in a stall report.
#[derive(Clone, Debug, PartialEq)]
pub struct Laggard {
    /// Segment id.
    pub segment: usize,
    /// Its process id.
    pub pid: u32,
    /// Steps it completed.
    pub step: u64,
    /// The time it reached.
    pub t: f64,
}

/// Why a run stopped before `t_end`.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum Stop {
    /// The coupled solver failed.
    #[error("the coupled solver failed: {source}")]
    Solver {
        /// The time reached.
        t: f64,
        /// What failed.
        #[source]
        source: SolveError,
    },
    /// A segment's local step failed in the in-process lockstep.
    #[error("the lockstep run failed: {source}")]
    Step {
        /// The time reached.
        t: f64,
        /// What failed (names the segment and the step).
        #[source]
        source: StepError,
    },
    /// A segment process reported that its local solver failed.
    #[error("segment {segment}: its local solver failed in step {step} (t = {t})")]
    SegmentSolver {
        /// The segment.
        segment: usize,
        /// The step.
        step: u64,
        /// The start of the step's interval.
        t: f64,
    },
    /// A segment process died (killed, crashed) during the run.
    #[error(
        "segment process {segment} (pid {pid}) died with {status} after {step} of {steps} steps (t = {}){}",
        shown(*t),
        if stderr.is_empty() { String::new() } else { format!(": {stderr}") }
    )]
    SegmentDied {
        /// The segment.
        segment: usize,
        /// Its process id.
        pid: u32,
        /// How it ended (exit status or signal).
        status: String,
        /// The steps it reported.
        step: u64,
        /// The steps of the run.
        steps: u64,
        /// The time it reached.
        t: f64,
        /// The end of what it wrote to stderr.
        stderr: String,
    },
    /// No segment reported progress for the stall deadline.
    #[error(
        "the run stalled: no segment reported progress for {} s; {}: {}{}",
        stall_seconds,
        if *stopped { "stopped (SIGSTOP)" } else { "furthest behind" },
        laggards.iter().map(|l| format!("segment {} (pid {}) at step {} (t = {})", l.segment, l.pid, l.step, shown(l.t))).collect::<Vec<_>>().join(", "),
        said.iter().map(|(id, text)| format!("\nsegment {id} wrote to stderr:\n{text}")).collect::<String>()
    )]
    Stalled {
        /// The stall deadline.
        stall_seconds: f64,
        /// Whether the named segments are stopped (SIGSTOP); otherwise they are the ones
        /// furthest behind.
        stopped: bool,
        /// The segments named.
        laggards: Vec<Laggard>,
        /// What the segments on this host wrote to stderr (the end of it), for those that
        /// wrote anything: (segment, text).
        said: Vec<(usize, String)>,
    },
    /// A host of a multi-host run was not heard of within its lease (its agent was killed
    /// or stopped, or the connection to it was cut).
    #[error(
        "host {host:?} was lost (not heard of for {seconds:.1} s) with segments {segments:?} at step {step} of {steps} (t = {})",
        shown(*t)
    )]
    HostLost {
        /// The host.
        host: String,
        /// Its segments.
        segments: Vec<usize>,
        /// Seconds since it was last heard of.
        seconds: f64,
        /// The fewest steps any of its segments reported.
        step: u64,
        /// The steps of the run.
        steps: u64,
        /// The time of that step.
        t: f64,
    },
    /// Reports of a segment never reached the coordinator: one arrived out of sequence.
    /// Telemetry within one host is lossless (a full buffer makes the segment wait); a
    /// multi-host run's link can drop frames when the receiving relay falls behind.
    #[error(
        "the telemetry of segment {segment} lost steps {expected}..{got} on its way to the coordinator (t = {})",
        shown(*t)
    )]
    TelemetryLost {
        /// The segment.
        segment: usize,
        /// The step that was due.
        expected: u64,
        /// The step that came instead.
        got: u64,
        /// The time of the step that was due.
        t: f64,
    },
    /// A segment process exited with a failure after the last step.
    #[error("segment process {segment} exited with {status}: {stderr}")]
    SegmentExited {
        /// The segment.
        segment: usize,
        /// Its exit status.
        status: String,
        /// The end of what it wrote to stderr.
        stderr: String,
    },
    /// The segment processes did not exit after the last step.
    #[error("segment processes did not exit after the last step")]
    NoExit,
    /// The overlap scheme failed (a local integration of a window).
    #[error("the overlap scheme failed: {0}")]
    Overlap(#[from] segment::overlap::OverlapError),
    /// The in-process exchange of boundaries failed (a bug: its inputs always match).
    #[error("the segments' exchange failed: {0}")]
    Exchange(#[from] segment::exchange::ExchangeError),
    /// The distributed run could not be set up (a segment process or a host failed while
    /// the run was being launched): nothing was computed.
    #[error("the distributed run could not be set up: {0}")]
    Setup(String),
    /// SIGINT or SIGTERM.
    #[error("{}{}", stopped_by(*signal), match at {
        Reached::Time(t) => format!(" at t = {t}"),
        Reached::Steps { done, steps, t } => format!(" after {done} of {steps} steps (t = {})", shown(*t)),
        Reached::Start => " before the segments started".to_string(),
    })]
    Interrupted {
        /// The signal.
        signal: Signal,
        /// Where the run got.
        at: Reached,
    },
}

/// Where an interrupted run got.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Reached {
    /// This time (one process).
    Time(f64),
    /// This many communication steps of every segment.
    Steps {
        /// Steps done.
        done: u64,
        /// Steps of the run.
        steps: u64,
        /// The time reached.
        t: f64,
    },
    /// Nothing was computed: the segments had not started.
    Start,
}

impl Stop {
    /// The signal, when the run was interrupted.
    pub fn signal(&self) -> Option<Signal> {
        match self {
            Stop::Interrupted { signal, .. } => Some(*signal),
            _ => None,
        }
    }
}

/// How the segments of a co-simulation exchanged their data (summary.json `coupling`;
/// `None` for the coupled solver).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Coupling {
    /// `jacobi` (boundary values every `h`) or `overlap` (waveforms over windows).
    pub scheme: &'static str,
    /// Exchanges per segment, the maximum over segments: intervals integrated with
    /// received inputs (`jacobi`), sweeps (`overlap`).
    pub rounds: u64,
    /// Messages delivered between segments: one per source per receiver per round.
    pub messages: u64,
    /// Their payload, bytes.
    pub bytes: u64,
    /// Payload of the largest message, bytes.
    pub message_bytes: u64,
    /// The scheme's own settings and counters.
    #[serde(flatten)]
    pub counters: SchemeCounters,
}

/// What a coupling scheme reports of itself.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
#[serde(untagged)]
pub enum SchemeCounters {
    /// `jacobi`.
    Jacobi {
        /// How the neighbours' values are held between communication points.
        hold: segment::local::Hold,
        /// The communication step.
        h: f64,
    },
    /// `overlap`.
    Overlap {
        /// Window length.
        window: f64,
        /// Sweeps per window.
        sweeps: usize,
        /// Ghost segments per side.
        ghosts: usize,
        /// Windows done.
        windows: u64,
        /// Mean nodes of a published waveform.
        mean_nodes: f64,
        /// Waveforms that needed a relaxed tolerance to fit the node cap.
        relaxed: u64,
        /// The largest change of a waveform in a window's last sweep (relative to
        /// `max(1, |y|)`), and where: `None` with one sweep per window.
        largest_sweep_change: Option<SweepChange>,
    },
}

/// Where a window's last sweep changed a segment's waveform the most.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct SweepChange {
    /// The change, relative to `max(1, |y|)`.
    pub change: f64,
    /// The segment.
    pub segment: u64,
    /// The window's start.
    pub t: f64,
}

/// What a runner hands back, complete or not.
#[derive(Clone, Debug)]
pub struct RunResult {
    /// Which runner.
    pub runner: Runner,
    /// The factorisation used (for reports).
    pub linear_solver: String,
    /// Everything recorded up to where the run got.
    pub record: Record,
    /// Time reached.
    pub t: f64,
    /// State reached (interleaved layout).
    pub state: Vec<f64>,
    /// Solver cost counters.
    pub stats: Stats,
    /// Wall-clock time of the integration.
    pub wall_seconds: f64,
    /// Why the run stopped before `t_end`; `None` when it completed.
    pub stop: Option<Stop>,
    /// How the segments exchanged their boundaries (co-simulation runners only).
    pub coupling: Option<Coupling>,
}

impl RunResult {
    /// What classifying this run needs besides its record: the time reached, every
    /// segment's `V_fold`, and the chain ODE's right-hand side at the state reached
    /// (largest `|x_j'|`, `|v_j'|`, `|V_i'| / pi_c_i`, with the stimulus currents of
    /// that time).
    pub fn settling(&self, topo: &Topology) -> Settling {
        let n = topo.segments();
        let mut chain = coupled::chain_of(topo);
        let mut currents = vec![0.0; n];
        coupled::currents_at(topo.stimuli(), n, self.t, &mut currents);
        chain.set_currents(&currents);
        let l = chain.layout();
        let mut dy = vec![0.0; l.dim()];
        chain.rhs(&self.state, &mut dy);
        let mut residual: f64 = 0.0;
        for j in 0..=n {
            residual = residual.max(dy[l.x(j)].abs()).max(dy[l.v(j)].abs());
        }
        for (i, p) in (1..=n).zip(topo.params()) {
            residual = residual.max(dy[l.voltage(i)].abs() / p.pi_c);
        }
        Settling {
            t: self.t,
            v_fold: topo
                .params()
                .iter()
                .map(|p| if p.pi_l > 0.0 { p.v_fold() } else { 0.0 })
                .collect(),
            residual: if residual.is_nan() {
                f64::INFINITY
            } else {
                residual
            },
        }
    }

    /// The gait measures of this run of `topo`, with its regime.
    pub fn metrics(&self, topo: &Topology) -> Metrics {
        self.record.metrics(Some(&self.settling(topo)))
    }

    /// Whether the run reached `t_end`.
    pub fn complete(&self) -> bool {
        self.stop.is_none()
    }

    /// The signal that stopped the run, when it was interrupted.
    pub fn interrupted(&self) -> Option<Signal> {
        self.stop.as_ref().and_then(Stop::signal)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stall_names_the_laggards_and_quotes_what_segments_wrote() {
        let stop = Stop::Stalled {
            stall_seconds: 10.0,
            stopped: false,
            laggards: vec![Laggard {
                segment: 2,
                pid: 77,
                step: 0,
                t: 0.0,
            }],
            said: vec![(3, "a warning\nthe last line".into())],
        };
        let text = stop.to_string();
        assert!(
            text.contains("furthest behind: segment 2 (pid 77) at step 0"),
            "{text}"
        );
        assert!(
            text.ends_with("\nsegment 3 wrote to stderr:\na warning\nthe last line"),
            "{text}"
        );
        let quiet = Stop::Stalled {
            stall_seconds: 10.0,
            stopped: true,
            laggards: vec![],
            said: vec![],
        };
        assert!(!quiet.to_string().contains("wrote"), "{quiet}");
    }
}
