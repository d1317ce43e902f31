//! The benchmark suite behind `crawler bench` ([`all`] runs everything).
//!
//! - [`solver`]: the coupled stiff solver on the paper's case (work, time, accuracy).
//! - [`scaling`]: the coupled solver's cost per segment-period as chains grow.
//! - [`lockstep`]: steps per second distributed, in-process and of the bare transport.
//! - [`wave`]: the gait of every bundled chain across coupling gains, coupled and
//!   distributed.
//! - [`latency`]: round-trip latency of the shared-memory transport (spin, blocking), Unix
//!   datagram and TCP.
//! - [`soak`]: a million-step distributed chain of 8, RSS, open files and shared memory of
//!   every process sampled from outside (not part of [`all`]: it takes minutes).

pub mod all;
pub mod latency;
pub mod lockstep;
pub mod scaling;
pub mod soak;
pub mod solver;
pub mod wave;

use std::time::Instant;

use serde::Serialize;

/// The machine the figures come from.
#[derive(Debug, Clone, Serialize)]
pub struct Machine {
    /// CPU model (from /proc/cpuinfo).
    pub cpu: String,
    /// Cores available to this process.
    pub cores: usize,
    /// Kernel release.
    pub kernel: String,
}

impl Machine {
    /// Read it off this machine.
    pub fn here() -> Self {
        let cpu = std::fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|s| {
                s.lines()
                    .find(|l| l.starts_with("model name"))
                    .and_then(|l| l.split(':').nth(1))
                    .map(|m| m.trim().to_string())
            })
            .unwrap_or_else(|| "unknown".into());
        let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease")
            .map(|s| s.trim().to_string())
            .unwrap_or_else(|_| "unknown".into());
        Machine {
            cpu,
            cores: crate::run::distributed::cores(),
            kernel,
        }
    }
}

/// Median of a sample (sorted copy).
pub fn median(xs: &[f64]) -> f64 {
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Time `f` repeatedly: at least `min_runs` runs and until `min_seconds` have passed
/// (after one warm-up run). Returns the per-run wall times in seconds.
pub fn time_runs<F: FnMut()>(min_runs: usize, min_seconds: f64, mut f: F) -> Vec<f64> {
    f();
    let start = Instant::now();
    let mut times = Vec::new();
    while times.len() < min_runs || start.elapsed().as_secs_f64() < min_seconds {
        let t0 = Instant::now();
        f();
        times.push(t0.elapsed().as_secs_f64());
        if times.len() >= 100_000 {
            break;
        }
    }
    times
}
