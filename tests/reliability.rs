//! Failure paths of the real binary: a segment process killed or stopped mid-run, a killed
//! coordinator, Ctrl-C / SIGTERM, the files of crashed runs, concurrent and repeated runs,
//! and a diverging solver. Every wait is bounded.
//!
//! Every test of `crawler run` runs once per co-simulation scheme (`[time] scheme`): the
//! Jacobi scheme and the overlap scheme (waveform relaxation), as the two tests
//! `<test>::jacobi` and `<test>::overlap` of [`per_scheme!`] (the interrupts test has a row
//! per scheme instead).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

mod common;
use common::{children, client, read, repo, PULSE_INTO_2};

/// `crawler <cmd> <input> --out <out>`, more arguments to follow.
fn crawler(cmd: &str, input: &Path, out: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_crawler"));
    c.arg(cmd).arg(input).arg("--out").arg(out);
    c
}

/// Two tests, `<body>::jacobi` and `<body>::overlap`, each calling the function `body`
/// with its scheme (a module and a function may share a name).
macro_rules! per_scheme {
    ($($body:ident),* $(,)?) => {$(
        mod $body {
            #[test]
            fn jacobi() {
                super::$body("jacobi")
            }
            #[test]
            fn overlap() {
                super::$body("overlap")
            }
        }
    )*};
}

per_scheme!(
    a_killed_segment_stops_the_run_with_what_was_computed,
    repeated_distributed_runs_are_byte_identical,
    a_stopped_segment_is_reported_as_a_stall,
    ctrl_z_stops_and_fg_resumes_the_whole_run,
    the_files_of_crashed_runs_are_removed_and_live_run_ids_refused,
    four_concurrent_runs_succeed_with_the_in_process_results,
    segments_stop_when_the_coordinator_is_killed,
    killed_segments_are_respawned_and_the_run_is_byte_identical,
    two_kills_at_once_and_a_kill_during_respawn_change_nothing,
    a_steered_open_run_survives_kills_with_the_bits_of_its_replay,
    a_segment_dead_in_its_last_window_finds_its_finished_neighbours,
);

/// A bundled topology `name` with `t_end` in place of its own and `scheme = "<scheme>"`
/// inserted right after its `[time]` line, written to `tmp/<file>`.
fn with_t_end(tmp: &Path, name: &str, scheme: &str, t_end: f64, file: &str) -> PathBuf {
    let original = read(&repo().join(format!("topologies/{name}.toml")));
    let text: String = original
        .lines()
        .map(|l| match l {
            _ if l.starts_with("t_end =") => format!("t_end = {t_end:?}\n"),
            "[time]" => format!("[time]\nscheme = \"{scheme}\"\n"),
            _ => format!("{l}\n"),
        })
        .collect();
    for line in [
        format!("t_end = {t_end:?}\n"),
        format!("scheme = \"{scheme}\"\n"),
    ] {
        assert!(text.contains(&line), "{name}: no `{}` line", line.trim());
    }
    let path = tmp.join(file);
    std::fs::write(&path, text).unwrap();
    path
}

/// The summary of the run that wrote `out`, checked to be of `scheme` (so that a topology
/// whose scheme line were ignored would not test one scheme twice).
fn summary_of(out: &Path, scheme: &str) -> Value {
    let s: Value = serde_json::from_str(&read(&out.join("summary.json"))).unwrap();
    assert_eq!(s["coupling"]["scheme"], scheme, "{}", out.display());
    s
}

/// The scheme a segment process runs, from its config (the overlap scheme's has an
/// `overlap` job).
fn scheme_of(segment_pid: u32) -> &'static str {
    let cmd = std::fs::read_to_string(format!("/proc/{segment_pid}/cmdline")).unwrap();
    let config = cmd
        .split('\0')
        .skip_while(|&a| a != "--config")
        .nth(1)
        .expect("a segment process has a --config");
    let config: Value = serde_json::from_str(&read(Path::new(config))).unwrap();
    match config.get("overlap") {
        Some(_) => "overlap",
        None => "jacobi",
    }
}

/// `crawler run` of a long chain4_direct (t_end 4000) in `scheme` writing into `tmp/out`,
/// once its four segment processes are running: the coordinator and the segments' pids.
fn start_long_run(
    tmp: &Path,
    scheme: &str,
    stdio: fn() -> Stdio,
) -> (std::process::Child, Vec<u32>) {
    start_long_run_with(tmp, scheme, stdio, &[])
}

