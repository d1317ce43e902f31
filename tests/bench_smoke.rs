//! Smoke tests of `crawler bench`: the output has every key of docs/interface.md and
//! BENCHMARKS.md and the statistics are consistent. No timing thresholds, and no
//! assertion that the soak is flat (a benchmark, not a test).

use std::path::Path;
use std::process::Command;
use std::sync::Mutex;

/// The latency benchmark spins on both cores: never run two at once (nor a soak beside it).
static SERIAL: Mutex<()> = Mutex::new(());

const TRANSPORTS: [&str; 4] = [
    "iceoryx2_spin",
    "iceoryx2_blocking",
    "unix_datagram",
    "tcp_loopback",
];

#[test]
fn bench_latency_json_has_every_transport_and_key() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let out = Command::new(env!("CARGO_BIN_EXE_crawler"))
        .args([
            "bench",
            "latency",
            "--json",
            "--round-trips",
            "200",
            "--payloads",
            "64,5000,65536",
        ])
        .output()
        .expect("crawler runs");
    assert!(
        out.status.success(),
        "crawler bench latency failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(v["bench"], "latency");
    assert_eq!(v["payload_bytes"], 64);
    for key in ["cpu", "cores", "kernel"] {
        assert!(!v["machine"][key].is_null(), "machine.{key} missing");
    }
    for t in TRANSPORTS {
        let s = &v["transports"][t];
        assert!(s.is_object(), "transport {t} missing in {v}");
        assert_eq!(s["round_trips"], 200, "{t}");
        let f = |k: &str| {
            s[k].as_f64()
                .unwrap_or_else(|| panic!("{t}.{k} missing or not a number"))
        };
        let (p50, p99, p999, max) = (f("p50_us"), f("p99_us"), f("p999_us"), f("max_us"));
        assert!(f("mean_us") > 0.0, "{t}");
        assert!(
            0.0 < p50 && p50 <= p99 && p99 <= p999 && p999 <= max,
            "{t}: p50 {p50} p99 {p99} p99.9 {p999} max {max}"
        );
    }
    // The payload sweep: every size with the three transports, in order.
    let sweep = v["payloads"].as_array().expect("payloads");
    let got: Vec<(u64, &str)> = sweep
        .iter()
        .map(|p| {
            (
                p["bytes"].as_u64().unwrap(),
                p["transport"].as_str().unwrap(),
            )
        })
        .collect();
    let mut want = Vec::new();
    for bytes in [64, 5000, 65536] {
        for t in ["iceoryx2_loan", "unix_datagram", "tcp_loopback"] {
            want.push((bytes, t));
        }
    }
    assert_eq!(got, want);
    for p in sweep {
        assert_eq!(p["round_trips"], 200, "{p}");
        let (p50, p99) = (p["p50_us"].as_f64().unwrap(), p["p99_us"].as_f64().unwrap());
        assert!(0.0 < p50 && p50 <= p99, "{p}");
    }
}

#[test]
fn bench_latency_refuses_messages_beyond_64_kib() {
    let out = Command::new(env!("CARGO_BIN_EXE_crawler"))
        .args(["bench", "latency", "--payloads", "64,65537"])
        .output()
        .expect("crawler runs");
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--payloads: a message has 1 to 65536 bytes, found 65537"),
        "{err}"
    );
}

#[test]
fn latency_run_checks_and_counts() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let r =
        coordinator::bench::latency::run(Path::new(env!("CARGO_BIN_EXE_crawler")), 200, 20, &[])
            .expect("latency benchmark runs");
    assert!(r.payloads.is_empty());
    assert_eq!(r.transports.len(), TRANSPORTS.len());
    for t in TRANSPORTS {
        let s = &r.transports[t];
        assert_eq!(s.round_trips, 200);
        assert_eq!(s.warmup, 20);
        assert!(0.0 < s.min_us && s.min_us <= s.p50_us && s.p999_us <= s.max_us);
    }
}

/// Top-level keys of `crawler bench soak --json` (BENCHMARKS.md, "Soak").
const SOAK_KEYS: [&str; 27] = [
    "bench",
    "machine",
    "load_average_start",
    "load_average_end",
    "topology",
    "segments",
    "steps",
    "h",
    "t_end",
    "sample_every",
    "sample_ms",
    "warmup_seconds",
    "samples_total",
    "samples",
    "window_seconds",
    "wall_seconds",
    "stepping_seconds",
    "steps_per_s",
    "wait_strategy",
    "run_id",
    "complete",
    "processes",
    "shm",
    "recording",
    "rss_flat",
    "fds_flat",
    "shm_flat",
];

