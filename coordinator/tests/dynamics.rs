//! The dynamics toolkit against independent methods: the continuation's Hopf points
//! against the closed-form onset (the singular-perturbation condition pi_s pi_v = pi_l / 3
//! and the exact Routh-Hurwitz Hopf gain), the shooting method's periods against long
//! direct simulations, the Floquet multiplier of the phase direction against 1, the end
//! of the periodic branch against the closed-form onset, and the regime classification
//! of runs on both sides of the onset.

use coordinator::analysis::Regime;
use coordinator::dynamics::driver::{self, Branch, Continuation, Settings};
use coordinator::dynamics::orbits::Tolerance;
use coordinator::dynamics::Family;
use coordinator::run::coupled;
use coordinator::topology::{self, Topology};
use segment::model::Params;

fn single(t_end: f64, extra: &str) -> Topology {
    let text = format!(
        "name = \"single\"\nsegments = 1\n[time]\nt_end = {t_end:?}\nsample_every = 1.0\n\
         [params]\n{extra}\n[[segment]]\nid = 1\nv0 = 2.0\n[solver]\nrtol = 1e-8\natol = 1e-11\n"
    );
    topology::parse(&text, "single.toml").unwrap_or_else(|e| panic!("{e}"))
}

fn settings(from: f64, to: f64, equilibria: bool, orbits: bool, rtol: f64) -> Settings {
    Settings {
        from,
        to,
        max_points: 400,
        equilibria,
        orbits,
        tol: Tolerance {
            rtol,
            atol: 1e-5 * rtol,
        },
        settle: 20_000.0,
    }
}

fn hopf_values(c: &Continuation) -> Vec<f64> {
    c.bifurcations
        .iter()
        .filter(|b| b.kind == "hopf")
        .map(|b| b.value)
        .collect()
}

/// In each of pi_s, pi_v and pi_l the equilibria of the outer branches lose stability in
/// a Hopf bifurcation where the closed forms say: to 1e-3 of the singular-limit onset
/// `pi_s pi_v = pi_l / 3`, and to 1e-7 of the exact Hopf gain, which comes from the
/// Routh-Hurwitz condition while the continuation counts numerical eigenvalues.
#[test]
fn hopf_points_of_the_equilibria_are_where_the_closed_forms_say() {
    let p = Params::PAPER_FIG2;
    let hopf = p.hopf_gain().expect("a Hopf gain for the paper's groups");
    let cases = [
        (
            "params.pi_s",
            2.0e4,
            1.0e4,
            p.pi_l / (3.0 * p.pi_v),
            hopf / p.pi_v,
        ),
        (
            "params.pi_v",
            0.5,
            0.2,
            p.pi_l / (3.0 * p.pi_s),
            hopf / p.pi_s,
        ),
        ("params.pi_l", 2.0e4, 3.5e4, 3.0 * p.pi_s * p.pi_v, f64::NAN),
    ];
    for (key, from, to, singular, exact) in cases {
        let family = Family::new(single(10.0, ""), key).unwrap();
        let c = driver::run(&family, &settings(from, to, true, false, 1e-7));
        let found = hopf_values(&c);
        assert!(
            !found.is_empty(),
            "{key}: no Hopf point: {:?}",
            c.bifurcations
        );
        for h in &found {
            assert!(
                (h / singular - 1.0).abs() < 1e-3,
                "{key}: Hopf at {h}, closed form {singular}"
            );
            if exact.is_finite() {
                assert!(
                    (h / exact - 1.0).abs() < 1e-7,
                    "{key}: Hopf at {h}, exact {exact}"
                );
            }
        }
        // Supercritical or subcritical: the first Lyapunov coefficient decides, and both
        // symmetric equilibria agree.
        let l1: Vec<f64> = c
            .bifurcations
            .iter()
            .filter(|b| b.kind == "hopf")
            .map(|b| b.evidence["first_lyapunov_coefficient"].as_f64().unwrap())
            .collect();
        assert!(
            l1.windows(2).all(|w| (w[0] / w[1] - 1.0).abs() < 1e-4),
            "{key}: {l1:?}"
        );
    }
}

