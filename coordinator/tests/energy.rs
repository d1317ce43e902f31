//! The energy measures (docs/model.md section 5) against computations independent of the
//! program's quadrature: the balance of work, dissipation and stored energy (which must
//! converge with the solver tolerance), a trapezoid rule on fine trajectory samples, the
//! closed form of a constant actuator force charging the spring, and the co-simulation
//! schemes against the coupled solver.

use coordinator::energy::{EnergyMeasures, Ledger};
use coordinator::run::{coupled, lockstep, RunResult};
use coordinator::topology::{self, CosimScheme, Topology};
use segment::model::Layout;

fn bundled(name: &str) -> Topology {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../topologies")
        .join(name);
    topology::load(&p).unwrap_or_else(|e| panic!("{e}"))
}

/// Kinetic plus spring energy of the interleaved state `y` of `n` segments, written out
/// here: `sum_j v_j^2 / 2 + sum_i (x_i - x_(i-1))^2 / 4` (every mass is 1; the spring
/// pulls each of its masses with `S_i / 2`).
fn stored(n: usize, y: &[f64]) -> f64 {
    let l = Layout { segments: n };
    let mut e = 0.0;
    for j in 0..=n {
        e += 0.5 * y[l.v(j)].powi(2);
    }
    for i in 1..=n {
        e += 0.25 * (y[l.x(i)] - y[l.x(i - 1)]).powi(2);
    }
    e
}

/// Work in minus dissipated minus the change of stored energy, relative to the work, from
/// the ledger's own terms.
fn imbalance(l: &Ledger) -> f64 {
    let dissipated = l.damper_dissipation + l.friction_dissipation;
    (l.actuator_work - dissipated - (l.stored_end - l.stored_start)) / l.actuator_work
}

fn rel(a: f64, b: f64) -> f64 {
    (a / b - 1.0).abs()
}

fn energy_of(r: &RunResult) -> EnergyMeasures {
    assert!(r.complete(), "{:?}", r.stop);
    r.record.energy()
}

/// (a) Work in = dissipated + change of stored energy, for the paper's segment and the
/// 4-chain, coupled: relative imbalance below 1e-6 at rtol 1e-6 and below 1e-9 at rtol
/// 1e-9, falling at least tenfold between them; the stored energy at the end is the end
/// state's.
#[test]
fn the_energy_balances_to_the_solver_tolerance() {
    for (name, t_end) in [("single.toml", 200.0), ("chain4_direct.toml", 200.0)] {
        let mut worst = Vec::new();
        for (rtol, atol, bound) in [(1e-6, 1e-9, 1e-6), (1e-9, 1e-12, 1e-9)] {
            let t = bundled(name)
                .modify(|d| {
                    d.time.t_end = t_end;
                    d.solver.rtol = rtol;
                    d.solver.atol = atol;
                })
                .unwrap();
            let r = coupled::simulate(&t, false);
            let e = energy_of(&r);
            let (run, window) = (&e.energy.run, e.energy.window.as_ref().unwrap());
            assert_eq!(run.span, [0.0, t_end]);
            assert_eq!(run.stored_start, 0.0, "the chain starts at rest");
            let end = stored(t.segments(), &r.state);
            assert!(
                rel(run.stored_end, end) < 1e-12,
                "{} vs {end}",
                run.stored_end
            );
            assert!(run.damper_dissipation > 0.0 && run.friction_dissipation > 0.0);
            assert!(run.positive_actuator_work >= run.actuator_work);
            let total: f64 = run.per_segment.iter().map(|s| s.actuator_work).sum();
            assert!(rel(total, run.actuator_work) < 1e-12);
            let (ri, wi) = (imbalance(run), imbalance(window));
            println!(
                "{name} rtol {rtol:e}: work {} (window {}), relative imbalance run {ri:.3e}, window {wi:.3e}",
                run.actuator_work, window.actuator_work
            );
            assert!(ri.abs() < bound && wi.abs() < bound, "{ri:e} {wi:e}");
            assert!(
                (run.balance_residual / run.actuator_work - ri).abs() < 1e-14,
                "the reported residual is the imbalance"
            );
            worst.push(ri.abs().max(wi.abs()));
        }
        assert!(worst[1] < worst[0] / 10.0, "{name}: {worst:?}");
    }
}

