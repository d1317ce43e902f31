//! `crawler continue FILE --param KEY --from A --to B [--out DIR]`: equilibria and periodic
//! orbits of a topology followed in one parameter (docs/dynamics.md), written as
//! `continuation.json`, `continuation.csv` and `figures/continuation.svg`.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, Context as _};

use super::{check_open, check_out_dir, config, failed, CommandError};
use crate::dynamics::driver::{self, Branch, Continuation};
use crate::dynamics::orbits::Tolerance;
use crate::dynamics::Family;
use crate::output::ClosedForm;
use crate::topology;

/// Arguments of `crawler continue`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The topology file.
    file: PathBuf,
    /// The parameter, as sweep keys name it: params.<group>, segment.<id>.<group>,
    /// edge.<n>.gain or edges.scale.
    #[arg(long, value_name = "KEY")]
    param: String,
    /// Start of the range.
    #[arg(long, allow_hyphen_values = true)]
    from: f64,
    /// End of the range.
    #[arg(long, allow_hyphen_values = true)]
    to: f64,
    /// Output directory (default out/<topology name>-continue).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Points per branch at most.
    #[arg(long, default_value_t = 400, value_parser = clap::value_parser!(u32).range(2..=100_000))]
    max_points: u32,
    /// Relative tolerance of the shooting integrations (the absolute one is 1e-5 of it).
    #[arg(long, default_value_t = 1e-7)]
    rtol: f64,
    /// How long the search for a first periodic orbit may integrate (time units).
    #[arg(long, default_value_t = 20_000.0)]
    settle: f64,
    /// Follow equilibria only.
    #[arg(long, conflicts_with = "orbits_only")]
    equilibria_only: bool,
    /// Follow periodic orbits only.
    #[arg(long)]
    orbits_only: bool,
}

/// Check, continue, write, report.
pub fn run(args: Args) -> Result<(), CommandError> {
    let topo = topology::load(&args.file).map_err(config)?;
    let name = topo.name().clone();
    let family = Family::new(topo, &args.param)
        .map_err(|e| config(anyhow!("--param {}: {e}", args.param)))?;
    for (flag, v) in [("--from", args.from), ("--to", args.to)] {
        if !v.is_finite() {
            return Err(config(anyhow!(
                "{flag}: must be a finite number, found {v}"
            )));
        }
        if let Err(e) = family.topology_at(v) {
            return Err(config(anyhow!(
                "{flag} {v}: {} = {v} is not a valid topology: {}",
                args.param,
                e.messages().join("; ")
            )));
        }
    }
    if args.from == args.to {
        return Err(config(anyhow!(
            "--from and --to are both {}: a range of zero length",
            args.from
        )));
    }
    let tol = shooting(args.rtol, args.settle)?;
    let dir = out_dir(&args.out, &name, "continue")?;
    if !family.base().stimuli().is_empty() {
        eprintln!("note: the topology's stimuli are not part of the continued (autonomous) system");
    }
    let settings = driver::Settings {
        from: args.from,
        to: args.to,
        max_points: args.max_points as usize,
        equilibria: !args.orbits_only,
        orbits: !args.equilibria_only,
        tol,
        settle: args.settle,
    };
    let start = std::time::Instant::now();
    let c = driver::run(&family, &settings);
    let wall = start.elapsed().as_secs_f64();
    let closed =
        (family.base().segments() == 1).then(|| ClosedForm::of(&family.base().params()[0]));
    let json = serde_json::json!({
        "topology": name,
        "source": family.base().source(),
        "key": c.key,
        "from": c.from,
        "to": c.to,
        "rtol": args.rtol,
        "branches": c.branches,
        "bifurcations": c.bifurcations,
        "periodic_search": c.periodic_search,
        "onset": onset(&family, &c),
        "closed_form": closed,
        "wall_seconds": wall,
    });
    write_files(
        &dir,
        &[
            ("continuation.json", json_text(&json).as_bytes()),
            ("continuation.csv", csv(&c).as_bytes()),
        ],
    )?;
    crate::plot::continuation::figure(&dir.join("figures/continuation.svg"), &c, family.key())
        .map_err(failed)?;
    print!("{}", report(&c, wall));
    println!(
        "wrote {}/{{continuation.json,continuation.csv,figures/continuation.svg}}",
        dir.display()
    );
    Ok(())
}

