//! Failure paths of the real binary: a segment process killed mid-run, a diverging
//! solver, and repeated distributed runs. Every wait is bounded.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// Children of `pid` (scanning /proc/*/stat for the parent pid).
fn children(pid: u32) -> Vec<u32> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(p) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{p}/stat")) else {
            continue;
        };
        // Field 4 (after the parenthesised command name) is the parent pid.
        if let Some(rest) = stat.rsplit_once(") ") {
            let fields: Vec<&str> = rest.1.split_whitespace().collect();
            if fields.get(1).and_then(|f| f.parse::<u32>().ok()) == Some(pid) {
                out.push(p);
            }
        }
    }
    out.sort_unstable();
    out
}

/// `crawler run` of a long chain4_direct (t_end 4000) writing into `tmp/out`, once its
/// four segment processes are running: the coordinator and the segments' pids.
fn start_long_run(tmp: &Path, stdio: fn() -> Stdio) -> (std::process::Child, Vec<u32>) {
    let text = read(&repo().join("topologies/chain4_direct.toml"))
        .replace("t_end = 400.0", "t_end = 4000.0");
    let topo = tmp.join("long.toml");
    std::fs::write(&topo, text).unwrap();
    let out = tmp.join("out");
    let crawler = Command::new(env!("CARGO_BIN_EXE_crawler"))
        .args([
            "run",
            topo.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--quiet",
        ])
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
    (crawler, kids)
}

#[test]
fn a_killed_segment_stops_the_run_with_what_was_computed() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let (mut crawler, kids) = start_long_run(tmp.path(), Stdio::piped);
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
    let s: Value = serde_json::from_str(&read(&out.join("summary.json"))).unwrap();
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
    let topo = tmp.path().join("diverge.toml");
    std::fs::write(
        &topo,
        "name = \"diverge\"\nsegments = 2\n[time]\nt_end = 50.0\n[[segment]]\nid = 1\nv0 = 2.0\n\
         [[stimulus]]\nsegment = 2\nstart = 5.0\nend = 6.0\ncurrent = 1e308\n",
    )
    .unwrap();
    for method in ["coupled", "lockstep"] {
        let out = tmp.path().join(method);
        let o = Command::new(env!("CARGO_BIN_EXE_crawler"))
            .args([
                "simulate",
                topo.to_str().unwrap(),
                "--method",
                method,
                "--out",
                out.to_str().unwrap(),
            ])
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{method}: {stderr}");
        assert!(!stderr.contains("panicked"), "{stderr}");
        assert!(
            stderr.contains("t = 5"),
            "{method}: the failure names the time: {stderr}"
        );
        if method == "lockstep" {
            assert!(
                stderr.contains("segment 2"),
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

#[test]
fn repeated_distributed_runs_are_byte_identical() {
    let tmp = tempfile::tempdir().unwrap();
    let text = read(&repo().join("topologies/chain4_retrograde.toml"))
        .replace("t_end = 400.0", "t_end = 20.0");
    let topo = tmp.path().join("short.toml");
    std::fs::write(&topo, text).unwrap();
    let mut first: Option<(String, String)> = None;
    for k in 0..10 {
        let out = tmp.path().join(format!("o{k}"));
        let o = Command::new(env!("CARGO_BIN_EXE_crawler"))
            .args([
                "run",
                topo.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
                "--quiet",
            ])
            .output()
            .unwrap();
        assert_eq!(
            o.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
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

#[test]
fn segments_stop_when_the_coordinator_is_killed() {
    let tmp = tempfile::tempdir().unwrap();
    let (mut crawler, kids) = start_long_run(tmp.path(), Stdio::null);
    std::thread::sleep(Duration::from_millis(500));
    // The run id is in the children's config path: /tmp/crawler-run-<id>/segment-1.json.
    let cmd = std::fs::read_to_string(format!("/proc/{}/cmdline", kids[0])).unwrap();
    let run = cmd
        .split('\0')
        .find_map(|a| a.split("crawler-run-").nth(1))
        .and_then(|r| r.split('/').next())
        .expect("a run id in the segment's config path")
        .to_string();
    // Shared memory of a live run is owner-only (the 16-byte node-id counter
    // `*.global_mgmt` is iceoryx2's one world-readable file, see IPC-NOTES).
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
