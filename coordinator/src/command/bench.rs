//! `crawler bench solver|scaling|lockstep|wave|latency|soak|all [--json]`: benchmarks.
//!
//! Every value of the command line is checked before anything runs (chain sizes, end
//! time, gains, round trips, soak steps, the output directory, the topologies of `wave`
//! and `all`): a bad one is a configuration error (exit code 2) naming the flag.

use std::path::PathBuf;

use super::{check_out_dir, config, CommandError};
use crate::bench;
use crate::topology::{self, MAX_SEGMENTS};

/// The most measured round trips per transport of `latency` (the samples are kept in
/// memory: 80 MB at this limit).
pub const MAX_ROUND_TRIPS: usize = 10_000_000;

/// Which benchmark.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Kind {
    /// The coupled stiff solver on the paper's case over t in [0, 100].
    Solver,
    /// The coupled solver's cost per segment-period for N = 1, 4, 16, 64, 256.
    Scaling,
    /// Lockstep steps per second: distributed, in-process, and the bare iceoryx2 baseline.
    Lockstep,
    /// The gait of every bundled chain across coupling gains, coupled and distributed.
    Wave,
    /// Every benchmark; writes BENCHMARKS.md-style tables and JSON into --out.
    All,
    /// Round-trip latency of a 64-byte message to a child process: iceoryx2 busy-poll,
    /// iceoryx2 blocking, Unix datagram, TCP loopback.
    Latency,
    /// A long distributed chain of 8 (1e6 steps by default) with RSS, open files and
    /// shared memory of every process sampled from outside.
    Soak,
}

/// Arguments of `crawler bench`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Which benchmark.
    #[arg(value_enum)]
    kind: Kind,
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
    /// Topology whose segment-1 parameters, initial voltage and tolerances are used
    /// (default: the paper's Fig. 2 case at rtol 1e-6, atol 1e-9).
    #[arg(long)]
    topology: Option<PathBuf>,
    /// Also sweep the tolerances of both Rosenbrock methods (work-precision table).
    #[arg(long)]
    sweep: bool,
    /// Chain sizes, each 1 to 4096 (default 1,4,16,64,256 for `scaling`, 1,2,4,8,16 for
    /// `lockstep`).
    #[arg(long, value_delimiter = ',')]
    sizes: Option<Vec<usize>>,
    /// Neighbour strain gain of the `wave` family of `scaling`.
    #[arg(long, default_value_t = 20000.0, allow_negative_numbers = true)]
    gain: f64,
    /// Integrated time, positive and at least the step h = 0.01 (default 100 for
    /// `scaling`, 20 for `lockstep`, the topologies' own for `wave`).
    #[arg(long)]
    t_end: Option<f64>,
    /// Chain sizes for `solver` (e.g. 8,64).
    #[arg(long, value_delimiter = ',')]
    chains: Vec<usize>,
    /// Gain factors for `wave`.
    #[arg(long, value_delimiter = ',', default_values_t = [0.8, 1.0, 1.2])]
    gains: Vec<f64>,
    /// Directory of the topologies for `wave`.
    #[arg(long, default_value = "topologies")]
    topologies: PathBuf,
    /// Only the coupled measurement in `wave` (no processes).
    #[arg(long)]
    coupled_only: bool,
    /// Output directory of `all`.
    #[arg(long, default_value = "out/bench")]
    out: PathBuf,
    /// Short runs (CI smoke mode) for `all`.
    #[arg(long)]
    smoke: bool,
    /// Measured round trips per transport of `latency`, 1 to 10000000 (default 20000; a
    /// tenth as many warm-up round trips come first).
    #[arg(long)]
    round_trips: Option<usize>,
    /// Communication steps of `soak`.
    #[arg(long, default_value_t = bench::soak::DEFAULT_STEPS)]
    steps: u64,
    /// Milliseconds between the samples of `soak`.
    #[arg(long, default_value_t = 1000)]
    sample_ms: u64,
}

