//! Chains of N segments (docs/model.md section 2) in the coupled solver: the one-segment
//! chain written in other ways, zero-gain edges, the banded factorisation against the dense
//! one, stimuli, and the mirror symmetry.
//!
//! Mirror symmetry: renumbering masses `j -> N - j` and segments `i -> N + 1 - i`,
//! reversing every edge and flipping the sign of every voltage and stimulus maps
//! solutions onto solutions (positions keep their direction, strains flip sign with the
//! voltages, the friction law is untouched). So a chain and its mirror have the same
//! period and crawl speed, and the mirror's down switches are the original's up switches.

use coordinator::analysis::{Direction, Metrics, Regime};
use coordinator::run::coupled::{self, LinearAlgebra};
use coordinator::run::RunResult;
use coordinator::topology::{self, Topology};
use segment::model::{Edge, Signal};

fn parse(text: &str) -> Topology {
    topology::parse(text, "test.toml").unwrap_or_else(|e| panic!("{e}\n{text}"))
}

fn run(t: &Topology) -> (RunResult, Metrics) {
    let r = coupled::simulate(t, false);
    assert!(r.complete(), "{:?}", r.stop);
    let m = r.metrics(t);
    (r, m)
}

fn bundled(name: &str) -> Topology {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../topologies")
        .join(name);
    topology::load(&p).unwrap_or_else(|e| panic!("{e}"))
}

/// A chain of `n` with strain edges `i -> i+1` of gain `gain`, segment 1 started at V = 2.
fn strain_chain(n: usize, gain: f64, t_end: f64, rtol: f64) -> Topology {
    let mut text = format!(
        "name = \"c{n}\"\nsegments = {n}\n[time]\nt_end = {t_end:?}\n[solver]\nrtol = {rtol:e}\natol = {:e}\n\
         [[segment]]\nid = 1\nv0 = 2.0\n",
        rtol * 1e-3
    );
    for i in 1..n {
        text += &format!(
            "[[edge]]\nfrom = {i}\nto = {}\nsignal = \"strain\"\ngain = {gain:?}\n",
            i + 1
        );
    }
    parse(&text)
}

#[test]
fn one_segment_written_through_overrides_is_the_paper_case() {
    let base = bundled("single.toml");
    let overrides = parse(
        "name = \"single\"\nsegments = 1\n[time]\nt_end = 200.0\n[[segment]]\nid = 1\nv0 = 2.0\n\
         zeta = 4.7\npi_f = 2.5\npi_v = 0.5\npi_eps = 4700.0\nnf = 1.5\npi_c = 1e4\npi_l = 2e4\npi_s = 2e4\n",
    );
    assert_eq!(base.params(), overrides.params());
    let (a, ma) = run(&base);
    let (b, mb) = run(&overrides);
    assert_eq!(ma, mb, "identical gait measures");
    assert_eq!(a.state, b.state, "identical final state");
    assert_eq!(a.stats, b.stats);
}

#[test]
fn zero_gain_edges_change_nothing() {
    let plain = strain_chain(4, 0.0, 150.0, 1e-6);
    let no_edges = plain.modify(|d| d.edges.clear()).unwrap();
    let mut all_kinds = plain.draft();
    for (i, signal) in [
        (1, Signal::Voltage),
        (2, Signal::Diffusive),
        (3, Signal::Strain),
    ] {
        all_kinds.edges.push(Edge {
            from: i + 1,
            to: i,
            signal,
            gain: 0.0,
            delay: 0.0,
        });
        all_kinds.edges.push(Edge {
            from: 1,
            to: 4,
            signal,
            gain: 0.0,
            delay: 0.0,
        });
    }
    let all_kinds = all_kinds.check().unwrap();
    let (a, ma) = run(&plain);
    let (b, mb) = run(&no_edges);
    let (c, mc) = run(&all_kinds);
    assert_eq!(a.record.events(), b.record.events());
    assert_eq!(a.record.events(), c.record.events());
    assert_eq!(a.state, b.state);
    assert_eq!(a.state, c.state);
    assert_eq!(ma, mb);
    assert_eq!(ma, mc);
    assert_eq!(a.linear_solver, c.linear_solver);
}

#[test]
fn banded_and_dense_factorisations_agree() {
    let t = strain_chain(8, -5000.0, 150.0, 1e-8);
    let chain = coupled::chain_of(&t);
    let algebra = LinearAlgebra::choose(&chain);
    assert!(
        matches!(algebra, LinearAlgebra::Banded { .. }),
        "{algebra:?}"
    );
    let banded = coupled::simulate_using(&t, algebra, false);
    let dense = coupled::simulate_using(&t, LinearAlgebra::Dense, false);
    let (eb, ed) = (banded.record.events(), dense.record.events());
    assert_eq!(eb.len(), ed.len());
    let worst = eb
        .iter()
        .zip(ed)
        .map(|(a, b)| (a.t - b.t).abs())
        .fold(0.0, f64::max);
    assert!(worst < 1e-6, "switch times differ by {worst:e}");
    println!(
        "banded vs dense: switch times within {worst:e}; {} vs {}",
        banded.linear_solver, dense.linear_solver
    );
}

