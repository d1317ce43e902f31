//! Unit tests of topology files: parsing, the rules, the checked topology.
use std::error::Error as _;
use std::path::{Path, PathBuf};

use segment::local::Hold;
use segment::model::{Edge, Group, Params, Signal, Stimulus};
use segment::solver::{RODAS4, RODAS5P};

use super::error::line_col;
use super::rules::Num;
use super::*;

/// The example of docs/interface.md, "Topology file (TOML)", verbatim.
const INTERFACE_EXAMPLE: &str = r#"
name = "chain4"
segments = 4                 # N; segment ids are 1..=N, tail to head

[time]
t_end = 400.0                # dimensionless time
h = 0.01                     # communication step of the lockstep scheme
sample_every = 0.05          # trajectory.csv sampling interval

[params]                     # dimensionless groups for every segment; each key optional,
zeta = 4.7                   # defaulting to the paper's Fig. 2 value
pi_f = 2.5
pi_v = 0.5
pi_eps = 4700.0
nf = 1.5
pi_c = 1.0e4
pi_l = 2.0e4
pi_s = 2.0e4

# [dimensional]              # instead of [params]: m, l0, k, b, f_max, k_v, c, alpha, beta,
                         # gamma, eps_f, nf in SI units, converted with docs/model.md's scales

[[segment]]                  # optional per-segment overrides
id = 1
v0 = 2.0                     # initial voltage; default 0 (masses always start at rest)
pi_s = 1.9e4                 # any [params] key

[[edge]]                     # CPG coupling into segment `to`, applied in file order
from = 1
to = 2
signal = "strain"            # "strain" | "voltage" | "diffusive"
gain = -1000.0

[[stimulus]]                 # external current I_i(t): a pulse added to V_i'
segment = 1
start = 0.0
end = 0.5
current = 100.0

[solver]                     # tolerances of the stiff integrators
rtol = 1.0e-6
atol = 1.0e-9
"#;

/// `{}` of the error followed by every source in its chain, one per line.
fn full_message(err: &TopologyError) -> String {
    let mut msg = format!("{err}");
    let mut source = err.source();
    while let Some(s) = source {
        msg.push_str(&format!("\ncaused by: {s}"));
        source = s.source();
    }
    msg
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs())
}

