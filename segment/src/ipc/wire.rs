//! The messages on the wire: the core's plain `#[repr(C)]` types, declared shared-memory
//! safe here (the only place that knows iceoryx2).
//!
//! - [`Boundary`] (segment -> its receivers, every communication point): the owned state.
//! - [`IntervalReport`] (segment -> coordinator, every interval): telemetry.
//!
//! Both are `Copy`, `#[repr(C)]`, built only of `u64` and `f64` fields (no padding, no
//! pointers, no `Drop`), so any bit pattern written by one process is a valid value in
//! another.

use iceoryx2::prelude::ZeroCopySend;

use super::link::Stepped;
pub use crate::local::{Boundary, IntervalReport};

// SAFETY: #[repr(C)] structs of u64/f64 fields only, no pointers, no Drop.
unsafe impl ZeroCopySend for Boundary {}
// SAFETY: #[repr(C)] structs of u64/f64 fields and arrays of such structs only.
unsafe impl ZeroCopySend for IntervalReport {}

impl Stepped for Boundary {
    fn step(&self) -> u64 {
        self.step
    }
}

impl Stepped for IntervalReport {
    fn step(&self) -> u64 {
        self.step
    }
}

/// The segment id the coordinator uses for its own services (segments are 1..=N).
pub const COORDINATOR: u32 = 0;

/// Coordinator -> segments: start stepping (sent once every segment's telemetry publisher
/// is connected to the coordinator, so no telemetry can be dropped before the coordinator
/// listens).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Start {
    /// Always 0.
    pub step: u64,
}

// SAFETY: #[repr(C)], one u64 field.
unsafe impl ZeroCopySend for Start {}

impl Stepped for Start {
    fn step(&self) -> u64 {
        self.step
    }
}
