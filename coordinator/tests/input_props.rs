//! Property tests of the input boundary: the topology parser, the `[dimensional]`
//! conversion and the sweep loader never panic on any input, every error names the file
//! and a line/column or an item, and everything they accept is something the runners can
//! rely on.
//!
//! Inputs: (a) arbitrary text and bytes; (b) structured mutations of the bundled
//! topologies and sweeps (dropped, duplicated, swapped or truncated lines, values replaced
//! by TOML values of other types or out of range, unknown keys and tables, random segment
//! counts, ids and edge endpoints); (c) random SI values for `[dimensional]`.
//!
//! The cases are deterministic (a fixed seed) so a failure reproduces on every run; a
//! failure prints the shrunk input in full. `PROPTEST_RNG_SEED=<n>` explores other cases
//! and `PROPTEST_CASES=<n>` changes their number (4000, 1500 and 3000 by default: about
//! 2 s in release on 2 cores). No failure-persistence files are written.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use proptest::prelude::*;
use proptest::sample::{select, Index};
use proptest::strategy::ValueTree;
use proptest::test_runner::RngSeed;

use coordinator::run::{coupled, lockstep};
use coordinator::sweep::{self, SweepError, MAX_POINTS};
use coordinator::topology::{self, DimensionalSpec, Topology, TopologyError, MAX_SEGMENTS};
use segment::model::Group;

/// The seed of the default run (any fixed value: it only makes runs repeat).
const SEED: u64 = 0x00c7_a171_e5ee_d007;

/// `cases` cases from a fixed seed, unless the environment asks otherwise.
fn config(cases: u32) -> ProptestConfig {
    let mut c = ProptestConfig::default();
    if std::env::var_os("PROPTEST_CASES").is_none() {
        c.cases = cases;
    }
    if c.rng_seed == RngSeed::Random {
        c.rng_seed = RngSeed::Fixed(SEED);
    }
    c.failure_persistence = None;
    c
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// `(file name, text)` of every `*.toml` in `dir` of the repository, sorted.
fn toml_files(dir: &str) -> Vec<(String, String)> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(repo().join(dir))
        .unwrap_or_else(|e| panic!("cannot list {dir}: {e}"))
        .map(|e| e.expect("directory entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    files
        .iter()
        .map(|p| {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            (name, std::fs::read_to_string(p).expect("readable"))
        })
        .collect()
}

fn topologies() -> &'static [(String, String)] {
    static T: OnceLock<Vec<(String, String)>> = OnceLock::new();
    T.get_or_init(|| {
        let t = toml_files("topologies");
        assert!(t.len() >= 2, "no bundled topologies");
        t
    })
}

/// The bundled sweeps and a few more that use the other features (zip, lists, refine,
/// per-segment, edge and stimulus keys, lockstep), as mutation seeds; their bases are
/// `../topologies/<file>` relative to the sweep.
fn sweeps() -> &'static [(String, String)] {
    static S: OnceLock<Vec<(String, String)>> = OnceLock::new();
    S.get_or_init(|| {
        let mut s = toml_files("sweeps");
        assert!(!s.is_empty(), "no bundled sweeps");
        let extra = [
            "base = \"../topologies/chain4_direct.toml\"\nmode = \"zip\"\nmethod = \"lockstep\"\n\
             [[key]]\nname = \"edge.1.gain\"\nvalues = [-1000.0, -2000.0]\n\
             [[key]]\nname = \"segment.2.v0\"\nvalues = [1.0, -1.0]\n",
            "base = \"../topologies/single.toml\"\n[[key]]\nname = \"segment.1.pi_l\"\n\
             from = 1e4\nto = 3e4\nsteps = 3\n[[key]]\nname = \"time.h\"\nvalues = [0.01]\n\
             [refine]\ntolerance = 0.01\n",
            "base = \"../topologies/chain4_retrograde.toml\"\n[[key]]\nname = \"edges.scale\"\n\
             values = [0.5, 1.0]\n[[key]]\nname = \"time.t_end\"\nvalues = [10.0, 20.0]\n",
            "base = \"../topologies/single.toml\"\n[[key]]\nname = \"params.pi_eps\"\n\
             from = 1e3\nto = 1e4\nsteps = 3\nscale = \"log\"\n",
            "base = \"../topologies/single.toml\"\nmethod = \"lockstep\"\n[[key]]\n\
             name = \"time.h\"\nfrom = 0.01\nto = 0.1\nsteps = 4\n",
        ];
        for (k, text) in extra.iter().enumerate() {
            s.push((format!("extra{k}.toml"), text.to_string()));
        }
        s
    })
}

