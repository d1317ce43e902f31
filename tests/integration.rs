//! End-to-end tests of the `crawler` binary: every test spawns the real CLI in its own
//! temporary directory and checks the files and exit codes of docs/interface.md. On
//! failure the command, its exit status, stdout and stderr are printed.

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

mod common;
use common::{corpus, read, repo, Run};

fn crawler(dir: &Path, args: &[&str]) -> Run {
    let out = Command::new(env!("CARGO_BIN_EXE_crawler"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("the crawler binary runs");
    Run {
        what: format!("crawler {}", args.join(" ")),
        code: out.status.code(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

fn topology(name: &str) -> String {
    repo().join("topologies").join(name).display().to_string()
}

#[test]
fn simulate_single_writes_the_interface_outputs() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let run = crawler(
        tmp.path(),
        &[
            "simulate",
            &topology("single.toml"),
            "--out",
            out.to_str().unwrap(),
        ],
    );
    run.expect_code(0);
    assert!(run.stdout.contains("period"), "{}", run.explain());

    let summary: Value = serde_json::from_str(&read(&out.join("summary.json"))).unwrap();
    for key in [
        "topology",
        "segments",
        "method",
        "t_end",
        "h",
        "oscillating",
        "window",
        "period",
        "crawl_speed",
        "stride",
        "max_abs_voltage",
        "max_abs_strain",
        "phase_lags",
        "wave_speed",
        "per_segment",
        "cost_of_transport",
        "energy",
        "final",
        "stats",
        "complete",
    ] {
        assert!(
            summary.get(key).is_some(),
            "summary.json lacks {key}: {summary}"
        );
    }
    // The energy ledgers (docs/interface.md): the whole run and the gait window.
    let cot = summary["cost_of_transport"].as_f64().expect("a number");
    assert!(cot.is_finite() && cot > 0.0, "{cot}");
    for span in ["run", "window"] {
        let ledger = &summary["energy"][span];
        for key in [
            "span",
            "actuator_work",
            "positive_actuator_work",
            "damper_dissipation",
            "friction_dissipation",
            "stored_start",
            "stored_end",
            "balance_residual",
            "displacement",
        ] {
            assert!(
                ledger[key].is_number() || ledger[key].is_array(),
                "energy.{span} lacks {key}: {ledger}"
            );
        }
        assert_eq!(
            ledger["per_segment"].as_array().unwrap().len(),
            1,
            "{ledger}"
        );
    }
    assert_eq!(
        summary["energy"]["run"]["span"],
        serde_json::json!([0.0, 200.0])
    );
    assert_eq!(summary["energy"]["window"]["span"], summary["window"]);
    for key in ["steps", "rhs_evals", "jacobian_evals", "wall_seconds"] {
        assert!(summary["stats"].get(key).is_some(), "stats lacks {key}");
    }
    assert_eq!(summary["complete"], true);
    assert_eq!(summary["method"], "coupled");
    assert!(summary.get("coupling").is_none(), "one solver, no exchange");
    assert_eq!(summary["oscillating"], true);
    assert_eq!(summary["phase_lags"].as_array().unwrap().len(), 0);
    assert_eq!(summary["final"]["x"].as_array().unwrap().len(), 2);
    assert_eq!(summary["final"]["t"], 200.0);

    let traj = read(&out.join("trajectory.csv"));
    let mut lines = traj.lines();
    assert_eq!(lines.next(), Some("t,x0,x1,v0,v1,V1"));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(
        rows.len(),
        4001,
        "one row per sample_every = 0.05 over [0, 200]"
    );
    assert_eq!(rows[0], vec![0.0, 0.0, 0.0, 0.0, 0.0, 2.0]);
    for (k, r) in rows.iter().enumerate() {
        assert_eq!(r.len(), 6);
        assert!(
            (r[0] - 0.05 * k as f64).abs() < 1e-9,
            "row {k} at t = {}",
            r[0]
        );
    }

    // events.csv lists exactly the switches of summary.json's per_segment record.
    let events = read(&out.join("events.csv"));
    let mut lines = events.lines();
    assert_eq!(lines.next(), Some("segment,t,direction"));
    let (mut ups, mut downs) = (Vec::new(), Vec::new());
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        assert_eq!(f[0], "1");
        let t: f64 = f[1].parse().unwrap();
        match f[2] {
            "up" => ups.push(t),
            "down" => downs.push(t),
            other => panic!("direction {other}"),
        }
    }
    let seg = &summary["per_segment"][0];
    let as_vec = |v: &Value| -> Vec<f64> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    assert_eq!(ups, as_vec(&seg["up_switches"]));
    assert_eq!(downs, as_vec(&seg["down_switches"]));
    assert!(ups.len() >= 7 && downs.len() >= 7, "{ups:?} {downs:?}");
}

#[test]
fn every_bundled_topology_validates() {
    let tmp = tempfile::tempdir().unwrap();
    let mut files: Vec<String> = std::fs::read_dir(repo().join("topologies"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .map(|p| p.display().to_string())
        .collect();
    files.sort();
    assert!(!files.is_empty());
    let mut args = vec!["validate"];
    args.extend(files.iter().map(String::as_str));
    let run = crawler(tmp.path(), &args);
    run.expect_code(0);
    assert_eq!(
        run.stdout.lines().filter(|l| l.starts_with("ok: ")).count(),
        files.len(),
        "{}",
        run.explain()
    );
}

/// Every file of the malformed corpus fails `validate` and `simulate` with exit code 2 and
/// an error that names the file and every `# expect:` substring the file lists.
#[test]
fn malformed_topologies_give_located_errors_and_exit_2() {
    let tmp = tempfile::tempdir().unwrap();
    for (f, expects) in &corpus("bad", 15) {
        let path = f.display().to_string();
        let name = f.file_name().unwrap().to_str().unwrap();
        for cmd in ["validate", "simulate"] {
            let out = tmp.path().join(name);
            let run = crawler(
                tmp.path(),
                &[cmd, &path, "--out", out.to_str().unwrap()]
                    [..if cmd == "validate" { 2 } else { 4 }],
            );
            run.expect_code(2);
            assert!(
                run.stderr.contains(name),
                "the error must name the file\n{}",
                run.explain()
            );
            for expect in expects {
                assert!(
                    run.stderr.contains(expect),
                    "the error must say '{expect}'\n{}",
                    run.explain()
                );
            }
            assert!(
                !out.exists(),
                "no output for a bad topology\n{}",
                run.explain()
            );
        }
    }
}

#[test]
fn missing_file_is_a_configuration_error() {
    let tmp = tempfile::tempdir().unwrap();
    for cmd in ["simulate", "validate", "groups"] {
        let run = crawler(tmp.path(), &[cmd, "no/such/topology.toml"]);
        run.expect_code(2);
        assert!(
            run.stderr.contains("no/such/topology.toml"),
            "{}",
            run.explain()
        );
    }
    let run = crawler(tmp.path(), &["simulate"]);
    run.expect_code(2);
}

#[test]
fn groups_converts_the_dimensional_paper_case() {
    let tmp = tempfile::tempdir().unwrap();
    let run = crawler(
        tmp.path(),
        &["groups", &topology("single_dimensional.toml"), "--json"],
    );
    run.expect_code(0);
    let v: Value =
        serde_json::from_str(&run.stdout).unwrap_or_else(|e| panic!("{e}\n{}", run.explain()));
    let paper = segment::model::Params::PAPER_FIG2;
    for g in segment::model::Group::ALL {
        let name = g.name();
        let got = v["groups"][name].as_f64().unwrap();
        let want = g.get(&paper);
        assert!((got / want - 1.0).abs() < 1e-9, "{name}: {got} vs {want}");
    }
    assert!((v["scales"]["t_star"].as_f64().unwrap() - 0.1).abs() < 1e-12);
    assert!((v["scales"]["v_star"].as_f64().unwrap() - 0.1).abs() < 1e-12);
    let table = crawler(
        tmp.path(),
        &["groups", &topology("single_dimensional.toml")],
    );
    table.expect_code(0);
    assert!(table.stdout.contains("pi_s"), "{}", table.explain());
    // A topology given in dimensionless groups has no [dimensional] table.
    crawler(tmp.path(), &["groups", &topology("single.toml")]).expect_code(2);
}

#[test]
fn dimensional_and_dimensionless_single_give_the_same_gait() {
    let tmp = tempfile::tempdir().unwrap();
    let mut periods = Vec::new();
    for f in ["single.toml", "single_dimensional.toml"] {
        let out = tmp.path().join(f);
        crawler(
            tmp.path(),
            &["simulate", &topology(f), "--out", out.to_str().unwrap()],
        )
        .expect_code(0);
        let s: Value = serde_json::from_str(&read(&out.join("summary.json"))).unwrap();
        periods.push(s["period"].as_f64().unwrap());
    }
    assert!((periods[0] / periods[1] - 1.0).abs() < 1e-6, "{periods:?}");
}

#[test]
fn solver_benchmark_meets_its_accuracy_at_default_tolerances() {
    let tmp = tempfile::tempdir().unwrap();
    let run = crawler(tmp.path(), &["bench", "solver", "--json"]);
    run.expect_code(0);
    let v: Value =
        serde_json::from_str(&run.stdout).unwrap_or_else(|e| panic!("{e}\n{}", run.explain()));
    for key in [
        "median_seconds",
        "runs",
        "steps",
        "rhs_evals",
        "max_state_error",
    ] {
        assert!(v.get(key).is_some(), "bench solver JSON lacks {key}: {v}");
    }
    let err = v["max_state_error"].as_f64().unwrap();
    assert!(err > 0.0 && err <= 1e-6, "max state error {err:e}");
}

/// A bundled topology with a shorter run, written into `dir`.
fn shortened(dir: &Path, name: &str, t_end: f64) -> String {
    let text = read(&repo().join("topologies").join(name));
    let text = text.replace("t_end = 400.0", &format!("t_end = {t_end:?}"));
    let text = text.replace("t_end = 200.0", &format!("t_end = {t_end:?}"));
    assert!(
        text.contains(&format!("t_end = {t_end:?}")),
        "{name} has no t_end to shorten"
    );
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.display().to_string()
}

/// The topology file `path` with `scheme = "<scheme>"` put first in its `[time]` table
/// (rewritten in place); its path.
fn with_scheme(path: &str, scheme: &str) -> String {
    let text = read(Path::new(path));
    assert!(text.contains("[time]"), "{path} has no [time]");
    let text = text.replacen("[time]", &format!("[time]\nscheme = \"{scheme}\""), 1);
    std::fs::write(path, text).unwrap();
    path.to_string()
}

fn same_files(a: &Path, b: &Path) {
    for f in ["trajectory.csv", "events.csv"] {
        assert!(
            read(&a.join(f)) == read(&b.join(f)),
            "{f} differs between {} and {}",
            a.display(),
            b.display()
        );
    }
    let (sa, sb): (Value, Value) = (
        serde_json::from_str(&read(&a.join("summary.json"))).unwrap(),
        serde_json::from_str(&read(&b.join("summary.json"))).unwrap(),
    );
    for key in [
        "oscillating",
        "window",
        "period",
        "crawl_speed",
        "stride",
        "max_abs_voltage",
        "max_abs_strain",
        "phase_lags",
        "wave_speed",
        "locked",
        "per_segment",
        "cost_of_transport",
        "energy",
        "final",
        "complete",
    ] {
        assert_eq!(sa[key], sb[key], "summary.json {key} differs");
    }
    for key in ["steps", "rhs_evals", "jacobian_evals"] {
        assert_eq!(sa["stats"][key], sb["stats"][key], "stats.{key} differs");
    }
}

/// `simulate --method lockstep` of `topo` into `lock` and `run` into `dist`, both exit 0
/// and [`same_files`]; their summaries (lockstep, run).
fn lockstep_and_run(dir: &Path, topo: &str, lock: &Path, dist: &Path) -> (Value, Value) {
    crawler(
        dir,
        &[
            "simulate",
            topo,
            "--method",
            "lockstep",
            "--out",
            lock.to_str().unwrap(),
        ],
    )
    .expect_code(0);
    crawler(dir, &["run", topo, "--out", dist.to_str().unwrap()]).expect_code(0);
    same_files(lock, dist);
    let summary =
        |d: &Path| -> Value { serde_json::from_str(&read(&d.join("summary.json"))).unwrap() };
    (summary(lock), summary(dist))
}

/// Nothing of a finished distributed run is left: no process, no shared-memory file.
fn nothing_left(summary: &Value) {
    let d = &summary["distributed"];
    // The run's wall time outside its stepping, both sides of it.
    for key in ["setup_seconds", "teardown_seconds"] {
        let x = d[key].as_f64().unwrap_or(-1.0);
        let wall = summary["stats"]["wall_seconds"].as_f64().unwrap();
        assert!(x > 0.0 && x < wall, "{key} {x} of wall {wall}: {d}");
    }
    assert_eq!(
        d["leftovers"].as_array().unwrap().len(),
        0,
        "leftovers: {d}"
    );
    let run = d["run_id"].as_str().unwrap();
    for dir in ["/dev/shm", "/tmp/iceoryx2"] {
        let Ok(entries) = std::fs::read_dir(dir) else {
            continue;
        };
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            assert!(!name.contains(run), "{dir}/{name} is left from run {run}");
        }
    }
    for pid in d["pids"].as_array().unwrap() {
        let p = format!("/proc/{}", pid.as_u64().unwrap());
        // A reused pid would be some other program: only our zombie or process counts.
        if let Ok(cmd) = std::fs::read_to_string(format!("{p}/cmdline")) {
            assert!(
                !cmd.contains("--config"),
                "segment process {pid} is still there: {cmd}"
            );
        }
    }
}

#[test]
fn run_and_in_process_lockstep_write_identical_outputs() {
    let tmp = tempfile::tempdir().unwrap();
    // Boundary messages per round (docs/model.md section 3): segment i needs the segments
    // i - 1 and i + 1 for its masses, and for a strain edge from j also the owner of mass
    // j - 1. With strain edges between all neighbours: segment 1 needs {2}, segment 2
    // {1, 3}, segment i >= 3 {i - 2, i - 1, i + 1}, segment N {N - 2, N - 1}.
    for (name, t_end, per_round) in [
        ("single.toml", 60.0, 0),
        ("chain4_direct.toml", 60.0, 1 + 2 + 3 + 2),
        ("chain8_retrograde.toml", 40.0, 1 + 2 + 3 * 5 + 2),
    ] {
        let topo = with_scheme(&shortened(tmp.path(), name, t_end), "jacobi");
        let lock = tmp.path().join(format!("{name}.lockstep"));
        let dist = tmp.path().join(format!("{name}.run"));
        let (l, s) = lockstep_and_run(tmp.path(), &topo, &lock, &dist);
        assert_eq!(s["method"], "distributed");
        nothing_left(&s);
        let steps = (t_end / 0.01_f64).round() as u64;
        let c = &s["coupling"];
        assert_eq!(c, &l["coupling"], "run and lockstep exchange alike");
        assert_eq!(
            (&c["scheme"], &c["hold"]),
            (&"jacobi".into(), &"linear".into())
        );
        assert_eq!(c["rounds"].as_u64(), Some(steps), "{c}");
        assert_eq!(c["messages"].as_u64(), Some(steps * per_round), "{c}");
        assert_eq!(c["bytes"].as_u64(), Some(64 * steps * per_round), "{c}");
        // Every segment of a chain has neighbours: one latency per segment and step.
        let n = s["segments"].as_u64().unwrap();
        let lat = &s["distributed"]["neighbour_latency"];
        if n == 1 {
            assert!(lat.is_null(), "{lat}");
        } else {
            assert_eq!(lat["samples"].as_u64(), Some(n * steps), "{lat}");
            assert_eq!(lat["dropped"], 0, "{lat}");
            let (p50, p99) = (
                lat["p50_us"].as_f64().unwrap(),
                lat["p99_us"].as_f64().unwrap(),
            );
            assert!(p50 > 0.0 && p99 >= p50, "{lat}");
        }
    }
    // N = 2: a chain of the wave coupling, written here.
    let two = tmp.path().join("two.toml");
    std::fs::write(
        &two,
        "name = \"two\"\nsegments = 2\n[time]\nt_end = 60.0\nscheme = \"jacobi\"\n[[segment]]\nid = 1\nv0 = 2.0\n\
         [[segment]]\nid = 2\nv0 = -2.0\n[[edge]]\nfrom = 1\nto = 2\nsignal = \"strain\"\ngain = -20000.0\n\
         [[edge]]\nfrom = 2\nto = 1\nsignal = \"strain\"\ngain = 20000.0\n",
    )
    .unwrap();
    let (lock, dist) = (tmp.path().join("two.lockstep"), tmp.path().join("two.run"));
    lockstep_and_run(tmp.path(), &two.display().to_string(), &lock, &dist);
}

#[test]
fn two_concurrent_runs_of_one_topology_both_succeed_alike() {
    let tmp = tempfile::tempdir().unwrap();
    let topo = shortened(tmp.path(), "chain4_retrograde.toml", 40.0);
    let outs: Vec<PathBuf> = (0..2).map(|k| tmp.path().join(format!("out{k}"))).collect();
    let handles: Vec<_> = outs
        .iter()
        .map(|o| {
            let (dir, topo, o) = (
                tmp.path().to_path_buf(),
                topo.clone(),
                o.display().to_string(),
            );
            std::thread::spawn(move || crawler(&dir, &["run", &topo, "--out", &o]))
        })
        .collect();
    for h in handles {
        h.join().unwrap().expect_code(0);
    }
    same_files(&outs[0], &outs[1]);
    for o in &outs {
        let s: Value = serde_json::from_str(&read(&o.join("summary.json"))).unwrap();
        nothing_left(&s);
    }
    let (a, b): (Value, Value) = (
        serde_json::from_str(&read(&outs[0].join("summary.json"))).unwrap(),
        serde_json::from_str(&read(&outs[1].join("summary.json"))).unwrap(),
    );
    assert_ne!(
        a["distributed"]["run_id"], b["distributed"]["run_id"],
        "each run has its own id"
    );
}

#[test]
fn run_rejects_bad_input_with_exit_2() {
    let tmp = tempfile::tempdir().unwrap();
    let run = crawler(tmp.path(), &["run", "missing.toml"]);
    run.expect_code(2);
    let bad = tmp.path().join("bad.toml");
    std::fs::write(&bad, "segments = 1\n[time]\nh = 1.0\nsample_every = 0.01\n").unwrap();
    let run = crawler(tmp.path(), &["run", bad.to_str().unwrap()]);
    run.expect_code(2);
    assert!(run.stderr.contains("sample_every"), "{}", run.explain());
    // A valid topology with more segments than a run can start processes for.
    let big = tmp.path().join("big.toml");
    std::fs::write(
        &big,
        "segments = 1025
",
    )
    .unwrap();
    let run = crawler(tmp.path(), &["run", big.to_str().unwrap()]);
    run.expect_code(2);
    assert!(
        run.stderr.contains("at most 1024 segment processes"),
        "{}",
        run.explain()
    );
}

/// `crawler run --cpu-latency 0` holds the kernel's CPU latency request while it runs and
/// records it; the kernel's limit is back when it has exited. A process that may not make
/// the request (here: the run as user nobody, when the tests run as root; otherwise
/// this process's own user) gets a configuration error naming the device, exit 2.
#[test]
fn a_run_holds_its_cpu_latency_request_only_while_it_runs() {
    let tmp = tempfile::tempdir().unwrap();
    // Readable and writable by another user, for the refused case.
    std::fs::set_permissions(
        tmp.path(),
        std::os::unix::fs::PermissionsExt::from_mode(0o777),
    )
    .unwrap();
    let topo = shortened(tmp.path(), "chain4_direct.toml", 60.0);
    std::fs::set_permissions(&topo, std::os::unix::fs::PermissionsExt::from_mode(0o644)).unwrap();
    let args = |out: &str| -> Vec<String> {
        ["run", &topo, "--cpu-latency", "0", "--quiet", "--out", out]
            .map(String::from)
            .to_vec()
    };
    if !common::cpu_latency_writable() {
        let a = args("refused");
        common::expect_cpu_latency_refused(&crawler(
            tmp.path(),
            &a.iter().map(String::as_str).collect::<Vec<_>>(),
        ));
        assert!(!tmp.path().join("refused/summary.json").exists());
        return;
    }
    let before = common::cpu_latency_now().expect("a writable device is readable");
    let mut child = Command::new(env!("CARGO_BIN_EXE_crawler"))
        .args(args("held"))
        .current_dir(tmp.path())
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let (least, ok) = common::cpu_latency_while(&mut child);
    assert!(ok, "the run failed");
    assert_eq!(least, Some(0), "the limit never went to 0 during the run");
    if before != 0 {
        // The kernel drops the request with the process's file.
        assert_eq!(common::cpu_latency_now(), Some(before));
    }
    let s: Value = serde_json::from_str(&read(&tmp.path().join("held/summary.json"))).unwrap();
    assert_eq!(
        s["distributed"]["cpu_latency_us"], 0,
        "{}",
        s["distributed"]
    );
    assert_eq!(s["complete"], true);
    // Without the option nothing is asked and nothing recorded.
    crawler(tmp.path(), &["run", &topo, "--quiet", "--out", "plain"]).expect_code(0);
    let s: Value = serde_json::from_str(&read(&tmp.path().join("plain/summary.json"))).unwrap();
    assert!(s["distributed"].get("cpu_latency_us").is_none());
    // The same request by a user without access to the device.
    let setpriv = Path::new("/usr/bin/setpriv");
    let nobody = ["--reuid", "65534", "--regid", "65534", "--clear-groups"];
    // (Not where nobody may not reach the binary, e.g. a checkout under /root.)
    let can_switch = Command::new(setpriv)
        .args(nobody)
        .args([env!("CARGO_BIN_EXE_crawler"), "--version"])
        .stdout(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if can_switch {
        let mut a = nobody.map(String::from).to_vec();
        a.push(env!("CARGO_BIN_EXE_crawler").to_string());
        a.extend(args("refused"));
        let out = Command::new(setpriv)
            .args(&a)
            .current_dir(tmp.path())
            .output()
            .unwrap();
        common::expect_cpu_latency_refused(&Run {
            what: format!("setpriv {}", a.join(" ")),
            code: out.status.code(),
            stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
            stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        });
    }
}

/// A chain of 24 segments with strain edges from every segment to the next, t_end 2.
fn chain24() -> String {
    let mut text = String::from(
        "name = \"chain24\"\nsegments = 24\n[time]\nt_end = 2.0\n[[segment]]\nid = 1\nv0 = 2.0\n",
    );
    for i in 1..24 {
        text += &format!(
            "[[edge]]\nfrom = {i}\nto = {}\nsignal = \"strain\"\ngain = -20000.0\n",
            i + 1
        );
    }
    text
}

/// More segments than one data service has subscribers for (16): the control service
/// reaches all of them, and the run equals its in-process lockstep byte for byte.
#[test]
fn a_run_of_24_segments_equals_its_in_process_lockstep() {
    let tmp = tempfile::tempdir().unwrap();
    let text = chain24().replacen("[time]", "[time]\nscheme = \"jacobi\"", 1);
    let topo = tmp.path().join("chain24.toml");
    std::fs::write(&topo, text).unwrap();
    let topo = topo.to_str().unwrap();
    let (lock, dist) = (tmp.path().join("lock"), tmp.path().join("dist"));
    let (_, s) = lockstep_and_run(tmp.path(), topo, &lock, &dist);
    assert_eq!(s["distributed"]["pids"].as_array().unwrap().len(), 24);
    nothing_left(&s);
}

#[test]
fn sweep_output_does_not_depend_on_the_thread_count() {
    let tmp = tempfile::tempdir().unwrap();
    let topo = shortened(tmp.path(), "single.toml", 150.0);
    let sweep = tmp.path().join("s.toml");
    std::fs::write(
        &sweep,
        format!(
            "base = {:?}\n[[key]]\nname = \"params.pi_s\"\nfrom = 1e4\nto = 3e4\nsteps = 5\nscale = \"log\"\n\
             [[key]]\nname = \"params.zeta\"\nvalues = [3.0, 4.7]\n",
            topo
        ),
    )
    .unwrap();
    let mut csvs = Vec::new();
    for jobs in ["1", "2"] {
        let out = tmp.path().join(format!("j{jobs}"));
        let s = sweep.to_str().unwrap();
        crawler(
            tmp.path(),
            &["sweep", s, "--jobs", jobs, "--out", out.to_str().unwrap()],
        )
        .expect_code(0);
        csvs.push(read(&out.join("sweep.csv")));
        let json: Value = serde_json::from_str(&read(&out.join("sweep.json"))).unwrap();
        assert_eq!(
            json["keys"],
            serde_json::json!(["params.pi_s", "params.zeta"])
        );
        assert_eq!(
            json["base"]["segments"], 1,
            "the base topology is in sweep.json"
        );
    }
    assert_eq!(csvs[0], csvs[1]);
    let records = coordinator::output::read_csv(&csvs[0]).expect("sweep.csv is CSV");
    let lines: Vec<Vec<&str>> = records.iter().map(|(_, r)| r.iter().collect()).collect();
    assert_eq!(lines.len(), 11, "header + 5 x 2 points");
    assert_eq!(
        lines[0][..7],
        [
            "index",
            "params.pi_s",
            "params.zeta",
            "status",
            "oscillating",
            "regime",
            "period"
        ]
    );
    // A non-oscillating point is a row with its reason, not an aborted sweep.
    let reason = lines[0].iter().position(|&c| c == "reason").unwrap();
    assert!(
        lines[1][reason].contains("no relaxation oscillation"),
        "{:?}",
        lines[1]
    );
    let bad = tmp.path().join("bad.toml");
    std::fs::write(
        &bad,
        "base = \"nope.toml\"\n[[key]]\nname = \"params.zeta\"\nvalues = [1.0]\n",
    )
    .unwrap();
    crawler(tmp.path(), &["sweep", bad.to_str().unwrap()]).expect_code(2);
}

/// sweep.json of `dir`, with the fields that depend on the machines and not on the sweep
/// (`wall_seconds`, `threads`, `point_wall_seconds`) taken from `like`, as text: equal
/// texts mean equal files up to those fields.
fn sweep_json_like(dir: &Path, like: &Value) -> String {
    let mut json: Value = serde_json::from_str(&read(&dir.join("sweep.json"))).unwrap();
    for key in ["wall_seconds", "threads", "point_wall_seconds"] {
        assert!(json.get(key).is_some(), "{}: no {key}", dir.display());
        json[key] = like[key].clone();
    }
    serde_json::to_string_pretty(&json).unwrap()
}

/// `crawler sweep --shard I/N` in 2 and in 3 shards, merged (shards given in any order),
/// gives the unsharded sweep.csv byte for byte and its sweep.json byte for byte up to the
/// run-dependent times and thread count, onset refinement (the file's `[refine]`) included;
/// `merge` refuses duplicate, missing and foreign shards, mixed counts, a directory that
/// is not a shard and an output path that is a file, each with exit code 2.
#[test]
fn sweep_shards_merge_to_the_unsharded_sweep() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let topo = shortened(dir, "single.toml", 150.0);
    let write_sweep = |name: &str, steps: usize| {
        std::fs::write(
            dir.join(name),
            format!(
                "base = {topo:?}\n[[key]]\nname = \"params.pi_s\"\nfrom = 1e4\nto = 3e4\n\
                 steps = {steps}\nscale = \"log\"\n[refine]\ntolerance = 1e-2\n"
            ),
        )
        .unwrap();
    };
    write_sweep("s.toml", 7);
    write_sweep("other.toml", 6);
    crawler(dir, &["sweep", "s.toml", "--out", "full", "--quiet"]).expect_code(0);
    let full_csv = read(&dir.join("full/sweep.csv"));
    let full_text = read(&dir.join("full/sweep.json"));
    let full: Value = serde_json::from_str(&full_text).unwrap();
    assert!(full["onset"].is_object(), "the sweep has an onset: {full}");
    assert!(full.get("shard").is_none(), "no shard record unsharded");
    for n in [2usize, 3] {
        let mut dirs = Vec::new();
        for i in (0..n).rev() {
            let out = format!("s{n}-{i}");
            let shard = format!("{i}/{n}");
            crawler(dir, &["sweep", "s.toml", "--shard", &shard, "--out", &out]).expect_code(0);
            let json: Value =
                serde_json::from_str(&read(&dir.join(&out).join("sweep.json"))).unwrap();
            let points: Vec<usize> = (i..7).step_by(n).collect();
            assert_eq!(
                json["shard"],
                serde_json::json!({"index": i, "count": n, "points": points})
            );
            assert_eq!(json["onset"], Value::Null, "a shard does not refine");
            let csv = read(&dir.join(&out).join("sweep.csv"));
            assert_eq!(csv.lines().count(), 1 + points.len(), "{csv}");
            dirs.push(out);
        }
        let merged = format!("merged{n}");
        let mut args = vec!["sweep", "merge"];
        args.extend(dirs.iter().map(String::as_str));
        args.extend(["--out", &merged]);
        crawler(dir, &args).expect_code(0);
        assert_eq!(
            read(&dir.join(&merged).join("sweep.csv")),
            full_csv,
            "{n} shards"
        );
        assert_eq!(
            sweep_json_like(&dir.join(&merged), &full),
            full_text,
            "{n} shards"
        );
        let json: Value =
            serde_json::from_str(&read(&dir.join(&merged).join("sweep.json"))).unwrap();
        assert_eq!(json["point_wall_seconds"].as_array().unwrap().len(), 7);
    }
    // `merge --refine` on a file without [refine]: as `crawler sweep --refine`.
    let plain = read(&dir.join("s.toml")).replace("[refine]\ntolerance = 1e-2\n", "");
    std::fs::write(dir.join("plain.toml"), plain).unwrap();
    crawler(dir, &["sweep", "plain.toml", "--refine", "--out", "pfull"]).expect_code(0);
    for i in ["0", "1"] {
        let shard = format!("{i}/2");
        let out = format!("p-{i}");
        crawler(
            dir,
            &["sweep", "plain.toml", "--shard", &shard, "--out", &out],
        )
        .expect_code(0);
    }
    crawler(dir, &["sweep", "merge", "p-1", "p-0", "--out", "pmerged"]).expect_code(0);
    let unrefined: Value = serde_json::from_str(&read(&dir.join("pmerged/sweep.json"))).unwrap();
    assert_eq!(
        unrefined["onset"],
        Value::Null,
        "no refinement unless asked"
    );
    crawler(
        dir,
        &[
            "sweep", "merge", "p-1", "p-0", "--out", "prefined", "--refine",
        ],
    )
    .expect_code(0);
    let pfull_text = read(&dir.join("pfull/sweep.json"));
    let pfull: Value = serde_json::from_str(&pfull_text).unwrap();
    assert!(pfull["onset"].is_object(), "{pfull}");
    assert_eq!(sweep_json_like(&dir.join("prefined"), &pfull), pfull_text);
    assert_eq!(
        read(&dir.join("prefined/sweep.csv")),
        read(&dir.join("pfull/sweep.csv"))
    );
    // Refusals, each naming the directories.
    crawler(
        dir,
        &["sweep", "other.toml", "--shard", "1/2", "--out", "o1"],
    )
    .expect_code(0);
    let refuse = |args: &[&str], wants: &[&str]| {
        let mut all = vec!["sweep", "merge"];
        all.extend(args);
        crawler(dir, &all).expect(2, wants);
        assert!(!dir.join("bad").exists(), "nothing written");
    };
    refuse(
        &["s2-0", "s2-1", "s2-0", "--out", "bad"],
        &["duplicate shard 0/2: s2-0 and s2-0"],
    );
    refuse(
        &["s3-0", "s3-2", "--out", "bad"],
        &["missing shard 1/3", "s3-0 (shard 0/3)", "s3-2 (shard 2/3)"],
    );
    refuse(
        &["s2-0", "o1", "--out", "bad"],
        &[
            "s2-0 and o1 are shards of different sweeps",
            "source",
            "definition",
        ],
    );
    refuse(
        &["s2-0", "s3-1", "s3-2", "--out", "bad"],
        &["shards of different splits: s2-0 (shard 0/2) and s3-1 (shard 1/3)"],
    );
    refuse(
        &["s2-0", "full", "--out", "bad"],
        &["full is not a shard of a sweep", "no `shard` record"],
    );
    refuse(
        &["s2-0", "s2-1", "--out", "s.toml"],
        &["--out s.toml: exists and is not a directory"],
    );
    crawler(dir, &["sweep", "s.toml", "--shard", "0/2", "--refine"]).expect(
        2,
        &["refine on the merged sweep: crawler sweep merge DIR... --out DIR --refine"],
    );
}

#[test]
fn plot_draws_a_run_and_rejects_other_directories() {
    let tmp = tempfile::tempdir().unwrap();
    let topo = shortened(tmp.path(), "chain4_direct.toml", 60.0);
    let out = tmp.path().join("run");
    crawler(
        tmp.path(),
        &["simulate", &topo, "--out", out.to_str().unwrap()],
    )
    .expect_code(0);
    let run = crawler(tmp.path(), &["plot", out.to_str().unwrap()]);
    run.expect_code(0);
    for f in [
        "positions.svg",
        "voltages.svg",
        "strains.svg",
        "limit_cycle.svg",
        "kymograph.svg",
    ] {
        let svg = read(&out.join("figures").join(f));
        assert!(
            svg.contains("<svg") && svg.contains("</svg>"),
            "{f} is not an SVG"
        );
        assert!(run.stdout.contains(f), "{}", run.explain());
    }
    crawler(tmp.path(), &["plot", tmp.path().to_str().unwrap()]).expect_code(2);
}

/// `crawler bench all --smoke`: every benchmark runs briefly and its JSON has every key
/// docs/interface.md lists (no timing is asserted).
#[test]
fn every_benchmark_runs_in_smoke_mode_with_the_interface_keys() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("bench");
    let topologies = repo().join("topologies");
    let run = crawler(
        tmp.path(),
        &[
            "bench",
            "all",
            "--smoke",
            "--out",
            out.to_str().unwrap(),
            "--topologies",
            topologies.to_str().unwrap(),
        ],
    );
    run.expect_code(0);
    let v: Value = serde_json::from_str(&read(&out.join("bench.json"))).unwrap();
    for key in [
        "median_seconds",
        "runs",
        "steps",
        "rhs_evals",
        "max_state_error",
    ] {
        assert!(v["solver"].get(key).is_some(), "solver lacks {key}");
    }
    assert!(v["solver"]["chains"][0]["median_seconds"].as_f64().unwrap() > 0.0);
    let lock = v["lockstep"].as_array().unwrap();
    assert_eq!(lock.len(), 2);
    for p in lock {
        for key in [
            "segments",
            "distributed_steps_per_s",
            "in_process_steps_per_s",
            "bare_ipc_steps_per_s",
        ] {
            assert!(
                p[key].as_f64().is_some_and(|x| x > 0.0),
                "lockstep lacks {key}: {p}"
            );
        }
        for key in ["neighbour_latency_p50_us", "neighbour_latency_p99_us"] {
            let v = &p[key];
            match p["segments"].as_u64() {
                Some(1) => assert!(v.is_null(), "{key} for one segment: {p}"),
                _ => assert!(v.as_f64().is_some_and(|x| x > 0.0), "{key}: {p}"),
            }
        }
    }
    let wave = v["wave"].as_array().unwrap();
    assert!(!wave.is_empty());
    for p in wave {
        for m in ["coupled", "distributed"] {
            for key in ["period", "crawl_speed", "wave_speed", "phase_lags"] {
                assert!(p[m].get(key).is_some(), "wave {m} lacks {key}: {p}");
            }
        }
        assert_eq!(p["coupled"]["oscillating"], true, "{p}");
    }
    for key in ["cpu", "cores", "kernel"] {
        assert!(v["machine"].get(key).is_some());
    }
    for t in [
        "iceoryx2_spin",
        "iceoryx2_blocking",
        "unix_datagram",
        "tcp_loopback",
    ] {
        for key in ["p50_us", "p99_us", "p999_us", "max_us", "round_trips"] {
            assert!(
                v["latency"]["transports"][t].get(key).is_some(),
                "latency {t} lacks {key}"
            );
        }
    }
    let schemes = &v["schemes"];
    assert_eq!(
        schemes["t_end"], 80.0,
        "smoke mode: chain4_direct over t_end 80"
    );
    assert_eq!(schemes["side_by_side"].as_array().unwrap().len(), 5);
    assert_eq!(schemes["work_precision"].as_array().unwrap().len(), 20);
    let svg = read(&out.join("work_precision.svg"));
    assert!(svg.starts_with("<svg"), "work_precision.svg is not an SVG");
    let md = read(&out.join("BENCHMARKS.md"));
    assert!(md.contains("### Lockstep steps per second"), "{md}");
    assert!(md.contains("### Work-precision"), "{md}");
}

/// A closed stdout (`crawler simulate ... | head -0`) ends the command quietly, as a Unix
/// filter ends, after the outputs are written: no panic in `println!`.
#[test]
fn a_closed_stdout_is_not_a_panic() {
    use std::os::unix::process::ExitStatusExt;
    let tmp = tempfile::tempdir().unwrap();
    let topo = shortened(tmp.path(), "single.toml", 20.0);
    let out = tmp.path().join("out");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_crawler"))
        .args(["simulate", &topo, "--out", out.to_str().unwrap()])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take()); // the reader goes away before anything is printed
    let o = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(
        o.status.signal() == Some(13) || o.status.success(),
        "{:?}: {stderr}",
        o.status
    );
    assert!(out.join("summary.json").exists(), "the outputs come first");
}

/// `[time] scheme = "overlap"` (docs/overlap.md) through the command line: `simulate
/// --method lockstep` runs it with 2 sweeps per window of 0.1 (a fifth of the Jacobi
/// scheme's rounds at h = 0.01), reports its exchange in `coupling`, and its gait is at
/// least as close to the coupled solver's as the Jacobi scheme's; `crawler run` computes
/// the same bits with one process per segment.
#[test]
fn the_overlap_scheme_is_accurate_and_runs_distributed_alike() {
    let tmp = tempfile::tempdir().unwrap();
    // The bundled file names no scheme: its window fits, so it runs the overlap scheme.
    let overlap = shortened(tmp.path(), "chain4_direct.toml", 120.0);
    let jacobi = tmp.path().join("jacobi.toml");
    std::fs::copy(&overlap, &jacobi).unwrap();
    let jacobi = with_scheme(&jacobi.display().to_string(), "jacobi");
    let summary = |topo: &str, method: &str, out: &str| -> Value {
        let dir = tmp.path().join(out);
        crawler(
            tmp.path(),
            &[
                "simulate",
                topo,
                "--method",
                method,
                "--out",
                dir.to_str().unwrap(),
            ],
        )
        .expect_code(0);
        serde_json::from_str(&read(&dir.join("summary.json"))).unwrap()
    };
    let c = summary(&jacobi, "coupled", "coupled");
    let j = summary(&jacobi, "lockstep", "jacobi");
    let o = summary(&overlap, "lockstep", "overlap");
    let k = &o["coupling"];
    assert_eq!(k["scheme"], "overlap", "{k}");
    assert_eq!(k["rounds"], 1200 * 2, "{k}");
    assert_eq!(k["windows"], 1200, "{k}");
    assert_eq!((&k["sweeps"], &k["ghosts"]), (&2.into(), &1.into()), "{k}");
    assert_eq!(j["coupling"]["rounds"], 12000);
    let bytes = k["bytes"].as_u64().unwrap();
    let messages = k["messages"].as_u64().unwrap();
    let largest = k["message_bytes"].as_u64().unwrap();
    assert!(
        messages > 0 && bytes <= messages * largest && largest <= 2848,
        "{k}"
    );
    let rel =
        |s: &Value, key: &str| (s[key].as_f64().unwrap() / c[key].as_f64().unwrap() - 1.0).abs();
    for key in ["period", "crawl_speed"] {
        assert!(
            rel(&o, key) < 1e-5,
            "{key}: overlap {} vs coupled {}",
            o[key],
            c[key]
        );
        assert!(
            rel(&o, key) <= rel(&j, key),
            "{key}: overlap {} jacobi {}",
            o[key],
            j[key]
        );
    }
    // One thread (the default runs a sweep's segments on one per core): the same bits.
    let one = tmp.path().join("overlap.jobs1");
    crawler(
        tmp.path(),
        &[
            "simulate",
            &overlap,
            "--method",
            "lockstep",
            "--jobs",
            "1",
            "--out",
            one.to_str().unwrap(),
        ],
    )
    .expect_code(0);
    same_files(&tmp.path().join("overlap"), &one);
    // One process per segment: the same bits, and the same exchange counted.
    let dist = tmp.path().join("overlap.run");
    crawler(
        tmp.path(),
        &["run", &overlap, "--out", dist.to_str().unwrap()],
    )
    .expect_code(0);
    same_files(&tmp.path().join("overlap"), &dist);
    let d: Value = serde_json::from_str(&read(&dist.join("summary.json"))).unwrap();
    assert_eq!(d["coupling"], o["coupling"]);
    nothing_left(&d);
}

/// `[time] accept_tol`: a window whose last sweep changed a waveform by more than it is
/// not accepted; both runners stop with exit 1 at the same window, name the segment, the
/// window's time and the change, and keep what came before (`complete: false`).
#[test]
fn an_overlap_window_that_is_not_accepted_stops_both_runners_alike() {
    let tmp = tempfile::tempdir().unwrap();
    let text = read(Path::new(&shortened(
        tmp.path(),
        "chain4_direct.toml",
        40.0,
    )))
    .replacen(
        "[time]",
        "[time]\nscheme = \"overlap\"\naccept_tol = 0.5",
        1,
    );
    let topo = tmp.path().join("strict.toml");
    std::fs::write(&topo, text).unwrap();
    let topo = topo.display().to_string();
    let mut ends = Vec::new();
    for (cmd, out) in [("simulate", "lock"), ("run", "dist")] {
        let dir = tmp.path().join(out);
        let mut args = vec![cmd, &topo, "--out", dir.to_str().unwrap()];
        if cmd == "simulate" {
            args.extend(["--method", "lockstep"]);
        }
        let o = crawler(tmp.path(), &args);
        o.expect(1, &["did not converge", "(accept_tol 5e-1)", "segment "]);
        let s: Value = serde_json::from_str(&read(&dir.join("summary.json"))).unwrap();
        assert_eq!(s["complete"], false);
        let worst = &s["coupling"]["largest_sweep_change"];
        assert!(worst["change"].as_f64().unwrap() <= 0.5, "{worst}");
        let why = o.stderr.lines().find(|l| l.contains("did not converge"));
        ends.push((s["final"]["t"].as_f64().unwrap(), why.unwrap().to_string()));
    }
    assert!(ends[0].0 > 0.0 && ends[0].0 < 40.0, "{ends:?}");
    assert_eq!(ends[0], ends[1]);
}

/// The messages per round of the overlap scheme with one ghost per side, counted by hand
/// (docs/overlap.md): segment i takes the waveforms of the segments within 2 of it (its
/// sub-chain i-1..=i+1, the owner of mass i-2 and segment i+2), and with a strain edge
/// from i-2 to i-1 also segment i-3 (the strain S_(i-2) = x_(i-2) - x_(i-3)).
fn overlap_sources(n: u64, i: u64, strain_up: bool) -> u64 {
    let near = (1..=n).filter(|&j| j != i && j.abs_diff(i) <= 2).count() as u64;
    near + u64::from(strain_up && i >= 4)
}

/// `crawler run` of the overlap scheme equals `simulate --method lockstep` byte for byte
/// (N = 1, 2, 8, 24; N = 4 above, and with a stimulus pulse) and counts the messages the
/// scheme sends.
#[test]
fn overlap_runs_equal_their_in_process_scheme() {
    let tmp = tempfile::tempdir().unwrap();
    let overlap = |text: String, name: &str| -> String {
        let text = text.replacen("[time]", "[time]\nscheme = \"overlap\"", 1);
        let p = tmp.path().join(name);
        std::fs::write(&p, text).unwrap();
        p.display().to_string()
    };
    let two = "name = \"two\"\nsegments = 2\n[time]\nt_end = 30.0\n[[segment]]\nid = 1\nv0 = 2.0\n\
               [[segment]]\nid = 2\nv0 = -2.0\n[[edge]]\nfrom = 1\nto = 2\nsignal = \"strain\"\ngain = -20000.0\n\
               [[edge]]\nfrom = 2\nto = 1\nsignal = \"strain\"\ngain = 20000.0\n";
    let cases = [
        (
            overlap(
                read(Path::new(&shortened(tmp.path(), "single.toml", 30.0))),
                "s.toml",
            ),
            30.0,
        ),
        (overlap(two.to_string(), "two.toml"), 30.0),
        (
            overlap(
                read(Path::new(&shortened(
                    tmp.path(),
                    "chain8_retrograde.toml",
                    20.0,
                ))),
                "c8.toml",
            ),
            20.0,
        ),
        (overlap(chain24(), "c24.toml"), 2.0),
        // A pulse whose edges fall inside windows (the sweeps cut there).
        (
            overlap(
                "name = \"pulse\"\nsegments = 4\n[time]\nt_end = 20.0\n[[segment]]\nid = 1\nv0 = 2.0\n\
                 [[stimulus]]\nsegment = 3\nstart = 10.03\nend = 10.57\ncurrent = 30000.0\n"
                    .to_string()
                    + &(1..4)
                        .map(|i| {
                            format!(
                                "[[edge]]\nfrom = {i}\nto = {}\nsignal = \"strain\"\ngain = -20000.0\n",
                                i + 1
                            )
                        })
                        .collect::<String>(),
                "pulse.toml",
            ),
            20.0,
        ),
    ];
    for (k, (topo, t_end)) in cases.iter().enumerate() {
        let (lock, dist) = (
            tmp.path().join(format!("lock{k}")),
            tmp.path().join(format!("dist{k}")),
        );
        let (l, s) = lockstep_and_run(tmp.path(), topo, &lock, &dist);
        nothing_left(&s);
        let c = &s["coupling"];
        assert_eq!(c, &l["coupling"], "{topo}");
        // Windows of 0.1, 2 sweeps each.
        let rounds = (t_end / 0.1_f64).round() as u64 * 2;
        assert_eq!(
            (&c["scheme"], c["rounds"].as_u64()),
            (&"overlap".into(), Some(rounds)),
            "{c}"
        );
        let n = s["segments"].as_u64().unwrap();
        // Strain edges from every segment to the next (and back, which adds no source).
        let per_round: u64 = (1..=n).map(|i| overlap_sources(n, i, true)).sum();
        assert_eq!(
            c["messages"].as_u64(),
            Some(rounds * per_round),
            "{topo}: {c}"
        );
    }
}

/// A fault as an experiment (docs/model.md section 6): chain8_fault's middle segment loses
/// its controller. Its voltage decays as `exp(-(t - at))`; the other segments keep
/// crawling at another period; the coupled solver, the overlap scheme and the Jacobi
/// scheme (each in this process and one process per segment, byte for byte) tell the same
/// story to the schemes' accuracy.
#[test]
fn a_lost_controller_changes_the_wave_alike_in_every_runner() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let text = read(&repo().join("topologies/chain8_fault.toml"))
        .replace("t_end = 400.0", "t_end = 200.0")
        .replace("at = 150.0", "at = 80.0")
        .replace("until = 250.0", "until = 130.0");
    assert!(text.contains("at = 80.0") && text.contains("until = 130.0"));
    let topo = dir.join("fault.toml");
    std::fs::write(&topo, &text).unwrap();
    let topo = topo.to_str().unwrap();
    let summary = |out: &str| -> serde_json::Value {
        serde_json::from_str(&read(&dir.join(out).join("summary.json"))).unwrap()
    };
    crawler(dir, &["simulate", topo, "--out", "coupled"]).expect_code(0);
    crawler(
        dir,
        &[
            "simulate", topo, "--method", "lockstep", "--out", "lockstep",
        ],
    )
    .expect_code(0);
    crawler(dir, &["run", topo, "--quiet", "--out", "run"]).expect_code(0);
    for f in ["trajectory.csv", "events.csv"] {
        assert!(
            std::fs::read(dir.join("run").join(f)).unwrap()
                == std::fs::read(dir.join("lockstep").join(f)).unwrap(),
            "run and lockstep differ in {f}"
        );
    }
    let (c, l) = (summary("coupled"), summary("lockstep"));
    let phases = |s: &serde_json::Value| s["fault_analysis"]["phases"].as_array().unwrap().clone();
    let (pc, pl) = (phases(&c), phases(&l));
    assert_eq!(pc.len(), 3, "{pc:?}");
    let spans: Vec<&serde_json::Value> = pc.iter().map(|p| &p["span"]).collect();
    assert_eq!(
        spans,
        [
            &serde_json::json!([0.0, 80.0]),
            &serde_json::json!([80.0, 130.0]),
            &serde_json::json!([130.0, 200.0])
        ]
    );
    assert_eq!(pc[1]["faults"], serde_json::json!([1]));
    for (a, b) in pc.iter().zip(&pl) {
        for key in ["period", "crawl_speed"] {
            let (x, y) = (a[key].as_f64().unwrap(), b[key].as_f64().unwrap());
            assert!(
                (x - y).abs() <= 1e-3 * x.abs(),
                "{key}: coupled {x}, lockstep {y}"
            );
        }
    }
    // The dead controller's segment stops switching; the others slow down.
    assert!(pc[1]["periods"][3].is_null(), "{:?}", pc[1]);
    let (before, during) = (
        pc[0]["period"].as_f64().unwrap(),
        pc[1]["period"].as_f64().unwrap(),
    );
    assert!(during > 1.02 * before, "before {before}, during {during}");
    // V_4 decays like exp(-(t - 80)) during the fault: gone at its end.
    let rows = read(&dir.join("coupled/trajectory.csv"));
    let header: Vec<&str> = rows.lines().next().unwrap().split(',').collect();
    let v4 = header.iter().position(|&h| h == "V4").unwrap();
    let row = rows
        .lines()
        .skip(1)
        .map(|l| {
            l.split(',')
                .map(|v| v.parse::<f64>().unwrap())
                .collect::<Vec<f64>>()
        })
        .find(|r| (r[0] - 129.0).abs() < 1e-9)
        .unwrap();
    assert!(row[v4].abs() < 1e-15 * 1e3, "V4 at t = 129: {}", row[v4]);
    // The Jacobi scheme takes them too: byte for byte in this process and one process per
    // segment, and the same phases as the coupled solver to the scheme's accuracy.
    let jacobi = dir.join("jacobi.toml");
    std::fs::write(
        &jacobi,
        text.replace("h = 0.01", "h = 0.01\nscheme = \"jacobi\""),
    )
    .unwrap();
    let jacobi = jacobi.to_str().unwrap();
    crawler(
        dir,
        &["simulate", jacobi, "--method", "lockstep", "--out", "jl"],
    )
    .expect_code(0);
    crawler(dir, &["run", jacobi, "--quiet", "--out", "jr"]).expect_code(0);
    for f in ["trajectory.csv", "events.csv"] {
        assert!(
            std::fs::read(dir.join("jr").join(f)).unwrap()
                == std::fs::read(dir.join("jl").join(f)).unwrap(),
            "Jacobi run and lockstep differ in {f}"
        );
    }
    let j = summary("jl");
    assert_eq!(j["coupling"]["scheme"], "jacobi", "{}", j["coupling"]);
    for (a, b) in pc.iter().zip(&phases(&j)) {
        for key in ["period", "crawl_speed"] {
            let (x, y) = (a[key].as_f64().unwrap(), b[key].as_f64().unwrap());
            assert!(
                (x - y).abs() <= 1e-3 * x.abs(),
                "{key}: coupled {x}, Jacobi {y}"
            );
        }
    }
}

/// Edge delays (docs/model.md section 7): chain4_direct with every edge delayed by 0.5.
/// The Jacobi scheme delivers the published past (in this process and one process per
/// segment, byte for byte) and agrees with the coupled solver's delay equation to the
/// scheme's accuracy; the overlap scheme and delays below h are refused with exit 2.
#[test]
fn delayed_edges_agree_in_every_runner_that_takes_them() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let text = read(&repo().join("topologies/chain4_direct.toml"))
        .replace("t_end = 400.0", "t_end = 150.0")
        .replace("gain = 20000.0", "gain = 20000.0\ndelay = 0.5")
        .replace("gain = -20000.0", "gain = -20000.0\ndelay = 0.5");
    assert_eq!(text.matches("delay = 0.5").count(), 6);
    let jacobi = text.replace("h = 0.01", "h = 0.01\nscheme = \"jacobi\"");
    for (name, body) in [("overlap.toml", &text), ("jacobi.toml", &jacobi)] {
        std::fs::write(dir.join(name), body).unwrap();
    }
    let summary = |out: &str| -> serde_json::Value {
        serde_json::from_str(&read(&dir.join(out).join("summary.json"))).unwrap()
    };
    crawler(dir, &["simulate", "jacobi.toml", "--out", "coupled"]).expect_code(0);
    crawler(
        dir,
        &[
            "simulate",
            "jacobi.toml",
            "--method",
            "lockstep",
            "--out",
            "lockstep",
        ],
    )
    .expect_code(0);
    crawler(dir, &["run", "jacobi.toml", "--quiet", "--out", "run"]).expect_code(0);
    for f in ["trajectory.csv", "events.csv"] {
        assert!(
            std::fs::read(dir.join("run").join(f)).unwrap()
                == std::fs::read(dir.join("lockstep").join(f)).unwrap(),
            "run and lockstep differ in {f}"
        );
    }
    let (c, l) = (summary("coupled"), summary("lockstep"));
    let delayed = c["delayed_edges"]
        .as_array()
        .expect("the summary lists the delayed edges");
    assert_eq!(delayed.len(), 6);
    assert_eq!(
        (&delayed[0]["edge"], &delayed[0]["delay"]),
        (&1.into(), &0.5.into())
    );
    let (tc, tl) = (c["period"].as_f64().unwrap(), l["period"].as_f64().unwrap());
    assert!(
        (tl - tc).abs() < 1e-3 * tc,
        "periods {tc} (coupled), {tl} (jacobi)"
    );
    // The delay changes the wave: the undelayed chain's period is 13.30.
    assert!(tc > 14.5, "period {tc}");
    crawler(dir, &["run", "overlap.toml", "--out", "o"])
        .expect(2, &["edge 1: delay = 0.5", "does not take edge delays"]);
    std::fs::write(
        dir.join("short.toml"),
        jacobi.replace("delay = 0.5", "delay = 0.004"),
    )
    .unwrap();
    crawler(
        dir,
        &[
            "simulate",
            "short.toml",
            "--method",
            "lockstep",
            "--out",
            "s",
        ],
    )
    .expect(
        2,
        &["delay = 0.004 is below the communication step h = 0.01"],
    );
    assert!(
        !dir.join("o").exists() && !dir.join("s").exists(),
        "nothing written"
    );
}

