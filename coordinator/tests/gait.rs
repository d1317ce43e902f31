//! The paper's single segment (Fig. 2 case) against its closed forms and its symmetry,
//! and the coupled solver against itself under tolerance refinement.
//!
//! Singular perturbation (docs/model.md section 1) predicts that on the limit cycle the
//! voltage lands at `V_switch+ = 2 sqrt(pi_l / (3 pi_c))` after each jump and the strain
//! peaks at `s_switch = 2 pi_l^(3/2) / (3 sqrt(3) pi_c^(1/2) pi_s)` where the voltage
//! leaves the fold. The orbit is symmetric under
//! `(V, v_com, s, v_s) -> (-V, v_com, -s, -v_s)`, so the up->down and down->up
//! half-periods are equal.

use coordinator::analysis::{Direction, Metrics};
use coordinator::run::{coupled, RunResult};
use coordinator::topology::{self, Topology};

fn paper(t_end: f64, rtol: f64, atol: f64) -> Topology {
    let text = format!(
        "name = \"paper\"\nsegments = 1\n[time]\nt_end = {t_end:?}\nh = 0.01\nsample_every = 0.05\n\
         [[segment]]\nid = 1\nv0 = 2.0\n[solver]\nrtol = {rtol:e}\natol = {atol:e}\n"
    );
    topology::parse(&text, "paper.toml").expect("the paper case parses")
}

fn run(t_end: f64, rtol: f64, atol: f64) -> (RunResult, Metrics) {
    let topo = paper(t_end, rtol, atol);
    let r = coupled::simulate(&topo, false);
    assert!(r.complete(), "run failed: {:?}", r.stop);
    let m = r.metrics(&topo);
    (r, m)
}

#[test]
fn limit_cycle_amplitudes_match_the_closed_forms() {
    let (_, m) = run(200.0, 1e-6, 1e-9);
    let p = segment::model::Params::PAPER_FIG2;
    assert!(m.oscillating, "the paper case must oscillate: {m:?}");
    let (v, s) = (m.max_abs_voltage.unwrap(), m.max_abs_strain.unwrap());
    println!(
        "max |V| = {v} (closed form {}), max |S| = {s} (closed form {})",
        p.v_landing(),
        p.s_switch().unwrap()
    );
    assert!(
        (v / p.v_landing() - 1.0).abs() < 1e-3,
        "max |V| = {v}, V_switch+ = {}",
        p.v_landing()
    );
    assert!(
        (s / p.s_switch().unwrap() - 1.0).abs() < 1e-3,
        "max |S| = {s}, s_switch = {}",
        p.s_switch().unwrap()
    );
}

#[test]
fn half_periods_are_equal_by_symmetry() {
    let (r, m) = run(200.0, 1e-6, 1e-9);
    let [t0, t1] = m.window.expect("a window");
    let ev: Vec<_> = r
        .record
        .events()
        .iter()
        .filter(|e| e.segment == 1 && e.t >= t0 - 1e-9 && e.t <= t1 + 1e-9)
        .collect();
    assert!(
        ev.len() >= 5,
        "need several switches in the window, got {}",
        ev.len()
    );
    let (mut up_down, mut down_up) = (Vec::new(), Vec::new());
    for w in ev.windows(2) {
        assert_ne!(w[0].direction, w[1].direction, "switches must alternate");
        let dt = w[1].t - w[0].t;
        match w[0].direction {
            Direction::Up => up_down.push(dt),
            Direction::Down => down_up.push(dt),
        }
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (a, b) = (mean(&up_down), mean(&down_up));
    println!(
        "up->down {a}, down->up {b}, relative difference {:e}",
        (a / b - 1.0).abs()
    );
    assert!((a / b - 1.0).abs() < 1e-6, "half-periods {a} vs {b}");
}

#[test]
fn refining_the_tolerance_converges() {
    let (coarse, mc) = run(200.0, 1e-6, 1e-9);
    let (fine, mf) = run(200.0, 1e-11, 1e-14);
    // Switch times.
    let (ec, ef) = (coarse.record.events(), fine.record.events());
    assert_eq!(ec.len(), ef.len(), "same number of switches");
    let worst_switch = ec
        .iter()
        .zip(ef)
        .map(|(a, b)| {
            assert_eq!((a.segment, a.direction), (b.segment, b.direction));
            (a.t - b.t).abs()
        })
        .fold(0.0, f64::max);
    // Period.
    let (pc, pf) = (mc.period.unwrap(), mf.period.unwrap());
    // State at t = 100.
    let (c100, _) = run(100.0, 1e-6, 1e-9);
    let (f100, _) = run(100.0, 1e-11, 1e-14);
    let worst_state = c100
        .state
        .iter()
        .zip(&f100.state)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    println!(
        "switch times {worst_switch:e}, period {pc} vs {pf} ({:e} rel), state at t = 100 {worst_state:e}",
        (pc / pf - 1.0).abs()
    );
    assert!(
        worst_switch <= 1e-5,
        "switch times differ by {worst_switch:e}"
    );
    assert!((pc / pf - 1.0).abs() <= 1e-6, "periods {pc} vs {pf}");
    assert!(
        worst_state <= 1e-6,
        "state at t = 100 differs by {worst_state:e}"
    );
}

#[test]
fn cost_of_the_paper_case_stays_within_budget() {
    // A deterministic counter, not a timing: RODAS4 at rtol 1e-6 needs about 1900 steps for
    // t in [0, 100]; a change that makes the controller much worse fails here.
    let (r, _) = run(100.0, 1e-6, 1e-9);
    let s = r.stats;
    println!("{s:?}");
    assert!(s.steps <= 2_200, "{} steps", s.steps);
    assert!(
        s.rejected * 10 <= s.steps,
        "{} rejected of {}",
        s.rejected,
        s.steps
    );
    assert_eq!(s.jacobian_evals, s.steps, "one Jacobian per accepted step");
    assert_eq!(
        s.rhs_evals,
        6 * s.steps + 5 * s.rejected,
        "6 rhs per step, 5 per retry"
    );
}