/// A temporary copy of the repository's topologies, with a `sweeps/` directory beside it
/// for the mutants (so `../topologies/...` bases resolve).
fn scratch() -> &'static Path {
    static D: OnceLock<tempfile::TempDir> = OnceLock::new();
    D.get_or_init(|| {
        let d = tempfile::tempdir().expect("temp dir");
        std::fs::create_dir(d.path().join("topologies")).unwrap();
        std::fs::create_dir(d.path().join("sweeps")).unwrap();
        for (name, text) in topologies() {
            std::fs::write(d.path().join("topologies").join(name), text).unwrap();
        }
        d
    })
    .path()
}

// ---------------------------------------------------------------------------------------
// Generators
// ---------------------------------------------------------------------------------------

/// A float as TOML writes it (`nan`, `inf`, `-inf`, else Rust's shortest round trip,
/// which always has a `.` or an exponent).
fn toml_float(x: f64) -> String {
    if x.is_nan() {
        "nan".into()
    } else if x.is_infinite() {
        if x > 0.0 { "inf" } else { "-inf" }.into()
    } else {
        format!("{x:?}")
    }
}

/// Numbers of every kind: any bit pattern, ordinary magnitudes, small integers (likely
/// segment ids), and the edges of every domain.
fn number() -> impl Strategy<Value = String> {
    prop_oneof![
        any::<f64>().prop_map(toml_float),
        (-1e3..1e5f64).prop_map(toml_float),
        (-3i64..12).prop_map(|i| i.to_string()),
        any::<i64>().prop_map(|i| i.to_string()),
        select(vec![
            "nan",
            "+nan",
            "-nan",
            "inf",
            "+inf",
            "-inf",
            "0",
            "0.0",
            "-0.0",
            "1",
            "-1",
            "1e308",
            "-1e308",
            "1.7976931348623157e308",
            "5e-324",
            "1e-300",
            "4096",
            "4097",
            "9223372036854775807",
            "-9223372036854775808",
            "1_000",
            "0x10",
            "1e400",
        ])
        .prop_map(str::to_string),
    ]
}

/// A TOML value of any type, or something that is not a value at all.
fn value() -> impl Strategy<Value = String> {
    let scalar = prop_oneof![
        4 => number(),
        1 => "[a-zA-Z0-9_ ./-]{0,10}".prop_map(|s| format!("\"{s}\"")),
        1 => select(vec![
            "true", "false", "\"\"", "\"strain\"", "\"voltage\"", "\"diffusive\"",
            "\"linear\"", "\"zoh\"", "\"rodas5p\"", "\"log\"", "\"zip\"", "\"lockstep\"",
            "1979-05-27T07:32:00Z", "07:32:00", "'literal'", "\"\"\"multi\"\"\"",
        ])
        .prop_map(str::to_string),
        1 => select(vec!["", "=", "[", "{", "\"unterminated", "1 2", "nan nan", "[1,,2]"])
            .prop_map(str::to_string),
    ];
    scalar.prop_recursive(2, 8, 3, |inner| {
        prop_oneof![
            prop::collection::vec(inner.clone(), 0..3).prop_map(|v| format!("[{}]", v.join(", "))),
            (key(), inner).prop_map(|(k, v)| format!("{{ {k} = {v} }}")),
        ]
    })
}

/// A key: one the schemas know (in some table), a near miss, or nonsense.
fn key() -> impl Strategy<Value = String> {
    let mut keys = Group::NAMES.to_vec();
    keys.extend([
        "name",
        "segments",
        "t_end",
        "h",
        "sample_every",
        "hold",
        "m",
        "l0",
        "k",
        "b",
        "f_max",
        "k_v",
        "c",
        "alpha",
        "beta",
        "gamma",
        "eps_f",
        "id",
        "v0",
        "from",
        "to",
        "signal",
        "gain",
        "segment",
        "start",
        "end",
        "current",
        "rtol",
        "atol",
        "method",
        "base",
        "mode",
        "key",
        "values",
        "steps",
        "scale",
        "tolerance",
        "bogus",
        "Segments",
        "t-end",
        "pi_x",
        "\"quoted key\"",
        "time.t_end",
        "params.zeta",
        "a.b.c",
    ]);
    select(keys).prop_map(str::to_string)
}

