//! The open interface (docs/interface.md, "The open interface"), driven by the Python
//! clients of examples/python (iceoryx2's own PyPI package, 0.10) against real
//! `crawler run --open` runs: the state stream carries the run's own numbers, a pulse
//! sent while the run goes is applied and recorded, malformed inputs are refused with
//! their reasons and change nothing, and `--inputs inputs.csv` reproduces the run byte for
//! byte (`crawler run` and `crawler simulate --method lockstep`).
//!
//! These tests need `python3` with the `iceoryx2` package (`pip install iceoryx2==0.10.0`;
//! `.ci/run` installs it) and fail, saying so, without it.

mod common;

use std::path::{Path, PathBuf};
use std::process::Child;
use std::time::{Duration, Instant};

use common::{client, crawler, read, repo, PULSE_INTO_2};

/// Wait for a client, at most a minute; its stdout.
fn finish(mut child: Child, out: &Path) -> String {
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if start.elapsed() > Duration::from_secs(60) {
            let _ = child.kill();
            panic!("{} did not finish", out.display());
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    let err = std::fs::read_to_string(out.with_extension("err")).unwrap_or_default();
    assert!(status.success(), "{}: {status}\n{err}", out.display());
    read(out)
}

/// A bundled topology with `[time]` changed by `edit`, written to `dir`.
fn topology(dir: &Path, name: &str, edit: impl Fn(String) -> String) -> PathBuf {
    let text = read(&repo().join("topologies").join(format!("{name}.toml")));
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, edit(text)).unwrap();
    p
}

/// The numbers of trajectory.csv, by row.
fn trajectory(dir: &Path) -> Vec<Vec<f64>> {
    read(&dir.join("trajectory.csv"))
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect()
}

/// A run id unique to this test process and `tag`.
fn run_id(tag: &str) -> String {
    format!("open-{tag}-{}", std::process::id())
}

/// Runs `topo` open, with the watcher and the steerer (which also sends the `raw` inputs,
/// each refused for its reason); checks what they saw and what the run recorded; returns
/// the run's output directory.
fn steered_run(dir: &Path, topo: &Path, tag: &str, raw: &[(&str, &str)]) -> PathBuf {
    let id = run_id(tag);
    let out = dir.join(format!("{tag}-open"));
    let run = std::thread::scope(|s| {
        let run = s.spawn(|| {
            crawler(
                dir,
                &[
                    "run",
                    topo.to_str().unwrap(),
                    "--open",
                    "--run-id",
                    &id,
                    "--quiet",
                    "--out",
                    out.to_str().unwrap(),
                ],
            )
        });
        let (watch, watch_out) = client(dir, "watch_voltages.py", &[&id, "--every", "400"]);
        let mut steer_args = vec![id.as_str()];
        steer_args.extend(PULSE_INTO_2);
        for (r, _) in raw {
            steer_args.extend(["--raw", r]);
        }
        let (steer, steer_out) = client(dir, "steer_pulse.py", &steer_args);
        let steered = finish(steer, &steer_out);
        let watched = finish(watch, &watch_out);
        (run.join().unwrap(), steered, watched)
    });
    let (run, steered, watched) = run;
    run.expect_code(0);
    assert!(
        run.stderr.contains("open to other programs: run id"),
        "{}",
        run.explain()
    );
    // Each malformed input refused, with its reason, in the order sent.
    let refusals: Vec<&str> = run
        .stderr
        .lines()
        .filter(|l| l.contains("input refused"))
        .collect();
    assert_eq!(refusals.len(), raw.len(), "{}", run.explain());
    for (line, (input, reason)) in refusals.iter().zip(raw) {
        assert!(line.contains(reason), "{input}: {line}");
    }

    // The pulse the steerer sent is the one input the run applied and recorded.
    let sent = steered
        .lines()
        .find_map(|l| l.strip_prefix("sent "))
        .unwrap_or_else(|| panic!("the steerer sent nothing:\n{steered}"));
    let f: Vec<&str> = sent.split(' ').collect();
    let csv = read(&out.join("inputs.csv"));
    assert_eq!(
        csv,
        format!(
            "step,steps,segment,current\n{},{},{},{}\n",
            f[0], f[1], f[2], f[3]
        ),
        "{}",
        run.explain()
    );
    let summary: serde_json::Value =
        serde_json::from_str(&read(&out.join("summary.json"))).unwrap();
    let open = &summary["inputs"]["open"];
    assert_eq!(open["accepted"], 1, "{open}");
    assert_eq!(open["refused"], raw.len(), "{open}");

    // Every row the watcher printed is the run's own row, to the bit.
    let rows = trajectory(&out);
    let n = 4;
    let mut printed = Vec::new();
    for line in watched.lines() {
        let v: Vec<&str> = line.split(' ').collect();
        assert_eq!(v.len(), 2 + n, "{line}");
        let index = v[0].parse::<usize>().unwrap();
        let row = &rows[index];
        assert_eq!(v[1].parse::<f64>().unwrap(), row[0], "{line}");
        for i in 0..n {
            assert_eq!(
                v[2 + i].parse::<f64>().unwrap(),
                row[1 + 2 * (n + 1) + i],
                "{line}"
            );
        }
        printed.push(index);
    }
    // Every 400th row from the first it got (a reader that joins late gets the newest
    // rows first) to the run's last: none lost by a reader that keeps up.
    let first = *printed
        .first()
        .unwrap_or_else(|| panic!("the watcher printed nothing"));
    let expected: Vec<usize> = (first..rows.len()).step_by(400).collect();
    assert_eq!(printed, expected, "{watched}");
    assert!(printed.len() >= 3, "{watched}");
    // The clients left the run's domain with the run: no file of it remains.
    let prefix = format!("crawler.{id}.");
    let mut left = Vec::new();
    for root in [
        "/dev/shm",
        "/tmp/iceoryx2",
        "/tmp/iceoryx2/services",
        "/tmp/iceoryx2/nodes",
    ] {
        for e in std::fs::read_dir(root).into_iter().flatten().flatten() {
            if e.file_name().to_string_lossy().starts_with(&prefix) {
                left.push(e.path().display().to_string());
            }
        }
    }
    assert!(left.is_empty(), "files of the run left: {left:?}");
    out
}

