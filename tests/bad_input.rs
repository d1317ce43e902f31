//! Bad input at the command line's boundaries, end to end: malformed sweep files,
//! malformed `[dimensional]` tables, and bad command-line values all end with exit code 2
//! and a message naming the file or flag and what is wrong — never a panic, a hang, or
//! exit code 0 or 1. Every test spawns the real `crawler` binary in its own temporary
//! directory; a command that does not finish within [`common::TIMEOUT`] fails the test.

use std::path::Path;

mod common;
use common::{corpus, crawler, repo};

/// Every file of tests/data/bad_sweeps fails `crawler sweep FILE --out DIR --quiet` with
/// exit code 2, an error naming the file and containing each `# expect:` line, and no
/// output directory. The files cover the sweep file's own rules (unknown keys, key
/// names, indices, values, ranges, zip, refine, limits), its base topology (missing,
/// invalid, a directory) and values that would give an invalid topology (alone or only
/// in combination).
#[test]
fn malformed_sweeps_give_located_errors_and_exit_2() {
    each_exits_2_without_output("bad_sweeps", 40, |file, out| {
        v(&["sweep", file, "--out", out, "--quiet"])
    });
}

/// Every file of tests/data/`dir` (at least `min`) given to the command `args(file, out)`
/// ends with exit code 2, an error naming the file and containing each `# expect:` line,
/// and no output directory.
fn each_exits_2_without_output(dir: &str, min: usize, args: impl Fn(&str, &str) -> Vec<String>) {
    let tmp = tempfile::tempdir().unwrap();
    for (file, expects) in corpus(dir, min) {
        let name = file.file_name().unwrap().to_str().unwrap();
        let out = tmp.path().join(name);
        let args = args(file.to_str().unwrap(), out.to_str().unwrap());
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let run = crawler(tmp.path(), &args);
        let wants: Vec<&str> = std::iter::once(name)
            .chain(expects.iter().map(String::as_str))
            .collect();
        run.expect(2, &wants);
        assert!(!out.exists(), "no output for bad input\n{}", run.explain());
    }
}

/// Every file of tests/data/bad_dimensional fails both `crawler groups FILE` and
/// `crawler validate FILE` with exit code 2 and an error naming the file and containing
/// each `# expect:` line: missing, unknown, duplicated or mistyped keys, non-positive or
/// non-finite SI values, both `[params]` and `[dimensional]`, and values each fine alone
/// whose scales or groups over- or underflow.
#[test]
fn malformed_dimensional_tables_fail_groups_and_validate_with_exit_2() {
    let tmp = tempfile::tempdir().unwrap();
    for (file, expects) in corpus("bad_dimensional", 20) {
        let name = file.file_name().unwrap().to_str().unwrap();
        let wants: Vec<&str> = std::iter::once(name)
            .chain(expects.iter().map(String::as_str))
            .collect();
        for cmd in ["groups", "validate"] {
            let run = crawler(tmp.path(), &[cmd, file.to_str().unwrap()]);
            run.expect(2, &wants);
            assert!(
                run.stdout.is_empty(),
                "nothing on stdout\n{}",
                run.explain()
            );
        }
        let json = crawler(tmp.path(), &["groups", file.to_str().unwrap(), "--json"]);
        json.expect(2, &wants);
        assert!(
            json.stdout.is_empty(),
            "no JSON for a bad file\n{}",
            json.explain()
        );
    }
}

/// A topology with one segment over `t_end`, written into `dir`.
fn short(dir: &Path, name: &str, t_end: f64) -> String {
    let p = dir.join(name);
    std::fs::write(&p, format!("segments = 1\n[time]\nt_end = {t_end:?}\n")).unwrap();
    p.display().to_string()
}

