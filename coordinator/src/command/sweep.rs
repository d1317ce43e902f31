//! `crawler sweep SWEEP.toml [--out DIR] [--jobs N] [--refine]`: a parallel parameter
//! sweep writing `sweep.csv` and `sweep.json` (the base topology and the sweep
//! definition, so a sweep is reproducible from its output alone).

use std::path::PathBuf;

use anyhow::Context as _;

use super::{config, failed, CommandError};
use crate::sweep;

/// Arguments of `crawler sweep`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The sweep file.
    file: PathBuf,
    /// Output directory (default out/<sweep file stem>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Worker threads, 1 to 1024 (default or 0: one per core). The rows do not depend on
    /// it.
    #[arg(long, value_parser = clap::value_parser!(u16).range(0..=1024))]
    jobs: Option<u16>,
    /// Bisect the onset of oscillation along the (single) key, relative width 1e-3,
    /// unless the file's [refine] sets another.
    #[arg(long)]
    refine: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

/// Run the sweep.
pub fn run(args: Args) -> Result<(), CommandError> {
    let s = sweep::load(&args.file).map_err(config)?;
    let tol = match (s.refine, args.refine) {
        (Some(t), _) => Some(t),
        (None, true) if s.varied_key().is_some() => Some(1e-3),
        (None, true) => {
            return Err(config(anyhow::anyhow!(
                "{}: --refine needs exactly one key with more than one value",
                s.source
            )))
        }
        (None, false) => None,
    };
    let stem = args
        .file
        .file_stem()
        .map_or("sweep".into(), |s| s.to_string_lossy().into_owned());
    let dir = args.out.unwrap_or_else(|| PathBuf::from("out").join(stem));
    super::check_out_dir("--out", &dir)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(usize::from(args.jobs.unwrap_or(0)))
        .build()
        .context("cannot start the worker threads")
        .map_err(failed)?;
    let n = s.points().len();
    let progress = !args.quiet && std::io::IsTerminal::is_terminal(&std::io::stderr());
    let bar = indicatif::ProgressBar::new(n as u64);
    if !progress {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    crate::interrupt::install()
        .context("cannot install the Ctrl-C handler")
        .map_err(failed)?;
    let start = std::time::Instant::now();
    let rows = pool.install(|| s.run(|| bar.inc(1)));
    bar.finish_and_clear();
    // An interrupted sweep keeps its rows but does not refine.
    let interrupted = crate::interrupt::requested();
    let onset = match interrupted {
        None => tol.and_then(|t| pool.install(|| sweep::refine_onset(&s, &rows, t))),
        Some(_) => None,
    };
    let status_count = |st: sweep::Status| rows.iter().filter(|r| r.status == st).count();
    let wall = start.elapsed().as_secs_f64();
    std::fs::create_dir_all(&dir)
        .and_then(|_| std::fs::write(dir.join("sweep.csv"), sweep::csv(&s, &rows)))
        .and_then(|_| {
            let json = serde_json::json!({
                "source": s.source,
                "base_path": s.base_path,
                "base": s.base,
                "mode": s.mode,
                "method": s.method,
                "keys": s.keys.iter().map(|k| &k.name).collect::<Vec<_>>(),
                "definition": s.keys,
                "refine_tolerance": tol,
                "onset": onset,
                "points": n,
                "complete": interrupted.is_none(),
                "interrupted": interrupted.map(|s| s.to_string()),
                "rows_ok": status_count(sweep::Status::Ok),
                "rows_failed": status_count(sweep::Status::Failed),
                "rows_interrupted": status_count(sweep::Status::Interrupted),
                "rows_skipped": status_count(sweep::Status::Skipped),
                "wall_seconds": wall,
                "threads": pool.current_num_threads(),
                "point_wall_seconds": rows.iter().map(|r| r.wall_seconds).collect::<Vec<_>>(),
            });
            std::fs::write(
                dir.join("sweep.json"),
                serde_json::to_string_pretty(&json).expect("plain data serialises"),
            )
        })
        .with_context(|| format!("cannot write the sweep outputs to {}", dir.display()))
        .map_err(failed)?;
    let oscillating = rows.iter().filter(|r| r.metrics.oscillating).count();
    let failures = status_count(sweep::Status::Failed);
    println!(
        "{}: {n} points ({} keys, {:?}), {oscillating} oscillating, {failures} failed, {:.2} s on {} threads",
        s.source,
        s.keys.len(),
        s.mode,
        wall,
        pool.current_num_threads()
    );
    if let Some(o) = &onset {
        println!(
            "onset of oscillation in {}: between {} (no) and {} (yes), critical ~ {} ({} bisection runs; coarse bracket {:?})",
            o.key, o.not_oscillating, o.oscillating, o.critical, o.runs, o.coarse_bracket
        );
    } else if tol.is_some() {
        println!("no transition between oscillating and non-oscillating points to refine");
    }
    println!("wrote {}/{{sweep.csv,sweep.json}}", dir.display());
    match interrupted {
        None => Ok(()),
        Some(signal) => Err(failed(anyhow::anyhow!(
            "{}: {} points finished, {} stopped part-way, {} not run (complete: false in sweep.json)",
            crate::interrupt::stopped_by(signal),
            status_count(sweep::Status::Ok) + failures,
            status_count(sweep::Status::Interrupted),
            status_count(sweep::Status::Skipped)
        ))),
    }
}
