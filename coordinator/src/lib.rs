//! The `crawler` command line: topologies, runners, analysis, outputs, benchmarks.
//!
//! - [`hosts`]: placement files (`--hosts HOSTS.toml`): which machine runs which segments.
//! - [`topology`]: topology files (TOML), strictly parsed, then validated into a checked
//!   [`topology::Topology`] with located errors.
//! - [`run`]: the runners (the coupled stiff solver in this process).
//! - [`analysis`]: switch events and gait measures (docs/model.md section 4).
//! - [`assemble`]: segment interval reports -> the same record as a coupled run.
//! - [`energy`]: actuator work, dissipation, stored energy, cost of transport (docs/model.md
//!   section 5).
//! - [`inputs`]: `inputs.csv`, the external inputs a run applied (`--inputs` replays them).
//! - [`output`]: `summary.json`, `trajectory.csv`, `events.csv`.
//! - [`sweep`]: parallel parameter sweeps and the onset refinement.
//! - [`plot`]: SVG figures of a run or sweep output directory (`crawler plot`).
//! - [`bench`]: `crawler bench`.
//! - [`cli`], [`command`]: the command line, one module per subcommand.
//! - [`interrupt`]: Ctrl-C / SIGTERM as a graceful stop.
//! - [`cpu_latency`]: `--cpu-latency`, the kernel's CPU wake-up latency request during a run.
#![warn(missing_docs)]

pub mod analysis;
pub mod assemble;
pub mod bench;
pub mod cli;
pub mod command;
pub mod cpu_latency;
pub mod dynamics;
pub mod energy;
pub mod format;
pub mod hosts;
pub mod inputs;
pub mod interrupt;
pub mod launch;
pub mod live;
pub mod output;
pub mod plot;
#[cfg(feature = "hosts")]
pub mod remote;
pub mod run;
pub mod sweep;
pub mod topology;
