//! The shared-memory link: neighbour lockstep, bounded waits, isolation of runs, cleanup.
//!
//! Each test body is generic over the iceoryx2 service type and runs over `local::Service`
//! (threads of one process) and `ipc::Service` (shared memory, as between processes); the
//! last tests spawn real child processes (this test binary, re-entered through the ignored
//! `child_entry` test). Every test uses its own run id, so the tests run in parallel; every
//! wait is bounded; no test asserts a maximum run time.
#![cfg(feature = "ipc")]

use std::io::Read;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use iceoryx2::service::Service;
use segment::exchange::{ExchangeError, Stepped, LIVENESS_PERIOD};
use segment::ipc::baseline::{line_neighbours, line_participant, run_line_in_threads};
use segment::ipc::housekeeping as link;
use segment::ipc::names::{Kind, RunId};
use segment::ipc::{LinkCreateError, LinkError, Outbox, Peers, WaitStrategy};

/// Generous bound for one step (the machine may stall, docs/transport.md pitfall 8).
const STEP: Duration = Duration::from_secs(20);
/// Generous bound for connecting.
const CONNECT: Duration = Duration::from_secs(20);

/// Removes a run's files when the test ends, also when it fails (`link::cleanup` is
/// idempotent, so tests that clean up and check explicitly stay unaffected).
struct CleanupOnDrop(RunId);

impl Drop for CleanupOnDrop {
    fn drop(&mut self) {
        let _ = link::cleanup::<ipc::Service>(&self.0);
    }
}

/// A test message: `value` is a function of (sender, step, tag), so a receiver can check
/// that it got exactly the message it waited for, from the run it belongs to.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
struct Probe {
    step: u64,
    from: u32,
    tag: u32,
    value: f64,
}

impl Probe {
    fn new(from: u32, step: u64, tag: u32) -> Self {
        Self {
            step,
            from,
            tag,
            value: Self::payload(from, step, tag),
        }
    }

    fn payload(from: u32, step: u64, tag: u32) -> f64 {
        f64::from(from) * 1e6 + step as f64 + f64::from(tag) * 0.25
    }
}

impl Stepped for Probe {
    fn step(&self) -> u64 {
        self.step
    }
}

/// One participant of a line: exchanges `steps` steps with its neighbours and checks every
/// message. Returns the number of messages received.
fn participant<S: Service>(
    run: &RunId,
    id: u32,
    processes: u32,
    steps: u64,
    strategy: WaitStrategy,
    tag: u32,
) -> Result<usize, String> {
    let sources = line_neighbours(id, processes);
    let node = link::node::<S>(run, &format!("seg-{id}")).map_err(|e| e.to_string())?;
    let mut peers = Peers::<S, Probe>::create(&node, run, Kind::Boundary, id, &sources)
        .map_err(|e| e.to_string())?;
    let outbox = Outbox::<S, Probe>::create(&node, run, Kind::Boundary, id, &sources)
        .map_err(|e| e.to_string())?;
    outbox
        .wait_for_subscribers(sources.len(), CONNECT)
        .map_err(|e| e.to_string())?;
    peers
        .wait_for_publishers(CONNECT)
        .map_err(|e| e.to_string())?;
    // Exactly the subscribers of this run: nothing of another run with the same ids.
    if outbox.subscribers() != sources.len() {
        return Err(format!(
            "segment {id}: {} subscribers, expected {}",
            outbox.subscribers(),
            sources.len()
        ));
    }
    let mut received = 0;
    for k in 0..steps {
        outbox
            .publish(&Probe::new(id, k, tag))
            .map_err(|e| e.to_string())?;
        let got = peers
            .recv_step(k, STEP, strategy)
            .map_err(|e| e.to_string())?;
        if got.len() != sources.len() {
            return Err(format!("segment {id} step {k}: {} messages", got.len()));
        }
        for (message, &from) in got.iter().zip(&sources) {
            let expected = Probe::new(from, k, tag);
            if *message != expected {
                return Err(format!(
                    "segment {id} step {k}: expected {expected:?}, got {message:?}"
                ));
            }
        }
        received += got.len();
    }
    Ok(received)
}