#[test]
fn a_stimulus_pulse_starts_a_resting_chain() {
    let text = "name = \"rest\"\nsegments = 3\n[time]\nt_end = 200.0\n";
    let (_, rest) = run(&parse(text));
    assert!(
        !rest.oscillating && rest.regime == Some(Regime::Rest),
        "all voltages at 0 and the body at rest is an equilibrium: {rest:?}"
    );
    let kicked =
        format!("{text}[[stimulus]]\nsegment = 2\nstart = 1.0\nend = 1.5\ncurrent = 2000.0\n");
    let (r, m) = run(&parse(&kicked));
    assert!(m.oscillating, "{m:?}");
    let first = r.record.events().first().expect("switches").t;
    assert!(
        first >= 1.0,
        "nothing can switch before the pulse starts (first switch {first})"
    );
}

/// The mirror image of a topology (docs/model.md section 2).
fn mirror(t: &Topology) -> Topology {
    let n = t.segments();
    let m = |i: usize| n + 1 - i;
    let mut out = t.draft();
    out.params = t.params().iter().rev().copied().collect();
    out.v0 = t.v0().iter().rev().map(|v| -v).collect();
    out.edges = t
        .edges()
        .iter()
        .map(|e| Edge {
            from: m(e.from),
            to: m(e.to),
            ..*e
        })
        .collect();
    for s in &mut out.stimuli {
        s.segment = m(s.segment);
        s.current = -s.current;
    }
    out.check().unwrap()
}

#[test]
fn a_chain_and_its_mirror_image_crawl_alike() {
    let original = strain_chain(4, -5000.0, 300.0, 1e-9);
    let image = mirror(&original);
    assert_eq!(image.edges()[0].from, 4);
    let (a, ma) = run(&original);
    let (b, mb) = run(&image);
    let (pa, pb) = (ma.period.unwrap(), mb.period.unwrap());
    let (ca, cb) = (ma.crawl_speed.unwrap(), mb.crawl_speed.unwrap());
    println!("period {pa} vs {pb}; crawl speed {ca} vs {cb}");
    assert!((pa / pb - 1.0).abs() < 1e-6, "periods {pa} vs {pb}");
    assert!((ca / cb - 1.0).abs() < 1e-6, "crawl speeds {ca} vs {cb}");
    let n = original.segments();
    let mut worst = 0.0f64;
    for i in 1..=n {
        let ups: Vec<f64> = a
            .record
            .events()
            .iter()
            .filter(|e| e.segment == i && e.direction == Direction::Up)
            .map(|e| e.t)
            .collect();
        let downs: Vec<f64> = b
            .record
            .events()
            .iter()
            .filter(|e| e.segment == n + 1 - i && e.direction == Direction::Down)
            .map(|e| e.t)
            .collect();
        assert_eq!(ups.len(), downs.len(), "segment {i}");
        for (u, d) in ups.iter().zip(&downs) {
            worst = worst.max((u - d).abs());
        }
    }
    println!("mirror's down switches vs original's up switches: within {worst:e}");
    assert!(worst < 1e-5, "{worst:e}");
}

/// The bundled chains show the patterns their comments and the README claim.
#[test]
fn bundled_chains_show_their_patterns() {
    for n in [4, 8] {
        for (kind, sign) in [("retrograde", -1.0), ("direct", 1.0)] {
            let name = format!("chain{n}_{kind}.toml");
            let (_, m) = run(&bundled(&name));
            assert_eq!(m.locked, Some(true), "{name}: {m:?}");
            assert!(m.crawl_speed.unwrap() > 0.0, "{name}: must crawl forward");
            let w = m.wave_speed.unwrap();
            assert!(w * sign > 0.0, "{name}: wave speed {w}");
            for lag in &m.phase_lags {
                let lag = lag.unwrap();
                assert!(
                    lag * sign > 0.1 && lag.abs() < 0.4,
                    "{name}: lags {:?}",
                    m.phase_lags
                );
            }
        }
        let name = format!("chain{n}_antiphase.toml");
        let (_, m) = run(&bundled(&name));
        assert_eq!(m.locked, Some(true), "{name}");
        for lag in &m.phase_lags {
            assert!(lag.unwrap().abs() > 0.45, "{name}: lags {:?}", m.phase_lags);
        }
    }
}

#[test]
fn a_chain_of_eight_converges_under_tolerance_refinement() {
    let coarse = bundled("chain8_direct.toml");
    let fine = coarse
        .modify(|d| {
            d.solver.rtol = 1e-9;
            d.solver.atol = 1e-12;
        })
        .unwrap();
    let (_, a) = run(&coarse);
    let (_, b) = run(&fine);
    let (pa, pb) = (a.period.unwrap(), b.period.unwrap());
    assert!((pa / pb - 1.0).abs() < 1e-5, "period {pa} vs {pb}");
    let mut worst = 0.0f64;
    for (x, y) in a.phase_lags.iter().zip(&b.phase_lags) {
        worst = worst.max((x.unwrap() - y.unwrap()).abs());
    }
    println!(
        "period {pa} vs {pb} ({:e} rel); lags within {worst:e}",
        (pa / pb - 1.0).abs()
    );
    assert!(
        worst < 1e-5,
        "lags {:?} vs {:?}",
        a.phase_lags,
        b.phase_lags
    );
}
