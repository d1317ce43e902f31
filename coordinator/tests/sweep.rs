//! Parameter sweeps: every row equals the single run of its point (bit for bit), and the
//! onset refinement really brackets the start of oscillation.

use std::path::Path;

use coordinator::analysis::Regime;
use coordinator::run::coupled;
use coordinator::sweep;

fn write(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn single(dir: &Path) {
    let base = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../topologies/single.toml"),
    )
    .unwrap();
    write(dir, "single.toml", &base);
}

#[test]
fn rows_equal_the_single_runs_of_their_points() {
    let tmp = tempfile::tempdir().unwrap();
    single(tmp.path());
    let file = write(
        tmp.path(),
        "s.toml",
        "base = \"single.toml\"\n[[key]]\nname = \"params.zeta\"\nvalues = [2.0, 4.7]\n\
         [[key]]\nname = \"segment.1.v0\"\nvalues = [1.5, 2.0]\n",
    );
    let s = sweep::load(&file).unwrap();
    let rows = s.run(|| {});
    assert_eq!(rows.len(), 4);
    assert_eq!(
        rows[1].values,
        vec![2.0, 2.0],
        "grid order: first key outermost"
    );
    for r in &rows {
        let t = s.topology_at(&r.values).unwrap_or_else(|e| panic!("{e}"));
        let single = coupled::simulate(&t, false);
        assert_eq!(r.metrics, single.metrics(&t), "point {:?}", r.values);
        assert_eq!(r.energy, single.record.energy(), "point {:?}", r.values);
        assert!(r.complete);
    }
    // sweep.csv carries the window's energy after the reason: the row's numbers.
    let records = coordinator::output::read_csv(&sweep::csv(&s, &rows)).unwrap();
    let header: Vec<&str> = records[0].1.iter().collect();
    let column = |name: &str| header.iter().position(|&c| c == name).unwrap();
    let reason = column("reason");
    for (name, k) in [
        ("cost_of_transport", 1),
        ("actuator_work", 2),
        ("positive_actuator_work", 3),
    ] {
        assert_eq!(column(name), reason + k, "{header:?}");
    }
    for (r, (_, rec)) in rows.iter().zip(&records[1..]) {
        let number = |name: &str| rec[column(name)].parse::<f64>().ok();
        let window = r.energy.energy.window.as_ref();
        assert_eq!(number("cost_of_transport"), r.energy.cost_of_transport);
        assert_eq!(number("actuator_work"), window.map(|w| w.actuator_work));
        assert!(
            r.energy.cost_of_transport.is_some_and(|c| c > 0.0),
            "{:?}",
            r.values
        );
    }
    // The paper's point of the grid is the paper's case.
    let paper = coupled::simulate(&s.base, false).metrics(&s.base);
    assert_eq!(rows[3].metrics, paper);
}

#[test]
fn onset_refinement_brackets_the_start_of_oscillation() {
    let tmp = tempfile::tempdir().unwrap();
    single(tmp.path());
    let file = write(
        tmp.path(),
        "onset.toml",
        "base = \"single.toml\"\n[[key]]\nname = \"params.pi_s\"\nfrom = 5e3\nto = 3e4\nsteps = 6\nscale = \"log\"\n\
         [[key]]\nname = \"time.t_end\"\nvalues = [600.0]\n[refine]\ntolerance = 1e-3\n",
    );
    let s = sweep::load(&file).unwrap();
    let rows = s.run(|| {});
    let onset =
        sweep::refine_onset(&s, &rows, s.refine.unwrap()).expect("a transition in the range");
    println!("{onset:?}");
    assert!(
        onset.not_oscillating < onset.oscillating,
        "oscillation starts as pi_s grows"
    );
    assert!((onset.oscillating / onset.not_oscillating - 1.0) <= 1e-3);
    // Asserted from the runs, as long as the refinement made them: just below does not
    // oscillate, just above is a relaxation oscillation.
    let longest = sweep::MAX_EXTENSION;
    let below = s.run_point_longer(&[onset.not_oscillating, 600.0], longest);
    let above = s.run_point_longer(&[onset.oscillating, 600.0], longest);
    assert!(!below.metrics.oscillating, "{below:?}");
    assert_eq!(above.metrics.regime, Some(Regime::Relaxation), "{above:?}");
    // Near the onset the period exceeds this sweep's t_end = 600: only the longer runs
    // could tell, and the refinement made them.
    assert!(onset.extended_runs > 0, "{onset:?}");
    assert!(above.metrics.period.unwrap() > 600.0, "{above:?}");
    // The singular-perturbation onset pi_s pi_v = pi_l / 3 (docs/dynamics.md), from the
    // groups alone: 2e4 / (3 * 0.5).
    let p = segment::model::Params::PAPER_FIG2;
    let closed = p.pi_l / (3.0 * p.pi_v);
    assert!(
        (onset.critical / closed - 1.0).abs() < 1e-3,
        "onset {} against the closed form {closed}",
        onset.critical
    );
    assert!(
        onset.coarse_bracket[0] <= onset.not_oscillating
            && onset.oscillating <= onset.coarse_bracket[1]
    );
}