/// Runs a line of `processes` participants as threads; returns each one's message count.
fn line_in_threads<S: Service + 'static>(
    run: &RunId,
    processes: u32,
    steps: u64,
    strategy: WaitStrategy,
    tag: u32,
) -> Vec<Result<usize, String>> {
    let handles: Vec<_> = (0..processes)
        .map(|id| {
            let run = run.clone();
            std::thread::spawn(move || participant::<S>(&run, id, processes, steps, strategy, tag))
        })
        .collect();
    handles
        .into_iter()
        .map(|h| h.join().unwrap_or_else(|_| Err("thread panicked".into())))
        .collect()
}

fn lockstep_line_of_three<S: Service + 'static>(strategy: WaitStrategy) {
    let run = RunId::unique();
    let _cleanup = CleanupOnDrop(run.clone());
    let steps = 2000;
    let counts = line_in_threads::<S>(&run, 3, steps, strategy, 7);
    let expected: Vec<Result<usize, String>> = vec![
        Ok(steps as usize),
        Ok(2 * steps as usize),
        Ok(steps as usize),
    ];
    assert_eq!(counts, expected, "run {run}, {strategy}");
    link::cleanup::<S>(&run).unwrap();
    assert_eq!(link::leftovers(&run), Vec::<std::path::PathBuf>::new());
}

#[test]
fn lockstep_local_blocking() {
    lockstep_line_of_three::<local::Service>(WaitStrategy::Blocking);
}

#[test]
fn lockstep_local_busy_poll() {
    lockstep_line_of_three::<local::Service>(WaitStrategy::BusyPoll);
}

#[test]
fn lockstep_ipc_blocking() {
    lockstep_line_of_three::<ipc::Service>(WaitStrategy::Blocking);
}

#[test]
fn lockstep_ipc_busy_poll() {
    lockstep_line_of_three::<ipc::Service>(WaitStrategy::BusyPoll);
}

#[test]
fn baseline_line_runs_in_threads() {
    for strategy in [WaitStrategy::Blocking, WaitStrategy::BusyPoll] {
        let rate = run_line_in_threads::<local::Service>(3, 500, strategy).unwrap();
        assert!(rate > 0.0);
        let rate = run_line_in_threads::<ipc::Service>(2, 500, strategy).unwrap();
        assert!(rate > 0.0);
    }
}

/// A receiver whose source exists but never publishes gets `Timeout` naming that source,
/// after at least its deadline (and after at least one liveness check found nobody dead).
fn silent_peer_times_out<S: Service>(strategy: WaitStrategy) {
    let run = RunId::unique();
    let _cleanup = CleanupOnDrop(run.clone());
    {
        let node0 = link::node::<S>(&run, "seg-0").unwrap();
        let node1 = link::node::<S>(&run, "seg-1").unwrap();
        let mut peers = Peers::<S, Probe>::create(&node0, &run, Kind::Boundary, 0, &[1]).unwrap();
        let _silent = Outbox::<S, Probe>::create(&node1, &run, Kind::Boundary, 1, &[0]).unwrap();
        peers.wait_for_publishers(CONNECT).unwrap();
        let deadline = LIVENESS_PERIOD + Duration::from_millis(100);
        match peers.recv_step(0, deadline, strategy) {
            Err(LinkError::Exchange(ExchangeError::Timeout {
                segment,
                step,
                waited_for,
                waited,
            })) => {
                assert_eq!((segment, step, waited_for), (0, 0, vec![1]));
                assert!(waited >= deadline, "{waited:?} < {deadline:?}");
            }
            other => panic!("expected a timeout, got {other:?}"),
        }
    }
    link::cleanup::<S>(&run).unwrap();
}

