//! The benchmark suite behind `crawler bench` ([`all`] runs everything).
//!
//! - [`solver`]: the coupled stiff solver on the paper's case (work, time, accuracy).
//! - [`scaling`]: the coupled solver's cost per segment-period as chains grow.
//! - [`lockstep`]: steps per second distributed, in-process and of the bare transport.
//! - [`wave`]: the gait of every bundled chain across coupling gains, coupled and
//!   distributed.
//! - [`latency`]: round-trip latency of the shared-memory transport (spin, blocking), Unix
//!   datagram and TCP.
//! - [`schemes`]: the co-simulation schemes against the coupled solver, side by side at
//!   their defaults and across a refinement knob each (work-precision, measured orders).
//! - [`soak`]: a million-step distributed chain of 8, RSS, open files and shared memory of
//!   every process sampled from outside (not part of [`all`]: it takes minutes).

pub mod all;
#[cfg(feature = "hosts")]
pub mod hosts;
pub mod latency;
pub mod lockstep;
pub mod scaling;
pub mod schemes;
pub mod soak;
pub mod solver;
pub mod wave;

use std::time::Instant;

/// The JSON object of a benchmark that measures a list of points (`lockstep`, `scaling`,
/// `wave`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct Points<P> {
    /// The benchmark's name.
    pub bench: &'static str,
    /// The measured points.
    pub points: Vec<P>,
}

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

/// A table of a benchmark, written once and shown two ways: aligned for the terminal and
/// as Markdown for BENCHMARKS.md.
#[derive(Debug, Clone, Default)]
pub struct Table {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Table {
    /// A table with these column titles.
    pub fn new(header: &[&str]) -> Self {
        Table {
            header: header.iter().map(|h| h.to_string()).collect(),
            rows: Vec::new(),
        }
    }

    /// Add a row (one cell per column).
    pub fn row(&mut self, cells: Vec<String>) {
        debug_assert_eq!(cells.len(), self.header.len());
        self.rows.push(cells);
    }

    /// Right-aligned columns separated by two spaces, one line per row after the header.
    pub fn text(&self) -> String {
        let widths: Vec<usize> = (0..self.header.len())
            .map(|c| {
                std::iter::once(&self.header)
                    .chain(&self.rows)
                    .map(|r| r[c].chars().count())
                    .max()
                    .unwrap_or(0)
            })
            .collect();
        let line = |cells: &[String]| {
            let padded: Vec<String> = cells
                .iter()
                .zip(&widths)
                .map(|(c, &w)| format!("{c:>w$}"))
                .collect();
            padded.join("  ") + "\n"
        };
        std::iter::once(&self.header)
            .chain(&self.rows)
            .map(|r| line(r))
            .collect()
    }

    /// A Markdown table: header, separator, rows.
    pub fn markdown(&self) -> String {
        let line = |cells: &[String]| format!("| {} |\n", cells.join(" | "));
        let mut s = line(&self.header);
        s += &line(&vec!["---".to_string(); self.header.len()]);
        for r in &self.rows {
            s += &line(r);
        }
        s
    }
}

#[cfg(test)]
mod table_tests {
    use super::Table;

    #[test]
    fn one_table_two_renderings() {
        let mut t = Table::new(&["N", "steps/s"]);
        t.row(vec!["1".into(), "123456".into()]);
        t.row(vec!["16".into(), "7".into()]);
        assert_eq!(t.text(), " N  steps/s\n 1   123456\n16        7\n");
        assert_eq!(
            t.markdown(),
            "| N | steps/s |\n| --- | --- |\n| 1 | 123456 |\n| 16 | 7 |\n"
        );
    }
}