fn manifest_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn toml_files(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("cannot list {}: {e}", dir.display()))
        .map(|entry| entry.expect("directory entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    files
}

#[test]
fn interface_example_parses_to_the_expected_values() {
    let t = parse(INTERFACE_EXAMPLE, "docs/interface.md").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(t.name(), "chain4");
    assert_eq!(t.source(), "docs/interface.md");
    assert_eq!(t.segments(), 4);
    assert_eq!(
        *t.time(),
        TimeSpec {
            t_end: 400.0,
            h: 0.01,
            sample_every: 0.05,
            hold: Hold::Linear,
            scheme: super::CosimScheme::Overlap,
            overlap: super::OverlapSpec::default(),
            // No scheme named: the window fits, so overlap, following t_end and h.
            scheme_auto: true,
        }
    );
    assert_eq!(t.params().len(), 4);
    let mut first = Params::PAPER_FIG2;
    first.pi_s = 1.9e4;
    assert_eq!(t.params()[0], first, "segment 1 carries its pi_s override");
    for p in &t.params()[1..] {
        assert_eq!(*p, Params::PAPER_FIG2);
    }
    assert_eq!(*t.v0(), vec![2.0, 0.0, 0.0, 0.0]);
    assert_eq!(
        *t.edges(),
        vec![Edge {
            from: 1,
            to: 2,
            signal: Signal::Strain,
            gain: -1000.0,
            delay: 0.0,
        }]
    );
    assert_eq!(
        *t.stimuli(),
        vec![Stimulus {
            segment: 1,
            start: 0.0,
            end: 0.5,
            current: 100.0
        }]
    );
    assert_eq!(t.solver().rtol, 1e-6);
    assert_eq!(t.solver().atol, 1e-9);
    assert_eq!(t.solver().method, Method::Rodas4);
    assert_eq!(t.dimensional(), None);
}

#[test]
fn a_bare_file_gets_every_default() {
    let t = parse("segments = 1", STRING_SOURCE).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(t.name(), STRING_NAME);
    assert_eq!(t.source(), STRING_SOURCE);
    assert_eq!(t.segments(), 1);
    assert_eq!(*t.params(), vec![Params::PAPER_FIG2]);
    assert_eq!(*t.v0(), vec![0.0]);
    assert_eq!(t.time().t_end, 200.0);
    assert_eq!(t.time().h, 0.01);
    assert_eq!(t.time().sample_every, 0.05);
    assert_eq!(t.solver().rtol, 1e-6);
    assert_eq!(t.solver().atol, 1e-9);
    assert_eq!(t.solver().method, Method::Rodas4);
    assert!(t.edges().is_empty() && t.stimuli().is_empty() && t.dimensional().is_none());
}

#[test]
fn method_names_and_tableaus() {
    let t = parse(
        "segments = 2\n[solver]\nmethod = \"rodas5p\"\n",
        STRING_SOURCE,
    )
    .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(t.solver().method, Method::Rodas5p);
    assert_eq!(t.solver().method.name(), "rodas5p");
    assert_eq!(t.solver().method.tableau().name, RODAS5P.name);
    assert_eq!(Method::Rodas4.tableau().name, RODAS4.name);
    assert!(std::ptr::eq(
        Method::Rodas4.tableau(),
        Method::Rodas4.tableau()
    ));
}

#[test]
fn integers_are_accepted_for_floats() {
    let t = parse("segments = 1\n[time]\nt_end = 10\nh = 1\n", STRING_SOURCE)
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((t.time().t_end, t.time().h), (10.0, 1.0));
}

#[test]
fn dimensional_paper_values_give_the_fig2_groups() {
    let text = "segments = 1\n\
                [dimensional]\n\
                m = 0.2\nl0 = 0.1\nk = 10\nb = 9.4\nf_max = 5\nk_v = 10\nc = 1e-6\n\
                alpha = 10\nbeta = 0.2\ngamma = 0.2\neps_f = 2.127659574468085e-4\n\
                nf = 1.5\n";
    let t = parse(text, STRING_SOURCE).unwrap_or_else(|e| panic!("{e}"));
    let d = *t.dimensional().expect("[dimensional] was given");
    let paper = Params::PAPER_FIG2;
    for g in Group::ALL {
        let (got, want) = (g.get(&d.groups), g.get(&paper));
        assert!(close(got, want, 1e-9), "{g}: {got}, expected {want}");
        let seg = g.get(&t.params()[0]);
        assert_eq!(seg, got, "{g}: segment 1 uses the derived groups");
    }
    assert!(
        close(d.scales.t_star, 0.1, 1e-12),
        "t* = {}",
        d.scales.t_star
    );
    assert!(
        close(d.scales.v_star, 0.1, 1e-12),
        "V* = {}",
        d.scales.v_star
    );
    assert!(
        close(d.scales.l_star, 0.1, 1e-12),
        "l* = {}",
        d.scales.l_star
    );
    assert_eq!(d.values.b, 9.4);

    let only = parse_dimensional(text, STRING_SOURCE).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(only, d);
}

#[test]
fn load_dimensional_needs_no_segments_but_needs_the_table() {
    let text = "[dimensional]\n\
                m = 0.2\nl0 = 0.1\nk = 10\nb = 9.4\nf_max = 5\nk_v = 10\nc = 1e-6\n\
                alpha = 10\nbeta = 0.2\ngamma = 0.2\neps_f = 2.127659574468085e-4\n\
                nf = 1.5\n";
    parse_dimensional(text, "dim.toml").unwrap_or_else(|e| panic!("{e}"));

    let err = parse_dimensional("segments = 1\n", "x.toml").unwrap_err();
    let msg = full_message(&err);
    assert!(
        msg.contains("x.toml") && msg.contains("no [dimensional] table"),
        "{msg}"
    );

    let err = parse_dimensional("segments = 1\nbogus = 2\n", "y.toml").unwrap_err();
    assert!(matches!(err, TopologyError::Parse { .. }), "{err}");
}

#[test]
fn load_names_the_file_and_defaults_the_name_to_the_stem() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("my_chain.toml");
    std::fs::write(&path, "segments = 3\n").expect("write");
    let t = load(&path).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(t.name(), "my_chain");
    assert_eq!(*t.source(), path.display().to_string());

    let missing = dir.path().join("absent.toml");
    let err = load(&missing).unwrap_err();
    assert!(matches!(err, TopologyError::Read { .. }));
    let msg = full_message(&err);
    assert!(msg.contains("absent.toml"), "{msg}");
}

