//! The `crawler` command line: topologies, runners, analysis, outputs, benchmarks.
#![warn(missing_docs)]
pub mod topology;
