//! Accuracy of the overlapping waveform relaxation prototype (`segment::overlap`, issue
//! 12) against the coupled solver at rtol 1e-9 / atol 1e-12, next to the coupled solver
//! at the topology's tolerances and the default lockstep (h = 0.01, linear hold).
//!
//!     cargo run --release --example overlap_accuracy [-- TOPOLOGY...]
//!
//! Default topologies: topologies/chain4_direct.toml and topologies/chain8_direct.toml.
//! `OVERLAP_SETTINGS="H:K:PIECES:EXTRAPOLATION,..."` replaces the built-in list of settings
//! (EXTRAPOLATION: hold, tangent, cubic, last, mixed, quadratic, mixedq; PIECES 0 = the solver's steps as nodes);
//! a fifth field `:TOL` selects the adaptive waveform with at most PIECES nodes, and
//! `:RESIDUAL:KMAX` adds the convergence control (K to KMAX sweeps while some segment's
//! waveform changes by more than RESIDUAL), and `:OVERLAP` the ghost segments per side
//! (default 1; empty fields take their defaults).
//!
//! The overlap runs feed one `IntervalReport` per segment per sub-interval of about the
//! topology's h (telemetry only, not rounds) into the same `Assembler` the lockstep
//! runners use, so the gait measures are computed by the same code.

use std::time::Instant;

use coordinator::analysis::Metrics;
use coordinator::assemble::Assembler;
use coordinator::run::{coupled, lockstep};
use coordinator::topology::{CosimScheme, Topology};
use segment::overlap::{Extrapolation, Overlap, OverlapConfig, Waveform};

struct Row {
    scheme: String,
    h: f64,
    k: usize,
    rounds: u64,
    metrics: Metrics,
    wall: f64,
    note: String,
}

fn overlap(topo: &Topology, cfg: OverlapConfig) -> Result<(Metrics, u64, f64, String), String> {
    let start = Instant::now();
    let spec = lockstep::chain_spec(topo);
    let mut run = Overlap::new(spec, cfg).map_err(|e| e.to_string())?;
    let mut asm = Assembler::new(
        topo.v0(),
        topo.time().t_end,
        topo.time().sample_every,
        false,
    );
    for _ in 0..run.windows() {
        run.window(|r| asm.push(r)).map_err(|e| e.to_string())?;
    }
    let metrics = asm.finish(topo.time().t_end).metrics(None);
    let stats = run.stats();
    let note = format!(
        "msg <= {} B, mean {:.1} nodes, relaxed {}, steps {} rej {}",
        run.largest_message(),
        run.mean_nodes(),
        run.relaxed(),
        stats.steps,
        stats.rejected
    );
    Ok((metrics, run.rounds(), start.elapsed().as_secs_f64(), note))
}

fn settings() -> Vec<OverlapConfig> {
    let parse = |s: &str| -> OverlapConfig {
        let f: Vec<&str> = s.split(':').collect();
        let window: f64 = f[0].parse().expect("H");
        let sweeps: usize = f.get(1).map_or(2, |k| k.parse().expect("K"));
        let pieces: usize = f.get(2).map_or(10, |p| p.parse().expect("PIECES"));
        let tol: Option<f64> = f
            .get(4)
            .filter(|t| !t.is_empty())
            .map(|t| t.parse().expect("TOL"));
        let residual_tol: Option<f64> = f
            .get(5)
            .filter(|t| !t.is_empty())
            .map(|t| t.parse().expect("RESIDUAL"));
        let max_sweeps: usize = f
            .get(6)
            .filter(|t| !t.is_empty())
            .map_or(sweeps, |t| t.parse().expect("KMAX"));
        let overlap: usize = f.get(7).map_or(1, |t| t.parse().expect("OVERLAP"));
        let extrapolation = match f.get(3).copied().unwrap_or("cubic") {
            "hold" => Extrapolation::Hold,
            "tangent" => Extrapolation::Tangent,
            "cubic" => Extrapolation::WindowCubic,
            "last" => Extrapolation::LastPiece,
            "mixed" => Extrapolation::Mixed,
            "quadratic" => Extrapolation::Quadratic,
            "mixedq" => Extrapolation::MixedQuadratic,
            other => panic!("unknown extrapolation {other}"),
        };
        OverlapConfig {
            window,
            sweeps,
            waveform: if let Some(tol) = tol {
                Waveform::Adaptive {
                    tol,
                    max_nodes: pieces,
                }
            } else if pieces == 0 {
                Waveform::Steps
            } else {
                Waveform::Hermite { pieces }
            },
            extrapolation,
            residual_tol,
            max_sweeps,
            accept_tol: None,
            overlap,
            reports: 1,
        }
    };
    match std::env::var("OVERLAP_SETTINGS") {
        Ok(s) => s.split(',').map(parse).collect(),
        Err(_) => [
            // One ghost per side (the sub-chain i-1..=i+1), H = 0.1, K = 2: waveform
            // representations and first-sweep extrapolations.
            "0.1:2:10:cubic",
            "0.1:2:20:mixed",
            "0.1:2:0:cubic",
            "0.1:2:32:cubic:1e-4",
            "0.1:2:32:tangent:1e-4",
            "0.1:2:32:mixed:1e-4",
            "0.1:2:32:mixed:1e-3",
            // K = 1 is a hold in disguise; longer windows with more sweeps.
            "0.05:1:32:mixed:1e-4",
            "0.2:4:32:mixed:1e-4",
            // Convergence control: 2 to 4 sweeps while a waveform changes by > 1e-4
            // (relative to max(1, |y|)).
            "0.125:2:32:mixed:1e-4:1e-4:4",
            "0.16:2:32:mixed:1e-4:1e-4:4",
            // Two ghosts per side.
            "0.1:2:32:mixed:1e-4:::2",
            "0.2:3:32:mixed:1e-4:::2",
            "0.4:4:32:mixed:1e-4:::2",
            "0.8:5:48:mixed:1e-4:::2",
        ]
        .iter()
        .map(|s| parse(s))
        .collect(),
    }
}