/// Replays `open`'s inputs.csv with `crawler run` and `crawler simulate --method lockstep`:
/// both give its trajectory.csv and events.csv byte for byte; the run without them differs.
fn replays_byte_for_byte(dir: &Path, topo: &Path, tag: &str, open: &Path) {
    let inputs = open.join("inputs.csv");
    let files = ["trajectory.csv", "events.csv"];
    for (what, args) in [
        (
            "run",
            vec!["run", "--quiet", "--inputs", inputs.to_str().unwrap()],
        ),
        (
            "simulate",
            vec![
                "simulate",
                "--method",
                "lockstep",
                "--inputs",
                inputs.to_str().unwrap(),
            ],
        ),
    ] {
        let out = dir.join(format!("{tag}-{what}"));
        let mut a = args.clone();
        a.extend([topo.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        crawler(dir, &a).expect_code(0);
        for f in files {
            assert!(
                std::fs::read(open.join(f)).unwrap() == std::fs::read(out.join(f)).unwrap(),
                "{what} --inputs: {f} differs from the open run's"
            );
        }
        assert_eq!(read(&out.join("inputs.csv")), read(&inputs));
    }
    let plain = dir.join(format!("{tag}-plain"));
    crawler(
        dir,
        &[
            "simulate",
            "--method",
            "lockstep",
            topo.to_str().unwrap(),
            "--out",
            plain.to_str().unwrap(),
        ],
    )
    .expect_code(0);
    assert!(
        std::fs::read(open.join("trajectory.csv")).unwrap()
            != std::fs::read(plain.join("trajectory.csv")).unwrap(),
        "the pulse changed nothing"
    );
}

#[test]
fn python_clients_watch_and_steer_an_overlap_run_that_its_inputs_replay() {
    let dir = tempfile::tempdir().unwrap();
    let topo = topology(dir.path(), "chain4_direct", |t| {
        t.replace("t_end = 400.0", "t_end = 1200.0")
    });
    // Malformed inputs, each refused for its reason.
    let raw = [
        ("5,10,1,0.5", "step 5 is in the past"),
        ("99999999,1,1,1", "not before the run's end"),
        ("100000,1,9,1", "segment 9 does not exist"),
        ("100000,1,1,nan", "not finite"),
        ("100000,0,1,1", "at least one step"),
    ];
    let open = steered_run(dir.path(), &topo, "overlap", &raw);
    replays_byte_for_byte(dir.path(), &topo, "overlap", &open);
}

#[test]
fn python_clients_steer_a_jacobi_run_that_its_inputs_replay() {
    let dir = tempfile::tempdir().unwrap();
    let topo = topology(dir.path(), "chain4_direct", |t| {
        t.replace("t_end = 400.0", "t_end = 500.0")
            .replace("h = 0.01", "h = 0.01\nscheme = \"jacobi\"")
    });
    let open = steered_run(dir.path(), &topo, "jacobi", &[]);
    replays_byte_for_byte(dir.path(), &topo, "jacobi", &open);
}
