//! Throughput of the bare neighbour lockstep: steps per second for lines of 2, 4 and 8
//! participants with both wait strategies, as threads of one process
//! (`baseline::run_line_in_threads`, over `ipc::Service` and, for comparison,
//! `local::Service`) and as real processes (this test binary re-entered through the ignored
//! `measure_child` test). Prints, never asserts: speed belongs in benchmarks. Run with
//! `cargo test --release -p segment --test ipc_measure -- --ignored --nocapture --test-threads 1`.
#![cfg(feature = "ipc")]

use std::process::{Command, Stdio};
use std::time::Duration;

use iceoryx2::prelude::*;
use iceoryx2::service::Service;
use segment::ipc::baseline::{line_participant, run_line_in_threads};
use segment::ipc::housekeeping as link;
use segment::ipc::names::RunId;
use segment::ipc::WaitStrategy;

/// Aim for about this long per measurement.
const TARGET: Duration = Duration::from_secs(2);
/// Repetitions per configuration; the median is reported.
const REPEAT: usize = 3;

const PARTICIPANTS: [u32; 3] = [2, 4, 8];
const STRATEGIES: [WaitStrategy; 2] = [WaitStrategy::BusyPoll, WaitStrategy::Blocking];

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// A short probe sizes each run to about `TARGET`; returns (steps, median steps/s).
fn measure(run: impl Fn(u64) -> f64) -> (u64, f64) {
    let probe = run(100);
    let steps = ((probe * TARGET.as_secs_f64()) as u64).clamp(100, 1_000_000);
    (steps, median((0..REPEAT).map(|_| run(steps)).collect()))
}

fn chosen(processes: u32, strategy: WaitStrategy) -> &'static str {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    if WaitStrategy::choose(processes as usize, cores) == strategy {
        "yes"
    } else {
        "no"
    }
}

fn threads<S: Service + 'static>(processes: u32, strategy: WaitStrategy, steps: u64) -> f64 {
    run_line_in_threads::<S>(processes, steps, strategy).unwrap()
}

#[test]
#[ignore = "measurement; run explicitly in release mode"]
fn line_throughput_threads() {
    println!(
        "| transport | participants | strategy | chosen | steps | steps/s (median of {REPEAT}) |"
    );
    println!("| --- | --- | --- | --- | --- | --- |");
    for processes in PARTICIPANTS {
        for strategy in STRATEGIES {
            let c = chosen(processes, strategy);
            let (steps, rate) = measure(|n| threads::<ipc::Service>(processes, strategy, n));
            println!("| ipc, threads | {processes} | {strategy} | {c} | {steps} | {rate:.0} |");
            let (steps, rate) = measure(|n| threads::<local::Service>(processes, strategy, n));
            println!("| local, threads | {processes} | {strategy} | {c} | {steps} | {rate:.0} |");
        }
    }
}

const RUN: &str = "CRAWLER_IPC_MEASURE_RUN";
const ID: &str = "CRAWLER_IPC_MEASURE_ID";
const PROCESSES: &str = "CRAWLER_IPC_MEASURE_PROCESSES";
const STEPS: &str = "CRAWLER_IPC_MEASURE_STEPS";
const STRATEGY: &str = "CRAWLER_IPC_MEASURE_STRATEGY";

/// Child process: one participant; prints `ELAPSED <seconds>`.
#[test]
#[ignore = "entry point of the child processes of line_throughput_processes"]
fn measure_child() {
    let Ok(run) = std::env::var(RUN) else {
        return;
    };
    let env = |k: &str| std::env::var(k).unwrap();
    let strategy = match env(STRATEGY).as_str() {
        "busy-poll" => WaitStrategy::BusyPoll,
        _ => WaitStrategy::Blocking,
    };
    let elapsed = line_participant::<ipc::Service>(
        &RunId::new(&run).unwrap(),
        env(ID).parse().unwrap(),
        env(PROCESSES).parse().unwrap(),
        env(STEPS).parse().unwrap(),
        strategy,
    )
    .unwrap();
    println!("ELAPSED {}", elapsed.as_secs_f64());
}

fn in_processes(processes: u32, strategy: WaitStrategy, steps: u64) -> f64 {
    let run = RunId::unique();
    let children: Vec<_> = (0..processes)
        .map(|id| {
            Command::new(std::env::current_exe().unwrap())
                .args(["measure_child", "--exact", "--ignored", "--nocapture"])
                .env(RUN, run.to_string())
                .env(ID, id.to_string())
                .env(PROCESSES, processes.to_string())
                .env(STEPS, steps.to_string())
                .env(STRATEGY, strategy.to_string())
                .stdout(Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    let mut slowest = 0.0f64;
    for child in children {
        let out = child.wait_with_output().unwrap();
        assert!(out.status.success(), "{out:?}");
        let text = String::from_utf8_lossy(&out.stdout);
        // The harness prints "test measure_child ... " on the same line.
        let secs: f64 = text
            .split("ELAPSED ")
            .nth(1)
            .and_then(|rest| rest.split_whitespace().next())
            .unwrap_or_else(|| panic!("no ELAPSED in {text:?}"))
            .parse()
            .unwrap();
        slowest = slowest.max(secs);
    }
    link::cleanup::<ipc::Service>(&run).unwrap();
    steps as f64 / slowest
}

#[test]
#[ignore = "measurement; run explicitly in release mode"]
fn line_throughput_processes() {
    println!(
        "| transport | participants | strategy | chosen | steps | steps/s (median of {REPEAT}) |"
    );
    println!("| --- | --- | --- | --- | --- | --- |");
    for processes in PARTICIPANTS {
        for strategy in STRATEGIES {
            let c = chosen(processes, strategy);
            let (steps, rate) = measure(|n| in_processes(processes, strategy, n));
            println!("| ipc, processes | {processes} | {strategy} | {c} | {steps} | {rate:.0} |");
        }
    }
}