/// Bad command-line values: clap's own parsing (wrong types, unknown values, flags and
/// subcommands, missing arguments) and the ranges the commands check themselves (chain
/// sizes, end times, gains, round trips, directories) all give exit code 2 and a message
/// naming the flag or value, before anything runs.
#[test]
fn bad_command_line_values_exit_2_with_a_helpful_message() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let topo = short(dir, "short.toml", 1.0);
    let topologies = repo().join("topologies").display().to_string();
    std::fs::create_dir(dir.join("empty")).unwrap();
    std::fs::write(dir.join("regular_file"), "").unwrap();
    let sweep = dir.join("s.toml");
    std::fs::write(
        &sweep,
        "base = \"short.toml\"\n[[key]]\nname = \"params.zeta\"\nvalues = [4.7]\n",
    )
    .unwrap();
    let sweep = sweep.to_str().unwrap();
    let wave = |extra: &[&'static str]| -> Vec<String> {
        let mut v: Vec<String> = ["bench", "wave", "--coupled-only", "--topologies"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        v.push(topologies.clone());
        v.extend(extra.iter().map(|s| s.to_string()));
        v
    };
    let cont = |key: &str, from: &str, to: &str, extra: &[&str]| -> Vec<String> {
        let mut a = v(&[
            "continue",
            topo.as_str(),
            "--param",
            key,
            "--from",
            from,
            "--to",
            to,
        ]);
        a.extend(extra.iter().map(|s| s.to_string()));
        a
    };
    let pair = repo()
        .join("tests/data/phase/pair_asymmetric.toml")
        .display()
        .to_string();
    let variant = |name: &str, from: &str, to: &str| -> String {
        let text = common::read(std::path::Path::new(&pair)).replace(from, to);
        assert!(text.contains(to), "{name}: {to:?} not written");
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p.display().to_string()
    };
    let unequal = variant("unequal.toml", "id = 2\n", "id = 2\npi_s = 15000.0\n");
    let delayed = variant(
        "delayed.toml",
        "gain = -10000.0\n",
        "gain = -10000.0\ndelay = 0.5\n",
    );
    let edgeless = {
        let text = common::read(std::path::Path::new(&pair));
        let cut = text.find("[[edge]]").unwrap();
        let p = dir.join("edgeless.toml");
        std::fs::write(&p, &text[..cut]).unwrap();
        p.display().to_string()
    };
    let cases: Vec<(Vec<String>, Vec<&str>)> = vec![
        // clap: types, values, flags, subcommands, missing arguments.
        (
            v(&["sweep", sweep, "--jobs", "-1"]),
            vec!["unexpected argument '-1'"],
        ),
        (
            v(&["sweep", sweep, "--jobs=-1"]),
            vec!["invalid value '-1' for '--jobs <JOBS>'"],
        ),
        (
            v(&["sweep", sweep, "--jobs", "abc"]),
            vec!["invalid value 'abc' for '--jobs <JOBS>'"],
        ),
        (
            // Would start 100000 threads.
            v(&["sweep", sweep, "--jobs", "100000"]),
            vec!["invalid value '100000' for '--jobs <JOBS>'", "0..=1024"],
        ),
        (
            v(&["sweep", sweep, "--shard", "2/2"]),
            vec![
                "invalid value '2/2' for '--shard <I/N>'",
                "I must be less than N = 2",
            ],
        ),
        (
            v(&["sweep", sweep, "--shard", "0/0"]),
            vec![
                "invalid value '0/0' for '--shard <I/N>'",
                "N must be 1 to 4096",
            ],
        ),
        (
            v(&["sweep", sweep, "--shard", "0/4097"]),
            vec![
                "invalid value '0/4097' for '--shard <I/N>'",
                "N must be 1 to 4096",
            ],
        ),
        (
            v(&["sweep", sweep, "--shard", "-1/2"]),
            vec!["invalid value '-1/2' for '--shard <I/N>'", "expected I/N"],
        ),
        (
            v(&["sweep", sweep, "--shard", "1"]),
            vec!["invalid value '1' for '--shard <I/N>'", "expected I/N"],
        ),
        (
            v(&["sweep", sweep, "--shard", "+1/2"]),
            vec!["invalid value '+1/2' for '--shard <I/N>'", "expected I/N"],
        ),
        (
            v(&["sweep", "merge", "--out", "x"]),
            vec!["required arguments were not provided", "<DIRS>..."],
        ),
        (
            v(&["simulate", &topo, "--method", "foo"]),
            vec![
                "invalid value 'foo' for '--method <METHOD>'",
                "coupled, lockstep",
            ],
        ),
        (
            v(&["simulate", &topo, "--bogus"]),
            vec!["unexpected argument '--bogus'"],
        ),
        (
            v(&["bench", "lockstep", "--sizes", "a,b"]),
            vec!["invalid value 'a' for '--sizes <SIZES>'"],
        ),
        (
            v(&["bench", "frobnicate"]),
            vec!["unrecognized subcommand 'frobnicate'"],
        ),
        (
            v(&["bench", "wave", "--gains="]),
            vec!["invalid value '' for '--gains <GAINS>'"],
        ),
        (
            v(&["frobnicate"]),
            vec!["unrecognized subcommand 'frobnicate'"],
        ),
        (v(&[]), vec!["Usage: crawler <COMMAND>"]),
        (
            v(&["simulate"]),
            vec!["required arguments were not provided", "<TOPOLOGY>"],
        ),
        (
            v(&["validate"]),
            vec!["required arguments were not provided", "<FILES>..."],
        ),
        (
            v(&["groups"]),
            vec!["required arguments were not provided", "<FILE>"],
        ),
        (
            v(&["sweep"]),
            vec!["required arguments were not provided", "<FILE>"],
        ),
        (
            v(&["plot"]),
            vec!["required arguments were not provided", "<DIR>"],
        ),
        (v(&["bench"]), vec!["Usage: crawler bench <COMMAND>"]),
        // The benchmark's own checks, each naming its flag.
        (
            v(&["bench", "lockstep", "--sizes", "0"]),
            vec!["--sizes: a chain has 1 to 4096 segments, found 0"],
        ),
        (
            v(&["bench", "lockstep", "--sizes", "2,5000"]),
            vec!["--sizes: a chain has 1 to 4096 segments, found 5000"],
        ),
        (
            v(&["bench", "lockstep", "--sizes", "2,2000"]),
            vec!["--sizes: segments = 2000: `crawler run` starts at most 1024 segment processes"],
        ),
        (
            v(&["bench", "scaling", "--sizes", "0"]),
            vec!["--sizes: a chain has 1 to 4096 segments, found 0"],
        ),
        (
            v(&["bench", "solver", "--chains", "0"]),
            vec!["--chains: a chain has 1 to 4096 segments, found 0"],
        ),
        (
            v(&["bench", "scaling", "--t-end=-1"]),
            vec!["--t-end: must be a positive finite number, found -1"],
        ),
        (
            v(&["bench", "scaling", "--t-end", "nan"]),
            vec!["--t-end: must be a positive finite number, found NaN"],
        ),
        (
            v(&["bench", "lockstep", "--t-end", "0"]),
            vec!["--t-end: must be a positive finite number, found 0"],
        ),
        (
            v(&["bench", "lockstep", "--sizes", "1", "--t-end", "0.001"]),
            vec![
                "bench lockstep: the 1-segment chain over --t-end 0.001",
                "[time] h: must not exceed t_end",
            ],
        ),
        (
            v(&["bench", "scaling", "--gain", "inf"]),
            vec!["--gain: must be a finite number, found inf"],
        ),
        (
            v(&["bench", "scaling", "--threads", "1,0"]),
            vec!["--threads: each thread count must be 1 to 1024, found 0"],
        ),
        (
            v(&["bench", "scaling", "--repeats", "101"]),
            vec!["--repeats: must be 1 to 100, found 101"],
        ),
        (
            v(&["bench", "latency", "--round-trips", "0"]),
            vec!["--round-trips: must be in 1..=10000000, found 0"],
        ),
        (
            v(&["bench", "soak", "--steps", "0"]),
            vec!["--steps: must be at least 1, found 0"],
        ),
        (
            v(&["bench", "soak", "--sample-ms", "0"]),
            vec!["--sample-ms: must be at least 1, found 0"],
        ),
        (
            v(&["bench", "latency", "--round-trips", "18446744073709551615"]),
            vec!["--round-trips: must be in 1..=10000000"],
        ),
        (
            wave(&["--gains", "nan"]),
            vec!["--gains: every factor must be a finite number, found NaN"],
        ),
        (
            wave(&["--gains", "1,-inf"]),
            vec!["--gains: every factor must be a finite number, found -inf"],
        ),
        (
            wave(&["--gains", "1e305"]),
            vec![
                "a --gains factor or --t-end gives an invalid topology",
                "at gain factor 1e305",
                "gain: must be a finite number",
            ],
        ),
        (
            wave(&["--t-end", "0.001"]),
            vec!["and t_end 0.001", "[time] h: must not exceed t_end"],
        ),
        (
            v(&["bench", "wave", "--topologies", "no/such/dir"]),
            vec!["cannot list the topologies directory no/such/dir"],
        ),
        (
            v(&["bench", "wave", "--topologies", "empty"]),
            vec!["empty: no chain topology"],
        ),
        (
            v(&["bench", "all", "--smoke", "--topologies", "empty"]),
            vec!["empty: no chain topology"],
        ),
        (
            v(&[
                "bench",
                "all",
                "--smoke",
                "--topologies",
                &topologies,
                "--out",
                "regular_file",
            ]),
            vec!["--out regular_file: exists and is not a directory"],
        ),
        (
            v(&["bench", "solver", "--topology", "missing.toml"]),
            vec!["missing.toml: cannot read the topology file"],
        ),
        // Directories and files that are not what the command needs.
        (
            v(&["plot", "no/such/dir"]),
            vec!["no/such/dir is neither a run nor a sweep output directory"],
        ),
        (
            v(&["plot", "regular_file"]),
            vec!["regular_file is neither a run nor a sweep output directory"],
        ),
        (
            v(&["sweep", "regular_file"]),
            vec!["regular_file: TOML parse error", "missing field `base`"],
        ),
        (
            v(&["groups", "empty"]),
            vec!["empty: cannot read the topology file"],
        ),
        // crawler continue: the key, the range, the tolerances.
        (
            cont("params.pi_x", "1", "2", &[]),
            vec!["--param params.pi_x", "unknown group \"pi_x\""],
        ),
        (
            cont("segment.1.v0", "1", "2", &[]),
            vec!["--param segment.1.v0", "does not change the ODE"],
        ),
        (
            cont("params.pi_s", "2e4", "2e4", &[]),
            vec!["a range of zero length"],
        ),
        (
            cont("params.pi_eps", "10", "-10", &[]),
            vec![
                "--to -10",
                "pi_eps: must be a positive finite number, found -10",
            ],
        ),
        (
            cont("params.nf", "-1", "1", &[]),
            vec!["--from -1", "the friction law assumes nf >= 0"],
        ),
        (
            cont("params.pi_s", "nan", "1", &[]),
            vec!["--from: must be a finite number"],
        ),
        (
            cont("params.pi_s", "1", "2", &["--rtol", "0"]),
            vec!["--rtol: must be in (0, 1e-2), found 0"],
        ),
        (
            cont("params.pi_s", "1", "2", &["--out", "regular_file"]),
            vec!["--out regular_file: exists and is not a directory"],
        ),
        // crawler phase-model: what the model applies to, and its ranges.
        (
            v(&["phase-model", topo.as_str()]),
            vec!["the phase model needs at least two segments"],
        ),
        (
            v(&["phase-model", &format!("{topologies}/chain8_fault.toml")]),
            vec!["[[fault]] 1: the phase model is of the healthy chain"],
        ),
        (
            v(&["phase-model", pair.as_str(), "--scales", "0.01,0"]),
            vec!["--scales: must be positive finite numbers, found 0"],
        ),
        (
            v(&["phase-model", pair.as_str(), "--scales", "nan"]),
            vec!["--scales: must be positive finite numbers, found NaN"],
        ),
        (
            v(&["phase-model", pair.as_str(), "--t-end=-1"]),
            vec!["--t-end: must be a positive finite number, found -1"],
        ),
        (
            v(&["phase-model", pair.as_str(), "--systems", "both"]),
            vec!["--systems", "both"],
        ),
        (
            v(&["phase-model", unequal.as_str()]),
            vec!["segment 2: the phase model needs identical segments"],
        ),
        (
            v(&["phase-model", delayed.as_str()]),
            vec!["edge 1: the phase model takes undelayed edges"],
        ),
        (
            v(&["phase-model", edgeless.as_str()]),
            vec!["the phase model is of the edges, and there are none"],
        ),
        (
            v(&["bench", "soak", "--kill-every", "0"]),
            vec!["--kill-every: must be a positive number of seconds, found 0"],
        ),
        (
            v(&["run", topo.as_str(), "--max-restarts", "1001"]),
            vec!["--max-restarts"],
        ),
    ];
    for (args, wants) in &cases {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let run = crawler(dir, &args);
        run.expect(2, wants);
    }
    assert!(
        !dir.join("out").exists(),
        "no command wrote its default output"
    );
}