/// A configuration error naming the flag.
fn bad(flag: &str, message: String) -> CommandError {
    config(anyhow::anyhow!("{flag}: {message}"))
}

impl Args {
    /// The checks of every flag's own domain (whatever the kind: a bad value is an error
    /// even where it would be ignored).
    fn check(&self) -> Result<(), CommandError> {
        for (flag, sizes) in [
            ("--sizes", self.sizes.as_deref().unwrap_or_default()),
            ("--chains", &self.chains[..]),
        ] {
            if let Some(n) = sizes.iter().find(|n| !(1..=MAX_SEGMENTS).contains(n)) {
                return Err(bad(
                    flag,
                    format!("a chain has 1 to {MAX_SEGMENTS} segments, found {n}"),
                ));
            }
        }
        let most = segment::ipc::link::MAX_RUN_SEGMENTS;
        if self.kind == Kind::Lockstep {
            if let Some(n) = self.sizes.iter().flatten().find(|&&n| n > most) {
                return Err(bad(
                    "--sizes",
                    format!("`bench lockstep` starts at most {most} segment processes, found {n}"),
                ));
            }
        }
        if let Some(t) = self.t_end {
            if !(t.is_finite() && t > 0.0) {
                return Err(bad(
                    "--t-end",
                    format!("must be a positive finite number, found {t}"),
                ));
            }
        }
        if !self.gain.is_finite() {
            return Err(bad(
                "--gain",
                format!("must be a finite number, found {}", self.gain),
            ));
        }
        if let Some(g) = self.gains.iter().find(|g| !g.is_finite()) {
            return Err(bad(
                "--gains",
                format!("every factor must be a finite number, found {g}"),
            ));
        }
        for (flag, n) in [("--steps", self.steps), ("--sample-ms", self.sample_ms)] {
            if n == 0 {
                return Err(bad(flag, "must be at least 1, found 0".into()));
            }
        }
        if let Some(n) = self.round_trips {
            if !(1..=MAX_ROUND_TRIPS).contains(&n) {
                return Err(bad(
                    "--round-trips",
                    format!("must be in 1..={MAX_ROUND_TRIPS}, found {n}"),
                ));
            }
        }
        Ok(())
    }
}

/// Every chain `bench kind` would build (`gain`: its neighbour gain) must be a valid
/// topology: `--t-end` at least the step h, a gain that does not overflow.
fn check_chains(kind: &str, sizes: &[usize], gain: f64, t_end: f64) -> Result<(), CommandError> {
    for &n in sizes {
        let problems = bench::scaling::chain(n, Some(gain), t_end).problems();
        if !problems.is_empty() {
            return Err(config(anyhow::anyhow!(
                "bench {kind}: the {n}-segment chain over --t-end {t_end} is not a valid \
                 topology: {}",
                problems.join("; ")
            )));
        }
    }
    Ok(())
}