/// The trapezoid rule over trajectory samples every 0.001 of the power terms written out
/// here (actuator `pi_v V_i (v_i - v_(i-1))`, damper `zeta_i (v_i - v_(i-1))^2`, friction
/// `pi_f sigma(v_j) v_j` with the paper's `sigma`): the run's integrals `[actuator, positive,
/// damper, friction]`.
fn trapezoid(t: &Topology, r: &RunResult) -> [f64; 4] {
    let n = t.segments();
    let p = t.params();
    let power = |row: &[f64]| -> [f64; 4] {
        let (v, volt) = (&row[2 + n..3 + 2 * n], &row[3 + 2 * n..]);
        let mut out = [0.0; 4];
        for i in 1..=n {
            let q = &p[i - 1];
            let w = v[i] - v[i - 1];
            let act = q.pi_v * volt[i - 1] * w;
            out[0] += act;
            out[1] += act.max(0.0);
            out[2] += q.zeta * w * w;
        }
        for (j, &u) in v.iter().enumerate() {
            let q = &p[j.max(1) - 1];
            let sigma = ((q.pi_eps * u + q.nf).tanh() - q.nf.tanh()) / (1.0 + q.nf.tanh());
            out[3] += q.pi_f * sigma * u;
        }
        out
    };
    let rows: Vec<&[f64]> = r.record.rows().chunks(r.record.columns()).collect();
    let mut total = [0.0; 4];
    for pair in rows.windows(2) {
        let (a, b) = (power(pair[0]), power(pair[1]));
        let dt = pair[1][0] - pair[0][0];
        for k in 0..4 {
            total[k] += 0.5 * dt * (a[k] + b[k]);
        }
    }
    total
}

/// (b) The quadrature on the dense output agrees with a trapezoid rule on fine samples
/// (its own error is about 1e-6 here).
#[test]
fn the_integrals_agree_with_a_trapezoid_rule_on_fine_samples() {
    for (name, t_end) in [("single.toml", 200.0), ("chain4_direct.toml", 100.0)] {
        let t = bundled(name)
            .modify(|d| {
                d.time.t_end = t_end;
                d.time.sample_every = 1e-3;
            })
            .unwrap();
        let r = coupled::simulate(&t, true);
        let run = energy_of(&r).energy.run;
        let ours = [
            run.actuator_work,
            run.positive_actuator_work,
            run.damper_dissipation,
            run.friction_dissipation,
        ];
        let theirs = trapezoid(&t, &r);
        for (k, what) in ["actuator", "positive", "damper", "friction"]
            .iter()
            .enumerate()
        {
            println!(
                "{name} {what}: quadrature {} trapezoid {} ({:.2e})",
                ours[k],
                theirs[k],
                rel(theirs[k], ours[k])
            );
            assert!(rel(theirs[k], ours[k]) < 1e-5, "{name} {what}");
        }
    }
}

/// The paper's segment with the voltage held at 1 (`pi_s = 0`, `pi_l = pi_c`, `V(0) = 1`:
/// `V' = 0`) and the friction `pi_f` and damping `zeta` given: a constant actuator force
/// `pi_v` on both masses.
fn held_voltage(pi_f: f64, zeta: f64, scheme: CosimScheme) -> Topology {
    bundled("single.toml")
        .modify(|d| {
            let p = &mut d.params[0];
            p.pi_s = 0.0;
            p.pi_l = p.pi_c;
            p.pi_f = pi_f;
            p.zeta = zeta;
            d.v0 = vec![1.0];
            d.time.t_end = 100.0;
            d.time.scheme = scheme;
        })
        .unwrap()
}

/// (b) Closed forms. A constant force does work `pi_v S(t)` whatever the path. Without
/// friction the strain obeys `S'' + 2 zeta S' + S = 2 pi_v`: it settles at `S = 2 pi_v`
/// with work `2 pi_v^2`, of which `pi_v^2` is stored in the spring and `pi_v^2` dissipated
/// by the damper (whatever zeta); underdamped (`zeta < 1`) it overshoots, and the positive
/// work is `pi_v` times the sum of the rises of `S`, `2 pi_v^2 / (1 - q)` with
/// `q = exp(-zeta pi / sqrt(1 - zeta^2))`. Coupled and both co-simulation schemes.
#[test]
fn a_constant_force_charging_the_spring_has_the_closed_form() {
    for scheme in [CosimScheme::Jacobi, CosimScheme::Overlap] {
        let t = held_voltage(0.0, 0.5, scheme);
        let pv = t.params()[0].pi_v;
        let q = (-0.5 * std::f64::consts::PI / (1.0f64 - 0.25).sqrt()).exp();
        for r in [coupled::simulate(&t, false), lockstep::simulate(&t, false)] {
            assert_eq!(r.state[4], 1.0, "V stays at 1 exactly ({:?})", r.runner);
            let e = energy_of(&r);
            let run = &e.energy.run;
            println!("{:?} {scheme:?}: {run:?}", r.runner);
            assert!(rel(run.actuator_work, 2.0 * pv * pv) < 1e-6, "{run:?}");
            assert!(rel(run.damper_dissipation, pv * pv) < 1e-6, "{run:?}");
            assert!(rel(run.stored_end, pv * pv) < 1e-9, "{run:?}");
            assert_eq!(run.friction_dissipation, 0.0);
            let positive = 2.0 * pv * pv / (1.0 - q);
            assert!(rel(run.positive_actuator_work, positive) < 1e-5, "{run:?}");
            // No gait, no window: no cost of transport.
            assert!(e.energy.window.is_none() && e.cost_of_transport.is_none());
        }
        // With the paper's friction the masses creep and come nearly to rest before
        // S = 2 pi_v; the work is still the force times the stretch.
        let t = held_voltage(2.5, 4.7, scheme);
        for r in [coupled::simulate(&t, false), lockstep::simulate(&t, false)] {
            let run = energy_of(&r).energy.run;
            let stretch = r.state[2] - r.state[0];
            assert!(rel(run.actuator_work, pv * stretch) < 1e-6, "{run:?}");
            assert!(run.friction_dissipation > 0.0 && imbalance(&run).abs() < 1e-6);
        }
    }
}

