//! `crawler bench latency`: round-trip latency of the 64-byte segment message between this
//! process and one child process (`crawler latency-peer`), over the project's shared-memory
//! transport (receivers spinning, then blocking in bounded slices), a Unix datagram socket
//! and TCP on 127.0.0.1, one after the other. The transports themselves, and the checks of
//! every message, live next to the transport (`segment::ipc::latency`); this module keeps
//! the statistics, the JSON and the tables.
//!
//! The round trips are counted into a bounded histogram ([`RoundTrips`], 3 significant
//! digits) instead of being kept: the percentiles are nearest-rank on it (within 0.1%), the
//! minimum, maximum and mean are exact.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use anyhow::ensure;
use hdrhistogram::Histogram;
use serde::Serialize;

pub use segment::ipc::latency::Transport;
use segment::ipc::latency::{self, PAYLOAD_BYTES};

/// The most measured round trips per transport. The samples are not kept (a
/// [`RoundTrips`] histogram takes the same few hundred KiB at any count), so the limit is
/// one of time: at 5 to 50 us per round trip this many take one to eight minutes per
/// transport, four transports one after the other, and a longer run is a soak, not a
/// latency benchmark.
pub const MAX_ROUND_TRIPS: usize = 10_000_000;

/// Statistics of one transport, in microseconds.
#[derive(Debug, Clone, Serialize)]
pub struct Stats {
    /// Median round trip.
    pub p50_us: f64,
    /// 99th percentile.
    pub p99_us: f64,
    /// 99.9th percentile.
    pub p999_us: f64,
    /// Slowest round trip.
    pub max_us: f64,
    /// Fastest round trip.
    pub min_us: f64,
    /// Mean round trip.
    pub mean_us: f64,
    /// Measured round trips (warm-up excluded).
    pub round_trips: usize,
    /// Warm-up round trips (not in the statistics).
    pub warmup: usize,
}

pub use super::Machine;

/// The benchmark's output.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// Always "latency".
    pub bench: &'static str,
    /// Always 64.
    pub payload_bytes: usize,
    /// Where it ran.
    pub machine: Machine,
    /// Per transport name, the 64-byte segment message.
    pub transports: BTreeMap<&'static str, Stats>,
    /// The payload sweep: per message size and transport (shared-memory loans, Unix
    /// datagrams, TCP), in measurement order.
    pub payloads: Vec<PayloadStats>,
}

/// One transport at one message size.
#[derive(Debug, Clone, Serialize)]
pub struct PayloadStats {
    /// Message size, bytes.
    pub bytes: usize,
    /// The transport's name.
    pub transport: &'static str,
    /// Its round trips.
    #[serde(flatten)]
    pub stats: Stats,
}

/// The message sizes of the payload sweep by default: 64 B to 64 KiB.
pub const PAYLOADS: [usize; 4] = [64, 1024, 16 * 1024, 64 * 1024];

/// Arguments of the hidden `crawler latency-peer` (the echo side).
#[derive(Debug, Clone, clap::Args)]
pub struct PeerArgs {
    /// Which transport.
    #[arg(long)]
    pub transport: Transport,
    /// Run id of the shared-memory services.
    #[arg(long)]
    pub run: String,
    /// Measured round trips.
    #[arg(long)]
    pub round_trips: usize,
    /// Warm-up round trips.
    #[arg(long)]
    pub warmup: usize,
    /// Message size in bytes.
    #[arg(long, default_value_t = PAYLOAD_BYTES)]
    pub payload: usize,
    /// Socket directory (unix_datagram) or host:port (tcp_loopback).
    #[arg(long)]
    pub addr: Option<String>,
}

/// The round trips of one transport: a histogram of nanoseconds (1 ns to an hour, 3
/// significant digits, a few hundred KiB whatever the count) and the exact minimum,
/// maximum and sum.
#[derive(Debug, Clone)]
pub struct RoundTrips {
    histogram: Histogram<u64>,
    min_ns: u64,
    max_ns: u64,
    sum_ns: u128,
}