/// A table header, known or not.
fn header() -> impl Strategy<Value = String> {
    select(vec![
        "[time]",
        "[params]",
        "[dimensional]",
        "[solver]",
        "[[segment]]",
        "[[edge]]",
        "[[stimulus]]",
        "[segment]",
        "[[time]]",
        "[bogus]",
        "[time.extra]",
        "[[key]]",
        "[refine]",
        "[key]",
        "[[refine]]",
    ])
    .prop_map(str::to_string)
}

/// A whole line to insert.
fn line() -> impl Strategy<Value = String> {
    prop_oneof![
        3 => (key(), value()).prop_map(|(k, v)| format!("{k} = {v}")),
        1 => header(),
        1 => select(vec!["", "# comment", "=", "key =", "= 1", "]]", "\"", "\t"])
            .prop_map(str::to_string),
    ]
}

/// A `[[...]]` item appended to a topology, with random (often in-range) ids.
fn topology_item() -> impl Strategy<Value = String> {
    let id = || prop_oneof![4 => (-1i64..10).prop_map(|i| i.to_string()), 1 => value()];
    prop_oneof![
        (id(), id(), value(), number()).prop_map(|(from, to, signal, gain)| format!(
            "[[edge]]\nfrom = {from}\nto = {to}\nsignal = {signal}\ngain = {gain}"
        )),
        (
            id(),
            id(),
            select(vec!["\"strain\"", "\"voltage\"", "\"diffusive\""]),
            number()
        )
            .prop_map(|(from, to, signal, gain)| format!(
                "[[edge]]\nfrom = {from}\nto = {to}\nsignal = {signal}\ngain = {gain}"
            )),
        (id(), key(), value()).prop_map(|(id, k, v)| format!("[[segment]]\nid = {id}\n{k} = {v}")),
        (id(), number(), number(), number()).prop_map(|(s, a, b, c)| format!(
            "[[stimulus]]\nsegment = {s}\nstart = {a}\nend = {b}\ncurrent = {c}"
        )),
    ]
}

/// A `[[key]]` (or `[refine]`) appended to a sweep.
fn sweep_item() -> impl Strategy<Value = String> {
    let name = prop_oneof![
        3 => select(vec![
            "params.pi_s", "params.zeta", "params.pi_eps", "segment.1.v0", "segment.2.pi_c",
            "segment.0.zeta", "segment.9.v0", "edge.1.gain", "edge.99.gain", "edges.scale",
            "stimulus.1.current", "time.h", "time.t_end", "params.bogus", "", "a.b.c.d",
            "segment.+1.v0", "time",
        ])
        .prop_map(|s| format!("\"{s}\"")),
        1 => value(),
    ];
    prop_oneof![
        (name.clone(), prop::collection::vec(number(), 0..4))
            .prop_map(|(n, v)| format!("[[key]]\nname = {n}\nvalues = [{}]", v.join(", "))),
        (
            name,
            number(),
            number(),
            number(),
            select(vec!["\"log\"", "\"linear\"", "1"])
        )
            .prop_map(|(n, a, b, s, sc)| format!(
                "[[key]]\nname = {n}\nfrom = {a}\nto = {b}\nsteps = {s}\nscale = {sc}"
            )),
        number().prop_map(|t| format!("[refine]\ntolerance = {t}")),
    ]
}