#[test]
fn validation_problems_are_located_and_listed_one_per_line() {
    let text = "segments = 2\n\n[time]\nt_end = -1.0\n\n[[edge]]\nfrom = 1\nto = 1\n\
                signal = \"voltage\"\ngain = 2.0\n";
    let err = parse(text, "loc.toml").unwrap_err();
    let TopologyError::Invalid { path, problems } = &err else {
        panic!("expected Invalid, got {err}");
    };
    assert_eq!(path, "loc.toml");
    assert_eq!(problems.len(), 2, "{err}");
    assert_eq!((problems[0].line, problems[0].column), (Some(4), Some(9)));
    assert_eq!(
        problems[0].message,
        "[time] t_end: must be a positive finite number, found -1"
    );
    assert_eq!(problems[1].line, Some(6), "{err}");
    assert!(problems[1].message.starts_with("edge 1: "), "{err}");
    let shown = err.to_string();
    let lines: Vec<&str> = shown.lines().collect();
    assert_eq!(lines.len(), 3, "{shown}");
    assert_eq!(lines[0], "loc.toml: invalid topology, 2 problems:");
    assert_eq!(
        lines[1],
        "  line 4, column 9: [time] t_end: must be a positive finite number, found -1"
    );
}

#[test]
fn numbers_in_messages_are_readable() {
    assert_eq!(Num(-1.0).to_string(), "-1");
    assert_eq!(Num(0.5).to_string(), "0.5");
    assert_eq!(Num(1e-9).to_string(), "1e-9");
    assert_eq!(Num(-2.5e300).to_string(), "-2.5e300");
    assert_eq!(Num(f64::NAN).to_string(), "NaN");
    assert_eq!(Num(f64::NEG_INFINITY).to_string(), "-inf");
}

#[test]
fn line_col_counts_characters() {
    let text = "a = 1\nµµ = 2\n";
    assert_eq!(line_col(text, 0), (1, 1));
    assert_eq!(line_col(text, 6), (2, 1));
    // The byte after the two 2-byte characters is column 3.
    assert_eq!(line_col(text, 10), (2, 3));
    assert_eq!(line_col(text, 1000), (3, 1));
}

/// Every file in tests/data/bad fails, and its message names the file and contains each
/// `# expect: ...` line of the file.
#[test]
fn malformed_corpus_is_rejected_with_located_messages() {
    let dir = manifest_dir().join("../tests/data/bad");
    let files = toml_files(&dir);
    assert!(files.len() >= 18, "only {} bad files", files.len());
    let mut failures = Vec::new();
    for file in &files {
        let text = std::fs::read_to_string(file).expect("readable");
        let expects: Vec<&str> = text
            .lines()
            .filter_map(|l| l.strip_prefix("# expect:"))
            .map(str::trim)
            .collect();
        let file_name = file.file_name().unwrap().to_string_lossy().into_owned();
        if expects.is_empty() {
            failures.push(format!("{file_name}: no `# expect:` line"));
            continue;
        }
        let msg = match load(file) {
            Ok(t) => {
                failures.push(format!("{file_name}: was accepted: {t:?}"));
                continue;
            }
            Err(e) => full_message(&e),
        };
        if !msg.contains(&file_name) {
            failures.push(format!(
                "{file_name}: message does not name the file:\n{msg}"
            ));
        }
        for want in expects {
            if !msg.contains(want) {
                failures.push(format!(
                    "{file_name}: message lacks {want:?}; the full message is:\n{msg}"
                ));
            }
        }
    }
    assert!(failures.is_empty(), "\n{}", failures.join("\n\n"));
}

