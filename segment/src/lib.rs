//! One soft segment of the excitable crawler and the stiff integrators that advance it.
//!
//! After "Excitable crawling" (Arbelaiz, Franci, Leonard, Sepulchre, Bamieh): two masses,
//! a spring, a damper and anisotropic friction, driven by a FitzHugh-Nagumo flip-flop with
//! proprioceptive strain feedback.
//!
//! - [`model`]: parameters, friction, the FHN flip-flop, the N-segment chain ODE and its
//!   analytic Jacobian.
//! - [`solver`]: an adaptive Rosenbrock method (RODAS) with dense output, in-place linear
//!   algebra, and sign-change location on the dense output.
//!
//! - [`energy`]: mechanical power terms, stored energy, and their quadrature on the dense
//!   output (docs/model.md section 5).
//! - [`inputs`]: external current pulses stamped with their communication step, the
//!   clearance that keeps a run with them deterministic.
//! - [`local`]: one segment's own subsystem over one communication interval of the
//!   co-simulation (no IPC).
//! - [`exchange`]: the seam between a segment and a transport: the port a segment loop
//!   drives, transport-independent step matching, the in-process lockstep, and the
//!   coordinator's end of a distributed run (no IPC).
//! - `ipc` (cargo feature `ipc`, on by default): the shared-memory transport over iceoryx2
//!   and the segment process — the only module that imports iceoryx2. Without the feature
//!   (`cargo build -p segment --no-default-features`) the crate is the numerical core and
//!   the seam alone.
#![warn(missing_docs)]
// Index loops mirror the equations (rows, columns, stages) in the numerical code.
#![allow(clippy::needless_range_loop)]

pub mod energy;
pub mod exchange;
pub mod inputs;
#[cfg(feature = "ipc")]
pub mod ipc;
pub mod local;
pub mod model;
pub mod overlap;
pub mod solver;