/// `crawler run --clock wall --rate R` (docs/transport.md, "Free running"): the Jacobi
/// scheme run free, paced to the wall clock, each segment using the newest neighbour data.
/// Not deterministic, so only what must hold whatever the scheduler did is asserted: it
/// completes, every interval is counted, the delay statistics are ordered, the drift from
/// the lockstep run is reported, nothing is left, and it says it is not deterministic.
#[test]
fn a_free_run_paced_by_the_wall_clock_reports_its_delays_and_drift() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let text = read(&repo().join("topologies/chain4_direct.toml"))
        .replace("t_end = 400.0", "t_end = 100.0")
        .replace("h = 0.01", "h = 0.01\nscheme = \"jacobi\"");
    std::fs::write(dir.join("free.toml"), &text).unwrap();
    std::fs::write(
        dir.join("overlap.toml"),
        text.replace("scheme = \"jacobi\"", ""),
    )
    .unwrap();
    let run = crawler(
        dir,
        &[
            "run",
            "free.toml",
            "--clock",
            "wall",
            "--rate",
            "200",
            "--quiet",
            "--out",
            "w",
        ],
    );
    run.expect_code(0);
    for want in ["NOT deterministic", "drift from the lockstep run"] {
        assert!(
            run.stdout.contains(want),
            "stdout lacks {want:?}\n{}",
            run.explain()
        );
    }
    let s: serde_json::Value = serde_json::from_str(&read(&dir.join("w/summary.json"))).unwrap();
    assert_eq!(s["complete"], true);
    let c = &s["distributed"]["clock"];
    assert_eq!(c["mode"], "wall");
    assert_eq!(c["rate"], 200.0);
    assert_eq!(c["deterministic"], false);
    assert_eq!(c["hold"], "zoh");
    let d = &c["delay"];
    assert_eq!(
        d["intervals"],
        4 * 10_000,
        "every interval of every segment"
    );
    let f = |k: &str| d[k].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&f("fresh_fraction")));
    assert!(
        0.0 <= f("p50") && f("p50") <= f("p99") && f("p99") <= f("max"),
        "{d}"
    );
    assert!(f("mean") <= f("max"));
    assert!(c["achieved_rate"].as_f64().unwrap() > 0.0);
    let drift = &c["drift"];
    assert!(drift["period"].as_f64().unwrap().is_finite(), "{c}");
    assert!(drift["lockstep_period"].as_f64().unwrap() > 10.0);
    assert!(
        s["distributed"]["leftovers"].as_array().unwrap().is_empty(),
        "nothing left in shared memory"
    );
    let rows = read(&dir.join("w/trajectory.csv")).lines().count();
    assert_eq!(rows, 1 + 2001, "every sample of t = 0 .. 100 every 0.05");
    // What a free run refuses, before anything starts.
    for (args, expect) in [
        (vec!["free.toml", "--clock", "wall"], "needs --rate"),
        (vec!["free.toml", "--rate", "10"], "needs --clock wall"),
        (
            vec!["overlap.toml", "--clock", "wall", "--rate", "10"],
            "runs the Jacobi scheme",
        ),
        (
            vec!["free.toml", "--clock", "wall", "--rate", "10", "--open"],
            "not open",
        ),
        (
            vec!["free.toml", "--clock", "wall", "--rate", "0"],
            "not a rate",
        ),
    ] {
        let mut a = vec!["run"];
        a.extend(args);
        a.extend(["--out", "x"]);
        crawler(dir, &a).expect(2, &[expect]);
        assert!(!dir.join("x").exists());
    }
}