#[test]
fn silent_peer_times_out_local() {
    silent_peer_times_out::<local::Service>(WaitStrategy::Blocking);
    silent_peer_times_out::<local::Service>(WaitStrategy::BusyPoll);
}

#[test]
fn silent_peer_times_out_ipc() {
    silent_peer_times_out::<ipc::Service>(WaitStrategy::Blocking);
    silent_peer_times_out::<ipc::Service>(WaitStrategy::BusyPoll);
}

/// A source that leaves (drops its ports) while its message is awaited is reported as
/// `PeerGone` at the first liveness check, not at the deadline.
fn departed_peer_is_gone<S: Service>() {
    let run = RunId::unique();
    let _cleanup = CleanupOnDrop(run.clone());
    {
        let node0 = link::node::<S>(&run, "seg-0").unwrap();
        let mut peers = Peers::<S, Probe>::create(&node0, &run, Kind::Boundary, 0, &[1]).unwrap();
        {
            let node1 = link::node::<S>(&run, "seg-1").unwrap();
            let outbox = Outbox::<S, Probe>::create(&node1, &run, Kind::Boundary, 1, &[0]).unwrap();
            peers.wait_for_publishers(CONNECT).unwrap();
            outbox.publish(&Probe::new(1, 0, 0)).unwrap();
        }
        // The message sent before leaving is still delivered.
        let got = peers.recv_step(0, STEP, WaitStrategy::Blocking).unwrap();
        assert_eq!(got, [Probe::new(1, 0, 0)]);
        match peers.recv_step(1, Duration::from_secs(30), WaitStrategy::Blocking) {
            Err(LinkError::Exchange(ExchangeError::PeerGone {
                segment: 0,
                step: 1,
                sources,
            })) => assert_eq!(sources, [1]),
            other => panic!("expected PeerGone, got {other:?}"),
        }
    }
    link::cleanup::<S>(&run).unwrap();
}

#[test]
fn departed_peer_is_gone_local() {
    departed_peer_is_gone::<local::Service>();
}

#[test]
fn departed_peer_is_gone_ipc() {
    departed_peer_is_gone::<ipc::Service>();
}

/// Messages of older steps are dropped; a newer step while the awaited one is missing is
/// `StepSkipped` and is kept for the next call.
fn old_steps_dropped_newer_kept<S: Service>() {
    let run = RunId::unique();
    let _cleanup = CleanupOnDrop(run.clone());
    {
        let node0 = link::node::<S>(&run, "seg-0").unwrap();
        let node1 = link::node::<S>(&run, "seg-1").unwrap();
        let mut peers = Peers::<S, Probe>::create(&node0, &run, Kind::Boundary, 0, &[1]).unwrap();
        let outbox = Outbox::<S, Probe>::create(&node1, &run, Kind::Boundary, 1, &[0]).unwrap();
        outbox.wait_for_subscribers(1, CONNECT).unwrap();
        for k in [0, 1, 2, 4] {
            outbox.publish(&Probe::new(1, k, 0)).unwrap();
        }
        let got = peers.recv_step(2, STEP, WaitStrategy::Blocking).unwrap();
        assert_eq!(got, [Probe::new(1, 2, 0)]);
        match peers.recv_step(3, STEP, WaitStrategy::Blocking) {
            Err(LinkError::Exchange(ExchangeError::StepSkipped {
                segment: 0,
                source_segment: 1,
                step: 3,
                found: 4,
            })) => {}
            other => panic!("expected StepSkipped, got {other:?}"),
        }
        let got = peers.recv_step(4, STEP, WaitStrategy::Blocking).unwrap();
        assert_eq!(got, [Probe::new(1, 4, 0)]);
    }
    link::cleanup::<S>(&run).unwrap();
}

#[test]
fn old_steps_dropped_newer_kept_local() {
    old_steps_dropped_newer_kept::<local::Service>();
}

