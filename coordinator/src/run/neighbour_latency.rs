//! The latency of neighbour updates inside a running chain, from the segments' telemetry.
//!
//! Every segment process stamps its interval report with the wall-clock time it published
//! its step-`k` boundary and the time its last step-`k` input had arrived. For segment `j`
//! at step `k` the update latency is `inputs_ns(j, k) - max over sources i of
//! published_ns(i, k)`: from the moment the last input was sent to the moment `j` could
//! step. It includes the transport and the wake-up of a waiting receiver; when `j` was
//! still computing as the message arrived, it is only what `j` then took to look (near 0).
//! One clock serves every process of the machine, so the difference needs no offset.
//!
//! Memory is constant: a ring of the last [`RING`] steps' stamps per segment and a
//! bounded HDR histogram (1 ns to [`HIGHEST_NS`], 3 significant digits: percentiles within
//! 0.1%, the maximum exact).

use hdrhistogram::Histogram;
use serde::Serialize;

use segment::exchange::Stamps;
use segment::local::IntervalReport;

/// Steps of stamps kept per segment (segments of a lockstep run are never that far apart
/// in the order the coordinator drains their reports).
const RING: usize = 4096;
/// The largest latency the histogram resolves, in ns (an hour; larger ones count as this,
/// the maximum stays exact).
const HIGHEST_NS: u64 = 3_600_000_000_000;

/// Percentiles of the neighbour-update latency of a run, microseconds.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LatencySummary {
    /// Latencies measured (one per segment with sources and step).
    pub samples: u64,
    /// Median.
    pub p50_us: f64,
    /// 99th percentile.
    pub p99_us: f64,
    /// 99.9th percentile.
    pub p999_us: f64,
    /// Largest.
    pub max_us: f64,
    /// Steps whose stamps were overwritten before their sources' arrived (not measured).
    pub dropped: u64,
}

/// Collects the stamps of every report and measures each update once its sources'
/// stamps are in.
#[derive(Clone, Debug)]
pub struct NeighbourLatency {
    sources: Vec<Vec<usize>>,
    /// The segments whose steps a report of segment `j` can complete: `j` and those it
    /// feeds (`feeds[j - 1]`).
    feeds: Vec<Vec<usize>>,
    /// `(step + 1, published_ns, inputs_ns)` at `step % RING` (0: empty).
    ring: Vec<Vec<(u64, u64, u64)>>,
    /// Next step to measure, per segment.
    next: Vec<u64>,
    histogram: Histogram<u64>,
    max_ns: u64,
    dropped: u64,
}

impl NeighbourLatency {
    /// A tracker for segments whose sources (ids, 1-based) are `sources[j - 1]`.
    pub fn new(sources: Vec<Vec<usize>>) -> Self {
        let n = sources.len();
        let feeds = (1..=n)
            .map(|j| {
                (1..=n)
                    .filter(|&m| m == j || sources[m - 1].contains(&j))
                    .collect()
            })
            .collect();
        NeighbourLatency {
            sources,
            feeds,
            ring: vec![vec![(0, 0, 0); RING]; n],
            next: vec![0; n],
            histogram: Histogram::new_with_bounds(1, HIGHEST_NS, 3)
                .expect("1 ns to an hour at 3 digits is a valid histogram"),
            max_ns: 0,
            dropped: 0,
        }
    }

    /// Take in the stamps of one report (reports without stamps are ignored).
    pub fn push(&mut self, r: &IntervalReport, stamps: Stamps) {
        if stamps.published_ns == 0 || stamps.inputs_ns == 0 {
            return;
        }
        let j = r.segment as usize;
        self.ring[j - 1][r.step as usize % RING] =
            (r.step + 1, stamps.published_ns, stamps.inputs_ns);
        // This report may complete its own step and those of the segments it feeds.
        for f in 0..self.feeds[j - 1].len() {
            self.measure(self.feeds[j - 1][f]);
        }
    }

    /// Measure segment `m`'s steps for which every stamp is in.
    fn measure(&mut self, m: usize) {
        if self.sources[m - 1].is_empty() {
            return;
        }
        loop {
            let k = self.next[m - 1];
            let slot = k as usize % RING;
            let (tag, _, inputs) = self.ring[m - 1][slot];
            if tag < k + 1 {
                return; // not yet arrived
            }
            let mut last_published = 0u64;
            for &i in &self.sources[m - 1] {
                let (tag, published, _) = self.ring[i - 1][slot];
                if tag < k + 1 {
                    return;
                }
                if tag > k + 1 {
                    last_published = u64::MAX; // overwritten: cannot be measured
                    break;
                }
                last_published = last_published.max(published);
            }
            if tag > k + 1 || last_published == u64::MAX {
                self.dropped += 1;
            } else {
                self.record(inputs.saturating_sub(last_published));
            }
            self.next[m - 1] = k + 1;
        }
    }

    fn record(&mut self, ns: u64) {
        // 0 (the receiver looked before the publish's clock tick) counts as 1 ns.
        self.histogram.saturating_record(ns.clamp(1, HIGHEST_NS));
        self.max_ns = self.max_ns.max(ns);
    }