fn v(args: &[&str]) -> Vec<String> {
    args.iter().map(|s| s.to_string()).collect()
}

/// Valid input the run cannot complete is exit code 1 with a clear message, never a
/// panic: `bench solver --topology` whose initial voltage overflows the solver. And
/// `simulate`, `run` and `sweep` with `--out` on an existing regular file are refused up
/// front (exit code 2) instead of failing after the whole computation.
#[test]
fn failures_of_valid_input_are_clear_errors_not_panics() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let huge = dir.join("huge_v0.toml");
    std::fs::write(&huge, "segments = 1\n[[segment]]\nid = 1\nv0 = 1e300\n").unwrap();
    crawler(
        dir,
        &["bench", "solver", "--topology", huge.to_str().unwrap()],
    )
    .expect(
        1,
        &[
            "bench solver: segment 1 of",
            "huge_v0.toml",
            "failed",
            "singular",
        ],
    );

    let topo = short(dir, "short.toml", 1.0);
    std::fs::write(dir.join("regular_file"), "").unwrap();
    let sweep = dir.join("sweep.toml");
    std::fs::write(
        &sweep,
        "base = \"short.toml\"\n[[key]]\nname = \"params.zeta\"\nvalues = [4.7]\n",
    )
    .unwrap();
    for cmd in ["simulate", "run", "sweep"] {
        let input = if cmd == "sweep" {
            sweep.to_str().unwrap()
        } else {
            &topo
        };
        crawler(dir, &[cmd, input, "--out", "regular_file"])
            .expect(2, &["--out regular_file: exists and is not a directory"]);
    }
    assert!(
        std::fs::metadata(dir.join("regular_file"))
            .unwrap()
            .is_file(),
        "the file is left alone"
    );
}