/// One edit of a file.
#[derive(Clone, Debug)]
enum Mutation {
    /// Remove a line.
    Drop(Index),
    /// Repeat a line right after itself.
    Duplicate(Index),
    /// Exchange two lines.
    Swap(Index, Index),
    /// Give the `key = value` line chosen by the index another value.
    Replace(Index, String),
    /// Insert a line before the chosen one.
    Insert(Index, String),
    /// Insert a character at a byte position.
    Char(Index, char),
    /// Cut the file at a byte position.
    Truncate(Index),
    /// Set (or add) the first top-level key `key` to a value: `segments = ...` or
    /// `base = ...`.
    Set(&'static str, String),
    /// Append an item (`[[edge]]`, `[[key]]`, ...).
    Append(String),
}

fn mutation(set_key: &'static str, item: BoxedStrategy<String>) -> impl Strategy<Value = Mutation> {
    let set_value = if set_key == "segments" {
        prop_oneof![4 => (-2i64..12).prop_map(|i| i.to_string()), 1 => value()].boxed()
    } else {
        prop_oneof![
            3 => select(vec![
                "\"../topologies/single.toml\"", "\"../topologies/chain8_direct.toml\"",
                "\"../topologies/missing.toml\"", "\"\"", "\"../topologies\"",
                "\"mutant.toml\"", "\"../topologies/single_dimensional.toml\"",
            ])
            .prop_map(str::to_string),
            1 => value(),
        ]
        .boxed()
    };
    prop_oneof![
        2 => any::<Index>().prop_map(Mutation::Drop),
        1 => any::<Index>().prop_map(Mutation::Duplicate),
        1 => (any::<Index>(), any::<Index>()).prop_map(|(a, b)| Mutation::Swap(a, b)),
        4 => (any::<Index>(), number()).prop_map(|(i, v)| Mutation::Replace(i, v)),
        2 => (any::<Index>(), value()).prop_map(|(i, v)| Mutation::Replace(i, v)),
        2 => (any::<Index>(), line()).prop_map(|(i, l)| Mutation::Insert(i, l)),
        1 => (
            any::<Index>(),
            select(vec!['=', '[', ']', '"', '#', '\n', ',', '.', '{', '\0', 'é'])
        )
            .prop_map(|(i, c)| Mutation::Char(i, c)),
        1 => any::<Index>().prop_map(Mutation::Truncate),
        2 => set_value.prop_map(move |v| Mutation::Set(set_key, v)),
        3 => item.prop_map(Mutation::Append),
    ]
}

/// The largest char boundary of `s` at or below `i`.
fn boundary(s: &str, mut i: usize) -> usize {
    i = i.min(s.len());
    while !s.is_char_boundary(i) {
        i -= 1;
    }
    i
}

fn apply(text: &str, m: &Mutation) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let pick = |i: &Index, n: usize| (n > 0).then(|| i.index(n));
    match m {
        Mutation::Drop(i) => {
            if let Some(k) = pick(i, lines.len()) {
                lines.remove(k);
            }
        }
        Mutation::Duplicate(i) => {
            if let Some(k) = pick(i, lines.len()) {
                let l = lines[k].clone();
                lines.insert(k + 1, l);
            }
        }
        Mutation::Swap(a, b) => {
            if let (Some(a), Some(b)) = (pick(a, lines.len()), pick(b, lines.len())) {
                lines.swap(a, b);
            }
        }
        Mutation::Replace(i, v) => {
            let assignments: Vec<usize> = (0..lines.len())
                .filter(|&k| {
                    let l = lines[k].trim_start();
                    !l.starts_with('#') && !l.starts_with('[') && l.contains('=')
                })
                .collect();
            if let Some(k) = pick(i, assignments.len()) {
                let l = &mut lines[assignments[k]];
                let eq = l.find('=').expect("an assignment");
                *l = format!("{} {v}", &l[..=eq]);
            }
        }
        Mutation::Insert(i, l) => {
            let k = pick(i, lines.len() + 1).unwrap_or(0);
            lines.insert(k, l.clone());
        }
        Mutation::Char(i, c) => {
            let mut s = lines.join("\n");
            let k = boundary(&s, i.index(s.len() + 1));
            s.insert(k, *c);
            return s;
        }
        Mutation::Truncate(i) => {
            let s = lines.join("\n");
            let k = boundary(&s, i.index(s.len() + 1));
            return s[..k].to_string();
        }
        Mutation::Set(key, v) => {
            let new = format!("{key} = {v}");
            match lines
                .iter()
                .position(|l| l.trim_start().starts_with(key) && l.contains('='))
            {
                Some(k) => lines[k] = new,
                None => lines.insert(0, new),
            }
        }
        Mutation::Append(item) => lines.push(item.clone()),
    }
    let mut s = lines.join("\n");
    s.push('\n');
    s
}

/// A bundled file (its name and text) with one to three mutations applied.
fn mutant(
    files: &'static [(String, String)],
    set_key: &'static str,
    item: BoxedStrategy<String>,
) -> impl Strategy<Value = (String, String)> {
    (
        0..files.len(),
        prop::collection::vec(mutation(set_key, item), 1..4),
    )
        .prop_map(move |(f, ms)| {
            let (name, text) = &files[f];
            let text = ms.iter().fold(text.clone(), |t, m| apply(&t, m));
            (name.clone(), text)
        })
}

