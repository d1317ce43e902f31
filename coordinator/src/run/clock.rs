//! `crawler run --clock wall --rate R`: the Jacobi scheme run free, paced by the wall
//! clock like controllers on hardware (docs/transport.md, "Free running"). Each segment
//! starts step `k` at `t_k / R` seconds after its start and uses the newest neighbour
//! boundaries that have arrived, held constant (`segment::exchange::run_segment_paced`).
//! Which boundaries those are depends on the scheduler, so this is the one mode whose
//! outputs are not deterministic. What it saw is measured from the telemetry (every
//! interval's staleness: how many steps its oldest input was behind), and how far the gait
//! drifted from the lockstep run of the same hold is computed after the run.

use serde::Serialize;

use segment::local::{Hold, IntervalReport};

use super::RunResult;
use crate::analysis::Metrics;
use crate::topology::{CosimScheme, Topology};

/// Staleness binned exactly up to this many steps for the quantiles (larger ones in the
/// last bin); the mean and the maximum are exact.
const BINS: usize = 1 << 16;

/// summary.json `distributed.clock`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ClockInfo {
    /// `"wall"`.
    pub mode: &'static str,
    /// Requested time units per wall second.
    pub rate: f64,
    /// Always false: what a segment used depends on the scheduler.
    pub deterministic: bool,
    /// How neighbour values are held: the newest, constant (`"zoh"`).
    pub hold: &'static str,
    /// Time units per wall second achieved: `t_end` over the stepping seconds.
    pub achieved_rate: f64,
    /// The delays the segments saw, over all intervals of all segments: how far the oldest
    /// input of an interval was behind its start (multiples of `h`), in time units.
    pub delay: DelayStats,
    /// The gait against the lockstep run of the same topology and hold (`None` when either
    /// has no period).
    pub drift: Option<Drift>,
}

/// The delays seen, in time units.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct DelayStats {
    /// Intervals counted.
    pub intervals: u64,
    /// Intervals whose inputs were all of their own step.
    pub fresh_fraction: f64,
    /// Mean, median, 99th percentile and largest delay.
    pub mean: f64,
    /// See `mean`.
    pub p50: f64,
    /// See `mean`.
    pub p99: f64,
    /// See `mean`.
    pub max: f64,
}

/// How far the free-running gait drifted from the lockstep one.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Drift {
    /// The lockstep run's period and crawl speed.
    pub lockstep_period: f64,
    /// See `lockstep_period`.
    pub lockstep_crawl_speed: Option<f64>,
    /// `period / lockstep period - 1`.
    pub period: f64,
    /// `crawl speed / lockstep crawl speed - 1`.
    pub crawl_speed: Option<f64>,
    /// The largest difference of a phase lag (periods).
    pub phase_lag: Option<f64>,
}

/// The staleness of every interval report, counted.
#[derive(Clone, Debug)]
pub struct Staleness {
    counts: Vec<u64>,
    sum: f64,
    max: u64,
}

impl Default for Staleness {
    fn default() -> Self {
        Staleness {
            counts: vec![0; BINS + 1],
            sum: 0.0,
            max: 0,
        }
    }
}

impl Staleness {
    /// Count one report.
    pub fn push(&mut self, report: &IntervalReport) {
        let bin = (report.stale_steps as usize).min(BINS);
        self.counts[bin] += 1;
        self.sum += report.stale_steps as f64;
        self.max = self.max.max(report.stale_steps);
    }

    /// The statistics in time units (`h` per step).
    pub fn stats(&self, h: f64) -> DelayStats {
        let total: u64 = self.counts.iter().sum();
        if total == 0 {
            return DelayStats::default();
        }
        let quantile = |q: f64| {
            let want = (q * total as f64).ceil().max(1.0) as u64;
            let mut seen = 0;
            for (bin, &c) in self.counts.iter().enumerate() {
                seen += c;
                if seen >= want {
                    return bin as f64 * h;
                }
            }
            BINS as f64 * h
        };
        let max = self.max as f64 * h;
        DelayStats {
            intervals: total,
            fresh_fraction: self.counts[0] as f64 / total as f64,
            mean: self.sum / total as f64 * h,
            p50: quantile(0.5).min(max),
            p99: quantile(0.99).min(max),
            max,
        }
    }
}

/// Why a topology cannot run free.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ClockCheckError {
    /// Only the Jacobi scheme exchanges one boundary per step.
    #[error("{file}: --clock wall runs the Jacobi scheme (one boundary per step, used as it arrives); set [time] scheme = \"jacobi\"")]
    NeedsJacobi {
        /// The topology's file.
        file: String,
    },
}

/// The topology a free run uses: the Jacobi scheme with the newest values held constant
/// (what the segments do, whatever the file's hold says).
pub fn free_topology(topo: &Topology) -> Result<Topology, ClockCheckError> {
    if topo.time().scheme != CosimScheme::Jacobi {
        return Err(ClockCheckError::NeedsJacobi {
            file: topo.source().clone(),
        });
    }
    Ok(topo
        .modify(|d| d.time.hold = Hold::Zoh)
        .expect("changing the hold keeps a valid topology valid"))
}

/// The gait of the free run against the lockstep run of the same (zero-order hold)
/// topology, run here in this process.
pub fn drift(topo: &Topology, free: &Metrics) -> Option<Drift> {
    let lock: RunResult = super::lockstep::simulate(topo, false);
    let lm = lock.metrics(topo);
    let (p, lp) = (free.period?, lm.period?);
    let rel = |a: Option<f64>, b: Option<f64>| Some(a? / b? - 1.0);
    let phase_lag = free
        .phase_lags
        .iter()
        .zip(&lm.phase_lags)
        .filter_map(|(a, b)| {
            let d = (a.as_ref()? - b.as_ref()?).rem_euclid(1.0);
            Some(d.min(1.0 - d))
        })
        .fold(None, |m: Option<f64>, d| Some(m.map_or(d, |m| m.max(d))));
    Some(Drift {
        lockstep_period: lp,
        lockstep_crawl_speed: lm.crawl_speed,
        period: p / lp - 1.0,
        crawl_speed: rel(free.crawl_speed, lm.crawl_speed),
        phase_lag,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn staleness_statistics_count_every_interval() {
        let mut s = Staleness::default();
        for stale in [0, 0, 0, 1, 1, 2, 0, 0, 0, 5] {
            let r = IntervalReport {
                stale_steps: stale,
                ..IntervalReport::default()
            };
            s.push(&r);
        }
        let st = s.stats(0.01);
        assert_eq!(st.intervals, 10);
        assert!((st.fresh_fraction - 0.6).abs() < 1e-12);
        assert!((st.mean - 0.009).abs() < 1e-12);
        assert_eq!(st.p50, 0.0);
        assert!((st.p99 - 0.05).abs() < 1e-12);
        assert!((st.max - 0.05).abs() < 1e-12);
        assert_eq!(Staleness::default().stats(0.01), DelayStats::default());
        // Beyond the bins the maximum and the mean stay exact.
        let far = IntervalReport {
            stale_steps: 100_000,
            ..IntervalReport::default()
        };
        s.push(&far);
        let st = s.stats(0.01);
        assert!((st.max - 1000.0).abs() < 1e-9);
        assert!((st.mean - (0.09 + 1000.0) / 11.0).abs() < 1e-9);
        assert!(st.p99 <= st.max);
    }
}