/// The phase model where it must hold: two segments with their own masses, coupled by
/// two strain edges of unequal gains. As the edges' scale s halves, the simulated lag
/// approaches the model's locked lag linearly (its error halves: first order in s) and
/// the period its prediction `T / (1 + s delta)` quadratically (the error quarters); the
/// linear extrapolation of the lags to s = 0 lands on the prediction.
#[test]
fn the_phase_model_predicts_the_lags_of_weakly_coupled_segments() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("pm");
    let file = repo().join("tests/data/phase/pair_asymmetric.toml");
    let run = crawler(
        tmp.path(),
        &[
            "phase-model",
            file.to_str().unwrap(),
            "--scales",
            "0.0025,0.005,0.01",
            "--t-end",
            "12000",
            "--systems",
            "isolated",
            "--starts",
            "8",
            "--out",
            out.to_str().unwrap(),
        ],
    );
    run.expect_code(0);
    let json: Value = serde_json::from_str(&read(&out.join("phase_model.json"))).unwrap();
    assert_eq!(json["complete"], true);
    let states = json["locked_states"].as_array().unwrap();
    let stable: Vec<&Value> = states.iter().filter(|s| s["stable"] == true).collect();
    assert_eq!(stable.len(), 1, "{states:?}");
    let predicted = stable[0]["lags"][0].as_f64().unwrap();
    let rows = json["comparison"].as_array().unwrap();
    let field = |r: &Value, k: &str| r["isolated"][k].as_f64().unwrap_or_else(|| panic!("{r}"));
    let lag_err: Vec<f64> = rows.iter().map(|r| field(r, "lag_error")).collect();
    let period_err: Vec<f64> = rows.iter().map(|r| field(r, "period_error")).collect();
    for r in rows {
        assert_eq!(r["isolated"]["locked"], true, "{r}");
        assert_eq!(r["isolated"]["nearest_state"], 0, "{r}");
        assert_eq!(r["chain"]["simulated"], false, "{r}");
    }
    for k in 0..2 {
        let lag_ratio = lag_err[k + 1] / lag_err[k];
        let period_ratio = period_err[k + 1] / period_err[k];
        assert!((1.6..2.4).contains(&lag_ratio), "lag errors {lag_err:?}");
        assert!(
            (3.0..5.5).contains(&period_ratio),
            "period errors {period_err:?}"
        );
    }
    let lag = |r: &Value| r["isolated"]["lags"][0].as_f64().unwrap();
    let extrapolated = 2.0 * lag(&rows[0]) - lag(&rows[1]);
    assert!(
        (extrapolated - predicted).abs() < 5e-4,
        "extrapolated {extrapolated}, predicted {predicted}"
    );
    let csv = read(&out.join("phase_model.csv"));
    assert_eq!(csv.lines().count(), 4, "{csv}");
    assert!(read(&out.join("interaction.csv")).starts_with("psi_over_period,H_strain\n"));
    assert!(read(&out.join("figures/phase_model.svg")).contains("<svg"));
}

