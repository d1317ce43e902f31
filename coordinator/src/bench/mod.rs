//! The benchmark suite behind `crawler bench` ([`all`] runs everything).
//!
//! - [`solver`]: the coupled stiff solver on the paper's case (work, time, accuracy).
//! - [`scaling`]: the coupled solver's cost per segment-period as chains grow.
//! - [`lockstep`]: steps per second distributed, in-process and of the bare transport.
//! - [`wave`]: the gait of every bundled chain across coupling gains, coupled and
//!   distributed.
//! - [`latency`]: round-trip latency of iceoryx2 (spin, blocking), Unix datagram and TCP.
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
