//! The linear and the continuous hold of the lockstep scheme against the coupled solver:
//! errors in period, crawl speed and phase lags, and the local solvers' cost, for
//! h = 0.02, 0.01, 0.005 (the README's table).
//!
//!     cargo run --release -p coordinator --example hold_comparison -- topologies/chain4_direct.toml

use coordinator::run::{coupled, lockstep};
use segment::local::Hold;
fn main() {
    for name in std::env::args().skip(1) {
        let base = coordinator::topology::load(std::path::Path::new(&name)).unwrap();
        let r = coupled::simulate(&base, false).record.metrics(None);
        let (p, c) = (r.period.unwrap(), r.crawl_speed.unwrap());
        for h in [0.02, 0.01, 0.005] {
            for hold in [Hold::Linear, Hold::Continuous] {
                let t = base
                    .modify(|t| {
                        t.time.h = h;
                        t.time.hold = hold;
                    })
                    .unwrap();
                let s = std::time::Instant::now();
                let l = lockstep::simulate(&t, false);
                let w = s.elapsed().as_secs_f64();
                let m = l.record.metrics(None);
                let lag = |m: &coordinator::analysis::Metrics| {
                    m.phase_lags
                        .iter()
                        .map(|x| x.unwrap_or(f64::NAN))
                        .collect::<Vec<_>>()
                };
                let le: f64 = lag(&m)
                    .iter()
                    .zip(lag(&r))
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                println!("{name} h {h} {hold:?}: period err {:.2e} crawl err {:.2e} lag err {:.1e} steps {} rejected {} ({:.0}%) wall {:.2}s",
                    (m.period.unwrap() / p - 1.0).abs(), (m.crawl_speed.unwrap() / c - 1.0).abs(), le,
                    l.stats.steps, l.stats.rejected, 100.0 * l.stats.rejected as f64 / (l.stats.steps + l.stats.rejected) as f64, w);
            }
        }
    }
}