// ---------------------------------------------------------------------------------------
// Properties
// ---------------------------------------------------------------------------------------

/// `{}` of an error followed by every source in its chain, one per line.
fn full_message(e: &dyn std::error::Error) -> String {
    let mut msg = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        msg.push_str(&format!("\ncaused by: {s}"));
        source = s.source();
    }
    msg
}

/// Whether `msg` has `line <digits>` somewhere (and, with `column`, `, column <digits>`
/// right after it).
fn has_line(msg: &str, column: bool) -> bool {
    msg.match_indices("line ").any(|(i, m)| {
        let rest = &msg[i + m.len()..];
        let digits = rest.bytes().take_while(u8::is_ascii_digit).count();
        digits > 0
            && (!column || {
                let after = &rest[digits..];
                after
                    .strip_prefix(", column ")
                    .is_some_and(|a| a.starts_with(|c: char| c.is_ascii_digit()))
            })
    })
}

/// The items a validation problem without a location may name.
const ITEMS: [&str; 12] = [
    "segments:",
    "name:",
    "[time]",
    "[solver]",
    "[params]",
    "[dimensional]",
    "[[segment]]",
    "segment ",
    "edge ",
    "stimulus ",
    "no [dimensional] table",
    "v0:",
];

/// A topology error names `source`, and locates itself: toml's errors by line and column,
/// each validation problem by line and column or by its item.
fn assert_located(e: &TopologyError, source: &str) -> Result<(), TestCaseError> {
    let msg = full_message(e);
    prop_assert!(
        msg.contains(source),
        "the error does not name {source}:\n{msg}"
    );
    match e {
        TopologyError::Parse { .. } => {
            prop_assert!(
                has_line(&msg, true),
                "a TOML error without line and column:\n{msg}"
            );
        }
        TopologyError::Invalid { problems, .. } => {
            prop_assert!(!problems.is_empty(), "Invalid without a problem:\n{msg}");
            // What users see: one problem per line after the heading.
            let shown: Vec<&str> = msg.lines().skip(1).collect();
            prop_assert_eq!(
                shown.len(),
                problems.len(),
                "one line per problem:\n{}",
                msg
            );
            for l in shown {
                let l = l.strip_prefix("  ").unwrap_or(l);
                prop_assert!(
                    has_line(l, true) || ITEMS.iter().any(|i| l.starts_with(i)),
                    "a problem with neither location nor item: {:?}\n{}",
                    l,
                    msg
                );
            }
        }
        TopologyError::Read { .. } => prop_assert!(false, "read error from text:\n{msg}"),
    }
    Ok(())
}

fn positive(x: f64) -> bool {
    x.is_finite() && x > 0.0
}