/// Numeric keys of each entry of `processes`.
const SOAK_PROCESS_NUMBERS: [&str; 13] = [
    "pid",
    "samples",
    "rss_start_kib",
    "rss_end_kib",
    "rss_max_kib",
    "rss_peak_kib",
    "rss_slope_kib_per_million_steps",
    "expected_growth_kib",
    "shmem_growth_kib",
    "unexplained_growth_kib",
    "fds_start",
    "fds_end",
    "fds_max",
];

#[test]
fn bench_soak_json_samples_every_process() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let out = Command::new(env!("CARGO_BIN_EXE_crawler"))
        .args([
            "bench",
            "soak",
            "--steps",
            "20000",
            "--sample-ms",
            "100",
            "--json",
        ])
        .output()
        .expect("crawler runs");
    assert!(
        out.status.success(),
        "crawler bench soak failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    for key in SOAK_KEYS {
        assert!(!v[key].is_null(), "{key} missing in {v}");
    }
    assert_eq!(v["bench"], "soak");
    assert_eq!(v["segments"], 8);
    assert_eq!(v["steps"], 20000);
    assert_eq!(v["complete"], true);
    let num = |v: &serde_json::Value, k: &str| {
        let x = v[k]
            .as_f64()
            .unwrap_or_else(|| panic!("{k} missing or not a number in {v}"));
        assert!(x.is_finite(), "{k} = {x}");
        x
    };
    for k in [
        "h",
        "t_end",
        "sample_every",
        "warmup_seconds",
        "wall_seconds",
        "stepping_seconds",
        "steps_per_s",
    ] {
        assert!(num(&v, k) > 0.0, "{k}");
    }
    assert!((num(&v, "t_end") / num(&v, "h") - 20000.0).abs() < 1e-6);
    assert!(num(&v, "samples") >= 2.0);
    for k in ["load_average_start", "load_average_end", "window_seconds"] {
        assert!(v[k].as_array().is_some_and(|a| !a.is_empty()), "{k}");
    }
    let procs = v["processes"].as_array().expect("processes");
    assert_eq!(procs.len(), 9, "the coordinator and 8 segments");
    assert_eq!(procs[0]["name"], "coordinator");
    for (i, p) in procs.iter().enumerate().skip(1) {
        assert_eq!(p["name"], format!("segment {i}"));
    }
    for p in procs {
        for k in SOAK_PROCESS_NUMBERS {
            num(p, k);
        }
        assert!(
            num(p, "rss_start_kib") > 0.0 && num(p, "fds_start") > 0.0,
            "{p}"
        );
        assert!(num(p, "rss_max_kib") >= num(p, "rss_end_kib"), "{p}");
        assert!(
            p["rss_flat"].is_boolean() && p["fds_flat"].is_boolean(),
            "{p}"
        );
        for part in ["anon", "file", "shmem"] {
            let pair = p["rss_split_kib"][part].as_array().expect("[start, end]");
            assert_eq!(pair.len(), 2, "{p}");
            assert!(pair.iter().all(|x| x.as_u64().is_some()), "{p}");
        }
    }
    let shm = &v["shm"];
    assert_eq!(
        shm["prefix"],
        format!("crawler.{}.", v["run_id"].as_str().unwrap())
    );
    for k in [
        "files_start",
        "files_end",
        "files_max",
        "bytes_start",
        "bytes_end",
        "bytes_max",
        "files_after_exit",
    ] {
        num(shm, k);
    }
    assert!(
        num(shm, "files_start") > 0.0,
        "the run's shared memory is seen"
    );
    let rec = &v["recording"];
    for k in [
        "trajectory_rows",
        "trajectory_bytes",
        "events",
        "events_bytes",
        "periods",
        "trajectory_memory_bytes",
        "expected_growth_kib",
        "expected_growth_kib_per_million_steps",
    ] {
        num(rec, k);
    }
    assert!(num(rec, "trajectory_rows") <= 2001.0);
    for k in ["rss_flat", "fds_flat", "shm_flat"] {
        assert!(v[k].is_boolean(), "{k}");
    }
}

