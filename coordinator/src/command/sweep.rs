//! `crawler sweep SWEEP.toml [--out DIR] [--jobs N] [--refine] [--shard I/N]`: a
//! parallel parameter sweep writing `sweep.csv` and `sweep.json` (the base topology and
//! the sweep definition, so a sweep is reproducible from its output alone), or one shard
//! of it; `crawler sweep merge` ([`super::sweep_merge`]) joins the shards.

use std::path::PathBuf;

use anyhow::Context as _;

use super::sweep_outputs::{
    definition, outputs_json, print_onset, print_pattern_change, write_outputs, Outcome,
};
use super::{config, failed, CommandError};
use crate::sweep;

/// Arguments of `crawler sweep`.
#[derive(Debug, clap::Args)]
#[command(
    args_conflicts_with_subcommands = true,
    subcommand_negates_reqs = true,
    disable_help_subcommand = true
)]
pub struct Args {
    /// `crawler sweep merge DIR... --out DIR` (a sweep file named `merge`: `./merge`).
    #[command(subcommand)]
    merge: Option<Merge>,
    /// The sweep file.
    #[arg(required = true)]
    file: Option<PathBuf>,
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
    /// Compute only shard I of N: the points whose 0-based index p in the sweep's row
    /// order has p % N == I (0 <= I < N <= 4096); merge the shards with `crawler sweep
    /// merge`.
    #[arg(long, value_name = "I/N", allow_hyphen_values = true, value_parser = sweep::Shard::parse)]
    shard: Option<sweep::Shard>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

/// The subcommand of `crawler sweep`.
#[derive(Debug, clap::Subcommand)]
enum Merge {
    /// Join the output directories of `crawler sweep --shard I/N` (every I of 0..N once)
    /// into the sweep.csv and sweep.json the unsharded sweep writes.
    Merge(super::sweep_merge::Args),
}

/// Run the sweep (or, with `merge`, join shards).
pub fn run(args: Args) -> Result<(), CommandError> {
    if let Some(Merge::Merge(m)) = args.merge {
        return super::sweep_merge::run(m);
    }
    let file = args.file.expect("clap requires FILE without a subcommand");
    let s = sweep::load(&file).map_err(config)?;
    if args.refine && args.shard.is_some() {
        return Err(config(anyhow::anyhow!(
            "--refine with --shard: a shard has only some of the rows; refine on the merged \
             sweep: crawler sweep merge DIR... --out DIR --refine"
        )));
    }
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
    let stem = file
        .file_stem()
        .map_or("sweep".into(), |s| s.to_string_lossy().into_owned());
    let dir = args.out.unwrap_or_else(|| PathBuf::from("out").join(stem));
    super::check_out_dir("--out", &dir)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(usize::from(args.jobs.unwrap_or(0)))
        .build()
        .context("cannot start the worker threads")
        .map_err(failed)?;
    let all = s.points();
    let n = all.len();
    // A shard computes only its points (their indices in the whole sweep).
    let indices: Vec<usize> = match args.shard {
        Some(shard) => shard.points(n),
        None => (0..n).collect(),
    };
    let points: Vec<Vec<f64>> = indices.iter().map(|&p| all[p].clone()).collect();
    let progress = !args.quiet && std::io::IsTerminal::is_terminal(&std::io::stderr());
    let bar = indicatif::ProgressBar::new(points.len() as u64);
    if !progress {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    crate::interrupt::install()
        .context("cannot install the Ctrl-C handler")
        .map_err(failed)?;
    let start = std::time::Instant::now();
    let rows = pool.install(|| s.run_points(&points, || bar.inc(1)));
    bar.finish_and_clear();
    // An interrupted sweep keeps its rows but does not refine; a shard does not refine
    // (the merge does).
    let interrupted = crate::interrupt::requested();
    let whole = interrupted.is_none() && args.shard.is_none();
    let by_pattern = s.refine_on == sweep::RefineOn::Pattern;
    let onset = match (whole, by_pattern) {
        (true, false) => tol.and_then(|t| pool.install(|| sweep::refine_onset(&s, &rows, t))),
        _ => None,
    };
    let change = match (whole, by_pattern) {
        (true, true) => tol.and_then(|t| pool.install(|| sweep::refine_pattern(&s, &rows, t))),
        _ => None,
    };
    let status_count = |st: sweep::Status| rows.iter().filter(|r| r.status == st).count();
    let wall = start.elapsed().as_secs_f64();
    let csv = sweep::csv_text(
        sweep::csv_header(&s),
        indices
            .iter()
            .zip(&rows)
            .map(|(&p, r)| sweep::csv_fields(p, r)),
    );
    let mut json = outputs_json(
        definition(&s),
        &Outcome {
            tol,
            onset: onset.as_ref(),
            interrupted: interrupted.map(|s| s.to_string()),
            statuses: rows.iter().map(|r| r.status).collect(),
            wall_seconds: wall,
            threads: pool.current_num_threads(),
            point_wall_seconds: rows.iter().map(|r| r.wall_seconds).collect(),
        },
    );
    if by_pattern {
        json["patterns"] = rows.iter().map(|r| sweep::pattern(&r.metrics)).collect();
        json["pattern_change"] = serde_json::json!(change);
    }
    if let Some(shard) = args.shard {
        json["shard"] = serde_json::json!({
            "index": shard.index,
            "count": shard.count,
            "points": indices,
        });
    }
    write_outputs(&dir, &csv, &json)?;
    let oscillating = rows.iter().filter(|r| r.metrics.oscillating).count();
    let failures = status_count(sweep::Status::Failed);
    let share = args.shard.map_or(String::new(), |sh| {
        format!(" (shard {}/{}: {} of {n})", sh.index, sh.count, rows.len())
    });
    println!(
        "{}: {n} points{share} ({} keys, {:?}), {oscillating} oscillating, {failures} failed, {:.2} s on {} threads",
        s.source,
        s.keys.len(),
        s.mode,
        wall,
        pool.current_num_threads()
    );
    if by_pattern {
        print_pattern_change(change.as_ref(), tol.is_some() && args.shard.is_none());
    } else {
        print_onset(onset.as_ref(), tol.is_some() && args.shard.is_none());
    }
    if args.shard.is_some() && tol.is_some() {
        println!("the file's [refine] runs on the merged sweep (crawler sweep merge)");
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