/// The shooting tolerances of `--rtol` (the absolute one 1e-5 of it), after checking
/// `--rtol` and `--settle`.
pub(super) fn shooting(rtol: f64, settle: f64) -> Result<Tolerance, CommandError> {
    check_open("--rtol", rtol, (0.0, 1e-2), "in (0, 1e-2)")?;
    check_open(
        "--settle",
        settle,
        (0.0, f64::INFINITY),
        "a positive finite number",
    )?;
    Ok(Tolerance {
        rtol,
        atol: 1e-5 * rtol,
    })
}

/// `--out`, or `out/<name>-<suffix>`, checked.
pub(super) fn out_dir(
    out: &Option<PathBuf>,
    name: &str,
    suffix: &str,
) -> Result<PathBuf, CommandError> {
    let dir = out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(format!("{name}-{suffix}")));
    check_out_dir("--out", &dir)?;
    Ok(dir)
}

/// Write the files of a dynamics command into `dir` (made with its `figures/`): each
/// `(name, bytes)`; a failure names the file (exit 1).
pub(super) fn write_files(dir: &Path, files: &[(&str, &[u8])]) -> Result<(), CommandError> {
    std::fs::create_dir_all(dir.join("figures"))
        .with_context(|| format!("cannot create {}", dir.display()))
        .map_err(failed)?;
    for (file, bytes) in files {
        std::fs::write(dir.join(file), bytes)
            .with_context(|| format!("cannot write {}", dir.join(file).display()))
            .map_err(failed)?;
    }
    Ok(())
}

/// `value` as pretty JSON with a final newline.
pub(super) fn json_text(value: &serde_json::Value) -> String {
    serde_json::to_string_pretty(value).expect("plain data serialises") + "\n"
}

/// The onset of oscillation the continuation shows, next to the closed forms: the Hopf
/// points of the equilibria and the end of the periodic branch.
fn onset(family: &Family, c: &Continuation) -> serde_json::Value {
    let hopf: Vec<f64> = c
        .bifurcations
        .iter()
        .filter(|b| b.kind == "hopf")
        .map(|b| b.value)
        .collect();
    let end = c
        .bifurcations
        .iter()
        .find(|b| b.kind == "branch_end")
        .map(|b| b.value);
    let closed = (family.base().segments() == 1).then(|| {
        let p = &family.base().params()[0];
        let cf = ClosedForm::of(p);
        match family.group() {
            Some(segment::model::Group::PiS) => cf.onset.pi_s,
            Some(segment::model::Group::PiV) => cf.onset.pi_v,
            Some(segment::model::Group::PiL) => Some(cf.onset.pi_l),
            _ => None,
        }
    });
    let closed = closed.flatten();
    let rel = |x: Option<f64>| x.zip(closed).map(|(x, c)| x / c - 1.0);
    serde_json::json!({
        "hopf": hopf,
        "periodic_branch_end": end,
        "closed_form": closed,
        "hopf_relative_to_closed_form": rel(hopf.first().copied()),
        "branch_end_relative_to_closed_form": rel(end),
    })
}