#[test]
fn every_shipped_topology_parses() {
    let dir = manifest_dir().join("../topologies");
    let files = toml_files(&dir);
    assert!(!files.is_empty(), "no topologies in {}", dir.display());
    for file in &files {
        let t = load(file).unwrap_or_else(|e| panic!("{}", full_message(&e)));
        assert!(t.segments() >= 1);
    }
}

#[test]
fn both_single_files_describe_the_paper_case() {
    let dir = manifest_dir().join("../topologies");
    let load_ok =
        |name: &str| load(&dir.join(name)).unwrap_or_else(|e| panic!("{}", full_message(&e)));
    let single = load_ok("single.toml");
    let dimensional = load_ok("single_dimensional.toml");
    assert_eq!(single.name(), "single");
    assert_eq!(*single.params(), vec![Params::PAPER_FIG2]);
    assert_eq!(*single.v0(), vec![2.0]);
    assert_eq!(*dimensional.v0(), *single.v0());
    assert_eq!(*dimensional.time(), *single.time());
    assert_eq!(*dimensional.solver(), *single.solver());
    assert_eq!(dimensional.params().len(), 1);
    for g in Group::ALL {
        let a = g.get(&single.params()[0]);
        let b = g.get(&dimensional.params()[0]);
        assert!(close(a, b, 1e-9), "{g}: single {a}, single_dimensional {b}");
    }
    let d = load_dimensional(&dir.join("single_dimensional.toml"))
        .unwrap_or_else(|e| panic!("{}", full_message(&e)));
    assert_eq!(Some(&d), dimensional.dimensional());
}

/// `Draft::problems` finds nothing in a loaded topology and names the item of every rule
/// a topology changed in code breaks.
#[test]
fn problems_recheck_topologies_changed_in_code() {
    for file in toml_files(&manifest_dir().join("../topologies")) {
        let t = load(&file).unwrap_or_else(|e| panic!("{}", full_message(&e)));
        assert_eq!(
            t.draft().problems(),
            Vec::<String>::new(),
            "{}",
            file.display()
        );
    }
    let base = parse(INTERFACE_EXAMPLE, STRING_SOURCE)
        .unwrap_or_else(|e| panic!("{e}"))
        .draft();
    /// An edit of a valid topology.
    type Change = fn(&mut Draft);
    let cases: [(&str, Change); 12] = [
        (
            "[time] t_end: must be a positive finite number, found -1",
            |t| t.time.t_end = -1.0,
        ),
        (
            "[time] h: must not exceed t_end (h = 500, t_end = 400)",
            |t| t.time.h = 500.0,
        ),
        (
            "[time] sample_every: must be a positive finite number, found NaN",
            |t| t.time.sample_every = f64::NAN,
        ),
        ("[solver] rtol: must be a number in (0, 1), found 1", |t| {
            t.solver.rtol = 1.0
        }),
        (
            "segment 3: pi_eps: must be a positive finite number, found 0",
            |t| t.params[2].pi_eps = 0.0,
        ),
        ("segment 2: v0: must be a finite number, found inf", |t| {
            t.v0[1] = f64::INFINITY
        }),
        ("edge 1: gain: must be a finite number, found -inf", |t| {
            t.edges[0].gain = f64::NEG_INFINITY
        }),
        (
            "edge 1: `to`: segment 9 does not exist (segments are 1..=4)",
            |t| t.edges[0].to = 9,
        ),
        ("edge 1: from = to = 2: self-edges are not allowed", |t| {
            t.edges[0].from = 2
        }),
        (
            "stimulus 2: window [0.25, 1) on segment 1 overlaps stimulus 1's",
            |t| {
                let mut s = t.stimuli[0];
                (s.start, s.end) = (0.25, 1.0);
                t.stimuli.push(s);
            },
        ),
        ("v0: 3 entries for 4 segments", |t| {
            t.v0.pop();
        }),
        ("name: must be usable as a directory name", |t| {
            t.name = "a/b".into()
        }),
    ];
    for (want, change) in cases {
        let mut t = base.clone();
        change(&mut t);
        let problems = t.problems();
        assert!(
            problems.len() == 1 && problems[0].starts_with(want),
            "expected one problem starting with {want:?}, found {problems:?}"
        );
    }
    let mut empty = base.clone();
    (empty.segments, empty.params, empty.v0) = (0, Vec::new(), Vec::new());
    let problems = empty.problems();
    assert!(
        problems
            .iter()
            .any(|p| p.starts_with("segments: must be a positive integer")),
        "{problems:?}"
    );
}