#[test]
fn old_steps_dropped_newer_kept_ipc() {
    old_steps_dropped_newer_kept::<ipc::Service>();
}

/// Two runs with different run ids and the same segment ids, concurrently: each sees only
/// its own messages (the tag differs per run) and its own subscribers.
fn runs_are_isolated<S: Service + 'static>() {
    let (a, b) = (RunId::unique(), RunId::unique());
    let _cleanup = (CleanupOnDrop(a.clone()), CleanupOnDrop(b.clone()));
    let steps = 300;
    let run_a = {
        let a = a.clone();
        std::thread::spawn(move || line_in_threads::<S>(&a, 2, steps, WaitStrategy::Blocking, 1))
    };
    let counts_b = line_in_threads::<S>(&b, 2, steps, WaitStrategy::Blocking, 2);
    let counts_a = run_a.join().unwrap();
    let expected: Vec<Result<usize, String>> = vec![Ok(steps as usize); 2];
    assert_eq!(counts_a, expected, "run {a}");
    assert_eq!(counts_b, expected, "run {b}");
    link::cleanup::<S>(&a).unwrap();
    link::cleanup::<S>(&b).unwrap();
}

#[test]
fn runs_are_isolated_local() {
    runs_are_isolated::<local::Service>();
}

#[test]
fn runs_are_isolated_ipc() {
    runs_are_isolated::<ipc::Service>();
}

/// After all ports and nodes of a run are dropped, exactly one file of the run is left: the
/// 16-byte `*.global_mgmt` segment in /dev/shm (docs/transport.md pitfall 5); `cleanup`
/// removes it. While the run is alive its files are found by `leftovers`.
#[test]
fn after_a_run_no_shared_memory_file_is_left() {
    let run = RunId::unique();
    let _cleanup = CleanupOnDrop(run.clone());
    assert!(link::leftovers(&run).is_empty());
    {
        let node0 = link::node::<ipc::Service>(&run, "seg-0").unwrap();
        let node1 = link::node::<ipc::Service>(&run, "seg-1").unwrap();
        let mut peers0 =
            Peers::<ipc::Service, Probe>::create(&node0, &run, Kind::Boundary, 0, &[1]).unwrap();
        let mut peers1 =
            Peers::<ipc::Service, Probe>::create(&node1, &run, Kind::Boundary, 1, &[0]).unwrap();
        let out0 =
            Outbox::<ipc::Service, Probe>::create(&node0, &run, Kind::Boundary, 0, &[1]).unwrap();
        let out1 =
            Outbox::<ipc::Service, Probe>::create(&node1, &run, Kind::Boundary, 1, &[0]).unwrap();
        for k in 0..10 {
            out0.publish(&Probe::new(0, k, 0)).unwrap();
            out1.publish(&Probe::new(1, k, 0)).unwrap();
            assert_eq!(
                peers0.recv_step(k, STEP, WaitStrategy::Blocking).unwrap(),
                [Probe::new(1, k, 0)]
            );
            assert_eq!(
                peers1.recv_step(k, STEP, WaitStrategy::Blocking).unwrap(),
                [Probe::new(0, k, 0)]
            );
        }
        let alive = link::leftovers(&run);
        assert!(
            alive
                .iter()
                .any(|p| p.starts_with("/dev/shm") && p.extension().is_some_and(|e| e == "data")),
            "a live run has data segments in /dev/shm: {alive:?}"
        );
        assert!(
            alive.iter().any(|p| p.starts_with("/tmp/iceoryx2")),
            "a live run has static files under /tmp/iceoryx2: {alive:?}"
        );
    }
    let left = link::leftovers(&run);
    assert_eq!(left.len(), 1, "{left:?}");
    assert!(left[0].starts_with("/dev/shm"), "{left:?}");
    assert_eq!(left[0].extension().unwrap(), "global_mgmt", "{left:?}");
    assert_eq!(link::cleanup::<ipc::Service>(&run).unwrap(), left);
    assert!(link::leftovers(&run).is_empty());
}