/// `sweep --jobs 0` is not an error: like leaving `--jobs` out, it means one worker
/// thread per core (rayon's convention).
#[test]
fn sweep_jobs_0_means_one_thread_per_core() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    short(dir, "short.toml", 1.0);
    let sweep = dir.join("s.toml");
    std::fs::write(
        &sweep,
        "base = \"short.toml\"\n[[key]]\nname = \"params.zeta\"\nvalues = [4.7, 3.0]\n",
    )
    .unwrap();
    let out = dir.join("o");
    let run = crawler(
        dir,
        &[
            "sweep",
            sweep.to_str().unwrap(),
            "--jobs",
            "0",
            "--out",
            out.to_str().unwrap(),
            "--quiet",
        ],
    );
    run.expect(0, &[]);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap();
    let threads = json["threads"].as_u64().unwrap();
    // rayon's default: RAYON_NUM_THREADS when set, else one thread per core.
    let expected = std::env::var("RAYON_NUM_THREADS")
        .ok()
        .and_then(|n| n.parse().ok())
        .filter(|&n| n > 0)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get() as u64));
    assert_eq!(threads, expected, "{}", run.explain());
}

/// `crawler bench <kind>`: the flags of each benchmark (`--help` is clap's own).
const BENCH_FLAGS: [(&str, &[&str]); 7] = [
    ("solver", &["--json", "--topology", "--sweep", "--chains"]),
    (
        "scaling",
        &[
            "--json",
            "--sizes",
            "--gain",
            "--t-end",
            "--schemes",
            "--threads",
            "--repeats",
        ],
    ),
    ("lockstep", &["--json", "--sizes", "--t-end"]),
    (
        "wave",
        &[
            "--json",
            "--gains",
            "--t-end",
            "--topologies",
            "--coupled-only",
        ],
    ),
    ("latency", &["--json", "--round-trips", "--payloads"]),
    (
        "soak",
        &["--json", "--steps", "--sample-ms", "--kill-every"],
    ),
    ("all", &["--json", "--out", "--smoke", "--topologies"]),
];