/// The exact Hopf gain in pi_l (the closed form solved for pi_l by bisection on the
/// quadratic's root) lies where the continuation in pi_l finds it.
#[test]
fn the_hopf_gain_in_pi_l_matches_the_continuation() {
    let family = Family::new(single(10.0, ""), "params.pi_l").unwrap();
    let c = driver::run(&family, &settings(2.0e4, 3.5e4, true, false, 1e-7));
    let h = hopf_values(&c)[0];
    let mut p = Params::PAPER_FIG2;
    p.pi_l = h;
    let gain = p.hopf_gain().unwrap();
    assert!(
        (gain / (p.pi_s * p.pi_v) - 1.0).abs() < 1e-7,
        "{gain} at pi_l = {h}"
    );
}

fn periodic(c: &Continuation) -> &coordinator::dynamics::orbits::OrbitBranch {
    c.branches
        .iter()
        .find_map(|b| match b {
            Branch::Periodic(o) => Some(o),
            Branch::Equilibrium(_) => None,
        })
        .expect("a periodic branch")
}

/// The shooting method's period of the paper's orbit equals the period a long direct
/// simulation measures from its switch times (an independent computation: the coupled
/// solver, event location, the gait window), and the phase direction's Floquet multiplier
/// is 1 to 1e-6.
#[test]
fn shooting_periods_match_direct_simulation_and_the_phase_multiplier_is_one() {
    let family = Family::new(single(10.0, ""), "params.pi_s").unwrap();
    let c = driver::run(&family, &settings(2.0e4, 1.9e4, false, true, 1e-9));
    let branch = periodic(&c);
    assert!(branch.points.len() >= 3, "{}", branch.end);
    for o in [&branch.points[0], branch.points.last().unwrap()] {
        let mu = o.trivial_multiplier;
        assert!(
            (mu[0] - 1.0).abs() < 1e-6 && mu[1] == 0.0,
            "{mu:?} at {}",
            o.value
        );
        assert!(
            o.stable,
            "the crawling orbit is stable: {:?}",
            o.multipliers
        );
        let t = single(60.0 * o.period, &format!("pi_s = {:?}", o.value));
        let r = coupled::simulate(&t, false);
        let m = r.metrics(&t);
        let direct = m.period.expect("a period");
        assert!(
            (direct / o.period - 1.0).abs() < 1e-6,
            "pi_s = {}: shooting {} vs direct {direct}",
            o.value,
            o.period
        );
        let speed = m.crawl_speed.unwrap();
        assert!(
            (speed / o.crawl_speed - 1.0).abs() < 1e-4,
            "{speed} vs {}",
            o.crawl_speed
        );
    }
}

/// Followed down in pi_s, the relaxation orbit persists to within 1e-3 of the
/// singular-limit onset and ends there (the canard explosion next to the Hopf point),
/// with its period still finite.
#[test]
fn the_periodic_branch_ends_at_the_closed_form_onset() {
    let family = Family::new(single(10.0, ""), "params.pi_s").unwrap();
    let c = driver::run(&family, &settings(2.0e4, 1.3e4, false, true, 1e-7));
    let branch = periodic(&c);
    let last = branch.points.last().unwrap();
    let p = Params::PAPER_FIG2;
    let closed = p.pi_l / (3.0 * p.pi_v);
    assert!(branch.end.starts_with("cannot continue"), "{}", branch.end);
    assert!(
        (last.value / closed - 1.0).abs() < 1e-3,
        "the branch ends at {} (closed form {closed})",
        last.value
    );
    assert!(branch.points.iter().all(|o| o.stable));
    let end = c
        .bifurcations
        .iter()
        .find(|b| b.kind == "branch_end")
        .unwrap();
    assert!(end.evidence["period"].as_f64().unwrap() < 2000.0);
}

/// Runs either side of the onset are classified by what they settle into, whatever the
/// run length: rest below it, relaxation above it (with a long run for the long period),
/// a small oscillation without bistability (pi_l = 0), transient when the run is too
/// short to tell.
#[test]
fn runs_are_classified_by_their_regime() {
    let cases = [
        (8000.0, "pi_s = 13300.0", Regime::Rest),
        (8000.0, "pi_s = 13400.0", Regime::Relaxation),
        (200.0, "", Regime::Relaxation),
        (200.0, "pi_l = 0.0", Regime::SmallOscillation),
        (300.0, "pi_s = 13400.0", Regime::Transient),
    ];
    for (t_end, extra, want) in cases {
        let t = single(t_end, extra);
        let r = coupled::simulate(&t, false);
        let m = r.metrics(&t);
        assert_eq!(m.regime, Some(want), "{extra} t_end {t_end}: {m:?}");
        assert_eq!(m.oscillating, want == Regime::Relaxation);
    }
}