impl RoundTrips {
    /// Slowest round trip the histogram resolves (slower ones count as this).
    pub const HIGHEST_NS: u64 = 3_600_000_000_000;

    /// An empty record (the histogram's size does not depend on `_round_trips`: the
    /// argument is the count the caller expects).
    pub fn with_capacity(_round_trips: usize) -> Self {
        RoundTrips {
            histogram: Histogram::new_with_bounds(1, Self::HIGHEST_NS, 3)
                .expect("1 ns to an hour at 3 digits is a valid histogram"),
            min_ns: u64::MAX,
            max_ns: 0,
            sum_ns: 0,
        }
    }

    /// Count one round trip of `us` microseconds.
    pub fn push(&mut self, us: f64) {
        let ns = (us * 1e3).round().clamp(1.0, Self::HIGHEST_NS as f64) as u64;
        self.histogram.saturating_record(ns);
        self.min_ns = self.min_ns.min(ns);
        self.max_ns = self.max_ns.max(ns);
        self.sum_ns += u128::from(ns);
    }

    /// Round trips counted.
    pub fn len(&self) -> usize {
        self.histogram.len() as usize
    }

    /// Whether none was counted.
    pub fn is_empty(&self) -> bool {
        self.histogram.is_empty()
    }

    /// Nearest-rank percentile `q` (0 < q <= 1) in microseconds, within 0.1% and never
    /// outside the exact minimum and maximum (NaN when empty).
    pub fn percentile_us(&self, q: f64) -> f64 {
        if self.is_empty() {
            return f64::NAN;
        }
        let ns = self
            .histogram
            .value_at_quantile(q)
            .clamp(self.min_ns, self.max_ns);
        ns as f64 / 1e3
    }
}

/// Statistics of round trips in microseconds.
pub fn stats(samples: &RoundTrips, warmup: usize) -> Stats {
    let n = samples.len();
    let (min, max) = if n == 0 {
        (f64::NAN, f64::NAN)
    } else {
        (samples.min_ns as f64 / 1e3, samples.max_ns as f64 / 1e3)
    };
    Stats {
        p50_us: samples.percentile_us(0.5),
        p99_us: samples.percentile_us(0.99),
        p999_us: samples.percentile_us(0.999),
        max_us: max,
        min_us: min,
        mean_us: samples.sum_ns as f64 / 1e3 / n as f64,
        round_trips: n,
        warmup,
    }
}

/// The machine description.
pub fn machine() -> Machine {
    Machine::here()
}

/// Measure all four transports, `round_trips` measured round trips each after `warmup`
/// warm-up ones, each against a fresh `exe latency-peer` child.
pub fn run(
    exe: &Path,
    round_trips: usize,
    warmup: usize,
    payloads: &[usize],
) -> anyhow::Result<Report> {
    ensure!(round_trips > 0, "round_trips must be positive");
    let mut transports = BTreeMap::new();
    for t in Transport::ALL {
        let mut samples = RoundTrips::with_capacity(round_trips);
        latency::measure(exe, t, round_trips, warmup, &mut |us| samples.push(us))?;
        transports.insert(t.name(), stats(&samples, warmup));
    }
    let mut sweep = Vec::new();
    for &bytes in payloads {
        for t in Transport::PAYLOAD {
            let mut samples = RoundTrips::with_capacity(round_trips);
            latency::measure_payload(exe, t, bytes, round_trips, warmup, &mut |us| {
                samples.push(us)
            })?;
            sweep.push(PayloadStats {
                bytes,
                transport: t.name(),
                stats: stats(&samples, warmup),
            });
        }
    }
    Ok(Report {
        bench: "latency",
        payload_bytes: PAYLOAD_BYTES,
        machine: machine(),
        transports,
        payloads: sweep,
    })
}