/// Every `crawler bench <kind> --help` exits 0 and lists exactly its own flags (none of
/// another benchmark's), and every other benchmark's flag given to it is clap's usage
/// error (exit code 2, naming the flag), never a panic and never ignored.
#[test]
fn every_bench_kind_has_only_its_own_flags() {
    let tmp = tempfile::tempdir().unwrap();
    let every: std::collections::BTreeSet<&str> = BENCH_FLAGS
        .iter()
        .flat_map(|(_, f)| f.iter().copied())
        .collect();
    for (kind, own) in BENCH_FLAGS {
        let help = crawler(tmp.path(), &["bench", kind, "--help"]);
        help.expect_code(0);
        assert!(
            help.stdout
                .contains(&format!("Usage: crawler bench {kind}")),
            "{}",
            help.explain()
        );
        // The flags the help shows: every `--word` token.
        let shown: std::collections::BTreeSet<&str> = help
            .stdout
            .split(|c: char| !(c.is_ascii_alphanumeric() || c == '-'))
            .filter(|w| w.starts_with("--") && w.len() > 2)
            .collect();
        let mut want: std::collections::BTreeSet<&str> = own.iter().copied().collect();
        want.insert("--help");
        assert_eq!(shown, want, "bench {kind} --help\n{}", help.explain());
        for foreign in every.iter().filter(|f| !own.contains(f)) {
            crawler(tmp.path(), &["bench", kind, foreign, "5"])
                .expect(2, &[&format!("unexpected argument '{foreign}'")]);
        }
    }
    // And the exact example of the brief: a latency flag given to the solver.
    crawler(tmp.path(), &["bench", "solver", "--round-trips", "5"]).expect(
        2,
        &[
            "unexpected argument '--round-trips'",
            "crawler bench solver",
        ],
    );
    assert!(!tmp.path().join("out").exists(), "no benchmark ran");
}