/// SI values each fine on their own whose scales over- or underflow are reported with
/// the scale, not only through the groups it spoils.
#[test]
fn degenerate_dimensional_scales_are_named() {
    let text = "[dimensional]
                m = 1e-300
l0 = 0.1
k = 1e300
b = 9.4
f_max = 5
k_v = 10
c = 1e-6
                alpha = 10
beta = 0.2
gamma = 0.2
eps_f = 2e-4
nf = 1.5
";
    let msg = full_message(&parse_dimensional(text, "tiny.toml").unwrap_err());
    for want in [
        "tiny.toml: invalid topology",
        "line 1, column 1: [dimensional]: the scale t* = sqrt(m / (2 k)) = 0 s is not a \
         positive finite number (m = 1e-300, k = 1e300)",
        "the scale V* = 100 sqrt(c / (t* alpha)) = inf V",
        "the derived group pi_eps must be a positive finite number, found inf",
    ] {
        assert!(msg.contains(want), "lacks {want:?}:\n{msg}");
    }
}

#[test]
fn checked_topology_serializes_to_json() {
    let t = parse(INTERFACE_EXAMPLE, STRING_SOURCE).unwrap_or_else(|e| panic!("{e}"));
    let json = serde_json::to_value(&t).expect("serializable");
    assert_eq!(json["segments"], 4);
    assert_eq!(json["solver"]["method"], "rodas4");
    assert_eq!(json["edges"][0]["signal"], "strain");
}

/// The one problem of `text`, which must be invalid.
fn only_file_problem(text: &str) -> Problem {
    match parse(text, "file.toml") {
        Err(TopologyError::Invalid { problems, .. }) if problems.len() == 1 => {
            problems.into_iter().next().expect("one problem")
        }
        other => panic!("expected exactly one problem in\n{text}\nfound {other:?}"),
    }
}

