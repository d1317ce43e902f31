//! The wave before, during and after injected faults (summary.json `fault_analysis`,
//! docs/model.md section 6).
//!
//! The run is cut into phases at every fault's `at` and `until`. In each phase, from the
//! switch events alone:
//! - every segment's period: the mean interval of its upward switches in the phase, the
//!   first one after the phase starts left out (the switch that the change of phase
//!   caught mid-cycle); `None` with fewer than two left;
//! - the crawl speed: `x_com` at segment 1's upward switches, first to last in the phase;
//! - the phase lags of neighbours, in periods (as the gait measures: circular mean of the
//!   nearest switch's offset), and whether every segment runs at segment 1's period
//!   (within 1e-3).
//!
//! After the last fault edge the chain has **re-locked** at the start of the first cycle of
//! segment 1 from which every later cycle has one upward switch of every segment and every
//! lag within 0.01 periods of the run's last cycle's.

use segment::model::Fault;
use serde::Serialize;

use super::{circular_lag, wrap_half, Direction, Record};

/// Lags of a cycle within this of the last cycle's count as re-locked (periods).
pub const RELOCK_LAG: f64 = 0.01;

/// One phase of a run with faults.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Phase {
    /// `[t0, t1]`.
    pub span: [f64; 2],
    /// The faults acting (1-based, file order).
    pub faults: Vec<usize>,
    /// Segment 1's period.
    pub period: Option<f64>,
    /// Every segment's period (index `i - 1`).
    pub periods: Vec<Option<f64>>,
    /// Centre-of-mass speed.
    pub crawl_speed: Option<f64>,
    /// Lag of segment `i + 1` behind segment `i`, in periods, `[-0.5, 0.5)`.
    pub phase_lags: Vec<Option<f64>>,
    /// Every segment at segment 1's period (within 1e-3).
    pub locked: Option<bool>,
}

/// summary.json `fault_analysis`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FaultAnalysis {
    /// The phases, in time order.
    pub phases: Vec<Phase>,
    /// When the chain re-locked after the last fault edge (module docs), or `None`.
    pub relocked_at: Option<f64>,
}

/// The analysis of `record` (a run to `t_end`) with `faults`; `None` without faults.
pub fn analyse(record: &Record, faults: &[Fault], t_end: f64) -> Option<FaultAnalysis> {
    if faults.is_empty() {
        return None;
    }
    let mut edges: Vec<f64> = vec![0.0, t_end];
    for f in faults {
        edges.extend(
            [f.at, f.until]
                .into_iter()
                .filter(|&t| t > 0.0 && t < t_end),
        );
    }
    edges.sort_by(f64::total_cmp);
    edges.dedup();
    let n = record.layout.segments;
    let ups: Vec<Vec<f64>> = (1..=n)
        .map(|i| {
            record
                .events
                .iter()
                .filter(|e| e.segment == i && e.direction == Direction::Up)
                .map(|e| e.t)
                .collect()
        })
        .collect();
    let phases = edges
        .windows(2)
        .map(|w| phase(record, faults, &ups, [w[0], w[1]]))
        .collect();
    let last_edge = edges[edges.len() - 2];
    Some(FaultAnalysis {
        phases,
        relocked_at: relocked(&ups, last_edge),
    })
}

fn phase(record: &Record, faults: &[Fault], ups: &[Vec<f64>], span: [f64; 2]) -> Phase {
    let mid = 0.5 * (span[0] + span[1]);
    let inside = |t: f64| t >= span[0] && t < span[1];
    let periods: Vec<Option<f64>> = ups
        .iter()
        .map(|u| {
            let kept: Vec<f64> = u.iter().copied().filter(|&t| inside(t)).skip(1).collect();
            (kept.len() >= 2).then(|| (kept[kept.len() - 1] - kept[0]) / (kept.len() - 1) as f64)
        })
        .collect();
    let com: Vec<(f64, f64)> = record
        .seg1_up
        .iter()
        .copied()
        .filter(|&(t, _)| inside(t))
        .skip(1)
        .collect();
    let crawl_speed = (com.len() >= 2).then(|| {
        let (a, b) = (com[0], com[com.len() - 1]);
        (b.1 - a.1) / (b.0 - a.0)
    });
    let phase_lags = (1..ups.len())
        .map(|i| {
            let p = periods[i - 1]?;
            periods[i]?;
            let next: Vec<f64> = ups[i].iter().copied().filter(|&t| inside(t)).collect();
            let mine = ups[i - 1].iter().copied().filter(|&t| inside(t)).skip(1);
            circular_lag(mine, &next, p)
        })
        .collect();
    let period = periods[0];
    let locked = period.map(|p0| {
        periods
            .iter()
            .all(|p| p.is_some_and(|p| (p - p0).abs() <= 1e-3 * p0))
    });
    Phase {
        span,
        faults: faults
            .iter()
            .enumerate()
            .filter(|(_, f)| f.acts_at(mid))
            .map(|(k, _)| k + 1)
            .collect(),
        period,
        periods,
        crawl_speed,
        phase_lags,
        locked,
    }
}