/// `local::Service` puts nothing on disk.
#[test]
fn local_service_leaves_no_files() {
    let run = RunId::unique();
    let _cleanup = CleanupOnDrop(run.clone());
    let node = link::node::<local::Service>(&run, "seg-0").unwrap();
    let _out = Outbox::<local::Service, Probe>::create(&node, &run, Kind::Boundary, 0, &[1]);
    assert!(link::leftovers(&run).is_empty());
}

#[test]
fn wake_is_not_a_data_kind() {
    let run = RunId::unique();
    let _cleanup = CleanupOnDrop(run.clone());
    let node = link::node::<local::Service>(&run, "seg-0").unwrap();
    assert!(matches!(
        Outbox::<local::Service, Probe>::create(&node, &run, Kind::Wake, 0, &[]),
        Err(LinkCreateError::NotADataKind { segment: 0, .. })
    ));
}

#[test]
fn strategy_follows_processes_and_cores() {
    assert_eq!(WaitStrategy::choose(2, 2), WaitStrategy::BusyPoll);
    assert_eq!(WaitStrategy::choose(1, 2), WaitStrategy::BusyPoll);
    assert_eq!(WaitStrategy::choose(3, 2), WaitStrategy::Blocking);
    assert_eq!(WaitStrategy::choose(16, 2), WaitStrategy::Blocking);
    assert_eq!(WaitStrategy::choose(1, 0), WaitStrategy::Blocking);
}

// ---------------------------------------------------------------------------------------
// Real processes: this test binary re-entered as a child through `child_entry`.

const CHILD_ROLE: &str = "CRAWLER_IPC_TEST_ROLE";
const CHILD_RUN: &str = "CRAWLER_IPC_TEST_RUN";
const CHILD_ID: &str = "CRAWLER_IPC_TEST_ID";
const CHILD_PROCESSES: &str = "CRAWLER_IPC_TEST_PROCESSES";
const CHILD_STEPS: &str = "CRAWLER_IPC_TEST_STEPS";

/// Spawned children, killed and reaped on drop (also when a test fails).
struct Children(Vec<(String, Child)>);