/// The file checker and the re-check of a topology changed in code apply the same rule
/// functions: for a violation of every kind of item, the file's message (located) and
/// the draft's (item-named) say the same thing. Where the file names the item its own
/// way (`[params]`, the `[[segment]]` entry), the text after the item's name is the same.
#[test]
fn file_checker_and_recheck_give_the_same_messages() {
    const BASE: &str = "segments = 3\n[[edge]]\nfrom = 1\nto = 2\nsignal = \"strain\"\n\
                        gain = 1.0\n[[stimulus]]\nsegment = 1\nstart = 0.0\nend = 1.0\n\
                        current = 5.0\n";
    let base = parse(BASE, "file.toml").unwrap_or_else(|e| panic!("{e}"));
    /// An edit of the base topology in code.
    type Change = fn(&mut Draft);
    // (the file with one violation, the same violation made in code, the file's item
    // name, the draft's item name)
    let cases: [(&str, Change, &str, &str); 15] = [
        (
            "segments = 3\n[time]\nscheme = \"overlap\"\nwindow = 0.025\n",
            |d| {
                d.time.scheme = super::CosimScheme::Overlap;
                d.time.overlap.window = 0.025;
            },
            "[time] ",
            "[time] ",
        ),
        (
            "segments = 3\n[time]\nscheme = \"overlap\"\nsweeps = 17\n",
            |d| {
                d.time.scheme = super::CosimScheme::Overlap;
                d.time.overlap.sweeps = 17;
            },
            "[time] ",
            "[time] ",
        ),
        (
            "name = \"a/b\"\nsegments = 3\n",
            |d| d.name = "a/b".into(),
            "name: ",
            "name: ",
        ),
        (
            "segments = 5000\n",
            |d| {
                d.segments = 5000;
                d.params = vec![Params::PAPER_FIG2; 5000];
                d.v0 = vec![0.0; 5000];
            },
            "segments: ",
            "segments: ",
        ),
        (
            "segments = 3\n[time]\nt_end = 1.0\nh = 2.0\n",
            |d| (d.time.t_end, d.time.h) = (1.0, 2.0),
            "[time] ",
            "[time] ",
        ),
        (
            "segments = 3\n[time]\nsample_every = -0.5\n",
            |d| d.time.sample_every = -0.5,
            "[time] ",
            "[time] ",
        ),
        (
            "segments = 3\n[solver]\natol = 0.0\n",
            |d| d.solver.atol = 0.0,
            "[solver] ",
            "[solver] ",
        ),
        (
            "segments = 3\n[params]\npi_c = -1.0\n",
            |d| d.params.iter_mut().for_each(|p| Group::PiC.set(p, -1.0)),
            "[params] ",
            "segment 1: ",
        ),
        (
            "segments = 3\n[[segment]]\nid = 2\nzeta = -4.0\n",
            |d| d.params[1].zeta = -4.0,
            "segment 2 (the [[segment]] entry with id = 2): ",
            "segment 2: ",
        ),
        (
            "segments = 3\n[[segment]]\nid = 3\nv0 = inf\n",
            |d| d.v0[2] = f64::INFINITY,
            "segment 3 (the [[segment]] entry with id = 3): ",
            "segment 3: ",
        ),
        (
            "segments = 3\n[[edge]]\nfrom = 1\nto = 4\nsignal = \"strain\"\ngain = 1.0\n",
            |d| d.edges[0].to = 4,
            "edge 1: ",
            "edge 1: ",
        ),
        (
            "segments = 3\n[[edge]]\nfrom = 2\nto = 2\nsignal = \"strain\"\ngain = 1.0\n",
            |d| d.edges[0].from = 2,
            "edge 1: ",
            "edge 1: ",
        ),
        (
            "segments = 3\n[[edge]]\nfrom = 1\nto = 2\nsignal = \"strain\"\ngain = nan\n",
            |d| d.edges[0].gain = f64::NAN,
            "edge 1: ",
            "edge 1: ",
        ),
        (
            "segments = 3\n[[stimulus]]\nsegment = 1\nstart = 2.0\nend = 2.0\ncurrent = 5.0\n",
            |d| (d.stimuli[0].start, d.stimuli[0].end) = (2.0, 2.0),
            "stimulus 1: ",
            "stimulus 1: ",
        ),
        (
            "segments = 3\n[[stimulus]]\nsegment = 1\nstart = 0.0\nend = 1.0\ncurrent = 5.0\n\
             [[stimulus]]\nsegment = 1\nstart = 0.5\nend = 2.0\ncurrent = 5.0\n",
            |d| {
                let mut s = d.stimuli[0];
                (s.start, s.end) = (0.5, 2.0);
                d.stimuli.push(s);
            },
            "stimulus 2: ",
            "stimulus 2: ",
        ),
    ];
    for (text, change, file_item, code_item) in cases {
        let file = only_file_problem(text);
        assert!(file.line.is_some(), "{text}: unlocated {file:?}");
        let mut draft = base.draft();
        change(&mut draft);
        let code = draft.problems();
        // One problem, or for `[params]` one per segment (items "segment 1" to "segment 3").
        let expected = if file_item == "[params] " { 3 } else { 1 };
        assert_eq!(code.len(), expected, "{text}: {code:?}");
        let file_rule = file.message.strip_prefix(file_item);
        assert!(file_rule.is_some(), "{text}: {}", file.message);
        for (i, message) in code.iter().enumerate() {
            let item = code_item.replace("segment 1", &format!("segment {}", i + 1));
            assert_eq!(
                message.strip_prefix(item.as_str()),
                file_rule,
                "{text}:\n  file: {}\n  code: {message}",
                file.message,
            );
        }
    }
}