/// What the runners rely on, checked independently of the library's own rules; then the
/// library's re-check ([`topology::Draft::problems`]) must agree, and the runners' set-up (the
/// coupled chain, the lockstep specs) must accept it.
fn assert_runnable(t: &Topology) -> Result<(), TestCaseError> {
    let n = t.segments();
    prop_assert!((1..=MAX_SEGMENTS).contains(&n), "segments = {}", n);
    prop_assert_eq!(t.params().len(), n);
    prop_assert_eq!(t.v0().len(), n);
    let name = t.name().as_str();
    prop_assert!(
        !name.trim().is_empty()
            && !["..", "."].contains(&name)
            && !name.contains(['/', '\\', '\0']),
        "name {:?}",
        name
    );
    let time = t.time();
    prop_assert!(
        positive(time.t_end) && positive(time.h) && positive(time.sample_every),
        "{:?}",
        time
    );
    prop_assert!(time.h <= time.t_end, "{:?}", time);
    prop_assert!(
        t.solver().rtol > 0.0 && t.solver().rtol < 1.0,
        "{:?}",
        t.solver()
    );
    prop_assert!(positive(t.solver().atol), "{:?}", t.solver());
    for (i, p) in t.params().iter().enumerate() {
        for g in Group::ALL {
            prop_assert!(g.get(p).is_finite(), "segment {}: {} in {:?}", i + 1, g, p);
        }
        prop_assert!(
            positive(p.pi_eps) && positive(p.pi_c),
            "segment {}: {:?}",
            i + 1,
            p
        );
        prop_assert!(p.zeta >= 0.0 && p.pi_f >= 0.0, "segment {}: {:?}", i + 1, p);
    }
    prop_assert!(t.v0().iter().all(|v| v.is_finite()), "v0 {:?}", t.v0());
    for e in t.edges() {
        prop_assert!(
            (1..=n).contains(&e.from) && (1..=n).contains(&e.to),
            "{:?}",
            e
        );
        prop_assert!(e.from != e.to && e.gain.is_finite(), "{:?}", e);
    }
    for (k, s) in t.stimuli().iter().enumerate() {
        prop_assert!((1..=n).contains(&s.segment), "{:?}", s);
        prop_assert!(
            s.start >= 0.0 && s.start < s.end && s.end.is_finite(),
            "{:?}",
            s
        );
        prop_assert!(s.current.is_finite(), "{:?}", s);
        for o in &t.stimuli()[..k] {
            prop_assert!(
                o.segment != s.segment || s.end <= o.start || o.end <= s.start,
                "overlapping pulses {:?} and {:?}",
                o,
                s
            );
        }
    }
    if let Some(d) = t.dimensional() {
        assert_dimensional(d)?;
    }
    prop_assert_eq!(t.draft().problems(), Vec::<String>::new());
    let chain = coupled::chain_of(t);
    prop_assert_eq!(chain.segments(), n);
    let specs = lockstep::specs(t);
    prop_assert_eq!(specs.len(), n);
    prop_assert!(specs[0].steps() >= 1, "{} steps", specs[0].steps());
    for s in &specs {
        prop_assert!(
            s.sources().iter().all(|j| (1..=n).contains(j)),
            "{:?}",
            s.sources()
        );
    }
    Ok(())
}

/// A converted `[dimensional]` table: finite groups in their domains, positive finite
/// scales.
fn assert_dimensional(d: &DimensionalSpec) -> Result<(), TestCaseError> {
    let g = &d.groups;
    prop_assert!(Group::ALL.iter().all(|n| n.get(g).is_finite()), "{:?}", d);
    prop_assert!(
        positive(g.pi_eps) && positive(g.pi_c) && g.zeta >= 0.0 && g.pi_f >= 0.0,
        "{:?}",
        d
    );
    let s = &d.scales;
    prop_assert!(
        positive(s.l_star) && positive(s.t_star) && positive(s.v_star),
        "{:?}",
        d
    );
    Ok(())
}

/// Parse `text` as a topology and as a `[dimensional]` file; check both results and
/// that they agree.
fn check_topology_text(text: &str, source: &str) -> Result<(), TestCaseError> {
    let full = topology::parse(text, source);
    match &full {
        Ok(t) => assert_runnable(t)?,
        Err(e) => assert_located(e, source)?,
    }
    let dim = topology::parse_dimensional(text, source);
    match &dim {
        Ok(d) => assert_dimensional(d)?,
        Err(e) => assert_located(e, source)?,
    }
    // A valid topology's [dimensional] table is exactly what `crawler groups` shows.
    if let Ok(t) = &full {
        match (t.dimensional(), &dim) {
            (Some(d), Ok(only)) => prop_assert_eq!(d, only),
            (None, Err(_)) => {}
            (d, only) => prop_assert!(false, "topology {:?} but groups {:?}", d, only),
        }
    }
    Ok(())
}

/// A sweep error names the sweep file and a line/column, a line, or the item.
fn assert_sweep_located(e: &SweepError, file: &str) -> Result<(), TestCaseError> {
    let msg = full_message(e);
    prop_assert!(msg.contains(file), "the error does not name {file}:\n{msg}");
    let first = msg.lines().next().unwrap_or("");
    let located = match e {
        SweepError::Parse { .. } => has_line(&msg, true),
        SweepError::Key { .. } | SweepError::Base { .. } => has_line(first, false),
        SweepError::Invalid { .. } => {
            has_line(first, false)
                || ["no [[key]]", "mode = \"zip\"", "the grid has", "point "]
                    .iter()
                    .any(|i| first.contains(&format!("{file}: {i}")))
        }
        SweepError::Read { .. } => false,
    };
    prop_assert!(
        located,
        "a sweep error with neither location nor item:\n{msg}"
    );
    if let SweepError::Base { source, .. } = e {
        // The base topology's own message, located in the base file.
        let base_msg = full_message(source.as_ref());
        if let TopologyError::Parse { path, .. } | TopologyError::Invalid { path, .. } =
            source.as_ref()
        {
            assert_located(source, path)?;
        }
        prop_assert!(msg.contains(&base_msg), "{msg}");
    }
    Ok(())
}

