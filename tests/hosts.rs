//! Multi-host runs (cargo feature `hosts`), end to end on this one machine: every "host"
//! is a real `crawler host` agent process with its own iceoryx2 domain (its own file
//! prefix, so the hosts share no shared memory), talking to the coordinator over zenoh on
//! TCP loopback, or over mutual TLS on loopback with certificates made at run time. Each
//! test starts its own agents on free ports and uses unique run ids, so the tests run in
//! parallel.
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

/// A loopback port nobody listens on now.
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A network namespace this test made, joined to this one by a veth pair: a "host" on a
/// cable of its own that the test can cut. Deleted (with the pair) when dropped.
struct NetNs {
    name: String,
    /// The pair's end in this namespace.
    cable: String,
    /// The address of the namespace's end.
    address: String,
}

impl NetNs {
    /// A namespace with the point-to-point subnet 10.213.K.0/30 on its cable (K from
    /// `tag`), or why it cannot be made here (`ip netns` needs root).
    fn create(tag: u8) -> Result<NetNs, String> {
        let pid = std::process::id();
        let ns = NetNs {
            name: format!("crawler-test-{pid}-{tag}"),
            cable: format!("crw{}h{tag}", pid % 100_000),
            address: format!("10.213.{tag}.2"),
        };
        let peer = format!("crw{}n{tag}", pid % 100_000);
        let host_address = format!("10.213.{tag}.1/30");
        let ns_address = format!("{}/30", ns.address);
        ip(&["netns", "add", &ns.name])?;
        // From here on, dropping `ns` removes what was made.
        for step in [
            &[
                "link", "add", &ns.cable, "type", "veth", "peer", "name", &peer,
            ][..],
            &["link", "set", &peer, "netns", &ns.name],
            &["addr", "add", &host_address, "dev", &ns.cable],
            &["link", "set", &ns.cable, "up"],
            &["-n", &ns.name, "addr", "add", &ns_address, "dev", &peer],
            &["-n", &ns.name, "link", "set", &peer, "up"],
            &["-n", &ns.name, "link", "set", "lo", "up"],
        ] {
            ip(step)?;
        }
        Ok(ns)
    }

    /// Cut the cable: this namespace's end of the pair goes down.
    fn cut(&self) {
        ip(&["link", "set", &self.cable, "down"]).unwrap();
    }
}

impl Drop for NetNs {
    fn drop(&mut self) {
        // Deleting the namespace deletes its end of the pair, and with it this one.
        let _ = ip(&["netns", "del", &self.name]);
        let _ = ip(&["link", "del", &self.cable]);
    }
}

