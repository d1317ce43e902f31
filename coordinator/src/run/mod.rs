//! The runners: each integrates a topology and fills a [`crate::analysis::Recorder`].
//!
//! - [`coupled`]: the fully coupled chain ODE (MODEL.md section 2) with one adaptive stiff
//!   solver, in this process.
//! - [`lockstep`]: the co-simulation scheme of MODEL.md section 3, every segment its own
//!   stiff subsystem between communication points, in this process.
//! - [`distributed`]: the same scheme with one OS process per segment over iceoryx2;
//!   [`neighbour_latency`] measures its neighbour updates from the telemetry.

pub mod coupled;
pub mod distributed;
pub mod lockstep;
pub mod neighbour_latency;

use segment::solver::Stats;

use crate::analysis::Record;
use crate::interrupt::Signal;

/// What a runner hands back, complete or not.
#[derive(Clone, Debug)]
pub struct RunResult {
    /// `coupled`, `lockstep` or `distributed`.
    pub method: &'static str,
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
    pub failure: Option<String>,
    /// The signal that stopped the run, when it was interrupted (then `failure` says so).
    pub interrupted: Option<Signal>,
}

impl RunResult {
    /// Whether the run reached `t_end`.
    pub fn complete(&self) -> bool {
        self.failure.is_none()
    }
}