/// The lags of segment 1's cycle `[c0, c1)`: every segment's one upward switch in it
/// (none if some segment has none or several), offsets of neighbours in periods.
fn cycle_lags(ups: &[Vec<f64>], c0: f64, c1: f64) -> Option<Vec<f64>> {
    let p = c1 - c0;
    let mut at = Vec::with_capacity(ups.len());
    for u in ups {
        let mut it = u.iter().copied().filter(|&t| t >= c0 && t < c1);
        let t = it.next()?;
        if it.next().is_some() {
            return None;
        }
        at.push(t);
    }
    Some(
        at.windows(2)
            .map(|w| wrap_half((w[1] - w[0]) / p))
            .collect(),
    )
}

/// Re-locking after `from` (module docs).
fn relocked(ups: &[Vec<f64>], from: f64) -> Option<f64> {
    let starts: Vec<f64> = ups[0].iter().copied().filter(|&t| t >= from).collect();
    // Cycles [s_k, s_(k+1)); the last complete one is the reference.
    let cycles: Vec<Option<Vec<f64>>> = starts
        .windows(2)
        .map(|w| cycle_lags(ups, w[0], w[1]))
        .collect();
    let reference = cycles.last()?.clone()?;
    let near = |c: &Option<Vec<f64>>| {
        c.as_ref().is_some_and(|l| {
            l.iter()
                .zip(&reference)
                .all(|(a, b)| wrap_half(a - b).abs() <= RELOCK_LAG)
        })
    };
    // The first cycle from which every later one is near the reference.
    let mut first = cycles.len();
    while first > 0 && near(&cycles[first - 1]) {
        first -= 1;
    }
    // One cycle alone (the reference itself) says nothing.
    (cycles.len() - first >= 3).then(|| starts[first])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relocking_is_the_first_cycle_after_which_the_lags_stay() {
        // Two segments; lag 0.5 periods of 10 from t = 100 on, 0.3 before.
        let s1: Vec<f64> = (0..20).map(|k| 60.0 + 10.0 * k as f64).collect();
        let s2: Vec<f64> = s1
            .iter()
            .map(|&t| t + if t < 100.0 { 3.0 } else { 5.0 - 0.0 })
            .collect();
        let ups = vec![s1, s2];
        assert_eq!(relocked(&ups, 60.0), Some(100.0));
        assert_eq!(relocked(&ups, 0.0), Some(100.0));
        // Lags that never settle: no re-locking.
        let wobble: Vec<f64> = ups[0]
            .iter()
            .enumerate()
            .map(|(k, &t)| t + 3.0 + if k % 2 == 0 { 0.5 } else { -0.5 })
            .collect();
        assert_eq!(relocked(&[ups[0].clone(), wobble], 60.0), None);
    }

    #[test]
    fn a_cycle_with_a_missing_switch_has_no_lags() {
        let ups = vec![vec![0.0, 10.0], vec![]];
        assert_eq!(cycle_lags(&ups, 0.0, 10.0), None);
        let ups = vec![vec![0.0, 10.0], vec![2.0, 4.0]];
        assert_eq!(cycle_lags(&ups, 0.0, 10.0), None);
        let ups = vec![vec![0.0, 10.0], vec![2.5]];
        assert_eq!(cycle_lags(&ups, 0.0, 10.0), Some(vec![0.25]));
    }
}