/// `ip ARGS`; its stderr when it fails.
fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip")
        .args(args)
        .output()
        .map_err(|e| format!("ip: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

impl Agent {
    /// Start agent `name` on a free loopback TCP port; returns once it listens.
    fn start(name: &str) -> Agent {
        Agent::start_on(name, "tcp", None)
    }

    /// Start agent `name` on a free loopback port with zenoh link `protocol` (`tcp`,
    /// `tls`) and an optional `--zenoh-config`; returns once it listens.
    fn start_on(name: &str, protocol: &str, zenoh_config: Option<&Path>) -> Agent {
        let endpoint = format!("{protocol}/127.0.0.1:{}", free_port());
        Agent::start_at(name, &endpoint, zenoh_config)
    }

    /// Start agent `name` listening on `endpoint`; returns once it listens.
    fn start_at(name: &str, endpoint: &str, zenoh_config: Option<&Path>) -> Agent {
        Agent::start_with(name, endpoint, zenoh_config, &[], None)
    }

    /// [`Agent::start_at`] with more arguments of `crawler host`, in network namespace
    /// `netns` if given.
    fn start_with(
        name: &str,
        endpoint: &str,
        zenoh_config: Option<&Path>,
        extra: &[&str],
        netns: Option<&NetNs>,
    ) -> Agent {
        let endpoint = endpoint.to_string();
        let mut args = vec!["host", "--listen", &endpoint, "--name", name];
        if let Some(file) = zenoh_config {
            args.extend(["--zenoh-config", file.to_str().unwrap()]);
        }
        args.extend(extra);
        let mut command = match netns {
            // `ip netns exec` enters the namespace and execs the agent: same pid.
            Some(ns) => {
                let mut c = Command::new("ip");
                c.args(["netns", "exec", &ns.name, env!("CARGO_BIN_EXE_crawler")]);
                c
            }
            None => Command::new(env!("CARGO_BIN_EXE_crawler")),
        };
        let mut child = command
            .args(args)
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
    hosts_file_with(dir, None, agents, segments)
}

/// [`hosts_file`] with an optional `zenoh_config` for the coordinator's session.
fn hosts_file_with(
    dir: &Path,
    zenoh_config: Option<&Path>,
    agents: &[&Agent],
    segments: &[&[usize]],
) -> PathBuf {
    let mut text = String::new();
    if let Some(file) = zenoh_config {
        text += &format!("zenoh_config = {:?}\n\n", file.to_str().unwrap());
    }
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

/// `path:line:column` of host `name`'s `connect` value in the hosts file at `path`, found
/// in the file's text: where errors about reaching that host must point.
fn connect_location(path: &Path, name: &str) -> String {
    let mut host = None;
    for (i, line) in read(path).lines().enumerate() {
        if let Some(n) = line.strip_prefix("name = ") {
            host = Some(n.trim_matches('"').to_string());
        }
        if line.starts_with("connect = ") && host.as_deref() == Some(name) {
            let column = line.find('"').unwrap() + 1;
            return format!("{}:{}:{column}", path.display(), i + 1);
        }
    }
    panic!("{}: no connect of host {name}", path.display())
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

/// The live processes whose command line names `run` and contains `what`.
fn processes_of(run: &str, what: &str) -> Vec<u32> {
    std::fs::read_dir("/proc")
        .unwrap()
        .flatten()
        .filter_map(|e| e.file_name().to_string_lossy().parse::<u32>().ok())
        .filter(|&pid| {
            alive(pid)
                && std::fs::read_to_string(format!("/proc/{pid}/cmdline"))
                    .is_ok_and(|c| c.contains(run) && c.contains(what))
        })
        .collect()
}

/// The arguments of `crawler run TOPO --hosts HOSTS` into `placed`, quiet, as run `run_id`.
fn placed_run<'a>(topo: &'a Path, hosts: &'a Path, run_id: &'a str) -> [&'a str; 9] {
    [
        "run",
        topo.to_str().unwrap(),
        "--hosts",
        hosts.to_str().unwrap(),
        "--out",
        "placed",
        "--quiet",
        "--run-id",
        run_id,
    ]
}

/// `crawler run` with and without the hosts file (whose coordinator session gets
/// `zenoh_config`, if any): the same bytes.
fn same_as_one_host(
    name: &str,
    t_end: f64,
    agents: &[&Agent],
    segments: &[&[usize]],
    zenoh_config: Option<&Path>,
) {
    let dir = tempfile::tempdir().unwrap();
    let topo = topology(dir.path(), name, t_end);
    let hosts = hosts_file_with(dir.path(), zenoh_config, agents, segments);
    // Unique within this test process too: two tests run chain4_direct at once.
    static CALLS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let call = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let run_id = format!("h-{name}-{}-{call}", std::process::id());
    let placed = crawler(dir.path(), &placed_run(&topo, &hosts, &run_id));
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
    let leftovers = &summary["distributed"]["leftovers"];
    assert!(
        leftovers.as_array().unwrap().is_empty(),
        "files of the run left after it: {leftovers}"
    );
    // The agents stay up, idle, with nothing of the run left on disk.
    for a in agents {
        assert!(alive(a.pid()), "agent {} ended with the run", a.name);
    }
    nothing_left_of(&run_id);
}

/// Within 5 s, no file of `run` is left in /dev/shm or /tmp/iceoryx2.
fn nothing_left_of(run: &str) {
    let deadline = Instant::now() + Duration::from_secs(5);
    while !files_of(run).is_empty() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert_eq!(files_of(run), Vec::<String>::new());
}

#[test]
fn chain4_split_2_2_is_byte_identical_to_one_host() {
    let b = Agent::start("b");
    same_as_one_host("chain4_direct", 20.0, &[&b], &[&[3, 4]], None);
}

#[test]
fn chain4_split_2_2_over_zenoh_s_lowlatency_transport_is_byte_identical_to_one_host() {
    let config = repo().join("examples/zenoh/lowlatency.json5");
    let b = Agent::start_on("b", "tcp", Some(&config));
    same_as_one_host("chain4_direct", 20.0, &[&b], &[&[3, 4]], Some(&config));
}

/// `crawler host --cpu-latency 0` asks the kernel to keep the CPUs awake only while a
/// run's segments run on it (the coordinator here asks nothing), and the run's summary
/// says what each host asked for. An agent that may not make the request does not start:
/// exit 2 naming the device.
#[test]
fn an_agent_holds_its_cpu_latency_request_only_while_it_runs_segments() {
    let dir = tempfile::tempdir().unwrap();
    if !common::cpu_latency_writable() {
        let endpoint = format!("tcp/127.0.0.1:{}", free_port());
        let run = crawler(
            dir.path(),
            &["host", "--listen", &endpoint, "--cpu-latency", "0"],
        );
        common::expect_cpu_latency_refused(&run);
        return;
    }
    let before = common::cpu_latency_now().expect("a writable device is readable");
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let b = Agent::start_with("b", &endpoint, None, &["--cpu-latency", "0"], None);
    std::thread::sleep(Duration::from_millis(100));
    assert_eq!(
        common::cpu_latency_now(),
        Some(before),
        "an idle agent asks nothing"
    );
    let topo = topology(dir.path(), "chain4_direct", 20.0);
    let hosts = hosts_file(dir.path(), &[&b], &[&[3, 4]]);
    let run_id = format!("h-cpu-{}", std::process::id());
    let mut run = Command::new(env!("CARGO_BIN_EXE_crawler"))
        .args(placed_run(&topo, &hosts, &run_id))
        .current_dir(dir.path())
        .env("IOX2_LOG_LEVEL", "Error")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let (least, ok) = common::cpu_latency_while(&mut run);
    assert!(ok, "the placed run failed");
    if before != 0 {
        assert_eq!(least, Some(0), "the limit never went to 0 during the run");
        // The agent ends its part of the run and drops the request.
        let deadline = Instant::now() + Duration::from_secs(5);
        while common::cpu_latency_now() != Some(before) && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(10));
        }
        assert_eq!(
            common::cpu_latency_now(),
            Some(before),
            "the agent still asks"
        );
    }
    let summary: serde_json::Value =
        serde_json::from_str(&read(&dir.path().join("placed/summary.json"))).unwrap();
    let d = &summary["distributed"];
    assert_eq!(d["hosts"][0]["cpu_latency_us"], 0, "{d}");
    assert!(d.get("cpu_latency_us").is_none(), "{d}");
    assert!(alive(b.pid()));
    nothing_left_of(&run_id);
}

#[test]
fn chain8_split_3_3_2_is_byte_identical_to_one_host() {
    let b = Agent::start("b");
    let c = Agent::start("c");
    same_as_one_host(
        "chain8_direct",
        10.0,
        &[&b, &c],
        &[&[4, 5, 6], &[7, 8]],
        None,
    );
}

/// Every segment on an agent, none on the coordinator's host: all telemetry crosses the
/// link. The coordinator's relay used to look for new services every 100 ms, 60-125 ms
/// per look with nothing moved meanwhile, and the zenoh carrier's inbox (64 frames) then
/// dropped reports, which left stretches of zeros in trajectory.csv (3 of 5 runs by
/// hand). Relays now stop looking once bridged; by hand 10 of 10 runs then matched, but
/// under the load of the parallel test suite a relay kept off the cores can still
/// overflow the inbox (1 run of 3 in one fresh-clone CI run). What holds: a run matches
/// the one-host run byte for byte, or it stops with exit 1 naming the segment and the
/// lost steps, its outputs marked incomplete and a prefix of the one-host run's, never
/// a hole. The runs that lost telemetry are printed.
#[test]
fn chain4_split_2_2_over_two_agents_matches_or_stops_on_lost_telemetry() {
    let a = Agent::start("a");
    let b = Agent::start("b");
    let dir = tempfile::tempdir().unwrap();
    let topo = topology(dir.path(), "chain4_direct", 40.0);
    let hosts = hosts_file(dir.path(), &[&a, &b], &[&[1, 2], &[3, 4]]);
    crawler(
        dir.path(),
        &["run", topo.to_str().unwrap(), "--out", "one", "--quiet"],
    )
    .expect_code(0);
    let one = std::fs::read(dir.path().join("one/trajectory.csv")).unwrap();
    let mut lost = 0;
    for i in 0..3 {
        let (out, run_id) = (
            format!("placed{i}"),
            format!("h-all-remote-{}-{i}", std::process::id()),
        );
        let args = [
            "run",
            topo.to_str().unwrap(),
            "--hosts",
            hosts.to_str().unwrap(),
            "--out",
            &out,
            "--quiet",
            "--run-id",
            &run_id,
        ];
        let run = crawler(dir.path(), &args);
        let placed = std::fs::read(dir.path().join(&out).join("trajectory.csv")).unwrap();
        let summary: serde_json::Value =
            serde_json::from_str(&read(&dir.path().join(&out).join("summary.json"))).unwrap();
        if run.code == Some(0) {
            assert!(
                placed == one,
                "run {i}: trajectory.csv differs from the one-host run"
            );
            assert_eq!(summary["complete"], true);
        } else {
            run.expect(1, &["the telemetry of segment", "lost steps"]);
            assert_eq!(summary["complete"], false);
            assert!(
                !placed.is_empty() && one.starts_with(&placed),
                "run {i}: the incomplete trajectory.csv is not a prefix of the one-host run's"
            );
            eprintln!("run {i} lost telemetry: {}", run.stderr.trim());
            lost += 1;
        }
        nothing_left_of(&run_id);
    }
    eprintln!("{lost} of 3 runs lost telemetry");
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

/// The pid of the one live process of `run` whose command line names `config`, once
/// there is one other than `not` (within 30 s).
fn segment_process(run: &str, config: &str, not: Option<u32>) -> u32 {
    let started = Instant::now();
    loop {
        let found: Vec<u32> = processes_of(run, config)
            .into_iter()
            .filter(|&p| Some(p) != not)
            .collect();
        if let [pid] = found[..] {
            return pid;
        }
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "no process of {config} besides {not:?}: {found:?}"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// `crawler run TOPO --hosts HOSTS --out OUT --quiet --run-id RUN EXTRA...` in `dir`,
/// started (stdout and stderr piped).
fn start_placed(
    dir: &Path,
    topo: &Path,
    hosts: &Path,
    (out, run_id): (&str, &str),
    extra: &[&str],
) -> Child {
    let mut args = vec![
        "run",
        topo.to_str().unwrap(),
        "--hosts",
        hosts.to_str().unwrap(),
        "--out",
        out,
        "--quiet",
        "--run-id",
        run_id,
    ];
    args.extend(extra);
    Command::new(env!("CARGO_BIN_EXE_crawler"))
        .args(args)
        .current_dir(dir)
        .env("IOX2_LOG_LEVEL", "Error")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// The placed run `run` completed with the bytes of the one-host run of `topo`; its
/// restarts (`distributed.restarts`) and stderr.
fn completed_as_one_host(dir: &Path, topo: &Path, run: Child) -> (Vec<serde_json::Value>, String) {
    let out = run.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{stderr}");
    crawler(
        dir,
        &["run", topo.to_str().unwrap(), "--out", "one", "--quiet"],
    )
    .expect_code(0);
    for f in ["trajectory.csv", "events.csv"] {
        let placed = std::fs::read(dir.join("placed").join(f)).unwrap();
        let one = std::fs::read(dir.join("one").join(f)).unwrap();
        assert!(
            placed == one,
            "{f} differs from the one-host run's\n{stderr}"
        );
    }
    let summary: serde_json::Value =
        serde_json::from_str(&read(&dir.join("placed/summary.json"))).unwrap();
    assert!(summary["distributed"]["leftovers"]
        .as_array()
        .unwrap()
        .is_empty());
    let restarts = summary["distributed"]["restarts"]
        .as_array()
        .unwrap()
        .clone();
    (restarts, stderr)
}

/// (segment, pid) of every restart.
fn restarted(restarts: &[serde_json::Value]) -> Vec<(u64, u64)> {
    restarts
        .iter()
        .map(|r| (r["segment"].as_u64().unwrap(), r["pid"].as_u64().unwrap()))
        .collect()
}

/// Fail-over across hosts, for `scheme`: chain4_direct split 2+2 (segments 3 and 4 on
/// agent b). Segment 3 is killed with SIGKILL on b, and once b respawned it, segment 2
/// here (whose receiver 3 is on b). The run completes with the one-host run's bytes, its
/// summary lists both restarts, the agent stays up, and nothing of the run is left.
fn killed_segments_fail_over_across_hosts(scheme: &str) {
    let dir = tempfile::tempdir().unwrap();
    let b = Agent::start("b");
    let topo = topology(dir.path(), "chain4_direct", 150.0);
    if scheme == "jacobi" {
        let text = read(&topo).replace("[time]", "[time]\nscheme = \"jacobi\"");
        std::fs::write(&topo, text).unwrap();
    }
    let hosts = hosts_file(dir.path(), &[&b], &[&[3, 4]]);
    let run_id = format!("fo-hosts-{scheme}-{}", std::process::id());
    let run = start_placed(dir.path(), &topo, &hosts, ("placed", &run_id), &[]);
    let kill = |pid: u32| {
        // SAFETY: kill(2) on a segment process of this test's run.
        unsafe { libc::kill(pid as i32, libc::SIGKILL) };
    };
    let third = segment_process(&run_id, "segment-3.json", None);
    std::thread::sleep(Duration::from_millis(700));
    kill(third);
    let respawned = segment_process(&run_id, "segment-3.json", Some(third));
    std::thread::sleep(Duration::from_millis(300));
    let second = segment_process(&run_id, "segment-2.json", None);
    kill(second);
    let (restarts, stderr) = completed_as_one_host(dir.path(), &topo, run);
    assert_eq!(
        restarted(&restarts),
        [(3, third as u64), (2, second as u64)],
        "{restarts:?}\n{stderr}"
    );
    assert_eq!(restarts[0]["new_pid"], respawned);
    assert_eq!(restarts[0]["signal"], 9);
    assert!(
        stderr.contains("on host \"b\"") && stderr.contains("respawned from its checkpoint"),
        "{stderr}"
    );
    assert!(alive(b.pid()), "the agent ended with the run");
    nothing_left_of(&run_id);
}

/// Flow control of telemetry across the link: every segment of chain4_direct (t_end 300)
/// on agent b, and the coordinator stopped (SIGSTOP) for 1.2 s once they step. Before,
/// the segments ran on meanwhile; the burst that reached the coordinator when it went on
/// overflowed the zenoh carrier's inbox (64 frames), and 3 of 3 runs by hand stalled
/// with about 9,000 arrivals dropped. A segment on another host now sends a telemetry
/// batch only once the coordinator acknowledged the one `TELEMETRY_LEAD` (32) batches
/// before it, so it waits while the coordinator is stopped: the run completes with the
/// one-host run's bytes.
#[test]
fn a_stopped_coordinator_holds_the_segments_of_other_hosts_back() {
    let dir = tempfile::tempdir().unwrap();
    let b = Agent::start("b");
    let topo = topology(dir.path(), "chain4_direct", 300.0);
    let hosts = hosts_file(dir.path(), &[&b], &[&[1, 2, 3, 4]]);
    let run_id = format!("h-flow-{}", std::process::id());
    let run = start_placed(dir.path(), &topo, &hosts, ("placed", &run_id), &[]);
    let coordinator = run.id() as i32;
    segment_process(&run_id, "segment-4.json", None);
    std::thread::sleep(Duration::from_millis(400));
    // SAFETY: kill(2) on this test's own child, stopped and continued.
    unsafe { libc::kill(coordinator, libc::SIGSTOP) };
    std::thread::sleep(Duration::from_millis(1200));
    // SAFETY: as above.
    unsafe { libc::kill(coordinator, libc::SIGCONT) };
    let (restarts, stderr) = completed_as_one_host(dir.path(), &topo, run);
    assert!(restarts.is_empty(), "{restarts:?}\n{stderr}");
    assert!(alive(b.pid()), "the agent ended with the run");
    nothing_left_of(&run_id);
}

#[test]
fn killed_segments_fail_over_across_hosts_overlap() {
    killed_segments_fail_over_across_hosts("overlap");
}

#[test]
fn killed_segments_fail_over_across_hosts_jacobi() {
    killed_segments_fail_over_across_hosts("jacobi");
}

/// Fail-over of a host whose agent is restarted (as a service manager does): chain4_direct
/// split 2+2, agent b killed with SIGKILL part-way (its segments 3 and 4 exit when they
/// see it gone), and started again on the same endpoint. The coordinator finds the host
/// lost, asks until its agent answers again, and starts b's segments there from their
/// checkpoints: the run completes with the one-host run's bytes, both restarts listed.
#[test]
fn a_restarted_agent_rejoins_the_run_and_the_run_is_byte_identical() {
    let dir = tempfile::tempdir().unwrap();
    let b = Agent::start("b");
    let endpoint = b.endpoint.clone();
    let topo = topology(dir.path(), "chain4_direct", 150.0);
    let hosts = hosts_file(dir.path(), &[&b], &[&[3, 4]]);
    let run_id = format!("rejoin-{}", std::process::id());
    let run = start_placed(dir.path(), &topo, &hosts, ("placed", &run_id), &[]);
    let third = segment_process(&run_id, "segment-3.json", None);
    let fourth = segment_process(&run_id, "segment-4.json", None);
    std::thread::sleep(Duration::from_millis(700));
    drop(b); // SIGKILL, reaped
    let gone = Instant::now();
    while [third, fourth].iter().any(|&p| alive(p)) {
        assert!(
            gone.elapsed() < Duration::from_secs(5),
            "b's segments outlived their agent"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let again = Agent::start_at("b", &endpoint, None);
    let (restarts, stderr) = completed_as_one_host(dir.path(), &topo, run);
    assert_eq!(
        restarted(&restarts),
        [(3, third as u64), (4, fourth as u64)],
        "{restarts:?}\n{stderr}"
    );
    for r in &restarts {
        assert!(
            r["status"]
                .as_str()
                .unwrap()
                .contains("lost with host \"b\"")
                && r["wall_seconds_lost"].as_f64().is_some_and(|w| w > 0.0),
            "{r}"
        );
    }
    assert!(alive(again.pid()), "the restarted agent ended with the run");
    nothing_left_of(&run_id);
}

/// A run whose agent is killed (`SIGKILL`) or stopped (`SIGSTOP`: alive, but silent as
/// a cut link) part-way, `settle` after its segments' configs arrived: exit 1 within the
/// stall deadline, the host and its segments named, the outputs written incomplete,
/// nothing left running or on disk.
/// How a test loses its agent.
#[derive(Clone, Copy)]
enum Loss {
    /// This signal to the agent's process.
    Signal(i32),
    /// The agent in a network namespace of its own, its cable cut.
    Cut,
}

fn lost_agent(loss: Loss, what: &str, says: &str, settle: Duration) {
    let dir = tempfile::tempdir().unwrap();
    // SAFETY: geteuid(2) has no preconditions.
    let root = unsafe { libc::geteuid() } == 0;
    let netns = match loss {
        Loss::Cut if !root => {
            eprintln!("skipped: a cable of its own needs a network namespace, i.e. root");
            return;
        }
        Loss::Cut => Some(NetNs::create(1).unwrap()),
        Loss::Signal(_) => None,
    };
    // A name of its own: an agent that starts while no other of its name runs sweeps
    // the dead runs of its domains, which is what the agent started again below must do
    // while the other tests' agents "b" run.
    let name = format!("lost-{what}");
    let b = match &netns {
        Some(ns) => {
            let endpoint = format!("tcp/{}:7447", ns.address);
            Agent::start_with(&name, &endpoint, None, &[], Some(ns))
        }
        None => Agent::start(&name),
    };
    let topo = topology(dir.path(), "chain4_direct", 400.0);
    let hosts = hosts_file(dir.path(), &[&b], &[&[3, 4]]);
    let run_id = format!("lost-{what}-{}", std::process::id());
    // The agent's directory of the run: an earlier boot's test of the same pid may have
    // left it (a killed agent does).
    let agent_dir = std::env::temp_dir().join(format!("crawler-host-{name}-{run_id}"));
    let _ = std::fs::remove_dir_all(&agent_dir);
    let mut run = start_placed(
        dir.path(),
        &topo,
        &hosts,
        ("out", &run_id),
        &["--stall-timeout", "8"],
    );
    // Until the agent's segments run: their config files exist on its "host".
    let started = Instant::now();
    while !agent_dir.join("segment-4.json").exists() {
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "the agent never started"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(settle);
    let segment_pids = processes_of(&run_id, "segment");
    if !settle.is_zero() {
        assert!(
            segment_pids.len() >= 2,
            "segments of the run: {segment_pids:?}"
        );
    }
    let signalled = Instant::now();
    match (loss, &netns) {
        // SAFETY: kill(2) on the agent's pid, a child of this test.
        (Loss::Signal(signal), _) => unsafe {
            libc::kill(b.pid() as i32, signal);
        },
        (Loss::Cut, Some(ns)) => ns.cut(),
        (Loss::Cut, None) => unreachable!("a cut needs its namespace"),
    }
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
    assert_eq!(
        out.status.code(),
        Some(1),
        "{what} {took:?} after the loss: {stderr}\n{}",
        String::from_utf8_lossy(&out.stdout)
    );
    assert!(
        stderr.contains(&format!("host \"{name}\"")) && stderr.contains(says),
        "the host is named and {says:?} said: {stderr}"
    );
    // Fail-over waits for the agent to come back until the stall deadline (8 s). Behind a
    // cut cable the coordinator's relay may be in a put that waits for room in zenoh's
    // queue to the lost host, which zenoh gives up after 5 s (`wait_before_close`): its
    // stop waits for that (seen under load: 13-14 s).
    let bound = match loss {
        Loss::Signal(_) => Duration::from_secs(11),
        Loss::Cut => Duration::from_secs(16),
    };
    assert!(took < bound, "stopped after {took:?}: {stderr}");
    let summary: serde_json::Value =
        serde_json::from_str(&read(&dir.path().join("out/summary.json"))).unwrap();
    assert_eq!(summary["complete"], false);
    // Unstop a stopped agent so that it notices its coordinator is gone (an agent behind
    // a cut cable notices by itself: no heartbeat for the lease).
    if let Loss::Signal(libc::SIGSTOP) = loss {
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
    if settle.is_zero() {
        // An agent killed before its segments ran leaves its own domain's files on its
        // host (nothing of that host is left to remove them): this host's are gone, and
        // the agent's go when it starts again.
        let left = files_of(&run_id);
        let (theirs, ours): (Vec<String>, Vec<String>) = left
            .into_iter()
            .partition(|f| f.contains(&format!("crawler-{name}.")));
        assert_eq!(ours, Vec::<String>::new());
        let again = Agent::start(&name);
        assert_eq!(
            files_of(&run_id),
            Vec::<String>::new(),
            "before: {theirs:?}"
        );
        drop(again);
    }
    assert_eq!(files_of(&run_id), Vec::<String>::new());
}

#[test]
fn a_killed_agent_stops_the_run_naming_the_host() {
    lost_agent(
        Loss::Signal(libc::SIGKILL),
        "killed",
        "with segments [3, 4]",
        Duration::from_millis(700),
    );
}

/// The same at once, most likely while the run is launched (as a loaded machine had it
/// for a terminated agent): the outputs are written all the same, with nothing computed,
/// and nothing of the run is left on the coordinator's host.
#[test]
fn an_agent_killed_at_the_start_stops_the_run_with_its_outputs() {
    lost_agent(
        Loss::Signal(libc::SIGKILL),
        "killed-at-start",
        "with segments [3, 4]",
        Duration::ZERO,
    );
}

/// An agent stopped by SIGTERM says so before it goes: the run stops at once, not after
/// the lease.
#[test]
fn a_terminated_agent_says_so_and_the_run_stops() {
    lost_agent(
        Loss::Signal(libc::SIGTERM),
        "terminated",
        "stopped by SIGTERM",
        Duration::from_millis(700),
    );
}

#[test]
fn a_silent_agent_stops_the_run_naming_the_host() {
    lost_agent(
        Loss::Signal(libc::SIGSTOP),
        "stopped",
        "with segments [3, 4]",
        Duration::from_millis(700),
    );
}

/// A real cut, not a silent process: the agent in a network namespace of its own, behind
/// a veth pair that goes down mid-run. The coordinator stops the run naming the host;
/// the agent, alive but cut off, ends its part when the coordinator's heartbeat stops.
#[test]
fn a_cut_cable_stops_the_run_naming_the_host_and_the_agent_cleans_up() {
    lost_agent(
        Loss::Cut,
        "cut",
        "with segments [3, 4]",
        Duration::from_millis(700),
    );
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
            &format!("{}: host \"b\"", connect_location(&hosts, "b")),
            &format!("busy with run {first_id}"),
        ],
    );
    let _ = first.kill();
    let _ = first.wait();

    // Nobody listens on a fresh port: exit 2, the host named at its `connect` line, and
    // its endpoint.
    let port = free_port();
    let nobody = dir.path().join("nobody.toml");
    std::fs::write(
        &nobody,
        format!("[[host]]\nname = \"far\"\nconnect = \"tcp/127.0.0.1:{port}\"\nsegments = [2]\n"),
    )
    .unwrap();
    unanswered(
        dir.path(),
        &topo,
        &nobody,
        &[],
        "far",
        &format!("tcp/127.0.0.1:{port}"),
    );
}

/// `crawler run TOPO --hosts HOSTS EXTRA...` in `dir` ends with exit 2: no agent answers
/// for host `name` at `endpoint`, the host named at its `connect` value.
fn unanswered(dir: &Path, topo: &Path, hosts: &Path, extra: &[&str], name: &str, endpoint: &str) {
    let mut args = vec![
        "run",
        topo.to_str().unwrap(),
        "--hosts",
        hosts.to_str().unwrap(),
    ];
    args.extend(extra);
    crawler(dir, &args).expect(
        2,
        &[
            &format!("{}: host \"{name}\"", connect_location(hosts, name)),
            &format!("no `crawler host` agent answers at {endpoint}"),
        ],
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
            connect_at: None,
        }],
        zenoh_config: None,
    };
    let remote = Remote::connect(&hosts).expect("the agent answers");
    let topo = coordinator::topology::load(&repo().join("topologies/chain4_direct.toml")).unwrap();
    let spec = coordinator::run::lockstep::specs(&topo)[1].clone();
    let other = RunId::new("someone-else").unwrap();
    let text = segment::ipc::Shm
        .segment_config(
            &other,
            &spec,
            None,
            vec![1, 3],
            segment::exchange::Setup {
                processes: 5,
                step_timeout: Duration::from_secs(10),
                open: false,
                failover: false,
                wall_rate: None,
            },
        )
        .unwrap();
    let config: segment::ipc::process::ProcessConfig = serde_json::from_str(&text).unwrap();
    let plan = |run: &str| segment::ipc::relay::RelayPlan {
        run: run.into(),
        host: Some("b".into()),
        services: Vec::new(),
        wake_out: Vec::new(),
        wake_in: Vec::new(),
        max_message: None,
    };
    let start = |run: &str, host: &str| StartRequest {
        run: run.into(),
        host: host.into(),
        segments: vec![config.clone()],
        chain: None,
        relay: plan(run),
        peers: vec![None],
        resume: Vec::new(),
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
    same_as_one_host("chain4_direct", 5.0, &[&b], &[&[2]], None);
}

/// Mutual TLS on loopback, made at run time in a temporary directory: a CA, the agents'
/// certificate (for 127.0.0.1 and localhost, for listening and for connecting: agents
/// connect to one another as well), the coordinator's client certificate, and a client
/// certificate of another CA; and the zenoh configs that use them.
struct Tls {
    _dir: tempfile::TempDir,
    /// The agents' `--zenoh-config`: listen and connect with the agents' certificate,
    /// require a client certificate of the CA.
    agent: PathBuf,
    /// The coordinator's `zenoh_config`: trust the CA, connect with its client
    /// certificate.
    coordinator: PathBuf,
    /// A coordinator that trusts the CA but has no client certificate.
    no_client_certificate: PathBuf,
    /// A coordinator whose client certificate another CA signed.
    other_ca: PathBuf,
}

impl Tls {
    fn new() -> Tls {
        use rcgen::ExtendedKeyUsagePurpose::{ClientAuth, ServerAuth};
        let dir = tempfile::tempdir().unwrap();
        // A file of `dir`, as a JSON5 string.
        let file = |name: &str, text: &str| -> String {
            let path = dir.path().join(name);
            std::fs::write(&path, text).unwrap();
            serde_json::to_string(path.to_str().unwrap()).unwrap()
        };
        let (ca_pem, issuer) = certificate_authority("crawler test CA");
        let (_, other) = certificate_authority("another CA");
        let ca = file("ca.pem", &ca_pem);
        let pair =
            |name: &str, issuer: &rcgen::Issuer<'_, rcgen::KeyPair>, names: &[&str], uses| {
                let (cert, key) = leaf_certificate(issuer, name, names, uses);
                (
                    file(&format!("{name}-cert.pem"), &cert),
                    file(&format!("{name}-key.pem"), &key),
                )
            };
        let agent = pair(
            "agent",
            &issuer,
            &["127.0.0.1", "localhost"],
            &[ServerAuth, ClientAuth],
        );
        let client = pair("coordinator", &issuer, &[], &[ClientAuth]);
        let stranger = pair("stranger", &other, &[], &[ClientAuth]);
        let config = |name: &str, keys: &[(&str, &str)]| -> PathBuf {
            let mut text = "{\n  transport: { link: { tls: {\n".to_string();
            for (k, v) in keys {
                text += &format!("    {k}: {v},\n");
            }
            text += "  } } },\n}\n";
            let path = dir.path().join(name);
            std::fs::write(&path, text).unwrap();
            path
        };
        // Trust the CA; connect with the certificate and key `pair`.
        fn connect_with<'a>(ca: &'a str, pair: &'a (String, String)) -> Vec<(&'a str, &'a str)> {
            vec![
                ("root_ca_certificate", ca),
                ("enable_mtls", "true"),
                ("connect_certificate", &pair.0),
                ("connect_private_key", &pair.1),
            ]
        }
        let mut agent_keys = connect_with(&ca, &agent);
        agent_keys.extend([
            ("listen_certificate", agent.0.as_str()),
            ("listen_private_key", agent.1.as_str()),
        ]);
        Tls {
            agent: config("agent.json5", &agent_keys),
            coordinator: config("coordinator.json5", &connect_with(&ca, &client)),
            no_client_certificate: config(
                "no-client-certificate.json5",
                &[("root_ca_certificate", ca.as_str())],
            ),
            other_ca: config("other-ca.json5", &connect_with(&ca, &stranger)),
            _dir: dir,
        }
    }
}

/// A self-signed CA: its certificate (PEM) and its issuer.
fn certificate_authority(name: &str) -> (String, rcgen::Issuer<'static, rcgen::KeyPair>) {
    let mut params = rcgen::CertificateParams::new(Vec::<String>::new()).unwrap();
    params
        .distinguished_name
        .push(rcgen::DnType::CommonName, name);
    params.is_ca = rcgen::IsCa::Ca(rcgen::BasicConstraints::Unconstrained);
    params.key_usages = vec![
        rcgen::KeyUsagePurpose::KeyCertSign,
        rcgen::KeyUsagePurpose::DigitalSignature,
    ];
    let key = rcgen::KeyPair::generate().unwrap();
    let cert = params.self_signed(&key).unwrap();
    (cert.pem(), rcgen::Issuer::new(params, key))
}

/// A certificate of `issuer` for the subject alternative `names` (IP addresses or DNS
/// names) and the extended key `uses`: (certificate, private key), PEM.
fn leaf_certificate(
    issuer: &rcgen::Issuer<'_, rcgen::KeyPair>,
    name: &str,
    names: &[&str],
    uses: &[rcgen::ExtendedKeyUsagePurpose],
) -> (String, String) {
    let names: Vec<String> = names.iter().map(|n| n.to_string()).collect();
    let mut params = rcgen::CertificateParams::new(names).unwrap();
    params
        .distinguished_name
        .push(rcgen::DnType::CommonName, name);
    params.key_usages = vec![rcgen::KeyUsagePurpose::DigitalSignature];
    params.extended_key_usages = uses.to_vec();
    params.use_authority_key_identifier_extension = true;
    let key = rcgen::KeyPair::generate().unwrap();
    let cert = params.signed_by(&key, issuer).unwrap();
    (cert.pem(), key.serialize_pem())
}

/// chain4_direct split 2+1+1 (segments 1-2 here, 3 on agent b, 4 on agent c) with agents
/// that listen only on `tls/` endpoints and require a client certificate of the test's CA:
/// every link of the run is mutual TLS (the coordinator's to each agent, and the agents'
/// to one another, which zenoh's gossip makes them open), and the bytes are those of one
/// host.
#[test]
fn chain4_split_2_1_1_over_mutual_tls_is_byte_identical_to_one_host() {
    let tls = Tls::new();
    let b = Agent::start_on("b", "tls", Some(&tls.agent));
    let c = Agent::start_on("c", "tls", Some(&tls.agent));
    same_as_one_host(
        "chain4_direct",
        20.0,
        &[&b, &c],
        &[&[3], &[4]],
        Some(&tls.coordinator),
    );
}

/// An agent that requires mutual TLS takes no run from a coordinator without a client
/// certificate, nor from one whose certificate another CA signed: exit 2 naming the host
/// at its `connect` line, before anything starts (no output, no process or file of the
/// run). The same agent then answers a coordinator with the right certificate.
#[test]
fn a_mutual_tls_agent_refuses_coordinators_without_its_client_certificate() {
    let tls = Tls::new();
    let b = Agent::start_on("b", "tls", Some(&tls.agent));
    let dir = tempfile::tempdir().unwrap();
    let topo = topology(dir.path(), "chain4_direct", 5.0);
    for (k, config) in [&tls.no_client_certificate, &tls.other_ca]
        .into_iter()
        .enumerate()
    {
        let hosts = hosts_file_with(dir.path(), Some(config), &[&b], &[&[3, 4]]);
        let run_id = format!("tls-refused-{}-{k}", std::process::id());
        let out = format!("out-{k}");
        let extra = ["--out", &out, "--quiet", "--run-id", &run_id];
        unanswered(dir.path(), &topo, &hosts, &extra, "b", &b.endpoint);
        assert!(
            !dir.path().join(&out).exists(),
            "{}: output written",
            config.display()
        );
        assert_eq!(processes_of(&run_id, ""), Vec::<u32>::new());
        assert_eq!(files_of(&run_id), Vec::<String>::new());
        let agent_dir = std::env::temp_dir().join(format!("crawler-host-b-{run_id}"));
        assert!(!agent_dir.exists(), "the agent started {run_id}");
        assert!(alive(b.pid()), "the agent ended");
    }
    // The refusals were the certificates': the agent answers, idle, over mutual TLS.
    let hosts = coordinator::hosts::load(
        &hosts_file_with(dir.path(), Some(&tls.coordinator), &[&b], &[&[3, 4]]),
        4,
    )
    .unwrap();
    if let Err(e) = coordinator::remote::Remote::connect(&hosts) {
        panic!("the right certificate is refused too: {e}");
    }
}