/// The payload sweep as one table: p50 and p99 of every transport per message size.
pub fn payload_rows(r: &Report) -> super::Table {
    let mut header = vec!["bytes".to_string()];
    for t in Transport::PAYLOAD {
        header.push(format!("{} p50 / p99 us", t.name()));
    }
    let titles: Vec<&str> = header.iter().map(String::as_str).collect();
    let mut table = super::Table::new(&titles);
    let mut sizes: Vec<usize> = r.payloads.iter().map(|p| p.bytes).collect();
    sizes.dedup();
    for bytes in sizes {
        let mut row = vec![bytes.to_string()];
        for t in Transport::PAYLOAD {
            row.push(
                r.payloads
                    .iter()
                    .find(|p| p.bytes == bytes && p.transport == t.name())
                    .map_or("-".into(), |p| {
                        format!("{:.2} / {:.2}", p.stats.p50_us, p.stats.p99_us)
                    }),
            );
        }
        table.row(row);
    }
    table
}

/// The terminal table of a report.
pub fn table(r: &Report) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{} ({} cores), kernel {}; {}-byte message, round trips",
        r.machine.cpu, r.machine.cores, r.machine.kernel, r.payload_bytes
    );
    let _ = writeln!(
        s,
        "{:>18} {:>8} {:>8} {:>8} {:>9} {:>9} {:>9} {:>7}",
        "transport", "min us", "p50 us", "mean us", "p99 us", "p99.9 us", "max us", "n"
    );
    for t in Transport::ALL {
        let Some(st) = r.transports.get(t.name()) else {
            continue;
        };
        let _ = writeln!(
            s,
            "{:>18} {:>8.2} {:>8.2} {:>8.2} {:>9.2} {:>9.1} {:>9.1} {:>7}",
            t.name(),
            st.min_us,
            st.p50_us,
            st.mean_us,
            st.p99_us,
            st.p999_us,
            st.max_us,
            st.round_trips
        );
    }
    if !r.payloads.is_empty() {
        s += "round trips by message size (shared memory: loaned samples, receivers spin):\n";
        s += &payload_rows(r).text();
    }
    s
}

/// The Markdown table of a report (BENCHMARKS.md).
pub fn markdown(r: &Report) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "### Round-trip latency, 64-byte segment message, two processes\n"
    );
    let _ = writeln!(
        s,
        "| transport | p50 us | p99 us | p99.9 us | max us | round trips |"
    );
    let _ = writeln!(s, "| --- | --- | --- | --- | --- | --- |");
    for (name, t) in &r.transports {
        let _ = writeln!(
            s,
            "| {name} | {:.2} | {:.2} | {:.1} | {:.0} | {} |",
            t.p50_us, t.p99_us, t.p999_us, t.max_us, t.round_trips
        );
    }
    if !r.payloads.is_empty() {
        let _ = writeln!(
            s,
            "\n### Round-trip latency by message size, two processes\n\n(shared memory: each message written into a loaned sample and checked in place by the receiver, receivers spin; Unix datagram and TCP: blocking, every byte copied and checked)\n"
        );
        s += &payload_rows(r).markdown();
    }
    s
}

/// The echo side, `crawler latency-peer`.
pub fn peer(a: PeerArgs) -> anyhow::Result<()> {
    latency::peer(latency::Peer {
        transport: a.transport,
        run: a.run,
        round_trips: a.round_trips,
        warmup: a.warmup,
        addr: a.addr,
        payload: a.payload,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_within_a_thousandth() {
        let mut r = RoundTrips::with_capacity(1000);
        // 1 to 1000 us, in a scrambled order.
        for k in 0..1000u32 {
            r.push(f64::from((k * 617) % 1000 + 1));
        }
        let s = stats(&r, 3);
        assert_eq!((s.round_trips, s.warmup), (1000, 3));
        for (got, want) in [(s.p50_us, 500.0), (s.p99_us, 990.0), (s.p999_us, 999.0)] {
            assert!((got / want - 1.0).abs() <= 1e-3, "{got} vs {want}");
        }
        assert_eq!((s.min_us, s.max_us), (1.0, 1000.0));
        assert!((s.mean_us - 500.5).abs() < 1e-9, "{}", s.mean_us);
        let mut one = RoundTrips::with_capacity(1);
        one.push(7.0);
        assert_eq!(one.percentile_us(0.999), 7.0);
        assert!(stats(&RoundTrips::with_capacity(0), 0).p50_us.is_nan());
    }
}