/// `crawler bench <args>`: stdout of a successful run.
fn bench(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_crawler"))
        .arg("bench")
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("crawler runs");
    assert!(
        out.status.success(),
        "crawler bench {} failed: {}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("UTF-8 output")
}

/// The subcommands of `crawler bench` as documented (short sizes and times): each prints
/// its table, or with `--json` one object `{"bench": kind, "points": [...]}` whose points
/// have the keys of BENCHMARKS.md.
#[test]
fn bench_subcommands_print_their_tables_and_json() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let table = bench(&["lockstep", "--sizes", "1,2", "--t-end", "1"]);
    assert!(table.contains("distributed steps/s"), "{table}");
    assert_eq!(
        table.lines().count(),
        3,
        "a header and one line per size\n{table}"
    );
    let json = |args: &[&str], kind: &str, keys: &[&str], points: usize| {
        let text = bench(args);
        let v: serde_json::Value = serde_json::from_str(&text).expect("one JSON object");
        assert_eq!(v["bench"], kind, "{v}");
        let p = v["points"].as_array().expect("points");
        assert_eq!(p.len(), points, "{v}");
        for k in keys {
            assert!(!p[0][k].is_null(), "{kind}: points[0].{k} missing in {v}");
        }
    };
    json(
        &["lockstep", "--json", "--sizes", "2", "--t-end", "1"],
        "lockstep",
        &[
            "segments",
            "steps",
            "wait_strategy",
            "distributed_steps_per_s",
            "in_process_steps_per_s",
            "bare_ipc_steps_per_s",
            "distributed_over_bare",
            "neighbour_latency_p50_us",
            "neighbour_latency_p99_us",
        ],
        1,
    );
    json(
        &["scaling", "--json", "--sizes", "1,4", "--t-end", "20"],
        "scaling",
        &[
            "family",
            "segments",
            "steps",
            "us_per_segment_period",
            "linear_solver",
        ],
        4,
    );
    json(
        &[
            "wave",
            "--json",
            "--coupled-only",
            "--gains",
            "1",
            "--t-end",
            "20",
        ],
        "wave",
        &["topology", "segments", "gain_scale", "t_end", "coupled"],
        bundled_chains(),
    );
    let table = bench(&["scaling", "--sizes", "1", "--t-end", "20"]);
    assert!(table.contains("us/seg-per"), "{table}");

    // The co-simulation schemes in one process, measured alike: every scheme, size and
    // family, in order, each with its own linear solver.
    let out = bench(&[
        "scaling",
        "--json",
        "--sizes",
        "3",
        "--t-end",
        "10",
        "--schemes",
        "jacobi,overlap",
    ]);
    let v: serde_json::Value = serde_json::from_str(&out).expect("one JSON object");
    let points = v["points"].as_array().expect("points");
    let got: Vec<(&str, &str)> = points
        .iter()
        .map(|p| (p["scheme"].as_str().unwrap(), p["family"].as_str().unwrap()))
        .collect();
    assert_eq!(
        got,
        [
            ("jacobi", "wave"),
            ("jacobi", "mechanical"),
            ("overlap", "wave"),
            ("overlap", "mechanical")
        ]
    );
    for p in points {
        assert!(p["steps"].as_u64().unwrap() > 0, "{p}");
        assert!(
            p["linear_solver"]
                .as_str()
                .unwrap()
                .starts_with("per segment"),
            "{p}"
        );
    }

    // On several thread counts, each point measured `--repeats` times: a point per thread
    // count, in turn, with the same counters (the bits do not depend on the threads), and
    // a speed-up row per point on more than one thread in the table. Nothing is asserted
    // of the times.
    let args = [
        "scaling",
        "--sizes",
        "3",
        "--t-end",
        "5",
        "--schemes",
        "overlap",
        "--threads",
        "1,2",
        "--repeats",
        "2",
    ];
    let v: serde_json::Value =
        serde_json::from_str(&bench(&[&args[..], &["--json"]].concat())).expect("one JSON object");
    let points = v["points"].as_array().expect("points");
    let got: Vec<(&str, u64, u64)> = points
        .iter()
        .map(|p| {
            assert_eq!(p["repeats"], 2, "{p}");
            (
                p["family"].as_str().unwrap(),
                p["threads"].as_u64().unwrap(),
                p["steps"].as_u64().unwrap(),
            )
        })
        .collect();
    assert_eq!(got.len(), 4, "{got:?}");
    for pair in got.chunks(2) {
        assert_eq!((pair[0].0, pair[0].1), (pair[1].0, 1), "{got:?}");
        assert_eq!(pair[1].1, 2, "{got:?}");
        assert_eq!(
            pair[0].2, pair[1].2,
            "same steps on 1 and 2 threads: {got:?}"
        );
    }
    let table = bench(&args);
    assert!(table.contains("speed-up"), "{table}");
    assert_eq!(table.matches("2 / 1").count(), 2, "{table}");
}