/// Run and print.
pub fn run(args: Args) -> Result<(), CommandError> {
    args.check()?;
    match args.kind {
        Kind::Solver => {
            let (params, v0, rtol, atol, method) = match &args.topology {
                Some(p) => {
                    let t = topology::load(p).map_err(config)?;
                    (
                        t.params()[0],
                        t.v0()[0],
                        t.solver().rtol,
                        t.solver().atol,
                        t.solver().method.tableau(),
                    )
                }
                None => (
                    segment::model::Params::PAPER_FIG2,
                    2.0,
                    1e-6,
                    1e-9,
                    &segment::solver::RODAS4,
                ),
            };
            let mut r =
                bench::solver::run(&params, v0, method, rtol, atol, args.sweep).map_err(|e| {
                    let what = args
                        .topology
                        .as_ref()
                        .map_or("the paper case".to_string(), |p| {
                            format!("segment 1 of {}", p.display())
                        });
                    super::failed(e.context(format!("bench solver: {what}")))
                })?;
            r.chains = bench::solver::chains(&args.chains);
            if args.json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&r).expect("plain data serialises")
                );
            } else {
                println!("{}", r.problem);
                let head = format!(
                    "{:>8} {:>8} {:>8} {:>11} {:>7} {:>6} {:>8} {:>10}",
                    "method", "rtol", "atol", "median ms", "steps", "rej", "rhs", "max err"
                );
                println!("{head}");
                for p in std::iter::once(&r.main).chain(&r.work_precision) {
                    println!(
                        "{:>8} {:>8.0e} {:>8.0e} {:>11.4} {:>7} {:>6} {:>8} {:>10.2e}",
                        p.method,
                        p.rtol,
                        p.atol,
                        p.median_seconds * 1e3,
                        p.steps,
                        p.rejected,
                        p.rhs_evals,
                        p.max_state_error
                    );
                }
                println!(
                    "reference: {} rtol {:e} atol {:e}, {} steps",
                    r.reference.method, r.reference.rtol, r.reference.atol, r.reference.steps
                );
            }
            Ok(())
        }
        Kind::Scaling => {
            let sizes = args
                .sizes
                .clone()
                .unwrap_or_else(|| vec![1, 4, 16, 64, 256]);
            let t_end = args.t_end.unwrap_or(100.0);
            check_chains("scaling", &sizes, args.gain, t_end)?;
            let points = bench::scaling::run(&sizes, args.gain, t_end);
            if args.json {
                let v = serde_json::json!({ "bench": "scaling", "points": points });
                println!(
                    "{}",
                    serde_json::to_string_pretty(&v).expect("plain data serialises")
                );
            } else {
                println!(
                    "{:>13} {:>5} {:>9} {:>9} {:>8} {:>12} {:>10} {:>9}  linear solver",
                    "family",
                    "N",
                    "wall s",
                    "steps",
                    "seg-per",
                    "us/seg-per",
                    "steps/s-p",
                    "us/step"
                );
                for p in &points {
                    println!(
                        "{:>13} {:>5} {:>9.3} {:>9} {:>8} {:>12.1} {:>10.1} {:>9.2}  {}",
                        p.family,
                        p.segments,
                        p.wall_seconds,
                        p.steps,
                        p.segment_periods,
                        p.us_per_segment_period,
                        p.steps_per_segment_period,
                        p.us_per_step,
                        p.linear_solver
                    );
                }
            }
            Ok(())
        }
        Kind::Wave => {
            let chains = bench::wave::bundled_chains(&args.topologies).map_err(config)?;
            bench::wave::check(&chains, &args.gains, args.t_end).map_err(|e| {
                config(
                    e.context("bench wave: a --gains factor or --t-end gives an invalid topology"),
                )
            })?;
            let exe = std::env::current_exe().map_err(|e| super::failed(anyhow::Error::new(e)))?;
            let exe = (!args.coupled_only).then_some(exe.as_path());
            let points =
                bench::wave::run(&chains, &args.gains, args.t_end, exe).map_err(super::failed)?;
            if args.json {
                let v = serde_json::json!({ "bench": "wave", "points": points });
                println!(
                    "{}",
                    serde_json::to_string_pretty(&v).expect("plain data serialises")
                );
            } else {
                for p in &points {
                    println!(
                        "{:<20} x{:<4} coupled: period {:?} crawl {:?} wave {:?} ({:.2} s){}",
                        p.topology,
                        p.gain_scale,
                        p.coupled.period,
                        p.coupled.crawl_speed,
                        p.coupled.wave_speed,
                        p.coupled.wall_seconds,
                        p.distributed.as_ref().map_or(String::new(), |d| format!(
                            "; distributed: period {:?} ({:.2} s)",
                            d.period, d.wall_seconds
                        ))
                    );
                }
            }
            Ok(())
        }
        Kind::All => {
            check_out_dir("--out", &args.out)?;
            let chains = bench::wave::bundled_chains(&args.topologies).map_err(config)?;
            let exe = std::env::current_exe().map_err(|e| super::failed(anyhow::Error::new(e)))?;
            let r = bench::all::run(&exe, &chains, args.smoke).map_err(super::failed)?;
            let md = bench::all::markdown(&r);
            std::fs::create_dir_all(&args.out)
                .and_then(|_| {
                    std::fs::write(
                        args.out.join("bench.json"),
                        serde_json::to_string_pretty(&r).expect("plain data serialises"),
                    )
                })
                .and_then(|_| std::fs::write(args.out.join("BENCHMARKS.md"), &md))
                .map_err(|e| super::failed(anyhow::Error::new(e)))?;
            if args.json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&r).expect("plain data serialises")
                );
            } else {
                print!("{md}");
                println!("wrote {}/{{bench.json,BENCHMARKS.md}}", args.out.display());
            }
            Ok(())
        }
        Kind::Lockstep => {
            let exe = std::env::current_exe().map_err(|e| super::failed(anyhow::Error::new(e)))?;
            let sizes = args.sizes.clone().unwrap_or_else(|| vec![1, 2, 4, 8, 16]);
            let t_end = args.t_end.unwrap_or(20.0);
            check_chains("lockstep", &sizes, 20000.0, t_end)?;
            let points = bench::lockstep::run(&exe, &sizes, t_end).map_err(super::failed)?;
            if args.json {
                let v = serde_json::json!({ "bench": "lockstep", "points": points });
                println!(
                    "{}",
                    serde_json::to_string_pretty(&v).expect("plain data serialises")
                );
            } else {
                println!(
                    "{:>4} {:>7} {:>10} {:>14} {:>14} {:>14} {:>8} {:>22}",
                    "N",
                    "steps",
                    "waits",
                    "distributed/s",
                    "in-process/s",
                    "bare ipc/s",
                    "d/bare",
                    "neighbour p50/p99 us"
                );
                for p in &points {
                    println!(
                        "{:>4} {:>7} {:>10} {:>14.0} {:>14.0} {:>14.0} {:>8.2} {:>22}",
                        p.segments,
                        p.steps,
                        p.wait_strategy,
                        p.distributed_steps_per_s,
                        p.in_process_steps_per_s,
                        p.bare_ipc_steps_per_s,
                        p.distributed_over_bare,
                        bench::lockstep::latency_cell(p)
                    );
                }
            }
            Ok(())
        }
        Kind::Latency => {
            let exe = std::env::current_exe().map_err(|e| super::failed(anyhow::Error::new(e)))?;
            let round_trips = args.round_trips.unwrap_or(20_000);
            let r =
                bench::latency::run(&exe, round_trips, round_trips / 10).map_err(super::failed)?;
            if args.json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&r).expect("plain data serialises")
                );
            } else {
                println!(
                    "{} ({} cores), kernel {}; {}-byte message, round trips",
                    r.machine.cpu, r.machine.cores, r.machine.kernel, r.payload_bytes
                );
                println!(
                    "{:>18} {:>8} {:>8} {:>8} {:>9} {:>9} {:>9} {:>7}",
                    "transport", "min us", "p50 us", "mean us", "p99 us", "p99.9 us", "max us", "n"
                );
                for t in bench::latency::Transport::ALL {
                    let s = &r.transports[t.name()];
                    println!(
                        "{:>18} {:>8.2} {:>8.2} {:>8.2} {:>9.2} {:>9.1} {:>9.1} {:>7}",
                        t.name(),
                        s.min_us,
                        s.p50_us,
                        s.mean_us,
                        s.p99_us,
                        s.p999_us,
                        s.max_us,
                        s.round_trips
                    );
                }
            }
            Ok(())
        }
        Kind::Soak => {
            let exe = std::env::current_exe().map_err(|e| super::failed(anyhow::Error::new(e)))?;
            let r = bench::soak::run(&exe, args.steps, args.sample_ms).map_err(super::failed)?;
            if args.json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&r).expect("plain data serialises")
                );
            } else {
                print!("{}", bench::soak::table(&r));
            }
            Ok(())
        }
    }
}