    /// The percentiles so far (`None` before the first measurement).
    pub fn summary(&self) -> Option<LatencySummary> {
        if self.histogram.is_empty() {
            return None;
        }
        // Nearest rank on the histogram, never above the exact maximum.
        let quantile =
            |q: f64| -> f64 { self.histogram.value_at_quantile(q).min(self.max_ns) as f64 / 1e3 };
        Some(LatencySummary {
            samples: self.histogram.len(),
            p50_us: quantile(0.5),
            p99_us: quantile(0.99),
            p999_us: quantile(0.999),
            max_us: self.max_ns as f64 / 1e3,
            dropped: self.dropped,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(
        segment: u64,
        step: u64,
        published_ns: u64,
        inputs_ns: u64,
    ) -> (IntervalReport, Stamps) {
        (
            IntervalReport {
                segment,
                step,
                ..IntervalReport::default()
            },
            Stamps {
                published_ns,
                inputs_ns,
            },
        )
    }

    fn push(l: &mut NeighbourLatency, (r, s): (IntervalReport, Stamps)) {
        l.push(&r, s);
    }

    #[test]
    fn measures_from_the_last_source_publish_in_any_arrival_order() {
        // A chain of 3: 1 <- 2 -> 3 style sources: 1 needs 2, 2 needs 1 and 3, 3 needs 2.
        let mut l = NeighbourLatency::new(vec![vec![2], vec![1, 3], vec![2]]);
        let base = 1_000_000_000;
        for k in 0..100u64 {
            let t = base + k * 1_000_000;
            // Published at t, t + 10 us, t + 20 us; inputs complete 50 us after the last
            // source's publish. Reports of a step arrive in reverse order.
            let published = [t, t + 10_000, t + 20_000];
            let inputs = [
                published[1] + 50_000,
                published[0].max(published[2]) + 50_000,
                published[1] + 50_000,
            ];
            for j in (1..=3).rev() {
                push(
                    &mut l,
                    report(j, k, published[j as usize - 1], inputs[j as usize - 1]),
                );
            }
        }
        let s = l.summary().unwrap();
        assert_eq!(s.samples, 300);
        assert_eq!(s.dropped, 0);
        assert!((s.p50_us / 50.0 - 1.0).abs() <= 1e-3, "{s:?}");
        assert!((s.max_us - 50.0).abs() < 1e-9, "{s:?}");
    }

    #[test]
    fn percentiles_resolve_three_digits_and_count_every_sample() {
        // Two segments feeding each other; segment 2's inputs complete 1..=1000 us after
        // segment 1's publish, segment 1's always 7 us after segment 2's.
        let mut l = NeighbourLatency::new(vec![vec![2], vec![1]]);
        let base = 1_000_000_000u64;
        for k in 0..1000u64 {
            let t = base + k * 10_000_000;
            let lat2 = ((k * 617) % 1000 + 1) * 1000;
            // Segment 2's report first: segment 1's step-k stamp is not in yet.
            push(&mut l, report(2, k, t, t + lat2));
            push(&mut l, report(1, k, t, t + 7_000));
        }
        let s = l.summary().unwrap();
        assert_eq!((s.samples, s.dropped), (2000, 0), "{s:?}");
        // 1000 of 7 us and 1..=1000 us: the median is 7 us, the 99th percentile 980 us.
        assert!((s.p50_us / 7.0 - 1.0).abs() <= 1e-3, "{s:?}");
        assert!((s.p99_us / 980.0 - 1.0).abs() <= 1e-3, "{s:?}");
        assert!((s.p999_us / 998.0 - 1.0).abs() <= 1e-3, "{s:?}");
        assert_eq!(s.max_us, 1000.0, "{s:?}");
    }

    #[test]
    fn overwritten_stamps_are_dropped_not_measured() {
        // Segment 1 runs RING + 10 steps ahead before segment 2 reports at all: the first
        // steps of segment 1's ring are overwritten, so segment 2's early steps cannot be
        // measured against them.
        let mut l = NeighbourLatency::new(vec![vec![], vec![1]]);
        let ahead = RING as u64 + 10;
        for k in 0..ahead {
            push(&mut l, report(1, k, 1_000 + k, 2_000 + k));
        }
        for k in 0..ahead {
            push(&mut l, report(2, k, 5_000 + k, 1_000 + k + 3_000));
        }
        let s = l.summary().unwrap();
        assert_eq!(s.samples + s.dropped, ahead, "{s:?}");
        assert_eq!(s.dropped, 10, "{s:?}");
        assert!((s.max_us - 3.0).abs() < 1e-9, "{s:?}");
    }

    #[test]
    fn reports_without_stamps_and_segments_without_sources_measure_nothing() {
        let mut l = NeighbourLatency::new(vec![vec![]]);
        push(&mut l, report(1, 0, 5, 7));
        assert_eq!(l.summary(), None);
        let mut l = NeighbourLatency::new(vec![vec![2], vec![1]]);
        push(&mut l, report(1, 0, 0, 0));
        push(&mut l, report(2, 0, 0, 0));
        assert_eq!(l.summary(), None);
    }
}
