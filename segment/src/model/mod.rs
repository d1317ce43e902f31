//! The physics of the excitable crawler (docs/model.md sections 1 and 2). Nothing here
//! knows about processes or IPC.

pub mod chain;
pub mod fault;
pub mod fhn;
pub mod friction;
pub mod params;

pub use chain::{paper_rhs, Chain, Delayed, Edge, Layout, Signal, Stimulus};
pub use fault::{Fault, FaultKind, Health};
pub use friction::Friction;
pub use params::{ConvertError, Dimensional, Group, Params, Scales};