/// [`start_long_run`] with more arguments for `crawler run`.
fn start_long_run_with(
    tmp: &Path,
    scheme: &str,
    stdio: fn() -> Stdio,
    extra: &[&str],
) -> (std::process::Child, Vec<u32>) {
    let topo = with_t_end(tmp, "chain4_direct", scheme, 4000.0, "long.toml");
    let out = tmp.join("out");
    let crawler = crawler("run", &topo, &out)
        .arg("--quiet")
        .args(extra)
        .stdout(stdio())
        .stderr(stdio())
        .spawn()
        .unwrap();
    let start = Instant::now();
    let kids = loop {
        let k = children(crawler.id());
        if k.len() == 4 || start.elapsed() > Duration::from_secs(20) {
            break k;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    assert_eq!(kids.len(), 4, "segment processes: {kids:?}");
    assert_eq!(scheme_of(kids[0]), scheme);
    (crawler, kids)
}

/// Without fail-over (`--max-restarts 0`) a killed segment ends the run.
fn a_killed_segment_stops_the_run_with_what_was_computed(scheme: &str) {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let (mut crawler, kids) =
        start_long_run_with(tmp.path(), scheme, Stdio::piped, &["--max-restarts", "0"]);
    // Let the segments step a little.
    std::thread::sleep(Duration::from_millis(700));
    let victim = kids[2];
    let killed = Instant::now();
    assert!(Command::new("kill")
        .args(["-9", &victim.to_string()])
        .status()
        .unwrap()
        .success());
    // The coordinator must notice, stop the others and exit 1 (bounded wait).
    let status = loop {
        if let Some(s) = crawler.try_wait().unwrap() {
            break s;
        }
        if killed.elapsed() > Duration::from_secs(30) {
            let _ = crawler.kill();
            panic!("crawler run did not stop after a segment was killed");
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    let took = killed.elapsed();
    let output = crawler.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    println!("stopped {took:?} after the kill: {stderr}");
    assert_eq!(status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains(&format!("pid {victim}")) && stderr.contains("died"),
        "{stderr}"
    );
    assert!(
        stderr.contains("steps (t = "),
        "the failure names the step and time: {stderr}"
    );
    let s = summary_of(&out, scheme);
    assert_eq!(s["complete"], false);
    assert!(
        s["final"]["t"].as_f64().unwrap() > 0.0,
        "what was computed is kept"
    );
    assert_eq!(
        s["distributed"]["leftovers"].as_array().unwrap().len(),
        0,
        "{}",
        s["distributed"]
    );
    for k in kids {
        if let Ok(cmd) = std::fs::read_to_string(format!("/proc/{k}/cmdline")) {
            assert!(
                !cmd.contains("--config"),
                "segment process {k} survived: {cmd}"
            );
        }
    }
    let run = s["distributed"]["run_id"].as_str().unwrap();
    for e in std::fs::read_dir("/dev/shm").unwrap().flatten() {
        assert!(
            !e.file_name().to_string_lossy().contains(run),
            "{:?} is left",
            e.file_name()
        );
    }
}

#[test]
fn a_diverging_run_names_the_time_and_keeps_its_outputs() {
    let tmp = tempfile::tempdir().unwrap();
    // The pulse on segment 2 is also in segment 1's sub-chain (a ghost) in the overlap
    // scheme, whose sweeps integrate segment 1 first: either segment may be named.
    for (method, scheme, named) in [
        ("coupled", "jacobi", None),
        ("lockstep", "jacobi", Some("segment 2")),
        (
            "lockstep",
            "overlap",
            Some("the overlap scheme failed: segment "),
        ),
    ] {
        let topo = tmp.path().join(format!("diverge-{scheme}.toml"));
        std::fs::write(
            &topo,
            format!(
                "name = \"diverge\"\nsegments = 2\n[time]\nt_end = 50.0\nscheme = \"{scheme}\"\n\
                 [[segment]]\nid = 1\nv0 = 2.0\n\
                 [[stimulus]]\nsegment = 2\nstart = 5.0\nend = 6.0\ncurrent = 1e308\n"
            ),
        )
        .unwrap();
        let out = tmp.path().join(format!("{method}-{scheme}"));
        let o = crawler("simulate", &topo, &out)
            .args(["--method", method])
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{method}: {stderr}");
        assert!(!stderr.contains("panicked"), "{stderr}");
        assert!(
            stderr.contains("t = 5"),
            "{method}: the failure names the time: {stderr}"
        );
        if let Some(named) = named {
            assert!(
                stderr.contains(named),
                "the failure names the segment: {stderr}"
            );
        }
        let s: Value = serde_json::from_str(&read(&out.join("summary.json"))).unwrap();
        assert_eq!(s["complete"], false);
        let t = s["final"]["t"].as_f64().unwrap();
        assert!((4.9..=5.0).contains(&t), "{method}: stopped at t = {t}");
        assert!(
            read(&out.join("trajectory.csv")).lines().count() > 90,
            "rows before the failure are kept"
        );
    }
}

fn repeated_distributed_runs_are_byte_identical(scheme: &str) {
    let tmp = tempfile::tempdir().unwrap();
    let topo = with_t_end(tmp.path(), "chain4_retrograde", scheme, 20.0, "short.toml");
    let mut first: Option<(String, String)> = None;
    for k in 0..10 {
        let out = tmp.path().join(format!("o{k}"));
        let o = crawler("run", &topo, &out).arg("--quiet").output().unwrap();
        assert_eq!(
            o.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        summary_of(&out, scheme);
        let files = (
            read(&out.join("trajectory.csv")),
            read(&out.join("events.csv")),
        );
        match &first {
            None => first = Some(files),
            Some(f) => assert!(*f == files, "run {k} differs from run 0"),
        }
    }
}

/// The run id of a segment process, from its config path
/// (`/tmp/crawler-run-<id>/segment-<i>.json`).
fn run_id_of(segment_pid: u32) -> String {
    let cmd = std::fs::read_to_string(format!("/proc/{segment_pid}/cmdline")).unwrap();
    cmd.split('\0')
        .find_map(|a| a.split("crawler-run-").nth(1))
        .and_then(|r| r.split('/').next())
        .expect("a run id in the segment's config path")
        .to_string()
}

/// The files of run `run` in /dev/shm.
fn shm_files(run: &str) -> Vec<String> {
    let prefix = format!("crawler.{run}.");
    std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(&prefix))
        .collect()
}

/// Whether process `pid` exists and is not a zombie.
fn alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .is_ok_and(|s| !s.rsplit_once(") ").is_some_and(|r| r.1.starts_with('Z')))
}

/// Wait (at most `limit`) for `child` to exit; kill it and fail past the limit.
fn wait_exit(child: &mut std::process::Child, limit: Duration, what: &str) {
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > limit {
            let _ = child.kill();
            panic!("{what} did not stop within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Send `signal` (a `kill -<signal>` name) to `pid`.
fn signal(pid: u32, signal: &str) {
    assert!(Command::new("kill")
        .args([&format!("-{signal}"), &pid.to_string()])
        .status()
        .unwrap()
        .success());
}

/// Wait until process `pid` catches SIGINT and SIGTERM (bits 2 and 15 of `SigCgt` in
/// /proc/<pid>/status): a signal sent before would kill it with the default action.
fn wait_for_handlers(pid: u32) {
    let start = Instant::now();
    loop {
        let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
        let caught = status
            .lines()
            .find_map(|l| l.strip_prefix("SigCgt:"))
            .and_then(|m| u64::from_str_radix(m.trim(), 16).ok())
            .unwrap_or(0);
        let want = (1 << (2 - 1)) | (1 << (15 - 1));
        if caught & want == want {
            return;
        }
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "process {pid} never installed its SIGINT/SIGTERM handlers"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// After a run stopped early: no segment process left, no shared-memory file of the run.
fn nothing_left_of(run: &str, kids: &[u32]) {
    for &k in kids {
        if let Ok(cmd) = std::fs::read_to_string(format!("/proc/{k}/cmdline")) {
            assert!(
                !cmd.contains("--config") || !alive(k),
                "segment process {k} survived: {cmd}"
            );
        }
    }
    assert_eq!(shm_files(run), Vec::<String>::new(), "files of run {run}");
}

fn a_stopped_segment_is_reported_as_a_stall(scheme: &str) {
    let tmp = tempfile::tempdir().unwrap();
    let (mut crawler, kids, run) = start_stepping_with_stall_timeout_1(tmp.path(), scheme);
    let victim = kids[1];
    signal(victim, "STOP");
    wait_exit(&mut crawler, Duration::from_secs(30), "crawler run");
    let o = crawler.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    println!("{stderr}");
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("stalled")
            && stderr.contains("stopped (SIGSTOP): segment 2")
            && stderr.contains(&format!("pid {victim}"))
            && stderr.contains("at step "),
        "the stall names the stopped segment, its pid and step: {stderr}"
    );
    let s = summary_of(&tmp.path().join("out"), scheme);
    assert_eq!(s["complete"], false);
    assert!(s["final"]["t"].as_f64().unwrap() > 0.0);
    assert_eq!(s["distributed"]["stall_timeout_seconds"], 1.0);
    nothing_left_of(&run, &kids);
}

/// [`start_long_run_with`] `--stall-timeout 1`, half a second into the stepping: the
/// coordinator, the segments' pids and the run id.
fn start_stepping_with_stall_timeout_1(
    tmp: &Path,
    scheme: &str,
) -> (std::process::Child, Vec<u32>, String) {
    let (crawler, kids) = start_long_run_with(tmp, scheme, Stdio::piped, &["--stall-timeout", "1"]);
    std::thread::sleep(Duration::from_millis(500));
    let run = run_id_of(kids[0]);
    (crawler, kids, run)
}

/// The state letter of a process (`T` when stopped).
fn state(pid: u32) -> char {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .ok()
        .and_then(|s| s.rsplit_once(") ").and_then(|r| r.1.chars().next()))
        .unwrap_or('?')
}

/// Ctrl-Z (SIGTSTP) of the coordinator stops its segments too, and SIGCONT resumes them
/// all; the time spent stopped counts against neither the stall deadline (1 s here) nor
/// the segments' input deadline (2 x 1 + 5 = 7 s): after 8 s stopped the run goes on.
fn ctrl_z_stops_and_fg_resumes_the_whole_run(scheme: &str) {
    let tmp = tempfile::tempdir().unwrap();
    let (mut crawler, kids, run) = start_stepping_with_stall_timeout_1(tmp.path(), scheme);
    signal(crawler.id(), "TSTP");
    let start = Instant::now();
    while !kids.iter().chain([&crawler.id()]).all(|&p| state(p) == 'T') {
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "not all stopped: {:?}",
            kids.iter().map(|&k| state(k)).collect::<Vec<_>>()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_secs(8));
    signal(crawler.id(), "CONT");
    std::thread::sleep(Duration::from_millis(1500));
    assert!(
        crawler.try_wait().unwrap().is_none(),
        "the run ended after the pause"
    );
    assert!(
        kids.iter().all(|&k| alive(k) && state(k) != 'T'),
        "segments resumed: {:?}",
        kids.iter().map(|&k| state(k)).collect::<Vec<_>>()
    );
    signal(crawler.id(), "INT");
    wait_exit(&mut crawler, Duration::from_secs(30), "crawler run");
    let o = crawler.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(130), "{stderr}");
    assert!(stderr.contains("interrupted by SIGINT"), "{stderr}");
    assert_eq!(
        summary_of(&tmp.path().join("out"), scheme)["complete"],
        false
    );
    nothing_left_of(&run, &kids);
}

/// A sweep whose first point ends at once and whose other points would run for minutes.
fn slow_sweep(tmp: &Path) -> PathBuf {
    let base = read(&repo().join("topologies/chain8_direct.toml"));
    std::fs::write(tmp.join("base.toml"), base).unwrap();
    let sweep = tmp.join("slow.toml");
    std::fs::write(
        &sweep,
        "base = \"base.toml\"\n[[key]]\nname = \"time.t_end\"\nvalues = [10.0, 1e6, 1e6, 1e6]\n",
    )
    .unwrap();
    sweep
}

#[test]
fn interrupts_stop_simulate_run_and_sweep_gracefully() {
    let tmp = tempfile::tempdir().unwrap();
    let long = |scheme| {
        with_t_end(
            tmp.path(),
            "chain4_direct",
            scheme,
            400000.0,
            &format!("long-{scheme}.toml"),
        )
    };
    // The coupled solver has no scheme; the lockstep ones run each scheme in one process
    // (simulate) and with a process per segment (run).
    let cases: [(&str, &str, &[&str], &str, i32); 7] = [
        ("jacobi", "simulate", &["--method", "coupled"], "INT", 130),
        ("jacobi", "simulate", &["--method", "lockstep"], "TERM", 143),
        ("overlap", "simulate", &["--method", "lockstep"], "INT", 130),
        ("jacobi", "run", &["--quiet"], "INT", 130),
        ("jacobi", "run", &["--quiet"], "TERM", 143),
        ("overlap", "run", &["--quiet"], "INT", 130),
        ("overlap", "run", &["--quiet"], "TERM", 143),
    ];
    for (k, (scheme, cmd, extra, sig, code)) in cases.iter().enumerate() {
        let out = tmp.path().join(format!("o{k}"));
        let mut child = crawler(cmd, &long(scheme), &out)
            .args(*extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        wait_for_handlers(child.id());
        let started = Instant::now();
        while *cmd == "run" && children(child.id()).len() < 4 {
            assert!(
                started.elapsed() < Duration::from_secs(20),
                "{cmd}: no segments"
            );
            std::thread::sleep(Duration::from_millis(10));
        }
        // Let it compute something (the outputs must then hold it).
        std::thread::sleep(Duration::from_millis(1000));
        let kids = children(child.id());
        let run = kids.first().map(|&p| run_id_of(p));
        signal(child.id(), sig);
        wait_exit(&mut child, Duration::from_secs(30), cmd);
        let o = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        let what = format!("{cmd} {extra:?} {scheme} SIG{sig}");
        assert_eq!(o.status.code(), Some(*code), "{what}: {stderr}");
        assert!(
            stderr.contains(&format!("interrupted by SIG{sig}")),
            "{what}: {stderr}"
        );
        let s: Value = serde_json::from_str(&read(&out.join("summary.json"))).unwrap();
        if *extra != ["--method", "coupled"] {
            assert_eq!(s["coupling"]["scheme"], *scheme, "{what}");
        }
        assert_eq!(s["complete"], false, "{what}");
        let t = s["final"]["t"].as_f64().unwrap();
        assert!(t > 0.0 && t < 400000.0, "{what}: stopped at t = {t}");
        // The trajectory is flushed up to where the run stopped (sample_every = 0.05).
        let rows = read(&out.join("trajectory.csv")).lines().count() - 1;
        assert!(
            (rows as f64 - t / 0.05).abs() <= 2.0,
            "{what}: {rows} rows up to t = {t}"
        );
        if let Some(run) = run {
            assert_eq!(kids.len(), 4, "{what}");
            nothing_left_of(&run, &kids);
        }
    }

    // A sweep keeps its finished rows.
    let sweep = slow_sweep(tmp.path());
    let out = tmp.path().join("sweep-out");
    let mut child = crawler("sweep", &sweep, &out)
        .args(["--jobs", "1", "--quiet"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_for_handlers(child.id());
    std::thread::sleep(Duration::from_millis(1500));
    signal(child.id(), "INT");
    wait_exit(&mut child, Duration::from_secs(30), "sweep");
    let o = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(130), "{stderr}");
    let csv = read(&out.join("sweep.csv"));
    let records = coordinator::output::read_csv(&csv).expect("sweep.csv is CSV");
    let status: Vec<&str> = records.iter().skip(1).map(|(_, r)| &r[2]).collect();
    assert_eq!(
        status,
        ["ok", "interrupted", "skipped", "skipped"],
        "the finished row is kept, the running one stopped, the rest not run\n{csv}"
    );
    let j: Value = serde_json::from_str(&read(&out.join("sweep.json"))).unwrap();
    assert_eq!(j["complete"], false);
    assert_eq!(j["interrupted"], "SIGINT");
}

fn the_files_of_crashed_runs_are_removed_and_live_run_ids_refused(scheme: &str) {
    let tmp = tempfile::tempdir().unwrap();
    let short = with_t_end(tmp.path(), "chain4_direct", scheme, 20.0, "short.toml");
    let run_short = |out: &str, extra: &[&str]| {
        crawler("run", &short, &tmp.path().join(out))
            .arg("--quiet")
            .args(extra)
            .output()
            .unwrap()
    };
    let run_ok = |out: &str, extra: &[&str]| {
        let o = run_short(out, extra);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(0), "{stderr}");
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    // Crash two runs, one with a fresh id and one with a given id: kill -9 the coordinator
    // and its segments at once, so nobody cleans up.
    // One given id per scheme: the two schemes' tests run concurrently in this process.
    let given = format!("crash-{scheme}-{}", std::process::id());
    let mut crashed = Vec::new();
    for extra in [vec![], vec!["--run-id", given.as_str()]] {
        let (mut crawler, kids) = start_long_run_with(tmp.path(), scheme, Stdio::piped, &extra);
        std::thread::sleep(Duration::from_millis(300));
        let run = run_id_of(kids[0]);
        if extra.is_empty() {
            // While it is alive its id is refused (exit 2), and nothing of it is touched.
            let o = run_short("clash", &["--run-id", &run]);
            let stderr = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "{stderr}");
            assert!(stderr.contains("in use by a live run"), "{stderr}");
            assert!(!tmp.path().join("clash").exists());
        } else {
            assert_eq!(run, given);
        }
        // Stop the segments first (so they cannot clean up, and the coordinator cannot
        // reap one it sees die and kill the rest before `kill` reaches them), then kill
        // the coordinator, then the segments.
        for &k in &kids {
            signal(k, "STOP");
        }
        signal(crawler.id(), "9");
        for &k in &kids {
            signal(k, "9");
        }
        crawler.wait().unwrap();
        let start = Instant::now();
        while kids.iter().any(|&k| alive(k)) {
            assert!(start.elapsed() < Duration::from_secs(10));
            std::thread::sleep(Duration::from_millis(10));
        }
        assert!(
            shm_files(&run).len() >= 4,
            "a crashed run leaves its files (else this test shows nothing)"
        );
        crashed.push(run);
    }
    // The next run with a fresh id removes the dead run's files (and not the given id's
    // run, which is dead too but has no coordinator pid in its id: it is swept only after
    // a quiet period, or by a run that reuses the id).
    let stdout = run_ok("next", &[]);
    // Concurrent tests' runs sweep too, so this run may find the files already gone; once
    // it is done they must be.
    println!("{stdout}");
    assert_eq!(shm_files(&crashed[0]), Vec::<String>::new());
    assert!(!std::env::temp_dir()
        .join(format!("crawler-run-{}", crashed[0]))
        .exists());
    // Reusing the crashed run's id: its files are removed first, and the run joins none of
    // the old services: its outputs equal those of a run under a fresh id.
    let stdout = run_ok("reused", &["--run-id", &given]);
    assert!(stdout.contains(&given), "{stdout}");
    summary_of(&tmp.path().join("reused"), scheme);
    for f in ["trajectory.csv", "events.csv"] {
        assert!(
            read(&tmp.path().join("reused").join(f)) == read(&tmp.path().join("next").join(f)),
            "{f} of the reused id differs from a fresh run"
        );
    }
    assert_eq!(shm_files(&given), Vec::<String>::new());
}

fn four_concurrent_runs_succeed_with_the_in_process_results(scheme: &str) {
    let tmp = tempfile::tempdir().unwrap();
    let names = [
        "chain4_direct",
        "chain4_direct",
        "chain4_retrograde",
        "chain8_antiphase",
    ];
    for name in names {
        with_t_end(tmp.path(), name, scheme, 30.0, &format!("{name}.toml"));
    }
    let topo = |name: &str| tmp.path().join(format!("{name}.toml"));
    let runs: Vec<std::process::Child> = names
        .iter()
        .enumerate()
        .map(|(k, name)| {
            crawler("run", &topo(name), &tmp.path().join(format!("run{k}")))
                .arg("--quiet")
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for (k, r) in runs.into_iter().enumerate() {
        let o = r.wait_with_output().unwrap();
        assert_eq!(
            o.status.code(),
            Some(0),
            "run {k}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    let files = |dir: &str| {
        let d = tmp.path().join(dir);
        (read(&d.join("trajectory.csv")), read(&d.join("events.csv")))
    };
    assert!(
        files("run0") == files("run1"),
        "the two identical runs differ"
    );
    // Correct: each equals the in-process lockstep of its topology, byte for byte.
    for (k, name) in names.iter().enumerate().skip(1) {
        let out = tmp.path().join(format!("local{k}"));
        let o = crawler("simulate", &topo(name), &out)
            .args(["--method", "lockstep"])
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(0));
        summary_of(&out, scheme);
        summary_of(&tmp.path().join(format!("run{k}")), scheme);
        assert!(
            files(&format!("run{k}")) == files(&format!("local{k}")),
            "run {k} ({name}) differs from its in-process lockstep"
        );
    }
    let s = summary_of(&tmp.path().join("run3"), scheme);
    assert_eq!(s["segments"], 8);
    assert_eq!(s["complete"], true);
}

fn segments_stop_when_the_coordinator_is_killed(scheme: &str) {
    let tmp = tempfile::tempdir().unwrap();
    let (mut crawler, kids) = start_long_run(tmp.path(), scheme, Stdio::null);
    std::thread::sleep(Duration::from_millis(500));
    let run = run_id_of(kids[0]);
    // Shared memory of a live run is owner-only (the 16-byte node-id counter
    // `*.global_mgmt` is iceoryx2's one world-readable file, docs/transport.md pitfall 5).
    use std::os::unix::fs::PermissionsExt;
    let prefix = format!("crawler.{run}.");
    let mut data = 0;
    for e in std::fs::read_dir("/dev/shm").unwrap().flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if !name.starts_with(&prefix) || name.ends_with(".global_mgmt") {
            continue;
        }
        let mode = e.metadata().unwrap().permissions().mode() & 0o777;
        assert_eq!(mode & 0o077, 0, "/dev/shm/{name} has mode {mode:o}");
        data += name.ends_with(".data") as usize;
    }
    assert!(
        data >= 4,
        "the run's data segments are in /dev/shm ({data} found)"
    );
    crawler.kill().unwrap();
    crawler.wait().unwrap();
    let killed = Instant::now();
    let alive = |k: &u32| {
        std::fs::read_to_string(format!("/proc/{k}/stat"))
            .is_ok_and(|s| !s.rsplit_once(") ").is_some_and(|r| r.1.starts_with('Z')))
    };
    while kids.iter().any(alive) {
        assert!(
            killed.elapsed() < Duration::from_secs(10),
            "segment processes still running 10 s after the coordinator died"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    // Designed to take ~0.1-0.3 s (parent check every 100 ms, peer liveness every 200 ms);
    // only the 10 s bound above is asserted (no timing assertions in tests).
    println!(
        "all segments gone {:?} after the coordinator",
        killed.elapsed()
    );
    for e in std::fs::read_dir("/dev/shm").unwrap().flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        assert!(
            !name.starts_with(&prefix),
            "/dev/shm/{name} is left by run {run}"
        );
    }
    let _ = std::fs::remove_dir_all(std::env::temp_dir().join(format!("crawler-run-{run}")));
}

/// A small deterministic generator (xorshift64*): the seeded kills of the fail-over tests.
struct Seeded(u64);

impl Seeded {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// Uniform in `lo..hi`.
    fn below(&mut self, lo: u64, hi: u64) -> u64 {
        lo + self.next() % (hi - lo)
    }
}

/// The segment processes of the coordinator `pid`, by segment id (from their configs'
/// names), as `(id, pid)`.
fn segments_by_id(pid: u32) -> Vec<(usize, u32)> {
    let mut out: Vec<(usize, u32)> = children(pid)
        .into_iter()
        .filter_map(|k| {
            let cmd = std::fs::read_to_string(format!("/proc/{k}/cmdline")).ok()?;
            let id = cmd
                .split('\0')
                .find_map(|a| {
                    a.rsplit('/')
                        .next()?
                        .strip_prefix("segment-")?
                        .strip_suffix(".json")
                })?
                .parse()
                .ok()?;
            alive(k).then_some((id, k))
        })
        .collect();
    out.sort_unstable();
    out
}

/// A fail-over run of `topo` (overlap scheme) into `out`, killing (SIGKILL) the segments
/// `kill(seed)` picks once the run has stepped for the delay it gives: the run's exit
/// status, its stderr, and the pids killed.
fn killed_run(
    topo: &Path,
    out: &Path,
    run_id: &str,
    extra: &[&str],
    mut kill: impl FnMut(u32, &mut Vec<u32>),
) -> (std::process::ExitStatus, String, Vec<u32>) {
    let err = out.with_extension("stderr");
    let mut crawler = crawler("run", topo, out)
        .args(["--quiet", "--run-id", run_id])
        .args(extra)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&err).unwrap())
        .spawn()
        .unwrap();
    let mut killed = Vec::new();
    kill(crawler.id(), &mut killed);
    wait_exit(
        &mut crawler,
        Duration::from_secs(60),
        "a run with fail-over",
    );
    let status = crawler.wait().unwrap();
    (status, read(&err), killed)
}

/// Wait (at most 20 s) until the coordinator `pid` has `n` live segment processes.
fn wait_segments(pid: u32, n: usize) -> Vec<(usize, u32)> {
    let start = Instant::now();
    loop {
        let s = segments_by_id(pid);
        if s.len() == n || start.elapsed() > Duration::from_secs(20) {
            return s;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// chain4_direct (`scheme`, t_end 150) in `tmp`, and its undisturbed run's output
/// directory.
fn undisturbed(tmp: &Path, scheme: &str) -> (PathBuf, PathBuf) {
    undisturbed_until(tmp, scheme, 150.0)
}

/// [`undisturbed`] with `t_end`.
fn undisturbed_until(tmp: &Path, scheme: &str, t_end: f64) -> (PathBuf, PathBuf) {
    let topo = with_t_end(tmp, "chain4_direct", scheme, t_end, "c4.toml");
    let reference = tmp.join("reference");
    assert!(crawler("run", &topo, &reference)
        .arg("--quiet")
        .stdout(Stdio::null())
        .status()
        .unwrap()
        .success());
    (topo, reference)
}

/// Fail-over that changes nothing: chain4_direct (t_end 150), one segment process killed
/// with SIGKILL at a seeded random moment, 20 times (overlap scheme; 12 times, Jacobi):
/// every run completes with trajectory.csv and events.csv byte-identical to the
/// undisturbed run, its summary lists the restart (segment, pid, signal 9, step, time,
/// wall seconds lost), and nothing of it is left (processes, shared-memory files).
fn killed_segments_are_respawned_and_the_run_is_byte_identical(scheme: &str) {
    let tmp = tempfile::tempdir().unwrap();
    let (topo, reference) = undisturbed(tmp.path(), scheme);
    let runs = if scheme == "jacobi" { 12 } else { 20 };
    let files = ["trajectory.csv", "events.csv"];
    let want: Vec<Vec<u8>> = files
        .iter()
        .map(|f| std::fs::read(reference.join(f)).unwrap())
        .collect();
    let mut rng = Seeded(0x5eed_f00d);
    let mut restarted = 0;
    for i in 0..runs {
        let out = tmp.path().join(format!("killed{i}"));
        let run_id = format!("fo-{scheme}-{}-{i}", std::process::id());
        let (victim, delay) = (rng.below(1, 5) as usize, rng.below(30, 400));
        let (status, stderr, killed) = killed_run(&topo, &out, &run_id, &[], |pid, killed| {
            let segs = wait_segments(pid, 4);
            std::thread::sleep(Duration::from_millis(delay));
            if let Some(&(_, k)) = segs.iter().find(|(id, _)| *id == victim) {
                signal(k, "KILL");
                killed.push(k);
            }
        });
        assert!(
            status.success(),
            "run {i} (segment {victim} after {delay} ms): {stderr}"
        );
        for (f, want) in files.iter().zip(&want) {
            assert!(
                &std::fs::read(out.join(f)).unwrap() == want,
                "run {i} (segment {victim} killed after {delay} ms): {f} differs\n{stderr}"
            );
        }
        let s = summary_of(&out, scheme);
        let restarts = s["distributed"]["restarts"].as_array().unwrap();
        if !restarts.is_empty() {
            restarted += 1;
            let r = &restarts[0];
            assert_eq!(r["segment"], victim);
            assert_eq!(r["pid"], killed[0]);
            assert_eq!(r["signal"], 9);
            assert!(
                r["step"].as_u64().is_some() && r["t"].as_f64().is_some(),
                "{r}"
            );
            assert!(
                r["wall_seconds_lost"].as_f64().is_some_and(|w| w > 0.0),
                "{r}"
            );
            assert!(stderr.contains("respawned from its checkpoint"), "{stderr}");
        }
        nothing_left_of(&run_id, &killed);
    }
    // A kill that comes after the run has ended restarts nothing; most must not.
    assert!(
        restarted >= runs * 3 / 4,
        "only {restarted} of {runs} kills hit a running segment"
    );
}

/// Fail-over at the very end: segment 2 of chain4_direct (t_end 2, 200 steps) aborts just
/// before it reports its last step, after it published its last round messages, so its
/// neighbours finish their last step before it is respawned (the fault hook
/// `CRAWLER_FAULT_ABORT_AT`). The respawned one repeats its last window with its
/// neighbours' messages of it, which only neighbours still there (waiting for the finish
/// signal) hand over: the run completes with the undisturbed run's bytes and one restart.
/// (Neighbours that exited after their last step left it waiting until the stall
/// deadline: a CI run of `bench soak --kill-every` failed so.)
fn a_segment_dead_in_its_last_window_finds_its_finished_neighbours(scheme: &str) {
    let tmp = tempfile::tempdir().unwrap();
    let (topo, reference) = undisturbed_until(tmp.path(), scheme, 2.0);
    let out = tmp.path().join("out");
    let run_id = format!("fo-end-{scheme}-{}", std::process::id());
    let output = crawler("run", &topo, &out)
        .args(["--quiet", "--run-id", &run_id])
        .env("CRAWLER_FAULT_ABORT_AT", "2:199")
        .stdout(Stdio::null())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{stderr}");
    for f in ["trajectory.csv", "events.csv"] {
        assert!(
            std::fs::read(out.join(f)).unwrap() == std::fs::read(reference.join(f)).unwrap(),
            "{f} differs\n{stderr}"
        );
    }
    let s = summary_of(&out, scheme);
    assert_eq!(s["complete"], true);
    let restarts = s["distributed"]["restarts"].as_array().unwrap();
    assert_eq!(restarts.len(), 1, "{restarts:?}");
    assert_eq!(restarts[0]["segment"], 2);
    assert_eq!(restarts[0]["signal"], 6, "aborted: {restarts:?}");
    let step = restarts[0]["step"].as_u64().unwrap();
    assert!(
        (180..200).contains(&step),
        "reported before it died: {step}"
    );
    nothing_left_of(&run_id, &[]);
}

/// Two segment processes killed at once, then a respawned one killed again at once (during
/// its own respawn): the run still completes with the undisturbed run's bytes; with
/// `--max-restarts 1`, a segment that dies twice at the same checkpoint ends the run as a
/// dead segment does, naming the restarts.
fn two_kills_at_once_and_a_kill_during_respawn_change_nothing(scheme: &str) {
    let tmp = tempfile::tempdir().unwrap();
    let (topo, reference) = undisturbed(tmp.path(), scheme);
    // The run completed with the undisturbed run's bytes after `restarts` restarts, and
    // nothing of it is left.
    let survived = |out: &Path,
                    id: &str,
                    status: std::process::ExitStatus,
                    stderr: &str,
                    killed: &[u32],
                    restarts: usize| {
        assert!(status.success(), "{stderr}");
        for f in ["trajectory.csv", "events.csv"] {
            assert!(
                std::fs::read(out.join(f)).unwrap() == std::fs::read(reference.join(f)).unwrap(),
                "{f} differs from the undisturbed run's"
            );
        }
        let s = summary_of(out, scheme);
        assert_eq!(
            s["distributed"]["restarts"].as_array().unwrap().len(),
            restarts
        );
        nothing_left_of(id, killed);
    };
    // Segments 2 and 3 at once.
    let out = tmp.path().join("two");
    let id = format!("fo2-{scheme}-{}", std::process::id());
    let (status, stderr, killed) = killed_run(&topo, &out, &id, &[], |pid, killed| {
        let segs = wait_segments(pid, 4);
        std::thread::sleep(Duration::from_millis(150));
        for &(_, k) in &segs[1..3] {
            signal(k, "KILL");
            killed.push(k);
        }
    });
    survived(&out, &id, status, &stderr, &killed, 2);
    // Segment 2, then its respawned process as soon as it appears.
    let kill_twice = |pid: u32, killed: &mut Vec<u32>| {
        let segs = wait_segments(pid, 4);
        std::thread::sleep(Duration::from_millis(150));
        let first = segs[1].1;
        signal(first, "KILL");
        killed.push(first);
        let start = Instant::now();
        while start.elapsed() < Duration::from_secs(10) {
            if let Some(&(_, k)) = segments_by_id(pid)
                .iter()
                .find(|(i, k)| *i == 2 && *k != first)
            {
                signal(k, "KILL");
                killed.push(k);
                return;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        panic!("segment 2 was not respawned");
    };
    let out = tmp.path().join("respawn");
    let id = format!("fo3-{scheme}-{}", std::process::id());
    let (status, stderr, killed) = killed_run(&topo, &out, &id, &[], kill_twice);
    survived(&out, &id, status, &stderr, &killed, 2);
    // The same with at most one restart at one checkpoint: the second death ends the run.
    let out = tmp.path().join("limit");
    let id = format!("fo4-{scheme}-{}", std::process::id());
    let (status, stderr, killed) =
        killed_run(&topo, &out, &id, &["--max-restarts", "1"], kill_twice);
    assert_eq!(status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("segment process 2")
            && stderr.contains("after 1 restarts from the same checkpoint"),
        "{stderr}"
    );
    assert_eq!(summary_of(&out, scheme)["complete"], false);
    nothing_left_of(&id, &killed);
}

/// Fail-over of a free run (`--clock wall`, Jacobi scheme): a segment killed with SIGKILL
/// mid-run is respawned from its checkpoint while its neighbours go on with the newest
/// inputs they have; being late, it steps at once until it has caught up with the run's
/// clock. Not deterministic, so what must hold whatever the scheduler did is asserted:
/// the run completes with every interval, lists the restart, and the delays are back to
/// those of an undisturbed free run for most intervals (a respawned segment that paced
/// itself from its own start stayed behind for the rest of the run: half the intervals
/// then saw a delay of over 5 time units); nothing is left.
#[test]
fn a_killed_segment_of_a_free_run_is_respawned_and_catches_up() {
    let tmp = tempfile::tempdir().unwrap();
    let topo = with_t_end(tmp.path(), "chain4_direct", "jacobi", 60.0, "free.toml");
    let out = tmp.path().join("free");
    let run_id = format!("fo-free-{}", std::process::id());
    let extra = ["--clock", "wall", "--rate", "20"];
    let (status, stderr, killed) = killed_run(&topo, &out, &run_id, &extra, |pid, killed| {
        let segs = wait_segments(pid, 4);
        std::thread::sleep(Duration::from_millis(1000));
        if let Some(&(_, k)) = segs.iter().find(|(id, _)| *id == 2) {
            signal(k, "KILL");
            killed.push(k);
        }
    });
    assert!(status.success(), "{stderr}");
    assert!(stderr.contains("respawned from its checkpoint"), "{stderr}");
    let s = summary_of(&out, "jacobi");
    assert_eq!(s["complete"], true);
    let restarts = s["distributed"]["restarts"].as_array().unwrap();
    assert_eq!(restarts.len(), 1, "{restarts:?}");
    assert_eq!(restarts[0]["segment"], 2);
    assert_eq!(restarts[0]["pid"], killed[0]);
    assert_eq!(restarts[0]["signal"], 9);
    let c = &s["distributed"]["clock"];
    assert_eq!(c["deterministic"], false);
    let d = &c["delay"];
    assert_eq!(d["intervals"], 4 * 6_000, "every interval of every segment");
    let p50 = d["p50"].as_f64().unwrap();
    assert!(p50 <= 0.05, "median delay {p50} time units: {d}");
    let rows = read(&out.join("trajectory.csv")).lines().count();
    assert_eq!(rows, 1 + 1_201, "a sample every 0.05 up to t = 60");
    nothing_left_of(&run_id, &killed);
}

/// Fail-over of a run open to other programs (`--open`): a Python client of
/// examples/python steers a pulse into segment 2 of chain4_direct, and segment 2 is killed
/// (SIGKILL) twice after the pulse was sent. Each respawned segment is handed the pulses
/// sent so far and the clearance (it skips the steer messages its history replays), so
/// the run completes with the very bits of the undisturbed replay of its recorded inputs
/// (`crawler run --inputs inputs.csv`), and nothing is left.
fn a_steered_open_run_survives_kills_with_the_bits_of_its_replay(scheme: &str) {
    let tmp = tempfile::tempdir().unwrap();
    let topo = with_t_end(tmp.path(), "chain4_direct", scheme, 500.0, "open.toml");
    let out = tmp.path().join("open");
    let run_id = format!("fo-open-{scheme}-{}", std::process::id());
    let (status, stderr, killed) = killed_run(&topo, &out, &run_id, &["--open"], |pid, killed| {
        wait_segments(pid, 4);
        let mut args = vec![run_id.as_str()];
        args.extend(PULSE_INTO_2);
        let (mut steer, steer_out) = client(tmp.path(), "steer_pulse.py", &args);
        let start = Instant::now();
        while !read(&steer_out).contains("sent ") {
            assert!(
                start.elapsed() < Duration::from_secs(30),
                "the steerer sent nothing"
            );
            std::thread::sleep(Duration::from_millis(5));
        }
        let _ = steer.wait();
        for pause in [300, 500] {
            std::thread::sleep(Duration::from_millis(pause));
            if let Some(&(_, k)) = segments_by_id(pid).iter().find(|(id, _)| *id == 2) {
                signal(k, "KILL");
                killed.push(k);
            }
        }
    });
    assert!(status.success(), "{stderr}");
    let s = summary_of(&out, scheme);
    assert_eq!(s["inputs"]["open"]["accepted"], 1, "{}", s["inputs"]);
    let restarts = s["distributed"]["restarts"].as_array().unwrap();
    assert!(
        killed.len() == 2
            && restarts.len() == killed.len()
            && restarts.iter().all(|r| r["segment"] == 2),
        "killed {killed:?}, restarts {restarts:?}\n{stderr}"
    );
    let replay = tmp.path().join("replay");
    let inputs = out.join("inputs.csv");
    assert!(crawler("run", &topo, &replay)
        .args(["--quiet", "--inputs"])
        .arg(&inputs)
        .stdout(Stdio::null())
        .status()
        .unwrap()
        .success());
    for f in ["trajectory.csv", "events.csv"] {
        assert!(
            std::fs::read(out.join(f)).unwrap() == std::fs::read(replay.join(f)).unwrap(),
            "{f} differs from the undisturbed replay of the inputs\n{stderr}"
        );
    }
    nothing_left_of(&run_id, &killed);
}