/// The phase response of the paper's orbit: the adjoint (from the exact tangents of the
/// shooting integration) against direct kicks of V_1 and S_1, within 1e-3 of the curve's
/// largest value; the adjoint's normalisation `Z . f = 1` holds along the backward sweep
/// without drift; and the orbit's symmetry `(V, s, v_s) -> (-V, -s, -v_s)` a half-period
/// later shows in the curve: `Z(t + T/2) = -Z(t)` in both components.
#[test]
fn the_adjoint_phase_response_matches_direct_kicks_and_the_orbit_symmetry() {
    use coordinator::dynamics::{orbits, phase};
    let family = Family::new(single(10.0, ""), "edges.scale").unwrap();
    let tol = Tolerance {
        rtol: 1e-9,
        atol: 1e-14,
    };
    let (z0, period) = orbits::orbit_at(&family, 1.0, 20_000.0, tol).unwrap();
    let sys = family.system_at(1.0).unwrap();
    let samples = 40;
    let p = phase::prc(&sys, &z0, period, tol, samples, 4, 1e-4).unwrap();
    assert!(p.normalization_drift < 1e-6, "{}", p.normalization_drift);
    for (index, direct) in [
        (
            p.voltage_index,
            (|q: &phase::PrcPoint| q.direct_voltage) as fn(&phase::PrcPoint) -> Option<f64>,
        ),
        (p.strain_index, |q: &phase::PrcPoint| q.direct_strain),
    ] {
        let scale = p
            .points
            .iter()
            .map(|q| q.adjoint[index].abs())
            .fold(0.0, f64::max);
        let mut measured = 0;
        for q in &p.points {
            if let Some(d) = direct(q) {
                measured += 1;
                let a = q.adjoint[index];
                assert!(
                    (d - a).abs() < 1e-3 * scale,
                    "phase {}: direct {d}, adjoint {a}",
                    q.phase
                );
            }
        }
        assert_eq!(measured, samples / 4);
        // Half a period later: the mirror image. Samples lie on step boundaries, so
        // compare points whose phases differ by 1/2 to within the local step.
        let mut pairs = 0;
        for j in 0..samples / 2 {
            let (a, b) = (&p.points[j], &p.points[j + samples / 2]);
            if (b.phase - a.phase - 0.5).abs() < 1e-4 {
                pairs += 1;
                let (za, zb) = (a.adjoint[index], b.adjoint[index]);
                assert!(
                    (za + zb).abs() < 2e-3 * scale,
                    "phase {}: {za} vs {zb}",
                    a.phase
                );
            }
        }
        assert!(pairs >= samples / 4, "only {pairs} mirrored pairs compared");
    }
}

/// The resonance sweep's finding (docs/sweeps.md (d)), from independent runs: with the
/// electrical groups scaled together by lambda, the crawl speed rises with lambda (no
/// maximum at matched time scales) while the stride is largest where the circuit's time
/// scale 1 / (lambda pi_l) is near the body's (lambda = 1e-5).
#[test]
fn a_faster_circuit_crawls_faster_but_matched_time_scales_stride_further() {
    let mut seen: Vec<(f64, f64, f64)> = Vec::new();
    for lambda in [1e-5, 1e-4, 1e-2, 1.0] {
        let extra = format!(
            "pi_c = {:?}\npi_l = {:?}\npi_s = {:?}",
            1e4 * lambda,
            2e4 * lambda,
            2e4 * lambda
        );
        let t = single(4000.0, &extra);
        let r = coupled::simulate(&t, false);
        let m = r.metrics(&t);
        assert_eq!(m.regime, Some(Regime::Relaxation), "lambda {lambda}");
        seen.push((lambda, m.crawl_speed.unwrap(), m.stride.unwrap()));
    }
    assert!(
        seen.windows(2).all(|w| w[1].1 > w[0].1),
        "speed rises: {seen:?}"
    );
    assert!(
        seen.iter().all(|s| s.2 <= seen[0].2),
        "stride largest at 1e-5: {seen:?}"
    );
    assert!(seen[0].2 > 1.2 * seen[3].2, "{seen:?}");
}