/// Every file of tests/data/bad_hosts given to `crawler run --hosts` ends with exit code 2
/// and the file's located problem, before any process starts (no output directory). A
/// file marked `# segments: 2` is given with a two-segment chain, the others with
/// chain4_direct.
#[test]
fn malformed_hosts_files_exit_2_before_anything_starts() {
    let tmp = tempfile::tempdir().unwrap();
    let two = tmp.path().join("chain2.toml");
    std::fs::write(
        &two,
        "name = \"chain2\"\nsegments = 2\n[time]\nt_end = 10.0\nh = 0.01\n\
         [[edge]]\nfrom = 1\nto = 2\nsignal = \"strain\"\ngain = 20000.0\n",
    )
    .unwrap();
    let four = repo().join("topologies/chain4_direct.toml");
    each_exits_2_without_output("bad_hosts", 20, |file, out| {
        let text = std::fs::read_to_string(file).unwrap();
        let topo = if text.contains("# segments: 2") {
            &two
        } else {
            &four
        };
        v(&[
            "run",
            topo.to_str().unwrap(),
            "--hosts",
            file,
            "--out",
            out,
            "--quiet",
        ])
    });
}

/// A malformed `--inputs` file (`crawler simulate`, `crawler run`) is exit 2 with the file
/// and line of the first problem, before anything runs; `--open` with `--hosts` is refused
/// the same way.
#[test]
fn malformed_inputs_files_exit_2_at_their_line() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let topo = short(dir, "short.toml", 1.0);
    let head = "step,steps,segment,current\n";
    let cases: [(&str, String, &str); 8] = [
        (
            "missing.csv",
            String::new(),
            "missing.csv:0: cannot read it",
        ),
        ("empty.csv", "\n".into(), "empty.csv:1: the header must be"),
        (
            "fields.csv",
            format!("{head}1,2,1\n"),
            "fields.csv:2: expected 4 fields",
        ),
        (
            "step.csv",
            format!("{head}x,2,1,0.5\n"),
            "step.csv:2: step: \"x\"",
        ),
        (
            "segment.csv",
            format!("{head}1,2,1,0.5\n2,2,2,0.5\n"),
            "segment.csv:3: segment 2 does not exist",
        ),
        (
            "nan.csv",
            format!("{head}1,2,1,nan\n"),
            "nan.csv:2: the current NaN is not finite",
        ),
        (
            "empty_pulse.csv",
            format!("{head}1,0,1,0.5\n"),
            "empty_pulse.csv:2: a pulse must last",
        ),
        (
            "late.csv",
            format!("{head}100,2,1,0.5\n"),
            "late.csv:2: step 100 is not before the run's end",
        ),
    ];
    for (name, text, want) in &cases {
        let path = dir.join(name);
        if *name != "missing.csv" {
            std::fs::write(&path, text).unwrap();
        }
        let path = path.to_str().unwrap();
        for cmd in ["simulate", "run"] {
            let out = dir.join(format!("out-{cmd}"));
            crawler(
                dir,
                &[
                    cmd,
                    topo.as_str(),
                    "--inputs",
                    path,
                    "--out",
                    out.to_str().unwrap(),
                ],
            )
            .expect(2, &["--inputs", want]);
            assert!(!out.exists(), "{cmd} --inputs {name} wrote outputs");
        }
    }
    std::fs::write(
        dir.join("h.toml"),
        "[[host]]\nname = \"a\"\nconnect = \"tcp/127.0.0.1:7447\"\nsegments = [1]\n",
    )
    .unwrap();
    crawler(dir, &["run", topo.as_str(), "--open", "--hosts", "h.toml"])
        .expect(2, &["--open with --hosts"]);
}