/// One row per point: `branch,kind,value,period,stable,unstable,max_abs_voltage,
/// max_abs_strain,crawl_speed,leading_re,leading_im` (the leading eigenvalue or
/// nontrivial multiplier).
fn csv(c: &Continuation) -> String {
    let mut w = crate::output::csv_writer();
    let header = [
        "branch",
        "kind",
        "value",
        "period",
        "stable",
        "unstable",
        "max_abs_voltage",
        "max_abs_strain",
        "crawl_speed",
        "leading_re",
        "leading_im",
    ];
    w.write_record(header).expect("in memory");
    let num = |v: f64| {
        let mut s = String::new();
        crate::output::num(&mut s, v);
        s
    };
    for (i, b) in c.branches.iter().enumerate() {
        match b {
            Branch::Equilibrium(e) => {
                for p in &e.points {
                    let lead = p.eigenvalues.first().copied().unwrap_or([f64::NAN; 2]);
                    w.write_record([
                        i.to_string(),
                        "equilibrium".into(),
                        num(p.value),
                        String::new(),
                        p.stable.to_string(),
                        p.unstable.to_string(),
                        num(p.max_abs_voltage()),
                        num(p.max_abs_strain()),
                        num(0.0),
                        num(lead[0]),
                        num(lead[1]),
                    ])
                    .expect("in memory");
                }
            }
            Branch::Periodic(o) => {
                for p in &o.points {
                    let lead = p
                        .multipliers
                        .iter()
                        .find(|m| **m != p.trivial_multiplier)
                        .copied()
                        .unwrap_or([f64::NAN; 2]);
                    w.write_record([
                        i.to_string(),
                        "periodic".into(),
                        num(p.value),
                        num(p.period),
                        p.stable.to_string(),
                        p.unstable.to_string(),
                        num(p.max_abs_voltage),
                        num(p.max_abs_strain),
                        num(p.crawl_speed),
                        num(lead[0]),
                        num(lead[1]),
                    ])
                    .expect("in memory");
                }
            }
        }
    }
    String::from_utf8(w.into_inner().expect("in memory")).expect("UTF-8")
}

fn report(c: &Continuation, wall: f64) -> String {
    use std::fmt::Write as _;
    let mut o = String::new();
    let _ = writeln!(
        o,
        "continuation in {} from {} to {} ({wall:.2} s):",
        c.key, c.from, c.to
    );
    for (i, b) in c.branches.iter().enumerate() {
        let (kind, n, end, range) = match b {
            Branch::Equilibrium(e) => (
                "equilibria",
                e.points.len(),
                &e.end,
                ends(&e.points, |p| p.value),
            ),
            Branch::Periodic(p) => (
                "periodic orbits",
                p.points.len(),
                &p.end,
                ends(&p.points, |p| p.value),
            ),
        };
        let range = range.map_or("-".into(), |(a, b)| format!("{a} .. {b}"));
        let _ = writeln!(o, "  branch {i}: {kind}, {n} points, {range}; {end}");
    }
    for b in &c.bifurcations {
        let extra = match b.kind {
            "hopf" => {
                let mode = &b.evidence["mode"];
                let wave = match mode["pattern"].as_str() {
                    Some(p) => format!(
                        "; {} from {} unstable eigenvalues, mode {p} on segments {}, lags [{}]",
                        if b.evidence["unstable_before"] == 0 {
                            "stability lost"
                        } else {
                            "on an unstable branch"
                        },
                        b.evidence["unstable_before"],
                        mode["active"],
                        mode["lags"]
                            .as_array()
                            .map(|l| l
                                .iter()
                                .map(|x| format!("{:+.4}", x.as_f64().unwrap_or(f64::NAN)))
                                .collect::<Vec<_>>()
                                .join(", "))
                            .unwrap_or_default()
                    ),
                    None => String::new(),
                };
                format!(
                    " ({}, first Lyapunov coefficient {}, omega {}{wave})",
                    b.evidence["criticality"].as_str().unwrap_or("?"),
                    b.evidence["first_lyapunov_coefficient"],
                    b.evidence["omega"]
                )
            }
            "branch_end" => format!(" (period {})", b.evidence["period"]),
            _ => String::new(),
        };
        let _ = writeln!(
            o,
            "  {} at {} = {} on branch {}{extra}",
            b.kind, c.key, b.value, b.branch
        );
    }
    if let Some(why) = &c.periodic_search {
        let _ = writeln!(o, "  no periodic branch: {why}");
    }
    o
}

/// The values of the first and the last point.
fn ends<T>(points: &[T], value: impl Fn(&T) -> f64) -> Option<(f64, f64)> {
    Some((value(points.first()?), value(points.last()?)))
}