/// A stimulus window is named empty or inverted, the same way in both paths.
#[test]
fn stimulus_windows_are_named_empty_or_inverted_in_both_paths() {
    let text = "segments = 1\n[[stimulus]]\nsegment = 1\nstart = 1.0\nend = 1.0\ncurrent = 5.0\n";
    let file = only_file_problem(text);
    assert_eq!(
        file.message,
        "stimulus 1: window [1, 1) is empty (start must be < end)"
    );
    let t = parse(
        "segments = 1\n[[stimulus]]\nsegment = 1\nstart = 0.0\nend = 1.0\ncurrent = 5.0\n",
        STRING_SOURCE,
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let mut d = t.draft();
    d.stimuli[0].start = 1.0;
    assert_eq!(d.problems(), vec![file.message]);
    d.stimuli[0].start = 3.0;
    assert_eq!(
        d.problems(),
        vec!["stimulus 1: window [3, 1) is inverted (start must be < end)".to_string()]
    );
}

/// A checked topology changes only through `modify` / `Draft::check`, which refuse a
/// change that breaks a rule with the item-named message, and accept a valid one.
#[test]
fn modify_rechecks_and_names_the_item() {
    let t = parse(INTERFACE_EXAMPLE, "chain4.toml").unwrap_or_else(|e| panic!("{e}"));
    let err = t
        .modify(|d| d.edges[0].gain = f64::INFINITY)
        .expect_err("an infinite gain is refused");
    let TopologyError::Invalid { path, problems } = &err else {
        panic!("expected Invalid, got {err}");
    };
    assert_eq!(path, "chain4.toml");
    assert_eq!(
        problems,
        &vec![Problem {
            line: None,
            column: None,
            message: "edge 1: gain: must be a finite number, found inf".into()
        }]
    );
    assert_eq!(
        err.to_string(),
        "chain4.toml: invalid topology, 1 problem:\n  edge 1: gain: must be a finite number, \
         found inf"
    );
    assert_eq!(
        err.messages(),
        vec!["edge 1: gain: must be a finite number, found inf".to_string()]
    );

    let changed = t
        .modify(|d| {
            d.edges[0].gain = 5.0;
            d.time.t_end = 10.0;
        })
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(changed.edges()[0].gain, 5.0);
    assert_eq!(changed.time().t_end, 10.0);
    assert_eq!(t.edges()[0].gain, -1000.0, "the original is unchanged");
    assert_eq!(changed.draft().check().as_ref().ok(), Some(&changed));
    assert_eq!(t.clone().into_draft().check().ok(), Some(t));
}

/// `[dimensional]` reports every bad entry of the table in one pass, together with a
/// problem of another table.
#[test]
fn every_bad_dimensional_entry_is_reported_at_once() {
    let text = "segments = 1\n\
                [time]\nh = 0.0\n\
                [dimensional]\n\
                m = 0.0\nl0 = nan\nk = 10\nb = inf\nf_max = 5\nk_v = 10\nc = -1e-6\n\
                alpha = 10\nbeta = 0.2\ngamma = -inf\neps_f = 0.0\nnf = 1.5\n";
    let err = parse(text, "dim.toml").unwrap_err();
    let TopologyError::Invalid { problems, .. } = &err else {
        panic!("expected Invalid, got {err}");
    };
    let shown: Vec<String> = problems.iter().map(Problem::to_string).collect();
    assert_eq!(
        shown,
        [
            "line 3, column 5: [time] h: must be a positive finite number, found 0",
            "line 5, column 5: [dimensional]: m must be a positive finite number, found 0 \
             (cannot form the dimensionless groups)",
            "line 6, column 6: [dimensional]: l0 must be a positive finite number, found NaN \
             (cannot form the dimensionless groups)",
            "line 8, column 5: [dimensional]: b must be a finite number, found inf (cannot \
             form the dimensionless groups)",
            "line 11, column 5: [dimensional]: c must be a positive finite number, found \
             -0.000001 (cannot form the dimensionless groups)",
            "line 14, column 9: [dimensional]: gamma must be a finite number, found -inf \
             (cannot form the dimensionless groups)",
            "line 15, column 9: [dimensional]: eps_f must be a positive finite number, found 0 \
             (cannot form the dimensionless groups)",
        ],
        "{err}"
    );
    let only = parse_dimensional(text, "dim.toml").unwrap_err();
    assert_eq!(only.messages().len(), 6, "{only}");

    // Valid SI values whose derived groups leave their domains: each group is named.
    let text = "[dimensional]\n\
                m = 0.2\nl0 = 0.1\nk = 10\nb = -9.4\nf_max = -5\nk_v = 10\nc = 1e-6\n\
                alpha = 10\nbeta = 0.2\ngamma = 0.2\neps_f = 2.127659574468085e-4\nnf = 1.5\n";
    let msg = full_message(&parse_dimensional(text, "groups.toml").unwrap_err());
    for want in [
        "2 problems",
        "the derived group zeta must be a finite number >= 0, found -4.7",
        "the derived group pi_f must be a finite number >= 0, found -2.5",
    ] {
        assert!(msg.contains(want), "lacks {want:?}:\n{msg}");
    }
}

#[test]
fn a_file_without_scheme_gets_overlap_where_its_window_fits_and_jacobi_elsewhere() {
    let scheme = |time: &str| {
        parse(&format!("segments = 2\n{time}"), "file.toml")
            .unwrap_or_else(|e| panic!("{time}: {e}"))
            .time()
            .scheme
    };
    assert_eq!(
        scheme(""),
        CosimScheme::Overlap,
        "no [time]: t_end 200, h 0.01"
    );
    assert_eq!(scheme("[time]\nt_end = 400.0\n"), CosimScheme::Overlap);
    assert_eq!(scheme("[time]\nh = 0.02\n"), CosimScheme::Overlap);
    // h = 0.03 does not divide the window 0.1; 150.05 is not whole windows.
    assert_eq!(scheme("[time]\nh = 0.03\n"), CosimScheme::Jacobi);
    assert_eq!(scheme("[time]\nt_end = 150.05\n"), CosimScheme::Jacobi);
    // An overlap key names the scheme; an explicit scheme wins.
    assert_eq!(
        scheme("[time]\nt_end = 150.05\nwindow = 0.05\n"),
        CosimScheme::Overlap
    );
    assert_eq!(scheme("[time]\nscheme = \"jacobi\"\n"), CosimScheme::Jacobi);
    let refused = parse("segments = 2\n[time]\nh = 0.03\nsweeps = 2\n", "file.toml");
    assert!(
        refused.is_err_and(|e| e.to_string().contains("window: must be a whole number")),
        "an overlap key with a window that does not fit is an error, not a fallback"
    );
}
