//! `crawler bench all`: every benchmark but soak in one run; writes `bench.json`, the
//! Markdown tables of BENCHMARKS.md and the work-precision figure of `schemes`
//! (`work_precision.svg`) into `--out`.

use std::path::PathBuf;

use super::exe;
use crate::bench;
use crate::command::{check_out_dir, config, failed, CommandError};

/// Arguments of `crawler bench all`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Also print the JSON object on stdout (instead of the tables).
    #[arg(long)]
    json: bool,
    /// Output directory (a directory or not existing yet).
    #[arg(long, default_value = "out/bench")]
    out: PathBuf,
    /// Short runs (CI smoke mode).
    #[arg(long)]
    smoke: bool,
    /// Directory of the chain topologies of `wave` (and of `schemes`: chain4_direct and
    /// chain8_direct, when there).
    #[arg(long, default_value = "topologies")]
    topologies: PathBuf,
}

/// Check, run, write, print.
pub fn run(args: Args) -> Result<(), CommandError> {
    check_out_dir("--out", &args.out)?;
    let chains = bench::wave::bundled_chains(&args.topologies).map_err(config)?;
    let (t_end, _) = bench::all::schemes_settings(args.smoke);
    bench::schemes::check(&bench::all::schemes_chains(&chains, args.smoke), t_end)
        .map_err(|e| config(e.context("bench all: `schemes` would run an invalid topology")))?;
    let exe = exe()?;
    let r = bench::all::run(&exe, &chains, args.smoke).map_err(failed)?;
    let md = bench::all::markdown(&r);
    let json = serde_json::to_string_pretty(&r).expect("plain data serialises");
    std::fs::create_dir_all(&args.out)
        .and_then(|_| std::fs::write(args.out.join("bench.json"), &json))
        .and_then(|_| std::fs::write(args.out.join("BENCHMARKS.md"), &md))
        .map_err(|e| failed(anyhow::Error::new(e)))?;
    bench::schemes::figure(&r.schemes, &args.out.join("work_precision.svg")).map_err(failed)?;
    if args.json {
        println!("{json}");
    } else {
        print!("{md}");
        println!(
            "wrote {}/{{bench.json,BENCHMARKS.md,work_precision.svg}}",
            args.out.display()
        );
    }
    Ok(())
}