/// chain4_direct with its own gain set to `pi_s`, with its edges or without them: the
/// topologies the wave-birth analysis of docs/dynamics.md continues.
fn chain4_direct_at(pi_s: f64, edges: bool) -> Topology {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../topologies/chain4_direct.toml"
    ))
    .unwrap();
    let text = if edges {
        text
    } else {
        text.split("[[edge]]").next().unwrap().to_string()
    };
    let text = text.replacen(
        "segments = 4",
        &format!("segments = 4\n[params]\npi_s = {pi_s:?}"),
        1,
    );
    let t = topology::parse(&text, "chain4.toml").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(t.edges().is_empty(), !edges);
    t
}

/// The Hopf points where a stable rest state of the chain loses stability (the first
/// unstable eigenvalues appear), with their evidence.
fn first_losses(c: &Continuation) -> Vec<(f64, serde_json::Value)> {
    c.bifurcations
        .iter()
        .filter(|b| b.kind == "hopf" && b.evidence["unstable_before"] == 0)
        .map(|b| (b.value, b.evidence.clone()))
        .collect()
}

/// Which gain starts the chain's oscillation, checked against closed forms (docs/dynamics.md,
/// "Which gain starts the wave"):
/// - Without edges, the uniform rest states of the mechanically coupled chain (every
///   segment at the single segment's outer equilibrium: the springs balance, so each
///   segment sees the single segment's force balance) lose stability in own gain pi_s at
///   the single segment's singular onset pi_s pi_v = pi_l / 3 (to 1e-6), subcritically.
/// - With chain4_direct's edges at own gain 8000 (below that onset), the edges' scale
///   destabilises both rest states in a Hopf whose mode is the tail segment alone, and
///   there the tail's voltage sits at the fold of its cubic, V_fold = sqrt(pi_l / (3 pi_c))
///   (to 1e-3), as the single segment's does at its onset: the tail is pushed to its
///   fold by its head neighbour's strain, a singular Hopf of one segment.
///
/// The eigenvectors are checked as eigenvectors (residual), not against earlier output.
#[test]
fn the_chains_oscillation_starts_where_a_segment_reaches_its_fold() {
    let p = Params::PAPER_FIG2;
    let onset = p.pi_l / (3.0 * p.pi_v);
    let c = driver::run(
        &Family::new(chain4_direct_at(8000.0, false), "params.pi_s").unwrap(),
        &settings(8000.0, 20000.0, true, false, 1e-8),
    );
    let lost = first_losses(&c);
    assert!(!lost.is_empty(), "{:?}", c.bifurcations);
    for (value, e) in &lost {
        assert!(((value - onset) / onset).abs() < 1e-6, "{value} vs {onset}");
        assert!(
            e["first_lyapunov_coefficient"].as_f64().unwrap() > 0.0,
            "{e}"
        );
        assert!(e["mode"]["residual"].as_f64().unwrap() < 1e-8, "{e}");
    }
    let c = driver::run(
        &Family::new(chain4_direct_at(8000.0, true), "edges.scale").unwrap(),
        &settings(0.0, 1.0, true, false, 1e-8),
    );
    let lost = first_losses(&c);
    assert_eq!(
        lost.len(),
        2,
        "both uniform rest states: {:?}",
        c.bifurcations
    );
    let v_fold = (p.pi_l / (3.0 * p.pi_c)).sqrt();
    for (value, e) in &lost {
        assert!(*value > 0.0 && *value < 1.0, "{value}");
        assert_eq!(e["mode"]["pattern"], "localized", "{e}");
        assert_eq!(e["mode"]["active"], serde_json::json!([1]), "{e}");
        assert!(e["mode"]["residual"].as_f64().unwrap() < 1e-8, "{e}");
        // The state is (S_1..S_4, velocities, V_1..V_4): the tail's voltage at its fold,
        // the others beyond theirs.
        let z: Vec<f64> = e["state"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        let volts = &z[z.len() - 4..];
        assert!(
            (volts[0].abs() - v_fold).abs() < 1e-3 * v_fold,
            "{volts:?} vs {v_fold}"
        );
        assert!(
            volts[1..].iter().all(|v| v.abs() > 1.1 * v_fold),
            "{volts:?}"
        );
    }
}