/// A loaded sweep: finite values, at most [`MAX_POINTS`] points, and every point (or a
/// spread sample of 64 of a large sweep) a runnable topology.
fn assert_sweep_runnable(s: &sweep::Sweep) -> Result<(), TestCaseError> {
    prop_assert!(!s.keys.is_empty());
    for k in &s.keys {
        prop_assert!(
            !k.values.is_empty() && k.values.iter().all(|v| v.is_finite()),
            "{:?}",
            k
        );
    }
    let points = s.points();
    prop_assert!(
        !points.is_empty() && points.len() <= MAX_POINTS,
        "{} points",
        points.len()
    );
    if let Some(t) = s.refine {
        prop_assert!(
            t > 0.0 && t < 1.0 && s.varied_key().is_some(),
            "refine {}",
            t
        );
    }
    assert_runnable(&s.base)?;
    let stride = points.len().div_ceil(64);
    for p in points.iter().step_by(stride).chain(points.last()) {
        match s.topology_at(p) {
            Ok(t) => assert_runnable(&t)?,
            Err(e) => prop_assert!(false, "point {:?} of a loaded sweep: {}", p, e),
        }
    }
    Ok(())
}

/// Write `text` as `sweeps/<file>` of the scratch directory and load it.
fn load_sweep(file: &str, text: &str) -> Result<sweep::Sweep, SweepError> {
    let path = scratch().join("sweeps").join(file);
    std::fs::write(&path, text).expect("write the mutant");
    sweep::load(&path)
}

proptest! {
    #![proptest_config(config(4000))]

    /// Any text at all, and any bytes read as text: no panic, located errors.
    #[test]
    fn arbitrary_text_never_panics(
        text in prop_oneof![
            any::<String>(),
            prop::collection::vec(any::<u8>(), 0..400)
                .prop_map(|b| String::from_utf8_lossy(&b).into_owned()),
            "[a-z_\\[\\]={}\",.#0-9 \n-]{0,300}",
            "(segments = [0-9]{1,2}\n)?(\\[time\\]\n)?(t_end|h|zeta|bogus) = [-0-9.e]{1,6}\n",
        ]
    ) {
        check_topology_text(&text, "fuzz/arbitrary.toml")?;
    }

    /// Structured mutations of the bundled topologies: rejected with located errors, or
    /// accepted as something the runners can use; the same for their `[dimensional]`.
    #[test]
    fn mutated_topologies_are_located_errors_or_runnable(
        (name, text) in mutant(topologies(), "segments", topology_item().boxed())
    ) {
        check_topology_text(&text, &format!("mutants/{name}"))?;
    }
}

proptest! {
    #![proptest_config(config(1500))]

    /// Structured mutations of the bundled sweeps (and of a few more using the other
    /// features): located errors, or a sweep whose every point is runnable.
    #[test]
    fn mutated_sweeps_are_located_errors_or_runnable(
        (_, text) in mutant(sweeps(), "base", sweep_item().boxed())
    ) {
        match load_sweep("mutant_sweep.toml", &text) {
            Ok(s) => assert_sweep_runnable(&s)?,
            Err(e) => assert_sweep_located(&e, "mutant_sweep.toml")?,
        }
    }

    /// A mutated topology as the base of a sweep: the sweep loads exactly when the
    /// topology does, and otherwise carries the topology's own located message.
    #[test]
    fn mutated_bases_fail_the_sweep_with_their_own_message(
        (_, text) in mutant(topologies(), "segments", topology_item().boxed())
    ) {
        let base = scratch().join("sweeps").join("mutant_base.toml");
        std::fs::write(&base, &text).expect("write the mutant");
        let sweep = load_sweep(
            "base_sweep.toml",
            "base = \"mutant_base.toml\"\n[[key]]\nname = \"segment.1.v0\"\nvalues = [0.5, -0.5]\n",
        );
        match (topology::load(&base), sweep) {
            (Ok(_), Ok(s)) => assert_sweep_runnable(&s)?,
            (Err(_), Err(e @ SweepError::Base { .. })) => {
                assert_sweep_located(&e, "base_sweep.toml")?;
            }
            (t, s) => prop_assert!(
                false,
                "topology {:?}\nbut sweep {:?}",
                t.map(|_| ()),
                s.map(|_| ())
            ),
        }
    }
}

