//! Multi-host runs (cargo feature `hosts`), end to end on this one machine: every "host"
//! is a real `crawler host` agent process with its own iceoryx2 domain (its own file
//! prefix, so the hosts share no shared memory), talking to the coordinator over zenoh on
//! TCP loopback. Each test starts its own agents on free ports and uses unique run ids,
//! so the tests run in parallel.
#![cfg(feature = "hosts")]

use std::io::{BufRead as _, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::{read, repo, Run};

/// A `crawler host` process, killed when dropped.
struct Agent {
    name: String,
    endpoint: String,
    child: Child,
}

impl Agent {
    /// Start agent `name` on a free loopback port; returns once it listens.
    fn start(name: &str) -> Agent {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let mut child = Command::new(env!("CARGO_BIN_EXE_crawler"))
            .args(["host", "--listen", &endpoint, "--name", name])
            .env("IOX2_LOG_LEVEL", "Error")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("crawler host starts");
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        assert!(line.contains("listening on"), "agent {name} said {line:?}");
        Agent {
            name: name.to_string(),
            endpoint,
            child,
        }
    }

    fn pid(&self) -> u32 {
        self.child.id()
    }
}

impl Drop for Agent {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A hosts file in `dir` placing `segments[k]` on `agents[k]`.
fn hosts_file(dir: &Path, agents: &[&Agent], segments: &[&[usize]]) -> PathBuf {
    let mut text = String::new();
    for (a, s) in agents.iter().zip(segments) {
        text += &format!(
            "[[host]]\nname = \"{}\"\nconnect = \"{}\"\nsegments = {:?}\n\n",
            a.name, a.endpoint, s
        );
    }
    let path = dir.join("hosts.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// A bundled topology with a shorter t_end.
fn topology(dir: &Path, name: &str, t_end: f64) -> PathBuf {
    let text = read(&repo().join("topologies").join(format!("{name}.toml")));
    let text = text.replace("t_end = 400.0", &format!("t_end = {t_end:?}"));
    assert!(
        text.contains(&format!("t_end = {t_end:?}")),
        "{name} has t_end 400"
    );
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

fn crawler(dir: &Path, args: &[&str]) -> Run {
    let out = Command::new(env!("CARGO_BIN_EXE_crawler"))
        .args(args)
        .current_dir(dir)
        .env("IOX2_LOG_LEVEL", "Error")
        .stdin(Stdio::null())
        .output()
        .expect("crawler runs");
    Run {
        what: format!("crawler {}", args.join(" ")),
        code: out.status.code(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

/// Every file in /dev/shm or /tmp/iceoryx2 (two levels down) that names `run`.
fn files_of(run: &str) -> Vec<String> {
    fn walk(dir: &Path, run: &str, depth: usize, found: &mut Vec<String>) {
        for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if name.contains(run) {
                found.push(e.path().display().to_string());
            } else if depth > 0 && e.file_type().is_ok_and(|t| t.is_dir()) {
                walk(&e.path(), run, depth - 1, found);
            }
        }
    }
    let mut found = Vec::new();
    walk(Path::new("/dev/shm"), run, 0, &mut found);
    walk(Path::new("/tmp/iceoryx2"), run, 2, &mut found);
    found
}

fn alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .is_ok_and(|s| !s.rsplit_once(") ").is_some_and(|r| r.1.starts_with('Z')))
}

/// `crawler run` with and without the hosts file: the same bytes.
fn same_as_one_host(name: &str, t_end: f64, agents: &[&Agent], segments: &[&[usize]]) {
    let dir = tempfile::tempdir().unwrap();
    let topo = topology(dir.path(), name, t_end);
    let hosts = hosts_file(dir.path(), agents, segments);
    // Unique within this test process too: two tests run chain4_direct at once.
    static CALLS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let call = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let run_id = format!("h-{name}-{}-{call}", std::process::id());
    let placed = crawler(
        dir.path(),
        &[
            "run",
            topo.to_str().unwrap(),
            "--hosts",
            hosts.to_str().unwrap(),
            "--out",
            "placed",
            "--quiet",
            "--run-id",
            &run_id,
        ],
    );
    placed.expect_code(0);
    crawler(
        dir.path(),
        &["run", topo.to_str().unwrap(), "--out", "one", "--quiet"],
    )
    .expect_code(0);
    for f in ["trajectory.csv", "events.csv"] {
        let a = std::fs::read(dir.path().join("placed").join(f)).unwrap();
        let b = std::fs::read(dir.path().join("one").join(f)).unwrap();
        assert!(
            a == b,
            "{name}: {f} differs between the placed and the one-host run"
        );
    }
    let summary: serde_json::Value =
        serde_json::from_str(&read(&dir.path().join("placed/summary.json"))).unwrap();
    let hosts = summary["distributed"]["hosts"].as_array().unwrap();
    assert_eq!(hosts.len(), agents.len());
    for (h, s) in hosts.iter().zip(segments) {
        let listed: Vec<usize> = serde_json::from_value(h["segments"].clone()).unwrap();
        assert_eq!(listed, s.to_vec());
    }
    assert!(summary["distributed"]["leftovers"]
        .as_array()
        .unwrap()
        .is_empty());
    // The agents stay up, idle, with nothing of the run left on disk.
    for a in agents {
        assert!(alive(a.pid()), "agent {} ended with the run", a.name);
    }
    let deadline = Instant::now() + Duration::from_secs(5);
    while !files_of(&run_id).is_empty() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert_eq!(files_of(&run_id), Vec::<String>::new());
}

#[test]
fn chain4_split_2_2_is_byte_identical_to_one_host() {
    let b = Agent::start("b");
    same_as_one_host("chain4_direct", 20.0, &[&b], &[&[3, 4]]);
}

#[test]
fn chain8_split_3_3_2_is_byte_identical_to_one_host() {
    let b = Agent::start("b");
    let c = Agent::start("c");
    same_as_one_host("chain8_direct", 10.0, &[&b, &c], &[&[4, 5, 6], &[7, 8]]);
}

#[test]
fn the_jacobi_scheme_runs_across_hosts_too() {
    let dir = tempfile::tempdir().unwrap();
    let b = Agent::start("b");
    let topo = topology(dir.path(), "chain4_direct", 5.0);
    let text = read(&topo).replace("[time]", "[time]\nscheme = \"jacobi\"");
    std::fs::write(&topo, text).unwrap();
    let hosts = hosts_file(dir.path(), &[&b], &[&[1, 4]]);
    let t = topo.to_str().unwrap();
    crawler(
        dir.path(),
        &[
            "run",
            t,
            "--hosts",
            hosts.to_str().unwrap(),
            "--out",
            "placed",
            "--quiet",
        ],
    )
    .expect_code(0);
    crawler(dir.path(), &["run", t, "--out", "one", "--quiet"]).expect_code(0);
    let a = std::fs::read(dir.path().join("placed/trajectory.csv")).unwrap();
    let one = std::fs::read(dir.path().join("one/trajectory.csv")).unwrap();
    assert!(
        a == one,
        "the Jacobi scheme's trajectory differs across hosts"
    );
}

/// A run whose agent is killed (`SIGKILL`) or stopped (`SIGSTOP`: alive, but silent as
/// a cut link) part-way: exit 1 within the stall deadline, the host and its segments
/// named, the outputs written incomplete, nothing left running or on disk.
fn lost_agent(signal: i32, what: &str, says: &str) {
    let dir = tempfile::tempdir().unwrap();
    let b = Agent::start("b");
    let topo = topology(dir.path(), "chain4_direct", 400.0);
    let hosts = hosts_file(dir.path(), &[&b], &[&[3, 4]]);
    let run_id = format!("lost-{what}-{}", std::process::id());
    let mut run = Command::new(env!("CARGO_BIN_EXE_crawler"))
        .args([
            "run",
            topo.to_str().unwrap(),
            "--hosts",
            hosts.to_str().unwrap(),
            "--out",
            "out",
            "--quiet",
            "--run-id",
            &run_id,
            "--stall-timeout",
            "8",
        ])
        .current_dir(dir.path())
        .env("IOX2_LOG_LEVEL", "Error")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Until the agent's segments run: their config files exist on "host" b.
    let agent_dir = std::env::temp_dir().join(format!("crawler-host-b-{run_id}"));
    let started = Instant::now();
    while !agent_dir.join("segment-4.json").exists() {
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "the agent never started"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(700));
    let segment_pids: Vec<u32> = std::fs::read_dir("/proc")
        .unwrap()
        .flatten()
        .filter_map(|e| e.file_name().to_string_lossy().parse::<u32>().ok())
        .filter(|pid| {
            std::fs::read_to_string(format!("/proc/{pid}/cmdline"))
                .is_ok_and(|c| c.contains(&run_id) && c.contains("segment"))
        })
        .collect();
    assert!(
        segment_pids.len() >= 2,
        "segments of the run: {segment_pids:?}"
    );
    let signalled = Instant::now();
    // SAFETY: kill(2) on the agent's pid, a child of this test.
    unsafe { libc::kill(b.pid() as i32, signal) };
    let out = loop {
        if let Some(_status) = run.try_wait().unwrap() {
            break run.wait_with_output().unwrap();
        }
        assert!(
            signalled.elapsed() < Duration::from_secs(20),
            "the coordinator did not stop after the agent was {what}"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let took = signalled.elapsed();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("host \"b\"") && stderr.contains(says),
        "the host is named and {says:?} said: {stderr}"
    );
    assert!(took < Duration::from_secs(8), "stopped after {took:?}");
    let summary: serde_json::Value =
        serde_json::from_str(&read(&dir.path().join("out/summary.json"))).unwrap();
    assert_eq!(summary["complete"], false);
    // Unstop a stopped agent so that it notices its coordinator is gone.
    if signal == libc::SIGSTOP {
        // SAFETY: as above.
        unsafe { libc::kill(b.pid() as i32, libc::SIGCONT) };
    }
    let deadline = Instant::now() + Duration::from_secs(10);
    while (segment_pids.iter().any(|&p| alive(p)) || !files_of(&run_id).is_empty())
        && Instant::now() < deadline
    {
        std::thread::sleep(Duration::from_millis(50));
    }
    let running: Vec<u32> = segment_pids.iter().copied().filter(|&p| alive(p)).collect();
    assert!(running.is_empty(), "segment processes left: {running:?}");
    assert_eq!(files_of(&run_id), Vec::<String>::new());
}

#[test]
fn a_killed_agent_stops_the_run_naming_the_host() {
    lost_agent(libc::SIGKILL, "killed", "with segments [3, 4]");
}

/// An agent stopped by SIGTERM says so before it goes: the run stops at once, not after
/// the lease.
#[test]
fn a_terminated_agent_says_so_and_the_run_stops() {
    lost_agent(libc::SIGTERM, "terminated", "stopped by SIGTERM");
}

#[test]
fn a_silent_agent_stops_the_run_naming_the_host() {
    lost_agent(libc::SIGSTOP, "stopped", "with segments [3, 4]");
}

#[test]
fn a_busy_agent_refuses_a_second_run_and_unreachable_hosts_are_located() {
    let dir = tempfile::tempdir().unwrap();
    let b = Agent::start("b");
    let topo = topology(dir.path(), "chain4_direct", 400.0);
    let hosts = hosts_file(dir.path(), &[&b], &[&[4]]);
    let args = |out: &str| {
        vec![
            "run".to_string(),
            topo.display().to_string(),
            "--hosts".into(),
            hosts.display().to_string(),
            "--out".into(),
            out.into(),
            "--quiet".into(),
        ]
    };
    let first_id = format!("first-{}", std::process::id());
    let mut first_args = args("first");
    first_args.extend(["--run-id".to_string(), first_id.clone()]);
    let mut first = Command::new(env!("CARGO_BIN_EXE_crawler"))
        .args(first_args)
        .current_dir(dir.path())
        .env("IOX2_LOG_LEVEL", "Error")
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(dir.path().join("first.stderr")).unwrap())
        .spawn()
        .unwrap();
    // Until the first run's segment runs on the agent.
    let agent_dir = std::env::temp_dir().join(format!("crawler-host-b-{first_id}"));
    let started = Instant::now();
    while !agent_dir.join("segment-4.json").exists() {
        if let Some(status) = first.try_wait().unwrap() {
            panic!(
                "the first run ended ({status}) before it started on the agent: {}",
                read(&dir.path().join("first.stderr"))
            );
        }
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "the agent never started"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let second: Vec<String> = args("second");
    let second: Vec<&str> = second.iter().map(String::as_str).collect();
    let busy = crawler(dir.path(), &second);
    assert!(
        first.try_wait().unwrap().is_none(),
        "the first run is still going"
    );
    busy.expect(
        2,
        &[
            "hosts.toml",
            "host \"b\"",
            &format!("busy with run {first_id}"),
        ],
    );
    let _ = first.kill();
    let _ = first.wait();

    // Nobody listens on a fresh port: exit 2, the host and its endpoint named.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let nobody = dir.path().join("nobody.toml");
    std::fs::write(
        &nobody,
        format!("[[host]]\nname = \"far\"\nconnect = \"tcp/127.0.0.1:{port}\"\nsegments = [2]\n"),
    )
    .unwrap();
    crawler(
        dir.path(),
        &[
            "run",
            topo.to_str().unwrap(),
            "--hosts",
            nobody.to_str().unwrap(),
        ],
    )
    .expect(
        2,
        &["nobody.toml", "host \"far\"", &format!("127.0.0.1:{port}")],
    );
}

/// An agent refuses a start whose segment configs belong to another run, a start meant
/// for another host, and a stop for a run it does not run; it still takes a proper run
/// afterwards.
#[test]
fn an_agent_refuses_configs_of_another_run_and_stops_of_unknown_runs() {
    use coordinator::hosts::{HostSpec, HostsFile};
    use coordinator::remote::protocol::{Reply, StartRequest, StopRequest};
    use coordinator::remote::Remote;
    use segment::exchange::{RunId, Transport as _};

    let b = Agent::start("b");
    let hosts = HostsFile {
        source: "test".into(),
        hosts: vec![HostSpec {
            name: "b".into(),
            connect: b.endpoint.clone(),
            segments: vec![2],
        }],
        zenoh_config: None,
    };
    let remote = Remote::connect(&hosts).expect("the agent answers");
    let topo = coordinator::topology::load(&repo().join("topologies/chain4_direct.toml")).unwrap();
    let spec = coordinator::run::lockstep::specs(&topo)[1].clone();
    let other = RunId::new("someone-else").unwrap();
    let text = segment::ipc::Shm
        .segment_config(&other, &spec, None, vec![1, 3], 5, Duration::from_secs(10))
        .unwrap();
    let config: segment::ipc::process::ProcessConfig = serde_json::from_str(&text).unwrap();
    let plan = |run: &str| segment::ipc::relay::RelayPlan {
        run: run.into(),
        host: Some("b".into()),
        services: Vec::new(),
        wake_out: Vec::new(),
        wake_in: Vec::new(),
    };
    let start = |run: &str, host: &str| StartRequest {
        run: run.into(),
        host: host.into(),
        segments: vec![config.clone()],
        chain: None,
        relay: plan(run),
        peers: vec![None],
    };
    let refused = |reply: Reply, want: &str| match reply {
        Reply::Refused(why) => assert!(why.contains(want), "refused for {why:?}, not {want:?}"),
        other => panic!("not refused: {other:?}"),
    };
    refused(
        remote.ask(0, "start", &start("mine", "b")).unwrap(),
        "belongs to run someone-else",
    );
    refused(
        remote.ask(0, "start", &start("someone-else", "c")).unwrap(),
        "this agent is host b",
    );
    refused(
        remote
            .ask(
                0,
                "stop",
                &StopRequest {
                    run: "never-started".into(),
                },
            )
            .unwrap(),
        "runs nothing",
    );
    // Nothing was started by the refused requests: a real run goes through.
    drop(remote);
    same_as_one_host("chain4_direct", 5.0, &[&b], &[&[2]]);
}