#[test]
fn bad_sweep_files_are_located_errors() {
    let tmp = tempfile::tempdir().unwrap();
    single(tmp.path());
    for (text, expect) in [
        ("base = \"single.toml\"\n[[key]]\nname = \"params.pi_x\"\nvalues = [1.0]\n", "unknown group"),
        ("base = \"single.toml\"\n[[key]]\nname = \"edge.1.gain\"\nvalues = [1.0]\n", "edge"),
        ("base = \"single.toml\"\n[[key]]\nname = \"params.zeta\"\nfrom = 1.0\nto = 2.0\n", "steps"),
        ("base = \"single.toml\"\n[[key]]\nname = \"params.zeta\"\nfrom = -1.0\nto = 2.0\nsteps = 3\nscale = \"log\"\n", "log range"),
        ("base = \"single.toml\"\nwhat = 1\n[[key]]\nname = \"params.zeta\"\nvalues = [1.0]\n", "unknown field"),
        ("base = \"missing.toml\"\n[[key]]\nname = \"params.zeta\"\nvalues = [1.0]\n", "base topology"),
        ("base = \"single.toml\"\nmode = \"zip\"\n[[key]]\nname = \"params.zeta\"\nvalues = [1.0, 2.0]\n[[key]]\nname = \"params.pi_v\"\nvalues = [1.0]\n", "zip"),
    ] {
        let f = write(tmp.path(), "bad.toml", text);
        let e = sweep::load(&f).expect_err(text);
        let msg = format!("{e}");
        assert!(msg.contains("bad.toml") && msg.contains(expect), "{msg}\n{text}");
    }
}

#[test]
fn every_bundled_sweep_loads() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../sweeps");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            let s = sweep::load(&p).unwrap_or_else(|e| panic!("{e}"));
            assert!(
                s.points().len() >= 10,
                "{}: {} points",
                p.display(),
                s.points().len()
            );
            n += 1;
        }
    }
    assert!(n >= 3, "{n} bundled sweeps");
}

/// sweep.csv is real CSV: a failure reason with a comma, a quote and a line break is
/// quoted on writing and reads back equal (as do the other fields), while ordinary rows
/// stay plain `a,b,c` lines.
#[test]
fn a_reason_with_comma_quote_and_newline_round_trips_through_sweep_csv() {
    let tmp = tempfile::tempdir().unwrap();
    single(tmp.path());
    let file = write(
        tmp.path(),
        "s.toml",
        "base = \"single.toml\"\n[[key]]\nname = \"params.zeta\"\nvalues = [4.7, 12.0]\n\
         [[key]]\nname = \"time.t_end\"\nvalues = [20.0]\n",
    );
    let s = sweep::load(&file).unwrap();
    let mut rows = s.run(|| {});
    assert_eq!(rows.len(), 2);
    let nasty = "the solver failed at t = 3.5, step 1e-12: \"singular\" matrix\nsee segment 1";
    rows[1].status = sweep::Status::Failed;
    rows[1].reason = Some(nasty.to_string());
    let text = sweep::csv(&s, &rows);

    let records = coordinator::output::read_csv(&text).unwrap();
    assert_eq!(records.len(), 3, "header and two rows\n{text}");
    let fields = |k: usize| -> Vec<String> { records[k].1.iter().map(String::from).collect() };
    assert_eq!(fields(0), sweep::csv_header(&s));
    for (k, row) in rows.iter().enumerate() {
        assert_eq!(fields(k + 1), sweep::csv_fields(k, row), "row {k}\n{text}");
    }
    let status = 1 + s.keys.len();
    let reason = status + sweep::CSV_TAIL.iter().position(|&c| c == "reason").unwrap();
    assert_eq!(&records[2].1[status], "failed");
    assert_eq!(&records[2].1[reason], nasty);
    // The header and the ordinary row are plain lines; only the reason is quoted.
    let mut lines = text.lines();
    assert_eq!(lines.next().unwrap(), sweep::csv_header(&s).join(","));
    assert_eq!(
        lines.next().unwrap(),
        sweep::csv_fields(0, &rows[0]).join(",")
    );
    // (Then the empty energy columns: t_end = 20 has no window.)
    assert!(
        text.contains("\"the solver failed at t = 3.5, step 1e-12: \"\"singular\"\" matrix\nsee segment 1\",,,\n"),
        "{text}"
    );
}