/// A positive magnitude spread over the whole float range (log-uniform), or a special
/// value, with a random sign.
fn si_value() -> impl Strategy<Value = f64> {
    prop_oneof![
        6 => (-30.0..30.0f64).prop_map(|e| 10f64.powf(e)),
        3 => (-320.0..308.0f64).prop_map(|e| 10f64.powf(e)),
        1 => any::<f64>(),
        1 => select(vec![
            0.0,
            -0.0,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MAX,
            f64::MIN_POSITIVE,
            5e-324,
        ]),
    ]
    .prop_flat_map(|x| prop_oneof![5 => Just(x), 1 => Just(-x)])
}

proptest! {
    #![proptest_config(config(3000))]

    /// Random SI values (all magnitudes, signs, zeros, NaN, infinities) in `[dimensional]`:
    /// `crawler groups` and the topology agree, accept only finite groups in their
    /// domains from positive finite scales, and locate every rejection.
    #[test]
    fn random_si_values_convert_or_fail_located(
        values in prop::collection::vec(si_value(), 12)
    ) {
        let names = [
            "m", "l0", "k", "b", "f_max", "k_v", "c", "alpha", "beta", "gamma", "eps_f", "nf",
        ];
        let mut text = String::from("segments = 2\n[dimensional]\n");
        for (n, v) in names.iter().zip(&values) {
            text.push_str(&format!("{n} = {}\n", toml_float(*v)));
        }
        let source = "si/values.toml";
        check_topology_text(&text, source)?;
        // The rest of the file is valid, so the two entry points accept the same files.
        let full = topology::parse(&text, source);
        let dim = topology::parse_dimensional(&text, source);
        prop_assert_eq!(full.is_ok(), dim.is_ok(), "{:?} vs {:?}", full, dim);
        if let (Ok(t), Ok(d)) = (&full, &dim) {
            prop_assert!(t.params().iter().all(|p| *p == d.groups));
        }
    }
}

/// The mutation machinery really produces both outcomes (so the properties above test
/// both branches), and every bundled file passes unmutated.
#[test]
fn the_generators_reach_both_outcomes() {
    for (name, text) in topologies() {
        let t = topology::parse(text, name).unwrap_or_else(|e| panic!("{e}"));
        assert!(t.draft().problems().is_empty());
    }
    for (name, text) in sweeps() {
        load_sweep(name, text).unwrap_or_else(|e| panic!("{}", full_message(&e)));
    }
    let mut runner = proptest::test_runner::TestRunner::new(config(400));
    let strategy = mutant(topologies(), "segments", topology_item().boxed());
    let (mut ok, mut parse, mut invalid) = (0, 0, 0);
    for _ in 0..400 {
        let (_, text) = strategy.new_tree(&mut runner).unwrap().current();
        match topology::parse(&text, "x.toml") {
            Ok(_) => ok += 1,
            Err(TopologyError::Parse { .. }) => parse += 1,
            Err(_) => invalid += 1,
        }
    }
    println!("topology mutants: {ok} valid, {parse} TOML errors, {invalid} invalid");
    assert!(
        ok >= 20 && parse >= 20 && invalid >= 20,
        "{ok} valid, {parse} TOML errors, {invalid} invalid"
    );
    let strategy = mutant(sweeps(), "base", sweep_item().boxed());
    let mut kinds = std::collections::BTreeMap::new();
    for _ in 0..400 {
        let (_, text) = strategy.new_tree(&mut runner).unwrap().current();
        let kind = match load_sweep("outcome.toml", &text) {
            Ok(_) => "loaded",
            Err(SweepError::Parse { .. }) => "TOML error",
            Err(SweepError::Base { .. }) => "bad base",
            Err(SweepError::Key { .. }) => "bad key",
            Err(SweepError::Invalid { .. }) => "invalid sweep",
            Err(SweepError::Read { .. }) => "unreadable",
        };
        *kinds.entry(kind).or_insert(0) += 1;
    }
    println!("sweep mutants: {kinds:?}");
    for kind in [
        "loaded",
        "TOML error",
        "bad base",
        "bad key",
        "invalid sweep",
    ] {
        assert!(kinds.get(kind).is_some_and(|&n| n >= 5), "{kinds:?}");
    }
}