/// The chain topologies `bench wave` finds in topologies/.
fn bundled_chains() -> usize {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("topologies");
    coordinator::bench::wave::bundled_chains(&dir)
        .expect("the bundled topologies load")
        .len()
}

/// `crawler bench schemes` on chain4_direct over t_end 80 (the shortest whole number of
/// the coarsest window, 0.4, that gives chain4_direct every gait measure), one timed run
/// of each: every row of docs/interface.md in order, finite errors, the rounds each scheme
/// must make, the same results in one process and many, the figure and the tables
/// written. Nothing is asserted of the times or of the orders' values.
#[test]
fn bench_schemes_has_every_row_and_writes_its_figure() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let tmp = tempfile::tempdir().unwrap();
    let figure = tmp.path().join("wp.svg");
    let md = tmp.path().join("wp.md");
    let t_end = 80.0;
    let out = bench(&[
        "schemes",
        "--json",
        "--topologies",
        "chain4_direct",
        "--t-end",
        "80",
        "--repeat",
        "1",
        "--figure",
        figure.to_str().unwrap(),
        "--markdown",
        md.to_str().unwrap(),
    ]);
    let v: serde_json::Value = serde_json::from_str(&out).expect("one JSON object");
    assert_eq!(v["bench"], "schemes");
    assert_eq!(v["t_end"], t_end);
    assert_eq!(v["repeat"], 1);
    let reference = v["reference"].as_array().expect("reference");
    assert_eq!(reference.len(), 1);
    assert_eq!(reference[0]["rtol"], 1e-9);
    assert_eq!(reference[0]["atol"], 1e-12);
    assert_eq!(reference[0]["complete"], true);

    let methods = [
        "simulate (coupled)",
        "lockstep (jacobi)",
        "run (jacobi)",
        "lockstep (overlap)",
        "run (overlap)",
    ];
    let num = |p: &serde_json::Value, k: &str| {
        let x = p[k]
            .as_f64()
            .unwrap_or_else(|| panic!("{k} missing or not a number in {p}"));
        assert!(x.is_finite(), "{k} = {x} in {p}");
        x
    };
    // The rounds per segment a setting must give: t_end / h, 2 sweeps per window.
    let expected_rounds = |p: &serde_json::Value| -> Option<u64> {
        let s = num(p, "setting");
        match p["scheme"].as_str().unwrap() {
            "coupled" => None,
            "jacobi" => Some((t_end / s).round() as u64),
            "overlap" => Some(2 * (t_end / s).round() as u64),
            other => panic!("scheme {other}"),
        }
    };
    let check_row = |p: &serde_json::Value| {
        assert_eq!(p["topology"], "chain4_direct", "{p}");
        assert_eq!(p["complete"], true, "{p}");
        assert_eq!(p["repeats_agree"], true, "{p}");
        assert!(p["stop"].is_null(), "{p}");
        for k in ["period_error", "crawl_speed_error", "phase_lag_error"] {
            assert!(num(p, k) >= 0.0, "{k}: {p}");
        }
        for k in ["period", "crawl_speed", "wall_seconds", "run_wall_seconds"] {
            assert!(num(p, k) > 0.0, "{k}: {p}");
        }
        assert_eq!(p["wall_seconds_runs"].as_array().unwrap().len(), 1, "{p}");
        assert_eq!(p["rounds"].as_u64(), expected_rounds(p), "{p}");
        assert_eq!(p["coupling"].is_null(), p["scheme"] == "coupled", "{p}");
        match p["runner"].as_str().unwrap() {
            "distributed" => assert!(num(p, "stepping_seconds") > 0.0, "{p}"),
            _ => assert!(p["stepping_seconds"].is_null(), "{p}"),
        }
    };

    let side = v["side_by_side"].as_array().expect("side_by_side");
    let got: Vec<&str> = side.iter().map(|p| p["method"].as_str().unwrap()).collect();
    assert_eq!(got, methods);
    for p in side {
        check_row(p);
        assert!(num(p, "ratio_to_coupled") > 0.0, "{p}");
    }
    assert_eq!(side[0]["ratio_to_coupled"], 1.0);
    let settings: Vec<f64> = side.iter().map(|p| num(p, "setting")).collect();
    assert_eq!(
        settings,
        [1e-6, 0.01, 0.01, 0.1, 0.1],
        "the topology's own settings"
    );

    let wp = v["work_precision"].as_array().expect("work_precision");
    let mut want = Vec::new();
    for (m, s) in methods.iter().zip([
        [1e-4, 1e-5, 1e-6, 1e-7],
        [0.04, 0.02, 0.01, 0.005],
        [0.04, 0.02, 0.01, 0.005],
        [0.4, 0.2, 0.1, 0.05],
        [0.4, 0.2, 0.1, 0.05],
    ]) {
        want.extend(s.map(|s| (m.to_string(), s)));
    }
    let got: Vec<(String, f64)> = wp
        .iter()
        .map(|p| (p["method"].as_str().unwrap().to_string(), num(p, "setting")))
        .collect();
    assert_eq!(got, want);
    for p in wp {
        check_row(p);
    }
    // One process or one per segment: the same numbers, the same rounds.
    for k in (4..20).step_by(8) {
        for j in k..k + 4 {
            for key in ["period", "crawl_speed", "phase_lags", "rounds", "coupling"] {
                assert_eq!(
                    wp[j][key],
                    wp[j + 4][key],
                    "{key}: {} vs {}",
                    wp[j],
                    wp[j + 4]
                );
            }
        }
    }

    let orders = v["orders"].as_array().expect("orders");
    let got: Vec<&str> = orders
        .iter()
        .map(|o| o["method"].as_str().unwrap())
        .collect();
    assert_eq!(got, &methods[1..]);
    for o in orders {
        assert_eq!(o["points"], 4, "{o}");
        num(o, "period_order");
        num(o, "crawl_speed_order");
    }

    let svg = std::fs::read_to_string(&figure).expect("the figure is written");
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    assert!(svg.contains("rounds per segment") && svg.contains("wall seconds"));
    let md = std::fs::read_to_string(&md).expect("the tables are written");
    for title in [
        "### Schemes side by side",
        "### Work-precision",
        "| run (overlap) |",
    ] {
        assert!(md.contains(title), "{title} missing in\n{md}");
    }
}