/// A point goes through the checked path: one that breaks a rule of a topology (here a
/// point `load` did not check, as refinement midpoints are not) is refused with the
/// rule's message and runs nothing.
#[test]
fn a_point_that_breaks_a_rule_is_refused_with_the_rules_message() {
    let tmp = tempfile::tempdir().unwrap();
    single(tmp.path());
    let file = write(
        tmp.path(),
        "s.toml",
        "base = \"single.toml\"\n[[key]]\nname = \"params.pi_eps\"\nvalues = [4700.0]\n",
    );
    let s = sweep::load(&file).unwrap();
    let err = s.topology_at(&[-1.0]).expect_err("pi_eps must be positive");
    assert_eq!(
        err.messages(),
        vec!["segment 1: pi_eps: must be a positive finite number, found -1".to_string()]
    );
    let row = s.run_point(&[-1.0]);
    assert_eq!(row.status, sweep::Status::Failed);
    assert!(!row.complete);
    assert_eq!(
        row.reason.as_deref(),
        Some("invalid topology: segment 1: pi_eps: must be a positive finite number, found -1")
    );
    let ok = s.topology_at(&[4700.0]).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(ok.params()[0].pi_eps, 4700.0);
}

/// `--shard I/N`: digits only, `0 <= I < N <= 4096`; the shards of one count split the
/// points `0..total` into disjoint sets (`p % N == I`) that together hold every point.
#[test]
fn shards_parse_strictly_and_partition_the_points() {
    for good in ["0/1", "0/4", "3/4", "4095/4096"] {
        let s = sweep::Shard::parse(good).unwrap_or_else(|e| panic!("{good}: {e}"));
        assert_eq!(format!("{}/{}", s.index, s.count), good);
    }
    for bad in [
        "", "1", "/4", "0/", "4/4", "5/4", "0/0", "0/4097", "-1/4", "+1/4", "1/+4", " 1/4", "1/4 ",
        "1/4/5", "a/4", "1.0/4",
    ] {
        assert!(sweep::Shard::parse(bad).is_err(), "{bad:?} accepted");
    }
    for total in [0usize, 1, 7, 10] {
        for count in [1usize, 2, 3, 4, 11] {
            let mut all: Vec<usize> = (0..count)
                .flat_map(|index| {
                    let points = sweep::Shard { index, count }.points(total);
                    assert!(points.iter().all(|p| p % count == index));
                    points
                })
                .collect();
            all.sort_unstable();
            assert_eq!(
                all,
                (0..total).collect::<Vec<_>>(),
                "{total} points / {count}"
            );
        }
    }
}

/// `edges.delay` and `[refine] on = "pattern"` (docs/sweeps.md (e)): the delay at which
/// chain4_direct's direct wave breaks lies between two coarse points, is bracketed to the
/// tolerance, and the runs at the bracket's ends show the two patterns.
#[test]
fn pattern_refinement_brackets_where_a_delay_breaks_the_wave() {
    let tmp = tempfile::tempdir().unwrap();
    let base = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../topologies/chain4_direct.toml"),
    )
    .unwrap();
    write(tmp.path(), "chain4_direct.toml", &base);
    let file = write(
        tmp.path(),
        "delay.toml",
        "base = \"chain4_direct.toml\"\n[[key]]\nname = \"edges.delay\"\nvalues = [0.0, 16.0, 24.0]\n\
         [[key]]\nname = \"time.t_end\"\nvalues = [1200.0]\n[refine]\ntolerance = 1e-2\non = \"pattern\"\n",
    );
    let s = sweep::load(&file).unwrap();
    assert_eq!(s.refine_on, sweep::RefineOn::Pattern);
    let rows = s.run(|| {});
    let patterns: Vec<String> = rows.iter().map(|r| sweep::pattern(&r.metrics)).collect();
    assert_eq!(patterns[..2], ["direct", "direct"], "{patterns:?}");
    assert_ne!(patterns[2], "direct", "{patterns:?}");
    // The delay reaches every edge: the period grows by about four delays.
    let period = |i: usize| rows[i].metrics.period.unwrap();
    assert!((period(1) - period(0) - 4.0 * 16.0).abs() < 0.1 * 64.0);
    let c = sweep::refine_pattern(&s, &rows, 1e-2).expect("a change between 16 and 24");
    println!("{c:?}");
    assert_eq!(c.coarse_bracket, [16.0, 24.0]);
    assert!(
        16.0 < c.before && c.before < c.after && c.after < 24.0,
        "{c:?}"
    );
    assert!(c.after - c.before <= 1e-2 * c.after, "{c:?}");
    assert_eq!(c.pattern_before, "direct");
    assert_ne!(c.pattern_after, "direct");
    let at = |v: f64| sweep::pattern(&s.run_point_longer(&[v, 1200.0], 1.0).metrics);
    assert_eq!(at(c.before), "direct");
    assert_eq!(at(c.after), c.pattern_after);
}