/// Where the model breaks, the command still measures both systems the same way: on
/// chain4_direct at full scale the chain's period over the last quarter of the run is
/// the one `crawler simulate` reports over its own window, and the chain makes the
/// direct (tail-to-head) wave the file is built for.
#[test]
fn the_phase_model_measures_the_chain_as_simulate_does() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("pm");
    let sim = tmp.path().join("sim");
    let file = topology("chain4_direct.toml");
    crawler(
        tmp.path(),
        &[
            "phase-model",
            &file,
            "--scales",
            "1",
            "--t-end",
            "400",
            "--starts",
            "8",
            "--out",
            out.to_str().unwrap(),
        ],
    )
    .expect_code(0);
    crawler(
        tmp.path(),
        &["simulate", &file, "--out", sim.to_str().unwrap()],
    )
    .expect_code(0);
    let json: Value = serde_json::from_str(&read(&out.join("phase_model.json"))).unwrap();
    let summary: Value = serde_json::from_str(&read(&sim.join("summary.json"))).unwrap();
    let chain = &json["comparison"][0]["chain"];
    assert_eq!(chain["pattern"], "direct", "{chain}");
    let (p, q) = (
        chain["period"].as_f64().unwrap(),
        summary["period"].as_f64().unwrap(),
    );
    assert!((p - q).abs() < 1e-3 * q, "phase-model {p}, simulate {q}");
    assert_eq!(json["comparison"][0]["isolated"]["simulated"], true);
}