/// `crawler bench schemes` checks its flags and every run before anything runs: exit code
/// 2 with the flag or the rule named.
#[test]
fn bench_schemes_refuses_bad_flags() {
    let cases: [(&[&str], &str); 6] = [
        (&["--repeat", "0"], "--repeat: must be in 1..=100, found 0"),
        (
            &["--t-end", "4.1"],
            "t_end must be a whole number of windows (t_end = 4.1, window = 0.4)",
        ),
        (
            &["--t-end", "0"],
            "--t-end: must be a positive finite number",
        ),
        (
            &["--topologies", "no_such_chain"],
            "--topologies no_such_chain",
        ),
        (&["--topologies", ""], "--topologies: no topology given"),
        (
            &["--figure", "no/such/dir/wp.svg"],
            "--figure: the directory no/such/dir does not exist",
        ),
    ];
    for (args, message) in cases {
        let out = Command::new(env!("CARGO_BIN_EXE_crawler"))
            .args(["bench", "schemes"])
            .args(args)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .expect("crawler runs");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(message), "{args:?}: {err}");
    }
}

/// `bench hosts` (feature `hosts`): both chains, every key, the same gait on two hosts as
/// on one, rounds counted, a positive wall time of each placement.
#[cfg(feature = "hosts")]
#[test]
fn bench_hosts_json_has_both_placements_and_the_same_gait() {
    let out = Command::new(env!("CARGO_BIN_EXE_crawler"))
        .args(["bench", "hosts", "--json", "--t-end", "5", "--repeats", "1"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env("IOX2_LOG_LEVEL", "Error")
        .output()
        .expect("crawler runs");
    assert!(
        out.status.success(),
        "crawler bench hosts failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(v["bench"], "hosts");
    let points = v["points"].as_array().unwrap();
    let names: Vec<&str> = points
        .iter()
        .map(|p| p["topology"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["chain4_direct", "chain8_direct"]);
    for p in points {
        // t_end 5 with windows of 0.1 and 2 sweeps: 100 rounds.
        assert_eq!(p["rounds"], 100, "{p}");
        assert_eq!(p["identical"], true, "{p}");
        for key in [
            "one_host_seconds",
            "two_host_seconds",
            "ratio",
            "one_host_rounds_per_s",
        ] {
            assert!(p[key].as_f64().unwrap() > 0.0, "{key}: {p}");
        }
        assert!(p["extra_us_per_round"].is_number());
        for (outside, wall) in [
            ("one_host_outside_seconds", "one_host_seconds"),
            ("two_host_outside_seconds", "two_host_seconds"),
        ] {
            let (o, w) = (p[outside].as_f64().unwrap(), p[wall].as_f64().unwrap());
            assert!(o > 0.0 && o < w, "{outside} {o} of {wall} {w}: {p}");
        }
        let n = p["segments"].as_u64().unwrap() as usize;
        let remote: Vec<usize> = serde_json::from_value(p["remote_segments"].clone()).unwrap();
        assert_eq!(remote, (n / 2 + 1..=n).collect::<Vec<_>>());
    }
}

/// `crawler bench soak --kill-every`: segment processes killed while the soak runs are
/// respawned (fail-over), the run completes, and every kill but one that comes after its
/// segment's last step is a restart.
#[test]
fn bench_soak_with_kills_completes_with_a_restart_per_kill() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let v = bench_json(&[
        "soak",
        "--steps",
        "60000",
        "--sample-ms",
        "100",
        "--kill-every",
        "0.5",
    ]);
    assert_eq!(v["complete"], true);
    assert_eq!(v["kill_every_seconds"], 0.5);
    let kills = v["kills"].as_u64().unwrap();
    assert!(kills >= 1, "{v}");
    // A kill after a segment's last step restarts nothing (its work is done).
    let restarts = v["restarts"].as_u64().unwrap();
    assert!(kills - 1 <= restarts && restarts <= kills, "{v}");
    assert_eq!(v["shm"]["files_after_exit"], 0, "{v}");
}

/// `crawler bench ARGS --json`, which must succeed: its JSON object.
fn bench_json(args: &[&str]) -> serde_json::Value {
    let out = Command::new(env!("CARGO_BIN_EXE_crawler"))
        .arg("bench")
        .args(args)
        .arg("--json")
        .output()
        .expect("crawler runs");
    assert!(
        out.status.success(),
        "crawler bench {} failed: {}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("one JSON object")
}

/// `crawler bench hosts --pin`: each host on a core of its own (the JSON says which), the
/// same gait as unpinned; a process that may use one core only is refused (exit 2).
#[cfg(feature = "hosts")]
#[test]
fn bench_hosts_pins_each_host_to_a_core_of_its_own() {
    use std::os::unix::process::CommandExt as _;
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let bench = |one_core: bool| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_crawler"));
        c.args([
            "bench",
            "hosts",
            "--json",
            "--t-end",
            "2",
            "--repeats",
            "1",
            "--pin",
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env("IOX2_LOG_LEVEL", "Error");
        if one_core {
            // SAFETY: only sched_getaffinity / sched_setaffinity between fork and exec.
            unsafe {
                c.pre_exec(|| {
                    let mut set: libc::cpu_set_t = std::mem::zeroed();
                    let size = std::mem::size_of::<libc::cpu_set_t>();
                    if libc::sched_getaffinity(0, size, &mut set) != 0 {
                        return Err(std::io::Error::last_os_error());
                    }
                    let first = (0..libc::CPU_SETSIZE as usize)
                        .find(|&c| libc::CPU_ISSET(c, &set))
                        .unwrap_or(0);
                    let mut one: libc::cpu_set_t = std::mem::zeroed();
                    libc::CPU_SET(first, &mut one);
                    if libc::sched_setaffinity(0, size, &one) != 0 {
                        return Err(std::io::Error::last_os_error());
                    }
                    Ok(())
                });
            }
        }
        c.output().expect("crawler runs")
    };
    let refused = bench(true);
    assert_eq!(refused.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(stderr.contains("--pin: needs two cores"), "{stderr}");

    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let out = bench(false);
    let stderr = String::from_utf8_lossy(&out.stderr);
    if cores < 2 {
        assert_eq!(out.status.code(), Some(2), "{stderr}");
        return;
    }
    assert!(
        out.status.success(),
        "crawler bench hosts --pin failed: {stderr}"
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    for p in v["points"].as_array().unwrap() {
        assert_eq!(p["identical"], true, "{p}");
        let pinned: (usize, usize) = serde_json::from_value(p["pinned"].clone()).unwrap();
        assert_ne!(pinned.0, pinned.1, "{p}");
        assert!(p["ratio"].as_f64().unwrap() > 0.0, "{p}");
    }
}