impl Children {
    fn spawn(&mut self, label: &str, envs: &[(&str, String)]) {
        let mut command = Command::new(std::env::current_exe().unwrap());
        command
            .args(["child_entry", "--exact", "--ignored", "--nocapture"])
            .args(["--test-threads", "1"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        for (k, v) in envs {
            command.env(k, v);
        }
        let child = command
            .spawn()
            .unwrap_or_else(|e| panic!("spawning {command:?}: {e}"));
        self.0.push((label.to_owned(), child));
    }

    /// Waits (bounded) for every child and panics with its output if one failed.
    fn wait_all(&mut self, deadline: Duration) {
        let start = Instant::now();
        for (label, child) in &mut self.0 {
            let status = loop {
                if let Some(status) = child.try_wait().unwrap() {
                    break Some(status);
                }
                if start.elapsed() > deadline {
                    break None;
                }
                std::thread::sleep(Duration::from_millis(10));
            };
            if status.is_some_and(|s| s.success()) {
                continue;
            }
            let _ = child.kill();
            let _ = child.wait();
            let (mut out, mut err) = (String::new(), String::new());
            if let Some(mut s) = child.stdout.take() {
                let _ = s.read_to_string(&mut out);
            }
            if let Some(mut s) = child.stderr.take() {
                let _ = s.read_to_string(&mut err);
            }
            panic!(
                "child {label}: status {status:?} (None: still running after {deadline:?})\n\
                 --- stdout\n{out}\n--- stderr\n{err}"
            );
        }
    }
}

impl Drop for Children {
    fn drop(&mut self) {
        for (_, child) in &mut self.0 {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// The entry point of child processes; does nothing unless spawned by a test below.
#[test]
#[ignore = "entry point of the child processes of other tests"]
fn child_entry() {
    let Ok(role) = std::env::var(CHILD_ROLE) else {
        return;
    };
    let env = |k: &str| std::env::var(k).unwrap_or_else(|_| panic!("{k} not set"));
    let run = RunId::new(&env(CHILD_RUN)).unwrap();
    match role.as_str() {
        "line" => {
            let id: u32 = env(CHILD_ID).parse().unwrap();
            let processes: u32 = env(CHILD_PROCESSES).parse().unwrap();
            let steps: u64 = env(CHILD_STEPS).parse().unwrap();
            let strategy = WaitStrategy::for_this_machine(processes as usize);
            if let Err(e) = line_participant::<ipc::Service>(&run, id, processes, steps, strategy) {
                let mut chain = e.to_string();
                let mut source = std::error::Error::source(&e);
                while let Some(s) = source {
                    chain += &format!(": {s}");
                    source = s.source();
                }
                panic!("participant {id}: {chain}");
            }
        }
        "silent" => {
            // Segment 1: publishes step 0 to segment 0, then waits to be killed.
            let node = link::node::<ipc::Service>(&run, "seg-1").unwrap();
            let outbox =
                Outbox::<ipc::Service, Probe>::create(&node, &run, Kind::Boundary, 1, &[0])
                    .unwrap();
            outbox.wait_for_subscribers(1, CONNECT).unwrap();
            outbox.publish(&Probe::new(1, 0, 0)).unwrap();
            std::thread::sleep(Duration::from_secs(60));
        }
        other => panic!("unknown role {other}"),
    }
}

/// Three real processes in lockstep for 2000 steps (wait strategy chosen from processes
/// and cores), each checking every message it gets.
#[test]
fn lockstep_of_three_processes() {
    let run = RunId::unique();
    let _cleanup = CleanupOnDrop(run.clone());
    let mut children = Children(Vec::new());
    for id in 0..3 {
        children.spawn(
            &format!("line-{id}"),
            &[
                (CHILD_ROLE, "line".into()),
                (CHILD_RUN, run.to_string()),
                (CHILD_ID, id.to_string()),
                (CHILD_PROCESSES, "3".into()),
                (CHILD_STEPS, "2000".into()),
            ],
        );
    }
    children.wait_all(Duration::from_secs(120));
    link::cleanup::<ipc::Service>(&run).unwrap();
    assert!(link::leftovers(&run).is_empty());
}

/// A source process killed mid-run is reported as `PeerDied` by its waiting receiver (not
/// as a hang, nor only at the deadline), and its stale files are removed.
#[test]
fn killed_peer_is_detected() {
    let run = RunId::unique();
    let _cleanup = CleanupOnDrop(run.clone());
    let mut children = Children(Vec::new());
    {
        let node = link::node::<ipc::Service>(&run, "seg-0").unwrap();
        let mut peers =
            Peers::<ipc::Service, Probe>::create(&node, &run, Kind::Boundary, 0, &[1]).unwrap();
        children.spawn(
            "silent",
            &[(CHILD_ROLE, "silent".into()), (CHILD_RUN, run.to_string())],
        );
        let got = peers.recv_step(0, STEP, WaitStrategy::Blocking).unwrap();
        assert_eq!(got, [Probe::new(1, 0, 0)]);

        let (_, child) = &mut children.0[0];
        child.kill().unwrap();
        child.wait().unwrap();
        let deadline = Duration::from_secs(30);
        match peers.recv_step(1, deadline, WaitStrategy::Blocking) {
            Err(LinkError::Exchange(ExchangeError::PeerDied {
                segment: 0,
                step: 1,
                dead,
            })) => assert_eq!(dead, ["seg-1"]),
            other => panic!("expected PeerDied, got {other:?}"),
        }
    }
    link::cleanup::<ipc::Service>(&run).unwrap();
    assert_eq!(link::leftovers(&run), Vec::<std::path::PathBuf>::new());
}