/// (c) The co-simulation schemes account energy as the coupled solver does, to their
/// accuracy: over the window of the 4-chain, work, dissipation and cost of transport within
/// 2e-3 (Jacobi, h = 0.01, whose crawl speed is off by about 7e-4) and 2e-5 (overlap,
/// off by about 3e-7) of the coupled run's; their own balance within 1e-3 and 1e-5 of the
/// work (a segment of the Jacobi scheme forms its strain rate with the held tail velocity).
#[test]
fn the_co_simulation_schemes_account_energy_as_the_coupled_solver_does() {
    let base = bundled("chain4_direct.toml")
        .modify(|d| d.time.t_end = 200.0)
        .unwrap();
    let c = energy_of(&coupled::simulate(&base, false));
    let cw = c.energy.window.as_ref().unwrap();
    for (scheme, bound, balance) in [
        (CosimScheme::Jacobi, 2e-3, 1e-3),
        (CosimScheme::Overlap, 2e-5, 1e-5),
    ] {
        let t = base.modify(|d| d.time.scheme = scheme).unwrap();
        let l = energy_of(&lockstep::simulate(&t, false));
        let lw = l.energy.window.as_ref().unwrap();
        let pairs = [
            ("actuator_work", lw.actuator_work, cw.actuator_work),
            (
                "positive",
                lw.positive_actuator_work,
                cw.positive_actuator_work,
            ),
            ("damper", lw.damper_dissipation, cw.damper_dissipation),
            ("friction", lw.friction_dissipation, cw.friction_dissipation),
            (
                "cost_of_transport",
                l.cost_of_transport.unwrap(),
                c.cost_of_transport.unwrap(),
            ),
        ];
        for (what, a, b) in pairs {
            println!("{scheme:?} {what}: {a} vs coupled {b} ({:.2e})", rel(a, b));
            assert!(rel(a, b) < bound, "{scheme:?} {what}: {a} vs {b}");
        }
        for s in lw.per_segment.iter().zip(&cw.per_segment) {
            assert!(
                rel(s.0.actuator_work, s.1.actuator_work) < 10.0 * bound,
                "{s:?}"
            );
        }
        let (run, win) = (imbalance(&l.energy.run), imbalance(lw));
        println!("{scheme:?} relative imbalance: run {run:.2e}, window {win:.2e}");
        assert!(run.abs() < balance && win.abs() < balance);
    }
}

/// (d) The paper's segment has a finite positive cost of transport: the positive work
/// over the window per unit mass (2) per distance, the distance being the crawl speed
/// times the window's length.
#[test]
fn the_paper_segment_has_a_finite_positive_cost_of_transport() {
    let r = coupled::simulate(&bundled("single.toml"), false);
    let (m, e) = (r.record.metrics(None), energy_of(&r));
    let [t0, t1] = m.window.unwrap();
    let w = e.energy.window.as_ref().unwrap();
    assert_eq!(w.span, [t0, t1]);
    let distance = m.crawl_speed.unwrap() * (t1 - t0);
    let cot = e.cost_of_transport.unwrap();
    println!(
        "cost of transport {cot}, positive work {} over {distance}",
        w.positive_actuator_work
    );
    assert!(cot.is_finite() && cot > 0.0);
    assert!(rel(cot, w.positive_actuator_work / (2.0 * distance)) < 1e-12);
    // The window holds whole periods of a limit cycle: the stored energy comes back.
    assert!((w.stored_end - w.stored_start).abs() < 1e-6 * w.actuator_work);
}