fn describe(cfg: &OverlapConfig) -> String {
    let w = match cfg.waveform {
        Waveform::Hermite { pieces } => format!("hermite{pieces}"),
        Waveform::Steps => "steps".into(),
        Waveform::Adaptive { tol, max_nodes } => {
            format!("adaptive tol {tol:e} <= {max_nodes} nodes")
        }
    };
    let e = match cfg.extrapolation {
        Extrapolation::Hold => "hold",
        Extrapolation::Tangent => "tangent",
        Extrapolation::WindowCubic => "cubic",
        Extrapolation::LastPiece => "last",
        Extrapolation::Mixed => "mixed",
        Extrapolation::Quadratic => "quadratic",
        Extrapolation::MixedQuadratic => "mixedq",
    };
    let ghosts = if cfg.overlap == 1 {
        String::new()
    } else {
        format!(", {} ghosts per side", cfg.overlap)
    };
    match cfg.residual_tol {
        Some(r) => format!(
            "overlap {w} {e}, sweeps to {r:e} (<= {}){ghosts}",
            cfg.max_sweeps
        ),
        None => format!("overlap {w} {e}{ghosts}"),
    }
}

fn main() {
    let mut names: Vec<String> = std::env::args().skip(1).collect();
    if names.is_empty() {
        names = vec![
            "topologies/chain4_direct.toml".into(),
            "topologies/chain8_direct.toml".into(),
        ];
    }
    for name in names {
        let topo = coordinator::topology::load(std::path::Path::new(&name)).unwrap();
        let tight = topo
            .modify(|t| {
                t.solver.rtol = 1e-9;
                t.solver.atol = 1e-12;
            })
            .unwrap();
        let s = Instant::now();
        let reference = coupled::simulate(&tight, false).record.metrics(None);
        let ref_wall = s.elapsed().as_secs_f64();
        let t_end = topo.time().t_end;
        let mut rows = vec![Row {
            scheme: "coupled rtol 1e-9 (reference)".into(),
            h: 0.0,
            k: 0,
            rounds: 0,
            metrics: reference.clone(),
            wall: ref_wall,
            note: String::new(),
        }];
        let s = Instant::now();
        let c = coupled::simulate(&topo, false);
        rows.push(Row {
            scheme: "coupled (topology tolerances)".into(),
            h: 0.0,
            k: 0,
            rounds: 0,
            metrics: c.record.metrics(None),
            wall: s.elapsed().as_secs_f64(),
            note: String::new(),
        });
        // The Jacobi lockstep, whatever scheme the file would default to (the overlap
        // scheme, whose window fits the bundled chains).
        let jacobi = topo
            .modify(|d| d.time.scheme = CosimScheme::Jacobi)
            .expect("the scheme alone changed");
        let s = Instant::now();
        let l = lockstep::simulate(&jacobi, false);
        rows.push(Row {
            scheme: format!("lockstep {:?}", topo.time().hold).to_lowercase(),
            h: topo.time().h,
            k: 1,
            rounds: (t_end / topo.time().h).round() as u64,
            metrics: l.record.metrics(None),
            wall: s.elapsed().as_secs_f64(),
            note: format!("steps {} rej {}", l.stats.steps, l.stats.rejected),
        });
        for mut cfg in settings() {
            cfg.reports = ((cfg.window / topo.time().h).round() as usize).max(1);
            match overlap(&topo, cfg) {
                Ok((metrics, rounds, wall, note)) => rows.push(Row {
                    scheme: describe(&cfg),
                    h: cfg.window,
                    k: cfg.sweeps,
                    rounds,
                    metrics,
                    wall,
                    note,
                }),
                Err(e) => println!(
                    "{name}: {} H {} K {}: {e}",
                    describe(&cfg),
                    cfg.window,
                    cfg.sweeps
                ),
            }
        }
        println!(
            "\n{} (t_end {t_end}; errors relative to the coupled solver at rtol 1e-9, atol 1e-12)\n",
            topo.name()
        );
        println!(
            "| scheme | H | K | rounds/segment | period rel. err | crawl speed rel. err | max phase-lag err | wall s | notes |"
        );
        println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- |");
        let (p, v) = (reference.period.unwrap(), reference.crawl_speed.unwrap());
        for r in &rows {
            let m = &r.metrics;
            let pe = m.period.map_or(f64::NAN, |x| (x / p - 1.0).abs());
            let ve = m.crawl_speed.map_or(f64::NAN, |x| (x / v - 1.0).abs());
            let le = m
                .phase_lags
                .iter()
                .zip(&reference.phase_lags)
                .map(|(a, b)| match (a, b) {
                    (Some(a), Some(b)) => (a - b).abs(),
                    _ => f64::NAN,
                })
                .fold(0.0, f64::max);
            let hk = if r.k == 0 {
                ("-".to_string(), "-".to_string(), "-".to_string())
            } else {
                (
                    format!("{}", r.h),
                    format!("{}", r.k),
                    format!("{}", r.rounds),
                )
            };
            println!(
                "| {} | {} | {} | {} | {:.2e} | {:.2e} | {:.2e} | {:.2} | {} |",
                r.scheme, hk.0, hk.1, hk.2, pe, ve, le, r.wall, r.note
            );
        }
    }
}
